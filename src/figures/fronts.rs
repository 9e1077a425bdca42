//! The two-fronts snapshot panel of `skinswarm figures` (issue 13, not a
//! figure of the paper): `two_fronts.toml` run once with
//! `response.analysis = "single"` and once with `"clustered"`, its frames at
//! the scenario's snapshot steps in two rows (single above, clustered below),
//! each frame titled with the analysis and its step. Each analysis runs once:
//! its states at those steps are kept, every frame of both rows gets one
//! camera ([`shared_camera`]) fitting the box of all of them (as
//! [`super::panel_bounds`] finds it for the other panels) clear of both rows'
//! overlays, so positions and scale bars compare across rows and columns, and
//! each state is set back into its engine ([`Engine::restore`]) and drawn by
//! the backend's renderer. The panel is composed in memory; no run directory
//! is written.

use std::path::Path;

use crate::error::{Error, Result};
use crate::interrupt::Interrupt;
use crate::params::Analysis;
use crate::render::overlay::layout;
use crate::render::{Bounds, Camera, Frame, Inset};
use crate::run::{BackendChoice, Engine};
use crate::scenario::Scenario;
use crate::state::{Agents, Leaders};

/// The figure's number in `index.md` (after the paper's 2-9).
pub(super) const NUMBER: u32 = 10;
/// The panel's file name.
pub(super) const FILE: &str = "fig10_two_fronts.png";
/// The scenario file it runs.
const SCENARIO: &str = "two_fronts.toml";
/// The steps drawn when the scenario lists no `output.snapshots` (the shipped file's list).
const DEFAULT_STEPS: [u32; 4] = [0, 120, 150, 180];
/// The rows: each analysis and the name its frames' titles give it.
const ROWS: [(Analysis, &str); 2] = [(Analysis::Single, "single"), (Analysis::Clustered, "clustered")];
/// Pixels between the panel's frames, across and down (as the other panels).
const GAP: u32 = 6;

/// The panel's steps: the scenario's snapshot steps, else [`DEFAULT_STEPS`]
/// within its run (step 0 at least).
fn panel_steps(sc: &Scenario) -> Vec<u32> {
    let mut steps = if sc.output.snapshots.is_empty() {
        DEFAULT_STEPS.iter().copied().filter(|&s| s <= sc.steps).collect()
    } else {
        sc.output.snapshots.clone()
    };
    steps.sort_unstable();
    steps.dedup();
    if steps.is_empty() {
        steps.push(0);
    }
    steps
}

/// `sc` with `analysis`, running up to the panel's last step, named for the
/// frames' titles (`two_fronts (clustered analysis)  step 150`).
fn row_scenario(sc: &Scenario, (analysis, name): (Analysis, &str), last: u32) -> Scenario {
    let mut s = sc.clone();
    s.response.analysis = analysis;
    s.steps = last;
    s.name = format!("{} ({name} analysis)", sc.name);
    s
}

/// The one camera of every frame of the panel: it fits `b` clear of the
/// overlay of every row (the largest inset of their layouts, whose legends
/// and titles differ), so that both rows map the world alike.
pub fn shared_camera(rows: &[Scenario], b: &Bounds, (width, height): (u32, u32)) -> Camera {
    let inset = rows
        .iter()
        .map(|s| layout(s, width, height).inset)
        .reduce(|a, i| Inset {
            left: a.left.max(i.left),
            top: a.top.max(i.top),
            right: a.right.max(i.right),
            bottom: a.bottom.max(i.bottom),
        })
        .expect("at least one row");
    Camera::for_frame(&rows[0], b, &inset, width, height)
}

/// The engine's current state drawn by its backend's renderer seen by `cam`, with the overlay of `sc`.
fn draw(engine: &mut Engine, sc: &Scenario, cam: &Camera) -> Result<Frame> {
    let (step, leaders) = (engine.step_index(), engine.leaders()?);
    let mut frame = match engine {
        Engine::Cpu(s) => crate::render::cpu::render_cpu(sc, &s.agents, &leaders, cam),
        Engine::Gpu(s) => s.render(cam)?,
        Engine::Cpu3(_) | Engine::Gpu3(_) => {
            unreachable!("the fronts figure is planar: leaders() refused a 3-D engine")
        }
    };
    crate::render::overlay(&mut frame, step, sc, cam);
    Ok(frame)
}

