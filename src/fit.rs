//! `skinswarm fit`: fits scenario keys to targets on experiments.
//!
//! A fit file names the parameters (scenario keys with bounds, linear or log
//! scale), the experiments (sweeps or scenarios with seeds, see
//! [`crate::experiment`]), the targets (a statistic of an experiment with a
//! target value or band, a tolerance and a weight) and the budget. The
//! optimiser works in the unit cube of the parameters' scales; each
//! evaluation runs all the experiments' members as ensembles and scores
//! `loss = sum weight (distance / tolerance)^2` (distance 0 inside a band),
//! plus a penalty for leaving the bounds. The optimisers are argmin's
//! Nelder-Mead (restarted from the best point with a smaller simplex when it
//! converges before the budget) and the `cmaes` crate's CMA-ES.
//! The files written are in [`crate::fit_out`].

use std::path::{Path, PathBuf};
use std::time::Instant;

use serde::{Deserialize, Serialize};

use crate::error::{Error, Result};
use crate::experiment::{run_all, ExperimentSpec, Loaded, MemberResult, StatSpec};
use crate::run::BackendChoice;

/// Loss of an evaluation whose scenario is invalid (for example unstable damping).
pub const INVALID_LOSS: f64 = 1e9;
/// Weight of the squared distance outside the unit cube.
const BOUND_PENALTY: f64 = 100.0;
/// Loss added to a point that misses a constraint, above any feasible point's
/// (whose target loss is capped just below it).
pub const INFEASIBLE_LOSS: f64 = 1e6;

/// The loss of a point whose objectives have the values `vals`, by the
/// feasibility rule (Deb 2000): a feasible point scores its targets' loss
/// (capped below [`INFEASIBLE_LOSS`]); a point that misses a constraint scores
/// `INFEASIBLE_LOSS` plus its constraints' violation `sum (distance /
/// tolerance)^2`, so every feasible point beats every infeasible one, and among
/// infeasible points the one nearer to keeping the claims wins, which leads
/// the search back into the feasible set. A penalty would instead trade a
/// broken constraint against targets met, which is how a fit of figure 3 alone
/// bought figure 3 by breaking the defense (docs/model.md).
pub fn score(objectives: &[Objective], vals: &[f64]) -> f64 {
    let mut target = 0.0;
    let mut violation = 0.0;
    let mut feasible = true;
    for (o, &x) in objectives.iter().zip(vals) {
        match o.role {
            Role::Target => target += o.loss(x),
            Role::Constraint => {
                feasible &= o.feasible(x);
                violation += o.loss(x);
            }
        }
    }
    if feasible {
        target.min(INFEASIBLE_LOSS * 0.999_999)
    } else {
        INFEASIBLE_LOSS + violation.min(INVALID_LOSS - INFEASIBLE_LOSS)
    }
}

/// The optimiser.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Optimiser {
    /// argmin's Nelder-Mead simplex, restarted while budget remains.
    #[default]
    NelderMead,
    /// CMA-ES (the `cmaes` crate), restarted while budget remains.
    Cmaes,
}

/// Scale on which a parameter is searched.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Scale {
    /// Uniform in [min, max].
    #[default]
    Linear,
    /// Uniform in [ln min, ln max] (min > 0).
    Log,
}

/// A fitted parameter: one value written to one or more scenario keys.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ParamSpec {
    /// The scenario keys that take the value (`--set` syntax, e.g. `defense.c1a[2][2]`).
    pub keys: Vec<String>,
    /// Lower bound.
    pub min: f64,
    /// Upper bound.
    pub max: f64,
    /// Search scale.
    #[serde(default)]
    pub scale: Scale,
    /// Start value (default: the geometric or arithmetic middle of the bounds).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub start: Option<f64>,
}

impl ParamSpec {
    /// The value at unit coordinate `u` in [0, 1], rounded to f32 (the scenario's precision).
    pub fn at(&self, u: f64) -> f64 {
        let x = match self.scale {
            Scale::Linear => self.min + u * (self.max - self.min),
            Scale::Log => self.min * (self.max / self.min).powf(u),
        };
        x as f32 as f64
    }

