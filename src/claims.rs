//! The paper's quantitative claims, each with a stable id, shared by
//! `reproduce` (which reports every one of them for a parameter set) and
//! `fit` (whose file may name any of them as targets or as constraints).
//!
//! A claim is a statistic of one of the claim experiments (figure 3's sweep,
//! figure 2's layering, simulations 2 to 5), optionally minus another one (a
//! claim about an ordering or a change), a band in which it is met, and a
//! tolerance: the distance from the band that the fit counts as one unit of
//! loss (the natural resolution of the reading: 0.02 of LQI, 10 steps of CT,
//! 3 length units of a ring's radius, one agent in 126 for DSR and CAIP).
//! How each qualitative claim is made measurable is its `reading`.

use std::path::{Path, PathBuf};

use crate::error::{Error, Result};
use crate::experiment::{ExperimentSpec, Loaded, MemberResult, StatSpec, Statistic, Value};

const INF: f64 = f64::INFINITY;

/// The seeds of a claim experiment when nothing else is asked (`reproduce --seeds`, `[claims] seeds`).
pub const DEFAULT_SEEDS: u64 = 5;

/// One claim: its id, where it is in the paper, what it says, how it is read, its band and tolerance.
#[derive(Clone, Debug)]
pub struct Claim {
    /// Stable id (`fig3a.ct.d0`, `sim3.dsr`, ...), used by fit files and reports.
    pub id: String,
    /// The figure or simulation of the paper.
    pub figure: &'static str,
    /// What the paper says.
    pub paper: &'static str,
    /// How the claim is read here.
    pub reading: String,
    /// The statistic.
    pub stat: StatSpec,
    /// Subtracted from `stat` when present (claims about an ordering or a change).
    pub minus: Option<StatSpec>,
    /// The band `[lo, hi]` in which the claim is met (either end may be infinite).
    pub band: (f64, f64),
    /// Distance from the band that counts as one unit in a fit (see the module doc).
    pub tolerance: f64,
}

impl Claim {
    /// The claim's value over the experiments' results (a difference of means has no spread).
    pub fn value(&self, experiments: &[Loaded], results: &[Vec<MemberResult>]) -> Value {
        let v = self.stat.value(experiments, results);
        match &self.minus {
            Some(m) => Value { mean: v.mean - m.value(experiments, results).mean, std: f64::NAN, ..v },
            None => v,
        }
    }

    /// The distance of `x` from the band (0 inside it; NaN counts as infinitely far).
    pub fn distance(&self, x: f64) -> f64 {
        if x.is_nan() {
            return INF;
        }
        (self.band.0 - x).max(x - self.band.1).max(0.0)
    }

    /// Whether `x` lies in the band (1e-9 of slack for values printed exactly at an end).
    pub fn met(&self, x: f64) -> bool {
        self.distance(x) <= 1e-9
    }

    /// The experiments this claim reads.
    pub fn experiments(&self) -> Vec<&str> {
        let mut v = vec![self.stat.experiment.as_str()];
        if let Some(m) = &self.minus {
            if m.experiment != self.stat.experiment {
                v.push(m.experiment.as_str());
            }
        }
        v
    }
}

fn sweep_at(statistic: Statistic, d: i32, f: f32) -> StatSpec {
    StatSpec { delta_d: Some(d), f_scale_factor: Some(f), ..StatSpec::of("fig3", statistic) }
}

fn metric(experiment: &str, statistic: Statistic, name: &str, window: [u32; 2]) -> StatSpec {
    StatSpec { metric: Some(name.into()), window: Some(window), ..StatSpec::of(experiment, statistic) }
}

fn claim(
    id: String,
    figure: &'static str,
    paper: &'static str,
    reading: &str,
    stat: StatSpec,
    band: (f64, f64),
    tolerance: f64,
) -> Claim {
    Claim { id, figure, paper, reading: reading.to_string(), stat, minus: None, band, tolerance }
}

/// `-2 -> "m2"`, `0 -> "0"`, `1 -> "p1"`: a shift of d_k in a claim id.
fn shift_id(d: i32) -> String {
    match d {
        0 => "0".into(),
        d if d < 0 => format!("m{}", -d),
        d => format!("p{d}"),
    }
}

