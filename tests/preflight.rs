//! The resource pre-flight: the memory estimates against what the backends
//! allocate, refusals (exit 2, both numbers, how many agents fit) before
//! allocating, `--no-memory-check`, bounded `--threads`, zero sizes and steps,
//! `WGPU_BACKEND` checked, and which backend `--backend auto` picks.

mod common;
use common::{bin, scenario_path, stderr};

use std::path::Path;
use std::process::Output;

use skinswarm::gpu::GpuSim;
use skinswarm::preflight::{cpu_host_bytes, gpu_device_bytes};
use skinswarm::state::{initial_agents, Leaders};
use skinswarm::Scenario;

fn scaled(n: u64) -> Scenario {
    Scenario::load(&scenario_path("scaling.toml"), &[format!("scale.agents={n}"), "steps=2".into()]).unwrap()
}

#[test]
fn gpu_estimate_matches_the_allocated_buffers() {
    let Some(_) = common::context() else { return };
    for members in [vec![scaled(1000)], vec![scaled(30000)], vec![scaled(2000), scaled(5000), scaled(700)]] {
        let ctx = common::context().unwrap();
        let mut sim = if members.len() == 1 {
            let sc = &members[0];
            GpuSim::from_state(sc, initial_agents(sc), Leaders::initial(sc), ctx).unwrap()
        } else {
            GpuSim::ensemble(&members, ctx).unwrap()
        };
        sim.metric_sums().unwrap();
        let actual = sim.buffer_bytes();
        let est = gpu_device_bytes(&members);
        let n = sim.len() as u64;
        // The estimate also counts what buffer_bytes leaves out: member_of (4
        // bytes per agent) and the summation tree blocks (16 bytes per block
        // of 256 agents and per level); nothing else may differ.
        let extra = 4 * n + 16 * (n.div_ceil(256) + 64);
        assert!(est >= actual && est <= actual + extra, "n {n}: estimate {est}, allocated {actual}");
    }
}

#[test]
fn cpu_estimate_bounds_the_measured_memory() {
    // `bench` measures the growth of the resident memory while the
    // simulation is created and run; the estimate must cover it and not
    // exceed it by more than the dense tables' allowance and the allocator's
    // rounding (a third: measured 167-178 B/agent against 182 estimated).
    let tmp = tempfile::tempdir().unwrap();
    let n = 300_000u64;
    let o = bin()
        .args(["bench", "--backends", "cpu", "--steps", "1", "--sweep", "", "--sizes", &n.to_string(), "--scenario"])
        .arg(scenario_path("scaling.toml"))
        .arg("--out")
        .arg(tmp.path())
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", stderr(&o));
    let csv = std::fs::read_to_string(tmp.path().join("bench.csv")).unwrap();
    let header: Vec<&str> = csv.lines().next().unwrap().split(',').collect();
    let row: Vec<&str> = csv.lines().nth(1).unwrap().split(',').collect();
    let col = |name: &str| row[header.iter().position(|h| *h == name).unwrap()].parse::<f64>().unwrap();
    let measured = col("host_bytes_per_agent");
    let n_real = col("n");
    let est = cpu_host_bytes(&[scaled(n)]) as f64 / n_real;
    assert!(measured <= est && est <= measured * 1.34, "measured {measured} B/agent, estimated {est}");
}

/// Runs the binary with `SKINSWARM_MEMORY_LIMIT` set.
fn limited(limit: u64, args: &[&str]) -> Output {
    bin().env("SKINSWARM_MEMORY_LIMIT", limit.to_string()).args(args).output().unwrap()
}

