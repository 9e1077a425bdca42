//! Running a scenario: the step loop, the metrics time series, snapshots, the
//! manifest and the summary. Output files appear complete or not at all; an
//! interrupted run keeps complete files for the steps already done and says so
//! in `run.json`.

use std::time::Instant;

use serde::{Deserialize, Serialize};

use crate::analysis::ThreatAnalysis;
use crate::cpu::dimension::Model;
use crate::cpu::CpuSim;
use crate::error::{Error, Result};
use crate::gpu::{GpuContext, GpuSim};
use crate::metrics::{mean_radius_by_class, MetricSpace, MetricsTracker, StepMetrics};
use crate::params::NUM_CLASSES;
use crate::scenario::Scenario;
use crate::state::{Agents, Leaders, MemberRange};
use glam::{Vec2, Vec3A};

/// How a run ended.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum RunStatus {
    /// Still running (what `run.json` says while the run is in progress).
    Running,
    /// Every step was simulated.
    Completed,
    /// Stopped by SIGINT (Ctrl-C) or SIGTERM; the files hold the steps completed.
    Interrupted,
    /// Stopped by an error.
    Failed,
    /// Finished with some of its work skipped (`bench`: a size that does not fit
    /// memory, a backend that cannot start); its manifest's `skipped` says which and why.
    Partial,
}

/// Which backend runs a simulation.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, clap::ValueEnum)]
#[serde(rename_all = "snake_case")]
pub enum BackendChoice {
    /// The CPU backend (all cores, bit-for-bit deterministic).
    Cpu,
    /// The GPU backend on the best wgpu adapter (a real GPU or lavapipe).
    Gpu,
    /// The GPU if an adapter exists, else the CPU.
    #[default]
    Auto,
}

/// A simulation on either backend, in the plane or in space (the scenario's
/// `dim`). The engine's state in the space of its dimension is [`State`]; code
/// that reads it is written over the dimension and compiled for each variant
/// (by [`with_state!`](crate::with_state)), so nothing inside a step branches on it.
pub enum Engine {
    /// CPU backend, 2-D.
    Cpu(Box<CpuSim>),
    /// GPU backend, 2-D.
    Gpu(Box<GpuSim>),
    /// CPU backend, 3-D.
    Cpu3(Box<CpuSim<Vec3A>>),
    /// GPU backend, 3-D.
    Gpu3(Box<GpuSim<Vec3A>>),
}

