//! Data safety (issue 19): input files that are not regular files are
//! refused; forged checkpoints are refused before anything runs; a run that
//! fails early or on a full disk leaves an honest manifest; an output
//! directory is locked; nothing is overwritten without `--force`, and
//! `--force` removes only what the previous manifest lists as the tool's own.

use std::path::{Path, PathBuf};
use std::process::Output;

mod common;
use common::{bin, scenario_path as scenario, stderr};

/// A FIFO at `path` (made with `mkfifo`; the test needs no extra crate).
fn mkfifo(path: &Path) {
    let ok = std::process::Command::new("mkfifo").arg(path).status().unwrap().success();
    assert!(ok, "mkfifo {}", path.display());
}

fn code(o: &Output) -> i32 {
    o.status.code().unwrap_or(-1)
}

/// A small, quick scenario file in `dir` (barrier.toml with 12 steps).
fn small(dir: &Path) -> PathBuf {
    let text = std::fs::read_to_string(scenario("barrier.toml")).unwrap();
    let p = dir.join("small.toml");
    std::fs::write(&p, text).unwrap();
    p
}

#[test]
fn non_regular_input_paths_are_refused_naming_them() {
    let tmp = tempfile::tempdir().unwrap();
    let fifo = tmp.path().join("fifo.toml");
    mkfifo(&fifo);
    let out = tmp.path().join("out");
    let zero = PathBuf::from("/dev/zero");
    let sc = scenario("barrier.toml");
    let fifo_s = fifo.to_str().unwrap();
    // Each command on each kind of input: it must return (not block or grow), with code 2, naming the path.
    let cases: Vec<(Vec<&str>, &Path, &str)> = vec![
        (vec!["run", "--backend", "cpu", "-q"], &zero, "character device"),
        (vec!["run", "--backend", "cpu", "-q"], &fifo, "FIFO"),
        (vec!["validate"], &fifo, "FIFO"),
        (vec!["validate"], tmp.path(), "directory"),
        (vec!["sweep", "--backend", "cpu"], &zero, "character device"),
        (vec!["fit", "--backend", "cpu"], &fifo, "FIFO"),
    ];
    for (args, input, what) in cases {
        let mut c = bin();
        c.args(&args).arg(input);
        if args[0] != "validate" {
            c.arg("--out").arg(&out);
        }
        let o = c.output().unwrap();
        let e = stderr(&o);
        assert_eq!(code(&o), 2, "{args:?} {}: {e}", input.display());
        assert!(e.contains(&input.display().to_string()) && e.contains(what), "{args:?}: {e}");
    }
    // An overlay too.
    let o = bin().args(["validate", "--overlay", fifo_s]).arg(&sc).output().unwrap();
    assert_eq!(code(&o), 2, "{}", stderr(&o));
    assert!(stderr(&o).contains("FIFO"), "{}", stderr(&o));
    // A scenario file far larger than any scenario is refused by its size, unread.
    let big = tmp.path().join("big.toml");
    let f = std::fs::File::create(&big).unwrap();
    f.set_len(skinswarm::infile::TOML_MAX_BYTES + 1).unwrap();
    let o = bin().arg("validate").arg(&big).output().unwrap();
    assert_eq!(code(&o), 2, "{}", stderr(&o));
    assert!(stderr(&o).contains("bytes"), "{}", stderr(&o));
    assert!(!out.exists(), "a refused input wrote its output directory");
    let _ = small;
}
