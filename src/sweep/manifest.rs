//! `sweep.json` and the shards' manifests: what a sweep ran, from what, and how it ended.

use std::path::Path;

use serde::{Deserialize, Serialize};

use super::fronts::FrontsFile;
use super::{hash_hex, points_of, EnsembleRun, Sweep, SweepFile};
use crate::error::{Error, Result};
use crate::interrupt::Signal;
use crate::run::RunStatus;
use crate::scenario::Scenario;

/// `sweep.json` (and each shard's `sweep.part-I-of-N.json`): what was run,
/// from what, how it ended. Unsharded, sharded and merged sweeps write the same fields.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct SweepManifest {
    /// `running` while the ensemble runs, then `completed`, `interrupted` or `failed`.
    pub status: RunStatus,
    /// The signal that interrupted it (null otherwise).
    pub signal: Option<Signal>,
    /// The error that failed it (null otherwise).
    pub error: Option<String>,
    /// The sweep file as given on the command line.
    pub sweep_file: String,
    /// [`fnv1a64`] of the sweep file's bytes ([`hash_hex`] form).
    pub sweep_hash: String,
    /// [`scenario_hash`] of the resolved base scenario ([`hash_hex`] form).
    pub base_scenario_hash: String,
    /// The sweep file as parsed (its axes and seeds).
    pub sweep: SweepSpec,
    /// Overlays merged over the base scenario before its overrides.
    #[serde(default)]
    pub overlays: Vec<String>,
    /// The resolved base scenario (overrides applied).
    pub base_scenario: Scenario,
    /// Runs in the whole sweep.
    pub points: usize,
    /// Steps of each run.
    pub steps_requested: u32,
    /// Steps the ensemble completed (every member the same).
    pub steps_completed: u32,
    /// Complete runs whose rows this directory holds from this command.
    pub runs_here: usize,
    /// `I/N` for a shard, null otherwise.
    pub shard: Option<String>,
    /// The shard's run indices (every N-th from I), null for a whole sweep.
    pub run_indices: Option<Vec<usize>>,
    /// The part files a merged `sweep.json` was made from (empty otherwise).
    pub parts: Vec<String>,
    /// Backend of the ensemble (of the parts, comma separated, when merged from several).
    pub backend: String,
    /// Worker threads (null when merged parts used different counts).
    pub threads: Option<usize>,
    /// A shard's digest of its rows: [`hash_hex`] of [`fnv1a64`] of the bytes of its part
    /// file `sweep.part-I-of-N.csv` as written (null for a whole or merged sweep).
    /// `sweep-merge` refuses a part whose bytes no longer match it.
    #[serde(default)]
    pub rows_digest: Option<String>,
    /// A merged sweep's parts as they were built: each part's file, backend, version,
    /// commit and rows digest (empty for a whole sweep or a shard).
    #[serde(default)]
    pub part_builds: Vec<PartBuild>,
    /// The build fields the merged parts differ in (`git_commit`, `crate_version`,
    /// `backend`), merged so only with `sweep-merge --allow-mixed`; empty otherwise.
    #[serde(default)]
    pub mixed: Vec<String>,
    /// skinswarm's version.
    pub crate_version: String,
    /// The git commit skinswarm was built from.
    pub git_commit: String,
    /// Wall time in seconds (the sum over the parts when merged).
    pub wall_time_s: f64,
    /// `sweep.json` only: the files the sweep (or the merge) wrote, with their
    /// digests; while running, the ones it may write (null). What `--force` may remove.
    #[serde(default)]
    pub files: crate::ledger::Ledger,
}

/// One part of a merged sweep as its shard was built (`sweep.json`'s `part_builds`).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct PartBuild {
    /// The part file, `sweep.part-I-of-N.csv`.
    pub part: String,
    /// The shard's backend.
    pub backend: String,
    /// The skinswarm version that ran the shard.
    pub crate_version: String,
    /// The git commit that skinswarm was built from.
    pub git_commit: String,
    /// The shard's rows digest.
    pub rows_digest: Option<String>,
}

/// A sweep file as parsed: the robustness sweep's or the fronts sweep's
/// (written in the manifest as the file's own keys, so a robustness
/// manifest reads as before).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(untagged)]
pub enum SweepSpec {
    /// `delta_d` x `f_scale_factor` x `seeds` (figure 3).
    Robustness(SweepFile),
    /// `angle` x `analysis` x `seeds` (issue 13).
    Fronts(FrontsFile),
    /// A general sweep (`[grid]`, `[points]` or `[sample]`, issue 20): the file, its keys and every run.
    General(super::plan::PlanSpec),
}

impl SweepSpec {
    /// Runs in the sweep, counted without listing them (None past `usize`): what a
    /// manifest read from disk is checked with before [`SweepSpec::runs`] lists them.
    pub fn run_count(&self) -> Option<usize> {
        match self {
            SweepSpec::Robustness(f) => f.delta_d.len().checked_mul(f.f_scale_factor.len())?.checked_mul(f.seeds.len()),
            SweepSpec::Fronts(f) => f.angle.len().checked_mul(f.analysis.len())?.checked_mul(f.seeds.len()),
            SweepSpec::General(s) => Some(s.runs.len()),
        }
    }

