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
//! The CPU side is driven here through the step's own loop
//! (`step::run::run_step`) over a `CpuStep<Vec3A>`, as `cpu::Member::step`
//! drives the planar one; the twins are called by pass name (every pass of
//! `STEP`: a missing one fails `the_driver_covers_every_pass`).

use std::convert::Infallible;

use glam::{Vec2, Vec3A};
use skinswarm::analysis::ThreatAnalysis;
use skinswarm::cpu::passes::{self, CpuStep, MemberBuffers};
use skinswarm::gpu::GpuSim;
use skinswarm::kernel::params::{GpuParams, MemberLayout};
use skinswarm::rng::{uniform01, Purpose};
use skinswarm::scenario::Scenario;
use skinswarm::state::{initial_agents, Agents, Leaders, MemberRange};
use skinswarm::step::run::{run_step, Reduced, Runner};
use skinswarm::step::{Conditions, Extent, Out, Pass, Stage, STEP};
use skinswarm::trace::{analysis_scalars, record, sums_scalars, trace_entries_of, Trace, TraceData};
use skinswarm::verify::{compare, PassReport};

mod common;

/// A CPU twin at `Vec3A`.
type Twin3 = fn(&mut CpuStep<'_, '_, Vec3A>);

/// The twin of pass `name` at `Vec3A`.
fn twin3(name: &str) -> Option<Twin3> {
    Some(match name {
        "build_grid" => passes::build_grid::<Vec3A>,
        "detect" => passes::detect::<Vec3A>,
        "propagate" => passes::propagate::<Vec3A>,
        "reduce_threats" => passes::reduce_threats::<Vec3A>,
        "select_barrier" => passes::select_barrier::<Vec3A>,
        "alpha" => passes::alpha::<Vec3A>,
        "skin" => passes::skin::<Vec3A>,
        "barrier" => passes::barrier::<Vec3A>,
        "olfati_saber" => passes::olfati_saber::<Vec3A>,
        "barrier_reaction" => passes::barrier_reaction::<Vec3A>,
        "contact" => passes::contact::<Vec3A>,
        "integrate" => passes::integrate::<Vec3A>,
        _ => return None,
    })
}

#[test]
fn the_driver_covers_every_pass() {
    for stage in STEP {
        if let Stage::Pass(p) = stage {
            assert!(twin3(p.name).is_some(), "no 3-D twin for pass {}", p.name);
        }
    }
}

/// The CPU's side of the step loop at `Vec3A` (what `cpu::MemberRun` is in 2-D).
struct Cpu3<'s, 'a> {
    s: CpuStep<'s, 'a, Vec3A>,
    /// The reports in flight to the analysis (empty: the scenarios here have an ideal network).
    reports: skinswarm::network::ReportRing<Vec3A>,
}

impl Runner<Vec3A> for Cpu3<'_, '_> {
    type Error = Infallible;

    fn run_pass(&mut self, _stage: usize, p: &'static Pass, cond: &Conditions) -> Result<(), Infallible> {
        self.s.cond = *cond;
        twin3(p.name).unwrap_or_else(|| panic!("no twin for {}", p.name))(&mut self.s);
        if self.s.trace.is_some() {
            trace_pass(p, &mut self.s);
        }
        Ok(())
    }

