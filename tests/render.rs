//! Frames and plots: rendered frames of a known state have the expected
//! content; the GPU and CPU renderers agree; a figure's shared camera holds
//! every agent of every panel clear of the legend, title and border; the scale
//! bar is a round length drawn at the camera's scale; the alerted swatch is
//! unlike any class colour; count axes tick at integers and constant series
//! get a range; plots are valid PNGs of the requested size; bad frame options
//! are rejected with a clear message.

use std::path::{Path, PathBuf};

use glam::Vec2;
use skinswarm::gpu::{GpuContext, GpuSim};
use skinswarm::params::TdtReading;
use skinswarm::params::THREAT_CLASS;
use skinswarm::render::cpu::render_cpu;
use skinswarm::render::overlay::{layout, legend_entries, round_length, scale_bar, SCALE_BAR_MAX};
use skinswarm::render::{
    difference_image, frame_camera, frame_difference, palette, parse_size, Camera, Frame, FrameSchedule,
};
use skinswarm::run::simulate_cpu;
use skinswarm::state::{Agents, Leaders};
use skinswarm::Scenario;

fn scenario(name: &str) -> Scenario {
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("scenarios").join(format!("{name}.toml"));
    Scenario::load(&path, &[]).unwrap_or_else(|e| panic!("{e}"))
}

/// A small known state: one agent of each defense class on its ring, one
/// alerted, one barrier unit, two threats; no links, no rings.
fn known_state() -> (Scenario, Agents, Leaders) {
    let mut sc = scenario("barrier");
    sc.defense.counts = [1, 1, 2];
    sc.threat.count = 2;
    sc.render.links = false;
    sc.render.rings = false;
    sc.render.camera_center = Some([0.0, 0.0].into());
    sc.render.camera_width = 200.0;
    let agents = Agents {
        pos: vec![
            Vec2::new(-12.0, 0.0),
            Vec2::new(0.0, 25.0),
            Vec2::new(0.0, -35.0),
            Vec2::new(35.0, 0.0),
            Vec2::new(70.0, 20.0),
            Vec2::new(70.0, -20.0),
        ],
        vel: vec![Vec2::X; 6],
        class: vec![0, 1, 2, 2, THREAT_CLASS, THREAT_CLASS],
        alert: vec![0, 0, 1, 0, 0, 0],
        barrier: vec![0, 0, 0, 1, 0, 0],
        ..Agents::filled(6, 4)
    };
    let mut leaders = Leaders::initial(&sc);
    leaders.threat[0].q = Vec2::new(90.0, 60.0);
    (sc, agents, leaders)
}

fn pixel(f: &Frame, p: Vec2) -> [u8; 4] {
    let (x, y) = (p.x.floor() as u32, p.y.floor() as u32);
    let i = 4 * (y * f.width + x) as usize;
    [f.rgba[i], f.rgba[i + 1], f.rgba[i + 2], f.rgba[i + 3]]
}

#[test]
fn cpu_frame_has_each_class_colour_at_its_agent_and_background_elsewhere() {
    let (sc, agents, leaders) = known_state();
    let cam = frame_camera(&sc, &leaders, &agents.pos, None, 400, 300);
    let f = render_cpu(&sc, &agents, &leaders, &cam);
    // The centroid of each triangle lies inside it: its colour is the agent's.
    let centroid = |i: usize| {
        let t = skinswarm::render::agent_triangle(cam.to_px(agents.pos[i]), agents.vel[i], sc.render.agent_size_px);
        (t[0] + t[1] + t[2]) / 3.0
    };
    assert_eq!(pixel(&f, centroid(0)), palette::DEFENSE[0]);
    assert_eq!(pixel(&f, centroid(1)), palette::DEFENSE[1]);
    assert_eq!(pixel(&f, centroid(2)), palette::ALERTED[2], "alerted agents are gold");
    assert_eq!(pixel(&f, centroid(3)), palette::DEFENSE[2]);
    assert_eq!(pixel(&f, centroid(4)), palette::THREAT);
    // The barrier unit is outlined: just behind its triangle's back edge, outline colour.
    let c3 = cam.to_px(agents.pos[3]);
    assert_eq!(pixel(&f, c3 - Vec2::new(0.85 * sc.render.agent_size_px, 0.0)), palette::BARRIER);
    // Leader circles: a point on the defense leader's ring.
    let q = cam.to_px(leaders.q_d);
    assert_eq!(pixel(&f, q + Vec2::new(7.0, 0.0)), palette::DEFENSE_LEADER);
    // Background far from everything, and most of the image is background.
    assert_eq!(pixel(&f, Vec2::new(5.0, 150.0)), palette::BACKGROUND);
    let bg = f.rgba.chunks_exact(4).filter(|p| *p == palette::BACKGROUND).count();
    assert!(bg as f64 / (400.0 * 300.0) > 0.97, "background fraction {bg}");
}

