//! Obstacles (issue 22): the kernels' format, the geometry and the index
//! against their definitions (the index against a brute force); in the
//! shipped obstacle scenarios no agent of either
//! group is inside an obstacle at any step, nor crosses a wall, on the CPU and
//! on the GPU (lavapipe in CI), in 2-D and in 3-D; the beta-agents' force acts
//! on both groups (the test is not vacuous); the obstacles' tables at their
//! "off" values leave a run byte for byte as without them; and bad obstacles
//! are refused naming the key.

use glam::{Vec2, Vec3A};
use skinswarm::cpu::dimension::Model;
use skinswarm::cpu::CpuSim;
use skinswarm::gpu::GpuSim;
use skinswarm::obstacle::{aabb, closest_point, cross2, inside, signed_area2, vec_of, ObstacleSet, SEGMENT};
use skinswarm::obstacle::{GpuObstacle, BALL, BOX, POLYGON};
use skinswarm::params::{ObstacleParams, Point};
use skinswarm::state::{initial_agents_in, Agents, Leaders};
use skinswarm::{Error, Scenario};

mod common;
use common::{context, scenario_path};

// The kernels' format, the geometry and the index (src/obstacle.rs, src/obstacle/index.rs).
fn set(o: &[ObstacleParams]) -> ObstacleSet {
    ObstacleSet::new(o, o.first().map_or(2, |o| o.points().next().map_or(2, |p| p.dim())))
}

#[test]
fn each_shape_flattens_to_the_stated_format() {
    let s = set(&[
        ObstacleParams::disc(Point::xy(1.0, 2.0), 3.0),
        ObstacleParams::segment(Point::xy(0.0, 0.0), Point::xy(4.0, 0.0)),
        // Clockwise: turned around.
        ObstacleParams::polygon(vec![Point::xy(0.0, 0.0), Point::xy(0.0, 2.0), Point::xy(2.0, 0.0)]),
        ObstacleParams::cuboid(Point::xy(-1.0, -2.0), Point::xy(1.0, 2.0)),
    ]);
    let k: Vec<u32> = s.obstacles.iter().map(|o| o.kind).collect();
    assert_eq!(k, [BALL, SEGMENT, POLYGON, BOX]);
    assert_eq!(s.obstacles[0].a, [1.0, 2.0, 0.0, 3.0]);
    assert_eq!((s.obstacles[2].first, s.obstacles[2].count), (0, 3));
    assert_eq!(s.verts, vec![[2.0, 0.0, 0.0, 0.0], [0.0, 2.0, 0.0, 0.0], [0.0, 0.0, 0.0, 0.0]]);
    assert!(signed_area2(&[Point::xy(2.0, 0.0), Point::xy(0.0, 2.0), Point::xy(0.0, 0.0)]) > 0.0);
    assert_eq!((s.obstacles[2].a, s.obstacles[2].b), ([0.0; 4], [2.0, 2.0, 0.0, 0.0]));
    assert_eq!(std::mem::size_of::<GpuObstacle>(), 48);
}