/// The claims of figure 3 (simulation 1's robustness sweep).
fn figure3() -> Vec<Claim> {
    use Statistic::*;
    let mut c = Vec::new();
    for d in [-2, -1, 0] {
        let paper = "LQI > 0.94, CT 42-80";
        let s = shift_id(d);
        let lqi = format!("final LQI, delta_d = {d}");
        c.push(claim(format!("fig3a.lqi.d{s}"), "3a", paper, &lqi, sweep_at(Lqi, d, 1.0), (0.94, 1.0), 0.02));
        let ct = format!("CT, delta_d = {d}");
        c.push(claim(format!("fig3a.ct.d{s}"), "3a", paper, &ct, sweep_at(Ct, d, 1.0), (42.0, 80.0), 10.0));
    }
    c.push(Claim {
        minus: Some(sweep_at(Ct, -2, 1.0)),
        ..claim(
            "fig3a.ct_order".into(),
            "3a",
            "convergence faster for tighter formations",
            "CT(delta_d = 0) - CT(delta_d = -2) >= 0.5 steps",
            sweep_at(Ct, 0, 1.0),
            (0.5, INF),
            5.0,
        )
    });
    c.push(claim(
        "fig3a.lqi.dp1".into(),
        "3a",
        "delta_d = +1: LQI 0.90",
        "final LQI, delta_d = +1 (+- 0.02)",
        sweep_at(Lqi, 1, 1.0),
        (0.88, 0.92),
        0.02,
    ));
    c.push(claim(
        "fig3a.ct.dp1".into(),
        "3a",
        "delta_d = +1: CT 103",
        "CT, delta_d = +1 (+- 10 steps)",
        sweep_at(Ct, 1, 1.0),
        (93.0, 113.0),
        10.0,
    ));
    c.push(claim(
        "fig3a.lqi.dp2".into(),
        "3a",
        "delta_d = +2: partial collapse, LQI 0.68",
        "final LQI, delta_d = +2 (+- 0.03)",
        sweep_at(Lqi, 2, 1.0),
        (0.65, 0.71),
        0.03,
    ));
    for f in [0.8f32, 0.9, 1.0, 1.1, 1.2] {
        let s = format!("f{:02}", (f * 10.0).round() as u32);
        let lqi = format!("final LQI, F_scale x {f}");
        let paper = "LQI stable at 0.94-0.95";
        c.push(claim(format!("fig3b.lqi.{s}"), "3b", paper, &lqi, sweep_at(Lqi, 0, f), (0.94, 0.95), 0.02));
        let ct = format!("CT, F_scale x {f}");
        let paper = "CT between 48 and 78";
        c.push(claim(format!("fig3b.ct.{s}"), "3b", paper, &ct, sweep_at(Ct, 0, f), (48.0, 78.0), 10.0));
    }
    c
}

/// The claims of figure 2 (simulation 1's layering over time).
fn figure2() -> Vec<Claim> {
    use Statistic::*;
    let strict =
        |step| StatSpec { metric: Some("lqi_strict".into()), step: Some(step), ..StatSpec::of("fig2", Metric) };
    let mut c = vec![
        claim(
            "fig2.ct".into(),
            "2",
            "step 30: still converging",
            "CT > 30 (LQI <= 0.9 at step 30)",
            StatSpec::of("fig2", Ct),
            (31.0, INF),
            10.0,
        ),
        Claim {
            minus: Some(strict(30)),
            ..claim(
                "fig2.refine".into(),
                "2",
                "step 60: refines into layers",
                "lqi_strict(60) - lqi_strict(30) >= 0.01",
                strict(60),
                (0.01, INF),
                0.01,
            )
        },
    ];
    for (k, r, name) in [(0usize, 12.0, "inner"), (1, 25.0, "middle"), (2, 35.0, "outer")] {
        c.push(claim(
            format!("fig2.radius.{name}"),
            "2",
            "step 100: three stable rings near r = 12, 25, 35",
            &format!("{name} class mean radius at step 100 (+- 3)"),
            StatSpec { class: Some(k), ..StatSpec::of("fig2", Radius) },
            (r - 3.0, r + 3.0),
            3.0,
        ));
    }
    c
}

