//! The CPU backend: each pass is a per-agent kernel in its own file (the twin
//! of `shaders/<pass>.wgsl`), run over all agents in parallel with rayon.
//! Every kernel reads the step's inputs and writes only its own agent's
//! outputs, so results do not depend on the thread count.
//!
//! The step is the list [`crate::step::STEP`]; this file is its CPU runner:
//! [`Member::step`] walks the list with the loop both runners share
//! ([`crate::step::run::run_step`]) and calls each pass's twin (found in the
//! generated registry [`twins`]) over the member's agents ([`CpuSim::step`] steps every member
//! of an ensemble, in parallel). The metrics are computed after the step from
//! [`CpuSim::metric_sums`].

pub mod alpha;
pub mod barrier;
pub mod build_grid;
pub mod contact;
pub mod detect;
pub mod dimension;
pub mod integrate;
pub mod olfati_saber;
pub mod passes;
pub mod propagate;
pub mod reduce_threats;
pub mod select_barrier;
pub mod skin;
pub mod twins;
pub mod view;

// The modules of the twins in their own files (`src/cpu/<pass>.rs` with
// `pub fn <pass>(s: &mut CpuStep)`), declared by build.rs.
include!(concat!(env!("OUT_DIR"), "/twin_modules.rs"));

use glam::Vec2;
use rayon::prelude::*;

use dimension::Model;

use crate::analysis::ThreatAnalysis;
use crate::kernel::params::{GpuParams, MemberLayout};
use crate::obstacle::ObstacleSet;
use crate::scenario::Scenario;
use crate::state::{initial_agents_in, AgentSlices, Agents, Leaders, MemberRange};
use crate::step::run::{run_step, Reduced, Runner};
use crate::step::{Conditions, Extent, Out, Pass};
use crate::trace::{analysis_scalars, record, sums_scalars, trace_entries_of, Trace, TraceData};
use build_grid::Grid;
use passes::{CpuStep, MemberBuffers};
use reduce_threats::{SpreadSums, ThreatSums};
use twins::{step_twins, Twin};

/// The per-run quantities of the parameter translation (moved to the passes layer).
pub use crate::kernel::params::Derived;
pub use view::View;

/// Per-pass wall time of one step, when profiling (no allocation otherwise).
struct Lap {
    last: Option<std::time::Instant>,
    laps: Vec<(&'static str, f64)>,
}

impl Lap {
    fn new(on: bool) -> Self {
        Lap { last: on.then(std::time::Instant::now), laps: Vec::new() }
    }

    fn mark(&mut self, pass: &'static str) {
        if let Some(t) = self.last {
            let now = std::time::Instant::now();
            self.laps.push((pass, (now - t).as_secs_f64()));
            self.last = Some(now);
        }
    }

    fn add_to(self, total: &mut Vec<(&'static str, f64)>) {
        for (name, t) in self.laps {
            match total.iter_mut().find(|e| e.0 == name) {
                Some(e) => e.1 += t,
                None => total.push((name, t)),
            }
        }
    }
}

/// One simulation's context on the CPU backend: its scenario, leaders, grid
/// and every buffer of its step (allocated once). Its agents live in the
/// shared arrays of [`CpuSim`] and reach its step as [`AgentSlices`].
pub struct Member<V: Model = Vec2> {
    /// The scenario.
    pub sc: Scenario,
    /// The kernels' parameters (the same struct as the GPU's `Params`).
    pub params: GpuParams,
    /// Leaders.
    pub leaders: Leaders<V>,
    /// Where the member lies in the shared agent arrays.
    pub range: MemberRange,
    /// The step's buffers.
    bufs: MemberBuffers<V>,
    metric_scratch: Vec<f32>,
    /// External force by original id, added before integration (none: nothing added).
    external: Option<Vec<V>>,
    /// The step's twins in this space, by stage.
    twins: Vec<Option<Twin<V>>>,
    /// Its obstacles and their index (issue 22; empty without `[[obstacles]]`).
    pub obstacles: ObstacleSet,
    /// The reductions in flight to the threat analysis (`network.delay_steps`).
    pub reports: crate::network::ReportRing<V>,
}

/// A simulation on the CPU backend, or an ensemble of independent ones: the
/// agents of every member back to back in one set of arrays (each member laid
/// out as if alone), one [`Member`] context per member. Members interact only
/// with themselves; each member's results are bit-for-bit those of the member
/// run alone.
pub struct CpuSim<V: Model = Vec2> {
    /// Agent state of all members.
    pub agents: Agents<V>,
    /// The members (one for a single simulation).
    pub members: Vec<Member<V>>,
    /// Steps taken so far.
    pub step_index: u32,
    /// The members' ranges (fixed for the run; the slices of each step).
    ranges: Vec<MemberRange>,
    analyses: Vec<ThreatAnalysis<V>>,
    sums: Vec<crate::metrics::MetricSums>,
    /// Time each pass (for `skinswarm bench`; single simulations only).
    pub profile: bool,
    /// Accumulated seconds per pass while `profile` is set.
    pub pass_seconds: Vec<(&'static str, f64)>,
}

impl<V: Model> Member<V> {
    /// The member's neighbour grid (and its lists' counters, for `bench`).
    pub fn grid(&self) -> &Grid<V> {
        &self.bufs.grid
    }