/// The agents and leaders of an engine after its last step, in its dimension.
pub enum State<'a> {
    /// 2-D.
    Plane(&'a Agents, Leaders),
    /// 3-D.
    Space(&'a Agents<Vec3A>, Leaders<Vec3A>),
}

impl<'a> State<'a> {
    /// The agents and leaders, when the state is of the space of `V`.
    pub fn of<V: Model>(self) -> Option<(&'a Agents<V>, Leaders<V>)> {
        use std::any::Any;
        fn cast<V: Model, W: Model>(a: &Agents<W>, l: Leaders<W>) -> Option<(&Agents<V>, Leaders<V>)> {
            let a = (a as &dyn Any).downcast_ref::<Agents<V>>()?;
            let l = *(&l as &dyn Any).downcast_ref::<Leaders<V>>()?;
            Some((a, l))
        }
        match self {
            State::Plane(a, l) => cast(a, l),
            State::Space(a, l) => cast(a, l),
        }
    }
}

/// `$body` with `$a` the agents and `$l` the leaders of a [`State`]: the body
/// is compiled once per dimension, so it may call functions generic over it.
#[macro_export]
macro_rules! with_state {
    ($state:expr, |$a:ident, $l:ident| $body:expr) => {
        match $state {
            $crate::run::State::Plane($a, $l) => $body,
            $crate::run::State::Space($a, $l) => $body,
        }
    };
}

/// The threat analyses of an engine's last step, per member, in its dimension.
#[derive(Clone, Copy)]
pub enum Analyses<'a> {
    /// 2-D.
    Plane(&'a [ThreatAnalysis]),
    /// 3-D.
    Space(&'a [ThreatAnalysis<Vec3A>]),
}

impl Analyses<'_> {
    /// A copy that outlives the engine's borrow.
    pub fn to_buf(self) -> AnalysesBuf {
        match self {
            Analyses::Plane(a) => AnalysesBuf::Plane(a.to_vec()),
            Analyses::Space(a) => AnalysesBuf::Space(a.to_vec()),
        }
    }
}

/// The threat analyses of a step, per member, owned ([`Analyses::to_buf`]).
#[derive(Clone, Debug)]
pub enum AnalysesBuf {
    /// 2-D.
    Plane(Vec<ThreatAnalysis>),
    /// 3-D.
    Space(Vec<ThreatAnalysis<Vec3A>>),
}

impl AnalysesBuf {
    /// The analyses, when they are of the space of `V`.
    pub fn of<V: Model>(&self) -> Option<&[ThreatAnalysis<V>]> {
        use std::any::Any;
        let v: &dyn Any = match self {
            AnalysesBuf::Plane(v) => v,
            AnalysesBuf::Space(v) => v,
        };
        v.downcast_ref::<Vec<ThreatAnalysis<V>>>().map(|v| &v[..])
    }

    /// Default analyses (before the first step) of `k` members in `dim` dimensions.
    pub fn new(dim: u32, k: usize) -> Self {
        match dim {
            3 => AnalysesBuf::Space(vec![ThreatAnalysis::default(); k]),
            _ => AnalysesBuf::Plane(vec![ThreatAnalysis::default(); k]),
        }
    }

    /// The analyses, borrowed.
    pub fn get(&self) -> Analyses<'_> {
        match self {
            AnalysesBuf::Plane(a) => Analyses::Plane(a),
            AnalysesBuf::Space(a) => Analyses::Space(a),
        }
    }
}

/// `$body` for the engine's simulation `$s`: `cpu` for either dimension's CPU
/// simulation, `gpu` for the GPU's (each arm compiled once per dimension).
macro_rules! by_backend {
    ($e:expr, cpu $c:ident => $cb:expr, gpu $g:ident => $gb:expr) => {
        match $e {
            $crate::run::Engine::Cpu($c) => $cb,
            $crate::run::Engine::Cpu3($c) => $cb,
            $crate::run::Engine::Gpu($g) => $gb,
            $crate::run::Engine::Gpu3($g) => $gb,
        }
    };
}
pub(crate) use by_backend;

impl Engine {
    /// Starts a simulation of `sc` at its initial state on the chosen backend;
    /// also returns which backend runs it and why, in one line (`backend_reason`
    /// in `run.json`). `auto` takes a hardware GPU adapter, else the CPU backend
    /// (a software adapter only when `SKINSWARM_ADAPTER` names it). Memory is
    /// checked first ([`crate::preflight`]).
    pub fn new(sc: &Scenario, choice: BackendChoice) -> Result<(Engine, Option<String>)> {
        Self::start(std::slice::from_ref(sc), choice, false)
    }

    /// Starts an ensemble: one member per scenario, in one set of buffers, on
    /// the chosen backend (chosen as by [`Engine::new`]). The members share
    /// their dimension.
    pub fn ensemble(members: &[Scenario], choice: BackendChoice) -> Result<(Engine, Option<String>)> {
        Self::start(members, choice, true)
    }

