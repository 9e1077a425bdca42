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
}

/// A checkpoint of barrier.toml after 20 steps, in `dir`.
fn checkpointed(dir: &Path) {
    let o = bin()
        .args(["run", "-q", "--backend", "cpu", "--steps", "20", "--checkpoint-every", "10"])
        .arg("--out")
        .arg(dir)
        .arg(scenario("barrier.toml"))
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", stderr(&o));
}

/// Each forged field, written with a valid checksum (the file re-encoded),
/// is refused by `run --resume` with exit 2 and a message naming the field,
/// before anything runs (run.json stays `completed`, metrics.csv unchanged).
#[test]
fn forged_checkpoints_with_valid_checksums_are_refused_before_running() {
    use skinswarm::checkpoint::Checkpoint;
    type Forge = fn(&mut Checkpoint);
    let cases: &[(&str, Forge, &str)] = &[
        ("class 99", |c| c.agents.class[3] = 99, "class 99"),
        ("threat with a defense class", |c| *c.agents.class.last_mut().unwrap() = 0, "class 0"),
        ("duplicate id", |c| c.agents.orig_id[1] = c.agents.orig_id[0], "twice"),
        ("id out of range", |c| c.agents.orig_id[0] = 100_000, "original id 100000"),
        ("NaN position", |c| c.agents.pos[5].x = f32::NAN, "non-finite position"),
        ("NaN metric row", |c| c.rows[4].lqi = f32::NAN, "non-finite lqi"),
        ("infinite tdt", |c| c.rows[0].tdt = f32::INFINITY, "non-finite tdt"),
        ("NaN wall time", |c| c.wall_time_s = f64::NAN, "wall time"),
        ("negative wall time", |c| c.wall_time_s = -1.0, "wall time"),
        ("rows out of order", |c| c.rows.swap(2, 3), "metrics row 3"),
        ("alert flag 7", |c| c.agents.alert[0] = 7, "alert flag 7"),
        ("barrier front 9", |c| c.agents.barrier[0] = 9, "barrier front 9"),
        ("snapshot after the step", |c| c.snapshots_written = vec![0, 500], "snapshots"),
        ("NaN leader", |c| c.leaders.q_d.y = f32::NAN, "leader"),
        (
            "one agent fewer",
            |c| {
                let a = &mut c.agents;
                let n = a.len() - 1;
                let last = a.orig_id.iter().position(|&i| i as usize == n).unwrap();
                for v in [&mut a.class, &mut a.alert, &mut a.barrier, &mut a.orig_id, &mut a.sensed_since] {
                    v.remove(last);
                }
                a.pos.remove(last);
                a.vel.remove(last);
            },
            "threat agents",
        ),
        ("waypoint past the last", |c| c.leaders.threat[0].next_waypoint = 99, "waypoint 99"),
    ];
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path().join("run");
    checkpointed(&dir);
    let good = std::fs::read(dir.join("checkpoint.bin")).unwrap();
    let manifest = std::fs::read(dir.join("run.json")).unwrap();
    let metrics = std::fs::read(dir.join("metrics.csv")).unwrap();
    for (what, forge, says) in cases {
        let mut ck = Checkpoint::<glam::Vec2>::decode(&good, Path::new("checkpoint.bin")).unwrap();
        forge(&mut ck);
        std::fs::write(dir.join("checkpoint.bin"), ck.encode()).unwrap();
        let o = bin()
            .args(["run", "-q", "--backend", "cpu", "--steps", "30", "--resume"])
            .arg(&dir)
            .arg(scenario("barrier.toml"))
            .output()
            .unwrap();
        let e = stderr(&o);
        assert_eq!(code(&o), 2, "{what}: {e}");
        assert!(e.contains("checkpoint.bin") && e.contains(says), "{what}: {e}");
        assert_eq!(std::fs::read(dir.join("run.json")).unwrap(), manifest, "{what}: run.json changed");
        assert_eq!(std::fs::read(dir.join("metrics.csv")).unwrap(), metrics, "{what}: metrics.csv changed");
        assert!(!dir.join("metrics.csv.partial").exists(), "{what}");
    }
}

fn manifest(dir: &Path) -> serde_json::Value {
    serde_json::from_str(&std::fs::read_to_string(dir.join("run.json")).unwrap()).unwrap()
}

