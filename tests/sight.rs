//! The line-of-sight predicate (src/sight.rs, shaders/sight.wgsl): the answers
//! of constructed configurations (derived by hand), the geometric answer outside
//! the documented band of the lattice on configurations built to straddle every
//! decision edge (tangency, a face, an edge, a wall's line, a wall's end, an end
//! point on a surface), and the same answer from the WGSL twin on the adapter
//! for every one of them, and for copies nudged by one or two ulps.

mod common;

use skinswarm::obstacle::{BALL as KIND_BALL, BOX as KIND_BOX, POLYGON as KIND_POLYGON, SEGMENT as KIND_SEGMENT};
use skinswarm::sight::{occluded_by, query_scale, ERODE};

/// One query: an obstacle (kind, a, b, vertices) and a segment, in `dim` dimensions.
#[derive(Clone, Debug)]
struct Case {
    kind: u32,
    oa: [f32; 4],
    ob: [f32; 4],
    verts: Vec<[f32; 4]>,
    a: [f32; 3],
    b: [f32; 3],
    dim: usize,
    /// The geometric answer where the construction states it (outside the band).
    want: Option<bool>,
}

impl Case {
    fn cpu(&self) -> bool {
        occluded_by(self.kind, &self.oa, &self.ob, &self.verts, &self.a, &self.b, self.dim)
    }
    /// One lattice step of this query, in world units.
    fn step(&self) -> f64 {
        1.0 / query_scale(self.kind, &self.oa, &self.ob, &self.verts, &self.a, &self.b, self.dim) as f64
    }
}

fn p3(v: [f64; 3]) -> [f32; 3] {
    [v[0] as f32, v[1] as f32, v[2] as f32]
}
fn p4(v: [f64; 3], w: f64) -> [f32; 4] {
    [v[0] as f32, v[1] as f32, v[2] as f32, w as f32]
}
fn add(u: [f64; 3], v: [f64; 3], k: f64) -> [f64; 3] {
    [u[0] + k * v[0], u[1] + k * v[1], u[2] + k * v[2]]
}

fn ball(c: [f64; 3], r: f64, a: [f64; 3], b: [f64; 3], dim: usize, want: Option<bool>) -> Case {
    Case { kind: KIND_BALL, oa: p4(c, r), ob: [0.0; 4], verts: vec![], a: p3(a), b: p3(b), dim, want }
}
fn boxed(lo: [f64; 3], hi: [f64; 3], a: [f64; 3], b: [f64; 3], dim: usize, want: Option<bool>) -> Case {
    Case { kind: KIND_BOX, oa: p4(lo, 0.0), ob: p4(hi, 0.0), verts: vec![], a: p3(a), b: p3(b), dim, want }
}
fn wall(w0: [f64; 3], w1: [f64; 3], a: [f64; 3], b: [f64; 3], want: Option<bool>) -> Case {
    Case { kind: KIND_SEGMENT, oa: p4(w0, 0.0), ob: p4(w1, 0.0), verts: vec![], a: p3(a), b: p3(b), dim: 2, want }
}
fn polygon(v: &[[f64; 3]], a: [f64; 3], b: [f64; 3], want: Option<bool>) -> Case {
    let verts = v.iter().map(|&x| p4(x, 0.0)).collect();
    Case { kind: KIND_POLYGON, oa: [0.0; 4], ob: [0.0; 4], verts, a: p3(a), b: p3(b), dim: 2, want }
}

