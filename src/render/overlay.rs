//! What is drawn over a rendered frame, the same for both renderers: a
//! one-pixel border, the title band (scenario name and step, with the scale
//! bar at its right), and the legend in a column at the left (naming each
//! threat group when there are several, and the clustered analysis' barrier
//! clusters). [`layout`]
//! places them and gives the inset a fitted camera must keep clear of, so no
//! agent is drawn under the legend, the title or the border.

use glam::Vec2;
use tiny_skia::PixmapMut;

use super::camera::{agent_margin_px, Camera, Inset};
use super::{agent_triangle, cpu, palette, text, Frame, BARRIER_OUTLINE_SCALE};
use crate::params::{Analysis, DefenseModel, MAX_CLUSTERS, MAX_THREAT_GROUPS};
use crate::scenario::Scenario;

/// One legend line: the swatch's colour, its label, and the outline drawn behind it, if any.
#[derive(Clone, Debug, PartialEq)]
pub struct LegendEntry {
    /// Fill colour of the swatch.
    pub color: [u8; 4],
    /// Label.
    pub label: &'static str,
    /// Colour of the barrier outline drawn behind the swatch (`None`: no outline).
    pub outline: Option<[u8; 4]>,
}

/// Legend labels of the threat groups when there are several (numbered from
/// 0 like the metrics' `core_intrusion_g` columns).
const GROUP_LABELS: [&str; MAX_THREAT_GROUPS] =
    ["threat group 0", "threat group 1", "threat group 2", "threat group 3"];
/// Legend labels of the barrier clusters (the clustered analysis).
const CLUSTER_LABELS: [&str; MAX_CLUSTERS] =
    ["barrier, cluster 1", "barrier, cluster 2", "barrier, cluster 3", "barrier, cluster 4"];

/// The legend of a frame of `sc`: the three classes; alerted agents (a
/// different hue, gold, so that they cannot be taken for the dark inner
/// class) and barrier units for the adaptive model (with the clustered
/// analysis one line per cluster it may form, in its outline); threats
/// when there are any: one line, or one per group when there are several.
pub fn legend_entries(sc: &Scenario) -> Vec<LegendEntry> {
    let e = |color, label, outline| LegendEntry { color, label, outline };
    let mut v = vec![
        e(palette::DEFENSE[0], "inner", None),
        e(palette::DEFENSE[1], "middle", None),
        e(palette::DEFENSE[2], "outer", None),
    ];
    if sc.model == DefenseModel::Adaptive {
        v.push(e(palette::ALERTED[1], "alerted (gold)", None));
        if sc.response.analysis == Analysis::Clustered {
            let n = (sc.response.max_clusters as usize).clamp(1, MAX_CLUSTERS);
            for (label, outline) in CLUSTER_LABELS.iter().zip(palette::BARRIER_CLUSTERS).take(n) {
                v.push(e(palette::DEFENSE[2], label, Some(outline)));
            }
        } else {
            v.push(e(palette::DEFENSE[2], "barrier (outlined)", Some(palette::BARRIER)));
        }
    }
    let groups = sc.threat_groups();
    if groups.len() > 1 {
        for (g, _) in groups.iter().enumerate().filter(|(_, t)| t.count > 0) {
            v.push(e(palette::THREAT_GROUPS[g], GROUP_LABELS[g], None));
        }
    } else if sc.n_threat() > 0 {
        v.push(e(palette::THREAT, "threat", None));
    }
    v
}

/// Where the overlay goes in a frame.
#[derive(Clone, Debug, PartialEq)]
pub struct Layout {
    /// Title font height (pixels).
    pub font_px: f32,
    /// Title baseline (pixels from the top).
    pub title_baseline: f32,
    /// Scale bar's row: its label's baseline (pixels from the top).
    pub scale_baseline: f32,
    /// Legend lines, top to bottom.
    pub legend: Vec<LegendEntry>,
    /// Width of the legend column (pixels).
    pub legend_px: f32,
    /// What a fitted camera keeps clear of.
    pub inset: Inset,
}

/// The longest a scale bar may be, as a fraction of the frame's width.
pub const SCALE_BAR_MAX: f32 = 0.2;
/// Colour of the frame's border.
pub const BORDER: [u8; 4] = [90, 90, 90, 255];

/// The overlay's layout for a `width` x `height` frame of `sc`.
pub fn layout(sc: &Scenario, width: u32, height: u32) -> Layout {
    let fs = (height as f32 / 32.0).clamp(11.0, 28.0);
    let lf = 0.8 * fs;
    let legend = legend_entries(sc);
    let label_w = legend.iter().map(|e| text::text_width(e.label, lf)).fold(0.0f32, f32::max);
    let legend_px = 30.0 + label_w + 6.0;
    let title_w = text::text_width(&format!("{}  step 000000", sc.name), fs);
    let bar_w = SCALE_BAR_MAX * width as f32 + 8.0 + text::text_width("0000 units", lf);
    let title_baseline = 8.0 + fs;
    // The scale bar shares the title's row when both fit, else gets its own.
    let two_rows = 10.0 + title_w + 16.0 + bar_w + 12.0 > width as f32;
    let scale_baseline = if two_rows { title_baseline + 1.3 * fs } else { title_baseline };
    let band = scale_baseline + 0.35 * fs;
    let m = agent_margin_px(sc.render.agent_size_px);
    let inset = Inset { left: legend_px + m, top: band + m, right: 1.0 + m, bottom: 1.0 + m };
    Layout { font_px: fs, title_baseline, scale_baseline, legend, legend_px, inset }
}