/// Every `.partial` file directly in `dir` or one level down.
fn partials(dir: &Path) -> Vec<PathBuf> {
    let mut out = Vec::new();
    for e in std::fs::read_dir(dir).unwrap().flatten() {
        let p = e.path();
        if p.is_dir() {
            out.extend(std::fs::read_dir(&p).unwrap().flatten().map(|e| e.path()));
        } else {
            out.push(p);
        }
    }
    out.retain(|p| p.to_string_lossy().ends_with(".partial"));
    out
}

/// `run` of barrier.toml on the CPU into `dir`, with extra arguments (and environment).
fn run_in(dir: &Path, args: &[&str], env: &[(&str, &str)]) -> Output {
    let mut c = bin();
    c.args(["run", "-q", "--backend", "cpu"]).args(args).arg("--out").arg(dir).arg(scenario("barrier.toml"));
    for (k, v) in env {
        c.env(k, v);
    }
    c.output().unwrap()
}

fn resume_in(dir: &Path, args: &[&str], env: &[(&str, &str)]) -> Output {
    let mut c = bin();
    c.args(["run", "-q", "--backend", "cpu"]).args(args).arg("--resume").arg(dir).arg(scenario("barrier.toml"));
    for (k, v) in env {
        c.env(k, v);
    }
    c.output().unwrap()
}

/// A run that fails before its first step (`frames` or `snapshots` is a
/// user's file) says `failed` with the error and leaves no `.partial` file; a
/// resume that fails so leaves the `completed` manifest it found.
#[test]
fn early_failures_leave_a_failed_manifest_or_the_previous_one() {
    let tmp = tempfile::tempdir().unwrap();
    for (blocker, args) in [("frames", &["--frames", "every=5"][..]), ("snapshots", &["--snapshots", "0,10"][..])] {
        let dir = tmp.path().join(format!("fresh-{blocker}"));
        std::fs::create_dir(&dir).unwrap();
        std::fs::write(dir.join(blocker), "the user's file").unwrap();
        let o = run_in(&dir, &[&["--steps", "10", "--force"][..], args].concat(), &[]);
        assert_eq!(code(&o), 2, "{}", stderr(&o));
        assert!(stderr(&o).contains(blocker), "{}", stderr(&o));
        let m = manifest(&dir);
        assert_eq!(m["status"], "failed", "{m}");
        assert!(m["error"].as_str().unwrap().contains(blocker), "{m}");
        assert_eq!(partials(&dir), Vec::<PathBuf>::new());
        assert_eq!(std::fs::read_to_string(dir.join(blocker)).unwrap(), "the user's file");
    }
    // Resume into a completed run whose `frames` became a file.
    let dir = tmp.path().join("resumed");
    let o = run_in(&dir, &["--steps", "10", "--checkpoint-every", "5"], &[]);
    assert!(o.status.success(), "{}", stderr(&o));
    std::fs::write(dir.join("frames"), "the user's file").unwrap();
    let before = std::fs::read(dir.join("run.json")).unwrap();
    let o = resume_in(&dir, &["--steps", "20", "--frames", "every=5"], &[]);
    assert_eq!(code(&o), 2, "{}", stderr(&o));
    assert_eq!(std::fs::read(dir.join("run.json")).unwrap(), before, "the completed manifest was replaced");
    assert_eq!(partials(&dir), Vec::<PathBuf>::new());
}

/// On a full disk (the `SKINSWARM_FAULT=enospc:NAME` seam: writes of that
/// file fail with ENOSPC) run.json is never left empty: the previous one
/// stays whole; a resumed run whose snapshot and metrics cannot be written
/// names both, and its manifest's `steps_completed` is the rows metrics.csv holds.
#[test]
fn a_full_disk_never_leaves_an_empty_manifest_or_a_wrong_step_count() {
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path().join("run");
    let o = run_in(&dir, &["--steps", "20", "--checkpoint-every", "10"], &[]);
    assert!(o.status.success(), "{}", stderr(&o));
    let before = std::fs::read(dir.join("run.json")).unwrap();
    let o = resume_in(&dir, &["--steps", "30"], &[("SKINSWARM_FAULT", "enospc:run.json")]);
    assert_eq!(code(&o), 2, "{}", stderr(&o));
    assert!(stderr(&o).contains("run.json") && stderr(&o).contains("No space left"), "{}", stderr(&o));
    assert_eq!(std::fs::read(dir.join("run.json")).unwrap(), before, "run.json is not the previous one, whole");
    assert_eq!(partials(&dir), Vec::<PathBuf>::new());
    // A fresh run that cannot write run.json leaves none (not a 0-byte file).
    let fresh = tmp.path().join("fresh");
    let o = run_in(&fresh, &["--steps", "5"], &[("SKINSWARM_FAULT", "enospc:run.json")]);
    assert_eq!(code(&o), 2, "{}", stderr(&o));
    assert!(!fresh.join("run.json").exists());
    // The resumed run's snapshot at 25 and its metrics.csv both fail.
    let o = resume_in(
        &dir,
        &["--steps", "30", "--snapshots", "25"],
        &[("SKINSWARM_FAULT", "enospc:snapshots,metrics.csv")],
    );
    assert_eq!(code(&o), 2, "{}", stderr(&o));
    let e = stderr(&o);
    assert!(e.contains("step_000025.csv") && e.contains("metrics.csv"), "{e}");
    let m = manifest(&dir);
    assert_eq!(m["status"], "failed");
    let rows = std::fs::read_to_string(dir.join("metrics.csv")).unwrap().lines().count() - 1;
    assert_eq!(m["steps_completed"], rows as u64, "{m}");
    assert_eq!(rows, 20, "the metrics.csv of the run resumed from stays");
    assert_eq!(partials(&dir), Vec::<PathBuf>::new());
}

