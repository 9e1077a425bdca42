//! Running a scenario: the step loop, the metrics time series, snapshots, the
//! manifest and the summary. Output files appear complete or not at all; an
//! interrupted run keeps complete files for the steps already done and says so
//! in `run.json`.

use std::time::Instant;

use serde::{Deserialize, Serialize};

use crate::analysis::ThreatAnalysis;
use crate::cpu::CpuSim;
use crate::error::{Error, Result};
use crate::gpu::{GpuContext, GpuSim};
use crate::metrics::{mean_radius_by_class, MetricsTracker, StepMetrics};
use crate::params::NUM_CLASSES;
use crate::scenario::Scenario;
use crate::state::{Agents, Leaders};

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

/// A simulation on either backend.
pub enum Engine {
    /// CPU backend.
    Cpu(Box<CpuSim>),
    /// GPU backend.
    Gpu(Box<GpuSim>),
}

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
    /// the chosen backend (chosen as by [`Engine::new`]).
    pub fn ensemble(members: &[Scenario], choice: BackendChoice) -> Result<(Engine, Option<String>)> {
        Self::start(members, choice, true)
    }

    fn start(members: &[Scenario], choice: BackendChoice, ensemble: bool) -> Result<(Engine, Option<String>)> {
        let cpu = |why: &str| -> Result<(Engine, Option<String>)> {
            crate::preflight::check_cpu("the cpu backend", members)?;
            let sim = if ensemble { CpuSim::ensemble(members) } else { CpuSim::new(&members[0]) };
            Ok((Engine::Cpu(Box::new(sim)), Some(format!("cpu backend ({why})"))))
        };
        let gpu = |ctx: GpuContext, why: &str| -> Result<(Engine, Option<String>)> {
            let desc = format!("{} ({})", ctx.summary.name, ctx.summary.device_type);
            crate::preflight::check_gpu(&format!("the gpu backend on {desc}"), members, &ctx.summary.device_type)?;
            let sim = if ensemble {
                GpuSim::ensemble(members, ctx)?
            } else {
                let sc = &members[0];
                GpuSim::from_state(sc, crate::state::initial_agents(sc), Leaders::initial(sc), ctx)?
            };
            Ok((Engine::Gpu(Box::new(sim)), Some(format!("gpu backend on {desc} ({why})"))))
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

    /// Advances one step; returns each member's threat analysis (one for a single simulation).
    pub fn step(&mut self) -> Result<&[ThreatAnalysis]> {
        match self {
            Engine::Cpu(s) => Ok(s.step()),
            Engine::Gpu(s) => s.step(),
        }
    }

    /// The agents after the last step (a readback on the GPU backend).
    pub fn agents(&mut self) -> Result<&Agents> {
        match self {
            Engine::Cpu(s) => Ok(&s.agents),
            Engine::Gpu(s) => s.read_agents(),
        }
    }

    /// Sets a single simulation to a saved state: its agents (in their saved
    /// order), leaders and step index (a resumed run; see [`crate::checkpoint`]).
    pub fn restore(&mut self, agents: Agents, leaders: Leaders, step: u32) -> Result<()> {
        match self {
            Engine::Cpu(s) => {
                if s.members.len() != 1 || agents.len() != s.agents.len() || agents.n_defense != s.agents.n_defense {
                    return Err(Error::BadOption {
                        option: "--resume",
                        message: "the checkpoint's agents do not match the scenario's counts".into(),
                    });
                }
                let sc = s.scenario().clone();
                let profile = s.profile;
                **s = CpuSim::from_state(&sc, agents, leaders);
                s.step_index = step;
                s.profile = profile;
                Ok(())
            }
            Engine::Gpu(s) => {
                if agents.len() != s.len() || agents.n_defense != s.n_defense() {
                    return Err(Error::BadOption {
                        option: "--resume",
                        message: "the checkpoint's agents do not match the scenario's counts".into(),
                    });
                }
                s.set_state(&agents, leaders, step)
            }
        }
    }

    /// The leaders after the last step.
    pub fn leaders(&self) -> Leaders {
        match self {
            Engine::Cpu(s) => s.leaders(),
            Engine::Gpu(s) => s.leaders(),
        }
    }

    /// Steps taken.
    pub fn step_index(&self) -> u32 {
        match self {
            Engine::Cpu(s) => s.step_index,
            Engine::Gpu(s) => s.step_index,
        }
    }

    /// `"cpu"` or `"gpu"`.
    pub fn backend(&self) -> &'static str {
        match self {
            Engine::Cpu(_) => "cpu",
            Engine::Gpu(_) => "gpu",
        }
    }

    /// The metric sums of the current state, per member (no agent readback on
    /// the GPU). The finite-state guard: fails with [`Error::NonFinite`] when a
    /// member has an agent with a non-finite position or velocity.
    pub fn metric_sums(&mut self) -> Result<&[crate::metrics::MetricSums]> {
        let bad = match self {
            Engine::Cpu(s) => first_non_finite(s.metric_sums()),
            Engine::Gpu(s) => first_non_finite(s.metric_sums()?),
        };
        if let Some((m, count)) = bad {
            return Err(self.non_finite_error(m, count));
        }
        Ok(match self {
            Engine::Cpu(s) => s.last_metric_sums(),
            Engine::Gpu(s) => &s.sums,
        })
    }

    /// The guard's error for member `m` with `count` non-finite agents.
    fn non_finite_error(&mut self, m: usize, count: u32) -> Error {
        let step = self.step_index();
        let (sc, range, k) = match self {
            Engine::Cpu(s) => (s.members[m].sc.clone(), s.members[m].range, s.members.len()),
            Engine::Gpu(s) => (s.members[m].sc.clone(), s.members[m].range, s.members.len()),
        };
        let member = (k > 1).then_some(m);
        match self.agents() {
            Ok(a) => crate::guard::non_finite_error(step, member, count, &sc, range, a),
            Err(e) => e,
        }
    }

    /// The GPU adapter's name, if on the GPU.
    pub fn adapter(&self) -> Option<String> {
        match self {
            Engine::Cpu(_) => None,
            Engine::Gpu(s) => Some(s.adapter_name().to_string()),
        }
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
    let summary = simulate_with(sc, engine, |m, e| {
        let leaders = e.leaders();
        match e.agents() {
            Ok(a) => observe(m, a, &leaders),
            Err(err) => {
                failed = Some(err);
                false
            }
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
    let out = simulate_members_from(members, engine, Vec::new(), |m, e, _| observe(m, e))?;
    match out.error {
        Some(e) => Err(e),
        None => Ok(out.summaries),
    }
}

/// What [`simulate_members_from`] ends with: a summary per member of the steps
/// completed, the metric accumulators, and the error that stopped it early, if any.
pub struct Outcome {
    /// Per member, the summary of the steps completed.
    pub summaries: Vec<Summary>,
    /// Per member, the metric accumulators after the last completed step.
    pub trackers: Vec<MetricsTracker>,
    /// The error of the step that failed (the summaries hold the steps before it).
    pub error: Option<Error>,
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
fn observe_headings(engine: &mut Engine, trackers: &mut [MetricsTracker], members: &[Scenario]) -> Result<()> {
    let a = engine.agents()?;
    let mut first = 0;
    for (t, sc) in trackers.iter_mut().zip(members) {
        let n = sc.n_defense() + sc.n_threat();
        t.observe_agents(a, first..first + n, sc);
        first += n;
    }
    Ok(())
}

/// [`simulate_members`] from the engine's current step (a resumed run) up to
/// the members' `steps`, with the metric accumulators `trackers` of the steps
/// already taken (empty: fresh ones), passing them to `observe` too. A step that
/// fails ends the loop; the outcome keeps the summaries of the steps before it.
pub fn simulate_members_from(
    members: &[Scenario],
    engine: &mut Engine,
    trackers: Vec<MetricsTracker>,
    mut observe: impl FnMut(&[StepMetrics], &mut Engine, &[MetricsTracker]) -> bool,
) -> Result<Outcome> {
    let start = Instant::now();
    let k = members.len();
    check_same_steps(members)?;
    let mut trackers = if trackers.is_empty() { vec![MetricsTracker::default(); k] } else { trackers };
    let mut last = vec![StepMetrics::default(); k];
    let mut radii = vec![[0.0f32; NUM_CLASSES]; k];
    let record_radii = |sums: &[crate::metrics::MetricSums], radii: &mut [[f32; NUM_CLASSES]]| {
        for ((r, s), sc) in radii.iter_mut().zip(sums).zip(members) {
            *r = mean_radius_by_class(s, sc);
        }
    };
    record_radii(engine.metric_sums()?, &mut radii);
    let mut analyses = vec![ThreatAnalysis::default(); k];
    let agent_tdt = members.iter().any(|sc| sc.metrics.tdt_reading == crate::params::TdtReading::AgentMeanCount);
    let mut error = None;
    // The steps completed (a step that fails does not count).
    let mut done = engine.step_index();
    while engine.step_index() < members[0].steps {
        if let Err(e) = engine.step().map(|a| analyses.copy_from_slice(a)) {
            error = Some(e);
            break;
        }
        let step = engine.step_index();
        if agent_tdt {
            if let Err(e) = observe_headings(engine, &mut trackers, members) {
                error = Some(e);
                break;
            }
        }
        let sums = match engine.metric_sums() {
            Ok(s) => s,
            Err(e) => {
                error = Some(e);
                break;
            }
        };
        done = step;
        for (m, sc) in members.iter().enumerate() {
            last[m] = trackers[m].observe(step, &sums[m], &analyses[m], sc);
        }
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
