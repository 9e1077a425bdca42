//! Structs that cross to WGSL: `#[repr(C)]`, `Pod`, a `Gpu` prefix, built from
//! host types with `From`, with compile-time size checks. The WGSL
//! declarations are in `shaders/common.wgsl`; a test reflects them with naga
//! and compares sizes and field offsets, so the two cannot drift.

use bytemuck::{Pod, Zeroable};

use crate::analysis::ThreatAnalysis;
use crate::cpu::select_barrier::RadixSelect;
/// The parameter structs moved to the passes layer (shared with the CPU kernels).
pub use crate::kernel::params::{GpuLaw, GpuParams, MemberLayout, Vec4};
use crate::params::{MAX_CLUSTERS, MAX_THREAT_GROUPS};
use crate::scenario::Scenario;
use crate::state::{Leaders, MemberRange};

/// Invocations per workgroup of the per-agent passes (default; see [`workgroup_size`]).
/// Chosen by measurement: on lavapipe 128 ran 2-35 % faster than 32 and 64 and
/// level with 256 (`SKINSWARM_WORKGROUP_SIZE=... skinswarm bench --backends gpu`).
pub const WORKGROUP_SIZE: u32 = 128;

/// The workgroup size of the per-agent passes: [`WORKGROUP_SIZE`], or
/// `SKINSWARM_WORKGROUP_SIZE` (32, 64, 128 or 256) to measure another on an
/// adapter (`skinswarm bench` records it).
pub fn workgroup_size() -> u32 {
    static WG: std::sync::OnceLock<u32> = std::sync::OnceLock::new();
    *WG.get_or_init(|| {
        std::env::var("SKINSWARM_WORKGROUP_SIZE")
            .ok()
            .and_then(|v| v.parse().ok())
            .filter(|v| [32, 64, 128, 256].contains(v))
            .unwrap_or(WORKGROUP_SIZE)
    })
}

/// Values of one step that the host stages set (WGSL `Step`): the leaders at
/// the start of the step, then the threat analysis.
#[repr(C)]
#[derive(Clone, Copy, Debug, Default, PartialEq, Pod, Zeroable)]
pub struct GpuStep {
    /// Defense leader position `q_d`.
    pub q_d: [f32; 2],
    /// Defense leader velocity `p_d`.
    pub p_d: [f32; 2],
    /// Centre of the perceived threats.
    pub p_c: [f32; 2],
    /// Unit threat direction.
    pub d_threat: [f32; 2],
    /// `sigma_repel`.
    pub sigma_repel: f32,
    /// `sigma_strength`.
    pub sigma_strength: f32,
    /// Barrier units wanted, `n_barrier` (the selection takes at most the candidates).
    pub n_barrier: u32,
    /// 1 when the barrier units' reactions act this step (`n_barrier > 0`).
    pub reaction: u32,
    /// Each threat group's leader: `[q_r.x, q_r.y, p_r.x, p_r.y]` (unused groups zero).
    pub threat_leader: [[f32; 4]; MAX_THREAT_GROUPS],
    /// Each front (barrier lane): `[d.x, d.y, sigma_repel, sigma_strength]`.
    pub front: [[f32; 4]; MAX_CLUSTERS],
    /// Each front's barrier units.
    pub front_n: [u32; MAX_CLUSTERS],
    /// Fronts of the analysis (the lanes in use).
    pub n_fronts: u32,
    /// Padding to a 16-byte row.
    pub _pad: [u32; 3],
}
const _: () = assert!(std::mem::size_of::<GpuStep>() == 208);

impl From<(&Leaders, &ThreatAnalysis)> for GpuStep {
    fn from((l, an): (&Leaders, &ThreatAnalysis)) -> Self {
        GpuStep {
            q_d: l.q_d.into(),
            p_d: l.p_d.into(),
            p_c: an.p_c.into(),
            d_threat: an.d_threat.into(),
            sigma_repel: an.sigma_repel,
            sigma_strength: an.sigma_strength,
            n_barrier: an.n_barrier,
            reaction: (an.n_barrier > 0) as u32,
            threat_leader: std::array::from_fn(|g| {
                let t = &l.threat[g];
                [t.q.x, t.q.y, t.p.x, t.p.y]
            }),
            front: an.fronts.map(|f| [f.d_threat.x, f.d_threat.y, f.sigma_repel, f.sigma_strength]),
            front_n: an.fronts.map(|f| f.n_barrier),
            n_fronts: an.n_fronts,
            _pad: [0; 3],
        }
    }
}

/// The state of one member's radix select of the barrier units on the GPU
/// (WGSL `Select`): [`RadixSelect`] with the 64-bit prefix in two words, kept
/// on the device between the rounds.
#[repr(C)]
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Pod, Zeroable)]
pub struct GpuSelect {
    /// Prefix (the threshold once done), high word.
    pub prefix_hi: u32,
    /// Prefix, low word.
    pub prefix_lo: u32,
    /// Shift of the byte the next round counts (56 .. 0).
    pub shift: u32,
    /// Candidates still to select among those matching the prefix.
    pub need: u32,
    /// 1 once the threshold is known.
    pub done: u32,
    /// 1 when anything is selected.
    pub need_any: u32,
    /// 1 when a histogram held fewer candidates than needed (inconsistent inputs).
    pub error: u32,
    /// Padding.
    pub _pad: u32,
}
const _: () = assert!(std::mem::size_of::<GpuSelect>() == 32);