    fn start(members: &[Scenario], choice: BackendChoice, ensemble: bool) -> Result<(Engine, Option<String>)> {
        let dim = check_same_dim(members)?;
        let cpu = |why: &str| -> Result<(Engine, Option<String>)> {
            crate::preflight::check_cpu("the cpu backend", members)?;
            let engine = match dim {
                3 => Engine::Cpu3(Box::new(cpu_sim(members, ensemble))),
                _ => Engine::Cpu(Box::new(cpu_sim(members, ensemble))),
            };
            Ok((engine, Some(format!("cpu backend ({why})"))))
        };
        let gpu = |ctx: GpuContext, why: &str| -> Result<(Engine, Option<String>)> {
            let desc = format!("{} ({})", ctx.summary.name, ctx.summary.device_type);
            crate::preflight::check_gpu(&format!("the gpu backend on {desc}"), members, &ctx.summary.device_type)?;
            let engine = match dim {
                3 => Engine::Gpu3(Box::new(gpu_sim(members, ensemble, ctx)?)),
                _ => Engine::Gpu(Box::new(gpu_sim(members, ensemble, ctx)?)),
            };
            Ok((engine, Some(format!("gpu backend on {desc} ({why})"))))
        };
        match choice {
            BackendChoice::Cpu => cpu("requested with --backend cpu"),
            BackendChoice::Gpu => gpu(GpuContext::new()?, "requested with --backend gpu"),
            BackendChoice::Auto => match GpuContext::auto()? {
                Ok(ctx) => {
                    let why = if std::env::var_os("SKINSWARM_ADAPTER").is_some() {
                        "--backend auto: the adapter SKINSWARM_ADAPTER names"
                    } else {
                        "--backend auto prefers a hardware GPU adapter"
                    };
                    let name = ctx.summary.name.clone();
                    // Any GPU failure (buffers above its limits, no memory, a
                    // driver that rejects a shader) falls back to the CPU, saying why.
                    gpu(ctx, why).or_else(|e| cpu(&format!("--backend auto: the GPU adapter {name} failed: {e}")))
                }
                Err(why) => cpu(&format!("--backend auto found {why}")),
            },
        }
    }

    /// The dimension of the engine's space (2 or 3).
    pub fn dim(&self) -> u32 {
        match self {
            Engine::Cpu(_) | Engine::Gpu(_) => 2,
            Engine::Cpu3(_) | Engine::Gpu3(_) => 3,
        }
    }