#[test]
fn stated_configurations_give_the_stated_answers() {
    let z = 0.0;
    let cases = [
        // A disc of radius 5 at the origin: through the centre, 1 unit clear of it,
        // from its surface outward, along its tangent from the surface, ending short.
        ball([z; 3], 5.0, [-20.0, 0.0, z], [20.0, 0.0, z], 2, Some(true)),
        ball([z; 3], 5.0, [-20.0, 6.0, z], [20.0, 6.0, z], 2, Some(false)),
        ball([z; 3], 5.0, [5.0, 0.0, z], [40.0, 3.0, z], 2, Some(false)),
        ball([z; 3], 5.0, [0.0, 5.0, z], [30.0, 5.0, z], 2, Some(false)),
        ball([z; 3], 5.0, [-20.0, 0.0, z], [-6.0, 0.0, z], 2, Some(false)),
        // A ball in space: a line passing 4 units from the centre (inside), 5.5 (outside).
        ball([1.0, 2.0, 3.0], 5.0, [-30.0, 2.0, 7.0], [30.0, 2.0, 7.0], 3, Some(true)),
        ball([1.0, 2.0, 3.0], 5.0, [-30.0, 2.0, 8.5], [30.0, 2.0, 8.5], 3, Some(false)),
        // The box [0, 10] x [0, 4]: through it, above it, along its top face, into a
        // corner and out, and from its face outward.
        boxed([z; 3], [10.0, 4.0, z], [-5.0, 2.0, z], [15.0, 2.0, z], 2, Some(true)),
        boxed([z; 3], [10.0, 4.0, z], [-5.0, 5.0, z], [15.0, 5.0, z], 2, Some(false)),
        boxed([z; 3], [10.0, 4.0, z], [-5.0, 4.0, z], [15.0, 4.0, z], 2, Some(false)),
        boxed([z; 3], [10.0, 4.0, z], [-1.0, 2.0, z], [2.0, 5.0, z], 2, Some(true)),
        boxed([z; 3], [10.0, 4.0, z], [10.0, 2.0, z], [30.0, -7.0, z], 2, Some(false)),
        // A box in space: through its middle, and past an edge diagonally 1 unit out.
        boxed([z; 3], [4.0, 4.0, 4.0], [-10.0, 2.0, 2.0], [10.0, 2.0, 2.0], 3, Some(true)),
        boxed([z; 3], [4.0, 4.0, 4.0], [-10.0, 5.0, 5.0], [10.0, 5.0, 5.0], 3, Some(false)),
        // A wall from (0, -5) to (0, 5): crossed, passed beyond its end, touched at
        // its end, run along, and ended on.
        wall([0.0, -5.0, z], [0.0, 5.0, z], [-10.0, 1.0, z], [10.0, -2.0, z], Some(true)),
        wall([0.0, -5.0, z], [0.0, 5.0, z], [-10.0, 6.0, z], [10.0, 6.0, z], Some(false)),
        wall([0.0, -5.0, z], [0.0, 5.0, z], [-10.0, 5.0, z], [10.0, 5.0, z], Some(false)),
        wall([0.0, -5.0, z], [0.0, 5.0, z], [0.0, -20.0, z], [0.0, 20.0, z], Some(false)),
        wall([0.0, -5.0, z], [0.0, 5.0, z], [-10.0, 0.0, z], [0.0, 0.0, z], Some(false)),
        // A triangle, counter-clockwise and clockwise: through it, past its apex.
        polygon(&[[0.0, 0.0, z], [10.0, 0.0, z], [5.0, 8.0, z]], [-5.0, 3.0, z], [15.0, 3.0, z], Some(true)),
        polygon(&[[5.0, 8.0, z], [10.0, 0.0, z], [0.0, 0.0, z]], [-5.0, 3.0, z], [15.0, 3.0, z], Some(true)),
        polygon(&[[0.0, 0.0, z], [10.0, 0.0, z], [5.0, 8.0, z]], [-5.0, 9.0, z], [15.0, 9.0, z], Some(false)),
        // Along its base, and from its base outward.
        polygon(&[[0.0, 0.0, z], [10.0, 0.0, z], [5.0, 8.0, z]], [-5.0, 0.0, z], [15.0, 0.0, z], Some(false)),
        polygon(&[[0.0, 0.0, z], [10.0, 0.0, z], [5.0, 8.0, z]], [5.0, 0.0, z], [5.0, -20.0, z], Some(false)),
    ];
    for c in &cases {
        assert_eq!(Some(c.cpu()), c.want, "{c:?}");
        // The predicate does not depend on the direction of the segment.
        let mut r = c.clone();
        (r.a, r.b) = (c.b, c.a);
        assert_eq!(Some(r.cpu()), c.want, "reversed: {c:?}");
    }
}