#[test]
fn closest_points_and_insides_of_each_shape() {
    let s = set(&[
        ObstacleParams::disc(Point::xy(0.0, 0.0), 2.0),
        ObstacleParams::segment(Point::xy(0.0, 0.0), Point::xy(4.0, 0.0)),
        ObstacleParams::polygon(vec![Point::xy(0.0, 0.0), Point::xy(4.0, 0.0), Point::xy(0.0, 4.0)]),
        ObstacleParams::cuboid(Point::xy(0.0, 0.0), Point::xy(4.0, 2.0)),
    ]);
    let v = Vec2::new;
    assert_eq!(s.closest_point(0, v(4.0, 0.0)), v(2.0, 0.0));
    assert_eq!(s.closest_point(0, v(0.0, 0.0)), v(2.0, 0.0));
    assert!(s.inside(0, v(1.0, 1.0)) && !s.inside(0, v(2.0, 0.0)));
    assert_eq!(s.closest_point(1, v(2.0, 3.0)), v(2.0, 0.0));
    assert_eq!(s.closest_point(1, v(-3.0, 1.0)), v(0.0, 0.0));
    assert!(!s.inside(1, v(2.0, 0.0)));
    // The hypotenuse x + y = 4: (3, 3) projects to (2, 2).
    assert_eq!(s.closest_point(2, v(3.0, 3.0)), v(2.0, 2.0));
    assert!(s.inside(2, v(1.0, 1.0)) && !s.inside(2, v(3.0, 3.0)) && !s.inside(2, v(0.0, 1.0)));
    assert_eq!(s.closest_point(2, v(1.0, 0.5)), v(1.0, 0.0), "inside: the nearest edge");
    assert_eq!(s.closest_point(3, v(5.0, 3.0)), v(4.0, 2.0));
    assert_eq!(s.closest_point(3, v(1.0, 1.5)), v(1.0, 2.0), "inside: the nearest face");
    assert!(s.inside(3, v(1.0, 1.0)) && !s.inside(3, v(4.0, 1.0)));
    // In space: a ball and a box.
    let b = set(&[
        ObstacleParams::disc(Point::xyz(0.0, 0.0, 0.0), 1.0),
        ObstacleParams::cuboid(Point::xyz(0.0, 0.0, 0.0), Point::xyz(1.0, 1.0, 4.0)),
    ]);
    let w = Vec3A::new;
    assert_eq!(b.closest_point(0, w(0.0, 0.0, 3.0)), w(0.0, 0.0, 1.0));
    assert_eq!(b.closest_point(1, w(0.5, 0.5, 3.8)), w(0.5, 0.5, 4.0), "inside: the nearest face");
    assert_eq!(b.closest_point(1, w(0.5, 0.5, 3.5)), w(0.0, 0.5, 3.5), "a tie: the lowest axis, its min face");
    assert!(b.inside(1, w(0.5, 0.5, 3.5)) && !b.inside(1, w(0.5, 0.5, 4.5)));
}

#[test]
fn sets_concatenate_with_absolute_offsets() {
    let one = set(&[ObstacleParams::polygon(vec![Point::xy(0.0, 0.0), Point::xy(1.0, 0.0), Point::xy(0.0, 1.0)])]);
    let two = set(&[
        ObstacleParams::disc(Point::xy(5.0, 5.0), 1.0),
        ObstacleParams::polygon(vec![Point::xy(0.0, 0.0), Point::xy(2.0, 0.0), Point::xy(0.0, 2.0)]),
    ]);
    let (all, layouts) = ObstacleSet::concat(&[one.clone(), two.clone()]);
    assert_eq!(all.obstacles.len(), 3);
    assert_eq!(all.obstacles[2].first, 3, "the second member's polygon follows the first's vertices");
    assert_eq!((layouts[1].first, layouts[1].count), (1, 2));
    assert_eq!(layouts[1].grid[3] as usize, one.cells.len());
    // The same obstacles are near the same point, by their absolute numbers.
    let (mut solo, mut joined) = (Vec::new(), Vec::new());
    two.near(Vec2::new(1.0, 1.0), 3.0, |k| solo.push(k));
    let mut member = all.clone();
    member.layout = layouts[1];
    member.near(Vec2::new(1.0, 1.0), 3.0, |k| joined.push(k));
    assert_eq!(joined, solo.iter().map(|k| k + 1).collect::<Vec<_>>());
}

/// The index finds exactly the obstacles whose bounding box meets the
/// query box (a brute force over every obstacle), each once, over a field
/// of discs and walls and points in and around it.
#[test]
fn near_is_the_brute_force_each_once() {
    let mut obs = Vec::new();
    for i in 0..7 {
        for j in 0..5 {
            obs.push(ObstacleParams::disc(Point::xy(i as f32 * 13.0, j as f32 * 9.0 - 20.0), 1.0 + (i % 3) as f32));
        }
    }
    obs.push(ObstacleParams::segment(Point::xy(-10.0, 40.0), Point::xy(90.0, 30.0)));
    obs.push(ObstacleParams::cuboid(Point::xy(20.0, -5.0), Point::xy(60.0, 5.0)));
    let set = ObstacleSet::new(&obs, 2);
    assert!(set.layout.grid[0] > 1 && set.layout.grid[1] > 1 && set.layout.grid[2] == 1);
    for px in -3..12 {
        for py in -4..8 {
            let p = Vec2::new(px as f32 * 9.0 - 5.0, py as f32 * 8.0 - 10.0);
            for r in [0.0, 3.0, 15.0] {
                let mut got = Vec::new();
                set.near(p, r, |k| got.push(k));
                let mut sorted = got.clone();
                sorted.sort_unstable();
                sorted.dedup();
                assert_eq!(sorted.len(), got.len(), "visited once at {p} r {r}");
                // Every obstacle whose box meets the query box is visited (the
                // index may add some whose box only shares a cell with it).
                for (k, o) in set.obstacles.iter().enumerate() {
                    let (l, h) = aabb::<Vec2>(o);
                    let meets = l.x <= p.x + r && h.x >= p.x - r && l.y <= p.y + r && h.y >= p.y - r;
                    if meets {
                        assert!(got.contains(&(k as u32)), "obstacle {k} at {p} r {r}");
                    }
                }
            }
        }
    }
}