/// Writes actual, expected and difference images for a failed comparison.
fn dump(name: &str, actual: &Frame, expected: &Frame) -> PathBuf {
    let dir = Path::new(env!("CARGO_TARGET_TMPDIR")).join("render-diff");
    std::fs::create_dir_all(&dir).unwrap();
    actual.write_png(&dir.join(format!("{name}_actual_gpu.png"))).unwrap();
    expected.write_png(&dir.join(format!("{name}_expected_cpu.png"))).unwrap();
    difference_image(actual, expected).write_png(&dir.join(format!("{name}_diff.png"))).unwrap();
    dir
}

#[test]
fn gpu_and_cpu_renderers_agree() {
    let ctx = match GpuContext::new() {
        Ok(c) => c,
        Err(e) => {
            assert!(std::env::var_os("CI").is_none(), "CI is set but no GPU adapter: {e}");
            eprintln!("\n*** SKIPPED: no GPU adapter ({e}) ***\n");
            return;
        }
    };
    // A mid-run state of the barrier scenario: rings, links, alerts, barrier units.
    let sc = scenario("barrier");
    let mut sim = skinswarm::cpu::CpuSim::new(&sc);
    for _ in 0..180 {
        sim.step();
    }
    let mut gpu = GpuSim::from_state(&sc, sim.agents.clone(), sim.leaders(), ctx).unwrap_or_else(|e| panic!("{e}"));
    let (w, h) = (640, 480);
    let cam = frame_camera(&sc, &sim.leaders(), &sim.agents.pos, None, w, h);
    let g = gpu.render(&cam).unwrap_or_else(|e| panic!("{e}"));
    let c = render_cpu(&sc, &sim.agents, &sim.leaders(), &cam);
    let (mean, far) = frame_difference(&g, &c);
    eprintln!("gpu vs cpu frame: mean {mean:.4}/255, far {:.4} %", far * 100.0);
    // The two rasterisers differ only along edges (coverage rules of triangles,
    // lines and circle strokes at pixel centres; lavapipe measured 0.08/255 and
    // 0.03 % of pixels): allow a mean channel difference of 1/255 and 0.5 % of
    // pixels differing strongly. One agent drawn in a wrong colour or place
    // moves ~60 pixels (0.02 %), so a systematic error (a wrong palette entry,
    // camera, size or a missing primitive kind) costs far more than this.
    if mean > 1.0 || far > 0.005 {
        let dir = dump("barrier_180", &g, &c);
        panic!("renderers differ: mean {mean:.3}/255, far {:.3} %; images in {}", far * 100.0, dir.display());
    }
    // And the frame is not trivially empty: a few % of pixels are drawn.
    let drawn = c.rgba.chunks_exact(4).filter(|p| *p != palette::BACKGROUND).count() as f64 / (w * h) as f64;
    assert!(drawn > 0.02, "only {drawn} of the frame drawn");
}

