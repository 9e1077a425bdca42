//! Output safety: `--out` is normalised before the non-empty check, `--force`
//! removes only the files skinswarm writes, a write error (here a file-size
//! limit standing in for a full disk) names the file that failed first and
//! leaves no `.partial` file and a `run.json` that says `failed`, and so does
//! a panic.

use std::os::unix::process::CommandExt;
use std::path::{Path, PathBuf};
use std::process::Output;

mod common;
use common::{bin, scenario_path as scenario, stderr};

/// A short CPU run of simulation 3 into `out` with extra arguments.
fn run(out: &Path, extra: &[&str]) -> Output {
    bin()
        .args(["run", "-q", "--backend", "cpu", "--steps", "20"])
        .args(if extra.contains(&"--snapshots") { &[][..] } else { &["--snapshots", "0,10,20"][..] })
        .args(extra)
        .arg("--out")
        .arg(out)
        .arg(scenario("barrier.toml"))
        .output()
        .unwrap()
}

fn manifest(dir: &Path) -> serde_json::Value {
    serde_json::from_str(&std::fs::read_to_string(dir.join("run.json")).unwrap()).unwrap()
}

/// Every `.partial` file under `dir`.
fn partials(dir: &Path) -> Vec<PathBuf> {
    let mut out = Vec::new();
    let mut stack = vec![dir.to_path_buf()];
    while let Some(d) = stack.pop() {
        for e in std::fs::read_dir(&d).unwrap() {
            let p = e.unwrap().path();
            if p.is_dir() {
                stack.push(p);
            } else if p.to_string_lossy().ends_with(".partial") {
                out.push(p);
            }
        }
    }
    out
}

#[test]
fn out_ending_in_dot_dot_is_checked_as_the_directory_it_names() {
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path().join("some/dir");
    assert!(run(&dir, &[]).status.success());
    let before = std::fs::read(dir.join("metrics.csv")).unwrap();
    // `some/dir/newdir/..` is `some/dir`, which is not empty: refused without --force.
    let o = run(&dir.join("newdir/.."), &["--seed", "5"]);
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
    assert!(stderr(&o).contains("not empty"), "{}", stderr(&o));
    assert_eq!(std::fs::read(dir.join("metrics.csv")).unwrap(), before, "metrics.csv was overwritten");
    assert!(!dir.join("newdir").exists());
}

#[test]
fn force_removes_only_what_skinswarm_wrote() {
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path().join("out");
    assert!(run(&dir, &["--frames", "at=10", "--size", "96x64"]).status.success());
    // The user's own files, beside and inside the directories skinswarm writes.
    let mine = [
        dir.join("notes.txt"),
        dir.join("snapshots/mine.csv"),
        dir.join("frames/sketch.png"),
        dir.join("metrics.csv.bak"),
    ];
    for p in &mine {
        std::fs::write(p, b"the user's").unwrap();
    }
    std::fs::create_dir(dir.join("analysis")).unwrap();
    std::fs::write(dir.join("analysis/metrics.csv"), b"the user's").unwrap();
    // A link where the run wrote summary.json is not a file skinswarm wrote: it is
    // neither followed nor replaced, and the run is refused, naming it.
    let target = tmp.path().join("precious.csv");
    std::fs::write(&target, b"precious").unwrap();
    std::fs::remove_file(dir.join("summary.json")).unwrap();
    std::os::unix::fs::symlink(&target, dir.join("summary.json")).unwrap();
    let o = run(&dir, &["--force", "--snapshots", "20"]);
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
    assert!(stderr(&o).contains("summary.json") && stderr(&o).contains("not a regular file"), "{}", stderr(&o));
    assert!(std::fs::symlink_metadata(dir.join("summary.json")).unwrap().file_type().is_symlink());
    std::fs::remove_file(dir.join("summary.json")).unwrap();

    let o = run(&dir, &["--force", "--snapshots", "20"]);
    assert!(o.status.success(), "{}", stderr(&o));
    for p in &mine {
        assert_eq!(std::fs::read(p).unwrap(), b"the user's", "{} was touched", p.display());
    }
    assert_eq!(std::fs::read(dir.join("analysis/metrics.csv")).unwrap(), b"the user's");
    assert_eq!(std::fs::read(&target).unwrap(), b"precious");
    // The earlier run's own files are gone: only the new run's snapshot and no frames.
    assert!(!dir.join("snapshots/step_000000.csv").exists() && !dir.join("snapshots/step_000010.csv").exists());
    assert!(dir.join("snapshots/step_000020.csv").exists());
    assert!(!dir.join("frames/frame_000010.png").exists());
    assert!(!std::fs::symlink_metadata(dir.join("summary.json")).unwrap().file_type().is_symlink());
}

