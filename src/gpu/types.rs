//! Structs that cross to WGSL, each declared once with
//! [`gpu_struct!`](crate::kernel::wgsl): the `#[repr(C)]` Pod struct (a `Gpu`
//! prefix) with its padding computed, and its WGSL twin, which
//! [`wgsl_structs`] hands to the header of every shader
//! (`crate::gpu::shader::wgsl_header`); tests/gpu_layout.rs checks each one's
//! fields against naga's reflection of that text. Built from host types with
//! `From`. The frame's and the metric passes' structs are declared here too
//! (re-exported by `gpu::draw` and `gpu::metrics`), so the header can hold them.

use crate::analysis::ThreatAnalysis;
use crate::cpu::select_barrier::RadixSelect;
pub use crate::kernel::dim::Dim;
/// The parameter structs moved to the passes layer (shared with the CPU kernels).
pub use crate::kernel::params::{GpuLaw, GpuParams, MemberLayout, Vec4};
use crate::kernel::wgsl::gpu_struct;
use crate::params::{MAX_CLUSTERS, MAX_THREAT_GROUPS, NUM_CLASSES};
use crate::scenario::Scenario;
use crate::space::Vector;
use crate::state::{Leaders, MemberRange};
use glam::Vec3A;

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

gpu_struct! {
    /// Values of one step that the host stages set (WGSL `Step`): the leaders at
    /// the start of the step, then the threat analysis.
    pub struct GpuStep as "Step" {
        /// Defense leader position `q_d`.
        q_d: [f32; 2],
        /// Defense leader velocity `p_d`.
        p_d: [f32; 2],
        /// Centre of the perceived threats.
        p_c: [f32; 2],
        /// Unit threat direction.
        d_threat: [f32; 2],
        /// `sigma_repel`.
        sigma_repel: f32,
        /// `sigma_strength`.
        sigma_strength: f32,
        /// Barrier units wanted, `n_barrier` (the selection takes at most the candidates).
        n_barrier: u32,
        /// 1 when the barrier units' reactions act this step (`n_barrier > 0`).
        reaction: u32,
        /// Each threat group's leader: `[q_r.x, q_r.y, p_r.x, p_r.y]` (unused groups zero).
        threat_leader: [[f32; 4]; MAX_THREAT_GROUPS],
        /// Each front (barrier lane): `[d.x, d.y, sigma_repel, sigma_strength]`.
        front: [[f32; 4]; MAX_CLUSTERS],
        /// Each front's barrier units (a `vec4<u32>`).
        front_n: [u32; MAX_CLUSTERS],
        /// Fronts of the analysis (the lanes in use).
        n_fronts: u32,
        /// The step being simulated (the counter of the run's draws, `rng::draw_u32`).
        step: u32,
    }
}

impl From<(&Leaders, &ThreatAnalysis)> for GpuStep {
    fn from((l, an): (&Leaders, &ThreatAnalysis)) -> Self {
        GpuStep::of(l, an, 0)
    }
}

/// The first two components of `v`.
fn xy<V: Vector>(v: V) -> [f32; 2] {
    [v.component(0), v.component(1)]
}

/// The three components of `v` (the plane's `z` is 0).
fn xyz<V: Vector>(v: V) -> [f32; 3] {
    [v.component(0), v.component(1), if V::DIM > 2 { v.component(2) } else { 0.0 }]
}

impl GpuStep {
    /// The planar Step of leaders `l` and analysis `an` at step `step` (of a
    /// 2-D space; the components beyond the plane's are not read).
    pub fn of<V: Vector>(l: &Leaders<V>, an: &ThreatAnalysis<V>, step: u32) -> Self {
        GpuStep {
            q_d: xy(l.q_d),
            p_d: xy(l.p_d),
            p_c: xy(an.p_c),
            d_threat: xy(an.d_threat),
            sigma_repel: an.sigma_repel,
            sigma_strength: an.sigma_strength,
            n_barrier: an.n_barrier,
            reaction: (an.n_barrier > 0) as u32,
            threat_leader: std::array::from_fn(|g| {
                let t = &l.threat[g];
                let ([qx, qy], [px, py]) = (xy(t.q), xy(t.p));
                [qx, qy, px, py]
            }),
            front: an.fronts.map(|f| {
                let [dx, dy] = xy(f.d_threat);
                [dx, dy, f.sigma_repel, f.sigma_strength]
            }),
            front_n: an.fronts.map(|f| f.n_barrier),
            n_fronts: an.n_fronts,
            step,
            _pad: Default::default(),
        }
    }
}

