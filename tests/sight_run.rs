//! Line of sight in runs (`sensing.line_of_sight`, issue 22): off, or on
//! without obstacles, the outputs are byte-identical to a run without the key;
//! on, every step's detections and alerts are the brute force of their
//! definition (every pair within range and in sight); `verify` agrees pass by
//! pass on the adapter (lavapipe in CI) with it on, in 2-D and 3-D; and each
//! member of an ensemble mixing it on and off equals its run alone.

use std::path::{Path, PathBuf};

use glam::Vec2;
use skinswarm::cpu::CpuSim;
use skinswarm::rundir::{run_to_dir, RunOptions};
use skinswarm::sight::occluded;
use skinswarm::state::Leaders;
use skinswarm::trace::{Trace, TraceData};
use skinswarm::Scenario;

mod common;

/// An obstacle field in front of the defense, across the threat's approach
/// from (150, 0): a disc on the axis, a wall, a box and a triangle beside it;
/// and a short wall across the inner ring (radius 12, link range 13.2), which
/// cuts links.
const FIELD_2D: &str = r#"
[[obstacles]]
shape = "segment"
a = [0.0, 5.0]
b = [0.0, 20.0]

[[obstacles]]
shape = "disc"
center = [105.0, 0.0]
radius = 14.0

[[obstacles]]
shape = "segment"
a = [95.0, 25.0]
b = [95.0, 70.0]

[[obstacles]]
shape = "box"
min = [90.0, -70.0]
max = [102.0, -30.0]

[[obstacles]]
shape = "polygon"
vertices = [[60.0, 20.0], [75.0, 28.0], [62.0, 40.0]]
"#;

/// The same idea in space: a ball on the axis and a box beside it.
const FIELD_3D: &str = r#"
[[obstacles]]
shape = "disc"
center = [105.0, 0.0, 0.0]
radius = 14.0

[[obstacles]]
shape = "box"
min = [90.0, -60.0, -20.0]
max = [102.0, -25.0, 20.0]
"#;

/// The barrier scenario (or its 3-D twin) with the threat starting at 150,
/// `steps` steps, no snapshots, `extra` TOML appended and `sets` applied.
fn scenario(dir: &Path, dim3: bool, extra: &str, sets: &[&str]) -> Scenario {
    let base = if dim3 { "barrier_3d.toml" } else { "barrier.toml" };
    let text = std::fs::read_to_string(common::scenario_path(base)).expect("a shipped scenario");
    let path = dir.join(format!("sight-{}.toml", dir.read_dir().map(|d| d.count()).unwrap_or(0)));
    std::fs::write(&path, format!("{text}\n{extra}")).expect("a temporary scenario");
    let waypoints = if dim3 {
        "threat.waypoints=[[150.0, 0.0, 0.0], [0.0, 0.0, 0.0]]"
    } else {
        "threat.waypoints=[[150.0, 0.0], [0.0, 0.0]]"
    };
    let sets: Vec<String> = ["output.snapshots=[]", waypoints].iter().chain(sets).map(|s| s.to_string()).collect();
    Scenario::load(&path, &sets).unwrap_or_else(|e| panic!("{e}"))
}

fn run_files(sc: &Scenario, dir: &Path) -> Vec<(String, Vec<u8>)> {
    let opts = RunOptions {
        scenario_file: PathBuf::from("sight.toml"),
        out_dir: dir.to_path_buf(),
        backend: skinswarm::run::BackendChoice::Cpu,
        ..Default::default()
    };
    run_to_dir(sc, &opts).unwrap_or_else(|e| panic!("{e}"));
    common::run_files(dir)
}

#[test]
fn off_or_without_obstacles_the_run_is_byte_identical() {
    let tmp = tempfile::tempdir().unwrap();
    let sets = ["steps=90", "output.snapshots=[0, 60, 90]"];
    let plain = run_files(&scenario(tmp.path(), false, "", &sets), &tmp.path().join("plain"));
    let written_off = scenario(tmp.path(), false, "[sensing]\nline_of_sight = false\n", &sets);
    let on_no_obstacles = scenario(tmp.path(), false, "[sensing]\nline_of_sight = true\n", &sets);
    assert_eq!(plain.len(), 4, "metrics.csv and three snapshots");
    for (what, sc) in [("line_of_sight = false", written_off), ("on, no obstacles", on_no_obstacles)] {
        let got = run_files(&sc, &tmp.path().join(what.replace([' ', '=', ','], "_")));
        assert_eq!(got.len(), plain.len());
        for ((name, a), (_, b)) in plain.iter().zip(&got) {
            assert!(a == b, "{what}: {name} differs from the run without [sensing]");
        }
    }
}

