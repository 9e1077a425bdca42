//! Checkpoint and resume: a run stopped at any step and continued from its
//! checkpoint writes the same files as the run never stopped: byte-identical
//! `metrics.csv` and snapshots on the CPU (every float of the state is kept as
//! its bits, and the CPU backend is deterministic), and the same within the
//! `verify` tolerances on the GPU. A checkpoint of another scenario, a step
//! count short of it, or a damaged file is refused with a message.

use skinswarm::checkpoint::Checkpoint;
use skinswarm::interrupt::{Interrupt, Signal};
use skinswarm::run::{BackendChoice, Engine, RunStatus};
use skinswarm::rundir::{resume_engine_to_dir, run_to_dir, RunOptions};
use skinswarm::Scenario;
use std::path::Path;
use std::process::Output;

mod common;
use common::{bin, run_files as files, scenario_path as scenario, stderr};

/// `metrics.csv` and every snapshot, by name.
fn cli(args: &[&str], out: &Path, sc: &str) -> Output {
    bin().args(["run", "-q"]).args(args).arg("--out").arg(out).arg(scenario(sc)).output().unwrap()
}

fn resume(args: &[&str], dir: &Path, sc: &str) -> Output {
    bin().args(["run", "-q"]).args(args).arg("--resume").arg(dir).arg(scenario(sc)).output().unwrap()
}

/// Each shipped scenario stopped after `stop` steps (its checkpoint is the
/// state a kill at that step leaves) and resumed equals the straight run.
#[test]
fn resumed_cpu_runs_are_byte_identical_to_straight_runs() {
    let tmp = tempfile::tempdir().unwrap();
    let all = [0u32, 60, 100, 150];
    let list = |upto: u32| {
        let s: Vec<String> = all.iter().filter(|&&x| x <= upto).map(|x| x.to_string()).collect();
        format!("--snapshots={}", s.join(","))
    };
    let snaps = &list(u32::MAX);
    // obstacles.toml (issue 22): its obstacles come from the checkpoint's embedded scenario.
    for (sc, stop) in [
        ("barrier.toml", 117),
        ("layering.toml", 40),
        ("threat_turn.toml", 201),
        ("traditional.toml", 1),
        ("obstacles.toml", 131),
    ] {
        let straight = tmp.path().join(format!("{sc}-straight"));
        let o = cli(&["--backend", "cpu", snaps], &straight, sc);
        assert!(o.status.success(), "{}", stderr(&o));
        let parts = tmp.path().join(format!("{sc}-parts"));
        let stop_s = stop.to_string();
        // The stopped run writes the snapshots up to its stop (the list is not part of the scenario's identity).
        let o = cli(&["--backend", "cpu", &list(stop), "--steps", &stop_s, "--checkpoint-every", "1000"], &parts, sc);
        assert!(o.status.success(), "{}", stderr(&o));
        let o = resume(&["--backend", "cpu", "--threads", "1", snaps], &parts, sc);
        assert!(o.status.success(), "{sc}: {}", stderr(&o));
        assert!(files(&straight) == files(&parts), "{sc}: resumed from step {stop} differs from the straight run");
        let m: serde_json::Value =
            serde_json::from_str(&std::fs::read_to_string(parts.join("run.json")).unwrap()).unwrap();
        assert_eq!(m["status"], "completed");
        assert_eq!(m["resumed_from"], stop);
        assert_eq!(m["steps_completed"], Scenario::load(&scenario(sc), &[]).unwrap().steps);
    }
}

/// A run renumbered every 7 steps (agents reordered by cell) and stopped
/// between two renumberings resumes exactly too: the checkpoint keeps the order.
#[test]
fn a_renumbered_run_resumes_exactly() {
    let tmp = tempfile::tempdir().unwrap();
    let args = ["--backend", "cpu", "--scale", "3000", "--set", "grid.reorder_every=7"];
    let straight = tmp.path().join("straight");
    let o = cli(&[&args[..], &["--steps", "90", "--snapshots=0,90"]].concat(), &straight, "barrier.toml");
    assert!(o.status.success(), "{}", stderr(&o));
    let parts = tmp.path().join("parts");
    let first = ["--steps", "45", "--snapshots=0", "--checkpoint-every", "1000"];
    let o = cli(&[&args[..], &first].concat(), &parts, "barrier.toml");
    assert!(o.status.success(), "{}", stderr(&o));
    let o = resume(&[&args[..], &["--steps", "90", "--snapshots=0,90"]].concat(), &parts, "barrier.toml");
    assert!(o.status.success(), "{}", stderr(&o));
    assert!(files(&straight) == files(&parts));
}