impl From<&RadixSelect> for GpuSelect {
    fn from(s: &RadixSelect) -> Self {
        GpuSelect {
            prefix_hi: (s.prefix >> 32) as u32,
            prefix_lo: s.prefix as u32,
            shift: s.shift,
            need: s.need,
            done: s.done as u32,
            need_any: s.need_any as u32,
            error: 0,
            _pad: 0,
        }
    }
}

/// One block of a summation tree (WGSL `Block`): its member, first input,
/// number of inputs (at most `REDUCE_WG`) and the index its sum is written to.
#[repr(C)]
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Pod, Zeroable)]
pub struct GpuBlock {
    /// Member.
    pub member: u32,
    /// First input.
    pub first: u32,
    /// Inputs of the block.
    pub count: u32,
    /// Where the block's sum goes.
    pub out: u32,
}
const _: () = assert!(std::mem::size_of::<GpuBlock>() == 16);

/// The summation trees of several members at once: each member's tree has
/// exactly the blocks of [`crate::cpu::reduce_threats::tree_sum`] over its own
/// values, so each member's sum has the bits of the member summed alone.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct TreePlan {
    /// The blocks of each level (level 0 reads the inputs, later levels the partials).
    pub levels: Vec<Vec<GpuBlock>>,
    /// Partial sums the trees need, finals included.
    pub partials: usize,
    /// Index of member 0's final sum; member m's is at `finals + m`.
    pub finals: usize,
}

impl TreePlan {
    /// Trees over `segments`: (first input, number of inputs) per member.
    pub fn new(segments: &[(u32, u32)]) -> Self {
        use crate::cpu::reduce_threats::{tree_levels, REDUCE_WG};
        let per: Vec<Vec<usize>> = segments.iter().map(|&(_, n)| tree_levels(n as usize)).collect();
        let depth = per.iter().map(Vec::len).max().unwrap_or(0);
        // Intermediate levels, level by level, then one final per member.
        let mut base = vec![vec![0usize; depth]; segments.len()];
        let mut offset = 0;
        for l in 0..depth {
            for (m, lv) in per.iter().enumerate() {
                if l + 1 < lv.len() {
                    base[m][l] = offset;
                    offset += lv[l];
                }
            }
        }
        let finals = offset;
        let mut levels = vec![Vec::new(); depth];
        for (m, lv) in per.iter().enumerate() {
            for (l, &blocks) in lv.iter().enumerate() {
                let (first, inputs) =
                    if l == 0 { (segments[m].0 as usize, segments[m].1 as usize) } else { (base[m][l - 1], lv[l - 1]) };
                for b in 0..blocks {
                    let out = if l + 1 == lv.len() { finals + m } else { base[m][l] + b };
                    levels[l].push(GpuBlock {
                        member: m as u32,
                        first: (first + b * REDUCE_WG) as u32,
                        count: inputs.saturating_sub(b * REDUCE_WG).min(REDUCE_WG) as u32,
                        out: out as u32,
                    });
                }
            }
        }
        TreePlan { levels, partials: finals + segments.len(), finals }
    }

    /// The plan with every input and output index moved by `by` (for trees
    /// stored one after another in one buffer; level 0 inputs stay).
    pub fn shifted(&self, by: usize) -> Vec<Vec<GpuBlock>> {
        self.levels
            .iter()
            .enumerate()
            .map(|(l, blocks)| {
                blocks
                    .iter()
                    .map(|b| GpuBlock {
                        first: if l == 0 { b.first } else { b.first + by as u32 },
                        out: b.out + by as u32,
                        ..*b
                    })
                    .collect()
            })
            .collect()
    }
}

/// Counters of the threat reduction (WGSL `Counters`, atomics).
#[repr(C)]
#[derive(Clone, Copy, Debug, Default, PartialEq, Pod, Zeroable)]
pub struct GpuCounters {
    /// Perceived threats.
    pub n_perceived: u32,
    /// Alerted defenders.
    pub n_alerted: u32,
    /// Alerted outer defenders.
    pub n_alerted_outer: u32,
    /// Padding.
    pub _pad: u32,
    /// Perceived threats of each threat group.
    pub group_perceived: [u32; MAX_THREAT_GROUPS],
    /// The clustered analysis: each cluster's perceived threats.
    pub cluster_count: [u32; MAX_CLUSTERS],
    /// The clustered analysis: how many clusters.
    pub n_clusters: u32,
    /// Padding.
    pub _pad1: [u32; 3],
}
const _: () = assert!(std::mem::size_of::<GpuCounters>() == 64);

/// One member of a GPU simulation (the only one, for a single simulation).
pub struct GpuMember {
    /// The scenario.
    pub sc: Scenario,
    /// Leaders (advanced on the CPU, uploaded each step).
    pub leaders: Leaders,
    /// Where the member's agents lie in the shared buffers.
    pub range: MemberRange,
}