#[test]
fn the_index_covers_space_and_refuses_far_queries() {
    let set = ObstacleSet::new(
        &[
            ObstacleParams::disc(Point::xyz(0.0, 0.0, 0.0), 2.0),
            ObstacleParams::cuboid(Point::xyz(10.0, 10.0, 10.0), Point::xyz(12.0, 12.0, 30.0)),
        ],
        3,
    );
    assert!(set.layout.grid[2] > 1);
    let near = |p: Vec3A, r: f32| {
        let mut v = Vec::new();
        set.near(p, r, |k| v.push(k));
        v
    };
    // The index lists candidates by cell: the box shares the ball's lowest cell.
    assert!(near(Vec3A::new(0.0, 0.0, 0.0), 0.0).contains(&0));
    assert_eq!(near(Vec3A::new(11.0, 11.0, 25.0), 0.5), [1]);
    assert!(near(Vec3A::new(100.0, 0.0, 0.0), 5.0).is_empty());
    assert!(near(Vec3A::new(f32::NAN, 0.0, 0.0), 5.0).is_empty());
    assert!(ObstacleSet::new(&[], 2).ids.is_empty());
}

fn load(name: &str, extra: &[&str]) -> Scenario {
    let set: Vec<String> = extra.iter().map(|s| s.to_string()).collect();
    Scenario::load(&scenario_path(name), &set).unwrap_or_else(|e| panic!("{e}"))
}

/// What a trajectory did near the obstacles.
#[derive(Debug, Default)]
struct Watch {
    /// Agents of each group (defense, threat) that came within `obstacle.d_beta`
    /// of an obstacle's surface at some step (where the beta force acts).
    near: [usize; 2],
}

/// Checks that no agent of `a` is strictly inside an obstacle of `set`, nor
/// crossed a wall since `before` (the same agents, by original id, a step
/// earlier); records who came near a surface.
fn check_step<V: Model>(
    sc: &Scenario,
    set: &ObstacleSet,
    before: &Agents<V>,
    a: &Agents<V>,
    step: u32,
    close: &mut [bool],
) {
    let by_id = |ag: &Agents<V>| {
        let mut p = vec![V::ZERO; ag.len()];
        for (&id, &x) in ag.orig_id.iter().zip(&ag.pos) {
            p[id as usize] = x;
        }
        p
    };
    let (p0, p1) = (by_id(before), by_id(a));
    for (id, (&x0, &x)) in p0.iter().zip(&p1).enumerate() {
        assert!(x.is_finite(), "step {step}: agent {id} is not finite");
        for (k, o) in set.obstacles.iter().enumerate() {
            assert!(
                !inside(o, &set.verts, x),
                "step {step}: agent {id} is inside obstacle {k} ({:?}) at {x:?}",
                o.kind
            );
            if o.kind == SEGMENT {
                let (wa, wb) = (vec_of::<V>(o.a), vec_of::<V>(o.b));
                let (s0, s1) = (cross2(wa, wb, x0), cross2(wa, wb, x));
                let (ma, mb) = (cross2(x0, x, wa), cross2(x0, x, wb));
                let crossed = s0 * s1 < 0.0 && ma * mb < 0.0;
                assert!(!crossed, "step {step}: agent {id} crossed wall {k} from {x0:?} to {x:?}");
            }
            if (closest_point(o, &set.verts, x) - x).length() < sc.obstacle.d_beta {
                close[id] = true;
            }
        }
    }
}

