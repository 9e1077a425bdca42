//! The dimension a WGSL module is composed for, and the part of the header
//! that depends on it ([`dim_header`]): the vector and cell type aliases
//! (`vecN`, `ivecN`), `const DIM`, the grid's entry `GridEntry`, the cell's
//! Morton code and coarse hash key, and the step from one cell of a query box
//! to the next. Everything else in `shaders/` is written over the aliases and
//! these functions, so the same files compose in 2-D and in 3-D, as rapier's
//! one source tree builds rapier2d and rapier3d through its math aliases.
//!
//! The GPU backend runs 2-D only ([`Dim::Two`]); 3-D modules are composed and
//! validated by tests (tests/gpu_dim.rs). The 2-D text is the planar code it
//! replaces, operation for operation, so the 2-D results do not move.

use crate::space::Vector;

/// The dimension of the space a module is composed (and its buffers laid
/// out) for.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Hash)]
pub enum Dim {
    /// The plane (`vec2<f32>`): the model every backend runs.
    #[default]
    Two,
    /// Space (`vec3<f32>`): composed and validated, not run (the 3-D model is the next issue's).
    Three,
}

impl Dim {
    /// Both dimensions, 2-D first.
    pub const ALL: [Dim; 2] = [Dim::Two, Dim::Three];

    /// Number of components of a vector (2 or 3).
    pub const fn n(self) -> u32 {
        match self {
            Dim::Two => 2,
            Dim::Three => 3,
        }
    }

    /// The dimension of vector type `V` ([`Vector::DIM`]).
    pub const fn of<V: Vector>() -> Dim {
        match V::DIM {
            2 => Dim::Two,
            3 => Dim::Three,
            _ => panic!("the model's space has 2 or 3 dimensions"),
        }
    }

    /// Bytes of one element of a vector storage array (`array<vecN>`): 8 for
    /// `vec2<f32>`, 16 for `vec3<f32>` (its array stride: WGSL aligns a
    /// `vec3<f32>` to 16, the layout of `glam::Vec3A`).
    pub const fn vector_bytes(self) -> usize {
        match self {
            Dim::Two => 8,
            Dim::Three => 16,
        }
    }

    /// Bytes of one `GridEntry` (the header's struct, an array's stride):
    /// 24 in 2-D, 32 in 3-D.
    pub const fn grid_entry_bytes(self) -> usize {
        match self {
            Dim::Two => 24,
            Dim::Three => 32,
        }
    }
}

/// The header text of dimension `dim` (composed after the constants, before
/// every shader file; see the module's docs). Names it defines:
///
/// - `DIM`; `vecN` (a vector of the space, `vec2<f32>`/`vec3<f32>`) and
///   `ivecN` (a grid cell, `vec2<i32>`/`vec3<i32>`);
/// - `GridEntry` (2-D `{id, group, cell, pos}`, 24 B; 3-D
///   `{cell, id, pos, group}`, 32 B) and `grid_entry(id, group, cell, pos)`,
///   its constructor whatever the member order;
/// - `morton(c)`: the Morton code of a cell (2-D: the low 16 bits of x and y,
///   x in bit 0; 3-D: the low 10 bits of x, y, z, x in bit 0, y in bit 1, z
///   in bit 2), which `bucket_of` (common.wgsl) masks to its group's half;
/// - `coarse_key(c, g)`: the word `coarse_bucket_of` mixes (the cell's
///   components and the group, each times its odd constant, xor-ed);
/// - `vec_of(v)`, `uvec_of(u)`: the space's part of a `vec4<f32>` /
///   `vec4<u32>` (`xy` or `xyz`: the obstacles' and their index's vectors);
/// - `next_cell(&c, lo, hi)`: moves `c` to the next cell of the box
///   `[lo, hi]` (x first, then y, then z: the CPU's query order, cells by z,
///   then y, then x); false past the last cell.
pub fn dim_header(dim: Dim) -> String {
    match dim {
        Dim::Two => HEADER_2D.to_string(),
        Dim::Three => HEADER_3D.to_string(),
    }
}

const HEADER_2D: &str = "\
// The dimension's types and grid functions (src/kernel/dim.rs): 2-D.
const DIM: u32 = 2u;
alias vecN = vec2<f32>;
alias ivecN = vec2<i32>;
alias uvecN = vec2<u32>;

struct GridEntry {
    id: u32,
    group: u32,
    cell: vec2<i32>,
    pos: vec2<f32>,
}