gpu_struct! {
    /// [`GpuStep`] in 3-D (WGSL `Step` of the 3-D modules): the leaders and the
    /// analysis' vectors are `vec3<f32>` (each scalar in the fourth word of a
    /// vector's row), the threat leaders' and the fronts' vectors arrays of
    /// `vec3<f32>`. The shaders read either through the header's accessors
    /// ([`step_accessors`]): `S.q_d`, `S.p_d`, `S.p_c`, `S.d_threat` are `vecN`
    /// in both.
    pub struct GpuStep3 as "Step" {
        /// Defense leader position `q_d`.
        q_d: [f32; 3],
        /// `sigma_repel`.
        sigma_repel: f32,
        /// Defense leader velocity `p_d`.
        p_d: [f32; 3],
        /// `sigma_strength`.
        sigma_strength: f32,
        /// Centre of the perceived threats.
        p_c: [f32; 3],
        /// Barrier units wanted, `n_barrier`.
        n_barrier: u32,
        /// Unit threat direction.
        d_threat: [f32; 3],
        /// 1 when the barrier units' reactions act this step (`n_barrier > 0`).
        reaction: u32,
        /// Each threat group's leader position `q_r` (unused groups zero).
        threat_q: [Vec3A; MAX_THREAT_GROUPS],
        /// Each threat group's leader velocity `p_r`.
        threat_p: [Vec3A; MAX_THREAT_GROUPS],
        /// Each front's direction.
        front_d: [Vec3A; MAX_CLUSTERS],
        /// Each front's `sigma_repel` (a `vec4<f32>`).
        front_repel: [f32; MAX_CLUSTERS],
        /// Each front's `sigma_strength` (a `vec4<f32>`).
        front_strength: [f32; MAX_CLUSTERS],
        /// Each front's barrier units (a `vec4<u32>`).
        front_n: [u32; MAX_CLUSTERS],
        /// Fronts of the analysis (the lanes in use).
        n_fronts: u32,
        /// The step being simulated (the counter of the run's draws, `rng::draw_u32`).
        step: u32,
    }
}

impl GpuStep3 {
    /// The 3-D Step of leaders `l` and analysis `an` at step `step`.
    pub fn of<V: Vector>(l: &Leaders<V>, an: &ThreatAnalysis<V>, step: u32) -> Self {
        let v3 = |v: V| Vec3A::from(xyz(v));
        GpuStep3 {
            q_d: xyz(l.q_d),
            sigma_repel: an.sigma_repel,
            p_d: xyz(l.p_d),
            sigma_strength: an.sigma_strength,
            p_c: xyz(an.p_c),
            n_barrier: an.n_barrier,
            d_threat: xyz(an.d_threat),
            reaction: (an.n_barrier > 0) as u32,
            threat_q: l.threat.map(|t| v3(t.q)),
            threat_p: l.threat.map(|t| v3(t.p)),
            front_d: an.fronts.map(|f| v3(f.d_threat)),
            front_repel: an.fronts.map(|f| f.sigma_repel),
            front_strength: an.fronts.map(|f| f.sigma_strength),
            front_n: an.fronts.map(|f| f.n_barrier),
            n_fronts: an.n_fronts,
            step,
            _pad: Default::default(),
        }
    }
}

/// Bytes of one member's `Step` in dimension `dim`.
pub const fn step_bytes(dim: Dim) -> usize {
    match dim {
        Dim::Two => std::mem::size_of::<GpuStep>(),
        Dim::Three => std::mem::size_of::<GpuStep3>(),
    }
}

/// Appends the `Step` of leaders `l` and analysis `an` in the dimension of `V`
/// ([`GpuStep`] or [`GpuStep3`]) to `out`.
pub fn push_step<V: Vector>(out: &mut Vec<u8>, l: &Leaders<V>, an: &ThreatAnalysis<V>, step: u32) {
    match Dim::of::<V>() {
        Dim::Two => out.extend_from_slice(bytemuck::bytes_of(&GpuStep::of(l, an, step))),
        Dim::Three => out.extend_from_slice(bytemuck::bytes_of(&GpuStep3::of(l, an, step))),
    }
}