    /// Advances one step; returns each member's threat analysis (one for a single simulation).
    pub fn step(&mut self) -> Result<Analyses<'_>> {
        Ok(match self {
            Engine::Cpu(s) => Analyses::Plane(s.step()),
            Engine::Cpu3(s) => Analyses::Space(s.step()),
            Engine::Gpu(s) => Analyses::Plane(s.step()?),
            Engine::Gpu3(s) => Analyses::Space(s.step()?),
        })
    }

    /// The agents and leaders after the last step (a readback on the GPU backend).
    pub fn state(&mut self) -> Result<State<'_>> {
        Ok(match self {
            Engine::Cpu(s) => State::Plane(&s.agents, s.leaders()),
            Engine::Cpu3(s) => State::Space(&s.agents, s.leaders()),
            Engine::Gpu(s) => {
                let leaders = s.leaders();
                State::Plane(s.read_agents()?, leaders)
            }
            Engine::Gpu3(s) => {
                let leaders = s.leaders();
                State::Space(s.read_agents()?, leaders)
            }
        })
    }

    /// The agents after the last step, of a 2-D engine (a readback on the GPU
    /// backend); in 3-D, [`Engine::state`].
    pub fn agents(&mut self) -> Result<&Agents> {
        match self.state()? {
            State::Plane(a, _) => Ok(a),
            State::Space(..) => Err(Error::BadOption {
                option: "dim",
                message: "this reads the agents of a 2-D run; a 3-D run's are read through Engine::state".into(),
            }),
        }
    }

    /// The leaders after the last step, of a 2-D engine; in 3-D, [`Engine::state`].
    pub fn leaders(&mut self) -> Result<Leaders> {
        match self.state()? {
            State::Plane(_, l) => Ok(l),
            State::Space(..) => Err(Error::BadOption {
                option: "dim",
                message: "this reads the leaders of a 2-D run; a 3-D run's are read through Engine::state".into(),
            }),
        }
    }

    /// Sets a single simulation to a saved state: its agents (in their saved
    /// order), leaders and step index (a resumed run; see [`crate::checkpoint`]).
    pub fn restore<V: MetricSpace>(&mut self, agents: Agents<V>, leaders: Leaders<V>, step: u32) -> Result<()> {
        let (len, n_defense) =
            by_backend!(self, cpu s => (s.agents.len(), s.agents.n_defense), gpu s => (s.len(), s.n_defense()));
        if agents.len() != len || agents.n_defense != n_defense || V::DIM as u32 != self.dim() {
            return Err(Error::BadOption {
                option: "--resume",
                message: "the checkpoint's agents do not match the scenario's counts and dimension".into(),
            });
        }
        let any: Box<dyn std::any::Any> = Box::new((agents, leaders));
        match self {
            Engine::Cpu(s) => restore_cpu(s, any, step),
            Engine::Cpu3(s) => restore_cpu(s, any, step),
            Engine::Gpu(s) => restore_gpu(s, any, step),
            Engine::Gpu3(s) => restore_gpu(s, any, step),
        }
    }

    /// The reductions in flight to the threat analysis of each member
    /// (`network.delay_steps`; [`crate::network::ReportRing`]), as the
    /// checkpoint's bytes: per member, its ring's encoding.
    pub fn report_rings(&self) -> Vec<u8> {
        let mut w = crate::codec::Writer(Vec::new());
        by_backend!(self, cpu s => s.members.iter().for_each(|m| m.reports.encode(&mut w)),
            gpu s => s.members.iter().for_each(|m| m.reports.encode(&mut w)));
        w.0
    }

    /// Sets the reductions in flight from [`Engine::report_rings`]'s bytes
    /// (a resumed run; `what` names the file in the error).
    pub fn set_report_rings(&mut self, bytes: &[u8], what: &std::path::Path) -> Result<()> {
        let mut r = crate::codec::Reader::new(bytes, 0);
        let bad = |_| Error::Checkpoint {
            path: what.to_path_buf(),
            message: "the network's report ring is truncated".into(),
        };
        by_backend!(self, cpu s => for m in &mut s.members {
            m.reports = crate::network::ReportRing::decode(&mut r).map_err(bad)?;
        }, gpu s => for m in &mut s.members {
            m.reports = crate::network::ReportRing::decode(&mut r).map_err(bad)?;
        });
        Ok(())
    }

    /// Steps taken.
    pub fn step_index(&self) -> u32 {
        by_backend!(self, cpu s => s.step_index, gpu s => s.step_index)
    }

    /// `"cpu"` or `"gpu"`.
    pub fn backend(&self) -> &'static str {
        by_backend!(self, cpu _s => "cpu", gpu _s => "gpu")
    }

    /// The metric sums of the current state, per member (no agent readback on
    /// the GPU). The finite-state guard: fails with [`Error::NonFinite`] when a
    /// member has an agent with a non-finite position or velocity.
    pub fn metric_sums(&mut self) -> Result<&[crate::metrics::MetricSums]> {
        let bad =
            by_backend!(self, cpu s => first_non_finite(s.metric_sums()), gpu s => first_non_finite(s.metric_sums()?));
        if let Some((m, count)) = bad {
            return Err(self.non_finite_error(m, count));
        }
        Ok(by_backend!(self, cpu s => s.last_metric_sums(), gpu s => &s.sums))
    }

    /// Turns the GPU backend's look-ahead on or off ([`crate::gpu::ahead`]):
    /// while on, [`Engine::metric_sums`] also runs the next step's first half
    /// and reads its readback in the same wait, so a step and its metric sums
    /// cost one host wait. Ask for it only when another step follows; the
    /// outputs are the same either way. Nothing on the CPU backend.
    pub fn set_lookahead(&mut self, on: bool) -> Result<()> {
        by_backend!(self, cpu _s => Ok(()), gpu s => s.set_lookahead(on))
    }

    /// The scenario and range of member `m`, and the number of members.
    pub fn member(&self, m: usize) -> (&Scenario, MemberRange, usize) {
        by_backend!(self, cpu s => (&s.members[m].sc, s.members[m].range, s.members.len()),
            gpu s => (&s.members[m].sc, s.members[m].range, s.members.len()))
    }

    /// The guard's error for member `m` with `count` non-finite agents.
    fn non_finite_error(&mut self, m: usize, count: u32) -> Error {
        let step = self.step_index();
        let (sc, range, k) = self.member(m);
        let (sc, member) = (sc.clone(), (k > 1).then_some(m));
        match self.state() {
            Ok(st) => {
                crate::with_state!(st, |a, _l| crate::guard::non_finite_error(step, member, count, &sc, range, a))
            }
            Err(e) => e,
        }
    }

    /// The GPU adapter's name, if on the GPU.
    pub fn adapter(&self) -> Option<String> {
        by_backend!(self, cpu _s => None, gpu s => Some(s.adapter_name().to_string()))
    }
}