/// Steps `sc` on the CPU (or, with `gpu`, on the adapter) and checks every step.
fn watch<V: Model + skinswarm::metrics::MetricSpace>(sc: &Scenario, gpu: Option<skinswarm::gpu::GpuContext>) -> Watch {
    let set = ObstacleSet::new(&sc.obstacles, V::DIM);
    let n_def = sc.n_defense();
    let mut close = vec![false; n_def + sc.n_threat()];
    let start: Agents<V> = initial_agents_in(sc);
    let mut before = start.clone();
    check_step(sc, &set, &before, &before, 0, &mut close);
    match gpu {
        None => {
            let mut sim = CpuSim::<V>::new_in(sc);
            for step in 1..=sc.steps {
                sim.step();
                check_step(sc, &set, &before, &sim.agents, step, &mut close);
                before = sim.agents.clone();
            }
        }
        Some(ctx) => {
            let mut sim =
                GpuSim::<V>::from_state(sc, start, Leaders::initial_in(sc), ctx).unwrap_or_else(|e| panic!("{e}"));
            for step in 1..=sc.steps {
                sim.step().unwrap_or_else(|e| panic!("{e}"));
                let a = sim.read_agents().unwrap_or_else(|e| panic!("{e}")).clone();
                check_step(sc, &set, &before, &a, step, &mut close);
                before = a;
            }
        }
    }
    let near = [close[..n_def].iter().filter(|&&c| c).count(), close[n_def..].iter().filter(|&&c| c).count()];
    Watch { near }
}

/// The behaviour both backends must show: the force acted on agents of both
/// groups (so the never-inside check met agents at the surfaces).
fn assert_met(w: &Watch, what: &str) {
    assert!(w.near[0] > 0 && w.near[1] > 10, "{what}: too few agents reached an obstacle ({w:?})");
}

#[test]
fn no_agent_is_ever_inside_an_obstacle_in_2d_cpu() {
    let sc = load("obstacles.toml", &[]);
    let w = watch::<Vec2>(&sc, None);
    eprintln!("obstacles.toml (CPU): {w:?}");
    assert_met(&w, "obstacles.toml on the CPU");
}

#[test]
fn no_agent_is_ever_inside_an_obstacle_in_3d_cpu() {
    // The 3-D field at a tenth of its agents (obstacles and path scaled with
    // the picture), over the steps in which the swarm passes the field.
    let sc = load("obstacles_3d.toml", &["scale.agents=320", "steps=200", "output.snapshots=[0]"]);
    let w = watch::<Vec3A>(&sc, None);
    eprintln!("obstacles_3d.toml at 320 agents (CPU): {w:?}");
    assert_met(&w, "obstacles_3d.toml on the CPU");
}

#[test]
fn no_agent_is_ever_inside_an_obstacle_on_the_gpu() {
    let Some(ctx) = context() else { return };
    // 200 steps: the swarm meets the whole field, and the ring's posts the defense.
    let sc = load("obstacles.toml", &["steps=200", "output.snapshots=[0]"]);
    let w = watch::<Vec2>(&sc, Some(ctx));
    eprintln!("obstacles.toml (GPU): {w:?}");
    assert_met(&w, "obstacles.toml on the GPU");
    let Some(ctx) = context() else { return };
    let sc = load("obstacles_3d.toml", &["scale.agents=320", "steps=150", "output.snapshots=[0]"]);
    let w = watch::<Vec3A>(&sc, Some(ctx));
    eprintln!("obstacles_3d.toml at 320 agents (GPU): {w:?}");
    assert_met(&w, "obstacles_3d.toml on the GPU");
}

/// `verify` agrees pass by pass with obstacles, the force and the clamp
/// included, over the steps in which the swarm meets the field (2-D, and the
/// 3-D field at 320 agents).
#[test]
fn verify_agrees_with_obstacles() {
    use skinswarm::verify::{verify_passes, REL_TOL};
    for (name, sets, steps) in [
        ("obstacles.toml", vec!["output.snapshots=[0]"], 150),
        ("obstacles_3d.toml", vec!["scale.agents=320", "output.snapshots=[0]"], 60),
    ] {
        let Some(ctx) = context() else { return };
        let sc = load(name, &sets);
        let reports = if sc.dim == 3 {
            let mut gpu = GpuSim::<Vec3A>::from_state(&sc, initial_agents_in(&sc), Leaders::initial_in(&sc), ctx)
                .unwrap_or_else(|e| panic!("{e}"));
            verify_passes(&sc, steps, &mut gpu)
        } else {
            let mut gpu = GpuSim::<Vec2>::from_state(&sc, initial_agents_in(&sc), Leaders::initial_in(&sc), ctx)
                .unwrap_or_else(|e| panic!("{e}"));
            verify_passes(&sc, steps, &mut gpu)
        }
        .unwrap_or_else(|e| panic!("{e}"));
        let bad: Vec<String> =
            reports.iter().filter(|r| !r.ok).map(|r| format!("{}.{}: {:?}", r.pass, r.buffer, r.diff)).collect();
        assert!(bad.is_empty(), "{name}: beyond tolerance (REL_TOL {REL_TOL}): {bad:?}");
        for pass in ["obstacle", "obstacle_clamp"] {
            assert!(reports.iter().any(|r| r.pass == pass), "{name}: verify compared no `{pass}`");
        }
    }
}