/// The interrupt path of the library: the run stops after its current step,
/// says `interrupted`, and leaves a checkpoint of that step that resumes to the
/// straight run's files.
#[test]
fn an_interrupted_run_leaves_a_checkpoint_that_resumes_exactly() {
    let tmp = tempfile::tempdir().unwrap();
    let mut sc = Scenario::load(&scenario("barrier.toml"), &[]).unwrap();
    sc.output.snapshots = vec![0, 150, 300];
    let opts = |dir: &Path, flag: Option<Interrupt>| RunOptions {
        scenario_file: scenario("barrier.toml"),
        out_dir: dir.to_path_buf(),
        backend: BackendChoice::Cpu,
        interrupt: flag,
        ..Default::default()
    };
    let straight = tmp.path().join("straight");
    assert_eq!(run_to_dir(&sc, &opts(&straight, None)).unwrap().0, RunStatus::Completed);
    // Set before the first step: the run stops after step 1.
    let parts = tmp.path().join("parts");
    let flag = Interrupt::new();
    flag.trigger(Signal::Int);
    let (status, summary) = run_to_dir(&sc, &opts(&parts, Some(flag))).unwrap();
    assert_eq!((status, summary.steps_completed), (RunStatus::Interrupted, 1));
    let ck = Checkpoint::<glam::Vec2>::read(&parts).unwrap();
    assert_eq!(ck.step, 1);
    let (engine, _) = Engine::new(&sc, BackendChoice::Cpu).unwrap();
    let (status, _) = resume_engine_to_dir(&sc, &opts(&parts, Some(Interrupt::new())), engine, None, ck).unwrap();
    assert_eq!(status, RunStatus::Completed);
    assert!(files(&straight) == files(&parts));
}

#[test]
fn a_checkpoint_round_trips_and_refuses_damage() {
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path().join("run");
    let o = cli(&["--backend", "cpu", "--steps", "30", "--checkpoint-every", "10"], &dir, "barrier.toml");
    assert!(o.status.success(), "{}", stderr(&o));
    let ck = Checkpoint::<glam::Vec2>::read(&dir).unwrap();
    assert_eq!((ck.step, ck.rows.len()), (30, 30));
    let bytes = ck.encode();
    assert_eq!(Checkpoint::<glam::Vec2>::decode(&bytes, &dir).unwrap(), ck);
    // Any one flipped byte, and any truncation, is refused (the checksum).
    for at in [9, bytes.len() / 2, bytes.len() - 1] {
        let mut b = bytes.clone();
        b[at] ^= 0x40;
        assert!(Checkpoint::<glam::Vec2>::decode(&b, &dir).is_err(), "a flipped byte at {at} was accepted");
    }
    for len in [0, 7, 20, bytes.len() - 9] {
        assert!(Checkpoint::<glam::Vec2>::decode(&bytes[..len], &dir).is_err(), "a file cut at {len} was accepted");
    }
    std::fs::write(dir.join("checkpoint.bin"), &bytes[..bytes.len() / 3]).unwrap();
    let o = resume(&["--backend", "cpu"], &dir, "barrier.toml");
    assert_eq!(o.status.code(), Some(2));
    assert!(stderr(&o).contains("checkpoint.bin") && stderr(&o).contains("truncated or damaged"), "{}", stderr(&o));
}

/// The format on disk is pinned by files. `checkpoint-v4.bin` (`run
/// scenarios/two_fronts.toml --backend cpu --steps 20 --checkpoint-every 10`: two
/// threat groups, so the groups' section too, and the snapshot written at step 0)
/// reads and writes back byte for byte: generating the checkpoint's agent arrays from
/// the buffer table kept the format. `checkpoint-v3.bin` (the same run before issue
/// 22's `sensed_since`) and `checkpoint-v2.bin` (main at 376402e, before the output
/// digests of version 3) are refused by their version numbers, naming the file,
/// never misread.
#[test]
fn a_checkpoint_of_the_format_on_disk_reads_and_writes_back_byte_for_byte() {
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/data/checkpoint-v4.bin");
    let bytes = std::fs::read(&path).unwrap();
    let ck = Checkpoint::<glam::Vec2>::decode(&bytes, &path).unwrap();
    let sc = Scenario::load(&scenario("two_fronts.toml"), &[]).unwrap();
    assert_eq!((ck.step, ck.rows.len(), ck.leaders.n_groups), (20, 20, 2));
    assert_eq!((ck.agents.n_defense, ck.agents.n_threat()), (sc.n_defense(), sc.n_threat()));
    assert!(ck.encode() == bytes, "the re-encoded checkpoint differs from the file");
    for v in [2, 3] {
        let old = Path::new(env!("CARGO_MANIFEST_DIR")).join(format!("tests/data/checkpoint-v{v}.bin"));
        let err = match Checkpoint::<glam::Vec2>::decode(&std::fs::read(&old).unwrap(), &old) {
            Ok(_) => panic!("a version {v} file was read as version 4"),
            Err(e) => e.to_string(),
        };
        assert!(err.contains(&format!("checkpoint-v{v}.bin")) && err.contains(&format!("format version {v}")), "{err}");
    }
}

