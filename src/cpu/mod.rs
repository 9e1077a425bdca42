//! The CPU backend: each pass is a per-agent kernel in its own file (the twin
//! of `shaders/<pass>.wgsl`), run over all agents in parallel with rayon.
//! Every kernel reads the step's inputs and writes only its own agent's
//! outputs, so results do not depend on the thread count.
//!
//! The whole step of one simulation is `Member::step` ([`CpuSim::step`] steps
//! every member of an ensemble, in parallel):
//!
//! ```text
//! build_grid [-> renumbering every grid.reorder_every steps]
//!   -> detect -> propagate -> reduce_threats               (sensing)
//! analyse_threats                                          (threat analysis, shared)
//! select_barrier -> alpha -> skin -> barrier               (response, defense forces)
//!   -> olfati_saber -> barrier_reaction -> contact         (threat forces, contact)
//!   -> integrate
//! ```
//!
//! The traditional model runs build_grid, olfati_saber (both groups), contact
//! and integrate only. The metrics are computed after the step from
//! [`CpuSim::metric_sums`].

pub mod alpha;
pub mod barrier;
pub mod build_grid;
pub mod contact;
pub mod detect;
pub mod integrate;
pub mod olfati_saber;
pub mod propagate;
pub mod reduce_threats;
pub mod select_barrier;
pub mod skin;

use glam::Vec2;
use rayon::prelude::*;

use crate::analysis::{analyse_threats, centroid, ThreatAnalysis};
use crate::kernel::params::{GpuParams, MemberLayout};
use crate::params::DefenseModel;
use crate::scenario::Scenario;
use crate::state::{initial_agents, AgentSlices, Agents, Leaders, MemberRange};
use crate::trace::{analysis_scalars, record, sums_scalars, trace_entries, Trace, TraceData};
use barrier::{BarrierOut, NO_TARGET};
use build_grid::{build_grid_with, reorder_agents, Grid, PAR_CHUNK};
use reduce_threats::{reduce_spread, reduce_threats};

/// The per-run quantities of the parameter translation (moved to the passes layer).
pub use crate::kernel::params::Derived;

/// Read-only inputs of a step's kernels.
pub struct View<'a> {
    /// The parameters (the WGSL `Params`, one translation of the scenario).
    pub p: &'a GpuParams,
    /// Positions at the start of the step.
    pub pos: &'a [Vec2],
    /// Velocities at the start of the step.
    pub vel: &'a [Vec2],
    /// Classes.
    pub class: &'a [u32],
    /// Number of defense agents.
    pub n_defense: usize,
    /// The grid built from `pos`.
    pub grid: &'a Grid,
    /// Leaders at the start of the step.
    pub leaders: Leaders,
}

/// Runs `f(i)` for every index and stores the result in `out[i]`, in parallel.
fn par_map<T: Send>(out: &mut [T], f: impl Fn(usize) -> T + Sync) {
    out.par_iter_mut().with_min_len(PAR_CHUNK).enumerate().for_each(|(i, o)| *o = f(i));
}

/// Runs `f(i)` for every index and adds the result to `out[i]`, in parallel.
fn par_add(out: &mut [Vec2], f: impl Fn(usize) -> Vec2 + Sync) {
    out.par_iter_mut().with_min_len(PAR_CHUNK).enumerate().for_each(|(i, o)| *o += f(i));
}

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
pub struct Member {
    /// The scenario.
    pub sc: Scenario,
    /// The kernels' parameters (the same struct as the GPU's `Params`).
    pub params: GpuParams,
    /// Leaders.
    pub leaders: Leaders,
    /// Where the member lies in the shared agent arrays.
    pub range: MemberRange,
    grid: Grid,
    sensed: Vec<u32>,
    keys: Vec<u32>,
    reduce_scratch: Vec<Vec2>,
    force: Vec<Vec2>,
    barrier_out: Vec<BarrierOut>,
    target: Vec<u32>,
    push: Vec<Vec2>,
    new_state: Vec<(Vec2, Vec2)>,
    metric_scratch: Vec<f32>,
    reorder_scratch: Vec<u8>,
    /// External force by original id, added before integration (none: nothing added).
    external: Option<Vec<Vec2>>,
}