/// The claims of simulations 2 to 5. `steps` is the barrier scenarios' step count.
fn simulations(steps: u32) -> Vec<Claim> {
    use Statistic::*;
    let end = [steps.saturating_sub(49).max(1), steps];
    let run = [1, steps];
    let tdt = |id: &str, exp: &str, reading: &str| {
        let paper = "TDT grows from 0 to about 20";
        claim(id.into(), "6 (sim 3)", paper, reading, metric(exp, Metric, "tdt", [steps, steps]), (15.0, 25.0), 5.0)
    };
    let angular_max = metric("sim34", MetricMax, "psi_angular", [1, 150]);
    vec![
        claim(
            "sim3.dsr".into(),
            "6 (sim 3)",
            "DSR 100 % throughout",
            "smallest DSR over the run",
            metric("sim34", MetricMin, "dsr", run),
            (1.0, 1.0),
            0.01,
        ),
        claim(
            "sim3.caip".into(),
            "6 (sim 3)",
            "CAIP 0 throughout",
            "largest CAIP over the run",
            metric("sim34", MetricMax, "caip", run),
            (0.0, 0.0),
            0.01,
        ),
        claim(
            "sim3.drur_dormant".into(),
            "6 (sim 3)",
            "DRUR dormant phase",
            "largest DRUR over steps 1-100 (before detection)",
            metric("sim34", MetricMax, "drur", [1, 100]),
            (0.0, 0.0),
            0.05,
        ),
        claim(
            "sim3.drur".into(),
            "6 (sim 3)",
            "DRUR stabilises near 55 %",
            "mean DRUR over the last 50 steps (0.50-0.60)",
            metric("sim34", Metric, "drur", end),
            (0.5, 0.6),
            0.05,
        ),
        tdt("sim3.tdt.group_count", "sim34", "TDT at the end, group_count reading (15-25)"),
        tdt("sim3.tdt.agent_mean_count", "sim34_agent", "TDT at the end, agent_mean_count reading (15-25)"),
        tdt("sim3.tdt.group_interval", "sim34_interval", "TDT at the end, group_interval reading (15-25)"),
        claim(
            "sim4.psi_radial".into(),
            "8 (sim 4)",
            "Psi_radial stays high",
            "smallest Psi_radial over steps 100-end (>= 0.7)",
            metric("sim34", MetricMin, "psi_radial", [100, steps]),
            (0.7, 1.0),
            0.05,
        ),
        Claim {
            minus: Some(metric("sim34", Metric, "psi_angular", [1, 1])),
            ..claim(
                "sim4.psi_angular_rise".into(),
                "8 (sim 4)",
                "Psi_angular rises",
                "largest Psi_angular over steps 1-150 - Psi_angular(1) >= 0.05",
                angular_max.clone(),
                (0.05, INF),
                0.05,
            )
        },
        Claim {
            minus: Some(metric("sim34", Metric, "psi_angular", end)),
            ..claim(
                "sim4.psi_angular_drop".into(),
                "8 (sim 4)",
                "then Psi_angular drops sharply and stays low",
                "largest Psi_angular over steps 1-150 - its mean over the last 50 steps >= 0.2",
                angular_max,
                (0.2, INF),
                0.05,
            )
        },
        claim(
            "sim2.penetrated".into(),
            "sim 2",
            "the traditional defense is penetrated",
            "largest count of threats in the core over the run >= 1",
            metric("sim2", MetricMax, "core_intrusion", run),
            (1.0, INF),
            1.0,
        ),
        claim(
            "sim5.caip".into(),
            "sim 5",
            "the core stays safe after the threat turns",
            "largest CAIP over the run",
            metric("sim5", MetricMax, "caip", run),
            (0.0, 0.0),
            0.01,
        ),
        claim(
            "sim5.drur".into(),
            "sim 5",
            "the barrier re-forms toward the turned threat",
            "mean DRUR (alerted defenders within 45 deg of the threat's current direction) over the last 50 steps \
             >= 0.2",
            metric("sim5", Metric, "drur", end),
            (0.2, 1.0),
            0.05,
        ),
    ]
}

/// Every claim, in the paper's order of figures. `steps` is the barrier scenarios' step count.
pub fn all(steps: u32) -> Vec<Claim> {
    let mut c = figure3();
    c.extend(figure2());
    c.extend(simulations(steps));
    c
}

/// The claim experiments, with `seeds` (a scenario experiment runs once per seed).
pub fn experiment_specs(seeds: &[u64]) -> Vec<ExperimentSpec> {
    let ex = |name: &str, file: &str, overrides: &[&str]| ExperimentSpec {
        name: name.into(),
        sweep: None,
        scenario: Some(PathBuf::from(file)),
        seeds: seeds.to_vec(),
        overrides: overrides.iter().map(|s| s.to_string()).collect(),
    };
    vec![
        ExperimentSpec { sweep: Some("sweep_robustness.toml".into()), scenario: None, ..ex("fig3", "", &[]) },
        ex("fig2", "layering.toml", &["steps=100"]),
        ex("sim2", "traditional.toml", &[]),
        ex("sim34", "barrier.toml", &[]),
        ex("sim34_agent", "barrier.toml", &["metrics.tdt_reading=agent_mean_count"]),
        ex("sim34_interval", "barrier.toml", &["metrics.tdt_reading=group_interval"]),
        ex("sim5", "threat_turn.toml", &[]),
    ]
}

