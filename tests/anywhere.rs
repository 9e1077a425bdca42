//! Commands that work from any directory: `bench` and `figures` use the
//! built-in copies of the shipped scenarios when no path is given; `validate`
//! and `run` on a sweep file point to `skinswarm sweep`.

use std::path::{Path, PathBuf};

mod common;
use common::bin;

fn shipped(name: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("scenarios").join(name)
}

#[test]
fn every_shipped_file_is_built_in_as_it_is_on_disk() {
    let mut on_disk: Vec<String> = std::fs::read_dir(shipped(""))
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .filter(|n| n.ends_with(".toml"))
        .collect();
    on_disk.sort();
    let built_in: Vec<String> = skinswarm::shipped::FILES.iter().map(|(n, _)| n.to_string()).collect();
    assert_eq!(built_in, on_disk, "scenarios/ and shipped::FILES list the same files");
    for (name, text) in skinswarm::shipped::FILES {
        assert_eq!(std::fs::read_to_string(shipped(name)).unwrap(), text, "{name}");
    }
    let sw = skinswarm::sweep::shipped::sweep("sweep_robustness.toml").unwrap();
    let from_disk = skinswarm::sweep::Sweep::load(&shipped("sweep_robustness.toml")).unwrap();
    assert_eq!((sw.sweep_hash, sw.base_hash, sw.points.len()), (from_disk.sweep_hash, from_disk.base_hash, 125));
    assert!(skinswarm::shipped::scenario("nope.toml", &[]).unwrap_err().to_string().contains("barrier.toml"));
}

#[test]
fn bench_runs_from_a_directory_without_scenarios() {
    let tmp = tempfile::tempdir().unwrap();
    let o = bin()
        .current_dir(tmp.path())
        .args(["bench", "--out", "b", "--backends", "cpu", "--sizes", "300", "--steps", "2"])
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(o.status.success(), "{err}");
    let out = String::from_utf8_lossy(&o.stdout);
    assert!(out.contains("sweep built-in:scenarios/sweep_robustness.toml (cpu ensemble of 125 members"), "{out}");
    let csv = std::fs::read_to_string(tmp.path().join("b/bench.csv")).unwrap();
    assert_eq!(csv.lines().count(), 2, "{csv}");
    let m: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(tmp.path().join("b/bench.json")).unwrap()).unwrap();
    assert_eq!(m["status"], "completed");
    assert_eq!(m["done"].as_array().unwrap().len(), 3, "one size, the sweep ensemble, the runs one at a time: {m}");
}

#[test]
fn validate_recognises_a_sweep_file() {
    let o = bin().arg("validate").arg(shipped("sweep_robustness.toml")).output().unwrap();
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(o.status.success(), "{err}");
    assert!(err.contains("a valid sweep file (125 runs of layering, 150 steps each)"), "{err}");
    assert!(err.contains("skinswarm sweep"), "{err}");
    // As a scenario (with overrides, or for `run`), it is refused with a pointer to `sweep`.
    for args in [vec!["validate", "--set", "dt=0.1"], vec!["run", "-q", "--backend", "cpu"]] {
        let o = bin().args(&args).arg(shipped("sweep_robustness.toml")).output().unwrap();
        let err = String::from_utf8_lossy(&o.stderr);
        assert_eq!(o.status.code(), Some(2), "{args:?}: {err}");
        assert!(err.contains("this is a sweep file") && err.contains("skinswarm sweep"), "{args:?}: {err}");
        assert!(!err.contains("unknown field"), "{err}");
    }
    // A broken sweep file is checked as a sweep.
    let tmp = tempfile::tempdir().unwrap();
    let p = tmp.path().join("s.toml");
    std::fs::write(&p, "scenario = \"x.toml\"\ndelta_d = []\nf_scale_factor = [1.0]\nseeds = [1]\n").unwrap();
    let o = bin().arg("validate").arg(&p).output().unwrap();
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(2), "{err}");
    assert!(err.contains("non-empty lists"), "{err}");
}
