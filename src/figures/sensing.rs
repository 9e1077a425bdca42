//! Figure 16 of `skinswarm figures` (issue 22, not a figure of the paper):
//! what uncertain sensing costs and what the fusion of reports buys. The
//! noisy-sensing scenario (`noisy_sensing.toml`: falloff detection, noise,
//! fused reports) at each noise level of [`NOISE`], with the estimate of each
//! perceived threat fused (`sensing.fusion = "fused"`) or one sensor's
//! (`"own"`), over the seeds [`SEEDS`], plus the same scenario with the
//! paper's certain disc detection, all run as one CPU ensemble (each member
//! equals its run alone). For each run: the error of the analysis' inputs
//! against the truth (the perceived threats' centroid, the direction of that
//! centroid from `q_d`, each perceived threat's estimate), and the defense's
//! outcome (DSR, CAIP, the peak number of barrier units), and the first
//! detection step. The panel plots the means over seeds against
//! `noise_sigma`; `fig16_sensing.csv` lists every run, and the index's section
//! the table that docs/model.md quotes. The CPU backend always: the errors
//! read the member's sensing buffers (the GPU computes the same estimates
//! within verify's tolerance, tests/sensing_gpu.rs).

use std::path::Path;

use glam::Vec2;

use crate::cpu::CpuSim;
use crate::error::Result;
use crate::interrupt::Interrupt;
use crate::metrics::StepMetrics;
use crate::params::{Detection, Fusion};
use crate::plots::{plot_panels, Axis, Panel, PanelFigure, Series};
use crate::run::Engine;
use crate::scenario::Scenario;

/// The figure's number in `index.md`.
pub(super) const NUMBER: u32 = 16;
/// The panel's file name.
pub(super) const FILE: &str = "fig16_sensing.png";
/// Every run's row.
pub(super) const CSV: &str = "fig16_sensing.csv";
/// The scenario file it runs.
const SCENARIO: &str = "noisy_sensing.toml";
/// The noise levels (`sensing.noise_sigma`, length units at the detection edge).
pub const NOISE: [f32; 6] = [0.0, 5.0, 10.0, 20.0, 40.0, 80.0];
/// The seeds of every point.
pub const SEEDS: [u64; 3] = [1, 2, 3];
/// Steps from the first detection over which the early perceived count is averaged.
pub const WINDOW: u32 = 20;

/// One run's measurements.
#[derive(Clone, Debug, PartialEq)]
pub struct SensingRun {
    /// `sensing.detection`.
    pub detection: Detection,
    /// `sensing.noise_sigma`.
    pub noise_sigma: f32,
    /// `sensing.fusion`.
    pub fusion: Fusion,
    /// The seed.
    pub seed: u64,
    /// First step with a perceived threat.
    pub first_detected: Option<u32>,
    /// Mean `N_p` over the [`WINDOW`] steps from the first detection on.
    pub early_perceived: f64,
    /// Mean over the steps with perceived threats of `|c_est - c_true|`, the
    /// perceived threats' estimated centroid against their true one.
    pub centroid_error: f64,
    /// Mean over those steps of the angle (degrees) between `c_est - q_d` and `c_true - q_d`.
    pub direction_error: f64,
    /// Mean over those steps and the perceived threats of `|estimate - position|`.
    pub estimate_error: f64,
    /// DSR at the last step.
    pub dsr: f32,
    /// CAIP at the last step.
    pub caip: f32,
    /// The most barrier units at one step.
    pub peak_barrier: u32,
}

/// Accumulators of one member's errors.
#[derive(Clone, Copy, Default)]
struct Errors {
    steps: u32,
    centroid: f64,
    direction: f64,
    estimate: f64,
    first: Option<u32>,
    early: u64,
    peak: u32,
}

/// The members: every (noise, fusion, seed) with the scenario's detection,
/// then the disc detection without noise per seed.
pub fn members(base: &Scenario) -> Vec<Scenario> {
    let mut out = Vec::new();
    let mut push = |detection: Detection, noise: f32, fusion: Fusion, seed: u64| {
        let mut s = base.clone();
        s.output.snapshots.clear();
        s.sensing.detection = detection;
        s.sensing.noise_sigma = noise;
        s.sensing.fusion = fusion;
        s.seed = seed;
        out.push(s);
    };
    for &noise in &NOISE {
        for fusion in [Fusion::Fused, Fusion::Own] {
            for &seed in &SEEDS {
                push(base.sensing.detection, noise, fusion, seed);
            }
        }
    }
    for &seed in &SEEDS {
        push(Detection::Disc, 0.0, Fusion::Fused, seed);
    }
    out
}