/// Two inner-ring defenders 12 apart (within their communication radius, 13.2) with
/// a disc between them, seen close up: with `sensing.line_of_sight` the link
/// is cut (issue 22: frames draw the links that are up).
fn screened_pair(line_of_sight: bool) -> (Scenario, Agents, Leaders) {
    let mut sc = scenario("barrier");
    sc.defense.counts = [2, 0, 0];
    sc.threat.count = 1;
    sc.render.links = true;
    sc.render.rings = false;
    sc.render.camera_center = Some([0.0, 0.0].into());
    sc.render.camera_width = 40.0;
    sc.obstacles = toml::from_str::<toml::Table>("[[o]]\nshape = \"disc\"\ncenter = [0.0, 0.0]\nradius = 2.0").unwrap()
        ["o"]
        .clone()
        .try_into()
        .unwrap();
    sc.sensing.line_of_sight = line_of_sight;
    let agents = Agents {
        pos: vec![Vec2::new(-6.0, 0.0), Vec2::new(6.0, 0.0), Vec2::new(300.0, 300.0)],
        vel: vec![Vec2::ZERO; 3],
        class: vec![0, 0, THREAT_CLASS],
        ..Agents::filled(3, 2)
    };
    let leaders = Leaders::initial(&sc);
    (sc, agents, leaders)
}

#[test]
fn links_cut_by_an_obstacle_are_not_drawn_with_line_of_sight() {
    let link_pixels = |f: &Frame| f.rgba.chunks_exact(4).filter(|p| *p == palette::LINK).count();
    let mut frames = Vec::new();
    for los in [false, true] {
        let (sc, agents, leaders) = screened_pair(los);
        let derived = skinswarm::cpu::Derived::new(&sc);
        assert!(derived.r[0] > 12.0, "the pair is within its communication radius ({})", derived.r[0]);
        let mut grid = skinswarm::cpu::build_grid::Grid::new(agents.len(), sc.cell_size());
        skinswarm::cpu::build_grid::build_grid(&mut grid, &agents.pos, agents.n_defense);
        let set = los.then(|| skinswarm::obstacle::ObstacleSet::new(&sc.obstacles, 2));
        let links = skinswarm::render::cpu::links_of(0, &agents, &grid, (&sc, set.as_ref()), &derived.r, derived.r_max);
        assert_eq!(links, if los { vec![] } else { vec![1] }, "line of sight {los}");
        let cam = frame_camera(&sc, &leaders, &agents.pos, None, 640, 480);
        let c = render_cpu(&sc, &agents, &leaders, &cam);
        frames.push((sc, agents, leaders, cam, c));
    }
    // 12 units at 16 px per unit, less the agents' discs and the obstacle's: over 100 px of link.
    let (off, on) = (link_pixels(&frames[0].4), link_pixels(&frames[1].4));
    assert!(off > 100 && on == 0, "link pixels without / with line of sight: {off} / {on}");
    if let Err(e) = GpuContext::new() {
        assert!(std::env::var_os("CI").is_none(), "CI is set but no GPU adapter: {e}");
        eprintln!("\n*** SKIPPED (GPU part): no GPU adapter ({e}) ***\n");
        return;
    }
    for (sc, agents, leaders, cam, c) in frames {
        let ctx = GpuContext::new().unwrap();
        let mut gpu = GpuSim::from_state(&sc, agents, leaders, ctx).unwrap_or_else(|e| panic!("{e}"));
        let g = gpu.render(&cam).unwrap_or_else(|e| panic!("{e}"));
        // The rasterisers differ along edges only (gpu_and_cpu_renderers_agree's
        // bounds); a link drawn on one side only is over 100 pixels, 0.03 % of the frame,
        // so compare the link pixels themselves, within a tenth of the line.
        let (lg, lc) = (link_pixels(&g), link_pixels(&c));
        assert!(
            lg.abs_diff(lc) <= lc / 10 + 2,
            "line of sight {}: GPU {lg} link pixels, CPU {lc}",
            sc.sensing.line_of_sight
        );
        let (mean, _) = frame_difference(&g, &c);
        assert!(mean < 1.0, "renderers differ: mean {mean:.3}/255");
    }
}

