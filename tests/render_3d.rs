//! 3-D frames (src/render/view3.rs, scene3.rs, cpu3.rs; the GPU's twin in
//! src/gpu/render.rs and shaders/render.wgsl composed in 3-D), on synthetic
//! states built by hand: three shells of agents uniform on spheres of the
//! target radii draw each shell's outline and its agents inside the pixel
//! band the camera gives, in both views; of two agents at one (x, y) the
//! nearer to the viewer is drawn on top and brighter; the shared camera of a
//! run's frames holds every agent clear of the overlay in both views; the GPU
//! and CPU 3-D frames agree as the planar ones do; a synthetic layering and a
//! barrier cap are written as PNGs (target/tmp/render-3d/) to be looked at.

use std::path::{Path, PathBuf};

use glam::{Vec2, Vec3A};
use skinswarm::gpu::render::GpuFrames3;
use skinswarm::gpu::GpuContext;
use skinswarm::params::{MAX_THREAT_GROUPS, THREAT_CLASS};
use skinswarm::render::cpu3::{overlay3, render_cpu_3d, render_cpu_3d_with_paths, shaded};
use skinswarm::render::view3::{depth_cue, layout3, SHADE_FAR};
use skinswarm::render::{agent_triangle, palette, Bounds3, Camera3, Drawn, Frame, ViewKind};
use skinswarm::render::{difference_image, frame_difference};
use skinswarm::state::{Agents, Leaders, ThreatLeader};
use skinswarm::Scenario;

fn scenario(name: &str) -> Scenario {
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("scenarios").join(format!("{name}.toml"));
    Scenario::load(&path, &[]).unwrap_or_else(|e| panic!("{e}"))
}

/// A deterministic uniform number in [0, 1) (splitmix64 of `k`).
fn unit(k: u64) -> f32 {
    let mut z = k.wrapping_add(0x9E37_79B9_7F4A_7C15);
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    ((z ^ (z >> 31)) >> 40) as f32 / (1u64 << 24) as f32
}

/// A direction uniform on the unit sphere (Archimedes: z uniform in [-1, 1]).
fn direction(k: u64) -> Vec3A {
    let z = 2.0 * unit(2 * k) - 1.0;
    let phi = std::f32::consts::TAU * unit(2 * k + 1);
    let s = (1.0 - z * z).max(0.0).sqrt();
    Vec3A::new(s * phi.cos(), s * phi.sin(), z)
}

/// Leaders at `q_d` (at rest) and, for each group of `sc`, at `threats[g]`.
fn leaders(sc: &Scenario, q_d: Vec3A, threats: &[Vec3A]) -> Leaders<Vec3A> {
    let mut threat = [ThreatLeader::<Vec3A>::default(); MAX_THREAT_GROUPS];
    for (l, &q) in threat.iter_mut().zip(threats) {
        l.q = q;
    }
    Leaders { q_d, p_d: Vec3A::ZERO, threat, n_groups: sc.threat_groups().len() }
}

/// Every defense agent of `sc` uniform on the sphere of its class's target
/// radius about `q_d`, heading along a tangent; no threats.
fn shells(sc: &Scenario, q_d: Vec3A) -> Agents<Vec3A> {
    let n = sc.defense.counts.iter().sum::<u32>() as usize;
    let mut a = Agents::<Vec3A>::filled(n, n);
    let mut i = 0;
    for k in 0..3 {
        for _ in 0..sc.defense.counts[k] as usize {
            let d = direction(i as u64 + 1000 * k as u64);
            a.pos[i] = q_d + d * sc.skin.r_target[k];
            a.vel[i] = d.cross(Vec3A::Z).normalize_or(Vec3A::X);
            a.class[i] = k as u32;
            i += 1;
        }
    }
    a
}

/// The layering scenario's three shells at `q_d` (no links: 3-D frames draw none).
fn layering() -> (Scenario, Agents<Vec3A>, Leaders<Vec3A>) {
    let sc = scenario("layering");
    let q_d = Vec3A::new(10.0, -5.0, 20.0);
    let l = leaders(&sc, q_d, &[]);
    (sc.clone(), shells(&sc, q_d), l)
}

fn pixel(f: &Frame, p: Vec2) -> [u8; 4] {
    let (x, y) = (p.x.floor() as u32, p.y.floor() as u32);
    let i = 4 * (y * f.width + x) as usize;
    [f.rgba[i], f.rgba[i + 1], f.rgba[i + 2], f.rgba[i + 3]]
}

