//! The open files of a run: `run.json` (the manifest), `metrics.csv`, the
//! snapshots, frames and checkpoints, written as the steps come and closed
//! with `summary.json` however the run ends.

use std::path::{Path, PathBuf};

use super::frames::FrameWriter;
use super::{now_s, Manifest, RunOptions};
use crate::checkpoint::{binary_identity, scenario_identity, Checkpoint};
use crate::error::{Error, Result};
use crate::metrics::{MetricSpace, MetricsTracker, StepMetrics};
use crate::output::{rfc3339, snapshot_csv, snapshot_path, write_atomic, MetricsWriter};
use crate::run::{Engine, RunStatus, Summary};
use crate::scenario::Scenario;

/// The open files of a run and what was written so far.
pub(super) struct RunFiles<'a> {
    sc: &'a Scenario,
    dir: PathBuf,
    manifest: Manifest<'a>,
    metrics: Option<MetricsWriter>,
    snaps: Vec<u32>,
    frames: Option<FrameWriter>,
    /// The metrics rows so far (a resumed run's start with the checkpoint's).
    pub(super) rows: Vec<StepMetrics>,
    wall_before: f64,
    wants_plots: bool,
    /// Test seam (`SKINSWARM_FAULT=panic@N`, see [`fault_step`]).
    fault: Option<u32>,
}

/// A test seam: `SKINSWARM_FAULT=panic@N` makes a run panic after step N, so
/// tests can check that a panic still leaves `run.json` saying `failed` and no
/// `.partial` file. Read once per run; unset, it costs nothing.
fn fault_step() -> Option<u32> {
    std::env::var("SKINSWARM_FAULT").ok()?.strip_prefix("panic@")?.parse().ok()
}

impl<'a> RunFiles<'a> {
    pub(super) fn open<V: MetricSpace>(
        sc: &'a Scenario,
        opts: &RunOptions,
        dir: &Path,
        engine: &Engine,
        backend_reason: Option<String>,
        ck: Option<&Checkpoint<V>>,
    ) -> Result<Self> {
        let manifest = Manifest {
            status: RunStatus::Running,
            scenario_file: opts.scenario_file.display().to_string(),
            overlays: opts.overlays.iter().map(|p| p.display().to_string()).collect(),
            seed: sc.seed,
            steps_requested: sc.steps,
            steps_completed: engine.step_index(),
            crate_version: env!("CARGO_PKG_VERSION"),
            git_commit: env!("SKINSWARM_GIT_COMMIT"),
            backend: engine.backend(),
            backend_reason,
            adapter: engine.adapter(),
            threads: rayon::current_num_threads(),
            start_time: rfc3339(now_s()),
            end_time: None,
            error: None,
            snapshots_written: ck.map(|c| c.snapshots_written.clone()).unwrap_or_default(),
            frames_written: 0,
            plots: Vec::new(),
            checkpoint: ck.map(|c| c.step),
            checkpoint_every: opts.checkpoint_every,
            resumed_from: ck.map(|c| c.step),
            files: resumed_ledger(super::run_outputs(sc, opts), ck),
            scenario: sc,
        };
        let mut snaps: Vec<u32> = sc.output.snapshots.clone();
        snaps.sort_unstable();
        snaps.dedup();
        let mut f = RunFiles {
            sc,
            dir: dir.to_path_buf(),
            manifest,
            metrics: None,
            snaps,
            frames: None,
            rows: ck.map(|c| c.rows.clone()).unwrap_or_default(),
            wall_before: ck.map_or(0.0, |c| c.wall_time_s),
            wants_plots: opts.plots,
            fault: fault_step(),
        };
        // Everything that can fail before the first step, before run.json says `running`:
        // a fresh run that fails here says `failed`; a resumed one leaves the manifest
        // it found (its files are as that run left them).
        match f.open_files(opts, ck).and_then(|()| f.write_manifest()) {
            Ok(()) => Ok(f),
            Err(e) => {
                if let Some(m) = f.metrics.take() {
                    m.abandon();
                }
                if ck.is_none() {
                    f.manifest.files = f.manifest.files.written();
                    f.manifest.status = RunStatus::Failed;
                    f.manifest.end_time = Some(rfc3339(now_s()));
                    f.manifest.error = Some(e.to_string());
                    let _ = f.write_manifest();
                }
                Err(e)
            }
        }
    }