/// The header's accessors of what `Step` holds per threat group and front,
/// the same calls in both dimensions: `leader_q(g)`, `leader_p(g)`,
/// `front_dir(k)` (`vecN`), `front_sigma_repel(k)`, `front_sigma_strength(k)`;
/// and `to_vecN`, a `vec3<f32>` of the host's structs as a vector of the space.
pub fn step_accessors(dim: Dim) -> &'static str {
    match dim {
        Dim::Two => {
            "fn leader_q(g: u32) -> vecN { return S.threat_leader[g].xy; }\n\
             fn leader_p(g: u32) -> vecN { return S.threat_leader[g].zw; }\n\
             fn front_dir(k: u32) -> vecN { return S.front[k].xy; }\n\
             fn front_sigma_repel(k: u32) -> f32 { return S.front[k].z; }\n\
             fn front_sigma_strength(k: u32) -> f32 { return S.front[k].w; }\n\
             fn to_vecN(v: vec3<f32>) -> vecN { return v.xy; }\n"
        }
        Dim::Three => {
            "fn leader_q(g: u32) -> vecN { return S.threat_q[g]; }\n\
             fn leader_p(g: u32) -> vecN { return S.threat_p[g]; }\n\
             fn front_dir(k: u32) -> vecN { return S.front_d[k]; }\n\
             fn front_sigma_repel(k: u32) -> f32 { return S.front_repel[k]; }\n\
             fn front_sigma_strength(k: u32) -> f32 { return S.front_strength[k]; }\n\
             fn to_vecN(v: vec3<f32>) -> vecN { return v; }\n"
        }
    }
}

gpu_struct! {
    /// The state of one member's radix select of the barrier units on the GPU
    /// (WGSL `Select`): [`RadixSelect`] with the 64-bit prefix in two words, kept
    /// on the device between the rounds.
    #[derive(Eq)]
    pub struct GpuSelect as "Select" {
        /// Prefix (the threshold once done), high word.
        prefix_hi: u32,
        /// Prefix, low word.
        prefix_lo: u32,
        /// Shift of the byte the next round counts (56 .. 0).
        shift: u32,
        /// Candidates still to select among those matching the prefix.
        need: u32,
        /// 1 once the threshold is known.
        done: u32,
        /// 1 when anything is selected.
        need_any: u32,
        /// 1 when a histogram held fewer candidates than needed (inconsistent inputs).
        error: u32,
    }
}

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
            _pad: Default::default(),
        }
    }
}

gpu_struct! {
    /// One block of a summation tree (WGSL `Block`): its member, first input,
    /// number of inputs (at most `REDUCE_WG`) and the index its sum is written to.
    #[derive(Eq)]
    pub struct GpuBlock as "Block" {
        /// Member.
        member: u32,
        /// First input.
        first: u32,
        /// Inputs of the block.
        count: u32,
        /// Where the block's sum goes.
        out: u32,
    }
}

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
                        _pad: Default::default(),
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

gpu_struct! {
    /// Counters of the threat reduction (WGSL `Counters`, atomics).
    pub struct GpuCounters as atomic "Counters" {
        /// Perceived threats.
        n_perceived: u32,
        /// Alerted defenders.
        n_alerted: u32,
        /// Alerted outer defenders.
        n_alerted_outer: u32,
        /// Perceived threats of each threat group.
        group_perceived: [u32; MAX_THREAT_GROUPS],
        /// The clustered analysis: each cluster's perceived threats.
        cluster_count: [u32; MAX_CLUSTERS],
        /// The clustered analysis: how many clusters.
        n_clusters: u32,
    }
}

gpu_struct! {
    /// One member's counters of the metric passes (WGSL `MetricCounters`,
    /// atomics; `shaders/metrics.wgsl`).
    pub struct GpuMetricCounters as atomic "MetricCounters" {
        /// Defense agents within `w_skin` of their class's target ring.
        in_band: u32,
        /// Defense agents within `w_skin / 2` of it.
        in_strict: u32,
        /// Threat agents in the core (within `core_radius` of `q_d`).
        core: u32,
        /// Barrier units.
        n_barrier: u32,
        /// DRUR: alerted defense agents within the half-angle of the threat direction.
        drur: u32,
        /// Agents with a non-finite position or velocity (the guard).
        non_finite: u32,
        /// Threat agents in the core, per threat group.
        group_core: [u32; MAX_THREAT_GROUPS],
    }
}

gpu_struct! {
    /// What the metric passes need of a member besides its `Params` and `Step`
    /// (WGSL `MetricView`).
    pub struct GpuMetricView as "MetricView" {
        /// Centre of the member's threat group (for DRUR; `z` 0 in 2-D, read
        /// as `vecN` by `to_vecN`).
        centre: [f32; 3],
        /// 1 when `centre` is defined and differs from `q_d`.
        has_centre: u32,
        /// First of each class among the member's sorted keys (a `vec4<u32>`).
        class_start: [u32; 4],
        /// Agents per class.
        class_count: [u32; 4],
        /// DRUR half-angle (radians).
        half_angle: f32,
        /// Its cosine (the 3-D cone's test, computed on the host as the CPU does).
        cos_half: f32,
        /// Layer width.
        w_skin: f32,
        /// Core radius.
        core_radius: f32,
        /// Distance between the four trees in the partials buffer.
        tree_stride: u32,
        /// The member's first sort slot (the defense agents of the members before it).
        def_start: u32,
        /// Defense agents of all members.
        n_def_all: u32,
        /// The member's threat agents (the DRUR centre's divisor, `metrics_centre`).
        n_threat: u32,
        /// Index of member 0's final sum of trees 0-2 (in each tree), where
        /// `metrics_centre` reads tree 2's.
        tree_final: u32,
    }
}

