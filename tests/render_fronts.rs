//! Frames of several threat groups and barrier clusters (issue 13): each group
//! has its own shade of blue and each cluster its own outline, group 0 and
//! cluster 1 keeping the one-group colours; the CPU frame shows them at their
//! agents; the legend names the groups only when there are several; the GPU
//! and CPU renderers agree on a two-group frame with several clusters.

mod common;

use glam::Vec2;
use skinswarm::gpu::GpuSim;
use skinswarm::params::{Analysis, MAX_CLUSTERS, MAX_THREAT_GROUPS, OUTER, THREAT_CLASS};
use skinswarm::render::cpu::render_cpu;
use skinswarm::render::overlay::legend_entries;
use skinswarm::render::{
    agent_triangle, barrier_outline, frame_camera, frame_difference, palette, threat_color, Frame,
};
use skinswarm::state::{Agents, Leaders};
use skinswarm::Scenario;

fn two_fronts() -> Scenario {
    Scenario::load(&common::scenario_path("two_fronts.toml"), &[]).unwrap_or_else(|e| panic!("{e}"))
}

/// The largest channel difference of two colours.
fn distance(a: [u8; 4], b: [u8; 4]) -> u8 {
    (0..3).map(|c| a[c].abs_diff(b[c])).max().unwrap()
}

fn pixel(f: &Frame, p: Vec2) -> [u8; 4] {
    let i = 4 * (p.y.floor() as u32 * f.width + p.x.floor() as u32) as usize;
    [f.rgba[i], f.rgba[i + 1], f.rgba[i + 2], f.rgba[i + 3]]
}

#[test]
fn group_and_cluster_colours_are_distinct_and_the_first_keep_the_one_group_colours() {
    // The one-group colours of the frames before issue 13: threat [30, 70, 220], outline [20, 20, 20].
    assert_eq!(palette::THREAT_GROUPS[0], [30, 70, 220, 255]);
    assert_eq!(palette::BARRIER_CLUSTERS[0], [20, 20, 20, 255]);
    assert_eq!(threat_color(0), palette::THREAT);
    assert_eq!(barrier_outline(1), Some(palette::BARRIER));
    assert_eq!(barrier_outline(0), None, "0 is not a barrier unit");
    // Every group is a shade of blue (blue its largest channel), and the
    // groups differ by at least 90 of 255 in some channel (the palette's
    // stated spacing; the alerted-vs-class test asks 100 of different hues).
    for (g, c) in palette::THREAT_GROUPS.iter().enumerate() {
        assert!(c[2] > c[0] && c[2] > c[1], "group {g}: {c:?} is not blue");
        assert_eq!(threat_color(g as u32), *c);
        for d in &palette::THREAT_GROUPS[g + 1..] {
            assert!(distance(*c, *d) >= 90, "{c:?} vs {d:?}");
        }
        // Unlike any defense colour, plain or alerted, by the 100 the alerted test asks.
        for f in palette::DEFENSE.iter().chain(&palette::ALERTED) {
            assert!(distance(*c, *f) >= 100, "group {g} {c:?} vs {f:?}");
        }
    }
    // Cluster outlines: 90 apart from each other (the palette's stated
    // spacing), dark (no channel above 140; the pink and gold fills have one of 250 or more),
    // and 100 from the fills they rim: barrier units are of the outer class,
    // plain or alerted.
    for (k, c) in palette::BARRIER_CLUSTERS.iter().enumerate() {
        assert_eq!(barrier_outline(k as u32 + 1), Some(*c));
        assert!(c[..3].iter().all(|&x| x <= 140), "cluster {} {c:?} is not dark", k + 1);
        for d in &palette::BARRIER_CLUSTERS[k + 1..] {
            assert!(distance(*c, *d) >= 90, "{c:?} vs {d:?}");
        }
        for f in [palette::DEFENSE[OUTER], palette::ALERTED[OUTER]] {
            assert!(distance(*c, f) >= 100, "cluster {} {c:?} vs {f:?}", k + 1);
        }
    }
    // Out of range values take the last shade, as the shader clamps them.
    assert_eq!(threat_color(MAX_THREAT_GROUPS as u32), palette::THREAT_GROUPS[MAX_THREAT_GROUPS - 1]);
    assert_eq!(barrier_outline(MAX_CLUSTERS as u32 + 1), Some(palette::BARRIER_CLUSTERS[MAX_CLUSTERS - 1]));
}

/// A small state of two_fronts: one barrier unit per cluster (barrier values
/// 1..=MAX_CLUSTERS, outer class, 20 apart on a row) and one threat of each of the two groups.
fn known_state() -> (Scenario, Agents, Leaders) {
    let mut sc = two_fronts();
    sc.defense.counts = [0, 0, MAX_CLUSTERS as u32];
    sc.render.links = false;
    sc.render.rings = false;
    sc.render.camera_center = Some([0.0, 0.0].into());
    sc.render.camera_width = 200.0;
    let mut pos: Vec<Vec2> = (0..MAX_CLUSTERS).map(|k| Vec2::new(-45.0 + 30.0 * k as f32, 0.0)).collect();
    pos.extend([Vec2::new(0.0, 50.0), Vec2::new(0.0, -50.0)]);
    let n = pos.len();
    let mut barrier: Vec<u32> = (1..=MAX_CLUSTERS as u32).collect();
    barrier.extend([0, 0]);
    let mut class = vec![2; MAX_CLUSTERS];
    class.extend([THREAT_CLASS, THREAT_CLASS + 1]);
    let agents = Agents { pos, vel: vec![Vec2::X; n], class, barrier, ..Agents::filled(n, MAX_CLUSTERS) };
    let mut leaders = Leaders::initial(&sc);
    leaders.q_d = Vec2::new(0.0, -80.0);
    (sc, agents, leaders)
}