#[test]
fn plots_are_valid_pngs_of_the_requested_size() {
    let sc = scenario("barrier");
    let mut rows = Vec::new();
    simulate_cpu(&sc, |m, _, _| {
        rows.push(*m);
        true
    });
    let tmp = tempfile::tempdir().unwrap();
    let paths = skinswarm::plots::write_all(&rows, TdtReading::GroupCount, tmp.path(), (900, 640)).unwrap();
    assert_eq!(paths.len(), 3);
    for p in paths {
        let img = image::open(&p).unwrap_or_else(|e| panic!("{}: {e}", p.display()));
        assert_eq!((img.width(), img.height()), (900, 640), "{}", p.display());
        // Lines and text were drawn: a good share of non-white pixels.
        let rgb = img.to_rgb8();
        let ink = rgb.pixels().filter(|p| p.0 != [255, 255, 255]).count() as f64 / (900.0 * 640.0);
        assert!(ink > 0.02, "{}: only {ink} ink", p.display());
    }
}

#[test]
fn frame_options_reject_bad_values() {
    assert_eq!(FrameSchedule::parse("every=10", 300).unwrap(), FrameSchedule::Every(10));
    assert_eq!(FrameSchedule::parse("at=150,100,100", 300).unwrap(), FrameSchedule::At(vec![100, 150]));
    for bad in ["every=0", "every=301", "every=x", "at=1,400", "at=a", "sometimes=3", "10"] {
        let e = FrameSchedule::parse(bad, 300).unwrap_err().to_string();
        assert!(e.starts_with("--frames"), "{bad}: {e}");
    }
    assert!(FrameSchedule::parse("every=0", 300).unwrap_err().to_string().contains("[1, 300]"));
    assert_eq!(parse_size("800x600").unwrap(), (800, 600));
    for bad in ["800", "10x10", "800x99999", "axb", "800x600x3"] {
        let e = parse_size(bad).unwrap_err().to_string();
        assert!(e.contains("--size") && e.contains("[64, 8192]"), "{bad}: {e}");
    }
    // Through the command line: exit code 2 and the message, nothing written.
    let tmp = tempfile::tempdir().unwrap();
    let o = std::process::Command::new(env!("CARGO_BIN_EXE_skinswarm"))
        .args(["run", "-q", "--backend", "cpu", "--frames", "every=0", "--out"])
        .arg(tmp.path().join("o"))
        .arg(Path::new(env!("CARGO_MANIFEST_DIR")).join("scenarios/layering.toml"))
        .output()
        .unwrap();
    assert_eq!(o.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&o.stderr).contains("--frames"));
    assert!(!tmp.path().join("o").exists());
}

#[test]
fn run_writes_frames_and_gif() {
    let tmp = tempfile::tempdir().unwrap();
    let out = tmp.path().join("o");
    let o = std::process::Command::new(env!("CARGO_BIN_EXE_skinswarm"))
        .args([
            "run",
            "-q",
            "--backend",
            "cpu",
            "--steps",
            "20",
            "--frames",
            "every=10",
            "--size",
            "320x240",
            "--gif",
            "--plots",
            "--out",
        ])
        .arg(&out)
        .arg(Path::new(env!("CARGO_MANIFEST_DIR")).join("scenarios/layering.toml"))
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    for s in [0, 10, 20] {
        let img = image::open(out.join(format!("frames/frame_{s:06}.png"))).unwrap();
        assert_eq!((img.width(), img.height()), (320, 240));
    }
    let gif = std::fs::read(out.join("frames.gif")).unwrap();
    assert!(gif.starts_with(b"GIF89a"));
    assert!(out.join("fig8_symmetry.png").exists());
}

