//! Plots of the metric time series as PNG (plotters' bitmap backend, with the
//! embedded font registered once, so no system fonts are needed): the
//! paper's figures 6 (DSR, CAIP, DRUR, TDT), 7 (N_p, kappa_p, sigma_repel,
//! barrier units) and 8 (Psi, Psi_radial, Psi_angular with rho_perception on
//! a second axis).

use std::path::{Path, PathBuf};
use std::sync::Once;

use plotters::prelude::*;

use crate::error::{Error, Result};
use crate::metrics::StepMetrics;

/// Font family name the plots use.
const FONT: &str = "sans-serif";

fn register_font() {
    static ONCE: Once = Once::new();
    ONCE.call_once(|| {
        plotters::style::register_font(FONT, FontStyle::Normal, epaint_default_fonts::UBUNTU_LIGHT)
            .map_err(|_| ())
            .expect("the embedded font registers");
    });
}

fn plot_err(path: &Path, e: impl std::fmt::Display) -> Error {
    Error::Io { path: path.to_path_buf(), action: "drawing a plot", source: std::io::Error::other(e.to_string()) }
}

/// One series of a panel: its name, colour and values.
struct Series<'a> {
    name: &'a str,
    color: RGBColor,
    values: Vec<f64>,
}

/// Draws `panels` (each a title and its series) in a grid of `cols` columns into `path`.
fn panels(
    path: &Path,
    title: &str,
    size: (u32, u32),
    cols: usize,
    steps: &[f64],
    panels: Vec<(&str, Vec<Series>)>,
) -> Result<()> {
    register_font();
    let tmp = path.with_extension("partial.png");
    {
        let root = BitMapBackend::new(&tmp, size).into_drawing_area();
        root.fill(&WHITE).map_err(|e| plot_err(path, e))?;
        let root = root.titled(title, (FONT, 22)).map_err(|e| plot_err(path, e))?;
        let rows = panels.len().div_ceil(cols);
        let areas = root.split_evenly((rows, cols));
        let x_max = steps.last().copied().unwrap_or(1.0).max(1.0);
        for (area, (name, series)) in areas.iter().zip(panels) {
            let (mut lo, mut hi) = series
                .iter()
                .flat_map(|s| s.values.iter().copied())
                .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), v| (a.min(v), b.max(v)));
            if !lo.is_finite() {
                (lo, hi) = (0.0, 1.0);
            }
            // Constant series get a visible band around them.
            let pad = ((hi - lo) * 0.08).max(0.05 * hi.abs().max(1.0));
            let mut chart = ChartBuilder::on(area)
                .caption(name, (FONT, 16))
                .margin(8)
                .x_label_area_size(28)
                .y_label_area_size(48)
                .build_cartesian_2d(0.0..x_max, (lo - pad)..(hi + pad))
                .map_err(|e| plot_err(path, e))?;
            chart
                .configure_mesh()
                .x_desc("step")
                .x_label_formatter(&|x| format!("{x:.0}"))
                .label_style((FONT, 12))
                .light_line_style(RGBColor(235, 235, 235))
                .draw()
                .map_err(|e| plot_err(path, e))?;
            for s in series {
                let color = s.color;
                chart
                    .draw_series(LineSeries::new(steps.iter().copied().zip(s.values), color.stroke_width(2)))
                    .map_err(|e| plot_err(path, e))?
                    .label(s.name)
                    .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 16, y)], color.stroke_width(2)));
            }
            chart
                .configure_series_labels()
                .position(SeriesLabelPosition::UpperLeft)
                .label_font((FONT, 12))
                .background_style(WHITE.mix(0.8))
                .border_style(BLACK)
                .draw()
                .map_err(|e| plot_err(path, e))?;
        }
        root.present().map_err(|e| plot_err(path, e))?;
    }
    std::fs::rename(&tmp, path).map_err(|e| Error::io(path, "renaming into place", e))
}

fn col(rows: &[StepMetrics], f: impl Fn(&StepMetrics) -> f64) -> Vec<f64> {
    rows.iter().map(f).collect()
}

const RED: RGBColor = RGBColor(200, 30, 30);
const BLUE: RGBColor = RGBColor(30, 70, 200);
const GREEN: RGBColor = RGBColor(20, 140, 60);
const ORANGE: RGBColor = RGBColor(230, 120, 0);