/// A CPU simulation of `members` at their initial states: one alone, or an ensemble.
fn cpu_sim<V: MetricSpace>(members: &[Scenario], ensemble: bool) -> CpuSim<V> {
    if ensemble {
        CpuSim::ensemble_in(members)
    } else {
        CpuSim::new_in(&members[0])
    }
}

/// A single CPU simulation set to a saved state (`state` holds its agents and leaders).
fn restore_cpu<V: MetricSpace>(s: &mut CpuSim<V>, state: Box<dyn std::any::Any>, step: u32) -> Result<()> {
    if s.members.len() != 1 {
        return Err(Error::BadOption { option: "--resume", message: "an ensemble is not resumed".into() });
    }
    let (agents, leaders) = *state.downcast::<(Agents<V>, Leaders<V>)>().expect("the dimension was checked");
    let sc = s.scenario().clone();
    let profile = s.profile;
    *s = CpuSim::from_state(&sc, agents, leaders);
    s.step_index = step;
    s.profile = profile;
    Ok(())
}

/// A GPU simulation of `members` at their initial states on `ctx`: one alone, or an ensemble.
fn gpu_sim<V: Model>(members: &[Scenario], ensemble: bool, ctx: GpuContext) -> Result<GpuSim<V>> {
    if ensemble {
        GpuSim::ensemble_in(members, ctx)
    } else {
        let sc = &members[0];
        GpuSim::from_state(sc, crate::state::initial_agents_in(sc), Leaders::initial_in(sc), ctx)
    }
}

/// A GPU simulation set to a saved state (`state` holds its agents and leaders).
fn restore_gpu<V: Model>(s: &mut GpuSim<V>, state: Box<dyn std::any::Any>, step: u32) -> Result<()> {
    let (agents, leaders) = *state.downcast::<(Agents<V>, Leaders<V>)>().expect("the dimension was checked");
    s.set_state(&agents, leaders, step)
}

/// The members' shared dimension: an ensemble's members run in one space.
fn check_same_dim(members: &[Scenario]) -> Result<u32> {
    match members.iter().enumerate().find(|(_, sc)| sc.dim != members[0].dim) {
        Some((m, sc)) => Err(Error::BadOption {
            option: "ensemble",
            message: format!(
                "member {m} ({}) has dim = {} and member 0 has {}: an ensemble's members run in one space",
                sc.name, sc.dim, members[0].dim
            ),
        }),
        None => Ok(members[0].dim),
    }
}

/// The first member whose sums count non-finite agents, with the count.
fn first_non_finite(sums: &[crate::metrics::MetricSums]) -> Option<(usize, u32)> {
    sums.iter().position(|s| s.non_finite > 0).map(|m| (m, sums[m].non_finite))
}

/// `summary.json`.
#[derive(Clone, Debug, Serialize)]
pub struct Summary {
    /// Steps simulated.
    pub steps_completed: u32,
    /// Metrics of the last step.
    #[serde(rename = "final")]
    pub last: StepMetrics,
    /// Convergence time: first step with LQI above the threshold, null if never.
    pub ct: Option<u32>,
    /// Mean distance to `q_d` per defense class at the last step.
    pub mean_radius_by_class: [f32; NUM_CLASSES],
    /// Largest rho_perception of the run.
    pub max_rho_perception: f32,
    /// The alert latency: steps from the first detection until rho_perception
    /// > 0.9 (`metrics::tracker::ALERT_LEVEL`), null if never.
    pub alert_latency: Option<u32>,
    /// Wall time of the step loop (seconds).
    pub wall_time_s: f64,
}

