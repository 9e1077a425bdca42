//! Figures 17 and 18: the constrained network (issue 22). Figure 17 is the
//! network sweep (`scenarios/sweep_network.toml`): DSR, CAIP and the alert
//! latency at the end of the runs against `network.loss`, one line per
//! `network.delay_steps`, mean and one standard deviation over the seeds (its
//! data, the sweep's `sweep.csv` and `sweep_summary.csv`, in
//! `sweep_network/`). Figure 18 sets `scenarios/lossy_network.toml` beside
//! the same scenario over an ideal network: the alerted share, the perceived
//! threats the analysis counts, the barrier units and the core intrusions
//! over time.

use std::collections::BTreeMap;
use std::path::Path;

use plotters::prelude::*;

use super::{optional_source, Inputs};
use crate::error::{Error, Result};
use crate::interrupt::Interrupt;
use crate::metrics::StepMetrics;
use crate::plots::{
    draw_png, legend, mark, plot_err, Axis, Panel, PanelFigure, Series, Ticked, BLUE, FONT, GREEN, ORANGE, RED,
};
use crate::run::{BackendChoice, Engine};
use crate::sweep::plan::{PlanRow, SweepPlan};

/// The sweep's figure.
const SWEEP_PLOT: &str = "fig17_network_sweep.png";
/// The lossy scenario's figure.
const LOSSY_PLOT: &str = "fig18_lossy_network.png";
/// The sweep's directory in the figures' output.
const SWEEP_DIR: &str = "sweep_network";

/// The files the network figures write (relative to the figures' directory).
pub(super) fn outputs() -> Vec<String> {
    let mut v = vec![SWEEP_PLOT.to_string(), LOSSY_PLOT.to_string()];
    v.extend(["sweep.csv", "sweep_summary.csv"].map(|f| format!("{SWEEP_DIR}/{f}")));
    v
}

/// Makes figures 17 and 18 into `out`; false when interrupted. Both are plots
/// of their own size: the frame size (the pair's second) is the snapshots'.
pub(super) fn network_figures(
    src: &Inputs,
    out: &Path,
    (backend, _frame): (BackendChoice, (u32, u32)),
    interrupt: Option<&Interrupt>,
    sections: &mut BTreeMap<u32, String>,
    done: &mut Vec<String>,
) -> Result<bool> {
    Ok(lossy_figure(src, out, backend, interrupt, sections, done)?
        && sweep_figure(src, out, backend, interrupt, sections, done)?)
}

/// Every step's metrics of `sc` on `backend`; None when interrupted.
fn rows_of(
    sc: &crate::Scenario,
    backend: BackendChoice,
    interrupt: Option<&Interrupt>,
) -> Result<Option<Vec<StepMetrics>>> {
    let (mut engine, _) = Engine::new(sc, backend)?;
    let mut rows = Vec::with_capacity(sc.steps as usize);
    crate::run::simulate_with(sc, &mut engine, |m, _| {
        rows.push(*m);
        crate::interrupt::requested(interrupt).is_none()
    })?;
    Ok((rows.len() == sc.steps as usize).then_some(rows))
}

/// The scenario of figure 18.
const LOSSY_SCENARIO: &str = "lossy_network.toml";

/// Figure 18: the lossy scenario against its ideal network (skipped when the
/// inputs' directory has no `lossy_network.toml`).
fn lossy_figure(
    src: &Inputs,
    out: &Path,
    backend: BackendChoice,
    interrupt: Option<&Interrupt>,
    sections: &mut BTreeMap<u32, String>,
    done: &mut Vec<String>,
) -> Result<bool> {
    let Some((lossy, _)) = optional_source(src, LOSSY_SCENARIO)? else { return Ok(true) };
    let mut ideal = lossy.clone();
    ideal.network = Default::default();
    let Some(a) = rows_of(&ideal, backend, interrupt)? else { return Ok(false) };
    let Some(b) = rows_of(&lossy, backend, interrupt)? else { return Ok(false) };
    let n = &lossy.network;
    let lossy_name = format!("delay {} steps, loss {}, bandwidth {}", n.delay_steps, n.loss, n.bandwidth);
    let panel = |title: &str, axis: Axis, f: fn(&StepMetrics) -> f64| Panel {
        title: title.into(),
        axis,
        series: vec![
            Series { name: "ideal network".into(), values: a.iter().map(f).collect() },
            Series { name: lossy_name.clone(), values: b.iter().map(f).collect() },
        ],
    };
    let fig = PanelFigure {
        title: format!("{}: ideal and constrained network (seed {})", lossy.name, lossy.seed),
        cols: 2,
        steps: a.iter().map(|m| m.step as f64).collect(),
        panels: vec![
            panel("rho_perception (alerted share)", Axis::Fraction, |m| m.rho_perception as f64),
            panel("perceived threats (what reached the analysis)", Axis::Count, |m| m.n_perceived as f64),
            panel("barrier units", Axis::Count, |m| m.n_barrier as f64),
            panel("core intrusions", Axis::Count, |m| m.core_intrusion as f64),
        ],
    };
    // A plot, not a frame: its own size, as the sweep's (the frame size is for the snapshots).
    crate::plots::plot_panels(&fig, &out.join(LOSSY_PLOT), (1200, 800))?;
    done.push(LOSSY_PLOT.into());
    let (la, lb) = (a.last().copied().unwrap_or_default(), b.last().copied().unwrap_or_default());
    sections.insert(
        18,
        format!(
            "## Figure 18: a lossy network (issue 22)\n\n`{}` ({lossy_name}) beside the same run over an ideal \
             network: DSR {:.3} against {:.3}, CAIP {:.3} against {:.3}.\n\n![figure 18]({LOSSY_PLOT})\n\n",
            lossy.name, lb.dsr, la.dsr, lb.caip, la.caip
        ),
    );
    Ok(true)
}