    /// The detection flags of the last step (`detect`'s `sensed`).
    pub fn sensed(&self) -> &[u32] {
        &self.bufs.sensed
    }

    /// The perceived threats' estimated positions of the last step (`detect`'s
    /// `perceived_pos`, written where `sensing.noise_sigma > 0`).
    pub fn perceived_pos(&self) -> &[V] {
        &self.bufs.perceived_pos
    }

    fn new(sc: &Scenario, range: MemberRange, leaders: Leaders<V>) -> Self {
        let (table, coarse) = (Grid::table_size(range.len) as u32, Grid::coarse_size(range.len) as u32);
        let obstacles = ObstacleSet::new(&sc.obstacles, V::DIM);
        let layout = MemberLayout::alone(range.n_defense, range.len, table, coarse).with_obstacles(obstacles.layout);
        Member {
            sc: sc.clone(),
            params: GpuParams::new(sc, &layout),
            obstacles,
            leaders,
            range,
            bufs: MemberBuffers::new(sc, &range),
            metric_scratch: Vec::new(),
            external: None,
            twins: step_twins::<V>(),
            reports: Default::default(),
        }
    }
}

impl CpuSim {
    /// A planar simulation at its initial state ([`CpuSim::new_in`] in the plane).
    pub fn new(sc: &Scenario) -> Self {
        Self::new_in(sc)
    }

    /// A planar ensemble ([`CpuSim::ensemble_in`] in the plane).
    pub fn ensemble(members: &[Scenario]) -> Self {
        Self::ensemble_in(members)
    }
}

impl<V: crate::metrics::MetricSpace> CpuSim<V> {
    /// A simulation at its initial state, in the space of `V`.
    pub fn new_in(sc: &Scenario) -> Self {
        Self::from_state(sc, initial_agents_in(sc), Leaders::initial_in(sc))
    }

    /// A simulation from a given state (used by tests and by `verify`).
    pub fn from_state(sc: &Scenario, agents: Agents<V>, leaders: Leaders<V>) -> Self {
        let range = MemberRange { start: 0, n_defense: agents.n_defense, len: agents.len() };
        Self::assemble(agents, vec![Member::new(sc, range, leaders)])
    }

    /// An ensemble of independent simulations at their initial states, one per
    /// scenario (each with its own parameters, seed and agent counts).
    pub fn ensemble_in(members: &[Scenario]) -> Self {
        let parts: Vec<Agents<V>> = members.iter().map(initial_agents_in).collect();
        let (agents, ranges) = Agents::concat(&parts);
        let members = members.iter().zip(ranges).map(|(sc, r)| Member::new(sc, r, Leaders::initial_in(sc))).collect();
        Self::assemble(agents, members)
    }