/// Simulates a scenario in memory on `engine`, calling `observe` with each
/// step's metrics, agents and leaders (stop by returning false). Returns the summary.
pub fn simulate(
    sc: &Scenario,
    engine: &mut Engine,
    mut observe: impl FnMut(&StepMetrics, &Agents, &Leaders) -> bool,
) -> Result<Summary> {
    let mut failed = None;
    let summary = simulate_with(sc, engine, |m, e| match e.state() {
        Ok(State::Plane(a, leaders)) => observe(m, a, &leaders),
        Ok(State::Space(..)) => {
            failed = Some(Error::BadOption {
                option: "dim",
                message: "simulate observes 2-D agents; a 3-D run is observed through simulate_with".into(),
            });
            false
        }
        Err(err) => {
            failed = Some(err);
            false
        }
    })?;
    match failed {
        Some(e) => Err(e),
        None => Ok(summary),
    }
}

/// [`simulate`] with the engine itself passed to `observe` (to render frames).
pub fn simulate_with(
    sc: &Scenario,
    engine: &mut Engine,
    mut observe: impl FnMut(&StepMetrics, &mut Engine) -> bool,
) -> Result<Summary> {
    let mut s = simulate_members(std::slice::from_ref(sc), engine, |m, e| observe(&m[0], e))?;
    Ok(s.pop().expect("one member"))
}

/// Simulates every member of `engine` (the scenarios it was made from, in
/// order, all with the same `steps`) for those steps, calling `observe` with each
/// step's metrics of every member (stop by returning false). Returns a summary per member.
pub fn simulate_members(
    members: &[Scenario],
    engine: &mut Engine,
    mut observe: impl FnMut(&[StepMetrics], &mut Engine) -> bool,
) -> Result<Vec<Summary>> {
    let out = match engine.dim() {
        3 => simulate_members_from::<Vec3A>(members, engine, Vec::new(), |m, e, _| observe(m, e))?.without_trackers(),
        _ => simulate_members_from::<Vec2>(members, engine, Vec::new(), |m, e, _| observe(m, e))?.without_trackers(),
    };
    match out.error {
        Some(e) => Err(e),
        None => Ok(out.summaries),
    }
}

/// What [`simulate_members_from`] ends with: a summary per member of the steps
/// completed, the metric accumulators, and the error that stopped it early, if any.
pub struct Outcome<V: MetricSpace = Vec2> {
    /// Per member, the summary of the steps completed.
    pub summaries: Vec<Summary>,
    /// Per member, the metric accumulators after the last completed step.
    pub trackers: Vec<MetricsTracker<V>>,
    /// The error of the step that failed (the summaries hold the steps before it).
    pub error: Option<Error>,
}

impl<V: MetricSpace> Outcome<V> {
    /// The outcome without its accumulators (in the plane's type: none are kept).
    fn without_trackers(self) -> Outcome {
        Outcome { summaries: self.summaries, trackers: Vec::new(), error: self.error }
    }
}

/// An ensemble's members run the same number of steps.
fn check_same_steps(members: &[Scenario]) -> Result<()> {
    match members.iter().enumerate().find(|(_, sc)| sc.steps != members[0].steps) {
        Some((m, sc)) => Err(Error::BadOption {
            option: "ensemble",
            message: format!(
                "member {m} ({}) has {} steps and member 0 has {}: an ensemble's members run the same number of steps",
                sc.name, sc.steps, members[0].steps
            ),
        }),
        None => Ok(()),
    }
}

/// The per-agent TDT reading: each member's threat headings after a step, from
/// the agents' velocities (a readback on the GPU).
fn observe_headings<V: MetricSpace>(
    engine: &mut Engine,
    trackers: &mut [MetricsTracker<V>],
    members: &[Scenario],
) -> Result<()> {
    let (a, _) = engine.state()?.of::<V>().expect("the engine's dimension was checked");
    let mut first = 0;
    for (t, sc) in trackers.iter_mut().zip(members) {
        let n = sc.n_defense() + sc.n_threat();
        t.observe_agents(a, first..first + n, sc);
        first += n;
    }
    Ok(())
}

