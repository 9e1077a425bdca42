//! The clustered threat analysis (`response.analysis = "clustered"`, issue 13;
//! docs/model.md "Clustered threat analysis"): the fronts' shares and
//! directions worked out by hand, the barrier selection per front lane, the
//! clusters of scenarios/two_fronts.toml, the paper's analysis unchanged where
//! there is one front, and both backends agreeing pass by pass, alone and as
//! ensemble members. The GPU tests need an adapter (lavapipe in CI): without
//! one they fail when `CI` is set and otherwise say loudly that they skipped.

use std::path::Path;

use approx::assert_relative_eq;
use glam::Vec2;
use skinswarm::analysis::{analyse, analyse_threats, apportion, ThreatAnalysis};
use skinswarm::cpu::reduce_threats::cluster::{azimuth_clusters, cluster_sums, ClusterSums};
use skinswarm::cpu::reduce_threats::{reduce_spread, reduce_threats, SpreadSums, ThreatSums};
use skinswarm::cpu::select_barrier::select_barrier;
use skinswarm::cpu::CpuSim;
use skinswarm::gpu::GpuSim;
use skinswarm::params::{Analysis, ResponseParams, OUTER, THREAT_CLASS};
use skinswarm::state::{initial_agents, Agents, Leaders};
use skinswarm::verify::{verify_passes, PassReport, REL_TOL};
use skinswarm::Scenario;

mod common;
use common::{context, cpu_together_and_alone, gpu_together_and_alone, scenario_path};

/// Single-precision results of formulas evaluated in f64: 1e-6 relative.
const REL: f32 = 1e-6;

/// `kappa` of a ring of threats: `sigma_d^2 = E[d^2] - mu_d^2` from f32 sums
/// cancels to ~1e-7 of `d^2`, so an exact ring's `sigma_d / mu_d` comes out
/// up to ~sqrt(1e-7) = 3e-4, and `kappa`, `I` are good to 1e-3 relative.
const REL_KAPPA: f32 = 1e-3;

fn clustered() -> ResponseParams {
    ResponseParams { analysis: Analysis::Clustered, ..Default::default() }
}

/// The reductions of both analyses over `n_def` alerted outer defenders at the
/// origin and the threats `pts` (all perceived), about `q_d = 0`.
fn reductions(pts: &[Vec2], n_def: usize) -> (ThreatSums, SpreadSums, ClusterSums) {
    let mut pos = vec![Vec2::ZERO; n_def];
    pos.extend_from_slice(pts);
    let mut class = vec![OUTER as u32; n_def];
    class.extend(std::iter::repeat_n(THREAT_CLASS, pts.len()));
    let alert: Vec<u32> = (0..pos.len()).map(|i| (i < n_def) as u32).collect();
    let sensed: Vec<u32> = (0..pos.len()).map(|i| (i >= n_def) as u32).collect();
    let mut scratch = Vec::new();
    let sums = reduce_threats(&pos, &class, &alert, &sensed, n_def, &mut scratch);
    let p_c = sums.sum_pos / sums.n_perceived as f32;
    let spread = reduce_spread(&pos, &sensed, n_def, p_c, &mut scratch);
    let mut of = Vec::new();
    let clusters = azimuth_clusters(&pos, &sensed, n_def, Vec2::ZERO, (2, 4), &mut of);
    let c = cluster_sums(&pos, &of, clusters, &mut scratch, &mut Vec::new());
    (sums, spread, c)
}

/// `n` threats on a ring of radius 1 about `centre`.
fn ring(centre: Vec2, n: usize) -> Vec<Vec2> {
    (0..n)
        .map(|k| {
            let a = std::f32::consts::TAU * k as f32 / n as f32;
            centre + Vec2::new(a.cos(), a.sin())
        })
        .collect()
}

