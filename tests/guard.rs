//! The finite-state guard: blown-up dynamics stop a run with a typed error on
//! both backends (the same agent, step and quantity), keep the finished
//! steps' files, never draw from NaN, and nothing (grid, step, sweep, verify)
//! panics or hangs on non-finite input. Also the stability bounds as warnings.

mod common;
use common::{bin, scenario_path, stderr};

use glam::Vec2;
use skinswarm::cpu::build_grid::{build_grid, Grid};
use skinswarm::cpu::CpuSim;
use skinswarm::gpu::GpuSim;
use skinswarm::run::{simulate, BackendChoice, Engine};
use skinswarm::state::{initial_agents, Leaders};
use skinswarm::{Error, Scenario};

/// The issue's first repro: large dt and F_scale, no speed limit, no damping.
const REPRO: [&str; 5] = ["dt=0.5", "skin.f_scale=1000", "defense.v_max=0", "skin.xi_base=0", "skin.k_damp=0"];

/// The issue's second repro: a tiny mass without a speed limit.
const TINY_MASS: [&str; 2] = ["defense.mass=[1e-6, 1, 1]", "defense.v_max=0"];

fn load(name: &str, sets: &[&str], steps: u32) -> Scenario {
    let mut all: Vec<String> = sets.iter().map(|s| s.to_string()).collect();
    all.push(format!("steps={steps}"));
    all.push("output.snapshots=[]".into());
    Scenario::load(&scenario_path(name), &all).unwrap()
}

/// The guard's error of a run of `sc` on `engine` (which must fail).
fn blow_up(sc: &Scenario, mut engine: Engine) -> Error {
    match simulate(sc, &mut engine, |m, a, _| {
        // Every state the observer sees (metrics, snapshots, frames) is finite.
        assert!(a.pos.iter().chain(&a.vel).all(|v| v.is_finite()), "step {} reached the observer non-finite", m.step);
        true
    }) {
        Ok(_) => panic!("the run should blow up"),
        Err(e) => e,
    }
}

/// (step, orig_id, class, quantity) of a NonFinite error, and checks its fields.
fn fields(e: &Error, steps: u32) -> (u32, u32, Option<u32>, &'static str) {
    match e {
        Error::NonFinite { step, member, orig_id, class, quantity, value, count, cause } => {
            assert!(*step >= 1 && *step <= steps, "{e}");
            assert!(member.is_none(), "{e}");
            assert!(!value.is_finite() && *count >= 1, "{e}");
            assert!(["x", "y", "vx", "vy"].contains(quantity), "{e}");
            assert!(!cause.is_empty());
            (*step, *orig_id, *class, quantity)
        }
        other => panic!("expected NonFinite, got {other}"),
    }
}

#[test]
fn blow_up_on_the_cpu_is_a_typed_error_naming_agent_and_cause() {
    let sc = load("barrier.toml", &REPRO, 40);
    let e = blow_up(&sc, Engine::Cpu(Box::new(CpuSim::new(&sc))));
    fields(&e, 40);
    let msg = e.to_string();
    // dt^2 F_scale / m = 0.25 x 1000 / 1 = 250, above the semi-implicit Euler limit 4.
    assert!(msg.contains("dt^2 F_scale / m = 0.5^2 x 1000 / 1 = 250 >= 4"), "{msg}");
    assert!(msg.contains("undamped") && msg.contains("defense.v_max = 0"), "{msg}");

    let sc = load("barrier.toml", &TINY_MASS, 40);
    let e = blow_up(&sc, Engine::Cpu(Box::new(CpuSim::new(&sc))));
    let (_, _, class, _) = fields(&e, 40);
    assert!(class.is_some(), "{e}");
    // dt (xi_base + k_damp) F_scale / m = 0.1 x 0.8 x 12 / 1e-6 = 960000.
    let msg = e.to_string();
    assert!(msg.contains("explicit damping is unstable for class 0") && msg.contains("= 960000"), "{msg}");
    assert!(msg.contains("defense.mass[0] = 0.000001 is tiny"), "{msg}");
}