#[test]
fn run_sweep_and_verify_refuse_what_does_not_fit_and_the_flag_bypasses() {
    let tmp = tempfile::tempdir().unwrap();
    let sc = scenario_path("scaling.toml");
    let sc = sc.to_str().unwrap();
    let out = tmp.path().join("r");
    let out = out.to_str().unwrap();
    // 1e5 agents need about 18 MB on the CPU (182 B/agent): refused under 10 MB.
    let o =
        limited(10_000_000, &["run", "-q", "--backend", "cpu", "--scale", "100000", "--steps", "1", "--out", out, sc]);
    let err = stderr(&o);
    assert_eq!(o.status.code(), Some(2), "{err}");
    assert!(err.contains("100000 agents need an estimated") && err.contains("only 10.00 MB is available"), "{err}");
    assert!(err.contains("SKINSWARM_MEMORY_LIMIT") && err.contains("--no-memory-check"), "{err}");
    // At most 10 MB / (bytes per agent) fit: about 55 000.
    let fit: u64 = err.split("at most ").nth(1).unwrap().split(' ').next().unwrap().parse().unwrap();
    assert!((40_000..70_000).contains(&fit), "{err}");
    assert!(!Path::new(out).join("metrics.csv").exists(), "nothing is written before the check");
    let o = limited(
        10_000_000,
        &["run", "-q", "--no-memory-check", "--backend", "cpu", "--scale", "2000", "--steps", "1", "--out", out, sc],
    );
    assert!(o.status.success(), "{}", stderr(&o));

    // The sweep's ensemble: 125 members of 126 agents (about 4 MB) under 1 MB.
    let sweep = scenario_path("sweep_robustness.toml");
    let sweep = sweep.to_str().unwrap();
    let sout = tmp.path().join("s");
    let o = limited(1_000_000, &["sweep", "--out", sout.to_str().unwrap(), sweep]);
    let err = stderr(&o);
    assert_eq!(o.status.code(), Some(2), "{err}");
    assert!(err.contains("15750 agents need an estimated"), "{err}");

    let o = limited(10_000, &["verify", "--steps", "1", scenario_path("barrier.toml").to_str().unwrap()]);
    let err = stderr(&o);
    assert_eq!(o.status.code(), Some(2), "{err}");
    assert!(err.contains("verify (the cpu side)") && err.contains("agents need an estimated"), "{err}");
}

#[test]
fn validate_states_the_estimate_and_whether_it_fits() {
    let o = bin()
        .env("SKINSWARM_MEMORY_LIMIT", "1000000000")
        .args(["validate", "--set", "defense.counts=[50000000,50000000,50000000]", "--set", "threat.count=50000000"])
        .arg(scenario_path("barrier.toml"))
        .output()
        .unwrap();
    let err = stderr(&o);
    assert!(o.status.success(), "{err}");
    assert!(err.contains("memory estimate") && err.contains("will NOT fit here: 1.00 GB available"), "{err}");
}

#[test]
fn bench_refuses_bad_sizes_and_steps_and_goes_on_past_a_size_that_does_not_fit() {
    let tmp = tempfile::tempdir().unwrap();
    let out = tmp.path().to_str().unwrap();
    let scen = scenario_path("scaling.toml");
    let scen = scen.to_str().unwrap();
    let base = ["bench", "--backends", "cpu", "--sweep", "", "--scenario", scen, "--out", out];
    for (extra, want) in [(["--sizes", "0"], "--sizes: 0 agents"), (["--steps", "0"], "--steps: 0 timed steps")] {
        let o = bin().args(base).args(extra).output().unwrap();
        assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
        assert!(stderr(&o).contains(want) && !stderr(&o).contains("panicked"), "{}", stderr(&o));
    }
    let o = bin()
        .env("SKINSWARM_MEMORY_LIMIT", "100000000")
        .args(base)
        // 1e8 agents (the largest size allowed) need about 50 GB: beyond the 100 MB given.
        .args(["--sizes", "100000000,1000", "--steps", "1"])
        .output()
        .unwrap();
    let err = stderr(&o);
    assert!(o.status.success(), "{err}");
    assert!(err.contains("bench at N = 100000000: 100000000 agents need an estimated"), "{err}");
    let csv = std::fs::read_to_string(tmp.path().join("bench.csv")).unwrap();
    assert_eq!(csv.lines().count(), 2, "the size that fits is measured: {csv}");
    assert!(!csv.contains("inf") && !csv.contains("NaN"), "{csv}");
}