/// The sweep of figure 17, from the inputs' directory (skipped when it has none) or built in.
fn load_plan(src: &Inputs) -> Result<Option<SweepPlan>> {
    let name = "sweep_network.toml";
    match &src.dir {
        Some(d) => {
            let p = d.join(name);
            p.exists().then(|| SweepPlan::load(&p, &[], &src.extra)).transpose()
        }
        None => {
            let text = crate::shipped::text(name).ok_or_else(|| crate::shipped::unknown(name))?;
            SweepPlan::from_text(text.to_string(), &crate::shipped::label(name), &[], &src.extra).map(Some)
        }
    }
}

/// Figure 17: the network sweep.
fn sweep_figure(
    src: &Inputs,
    out: &Path,
    backend: BackendChoice,
    interrupt: Option<&Interrupt>,
    sections: &mut BTreeMap<u32, String>,
    done: &mut Vec<String>,
) -> Result<bool> {
    let Some(plan) = load_plan(src)? else { return Ok(true) };
    let all: Vec<usize> = (0..plan.runs().len()).collect();
    let e = plan.run_indices(&all, backend, interrupt, &mut |_| {})?;
    if e.interrupted.is_some() {
        return Ok(false);
    }
    let mut rows = e.rows;
    let dir = out.join(SWEEP_DIR);
    std::fs::create_dir_all(&dir).map_err(|e| Error::io(&dir, "creating", e))?;
    crate::sweep::write_plan_outputs(plan.keys(), &mut rows, &dir)?;
    let lines = sweep_lines(plan.keys(), &rows)?;
    let seeds = rows.iter().map(|r| r.run.seed).collect::<std::collections::BTreeSet<_>>().len();
    plot_sweep(&lines, seeds, &out.join(SWEEP_PLOT), (1200, 420))?;
    done.push(SWEEP_PLOT.into());
    sections.insert(
        17,
        format!(
            "## Figure 17: the network sweep (issue 22)\n\nDSR, CAIP and the alert latency (steps from the first \
             detection until rho_perception > 0.9) at the end of `{}` against `network.loss`, one line per \
             `network.delay_steps` (mean and standard deviation over {seeds} seeds; the latency over the runs \
             that reached 0.9): {} runs, those of `skinswarm sweep scenarios/sweep_network.toml`. Data in \
             `{SWEEP_DIR}/`.\n\n![figure 17]({SWEEP_PLOT})\n\n",
            plan.base.name,
            rows.len()
        ),
    );
    Ok(true)
}

/// One point of the sweep's figure: the loss and the metrics' (mean, standard deviation).
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct NetPoint {
    /// `network.loss`.
    pub loss: f64,
    /// DSR.
    pub dsr: (f64, f64),
    /// CAIP.
    pub caip: (f64, f64),
    /// The alert latency over the runs that reached 0.9 (NaN: none did).
    pub latency: (f64, f64),
}

