//! `--force` removes only what skinswarm wrote (issue 19): the files that the
//! previous manifest in the directory lists, still holding the bytes it wrote;
//! never a file of the user's, whatever its name, never the command's own
//! input; and a command that would overwrite a file it did not write is
//! refused (exit 2, naming it), with or without a manifest there.

use std::path::{Path, PathBuf};
use std::process::Output;

mod common;
use common::{bin, scenario_path as scenario, stderr};

fn code(o: &Output) -> i32 {
    o.status.code().unwrap_or(-1)
}

const USER: &[u8] = b"the user's own bytes\n";

/// `run barrier.toml` on the CPU, 20 steps, snapshots 0, 10, 20, frames every 10, into `dir`.
fn run(dir: &Path, extra: &[&str]) -> Output {
    run_of(&scenario("barrier.toml"), dir, extra)
}

fn run_of(sc: &Path, dir: &Path, extra: &[&str]) -> Output {
    bin()
        .args(["run", "-q", "--backend", "cpu", "--steps", "20", "--snapshots", "0,10,20"])
        .args(["--frames", "every=10", "--size", "64x64", "--out"])
        .arg(dir)
        .args(extra)
        .arg(sc)
        .output()
        .unwrap()
}

fn files(dir: &Path) -> serde_json::Map<String, serde_json::Value> {
    let v: serde_json::Value = serde_json::from_slice(&std::fs::read(dir.join("run.json")).unwrap()).unwrap();
    v["files"].as_object().unwrap().clone()
}

/// Writes the user's files at `names` (creating their directories).
fn user_files(dir: &Path, names: &[&str]) {
    for n in names {
        let p = dir.join(n);
        std::fs::create_dir_all(p.parent().unwrap()).unwrap();
        std::fs::write(p, USER).unwrap();
    }
}

fn assert_user_files(dir: &Path, names: &[&str], ctx: &str) {
    for n in names {
        assert_eq!(std::fs::read(dir.join(n)).ok().as_deref(), Some(USER), "{ctx}: the user's {n} was not kept");
    }
}

/// The user's files that look like the run's (a frame and a snapshot of steps
/// the run does not reach, a figure-like name, notes) survive `run --force`;
/// the run's own files of the earlier run are removed (a snapshot the new run
/// does not write is gone) and its manifest lists exactly what it wrote.
#[test]
fn run_force_keeps_the_users_files_and_removes_its_own() {
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path().join("run");
    let o = run(&dir, &[]);
    assert!(o.status.success(), "{}", stderr(&o));
    let listed = files(&dir);
    for n in ["metrics.csv", "summary.json", "snapshots/step_000010.csv", "frames/frame_000020.png"] {
        let d = listed[n].as_str().unwrap_or_default();
        let want = skinswarm::ledger::digest(&std::fs::read(dir.join(n)).unwrap());
        assert_eq!(d, want, "run.json's digest of {n}");
    }
    let mine = ["frames/frame_000099.png", "snapshots/step_000999.csv", "fig99_x.png", "notes.txt"];
    user_files(&dir, &mine);
    // Again with fewer snapshots: the old step-10 snapshot is the tool's, and goes.
    let o = bin()
        .args(["run", "-q", "--backend", "cpu", "--steps", "20", "--snapshots", "0", "--force", "--out"])
        .arg(&dir)
        .arg(scenario("barrier.toml"))
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", stderr(&o));
    assert_user_files(&dir, &mine, "run --force");
    assert!(!dir.join("snapshots/step_000010.csv").exists(), "the earlier run's snapshot stayed");
    assert!(!dir.join("frames/frame_000010.png").exists(), "the earlier run's frame stayed");
    let listed = files(&dir);
    let names: Vec<&str> = listed.keys().map(String::as_str).collect();
    assert_eq!(names, ["metrics.csv", "snapshots/step_000000.csv", "summary.json"], "run.json's files");
}

/// A file of the run's name that the user changed since the run wrote it is
/// not the tool's any more: `--force` keeps it and refuses, naming it.
#[test]
fn run_force_refuses_to_overwrite_a_file_changed_since_it_was_written() {
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path().join("run");
    assert!(run(&dir, &[]).status.success());
    std::fs::write(dir.join("snapshots/step_000010.csv"), USER).unwrap();
    let before = std::fs::read(dir.join("run.json")).unwrap();
    let o = run(&dir, &["--force"]);
    let e = stderr(&o);
    assert_eq!(code(&o), 2, "{e}");
    assert!(e.contains("step_000010.csv") && e.contains("changed since skinswarm wrote it"), "{e}");
    assert_user_files(&dir, &["snapshots/step_000010.csv"], "changed snapshot");
    assert_eq!(std::fs::read(dir.join("run.json")).unwrap(), before, "a refused run touched run.json");
}

