//! How a pass's WGSL source is composed: the constants Rust shares with the
//! shaders (one source, prepended as a header) and the dimension's types and
//! grid functions ([`crate::kernel::dim::dim_header`]), the members prelude
//! (one simulation or an ensemble), `shaders/common.wgsl` and, for the passes
//! that read the neighbour grid, `shaders/grid.wgsl`; and how invocations
//! become workgroups. The same files compose in 2-D and 3-D ([`compose_in`]);
//! a GPU simulation composes them in its space's dimension (`Dim::of::<V>()`).

use crate::cpu::reduce_threats::cluster::{bin_edges, CLUSTER_BINS, MAX_CLUSTERS, NO_CLUSTER};
use crate::gpu::types::workgroup_size;
pub use crate::kernel::dim::Dim;
use crate::params::{MAX_THREAT_GROUPS, NUM_CLASSES, OUTER, THREAT_CLASS};

/// Buckets each invocation of `grid_scan_local` (shaders/build_grid.wgsl)
/// scans serially: a workgroup of `REDUCE_WG` invocations scans a block of
/// `REDUCE_WG * SCAN_PER` buckets, so that pass runs `table / SCAN_PER`
/// invocations ([`scan_invocations`]).
pub const SCAN_PER: u32 = 8;

/// Invocations of `grid_scan_local` for a bucket table of `table` entries
/// (one workgroup of `REDUCE_WG` per block of `REDUCE_WG * SCAN_PER` buckets).
pub fn scan_invocations(table: usize) -> usize {
    table.div_ceil(SCAN_PER as usize)
}

/// The header of the plane's modules ([`wgsl_header_in`] of [`Dim::Two`]).
pub fn wgsl_header() -> String {
    wgsl_header_in(Dim::Two)
}

/// Constants and structs shared with Rust, prepended to every shader (one
/// source: Rust): the constants below, the dimension's aliases, `GridEntry`
/// and grid functions ([`crate::kernel::dim::dim_header`]),
/// [`crate::kernel::consts`], and the structs declared with `gpu_struct!`
/// ([`crate::kernel::params::wgsl_structs`], [`crate::gpu::types::wgsl_structs_in`]), and
/// the model's definitions of the dimension ([`crate::kernel::dim::model_header`]).
pub fn wgsl_header_in(dim: Dim) -> String {
    let mut s = format!(
        "const WG: u32 = {}u;\nconst REDUCE_WG: u32 = {}u;\nconst NUM_CLASSES: u32 = {NUM_CLASSES}u;\n\
         const OUTER: u32 = {OUTER}u;\nconst NO_TARGET: u32 = {}u;\nconst CELL_CLAMP: f32 = {:.1};\n\
         const RADIX_BINS: u32 = {}u;\nconst RADIX_BITS: u32 = {}u;\nconst FIRST_SHIFT: u32 = {}u;\nconst SCAN_PER: u32 = {SCAN_PER}u;\n\
         const THREAT_CLASS: u32 = {THREAT_CLASS}u;\nconst MAX_THREAT_GROUPS: u32 = {MAX_THREAT_GROUPS}u;\n",
        workgroup_size(),
        crate::cpu::reduce_threats::REDUCE_WG,
        crate::cpu::barrier::NO_TARGET,
        crate::cpu::build_grid::CELL_CLAMP,
        crate::cpu::select_barrier::RADIX_BINS,
        crate::cpu::select_barrier::RADIX_BITS,
        crate::cpu::select_barrier::FIRST_SHIFT
    );
    // The clustered analysis' azimuth bins (planar by nature: azimuths in the
    // plane of the leader): the edges as exact f32 literals (Rust's shortest
    // round-trip form), in a private copy that can be indexed.
    let edges: Vec<String> =
        bin_edges().iter().map(|e| format!("vec2<f32>({:?}, {:?})", e.x as f64, e.y as f64)).collect();
    s.push_str(&format!(
        "const CLUSTER_BINS: u32 = {CLUSTER_BINS}u;\nconst MAX_CLUSTERS: u32 = {MAX_CLUSTERS}u;\n\
         const NO_CLUSTER: u32 = {NO_CLUSTER}u;\n\
         var<private> BIN_EDGES: array<vec2<f32>, CLUSTER_BINS> = array<vec2<f32>, CLUSTER_BINS>({});\n",
        edges.join(", ")
    ));
    s.push_str(&crate::kernel::dim::dim_header(dim));
    s.push_str(&crate::kernel::consts::wgsl_consts());
    s.push_str(&crate::kernel::params::wgsl_structs());
    s.push_str(&crate::obstacle::wgsl_structs());
    s.push_str(&crate::gpu::types::wgsl_structs_in(dim));
    s.push_str(crate::kernel::dim::model_header(dim));
    s
}