/// A simulation on the CPU backend, or an ensemble of independent ones: the
/// agents of every member back to back in one set of arrays (each member laid
/// out as if alone), one [`Member`] context per member. Members interact only
/// with themselves; each member's results are bit-for-bit those of the member
/// run alone.
pub struct CpuSim {
    /// Agent state of all members.
    pub agents: Agents,
    /// The members (one for a single simulation).
    pub members: Vec<Member>,
    /// Steps taken so far.
    pub step_index: u32,
    /// The members' ranges (fixed for the run; the slices of each step).
    ranges: Vec<MemberRange>,
    analyses: Vec<ThreatAnalysis>,
    sums: Vec<crate::metrics::MetricSums>,
    /// Time each pass (for `skinswarm bench`; single simulations only).
    pub profile: bool,
    /// Accumulated seconds per pass while `profile` is set.
    pub pass_seconds: Vec<(&'static str, f64)>,
}

impl Member {
    fn new(sc: &Scenario, range: MemberRange, leaders: Leaders) -> Self {
        let (n, n_def) = (range.len, range.n_defense);
        Member {
            sc: sc.clone(),
            params: GpuParams::new(
                sc,
                &MemberLayout::alone(n_def, n, Grid::table_size(n) as u32, Grid::coarse_size(n) as u32),
            ),
            leaders,
            range,
            grid: Grid::with_coarse(n, sc.cell_size(), sc.coarse_cell_size()),
            sensed: vec![0; n],
            keys: vec![0; n_def],
            reduce_scratch: Vec::new(),
            force: vec![Vec2::ZERO; n],
            barrier_out: vec![BarrierOut::default(); n_def],
            target: vec![NO_TARGET; n_def],
            push: vec![Vec2::ZERO; n_def],
            new_state: vec![(Vec2::ZERO, Vec2::ZERO); n],
            metric_scratch: Vec::new(),
            reorder_scratch: Vec::new(),
            external: None,
        }
    }
}

impl CpuSim {
    /// A simulation at its initial state.
    pub fn new(sc: &Scenario) -> Self {
        Self::from_state(sc, initial_agents(sc), Leaders::initial(sc))
    }

    /// A simulation from a given state (used by tests and by `verify`).
    pub fn from_state(sc: &Scenario, agents: Agents, leaders: Leaders) -> Self {
        let range = MemberRange { start: 0, n_defense: agents.n_defense, len: agents.len() };
        Self::assemble(agents, vec![Member::new(sc, range, leaders)])
    }

    /// An ensemble of independent simulations at their initial states, one per
    /// scenario (each with its own parameters, seed and agent counts).
    pub fn ensemble(members: &[Scenario]) -> Self {
        let parts: Vec<Agents> = members.iter().map(initial_agents).collect();
        let (agents, ranges) = Agents::concat(&parts);
        let members = members.iter().zip(ranges).map(|(sc, r)| Member::new(sc, r, Leaders::initial(sc))).collect();
        Self::assemble(agents, members)
    }

