//! Experiments and their statistics, shared by `fit` and `reproduce`.
//!
//! An experiment is a sweep file (every point a member) or a scenario run
//! with several seeds (every seed a member). All the members of a set of
//! experiments that can share an ensemble (same step count, defense model and
//! renumbering period) run as one ensemble; each member's whole metric
//! series is kept. A statistic reduces a selection of an experiment's members
//! to a mean and a spread: the final LQI, the convergence time, the fraction
//! that converged, or a metrics.csv column at a step or averaged over a window.

use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};

use crate::error::{Error, Result};
use crate::metrics::StepMetrics;
use crate::run::{simulate_members, BackendChoice, Engine};
use crate::scenario::Scenario;
use crate::sweep::{point_scenario, Sweep};

/// How an experiment is written in a fit file.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ExperimentSpec {
    /// Name the targets refer to.
    pub name: String,
    /// A sweep file (relative to the file that names it); every point is a member.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub sweep: Option<PathBuf>,
    /// A scenario file (relative to the file that names it), run once per seed.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub scenario: Option<PathBuf>,
    /// Seeds of a scenario experiment (ignored for a sweep, which has its own).
    #[serde(default)]
    pub seeds: Vec<u64>,
    /// Overrides of this experiment (`key=value`, as `--set`), applied before the fitted parameters.
    #[serde(default)]
    pub overrides: Vec<String>,
}

/// Label of a member: its sweep point (if any) and seed.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct MemberLabel {
    /// The sweep's shift of every d_k (None for a scenario experiment).
    pub delta_d: Option<i32>,
    /// The sweep's F_scale factor (None for a scenario experiment).
    pub f_scale_factor: Option<f32>,
    /// Seed.
    pub seed: u64,
}

/// An experiment resolved into its members' scenarios.
#[derive(Clone, Debug)]
pub struct Loaded {
    /// Name.
    pub name: String,
    /// The members' scenarios.
    pub members: Vec<Scenario>,
    /// The members' labels.
    pub labels: Vec<MemberLabel>,
}

impl ExperimentSpec {
    /// Resolves the experiment relative to `dir` with `overlays` merged over its
    /// scenario and `extra` overrides applied after its own.
    pub fn load(&self, dir: &Path, overlays: &[PathBuf], extra: &[String], file: &Path) -> Result<Loaded> {
        let overrides: Vec<String> = self.overrides.iter().chain(extra).cloned().collect();
        match (&self.sweep, &self.scenario) {
            (Some(sweep), None) => {
                let sw = Sweep::load_with(&dir.join(sweep), overlays, &overrides)?;
                let members = sw.points.iter().map(|p| point_scenario(&sw.base, p)).collect();
                let labels = sw
                    .points
                    .iter()
                    .map(|p| MemberLabel {
                        delta_d: Some(p.delta_d),
                        f_scale_factor: Some(p.f_scale_factor),
                        seed: p.seed,
                    })
                    .collect();
                Ok(Loaded { name: self.name.clone(), members, labels })
            }
            (None, Some(scenario)) => {
                if self.seeds.is_empty() {
                    return Err(invalid(file, &format!("experiment `{}`.seeds", self.name), "[]", "at least one seed"));
                }
                let base = Scenario::load_overlaid(&dir.join(scenario), overlays, &overrides)?;
                let mut members = Vec::new();
                let mut labels = Vec::new();
                for &seed in &self.seeds {
                    let mut sc = base.clone();
                    sc.seed = seed;
                    sc.output.snapshots.clear();
                    members.push(sc);
                    labels.push(MemberLabel { delta_d: None, f_scale_factor: None, seed });
                }
                Ok(Loaded { name: self.name.clone(), members, labels })
            }
            _ => Err(invalid(
                file,
                &format!("experiment `{}`", self.name),
                "both or neither of sweep and scenario",
                "exactly one of `sweep = \"FILE\"` or `scenario = \"FILE\"`",
            )),
        }
    }
}

fn invalid(file: &Path, key: &str, value: &str, allowed: &str) -> Error {
    Error::Invalid { path: file.to_path_buf(), key: key.into(), value: value.into(), allowed: allowed.into() }
}

/// The outcome of one member: its metric series (row t = state after t steps, t >= 1) and CT.
#[derive(Clone, Debug, Default)]
pub struct MemberResult {
    /// Metrics of every step.
    pub series: Vec<StepMetrics>,
    /// First step with LQI above the CT threshold.
    pub ct: Option<u32>,
    /// Steps the member ran for.
    pub steps: u32,
    /// Mean distance to q_d per defense class at the last step.
    pub radii: [f32; crate::params::NUM_CLASSES],
}

/// What the members of one ensemble share: steps, adaptive model, renumbering period.
type EnsembleKey = (u32, bool, u32);