/// Two runs into one `--out`: the second is refused (exit 2) naming the
/// first's pid, and writes nothing; once the first is killed (SIGKILL: the
/// kernel releases the lock) the directory can be used again.
#[test]
fn a_second_run_into_a_locked_directory_is_refused_naming_the_first() {
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path().join("run");
    let mut first = bin()
        .args(["run", "-q", "--backend", "cpu", "--steps", "1000000", "--out"])
        .arg(&dir)
        .arg(scenario("barrier.toml"))
        .stderr(std::process::Stdio::null())
        .spawn()
        .unwrap();
    // Wait (without a time limit on the outcome) until the first holds the lock and has started.
    while !(dir.join(".skinswarm.lock").exists() && dir.join("run.json").exists()) {
        assert!(first.try_wait().unwrap().is_none(), "the first run ended early");
        std::thread::sleep(std::time::Duration::from_millis(20));
    }
    let before = std::fs::read(dir.join("run.json")).unwrap();
    for args in [&["--force"][..], &[][..]] {
        let o = run_in(&dir, &[&["--steps", "5"][..], args].concat(), &[]);
        let e = stderr(&o);
        assert_eq!(code(&o), 2, "{e}");
        assert!(e.contains(&format!("pid {}", first.id())) && e.contains("in use"), "{e}");
    }
    let o = resume_in(&dir, &["--steps", "5"], &[]);
    assert_eq!(code(&o), 2, "{}", stderr(&o));
    assert!(stderr(&o).contains(&format!("pid {}", first.id())), "{}", stderr(&o));
    assert_eq!(std::fs::read(dir.join("run.json")).unwrap(), before, "the refused run wrote run.json");
    first.kill().unwrap();
    first.wait().unwrap();
    let o = run_in(&dir, &["--steps", "5", "--force"], &[]);
    assert!(o.status.success(), "{}", stderr(&o));
    assert_eq!(manifest(&dir)["status"], "completed");
    assert!(!dir.join(".skinswarm.lock").exists(), "the lock file stays after the run");
}

