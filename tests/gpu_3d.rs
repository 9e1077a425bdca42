//! The GPU backend in 3-D (`GpuSim<Vec3A>`) against the CPU twins at `Vec3A`,
//! pass by pass, from a state built by hand: `scenarios/barrier.toml`'s
//! initial agents lifted into space with a z scatter from `skinswarm::rng`,
//! the threat swarm brought in close above the defense and its leader coming
//! in with elevation (toward the waypoint at the origin). Every pass's traced
//! buffers agree within `verify`'s stated tolerances (integers exactly, floats
//! to `REL_TOL` of the buffer's scale, src/verify.rs), and the state really is
//! 3-D: alerts spread, the barrier forms and pushes along z. The 3-D metric
//! sums on the GPU equal the CPU reference of the split's definitions.
//!
//! The CPU side is the library's own `CpuSim<Vec3A>` from the same state
//! (`CpuSim::from_state`), stepped with its trace (`step_traced`), as `verify`
//! drives it: every pass of `STEP` has its twin at `Vec3A` (build.rs's
//! registry), and every pass is compared (asserted below).

use glam::{Vec2, Vec3A};
use skinswarm::cpu::CpuSim;
use skinswarm::gpu::GpuSim;
use skinswarm::rng::{uniform01, Purpose};
use skinswarm::scenario::Scenario;
use skinswarm::state::{initial_agents, Agents, Leaders};
use skinswarm::step::{Stage, When, STEP};
use skinswarm::trace::{Trace, TraceData};
use skinswarm::verify::{compare, PassReport};

mod common;

/// Elevation of the threat swarm's centre above the defense's plane.
const ELEVATION: f32 = 24.0;

/// `barrier.toml` lifted into space: the defense scattered over `|z| <= 6`,
/// the threat swarm moved in to x = 62 at z = ELEVATION (scattered over
/// +-8), its leader there too, heading for the waypoint at the origin.
fn lifted_barrier() -> (Scenario, Agents<Vec3A>, Leaders<Vec3A>) {
    let sc = Scenario::load(&common::scenario_path("barrier.toml"), &[]).unwrap_or_else(|e| panic!("{e}"));
    let flat = initial_agents(&sc);
    let l2 = Leaders::initial(&sc);
    let shift = Vec2::new(62.0, 0.0) - l2.threat[0].q;
    let mut a = Agents::<Vec3A>::filled(flat.len(), flat.n_defense);
    for i in 0..flat.len() {
        // A z in [-1, 1) per agent from the counter-based streams (another seed than placement's).
        let z = 2.0 * uniform01(sc.seed ^ 0x3d3d, i as u32, Purpose::PlaceRadius) - 1.0;
        let p = flat.pos[i];
        a.pos[i] = if i < flat.n_defense {
            Vec3A::new(p.x, p.y, 6.0 * z)
        } else {
            let q = p + shift;
            Vec3A::new(q.x, q.y, ELEVATION + 8.0 * z)
        };
        a.vel[i] = Vec3A::new(flat.vel[i].x, flat.vel[i].y, 0.0);
        a.class[i] = flat.class[i];
        a.alert[i] = flat.alert[i];
        a.barrier[i] = flat.barrier[i];
        a.orig_id[i] = flat.orig_id[i];
    }
    let lift = |v: Vec2, z: f32| Vec3A::new(v.x, v.y, z);
    let mut leaders = Leaders::<Vec3A> {
        q_d: lift(l2.q_d, 0.0),
        p_d: lift(l2.p_d, 0.0),
        threat: Default::default(),
        n_groups: l2.n_groups,
    };
    let t = &mut leaders.threat[0];
    t.q = lift(l2.threat[0].q + shift, ELEVATION);
    t.p = -t.q.normalize() * sc.threat_groups()[0].leader_speed;
    t.next_waypoint = l2.threat[0].next_waypoint;
    t.wait = l2.threat[0].wait;
    (sc, a, leaders)
}

/// Steps compared: the threat reaches the outer ring, alerts spread and the
/// barrier acts within them (asserted below).
const STEPS: u32 = 40;

