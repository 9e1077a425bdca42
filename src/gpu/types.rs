//! Structs that cross to WGSL: `#[repr(C)]`, `Pod`, a `Gpu` prefix, built from
//! host types with `From`, with compile-time size checks. The WGSL
//! declarations are in `shaders/common.wgsl`; a test reflects them with naga
//! and compares sizes and field offsets, so the two cannot drift.

use bytemuck::{Pod, Zeroable};

use crate::analysis::ThreatAnalysis;
use crate::cpu::select_barrier::RadixSelect;
use crate::cpu::Derived;
use crate::params::{Alignment, DefenseModel, Navigation, OlfatiSaberParams, OsDistance, SkinExponent, NUM_CLASSES};
use crate::scenario::Scenario;
use crate::state::Leaders;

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

/// One Olfati-Saber law (WGSL `Law`).
#[repr(C)]
#[derive(Clone, Copy, Debug, Default, PartialEq, Pod, Zeroable)]
pub struct GpuLaw {
    /// Attraction bound `a`.
    pub a: f32,
    /// Repulsion bound `b`.
    pub b: f32,
    /// Sigma-norm `eps`.
    pub eps: f32,
    /// Bump `h`.
    pub h: f32,
    /// Leader position gain.
    pub c1: f32,
    /// Leader velocity gain.
    pub c2: f32,
    /// 0 sigma-norm, 1 Euclidean.
    pub distance: u32,
    /// 0 linear, 1 bounded.
    pub navigation: u32,
}
const _: () = assert!(std::mem::size_of::<GpuLaw>() == 32);

impl From<&OlfatiSaberParams> for GpuLaw {
    fn from(l: &OlfatiSaberParams) -> Self {
        GpuLaw {
            a: l.a,
            b: l.b,
            eps: l.eps,
            h: l.h,
            c1: l.c1,
            c2: l.c2,
            distance: match l.distance {
                OsDistance::Sigma => 0,
                OsDistance::Euclidean => 1,
            },
            navigation: match l.navigation {
                Navigation::Linear => 0,
                Navigation::Bounded => 1,
            },
        }
    }
}

/// Per-class values padded to a `vec4<f32>` (the fourth lane is unused).
pub type Vec4 = [f32; 4];

fn per_class(v: [f32; NUM_CLASSES]) -> Vec4 {
    [v[0], v[1], v[2], 0.0]
}

