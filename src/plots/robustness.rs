//! Figure 3 of the paper: the robustness sweep's LQI and CT against the
//! shift of the safety radii and the F_scale factor, from plain points.

use std::path::Path;

use plotters::prelude::*;

use super::{draw_png, legend, mark, plot_err, value_range, Axis, Root, BLUE, FONT, RED};
use crate::error::Result;

/// One point of the robustness sweep, as figure 3 draws it.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct RobustnessPoint {
    /// Shift of every safety radius d_k.
    pub delta_d: f64,
    /// Factor of F_scale.
    pub f_scale_factor: f64,
    /// LQI mean and standard deviation.
    pub lqi: (f64, f64),
    /// CT mean and standard deviation over the runs that converged (None if none did).
    pub ct: Option<(f64, f64)>,
}

/// One panel of figure 3: its points (x, point), x axis name and caption.
type RobustnessPanel<'a> = (Vec<(f64, &'a RobustnessPoint)>, &'static str, String);

/// Draws one panel of figure 3 into `area`; CT on the right axis up to `ct_max`.
fn robustness_panel(area: &Root, (data, xname, caption): RobustnessPanel, ct_max: f64, path: &Path) -> Result<()> {
    let (lo, hi) = value_range(data.iter().map(|d| d.0), Axis::Real);
    let mut chart = ChartBuilder::on(area)
        .caption(caption, (FONT, 16))
        .margin(12)
        .x_label_area_size(36)
        .y_label_area_size(48)
        .right_y_label_area_size(48)
        .build_cartesian_2d(lo..hi, 0.0..1.05)
        .map_err(|e| plot_err(path, e))?
        .set_secondary_coord(lo..hi, 0.0..ct_max);
    chart.configure_mesh().x_desc(xname).y_desc("LQI").label_style((FONT, 12)).draw().map_err(|e| plot_err(path, e))?;
    chart
        .configure_secondary_axes()
        .y_desc("CT (steps)")
        .y_label_formatter(&|y| format!("{y:.0}"))
        .label_style((FONT, 12))
        .draw()
        .map_err(|e| plot_err(path, e))?;
    chart
        .draw_series(LineSeries::new(data.iter().map(|(x, p)| (*x, p.lqi.0)), BLUE.stroke_width(2)))
        .map_err(|e| plot_err(path, e))?
        .label("LQI (mean +- std)")
        .legend(mark(BLUE));
    chart
        .draw_series(
            data.iter().map(|(x, p)| {
                ErrorBar::new_vertical(*x, p.lqi.0 - p.lqi.1, p.lqi.0, p.lqi.0 + p.lqi.1, BLUE.filled(), 8)
            }),
        )
        .map_err(|e| plot_err(path, e))?;
    let ct: Vec<(f64, f64, f64)> = data.iter().filter_map(|(x, p)| p.ct.map(|c| (*x, c.0, c.1))).collect();
    chart
        .draw_secondary_series(LineSeries::new(ct.iter().map(|c| (c.0, c.1)), RED.stroke_width(2)))
        .map_err(|e| plot_err(path, e))?
        .label("CT (mean +- std, converged runs)")
        .legend(mark(RED));
    chart
        .draw_secondary_series(
            ct.iter().map(|c| ErrorBar::new_vertical(c.0, c.1 - c.2, c.1, c.1 + c.2, RED.filled(), 8)),
        )
        .map_err(|e| plot_err(path, e))?;
    legend(&mut chart, SeriesLabelPosition::LowerRight, path)
}

/// Figure 3: LQI (left axis, mean with one standard deviation) and CT (right
/// axis, mean over the converged runs) against the shift of d_k at F_scale x 1
/// (left panel) and against the F_scale factor at delta_d = 0 (right panel).
pub fn plot_robustness(points: &[RobustnessPoint], path: &Path, size: (u32, u32)) -> Result<()> {
    let near = |xs: Vec<f64>, target: f64| {
        xs.into_iter().fold(f64::NAN, |b, x| if b.is_nan() || (x - target).abs() < (b - target).abs() { x } else { b })
    };
    let base_f = near(points.iter().map(|p| p.f_scale_factor).collect(), 1.0);
    let base_d = near(points.iter().map(|p| p.delta_d).collect(), 0.0);
    let row: Vec<_> = points.iter().filter(|p| p.f_scale_factor == base_f).map(|p| (p.delta_d, p)).collect();
    let col: Vec<_> = points.iter().filter(|p| p.delta_d == base_d).map(|p| (p.f_scale_factor, p)).collect();
    let ct_max = points.iter().filter_map(|p| p.ct.map(|c| c.0 + c.1)).fold(1.0f64, f64::max) * 1.15;
    draw_png(path, size, |root| {
        let root = root.titled("Robustness of layering (figure 3)", (FONT, 22)).map_err(|e| plot_err(path, e))?;
        let areas = root.split_evenly((1, 2));
        let panels = [
            (row, "shift of every d_k (delta_d)", format!("(a) d_k + delta_d, F_scale x {base_f}")),
            (col, "F_scale factor", format!("(b) F_scale x factor, delta_d = {base_d}")),
        ];
        for (area, p) in areas.iter().zip(panels) {
            robustness_panel(area, p, ct_max, path)?;
        }
        Ok(())
    })
}
