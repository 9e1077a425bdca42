//! Several threat groups (`[[threats]]`, issue 13): validation of the new keys,
//! one `[[threats]]` table behaving exactly as `[threat]`, each group's leader
//! holding until its `start_step`, each group flocking only with itself, and
//! both backends agreeing pass by pass on a two-group scenario, alone and as an
//! ensemble member. The GPU tests need an adapter (lavapipe in CI): without one
//! they fail when `CI` is set and otherwise say loudly that they skipped.

use std::path::Path;

use glam::Vec2;
use skinswarm::cpu::CpuSim;
use skinswarm::gpu::GpuSim;
use skinswarm::metrics::StepMetrics;
use skinswarm::params::THREAT_CLASS;
use skinswarm::run::Engine;
use skinswarm::state::{initial_agents, Leaders};
use skinswarm::verify::{verify_passes, REL_TOL};
use skinswarm::Scenario;

mod common;
use common::{bin, context, cpu_together_and_alone, gpu_together_and_alone, run_files, series_of, stderr};

/// A small two-group scenario: 60 defenders, 12 + 10 threats from the east and
/// from the north (the second starting at step 3, with its own law, speed,
/// mass and range), close enough that both are detected within `steps`.
const TWO_GROUPS: &str = r#"
name = "two_groups"
seed = 3
steps = 60
[defense]
counts = [10, 20, 30]
[placement]
defense_radius = 20.0
[[threats]]
count = 12
waypoints = [[70.0, 0.0], [0.0, 0.0]]
leader_speed = 13.0
[[threats]]
count = 10
waypoints = [[0.0, 75.0], [0.0, 0.0]]
leader_speed = 9.0
start_step = 3
mass = 1.5
d = 5.0
r = 6.5
v_max = 15.0
law = { c1 = 0.08 }
"#;

fn load(text: &str) -> skinswarm::Result<Scenario> {
    Scenario::from_toml(text, Path::new("case.toml"), &[])
}

fn two_groups() -> Scenario {
    load(TWO_GROUPS).unwrap_or_else(|e| panic!("{e}"))
}

#[test]
fn the_new_keys_are_validated_with_file_key_and_range() {
    let bad = TWO_GROUPS.replace("r = 6.5", "r = 4.0");
    let e = load(&bad).expect_err("r below d is refused").to_string();
    assert!(e.contains("case.toml") && e.contains("threats[1].r"), "{e}");
    let bad = TWO_GROUPS.replace("waypoints = [[0.0, 75.0], [0.0, 0.0]]", "waypoints = []");
    let e = load(&bad).expect_err("no waypoint is refused").to_string();
    assert!(e.contains("threats[1].waypoints") && e.contains("at least one waypoint"), "{e}");
    let five = format!("{TWO_GROUPS}{}", "[[threats]]\ncount = 1\n".repeat(3));
    let e = load(&five).expect_err("five groups are refused").to_string();
    assert!(e.contains("threats") && e.contains("at most 4"), "{e}");
    let both = format!("{TWO_GROUPS}[threat]\ncount = 5\n");
    let e = load(&both).expect_err("[threat] with [[threats]] is refused").to_string();
    assert!(e.contains("either one [threat] table or [[threats]]"), "{e}");
    let e = load("[[threats]]\nstart_step = -1\n").expect_err("a negative start step is refused").to_string();
    assert!(e.contains("start_step"), "{e}");
}

#[test]
fn one_threats_table_runs_exactly_as_the_threat_table() {
    let body = "count = 30\nwaypoints = [[60.0, 10.0], [0.0, 0.0]]\nleader_speed = 11.0\n";
    let head = "steps = 40\n[defense]\ncounts = [10, 20, 30]\n";
    let one = load(&format!("{head}[threat]\n{body}")).unwrap();
    let arr = load(&format!("{head}[[threats]]\n{body}")).unwrap();
    assert_eq!(one.threat_groups(), arr.threat_groups());
    let (mut a, mut b) = (CpuSim::new(&one), CpuSim::new(&arr));
    for _ in 0..one.steps {
        a.step();
        b.step();
    }
    assert!(a.agents == b.agents, "the same group, written either way, gives the same agents");
    assert_eq!(a.leaders(), b.leaders());
}

