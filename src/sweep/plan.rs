//! General sweeps (issue 20): a sweep file naming a scenario and the runs to
//! make of it, as a `[grid]` of keys crossed with `seeds`, a `[points]` file
//! (a CSV design made elsewhere) or a `[sample]` design (LHS, Sobol or random
//! over ranges). Every key is one that `run --set` accepts, and every run's
//! scenario is made exactly as `run --overlay ... --set ...` makes it: the
//! scenario, the overlays, the sweep file's `overrides`, the caller's extra
//! sets, then the run's `key=value`s and its seed. So a row of `sweep.csv`
//! equals the same run made alone.
//!
//! The library API is [`SweepPlan`]: [`SweepPlan::load`] reads and checks the
//! whole sweep (every run's scenario built and validated, duplicates refused)
//! before anything runs; [`SweepPlan::runs`] lists the runs;
//! [`SweepPlan::run_chunk`] runs some of them as ensembles and returns their
//! [`PlanRow`]s; [`SweepPlan::header`] and [`SweepPlan::csv_text`] give
//! `sweep.csv` exactly as the command writes it. A caller may run the chunks
//! anywhere (threads, processes, a cluster) and join the rows: the CSV text of
//! the joined rows is the CLI's `sweep.csv`, byte for byte, on the CPU backend.

use std::collections::HashMap;
use std::ops::Range;
use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};

use super::finals::{Finals, FINALS_HEADER};
use super::plan_input::{self, Located};
use super::{fnv1a64, scenario_hash, EnsembleRun};
use crate::error::{Error, Result};
use crate::interrupt::Interrupt;
use crate::run::{simulate_members, BackendChoice, Engine};
use crate::scenario::{Overrides, Scenario};

/// A general sweep file as parsed (the manifest records it).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PlanFile {
    /// The scenario: a path relative to the sweep file, or a shipped scenario's name (`barrier.toml`).
    pub scenario: String,
    /// Overrides applied to the scenario before the runs' keys (`key=value`, as `--set`).
    #[serde(default)]
    pub overrides: Vec<String>,
    /// Seeds crossed with every point (the scenario's own seed when absent).
    #[serde(default)]
    pub seeds: Option<Vec<u64>>,
    /// `[grid]`: each key's values, crossed (the first key outermost, the seed innermost).
    #[serde(default)]
    pub grid: Option<toml::Table>,
    /// `[points]`: a CSV file of points.
    #[serde(default)]
    pub points: Option<PointsSpec>,
    /// `[sample]`: a sampled design.
    #[serde(default)]
    pub sample: Option<SampleSpec>,
}

/// `[points]` of a sweep file.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PointsSpec {
    /// The CSV file (relative to the sweep file): a header of keys (and
    /// optionally `seed`), then one point per line.
    pub file: PathBuf,
}

/// How a `[sample]` design places its points.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum SampleMethod {
    /// Latin hypercube: one point per stratum of every key.
    Lhs,
    /// The Sobol sequence (Joe-Kuo direction numbers), digitally shifted by a nonzero seed.
    Sobol,
    /// Independent uniform points.
    Random,
}

/// `[sample]` of a sweep file.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SampleSpec {
    /// The design.
    pub method: SampleMethod,
    /// Points in the design (each crossed with the seeds).
    pub n: usize,
    /// Seed of the design (not of the runs).
    pub seed: u64,
    /// `[sample.ranges]`: per key, `[low, high]` (integers for an integer key, both ends included).
    pub ranges: toml::Table,
}

/// One run of a sweep: its index in the sweep's order, its keys' values as
/// written (in [`SweepPlan::keys`]' order), its seed.
#[derive(Clone, Debug, PartialEq, Eq, Hash, Serialize, Deserialize)]
pub struct PlanRun {
    /// Index in the sweep's fixed order.
    pub index: usize,
    /// The value of each key, as the sweep file (or points file) writes it.
    pub values: Vec<String>,
    /// Seed of the run.
    pub seed: u64,
}