/// Figure 6: DSR, CAIP, DRUR and TDT over time.
pub fn plot_defense(rows: &[StepMetrics], path: &Path, size: (u32, u32)) -> Result<()> {
    let steps = col(rows, |m| m.step as f64);
    let one = |name, color, values| vec![Series { name, color, values }];
    panels(
        path,
        "Defense effectiveness (figure 6)",
        size,
        2,
        &steps,
        vec![
            ("DSR (defense success rate)", one("DSR", BLUE, col(rows, |m| m.dsr as f64))),
            ("CAIP (core area intrusion probability)", one("CAIP", RED, col(rows, |m| m.caip as f64))),
            ("DRUR (defense resource utilization)", one("DRUR", GREEN, col(rows, |m| m.drur as f64))),
            ("TDT (threat direction changes)", one("TDT", ORANGE, col(rows, |m| m.tdt as f64))),
        ],
    )
}

/// Figure 7: N_p, kappa_p, sigma_repel and the number of barrier units over time.
pub fn plot_analysis(rows: &[StepMetrics], path: &Path, size: (u32, u32)) -> Result<()> {
    let steps = col(rows, |m| m.step as f64);
    let one = |name, color, values| vec![Series { name, color, values }];
    panels(
        path,
        "Online threat analysis (figure 7)",
        size,
        2,
        &steps,
        vec![
            ("N_p (perceived threats)", one("N_p", BLUE, col(rows, |m| m.n_perceived as f64))),
            ("kappa_p (threat concentration)", one("kappa_p", RED, col(rows, |m| m.kappa as f64))),
            ("sigma_repel (repulsion gain)", one("sigma_repel", GREEN, col(rows, |m| m.sigma_repel as f64))),
            ("barrier units", one("barrier units", ORANGE, col(rows, |m| m.n_barrier as f64))),
        ],
    )
}

/// Figure 8: Psi, Psi_radial and Psi_angular, with rho_perception on a second axis.
pub fn plot_symmetry(rows: &[StepMetrics], path: &Path, size: (u32, u32)) -> Result<()> {
    register_font();
    let steps = col(rows, |m| m.step as f64);
    let x_max = steps.last().copied().unwrap_or(1.0).max(1.0);
    let tmp = path.with_extension("partial.png");
    {
        let root = BitMapBackend::new(&tmp, size).into_drawing_area();
        root.fill(&WHITE).map_err(|e| plot_err(path, e))?;
        let mut chart = ChartBuilder::on(&root)
            .caption("Symmetry indices and perception (figure 8)", (FONT, 20))
            .margin(12)
            .x_label_area_size(32)
            .y_label_area_size(48)
            .right_y_label_area_size(48)
            .build_cartesian_2d(0.0..x_max, 0.0..1.05)
            .map_err(|e| plot_err(path, e))?
            .set_secondary_coord(0.0..x_max, 0.0..1.05);
        chart
            .configure_mesh()
            .x_desc("step")
            .x_label_formatter(&|x| format!("{x:.0}"))
            .y_desc("symmetry index")
            .label_style((FONT, 12))
            .light_line_style(RGBColor(235, 235, 235))
            .draw()
            .map_err(|e| plot_err(path, e))?;
        chart
            .configure_secondary_axes()
            .y_desc("rho_perception")
            .label_style((FONT, 12))
            .draw()
            .map_err(|e| plot_err(path, e))?;
        for (name, color, values) in [
            ("Psi", BLACK, col(rows, |m| m.psi as f64)),
            ("Psi_radial", BLUE, col(rows, |m| m.psi_radial as f64)),
            ("Psi_angular", RED, col(rows, |m| m.psi_angular as f64)),
        ] {
            chart
                .draw_series(LineSeries::new(steps.iter().copied().zip(values), color.stroke_width(2)))
                .map_err(|e| plot_err(path, e))?
                .label(name)
                .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 16, y)], color.stroke_width(2)));
        }
        chart
            .draw_secondary_series(LineSeries::new(
                steps.iter().copied().zip(col(rows, |m| m.rho_perception as f64)),
                GREEN.stroke_width(2),
            ))
            .map_err(|e| plot_err(path, e))?
            .label("rho_perception (right axis)")
            .legend(|(x, y)| PathElement::new(vec![(x, y), (x + 16, y)], GREEN.stroke_width(2)));
        chart
            .configure_series_labels()
            .position(SeriesLabelPosition::LowerLeft)
            .label_font((FONT, 12))
            .background_style(WHITE.mix(0.8))
            .border_style(BLACK)
            .draw()
            .map_err(|e| plot_err(path, e))?;
        root.present().map_err(|e| plot_err(path, e))?;
    }
    std::fs::rename(&tmp, path).map_err(|e| Error::io(path, "renaming into place", e))
}

