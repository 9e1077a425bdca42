//! Resume checks its outputs (issue 19): every snapshot and frame that the
//! checkpoint lists as written must be there with the bytes written (their
//! digests are in checkpoint.bin). One of the checkpoint's own step, missing
//! or garbled, is written again from the checkpoint's state (on the CPU,
//! byte-identical to the straight run's); one of an earlier step refuses the
//! resume (exit 2, naming it) before anything is written. metrics.csv is
//! rebuilt from the checkpoint's rows, so it always holds `steps_completed` rows.

use std::path::Path;
use std::process::Output;

mod common;
use common::{bin, scenario_path as scenario, stderr};

const ARGS: [&str; 12] = [
    "run",
    "-q",
    "--backend",
    "cpu",
    "--steps",
    "30",
    "--snapshots",
    "0,10,20,30",
    "--frames",
    "every=10",
    "--size",
    "96x64",
];

fn code(o: &Output) -> i32 {
    o.status.code().unwrap_or(-1)
}

/// The straight run of barrier.toml (30 steps), into `dir`.
fn straight(dir: &Path) {
    let o = bin().args(ARGS).arg("--out").arg(dir).arg(scenario("barrier.toml")).output().unwrap();
    assert!(o.status.success(), "{}", stderr(&o));
}

/// The same run stopped after step 25 (an injected panic), its checkpoint at step 20.
fn stopped(dir: &Path) {
    let o = bin()
        .args(ARGS)
        .args(["--checkpoint-every", "20", "--out"])
        .arg(dir)
        .arg(scenario("barrier.toml"))
        .env("SKINSWARM_FAULT", "panic@25")
        .output()
        .unwrap();
    assert_eq!(code(&o), 101, "{}", stderr(&o));
}

fn resume(dir: &Path) -> Output {
    bin()
        .args(["run", "-q", "--backend", "cpu", "--frames", "every=10", "--size", "96x64", "--resume"])
        .arg(dir)
        .output()
        .unwrap()
}

/// The files a straight run and a resumed one must hold alike.
const COMPARED: [&str; 9] = [
    "metrics.csv",
    "snapshots/step_000000.csv",
    "snapshots/step_000010.csv",
    "snapshots/step_000020.csv",
    "snapshots/step_000030.csv",
    "frames/frame_000000.png",
    "frames/frame_000010.png",
    "frames/frame_000020.png",
    "frames/frame_000030.png",
];

fn assert_same(a: &Path, b: &Path, ctx: &str) {
    for f in COMPARED {
        assert_eq!(std::fs::read(a.join(f)).ok(), std::fs::read(b.join(f)).ok(), "{ctx}: {f} differs");
    }
}

fn manifest(dir: &Path) -> serde_json::Value {
    serde_json::from_slice(&std::fs::read(dir.join("run.json")).unwrap()).unwrap()
}

/// A snapshot or frame of a step before the checkpoint's, deleted or garbled,
/// refuses the resume naming it; nothing is written (run.json and metrics.csv
/// keep their bytes).
#[test]
fn a_missing_or_garbled_earlier_output_refuses_the_resume() {
    let tmp = tempfile::tempdir().unwrap();
    type Harm = fn(&Path);
    let cases: [(&str, Harm, &str); 4] = [
        ("snapshots/step_000010.csv", |p| std::fs::remove_file(p).unwrap(), "missing"),
        (
            "snapshots/step_000010.csv",
            |p| {
                let t = std::fs::read_to_string(p).unwrap();
                std::fs::write(p, t.replacen(',', ";", 1)).unwrap();
            },
            "not the ones the run wrote",
        ),
        ("snapshots/step_000000.csv", |p| std::fs::write(p, b"").unwrap(), "not the ones the run wrote"),
        ("frames/frame_000010.png", |p| std::fs::remove_file(p).unwrap(), "missing"),
    ];
    for (k, (file, harm, says)) in cases.into_iter().enumerate() {
        let dir = tmp.path().join(format!("case{k}"));
        stopped(&dir);
        harm(&dir.join(file));
        let (m, metrics) = (std::fs::read(dir.join("run.json")).unwrap(), std::fs::read(dir.join("metrics.csv")));
        let o = resume(&dir);
        let e = stderr(&o);
        assert_eq!(code(&o), 2, "{file}: {e}");
        assert!(e.contains(file) && e.contains(says) && e.contains("--force"), "{file}: {e}");
        assert_eq!(std::fs::read(dir.join("run.json")).unwrap(), m, "{file}: run.json changed");
        assert_eq!(std::fs::read(dir.join("metrics.csv")).ok(), metrics.ok(), "{file}: metrics.csv changed");
    }
}

/// The snapshot and frame of the checkpoint's step, deleted or garbled, are
/// written again; metrics.csv deleted or garbled is rebuilt: the resumed run's
/// files are byte-identical to the straight run's, and run.json lists each with
/// its digest, `steps_completed` being the rows of metrics.csv.
#[test]
fn outputs_of_the_checkpoints_step_and_metrics_are_rebuilt() {
    let tmp = tempfile::tempdir().unwrap();
    let want = tmp.path().join("straight");
    straight(&want);
    type Harm = fn(&Path);
    let cases: [(&[&str], Harm); 3] = [
        (&["snapshots/step_000020.csv", "frames/frame_000020.png"], |p| std::fs::remove_file(p).unwrap()),
        (&["snapshots/step_000020.csv", "frames/frame_000020.png"], |p| std::fs::write(p, b"garbled").unwrap()),
        (&["metrics.csv"], |p| std::fs::write(p, b"step,lqi\n1,0.5\n").unwrap()),
    ];
    for (k, (files, harm)) in cases.into_iter().enumerate() {
        let dir = tmp.path().join(format!("case{k}"));
        stopped(&dir);
        for f in files {
            harm(&dir.join(f));
        }
        let o = resume(&dir);
        assert!(o.status.success(), "{files:?}: {}", stderr(&o));
        assert_same(&want, &dir, &format!("{files:?}"));
        let m = manifest(&dir);
        assert_eq!(m["status"], "completed");
        let rows = std::fs::read_to_string(dir.join("metrics.csv")).unwrap().lines().count() - 1;
        assert_eq!(m["steps_completed"], rows as u64, "{files:?}");
        for f in COMPARED {
            let d = skinswarm::ledger::digest(&std::fs::read(dir.join(f)).unwrap());
            assert_eq!(m["files"][f], d.as_str(), "{files:?}: run.json's digest of {f}");
        }
    }
}
