//! Plots as PNG (plotters' bitmap backend, with the embedded font registered
//! once, so no system fonts are needed): the paper's figures 6 (DSR, CAIP,
//! DRUR, TDT), 7 (N_p, kappa_p, sigma_repel, barrier units) and 8 (Psi,
//! Psi_radial, Psi_angular with rho_perception on a second axis), the
//! robustness sweep of figure 3 and a fit's convergence. Plots take plain data
//! (metric rows, numbers and labels) and depend on nothing above the metrics:
//! the sweep, the fit and the run pass their data in. Figures 6 and 7 are
//! data ([`PanelFigure`]) drawn by one function; counts get integer ticks,
//! fractions the range 0 to 1, and a constant series a band around it.

use std::path::{Path, PathBuf};
use std::sync::Once;

use plotters::prelude::*;

use plotters::coord::ranged1d::{DefaultFormatting, KeyPointHint, Ranged};

use crate::error::{Error, Result};
use crate::metrics::StepMetrics;
use crate::params::TdtReading;

mod fit;
mod fronts_sweep;
mod robustness;
pub use fit::plot_convergence;
pub use fronts_sweep::{plot_fronts_sweep, FrontsLine, FrontsStat};
pub use robustness::{plot_robustness, RobustnessPoint};

/// Font family name the plots use.
pub(crate) const FONT: &str = "sans-serif";

pub(crate) fn register_font() {
    static ONCE: Once = Once::new();
    ONCE.call_once(|| {
        plotters::style::register_font(FONT, FontStyle::Normal, epaint_default_fonts::UBUNTU_LIGHT)
            .map_err(|_| ())
            .expect("the embedded font registers");
    });
}

pub(crate) fn plot_err(path: &Path, e: impl std::fmt::Display) -> Error {
    Error::Io { path: path.to_path_buf(), action: "drawing a plot", source: std::io::Error::other(e.to_string()) }
}

/// How a panel's value axis is ranged and ticked.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Axis {
    /// A fraction: the range 0 to 1 (widened if the data leave it).
    Fraction,
    /// A count: from 0 (or below, if the data go there), integer ticks only.
    Count,
    /// Any real value: the data's range, padded; a constant gets a band around it.
    Real,
}

/// One series of a panel: its name and values (one per step).
#[derive(Clone, Debug, PartialEq)]
pub struct Series {
    /// Legend label.
    pub name: String,
    /// Values, one per entry of the figure's steps.
    pub values: Vec<f64>,
}

/// One panel: its caption, axis kind and series.
#[derive(Clone, Debug, PartialEq)]
pub struct Panel {
    /// Caption above the panel.
    pub title: String,
    /// How the value axis is ranged and ticked.
    pub axis: Axis,
    /// The series drawn (coloured blue, red, green, orange in turn, starting at the panel's index).
    pub series: Vec<Series>,
}

/// A figure of time-series panels in a grid.
#[derive(Clone, Debug, PartialEq)]
pub struct PanelFigure {
    /// Title above the grid.
    pub title: String,
    /// Columns of the grid.
    pub cols: usize,
    /// The step of each value (the x axis, ticked at integers).
    pub steps: Vec<f64>,
    /// The panels, row by row.
    pub panels: Vec<Panel>,
}

/// The step between ticks: 1, 2 or 5 times a power of ten, at least
/// `(hi - lo) / max_ticks` (and at least 1 when `integer`).
pub fn tick_step(lo: f64, hi: f64, max_ticks: usize, integer: bool) -> f64 {
    let raw = ((hi - lo) / max_ticks.max(1) as f64).max(1e-12);
    let p = 10f64.powf(raw.log10().floor());
    let step = [1.0, 2.0, 5.0, 10.0].into_iter().map(|m| m * p).find(|&s| s >= raw * (1.0 - 1e-9)).unwrap_or(10.0 * p);
    if integer {
        step.max(1.0).round()
    } else {
        step
    }
}

/// The ticks of an axis over `lo..=hi`: the multiples of [`tick_step`] in the range.
pub fn ticks(lo: f64, hi: f64, max_ticks: usize, integer: bool) -> Vec<f64> {
    let step = tick_step(lo, hi, max_ticks, integer);
    let first = (lo / step - 1e-9).ceil() as i64;
    let last = (hi / step + 1e-9).floor() as i64;
    (first..=last).map(|k| k as f64 * step).collect()
}

/// Digits after the point that label ticks `step` apart without repeating a label.
fn decimals(step: f64) -> usize {
    (-step.log10().floor()).max(0.0) as usize
}