    /// The unit coordinate of `x`.
    pub fn unit(&self, x: f64) -> f64 {
        match self.scale {
            Scale::Linear => (x - self.min) / (self.max - self.min),
            Scale::Log => (x / self.min).ln() / (self.max / self.min).ln(),
        }
    }
}

/// A target: a statistic, its wanted value or band, tolerance and weight.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TargetSpec {
    /// Column name in fit.csv (letters, digits, `_`, `-`, `.`).
    pub name: String,
    /// The statistic.
    pub of: StatSpec,
    /// Wanted value.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub value: Option<f64>,
    /// Wanted band `[lo, hi]` (no loss inside).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub band: Option<[f64; 2]>,
    /// Distance that costs `weight` (default: the band's width, or 5 % of |value|).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub tolerance: Option<f64>,
    /// Weight of the target.
    #[serde(default = "one")]
    pub weight: f64,
}

fn one() -> f64 {
    1.0
}

impl TargetSpec {
    /// The target's loss term for the statistic's value `x`.
    pub fn loss(&self, x: f64) -> f64 {
        let (d, tol) = match (self.value, self.band) {
            (Some(v), _) => ((x - v).abs(), self.tolerance.unwrap_or((0.05 * v.abs()).max(1e-6))),
            (None, Some([lo, hi])) => ((lo - x).max(x - hi).max(0.0), self.tolerance.unwrap_or((hi - lo).max(1e-6))),
            (None, None) => (0.0, 1.0),
        };
        self.weight * (d / tol) * (d / tol)
    }
}

/// The budget of a fit.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Budget {
    /// Evaluations at most.
    pub evaluations: u32,
    /// Wall-clock seconds at most (checked before each evaluation).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub seconds: Option<f64>,
}

/// A fit file.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct FitFile {
    /// One line on what is fitted.
    #[serde(default)]
    pub description: String,
    /// The optimiser.
    #[serde(default)]
    pub optimiser: Optimiser,
    /// Seed of CMA-ES's sampling (Nelder-Mead is deterministic).
    #[serde(default = "seed_one")]
    pub seed: u64,
    /// Initial step (simplex edge, or CMA-ES sigma) in the unit cube, in (0, 1].
    #[serde(default = "initial_step")]
    pub initial_step: f64,
    /// The budget.
    pub budget: Budget,
    /// Fitted parameters.
    #[serde(rename = "parameter")]
    pub parameters: Vec<ParamSpec>,
    /// Experiments of the file's own targets.
    #[serde(rename = "experiment", default)]
    pub experiments: Vec<ExperimentSpec>,
    /// The file's own targets (statistics of its experiments).
    #[serde(rename = "target", default)]
    pub targets: Vec<TargetSpec>,
    /// The report's claims (`skinswarm reproduce`) as targets and constraints.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub claims: Option<ClaimsSpec>,
    /// The searches of `fit --reach`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub reach: Option<ReachSpec>,
}

/// The searches of `fit --reach` (`[reach]`): which missed claims, and the budget of each.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ReachSpec {
    /// Evaluations per claim at most (a search stops early once its claim is met).
    #[serde(default = "reach_evaluations")]
    pub evaluations: u32,
    /// Wall-clock seconds per claim at most.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub seconds: Option<f64>,
    /// The missed claims searched (ids or prefixes ending in `*`; default every one).
    #[serde(default = "every_claim")]
    pub claims: Vec<String>,
}

impl Default for ReachSpec {
    fn default() -> Self {
        ReachSpec { evaluations: reach_evaluations(), seconds: None, claims: every_claim() }
    }
}

fn reach_evaluations() -> u32 {
    60
}
fn every_claim() -> Vec<String> {
    vec!["*".into()]
}

/// The report's claims that a fit targets or must keep (`[claims]`).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ClaimsSpec {
    /// Claim ids fitted (an id, or a prefix ending in `*`), each `weight (distance / tolerance)^2`.
    #[serde(default)]
    pub targets: Vec<String>,
    /// Claim ids the fitted set must keep (feasibility rule: see [`crate::fit`]).
    #[serde(default)]
    pub constraints: Vec<String>,
    /// The claim experiments run seeds 1..=seeds, as `reproduce --seeds`.
    #[serde(default = "claim_seeds")]
    pub seeds: u64,
    /// Directory of the scenarios the claim experiments run, relative to the fit file (default: its own).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub scenarios: Option<PathBuf>,
    /// Loss added for each target claim outside its band (default 10): the report
    /// counts claims met, so the fit should prefer meeting one more claim to
    /// moving another one closer by about three tolerances (`3^2 = 9 < 10`).
    #[serde(default = "miss_cost")]
    pub miss_cost: f64,
}