    fn assemble(agents: Agents<V>, members: Vec<Member<V>>) -> Self {
        let k = members.len();
        CpuSim {
            agents,
            ranges: members.iter().map(|m| m.range).collect(),
            members,
            step_index: 0,
            analyses: vec![ThreatAnalysis::default(); k],
            sums: vec![crate::metrics::MetricSums::default(); k],
            profile: false,
            pass_seconds: Vec::new(),
        }
    }

    /// The scenario of the first member (of the simulation, when there is one).
    pub fn scenario(&self) -> &Scenario {
        &self.members[0].sc
    }

    /// The leaders of the first member.
    pub fn leaders(&self) -> Leaders<V> {
        self.members[0].leaders
    }

    /// The metric sums of the current state, per member.
    pub fn metric_sums(&mut self) -> &[crate::metrics::MetricSums] {
        if let ([m], [out]) = (&mut self.members[..], &mut self.sums[..]) {
            *out = crate::metrics::metric_sums(&self.agents.as_slices(), m.leaders.q_d, &m.sc, &mut m.metric_scratch);
            return &self.sums;
        }
        let views = self.agents.split_members(&self.ranges);
        self.members.par_iter_mut().zip(views).zip(self.sums.par_iter_mut()).for_each(|((m, a), out)| {
            *out = crate::metrics::metric_sums(&a, m.leaders.q_d, &m.sc, &mut m.metric_scratch);
        });
        &self.sums
    }

    /// Sets member `m`'s external force, by the member's original ids (one
    /// per agent), added to each agent's total force before integration from
    /// the next step on; `None` removes it.
    pub fn set_external_force(&mut self, m: usize, force: Option<Vec<V>>) {
        if let Some(f) = &force {
            assert_eq!(f.len(), self.members[m].range.len, "one external force per agent of the member");
        }
        self.members[m].external = force;
    }

    /// The metric sums computed by the last [`CpuSim::metric_sums`].
    pub fn last_metric_sums(&self) -> &[crate::metrics::MetricSums] {
        &self.sums
    }

    /// Advances one step and returns each member's threat analysis.
    pub fn step(&mut self) -> &[ThreatAnalysis<V>] {
        self.step_traced(None)
    }

    /// Advances one step; with `trace` (single simulations), records every
    /// pass's outputs (the same passes and buffers as the GPU backend's trace).
    pub fn step_traced(&mut self, trace: Option<&mut Trace>) -> &[ThreatAnalysis<V>] {
        let step_index = self.step_index;
        if let ([m], [out]) = (&mut self.members[..], &mut self.analyses[..]) {
            let mut a = self.agents.as_slices();
            let mut lap = Lap::new(self.profile);
            *out = m.step(&mut a, step_index, trace, &mut lap);
            lap.add_to(&mut self.pass_seconds);
        } else {
            assert!(trace.is_none(), "traces are recorded for single simulations");
            let views = self.agents.split_members(&self.ranges);
            self.members
                .par_iter_mut()
                .zip(views)
                .zip(self.analyses.par_iter_mut())
                .for_each(|((m, mut a), out)| *out = m.step(&mut a, step_index, None, &mut Lap::new(false)));
        }
        self.step_index += 1;
        &self.analyses
    }
}

impl<V: Model> Member<V> {
    /// One step of this member over its agents `a`: the step list, by the one
    /// loop of both runners ([`run_step`]).
    fn step(
        &mut self,
        a: &mut AgentSlices<'_, V>,
        step_index: u32,
        trace: Option<&mut Trace>,
        lap: &mut Lap,
    ) -> ThreatAnalysis<V> {
        let mut cond = Conditions::of_step([(&self.sc, &self.params)], step_index, self.external.is_some());
        let s = CpuStep {
            sc: &self.sc,
            p: &self.params,
            leaders: &mut self.leaders,
            a,
            b: &mut self.bufs,
            obstacles: &self.obstacles,
            external: self.external.as_deref(),
            cond,
            trace,
            sums: ThreatSums::default(),
            spread: SpreadSums::default(),
            clusters: Default::default(),
            analysis: ThreatAnalysis::default(),
        };
        let mut run = MemberRun { s, lap, twins: &self.twins, reports: &mut self.reports };
        match run_step(&mut run, &mut cond) {
            Ok(()) => run.s.analysis,
            Err(never) => match never {},
        }
    }
}

/// The CPU's side of the step loop: one member's step, its passes' twins and
/// the profile of its passes.
struct MemberRun<'l, 's, 'a, V: Model> {
    s: CpuStep<'s, 'a, V>,
    lap: &'l mut Lap,
    twins: &'l [Option<Twin<V>>],
    reports: &'l mut crate::network::ReportRing<V>,
}

impl<V: Model> Runner<V> for MemberRun<'_, '_, '_, V> {
    type Error = std::convert::Infallible;

