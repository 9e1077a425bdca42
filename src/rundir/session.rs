//! A run driven one step at a time (the Python package's handle): the same
//! metrics, summary, snapshots and output files as [`run_to_dir`](crate::rundir::run_to_dir),
//! recorded in memory while the caller steps, optionally with an external
//! force on every agent, and written on request by [`Session::save`].

use std::path::Path;
use std::time::Instant;

use glam::{Vec2, Vec3A};

use super::{now_s, prepare_out_dir, Manifest};
use crate::cpu::dimension::Model;
use crate::error::{Error, Result};
use crate::metrics::{mean_radius_by_class, MetricsTracker, StepMetrics};
use crate::output::{rfc3339, snapshot_csv, snapshot_path, write_atomic, MetricsWriter};
use crate::params::NUM_CLASSES;
use crate::run::{Analyses, AnalysesBuf, BackendChoice, Engine, RunStatus, State, Summary};
use crate::scenario::Scenario;
use crate::state::{Agents, MemberRange};

/// A member's metric accumulators, in the session's dimension.
#[derive(Clone, Debug)]
enum Tracker {
    Plane(MetricsTracker),
    Space(MetricsTracker<Vec3A>),
}

impl Tracker {
    fn ct(&self) -> Option<u32> {
        match self {
            Tracker::Plane(t) => t.ct,
            Tracker::Space(t) => t.ct,
        }
    }

    fn alert_latency(&self) -> Option<u32> {
        match self {
            Tracker::Plane(t) => t.alert_latency(),
            Tracker::Space(t) => t.alert_latency(),
        }
    }

    fn max_rho_perception(&self) -> f32 {
        match self {
            Tracker::Plane(t) => t.max_rho_perception,
            Tracker::Space(t) => t.max_rho_perception,
        }
    }
}

/// One member's record of a session.
struct Record {
    tracker: Tracker,
    rows: Vec<StepMetrics>,
    radii: [f32; NUM_CLASSES],
    /// Snapshot CSVs taken at the scenario's snapshot steps: (step, text).
    snapshots: Vec<(u32, String)>,
}

/// A simulation (or an ensemble of independent ones) stepped by the caller.
/// Each member's metrics rows are those [`crate::run::simulate_members`] computes, so
/// [`Session::save`] after [`Session::run`] writes the `metrics.csv` of the CLI's run,
/// byte for byte, on the same backend.
pub struct Session {
    members: Vec<Scenario>,
    engine: Engine,
    note: Option<String>,
    records: Vec<Record>,
    analyses: AnalysesBuf,
    /// Seconds spent stepping (the summary's `wall_time_s`).
    wall_time_s: f64,
    start_time: f64,
    /// The error that stopped the simulation (a blow-up), if one did: `save`
    /// records it in `run.json`, with the steps whose rows were recorded.
    failure: Option<String>,
}

impl Session {
    /// Starts one simulation of `sc` at its initial state.
    pub fn new(sc: &Scenario, backend: BackendChoice) -> Result<Self> {
        let (engine, note) = Engine::new(sc, backend)?;
        Self::with_engine(vec![sc.clone()], engine, note)
    }

    /// Starts an ensemble, one member per scenario (see [`Engine::ensemble`]).
    pub fn ensemble(members: &[Scenario], backend: BackendChoice) -> Result<Self> {
        if members.is_empty() {
            return Err(Error::BadOption { option: "ensemble", message: "needs at least one scenario".into() });
        }
        let (engine, note) = Engine::ensemble(members, backend)?;
        Self::with_engine(members.to_vec(), engine, note)
    }