#[test]
fn a_cpu_frame_draws_each_group_in_its_shade_and_each_cluster_in_its_outline() {
    let (sc, agents, leaders) = known_state();
    let cam = frame_camera(&sc, &leaders, &agents.pos, None, 400, 300);
    let f = render_cpu(&sc, &agents, &leaders, &cam);
    let s = sc.render.agent_size_px;
    for i in 0..agents.len() {
        let t = agent_triangle(cam.to_px(agents.pos[i]), agents.vel[i], s);
        let fill =
            if i < agents.n_defense { palette::DEFENSE[2] } else { threat_color(agents.class[i] - THREAT_CLASS) };
        assert_eq!(pixel(&f, (t[0] + t[1] + t[2]) / 3.0), fill, "agent {i}");
    }
    for k in 0..MAX_CLUSTERS {
        // Just behind the triangle's back edge (at 0.6 s): the outline (back edge at 0.6 * 1.7 s).
        let behind = cam.to_px(agents.pos[k]) - Vec2::new(0.85 * s, 0.0);
        assert_eq!(pixel(&f, behind), palette::BARRIER_CLUSTERS[k], "cluster {}", k + 1);
    }
}

#[test]
fn the_legend_names_the_groups_only_when_there_are_several() {
    let labels = |sc: &Scenario| legend_entries(sc).into_iter().map(|e| (e.label, e.color)).collect::<Vec<_>>();
    let mut sc = two_fronts();
    let l = labels(&sc);
    assert!(l.contains(&("threat group 0", palette::THREAT_GROUPS[0])), "{l:?}");
    assert!(l.contains(&("threat group 1", palette::THREAT_GROUPS[1])), "{l:?}");
    assert!(!l.iter().any(|(n, _)| *n == "threat" || n.contains("cluster")), "{l:?}");
    // The clustered analysis: one line per cluster it may form, in its outline.
    sc.response.analysis = Analysis::Clustered;
    sc.response.max_clusters = 3;
    let e = legend_entries(&sc);
    let clusters: Vec<_> = e.iter().filter(|e| e.label.contains("barrier")).map(|e| (e.label, e.outline)).collect();
    let want: Vec<_> = (0..3).map(|k| Some(palette::BARRIER_CLUSTERS[k])).collect();
    assert_eq!(clusters.iter().map(|c| c.1).collect::<Vec<_>>(), want, "{clusters:?}");
    assert_eq!(clusters[2].0, "barrier, cluster 3");
    // One group: the one-group legend, as before issue 13.
    let one = Scenario::load(&common::scenario_path("barrier.toml"), &[]).unwrap();
    let l = labels(&one);
    assert_eq!(l.iter().filter(|(n, _)| n.starts_with("threat")).collect::<Vec<_>>(), [&("threat", palette::THREAT)]);
}

#[test]
fn gpu_and_cpu_renderers_agree_on_two_groups_and_several_clusters() {
    let Some(ctx) = common::context() else { return };
    // Step 150 of two_fronts: both swarms in view, rings, links, alerts and
    // barrier units; the barrier units are then spread over every cluster
    // (value 1 + i mod MAX_CLUSTERS) so that every outline shade is drawn.
    let sc = two_fronts();
    let mut sim = skinswarm::cpu::CpuSim::new(&sc);
    for _ in 0..150 {
        sim.step();
    }
    let mut agents = sim.agents.clone();
    let mut units = 0;
    for i in 0..agents.n_defense {
        if agents.barrier[i] != 0 {
            agents.barrier[i] = 1 + (units % MAX_CLUSTERS) as u32;
            units += 1;
        }
    }
    assert!(units >= 2 * MAX_CLUSTERS, "only {units} barrier units at step 150");
    let mut gpu = GpuSim::from_state(&sc, agents.clone(), sim.leaders(), ctx).unwrap_or_else(|e| panic!("{e}"));
    let (w, h) = (640, 480);
    let cam = frame_camera(&sc, &sim.leaders(), &agents.pos, None, w, h);
    let g = gpu.render(&cam).unwrap_or_else(|e| panic!("{e}"));
    let c = render_cpu(&sc, &agents, &sim.leaders(), &cam);
    let (mean, far) = frame_difference(&g, &c);
    eprintln!("two groups, gpu vs cpu frame: mean {mean:.4}/255, far {:.4} %", far * 100.0);
    // The tolerance of tests/render.rs (edges only: the rasterisers' coverage
    // rules at pixel centres); a group or cluster in a wrong shade moves
    // dozens of agents' pixels by 80 or more, far beyond it.
    assert!(mean <= 1.0 && far <= 0.005, "renderers differ: mean {mean:.3}/255, far {:.3} %", far * 100.0);
    // Each group's shade and each cluster's outline is in both frames, on
    // about as many pixels: the frame-wide tolerance above cannot see one
    // cluster's few rims in a wrong shade (~50 pixels a unit), a count can.
    // 5 %: the renderers' edge differences, measured on lavapipe at most
    // 0.45 % of a colour's pixels (2 of 444); a wrong shade moves all of them.
    let count = |f: &Frame, colour: &[u8; 4]| f.rgba.chunks_exact(4).filter(|p| p == colour).count() as f64;
    for colour in palette::THREAT_GROUPS[..2].iter().chain(&palette::BARRIER_CLUSTERS) {
        let (nc, ng) = (count(&c, colour), count(&g, colour));
        assert!(nc >= 20.0, "{colour:?}: {nc} pixels");
        assert!((ng - nc).abs() <= 0.05 * nc, "{colour:?}: gpu {ng} pixels, cpu {nc}");
    }
}