    fn run_pass(&mut self, stage: usize, p: &'static Pass, cond: &Conditions) -> Result<(), Self::Error> {
        self.s.cond = *cond;
        let recorded = self.s.trace.as_ref().map(|t| t.len());
        if let Some(twin) = self.twins[stage] {
            twin(&mut self.s);
        }
        if let Some(from) = recorded {
            check_points(p, cond, &self.s, from);
            trace_pass(p, &mut self.s);
        }
        self.lap.mark(p.name);
        Ok(())
    }

    fn reductions(&mut self, f: &mut dyn FnMut(Reduced<'_, V>)) -> Result<(), Self::Error> {
        let s = &mut self.s;
        f(Reduced {
            sc: s.sc,
            leaders: s.leaders,
            n_defense: s.a.n_defense,
            sums: &s.sums,
            spread: &s.spread,
            clusters: &s.clusters,
            analysis: &mut s.analysis,
            reports: self.reports,
        });
        Ok(())
    }

    fn leaders(&mut self, f: &mut dyn FnMut(&Scenario, &mut Leaders<V>)) {
        f(self.s.sc, self.s.leaders);
    }

    fn analyses(&self) -> &[ThreatAnalysis<V>] {
        std::slice::from_ref(&self.s.analysis)
    }

    fn trace(&mut self) -> Option<&mut Trace> {
        self.s.trace.as_deref_mut()
    }
}

/// Checks that the twin of `p` recorded (from entry `from` of the trace) the
/// trace points its declaration names, in order: a twin that records another
/// point, or none, would make `verify` compare unlike buffers.
fn check_points<V: Model>(p: &Pass, cond: &Conditions, s: &CpuStep<'_, '_, V>, from: usize) {
    let got: Vec<(&str, &str)> =
        s.trace.as_ref().map_or(Vec::new(), |t| t[from..].iter().map(|e| (e.pass, e.buffer)).collect());
    let want = p.points(cond);
    assert_eq!(
        got, want,
        "the CPU twin of pass `{}` recorded other trace points than its entry of STEP declares (CpuStep::point)",
        p.name
    );
}

/// Records what `verify` traces after pass `p`.
fn trace_pass<V: Model>(p: &Pass, s: &mut CpuStep<'_, '_, V>) {
    let n_def = s.a.n_defense;
    let len = |e: Extent, n: usize| if e == Extent::Defense { n_def } else { n };
    for out in p.traces {
        match *out {
            Out::Buf(b, e) => {
                // Every traced buffer has bytes and an element type (checked when compiling).
                if let (Some(bytes), Some(kind)) = (s.buffer_bytes(b), b.kind()) {
                    let bytes = &bytes[..len(e, bytes.len() / kind.bytes::<V>()) * kind.bytes::<V>()];
                    let data = TraceData::of::<V>(kind, bytes);
                    record(&mut s.trace.as_deref_mut(), p.name, b.name(), || data);
                }
            }
            // The GPU's own buffers appear only at trace points, which the twin
            // records itself (`CpuStep::point`).
            Out::Words(..) | Out::Vectors(..) => {}
            Out::Grid => {
                let start = TraceData::U32(s.b.grid.bucket_start.clone());
                let mut trace = s.trace.as_deref_mut();
                record(&mut trace, p.name, "bucket_start", || start);
                trace_entries_of::<V>(&mut trace, &s.b.grid.entries);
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