fn traced<'a>(t: &'a Trace, pass: &str, buffer: &str) -> &'a [u32] {
    match &t
        .iter()
        .find(|e| e.pass == pass && e.buffer == buffer)
        .unwrap_or_else(|| panic!("{pass}.{buffer} traced"))
        .data
    {
        TraceData::U32(v) => v,
        other => panic!("{pass}.{buffer}: {other:?}"),
    }
}

/// Every step: `detect`'s flags and `propagate`'s alerts equal the brute force
/// over all pairs of their definitions with the line-of-sight test; and the
/// obstacles hide something (the same brute force without it differs).
#[test]
fn detections_and_links_are_the_brute_force_with_line_of_sight() {
    let tmp = tempfile::tempdir().unwrap();
    let sc = scenario(tmp.path(), false, &format!("[sensing]\nline_of_sight = true\n{FIELD_2D}"), &["steps=60"]);
    let mut sim: CpuSim<Vec2> = CpuSim::from_state(&sc, skinswarm::state::initial_agents(&sc), Leaders::initial(&sc));
    let (p, set) = (sim.members[0].params, sim.members[0].obstacles.clone());
    assert_eq!(set.obstacles.len(), 5);
    let nd = sim.agents.n_defense;
    let (mut hidden, mut cut, mut detected) = (0, 0, 0);
    for _ in 0..sc.steps {
        let (pos, class, alert_in) = (sim.agents.pos.clone(), sim.agents.class.clone(), sim.agents.alert.clone());
        let mut t = Trace::new();
        sim.step_traced(Some(&mut t));
        let (sensed, alert) = (traced(&t, "detect", "sensed"), traced(&t, "propagate", "alert"));
        let n = pos.len();
        let rho = |i: usize| p.rho_threat[class[i] as usize];
        let sees = |i: usize, j: usize, sight: bool| {
            (pos[j] - pos[i]).length() < rho(i) && !(sight && occluded(&set, pos[i], pos[j]))
        };
        for i in 0..nd {
            let want = alert_in[i] != 0 || (nd..n).any(|j| sees(i, j, true));
            assert_eq!(sensed[i] != 0, want, "defender {i}");
            hidden += (!want && (nd..n).any(|j| sees(i, j, false))) as usize;
        }
        for (j, &flag) in sensed.iter().enumerate().take(n).skip(nd) {
            let want = (0..nd).any(|i| sees(i, j, true));
            assert_eq!(flag != 0, want, "threat {j}");
            detected += want as usize;
        }
        for i in 0..nd {
            let link = |j: usize, sight: bool| {
                j != i
                    && sensed[j] != 0
                    && (pos[j] - pos[i]).length() < p.r[class[i] as usize].max(p.r[class[j] as usize])
                    && !(sight && occluded(&set, pos[j], pos[i]))
            };
            let want = sensed[i] != 0 || (0..nd).any(|j| link(j, true));
            assert_eq!(alert[i] != 0, want, "alert of {i}");
            cut += (0..nd).filter(|&j| link(j, false) && !link(j, true)).count();
        }
    }
    // The field hides threats from defenders and cuts links (to sensed
    // partners) at some steps, and detection happens (the comparison covers
    // both answers).
    assert!(hidden > 0 && cut > 0 && detected > 0, "hidden {hidden}, cut {cut}, detected {detected}");
}

/// `verify` on the adapter with line of sight on: every pass of every step,
/// from the CPU's state, in 2-D and in 3-D.
#[test]
fn verify_agrees_with_line_of_sight_on() {
    let Some(ctx) = common::context() else { return };
    let tmp = tempfile::tempdir().unwrap();
    // Detection starts near step 10 (threats from 150, outer ring 35, range 90).
    let sc = scenario(tmp.path(), false, &format!("[sensing]\nline_of_sight = true\n{FIELD_2D}"), &["steps=30"]);
    let mut gpu = skinswarm::gpu::GpuSim::<Vec2>::from_state(
        &sc,
        skinswarm::state::initial_agents(&sc),
        Leaders::initial(&sc),
        ctx,
    )
    .unwrap_or_else(|e| panic!("{e}"));
    let reports = skinswarm::verify::verify_passes(&sc, sc.steps, &mut gpu).unwrap_or_else(|e| panic!("{e}"));
    let bad: Vec<_> =
        reports.iter().filter(|r| !r.ok).map(|r| format!("{}.{}: {:?}", r.pass, r.buffer, r.diff)).collect();
    assert!(bad.is_empty(), "2-D: {bad:?}");
    assert!(reports.iter().any(|r| r.pass == "detect") && reports.iter().any(|r| r.pass == "propagate"));

    let Some(ctx) = common::context() else { return };
    let sc3 = scenario(tmp.path(), true, &format!("[sensing]\nline_of_sight = true\n{FIELD_3D}"), &["steps=20"]);
    let mut gpu = skinswarm::gpu::GpuSim::<glam::Vec3A>::from_state(
        &sc3,
        skinswarm::state::initial_agents_in(&sc3),
        Leaders::initial_in(&sc3),
        ctx,
    )
    .unwrap_or_else(|e| panic!("{e}"));
    let reports = skinswarm::verify::verify_passes(&sc3, sc3.steps, &mut gpu).unwrap_or_else(|e| panic!("{e}"));
    let bad: Vec<_> =
        reports.iter().filter(|r| !r.ok).map(|r| format!("{}.{}: {:?}", r.pass, r.buffer, r.diff)).collect();
    assert!(bad.is_empty(), "3-D: {bad:?}");
}