/// Runs every member of `experiments`, grouped into as few ensembles as the
/// backend allows. Returns, per experiment, its members' results; None if
/// `interrupt` was set before all of them finished.
pub fn run_all(
    experiments: &[Loaded],
    backend: BackendChoice,
    interrupt: Option<&crate::interrupt::Interrupt>,
) -> Result<Option<Vec<Vec<MemberResult>>>> {
    // Group (experiment, member) pairs by what an ensemble's members must share.
    let mut groups: Vec<(EnsembleKey, Vec<(usize, usize)>)> = Vec::new();
    for (e, ex) in experiments.iter().enumerate() {
        for (m, sc) in ex.members.iter().enumerate() {
            let key = (sc.steps, sc.model == crate::params::DefenseModel::Adaptive, sc.grid.reorder_every);
            match groups.iter_mut().find(|g| g.0 == key) {
                Some(g) => g.1.push((e, m)),
                None => groups.push((key, vec![(e, m)])),
            }
        }
    }
    let mut out: Vec<Vec<MemberResult>> =
        experiments.iter().map(|ex| vec![MemberResult::default(); ex.members.len()]).collect();
    let total_steps: u64 = groups.iter().map(|g| g.0 .0 as u64).sum();
    let runs: usize = groups.iter().map(|g| g.1.len()).sum();
    let bar =
        crate::progress::Progress::new(total_steps, "steps", &format!("{runs} runs in {} ensembles", groups.len()));
    for (_, pairs) in groups {
        let members: Vec<Scenario> = pairs.iter().map(|&(e, m)| experiments[e].members[m].clone()).collect();
        let (mut engine, _) = Engine::ensemble(&members, backend)?;
        let mut series: Vec<Vec<StepMetrics>> = vec![Vec::with_capacity(members[0].steps as usize); members.len()];
        let mut stopped = false;
        let summaries = simulate_members(&members, &mut engine, |rows, _| {
            bar.inc(1);
            for (s, r) in series.iter_mut().zip(rows) {
                s.push(*r);
            }
            if interrupt.is_some_and(|f| f.is_set()) {
                stopped = true;
            }
            !stopped
        })?;
        if stopped {
            return Ok(None);
        }
        for ((&(e, m), s), sum) in pairs.iter().zip(series).zip(summaries) {
            out[e][m] =
                MemberResult { series: s, ct: sum.ct, steps: sum.steps_completed, radii: sum.mean_radius_by_class };
        }
    }
    Ok(Some(out))
}

/// What a statistic reduces each member to.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Statistic {
    /// The final LQI (the `lqi` column at the last step).
    Lqi,
    /// The convergence time; a member that never converges counts as its step count.
    Ct,
    /// 1 if the member converged, else 0 (the mean is the fraction that converged).
    Converged,
    /// A metrics.csv column (`metric`) at `step`, or its mean over `window`.
    Metric,
    /// The largest value of a column over `window` (or at `step`).
    MetricMax,
    /// The smallest value of a column over `window` (or at `step`).
    MetricMin,
    /// The mean distance to q_d of defense class `class` at the last step.
    Radius,
}

/// A statistic of a selection of an experiment's members.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct StatSpec {
    /// The experiment's name.
    pub experiment: String,
    /// What each member is reduced to.
    pub statistic: Statistic,
    /// Only the sweep points with this shift of d_k.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub delta_d: Option<i32>,
    /// Only the sweep points with this F_scale factor.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub f_scale_factor: Option<f32>,
    /// The column of `statistic = "metric"`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub metric: Option<String>,
    /// The step of `statistic = "metric"` (the row of metrics.csv).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub step: Option<u32>,
    /// The steps `[first, last]` over which `statistic = "metric"` is averaged.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub window: Option<[u32; 2]>,
    /// The defense class (0 inner, 1 middle, 2 outer) of `statistic = "radius"`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub class: Option<usize>,
}

impl StatSpec {
    /// `statistic` of every member of `experiment` (no selection; set the other fields after).
    pub fn of(experiment: &str, statistic: Statistic) -> Self {
        StatSpec {
            experiment: experiment.into(),
            statistic,
            delta_d: None,
            f_scale_factor: None,
            metric: None,
            step: None,
            window: None,
            class: None,
        }
    }
}

/// Mean, population standard deviation and count of a statistic.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Value {
    /// Mean over the selected members.
    pub mean: f64,
    /// Population standard deviation over them.
    pub std: f64,
    /// Members selected.
    pub n: usize,
}