/// The result of one run: the run and its final metrics.
#[derive(Clone, Debug, PartialEq)]
pub struct PlanRow {
    /// The run.
    pub run: PlanRun,
    /// The final metrics (the columns of [`FINALS_HEADER`]).
    pub finals: Finals,
}

/// The form of a general sweep.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum PlanForm {
    /// `[grid]`.
    Grid,
    /// `[points]`.
    Points,
    /// `[sample]`.
    Sample,
}

/// What a manifest records of a general sweep: the file as parsed, its keys and every run.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PlanSpec {
    /// The form.
    pub form: PlanForm,
    /// The sweep file as parsed.
    pub file: PlanFile,
    /// The keys, in the order of `sweep.csv`'s columns.
    pub keys: Vec<String>,
    /// Every run, in order.
    pub runs: Vec<PlanRun>,
}

/// A loaded, checked general sweep.
pub struct SweepPlan {
    /// What the manifest records (the file, keys and runs).
    pub spec: PlanSpec,
    /// The scenario with the overlays, `overrides` and extra sets, before any run's keys.
    pub base: Scenario,
    /// Each run's scenario, in run order.
    members: Vec<Scenario>,
    /// FNV-1a 64 of the sweep file's bytes (and of the points file's, when it has one).
    pub sweep_hash: u64,
    /// [`scenario_hash`] of [`SweepPlan::base`].
    pub base_hash: u64,
    /// The overlays merged over the scenario.
    pub overlays: Vec<PathBuf>,
}

/// Whether a TOML text is a general sweep file (it has `[grid]`, `[points]` or `[sample]`).
pub fn is_plan(text: &str) -> bool {
    // A scenario file has a `[grid]` table of its own (the neighbour grid), but no
    // top-level `scenario`: a general sweep names its scenario.
    toml::from_str::<toml::Table>(text).is_ok_and(|t| {
        t.get("scenario").is_some_and(toml::Value::is_str)
            && (t.contains_key("grid") || t.contains_key("points") || t.contains_key("sample"))
    })
}

/// A CSV cell: quoted (RFC 4180) when it holds a comma, a quote or a line break.
pub fn csv_cell(s: &str) -> String {
    if s.contains([',', '"', '\n', '\r']) {
        format!("\"{}\"", s.replace('"', "\"\""))
    } else {
        s.to_string()
    }
}

/// The scenario's text and the name it goes by: a file next to the sweep file, else a shipped one.
fn scenario_source(file: &PlanFile, path: &Path, text: &str) -> Result<(String, PathBuf)> {
    let dir = path.parent().unwrap_or(Path::new("."));
    let p = dir.join(&file.scenario);
    if p.is_file() {
        let t = crate::infile::read_toml_text(&p)?;
        return Ok((t, p));
    }
    let name = if file.scenario.ends_with(".toml") { file.scenario.clone() } else { format!("{}.toml", file.scenario) };
    match crate::shipped::text(&name) {
        Some(t) => Ok((t.to_string(), crate::shipped::label(&name))),
        None => {
            let names: Vec<&str> = crate::shipped::FILES.iter().map(|(n, _)| *n).collect();
            Err(Error::SweepKey {
                path: plan_input::at_line(path, text, None, "scenario"),
                key: "scenario".into(),
                message: format!(
                    "`{}` is neither a file next to the sweep file ({} does not exist) nor a shipped scenario ({})",
                    file.scenario,
                    p.display(),
                    names.join(", ")
                ),
            })
        }
    }
}

impl SweepPlan {
    /// Reads the general sweep file `path` and checks it whole before any run:
    /// the scenario (`overlays` merged over it, then the file's `overrides`,
    /// then `sets`), every key and value (each run's scenario built and
    /// validated as `run --set` would), no run repeated. An error names the
    /// file, the line and the key.
    pub fn load(path: &Path, overlays: &[PathBuf], sets: &[String]) -> Result<SweepPlan> {
        Self::from_text(crate::infile::read_toml_text(path)?, path, overlays, sets)
    }

