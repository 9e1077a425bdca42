//! `skinswarm sweep`: the paper's robustness analysis (MODEL.md section 7,
//! simulation 1): every d_k shifted by `delta_d` times `F_scale` scaled by a
//! factor, several seeds per point, LQI and CT of each run; a summary per
//! point; the two-panel plot of figure 3. The runs are one ensemble (every
//! run a member, in one set of buffers, stepped together); `--shard I/N` runs a deterministic share of
//! them and `sweep-merge` combines the shards into the same files as an
//! unsharded run (the part files and the merge are in [`shard`]).
//! The fronts sweep of issue 13 (the angle between two threat fronts times the
//! threat analysis, DSR, CAIP and DRUR per run) is another kind of sweep
//! file, in [`fronts`]; the general sweeps of issue 20 (`[grid]`, `[points]`,
//! `[sample]` over any keys `--set` takes) are the third, in [`plan`]. All
//! share the manifest, the shards and the merge.
//!
//! An interrupted sweep (SIGINT, SIGTERM) has no finished run: the ensemble
//! steps every run together, so it writes only its manifest, saying
//! `interrupted` and at which step, and no rows of runs that did not finish.

use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};

use crate::error::{Error, Result};
use crate::interrupt::{Interrupt, Signal};
use crate::run::{simulate_members, BackendChoice, Engine};
use crate::scenario::Scenario;

pub mod design;
pub mod finals;
pub mod fronts;
mod fronts_out;
mod manifest;
mod outputs;
pub mod plan;
mod plan_input;
mod plan_out;
pub mod shard;
pub mod shipped;

pub use crate::codec::fnv1a64;
pub use finals::{Finals, FINALS_HEADER};
pub use fronts::{
    analysis_name, fronts_point_scenario, fronts_points, is_fronts, rotate_group_1, run_fronts_until, FrontsFile,
    FrontsPoint, FrontsRow, FrontsSweep,
};
pub use fronts_out::{
    fronts_figure, summarize_fronts, write_fronts_outputs, FrontsSummary, FRONTS_HEADER, FRONTS_PLOT,
};
pub use manifest::{PartBuild, SweepManifest, SweepOrigin, SweepSpec};
pub(crate) use outputs::row_line;
pub use outputs::{summarize, write_outputs, PointSummary, SUMMARY_HEADER, SWEEP_HEADER};
pub use plan::{is_plan, PlanRow, PlanRun, PlanSpec, SweepPlan};
pub use plan_out::{summary_text, write_plan_outputs, SUMMARY_METRICS};
pub use shard::{merge, part_name, shard_points, write_part, PartRow};

/// A sweep file.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SweepFile {
    /// Base scenario, relative to the sweep file.
    pub scenario: PathBuf,
    /// Overrides applied to the base scenario (`key=value`, as `--set`).
    #[serde(default)]
    pub overrides: Vec<String>,
    /// Integer shifts of every safety radius d_k.
    pub delta_d: Vec<i32>,
    /// Factors of F_scale.
    pub f_scale_factor: Vec<f32>,
    /// Seeds per point.
    pub seeds: Vec<u64>,
}

/// One run of the sweep.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SweepPoint {
    /// Index in the sweep's fixed order (delta, factor, seed).
    pub index: usize,
    /// Shift of every d_k.
    pub delta_d: i32,
    /// Factor of F_scale.
    pub f_scale_factor: f32,
    /// Seed.
    pub seed: u64,
}

/// The result of one run.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SweepRow {
    /// The run.
    pub point: SweepPoint,
    /// Final LQI.
    pub lqi: f32,
    /// Convergence time (None: never converged).
    pub ct: Option<u32>,
    /// Every final metric of the run (the metric columns of `sweep.csv`; `lqi` and `ct` are among them).
    pub finals: Finals,
}

/// A loaded sweep: the file, the base scenario and every point.
pub struct Sweep {
    /// The sweep file as read.
    pub file: SweepFile,
    /// The base scenario (with the overrides).
    pub base: Scenario,
    /// The runs, in the fixed order.
    pub points: Vec<SweepPoint>,
    /// FNV-1a 64 hash of the sweep file's bytes.
    pub sweep_hash: u64,
    /// [`scenario_hash`] of the resolved base scenario.
    pub base_hash: u64,
    /// Overlays merged over the base scenario (recorded in the manifest).
    pub overlays: Vec<PathBuf>,
}

/// Hash of a resolved scenario: [`fnv1a64`] of its compact JSON (every
/// parameter, in the struct's fixed field order).
pub fn scenario_hash(sc: &Scenario) -> u64 {
    fnv1a64(&serde_json::to_vec(sc).expect("a scenario serializes"))
}