#[test]
fn blow_up_on_the_gpu_names_the_same_agent_and_step_as_the_cpu() {
    let Some(ctx) = common::context() else { return };
    let sc = load("barrier.toml", &REPRO, 40);
    let cpu = fields(&blow_up(&sc, Engine::Cpu(Box::new(CpuSim::new(&sc)))), 40);
    let gpu_sim = GpuSim::from_state(&sc, initial_agents(&sc), Leaders::initial(&sc), ctx).unwrap();
    let gpu = fields(&blow_up(&sc, Engine::Gpu(Box::new(gpu_sim))), 40);
    // The two backends agree to rounding before the blow-up; both must stop
    // within a step of each other (NaN appears after an overflow, whose exact
    // step rounding can move by one), naming a non-finite component.
    assert!(cpu.0.abs_diff(gpu.0) <= 1, "cpu {cpu:?} gpu {gpu:?}");

    let sc = load("barrier.toml", &TINY_MASS, 40);
    let ctx = common::context().unwrap();
    let gpu_sim = GpuSim::from_state(&sc, initial_agents(&sc), Leaders::initial(&sc), ctx).unwrap();
    let e = blow_up(&sc, Engine::Gpu(Box::new(gpu_sim)));
    fields(&e, 40);
    assert!(e.to_string().contains("explicit damping is unstable for class 0"), "{e}");
}

#[test]
fn an_ensemble_names_the_member_that_blew_up() {
    let ok = load("layering.toml", &[], 30);
    let bad = load("layering.toml", &REPRO, 30);
    let members = [ok.clone(), bad, ok];
    let (mut engine, _) = Engine::ensemble(&members, BackendChoice::Cpu).unwrap();
    let e = skinswarm::run::simulate_members(&members, &mut engine, |_, _| true).expect_err("member 1 blows up");
    match &e {
        Error::NonFinite { member: Some((1, name)), .. } => assert_eq!(name, "layering"),
        other => panic!("expected member 1 named, got {other}"),
    }
}

/// Positions that broke the grid: NaN, both infinities, the largest floats,
/// agents at opposite infinities (a box of 2^32 x 2^32 cells).
fn hostile_positions(n: usize) -> Vec<Vec2> {
    let special = [f32::NAN, f32::INFINITY, f32::NEG_INFINITY, f32::MAX, -f32::MAX, 1e30, 0.0];
    (0..n).map(|i| Vec2::new(special[i % special.len()], special[(i / special.len()) % special.len()])).collect()
}

#[test]
fn the_grid_neither_panics_nor_loops_on_non_finite_positions() {
    let n = 200;
    let pos = hostile_positions(n);
    for n_def in [0, 1, n / 2, n] {
        let mut grid = Grid::with_coarse(n, 2.0, 16.0);
        build_grid(&mut grid, &pos, n_def);
        for &p in pos.iter().chain(&[Vec2::ZERO, Vec2::splat(3.0)]) {
            for g in 0..2 {
                let mut visited = 0usize;
                grid.visit(p, 5.0, g, |_, _| visited += 1);
                // A visit sees each agent of the group at most once.
                assert!(visited <= n, "{p} visited {visited}");
                grid.may_have(p, 5.0, g);
            }
        }
    }
}

#[test]
fn steps_from_a_non_finite_state_end_on_both_backends() {
    let sc = load("barrier.toml", &[], 3);
    let mut agents = initial_agents(&sc);
    let bad = hostile_positions(agents.len());
    for (i, p) in agents.pos.iter_mut().enumerate().filter(|(i, _)| i % 3 == 0) {
        *p = bad[i];
    }
    agents.vel[1] = Vec2::new(f32::NAN, f32::INFINITY);
    let mut cpu = CpuSim::from_state(&sc, agents.clone(), Leaders::initial(&sc));
    for _ in 0..2 {
        cpu.step();
    }
    // The guard sees the state as non-finite.
    assert!(cpu.metric_sums()[0].non_finite > 0);
    let Some(ctx) = common::context() else { return };
    let mut gpu = GpuSim::from_state(&sc, agents, Leaders::initial(&sc), ctx).unwrap();
    for _ in 0..2 {
        // An error is allowed (the radix selection may find NaN keys); a hang or panic is not.
        if gpu.step().is_err() {
            break;
        }
    }
    assert!(gpu.metric_sums().unwrap()[0].non_finite > 0);
}

#[test]
fn a_failed_run_keeps_the_finished_steps_and_draws_no_frame_from_nan() {
    let tmp = tempfile::tempdir().unwrap();
    let out = tmp.path().join("r");
    let mut cmd = bin();
    cmd.args(["run", "-q", "--backend", "cpu", "--steps", "40", "--snapshots", "0,5,39", "--frames", "every=1"]);
    cmd.args(["--size", "80x64", "--out"]).arg(&out).arg(scenario_path("barrier.toml"));
    refused_as_non_finite(&mut cmd);
    let run: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(out.join("run.json")).unwrap()).unwrap();
    assert_eq!(run["status"], "failed");
    let error = run["error"].as_str().unwrap();
    assert!(error.contains("non-finite") && error.contains("Likely cause"), "{error}");
    // The failing step is the one after the last complete step.
    let done = run["steps_completed"].as_u64().unwrap();
    assert!(error.starts_with(&format!("after step {}:", done + 1)), "{error}");
    let csv = std::fs::read_to_string(out.join("metrics.csv")).unwrap();
    assert_eq!(csv.lines().count() as u64, done + 1, "header + one row per complete step");
    for line in csv.lines().skip(1) {
        for v in line.split(',') {
            let x: f64 = v.parse().unwrap();
            assert!(x.is_finite(), "{line}");
        }
    }
    // Frames 0..=done, none after; snapshots only of complete steps.
    let frames = std::fs::read_dir(out.join("frames")).unwrap().count() as u64;
    assert_eq!(frames, done + 1);
    assert_eq!(run["frames_written"].as_u64(), Some(done + 1));
    let snaps: Vec<u64> = run["snapshots_written"].as_array().unwrap().iter().map(|v| v.as_u64().unwrap()).collect();
    assert!(snaps.iter().all(|&s| s <= done) && snaps.contains(&0), "{snaps:?}");
}