#[test]
fn each_leader_holds_until_its_start_step_then_moves_at_its_speed() {
    let sc = two_groups();
    let mut l = Leaders::initial(&sc);
    assert_eq!(l.n_groups, 2);
    assert_eq!(l.threat[1].p, Vec2::ZERO, "group 1 waits at its first waypoint");
    for step in 0..6 {
        let q1 = l.threat[1].q;
        l.advance(&sc);
        // Group 0 moves from the start: 13 * 0.1 per step toward (0, 0).
        assert!((l.threat[0].q.x - (70.0 - 1.3 * (step + 1) as f32)).abs() < 1e-4, "step {step}");
        // Group 1 holds during steps 0..3 (advances at the end of steps 0, 1, 2
        // keep it), then 9 * 0.1 per step toward (0, 0).
        let moved = (l.threat[1].q - q1).length();
        let want = if step < 3 { 0.0 } else { 0.9 };
        assert!((moved - want).abs() < 1e-4, "step {step}: group 1 moved {moved}, want {want}");
        if step == 1 {
            assert_eq!(l.threat[1].p, Vec2::ZERO, "still waiting before step 3");
        }
    }
    assert!((l.threat[1].p - Vec2::new(0.0, -9.0)).length() < 1e-4);
}

#[test]
fn initial_agents_carry_their_group_in_the_class() {
    let sc = two_groups();
    let a = initial_agents(&sc);
    let n_def = sc.n_defense();
    assert_eq!(a.len(), n_def + 22);
    for i in n_def..a.len() {
        let g = if i < n_def + 12 { 0 } else { 1 };
        assert_eq!(a.class[i], THREAT_CLASS + g, "agent {i}");
        let centre = Vec2::from(sc.threat_groups()[g as usize].waypoints[0]);
        assert!((a.pos[i] - centre).length() <= sc.placement.threat_radius + 1e-3, "agent {i} in its group's disk");
    }
    // Snapshots: the class column names the later groups, the first stays empty (one-group bytes unchanged).
    let csv = skinswarm::output::snapshot_csv(&a);
    let rows: Vec<&str> = csv.lines().collect();
    assert!(rows[1 + n_def].contains(",threat,,"), "{}", rows[1 + n_def]);
    assert!(rows[1 + n_def + 12].contains(",threat,1,"), "{}", rows[1 + n_def + 12]);
}

#[test]
fn a_threat_flocks_only_with_its_own_group() {
    // Both groups start in the same disk; group 1's trajectory is the same,
    // bit for bit, whether group 0 is there or not (one defender far away, so
    // nothing else couples them).
    let text = "steps = 30\n[defense]\ncounts = [0, 0, 1]\nleader_position = [900.0, 900.0]\n\
                [[threats]]\ncount = 15\nwaypoints = [[0.0, 0.0], [40.0, 0.0]]\n\
                [[threats]]\ncount = 15\nwaypoints = [[0.0, 0.0], [0.0, 40.0]]\n";
    let both = load(text).unwrap();
    let mut sim = CpuSim::new(&both);
    let mut alone = {
        let mut sc = both.clone();
        sc.threats[0].count = 0;
        // Group 1's agents placed exactly as in `both`, group 0's removed.
        let mut a = initial_agents(&both);
        a.pos.drain(1..16);
        a.vel.drain(1..16);
        a.class.drain(1..16);
        a.alert.drain(1..16);
        a.barrier.drain(1..16);
        a.orig_id = (0..16).collect();
        CpuSim::from_state(&sc, a, Leaders::initial(&sc))
    };
    for _ in 0..both.steps {
        sim.step();
        alone.step();
    }
    let mut by_id = vec![Vec2::ZERO; 31];
    for i in 0..31 {
        by_id[sim.agents.orig_id[i] as usize] = sim.agents.pos[i];
    }
    let mut moved = 0.0f32;
    for i in 0..16 {
        let j = alone.agents.orig_id[i] as usize;
        if j > 0 {
            assert_eq!(by_id[15 + j], alone.agents.pos[i], "group 1 agent {j}");
            moved = moved.max(alone.agents.pos[i].y);
        }
    }
    assert!(moved > 5.0, "group 1 followed its leader north (max y {moved})");
}

#[test]
fn every_pass_agrees_on_two_groups() {
    let Some(ctx) = context() else { return };
    let sc = two_groups();
    let mut gpu =
        GpuSim::from_state(&sc, initial_agents(&sc), Leaders::initial(&sc), ctx).unwrap_or_else(|e| panic!("{e}"));
    let reports = verify_passes(&sc, sc.steps, &mut gpu).unwrap_or_else(|e| panic!("{e}"));
    let bad: Vec<String> =
        reports.iter().filter(|r| !r.ok).map(|r| format!("{}.{}: {:?}", r.pass, r.buffer, r.diff)).collect();
    assert!(bad.is_empty(), "two groups: beyond tolerance (REL_TOL {REL_TOL}): {bad:?}");
    assert!(reports.iter().any(|r| r.pass == "olfati_saber"), "the threats' pass was compared");
}

/// Members: the two-group scenario, the barrier scenario, and the two-group one with another seed.
fn members() -> Vec<Scenario> {
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("scenarios/barrier.toml");
    let mut barrier = Scenario::load(&path, &["output.snapshots=[]".into(), "steps=60".into()]).unwrap();
    barrier.defense.counts = [10, 20, 30];
    let mut other = two_groups();
    other.seed = 11;
    vec![two_groups(), barrier, other]
}