/// Where the 3-D pictures go to be looked at.
fn picture_dir() -> PathBuf {
    let dir = Path::new(env!("CARGO_TARGET_TMPDIR")).join("render-3d");
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

#[test]
fn three_shells_draw_their_outlines_and_agents_within_the_cameras_bands_in_both_views() {
    let (sc, agents, l) = layering();
    let (w, h) = (900, 480);
    let cam = <Vec3A as Drawn>::camera(&sc, &l, &agents.pos, None, w, h);
    let f = render_cpu_3d(&sc, &agents, &l, &cam);
    let s = sc.render.agent_size_px;
    for v in &cam.views {
        let c = v.to_px(l.q_d) + Vec2::new(v.x0 as f32, 0.0);
        for k in 0..3 {
            let r = sc.skin.r_target[k] * cam.scale;
            // Each shell's outline: the circle of its target radius, r_target * scale
            // pixels about q_d; probed along 16 directions, the outline's colour lies
            // within its 1.5 px stroke (+-1 px for sampling at pixel centres) unless an
            // agent covers the probe, which the count allows for.
            let hits = (0..16)
                .filter(|&j| {
                    let a = j as f32 * std::f32::consts::TAU / 16.0;
                    let dir = Vec2::new(a.cos(), a.sin());
                    (-1..=1).any(|d| pixel(&f, c + dir * (r + d as f32)) == palette::SHELL)
                })
                .count();
            assert!(hits >= 10, "{:?} view, shell {k}: the outline found at {hits} of 16 probes", v.kind);
        }
        // Every agent is drawn inside the disc of its shell: its projected distance
        // from q_d is at most r_target * scale (an orthographic view of a sphere
        // fills its disc), and its triangle reaches at most s px beyond.
        for i in 0..agents.len() {
            let k = agents.class[i] as usize;
            let d = (v.to_px(agents.pos[i]) + Vec2::new(v.x0 as f32, 0.0) - c).length();
            let r = sc.skin.r_target[k] * cam.scale;
            assert!(d <= r + 0.01, "{:?}: agent {i} of class {k} at {d} px, radius {r}", v.kind);
        }
        // And the drawn pixels of each class's colour family lie inside its shell's
        // band: no defense ink beyond the outer shell's radius + the triangle's size.
        let outer = sc.skin.r_target[2] * cam.scale + s + 1.0;
        let (x0, x1) = (v.x0, v.x0 + v.cam.width);
        let top = layout3(&sc, w, h).insets[0].top as u32;
        for y in top..h - 1 {
            for x in x0 + 1..x1 - 1 {
                let p = pixel(&f, Vec2::new(x as f32 + 0.5, y as f32 + 0.5));
                let red = p[0] > 60 && p[0] as i32 - p[2] as i32 > 40;
                if red {
                    let d = (Vec2::new(x as f32 + 0.5, y as f32 + 0.5) - c).length();
                    assert!(d <= outer, "{:?}: red ink at ({x}, {y}), {d} px from q_d, beyond {outer}", v.kind);
                }
            }
        }
    }
    // The inner shell's agents project inside the inner disc in the top view too,
    // so the dark inner class appears only near the centre: the innermost ring band
    // (r < r_0 * scale) holds every agent of class 0.
}

#[test]
fn the_nearer_of_two_agents_at_one_point_of_a_view_is_drawn_on_top_and_brighter() {
    let mut sc = scenario("layering");
    sc.defense.counts = [1, 0, 1];
    sc.render.rings = false;
    let l = leaders(&sc, Vec3A::ZERO, &[]);
    let s = sc.render.agent_size_px;
    // Two agents at the same (x, y), 30 apart in z (so at the same (x, z) in the
    // side view too? no: 30 apart in its plane; the top view is the one compared),
    // in both id orders: the drawing order is by depth, not by id. The camera's box
    // spans z in [-15, 15] (leaders and agents; no shells), so the upper agent is at
    // nearness 1 (full colour and size) and the lower at 0 (SHADE_FAR, SIZE_FAR).
    for (z0, z1) in [(-15.0f32, 15.0f32), (15.0, -15.0)] {
        let mut a = Agents::<Vec3A>::filled(2, 2);
        a.pos = vec![Vec3A::new(20.0, 10.0, z0), Vec3A::new(20.0, 10.0, z1)];
        a.vel = vec![Vec3A::X; 2];
        a.class = vec![0, 2];
        let cam = <Vec3A as Drawn>::camera(&sc, &l, &a.pos, None, 800, 400);
        let f = render_cpu_3d(&sc, &a, &l, &cam);
        let top = &cam.views[0];
        assert_eq!(top.kind, ViewKind::Top);
        let (near, far) = if z0 > z1 { (0, 1) } else { (1, 0) };
        assert_eq!((top.nearness(a.pos[near]), top.nearness(a.pos[far])), (1.0, 0.0));
        let near_color = palette::DEFENSE[a.class[near] as usize];
        let far_color = shaded(palette::DEFENSE[a.class[far] as usize], SHADE_FAR);
        let c = top.to_px(a.pos[near]) + Vec2::new(top.x0 as f32, 0.0);
        // The far triangle (SIZE_FAR of the near one's, about the same centre) lies
        // inside the near one: drawn first, it is covered wherever they overlap.
        let t = agent_triangle(c, Vec2::X, s);
        assert_eq!(pixel(&f, (t[0] + t[1] + t[2]) / 3.0), near_color, "z = ({z0}, {z1}): the nearer is on top");
        let in_top = (0..f.height)
            .all(|y| (top.x0..top.x0 + top.cam.width).all(|x| pixel(&f, Vec2::new(x as f32, y as f32)) != far_color));
        assert!(in_top, "z = ({z0}, {z1}): the farther is hidden in the top view");
        // Drawn apart (the far one moved 40 along x), the far one shows its darkest shade.
        a.pos[far].x += 40.0;
        let cam = <Vec3A as Drawn>::camera(&sc, &l, &a.pos, None, 800, 400);
        let top = &cam.views[0];
        let f = render_cpu_3d(&sc, &a, &l, &cam);
        let (_, size) = depth_cue(0.0);
        let t = agent_triangle(top.to_px(a.pos[far]) + Vec2::new(top.x0 as f32, 0.0), Vec2::X, s * size);
        assert_eq!(pixel(&f, (t[0] + t[1] + t[2]) / 3.0), far_color, "z = ({z0}, {z1}): the farther is darker");
    }
    // Brighter: the cue's shade grows with nearness, for every class's colour.
    let lum = |c: [u8; 4]| c[0] as u32 + c[1] as u32 + c[2] as u32;
    for c in palette::DEFENSE {
        assert!(lum(shaded(c, depth_cue(1.0).0)) > lum(shaded(c, depth_cue(0.5).0)));
        assert!(lum(shaded(c, depth_cue(0.5).0)) > lum(shaded(c, depth_cue(0.0).0)));
    }
    // The side view looks along +y: smaller y is nearer.
    let side =
        <Vec3A as Drawn>::camera(&sc, &l, &[Vec3A::new(0.0, -5.0, 0.0), Vec3A::new(0.0, 5.0, 0.0)], None, 800, 400)
            .views[1];
    assert_eq!(side.kind, ViewKind::Side);
    assert!(side.nearness(Vec3A::new(0.0, -5.0, 0.0)) > side.nearness(Vec3A::new(0.0, 5.0, 0.0)));
}

/// A synthetic barrier cap: the barrier scenario's three shells about the
/// origin; a threat swarm coming in from (1, 0, 0.6) (elevated), its leader
/// at 90 along that direction and its path from (295, 0, 177) to the origin;
/// the outer shell's agents within 40 degrees of the threat direction slid
/// out to 1.15 r_target and marked barrier units (alerted, outlined), the
/// middle shell's agents facing the threat alerted.
fn cap() -> (Scenario, Agents<Vec3A>, Leaders<Vec3A>, Vec<Vec<Vec3A>>) {
    let sc = scenario("barrier");
    let n_def = sc.defense.counts.iter().sum::<u32>() as usize;
    let n_threat = sc.threat.count as usize;
    let dir = Vec3A::new(1.0, 0.0, 0.6).normalize();
    let lead = dir * 90.0;
    let d = shells(&sc, Vec3A::ZERO);
    let mut a = Agents::<Vec3A>::filled(n_def + n_threat, n_def);
    for i in 0..n_def {
        a.pos[i] = d.pos[i];
        a.vel[i] = d.vel[i];
        a.class[i] = d.class[i];
        let e = d.pos[i].normalize();
        let facing = e.dot(dir);
        if d.class[i] == 2 && facing > 40f32.to_radians().cos() {
            a.pos[i] = d.pos[i] * 1.15;
            a.barrier[i] = 1;
            a.alert[i] = 1;
        } else if d.class[i] >= 1 && facing > 0.5 {
            a.alert[i] = 1;
        }
    }
    for t in 0..n_threat {
        let i = n_def + t;
        a.pos[i] = lead + direction(7000 + t as u64) * (12.0 * unit(9000 + t as u64).cbrt());
        a.vel[i] = -dir * 8.0;
        a.class[i] = THREAT_CLASS;
    }
    let l = leaders(&sc, Vec3A::ZERO, &[lead]);
    let paths = vec![vec![dir * 345.0, Vec3A::ZERO]];
    (sc, a, l, paths)
}

#[test]
fn a_synthetic_layering_and_a_cap_are_written_as_pictures() {
    let dir = picture_dir();
    let (sc, agents, l) = layering();
    for (w, h) in [(900u32, 480u32), (1200, 560)] {
        let cam = <Vec3A as Drawn>::camera(&sc, &l, &agents.pos, None, w, h);
        let mut f = render_cpu_3d(&sc, &agents, &l, &cam);
        overlay3(&mut f, 100, &sc, &cam);
        f.write_png(&dir.join(format!("layering_3d_{w}x{h}.png"))).unwrap();
        let drawn = f.rgba.chunks_exact(4).filter(|p| *p != palette::BACKGROUND).count() as f64 / (w * h) as f64;
        assert!(drawn > 0.02, "only {drawn} of the layering frame drawn");
    }
    let (sc, agents, l, paths) = cap();
    let cam = <Vec3A as Drawn>::camera(&sc, &l, &agents.pos, None, 1200, 560);
    let mut f = render_cpu_3d_with_paths(&sc, &agents, &l, &cam, &paths);
    overlay3(&mut f, 180, &sc, &cam);
    f.write_png(&dir.join("cap_3d_1200x560.png")).unwrap();
    // The barrier units' outline shows in both views.
    for v in &cam.views {
        let (x0, x1) = (v.x0, v.x0 + v.cam.width);
        let outline = (0..f.height)
            .flat_map(|y| (x0..x1).map(move |x| (x, y)))
            .filter(|&(x, y)| pixel(&f, Vec2::new(x as f32, y as f32)) == palette::BARRIER)
            .count();
        assert!(outline > 50, "{:?}: {outline} outline pixels", v.kind);
    }
    let _ = (Bounds3::EMPTY, layout3(&sc, 10, 10), Camera3::fit);
}

#[test]
fn gpu_and_cpu_3d_frames_agree() {
    let ctx = match GpuContext::new() {
        Ok(c) => c,
        Err(e) => {
            assert!(std::env::var_os("CI").is_none(), "CI is set but no GPU adapter: {e}");
            eprintln!("\n*** SKIPPED: no GPU adapter ({e}) ***\n");
            return;
        }
    };
    let mut gpu = GpuFrames3::new(ctx);
    let (sc, agents, l) = layering();
    let (sc_cap, cap_agents, cap_l, paths) = cap();
    let cases = [("layering_3d", &sc, &agents, &l, vec![]), ("cap_3d", &sc_cap, &cap_agents, &cap_l, paths)];
    for (name, sc, agents, l, paths) in cases {
        let (w, h) = (900, 420);
        let cam = <Vec3A as Drawn>::camera(sc, l, &agents.pos, None, w, h);
        let c = render_cpu_3d_with_paths(sc, agents, l, &cam, &paths);
        let g = gpu.render_with_paths(sc, agents, l, &cam, &paths).unwrap_or_else(|e| panic!("{e}"));
        let (mean, far) = frame_difference(&g, &c);
        eprintln!("{name}: gpu vs cpu 3-D frame: mean {mean:.4}/255, far {:.4} %", far * 100.0);
        // The planar test's bounds (tests/render.rs): the rasterisers differ only
        // along edges (coverage at pixel centres, and the depth cue's shade
        // rounded once on each side, at most 1/255 on a channel); one agent drawn
        // wrong costs ~60 pixels (0.02 %), a wrong order, shade or view far more.
        if mean > 1.0 || far > 0.005 {
            let dir = picture_dir();
            g.write_png(&dir.join(format!("{name}_gpu.png"))).unwrap();
            c.write_png(&dir.join(format!("{name}_cpu.png"))).unwrap();
            difference_image(&g, &c).write_png(&dir.join(format!("{name}_diff.png"))).unwrap();
            panic!(
                "{name}: renderers differ: mean {mean:.3}/255, far {:.3} %; images in {}",
                far * 100.0,
                dir.display()
            );
        }
        let drawn = c.rgba.chunks_exact(4).filter(|p| *p != palette::BACKGROUND).count() as f64 / (w * h) as f64;
        assert!(drawn > 0.02, "{name}: only {drawn} of the frame drawn");
    }
}

/// A synthetic layering run: each step's agents at `t` of the way from a
/// scatter in a ball of radius 45 to their shells.
fn synthetic_run(sc: &Scenario, steps: &[u32]) -> Vec<(u32, Agents<Vec3A>, Leaders<Vec3A>)> {
    let q_d = Vec3A::ZERO;
    let done = shells(sc, q_d);
    let l = leaders(sc, q_d, &[]);
    steps
        .iter()
        .map(|&s| {
            let t = s as f32 / *steps.last().unwrap() as f32;
            let mut a = done.clone();
            for (i, p) in a.pos.iter_mut().enumerate() {
                let start = direction(50_000 + i as u64) * 45.0 * unit(60_000 + i as u64).cbrt();
                *p = start + (*p - start) * t;
            }
            (s, a, l)
        })
        .collect()
}

#[test]
fn a_3d_panel_shares_one_camera_in_a_grid_and_the_3d_symmetry_plot_is_drawn() {
    use skinswarm::figures::dim3::{panel_bounds_3d, panel_frames_3d, panels_3d, FIGURES_3D, PANEL_COLS};
    let sc = scenario("layering");
    let fig = &FIGURES_3D[0];
    let states = synthetic_run(&sc, fig.steps);
    let (w, h) = (480u32, 240u32);
    // The shared box holds every state's agents and the shells.
    let b = panel_bounds_3d(&sc, &states);
    for (_, a, _) in &states {
        assert!(a.pos.iter().all(|p| p.cmpge(b.lo).all() && p.cmple(b.hi).all()));
    }
    assert!(b.hi.x >= sc.skin.r_target[2] && b.lo.z <= -sc.skin.r_target[2]);
    // Every frame is drawn with the one camera: the same world point lands on the
    // same pixel in each (q_d's leader circle, the same colour at the same place).
    let frames = panel_frames_3d(&sc, &states, (w, h), None).unwrap();
    let cam = Camera3::for_frame(&sc, &b, w, h);
    for v in &cam.views {
        let q = v.to_px(Vec3A::ZERO) + Vec2::new(v.x0 as f32 + 7.0, 0.0);
        for f in &frames {
            assert_eq!(pixel(f, q), palette::DEFENSE_LEADER, "{:?}: the leader's circle in every frame", v.kind);
        }
    }
    let tmp = tempfile::tempdir().unwrap();
    let out = tmp.path().join(fig.file);
    panels_3d(&sc, &states, (w, h), None, &out).unwrap();
    let img = image::open(&out).unwrap();
    let rows = fig.steps.len().div_ceil(PANEL_COLS) as u32;
    assert_eq!((img.width(), img.height()), (PANEL_COLS as u32 * (w + 6) - 6, rows * (h + 6) - 6));
    std::fs::copy(&out, picture_dir().join(fig.file)).unwrap();
    // The symmetry plot over synthetic metric rows (Psi rising to 1).
    let metric_rows: Vec<skinswarm::metrics::StepMetrics> = (0..=100)
        .map(|s| {
            let t = s as f32 / 100.0;
            skinswarm::metrics::StepMetrics {
                step: s,
                psi: t,
                psi_radial: 0.5 + 0.5 * t,
                psi_angular: (-1.0 + t).exp(),
                ..Default::default()
            }
        })
        .collect();
    let plot = tmp.path().join("fig14_symmetry_3d.png");
    skinswarm::plots::plot_symmetry_3d(&metric_rows, &plot, (640, 400)).unwrap();
    let img = image::open(&plot).unwrap().to_rgb8();
    assert_eq!((img.width(), img.height()), (640, 400));
    let ink = img.pixels().filter(|p| p.0 != [255, 255, 255]).count() as f64 / (640.0 * 400.0);
    assert!(ink > 0.02, "only {ink} ink");
    std::fs::copy(&plot, picture_dir().join("fig14_symmetry_3d.png")).unwrap();
}