#[test]
fn figures_command_writes_every_figure_in_order() {
    let tmp = tempfile::tempdir().unwrap();
    let out = tmp.path().join("figs");
    let src =
        skinswarm::figures::Inputs::new(Some(&Path::new(env!("CARGO_MANIFEST_DIR")).join("scenarios")), &[]).unwrap();
    let r = skinswarm::figures::make_figures(&src, &out, skinswarm::run::BackendChoice::Cpu, (160, 120), false, None)
        .unwrap();
    assert!(r.secs > 0.0 && r.interrupted.is_none());
    let m: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("figures.json")).unwrap()).unwrap();
    assert_eq!(m["status"], "completed");
    // Figures 2-18 (17 images) and figure 16's table of numbers (fig16_sensing.csv).
    assert_eq!(m["done"].as_array().unwrap().len(), 18, "every figure file is listed: {m}");
    let index = std::fs::read_to_string(out.join("index.md")).unwrap();
    let numbers: Vec<u32> = index
        .lines()
        .filter_map(|l| l.strip_prefix("## Figure "))
        .map(|l| l.split(|c: char| !c.is_ascii_digit()).next().unwrap().parse().unwrap())
        .collect();
    assert_eq!(numbers, vec![2, 3, 4, 5, 6, 7, 8, 9, 10, 12, 13, 14, 15, 16, 17, 18]);
    // Snapshot panels: one 160x120 frame per paper step, side by side with 6 px gaps.
    for (file, frames) in [
        ("fig2_layering.png", 4u32),
        ("fig4_traditional.png", 4),
        ("fig5_barrier.png", 5),
        ("fig9_threat_turn.png", 5),
        ("fig15_obstacles.png", 4),
    ] {
        let img = image::open(out.join(file)).unwrap();
        assert_eq!((img.width(), img.height()), (frames * 166 - 6, 120), "{file}");
    }
    // The two-fronts panel: two rows (single, clustered analysis) of the
    // scenario's 4 snapshot steps, 6 px apart both ways.
    let img = image::open(out.join("fig10_two_fronts.png")).unwrap();
    assert_eq!((img.width(), img.height()), (4 * 166 - 6, 2 * 126 - 6), "fig10_two_fronts.png");
    for file in
        ["fig3_robustness.png", "fig6_defense.png", "fig7_analysis.png", "fig8_symmetry.png", "fig11_fronts_sweep.png"]
    {
        assert!(image::open(out.join(file)).is_ok(), "{file}");
    }
    // The 3-D panels (issue 21): frames of 160x120 in two columns, 6 px apart; and the 3-D symmetry plot.
    for file in ["fig12_layering_3d.png", "fig13_barrier_3d.png"] {
        let img = image::open(out.join(file)).unwrap();
        assert_eq!(img.width(), 2 * 166 - 6, "{file}");
    }
    assert!(image::open(out.join("fig14_symmetry_3d.png")).is_ok());
    // The network (issue 22): the sweep's plot and data, the lossy scenario's panels.
    for file in ["fig17_network_sweep.png", "fig18_lossy_network.png"] {
        assert!(image::open(out.join(file)).is_ok(), "{file}");
    }
    assert!(out.join("sweep_network/sweep_summary.csv").exists());
}

/// The largest channel difference of two colours.
fn colour_distance(a: [u8; 4], b: [u8; 4]) -> u8 {
    (0..3).map(|c| a[c].abs_diff(b[c])).max().unwrap()
}

#[test]
fn alerted_agents_and_their_legend_swatch_differ_clearly_from_every_class() {
    let sc = scenario("barrier");
    let legend = legend_entries(&sc);
    let alerted = legend.iter().find(|e| e.label.starts_with("alerted")).expect("an alerted entry");
    assert!(alerted.label.contains("gold"), "the legend states the choice: {}", alerted.label);
    // Every alerted shade is at least 100 of 255 away in some channel from every class
    // colour and from the threat colour (the old swatch was 10 away from the inner class).
    for a in palette::ALERTED {
        for c in palette::DEFENSE.iter().chain([&palette::THREAT]) {
            assert!(colour_distance(a, *c) >= 100, "{a:?} vs {c:?}");
        }
    }
    // The swatch drawn in a frame's legend has that colour: the legend's
    // entries are drawn bottom-aligned, swatches centred at x = 18.
    let (w, h) = (640, 480);
    let cam = frame_camera(&sc, &Leaders::initial(&sc), &[], None, w, h);
    let mut f = Frame { width: w, height: h, rgba: palette::BACKGROUND.repeat((w * h) as usize) };
    skinswarm::render::overlay(&mut f, 0, &sc, &cam);
    let lay = layout(&sc, w, h);
    let lf = 0.8 * lay.font_px;
    let k = legend.iter().position(|e| e.label.starts_with("alerted")).unwrap();
    let y = h as f32 - 10.0 - lf * 1.3 * (legend.len() - 1 - k) as f32 - lf * 0.35;
    assert_eq!(pixel(&f, Vec2::new(18.0, y + 0.5)), alerted.color);
}