    /// The files a sweep of this kind writes besides `sweep.json` (unsharded, or merged).
    pub fn outputs(&self) -> Vec<String> {
        let plot = match self {
            SweepSpec::Robustness(_) => Some("fig3_robustness.png"),
            SweepSpec::Fronts(_) => Some(super::FRONTS_PLOT),
            SweepSpec::General(_) => None,
        };
        ["sweep.csv", "sweep_summary.csv"].into_iter().chain(plot).map(String::from).collect()
    }

    /// Runs in the sweep.
    pub fn runs(&self) -> usize {
        match self {
            SweepSpec::Robustness(f) => points_of(f).len(),
            SweepSpec::Fronts(f) => super::fronts::fronts_points(f).len(),
            SweepSpec::General(s) => s.runs.len(),
        }
    }
}

/// What a manifest records of a loaded sweep of either kind.
pub struct SweepOrigin<'a> {
    /// The sweep file as parsed.
    pub spec: SweepSpec,
    /// FNV-1a 64 of the sweep file's bytes.
    pub sweep_hash: u64,
    /// Hash of the resolved base scenario.
    pub base_hash: u64,
    /// Overlays merged over the base scenario.
    pub overlays: &'a [std::path::PathBuf],
    /// The resolved base scenario.
    pub base: &'a Scenario,
}

impl SweepManifest {
    /// A manifest of `sw` saying `running`, for the whole sweep or for shard `(i, n)`.
    pub fn start(sw: &Sweep, sweep_file: &Path, shard: Option<(usize, usize)>) -> Self {
        let origin = SweepOrigin {
            spec: SweepSpec::Robustness(sw.file.clone()),
            sweep_hash: sw.sweep_hash,
            base_hash: sw.base_hash,
            overlays: &sw.overlays,
            base: &sw.base,
        };
        Self::start_of(origin, sweep_file, shard)
    }

    /// A manifest saying `running` of the sweep `o`, for the whole sweep or for shard `(i, n)`.
    pub fn start_of(o: SweepOrigin, sweep_file: &Path, shard: Option<(usize, usize)>) -> Self {
        let points = o.spec.runs();
        SweepManifest {
            status: RunStatus::Running,
            signal: None,
            error: None,
            sweep_file: sweep_file.display().to_string(),
            sweep_hash: hash_hex(o.sweep_hash),
            base_scenario_hash: hash_hex(o.base_hash),
            sweep: o.spec,
            overlays: o.overlays.iter().map(|p| p.display().to_string()).collect(),
            base_scenario: o.base.clone(),
            points,
            steps_requested: o.base.steps,
            steps_completed: 0,
            runs_here: 0,
            shard: shard.map(|(i, n)| format!("{i}/{n}")),
            run_indices: shard.map(|(i, n)| (i..points).step_by(n).collect()),
            parts: Vec::new(),
            backend: String::new(),
            threads: Some(rayon::current_num_threads()),
            rows_digest: None,
            part_builds: Vec::new(),
            mixed: Vec::new(),
            crate_version: env!("CARGO_PKG_VERSION").to_string(),
            git_commit: env!("SKINSWARM_GIT_COMMIT").to_string(),
            wall_time_s: 0.0,
            files: Default::default(),
        }
    }

    /// Records how the ensemble ended: `completed` (its `runs` rows are
    /// written) or `interrupted` (no rows).
    pub fn finish<R>(&mut self, e: &EnsembleRun<R>, secs: f64) {
        self.status = if e.interrupted.is_some() { RunStatus::Interrupted } else { RunStatus::Completed };
        self.signal = e.interrupted;
        self.steps_completed = e.steps_completed;
        self.runs_here = if e.interrupted.is_some() { 0 } else { e.rows.len() };
        self.backend = e.backend.to_string();
        self.wall_time_s = secs;
    }

    /// Records a failure.
    pub fn fail(&mut self, err: &Error, secs: f64) {
        self.status = RunStatus::Failed;
        self.error = Some(err.to_string());
        self.wall_time_s = secs;
    }

    /// Writes the manifest as `dir/name` (atomically). `sweep.json` lists the
    /// sweep's files ([`SweepSpec::outputs`]): while running, every one it may
    /// write; then the ones in `dir`, each written by this sweep (the
    /// directory was checked for them before, see [`crate::outdir::claim`]).
    pub fn write(&self, dir: &Path, name: &str) -> Result<()> {
        let mut m = self.clone();
        if name == "sweep.json" {
            let outputs = self.sweep.outputs();
            m.files = match self.status {
                RunStatus::Running => crate::ledger::Ledger::planned(&outputs),
                _ => crate::ledger::Ledger::collect(dir, &outputs),
            };
        }
        let text = serde_json::to_string_pretty(&m).expect("manifest serializes");
        crate::output::write_atomic(&dir.join(name), text.as_bytes())
    }
}