    fn with_engine(members: Vec<Scenario>, mut engine: Engine, note: Option<String>) -> Result<Self> {
        let dim = engine.dim();
        let sums = engine.metric_sums()?.to_vec();
        let records = members
            .iter()
            .zip(&sums)
            .map(|(sc, s)| Record {
                tracker: if dim == 3 {
                    Tracker::Space(MetricsTracker::default())
                } else {
                    Tracker::Plane(MetricsTracker::default())
                },
                rows: Vec::new(),
                radii: mean_radius_by_class(s, sc),
                snapshots: Vec::new(),
            })
            .collect();
        let k = members.len();
        let mut s = Session {
            members,
            engine,
            note,
            records,
            analyses: AnalysesBuf::new(dim, k),
            wall_time_s: 0.0,
            start_time: now_s(),
            failure: None,
        };
        s.take_snapshots()?;
        Ok(s)
    }

    /// Which backend runs and why, in one line (`backend_reason` in `run.json`).
    pub fn note(&self) -> Option<&str> {
        self.note.as_deref()
    }

    /// The members' scenarios.
    pub fn scenarios(&self) -> &[Scenario] {
        &self.members
    }

    /// The engine (for state, rendering and the backend's name).
    pub fn engine(&mut self) -> &mut Engine {
        &mut self.engine
    }

    /// Steps taken.
    pub fn step_index(&self) -> u32 {
        self.engine.step_index()
    }

    /// Where each member lies in the engine's agent arrays.
    pub fn ranges(&self) -> Vec<MemberRange> {
        let mut start = 0;
        self.members
            .iter()
            .map(|sc| {
                let r = MemberRange { start, n_defense: sc.n_defense(), len: sc.n_defense() + sc.n_threat() };
                start += r.len;
                r
            })
            .collect()
    }

    /// Sets the external force added to every agent's total force from the next
    /// step on, until changed: row `r.start + id` of `force` (`dim` components
    /// per row, rows back to back) for the agent of original id `id` of the
    /// member at `r` (see [`Session::ranges`]); `None` removes it. A force of
    /// exactly zero on an agent leaves its step bit for bit as without one.
    pub fn set_external_force(&mut self, force: Option<&[f32]>) -> Result<()> {
        let n: usize = self.ranges().iter().map(|r| r.len).sum();
        let dim = self.engine.dim() as usize;
        if let Some(f) = force {
            if f.len() != n * dim {
                let row = if dim == 3 { "(fx, fy, fz)" } else { "(fx, fy)" };
                return Err(Error::BadOption {
                    option: "external_force",
                    message: format!(
                        "has {} rows, the simulation has {n} agents: give one {row} per agent",
                        f.len() / dim
                    ),
                });
            }
            if let Some(i) = f.iter().position(|v| !v.is_finite()) {
                return Err(Error::BadOption {
                    option: "external_force",
                    message: format!(
                        "row {} is {:?}: every component must be finite",
                        i / dim,
                        &f[i / dim * dim..][..dim]
                    ),
                });
            }
        }
        // An all-zero force is no force: the step dispatches exactly what it does without one.
        let force = force.filter(|f| f.iter().any(|v| *v != 0.0));
        self.engine.set_external_force(&self.ranges(), force)
    }

    /// Advances one step and records every member's metrics (and snapshots).
    /// A step that fails (a non-finite state) is kept as the session's failure:
    /// its row is not recorded, and [`Session::save`] writes a `failed` manifest
    /// with the error; a failed session takes no more steps.
    pub fn step(&mut self) -> Result<()> {
        if let Some(f) = &self.failure {
            return Err(Error::BadOption {
                option: "step",
                message: format!("the simulation failed earlier ({f}); start a new one"),
            });
        }
        let r = self.step_recorded();
        if let Err(e) = &r {
            self.failure = Some(e.to_string());
        }
        r
    }