/// One row's states at the panel's steps: (step, agents, leaders).
type States = Vec<(u32, Agents, Leaders)>;

/// Runs `engine` (of `sc`, at its initial state) up to the panel's last step,
/// keeping its states at `steps` (a readback at each on the GPU); `None`: interrupted.
fn capture(sc: &Scenario, engine: &mut Engine, steps: &[u32], interrupt: Option<&Interrupt>) -> Result<Option<States>> {
    let mut states = Vec::with_capacity(steps.len());
    let done =
        super::at_steps(sc, engine, steps, interrupt, |step, a, leaders| states.push((step, a.clone(), *leaders)))?;
    Ok(done.then_some(states))
}

/// The frames of `states`, each set into `engine` and drawn by its backend's renderer seen by `cam`.
fn row_frames(engine: &mut Engine, sc: &Scenario, states: States, cam: &Camera) -> Result<Vec<Frame>> {
    let mut frames = Vec::with_capacity(states.len());
    for (step, agents, leaders) in states {
        engine.restore(agents, leaders, step)?;
        frames.push(draw(engine, sc, cam)?);
    }
    Ok(frames)
}

/// Composes `rows` of equally sized frames into one image, `GAP` pixels apart, on white.
pub fn compose_rows(rows: &[Vec<Frame>]) -> image::RgbaImage {
    let (w, h) = rows.first().and_then(|r| r.first()).map_or((0, 0), |f| (f.width, f.height));
    let cols = rows.iter().map(Vec::len).max().unwrap_or(0) as u32;
    let (cw, ch) = ((cols * (w + GAP)).saturating_sub(GAP), (rows.len() as u32 * (h + GAP)).saturating_sub(GAP));
    let mut canvas = image::RgbaImage::from_pixel(cw, ch, image::Rgba([255, 255, 255, 255]));
    for (r, row) in rows.iter().enumerate() {
        for (c, f) in row.iter().enumerate() {
            let img =
                image::RgbaImage::from_raw(f.width, f.height, f.rgba.clone()).expect("frame buffer matches its size");
            let (x, y) = (c as u32 * (w + GAP), r as u32 * (h + GAP));
            image::imageops::overlay(&mut canvas, &img, x as i64, y as i64);
        }
    }
    canvas
}

/// Writes `img` as PNG at `out`, atomically.
pub(super) fn write_png(img: &image::RgbaImage, out: &Path) -> Result<()> {
    let mut bytes = Vec::new();
    img.write_to(&mut std::io::Cursor::new(&mut bytes), image::ImageFormat::Png).map_err(|e| Error::Io {
        path: out.to_path_buf(),
        action: "encoding PNG",
        source: std::io::Error::other(e),
    })?;
    crate::output::write_atomic(out, &bytes)
}

/// Makes the two-fronts panel into `out` (its `index.md` section into
/// `sections`, its file into `done`); skipped when the inputs' directory has no
/// `two_fronts.toml`. Returns false when interrupted.
pub(super) fn two_fronts_figure(
    src: &super::Inputs,
    out: &Path,
    (backend, size): (BackendChoice, (u32, u32)),
    interrupt: Option<&Interrupt>,
    sections: &mut std::collections::BTreeMap<u32, String>,
    done: &mut Vec<String>,
) -> Result<bool> {
    let Some((sc, _)) = super::optional_source(src, SCENARIO)? else { return Ok(true) };
    let steps = panel_steps(&sc);
    let last = *steps.last().expect("at least one step");
    let scs: Vec<Scenario> = ROWS.iter().map(|&row| row_scenario(&sc, row, last)).collect();
    // One run per analysis; its states at the steps give the shared box, then
    // each is set back into its engine and drawn.
    let mut runs = Vec::with_capacity(scs.len());
    let mut camera = Bounds::EMPTY;
    for s in &scs {
        let (mut engine, _) = Engine::new(s, backend)?;
        let Some(states) = capture(s, &mut engine, &steps, interrupt)? else { return Ok(false) };
        for (_, agents, leaders) in &states {
            camera = camera.union(Bounds::of_frame(s, leaders, &agents.pos));
        }
        runs.push((engine, states));
    }
    let cam = shared_camera(&scs, &camera, size);
    let mut rows = Vec::with_capacity(scs.len());
    for (s, (mut engine, states)) in scs.iter().zip(runs) {
        rows.push(row_frames(&mut engine, s, states, &cam)?);
    }
    write_png(&compose_rows(&rows), &out.join(FILE))?;
    done.push(FILE.to_string());
    let list: Vec<String> = steps.iter().map(u32::to_string).collect();
    sections.insert(
        NUMBER,
        format!(
            "## Figure {NUMBER}: `{}` with the single and the clustered analysis at steps {}\n\n\
             Not a figure of the paper (issue 13): the two threat swarms of `{SCENARIO}`. \
             Top row: the paper's single-direction threat analysis (`response.analysis = \"single\"`); \
             bottom row: the clustered analysis (`\"clustered\"`). Threat groups in shades of blue, \
             barrier clusters in their own outline shades; one camera for every frame.\n\n\
             ![figure {NUMBER}]({FILE})\n\n",
            sc.name,
            list.join(", "),
        ),
    );
    Ok(true)
}