/// The value range of a panel with `axis` holding `values`; never of zero height.
pub fn value_range(values: impl Iterator<Item = f64>, axis: Axis) -> (f64, f64) {
    let (mut lo, mut hi) =
        values.filter(|v| v.is_finite()).fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), v| (a.min(v), b.max(v)));
    if !lo.is_finite() {
        (lo, hi) = (0.0, 0.0);
    }
    match axis {
        Axis::Fraction => (lo.min(0.0) - 0.03, hi.max(1.0) + 0.03),
        Axis::Count => {
            let (lo, hi) = (lo.min(0.0).floor(), hi.ceil().max(lo.min(0.0).floor() + 1.0));
            (lo, hi + 0.05 * (hi - lo))
        }
        Axis::Real if hi - lo <= 1e-9 * hi.abs().max(1.0) => {
            let pad = (0.1 * hi.abs()).max(0.1);
            (lo - pad, hi + pad)
        }
        Axis::Real => {
            let pad = 0.08 * (hi - lo);
            (lo - pad, hi + pad)
        }
    }
}

/// A linear axis over `lo..hi` ticked at exactly `ticks` (plotters' own
/// choice may put ticks at fractions of a count).
#[derive(Clone, Debug)]
pub(crate) struct Ticked {
    lo: f64,
    hi: f64,
    ticks: Vec<f64>,
}

impl Ticked {
    /// The axis over `lo..hi` with at most about `max_ticks` ticks, integers only when `integer`.
    pub(crate) fn new(lo: f64, hi: f64, max_ticks: usize, integer: bool) -> Self {
        Ticked { lo, hi, ticks: ticks(lo, hi, max_ticks, integer) }
    }
}

impl Ranged for Ticked {
    type FormatOption = DefaultFormatting;
    type ValueType = f64;

    fn map(&self, v: &f64, limit: (i32, i32)) -> i32 {
        let t = (v - self.lo) / (self.hi - self.lo);
        limit.0 + (t * (limit.1 - limit.0) as f64).round() as i32
    }

    fn key_points<H: KeyPointHint>(&self, hint: H) -> Vec<f64> {
        if hint.weight().allow_light_points() {
            Vec::new()
        } else {
            self.ticks.clone()
        }
    }

    fn range(&self) -> std::ops::Range<f64> {
        self.lo..self.hi
    }
}

pub(crate) const RED: RGBColor = RGBColor(200, 30, 30);
pub(crate) const BLUE: RGBColor = RGBColor(30, 70, 200);
pub(crate) const GREEN: RGBColor = RGBColor(20, 140, 60);
pub(crate) const ORANGE: RGBColor = RGBColor(230, 120, 0);
/// Colours of a panel's series, in order.
const COLORS: [RGBColor; 4] = [BLUE, RED, GREEN, ORANGE];

pub(crate) type Root<'a> = DrawingArea<BitMapBackend<'a>, plotters::coord::Shift>;

/// Draws into a PNG at `path` of `size` through `draw`, via a temporary file renamed into place.
pub(crate) fn draw_png(path: &Path, size: (u32, u32), draw: impl FnOnce(&Root) -> Result<()>) -> Result<()> {
    register_font();
    let tmp = path.with_extension("partial.png");
    {
        let root = BitMapBackend::new(&tmp, size).into_drawing_area();
        root.fill(&WHITE).map_err(|e| plot_err(path, e))?;
        draw(&root)?;
        root.present().map_err(|e| plot_err(path, e))?;
    }
    std::fs::rename(&tmp, path).map_err(|e| Error::io(path, "renaming into place", e))
}

/// Draws the legend box of `chart`'s labelled series at `pos`.
pub(crate) fn legend<'a, 'b: 'a, CT: plotters::coord::CoordTranslate>(
    chart: &mut ChartContext<'a, BitMapBackend<'b>, CT>,
    pos: SeriesLabelPosition,
    path: &Path,
) -> Result<()> {
    chart
        .configure_series_labels()
        .position(pos)
        .label_font((FONT, 12))
        .background_style(WHITE.mix(0.8))
        .border_style(BLACK)
        .draw()
        .map_err(|e| plot_err(path, e))
}

/// A line's legend mark in `color`.
pub(crate) fn mark(color: RGBColor) -> impl Fn((i32, i32)) -> PathElement<(i32, i32)> {
    move |(x, y)| PathElement::new(vec![(x, y), (x + 16, y)], color.stroke_width(2))
}