fn grid_entry(id: u32, group: u32, cell: ivecN, pos: vecN) -> GridEntry {
    return GridEntry(id, group, cell, pos);
}

fn vec_of(v: vec4<f32>) -> vecN {
    return v.xy;
}

fn uvec_of(v: vec4<u32>) -> uvecN {
    return v.xy;
}

fn part1by1(x0: u32) -> u32 {
    var x = x0 & 0x0000ffffu;
    x = (x | (x << 8u)) & 0x00ff00ffu;
    x = (x | (x << 4u)) & 0x0f0f0f0fu;
    x = (x | (x << 2u)) & 0x33333333u;
    return (x | (x << 1u)) & 0x55555555u;
}

fn morton(c: ivecN) -> u32 {
    return part1by1(u32(c.x)) | (part1by1(u32(c.y)) << 1u);
}

fn coarse_key(c: ivecN, g: u32) -> u32 {
    return (u32(c.x) * 0x8da6b343u) ^ (u32(c.y) * 0xd8163841u) ^ (g * 0x9e3779b9u);
}

fn next_cell(c: ptr<function, ivecN>, lo: ivecN, hi: ivecN) -> bool {
    (*c).x = (*c).x + 1;
    if ((*c).x > hi.x) {
        (*c).x = lo.x;
        (*c).y = (*c).y + 1;
    }
    return (*c).y <= hi.y;
}
";

const HEADER_3D: &str = "\
// The dimension's types and grid functions (src/kernel/dim.rs): 3-D.
const DIM: u32 = 3u;
alias vecN = vec3<f32>;
alias ivecN = vec3<i32>;
alias uvecN = vec3<u32>;

struct GridEntry {
    cell: vec3<i32>,
    id: u32,
    pos: vec3<f32>,
    group: u32,
}

fn grid_entry(id: u32, group: u32, cell: ivecN, pos: vecN) -> GridEntry {
    return GridEntry(cell, id, pos, group);
}

fn vec_of(v: vec4<f32>) -> vecN {
    return v.xyz;
}

fn uvec_of(v: vec4<u32>) -> uvecN {
    return v.xyz;
}

fn part1by2(x0: u32) -> u32 {
    var x = x0 & 0x000003ffu;
    x = (x | (x << 16u)) & 0x030000ffu;
    x = (x | (x << 8u)) & 0x0300f00fu;
    x = (x | (x << 4u)) & 0x030c30c3u;
    return (x | (x << 2u)) & 0x09249249u;
}

fn morton(c: ivecN) -> u32 {
    return part1by2(u32(c.x)) | (part1by2(u32(c.y)) << 1u) | (part1by2(u32(c.z)) << 2u);
}

fn coarse_key(c: ivecN, g: u32) -> u32 {
    return (u32(c.x) * 0x8da6b343u) ^ (u32(c.y) * 0xd8163841u) ^ (u32(c.z) * 0xcb1ab31fu) ^ (g * 0x9e3779b9u);
}

fn next_cell(c: ptr<function, ivecN>, lo: ivecN, hi: ivecN) -> bool {
    (*c).x = (*c).x + 1;
    if ((*c).x > hi.x) {
        (*c).x = lo.x;
        (*c).y = (*c).y + 1;
        if ((*c).y > hi.y) {
            (*c).y = lo.y;
            (*c).z = (*c).z + 1;
        }
    }
    return (*c).z <= hi.z;
}";

/// The model's definitions that differ by dimension, in WGSL (the twins of
/// `cpu::dimension::Model` and of the metric sums' 3-D forms): the barrier's
/// `tangential_force`, `pair_n` (a pair of scalars summed as a vector),
/// `front_bin` (the clustered analysis' direction bin), `in_drur` and
/// `threat_sums` (a threat's lanes of the metric trees). Prepended after the
/// structs (`gpu::shader::wgsl_header_in`).
pub fn model_header(dim: Dim) -> &'static str {
    match dim {
        Dim::Two => MODEL_2D,
        Dim::Three => MODEL_3D,
    }
}

const MODEL_2D: &str = "fn sign0(x: f32) -> f32 {
    if (x > 0.0) { return 1.0; }
    if (x < 0.0) { return -1.0; }
    return 0.0;
}

// The barrier's tangential push (Model::tangential_force): along r_hat turned
// by +90 degrees, toward the threat's side.
fn tangential_force(r_hat: vecN, d: vecN, f_tan: f32, sigma: f32) -> vecN {
    let t_hat = vec2<f32>(-r_hat.y, r_hat.x);
    return f_tan * sigma * sign0(dot(t_hat, d)) * t_hat;
}

