//! How a pass's WGSL source is composed: the constants Rust shares with the
//! shaders (one source, prepended as a header), the members prelude (one
//! simulation or an ensemble), `shaders/common.wgsl` and, for the passes that
//! read the neighbour grid, `shaders/grid.wgsl`; and how invocations become
//! workgroups.

use crate::cpu::reduce_threats::cluster::{bin_edges, CLUSTER_BINS, MAX_CLUSTERS, NO_CLUSTER};
use crate::gpu::types::workgroup_size;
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

/// Constants shared with Rust, prepended to every shader (one source: Rust).
pub fn wgsl_header() -> String {
    let mut s = format!(
        "const WG: u32 = {}u;\nconst REDUCE_WG: u32 = {}u;\nconst NUM_CLASSES: u32 = {NUM_CLASSES}u;\n\
         const OUTER: u32 = {OUTER}u;\nconst NO_TARGET: u32 = {}u;\nconst CELL_CLAMP: f32 = {:.1};\n\
         const RADIX_BINS: u32 = {}u;\nconst SCAN_PER: u32 = {SCAN_PER}u;\n\
         const THREAT_CLASS: u32 = {THREAT_CLASS}u;\nconst MAX_THREAT_GROUPS: u32 = {MAX_THREAT_GROUPS}u;\n",
        workgroup_size(),
        crate::cpu::reduce_threats::REDUCE_WG,
        crate::cpu::barrier::NO_TARGET,
        crate::cpu::build_grid::CELL_CLAMP,
        crate::cpu::select_barrier::RADIX_BINS
    );
    // The clustered analysis' azimuth bins: the edges as exact f32 literals
    // (Rust's shortest round-trip form), in a private copy that can be indexed.
    let edges: Vec<String> =
        bin_edges().iter().map(|e| format!("vec2<f32>({:?}, {:?})", e.x as f64, e.y as f64)).collect();
    s.push_str(&format!(
        "const CLUSTER_BINS: u32 = {CLUSTER_BINS}u;\nconst MAX_CLUSTERS: u32 = {MAX_CLUSTERS}u;\n\
         const NO_CLUSTER: u32 = {NO_CLUSTER}u;\n\
         var<private> BIN_EDGES: array<vec2<f32>, CLUSTER_BINS> = array<vec2<f32>, CLUSTER_BINS>({});\n",
        edges.join(", ")
    ));
    s
}

/// `shaders/common.wgsl`.
pub const COMMON_WGSL: &str = include_str!("../../shaders/common.wgsl");
/// `shaders/grid.wgsl`.
pub const GRID_WGSL: &str = include_str!("../../shaders/grid.wgsl");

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

/// The full source of a pass: header, the members prelude, common, optionally
/// grid access, the pass.
pub fn compose(pass_source: &str, with_grid: bool, members: Members) -> String {
    let mut s = wgsl_header();
    s.push_str(match members {
        Members::One => MEMBERS_ONE_WGSL,
        Members::Many => MEMBERS_MANY_WGSL,
    });
    s.push_str(COMMON_WGSL);
    if with_grid {
        s.push_str(GRID_WGSL);
    }
    s.push_str(pass_source);
    number_bindings(&s)
}

/// Gives every module-scope buffer declared without attributes
/// (`var<storage, read> vel: array<vec2<f32>>;`) the next `@binding` number
/// (of group 0) that the source does not use: a pass's buffers are bound by
/// name ([`crate::gpu::reflect`]), so their numbers are nobody's business and
/// a new shader need not know which ones the prelude reserves.
pub fn number_bindings(source: &str) -> String {
    let used: Vec<u32> = source
        .match_indices("@binding(")
        .filter_map(|(i, m)| source[i + m.len()..].split(')').next()?.trim().parse().ok())
        .collect();
    let mut next = 0u32;
    let mut out = String::with_capacity(source.len() + 64);
    for line in source.split_inclusive('\n') {
        if line.starts_with("var<storage") || line.starts_with("var<uniform") {
            while used.contains(&next) {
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
mod binding_tests {
    use super::*;

    /// A bare buffer declaration gets the lowest numbers nothing else uses;
    /// declared numbers and other variables are left alone.
    #[test]
    fn bare_buffers_get_free_binding_numbers() {
        let src =
            "@group(0) @binding(0) var<uniform> P: Params;\n@group(0) @binding(2) var<storage, read> a: array<u32>;\n\
                   var<storage, read> vel: array<vec2<f32>>;\nvar<workgroup> w: array<u32, 4>;\n\
                   var<storage, read_write> force: array<vec2<f32>>;\n";
        let out = number_bindings(src);
        assert!(out.contains("@group(0) @binding(1) var<storage, read> vel"), "{out}");
        assert!(out.contains("@group(0) @binding(3) var<storage, read_write> force"), "{out}");
        assert!(out.contains("\nvar<workgroup> w"), "{out}");
        assert_eq!(number_bindings(&out), out, "numbering twice changes nothing");
        // Every composed pass still parses with the numbers it declares.
        for name in crate::gpu::sources::SHADERS {
            let s = crate::gpu::sources::shader_source(name).expect("a registered shader");
            assert_eq!(number_bindings(s), s, "shaders/{name}.wgsl declares all its numbers");
        }
    }
}