#[test]
fn verify_with_zero_steps_and_absurd_threads_are_refused() {
    let b = scenario_path("barrier.toml");
    let o = bin().args(["verify", "--steps", "0"]).arg(&b).output().unwrap();
    assert_eq!(o.status.code(), Some(2));
    assert!(stderr(&o).contains("--steps: 0 steps compares nothing"), "{}", stderr(&o));
    let cores = std::thread::available_parallelism().unwrap().get();
    for t in [0, 4 * cores + 1, 100_000] {
        let tmp = tempfile::tempdir().unwrap();
        let o = bin()
            .args(["run", "-q", "--threads", &t.to_string(), "--steps", "1", "--out"])
            .arg(tmp.path().join("t"))
            .arg(&b)
            .output()
            .unwrap();
        assert_eq!(o.status.code(), Some(2), "--threads {t}");
        assert!(stderr(&o).contains(&format!("allowed 1 to {}", 4 * cores)), "{}", stderr(&o));
    }
}

#[test]
fn a_bogus_wgpu_backend_names_the_variable() {
    for args in [vec!["adapters"], vec!["run", "-q", "--backend", "gpu", "--steps", "1"]] {
        let tmp = tempfile::tempdir().unwrap();
        let mut cmd = bin();
        cmd.env("WGPU_BACKEND", "bogus").args(&args);
        if args[0] == "run" {
            cmd.arg("--out").arg(tmp.path().join("o")).arg(scenario_path("barrier.toml"));
        }
        let o = cmd.output().unwrap();
        let err = stderr(&o);
        assert_eq!(o.status.code(), Some(2), "{err}");
        assert!(err.contains("WGPU_BACKEND: `bogus`") && err.contains("vulkan"), "{err}");
    }
}

#[test]
fn auto_prefers_a_hardware_adapter_else_the_cpu_and_says_why() {
    let hardware = skinswarm::gpu::list_adapters().iter().any(|a| a.device_type != "Cpu");
    let tmp = tempfile::tempdir().unwrap();
    let out = tmp.path().join("a");
    let o = bin()
        .env_remove("SKINSWARM_ADAPTER")
        .args(["run", "-q", "--steps", "1", "--out"])
        .arg(&out)
        .arg(scenario_path("barrier.toml"))
        .output()
        .unwrap();
    let err = stderr(&o);
    assert!(o.status.success(), "{err}");
    let run: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(out.join("run.json")).unwrap()).unwrap();
    let reason = run["backend_reason"].as_str().unwrap();
    assert!(err.contains(&format!("backend: {reason}")), "{err}");
    if hardware {
        assert_eq!(run["backend"], "gpu");
        assert!(reason.contains("prefers a hardware GPU adapter"), "{reason}");
    } else {
        assert_eq!(run["backend"], "cpu");
        assert!(reason.starts_with("cpu backend (--backend auto found"), "{reason}");
    }
    // A software adapter is used when asked for by name.
    let soft = skinswarm::gpu::list_adapters().into_iter().find(|a| a.device_type == "Cpu");
    if let Some(a) = soft {
        let out = tmp.path().join("s");
        let o = bin()
            .env("SKINSWARM_ADAPTER", &a.name)
            .args(["run", "-q", "--steps", "1", "--out"])
            .arg(&out)
            .arg(scenario_path("barrier.toml"))
            .output()
            .unwrap();
        assert!(o.status.success(), "{}", stderr(&o));
        let run: serde_json::Value =
            serde_json::from_str(&std::fs::read_to_string(out.join("run.json")).unwrap()).unwrap();
        assert_eq!(run["backend"], "gpu");
        assert!(run["backend_reason"].as_str().unwrap().contains("SKINSWARM_ADAPTER"), "{run}");
    }
}