/// Constants of a run (WGSL `Params`, a uniform buffer).
#[repr(C)]
#[derive(Clone, Copy, Debug, Default, PartialEq, Pod, Zeroable)]
pub struct GpuParams {
    /// End of the member's agents (global index: its agents are `first..n_total`).
    pub n_total: u32,
    /// End of the member's defense (its defense agents are `first..n_defense`).
    pub n_defense: u32,
    /// The member's grid table size minus one.
    pub mask: u32,
    /// 1 for the adaptive model, 0 for the traditional one.
    pub adaptive: u32,
    /// Grid cell edge.
    pub cell_size: f32,
    /// `1 / cell_size`.
    pub inv_cell: f32,
    /// Time step.
    pub dt: f32,
    /// Soft-core `eps` of the defense.
    pub eps: f32,
    /// Safety radius `d_k`.
    pub d: Vec4,
    /// Perception radius `r_k`.
    pub r: Vec4,
    /// Masses per class.
    pub mass: Vec4,
    /// Detection radius `rho_threat(k)`.
    pub rho_threat: Vec4,
    /// Target ring radius.
    pub r_target: Vec4,
    /// Leader position gain `c1g(k)`.
    pub c1g: Vec4,
    /// Leader velocity gain `c2g(k)`.
    pub c2g: Vec4,
    /// Query radius of `alpha` per class.
    pub pair_query: Vec4,
    /// Skin pair safety radius for (k, l): row k.
    pub pair_d: [Vec4; NUM_CLASSES],
    /// Skin pair perception radius for (k, l).
    pub pair_r: [Vec4; NUM_CLASSES],
    /// Coupling `c1a[k][l]`.
    pub c1a: [Vec4; NUM_CLASSES],
    /// Coupling `c2a[k][l]`.
    pub c2a: [Vec4; NUM_CLASSES],
    /// Traditional defense: Euclidean range per class.
    pub os_def_r: Vec4,
    /// Traditional defense: `r_alpha` per class.
    pub os_def_r_alpha: Vec4,
    /// Traditional defense: `d_alpha` (or `d`) per class.
    pub os_def_d_alpha: Vec4,
    /// Traditional defense: Euclidean `d` per class.
    pub os_def_d: Vec4,
    /// `phi_skin` repulsion coefficient.
    pub a: f32,
    /// `phi_skin` attraction coefficient.
    pub b: f32,
    /// `lambda_skin`.
    pub lambda: f32,
    /// 0 normalised, 1 literal.
    pub exponent: u32,
    /// 0 uniform, 1 bump.
    pub alignment: u32,
    /// Bump `h` of the alignment.
    pub bump_h: f32,
    /// `alpha_gamma`.
    pub alpha_gamma: f32,
    /// Defense speed limit.
    pub v_max_defense: f32,
    /// 1 when the skin force acts.
    pub skin_enabled: u32,
    /// `F_scale`.
    pub f_scale: f32,
    /// `w_skin`.
    pub w_skin: f32,
    /// `a_fine`.
    pub a_fine: f32,
    /// `xi_base`.
    pub xi_base: f32,
    /// `k_damp`.
    pub k_damp: f32,
    /// `F_tan`.
    pub f_tan: f32,
    /// `F_base`.
    pub f_base: f32,
    /// `F_max`.
    pub f_max: f32,
    /// `rho_repel`.
    pub rho_repel: f32,
    /// Barrier repulsion cut-off.
    pub repel_cutoff: f32,
    /// `k_contact`.
    pub k_contact: f32,
    /// Threat mass.
    pub threat_mass: f32,
    /// Threat speed limit.
    pub v_max_threat: f32,
    /// Largest `r_k` of a populated class.
    pub r_max: f32,
    /// Largest `d_k` of a populated class.
    pub d_max: f32,
    /// Largest detection radius.
    pub rho_threat_max: f32,
    /// Threat Euclidean range `r`.
    pub threat_r: f32,
    /// Threat `r_alpha`.
    pub threat_r_alpha: f32,
    /// Threat `d_alpha` (or `d`).
    pub threat_d_alpha: f32,
    /// Threat Euclidean `d`.
    pub threat_d: f32,
    /// `1 / coarse cell edge` of the detection occupancy table.
    pub coarse_inv: f32,
    /// The member's coarse table size minus one.
    pub coarse_mask: u32,
    /// The member's first agent.
    pub first: u32,
    /// Agents of all members.
    pub n_all: u32,
    /// First bucket of the member's grid table.
    pub table_start: u32,
    /// First bucket of the member's coarse table.
    pub coarse_start: u32,
    /// Buckets of all members' grid tables.
    pub table_all: u32,
    /// The threat swarm's law.
    pub threat_law: GpuLaw,
    /// The traditional defense's law.
    pub defense_law: GpuLaw,
}
const _: () = assert!(std::mem::size_of::<GpuParams>() == 624);
const _: () = assert!(std::mem::size_of::<GpuParams>() % 16 == 0);

/// Where one member lies in the shared buffers of a GPU simulation.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct MemberLayout {
    /// First agent.
    pub first: u32,
    /// Defense agents.
    pub n_defense: u32,
    /// Agents.
    pub n: u32,
    /// First bucket and size of its grid table.
    pub table_start: u32,
    /// Buckets of its grid table (a power of two).
    pub table: u32,
    /// First bucket of its coarse table.
    pub coarse_start: u32,
    /// Buckets of its coarse table (a power of two).
    pub coarse: u32,
    /// Agents of all members.
    pub n_all: u32,
    /// Buckets of all members' grid tables.
    pub table_all: u32,
}