    fn reductions(&mut self, f: &mut dyn FnMut(Reduced<'_, Vec3A>)) -> Result<(), Infallible> {
        let s = &mut self.s;
        f(Reduced {
            sc: s.sc,
            leaders: s.leaders,
            n_defense: s.a.n_defense,
            sums: &s.sums,
            spread: &s.spread,
            clusters: &s.clusters,
            analysis: &mut s.analysis,
            reports: &mut self.reports,
        });
        Ok(())
    }

    fn leaders(&mut self, f: &mut dyn FnMut(&Scenario, &mut Leaders<Vec3A>)) {
        f(self.s.sc, self.s.leaders);
    }

    fn analyses(&self) -> &[ThreatAnalysis<Vec3A>] {
        std::slice::from_ref(&self.s.analysis)
    }

    fn trace(&mut self) -> Option<&mut Trace> {
        self.s.trace.as_deref_mut()
    }
}

/// What `verify` traces after pass `p` (as the planar CPU runner records it).
fn trace_pass(p: &Pass, s: &mut CpuStep<'_, '_, Vec3A>) {
    let n_def = s.a.n_defense;
    for out in p.traces {
        match *out {
            Out::Buf(b, e) => {
                let (Some(bytes), Some(kind)) = (s.buffer_bytes(b), b.kind()) else { continue };
                let elem = kind.bytes::<Vec3A>();
                let n = if e == Extent::Defense { n_def } else { bytes.len() / elem };
                let data = TraceData::of::<Vec3A>(kind, &bytes[..n * elem]);
                record(&mut s.trace.as_deref_mut(), p.name, b.name(), || data);
            }
            Out::Words(..) | Out::Vectors(..) => {}
            Out::Grid => {
                let start = TraceData::U32(s.b.grid.bucket_start.clone());
                let mut trace = s.trace.as_deref_mut();
                record(&mut trace, p.name, "bucket_start", || start);
                trace_entries_of::<Vec3A>(&mut trace, &s.b.grid.entries);
            }
            Out::Sums => {
                let data = sums_scalars(&s.sums, &s.spread, &s.clusters);
                record(&mut s.trace.as_deref_mut(), p.name, "sums", || data);
            }
            Out::Analysis => {
                let data = analysis_scalars(&s.analysis);
                record(&mut s.trace.as_deref_mut(), p.name, "analysis", || data);
            }
        }
    }
}

/// One member's CPU simulation at `Vec3A`.
struct Cpu3Sim {
    sc: Scenario,
    params: GpuParams,
    agents: Agents<Vec3A>,
    leaders: Leaders<Vec3A>,
    bufs: MemberBuffers<Vec3A>,
    step_index: u32,
}

impl Cpu3Sim {
    fn new(sc: &Scenario, agents: Agents<Vec3A>, leaders: Leaders<Vec3A>) -> Self {
        let range = MemberRange { start: 0, n_defense: agents.n_defense, len: agents.len() };
        let (table, coarse) = (
            skinswarm::cpu::build_grid::Grid::table_size(range.len) as u32,
            skinswarm::cpu::build_grid::Grid::coarse_size(range.len) as u32,
        );
        let params = GpuParams::new(sc, &MemberLayout::alone(range.n_defense, range.len, table, coarse));
        Cpu3Sim { sc: sc.clone(), params, agents, leaders, bufs: MemberBuffers::new(sc, &range), step_index: 0 }
    }

    /// One step, traced into `trace` when given; returns the analysis.
    fn step(&mut self, trace: Option<&mut Trace>) -> ThreatAnalysis<Vec3A> {
        let mut cond = Conditions::of_step([(&self.sc, &self.params)], self.step_index, false);
        let mut a = self.agents.as_slices();
        let s = CpuStep {
            sc: &self.sc,
            p: &self.params,
            leaders: &mut self.leaders,
            a: &mut a,
            b: &mut self.bufs,
            external: None,
            cond,
            trace,
            sums: Default::default(),
            spread: Default::default(),
            clusters: Default::default(),
            analysis: Default::default(),
        };
        let mut run = Cpu3 { s, reports: Default::default() };
        match run_step(&mut run, &mut cond) {
            Ok(()) => {}
            Err(never) => match never {},
        }
        let an = run.s.analysis;
        self.step_index += 1;
        an
    }
}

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
    let mut cpu = Cpu3Sim::new(&sc, agents.clone(), leaders);
    let mut gpu = GpuSim::<Vec3A>::from_state(&sc, agents, leaders, ctx).unwrap_or_else(|e| panic!("{e}"));
    let m_min =
        sc.defense.mass.iter().copied().chain(sc.threat_groups().iter().map(|t| t.mass)).fold(f32::INFINITY, f32::min);
    let dt_over_m = (sc.dt / m_min) as f64;
    let mut reports: Vec<PassReport> = Vec::new();
    let (mut max_barrier, mut max_alerted, mut push_z) = (0u32, 0usize, 0.0f32);
    for _ in 0..STEPS {
        gpu.set_state(&cpu.agents, cpu.leaders, cpu.step_index).unwrap_or_else(|e| panic!("{e}"));
        let (mut tc, mut tg) = (Trace::new(), Trace::new());
        let an = cpu.step(Some(&mut tc));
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
    // Every pass of the step was compared, on 3-D vectors.
    for stage in STEP {
        if let Stage::Pass(p) = stage {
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
    let mut cpu = Cpu3Sim::new(&sc, agents.clone(), leaders);
    let mut gpu = GpuSim::<Vec3A>::from_state(&sc, agents, leaders, ctx).unwrap_or_else(|e| panic!("{e}"));
    let mut drur_seen = 0;
    for target in [0u32, 25, 40] {
        while cpu.step_index < target {
            cpu.step(None);
        }
        gpu.set_state(&cpu.agents, cpu.leaders, cpu.step_index).unwrap_or_else(|e| panic!("{e}"));
        let g = gpu.metric_sums().unwrap_or_else(|e| panic!("{e}"))[0];
        let c = reference(&sc, &cpu.agents, cpu.leaders.q_d);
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