/// Off means off: `[obstacle]` written at its defaults and no `[[obstacles]]`
/// give the run of the scenario without them, bit for bit (positions,
/// velocities, alerts after 150 steps, and the scenario itself).
#[test]
fn obstacle_tables_at_their_off_values_change_nothing() {
    let base = std::fs::read_to_string(scenario_path("barrier.toml")).unwrap();
    let with = format!(
        "obstacles = []\n{base}\n[obstacle]\nc1 = 20.0\nc2 = 2.0\nd_beta = 4.0\nr_beta = 6.0\nh = 0.2\neps = 0.1\n"
    );
    let path = std::path::Path::new("barrier.toml");
    let a = Scenario::from_toml(&base, path, &[]).unwrap();
    let b = Scenario::from_toml(&with, path, &[]).unwrap_or_else(|e| panic!("{e}"));
    assert_eq!(a, b);
    assert_eq!(toml::to_string(&a).unwrap(), toml::to_string(&b).unwrap(), "the written scenario keeps its bytes");
    let (mut x, mut y) = (CpuSim::new(&a), CpuSim::new(&b));
    for _ in 0..150 {
        x.step();
        y.step();
    }
    let bits = |s: &CpuSim| {
        let a = &s.agents;
        (a.pos.iter().map(|p| p.to_array().map(f32::to_bits)).collect::<Vec<_>>(), a.alert.clone())
    };
    assert_eq!(bits(&x), bits(&y));
}

/// A bad obstacle is refused naming its key and what is allowed.
#[test]
fn bad_obstacles_are_refused_naming_the_key() {
    let refuse = |text: &str, key: &str, says: &str| {
        let e = Scenario::from_toml(text, std::path::Path::new("bad.toml"), &[]).expect_err(text);
        let msg = e.to_string();
        assert!(matches!(e, Error::Invalid { .. }), "{msg}");
        assert!(msg.contains(key) && msg.contains(says), "{text}\n-> {msg}");
    };
    refuse(
        "[[obstacles]]\nshape = \"disc\"\ncenter = [1.0, 2.0]\n",
        "obstacles[0].radius",
        "a disc takes center and radius",
    );
    refuse(
        "[[obstacles]]\nshape = \"disc\"\ncenter = [1.0, 2.0]\nradius = 1.0\nmin = [0.0, 0.0]\n",
        "obstacles[0].min",
        "absent",
    );
    refuse("[[obstacles]]\nshape = \"disc\"\ncenter = [1.0, 2.0]\nradius = -1.0\n", "obstacles[0].radius", "(0");
    refuse(
        "[[obstacles]]\nshape = \"polygon\"\nvertices = [[0.0, 0.0], [4.0, 0.0], [1.0, 1.0], [0.0, 4.0]]\n",
        "obstacles[0].vertices",
        "convex",
    );
    refuse(
        "[[obstacles]]\nshape = \"polygon\"\nvertices = [[0.0, 0.0], [1.0, 1.0], [2.0, 2.0]]\n",
        "obstacles[0].vertices",
        "line",
    );
    refuse("[[obstacles]]\nshape = \"segment\"\na = [1.0, 1.0]\nb = [1.0, 1.0]\n", "obstacles[0].b", "other than");
    refuse("[[obstacles]]\nshape = \"box\"\nmin = [0.0, 2.0]\nmax = [1.0, 1.0]\n", "obstacles[0].max", "above `min`");
    refuse(
        "dim = 3\n[[obstacles]]\nshape = \"segment\"\na = [0.0, 0.0, 0.0]\nb = [1.0, 0.0, 0.0]\n",
        "obstacles[0].shape",
        "dim = 3",
    );
    refuse(
        "[[obstacles]]\nshape = \"disc\"\ncenter = [1.0, 2.0, 3.0]\nradius = 1.0\n",
        "obstacles[0].center",
        "exactly 2",
    );
    refuse("[obstacle]\nr_beta = 1.0\n", "obstacle.r_beta", "");
}