#[test]
fn resume_refuses_another_scenario_or_fewer_steps() {
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path().join("run");
    let o = cli(&["--backend", "cpu", "--steps", "30", "--checkpoint-every", "10"], &dir, "barrier.toml");
    assert!(o.status.success(), "{}", stderr(&o));
    let before = std::fs::read(dir.join("metrics.csv")).unwrap();
    let o = resume(&["--backend", "cpu", "--set", "defense.v_max=8"], &dir, "barrier.toml");
    assert_eq!(o.status.code(), Some(2));
    assert!(stderr(&o).contains("another scenario") && stderr(&o).contains("v_max"), "{}", stderr(&o));
    let o = resume(&["--backend", "cpu", "--seed", "77"], &dir, "barrier.toml");
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
    let o = resume(&["--backend", "cpu", "--steps", "20"], &dir, "barrier.toml");
    assert_eq!(o.status.code(), Some(2));
    assert!(stderr(&o).contains("--steps 30 or more"), "{}", stderr(&o));
    let o = resume(&["--backend", "cpu"], &tmp.path().join("nowhere"), "barrier.toml");
    assert_eq!(o.status.code(), Some(2));
    assert!(stderr(&o).contains("checkpoint.bin"), "{}", stderr(&o));
    // Nothing was touched by the refusals.
    assert_eq!(std::fs::read(dir.join("metrics.csv")).unwrap(), before);
    // A finished run can be taken further.
    let o = resume(&["--backend", "cpu", "--steps", "45"], &dir, "barrier.toml");
    assert!(o.status.success(), "{}", stderr(&o));
    let straight = tmp.path().join("straight");
    assert!(cli(&["--backend", "cpu", "--steps", "45"], &straight, "barrier.toml").status.success());
    assert_eq!(std::fs::read(dir.join("metrics.csv")).unwrap(), std::fs::read(straight.join("metrics.csv")).unwrap());
}

/// On the GPU the resumed run agrees with the straight one within the
/// tolerance `verify` uses for positions (1e-5 of the buffer's scale): the
/// state is restored exactly, and only the adapter's own arithmetic can differ.
#[test]
fn resumed_gpu_runs_agree_with_straight_runs() {
    // An adapter is required in CI (lavapipe); elsewhere the helper says loudly that this is skipped.
    if common::context().is_none() {
        return;
    }
    let tmp = tempfile::tempdir().unwrap();
    let args = ["--backend", "gpu", "--snapshots=300"];
    let straight = tmp.path().join("straight");
    let o = cli(&args, &straight, "barrier.toml");
    assert!(o.status.success(), "{}", stderr(&o));
    let parts = tmp.path().join("parts");
    let o = cli(&["--backend", "gpu", "--steps", "150", "--checkpoint-every", "1000"], &parts, "barrier.toml");
    assert!(o.status.success(), "{}", stderr(&o));
    let o = resume(&args, &parts, "barrier.toml");
    assert!(o.status.success(), "{}", stderr(&o));
    let read = |d: &Path| -> Vec<Vec<f64>> {
        std::fs::read_to_string(d.join("snapshots/step_000300.csv"))
            .unwrap()
            .lines()
            .skip(1)
            .map(|l| l.split(',').skip(3).take(4).map(|x| x.parse().unwrap()).collect())
            .collect()
    };
    let (a, b) = (read(&straight), read(&parts));
    assert_eq!(a.len(), b.len());
    let scale = a.iter().flat_map(|r| r[..2].iter()).fold(0.0f64, |m, x| m.max(x.abs()));
    let worst =
        a.iter().zip(&b).flat_map(|(x, y)| x[..2].iter().zip(&y[..2]).map(|(p, q)| (p - q).abs())).fold(0.0, f64::max);
    assert!(worst <= 1e-5 * scale, "positions differ by {worst} (scale {scale})");
    let rows = |d: &Path| std::fs::read_to_string(d.join("metrics.csv")).unwrap().lines().count();
    assert_eq!(rows(&straight), rows(&parts));
}