impl StatSpec {
    /// Checks the spec against the experiments (`what` names it in messages).
    pub fn check(&self, experiments: &[Loaded], file: &Path, what: &str) -> Result<()> {
        let ex = experiments.iter().find(|e| e.name == self.experiment).ok_or_else(|| {
            let names: Vec<&str> = experiments.iter().map(|e| e.name.as_str()).collect();
            invalid(file, &format!("{what}.experiment"), &self.experiment, &format!("one of {}", names.join(", ")))
        })?;
        if ex.labels.iter().filter(|l| self.selects(l)).count() == 0 {
            return Err(invalid(file, what, "its delta_d / f_scale_factor", "a selection of at least one member"));
        }
        if self.statistic == Statistic::Radius && self.class.is_none_or(|c| c >= crate::params::NUM_CLASSES) {
            return Err(invalid(file, &format!("{what}.class"), format!("{:?}", self.class).as_str(), "0, 1 or 2"));
        }
        if matches!(self.statistic, Statistic::Metric | Statistic::MetricMax | Statistic::MetricMin) {
            let name = self.metric.as_deref().unwrap_or("");
            if !crate::metrics::COLUMNS[1..].contains(&name) {
                return Err(invalid(file, &format!("{what}.metric"), name, "a metrics.csv column other than step"));
            }
            let steps = ex.members[0].steps;
            let (a, b) = match (self.step, self.window) {
                (Some(s), None) => (s, s),
                (None, Some([a, b])) => (a, b),
                _ => return Err(invalid(file, what, "step / window", "exactly one of step = N or window = [A, B]")),
            };
            if a < 1 || a > b || b > steps {
                return Err(invalid(
                    file,
                    &format!("{what}.step"),
                    &format!("{a}..{b}"),
                    &format!("1 <= A <= B <= {steps}"),
                ));
            }
        }
        Ok(())
    }

    /// Whether the member labelled `l` is in the statistic's selection.
    pub fn selects(&self, l: &MemberLabel) -> bool {
        self.delta_d.is_none_or(|d| l.delta_d == Some(d))
            && self.f_scale_factor.is_none_or(|f| l.f_scale_factor.is_some_and(|g| (g - f).abs() <= 1e-6 * f.abs()))
    }

    /// The statistic's value over the selected members of `results`
    /// (`experiments` and `results` in the same order).
    pub fn value(&self, experiments: &[Loaded], results: &[Vec<MemberResult>]) -> Value {
        let e = experiments.iter().position(|e| e.name == self.experiment).expect("checked");
        let xs: Vec<f64> = experiments[e]
            .labels
            .iter()
            .zip(&results[e])
            .filter(|(l, _)| self.selects(l))
            .map(|(_, r)| self.member_value(r))
            .collect();
        let n = xs.len();
        let mean = xs.iter().sum::<f64>() / n as f64;
        let var = xs.iter().map(|x| (x - mean) * (x - mean)).sum::<f64>() / n as f64;
        Value { mean, std: var.sqrt(), n }
    }

    fn member_value(&self, r: &MemberResult) -> f64 {
        match self.statistic {
            Statistic::Lqi => r.series.last().map_or(0.0, |m| m.lqi as f64),
            Statistic::Ct => r.ct.unwrap_or(r.steps) as f64,
            Statistic::Converged => r.ct.is_some() as u8 as f64,
            Statistic::Metric | Statistic::MetricMax | Statistic::MetricMin => {
                let name = self.metric.as_deref().unwrap_or("");
                let (a, b) =
                    self.window.map_or_else(|| (self.step.unwrap_or(1), self.step.unwrap_or(1)), |w| (w[0], w[1]));
                let rows = &r.series[(a as usize - 1).min(r.series.len())..(b as usize).min(r.series.len())];
                let xs = rows.iter().map(|m| column(m, name));
                match self.statistic {
                    Statistic::MetricMax => xs.fold(f64::NEG_INFINITY, f64::max),
                    Statistic::MetricMin => xs.fold(f64::INFINITY, f64::min),
                    _ => xs.sum::<f64>() / rows.len().max(1) as f64,
                }
            }
            Statistic::Radius => r.radii[self.class.unwrap_or(0)] as f64,
        }
    }
}

/// The value of a metrics.csv column by name (0 for an unknown name; names are checked on load).
pub fn column(m: &StepMetrics, name: &str) -> f64 {
    match name {
        "step" => m.step as f64,
        "lqi" => m.lqi as f64,
        "lqi_strict" => m.lqi_strict as f64,
        "psi" => m.psi as f64,
        "psi_radial" => m.psi_radial as f64,
        "psi_angular" => m.psi_angular as f64,
        "rho_perception" => m.rho_perception as f64,
        "n_perceived" => m.n_perceived as f64,
        "kappa" => m.kappa as f64,
        "i_threat" => m.i_threat as f64,
        "sigma_repel" => m.sigma_repel as f64,
        "beta_barrier" => m.beta_barrier as f64,
        "sigma_strength" => m.sigma_strength as f64,
        "n_barrier" => m.n_barrier as f64,
        "dsr" => m.dsr as f64,
        "caip" => m.caip as f64,
        "drur" => m.drur as f64,
        "tdt" => m.tdt as f64,
        "core_intrusion" => m.core_intrusion as f64,
        _ => 0.0,
    }
}