#[test]
fn the_3d_step_equals_the_cpu_twins_pass_by_pass() {
    let Some(ctx) = common::context() else { return };
    let (sc, agents, leaders) = lifted_barrier();
    let mut cpu = CpuSim::<Vec3A>::from_state(&sc, agents.clone(), leaders);
    let mut gpu = GpuSim::<Vec3A>::from_state(&sc, agents, leaders, ctx).unwrap_or_else(|e| panic!("{e}"));
    let m_min =
        sc.defense.mass.iter().copied().chain(sc.threat_groups().iter().map(|t| t.mass)).fold(f32::INFINITY, f32::min);
    let dt_over_m = (sc.dt / m_min) as f64;
    let mut reports: Vec<PassReport> = Vec::new();
    let (mut max_barrier, mut max_alerted, mut push_z) = (0u32, 0usize, 0.0f32);
    for _ in 0..STEPS {
        gpu.set_state(&cpu.agents, cpu.leaders(), cpu.step_index).unwrap_or_else(|e| panic!("{e}"));
        let (mut tc, mut tg) = (Trace::new(), Trace::new());
        let an = cpu.step_traced(Some(&mut tc))[0];
        let an_gpu = gpu.step_traced(Some(&mut tg)).unwrap_or_else(|e| panic!("{e}"))[0];
        compare(&tc, &tg, dt_over_m, &mut reports);
        assert_eq!(an.n_barrier, an_gpu.n_barrier, "the analyses' barrier sizes");
        max_barrier = max_barrier.max(an.n_barrier);
        max_alerted = max_alerted.max(cpu.agents.alert.iter().filter(|&&a| a != 0).count());
        if let Some(e) = tc.iter().find(|e| e.pass == "barrier" && e.buffer == "push") {
            if let TraceData::Vec3(v) = &e.data {
                push_z = v.iter().fold(push_z, |m, p| m.max(p.z.abs()));
            }
        }
    }
    let bad: Vec<&PassReport> = reports.iter().filter(|r| !r.ok).collect();
    assert!(bad.is_empty(), "beyond verify's tolerances in 3-D: {bad:#?}");
    // Every pass of the model's step was compared, on 3-D vectors: all but
    // the passes of features this scenario leaves off (obstacles, and those
    // gated on a parameter that is zero here: issue 22's extensions).
    for stage in STEP {
        if let Stage::Pass(p) = stage {
            if matches!(p.when, When::Obstacles | When::NonZero(_)) {
                continue;
            }
            assert!(reports.iter().any(|r| r.pass == p.name), "pass {} was not compared", p.name);
        }
    }
    assert!(reports.iter().any(|r| r.pass == "integrate" && r.buffer == "pos" && r.diff.len > 0));
    // The comparison covered a real 3-D engagement.
    assert!(max_alerted > 20, "alerts spread ({max_alerted} alerted)");
    assert!(max_barrier > 0, "the barrier formed");
    assert!(push_z > 0.0, "the barrier pushes along z");
}

/// Whether `a` and `b` agree to `rel` of `scale` (f32 tree sums against f64).
fn close(a: f64, b: f64, rel: f64, scale: f64) -> bool {
    (a - b).abs() <= rel * scale.max(1.0)
}

/// The 3-D metric sums of the split's definitions (SPLIT-S9.md), computed
/// here from the state directly in f64: the shells' counts and sums, the
/// core, the threats' sums with z, the DRUR cone `dot(e, dir) >= |e| |dir|
/// cos(half)` in f32 as written, Psi_angular's counts in the Leopardi
/// partition of `M_k = max(1, round(n_k / 4))` regions (`Sphere::new(M_k)`).
fn reference(sc: &Scenario, a: &Agents<Vec3A>, q: Vec3A) -> skinswarm::metrics::MetricSums {
    use skinswarm::cpu::reduce_threats::sphere::Sphere;
    let mut s = skinswarm::metrics::MetricSums::default();
    let n_def = a.n_defense;
    let w = sc.skin.w_skin;
    for i in 0..n_def {
        let k = a.class[i] as usize;
        let r = (a.pos[i] - q).length();
        let d = (r - sc.skin.r_target[k]).abs();
        s.in_band += (d <= w) as u32;
        s.in_strict += (d <= 0.5 * w) as u32;
        s.sum_r[k] += r as f64;
        s.sum_r2[k] += r as f64 * r as f64;
        s.n_barrier += (a.barrier[i] != 0) as u32;
    }
    let core2 = sc.metrics.core_radius * sc.metrics.core_radius;
    for j in n_def..a.len() {
        let inside = ((a.pos[j] - q).length_squared() < core2) as u32;
        s.core += inside;
        s.group_core[(a.class[j] - skinswarm::params::THREAT_CLASS) as usize] += inside;
        for c in 0..3 {
            s.threat_sum_pos[c] += a.pos[j][c] as f64;
            s.threat_sum_vel[c] += a.vel[j][c] as f64;
        }
    }
    let n_threat = a.len() - n_def;
    let centre = Vec3A::from_array(std::array::from_fn(|c| (s.threat_sum_pos[c] / n_threat as f64) as f32));
    let dir = centre - q;
    let cos_half = sc.metrics.drur_half_angle_deg.to_radians().cos();
    s.drur_count = (0..n_def)
        .filter(|&i| {
            let e = a.pos[i] - q;
            a.alert[i] != 0 && e.dot(dir) >= e.length() * dir.length() * cos_half
        })
        .count() as u32;
    for k in 0..skinswarm::params::NUM_CLASSES {
        let members: Vec<usize> = (0..n_def).filter(|&i| a.class[i] as usize == k).collect();
        let m = ((members.len() as f64 / 4.0).round() as usize).max(1);
        assert!(m >= 3, "the case's classes all have partitions of at least 3 regions");
        let sphere = Sphere::new(m);
        let mut counts = vec![0u32; m];
        for &i in &members {
            counts[sphere.bin(a.pos[i] - q) as usize] += 1;
        }
        let mean = members.len() as f64 / m as f64;
        s.gap_dev2[k] = counts.iter().map(|&c| (c as f64 - mean).powi(2)).sum();
    }
    s
}