#[test]
fn two_equal_fronts_share_the_units_and_keep_their_directions() {
    // 50 threats on a unit ring about (100, 0) and 50 about (0, 100): two
    // clusters (bins 0/35 and 8/9, 70 degrees of empty bins between them).
    let mut pts = ring(Vec2::new(100.0, 0.0), 50);
    pts.extend(ring(Vec2::new(0.0, 100.0), 50));
    let (s, sp, c) = reductions(&pts, 62);
    assert_eq!((c.clusters.n, c.clusters.count), (2, [50, 50, 0, 0]));
    let r = clustered();
    let an = analyse(&s, &sp, &c, 62, Vec2::ZERO, &r);
    assert_eq!(an.n_fronts, 2);
    // Each front: mu = 1, sigma = 0 about its centre: kappa_k = 1 * min(1, 50 / 50) = 1,
    // I_k = min(1, 50 / 100) (0.3 + 0.7) = 0.5.
    for f in &an.fronts[..2] {
        assert_relative_eq!(f.kappa, 1.0, max_relative = REL_KAPPA);
        assert_relative_eq!(f.i_threat, 0.5, max_relative = REL_KAPPA);
        assert_relative_eq!(f.sigma_repel, 1.0 + 1.5 * f.i_threat, max_relative = REL);
        assert_relative_eq!(f.sigma_strength, 1.0 + 0.4 * f.i_threat, max_relative = REL);
    }
    // Equal counts: the tie goes to the lower first bin, the northern front (bin 8,
    // the eastern arc starts at bin 35).
    let dir = |k: usize| an.fronts[k].d_threat;
    assert!((dir(0) - Vec2::Y).length() < 1e-6 && (dir(1) - Vec2::X).length() < 1e-6, "{} {}", dir(0), dir(1));
    // Pooled: kappa_bar = 1, I = min(1, 100 / 100) * 1 = 1, beta = 0.2 + 0.6 = 0.8,
    // n_barrier = ceil(0.8 * 62) = 50, shared 25 / 25.
    assert_relative_eq!(an.i_threat, 1.0, max_relative = REL_KAPPA);
    assert_eq!(an.n_barrier, 50);
    assert_eq!((an.fronts[0].n_barrier, an.fronts[1].n_barrier), (25, 25));
    // The paper's analysis of the same threats: one centroid (50, 50), between the fronts.
    let single = analyse_threats(&s, &sp, 62, Vec2::ZERO, &r);
    assert_eq!(single.n_fronts, 1);
    assert!((single.d_threat - Vec2::new(1.0, 1.0).normalize()).length() < 1e-6);
}

#[test]
fn unequal_fronts_get_shares_in_proportion_to_their_intensity() {
    // 60 threats about (0, -80) and 20 about (-80, 0), unit rings.
    let mut pts = ring(Vec2::new(0.0, -80.0), 60);
    pts.extend(ring(Vec2::new(-80.0, 0.0), 20));
    let (s, sp, c) = reductions(&pts, 40);
    let an = analyse(&s, &sp, &c, 40, Vec2::ZERO, &clustered());
    assert_eq!((an.n_fronts, c.clusters.count[..2].to_vec()), (2, vec![60, 20]));
    // kappa_0 = 1 * min(1, 60/50) = 1, I_0 = 0.6 * 1 = 0.6;
    // kappa_1 = 1 * 20/50 = 0.4, I_1 = 0.2 (0.3 + 0.28) = 0.116.
    assert_relative_eq!(an.fronts[0].i_threat, 0.6, max_relative = REL_KAPPA);
    assert_relative_eq!(an.fronts[1].i_threat, 0.116, max_relative = REL_KAPPA);
    assert!((an.fronts[0].d_threat + Vec2::Y).length() < 1e-6);
    assert!((an.fronts[1].d_threat + Vec2::X).length() < 1e-6);
    // kappa_bar = (60 * 1 + 20 * 0.4) / 80 = 0.85; I = min(1, 80/100) (0.3 + 0.595) = 0.716;
    // beta = 0.2 + 0.6 * 0.716 = 0.6296; n = ceil(0.6296 * 40) = ceil(25.184) = 26.
    assert_relative_eq!(an.i_threat, 0.716, max_relative = REL_KAPPA);
    assert_eq!(an.n_barrier, 26);
    // Quotas 26 * 0.6 / 0.716 = 21.79 and 26 * 0.116 / 0.716 = 4.21: 21 + 4, the
    // last unit to the larger remainder (0.79): 22 and 4.
    assert_eq!((an.fronts[0].n_barrier, an.fronts[1].n_barrier), (22, 4));
}