impl GpuParams {
    /// Constants of one member laid out as `at`.
    pub fn new(sc: &Scenario, dv: &Derived, at: &MemberLayout) -> Self {
        let d = &sc.defense;
        let s = &sc.skin;
        let r = &sc.response;
        let row = |f: &dyn Fn(usize, usize) -> f32| -> [Vec4; NUM_CLASSES] {
            std::array::from_fn(|k| [f(k, 0), f(k, 1), f(k, 2), 0.0])
        };
        GpuParams {
            n_total: at.first + at.n,
            n_defense: at.first + at.n_defense,
            mask: at.table - 1,
            adaptive: (sc.model == DefenseModel::Adaptive) as u32,
            cell_size: sc.cell_size(),
            inv_cell: 1.0 / sc.cell_size(),
            dt: sc.dt,
            eps: d.eps,
            d: per_class(d.safety_radius),
            r: per_class(dv.r),
            mass: per_class(d.mass),
            rho_threat: per_class(r.rho_threat),
            r_target: per_class(s.r_target),
            c1g: per_class(d.c1g),
            c2g: per_class(d.c2g),
            pair_query: per_class(dv.pair_query),
            pair_d: row(&|k, l| dv.skin_pair[k][l].d),
            pair_r: row(&|k, l| dv.skin_pair[k][l].r),
            c1a: row(&|k, l| d.c1a[k][l]),
            c2a: row(&|k, l| d.c2a[k][l]),
            os_def_r: per_class(std::array::from_fn(|k| dv.os_defense[k].r)),
            os_def_r_alpha: per_class(std::array::from_fn(|k| dv.os_defense[k].r_alpha)),
            os_def_d_alpha: per_class(std::array::from_fn(|k| dv.os_defense[k].d_alpha)),
            os_def_d: per_class(std::array::from_fn(|k| dv.os_defense[k].d)),
            a: d.a,
            b: d.b,
            lambda: d.lambda_skin,
            exponent: match d.exponent {
                SkinExponent::Normalised => 0,
                SkinExponent::Literal => 1,
            },
            alignment: match d.alignment {
                Alignment::Uniform => 0,
                Alignment::Bump => 1,
            },
            bump_h: d.bump_h,
            alpha_gamma: d.alpha_gamma,
            v_max_defense: d.v_max,
            skin_enabled: s.enabled as u32,
            f_scale: s.f_scale,
            w_skin: s.w_skin,
            a_fine: s.a_fine,
            xi_base: s.xi_base,
            k_damp: s.k_damp,
            f_tan: r.f_tan,
            f_base: r.f_base,
            f_max: r.f_max,
            rho_repel: r.rho_repel,
            repel_cutoff: r.repel_cutoff,
            k_contact: r.k_contact,
            threat_mass: sc.threat.mass,
            v_max_threat: sc.threat.v_max,
            r_max: dv.r_max,
            d_max: dv.d_max,
            rho_threat_max: dv.rho_threat_max,
            threat_r: dv.os_threat.r,
            threat_r_alpha: dv.os_threat.r_alpha,
            threat_d_alpha: dv.os_threat.d_alpha,
            threat_d: dv.os_threat.d,
            coarse_inv: 1.0 / sc.coarse_cell_size(),
            coarse_mask: at.coarse - 1,
            first: at.first,
            n_all: at.n_all,
            table_start: at.table_start,
            coarse_start: at.coarse_start,
            table_all: at.table_all,
            threat_law: GpuLaw::from(&sc.threat.law),
            defense_law: GpuLaw::from(&sc.traditional.law),
        }
    }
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
    /// Threat leader position `q_r`.
    pub q_r: [f32; 2],
    /// Threat leader velocity `p_r`.
    pub p_r: [f32; 2],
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
}
const _: () = assert!(std::mem::size_of::<GpuStep>() == 64);

impl From<(&Leaders, &ThreatAnalysis)> for GpuStep {
    fn from((l, an): (&Leaders, &ThreatAnalysis)) -> Self {
        GpuStep {
            q_d: l.q_d.into(),
            p_d: l.p_d.into(),
            q_r: l.q_r.into(),
            p_r: l.p_r.into(),
            p_c: an.p_c.into(),
            d_threat: an.d_threat.into(),
            sigma_repel: an.sigma_repel,
            sigma_strength: an.sigma_strength,
            n_barrier: an.n_barrier,
            reaction: (an.n_barrier > 0) as u32,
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
}
const _: () = assert!(std::mem::size_of::<GpuCounters>() == 16);
