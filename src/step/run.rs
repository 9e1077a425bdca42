//! The step's one loop, for both runners, and its host stages, written once.
//!
//! [`run_step`] walks [`STEP`]: it decides each entry's [`crate::step::When`]
//! under the step's [`Conditions`], hands a pass to the backend
//! ([`Runner::run_pass`]: the CPU calls its twin, the GPU records its
//! dispatches) and runs the host stages itself over what each backend
//! provides ([`Runner::reductions`]: the CPU's sums, the GPU's readback;
//! [`Runner::leaders`]). The runners differ only in how they run a pass and
//! where their values live.

use glam::Vec2;

use crate::analysis::{analyse, ThreatAnalysis};
use crate::cpu::dimension::Model;
use crate::cpu::reduce_threats::cluster::ClusterSums;
use crate::cpu::reduce_threats::{SpreadSums, ThreatSums};
use crate::network::{Reduction, ReportRing};
use crate::scenario::Scenario;
use crate::state::Leaders;
use crate::step::{Conditions, Host, Pass, Stage, STEP};
use crate::trace::{analysis_scalars, record, Trace};

/// What the threat analysis reads and writes of one member (in the space of `V`).
pub struct Reduced<'a, V: Model = Vec2> {
    /// The member's scenario.
    pub sc: &'a Scenario,
    /// Its leaders.
    pub leaders: &'a Leaders<V>,
    /// Its number of defense agents.
    pub n_defense: usize,
    /// The threat reduction's results.
    pub sums: &'a ThreatSums<V>,
    /// The spread reduction's results.
    pub spread: &'a SpreadSums,
    /// The clusters' reductions (default in the single analysis).
    pub clusters: &'a ClusterSums<V>,
    /// The analysis, written here.
    pub analysis: &'a mut ThreatAnalysis<V>,
    /// The reductions in flight to the analysis (`network.delay_steps`).
    pub reports: &'a mut ReportRing<V>,
}

/// A backend's side of the step (in the space of `V`).
pub trait Runner<V: Model = Vec2> {
    /// What running a pass may fail with.
    type Error;

    /// Runs pass `p`, the `stage`-th entry of [`STEP`], under `cond`; when
    /// tracing, records its trace points and then its traces.
    fn run_pass(&mut self, stage: usize, p: &'static Pass, cond: &Conditions) -> Result<(), Self::Error>;

    /// Calls `f` for every member with the step's reductions (the GPU waits
    /// for the device here, the step's one wait), then keeps the analyses
    /// `f` wrote for the passes after it (the GPU uploads them).
    fn reductions(&mut self, f: &mut dyn FnMut(Reduced<'_, V>)) -> Result<(), Self::Error>;

    /// Calls `f` for every member's scenario and leaders.
    fn leaders(&mut self, f: &mut dyn FnMut(&Scenario, &mut Leaders<V>));

    /// The members' analyses (after [`Runner::reductions`]).
    fn analyses(&self) -> &[ThreatAnalysis<V>];

    /// The trace being recorded, if any.
    fn trace(&mut self) -> Option<&mut Trace>;
}

/// One step: every entry of [`STEP`] whose condition holds, in order.
pub fn run_step<V: Model, R: Runner<V>>(r: &mut R, cond: &mut Conditions) -> Result<(), R::Error> {
    for (i, stage) in STEP.iter().enumerate() {
        if !stage.when().holds(cond) {
            continue;
        }
        match stage {
            Stage::Pass(p) => r.run_pass(i, p, cond)?,
            Stage::Host(Host::AnalyseThreats) => {
                analyse_threats(r)?;
                cond.analysed(r.analyses());
            }
            Stage::Host(Host::AdvanceLeaders) => r.leaders(&mut |sc, l| l.advance(sc)),
        }
    }
    Ok(())
}

/// The host stage of the threat analysis (MODEL.md 3.2-3.3), from each
/// member's reductions; traced as `analyse_threats` (single simulations).
fn analyse_threats<V: Model, R: Runner<V>>(r: &mut R) -> Result<(), R::Error> {
    r.reductions(&mut |m| {
        // What reached the analysis: this step's threat reports, or those of
        // `network.delay_steps` steps ago (crate::network); the alert counts
        // are the alert state's own (the alerts' delay acts on them already).
        let now = Reduction { sums: *m.sums, spread: *m.spread, clusters: *m.clusters };
        let mut seen = m.reports.arrive(now, m.sc.network.delay_steps as usize);
        seen.sums.n_alerted = m.sums.n_alerted;
        seen.sums.n_alerted_outer = m.sums.n_alerted_outer;
        *m.analysis = analyse(&seen.sums, &seen.spread, &seen.clusters, m.n_defense, m.leaders.q_d, &m.sc.response)
    })?;
    if r.trace().is_some() {
        let first = r.analyses().first().copied().unwrap_or_default();
        let mut trace = r.trace();
        record(&mut trace, "analyse_threats", "analysis", || analysis_scalars(&first));
    }
    Ok(())
}