/// A small deterministic generator (xorshift64*), uniform in [0, 1).
struct Rng(u64);
impl Rng {
    fn next(&mut self) -> f64 {
        self.0 ^= self.0 >> 12;
        self.0 ^= self.0 << 25;
        self.0 ^= self.0 >> 27;
        (self.0.wrapping_mul(0x2545_f491_4f6c_dd1d) >> 11) as f64 / (1u64 << 53) as f64
    }
    fn range(&mut self, lo: f64, hi: f64) -> f64 {
        lo + (hi - lo) * self.next()
    }
    fn unit(&mut self, dim: usize) -> [f64; 3] {
        loop {
            let v = [self.range(-1.0, 1.0), self.range(-1.0, 1.0), if dim == 3 { self.range(-1.0, 1.0) } else { 0.0 }];
            let l = (v[0] * v[0] + v[1] * v[1] + v[2] * v[2]).sqrt();
            if l > 0.2 && l < 1.0 {
                return [v[0] / l, v[1] / l, v[2] / l];
            }
        }
    }
}

fn cross(u: [f64; 3], v: [f64; 3]) -> [f64; 3] {
    [u[1] * v[2] - u[2] * v[1], u[2] * v[0] - u[0] * v[2], u[0] * v[1] - u[1] * v[0]]
}
fn normalise(v: [f64; 3]) -> [f64; 3] {
    let l = (v[0] * v[0] + v[1] * v[1] + v[2] * v[2]).sqrt();
    [v[0] / l, v[1] / l, v[2] / l]
}
/// A unit vector perpendicular to `u`.
fn perpendicular(u: [f64; 3], dim: usize, rng: &mut Rng) -> [f64; 3] {
    if dim == 2 {
        [-u[1], u[0], 0.0]
    } else {
        normalise(cross(u, rng.unit(3)))
    }
}

/// The offset, in lattice steps, beyond which the lattice gives the geometric
/// answer: `ERODE` + 1 (the floor of the radius or face) + `sqrt(dim)` (each
/// point moves by less than one step per component), rounded up; inside it the
/// answer may be either.
fn band(dim: usize) -> f64 {
    ERODE as f64 + 1.0 + (dim as f64).sqrt() + 0.5
}