/// The barrier scenario's agents at the steps of figure 5 and at 250 and 300
/// (where threats used to leave the frame).
const STEPS: [u32; 7] = [100, 120, 150, 180, 210, 250, 300];

#[test]
fn a_figures_shared_camera_holds_every_agent_of_every_panel_clear_of_the_overlay() {
    let sc = scenario("barrier");
    let shared = skinswarm::figures::panel_bounds(&sc, &STEPS, skinswarm::run::BackendChoice::Cpu, None)
        .unwrap()
        .expect("not interrupted");
    let mut states = Vec::new();
    simulate_cpu(&sc, |m, a, l| {
        if STEPS.contains(&m.step) {
            states.push((a.pos.clone(), *l));
        }
        true
    });
    assert_eq!(states.len(), STEPS.len());
    for (w, h) in [(800, 600), (400, 300), (640, 640)] {
        let lay = layout(&sc, w, h);
        let margin = skinswarm::render::camera::agent_margin_px(sc.render.agent_size_px);
        // Every panel gets the same camera: it depends on the shared box only.
        let cams: Vec<Camera> = states.iter().map(|(_, l)| frame_camera(&sc, l, &[], Some(&shared), w, h)).collect();
        assert!(cams.windows(2).all(|c| c[0] == c[1]));
        let cam = cams[0];
        for (pos, _) in &states {
            for &p in pos {
                let q = cam.to_px(p);
                // The agent's drawing (within `margin` of q) clears the legend column,
                // the title band and the border (1 px), with 0.01 px for rounding.
                assert!(q.x - margin >= lay.legend_px - 0.01, "{w}x{h}: agent at {p} drawn at {q} under the legend");
                assert!(q.y - margin >= lay.inset.top - margin - 0.01, "{w}x{h}: {p} at {q} under the title");
                assert!(
                    q.x + margin <= w as f32 - 1.0 + 0.01 && q.y + margin <= h as f32 - 1.0 + 0.01,
                    "{w}x{h}: {p} at {q}"
                );
            }
        }
        // The box is used fully along one axis: the camera is as large as fits.
        let (a, b) = (cam.to_px(shared.lo), cam.to_px(shared.hi));
        let used_w = (b.x - a.x) / (w as f32 - lay.inset.left - lay.inset.right);
        let used_h = (a.y - b.y) / (h as f32 - lay.inset.top - lay.inset.bottom);
        assert!((used_w.max(used_h) - 1.0).abs() < 1e-3, "{w}x{h}: box fills {used_w} x {used_h} of the free area");
    }
    // The shared box holds every agent of every panel (threats included, which
    // used to leave the frame at steps 250-300).
    for (pos, _) in &states {
        assert!(pos.iter().all(|p| p.cmpge(shared.lo).all() && p.cmple(shared.hi).all()));
    }
}

#[test]
fn the_scale_bar_is_a_round_length_drawn_at_the_cameras_scale() {
    let sc = scenario("barrier");
    for (w, h, scale) in [(800u32, 600u32, 2.37f32), (400, 300, 0.61), (640, 480, 13.0), (800, 600, 0.004)] {
        let cam = Camera { center: Vec2::ZERO, scale, width: w, height: h };
        let lay = layout(&sc, w, h);
        let bar = scale_bar(&cam, &lay);
        // 1, 2 or 5 times a power of ten.
        let e = bar.length.log10().floor();
        let m = bar.length / 10f32.powf(e);
        assert!([1.0, 2.0, 5.0].iter().any(|k| (m - k).abs() < 1e-4), "{} is not round", bar.length);
        // At most SCALE_BAR_MAX of the width, and more than SCALE_BAR_MAX / 2.5 of it
        // (the next round length up, at most 2.5 times longer, would not fit).
        let px = bar.length * scale;
        let max = SCALE_BAR_MAX * w as f32;
        assert!(px <= max + 1e-3 && px > max / 2.5, "{px} px of {max}");
        // Drawn: the bar's row is ink over exactly x0..x1, whose length is length * scale within 1 px.
        let mut f = Frame { width: w, height: h, rgba: palette::BACKGROUND.repeat((w * h) as usize) };
        skinswarm::render::overlay(&mut f, 0, &sc, &cam);
        let row: Vec<bool> = (0..w).map(|x| pixel(&f, Vec2::new(x as f32, bar.y as f32)) == palette::TEXT).collect();
        assert!(row[bar.x0 as usize..bar.x1 as usize].iter().all(|&i| i), "{w}x{h}: bar has gaps");
        assert!(!row[bar.x0 as usize - 1] && !row[bar.x1 as usize], "{w}x{h}: bar runs past its ends");
        assert!(((bar.x1 - bar.x0) as f32 - px).abs() <= 1.0, "{} px drawn for {px}", bar.x1 - bar.x0);
        assert!(bar.label.starts_with(&format!("{}", bar.length)) && bar.label.ends_with(" units"), "{}", bar.label);
    }
    assert_eq!(round_length(7.3), 5.0);
    assert_eq!(round_length(19.9), 10.0);
    assert!((round_length(0.031) - 0.02).abs() < 1e-7);
}