fn miss_cost() -> f64 {
    10.0
}

fn claim_seeds() -> u64 {
    crate::claims::DEFAULT_SEEDS
}

/// Whether an objective is minimised or kept.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Role {
    /// Its loss is minimised.
    Target,
    /// It must be met; a point that misses it is infeasible.
    Constraint,
}

/// What an objective measures: a target of the file, or a claim of the report.
#[derive(Clone, Debug)]
pub enum Measure {
    /// A `[[target]]` of the fit file.
    File(TargetSpec),
    /// A claim of the report.
    Claim(crate::claims::Claim),
}

/// One column of fit.csv: a target or a constraint.
#[derive(Clone, Debug)]
pub struct Objective {
    /// Its name in fit.csv (a target's name, or the claim's id).
    pub name: String,
    /// Target or constraint.
    pub role: Role,
    /// What it measures.
    pub measure: Measure,
    /// Loss added when a claim is missed (`[claims] miss_cost`; 0 for a file target and a constraint).
    pub miss_cost: f64,
}

impl Objective {
    /// Its value over the experiments' results.
    pub fn value(&self, experiments: &[Loaded], results: &[Vec<MemberResult>]) -> f64 {
        match &self.measure {
            Measure::File(t) => t.of.value(experiments, results).mean,
            Measure::Claim(c) => c.value(experiments, results).mean,
        }
    }

    /// Whether `x` meets the objective: its claim's band, or its target's value or band (zero loss).
    pub fn met(&self, x: f64) -> bool {
        match &self.measure {
            Measure::Claim(c) => c.met(x),
            Measure::File(t) => t.loss(x) == 0.0,
        }
    }

    /// Whether `x` keeps the objective (a target always does; a constraint when its claim is met).
    pub fn feasible(&self, x: f64) -> bool {
        match (&self.measure, self.role) {
            (_, Role::Target) => true,
            (Measure::Claim(c), Role::Constraint) => c.met(x),
            (Measure::File(t), Role::Constraint) => t.loss(x) == 0.0,
        }
    }

    /// `weight (distance / tolerance)^2` of the value `x` (0 when it is met), plus
    /// `miss_cost` for a claim outside its band.
    pub fn loss(&self, x: f64) -> f64 {
        match &self.measure {
            Measure::File(t) => t.loss(x),
            Measure::Claim(c) => (c.distance(x) / c.tolerance).powi(2) + if c.met(x) { 0.0 } else { self.miss_cost },
        }
    }
}

/// The roles the `[claims]` of a fit file give the report's claims (see [`claim_roles`]).
#[derive(Clone, Debug, Default)]
pub struct ClaimRoles {
    /// Target patterns.
    pub targets: Vec<String>,
    /// Constraint patterns.
    pub constraints: Vec<String>,
}

impl ClaimRoles {
    /// `target`, `constraint` or `held out`.
    pub fn of(&self, c: &crate::claims::Claim) -> &'static str {
        if self.targets.iter().any(|p| crate::claims::matches(&c.id, p)) {
            "target"
        } else if self.constraints.iter().any(|p| crate::claims::matches(&c.id, p)) {
            "constraint"
        } else {
            "held out"
        }
    }
}

/// The claim patterns of the fit file at `path` (empty when it has no `[claims]`).
pub fn claim_roles(path: &Path) -> Result<ClaimRoles> {
    let text = crate::infile::read_toml_text(path)?;
    let file: FitFile = toml::from_str(&text)
        .map_err(|e| Error::Parse { path: path.to_path_buf(), message: e.to_string().trim_end().to_string() })?;
    Ok(file.claims.map_or_else(ClaimRoles::default, |c| ClaimRoles { targets: c.targets, constraints: c.constraints }))
}

fn seed_one() -> u64 {
    1
}
fn initial_step() -> f64 {
    0.25
}