/// Each member's metrics row after step `step`, from its sums and the step's analyses.
fn observe_members<V: MetricSpace>(
    trackers: &mut [MetricsTracker<V>],
    step: u32,
    sums: &[crate::metrics::MetricSums],
    analyses: &AnalysesBuf,
    members: &[Scenario],
    last: &mut [StepMetrics],
) {
    let an = analyses.of::<V>().expect("the engine's dimension was checked");
    for (m, sc) in members.iter().enumerate() {
        last[m] = trackers[m].observe(step, &sums[m], &an[m], sc);
    }
}

/// [`simulate_members`] from the engine's current step (a resumed run) up to
/// the members' `steps`, with the metric accumulators `trackers` of the steps
/// already taken (empty: fresh ones), passing them to `observe` too. A step that
/// fails ends the loop; the outcome keeps the summaries of the steps before it.
pub fn simulate_members_from<V: MetricSpace>(
    members: &[Scenario],
    engine: &mut Engine,
    trackers: Vec<MetricsTracker<V>>,
    mut observe: impl FnMut(&[StepMetrics], &mut Engine, &[MetricsTracker<V>]) -> bool,
) -> Result<Outcome<V>> {
    let start = Instant::now();
    let k = members.len();
    check_same_steps(members)?;
    if engine.dim() as usize != V::DIM {
        return Err(Error::BadOption {
            option: "dim",
            message: format!("a {}-D engine stepped with {}-D metrics", engine.dim(), V::DIM),
        });
    }
    let mut trackers = if trackers.is_empty() { vec![MetricsTracker::default(); k] } else { trackers };
    let mut last = vec![StepMetrics::default(); k];
    let mut radii = vec![[0.0f32; NUM_CLASSES]; k];
    let record_radii = |sums: &[crate::metrics::MetricSums], radii: &mut [[f32; NUM_CLASSES]]| {
        for ((r, s), sc) in radii.iter_mut().zip(sums).zip(members) {
            *r = mean_radius_by_class(s, sc);
        }
    };
    record_radii(engine.metric_sums()?, &mut radii);
    let agent_tdt = members.iter().any(|sc| sc.metrics.tdt_reading == crate::params::TdtReading::AgentMeanCount);
    let mut error = None;
    // The steps completed (a step that fails does not count).
    let mut done = engine.step_index();
    while engine.step_index() < members[0].steps {
        let analyses = match engine.step() {
            Ok(a) => a.to_buf(),
            Err(e) => {
                error = Some(e);
                break;
            }
        };
        let step = engine.step_index();
        if agent_tdt {
            if let Err(e) = observe_headings(engine, &mut trackers, members) {
                error = Some(e);
                break;
            }
        }
        // Another step follows: its first half runs with these sums (one wait for both).
        let sums = match engine.set_lookahead(step < members[0].steps).and_then(|_| engine.metric_sums()) {
            Ok(s) => s,
            Err(e) => {
                error = Some(e);
                break;
            }
        };
        done = step;
        observe_members(&mut trackers, step, sums, &analyses, members, &mut last);
        record_radii(sums, &mut radii);
        if !observe(&last, engine, &trackers) {
            break;
        }
    }
    let wall_time_s = start.elapsed().as_secs_f64();
    let summaries = (0..k)
        .map(|m| Summary {
            steps_completed: done,
            last: last[m],
            ct: trackers[m].ct,
            mean_radius_by_class: radii[m],
            max_rho_perception: trackers[m].max_rho_perception,
            alert_latency: trackers[m].alert_latency(),
            wall_time_s,
        })
        .collect();
    Ok(Outcome { summaries, trackers, error })
}

/// Simulates a scenario on the CPU backend (tests and sweeps).
pub fn simulate_cpu(sc: &Scenario, observe: impl FnMut(&StepMetrics, &Agents, &Leaders) -> bool) -> Summary {
    let mut engine = Engine::Cpu(Box::new(CpuSim::new(sc)));
    simulate(sc, &mut engine, observe).expect("the CPU backend does not fail")
}
