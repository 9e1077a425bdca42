//! The `skinswarm` command line: output files and their columns, refusal to
//! overwrite, rejection of bad scenario files with messages that name the
//! file, the key and the allowed range, and Ctrl-C leaving complete files.

use std::path::{Path, PathBuf};
use std::process::Command;

mod common;
use common::{bin, scenario_path as scenario, stderr};

fn write(dir: &Path, name: &str, text: &str) -> PathBuf {
    let p = dir.join(name);
    std::fs::write(&p, text).unwrap();
    p
}

/// Runs `validate` on a scenario text and returns (exit success, stderr).
fn validate_text(text: &str) -> (bool, String) {
    let tmp = tempfile::tempdir().unwrap();
    let p = write(tmp.path(), "bad.toml", text);
    let o = bin().arg("validate").arg(&p).output().unwrap();
    (o.status.success(), stderr(&o))
}

const REQUIRED_COLUMNS: [&str; 18] = [
    "step",
    "lqi",
    "psi",
    "psi_radial",
    "psi_angular",
    "rho_perception",
    "n_perceived",
    "kappa",
    "i_threat",
    "sigma_repel",
    "beta_barrier",
    "sigma_strength",
    "n_barrier",
    "dsr",
    "caip",
    "drur",
    "tdt",
    "core_intrusion",
];

#[test]
fn run_writes_metrics_summary_manifest_and_snapshots() {
    let tmp = tempfile::tempdir().unwrap();
    let out = tmp.path().join("out");
    let o = bin()
        .args(["run", "-q", "--backend", "cpu", "--steps", "40", "--seed", "9", "--snapshots", "0,20,40", "--out"])
        .arg(&out)
        .arg(scenario("barrier.toml"))
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", stderr(&o));

    let metrics = std::fs::read_to_string(out.join("metrics.csv")).unwrap();
    let mut lines = metrics.lines();
    let header: Vec<&str> = lines.next().unwrap().split(',').collect();
    for c in REQUIRED_COLUMNS {
        assert!(header.contains(&c), "metrics.csv lacks column {c}");
    }
    let rows: Vec<&str> = lines.collect();
    assert_eq!(rows.len(), 40);
    assert!(rows.iter().all(|r| r.split(',').count() == header.len()));
    assert!(rows[0].starts_with("1,") && rows[39].starts_with("40,"));

    let summary: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("summary.json")).unwrap()).unwrap();
    for k in ["final", "ct", "mean_radius_by_class", "max_rho_perception", "wall_time_s"] {
        assert!(summary.get(k).is_some(), "summary.json lacks {k}");
    }
    assert_eq!(summary["mean_radius_by_class"].as_array().unwrap().len(), 3);
    for c in REQUIRED_COLUMNS {
        assert!(summary["final"].get(c).is_some(), "summary.json final lacks {c}");
    }

    let run: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(out.join("run.json")).unwrap()).unwrap();
    assert_eq!(run["status"], "completed");
    assert_eq!(run["seed"], 9);
    assert_eq!(run["scenario"]["seed"], 9);
    assert_eq!(run["scenario"]["steps"], 40);
    assert_eq!(run["steps_completed"], 40);
    assert_eq!(run["backend"], "cpu");
    for k in ["crate_version", "git_commit", "threads", "start_time", "end_time"] {
        assert!(!run[k].is_null(), "run.json lacks {k}");
    }

    for step in [0, 20, 40] {
        let snap = std::fs::read_to_string(out.join(format!("snapshots/step_{step:06}.csv"))).unwrap();
        let mut l = snap.lines();
        assert_eq!(l.next().unwrap(), "id,group,class,x,y,vx,vy,alerted,barrier");
        assert_eq!(l.count(), 252);
    }
    // No temporary files left behind.
    assert!(std::fs::read_dir(&out).unwrap().all(|e| !e.unwrap().file_name().to_string_lossy().ends_with(".partial")));
}