/// A loaded fit: the file, where it lives, the overlays under it and the experiments at the start.
pub struct Fit {
    /// The fit file as read.
    pub file: FitFile,
    /// Its path.
    pub path: PathBuf,
    /// Overlays merged over every experiment's scenario.
    pub overlays: Vec<PathBuf>,
    /// The experiments at the start point (for the manifest and the overlay's reference).
    pub start: Vec<Loaded>,
    /// The targets and constraints, in fit.csv's order: the file's targets, then the claims'.
    pub objectives: Vec<Objective>,
    /// The start point in the unit cube, when it is not the parameters' `start` (`fit --reach`).
    pub start_at: Option<Vec<f64>>,
    /// End at the first point that meets every objective (`fit --reach`).
    pub stop_when_met: bool,
}

fn invalid(path: &Path, key: &str, value: impl ToString, allowed: &str) -> Error {
    Error::Invalid { path: path.to_path_buf(), key: key.into(), value: value.to_string(), allowed: allowed.into() }
}

impl Fit {
    /// Reads and checks a fit file; `overlays` apply to every experiment.
    pub fn load(path: &Path, overlays: &[PathBuf]) -> Result<Self> {
        let text = crate::infile::read_toml_text(path)?;
        let file: FitFile = toml::from_str(&text)
            .map_err(|e| Error::Parse { path: path.to_path_buf(), message: e.to_string().trim_end().to_string() })?;
        check_file(&file, path)?;
        let mut fit = Fit {
            file,
            path: path.to_path_buf(),
            overlays: overlays.to_vec(),
            start: Vec::new(),
            objectives: Vec::new(),
            start_at: None,
            stop_when_met: false,
        };
        fit.objectives = fit
            .file
            .targets
            .iter()
            .map(|t| Objective {
                name: t.name.clone(),
                role: Role::Target,
                measure: Measure::File(t.clone()),
                miss_cost: 0.0,
            })
            .collect();
        if let Some(c) = &fit.file.claims {
            let u0 = fit.start_unit();
            let steps = crate::claims::barrier_steps(&fit.claim_dir(), overlays, &fit.overrides(&u0))?;
            let all = crate::claims::all(steps);
            let targets = crate::claims::select(&all, &c.targets, path, "claims.targets")?;
            let constraints = crate::claims::select(&all, &c.constraints, path, "claims.constraints")?;
            if let Some(both) = targets.iter().find(|t| constraints.iter().any(|k| k.id == t.id)) {
                return Err(invalid(path, "claims.constraints", &both.id, "claims that are not also targets"));
            }
            for (list, role, miss) in [(targets, Role::Target, c.miss_cost), (constraints, Role::Constraint, 0.0)] {
                for cl in list {
                    let measure = Measure::Claim(cl.clone());
                    fit.objectives.push(Objective { name: cl.id.clone(), role, measure, miss_cost: miss });
                }
            }
        }
        let u0 = fit.start_unit();
        fit.start = fit.load_experiments(&fit.overrides(&u0))?;
        for (i, t) in fit.file.targets.iter().enumerate() {
            t.of.check(&fit.start, path, &format!("target[{i}] ({})", t.name))?;
        }
        Ok(fit)
    }

    /// A fit of the same parameters, bounds and experiments with `objectives`
    /// instead of the file's, started at `u` (the searches of `fit --reach`).
    /// With `stop_when_met` the search ends at the first point that meets every objective.
    pub fn aimed_at(&self, objectives: Vec<Objective>, u: Vec<f64>, budget: Budget, stop_when_met: bool) -> Fit {
        let mut file = self.file.clone();
        file.budget = budget;
        Fit {
            file,
            path: self.path.clone(),
            overlays: self.overlays.clone(),
            start: self.start.clone(),
            objectives,
            start_at: Some(u),
            stop_when_met,
        }
    }

    /// The directory of the claim experiments' scenarios.
    pub fn claim_dir(&self) -> PathBuf {
        let dir = self.path.parent().unwrap_or(Path::new("."));
        match self.file.claims.as_ref().and_then(|c| c.scenarios.as_ref()) {
            Some(s) => dir.join(s),
            None => dir.to_path_buf(),
        }
    }