// A pair of scalars summed by a tree of vectors.
fn pair_n(a: f32, b: f32) -> vecN {
    return vec2<f32>(a, b);
}

// The clustered analysis' bin of the direction u: its azimuth's.
fn front_bin(u: vecN) -> u32 {
    return azimuth_bin(u);
}

// DRUR: whether e (from q_d) lies within half_angle of dir, by azimuths.
fn in_drur(e: vecN, dir: vecN, half_angle: f32, cos_half: f32) -> bool {
    var d = atan2(e.y, e.x) - atan2(dir.y, dir.x);
    d = d - 6.2831853071795864 * round(d / 6.2831853071795864);
    return abs(d) <= half_angle;
}

// A threat's position and velocity in the metric trees 0-2 (lanes 0-2 of
// trees 0 and 1 are the classes'): tree 2 holds (p, v).
fn threat_sums(p: vecN, v: vecN) -> array<vec4<f32>, 3> {
    return array<vec4<f32>, 3>(vec4<f32>(0.0), vec4<f32>(0.0), vec4<f32>(p, v));
}

// A vector of the space as a vec3 (z 0 in the plane).
fn to_vec3(v: vecN) -> vec3<f32> {
    return vec3<f32>(v, 0.0);
}
";

const MODEL_3D: &str = "fn sign0(x: f32) -> f32 {
    if (x > 0.0) { return 1.0; }
    if (x < 0.0) { return -1.0; }
    return 0.0;
}

// The barrier's tangential push (Model::tangential_force): along the great
// circle toward the threat axis, d minus its radial part, scaled to f_tan sigma.
fn tangential_force(r_hat: vecN, d: vecN, f_tan: f32, sigma: f32) -> vecN {
    let t = d - r_hat * dot(r_hat, d);
    let len = length(t);
    if (len > 0.0) {
        return t * (f_tan * sigma / len);
    }
    return vecN(0.0);
}

// A pair of scalars summed by a tree of vectors (z unused).
fn pair_n(a: f32, b: f32) -> vecN {
    return vec3<f32>(a, b, 0.0);
}

// The clustered analysis' bins are the sphere's (cpu::reduce_threats::sphere),
// which the GPU backend does not run: GpuSim refuses the clustered analysis in
// 3-D, so this is never reached (the azimuth of the projection, to compose).
fn front_bin(u: vecN) -> u32 {
    return azimuth_bin(u.xy);
}

// DRUR: whether e (from q_d) lies in the cone of half-angle acos(cos_half)
// about dir, as written: dot(e, dir) >= |e| |dir| cos(half_angle).
fn in_drur(e: vecN, dir: vecN, half_angle: f32, cos_half: f32) -> bool {
    return dot(e, dir) >= length(e) * length(dir) * cos_half;
}

// A threat's position and velocity in the metric trees 0-2 (lanes 0-2 of
// trees 0 and 1 are the classes'): tree 2 holds (p, v.x), lane 3 of trees 0
// and 1 v.y and v.z.
fn threat_sums(p: vecN, v: vecN) -> array<vec4<f32>, 3> {
    return array<vec4<f32>, 3>(vec4<f32>(0.0, 0.0, 0.0, v.y), vec4<f32>(0.0, 0.0, 0.0, v.z), vec4<f32>(p, v.x));
}

// A vector of the space as a vec3.
fn to_vec3(v: vecN) -> vec3<f32> {
    return v;
}
";

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_dimension_of_the_vector_types() {
        assert_eq!(Dim::of::<glam::Vec2>(), Dim::Two);
        assert_eq!(Dim::of::<glam::Vec3A>(), Dim::Three);
        assert_eq!(Dim::Two.vector_bytes(), std::mem::size_of::<glam::Vec2>());
        assert_eq!(Dim::Three.vector_bytes(), std::mem::size_of::<glam::Vec3A>());
    }

    #[test]
    fn each_header_names_its_dimension() {
        for d in Dim::ALL {
            let h = dim_header(d);
            assert!(h.contains(&format!("const DIM: u32 = {}u;", d.n())));
            assert!(h.contains(&format!("alias vecN = vec{}<f32>;", d.n())));
            assert!(h.contains(&format!("alias ivecN = vec{}<i32>;", d.n())));
        }
    }
}