/// Writes the three plots into `dir`; returns their paths.
pub fn write_all(rows: &[StepMetrics], dir: &Path, size: (u32, u32)) -> Result<Vec<PathBuf>> {
    let out = vec![dir.join("fig6_defense.png"), dir.join("fig7_analysis.png"), dir.join("fig8_symmetry.png")];
    plot_defense(rows, &out[0], size)?;
    plot_analysis(rows, &out[1], size)?;
    plot_symmetry(rows, &out[2], size)?;
    Ok(out)
}

/// Figure 3: LQI (left axis, mean with one standard deviation) and CT (right
/// axis, mean over the converged runs) against the shift of d_k at F_scale x 1
/// (left panel) and against the F_scale factor at delta_d = 0 (right panel).
pub fn plot_robustness(points: &[crate::sweep::PointSummary], path: &Path, size: (u32, u32)) -> Result<()> {
    register_font();
    let near = |xs: Vec<f64>, target: f64| {
        xs.into_iter().fold(f64::NAN, |b, x| if b.is_nan() || (x - target).abs() < (b - target).abs() { x } else { b })
    };
    let base_f = near(points.iter().map(|p| p.f_scale_factor as f64).collect(), 1.0);
    let base_d = near(points.iter().map(|p| p.delta_d as f64).collect(), 0.0);
    let row: Vec<_> =
        points.iter().filter(|p| p.f_scale_factor as f64 == base_f).map(|p| (p.delta_d as f64, p)).collect();
    let col: Vec<_> =
        points.iter().filter(|p| p.delta_d as f64 == base_d).map(|p| (p.f_scale_factor as f64, p)).collect();
    let ct_max = points.iter().filter_map(|p| p.ct.map(|c| c.0 + c.1)).fold(1.0f64, f64::max) * 1.15;
    let tmp = path.with_extension("partial.png");
    {
        let root = BitMapBackend::new(&tmp, size).into_drawing_area();
        root.fill(&WHITE).map_err(|e| plot_err(path, e))?;
        let root = root.titled("Robustness of layering (figure 3)", (FONT, 22)).map_err(|e| plot_err(path, e))?;
        let areas = root.split_evenly((1, 2));
        for (area, (data, xname, caption)) in areas.iter().zip([
            (&row, "shift of every d_k (delta_d)", format!("(a) d_k + delta_d, F_scale x {base_f}")),
            (&col, "F_scale factor", format!("(b) F_scale x factor, delta_d = {base_d}")),
        ]) {
            let xs: Vec<f64> = data.iter().map(|d| d.0).collect();
            let (lo, hi) = xs.iter().fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), &x| (a.min(x), b.max(x)));
            let pad = ((hi - lo) * 0.1).max(0.05);
            let mut chart = ChartBuilder::on(area)
                .caption(caption, (FONT, 16))
                .margin(12)
                .x_label_area_size(36)
                .y_label_area_size(48)
                .right_y_label_area_size(48)
                .build_cartesian_2d((lo - pad)..(hi + pad), 0.0..1.05)
                .map_err(|e| plot_err(path, e))?
                .set_secondary_coord((lo - pad)..(hi + pad), 0.0..ct_max);
            chart
                .configure_mesh()
                .x_desc(xname)
                .y_desc("LQI")
                .label_style((FONT, 12))
                .draw()
                .map_err(|e| plot_err(path, e))?;
            chart
                .configure_secondary_axes()
                .y_desc("CT (steps)")
                .label_style((FONT, 12))
                .draw()
                .map_err(|e| plot_err(path, e))?;
            chart
                .draw_series(LineSeries::new(data.iter().map(|(x, p)| (*x, p.lqi.0)), BLUE.stroke_width(2)))
                .map_err(|e| plot_err(path, e))?
                .label("LQI (mean +- std)")
                .legend(|(x, y)| PathElement::new(vec![(x, y), (x + 16, y)], BLUE.stroke_width(2)));
            chart
                .draw_series(data.iter().map(|(x, p)| {
                    ErrorBar::new_vertical(*x, p.lqi.0 - p.lqi.1, p.lqi.0, p.lqi.0 + p.lqi.1, BLUE.filled(), 8)
                }))
                .map_err(|e| plot_err(path, e))?;
            let ct: Vec<(f64, f64, f64)> = data.iter().filter_map(|(x, p)| p.ct.map(|c| (*x, c.0, c.1))).collect();
            chart
                .draw_secondary_series(LineSeries::new(ct.iter().map(|c| (c.0, c.1)), RED.stroke_width(2)))
                .map_err(|e| plot_err(path, e))?
                .label("CT (mean +- std, converged runs)")
                .legend(|(x, y)| PathElement::new(vec![(x, y), (x + 16, y)], RED.stroke_width(2)));
            chart
                .draw_secondary_series(
                    ct.iter().map(|c| ErrorBar::new_vertical(c.0, c.1 - c.2, c.1, c.1 + c.2, RED.filled(), 8)),
                )
                .map_err(|e| plot_err(path, e))?;
            chart
                .configure_series_labels()
                .position(SeriesLabelPosition::LowerRight)
                .label_font((FONT, 12))
                .background_style(WHITE.mix(0.8))
                .border_style(BLACK)
                .draw()
                .map_err(|e| plot_err(path, e))?;
        }
        root.present().map_err(|e| plot_err(path, e))?;
    }
    std::fs::rename(&tmp, path).map_err(|e| Error::io(path, "renaming into place", e))
}