    /// The start point in the unit cube.
    pub fn start_unit(&self) -> Vec<f64> {
        if let Some(u) = &self.start_at {
            return u.clone();
        }
        self.file.parameters.iter().map(|p| p.start.map_or(0.5, |s| p.unit(s))).collect()
    }

    /// The unit coordinates of the values an overlay gives the parameters' first
    /// keys (a parameter the overlay does not set keeps its start).
    pub fn unit_of_overlay(&self, overlay: &Path) -> Result<Vec<f64>> {
        let sets = crate::scenario::overlay::to_overrides(overlay)?;
        let start = self.start_unit();
        let mut u = Vec::new();
        for (p, &u0) in self.file.parameters.iter().zip(&start) {
            let prefix = format!("{}=", p.keys[0]);
            let v = sets.iter().find_map(|s| s.strip_prefix(&prefix)).and_then(|v| v.trim().parse::<f64>().ok());
            u.push(v.map_or(u0, |x| p.unit(x).clamp(0.0, 1.0)));
        }
        Ok(u)
    }

    /// The `key=value` overrides of the point `u` (clamped to the cube).
    pub fn overrides(&self, u: &[f64]) -> Vec<String> {
        let mut out = Vec::new();
        for (p, &ui) in self.file.parameters.iter().zip(u) {
            let x = p.at(ui.clamp(0.0, 1.0)) as f32;
            out.extend(p.keys.iter().map(|k| format!("{k}={x:?}")));
        }
        out
    }

    /// The experiments with the overrides applied.
    pub fn load_experiments(&self, overrides: &[String]) -> Result<Vec<Loaded>> {
        let dir = self.path.parent().unwrap_or(Path::new("."));
        let mut out: Vec<Loaded> = self
            .file
            .experiments
            .iter()
            .map(|e| e.load(dir, &self.overlays, overrides, &self.path))
            .collect::<Result<_>>()?;
        let claims: Vec<&crate::claims::Claim> = self
            .objectives
            .iter()
            .filter_map(|o| match &o.measure {
                Measure::Claim(c) => Some(c),
                Measure::File(_) => None,
            })
            .collect();
        if !claims.is_empty() {
            let mut names: Vec<&str> = claims.iter().flat_map(|c| c.experiments()).collect();
            names.sort_unstable();
            names.dedup();
            let seeds: Vec<u64> = (1..=self.file.claims.as_ref().map_or(claim_seeds(), |c| c.seeds)).collect();
            let mut loaded = crate::claims::load_experiments(
                &self.claim_dir(),
                &self.overlays,
                overrides,
                &seeds,
                Some(&names),
                &self.path,
            )?;
            // Only the members some objective reads (a few of figure 3's points need not run the whole sweep).
            crate::claims::prune_to(&mut loaded, &claims);
            out.extend(loaded);
        }
        Ok(out)
    }
}