#[test]
fn force_refuses_a_snapshots_link() {
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path().join("out");
    assert!(run(&dir, &[]).status.success());
    std::fs::remove_dir_all(dir.join("snapshots")).unwrap();
    let elsewhere = tmp.path().join("elsewhere");
    std::fs::create_dir(&elsewhere).unwrap();
    std::fs::write(elsewhere.join("step_000010.csv"), b"not skinswarm's").unwrap();
    std::os::unix::fs::symlink(&elsewhere, dir.join("snapshots")).unwrap();
    let o = run(&dir, &["--force"]);
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
    assert!(stderr(&o).contains("symbolic link"), "{}", stderr(&o));
    assert_eq!(std::fs::read(elsewhere.join("step_000010.csv")).unwrap(), b"not skinswarm's");
}

/// A run whose files may not grow beyond `limit` bytes (RLIMIT_FSIZE, with
/// SIGXFSZ ignored so a write past it fails with EFBIG, as on a full disk).
fn run_with_file_limit(out: &Path, limit: u64) -> Output {
    let mut cmd = bin();
    cmd.args(["run", "-q", "--backend", "cpu", "--snapshots", "0,300", "--out"]).arg(out).arg(scenario("barrier.toml"));
    // SAFETY: only async-signal-safe libc calls between fork and exec.
    unsafe {
        cmd.pre_exec(move || {
            libc::signal(libc::SIGXFSZ, libc::SIG_IGN);
            let lim = libc::rlimit { rlim_cur: limit, rlim_max: limit };
            if libc::setrlimit(libc::RLIMIT_FSIZE, &lim) != 0 {
                return Err(std::io::Error::last_os_error());
            }
            Ok(())
        });
    }
    cmd.output().unwrap()
}

#[test]
fn a_failed_write_names_the_first_file_and_leaves_no_partial_file() {
    let tmp = tempfile::tempdir().unwrap();
    let out = tmp.path().join("out");
    // 300 metrics rows are ~31 kB; run.json (~4 kB), the summary and a snapshot (~20 kB) fit in 24 kB.
    let o = run_with_file_limit(&out, 24_000);
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
    let err = stderr(&o);
    assert!(err.contains("metrics.csv.partial"), "the first failing file is not named: {err}");
    assert!(!err.contains("summary.json"), "{err}");
    assert_eq!(partials(&out), Vec::<PathBuf>::new());
    let m = manifest(&out);
    assert_eq!(m["status"], "failed");
    assert!(m["error"].as_str().unwrap().contains("metrics.csv.partial"), "{m}");
    // The metrics could not be completed, so there is none (never a short file).
    assert!(!out.join("metrics.csv").exists());
}

#[test]
fn a_panic_leaves_a_failed_manifest_and_complete_files() {
    let tmp = tempfile::tempdir().unwrap();
    let out = tmp.path().join("out");
    let o = bin()
        .env("SKINSWARM_FAULT", "panic@12")
        .args(["run", "-q", "--backend", "cpu", "--steps", "20", "--snapshots", "0,10,20", "--out"])
        .arg(&out)
        .arg(scenario("barrier.toml"))
        .output()
        .unwrap();
    assert_eq!(o.status.code(), Some(101), "{}", stderr(&o));
    assert!(stderr(&o).contains("internal error"), "{}", stderr(&o));
    let m = manifest(&out);
    assert_eq!(m["status"], "failed");
    assert!(m["error"].as_str().unwrap().contains("panic injected after step 12"), "{m}");
    assert_eq!(m["steps_completed"], 11);
    assert_eq!(partials(&out), Vec::<PathBuf>::new());
    // The rows of the steps before the panic are complete.
    let metrics = std::fs::read_to_string(out.join("metrics.csv")).unwrap();
    assert_eq!(metrics.lines().count(), 1 + 11);
    assert!(out.join("snapshots/step_000010.csv").exists() && !out.join("snapshots/step_000020.csv").exists());
}
