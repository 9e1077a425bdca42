//! Reproducibility: the same scenario and seed give byte-identical
//! `metrics.csv` and snapshots on the CPU backend, whatever the thread count.

use std::path::{Path, PathBuf};

use skinswarm::run::{BackendChoice, RunStatus};
use skinswarm::rundir::{run_to_dir, RunOptions};
use skinswarm::Scenario;

mod common;
use common::run_files as files;

/// The barrier scenario with 20x the agents (2520 defense + 2520 threat), so
/// that every per-agent pass really splits across threads (tasks hold at
/// least 1024 agents), for 60 steps, with snapshots.
fn big_scenario() -> Scenario {
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("scenarios/barrier.toml");
    let sets: Vec<String> =
        ["defense.counts=[240, 1040, 1240]", "threat.count=2520", "steps=60", "output.snapshots=[0, 30, 60]"]
            .iter()
            .map(|s| s.to_string())
            .collect();
    Scenario::load(&path, &sets).unwrap_or_else(|e| panic!("{e}"))
}

fn run_with_threads(sc: &Scenario, threads: usize, dir: &Path) {
    let pool = rayon::ThreadPoolBuilder::new().num_threads(threads).build().unwrap();
    let opts = RunOptions {
        scenario_file: PathBuf::from("barrier.toml"),
        out_dir: dir.to_path_buf(),
        backend: BackendChoice::Cpu,
        ..Default::default()
    };
    let (status, _) = pool.install(|| run_to_dir(sc, &opts)).unwrap_or_else(|e| panic!("{e}"));
    assert_eq!(status, RunStatus::Completed);
}

#[test]
fn identical_bytes_for_one_two_and_three_threads() {
    let sc = big_scenario();
    let tmp = tempfile::tempdir().unwrap();
    let mut results = Vec::new();
    for threads in [1, 2, 3] {
        let dir = tmp.path().join(format!("t{threads}"));
        run_with_threads(&sc, threads, &dir);
        results.push(files(&dir));
    }
    assert_eq!(results[0].len(), 4, "metrics.csv and three snapshots");
    assert_eq!(results[0][0].1.iter().filter(|&&b| b == b'\n').count(), 61, "header + 60 rows");
    for r in &results[1..] {
        assert_eq!(r.len(), results[0].len());
        for ((name_a, a), (name_b, b)) in results[0].iter().zip(r) {
            assert_eq!(name_a, name_b);
            assert!(a == b, "{name_a} differs between thread counts");
        }
    }
}

#[test]
fn different_seeds_differ() {
    let mut sc = big_scenario();
    sc.steps = 2;
    sc.output.snapshots = vec![2];
    let tmp = tempfile::tempdir().unwrap();
    run_with_threads(&sc, 2, &tmp.path().join("a"));
    sc.seed = 2;
    run_with_threads(&sc, 2, &tmp.path().join("b"));
    assert_ne!(files(&tmp.path().join("a"))[1].1, files(&tmp.path().join("b"))[1].1);
}

/// The pair forces' neighbour lists change no bit: the same run without lists
/// (`grid.skin = 0`, 1 thread), with a skin of 1.5 (2 threads: rebuilt about
/// every step) and of 6 (2 threads: rebuilt less often, longer lists), each
/// renumbered every 10 steps so that the lists are remapped, gives
/// byte-identical files.
#[test]
fn identical_bytes_with_and_without_neighbour_lists() {
    let mut sc = big_scenario();
    sc.grid.reorder_every = 10;
    let tmp = tempfile::tempdir().unwrap();
    let mut results = Vec::new();
    for (skin, threads) in [(0.0, 1), (1.5, 2), (6.0, 2)] {
        let mut s = sc.clone();
        s.grid.skin = skin;
        let dir = tmp.path().join(format!("skin{skin}"));
        run_with_threads(&s, threads, &dir);
        results.push(files(&dir));
    }
    for r in &results[1..] {
        assert_eq!(r.len(), results[0].len());
        for ((name_a, a), (name_b, b)) in results[0].iter().zip(r) {
            assert_eq!(name_a, name_b);
            assert!(a == b, "{name_a} differs with neighbour lists");
        }
    }
}