fn check_file(f: &FitFile, path: &Path) -> Result<()> {
    let claim_targets = f.claims.as_ref().map_or(0, |c| c.targets.len());
    if f.parameters.is_empty() || (f.targets.is_empty() && claim_targets == 0) {
        return Err(invalid(
            path,
            "parameter / target",
            "[]",
            "at least one [[parameter]], and at least one [[target]] or claim in claims.targets",
        ));
    }
    if !f.targets.is_empty() && f.experiments.is_empty() {
        return Err(invalid(path, "experiment", "[]", "at least one [[experiment]] for the [[target]] tables"));
    }
    if let Some(c) = &f.claims {
        if !(c.miss_cost.is_finite() && c.miss_cost >= 0.0) {
            return Err(invalid(path, "claims.miss_cost", c.miss_cost, "a finite number >= 0"));
        }
        if !(1..=1000).contains(&c.seeds) {
            return Err(invalid(path, "claims.seeds", c.seeds, "an integer in [1, 1000]"));
        }
        let reserved: Vec<String> = crate::claims::experiment_specs(&[1]).into_iter().map(|e| e.name).collect();
        if let Some(e) = f.experiments.iter().find(|e| reserved.contains(&e.name)) {
            return Err(invalid(
                path,
                "experiment.name",
                &e.name,
                &format!("a name other than the claim experiments' ({})", reserved.join(", ")),
            ));
        }
    }
    if let Some(r) = &f.reach {
        let all = crate::claims::all(300);
        crate::claims::select(&all, &r.claims, path, "reach.claims")?;
        if !(1..=1_000_000).contains(&r.evaluations) {
            return Err(invalid(path, "reach.evaluations", r.evaluations, "an integer in [1, 1000000]"));
        }
        if r.seconds.is_some_and(|s| !(s.is_finite() && s > 0.0)) {
            return Err(invalid(path, "reach.seconds", r.seconds.unwrap_or(0.0), "a finite number > 0"));
        }
    }
    if !(1..=1_000_000).contains(&f.budget.evaluations) {
        return Err(invalid(path, "budget.evaluations", f.budget.evaluations, "an integer in [1, 1000000]"));
    }
    if let Some(s) = f.budget.seconds {
        if !(s.is_finite() && s > 0.0) {
            return Err(invalid(path, "budget.seconds", s, "a finite number > 0"));
        }
    }
    if !(f.initial_step > 0.0 && f.initial_step <= 1.0) {
        return Err(invalid(path, "initial_step", f.initial_step, "a number in (0, 1]"));
    }
    for (i, p) in f.parameters.iter().enumerate() {
        let key = |k: &str| format!("parameter[{i}].{k}");
        if p.keys.is_empty() {
            return Err(invalid(path, &key("keys"), "[]", "at least one scenario key"));
        }
        if !(p.min.is_finite() && p.max.is_finite() && p.min < p.max) {
            return Err(invalid(path, &key("max"), p.max, &format!("a finite number above min = {}", p.min)));
        }
        if p.scale == Scale::Log && p.min <= 0.0 {
            return Err(invalid(path, &key("min"), p.min, "a number > 0 for scale = \"log\""));
        }
        if let Some(s) = p.start {
            if !(s >= p.min && s <= p.max) {
                return Err(invalid(path, &key("start"), s, &format!("a number in [{}, {}]", p.min, p.max)));
            }
        }
    }
    // A scenario key written by two parameters (or twice by one) would take whichever came last.
    let mut written: Vec<(&str, usize)> = Vec::new();
    for (i, p) in f.parameters.iter().enumerate() {
        for (j, k) in p.keys.iter().enumerate() {
            let k = k.trim();
            if let Some(&(_, first)) = written.iter().find(|(w, _)| *w == k) {
                return Err(invalid(
                    path,
                    &format!("parameter[{i}].keys[{j}]"),
                    format!("\"{k}\""),
                    &format!("a key no other parameter writes (parameter[{first}] writes it already)"),
                ));
            }
            written.push((k, i));
        }
    }
    let mut names: Vec<&str> = Vec::new();
    for (i, t) in f.targets.iter().enumerate() {
        let key = |k: &str| format!("target[{i}].{k}");
        let safe = |c: char| c.is_ascii_alphanumeric() || "_-.".contains(c);
        if t.name.is_empty() || !t.name.chars().all(safe) || names.contains(&t.name.as_str()) {
            return Err(invalid(path, &key("name"), &t.name, "a unique non-empty name of letters, digits, _ - ."));
        }
        names.push(&t.name);
        match (t.value, t.band) {
            (Some(v), None) if v.is_finite() => {}
            (None, Some([lo, hi])) if lo.is_finite() && hi.is_finite() && lo <= hi => {}
            _ => {
                return Err(invalid(
                    path,
                    &key("value"),
                    "value / band",
                    "exactly one of value = X or band = [LO, HI], LO <= HI",
                ))
            }
        }
        if t.tolerance.is_some_and(|x| !(x.is_finite() && x > 0.0)) {
            return Err(invalid(path, &key("tolerance"), t.tolerance.unwrap_or(0.0), "a finite number > 0"));
        }
        if !(t.weight.is_finite() && t.weight >= 0.0) {
            return Err(invalid(path, &key("weight"), t.weight, "a finite number >= 0"));
        }
    }
    let mut ex: Vec<&str> = Vec::new();
    for (i, e) in f.experiments.iter().enumerate() {
        if e.name.is_empty() || ex.contains(&e.name.as_str()) {
            return Err(invalid(path, &format!("experiment[{i}].name"), &e.name, "a unique non-empty name"));
        }
        ex.push(&e.name);
    }
    Ok(())
}