/// Configurations straddling every decision edge: for each, an offset `h` from
/// the edge drawn over [-2 band, +2 band] steps (plus exactly 0), and the
/// geometric answer where `|h|` exceeds the band (Some) or None inside it.
fn edge_cases() -> Vec<Case> {
    let mut rng = Rng(0x5eed_0f51_6474);
    let mut out = Vec::new();
    for n in 0..600 {
        let dim = if n % 3 == 2 { 3 } else { 2 };
        let z = |v: [f64; 3]| if dim == 2 { [v[0], v[1], 0.0] } else { v };
        let c = z([rng.range(-60.0, 60.0), rng.range(-60.0, 60.0), rng.range(-60.0, 60.0)]);
        let u = rng.unit(dim);
        let w = perpendicular(u, dim, &mut rng);
        let (l1, l2) = (rng.range(2.0, 45.0), rng.range(2.0, 45.0));
        let t = if n % 7 == 0 { 0.0 } else { rng.range(-2.0, 2.0) };
        // The step is known only once the case is built: build it at h = 0,
        // then place it at t steps.
        match n % 4 {
            0 => {
                // Tangency: a line at distance r + h from a ball's centre, its
                // foot well inside the segment.
                let r = rng.range(1.0, 25.0);
                let probe = ball(c, r, add(add(c, w, r), u, -l1), add(add(c, w, r), u, l2), dim, None);
                let h = t * band(dim) * probe.step();
                let p0 = add(c, w, r + h);
                let want = if t >= 0.0 {
                    Some(false)
                } else if t < -1.0 {
                    Some(true)
                } else {
                    None
                };
                out.push(ball(c, r, add(p0, u, -l1), add(p0, u, l2), dim, want));
            }
            1 => {
                // An end point on a ball's surface (h off it), looking away along
                // a direction that makes an angle below 80 degrees with the normal.
                let r = rng.range(1.0, 25.0);
                let out_dir = normalise(add(w, u, rng.range(-5.0, 5.0)));
                let probe = ball(c, r, add(c, w, r), add(add(c, w, r), out_dir, l1), dim, None);
                let h = t * band(dim) * probe.step();
                let a = add(c, w, r + h);
                let want = if t >= 0.0 { Some(false) } else { None };
                out.push(ball(c, r, a, add(a, out_dir, l1), dim, want));
            }
            2 => {
                // A box's face: a segment parallel to the face at offset h
                // (negative: inside), spanning the box and beyond.
                let e = [rng.range(2.0, 20.0), rng.range(2.0, 20.0), if dim == 3 { rng.range(2.0, 20.0) } else { 0.0 }];
                let lo = add(c, e, -1.0);
                let hi = add(c, e, 1.0);
                let axis = (n / 4) % dim;
                let across = (axis + 1) % dim;
                let mut a = c;
                let mut b = c;
                a[across] = lo[across] - l1;
                b[across] = hi[across] + l2;
                let probe = boxed(lo, hi, a, b, dim, None);
                let h = t * band(dim) * probe.step();
                a[axis] = hi[axis] + h;
                b[axis] = hi[axis] + h;
                let want = if t >= 0.0 {
                    Some(false)
                } else if t < -1.0 {
                    Some(true)
                } else {
                    None
                };
                out.push(boxed(lo, hi, a, b, dim, want));
            }
            _ => {
                if dim == 3 {
                    // A box's corner in space: a line through the corner, pushed
                    // h outward along the diagonal.
                    let e = [rng.range(2.0, 20.0), rng.range(2.0, 20.0), rng.range(2.0, 20.0)];
                    let (lo, hi) = (add(c, e, -1.0), add(c, e, 1.0));
                    let diag = normalise([1.0, 1.0, 1.0]);
                    let dir = normalise(cross(diag, rng.unit(3)));
                    let probe = boxed(lo, hi, add(hi, dir, -l1), add(hi, dir, l2), 3, None);
                    let h = t * band(3) * probe.step();
                    let p0 = add(hi, diag, h);
                    let want = if t >= 0.0 { Some(false) } else { None };
                    out.push(boxed(lo, hi, add(p0, dir, -l1), add(p0, dir, l2), 3, want));
                } else if n % 8 == 3 {
                    // A convex polygon's edge: a segment parallel to it at offset h.
                    let k = 3 + (n / 8) % 4;
                    let r = rng.range(3.0, 25.0);
                    let phase = rng.range(0.0, 6.3);
                    let ccw = (n / 8) % 2 == 0;
                    let v: Vec<[f64; 3]> = (0..k)
                        .map(|i| {
                            let ang =
                                phase + (if ccw { 1.0 } else { -1.0 }) * i as f64 * std::f64::consts::TAU / k as f64;
                            [c[0] + r * ang.cos(), c[1] + r * ang.sin(), 0.0]
                        })
                        .collect();
                    let (p, q) = (v[0], v[1]);
                    let dir = normalise(add(q, p, -1.0));
                    let mid = add(p, add(q, p, -1.0), 0.5);
                    let outward = normalise(add(mid, c, -1.0));
                    let probe = polygon(&v, add(p, dir, -l1), add(q, dir, l2), None);
                    let h = t * band(2) * probe.step();
                    let a = add(add(p, dir, -l1), outward, h);
                    let b = add(add(q, dir, l2), outward, h);
                    let want = if t >= 0.0 {
                        Some(false)
                    } else if t < -1.0 {
                        Some(true)
                    } else {
                        None
                    };
                    out.push(polygon(&v, a, b, want));
                } else {
                    // A wall: the segment's end at offset h across the wall's line
                    // (positive: crossing), and the crossing near the wall's end.
                    let half = rng.range(3.0, 30.0);
                    let (w0, w1) = (add(c, u, -half), add(c, u, half));
                    let along = rng.range(-0.9, 0.9) * half;
                    let slant = normalise(add(w, u, rng.range(-1.0, 1.0)));
                    let foot = add(c, u, along);
                    let probe = wall(w0, w1, add(foot, slant, -l1), foot, None);
                    let h = t * band(2) * probe.step();
                    let a = add(foot, slant, -l1);
                    let b = add(foot, w, h);
                    let want = if t > 1.0 {
                        Some(true)
                    } else if t < -1.0 {
                        Some(false)
                    } else {
                        None
                    };
                    out.push(wall(w0, w1, a, b, want));
                    // Past the wall's end w1 by h along the wall.
                    let end = add(w1, u, h);
                    let want = if t > 1.0 {
                        Some(false)
                    } else if t < -1.0 {
                        Some(true)
                    } else {
                        None
                    };
                    out.push(wall(w0, w1, add(end, w, -l1), add(end, w, l2), want));
                }
            }
        }
    }
    out
}