/// `shaders/common.wgsl`.
pub const COMMON_WGSL: &str = include_str!("../../shaders/common.wgsl");
/// `shaders/grid.wgsl`.
pub const GRID_WGSL: &str = include_str!("../../shaders/grid.wgsl");
/// `shaders/obstacle.wgsl`: the obstacles' geometry and index (issue 22).
pub const OBSTACLE_WGSL: &str = include_str!("../../shaders/obstacle.wgsl");

/// The modules a pass may ask for by a line `// compose: NAME ...` of its
/// source (names separated by spaces): each is composed once, after
/// common.wgsl and grid.wgsl, before the pass, in the order of this list.
pub const MODULES: &[(&str, &str)] = &[("obstacle", OBSTACLE_WGSL), ("sight", SIGHT_WGSL)];

/// `shaders/sight.wgsl`: the line-of-sight predicate (issue 22; after `obstacle`).
pub const SIGHT_WGSL: &str = include_str!("../../shaders/sight.wgsl");

/// The modules of [`MODULES`] that `pass_source` asks for (`// compose: NAME ...`
/// lines), in the list's order; a name the list lacks is an error naming it.
pub fn requested_modules(pass_source: &str) -> Result<Vec<&'static str>, String> {
    let mut want: Vec<&str> = Vec::new();
    for line in pass_source.lines() {
        if let Some(names) = line.trim_start().strip_prefix("// compose:") {
            for name in names.split_whitespace() {
                if !MODULES.iter().any(|m| m.0 == name) {
                    let known: Vec<&str> = MODULES.iter().map(|m| m.0).collect();
                    return Err(format!("`// compose: {name}`: no such module (known: {})", known.join(", ")));
                }
                want.push(name);
            }
        }
    }
    Ok(MODULES.iter().filter(|m| want.contains(&m.0)).map(|m| m.1).collect())
}

/// How a simulation's constants reach the shaders.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Members {
    /// A single simulation: Params and Step are uniform buffers.
    One,
    /// An ensemble: per-member arrays in storage buffers, and `member_of`.
    Many,
}

/// `shaders/members_one.wgsl`.
pub const MEMBERS_ONE_WGSL: &str = include_str!("../../shaders/members_one.wgsl");
/// `shaders/members_many.wgsl`.
pub const MEMBERS_MANY_WGSL: &str = include_str!("../../shaders/members_many.wgsl");

/// The full source of a pass in the plane: [`compose_in`] of [`Dim::Two`]
/// (a simulation in space composes its modules with [`compose_in`] of
/// `Dim::of::<V>()`).
pub fn compose(pass_source: &str, with_grid: bool, members: Members) -> String {
    compose_in(Dim::Two, pass_source, with_grid, members)
}

/// The full source of a pass in dimension `dim`: header, the members prelude,
/// common, optionally grid access, the modules it asks for (`// compose:`
/// lines, [`MODULES`]), the pass, with its resources numbered
/// ([`number_bindings`]). The shader files are the same text in both
/// dimensions (spatial vectors are `vecN`, cells `ivecN`); what differs comes
/// from the header.
pub fn compose_in(dim: Dim, pass_source: &str, with_grid: bool, members: Members) -> String {
    let mut s = wgsl_header_in(dim);
    s.push_str(match members {
        Members::One => MEMBERS_ONE_WGSL,
        Members::Many => MEMBERS_MANY_WGSL,
    });
    s.push_str(COMMON_WGSL);
    if with_grid {
        s.push_str(GRID_WGSL);
    }
    // An unknown module name is left to naga to report (its functions are missing);
    // tests/gpu_dim.rs composes every shader, and `requested_modules` names it.
    for m in requested_modules(pass_source).unwrap_or_default() {
        s.push_str(m);
    }
    s.push_str(pass_source);
    number_bindings(&s)
}