/// Adds member `m`'s errors of the step just taken: the truth is each
/// threat's position at the start of the step (`pos - vel dt`, integration's
/// inverse), the estimate what `detect` wrote (the truth where the noise is off).
fn observe(sim: &CpuSim, m: usize, e: &mut Errors) {
    let member = &sim.members[m];
    let (r, dt) = (member.range, member.sc.dt);
    let estimate = member.params.sensing_estimate != 0;
    let (mut n, mut c_true, mut c_est, mut err) = (0u32, glam::DVec2::ZERO, glam::DVec2::ZERO, 0.0f64);
    for j in r.n_defense..r.len {
        if member.sensed()[j] == 0 {
            continue;
        }
        let t = sim.agents.pos[r.start + j] - sim.agents.vel[r.start + j] * dt;
        let est: Vec2 = if estimate { member.perceived_pos()[j] } else { t };
        n += 1;
        c_true += t.as_dvec2();
        c_est += est.as_dvec2();
        err += (est - t).length() as f64;
    }
    if n == 0 {
        return;
    }
    let (c_true, c_est) = (c_true / n as f64, c_est / n as f64);
    let q_d = member.leaders.q_d.as_dvec2();
    let (u, v) = ((c_true - q_d).normalize_or_zero(), (c_est - q_d).normalize_or_zero());
    e.steps += 1;
    e.centroid += (c_est - c_true).length();
    e.direction += u.dot(v).clamp(-1.0, 1.0).acos().to_degrees();
    e.estimate += err / n as f64;
}

/// Runs the members as one CPU ensemble; `None` when interrupted.
pub fn measure(members: &[Scenario], interrupt: Option<&Interrupt>) -> Result<Option<Vec<SensingRun>>> {
    let mut engine = Engine::Cpu(Box::new(CpuSim::ensemble(members)));
    let mut acc = vec![Errors::default(); members.len()];
    let mut last = vec![StepMetrics::default(); members.len()];
    let mut stopped = false;
    crate::run::simulate_members(members, &mut engine, |metrics, e| {
        let Engine::Cpu(sim) = e else { unreachable!("the sensing figure runs on the CPU") };
        for (m, x) in metrics.iter().enumerate() {
            if x.n_perceived > 0 && acc[m].first.is_none() {
                acc[m].first = Some(x.step);
            }
            if acc[m].first.is_some_and(|f| x.step < f + WINDOW) {
                acc[m].early += x.n_perceived as u64;
            }
            acc[m].peak = acc[m].peak.max(x.n_barrier);
            observe(sim, m, &mut acc[m]);
            last[m] = *x;
        }
        stopped = crate::interrupt::requested(interrupt).is_some();
        !stopped
    })?;
    if stopped {
        return Ok(None);
    }
    let mean = |sum: f64, n: u32| if n == 0 { 0.0 } else { sum / n as f64 };
    Ok(Some(
        members
            .iter()
            .zip(acc.iter().zip(&last))
            .map(|(s, (e, l))| SensingRun {
                detection: s.sensing.detection,
                noise_sigma: s.sensing.noise_sigma,
                fusion: s.sensing.fusion,
                seed: s.seed,
                first_detected: e.first,
                early_perceived: e.early as f64 / WINDOW as f64,
                centroid_error: mean(e.centroid, e.steps),
                direction_error: mean(e.direction, e.steps),
                estimate_error: mean(e.estimate, e.steps),
                dsr: l.dsr,
                caip: l.caip,
                peak_barrier: e.peak,
            })
            .collect(),
    ))
}

fn fusion_name(f: Fusion) -> &'static str {
    match f {
        Fusion::Fused => "fused",
        Fusion::Own => "own",
    }
}

fn detection_name(d: Detection) -> &'static str {
    match d {
        Detection::Disc => "disc",
        Detection::Falloff => "falloff",
    }
}

/// Every run as CSV.
pub fn csv(runs: &[SensingRun]) -> String {
    let mut s = String::from(
        "detection,noise_sigma,fusion,seed,first_detected,early_perceived,centroid_error,direction_error_deg,estimate_error,dsr,caip,peak_barrier\n",
    );
    for r in runs {
        s.push_str(&format!(
            "{},{},{},{},{},{:.2},{:.4},{:.4},{:.4},{},{},{}\n",
            detection_name(r.detection),
            r.noise_sigma,
            fusion_name(r.fusion),
            r.seed,
            r.first_detected.map_or(String::new(), |f| f.to_string()),
            r.early_perceived,
            r.centroid_error,
            r.direction_error,
            r.estimate_error,
            r.dsr,
            r.caip,
            r.peak_barrier
        ));
    }
    s
}

/// Mean and sample standard deviation.
fn mean_sd(v: &[f64]) -> (f64, f64) {
    let n = v.len().max(1) as f64;
    let m = v.iter().sum::<f64>() / n;
    let var = if v.len() > 1 { v.iter().map(|x| (x - m).powi(2)).sum::<f64>() / (n - 1.0) } else { 0.0 };
    (m, var.sqrt())
}

/// The runs of (detection, noise, fusion), every seed.
fn point(runs: &[SensingRun], d: Detection, noise: f32, f: Fusion) -> Vec<&SensingRun> {
    runs.iter().filter(|r| r.detection == d && r.noise_sigma == noise && r.fusion == f).collect()
}