#[test]
fn largest_remainders_with_ties_to_the_lower_front() {
    assert_eq!(apportion(10, &[0.5, 0.3, 0.2], &[1, 1, 1]), vec![5, 3, 2]);
    // 7 by halves: 3.5 each, the odd unit to front 0.
    assert_eq!(apportion(7, &[1.0, 1.0], &[1, 1]), vec![4, 3]);
    // No intensity at all (w_base = w_kappa = 0): in proportion to the threats.
    assert_eq!(apportion(3, &[0.0, 0.0], &[2, 1]), vec![2, 1]);
    assert_eq!(apportion(0, &[0.4, 0.6], &[1, 1]), vec![0, 0]);
    for n in 0..40 {
        let s = apportion(n, &[0.31, 0.17, 0.52], &[1, 1, 1]);
        assert_eq!(s.iter().sum::<u32>(), n, "every unit is given");
    }
}

#[test]
fn one_cluster_is_the_papers_analysis() {
    // One tight front: the clustered analysis changes nothing.
    let pts = ring(Vec2::new(60.0, 30.0), 30);
    let (s, sp, c) = reductions(&pts, 20);
    assert_eq!(c.clusters.n, 1);
    let single = analyse_threats(&s, &sp, 20, Vec2::ZERO, &clustered());
    assert_eq!(analyse(&s, &sp, &c, 20, Vec2::ZERO, &clustered()), single);
}

#[test]
fn each_lane_selects_its_fronts_share_among_the_agents_facing_it() {
    // 36 outer agents on a ring of radius 35, every 10 degrees, all alerted;
    // fronts east and north, 3 units each.
    let pos: Vec<Vec2> = (0..36)
        .map(|k| {
            let a = (10.0 * k as f32).to_radians();
            35.0 * Vec2::new(a.cos(), a.sin())
        })
        .collect();
    let class = vec![OUTER as u32; 36];
    let alert = vec![1u32; 36];
    let mut an = ThreatAnalysis { n_fronts: 2, n_barrier: 6, n_alerted_outer: 36, ..Default::default() };
    an.fronts[0].d_threat = Vec2::X;
    an.fronts[0].n_barrier = 3;
    an.fronts[1].d_threat = Vec2::Y;
    an.fronts[1].n_barrier = 3;
    let (mut barrier, mut keys, mut sector) = (vec![9u32; 36], vec![0u32; 36], vec![0u32; 36]);
    select_barrier(&mut barrier, &mut keys, &mut sector, &pos, &class, &alert, Vec2::ZERO, &an);
    // East (lane 1): the agents at 0, 10 and 350 degrees; north (lane 2): at 80, 90
    // and 100 degrees.
    let units: Vec<(usize, u32)> = barrier.iter().enumerate().filter(|(_, &b)| b != 0).map(|(i, &b)| (i, b)).collect();
    assert_eq!(units, vec![(0, 1), (1, 1), (8, 2), (9, 2), (10, 2), (35, 1)]);
    // The lanes split the ring on the bisectors of the fronts (45 and 225 degrees):
    // 40 degrees faces east, 50 north; 220 degrees faces north (|sin| > |cos|), 230 east.
    let lane_of = |k: usize| sector[k];
    assert_eq!((lane_of(4), lane_of(5), lane_of(22), lane_of(23)), (0, 1, 1, 0));
}