/// The scale bar of a frame: a round length in world units and where it is drawn.
#[derive(Clone, Debug, PartialEq)]
pub struct ScaleBar {
    /// Length in world units: 1, 2 or 5 times a power of ten.
    pub length: f32,
    /// Its label, e.g. `20 units`.
    pub label: String,
    /// First pixel column of the bar.
    pub x0: u32,
    /// One past its last pixel column (`x1 - x0` is `length * scale`, rounded).
    pub x1: u32,
    /// Pixel row of the bar.
    pub y: u32,
}

/// The largest of 1, 2 and 5 times a power of ten that is at most `max` (`max > 0`).
pub fn round_length(max: f32) -> f32 {
    let p = 10f32.powf(max.log10().floor());
    [5.0, 2.0, 1.0].into_iter().map(|m| m * p).find(|&l| l <= max * (1.0 + 1e-6)).unwrap_or(p)
}

/// The scale bar of a frame seen by `cam`, at the right end of the layout's scale row.
pub fn scale_bar(cam: &Camera, lay: &Layout) -> ScaleBar {
    let length = round_length(SCALE_BAR_MAX * cam.width as f32 / cam.scale);
    let px = (length * cam.scale).round().max(1.0) as u32;
    let x1 = cam.width.saturating_sub(12);
    let label = if length >= 1.0 {
        format!("{length:.0} units")
    } else {
        let decimals = (-length.log10().floor()) as usize;
        format!("{length:.decimals$} units")
    };
    let y = (lay.scale_baseline - 0.35 * lay.font_px).round() as u32;
    ScaleBar { length, label, x0: x1.saturating_sub(px), x1, y }
}

fn fill_rect(frame: &mut Frame, x0: u32, y0: u32, x1: u32, y1: u32, color: [u8; 4]) {
    for y in y0.min(frame.height)..y1.min(frame.height) {
        for x in x0.min(frame.width)..x1.min(frame.width) {
            let i = 4 * (y * frame.width + x) as usize;
            frame.rgba[i..i + 4].copy_from_slice(&color);
        }
    }
}

/// Draws the scale bar: a 2-pixel bar over columns `x0..x1` (rows `y-1..=y`),
/// 7-pixel end ticks, and the label to its left.
fn draw_scale_bar(frame: &mut Frame, bar: &ScaleBar, lf: f32) {
    let c = palette::TEXT;
    fill_rect(frame, bar.x0, bar.y.saturating_sub(1), bar.x1, bar.y + 1, c);
    for x in [bar.x0, bar.x1.saturating_sub(1)] {
        fill_rect(frame, x, bar.y.saturating_sub(4), x + 1, bar.y + 4, c);
    }
    let mut pm = PixmapMut::from_bytes(&mut frame.rgba, frame.width, frame.height).expect("frame size");
    let w = text::text_width(&bar.label, lf);
    text::draw_text(&mut pm, &bar.label, Vec2::new(bar.x0 as f32 - 8.0 - w, bar.y as f32 + 0.35 * lf), lf, c);
}

fn draw_legend(pm: &mut PixmapMut, lay: &Layout, height: u32) {
    let lf = lay.font_px * 0.8;
    let mut y = height as f32 - 10.0 - lf * 1.3 * (lay.legend.len() as f32 - 1.0);
    for e in &lay.legend {
        let c = Vec2::new(18.0, y - lf * 0.35);
        if let Some(outline) = e.outline {
            cpu::fill_triangle(pm, agent_triangle(c, Vec2::Y, 0.5 * lf * BARRIER_OUTLINE_SCALE), outline);
        }
        cpu::fill_triangle(pm, agent_triangle(c, Vec2::Y, 0.5 * lf), e.color);
        text::draw_text(pm, e.label, Vec2::new(30.0, y), lf, palette::TEXT);
        y += lf * 1.3;
    }
}

/// Adds the border, the step label, the scale bar of `cam` and the legend to a frame.
pub fn overlay(frame: &mut Frame, step: u32, sc: &Scenario, cam: &Camera) {
    let lay = layout(sc, frame.width, frame.height);
    {
        let mut pm = PixmapMut::from_bytes(&mut frame.rgba, frame.width, frame.height).expect("frame size");
        let title = format!("{}  step {step}", sc.name);
        text::draw_text(&mut pm, &title, Vec2::new(10.0, lay.title_baseline), lay.font_px, palette::TEXT);
        draw_legend(&mut pm, &lay, frame.height);
    }
    draw_scale_bar(frame, &scale_bar(cam, &lay), lay.font_px * 0.8);
    let (w, h) = (frame.width, frame.height);
    fill_rect(frame, 0, 0, w, 1, BORDER);
    fill_rect(frame, 0, h - 1, w, h, BORDER);
    fill_rect(frame, 0, 0, 1, h, BORDER);
    fill_rect(frame, w - 1, 0, w, h, BORDER);
}