/// The sweep's lines, one per delay (ascending), their points by loss (ascending).
pub fn sweep_lines(keys: &[String], rows: &[PlanRow]) -> Result<Vec<(u32, Vec<NetPoint>)>> {
    let at = |k: &str| {
        keys.iter().position(|x| x == k).ok_or_else(|| Error::BadOption {
            option: "sweep_network.toml",
            message: format!("the network figure needs the key `{k}` in the sweep's [grid]"),
        })
    };
    let (il, id) = (at("network.loss")?, at("network.delay_steps")?);
    let mut groups: BTreeMap<u32, BTreeMap<u64, Vec<&PlanRow>>> = BTreeMap::new();
    for r in rows {
        let loss: f64 = r.run.values[il].parse().unwrap_or(f64::NAN);
        let delay: u32 = r.run.values[id].parse().unwrap_or(0);
        groups.entry(delay).or_default().entry(loss.to_bits()).or_default().push(r);
    }
    let ms = |v: &[f64]| -> (f64, f64) {
        if v.is_empty() {
            return (f64::NAN, f64::NAN);
        }
        let m = v.iter().sum::<f64>() / v.len() as f64;
        (m, (v.iter().map(|x| (x - m) * (x - m)).sum::<f64>() / v.len() as f64).sqrt())
    };
    Ok(groups
        .into_iter()
        .map(|(delay, by_loss)| {
            let mut pts: Vec<NetPoint> = by_loss
                .into_iter()
                .map(|(bits, rs)| NetPoint {
                    loss: f64::from_bits(bits),
                    dsr: ms(&rs.iter().map(|r| r.finals.last.dsr as f64).collect::<Vec<_>>()),
                    caip: ms(&rs.iter().map(|r| r.finals.last.caip as f64).collect::<Vec<_>>()),
                    latency: ms(&rs.iter().filter_map(|r| r.finals.alert_latency.map(f64::from)).collect::<Vec<_>>()),
                })
                .collect();
            pts.sort_by(|a, b| a.loss.total_cmp(&b.loss));
            (delay, pts)
        })
        .collect())
}

/// The colours of the lines, in order (repeating past the fourth).
const COLOURS: [RGBColor; 4] = [BLUE, RED, GREEN, ORANGE];

/// Figure 17: DSR, CAIP and the alert latency against the loss, one line per delay.
fn plot_sweep(lines: &[(u32, Vec<NetPoint>)], seeds: usize, path: &Path, size: (u32, u32)) -> Result<()> {
    type Metric = fn(&NetPoint) -> (f64, f64);
    let lat_max = lines.iter().flat_map(|(_, p)| p.iter().map(|q| q.latency.0 + q.latency.1)).filter(|x| x.is_finite());
    let lat_hi = lat_max.fold(1.0f64, f64::max) * 1.1;
    let panels: [(&str, Metric, f64); 3] =
        [("DSR", |p| p.dsr, 1.05), ("CAIP", |p| p.caip, 1.05), ("alert latency (steps)", |p| p.latency, lat_hi)];
    draw_png(path, size, |root| {
        let title = format!(
            "A constrained network: the barrier against the loss and the delay (mean +- std over {seeds} seeds)"
        );
        let root = root.titled(&title, (FONT, 18)).map_err(|e| plot_err(path, e))?;
        for (area, (caption, metric, hi)) in root.split_evenly((1, 3)).iter().zip(panels) {
            let x = Ticked::new(-0.05, 1.0, 10, false);
            let mut chart = ChartBuilder::on(area)
                .caption(caption, (FONT, 16))
                .margin(12)
                .x_label_area_size(36)
                .y_label_area_size(44)
                .build_cartesian_2d(x, 0.0..hi)
                .map_err(|e| plot_err(path, e))?;
            chart
                .configure_mesh()
                .x_desc("network.loss")
                .x_label_formatter(&|x| format!("{x:.1}"))
                .y_desc(caption)
                .label_style((FONT, 12))
                .draw()
                .map_err(|e| plot_err(path, e))?;
            for (k, (delay, pts)) in lines.iter().enumerate() {
                let colour = COLOURS[k % COLOURS.len()];
                let dx = (k as f64 - (lines.len() as f64 - 1.0) / 2.0) * 0.008;
                let pts: Vec<(f64, (f64, f64))> =
                    pts.iter().map(|p| (p.loss + dx, metric(p))).filter(|(_, m)| m.0.is_finite()).collect();
                chart
                    .draw_series(LineSeries::new(pts.iter().map(|(x, m)| (*x, m.0)), colour.stroke_width(2)))
                    .map_err(|e| plot_err(path, e))?
                    .label(format!("delay {delay} steps"))
                    .legend(mark(colour));
                chart
                    .draw_series(
                        pts.iter()
                            .map(|(x, m)| ErrorBar::new_vertical(*x, m.0 - m.1, m.0, m.0 + m.1, colour.filled(), 6)),
                    )
                    .map_err(|e| plot_err(path, e))?;
            }
            legend(&mut chart, SeriesLabelPosition::UpperLeft, path)?;
        }
        Ok(())
    })
}