#[test]
fn the_3d_metric_sums_on_the_gpu_equal_the_reference() {
    let Some(ctx) = common::context() else { return };
    let (sc, agents, leaders) = lifted_barrier();
    let mut cpu = CpuSim::<Vec3A>::from_state(&sc, agents.clone(), leaders);
    let mut gpu = GpuSim::<Vec3A>::from_state(&sc, agents, leaders, ctx).unwrap_or_else(|e| panic!("{e}"));
    let mut drur_seen = 0;
    for target in [0u32, 25, 40] {
        while cpu.step_index < target {
            cpu.step();
        }
        gpu.set_state(&cpu.agents, cpu.leaders(), cpu.step_index).unwrap_or_else(|e| panic!("{e}"));
        let g = gpu.metric_sums().unwrap_or_else(|e| panic!("{e}"))[0];
        let c = reference(&sc, &cpu.agents, cpu.leaders().q_d);
        // Integers exactly (the same f32 tests; the GPU's length may differ in
        // the last ulp, which no agent of these states sits on).
        let ints = |s: &skinswarm::metrics::MetricSums| {
            (s.in_band, s.in_strict, s.core, s.group_core, s.n_barrier, s.drur_count, s.non_finite)
        };
        assert_eq!(
            ints(&g),
            ints(&c),
            "step {target}: in_band, in_strict, core, group_core, n_barrier, drur, non_finite"
        );
        // Psi_angular's region counts: the same bins, so the same f64 sums.
        assert_eq!(g.gap_dev2, c.gap_dev2, "step {target}: gap_dev2");
        // Float sums: the GPU's f32 tree against the f64 sum. A sum of n
        // positive f32 terms by halving strides has a relative error below
        // ~log2(n) ulp (n = 126: 7 x 6e-8); 1e-5 leaves a wide margin.
        for k in 0..skinswarm::params::NUM_CLASSES {
            assert!(close(g.sum_r[k], c.sum_r[k], 1e-5, c.sum_r[k]), "step {target} sum_r[{k}]");
            assert!(close(g.sum_r2[k], c.sum_r2[k], 1e-5, c.sum_r2[k]), "step {target} sum_r2[{k}]");
        }
        // Signed sums cancel: the scale is the sum of magnitudes, bounded by
        // n times the largest (126 threats within ~100 of the origin, speeds ~20).
        for d in 0..3 {
            assert!(close(g.threat_sum_pos[d], c.threat_sum_pos[d], 1e-5, 126.0 * 100.0), "step {target} pos[{d}]");
            assert!(close(g.threat_sum_vel[d], c.threat_sum_vel[d], 1e-5, 126.0 * 20.0), "step {target} vel[{d}]");
        }
        assert!(c.threat_sum_pos[2] > 0.0, "the threats are above the plane");
        drur_seen += c.drur_count;
    }
    assert!(drur_seen > 0, "the DRUR cone counted alerted defenders");
}

#[test]
fn the_clustered_analysis_in_3d_is_refused_naming_the_key() {
    let Some(ctx) = common::context() else { return };
    let (mut sc, agents, leaders) = lifted_barrier();
    sc.response.analysis = skinswarm::params::Analysis::Clustered;
    let err = match GpuSim::<Vec3A>::from_state(&sc, agents, leaders, ctx) {
        Err(e) => e.to_string(),
        Ok(_) => panic!("the GPU ran the clustered analysis in 3-D"),
    };
    assert!(err.contains("response.analysis") && err.contains("2-D only"), "{err}");
}