    /// The snapshot directory, the metrics file (with a resumed run's rows) and the frames.
    fn open_files<V: MetricSpace>(&mut self, opts: &RunOptions, ck: Option<&Checkpoint<V>>) -> Result<()> {
        let dir = self.dir.clone();
        if !self.sc.output.snapshots.is_empty() {
            let s = dir.join("snapshots");
            std::fs::create_dir_all(&s).map_err(|e| Error::io(&s, "creating", e))?;
        }
        self.metrics =
            Some(MetricsWriter::create(&dir.join("metrics.csv"), self.sc.threat_groups().len(), self.sc.clustered())?);
        let metrics = self.metrics.as_mut().expect("just opened");
        for r in &self.rows {
            metrics.row(r)?;
        }
        let mut frames = FrameWriter::new(&dir, opts.frames.clone())?;
        if let Some(c) = ck {
            frames.replay(c.step, c.frames_written)?;
        }
        self.frames = Some(frames);
        Ok(())
    }

    /// Writes run.json atomically: on a full disk it fails and the previous
    /// run.json stays whole (never a file truncated in place).
    fn write_manifest(&self) -> Result<()> {
        let json = serde_json::to_string_pretty(&self.manifest).expect("manifest serializes");
        write_atomic(&self.dir.join("run.json"), json.as_bytes())
    }

    /// The snapshot and frame of the engine's current step, as scheduled.
    pub(super) fn snapshot_and_frame(&mut self, engine: &mut Engine) -> Result<()> {
        let step = engine.step_index();
        if self.snaps.binary_search(&step).is_ok() {
            let csv = crate::with_state!(engine.state()?, |a, _l| snapshot_csv(a));
            write_atomic(&snapshot_path(&self.dir, step), csv.as_bytes())?;
            self.manifest.files.wrote(&super::snapshot_name(step), csv.as_bytes());
            self.manifest.snapshots_written.push(step);
        }
        if let Some(d) = self.frames.as_mut().expect("open").maybe(engine, self.sc)? {
            self.manifest.files.0.insert(super::frame_name(step), Some(d));
        }
        Ok(())
    }

    /// Everything a step's row brings: the metrics row, snapshot, frame, checkpoint.
    pub(super) fn on_step<V: MetricSpace>(
        &mut self,
        m: &StepMetrics,
        engine: &mut Engine,
        tracker: &MetricsTracker<V>,
        every: u32,
    ) -> Result<()> {
        assert!(self.fault != Some(m.step), "SKINSWARM_FAULT: a panic injected after step {}", m.step);
        self.metrics.as_mut().expect("open").row(m)?;
        self.rows.push(*m);
        self.snapshot_and_frame(engine)?;
        // The last step too, so that a finished run can be taken further (`--resume DIR --steps N`).
        if every > 0 && (m.step % every == 0 || m.step == self.sc.steps) {
            self.checkpoint(engine, tracker)?;
        }
        Ok(())
    }

    pub(super) fn checkpoint<V: MetricSpace>(
        &mut self,
        engine: &mut Engine,
        tracker: &MetricsTracker<V>,
    ) -> Result<()> {
        let (scenario_toml, scenario_hash) = scenario_identity(self.sc);
        let step = engine.step_index();
        let backend = engine.backend().to_string();
        let outputs = self
            .manifest
            .files
            .0
            .iter()
            .filter(|(k, _)| k.starts_with("snapshots/") || k.starts_with("frames/"))
            .filter_map(|(k, d)| d.clone().map(|d| (k.clone(), d)))
            .collect();
        let (rows, snapshots_written) = (self.rows.clone(), self.manifest.snapshots_written.clone());
        let frames_written = self.frames.as_ref().map_or(0, |f| f.written);
        let wall_time_s = self.wall_before;
        let (a, l) = engine.state()?.of::<V>().expect("the run's tracker is of the engine's dimension");
        let bytes = Checkpoint {
            step,
            scenario_hash,
            scenario_toml,
            binary: binary_identity(),
            backend,
            agents: a.clone(),
            leaders: l,
            tracker: tracker.clone(),
            rows,
            snapshots_written,
            frames_written,
            wall_time_s,
            outputs,
            reports: if self.sc.network.delay_steps > 0 { engine.report_rings() } else { Vec::new() },
        }
        .encode();
        write_atomic(&self.dir.join(crate::checkpoint::FILE), &bytes)?;
        self.manifest.files.wrote(crate::checkpoint::FILE, &bytes);
        self.manifest.checkpoint = Some(step);
        Ok(())
    }