/// A hash as written in manifests and part files: `fnv1a64:` and 16 hex digits.
pub fn hash_hex(h: u64) -> String {
    format!("fnv1a64:{h:016x}")
}

/// The runs of a sweep file in its fixed order: every shift, every factor, every seed.
pub fn points_of(f: &SweepFile) -> Vec<SweepPoint> {
    let mut points = Vec::with_capacity(f.delta_d.len() * f.f_scale_factor.len() * f.seeds.len());
    for &delta_d in &f.delta_d {
        for &f_scale_factor in &f.f_scale_factor {
            for &seed in &f.seeds {
                points.push(SweepPoint { index: points.len(), delta_d, f_scale_factor, seed });
            }
        }
    }
    points
}

impl Sweep {
    /// Reads a sweep file and its base scenario (relative to the sweep file).
    pub fn load(path: &Path) -> Result<Self> {
        Self::load_with(path, &[], &[])
    }

    /// Reads a sweep file and its base scenario with `overlays` merged over the
    /// base scenario and `extra` overrides applied after the sweep file's own.
    pub fn load_with(path: &Path, overlays: &[PathBuf], extra: &[String]) -> Result<Self> {
        let text = crate::infile::read_toml_text(path)?;
        let dir = path.parent().unwrap_or(Path::new(".")).to_path_buf();
        let mut sw = Self::from_toml(&text, path, |base: &Path, overrides: &[String]| {
            let p = dir.join(base);
            let all: Vec<String> = overrides.iter().chain(extra).cloned().collect();
            Ok((Scenario::load_overlaid(&p, overlays, &all)?, p))
        })?;
        sw.overlays = overlays.to_vec();
        Ok(sw)
    }

    /// Parses a sweep file's text (`path` names it in messages); `load_base`
    /// resolves its `scenario` with the overrides, returning the scenario and
    /// the path to name it by.
    pub fn from_toml(
        text: &str,
        path: &Path,
        load_base: impl FnOnce(&Path, &[String]) -> Result<(Scenario, PathBuf)>,
    ) -> Result<Self> {
        let f: SweepFile = toml::from_str(text)
            .map_err(|e| Error::Parse { path: path.to_path_buf(), message: e.to_string().trim_end().to_string() })?;
        let invalid = |key: &str, value: String, allowed: &str| Error::Invalid {
            path: path.to_path_buf(),
            key: key.into(),
            value,
            allowed: allowed.into(),
        };
        if f.delta_d.is_empty() || f.f_scale_factor.is_empty() || f.seeds.is_empty() {
            return Err(invalid("delta_d / f_scale_factor / seeds", "[]".into(), "non-empty lists"));
        }
        check_distinct(path, "delta_d", &f.delta_d)?;
        check_distinct(path, "f_scale_factor", &f.f_scale_factor)?;
        check_distinct(path, "seeds", &f.seeds)?;
        for (i, x) in f.f_scale_factor.iter().enumerate() {
            if !(x.is_finite() && *x > 0.0 && *x <= 10.0) {
                return Err(invalid(&format!("f_scale_factor[{i}]"), x.to_string(), "a finite number in (0, 10]"));
            }
        }
        let (base, base_path) = load_base(&f.scenario, &f.overrides)?;
        let min_d = base.defense.safety_radius.iter().copied().fold(f32::INFINITY, f32::min);
        for &delta_d in &f.delta_d {
            if min_d + delta_d as f32 <= 0.0 {
                return Err(invalid(
                    "delta_d",
                    delta_d.to_string(),
                    &format!("shifts that keep every d_k > 0 (smallest d_k is {min_d})"),
                ));
            }
        }
        let points = points_of(&f);
        // Every point must be a valid scenario (for example the damping stability bound).
        for p in &points {
            point_scenario(&base, p).validate(&base_path, &[])?;
        }
        let base_hash = scenario_hash(&base);
        Ok(Sweep { file: f, base, points, sweep_hash: fnv1a64(text.as_bytes()), base_hash, overlays: Vec::new() })
    }
}

/// Whether a TOML text looks like a sweep file rather than a scenario (it
/// has a sweep's own keys at the top level: the robustness sweep's or the fronts sweep's).
pub fn looks_like_sweep(text: &str) -> bool {
    toml::from_str::<toml::Table>(text)
        .map(|t| ["delta_d", "f_scale_factor", "seeds", "angle"].iter().any(|k| t.contains_key(*k)))
        .unwrap_or(false)
        || is_plan(text)
}