    /// [`SweepPlan::load`] of the text of a sweep file named `path` (a built-in
    /// one's label: its scenario is then a shipped one).
    pub fn from_text(text: String, path: &Path, overlays: &[PathBuf], sets: &[String]) -> Result<SweepPlan> {
        let file: PlanFile = toml::from_str(&text)
            .map_err(|e| Error::Parse { path: path.to_path_buf(), message: e.to_string().trim_end().to_string() })?;
        let (scenario_text, scenario_path) = scenario_source(&file, path, &text)?;
        // A sweep writes no snapshots (they change no metric): dropping them
        // first lets `overrides = ["steps=50"]` cut a scenario with later snapshots.
        let mut common: Vec<String> = std::iter::once("output.snapshots=[]".to_string())
            .chain(file.overrides.iter().cloned())
            .chain(sets.iter().cloned())
            .collect();
        let make = |set: &[String]| -> Result<Scenario> {
            let ov = Overrides { overlays: overlays.to_vec(), ..Overrides::from_set(set) };
            Ok(Scenario::from_toml_overlaid(&scenario_text, &scenario_path, &ov)?.0)
        };
        let base = make(&common).map_err(|e| match e {
            // An override of the file's (not of the command's `--set`): name its line.
            Error::Override { ref arg, .. } if !sets.contains(arg) => Error::SweepKey {
                path: plan_input::at_line(path, &text, None, "overrides"),
                key: "overrides".into(),
                message: e.to_string(),
            },
            e => Error::Parse {
                path: path.to_path_buf(),
                message: format!("its scenario with the overlays, `overrides` and --set: {e}"),
            },
        })?;
        let design = plan_input::read_design(&file, path, &text, &base)?;
        // A sampled key's range is checked at its ends, before any value inside it.
        for (j, (lo, hi)) in design.range_ends.iter().enumerate() {
            for end in [lo, hi] {
                let mut one = common.clone();
                one.push(format!("{}={end}", design.keys[j]));
                if let Err(e) = make(&one) {
                    return Err(Error::SweepKey {
                        path: design.located[0].keys[j].clone(),
                        key: design.keys[j].clone(),
                        message: format!("the range [{lo}, {hi}] leaves the key's allowed values at {end}: {e}"),
                    });
                }
            }
        }
        let mut members = Vec::with_capacity(design.runs.len());
        let mut seen: HashMap<u64, usize> = HashMap::new();
        let n_common = common.len();
        for (r, loc) in design.runs.iter().zip(&design.located) {
            common.truncate(n_common);
            common.extend(design.keys.iter().zip(&loc.sets).map(|(k, v)| format!("{k}={v}")));
            common.push(format!("seed={}", r.seed));
            let sc = make(&common).map_err(|e| attribute(e, &design.keys, r, loc, &make, &common[..n_common]))?;
            if let Some(&first) = seen.get(&scenario_hash(&sc)) {
                return Err(duplicate(&design, r, first, loc));
            }
            seen.insert(scenario_hash(&sc), r.index);
            members.push(sc);
        }
        let mut hash_bytes = text.into_bytes();
        hash_bytes.extend_from_slice(&design.extra_bytes);
        let base_hash = scenario_hash(&base);
        Ok(SweepPlan {
            spec: PlanSpec { form: design.form, file, keys: design.keys, runs: design.runs },
            base,
            members,
            sweep_hash: fnv1a64(&hash_bytes),
            base_hash,
            overlays: overlays.to_vec(),
        })
    }

    /// The keys, in the order of `sweep.csv`'s columns (as the file writes them).
    pub fn keys(&self) -> &[String] {
        &self.spec.keys
    }