#[test]
fn two_fronts_toml_is_seen_as_two_fronts_until_they_merge_around_the_defense() {
    let sc = Scenario::load(&scenario_path("two_fronts.toml"), &["response.analysis=\"clustered\"".into()]).unwrap();
    let mut sim = CpuSim::new(&sc);
    let mut two = 0;
    for t in 1..=170 {
        let an = sim.step()[0];
        if an.n_fronts >= 2 && an.fronts[1].n_barrier > 0 {
            two += 1;
            // The swarms come from the east and the north along the axes: each
            // front's direction is within 10 degrees of its axis (a swarm spans
            // some 60 degrees when it meets the rings; its centre stays on its axis).
            let near = |d: Vec2, axis: Vec2| d.dot(axis) > 10f32.to_radians().cos();
            let (a, b) = (an.fronts[0].d_threat, an.fronts[1].d_threat);
            assert!(
                (near(a, Vec2::X) && near(b, Vec2::Y)) || (near(a, Vec2::Y) && near(b, Vec2::X)),
                "step {t}: fronts toward {a} and {b}"
            );
            assert_eq!(an.fronts.iter().map(|f| f.n_barrier).sum::<u32>(), an.n_barrier, "step {t}");
            // Every unit belongs to the lane of the front it faces best.
            let a_ = &sim.agents;
            for i in 0..a_.n_defense {
                let b = a_.barrier[i];
                if b != 0 {
                    let r = a_.pos[i].normalize();
                    let own = r.dot(an.fronts[b as usize - 1].d_threat);
                    let other = r.dot(an.fronts[2 - b as usize].d_threat);
                    assert!(own >= other, "step {t}: unit {i} of lane {b} faces the other front better");
                }
            }
        }
    }
    // Measured: the second swarm is perceived from step 128; both fronts hold
    // barrier units from then until the swarms wrap around the rings (~step 188).
    assert!(two >= 35, "two fronts with units at {two} of the first 170 steps");
}

#[test]
fn one_front_runs_exactly_as_the_papers_analysis() {
    // barrier.toml's one swarm never leaves a 20-degree gap among its perceived
    // threats (checked below at every step), so the clustering finds one
    // cluster, and with one cluster the analysis is the paper's: the same run.
    let steps = ["steps=200".to_string(), "output.snapshots=[]".to_string()];
    let single = Scenario::load(&scenario_path("barrier.toml"), &steps).unwrap();
    let mut sets = steps.to_vec();
    sets.push("response.analysis=\"clustered\"".into());
    let clustered = Scenario::load(&scenario_path("barrier.toml"), &sets).unwrap();
    let (mut a, mut b) = (CpuSim::new(&single), CpuSim::new(&clustered));
    for t in 0..200 {
        let (x, y) = (a.step()[0], b.step()[0]);
        assert!(y.n_fronts <= 1, "step {t}: {} fronts", y.n_fronts);
        assert_eq!(x, y, "step {t}");
    }
    assert_eq!(a.agents.pos, b.agents.pos);
}

fn assert_all_ok(reports: &[PassReport], what: &str) {
    let bad: Vec<String> =
        reports.iter().filter(|r| !r.ok).map(|r| format!("{}.{}: {:?}", r.pass, r.buffer, r.diff)).collect();
    assert!(bad.is_empty(), "{what}: beyond tolerance (REL_TOL {REL_TOL}): {bad:?}");
}

#[test]
fn every_pass_agrees_on_two_fronts_clustered() {
    let Some(ctx) = context() else { return };
    let sets = ["response.analysis=\"clustered\"".to_string(), "steps=200".to_string()];
    let sc = Scenario::load(&scenario_path("two_fronts.toml"), &sets).unwrap();
    let mut gpu =
        GpuSim::from_state(&sc, initial_agents(&sc), Leaders::initial(&sc), ctx).unwrap_or_else(|e| panic!("{e}"));
    // Every step from the CPU's state: the clusters' counts, sums and lanes compared
    // (the reduction's and the analysis' scalars, the barrier values exactly).
    let reports = verify_passes(&sc, sc.steps, &mut gpu).unwrap_or_else(|e| panic!("{e}"));
    assert_all_ok(&reports, "two_fronts clustered");
}