#[test]
fn a_two_group_member_of_a_cpu_ensemble_equals_its_run_alone() {
    let members = members();
    let (together, alone) = cpu_together_and_alone(&members);
    for m in 0..members.len() {
        assert_eq!(together[m], alone[m], "member {m} differs from its run alone");
    }
    assert_ne!(together[0], together[2]);
    assert!(together[0].iter().any(|s| s.n_perceived > 0), "the two-group member is detected");
}

#[test]
fn a_two_group_member_of_a_gpu_ensemble_equals_its_run_alone() {
    let Some(ctx) = context() else { return };
    let members = members();
    let (together, alone) = gpu_together_and_alone(&members, ctx);
    for m in 0..members.len() {
        assert_eq!(together[m], alone[m], "member {m} differs from its run alone on the GPU");
    }
}

/// Checks one run's per-group values: they add up to the totals, and each
/// group's first detection is the first row where it had a perceived threat.
fn assert_groups_consistent(rows: &[StepMetrics], what: &str) {
    let mut first = [None; 2];
    for r in rows {
        let g = &r.groups;
        assert_eq!(g.n_groups, 2, "{what}");
        assert_eq!(g.core[0] + g.core[1], r.core_intrusion, "{what} step {}", r.step);
        assert_eq!(g.perceived[0] + g.perceived[1], r.n_perceived, "{what} step {}", r.step);
        for (f, &n) in first.iter_mut().zip(&g.perceived) {
            if f.is_none() && n > 0 {
                *f = Some(r.step);
            }
        }
        assert_eq!(&g.first_detected[..2], &first[..], "{what} step {}", r.step);
    }
    assert!(first.iter().all(Option::is_some), "{what}: both groups are detected within the run: {first:?}");
}

#[test]
fn per_group_metrics_add_up_on_both_backends() {
    let sc = two_groups();
    let cpu = series_of(std::slice::from_ref(&sc), &mut Engine::Cpu(Box::new(CpuSim::new(&sc))));
    assert_groups_consistent(&cpu[0], "cpu");
    let Some(ctx) = context() else { return };
    let sim =
        GpuSim::from_state(&sc, initial_agents(&sc), Leaders::initial(&sc), ctx).unwrap_or_else(|e| panic!("{e}"));
    let gpu = series_of(std::slice::from_ref(&sc), &mut Engine::Gpu(Box::new(sim)));
    assert_groups_consistent(&gpu[0], "gpu");
    // Detection is a threshold on positions that agree to ~1e-4 (tests/gpu.rs):
    // the first detection steps are the same on both backends.
    let last = |s: &Vec<StepMetrics>| s.last().unwrap().groups.first_detected;
    assert_eq!(last(&cpu[0]), last(&gpu[0]));
}

#[test]
fn a_two_group_run_writes_the_group_columns_and_resumes_exactly() {
    let tmp = tempfile::tempdir().unwrap();
    let path = tmp.path().join("two.toml");
    std::fs::write(&path, TWO_GROUPS).unwrap();
    let run = |args: &[&str], out: &str| {
        let o = bin()
            .args(["run", "-q", "--backend", "cpu"])
            .args(args)
            .arg("--out")
            .arg(tmp.path().join(out))
            .arg(&path)
            .output()
            .unwrap();
        assert!(o.status.success(), "{}", stderr(&o));
    };
    run(&["--snapshots=0,50"], "straight");
    let csv = std::fs::read_to_string(tmp.path().join("straight/metrics.csv")).unwrap();
    let header: Vec<&str> = csv.lines().next().unwrap().split(',').collect();
    assert_eq!(header.len(), 19 + 6);
    assert_eq!(&header[19..22], ["core_intrusion_0", "n_perceived_0", "first_detected_0"]);
    assert!(csv.lines().all(|l| l.split(',').count() == header.len()), "every row has the header's columns");
    // Stopped at step 25 and resumed: the same files (the checkpoint keeps the groups).
    run(&["--steps", "25", "--snapshots=0", "--checkpoint-every", "1000"], "parts");
    let o = bin()
        .args(["run", "-q", "--backend", "cpu", "--snapshots=0,50", "--resume"])
        .arg(tmp.path().join("parts"))
        .arg(&path)
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", stderr(&o));
    assert!(run_files(&tmp.path().join("straight")) == run_files(&tmp.path().join("parts")), "resumed run differs");
    // A bad group key: exit 2, naming the file and the key.
    std::fs::write(&path, TWO_GROUPS.replace("r = 6.5", "r = 4.0")).unwrap();
    let o = bin().args(["validate"]).arg(&path).output().unwrap();
    assert_eq!(o.status.code(), Some(2));
    let e = stderr(&o);
    assert!(e.contains("two.toml") && e.contains("threats[1].r"), "{e}");
}