    fn step_recorded(&mut self) -> Result<()> {
        let t = Instant::now();
        self.analyses = self.engine.step()?.to_buf();
        let step = self.engine.step_index();
        // Another step follows: its first half runs with these sums (one wait for both).
        self.engine.set_lookahead(step < self.members[0].steps)?;
        let sums = self.engine.metric_sums()?;
        for (m, (r, sc)) in self.records.iter_mut().zip(&self.members).enumerate() {
            let s = &sums[m];
            let row = match (&mut r.tracker, self.analyses.get()) {
                (Tracker::Plane(t), Analyses::Plane(an)) => t.observe(step, s, &an[m], sc),
                (Tracker::Space(t), Analyses::Space(an)) => t.observe(step, s, &an[m], sc),
                _ => unreachable!("the trackers and the analyses are of the session's dimension"),
            };
            r.rows.push(row);
            r.radii = mean_radius_by_class(s, sc);
        }
        self.wall_time_s += t.elapsed().as_secs_f64();
        self.take_snapshots()
    }

    /// Steps until the scenarios' `steps` are done (nothing if they are).
    pub fn run(&mut self) -> Result<()> {
        while self.step_index() < self.members[0].steps {
            self.step()?;
        }
        Ok(())
    }

    fn take_snapshots(&mut self) -> Result<()> {
        let step = self.engine.step_index();
        if !self.members.iter().any(|sc| sc.output.snapshots.contains(&step)) {
            return Ok(());
        }
        let ranges = self.ranges();
        crate::with_state!(self.engine.state()?, |agents, _l| {
            for ((r, sc), range) in self.records.iter_mut().zip(&self.members).zip(&ranges) {
                if sc.output.snapshots.contains(&step) && !r.snapshots.iter().any(|(s, _)| *s == step) {
                    r.snapshots.push((step, snapshot_csv(&agents.member(range))));
                }
            }
        });
        Ok(())
    }

    /// Member `m`'s metrics rows so far (one per step).
    pub fn metrics(&self, m: usize) -> &[StepMetrics] {
        &self.records[m].rows
    }

    /// The threat analyses of the last step, per member (defaults before the first step).
    pub fn analyses(&self) -> Analyses<'_> {
        self.analyses.get()
    }

    /// Member `m`'s agents, by current index (a readback on the GPU), in the
    /// session's dimension.
    pub fn member_state(&mut self, m: usize) -> Result<MemberState> {
        let range = self.ranges()[m];
        Ok(match self.engine.state()? {
            State::Plane(a, _) => MemberState::Plane(a.member(&range)),
            State::Space(a, _) => MemberState::Space(a.member(&range)),
        })
    }

    /// Member `m`'s summary so far (what `summary.json` holds).
    pub fn summary(&self, m: usize) -> Summary {
        let r = &self.records[m];
        Summary {
            // The steps whose rows were recorded (a failed step has none).
            steps_completed: self.step_index().min(r.rows.len() as u32),
            last: r.rows.last().copied().unwrap_or_default(),
            ct: r.tracker.ct(),
            mean_radius_by_class: r.radii,
            max_rho_perception: r.tracker.max_rho_perception(),
            alert_latency: r.tracker.alert_latency(),
            wall_time_s: self.wall_time_s,
        }
    }

    /// Writes member `m`'s run into `dir` (created if missing): `metrics.csv`,
    /// `summary.json`, `run.json` and the snapshots taken, the files
    /// `skinswarm run` writes; `scenario_file` is recorded in `run.json`. Like
    /// the CLI, refuses a non-empty `dir` unless `force`.
    pub fn save(&mut self, m: usize, dir: &Path, scenario_file: &Path, force: bool) -> Result<()> {
        // `a/missing/../b` is `a/b`, as for the CLI's --out.
        let dir = &crate::outdir::normalize(dir)?;
        let r = &self.records[m];
        let mut outputs: Vec<String> = vec!["metrics.csv".into(), "summary.json".into()];
        outputs.extend(r.snapshots.iter().map(|(s, _)| super::snapshot_name(*s)));
        let plan = crate::outdir::Plan::new("run.json", outputs, &[scenario_file.to_path_buf()]);
        let _lock = prepare_out_dir(dir, force, &plan)?;
        let mut files = crate::ledger::Ledger::default();
        let mut metrics = MetricsWriter::create(
            &dir.join("metrics.csv"),
            self.members[m].threat_groups().len(),
            self.members[m].clustered(),
        )?;
        for row in &r.rows {
            metrics.row(row)?;
        }
        metrics.finish()?;
        files.wrote_file(dir, "metrics.csv")?;
        if !r.snapshots.is_empty() {
            let s = dir.join("snapshots");
            std::fs::create_dir_all(&s).map_err(|e| Error::io(&s, "creating", e))?;
        }
        for (step, csv) in &r.snapshots {
            write_atomic(&snapshot_path(dir, *step), csv.as_bytes())?;
            files.wrote(&super::snapshot_name(*step), csv.as_bytes());
        }
        let summary = self.summary(m);
        let json = serde_json::to_string_pretty(&summary).expect("summary serializes");
        write_atomic(&dir.join("summary.json"), json.as_bytes())?;
        files.wrote("summary.json", json.as_bytes());
        let sc = &self.members[m];
        let manifest = Manifest {
            status: match &self.failure {
                Some(_) => RunStatus::Failed,
                None if summary.steps_completed >= sc.steps => RunStatus::Completed,
                None => RunStatus::Interrupted,
            },
            scenario_file: scenario_file.display().to_string(),
            seed: sc.seed,
            steps_requested: sc.steps,
            steps_completed: summary.steps_completed,
            crate_version: env!("CARGO_PKG_VERSION"),
            git_commit: env!("SKINSWARM_GIT_COMMIT"),
            backend: self.engine.backend(),
            backend_reason: self.note.clone(),
            adapter: self.engine.adapter(),
            threads: rayon::current_num_threads(),
            start_time: rfc3339(self.start_time),
            end_time: Some(rfc3339(now_s())),
            error: self.failure.clone(),
            snapshots_written: r.snapshots.iter().map(|(s, _)| *s).collect(),
            frames_written: 0,
            plots: Vec::new(),
            checkpoint: None,
            checkpoint_every: 0,
            resumed_from: None,
            files,
            overlays: Vec::new(),
            scenario: sc,
        };
        let json = serde_json::to_string_pretty(&manifest).expect("manifest serializes");
        write_atomic(&dir.join("run.json"), json.as_bytes())
    }
}