/// `x` moved by `k` ulps.
fn ulps(x: f32, k: i32) -> f32 {
    let mut y = x;
    for _ in 0..k.abs() {
        // The next float up or down (f32::next_up is newer than the MSRV).
        y = if y == 0.0 {
            f32::from_bits(1) * k.signum() as f32
        } else if (y > 0.0) == (k > 0) {
            f32::from_bits(y.to_bits() + 1)
        } else {
            f32::from_bits(y.to_bits() - 1)
        };
    }
    y
}

/// Each edge case, and copies with the segment's ends (and a ball's centre)
/// nudged by one or two ulps, component by component.
fn nudged(cases: &[Case]) -> Vec<Case> {
    let mut rng = Rng(0x0dd_1e55);
    let mut out = Vec::new();
    for c in cases {
        out.push(c.clone());
        for _ in 0..3 {
            let mut n = c.clone();
            n.want = None;
            for k in 0..c.dim {
                n.a[k] = ulps(c.a[k], (rng.next() * 5.0) as i32 - 2);
                n.b[k] = ulps(c.b[k], (rng.next() * 5.0) as i32 - 2);
                n.oa[k] = ulps(c.oa[k], (rng.next() * 3.0) as i32 - 1);
            }
            out.push(n);
        }
    }
    out
}

#[test]
fn outside_the_band_the_lattice_gives_the_geometric_answer() {
    let cases = edge_cases();
    let mut stated = 0;
    for c in &cases {
        if let Some(want) = c.want {
            stated += 1;
            assert_eq!(c.cpu(), want, "{c:?} (step {})", c.step());
        }
    }
    // Most cases lie outside the band, and the edge cases straddle: both answers occur.
    assert!(stated > cases.len() / 2, "{stated} of {}", cases.len());
    let blocked = cases.iter().filter(|c| c.cpu()).count();
    assert!(blocked > cases.len() / 5 && blocked < cases.len() * 4 / 5, "{blocked} of {} blocked", cases.len());
}

/// The probe: the WGSL twin `occluded_by` over the cases, composed as a pass
/// is (`compose_in`, asking for the obstacle and sight modules).
const PROBE: &str = r#"
// compose: obstacle sight
struct Query { a: vec4<f32>, b: vec4<f32>, obstacle: vec4<u32> }
var<storage, read> queries: array<Query>;
var<storage, read_write> answers: array<u32>;

@compute @workgroup_size(64)
fn probe(@builtin(global_invocation_id) id: vec3<u32>) {
    let i = id.x;
    if (i >= arrayLength(&queries)) {
        return;
    }
    let q = queries[i];
    answers[i] = select(0u, 1u, occluded_by(obstacles[q.obstacle.x], vec_of(q.a), vec_of(q.b)));
}
"#;