/// The convergence of a fit: every evaluation's loss (points) and the best so
/// far (line), on a log axis (losses below 1e-4 drawn at 1e-4).
pub fn plot_convergence(losses: &[f64], path: &Path, size: (u32, u32)) -> Result<()> {
    register_font();
    let floor = 1e-4;
    let ys: Vec<f64> = losses.iter().map(|&l| if l.is_finite() { l.max(floor) } else { floor }).collect();
    let mut best = f64::INFINITY;
    let best_so_far: Vec<(f64, f64)> = ys
        .iter()
        .enumerate()
        .map(|(i, &y)| {
            best = best.min(y);
            (i as f64, best)
        })
        .collect();
    let hi = ys.iter().copied().fold(floor * 10.0, f64::max) * 2.0;
    let lo = ys.iter().copied().fold(hi, f64::min).max(floor) / 2.0;
    let x_max = (ys.len().max(2) - 1) as f64;
    let tmp = path.with_extension("partial.png");
    {
        let root = BitMapBackend::new(&tmp, size).into_drawing_area();
        root.fill(&WHITE).map_err(|e| plot_err(path, e))?;
        let mut chart = ChartBuilder::on(&root)
            .caption("Fit convergence", (FONT, 20))
            .margin(12)
            .x_label_area_size(36)
            .y_label_area_size(60)
            .build_cartesian_2d(0.0..x_max, (lo..hi).log_scale())
            .map_err(|e| plot_err(path, e))?;
        chart
            .configure_mesh()
            .x_desc("evaluation")
            .y_desc("loss")
            .x_label_formatter(&|x| format!("{x:.0}"))
            .y_label_formatter(&|y| format!("{y:.1e}"))
            .label_style((FONT, 12))
            .light_line_style(RGBColor(235, 235, 235))
            .draw()
            .map_err(|e| plot_err(path, e))?;
        chart
            .draw_series(ys.iter().enumerate().map(|(i, &y)| Circle::new((i as f64, y), 2, BLUE.mix(0.5).filled())))
            .map_err(|e| plot_err(path, e))?
            .label("loss of each evaluation")
            .legend(|(x, y)| Circle::new((x + 8, y), 3, BLUE.filled()));
        chart
            .draw_series(LineSeries::new(best_so_far, RED.stroke_width(2)))
            .map_err(|e| plot_err(path, e))?
            .label("best so far")
            .legend(|(x, y)| PathElement::new(vec![(x, y), (x + 16, y)], RED.stroke_width(2)));
        chart
            .configure_series_labels()
            .position(SeriesLabelPosition::UpperRight)
            .label_font((FONT, 12))
            .background_style(WHITE.mix(0.8))
            .border_style(BLACK)
            .draw()
            .map_err(|e| plot_err(path, e))?;
        root.present().map_err(|e| plot_err(path, e))?;
    }
    std::fs::rename(&tmp, path).map_err(|e| Error::io(path, "renaming into place", e))
}