gpu_struct! {
    /// The view of a frame (WGSL `View`; `shaders/render.wgsl`): the colours
    /// (16-byte rows) first, then the scalars.
    pub struct GpuView as "View" {
        /// Defense colours by class.
        defense: [[f32; 4]; NUM_CLASSES],
        /// Alerted colours by class.
        alerted: [[f32; 4]; NUM_CLASSES],
        /// Threat colours by group.
        threat: [[f32; 4]; MAX_THREAT_GROUPS],
        /// Barrier outline colours by cluster (the `barrier` value minus 1).
        barrier: [[f32; 4]; MAX_CLUSTERS],
        /// Link colour.
        link: [f32; 4],
        /// Camera centre (world).
        center: [f32; 2],
        /// Pixels per world unit.
        scale: f32,
        /// Agent half-length (pixels).
        size_px: f32,
        /// Image size (pixels).
        viewport: [f32; 2],
        /// Links per agent.
        max_links: u32,
        /// Threat size relative to defense.
        threat_size: f32,
        /// Barrier outline scale.
        outline_scale: f32,
        /// Defense agents (ids below are defense).
        n_defense: u32,
        /// The view plane's horizontal axis (a component of the space's vector).
        axis_u: u32,
        /// Its vertical axis.
        axis_v: u32,
        /// The depth axis (3-D views; read only with `cue`).
        axis_d: u32,
        /// The sign that makes depth grow toward the viewer.
        depth_sign: f32,
        /// Depth of the depth cue's far face.
        depth_far: f32,
        /// Depth of its near face.
        depth_near: f32,
        /// The depth cue's shade at the far face.
        shade_far: f32,
        /// The depth cue's size at the far face.
        size_far: f32,
        /// 1: shade and size by depth (3-D views); 0: not (planar frames).
        cue: u32,
        /// 1: instance k draws agent `order[k]` (back to front); 0: agent k.
        sorted: u32,
    }
}

gpu_struct! {
    /// One line segment of a frame (WGSL `Segment`): a threat path's leg in 3-D views.
    pub struct GpuSegment as "Segment" {
        /// Colour.
        color: [f32; 4],
        /// One end (pixels).
        a: [f32; 2],
        /// The other end (pixels).
        b: [f32; 2],
    }
}

gpu_struct! {
    /// One circle of a frame (WGSL `Circle`).
    pub struct GpuCircle as "Circle" {
        /// Centre (pixels).
        center: [f32; 2],
        /// Radius (pixels).
        radius: f32,
        /// Stroke width (pixels).
        thickness: f32,
        /// Colour.
        color: [f32; 4],
    }
}

gpu_struct! {
    /// One pass of the radix sort (WGSL `SortPass`; `gpu::sort`).
    pub struct GpuSortPass as "SortPass" {
        /// Pairs sorted.
        n: u32,
        /// Lowest bit of the digit.
        shift: u32,
        /// The component holding the digit: 1 the key, 0 the segment.
        word: u32,
        /// Tiles of `TILE` pairs.
        tiles: u32,
    }
}

/// The WGSL declarations of the structs above, for the header of every
/// shader, in dimension `dim` (its `Step` and the accessors of its lanes).
pub fn wgsl_structs_in(dim: Dim) -> String {
    [
        match dim {
            Dim::Two => GpuStep::wgsl_struct(),
            Dim::Three => GpuStep3::wgsl_struct(),
        },
        step_accessors(dim).to_string(),
        GpuSelect::wgsl_struct(),
        GpuBlock::wgsl_struct(),
        GpuCounters::wgsl_struct(),
        GpuMetricCounters::wgsl_struct(),
        GpuMetricView::wgsl_struct(),
        GpuView::wgsl_struct(),
        GpuCircle::wgsl_struct(),
        GpuSegment::wgsl_struct(),
        GpuSortPass::wgsl_struct(),
    ]
    .join("\n")
}

/// One member of a GPU simulation (the only one, for a single simulation).
pub struct GpuMember<V: Vector = glam::Vec2> {
    /// The scenario.
    pub sc: Scenario,
    /// Leaders (advanced on the CPU, uploaded each step).
    pub leaders: Leaders<V>,
    /// Where the member's agents lie in the shared buffers.
    pub range: MemberRange,
    /// The reductions in flight to the threat analysis (`network.delay_steps`).
    pub reports: crate::network::ReportRing<V>,
}