/// A loaded sweep file of either kind.
pub enum AnySweep {
    /// The robustness sweep (`delta_d`, `f_scale_factor`, `seeds`).
    Robustness(Sweep),
    /// The fronts sweep (`angle`, `analysis`, `seeds`).
    Fronts(FrontsSweep),
    /// A general sweep (`[grid]`, `[points]` or `[sample]`).
    General(Box<SweepPlan>),
}

impl AnySweep {
    /// Reads a sweep file of any kind ([`is_plan`] and [`is_fronts`] tell them apart)
    /// with `overlays` merged over its base scenario and `extra` overrides after its own.
    pub fn load_with(path: &Path, overlays: &[PathBuf], extra: &[String]) -> Result<Self> {
        let text = crate::infile::read_toml_text(path)?;
        // Neither the robustness sweep's nor the fronts sweep's axes: a general
        // sweep (so that a misspelt `[grid]` is told the general form's fields).
        let legacy = toml::from_str::<toml::Table>(&text)
            .is_ok_and(|t| t.contains_key("delta_d") || t.contains_key("f_scale_factor"));
        Ok(if is_plan(&text) || (!legacy && !is_fronts(&text)) {
            AnySweep::General(Box::new(SweepPlan::load(path, overlays, extra)?))
        } else if is_fronts(&text) {
            AnySweep::Fronts(FrontsSweep::load_with(path, overlays, extra)?)
        } else {
            AnySweep::Robustness(Sweep::load_with(path, overlays, extra)?)
        })
    }

    /// Runs in the sweep.
    pub fn runs(&self) -> usize {
        match self {
            AnySweep::Robustness(s) => s.points.len(),
            AnySweep::Fronts(s) => s.points.len(),
            AnySweep::General(s) => s.runs().len(),
        }
    }

    /// The resolved base scenario.
    pub fn base(&self) -> &Scenario {
        match self {
            AnySweep::Robustness(s) => &s.base,
            AnySweep::Fronts(s) => &s.base,
            AnySweep::General(s) => &s.base,
        }
    }
}

/// The scenario of one sweep point.
pub fn point_scenario(base: &Scenario, p: &SweepPoint) -> Scenario {
    let mut sc = base.clone();
    sc.seed = p.seed;
    for d in sc.defense.safety_radius.iter_mut() {
        *d += p.delta_d as f32;
    }
    sc.skin.f_scale *= p.f_scale_factor;
    sc.output.snapshots.clear();
    sc
}

/// Runs `points` as one ensemble on the CPU backend (members stepped together
/// on all cores, each bit-for-bit as if alone).
pub fn run_points(base: &Scenario, points: &[SweepPoint]) -> Vec<SweepRow> {
    run_points_on(base, points, BackendChoice::Cpu).expect("the CPU backend does not fail").0
}

/// Runs `points` as one ensemble on `backend` (one set of buffers; on the GPU,
/// one dispatch per pass and one readback per analysis stage for all members).
/// Also returns the backend that ran them.
pub fn run_points_on(
    base: &Scenario,
    points: &[SweepPoint],
    backend: BackendChoice,
) -> Result<(Vec<SweepRow>, &'static str)> {
    let e = run_points_until(base, points, backend, None)?;
    Ok((e.rows, e.backend))
}

/// How an ensemble of sweep runs ended (rows of the robustness sweep by default).
#[derive(Clone, Debug)]
pub struct EnsembleRun<R = SweepRow> {
    /// One row per point, in the order given: the final values when the
    /// ensemble ran to the end; the values at `steps_completed` when it was interrupted.
    pub rows: Vec<R>,
    /// Backend that ran the ensemble.
    pub backend: &'static str,
    /// Steps every member completed.
    pub steps_completed: u32,
    /// The signal that stopped it before the last step, if one did.
    pub interrupted: Option<Signal>,
}