/// Members with line of sight on and off, other seeds and obstacles, in one
/// ensemble: each equals its run alone, on the CPU and on the adapter.
#[test]
fn ensemble_members_with_line_of_sight_equal_their_runs_alone() {
    let tmp = tempfile::tempdir().unwrap();
    let on = format!("[sensing]\nline_of_sight = true\n{FIELD_2D}");
    let members = vec![
        scenario(tmp.path(), false, &on, &["steps=40"]),
        scenario(tmp.path(), false, FIELD_2D, &["steps=40", "seed=2"]),
        scenario(tmp.path(), false, "", &["steps=40", "seed=3", "sensing.line_of_sight=true"]),
        scenario(tmp.path(), false, &on, &["steps=40", "seed=4"]),
    ];
    let (together, alone) = common::cpu_together_and_alone(&members);
    assert!(together == alone, "CPU: a member differs from its run alone");
    let Some(ctx) = common::context() else { return };
    let (together, alone) = common::gpu_together_and_alone(&members, ctx);
    assert!(together == alone, "GPU: a member differs from its run alone");
}

/// Frames draw the obstacles: the obstacle colour at a disc's centre, inside
/// the box and the triangle, on a wall; and the GPU renderer draws the same
/// picture as the CPU's (the tolerance of tests/render.rs: edges only).
#[test]
fn frames_draw_the_obstacles_on_both_renderers() {
    use skinswarm::render::{cpu::render_cpu, frame_camera, frame_difference, palette};
    let tmp = tempfile::tempdir().unwrap();
    let mut sc = scenario(tmp.path(), false, &format!("[sensing]\nline_of_sight = true\n{FIELD_2D}"), &["steps=40"]);
    sc.render.camera_center = Some([50.0, 0.0].into());
    sc.render.camera_width = 240.0;
    // The initial state: the threats around (150, 0), beyond every obstacle.
    let sim: CpuSim<Vec2> = CpuSim::new(&sc);
    let (w, h) = (640, 480);
    let cam = frame_camera(&sc, &sim.leaders(), &sim.agents.pos, None, w, h);
    let c = render_cpu(&sc, &sim.agents, &sim.leaders(), &cam);
    let at = |p: Vec2| {
        let q = cam.to_px(p);
        let i = ((q.y.floor() as u32 * w + q.x.floor() as u32) * 4) as usize;
        [c.rgba[i], c.rgba[i + 1], c.rgba[i + 2], c.rgba[i + 3]]
    };
    // Points inside each obstacle, away from every agent.
    for p in [Vec2::new(105.0, 9.0), Vec2::new(96.0, -50.0), Vec2::new(65.0, 28.0), Vec2::new(95.0, 60.0)] {
        assert_eq!(at(p), palette::OBSTACLE, "obstacle colour at {p}");
    }
    assert_eq!(at(Vec2::new(20.0, -75.0)), palette::BACKGROUND);
    let Some(ctx) = common::context() else { return };
    let mut gpu = skinswarm::gpu::GpuSim::from_state(&sc, sim.agents.clone(), sim.leaders(), ctx)
        .unwrap_or_else(|e| panic!("{e}"));
    let g = gpu.render(&cam).unwrap_or_else(|e| panic!("{e}"));
    let (mean, far) = frame_difference(&g, &c);
    eprintln!("gpu vs cpu frame with obstacles: mean {mean:.4}/255, far {:.4} %", far * 100.0);
    assert!(mean <= 1.0 && far <= 0.005, "renderers differ: mean {mean:.3}/255, far {:.3} %", far * 100.0);
}
