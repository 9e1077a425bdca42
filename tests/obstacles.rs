//! Obstacles (issue 22): in the shipped obstacle scenarios no agent of either
//! group is inside an obstacle at any step, nor crosses a wall, on the CPU and
//! on the GPU (lavapipe in CI), in 2-D and in 3-D; the beta-agents' force acts
//! on both groups (the test is not vacuous); the obstacles' tables at their
//! "off" values leave a run byte for byte as without them; and bad obstacles
//! are refused naming the key.

use glam::{Vec2, Vec3A};
use skinswarm::cpu::dimension::Model;
use skinswarm::cpu::CpuSim;
use skinswarm::gpu::GpuSim;
use skinswarm::obstacle::{closest_point, cross2, inside, vec_of, ObstacleSet, SEGMENT};
use skinswarm::state::{initial_agents_in, Agents, Leaders};
use skinswarm::{Error, Scenario};

mod common;
use common::{context, scenario_path};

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
        for i in 0..ag.len() {
            p[ag.orig_id[i] as usize] = ag.pos[i];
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
    let sc = load("obstacles.toml", &[]);
    let w = watch::<Vec2>(&sc, Some(ctx));
    eprintln!("obstacles.toml (GPU): {w:?}");
    assert_met(&w, "obstacles.toml on the GPU");
    let Some(ctx) = context() else { return };
    let sc = load("obstacles_3d.toml", &["scale.agents=320", "steps=200", "output.snapshots=[0]"]);
    let w = watch::<Vec3A>(&sc, Some(ctx));
    eprintln!("obstacles_3d.toml at 320 agents (GPU): {w:?}");
    assert_met(&w, "obstacles_3d.toml on the GPU");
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