#[test]
fn a_failed_gpu_run_says_failed_and_draws_no_frame_from_nan() {
    if common::context().is_none() {
        return;
    }
    let tmp = tempfile::tempdir().unwrap();
    let out = tmp.path().join("g");
    let mut cmd = bin();
    cmd.args(["run", "-q", "--backend", "gpu", "--steps", "20", "--frames", "every=1", "--size", "80x64", "--out"]);
    cmd.arg(&out).arg(scenario_path("barrier.toml"));
    for s in TINY_MASS {
        cmd.args(["--set", s]);
    }
    let o = cmd.output().unwrap();
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
    let run: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(out.join("run.json")).unwrap()).unwrap();
    assert_eq!(run["status"], "failed");
    assert_eq!(run["backend"], "gpu");
    let done = run["steps_completed"].as_u64().unwrap();
    assert!(done < 20);
    assert_eq!(std::fs::read_dir(out.join("frames")).unwrap().count() as u64, done + 1);
}

#[test]
fn sweep_and_verify_report_a_blow_up_instead_of_panicking() {
    let tmp = tempfile::tempdir().unwrap();
    let sweep = tmp.path().join("sweep.toml");
    let overrides: Vec<String> = REPRO
        .iter()
        .filter(|s| !s.starts_with("skin.f_scale"))
        .map(|s| format!("\"{s}\""))
        .chain(["\"skin.f_scale=100\"".into(), "\"steps=40\"".into(), "\"output.snapshots=[]\"".into()])
        .collect();
    std::fs::write(
        &sweep,
        format!(
            "scenario = {:?}\noverrides = [{}]\ndelta_d = [0]\nf_scale_factor = [0.1, 10.0]\nseeds = [1]\n",
            scenario_path("layering.toml"),
            overrides.join(", ")
        ),
    )
    .unwrap();
    let o = bin().args(["sweep", "--out"]).arg(tmp.path().join("s")).arg(&sweep).output().unwrap();
    let err = stderr(&o);
    assert_eq!(o.status.code(), Some(2), "{err}");
    assert!(err.contains("ensemble member 1 (sweep point delta_d = 0, f_scale_factor = 10, seed = 1)"), "{err}");
    assert!(!err.contains("panicked"), "{err}");

    if common::context().is_none() {
        return;
    }
    let mut cmd = bin();
    cmd.args(["verify", "--steps", "30"]).arg(scenario_path("barrier.toml"));
    refused_as_non_finite(&mut cmd);
}

#[test]
fn validate_warns_about_broken_stability_bounds() {
    let mut cmd = bin();
    cmd.arg("validate").arg(scenario_path("barrier.toml"));
    for s in TINY_MASS {
        cmd.args(["--set", s]);
    }
    let o = cmd.output().unwrap();
    let err = stderr(&o);
    assert!(o.status.success(), "{err}");
    assert!(err.contains("warning: explicit damping is unstable for class 0"), "{err}");
    // The shipped scenario itself breaks no bound: 0.1 x 0.8 x 12 / 1 = 0.96 < 1, 0.01 x 12 = 0.12 < 4.
    let o = bin().arg("validate").arg(scenario_path("barrier.toml")).output().unwrap();
    assert!(o.status.success() && !stderr(&o).contains("warning"), "{}", stderr(&o));
}

/// Runs `cmd` with the REPRO settings and checks it stops with exit 2 on a
/// non-finite state, without a panic.
fn refused_as_non_finite(cmd: &mut std::process::Command) {
    for s in REPRO {
        cmd.args(["--set", s]);
    }
    let o = cmd.output().unwrap();
    let err = stderr(&o);
    assert_eq!(o.status.code(), Some(2), "{err}");
    assert!(err.contains("non-finite") && !err.contains("panicked"), "{err}");
}