impl Engine {
    /// Sets (or, with `None`, removes) the external force added to every
    /// agent's total force before integration, by member and original id:
    /// `force[ranges[m].start + id]` (see [`Session::set_external_force`]).
    pub fn set_external_force(&mut self, ranges: &[MemberRange], force: Option<&[f32]>) -> Result<()> {
        match self {
            Engine::Cpu(s) => {
                set_cpu_force(s, ranges, force);
                Ok(())
            }
            Engine::Cpu3(s) => {
                set_cpu_force(s, ranges, force);
                Ok(())
            }
            Engine::Gpu(s) => {
                let v: Option<Vec<Vec2>> = force.map(vectors);
                s.set_external_force(v.as_deref())
            }
            Engine::Gpu3(s) => {
                let v: Option<Vec<Vec3A>> = force.map(vectors);
                s.set_external_force(v.as_deref())
            }
        }
    }
}

/// Rows of `V::DIM` components as vectors.
fn vectors<V: Model>(f: &[f32]) -> Vec<V> {
    f.chunks_exact(V::DIM).map(V::from_slice).collect()
}

/// The external force of each member of a CPU simulation, from the rows of all members.
fn set_cpu_force<V: crate::metrics::MetricSpace>(
    s: &mut crate::cpu::CpuSim<V>,
    ranges: &[MemberRange],
    force: Option<&[f32]>,
) {
    let all: Option<Vec<V>> = force.map(vectors);
    for (m, r) in ranges.iter().enumerate() {
        s.set_external_force(m, all.as_ref().map(|f| f[r.start..r.start + r.len].to_vec()));
    }
}

/// One member's agents in its session's dimension ([`Session::member_state`]).
#[derive(Clone, Debug)]
pub enum MemberState {
    /// 2-D.
    Plane(Agents),
    /// 3-D.
    Space(Agents<Vec3A>),
}