/// `run summary.json --out DIR --force`, the scenario being a file that the
/// previous run.json lists as the run's: the input is never removed nor
/// overwritten; the run is refused, naming it.
#[test]
fn run_force_never_removes_its_own_input() {
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path().join("run");
    assert!(run(&dir, &[]).status.success());
    let input = dir.join("summary.json");
    let toml = std::fs::read(scenario("barrier.toml")).unwrap();
    std::fs::write(&input, &toml).unwrap();
    // As a killed run's manifest would list it: about to be written (no digest), so removable but for being the input.
    let mut v: serde_json::Value = serde_json::from_slice(&std::fs::read(dir.join("run.json")).unwrap()).unwrap();
    v["files"]["summary.json"] = serde_json::Value::Null;
    std::fs::write(dir.join("run.json"), serde_json::to_vec(&v).unwrap()).unwrap();
    let o = run_of(&input, &dir, &["--force"]);
    let e = stderr(&o);
    assert_eq!(code(&o), 2, "{e}");
    assert!(e.contains("summary.json") && e.contains("input"), "{e}");
    assert_eq!(std::fs::read(&input).unwrap(), toml, "the scenario given was changed");
    // `--out .` from inside the directory, the same.
    let o = bin()
        .current_dir(&dir)
        .args(["run", "-q", "--backend", "cpu", "--steps", "5", "summary.json", "--out", ".", "--force"])
        .output()
        .unwrap();
    assert_eq!(code(&o), 2, "{}", stderr(&o));
    assert_eq!(std::fs::read(&input).unwrap(), toml, "the scenario given was changed");
}

/// A non-empty directory without a manifest: `--force` removes nothing, goes
/// ahead when nothing would be overwritten, and is refused (saying there is no
/// manifest) when an output's name is taken.
#[test]
fn force_without_a_manifest_removes_nothing() {
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path().join("run");
    user_files(&dir, &["notes.txt", "frames/frame_000099.png"]);
    let o = run(&dir, &["--force"]);
    assert!(o.status.success(), "{}", stderr(&o));
    assert_user_files(&dir, &["notes.txt", "frames/frame_000099.png"], "no manifest");
    let dir = tmp.path().join("taken");
    user_files(&dir, &["metrics.csv", "frames/frame_000010.png"]);
    let o = run(&dir, &["--force"]);
    let e = stderr(&o);
    assert_eq!(code(&o), 2, "{e}");
    assert!(e.contains("no run.json") && e.contains("removes nothing"), "{e}");
    assert!(e.contains("metrics.csv") || e.contains("frame_000010.png"), "{e}");
    assert_user_files(&dir, &["metrics.csv", "frames/frame_000010.png"], "taken");
    assert!(!dir.join("run.json").exists(), "a refused run wrote run.json");
}

/// A tiny copy of the four snapshot figures' scenarios (figures runs them in about a second).
fn figure_scenarios(tmp: &Path) -> PathBuf {
    let d = tmp.join("scenarios");
    std::fs::create_dir_all(&d).unwrap();
    for s in ["layering", "traditional", "barrier", "threat_turn"] {
        std::fs::copy(scenario(&format!("{s}.toml")), d.join(format!("{s}.toml"))).unwrap();
    }
    d
}

/// `figures --force` removes its own figures (and its runs theirs) but not a
/// user's `fig99_x.png` (the old name pattern `figN_*.png` did); a user's file
/// at a figure's name in a directory without figures.json is refused.
#[test]
fn figures_force_keeps_the_users_figure_like_files() {
    let tmp = tempfile::tempdir().unwrap();
    let scs = figure_scenarios(tmp.path());
    let out = tmp.path().join("figs");
    let figures = |extra: &[&str]| {
        bin()
            .args(["figures", "--backend", "cpu", "--size", "64x64", "--scenarios"])
            .arg(&scs)
            .arg("--out")
            .arg(&out)
            .args(extra)
            .output()
            .unwrap()
    };
    let o = figures(&[]);
    assert!(o.status.success(), "{}", stderr(&o));
    let mine = ["fig99_x.png", "barrier/frames/frame_000099.png", "notes.md"];
    user_files(&out, &mine);
    let o = figures(&["--force"]);
    assert!(o.status.success(), "{}", stderr(&o));
    assert_user_files(&out, &mine, "figures --force");
    // No figures.json: a user's fig2_layering.png is not the tool's.
    let out2 = tmp.path().join("figs2");
    user_files(&out2, &["fig2_layering.png"]);
    let o = bin()
        .args(["figures", "--backend", "cpu", "--size", "64x64", "--force", "--scenarios"])
        .arg(&scs)
        .arg("--out")
        .arg(&out2)
        .output()
        .unwrap();
    let e = stderr(&o);
    assert_eq!(code(&o), 2, "{e}");
    assert!(e.contains("fig2_layering.png") && e.contains("no figures.json"), "{e}");
    assert_user_files(&out2, &["fig2_layering.png"], "figures without a manifest");
}