#[test]
fn refuses_a_non_empty_output_directory_without_force() {
    let tmp = tempfile::tempdir().unwrap();
    let out = tmp.path().join("out");
    std::fs::create_dir_all(&out).unwrap();
    write(&out, "metrics.csv", "precious");
    let o =
        bin().args(["run", "-q", "--steps", "3", "--out"]).arg(&out).arg(scenario("layering.toml")).output().unwrap();
    assert!(!o.status.success());
    assert!(stderr(&o).contains("--force"), "{}", stderr(&o));
    assert_eq!(std::fs::read_to_string(out.join("metrics.csv")).unwrap(), "precious");
    // The metrics.csv is the user's (no run.json lists it): --force does not overwrite it either.
    let force = || {
        bin()
            .args(["run", "-q", "--force", "--steps", "3", "--out"])
            .arg(&out)
            .arg(scenario("layering.toml"))
            .output()
            .unwrap()
    };
    let o = force();
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
    assert!(stderr(&o).contains("metrics.csv") && stderr(&o).contains("no run.json"), "{}", stderr(&o));
    assert_eq!(std::fs::read_to_string(out.join("metrics.csv")).unwrap(), "precious");
    // Moved away, the run goes ahead; run again with --force, it replaces its own.
    std::fs::rename(out.join("metrics.csv"), out.join("precious.csv")).unwrap();
    for _ in 0..2 {
        let o = force();
        assert!(o.status.success(), "{}", stderr(&o));
        assert!(std::fs::read_to_string(out.join("metrics.csv")).unwrap().starts_with("step,"));
    }
    assert_eq!(std::fs::read_to_string(out.join("precious.csv")).unwrap(), "precious");
}

#[test]
fn bad_input_leaves_earlier_output_untouched() {
    let tmp = tempfile::tempdir().unwrap();
    let out = tmp.path().join("out");
    let ok =
        bin().args(["run", "-q", "--steps", "3", "--out"]).arg(&out).arg(scenario("layering.toml")).output().unwrap();
    assert!(ok.status.success());
    let before = std::fs::read(out.join("metrics.csv")).unwrap();
    let o = bin()
        .args(["run", "-q", "--force", "--set", "dt=-1", "--out"])
        .arg(&out)
        .arg(scenario("layering.toml"))
        .output()
        .unwrap();
    assert!(!o.status.success());
    assert!(stderr(&o).contains("`dt`"), "{}", stderr(&o));
    assert_eq!(std::fs::read(out.join("metrics.csv")).unwrap(), before);
}

#[test]
fn rejects_unknown_keys_with_file_line_and_column() {
    let (ok, err) = validate_text("steps = 10\n[defense]\nvmax = 3\n");
    assert!(!ok);
    assert!(err.contains("bad.toml"), "{err}");
    assert!(err.contains("line 3, column 1"), "{err}");
    assert!(err.contains("unknown field `vmax`"), "{err}");
}

#[test]
fn rejects_wrong_types() {
    let (ok, err) = validate_text("dt = \"fast\"\n");
    assert!(!ok);
    assert!(err.contains("line 1") && err.contains("expected a number"), "{err}");
    let (ok, err) = validate_text("[skin]\nr_target = [12, 25]\n");
    assert!(!ok);
    assert!(err.contains("line 2") && err.contains("length 3"), "{err}");
}

#[test]
fn rejects_non_finite_and_out_of_range_values_naming_key_and_range() {
    let (ok, err) = validate_text("[defense]\nv_max = nan\n");
    assert!(!ok);
    assert!(err.contains("bad.toml:2") && err.contains("`defense.v_max`") && err.contains("finite"), "{err}");
    let (ok, err) = validate_text("[threat]\nleader_speed = inf\n");
    assert!(!ok && err.contains("`threat.leader_speed`"), "{err}");
    let (ok, err) = validate_text("dt = 2.0\n");
    assert!(!ok && err.contains("`dt`") && err.contains("(0, 1]"), "{err}");
    let (ok, err) = validate_text("[response]\nbeta_barrier_base = 1.5\n");
    assert!(!ok && err.contains("`response.beta_barrier_base`") && err.contains("[0, 1]"), "{err}");
    let (ok, err) = validate_text("[defense]\nsafety_radius = [11, 0, 4]\n");
    assert!(!ok && err.contains("`defense.safety_radius[1]`"), "{err}");
    let (ok, err) = validate_text("[threat.law]\na = 5\nb = 2\n");
    assert!(!ok && err.contains("`threat.law.b`"), "{err}");
    // The damping stability bound dt (xi_base + k_damp) F_scale / m < 1.
    // Broken, it is a warning (exit 0): a speed cap can keep such a run finite,
    // and the finite-state guard stops one that blows up (tests/guard.rs).
    let (ok, err) = validate_text("[skin]\nk_damp = 5\n");
    assert!(ok && err.contains("warning: explicit damping is unstable"), "{err}");
    // Snapshots past the last step.
    let (ok, err) = validate_text("steps = 10\n[output]\nsnapshots = [5, 11]\n");
    assert!(!ok && err.contains("`output.snapshots[1]`"), "{err}");
}