    fn assemble(agents: Agents, members: Vec<Member>) -> Self {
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
    pub fn leaders(&self) -> Leaders {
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
    pub fn set_external_force(&mut self, m: usize, force: Option<Vec<Vec2>>) {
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
    pub fn step(&mut self) -> &[ThreatAnalysis] {
        self.step_traced(None)
    }

    /// Advances one step; with `trace` (single simulations), records every
    /// pass's outputs (the same passes and buffers as the GPU backend's trace).
    pub fn step_traced(&mut self, trace: Option<&mut Trace>) -> &[ThreatAnalysis] {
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

impl Member {
    /// One step of this member over its agents `a`.
    fn step(
        &mut self,
        a: &mut AgentSlices<'_>,
        step_index: u32,
        mut trace: Option<&mut Trace>,
        lap: &mut Lap,
    ) -> ThreatAnalysis {
        let sc = &self.sc;
        let n_def = a.n_defense;
        let adaptive = sc.model == DefenseModel::Adaptive;

        // Sensing.
        let every = sc.grid.reorder_every;
        let renumber = every > 0 && step_index % every == 0;
        build_grid_with(&mut self.grid, a.pos, n_def, renumber || trace.is_some());
        if renumber {
            reorder_agents(&mut self.grid, a, &mut self.reorder_scratch);
        }
        record(&mut trace, "build_grid", "bucket_start", || TraceData::U32(self.grid.bucket_start.clone()));
        trace_entries(&mut trace, &self.grid.entries);
        lap.mark("build_grid");
        // Dense-order copies of the velocities and classes for the force passes.
        self.grid.gather_agents(a.vel, a.class);
        // The kernels' read-only inputs (a macro: the borrows stay per field).
        macro_rules! view {
            () => {
                View {
                    p: &self.params,
                    pos: a.pos,
                    vel: a.vel,
                    class: a.class,
                    n_defense: n_def,
                    grid: &self.grid,
                    leaders: self.leaders,
                }
            };
        }
        let mut view = view!();
        let mut analysis = ThreatAnalysis::default();
        if adaptive {
            let alert = &*a.alert;
            par_map(&mut self.sensed, |i| detect::detect(i, &view, alert));
            // Where the step's sensed flags are, for propagate's early exit.
            self.grid.index_flags(&self.sensed);
            view = view!();
            record(&mut trace, "detect", "sensed", || TraceData::U32(self.sensed.clone()));
            lap.mark("detect");
            let sensed = &self.sensed;
            par_map(&mut a.alert[..n_def], |i| propagate::propagate(i, &view, sensed));
            record(&mut trace, "propagate", "alert", || TraceData::U32(a.alert[..n_def].to_vec()));
            lap.mark("propagate");

            // Threat analysis (shared with every backend).
            let sums = reduce_threats(a.pos, a.class, a.alert, sensed, n_def, &mut self.reduce_scratch);
            let p_c = centroid(&sums).unwrap_or(Vec2::ZERO);
            let spread = reduce_spread(a.pos, sensed, n_def, p_c, &mut self.reduce_scratch);
            record(&mut trace, "reduce_threats", "sums", || sums_scalars(&sums, &spread));
            analysis = analyse_threats(&sums, &spread, n_def, self.leaders.q_d, &sc.response);
            record(&mut trace, "analyse_threats", "analysis", || analysis_scalars(&analysis));
            lap.mark("reduce_threats");

            // Response.
            select_barrier::select_barrier(
                &mut a.barrier[..n_def],
                &mut self.keys,
                a.pos,
                a.class,
                a.alert,
                self.leaders.q_d,
                analysis.d_threat,
                analysis.n_barrier,
                sums.n_alerted_outer,
            );
            record(&mut trace, "select_barrier", "barrier", || TraceData::U32(a.barrier[..n_def].to_vec()));
            lap.mark("select_barrier");

            // Forces on the defense.
            let f_def = &mut self.force[..n_def];
            par_map(f_def, |i| alpha::alpha(i, &view));
            record(&mut trace, "alpha", "force", || TraceData::Vec2(f_def.to_vec()));
            lap.mark("alpha");
            if sc.skin.enabled {
                par_add(f_def, |i| skin::skin(i, &view));
                record(&mut trace, "skin", "force", || TraceData::Vec2(f_def.to_vec()));
                lap.mark("skin");
            }
            let barrier_bits = &*a.barrier;
            par_map(&mut self.barrier_out, |i| barrier::barrier(i, &view, &analysis, barrier_bits));
            for (i, b) in self.barrier_out.iter().enumerate() {
                f_def[i] += b.force;
                self.target[i] = b.target;
                self.push[i] = b.push;
            }
            record(&mut trace, "barrier", "force", || TraceData::Vec2(f_def.to_vec()));
            record(&mut trace, "barrier", "target", || TraceData::U32(self.target.clone()));
            record(&mut trace, "barrier", "push", || TraceData::Vec2(self.push.clone()));
            lap.mark("barrier");
        }
        // The Olfati-Saber law: the threats, and the defense in the traditional model.
        let first = if adaptive { n_def } else { 0 };
        par_map(&mut self.force[first..], |j| olfati_saber::olfati_saber(j + first, &view));
        record(&mut trace, "olfati_saber", "force", || TraceData::Vec2(self.force.clone()));
        lap.mark("olfati_saber");
        // The reactions of the barrier units' pushes (none without barrier units).
        if adaptive && analysis.n_barrier > 0 {
            let (target, push) = (&self.target, &self.push);
            par_add(&mut self.force[n_def..], |j| barrier::barrier_reaction(j + n_def, &view, target, push));
            record(&mut trace, "barrier_reaction", "force", || TraceData::Vec2(self.force.clone()));
            lap.mark("barrier_reaction");
        }
        // Contact between the groups (both ends).
        par_add(&mut self.force, |i| contact::contact(i, &view));
        record(&mut trace, "contact", "force", || TraceData::Vec2(self.force.clone()));
        lap.mark("contact");

        // Integration.
        let force = &self.force;
        let (external, orig_id) = (self.external.as_deref(), &*a.orig_id);
        par_map(&mut self.new_state, |i| {
            let f = match external {
                Some(e) => integrate::with_external(force[i], e[orig_id[i] as usize]),
                None => force[i],
            };
            integrate::integrate_agent(i, &view, f)
        });
        for (i, &(p, v)) in self.new_state.iter().enumerate() {
            a.pos[i] = p;
            a.vel[i] = v;
        }
        record(&mut trace, "integrate", "pos", || TraceData::Vec2(a.pos.to_vec()));
        record(&mut trace, "integrate", "vel", || TraceData::Vec2(a.vel.to_vec()));
        lap.mark("integrate");
        self.leaders.advance(sc);
        analysis
    }
}