/// `sweep`, `fit`, `bench` and `reproduce` with `--force` in a directory
/// whose files at their outputs' names are the user's (no manifest there):
/// refused before any run, naming the file, which keeps its bytes.
#[test]
fn other_commands_refuse_to_overwrite_the_users_files_with_force() {
    let tmp = tempfile::tempdir().unwrap();
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    let cases: Vec<(&str, Vec<String>, &str)> = vec![
        ("sweep", vec!["sweep".into(), "--backend".into(), "cpu".into(), "sweep_robustness".into()], "sweep.csv"),
        (
            "fit",
            vec![
                "fit".into(),
                "--backend".into(),
                "cpu".into(),
                root.join("scenarios/fit_paper.toml").display().to_string(),
            ],
            "fit.csv",
        ),
        (
            "bench",
            ["bench", "--backends", "cpu", "--sizes", "300", "--steps", "2", "--sweep", ""].map(String::from).to_vec(),
            "passes.csv",
        ),
        (
            "reproduce",
            vec![
                "reproduce".into(),
                "--seeds".into(),
                "1".into(),
                "--scenarios".into(),
                root.join("scenarios").display().to_string(),
                "--overlay".into(),
                "none".into(),
            ],
            "defaults/fig3_robustness.png",
        ),
    ];
    for (what, args, name) in cases {
        let dir = tmp.path().join(what);
        user_files(&dir, &[name]);
        let o = bin().args(&args).arg("--out").arg(&dir).arg("--force").output().unwrap();
        let e = stderr(&o);
        assert_eq!(code(&o), 2, "{what}: {e}");
        let file_name = Path::new(name).file_name().unwrap().to_str().unwrap();
        assert!(e.contains(file_name) && e.contains("removes nothing"), "{what}: {e}");
        assert_user_files(&dir, &[name], what);
    }
    // reproduce --report FILE outside --out: a report it did not write is never replaced.
    let report = tmp.path().join("mine.md");
    std::fs::write(&report, USER).unwrap();
    let o = bin()
        .args(["reproduce", "--seeds", "1", "--overlay", "none", "--force", "--scenarios"])
        .arg(root.join("scenarios"))
        .arg("--out")
        .arg(tmp.path().join("new"))
        .arg("--report")
        .arg(&report)
        .output()
        .unwrap();
    let e = stderr(&o);
    assert_eq!(code(&o), 2, "{e}");
    assert!(e.contains("mine.md") && e.contains("does not list it"), "{e}");
    assert_eq!(std::fs::read(&report).unwrap(), USER);
}

/// `bench --force` replaces its own files (listed in bench.json) and keeps a
/// user's file beside them.
#[test]
fn bench_force_replaces_only_its_own_files() {
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path().join("bench");
    let bench = || {
        bin()
            .args(["bench", "--backends", "cpu", "--sizes", "300", "--steps", "2", "--sweep", "", "--force", "--out"])
            .arg(&dir)
            .output()
            .unwrap()
    };
    let o = bench();
    assert!(o.status.success(), "{}", stderr(&o));
    user_files(&dir, &["notes.txt", "bench-old.csv"]);
    let o = bench();
    assert!(o.status.success(), "{}", stderr(&o));
    assert_user_files(&dir, &["notes.txt", "bench-old.csv"], "bench --force");
    let v: serde_json::Value = serde_json::from_slice(&std::fs::read(dir.join("bench.json")).unwrap()).unwrap();
    let names: Vec<&String> = v["files"].as_object().unwrap().keys().collect();
    assert_eq!(names, ["bench.csv", "passes.csv"]);
}

/// The ledger's rules, in process: a listed file is removed only while it
/// holds the bytes written; a listed name outside the directory (`../x`) or a
/// symbolic link is never followed or removed.
#[test]
fn claim_removes_only_listed_unchanged_regular_files() {
    use skinswarm::outdir::{claim, Plan};
    let tmp = tempfile::tempdir().unwrap();
    let dir = std::fs::canonicalize(tmp.path()).unwrap().join("d");
    std::fs::create_dir(&dir).unwrap();
    std::fs::write(tmp.path().join("outside.txt"), USER).unwrap();
    std::fs::write(dir.join("a.csv"), b"a").unwrap();
    std::fs::write(dir.join("b.csv"), b"b").unwrap();
    std::os::unix::fs::symlink(tmp.path().join("outside.txt"), dir.join("link.csv")).unwrap();
    let d = skinswarm::ledger::digest;
    let manifest = serde_json::json!({"files": {
        "a.csv": d(b"a"), "b.csv": d(b"not b"), "link.csv": null, "../outside.txt": null,
    }});
    std::fs::write(dir.join("m.json"), manifest.to_string()).unwrap();
    let plan = Plan::new("m.json", ["a.csv"], &[]);
    let removed = claim(&dir, true, &plan).unwrap();
    assert_eq!(removed, vec![dir.join("a.csv")]);
    assert!(dir.join("b.csv").exists() && dir.join("link.csv").exists());
    assert_eq!(std::fs::read(tmp.path().join("outside.txt")).unwrap(), USER);
    // b.csv changed since written: refused when it would be overwritten.
    let plan = Plan::new("m.json", ["b.csv"], &[]);
    let e = claim(&dir, true, &plan).unwrap_err().to_string();
    assert!(e.contains("b.csv") && e.contains("changed"), "{e}");
}