/// Draws panel `index` of `fig` into `area`.
fn draw_panel(area: &Root, fig: &PanelFigure, index: usize, path: &Path) -> Result<()> {
    let panel = &fig.panels[index];
    let x_max = fig.steps.last().copied().unwrap_or(1.0).max(1.0);
    let (lo, hi) = value_range(panel.series.iter().flat_map(|s| s.values.iter().copied()), panel.axis);
    let integer = panel.axis == Axis::Count;
    let y_dec = decimals(tick_step(lo, hi, 6, integer));
    let mut chart = ChartBuilder::on(area)
        .caption(&panel.title, (FONT, 16))
        .margin(8)
        .x_label_area_size(28)
        .y_label_area_size(48)
        .build_cartesian_2d(Ticked::new(0.0, x_max, 6, true), Ticked::new(lo, hi, 6, integer))
        .map_err(|e| plot_err(path, e))?;
    chart
        .configure_mesh()
        .x_desc("step")
        .x_label_formatter(&|x| format!("{x:.0}"))
        .y_label_formatter(&|y| format!("{y:.y_dec$}"))
        .label_style((FONT, 12))
        .bold_line_style(RGBColor(225, 225, 225))
        .draw()
        .map_err(|e| plot_err(path, e))?;
    for (k, s) in panel.series.iter().enumerate() {
        let color = COLORS[(index + k) % COLORS.len()];
        chart
            .draw_series(LineSeries::new(
                fig.steps.iter().copied().zip(s.values.iter().copied()),
                color.stroke_width(2),
            ))
            .map_err(|e| plot_err(path, e))?
            .label(&s.name)
            .legend(mark(color));
    }
    // A panel of one series is named by its caption; a legend would only hide data.
    if panel.series.len() > 1 {
        legend(&mut chart, SeriesLabelPosition::UpperLeft, path)?;
    }
    Ok(())
}

/// Draws `fig` into a PNG at `path` of `size`.
pub fn plot_panels(fig: &PanelFigure, path: &Path, size: (u32, u32)) -> Result<()> {
    draw_png(path, size, |root| {
        let root = root.titled(&fig.title, (FONT, 22)).map_err(|e| plot_err(path, e))?;
        let rows = fig.panels.len().div_ceil(fig.cols.max(1));
        for (index, area) in root.split_evenly((rows, fig.cols.max(1))).iter().take(fig.panels.len()).enumerate() {
            draw_panel(area, fig, index, path)?;
        }
        Ok(())
    })
}

fn col(rows: &[StepMetrics], f: impl Fn(&StepMetrics) -> f64) -> Vec<f64> {
    rows.iter().map(f).collect()
}

/// A panel of one series.
fn one(title: &str, name: &str, axis: Axis, values: Vec<f64>) -> Panel {
    Panel { title: title.into(), axis, series: vec![Series { name: name.into(), values }] }
}

/// The TDT panel's caption and axis for `reading` (the count readings are counts).
pub fn tdt_panel(reading: TdtReading) -> (&'static str, Axis) {
    match reading {
        TdtReading::GroupCount => ("TDT: group heading turns > pi/6 (tdt_reading = group_count)", Axis::Count),
        TdtReading::AgentMeanCount => ("TDT: mean per-agent turns > pi/6 (tdt_reading = agent_mean_count)", Axis::Real),
        TdtReading::GroupInterval => ("TDT: mean steps between group turns (tdt_reading = group_interval)", Axis::Real),
    }
}

/// Figure 6: DSR, CAIP, DRUR and TDT (read as `tdt_reading`) over time.
pub fn defense_figure(rows: &[StepMetrics], tdt_reading: TdtReading) -> PanelFigure {
    let (tdt_title, tdt_axis) = tdt_panel(tdt_reading);
    PanelFigure {
        title: "Defense effectiveness (figure 6)".into(),
        cols: 2,
        steps: col(rows, |m| m.step as f64),
        panels: vec![
            one("DSR (defense success rate)", "DSR", Axis::Fraction, col(rows, |m| m.dsr as f64)),
            one("CAIP (core area intrusion probability)", "CAIP", Axis::Fraction, col(rows, |m| m.caip as f64)),
            one("DRUR (defense resource utilization)", "DRUR", Axis::Fraction, col(rows, |m| m.drur as f64)),
            one(tdt_title, "TDT", tdt_axis, col(rows, |m| m.tdt as f64)),
        ],
    }
}