/// The WGSL twin's answers for `cases` (all of dimension `dim`) on the adapter.
fn gpu_answers(ctx: &skinswarm::gpu::GpuContext, cases: &[&Case], dim: skinswarm::gpu::shader::Dim) -> Vec<bool> {
    use wgpu::util::DeviceExt;
    let mut obstacles: Vec<u32> = Vec::new();
    let mut verts: Vec<[f32; 4]> = vec![[0.0; 4]];
    let mut queries: Vec<[u32; 12]> = Vec::new();
    for (k, c) in cases.iter().enumerate() {
        let first = verts.len() as u32;
        verts.extend_from_slice(&c.verts);
        obstacles.extend([c.kind, first, c.verts.len() as u32, 0]);
        obstacles.extend(c.oa.iter().chain(&c.ob).map(|x| x.to_bits()));
        let mut q = [0u32; 12];
        for i in 0..3 {
            q[i] = c.a[i].to_bits();
            q[4 + i] = c.b[i].to_bits();
        }
        q[8] = k as u32;
        queries.push(q);
    }
    let src = skinswarm::gpu::shader::compose_in(dim, PROBE, false, skinswarm::gpu::shader::Members::One);
    let module = naga::front::wgsl::parse_str(&src).unwrap_or_else(|e| panic!("{}", e.emit_to_string(&src)));
    naga::valid::Validator::new(naga::valid::ValidationFlags::all(), naga::valid::Capabilities::all())
        .validate(&module)
        .expect("the probe validates");
    // The composer numbers the bindings: find each buffer's by name.
    let binding = |name: &str| {
        module
            .global_variables
            .iter()
            .find(|(_, g)| g.name.as_deref() == Some(name))
            .and_then(|(_, g)| g.binding)
            .map(|b| b.binding)
            .unwrap_or_else(|| panic!("{name} is bound"))
    };
    let dev = &ctx.device;
    let shader = dev.create_shader_module(wgpu::ShaderModuleDescriptor {
        label: Some("sight probe"),
        source: wgpu::ShaderSource::Wgsl(src.into()),
    });
    let init = |label, contents: &[u8]| {
        dev.create_buffer_init(&wgpu::util::BufferInitDescriptor {
            label: Some(label),
            contents,
            usage: wgpu::BufferUsages::STORAGE,
        })
    };
    let ob = init("obstacles", bytemuck::cast_slice(&obstacles));
    let vb = init("vertices", bytemuck::cast_slice(&verts));
    let qb = init("queries", bytemuck::cast_slice(&queries));
    let bytes = 4 * cases.len() as u64;
    let out = dev.create_buffer(&wgpu::BufferDescriptor {
        label: Some("answers"),
        size: bytes,
        usage: wgpu::BufferUsages::STORAGE | wgpu::BufferUsages::COPY_SRC,
        mapped_at_creation: false,
    });
    let pipeline = dev.create_compute_pipeline(&wgpu::ComputePipelineDescriptor {
        label: Some("sight probe"),
        layout: None,
        module: &shader,
        entry_point: Some("probe"),
        compilation_options: Default::default(),
        cache: None,
    });
    let group = dev.create_bind_group(&wgpu::BindGroupDescriptor {
        label: Some("sight probe"),
        layout: &pipeline.get_bind_group_layout(0),
        entries: &[
            wgpu::BindGroupEntry { binding: binding("obstacles"), resource: ob.as_entire_binding() },
            wgpu::BindGroupEntry { binding: binding("obstacle_verts"), resource: vb.as_entire_binding() },
            wgpu::BindGroupEntry { binding: binding("queries"), resource: qb.as_entire_binding() },
            wgpu::BindGroupEntry { binding: binding("answers"), resource: out.as_entire_binding() },
        ],
    });
    let mut enc = dev.create_command_encoder(&Default::default());
    {
        let mut pass = enc.begin_compute_pass(&Default::default());
        pass.set_pipeline(&pipeline);
        pass.set_bind_group(0, &group, &[]);
        pass.dispatch_workgroups(cases.len().div_ceil(64) as u32, 1, 1);
    }
    ctx.queue.submit([enc.finish()]);
    let got: Vec<u32> = bytemuck::cast_slice(&ctx.read(&out, 0, bytes).expect("read back")).to_vec();
    got.iter().map(|&x| x != 0).collect()
}

#[test]
fn the_wgsl_twin_gives_the_same_answer_at_every_edge() {
    use skinswarm::gpu::shader::Dim;
    let Some(ctx) = common::context() else { return };
    let mut cases = nudged(&edge_cases());
    // The stated configurations too.
    let z = 0.0;
    cases.push(ball([z; 3], 5.0, [5.0, 0.0, z], [40.0, 3.0, z], 2, None));
    for (dim, want_dim) in [(Dim::Two, 2), (Dim::Three, 3)] {
        let of_dim: Vec<&Case> = cases.iter().filter(|c| c.dim == want_dim).collect();
        let gpu = gpu_answers(&ctx, &of_dim, dim);
        let mut differ = Vec::new();
        for (c, g) in of_dim.iter().zip(&gpu) {
            if c.cpu() != *g {
                differ.push(c);
            }
        }
        assert!(
            differ.is_empty(),
            "{} of {} differ in {want_dim}-D, e.g. {:?}",
            differ.len(),
            of_dim.len(),
            differ.first()
        );
        let blocked = gpu.iter().filter(|&&g| g).count();
        eprintln!("{want_dim}-D: {} cases, {blocked} blocked, CPU and adapter agree", of_dim.len());
    }
}
