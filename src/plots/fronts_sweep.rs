//! The fronts sweep's figure (issue 13): DSR, CAIP and DRUR at the end of
//! the runs against the angle between the two threat fronts, one line per
//! threat analysis with one standard deviation over the seeds, from plain points.

use std::path::Path;

use plotters::prelude::*;

use super::{draw_png, legend, mark, plot_err, Root, Ticked, BLUE, FONT, GREEN, ORANGE, RED};
use crate::error::Result;

/// One point of a line: the angle and the three metrics' (mean, standard deviation).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct FrontsStat {
    /// Angle between the fronts, degrees.
    pub angle: f64,
    /// DSR mean and standard deviation.
    pub dsr: (f64, f64),
    /// CAIP mean and standard deviation.
    pub caip: (f64, f64),
    /// DRUR mean and standard deviation.
    pub drur: (f64, f64),
}

/// One line of the figure: a threat analysis and its points.
#[derive(Clone, Debug, PartialEq)]
pub struct FrontsLine {
    /// Legend label (the analysis).
    pub label: String,
    /// Its points, in the sweep's angle order.
    pub points: Vec<FrontsStat>,
}

/// A panel: its caption and the metric it draws (mean, standard deviation).
type Panel<'a> = (&'a str, fn(&FrontsStat) -> (f64, f64));

/// The colours of the lines, in order (repeating past the fourth).
const COLOURS: [RGBColor; 4] = [BLUE, RED, GREEN, ORANGE];

/// Draws one metric's panel into `area`.
fn fronts_panel(area: &Root, lines: &[FrontsLine], (caption, metric): Panel, path: &Path) -> Result<()> {
    // The angle axis is ticked at the sweep's own angles.
    let mut angles: Vec<f64> = lines.iter().flat_map(|l| l.points.iter().map(|p| p.angle)).collect();
    angles.sort_by(f64::total_cmp);
    angles.dedup();
    let x = Ticked { lo: -8.0, hi: 188.0, ticks: angles };
    let mut chart = ChartBuilder::on(area)
        .caption(caption, (FONT, 16))
        .margin(12)
        .x_label_area_size(36)
        .y_label_area_size(44)
        .build_cartesian_2d(x, 0.0..1.05)
        .map_err(|e| plot_err(path, e))?;
    chart
        .configure_mesh()
        .x_desc("angle between the fronts (degrees)")
        .x_label_formatter(&|x| format!("{x:.0}"))
        .y_desc(caption)
        .label_style((FONT, 12))
        .draw()
        .map_err(|e| plot_err(path, e))?;
    for (k, line) in lines.iter().enumerate() {
        let colour = COLOURS[k % COLOURS.len()];
        // Lines of several analyses at one angle are set apart a little so their error bars do not hide each other.
        let dx = (k as f64 - (lines.len() as f64 - 1.0) / 2.0) * 1.5;
        let pts: Vec<(f64, (f64, f64))> = line.points.iter().map(|p| (p.angle + dx, metric(p))).collect();
        chart
            .draw_series(LineSeries::new(pts.iter().map(|(x, m)| (*x, m.0)), colour.stroke_width(2)))
            .map_err(|e| plot_err(path, e))?
            .label(line.label.clone())
            .legend(mark(colour));
        chart
            .draw_series(
                pts.iter().map(|(x, m)| ErrorBar::new_vertical(*x, m.0 - m.1, m.0, m.0 + m.1, colour.filled(), 6)),
            )
            .map_err(|e| plot_err(path, e))?;
    }
    legend(&mut chart, SeriesLabelPosition::LowerLeft, path)
}

/// The fronts sweep figure: three panels (DSR, CAIP, DRUR at the end of the
/// runs) against the angle between the fronts, one line per analysis (mean
/// with one standard deviation over `seeds` seeds).
pub fn plot_fronts_sweep(lines: &[FrontsLine], seeds: usize, path: &Path, size: (u32, u32)) -> Result<()> {
    let panels: [Panel; 3] = [("DSR", |p| p.dsr), ("CAIP", |p| p.caip), ("DRUR (last step)", |p| p.drur)];
    draw_png(path, size, |root| {
        let title = format!(
            "Two threat fronts: defense metrics against the angle between them (mean +- std over {seeds} seed{})",
            if seeds == 1 { "" } else { "s" }
        );
        let root = root.titled(&title, (FONT, 18)).map_err(|e| plot_err(path, e))?;
        for (area, panel) in root.split_evenly((1, 3)).iter().zip(panels) {
            fronts_panel(area, lines, panel, path)?;
        }
        Ok(())
    })
}
