//! The `skinswarm` command line: one file per command under `cli/`; this
//! file turns their result into the process's exit code.

use std::process::ExitCode;

use skinswarm::Error;

mod cli;

/// The error and its causes, each cause once (an error's message often includes its source's).
fn report(e: &anyhow::Error) -> String {
    let mut msg = e.to_string();
    for cause in e.chain().skip(1) {
        let c = cause.to_string();
        if !msg.contains(&c) {
            msg = format!("{msg}: {c}");
        }
    }
    msg
}

fn main() -> ExitCode {
    // The Vulkan loader complains when XDG_RUNTIME_DIR is unset (headless machines, CI).
    if std::env::var_os("XDG_RUNTIME_DIR").is_none() {
        let dir = std::env::temp_dir().join("skinswarm-xdg-runtime");
        if std::fs::create_dir_all(&dir).is_ok() {
            std::env::set_var("XDG_RUNTIME_DIR", &dir);
        }
    }
    match real_main() {
        Ok(code) => code,
        Err(e) => {
            eprintln!("error: {}", report(&e));
            // A caught panic is a bug, not bad input: the exit code of a Rust panic.
            if matches!(e.downcast_ref::<Error>(), Some(Error::Internal { .. })) {
                return ExitCode::from(101);
            }
            ExitCode::from(2)
        }
    }
}

/// The command's result; errors are printed by [`main`].
fn real_main() -> anyhow::Result<ExitCode> {
    cli::dispatch()
}