#[test]
fn azimuth_bins_agree_on_the_bins_edges() {
    // Threats exactly on the axes (bin edges), a hair either side of the 10-degree
    // edges, and one on the defended point, all perceived (huge detection radii):
    // the GPU's bins, clusters and sums equal the CPU's.
    let Some(ctx) = context() else { return };
    let text = r#"
        name = "edges"
        steps = 1
        [defense]
        counts = [0, 0, 30]
        [placement]
        defense_radius = 30.0
        [response]
        analysis = "clustered"
        cluster_gap = 1
        rho_threat = [150.0, 150.0, 150.0]
        [threat]
        count = 40
    "#;
    let sc = Scenario::from_toml(text, Path::new("edges.toml"), &[]).unwrap();
    let mut agents: Agents = initial_agents(&sc);
    let n_def = agents.n_defense;
    for (j, p) in agents.pos[n_def..].iter_mut().enumerate() {
        let edge = (j % 36) as f32 * 10.0;
        let a = (edge + [0.0, 1e-4, -1e-4][j % 3]).to_radians();
        *p = if j == 39 { Vec2::ZERO } else { (60.0 + j as f32) * Vec2::new(a.cos(), a.sin()) };
    }
    for (j, p) in agents.pos[n_def..n_def + 4].iter_mut().enumerate() {
        *p = 50.0 * [Vec2::X, Vec2::Y, -Vec2::X, -Vec2::Y][j];
    }
    agents.alert[..n_def].iter_mut().for_each(|a| *a = 1);
    let mut gpu = GpuSim::from_state(&sc, agents.clone(), Leaders::initial(&sc), ctx).unwrap();
    let mut cpu = CpuSim::from_state(&sc, agents, Leaders::initial(&sc));
    let (mut tc, mut tg) = (skinswarm::trace::Trace::new(), skinswarm::trace::Trace::new());
    let an = cpu.step_traced(Some(&mut tc))[0];
    gpu.step_traced(Some(&mut tg)).unwrap();
    assert!(an.n_fronts >= 2, "the edge threats form several clusters ({})", an.n_fronts);
    let mut reports = Vec::new();
    skinswarm::verify::compare(&tc, &tg, 0.1, &mut reports);
    assert_all_ok(&reports, "threats on the bins' edges");
    let sums = reports.iter().find(|r| r.pass == "reduce_threats").expect("the sums are compared");
    assert!(sums.ok);
}

/// Members mixing both analyses: two_fronts clustered and single, and the
/// barrier scenario clustered, 160 steps (both fronts perceived from step 128).
fn members() -> Vec<Scenario> {
    let load = |name: &str, analysis: &str| {
        let sets = ["steps=160".into(), "output.snapshots=[]".into(), format!("response.analysis=\"{analysis}\"")];
        Scenario::load(&scenario_path(&format!("{name}.toml")), &sets).unwrap()
    };
    vec![load("two_fronts", "clustered"), load("two_fronts", "single"), load("barrier", "clustered")]
}

#[test]
fn a_clustered_member_of_a_cpu_ensemble_equals_its_run_alone() {
    let members = members();
    let (together, alone) = cpu_together_and_alone(&members);
    for m in 0..members.len() {
        assert_eq!(together[m], alone[m], "member {m} differs from its run alone");
    }
    // The analyses differ, so do the runs.
    assert_ne!(together[0], together[1]);
}

#[test]
fn a_clustered_member_of_a_gpu_ensemble_equals_its_run_alone() {
    let Some(ctx) = context() else { return };
    let members = members();
    let (together, alone) = gpu_together_and_alone(&members, ctx);
    for m in 0..members.len() {
        assert_eq!(together[m], alone[m], "member {m} differs from its run alone on the GPU");
    }
    assert_ne!(together[0], together[1]);
}

#[test]
fn the_clustered_keys_are_validated_with_file_key_and_range() {
    for (line, key) in [("cluster_gap = 0", "response.cluster_gap"), ("max_clusters = 5", "response.max_clusters")] {
        let text = format!("name = \"x\"\n[response]\nanalysis = \"clustered\"\n{line}\n");
        let e = Scenario::from_toml(&text, Path::new("bad.toml"), &[]).unwrap_err().to_string();
        assert!(e.contains("bad.toml") && e.contains(key) && e.contains("an integer in"), "{e}");
    }
    let e = Scenario::from_toml("name = \"x\"\n[response]\nanalysis = \"double\"\n", Path::new("bad.toml"), &[])
        .unwrap_err()
        .to_string();
    assert!(e.contains("bad.toml") && e.contains("single") && e.contains("clustered"), "{e}");
}