/// Gives each resource variable of a composed module its binding: the shaders
/// declare buffers without numbers (`var<storage, read> pos: array<vec2<f32>>;`,
/// `var<uniform> P: Params;` at the start of a line), and each such declaration
/// gets `@group(0) @binding(k)` in order of appearance, so no file keeps a
/// number by hand and none can collide with another file's. The runners bind
/// by the names that naga reflects, never by number. A declaration that names
/// its binding already is kept as written (and its number is skipped).
/// Prefixing keeps every line where it was, so naga's line numbers in errors
/// stay those of the composed text.
pub fn number_bindings(src: &str) -> String {
    let taken: Vec<u32> = src
        .lines()
        .filter_map(|l| l.trim_start().strip_prefix("@group(0) @binding("))
        .filter_map(|rest| rest.split(')').next()?.parse().ok())
        .collect();
    let mut next = 0u32;
    let mut out = String::with_capacity(src.len() + 512);
    for line in src.split_inclusive('\n') {
        if line.starts_with("var<storage") || line.starts_with("var<uniform") {
            while taken.contains(&next) {
                next += 1;
            }
            out.push_str(&format!("@group(0) @binding({next}) "));
            next += 1;
        }
        out.push_str(line);
    }
    out
}

/// Workgroups for `n` invocations of `size`, as a 2-D grid within the
/// per-dimension limit (the shaders linearise it).
pub fn groups(n: usize, size: u32, max_dim: u32) -> (u32, u32) {
    let g = (n.max(1) as u64).div_ceil(size as u64);
    let x = g.min(max_dim as u64);
    let y = g.div_ceil(x);
    (x as u32, y as u32)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn resources_are_numbered_in_order_around_explicit_ones() {
        let src = "var<uniform> P: Params;\n@group(0) @binding(1) var<storage, read> a: array<u32>;\n\
                   var<storage, read_write> b: array<u32>;\nvar<private> q: u32;\n  var<storage> c: u32;\n";
        let out = number_bindings(src);
        let lines: Vec<&str> = out.lines().collect();
        assert_eq!(lines[0], "@group(0) @binding(0) var<uniform> P: Params;");
        assert_eq!(lines[1], "@group(0) @binding(1) var<storage, read> a: array<u32>;");
        // 1 is taken by the explicit declaration, so b gets 2.
        assert_eq!(lines[2], "@group(0) @binding(2) var<storage, read_write> b: array<u32>;");
        // Private variables and indented (not module-scope) text are left alone.
        assert_eq!(lines[3], "var<private> q: u32;");
        assert_eq!(lines[4], "  var<storage> c: u32;");
        assert_eq!(out.lines().count(), src.lines().count(), "lines stay where they were");
    }

    #[test]
    fn every_composed_pass_numbers_each_resource_once() {
        for name in crate::gpu::sources::SHADERS {
            let path = format!("shaders/{name}.wgsl");
            let src = crate::gpu::sources::shader_source(name).expect("a registered shader");
            assert!(!src.contains("@binding("), "{path}: a binding number by hand");
            let full = compose(src, true, Members::Many);
            let mut numbers: Vec<u32> = full
                .lines()
                .filter_map(|l| l.strip_prefix("@group(0) @binding("))
                .map(|r| r.split(')').next().unwrap().parse().unwrap())
                .collect();
            let n = numbers.len();
            numbers.sort_unstable();
            numbers.dedup();
            assert_eq!(numbers.len(), n, "{name}: a binding number used twice");
            assert!(n > 0);
            requested_modules(src).unwrap_or_else(|e| panic!("{path}: {e}"));
        }
    }
}