/// Figure 7: N_p, kappa_p, sigma_repel and the number of barrier units over time.
pub fn analysis_figure(rows: &[StepMetrics]) -> PanelFigure {
    PanelFigure {
        title: "Online threat analysis (figure 7)".into(),
        cols: 2,
        steps: col(rows, |m| m.step as f64),
        panels: vec![
            one("N_p (perceived threats)", "N_p", Axis::Count, col(rows, |m| m.n_perceived as f64)),
            one("kappa_p (threat concentration)", "kappa_p", Axis::Real, col(rows, |m| m.kappa as f64)),
            one("sigma_repel (repulsion gain)", "sigma_repel", Axis::Real, col(rows, |m| m.sigma_repel as f64)),
            one("barrier units", "barrier units", Axis::Count, col(rows, |m| m.n_barrier as f64)),
        ],
    }
}

/// Figure 6 as a PNG ([`defense_figure`]).
pub fn plot_defense(rows: &[StepMetrics], tdt_reading: TdtReading, path: &Path, size: (u32, u32)) -> Result<()> {
    plot_panels(&defense_figure(rows, tdt_reading), path, size)
}

/// Figure 7 as a PNG ([`analysis_figure`]).
pub fn plot_analysis(rows: &[StepMetrics], path: &Path, size: (u32, u32)) -> Result<()> {
    plot_panels(&analysis_figure(rows), path, size)
}

/// Figure 8: Psi, Psi_radial and Psi_angular, with rho_perception on a second axis.
pub fn plot_symmetry(rows: &[StepMetrics], path: &Path, size: (u32, u32)) -> Result<()> {
    plot_symmetry_titled(rows, "Symmetry indices and perception (figure 8)", path, size)
}

/// The caption of the 3-D symmetry plot ([`plot_symmetry_3d`]).
pub const SYMMETRY_3D_TITLE: &str = "Symmetry indices in 3-D (Psi_angular: EQSP counts' dispersion)";

/// The 3-D run's symmetry indices: Psi, Psi_radial and Psi_angular (in 3-D
/// Fisher's index of dispersion of the counts in equal-area regions of the
/// sphere, see docs/model.md), with rho_perception on a second axis, as
/// figure 8.
pub fn plot_symmetry_3d(rows: &[StepMetrics], path: &Path, size: (u32, u32)) -> Result<()> {
    plot_symmetry_titled(rows, SYMMETRY_3D_TITLE, path, size)
}

/// The symmetry plot captioned `title`.
fn plot_symmetry_titled(rows: &[StepMetrics], title: &str, path: &Path, size: (u32, u32)) -> Result<()> {
    let steps = col(rows, |m| m.step as f64);
    let x_max = steps.last().copied().unwrap_or(1.0).max(1.0);
    draw_png(path, size, |root| {
        let x = || Ticked::new(0.0, x_max, 8, true);
        let mut chart = ChartBuilder::on(root)
            .caption(title, (FONT, 20))
            .margin(12)
            .x_label_area_size(32)
            .y_label_area_size(48)
            .right_y_label_area_size(48)
            .build_cartesian_2d(x(), 0.0..1.05)
            .map_err(|e| plot_err(path, e))?
            .set_secondary_coord(x(), 0.0..1.05);
        chart
            .configure_mesh()
            .x_desc("step")
            .x_label_formatter(&|x| format!("{x:.0}"))
            .y_desc("symmetry index")
            .label_style((FONT, 12))
            .bold_line_style(RGBColor(225, 225, 225))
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
                .legend(mark(color));
        }
        chart
            .draw_secondary_series(LineSeries::new(
                steps.iter().copied().zip(col(rows, |m| m.rho_perception as f64)),
                GREEN.stroke_width(2),
            ))
            .map_err(|e| plot_err(path, e))?
            .label("rho_perception (right axis)")
            .legend(mark(GREEN));
        legend(&mut chart, SeriesLabelPosition::LowerLeft, path)
    })
}

/// Writes the three plots of a run into `dir` (TDT read as `tdt_reading`); returns their paths.
pub fn write_all(rows: &[StepMetrics], tdt_reading: TdtReading, dir: &Path, size: (u32, u32)) -> Result<Vec<PathBuf>> {
    let out = vec![dir.join("fig6_defense.png"), dir.join("fig7_analysis.png"), dir.join("fig8_symmetry.png")];
    plot_defense(rows, tdt_reading, &out[0], size)?;
    plot_analysis(rows, &out[1], size)?;
    plot_symmetry(rows, &out[2], size)?;
    Ok(out)
}