/// [`run_points_on`], stopping after the current step once `interrupt` is set.
pub fn run_points_until(
    base: &Scenario,
    points: &[SweepPoint],
    backend: BackendChoice,
    interrupt: Option<&Interrupt>,
) -> Result<EnsembleRun> {
    let members: Vec<Scenario> = points.iter().map(|p| point_scenario(base, p)).collect();
    if members.is_empty() {
        return Ok(EnsembleRun { rows: Vec::new(), backend: "cpu", steps_completed: 0, interrupted: None });
    }
    let (mut engine, note) = Engine::ensemble(&members, backend)?;
    if let Some(n) = note {
        crate::progress::note_once("backend", &n);
    }
    let mut interrupted = None;
    let bar = crate::progress::Progress::new(base.steps as u64, "steps", &format!("sweep of {} runs", members.len()));
    let summaries = simulate_members(&members, &mut engine, |_, _| {
        bar.inc(1);
        interrupted = crate::interrupt::requested(interrupt);
        interrupted.is_none()
    })
    .map_err(|e| {
        crate::guard::describe_member(e, |m| {
            let p = &points[m];
            format!("sweep point delta_d = {}, f_scale_factor = {}, seed = {}", p.delta_d, p.f_scale_factor, p.seed)
        })
    })?;
    let steps_completed = engine.step_index();
    // A signal after the last step stopped nothing: the runs are complete.
    if steps_completed >= base.steps {
        interrupted = None;
    }
    let rows = points
        .iter()
        .zip(summaries)
        .map(|(p, s)| SweepRow { point: *p, lqi: s.last.lqi, ct: s.ct, finals: Finals::of(&s) })
        .collect();
    Ok(EnsembleRun { rows, backend: engine.backend(), steps_completed, interrupted })
}

/// Runs the whole sweep (`shard` None) or shard `(i, n)` of it into `dir`
/// (which must exist): the manifest (`sweep.json`, or the shard's
/// `sweep.part-I-of-N.json`) says `running`, then how it ended; a complete
/// run writes `sweep.csv`, `sweep_summary.csv` and the plot (or the shard's
/// part file), an interrupted one no rows.
pub fn run_sweep_to_dir(
    sw: &Sweep,
    sweep_file: &Path,
    dir: &Path,
    shard: Option<(usize, usize)>,
    backend: BackendChoice,
    interrupt: Option<&Interrupt>,
) -> Result<EnsembleRun> {
    let points = shard.map_or_else(|| sw.points.clone(), |(i, n)| shard_points(&sw.points, i, n));
    let m = SweepManifest::start(sw, sweep_file, shard);
    drive_to_dir(m, dir, shard, || run_points_until(&sw.base, &points, backend, interrupt), write_outputs)
}

/// The run of a sweep of either kind into `dir`: the manifest `m` written
/// before and after `run`, then the part file (a shard) or `write_whole`'s
/// files (the whole sweep) of a complete run.
pub(crate) fn drive_to_dir<R: PartRow>(
    mut m: SweepManifest,
    dir: &Path,
    shard: Option<(usize, usize)>,
    run: impl FnOnce() -> Result<EnsembleRun<R>>,
    write_whole: impl FnOnce(&mut [R], &Path) -> Result<()>,
) -> Result<EnsembleRun<R>> {
    let t0 = std::time::Instant::now();
    let name = shard.map_or("sweep.json".to_string(), |(i, n)| shard::part_manifest_name(i, n));
    m.write(dir, &name)?;
    let result = run().and_then(|mut e| {
        m.finish(&e, t0.elapsed().as_secs_f64());
        if e.interrupted.is_none() {
            match shard {
                Some((i, n)) => m.rows_digest = Some(write_part(&e.rows, dir, i, n, &m)?),
                None => write_whole(&mut e.rows, dir)?,
            }
        }
        Ok(e)
    });
    if let Err(err) = &result {
        m.fail(err, t0.elapsed().as_secs_f64());
    }
    m.write(dir, &name)?;
    result
}

/// Parses `I/N` (0 <= I < N).
pub fn parse_shard(s: &str) -> Result<(usize, usize)> {
    let bad = || Error::BadOption {
        option: "--shard",
        message: format!("`{s}`: expected I/N with integers 0 <= I < N, e.g. 0/4"),
    };
    let (i, n) = s.split_once('/').ok_or_else(bad)?;
    let (i, n): (usize, usize) = (i.trim().parse().map_err(|_| bad())?, n.trim().parse().map_err(|_| bad())?);
    if n == 0 || i >= n {
        return Err(bad());
    }
    Ok((i, n))
}

/// Refuses a sweep axis that lists a value twice (it would run the same
/// point twice and count it twice in `runs`), naming the key and both positions.
pub(crate) fn check_distinct<T: PartialEq + std::fmt::Debug>(path: &Path, key: &str, v: &[T]) -> Result<()> {
    for (j, x) in v.iter().enumerate() {
        if let Some(i) = v[..j].iter().position(|y| y == x) {
            return Err(Error::Invalid {
                path: path.to_path_buf(),
                key: format!("{key}[{j}]"),
                value: format!("{x:?}"),
                allowed: format!("distinct values (it repeats {key}[{i}]); each point runs once"),
            });
        }
    }
    Ok(())
}