#[test]
fn frames_have_a_border() {
    let (sc, agents, leaders) = known_state();
    let cam = frame_camera(&sc, &leaders, &agents.pos, None, 320, 240);
    let mut f = render_cpu(&sc, &agents, &leaders, &cam);
    skinswarm::render::overlay(&mut f, 5, &sc, &cam);
    let border = skinswarm::render::overlay::BORDER;
    for x in 0..320 {
        assert_eq!(pixel(&f, Vec2::new(x as f32, 0.0)), border);
        assert_eq!(pixel(&f, Vec2::new(x as f32, 239.0)), border);
    }
    for y in 0..240 {
        assert_eq!(pixel(&f, Vec2::new(0.0, y as f32)), border);
        assert_eq!(pixel(&f, Vec2::new(319.0, y as f32)), border);
    }
}

#[test]
fn count_axes_tick_at_integers_and_constant_series_get_a_range() {
    use skinswarm::plots::{ticks, value_range, Axis};
    for (lo, hi) in [(0.0, 1.05), (0.0, 3.15), (0.0, 7.0), (-2.0, 13.0), (0.0, 252.0), (0.0, 20.0)] {
        let t = ticks(lo, hi, 6, true);
        assert!(!t.is_empty() && t.len() <= 7, "{lo}..{hi}: {t:?}");
        assert!(t.iter().all(|v| v.fract() == 0.0 && (lo..=hi).contains(v)), "{lo}..{hi}: {t:?}");
        assert!(t.windows(2).all(|w| w[1] > w[0]));
    }
    // Not integers where the axis is real: 0..1 ticks in tenths or fifths.
    assert!(ticks(0.0, 1.0, 6, false).iter().any(|v| v.fract() != 0.0));
    // Constant series: a count of 0 spans 0..1 (plus 5 % headroom); a real constant a band of
    // +-10 % (at least 0.1); a fraction always shows 0..1.
    assert_eq!(value_range([0.0; 5].into_iter(), Axis::Count), (0.0, 1.05));
    let (lo, hi) = value_range([2.0; 5].into_iter(), Axis::Real);
    assert!((lo - 1.8).abs() < 1e-12 && (hi - 2.2).abs() < 1e-12, "{lo} {hi}");
    assert_eq!(value_range([1.0; 5].into_iter(), Axis::Fraction), (-0.03, 1.03));
    // The TDT panel names the reading and is a count axis only for the count reading.
    let rows = vec![skinswarm::metrics::StepMetrics::default(); 3];
    for (r, key, axis) in [
        (TdtReading::GroupCount, "group_count", Axis::Count),
        (TdtReading::AgentMeanCount, "agent_mean_count", Axis::Real),
        (TdtReading::GroupInterval, "group_interval", Axis::Real),
    ] {
        let fig = skinswarm::plots::defense_figure(&rows, r);
        let p = &fig.panels[3];
        assert!(p.title.contains(key) && p.axis == axis, "{r:?}: {} {:?}", p.title, p.axis);
    }
    let fig7 = skinswarm::plots::analysis_figure(&rows);
    assert_eq!(fig7.panels.iter().filter(|p| p.axis == Axis::Count).count(), 2, "N_p and barrier units are counts");
}
