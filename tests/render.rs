//! Frames and plots: rendered frames of a known state have the expected
//! content; the GPU and CPU renderers agree; plots are valid PNGs of the
//! requested size; bad frame options are rejected with a clear message.

use std::path::{Path, PathBuf};

use glam::Vec2;
use skinswarm::gpu::{GpuContext, GpuSim};
use skinswarm::params::THREAT_CLASS;
use skinswarm::render::cpu::render_cpu;
use skinswarm::render::{difference_image, frame_difference, palette, parse_size, Camera, Frame, FrameSchedule};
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
    sc.render.camera_center = Some([0.0, 0.0]);
    sc.render.camera_width = 200.0;
    let agents = Agents {
        n_defense: 4,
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
        orig_id: (0..6).collect(),
    };
    let mut leaders = Leaders::initial(&sc);
    leaders.q_r = Vec2::new(90.0, 60.0);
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
    let f = render_cpu(&sc, &agents, &leaders, 400, 300);
    let cam = Camera::for_frame(&sc, &leaders, 400, 300);
    // The centroid of each triangle lies inside it: its colour is the agent's.
    let centroid = |i: usize| {
        let t = skinswarm::render::agent_triangle(cam.to_px(agents.pos[i]), agents.vel[i], sc.render.agent_size_px);
        (t[0] + t[1] + t[2]) / 3.0
    };
    assert_eq!(pixel(&f, centroid(0)), palette::DEFENSE[0]);
    assert_eq!(pixel(&f, centroid(1)), palette::DEFENSE[1]);
    assert_eq!(pixel(&f, centroid(2)), palette::ALERTED[2], "alerted agents are darker");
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
    let g = gpu.render(w, h).unwrap_or_else(|e| panic!("{e}"));
    let c = render_cpu(&sc, &sim.agents, &sim.leaders(), w, h);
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

#[test]
fn plots_are_valid_pngs_of_the_requested_size() {
    let sc = scenario("barrier");
    let mut rows = Vec::new();
    simulate_cpu(&sc, |m, _, _| {
        rows.push(*m);
        true
    });
    let tmp = tempfile::tempdir().unwrap();
    let paths = skinswarm::plots::write_all(&rows, tmp.path(), (900, 640)).unwrap();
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
    let r = skinswarm::figures::make_figures(
        Some(&Path::new(env!("CARGO_MANIFEST_DIR")).join("scenarios")),
        &out,
        skinswarm::run::BackendChoice::Cpu,
        (160, 120),
        false,
        None,
    )
    .unwrap();
    assert!(r.secs > 0.0 && r.interrupted.is_none());
    let m: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("figures.json")).unwrap()).unwrap();
    assert_eq!(m["status"], "completed");
    assert_eq!(m["done"].as_array().unwrap().len(), 8, "every figure file is listed: {m}");
    let index = std::fs::read_to_string(out.join("index.md")).unwrap();
    let numbers: Vec<u32> = index
        .lines()
        .filter_map(|l| l.strip_prefix("## Figure "))
        .map(|l| l.split(|c: char| !c.is_ascii_digit()).next().unwrap().parse().unwrap())
        .collect();
    assert_eq!(numbers, vec![2, 3, 4, 5, 6, 7, 8, 9]);
    // Snapshot panels: one 160x120 frame per paper step, side by side with 6 px gaps.
    for (file, frames) in
        [("fig2_layering.png", 4u32), ("fig4_traditional.png", 4), ("fig5_barrier.png", 5), ("fig9_threat_turn.png", 5)]
    {
        let img = image::open(out.join(file)).unwrap();
        assert_eq!((img.width(), img.height()), (frames * 166 - 6, 120), "{file}");
    }
    for file in ["fig3_robustness.png", "fig6_defense.png", "fig7_analysis.png", "fig8_symmetry.png"] {
        assert!(image::open(out.join(file)).is_ok(), "{file}");
    }
}