#[test]
fn a_clustered_run_writes_its_fronts_and_resumes_exactly() {
    let tmp = tempfile::tempdir().unwrap();
    let path = scenario_path("two_fronts.toml");
    let run = |args: &[&str], out: &str| {
        let o = common::bin()
            .args(["run", "-q", "--backend", "cpu", "--set", "response.analysis=\"clustered\"", "--set", "steps=160"])
            .args(args)
            .arg("--out")
            .arg(tmp.path().join(out))
            .arg(&path)
            .output()
            .unwrap();
        assert!(o.status.success(), "{}", common::stderr(&o));
    };
    run(&["--snapshots=0,150"], "straight");
    let csv = std::fs::read_to_string(tmp.path().join("straight/metrics.csv")).unwrap();
    let header: Vec<&str> = csv.lines().next().unwrap().split(',').collect();
    // 19 columns, 3 per threat group, then the fronts.
    assert_eq!((header.len(), header[25]), (26, "n_fronts"));
    let fronts: Vec<u32> = csv.lines().skip(1).map(|l| l.rsplit(',').next().unwrap().parse().unwrap()).collect();
    assert_eq!(fronts[100], 0, "nothing perceived at step 101");
    assert_eq!(fronts[150], 2, "both swarms perceived, apart, at step 151");
    // Barrier units of both fronts in the snapshot at step 150.
    let snap = std::fs::read_to_string(tmp.path().join("straight/snapshots/step_000150.csv")).unwrap();
    let lanes: std::collections::BTreeSet<&str> = snap.lines().skip(1).map(|l| l.rsplit(',').next().unwrap()).collect();
    assert_eq!(lanes.into_iter().collect::<Vec<_>>(), ["0", "1", "2"]);
    // Stopped at step 140 (two fronts) and resumed: the same files.
    run(&["--steps", "140", "--snapshots=0", "--checkpoint-every", "1000"], "parts");
    let o = common::bin()
        .args(["run", "-q", "--backend", "cpu", "--set", "response.analysis=\"clustered\"", "--set", "steps=160"])
        .args(["--snapshots=0,150", "--resume"])
        .arg(tmp.path().join("parts"))
        .arg(&path)
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", common::stderr(&o));
    assert!(
        common::run_files(&tmp.path().join("straight")) == common::run_files(&tmp.path().join("parts")),
        "resumed run differs"
    );
}

#[test]
fn a_lane_short_of_candidates_hands_its_share_on() {
    use skinswarm::cpu::select_barrier::lane_shares;
    // Shares 3 and 5; every candidate faces front 0: front 0's lane takes all 8.
    assert_eq!(lane_shares([3, 5, 0, 0], [10, 0, 0, 0]), [8, 0, 0, 0]);
    // Lane 1 has 2 of its 5: the other 3 go to lane 0 (the first with spare candidates), then lane 2.
    assert_eq!(lane_shares([4, 5, 1, 0], [5, 2, 9, 0]), [5, 2, 3, 0]);
    // Never more than the candidates, every share given where they suffice.
    assert_eq!(lane_shares([6, 6, 0, 0], [4, 5, 0, 0]), [4, 5, 0, 0]);
    assert_eq!(lane_shares([2, 3, 0, 0], [7, 7, 0, 0]), [2, 3, 0, 0]);
    // The selection: 10 alerted outer agents between -45 and 45 degrees, fronts
    // east (3 units) and west (5): all 10 face east, 8 units in lane 1, the 8 best aligned.
    let pos: Vec<Vec2> = (0..10)
        .map(|k| {
            let a = (-45.0 + 10.0 * k as f32).to_radians();
            35.0 * Vec2::new(a.cos(), a.sin())
        })
        .collect();
    let (class, alert) = (vec![OUTER as u32; 10], vec![1u32; 10]);
    let mut an = ThreatAnalysis { n_fronts: 2, n_barrier: 8, n_alerted_outer: 10, ..Default::default() };
    an.fronts[0].d_threat = Vec2::X;
    an.fronts[0].n_barrier = 3;
    an.fronts[1].d_threat = -Vec2::X;
    an.fronts[1].n_barrier = 5;
    let (mut barrier, mut keys, mut sector) = (vec![0u32; 10], vec![0u32; 10], vec![0u32; 10]);
    select_barrier(&mut barrier, &mut keys, &mut sector, &pos, &class, &alert, Vec2::ZERO, &an);
    // The two outermost (-45 and 45 degrees) are left out.
    assert_eq!(barrier, vec![0, 1, 1, 1, 1, 1, 1, 1, 1, 0]);
}