    /// Every run, in the sweep's order.
    pub fn runs(&self) -> &[PlanRun] {
        &self.spec.runs
    }

    /// The scenario of run `index`, as `run --set` would make it (snapshots dropped).
    pub fn member(&self, index: usize) -> &Scenario {
        &self.members[index]
    }

    /// The header of `sweep.csv`: the keys as written, `seed`, then [`FINALS_HEADER`].
    pub fn header(&self) -> String {
        header_of(&self.spec.keys)
    }

    /// Runs `range` of the runs (as indices into [`SweepPlan::runs`]) on
    /// `backend`: the runs with the same step count as one ensemble each.
    /// Rows in run order.
    pub fn run_chunk(&self, range: Range<usize>, backend: BackendChoice) -> Result<Vec<PlanRow>> {
        let idx: Vec<usize> = range.collect();
        Ok(self.run_indices(&idx, backend, None, &mut |_| {})?.rows)
    }

    /// Runs the runs `indices` (ascending) on `backend`, stopping after the
    /// current step once `interrupt` is set; `progress` hears how many
    /// member-steps each step completed. The runs with the same step count run
    /// as one ensemble, in the order of their first run.
    pub fn run_indices(
        &self,
        indices: &[usize],
        backend: BackendChoice,
        interrupt: Option<&Interrupt>,
        progress: &mut dyn FnMut(u64),
    ) -> Result<EnsembleRun<PlanRow>> {
        if let Some(&bad) = indices.iter().find(|&&i| i >= self.members.len()) {
            return Err(Error::BadOption {
                option: "sweep runs",
                message: format!("run {bad} is not a run of this sweep (it has {})", self.members.len()),
            });
        }
        let mut groups: Vec<(u32, Vec<usize>)> = Vec::new();
        for &i in indices {
            let steps = self.members[i].steps;
            match groups.iter_mut().find(|g| g.0 == steps) {
                Some(g) => g.1.push(i),
                None => groups.push((steps, vec![i])),
            }
        }
        let mut rows = Vec::with_capacity(indices.len());
        let mut out = EnsembleRun { rows: Vec::new(), backend: "cpu", steps_completed: 0, interrupted: None };
        for (_, g) in groups {
            let e = self.run_ensemble(&g, backend, interrupt, progress)?;
            out.backend = e.backend;
            out.steps_completed = e.steps_completed;
            if e.interrupted.is_some() {
                out.interrupted = e.interrupted;
                return Ok(out);
            }
            rows.extend(e.rows);
        }
        rows.sort_by_key(|r| r.run.index);
        out.rows = rows;
        Ok(out)
    }

    /// Runs `group` (runs with one step count) as one ensemble.
    fn run_ensemble(
        &self,
        group: &[usize],
        backend: BackendChoice,
        interrupt: Option<&Interrupt>,
        progress: &mut dyn FnMut(u64),
    ) -> Result<EnsembleRun<PlanRow>> {
        let members: Vec<Scenario> = group.iter().map(|&i| self.members[i].clone()).collect();
        let (mut engine, note) = Engine::ensemble(&members, backend)?;
        if let Some(n) = note.filter(|_| backend != BackendChoice::Cpu) {
            eprintln!("note: {n}");
        }
        let mut interrupted = None;
        let summaries = simulate_members(&members, &mut engine, |ms, _| {
            progress(ms.len() as u64);
            interrupted = crate::interrupt::requested(interrupt);
            interrupted.is_none()
        })
        .map_err(|e| {
            crate::guard::describe_member(e, |m| {
                let r = &self.spec.runs[group[m]];
                format!("sweep run {} ({})", r.index, label(&self.spec.keys, r))
            })
        })?;
        let steps_completed = engine.step_index();
        if steps_completed >= members[0].steps {
            interrupted = None;
        }
        let rows = group
            .iter()
            .zip(&summaries)
            .map(|(&i, s)| PlanRow { run: self.spec.runs[i].clone(), finals: Finals::of(s) })
            .collect();
        Ok(EnsembleRun { rows, backend: engine.backend(), steps_completed, interrupted })
    }

