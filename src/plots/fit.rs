//! The convergence plot of a fit: every evaluation's loss and the best so far.

use std::path::Path;

use plotters::prelude::*;

use super::{draw_png, legend, mark, plot_err, Ticked, BLUE, FONT, RED};
use crate::error::Result;

/// The convergence of a fit: every evaluation's loss (points) and the best so
/// far (line), on a log axis (losses below 1e-4 drawn at 1e-4).
pub fn plot_convergence(losses: &[f64], path: &Path, size: (u32, u32)) -> Result<()> {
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
    draw_png(path, size, |root| {
        let mut chart = ChartBuilder::on(root)
            .caption("Fit convergence", (FONT, 20))
            .margin(12)
            .x_label_area_size(36)
            .y_label_area_size(60)
            .build_cartesian_2d(Ticked::new(0.0, x_max, 8, true), (lo..hi).log_scale())
            .map_err(|e| plot_err(path, e))?;
        chart
            .configure_mesh()
            .x_desc("evaluation")
            .y_desc("loss")
            .x_label_formatter(&|x| format!("{x:.0}"))
            .y_label_formatter(&|y| format!("{y:.1e}"))
            .label_style((FONT, 12))
            .bold_line_style(RGBColor(225, 225, 225))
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
            .legend(mark(RED));
        legend(&mut chart, SeriesLabelPosition::UpperRight, path)
    })
}