/// One evaluation: the parameters, each target's statistic, the loss.
#[derive(Clone, Debug, PartialEq)]
pub struct Evaluation {
    /// Index (from 0).
    pub index: usize,
    /// Parameter values (clamped to the bounds, f32 precision).
    pub params: Vec<f64>,
    /// Each target's statistic (empty if the scenario was invalid).
    pub targets: Vec<f64>,
    /// The loss (with the bound penalty).
    pub loss: f64,
    /// Wall time of the evaluation in seconds.
    pub secs: f64,
    /// Why the point is invalid, if it is.
    pub invalid: Option<String>,
    /// Whether every constraint is met (true when there are none).
    pub feasible: bool,
}

/// Why a fit stopped.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Stop {
    /// The evaluation budget was used.
    Evaluations,
    /// The time budget was used.
    Seconds,
    /// Interrupted (Ctrl-C); the evaluations so far are kept.
    Interrupted,
    /// Every objective was met (a search of `fit --reach`).
    Met,
}

/// Runs evaluations within the budget and records them.
pub struct Evaluator<'a> {
    fit: &'a Fit,
    backend: BackendChoice,
    interrupt: Option<crate::interrupt::Interrupt>,
    start: Instant,
    /// Every evaluation so far.
    pub records: Vec<Evaluation>,
    /// Why it stopped, once it has.
    pub stop: Option<Stop>,
    /// A hard error (the backend failed), which ends the fit.
    pub error: Option<Error>,
    /// Called after each evaluation (to write fit.csv and report progress).
    on_eval: OnEval<'a>,
}

/// The callback after each evaluation, with every evaluation so far.
pub type OnEval<'a> = Box<dyn FnMut(&[Evaluation]) + 'a>;

impl<'a> Evaluator<'a> {
    /// An evaluator of `fit` on `backend`; `on_eval` is called after each evaluation.
    pub fn new(
        fit: &'a Fit,
        backend: BackendChoice,
        interrupt: Option<crate::interrupt::Interrupt>,
        on_eval: OnEval<'a>,
    ) -> Self {
        Evaluator {
            fit,
            backend,
            interrupt,
            start: Instant::now(),
            records: Vec::new(),
            stop: None,
            error: None,
            on_eval,
        }
    }

    /// The loss at `u`, or None once the fit has stopped.
    pub fn eval(&mut self, u: &[f64]) -> Option<f64> {
        if self.stop.is_none() {
            let b = &self.fit.file.budget;
            if self.records.len() >= b.evaluations as usize {
                self.stop = Some(Stop::Evaluations);
            } else if b.seconds.is_some_and(|s| self.start.elapsed().as_secs_f64() >= s) {
                self.stop = Some(Stop::Seconds);
            } else if self.interrupt.as_ref().is_some_and(|f| f.is_set()) {
                self.stop = Some(Stop::Interrupted);
            }
        }
        if self.stop.is_some() || self.error.is_some() {
            return None;
        }
        let t0 = Instant::now();
        let penalty: f64 = BOUND_PENALTY * u.iter().map(|x| (x - x.clamp(0.0, 1.0)).powi(2)).sum::<f64>();
        let params: Vec<f64> = self.fit.file.parameters.iter().zip(u).map(|(p, x)| p.at(x.clamp(0.0, 1.0))).collect();
        let (targets, loss, invalid) = match self.fit.load_experiments(&self.fit.overrides(u)) {
            Err(e) => (Vec::new(), INVALID_LOSS, Some(e.to_string())),
            Ok(exps) => match run_all(&exps, self.backend, self.interrupt.as_ref()) {
                Err(e) => {
                    self.error = Some(e);
                    return None;
                }
                Ok(None) => {
                    self.stop = Some(Stop::Interrupted);
                    return None;
                }
                Ok(Some(results)) => {
                    let vals: Vec<f64> = self.fit.objectives.iter().map(|o| o.value(&exps, &results)).collect();
                    (vals.clone(), score(&self.fit.objectives, &vals), None)
                }
            },
        };
        // A state that left the finite numbers scores as an invalid point (and keeps CMA-ES going).
        let loss = if loss.is_nan() { INVALID_LOSS } else { loss.min(INVALID_LOSS) } + penalty;
        let index = self.records.len();
        let feasible = !targets.is_empty() && self.fit.objectives.iter().zip(&targets).all(|(o, &x)| o.feasible(x));
        let secs = t0.elapsed().as_secs_f64();
        let met = self.fit.stop_when_met
            && !targets.is_empty()
            && self.fit.objectives.iter().zip(&targets).all(|(o, &x)| o.met(x));
        self.records.push(Evaluation { index, params, targets, loss, secs, invalid, feasible });
        if met {
            self.stop = Some(Stop::Met);
        }
        (self.on_eval)(&self.records);
        Some(loss)
    }