#[cfg(test)]
mod tests {
    use glam::Vec2;

    use super::*;

    fn rows() -> Vec<Scenario> {
        let sc = crate::shipped::scenario(SCENARIO, &[]).expect("the built-in two_fronts");
        ROWS.iter().map(|&r| row_scenario(&sc, r, 180)).collect()
    }

    #[test]
    fn the_rows_are_the_two_analyses_titled_by_name_up_to_the_last_step() {
        let r = rows();
        assert_eq!(r.iter().map(|s| s.response.analysis).collect::<Vec<_>>(), [Analysis::Single, Analysis::Clustered]);
        assert_eq!(r[1].name, "two_fronts (clustered analysis)");
        assert!(r.iter().all(|s| s.steps == 180));
        // The shipped file lists the panel's steps.
        assert_eq!(panel_steps(&crate::shipped::scenario(SCENARIO, &[]).unwrap()), DEFAULT_STEPS);
    }

    #[test]
    fn the_shared_camera_keeps_the_box_clear_of_both_rows_overlays() {
        let r = rows();
        let b = Bounds { lo: Vec2::new(-60.0, -60.0), hi: Vec2::new(310.0, 310.0) };
        // 330 px wide: the clustered row's longer title pushes its scale bar to a
        // second row (a deeper inset than the single row's), so the rows' own cameras differ.
        for (w, h) in [(160u32, 120u32), (330, 300), (560, 420)] {
            let cam = shared_camera(&r, &b, (w, h));
            let (lo, hi) = (cam.to_px(b.lo), cam.to_px(b.hi));
            for s in &r {
                let i = layout(s, w, h).inset;
                // 1e-3 px: rounding of the fitted centre and scale.
                assert!(lo.x >= i.left - 1e-3 && hi.y >= i.top - 1e-3, "{w}x{h} {}: {lo} {hi} {i:?}", s.name);
                assert!(hi.x <= w as f32 - i.right + 1e-3 && lo.y <= h as f32 - i.bottom + 1e-3, "{w}x{h} {}", s.name);
            }
        }
        let insets: Vec<Inset> = r.iter().map(|s| layout(s, 330, 300).inset).collect();
        assert!(insets[1].top > insets[0].top, "the rows' insets differ at 330 px: {insets:?}");
    }

    #[test]
    fn rows_of_frames_compose_with_gaps_on_white() {
        let frame = |v: u8| Frame { width: 10, height: 8, rgba: [v, v, v, 255].repeat(80) };
        let img = compose_rows(&[vec![frame(0), frame(50), frame(100)], vec![frame(150), frame(200), frame(250)]]);
        assert_eq!((img.width(), img.height()), (3 * (10 + GAP) - GAP, 2 * (8 + GAP) - GAP));
        for (r, c, v) in [(0, 0, 0u8), (0, 2, 100), (1, 0, 150), (1, 2, 250)] {
            let (x, y) = (c * (10 + GAP) + 9, r * (8 + GAP) + 7);
            assert_eq!(img.get_pixel(x, y).0, [v, v, v, 255], "row {r} column {c}");
        }
        assert_eq!(img.get_pixel(10, 0).0, [255; 4], "the gap is white");
    }
}