    /// `sweep.csv` of `rows` (any order; written in run order): [`SweepPlan::header`], then a line per row.
    pub fn csv_text(&self, rows: &[PlanRow]) -> String {
        csv_text(&self.spec.keys, rows)
    }
}

/// The header of `sweep.csv` for `keys`.
pub fn header_of(keys: &[String]) -> String {
    let mut h: Vec<String> = keys.iter().map(|k| csv_cell(k)).collect();
    h.push("seed".into());
    format!("{},{FINALS_HEADER}", h.join(","))
}

/// One line of `sweep.csv` (no line break): the values, the seed, the metrics.
pub fn row_line(r: &PlanRow) -> String {
    let mut s = String::new();
    for v in &r.run.values {
        s.push_str(&csv_cell(v));
        s.push(',');
    }
    format!("{s}{},{}", r.run.seed, r.finals.cells())
}

/// `sweep.csv` for `keys` and `rows` (sorted by run index).
pub fn csv_text(keys: &[String], rows: &[PlanRow]) -> String {
    let mut sorted: Vec<&PlanRow> = rows.iter().collect();
    sorted.sort_by_key(|r| r.run.index);
    let mut s = header_of(keys);
    s.push('\n');
    for r in sorted {
        s.push_str(&row_line(r));
        s.push('\n');
    }
    s
}

/// The refusal of run `r`, which makes the same scenario and seed as run `first`.
fn duplicate(design: &plan_input::Design, r: &PlanRun, first: usize, loc: &Located) -> Error {
    let earlier = &design.runs[first];
    let differ: Vec<usize> = (0..design.keys.len()).filter(|&j| r.values[j] != earlier.values[j]).collect();
    // The seeds and a grid's values are checked distinct as written: equal
    // values here are a repeated row (points) or sampled point.
    let (path, key) = match differ.first() {
        None => (loc.run.clone(), design.keys.join(", ")),
        Some(&j) => (loc.keys[j].clone(), design.keys[j].clone()),
    };
    let hint = match design.form {
        PlanForm::Sample => {
            " (a sampled integer key has fewer values than the design's points: widen its range or lower n)"
        }
        _ => "; remove one",
    };
    Error::SweepKey {
        path,
        key,
        message: format!(
            "run {} ({}) repeats run {first} ({}): the same scenario and seed{hint}",
            r.index,
            label(&design.keys, r),
            label(&design.keys, earlier)
        ),
    }
}

/// `key = value, ..., seed = S` of a run.
fn label(keys: &[String], r: &PlanRun) -> String {
    let mut parts: Vec<String> = keys.iter().zip(&r.values).map(|(k, v)| format!("{k} = {v}")).collect();
    parts.push(format!("seed = {}", r.seed));
    parts.join(", ")
}

/// Names the key (file and line) that made run `r`'s scenario fail: the first
/// key whose value alone fails, else the run's whole combination.
fn attribute(
    e: Error,
    keys: &[String],
    r: &PlanRun,
    loc: &Located,
    make: &dyn Fn(&[String]) -> Result<Scenario>,
    common: &[String],
) -> Error {
    if matches!(e, Error::Io { .. }) {
        return e;
    }
    for (j, k) in keys.iter().enumerate() {
        let mut one = common.to_vec();
        one.push(format!("{k}={}", loc.sets[j]));
        if let Err(alone) = make(&one) {
            return Error::SweepKey {
                path: loc.keys[j].clone(),
                key: k.clone(),
                message: format!("value {}: {alone}", r.values[j]),
            };
        }
    }
    Error::SweepKey {
        path: loc.run.clone(),
        key: keys.join(", "),
        message: format!("run {} ({}) is not a valid scenario: {e}", r.index, label(keys, r)),
    }
}