    /// The best evaluation so far (the lowest loss, the earliest on ties).
    pub fn best(&self) -> Option<&Evaluation> {
        self.records.iter().min_by(|a, b| a.loss.total_cmp(&b.loss).then(a.index.cmp(&b.index)))
    }

    /// Unit coordinates of an evaluation's parameters.
    pub fn unit_of(&self, e: &Evaluation) -> Vec<f64> {
        self.fit.file.parameters.iter().zip(&e.params).map(|(p, &x)| p.unit(x)).collect()
    }

    /// Seconds since the evaluator started.
    pub fn elapsed(&self) -> f64 {
        self.start.elapsed().as_secs_f64()
    }
}

/// Runs the fit's optimiser until the budget is spent (or an interrupt).
pub fn optimise(ev: &mut Evaluator<'_>) {
    let f = &ev.fit.file;
    let (opt, step0, seed) = (f.optimiser, f.initial_step, f.seed);
    let mut x0 = ev.fit.start_unit();
    let mut step = step0;
    for restart in 0u64.. {
        match opt {
            Optimiser::NelderMead => nelder_mead(ev, &x0, step),
            Optimiser::Cmaes => cmaes_run(ev, &x0, step, seed.wrapping_add(restart)),
        }
        if ev.stop.is_some() || ev.error.is_some() {
            break;
        }
        // Converged before the budget: restart from the best point with half the step.
        x0 = ev.best().map(|b| ev.unit_of(b)).unwrap_or(x0);
        step = (step * 0.5).max(0.02);
    }
}

struct NmProblem<'e, 'a>(std::cell::RefCell<&'e mut Evaluator<'a>>);

impl argmin::core::CostFunction for NmProblem<'_, '_> {
    type Param = Vec<f64>;
    type Output = f64;
    fn cost(&self, p: &Vec<f64>) -> std::result::Result<f64, argmin::core::Error> {
        // argmin's Nelder-Mead unwraps the costs of its first simplex, so a
        // spent budget is a (cheap, unrecorded) worst loss, never an error;
        // the iteration limit then ends the run.
        Ok(self.0.borrow_mut().eval(p).unwrap_or(INVALID_LOSS))
    }
}

fn nelder_mead(ev: &mut Evaluator<'_>, x0: &[f64], step: f64) {
    let mut simplex = vec![x0.to_vec()];
    for i in 0..x0.len() {
        let mut v = x0.to_vec();
        v[i] += if v[i] + step <= 1.0 { step } else { -step };
        simplex.push(v);
    }
    let solver =
        argmin::solver::neldermead::NelderMead::new(simplex).with_sd_tolerance(1e-6).expect("a non-negative tolerance");
    // Every iteration evaluates at least once, so the evaluations left bound the iterations needed.
    let left = (ev.fit.file.budget.evaluations as usize).saturating_sub(ev.records.len()) as u64;
    let problem = NmProblem(std::cell::RefCell::new(ev));
    // Ends by convergence or at the iteration limit; a cost never fails.
    let _ = argmin::core::Executor::new(problem, solver).configure(|s| s.max_iters(left)).run();
}

fn cmaes_run(ev: &mut Evaluator<'_>, x0: &[f64], step: f64, seed: u64) {
    let cell = std::cell::RefCell::new(ev);
    let objective = |x: &cmaes::DVector<f64>| cell.borrow_mut().eval(x.as_slice()).unwrap_or(INVALID_LOSS);
    let built = cmaes::CMAESOptions::new(x0.to_vec(), step).seed(seed).tol_fun(1e-9).build(objective);
    let Ok(mut state) = built else { return };
    while state.next().is_none() {
        let ev = cell.borrow();
        if ev.stop.is_some() || ev.error.is_some() {
            break;
        }
    }
}