    /// Closes every file and writes the summary and the final manifest.
    /// Returns the first error of the run (`first`), else the first of closing.
    pub(super) fn close(
        mut self,
        status: RunStatus,
        mut summary: Summary,
        first: Option<Error>,
    ) -> Result<(RunStatus, Summary)> {
        let mut err = first;
        // The errors after the first, so that the message names every file that failed.
        let mut also: Vec<String> = Vec::new();
        let keep = |err: &mut Option<Error>, also: &mut Vec<String>, e: Error| match err {
            Some(_) => also.push(e.to_string()),
            None => *err = Some(e),
        };
        let ok = err.is_none();
        let metrics = self.metrics.take().expect("open");
        // A run that could not write its rows keeps none (the file would be short).
        let metrics_broken = matches!(&err, Some(Error::Io { path, .. }) if path.ends_with("metrics.csv.partial"));
        let mut metrics_written = !metrics_broken;
        if metrics_broken {
            metrics.abandon();
        } else if let Err(e) = metrics.finish() {
            metrics_written = false;
            keep(&mut err, &mut also, e);
        }
        if metrics_written {
            if let Err(e) = self.manifest.files.wrote_file(&self.dir, "metrics.csv") {
                keep(&mut err, &mut also, e);
            }
        }
        let frames = self.frames.take().expect("open");
        let gif = frames.gif_path();
        match frames.finish(ok, &mut self.manifest.frames_written) {
            Err(e) => keep(&mut err, &mut also, e),
            Ok(()) if ok && gif.is_some() => {
                if let Err(e) = self.manifest.files.wrote_file(&self.dir, "frames.gif") {
                    keep(&mut err, &mut also, e);
                }
            }
            Ok(()) => {}
        }
        if self.manifest.plots.is_empty() && self.wants_plots && !self.rows.is_empty() {
            match crate::plots::write_all(
                &self.rows,
                self.manifest.scenario.metrics.tdt_reading,
                &self.dir,
                (1000, 700),
            ) {
                Ok(paths) => {
                    self.manifest.plots = paths
                        .iter()
                        .map(|p| p.file_name().unwrap_or_default().to_string_lossy().into_owned())
                        .collect();
                    for p in self.manifest.plots.clone() {
                        if let Err(e) = self.manifest.files.wrote_file(&self.dir, &p) {
                            keep(&mut err, &mut also, e);
                        }
                    }
                }
                Err(e) => keep(&mut err, &mut also, e),
            }
        }
        summary.wall_time_s += self.wall_before;
        // A resumed run that had no step left to take ends on the checkpoint's last row.
        if let Some(r) = self.rows.last() {
            if summary.last.step != r.step && summary.steps_completed == r.step {
                summary.last = *r;
            }
        }
        // The steps the manifest reports are the rows metrics.csv holds: when the
        // new one could not be written, the one left from before (a resumed
        // run's) or none.
        if !metrics_written {
            let rows = metrics_rows(&self.dir.join("metrics.csv"));
            if rows != Some(summary.steps_completed) {
                let rows = rows.unwrap_or(0);
                also.push(format!(
                    "metrics.csv holds {rows} steps, so the run reports {rows} steps completed (it reached step {})",
                    summary.steps_completed
                ));
                summary.steps_completed = rows;
            }
        }
        let summary_json = serde_json::to_string_pretty(&summary).expect("summary serializes");
        match write_atomic(&self.dir.join("summary.json"), summary_json.as_bytes()) {
            Err(e) => keep(&mut err, &mut also, e),
            Ok(()) => self.manifest.files.wrote("summary.json", summary_json.as_bytes()),
        }
        // What is on disk as this run wrote it; a file it was still to write is not listed.
        self.manifest.files = self.manifest.files.written();
        self.manifest.steps_completed = summary.steps_completed;
        self.manifest.end_time = Some(rfc3339(now_s()));
        self.manifest.status = if err.is_some() { RunStatus::Failed } else { status };
        let err = err.map(|e| with_also(e, &also));
        self.manifest.error = err.as_ref().map(|e| e.to_string());
        let err = match (self.write_manifest(), err) {
            (Err(e), None) => Some(e),
            (Err(m), Some(e)) => Some(with_also(e, &[m.to_string()])),
            (Ok(()), e) => e,
        };
        match err {
            Some(e) => Err(e),
            None => Ok((self.manifest.status, summary)),
        }
    }
}

/// The ledger of a run about to write `outputs`: none written yet, but a
/// resumed run's snapshots and frames as its checkpoint records them.
fn resumed_ledger<V: MetricSpace>(outputs: Vec<String>, ck: Option<&Checkpoint<V>>) -> crate::ledger::Ledger {
    let mut l = crate::ledger::Ledger::planned(outputs);
    for (rel, d) in ck.map(|c| c.outputs.as_slice()).unwrap_or_default() {
        l.0.insert(rel.clone(), Some(d.clone()));
    }
    l
}

/// The data rows of a `metrics.csv` (lines after the header), `None` when it cannot be read.
fn metrics_rows(path: &Path) -> Option<u32> {
    let text = std::fs::read_to_string(path).ok()?;
    Some(text.lines().count().saturating_sub(1) as u32)
}

/// `e` with the errors that followed it named too (a caught panic stays
/// [`Error::Internal`], its exit code that of a bug).
fn with_also(e: Error, also: &[String]) -> Error {
    if also.is_empty() {
        return e;
    }
    match e {
        Error::Internal { message } => Error::Internal { message: format!("{message}; also: {}", also.join("; ")) },
        e => Error::Several { first: Box::new(e), also: also.join("; ") },
    }
}