/// Without `--force`, nothing is overwritten: `bench` refuses a directory
/// holding a bench.csv or passes.csv, `sweep-merge` an existing sweep.csv,
/// `reproduce` a non-empty `--out` or an existing `--report`; each file keeps
/// its bytes. With `--force`, bench does not replace them either (they are the user's).
#[test]
fn nothing_is_overwritten_without_force() {
    let tmp = tempfile::tempdir().unwrap();
    let keep = b"the user's file";
    // bench
    for name in ["bench.csv", "passes.csv"] {
        let dir = tmp.path().join(format!("bench-{name}"));
        std::fs::create_dir(&dir).unwrap();
        std::fs::write(dir.join(name), keep).unwrap();
        let bench = |force: bool| {
            bin()
                .args(["bench", "--backends", "cpu", "--sizes", "300", "--steps", "2", "--sweep", "", "--out"])
                .arg(&dir)
                .args(if force { &["--force"][..] } else { &[][..] })
                .output()
                .unwrap()
        };
        let o = bench(false);
        assert_eq!(code(&o), 2, "{}", stderr(&o));
        assert!(stderr(&o).contains("not empty") && stderr(&o).contains("--force"), "{}", stderr(&o));
        assert_eq!(std::fs::read(dir.join(name)).unwrap(), keep);
        // The user's file, not bench's (no bench.json lists it): --force does not replace it either
        // (tests/force_owned.rs: bench --force replaces its own files).
        let o = bench(true);
        assert_eq!(code(&o), 2, "{}", stderr(&o));
        assert!(stderr(&o).contains(name) && stderr(&o).contains("removes nothing"), "{}", stderr(&o));
        assert_eq!(std::fs::read(dir.join(name)).unwrap(), keep);
    }
    // sweep-merge
    let dir = tmp.path().join("merge");
    std::fs::create_dir(&dir).unwrap();
    std::fs::write(dir.join("sweep.csv"), keep).unwrap();
    let o = bin().arg("sweep-merge").arg(&dir).output().unwrap();
    assert_eq!(code(&o), 2, "{}", stderr(&o));
    assert!(stderr(&o).contains("sweep.csv") && stderr(&o).contains("--force"), "{}", stderr(&o));
    assert_eq!(std::fs::read(dir.join("sweep.csv")).unwrap(), keep);
    // reproduce: refused before any run, so these cases take no time.
    let out = tmp.path().join("repro");
    std::fs::create_dir(&out).unwrap();
    std::fs::write(out.join("mine.md"), keep).unwrap();
    let o = bin().args(["reproduce", "--seeds", "1", "--out"]).arg(&out).output().unwrap();
    assert_eq!(code(&o), 2, "{}", stderr(&o));
    assert!(stderr(&o).contains("not empty"), "{}", stderr(&o));
    let report = tmp.path().join("mine.md");
    std::fs::write(&report, keep).unwrap();
    let o = bin()
        .args(["reproduce", "--seeds", "1", "--out"])
        .arg(tmp.path().join("new"))
        .arg("--report")
        .arg(&report)
        .output()
        .unwrap();
    assert_eq!(code(&o), 2, "{}", stderr(&o));
    assert!(stderr(&o).contains("mine.md") && stderr(&o).contains("exists"), "{}", stderr(&o));
    assert_eq!(std::fs::read(&report).unwrap(), keep);
    assert_eq!(std::fs::read(out.join("mine.md")).unwrap(), keep);
}

/// Malformed input: a sweep axis listing a value twice is refused naming the
/// key and both positions (it would run and count the point twice), and so is
/// a scenario key written by two fit parameters.
#[test]
fn duplicate_sweep_values_and_fit_keys_are_refused() {
    let tmp = tempfile::tempdir().unwrap();
    let layering = scenario("layering.toml");
    let base = format!("scenario = \"{}\"\noverrides = [\"steps=5\"]\n", layering.display());
    for (axes, key) in [
        ("delta_d = [0, 1, 0]\nf_scale_factor = [1.0]\nseeds = [1]\n", "delta_d[2]"),
        ("delta_d = [0]\nf_scale_factor = [1.0, 1.0]\nseeds = [1]\n", "f_scale_factor[1]"),
        ("delta_d = [0]\nf_scale_factor = [1.0]\nseeds = [1, 2, 1]\n", "seeds[2]"),
    ] {
        let p = tmp.path().join("sweep.toml");
        std::fs::write(&p, format!("{base}{axes}")).unwrap();
        let o = bin().args(["sweep", "--backend", "cpu", "--out"]).arg(tmp.path().join("s")).arg(&p).output().unwrap();
        assert_eq!(code(&o), 2, "{}", stderr(&o));
        assert!(stderr(&o).contains(key) && stderr(&o).contains("repeats"), "{key}: {}", stderr(&o));
    }
    let fit = format!(
        "budget = {{ evaluations = 2 }}\n\
         [[parameter]]\nkeys = [\"defense.v_max\"]\nmin = 2.0\nmax = 10.0\n\
         [[parameter]]\nkeys = [\"skin.f_scale\", \"defense.v_max\"]\nmin = 2.0\nmax = 10.0\n\
         [[experiment]]\nname = \"layer\"\nscenario = \"{}\"\nseeds = [1]\noverrides = [\"steps=5\"]\n\
         [[target]]\nname = \"ct\"\nof = {{ experiment = \"layer\", statistic = \"ct\" }}\nvalue = 20.0\n",
        layering.display()
    );
    let p = tmp.path().join("fit.toml");
    std::fs::write(&p, fit).unwrap();
    let o = bin().args(["fit", "-q", "--out"]).arg(tmp.path().join("f")).arg(&p).output().unwrap();
    assert_eq!(code(&o), 2, "{}", stderr(&o));
    let e = stderr(&o);
    assert!(e.contains("parameter[1].keys[1]") && e.contains("parameter[0]"), "{e}");
}