#[test]
fn rejects_bad_overrides() {
    let run = |set: &str| {
        let o = bin().args(["validate", "--set", set]).arg(scenario("barrier.toml")).output().unwrap();
        (o.status.success(), stderr(&o))
    };
    let (ok, err) = run("defense.vmax=3");
    assert!(!ok && err.contains("unknown key `vmax`") && err.contains("v_max"), "{err}");
    let (ok, err) = run("defense.safety_radius[1]=-3");
    assert!(!ok && err.contains("--set") && err.contains("`defense.safety_radius[1]`"), "{err}");
    let (ok, err) = run("defense.safety_radius[3]=3");
    assert!(!ok && err.contains("past the end"), "{err}");
    let (ok, err) = run("noequals");
    assert!(!ok && err.contains("key=value"), "{err}");
    let (ok, _) = run("model=traditional");
    assert!(ok);
    let (ok, _) = run("skin.r_target[2]=36");
    assert!(ok);
}

#[cfg(unix)]
#[test]
fn ctrl_c_leaves_complete_files_and_says_so() {
    let tmp = tempfile::tempdir().unwrap();
    let out = tmp.path().join("out");
    let mut child = bin()
        .args(["run", "-q", "--backend", "cpu", "--steps", "2000000", "--out"])
        .arg(&out)
        .arg(scenario("barrier.toml"))
        .spawn()
        .unwrap();
    // Wait until the run is under way (the manifest says running).
    let deadline = std::time::Instant::now() + std::time::Duration::from_secs(30);
    while !out.join("run.json").exists() && std::time::Instant::now() < deadline {
        std::thread::sleep(std::time::Duration::from_millis(20));
    }
    std::thread::sleep(std::time::Duration::from_millis(300));
    let status = Command::new("kill").args(["-INT", &child.id().to_string()]).status().unwrap();
    assert!(status.success());
    let code = child.wait().unwrap();
    assert_eq!(code.code(), Some(130));
    let run: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(out.join("run.json")).unwrap()).unwrap();
    assert_eq!(run["status"], "interrupted");
    let done = run["steps_completed"].as_u64().unwrap();
    assert!(done > 0 && done < 2_000_000);
    let metrics = std::fs::read_to_string(out.join("metrics.csv")).unwrap();
    let rows: Vec<&str> = metrics.lines().skip(1).collect();
    assert_eq!(rows.len() as u64, done, "one complete row per completed step");
    assert!(rows.iter().all(|r| r.split(',').count() == 19));
}

#[test]
fn gpu_backend_without_an_adapter_is_a_clear_error_and_auto_falls_back() {
    let tmp = tempfile::tempdir().unwrap();
    let o = bin()
        .env("SKINSWARM_ADAPTER", "no-such-adapter")
        .args(["run", "-q", "--backend", "gpu", "--steps", "2", "--out"])
        .arg(tmp.path().join("g"))
        .arg(scenario("layering.toml"))
        .output()
        .unwrap();
    assert_eq!(o.status.code(), Some(2));
    let err = stderr(&o);
    assert!(err.contains("no GPU adapter") && err.contains("--backend cpu"), "{err}");
    assert!(!err.contains("panicked"), "{err}");
    let out = tmp.path().join("a");
    let o = bin()
        .env("SKINSWARM_ADAPTER", "no-such-adapter")
        .args(["run", "-q", "--backend", "auto", "--steps", "2", "--out"])
        .arg(&out)
        .arg(scenario("layering.toml"))
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", stderr(&o));
    assert!(stderr(&o).contains("backend: cpu backend (--backend auto found no adapter"), "{}", stderr(&o));
    let run: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(out.join("run.json")).unwrap()).unwrap();
    assert_eq!(run["backend"], "cpu");
}

#[test]
fn gpu_run_records_its_backend_and_adapter() {
    if skinswarm::gpu::list_adapters().is_empty() {
        assert!(std::env::var_os("CI").is_none(), "CI is set but wgpu sees no adapter");
        eprintln!("\n*** SKIPPED: no GPU adapter ***\n");
        return;
    }
    let tmp = tempfile::tempdir().unwrap();
    let out = tmp.path().join("g");
    let o = bin()
        .args(["run", "-q", "--backend", "gpu", "--steps", "5", "--snapshots", "5", "--out"])
        .arg(&out)
        .arg(scenario("barrier.toml"))
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", stderr(&o));
    let run: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(out.join("run.json")).unwrap()).unwrap();
    assert_eq!(run["backend"], "gpu");
    assert!(run["adapter"].as_str().is_some_and(|a| !a.is_empty()));
    assert_eq!(std::fs::read_to_string(out.join("snapshots/step_000005.csv")).unwrap().lines().count(), 253);
    let v = bin().args(["verify", "--steps", "2"]).arg(scenario("barrier.toml")).output().unwrap();
    assert!(v.status.success(), "{}", stderr(&v));
    let table = String::from_utf8_lossy(&v.stdout);
    assert!(table.contains("select_barrier") && table.contains("integrate") && !table.contains("BEYOND"), "{table}");
}