/// The table of means ± standard deviations over seeds (markdown).
pub fn table(runs: &[SensingRun], detection: Detection) -> String {
    let mut s = String::from(
        "| noise_sigma | fusion | centroid error | direction error (deg) | estimate error | DSR | CAIP | peak barrier units |\n\
         |---|---|---|---|---|---|---|---|\n",
    );
    for &noise in &NOISE {
        for f in [Fusion::Fused, Fusion::Own] {
            let p = point(runs, detection, noise, f);
            let col = |g: &dyn Fn(&SensingRun) -> f64| {
                let (m, sd) = mean_sd(&p.iter().map(|r| g(r)).collect::<Vec<_>>());
                format!("{m:.2} ± {sd:.2}")
            };
            s.push_str(&format!(
                "| {noise} | {} | {} | {} | {} | {} | {} | {} |\n",
                fusion_name(f),
                col(&|r| r.centroid_error),
                col(&|r| r.direction_error),
                col(&|r| r.estimate_error),
                col(&|r| r.dsr as f64),
                col(&|r| r.caip as f64),
                col(&|r| r.peak_barrier as f64),
            ));
        }
    }
    s
}

/// The first detection step per seed and the mean `N_p` over the [`WINDOW`]
/// steps from it, disc against the scenario's detection without noise.
pub fn first_detection(runs: &[SensingRun], detection: Detection) -> String {
    let steps = |d: Detection| -> Vec<String> {
        point(runs, d, 0.0, Fusion::Fused)
            .iter()
            .map(|r| r.first_detected.map_or("none".into(), |f| f.to_string()))
            .collect()
    };
    let early = |d: Detection| -> Vec<String> {
        point(runs, d, 0.0, Fusion::Fused).iter().map(|r| format!("{:.1}", r.early_perceived)).collect()
    };
    format!(
        "first detection step over seeds {:?}: disc {}, {} {}; mean N_p over the {WINDOW} steps from it: disc {}, {} {}",
        SEEDS,
        steps(Detection::Disc).join(" / "),
        detection_name(detection),
        steps(detection).join(" / "),
        early(Detection::Disc).join(" / "),
        detection_name(detection),
        early(detection).join(" / ")
    )
}

/// The panel: the means over seeds against `noise_sigma`, fused and own.
pub fn panel(runs: &[SensingRun], detection: Detection) -> PanelFigure {
    let series = |g: fn(&SensingRun) -> f64| -> Vec<Series> {
        [Fusion::Fused, Fusion::Own]
            .iter()
            .map(|&f| Series {
                name: fusion_name(f).into(),
                values: NOISE
                    .iter()
                    .map(|&n| mean_sd(&point(runs, detection, n, f).iter().map(|r| g(r)).collect::<Vec<_>>()).0)
                    .collect(),
            })
            .collect()
    };
    let one =
        |title: &str, axis: Axis, g: fn(&SensingRun) -> f64| Panel { title: title.into(), axis, series: series(g) };
    PanelFigure {
        title: format!("Uncertain sensing against noise_sigma (figure {NUMBER}; mean over seeds 1-3)"),
        cols: 3,
        steps: NOISE.iter().map(|&n| n as f64).collect(),
        panels: vec![
            one("centroid error (length)", Axis::Real, |r| r.centroid_error),
            one("direction error (degrees)", Axis::Real, |r| r.direction_error),
            one("per-threat estimate error (length)", Axis::Real, |r| r.estimate_error),
            one("DSR", Axis::Fraction, |r| r.dsr as f64),
            one("CAIP", Axis::Fraction, |r| r.caip as f64),
            one("peak barrier units", Axis::Count, |r| r.peak_barrier as f64),
        ],
    }
}

/// Makes figure 16 into `out` (its section into `sections`, its files into
/// `done`); skipped when the inputs' directory has no `noisy_sensing.toml`.
/// Returns false when interrupted.
pub(super) fn sensing_figure(
    src: &super::Inputs,
    out: &Path,
    size: (u32, u32),
    interrupt: Option<&Interrupt>,
    sections: &mut std::collections::BTreeMap<u32, String>,
    done: &mut Vec<String>,
) -> Result<bool> {
    let Some((sc, _)) = super::optional_source(src, SCENARIO)? else { return Ok(true) };
    let Some(runs) = measure(&members(&sc), interrupt)? else { return Ok(false) };
    crate::output::write_atomic(&out.join(CSV), csv(&runs).as_bytes())?;
    plot_panels(&panel(&runs, sc.sensing.detection), &out.join(FILE), size)?;
    done.extend([FILE.to_string(), CSV.to_string()]);
    sections.insert(
        NUMBER,
        format!(
            "## Figure {NUMBER}: uncertain sensing, fused and own reports\n\n\
             Not a figure of the paper (issue 22): `{SCENARIO}` ({} detection) at `sensing.noise_sigma` = {:?}, \
             the analysis on fused or single-sensor estimates, seeds {:?} (every run in `{CSV}`); \
             the means ± standard deviations over seeds:\n\n{}\n{}.\n\n![figure {NUMBER}]({FILE})\n\n",
            detection_name(sc.sensing.detection),
            NOISE,
            SEEDS,
            table(&runs, sc.sensing.detection),
            first_detection(&runs, sc.sensing.detection),
        ),
    );
    Ok(true)
}