/// The step count of the barrier scenarios (the windows of simulations 3 to 5), with `extra` applied.
pub fn barrier_steps(scenarios: &Path, overlays: &[PathBuf], extra: &[String]) -> Result<u32> {
    Ok(crate::scenario::Scenario::load_overlaid(&scenarios.join("barrier.toml"), overlays, extra)?.steps)
}

/// Loads the claim experiments named in `names` (all of them when None) from the
/// directory `scenarios`, with `overlays` merged under and `extra` overrides applied
/// after each experiment's own; the sweep keeps only the seeds in `seeds`.
/// `file` names the file that asked, in messages.
pub fn load_experiments(
    scenarios: &Path,
    overlays: &[PathBuf],
    extra: &[String],
    seeds: &[u64],
    names: Option<&[&str]>,
    file: &Path,
) -> Result<Vec<Loaded>> {
    let mut loaded = Vec::new();
    for e in experiment_specs(seeds) {
        if names.is_some_and(|n| !n.contains(&e.name.as_str())) {
            continue;
        }
        let mut l = e.load(scenarios, overlays, extra, file)?;
        if e.sweep.is_some() {
            // The sweep's own seeds, cut to the ones asked for.
            let keep: Vec<bool> = l.labels.iter().map(|lb| seeds.contains(&lb.seed)).collect();
            retain_members(&mut l, &keep);
        }
        loaded.push(l);
    }
    Ok(loaded)
}

/// Keeps the members of `l` whose flag in `keep` is set.
pub fn retain_members(l: &mut Loaded, keep: &[bool]) {
    let mut k = keep.iter();
    l.members.retain(|_| *k.next().expect("one flag per member"));
    let mut k = keep.iter();
    l.labels.retain(|_| *k.next().expect("one flag per member"));
}

/// Drops the members of each experiment that no statistic of `claims` reads (a
/// fit of a few of figure 3's points need not run the whole sweep).
pub fn prune_to(loaded: &mut [Loaded], claims: &[&Claim]) {
    for l in loaded.iter_mut() {
        let stats: Vec<&StatSpec> = claims
            .iter()
            .flat_map(|c| std::iter::once(&c.stat).chain(c.minus.as_ref()))
            .filter(|s| s.experiment == l.name)
            .collect();
        let keep: Vec<bool> = l.labels.iter().map(|lb| stats.iter().any(|s| s.selects(lb))).collect();
        retain_members(l, &keep);
    }
}

/// The claims whose ids match one of `patterns`: an exact id, or a prefix ending
/// in `*` (`fig3a.*`, `sim3.tdt.*`, `*` for all). Every pattern must match at
/// least one claim; `key` names the list in the message otherwise.
pub fn select<'c>(claims: &'c [Claim], patterns: &[String], file: &Path, key: &str) -> Result<Vec<&'c Claim>> {
    let mut out: Vec<&Claim> = Vec::new();
    for p in patterns {
        let hits: Vec<&Claim> = claims.iter().filter(|c| matches(&c.id, p)).collect();
        if hits.is_empty() {
            let ids: Vec<&str> = claims.iter().map(|c| c.id.as_str()).collect();
            return Err(Error::Invalid {
                path: file.to_path_buf(),
                key: key.into(),
                value: p.clone(),
                allowed: format!("a claim id or a prefix ending in `*`; the ids are {}", ids.join(", ")),
            });
        }
        for h in hits {
            if !out.iter().any(|c| c.id == h.id) {
                out.push(h);
            }
        }
    }
    Ok(out)
}

/// Whether the claim id `id` matches `pattern` (an id, or a prefix ending in `*`).
pub fn matches(id: &str, pattern: &str) -> bool {
    match pattern.strip_suffix('*') {
        Some(prefix) => id.starts_with(prefix),
        None => id == pattern,
    }
}

/// Decimals a value is printed with in the report: 1 from 10 up, else 3.
pub fn digits(x: f64) -> usize {
    if x.abs() >= 10.0 {
        1
    } else {
        3
    }
}

/// A band as the report prints it: `= x`, `>= lo`, `lo - hi`.
pub fn fmt_band(b: (f64, f64)) -> String {
    match b {
        (lo, hi) if lo == hi => format!("= {lo}"),
        (lo, hi) if hi.is_infinite() => format!(">= {lo}"),
        (lo, hi) => format!("{lo} - {hi}"),
    }
}
