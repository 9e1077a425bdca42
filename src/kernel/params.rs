//! The parameters every kernel reads, on both backends: [`GpuParams`] (WGSL
//! `Params`, generated with its layout from the one declaration below by
//! [`gpu_struct!`](super::wgsl)) is the one translation of a [`Scenario`]; the CPU kernels read `v.p.<field>` where the shaders read
//! `P.<field>`. [`Derived`] holds the per-run quantities that the translation
//! computes (maxima over populated classes, pair tables, sigma-norm ranges).
//! tests/gpu_layout.rs checks naga's reflection of the generated WGSL against
//! the generated field lists.

use super::wgsl::gpu_struct;
use crate::model::{OsNavigation, OsPairLaw, OsRanges, SkinPair};
use crate::params::decl::KernelValue;
use crate::params::network::network_kernel;
use crate::params::obstacle::obstacle_kernel;
use crate::params::{defense_kernel, response_kernel, sensing_kernel, skin_kernel};
use crate::params::{
    Alignment, Analysis, DefenseModel, Detection, Fusion, Navigation, OlfatiSaberParams, OsDistance, PairRadius,
    SkinExponent, ThreatParams, MAX_THREAT_GROUPS, NUM_CLASSES, THREAT_CLASS,
};
use crate::scenario::Scenario;

/// Quantities derived once per run from the scenario.
#[derive(Clone, Debug)]
pub struct Derived {
    /// Perception (= communication) radius `r_k` per class.
    pub r: [f32; NUM_CLASSES],
    /// Largest `r_k` of a populated class.
    pub r_max: f32,
    /// Largest safety radius `d_k` of a populated class.
    pub d_max: f32,
    /// Largest detection radius of a populated class.
    pub rho_threat_max: f32,
    /// Skin pair coefficients for (class of i, class of j).
    pub skin_pair: [[SkinPair; NUM_CLASSES]; NUM_CLASSES],
    /// Query radius of `alpha` for an agent of class k (max pair range over l).
    pub pair_query: [f32; NUM_CLASSES],
    /// Olfati-Saber ranges of each threat group.
    pub os_threat: Vec<OsRanges>,
    /// Olfati-Saber ranges of the traditional defense, per class.
    pub os_defense: [OsRanges; NUM_CLASSES],
}

impl Derived {
    /// Derives the per-run constants.
    pub fn new(sc: &Scenario) -> Self {
        let d = &sc.defense;
        let populated = |k: usize| d.counts[k] > 0;
        let r: [f32; NUM_CLASSES] = std::array::from_fn(|k| d.perception_radius(k));
        let max_over =
            |f: &dyn Fn(usize) -> f32| (0..NUM_CLASSES).filter(|&k| populated(k)).map(f).fold(0.0f32, f32::max);
        let skin_pair: [[SkinPair; NUM_CLASSES]; NUM_CLASSES] = std::array::from_fn(|k| {
            std::array::from_fn(|l| {
                let dk = match d.pair_radius {
                    PairRadius::Own => d.safety_radius[k],
                    PairRadius::Symmetric => 0.5 * (d.safety_radius[k] + d.safety_radius[l]),
                };
                SkinPair {
                    a: d.a,
                    b: d.b,
                    lambda: d.lambda_skin,
                    d: dk,
                    r: d.perception_factor * dk,
                    exponent: d.exponent,
                }
            })
        });
        let pair_query = std::array::from_fn(|k| skin_pair[k].iter().map(|p| p.r).fold(0.0f32, f32::max));
        let law = &sc.traditional.law;
        Derived {
            r,
            r_max: max_over(&|k| r[k]),
            d_max: max_over(&|k| d.safety_radius[k]),
            rho_threat_max: max_over(&|k| sc.response.rho_threat[k]),
            skin_pair,
            pair_query,
            os_threat: sc.threat_groups().iter().map(|t| OsRanges::new(t.d, t.r, t.law.eps)).collect(),
            os_defense: std::array::from_fn(|k| OsRanges::new(d.safety_radius[k], r[k], law.eps)),
        }
    }
}

gpu_struct! {
    /// One Olfati-Saber law (WGSL `Law`).
    pub struct GpuLaw as "Law" {
        /// Attraction bound `a`.
        a: f32,
        /// Repulsion bound `b`.
        b: f32,
        /// Sigma-norm `eps`.
        eps: f32,
        /// Bump `h`.
        h: f32,
        /// Leader position gain.
        c1: f32,
        /// Leader velocity gain.
        c2: f32,
        /// 0 sigma-norm, 1 Euclidean.
        distance: u32,
        /// 0 linear, 1 bounded.
        navigation: u32,
    }
}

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
            _pad: Default::default(),
        }
    }
}

gpu_struct! {
    /// One threat group's constants (WGSL `ThreatGroup`).
    pub struct GpuThreat as "ThreatGroup" {
        /// The group's Olfati-Saber law.
        law: GpuLaw,
        /// Mass of its agents.
        mass: f32,
        /// Speed limit of its agents.
        v_max: f32,
        /// Euclidean range `r`.
        r: f32,
        /// `r_alpha`.
        r_alpha: f32,
        /// `d_alpha` (or `d`).
        d_alpha: f32,
        /// Euclidean `d`.
        d: f32,
    }
}

impl GpuThreat {
    fn new(t: &ThreatParams, rg: &OsRanges) -> Self {
        GpuThreat {
            law: GpuLaw::from(&t.law),
            mass: t.mass,
            v_max: t.v_max,
            r: rg.r,
            r_alpha: rg.r_alpha,
            d_alpha: rg.d_alpha,
            d: rg.d,
            _pad: Default::default(),
        }
    }
}

/// Per-class values padded to a `vec4<f32>` (the fourth lane is unused).
pub type Vec4 = [f32; 4];

fn per_class(v: [f32; NUM_CLASSES]) -> Vec4 {
    [v[0], v[1], v[2], 0.0]
}

/// Declares `GpuParams` from its hand-written fields (the values the
/// translation computes) and the lists of kernel parameters that the tables
/// append (`[mount: name: type = field, meaning; ...]`, one per table; see
/// [`param_table!`](crate::params::decl)): each listed parameter is a field
/// after the hand-written ones, named as the kernels read it, with the table
/// line's meaning as its doc, and [`GpuParams::new`] copies its value from
/// `sc.mount.field` ([`KernelValue::gpu`]).
macro_rules! gpu_params {
    (
        $(#[$sattr:meta])*
        pub struct $name:ident as $wgsl:literal { $($hand:tt)* }
        $( [$mount:ident: $( $kname:ident : $kty:ty = $kfield:ident, $kdoc:literal; )*] )*
    ) => {
        gpu_struct! {
            $(#[$sattr])*
            pub struct $name as $wgsl {
                $($hand)*
                $($(
                    #[doc = concat!($kdoc, " (`", stringify!($mount), ".", stringify!($kfield), "`, declared `=> kernel`).")]
                    $kname: <$kty as KernelValue>::Gpu,
                )*)*
            }
        }

        impl $name {
            /// The parameters declared `=> kernel`: (scenario key, field), in field order.
            pub const KERNEL_PARAMS: &'static [(&'static str, &'static str)] = &[
                $($( (concat!(stringify!($mount), ".", stringify!($kfield)), stringify!($kname)), )*)*
            ];

            /// The kernel parameters copied from their tables; every other field zero.
            fn kernel_params(sc: &Scenario) -> Self {
                Self { $($( $kname: KernelValue::gpu(sc.$mount.$kfield), )*)* ..bytemuck::Zeroable::zeroed() }
            }
        }
    };
}

// The tables' kernel parameters (lines ending `=> kernel` in src/params.rs),
// appended to the declaration below table by table.
defense_kernel! { defense; skin_kernel! { skin; response_kernel! { response; obstacle_kernel! { obstacle; sensing_kernel! { sensing; network_kernel! { network; gpu_params! {
    /// Constants of a run (WGSL `Params`; bound as storage where ensembles run):
    /// what every kernel of either backend reads of the scenario. The fields
    /// below are the translated values; the parameters the kernels read as
    /// they are follow them, declared on their own lines of `param_table!`
    /// (`=> kernel`). A field's place matters only for its WGSL alignment (a
    /// compile-time check says so); the padding is computed.
    pub struct GpuParams as "Params" {
        /// End of the member's agents (global index: its agents are `first..n_total`).
        n_total: u32,
        /// End of the member's defense (its defense agents are `first..n_defense`).
        n_defense: u32,
        /// The member's grid table size minus one.
        mask: u32,
        /// 1 for the adaptive model, 0 for the traditional one.
        adaptive: u32,
        /// Grid cell edge.
        cell_size: f32,
        /// `1 / cell_size`.
        inv_cell: f32,
        /// Time step.
        dt: f32,
        /// The member's first agent.
        first: u32,
        /// Safety radius `d_k`.
        d: Vec4,
        /// Perception radius `r_k`.
        r: Vec4,
        /// Masses per class.
        mass: Vec4,
        /// Detection radius `rho_threat(k)`.
        rho_threat: Vec4,
        /// Target ring radius.
        r_target: Vec4,
        /// Leader position gain `c1g(k)`.
        c1g: Vec4,
        /// Leader velocity gain `c2g(k)`.
        c2g: Vec4,
        /// Query radius of `alpha` per class.
        pair_query: Vec4,
        /// Skin pair safety radius for (k, l): row k.
        pair_d: [Vec4; NUM_CLASSES],
        /// Skin pair perception radius for (k, l).
        pair_r: [Vec4; NUM_CLASSES],
        /// Coupling `c1a[k][l]`.
        c1a: [Vec4; NUM_CLASSES],
        /// Coupling `c2a[k][l]`.
        c2a: [Vec4; NUM_CLASSES],
        /// Traditional defense: Euclidean range per class.
        os_def_r: Vec4,
        /// Traditional defense: `r_alpha` per class.
        os_def_r_alpha: Vec4,
        /// Traditional defense: `d_alpha` (or `d`) per class.
        os_def_d_alpha: Vec4,
        /// Traditional defense: Euclidean `d` per class.
        os_def_d: Vec4,
        /// The member's obstacle index: its lowest corner `[x, y, z]` and, in
        /// `w`, the inverse of its cell edge (`crate::obstacle::index`).
        obstacle_origin: Vec4,
        /// The member's obstacle index: cells along x, y, z, and its first
        /// entry of the cell array.
        obstacle_grid: [u32; 4],
        /// The traditional defense's law.
        defense_law: GpuLaw,
        /// Each threat group's constants (group `g` of threat class `THREAT_CLASS + g`).
        threat: [GpuThreat; MAX_THREAT_GROUPS],
        /// 0 normalised, 1 literal.
        exponent: u32,
        /// 0 uniform, 1 bump.
        alignment: u32,
        /// Largest `r_k` of a populated class.
        r_max: f32,
        /// Largest `d_k` of a populated class.
        d_max: f32,
        /// Largest detection radius.
        rho_threat_max: f32,
        /// `1 / coarse cell edge` of the detection occupancy table.
        coarse_inv: f32,
        /// The member's coarse table size minus one.
        coarse_mask: u32,
        /// Agents of all members.
        n_all: u32,
        /// First bucket of the member's grid table.
        table_start: u32,
        /// First bucket of the member's coarse table.
        coarse_start: u32,
        /// Buckets of all members' grid tables.
        table_all: u32,
        /// Number of threat groups (the first entries of `threat`).
        n_threat_groups: u32,
        /// The threat analysis: 0 single, 1 clustered.
        analysis: u32,
        /// The run's seed folded to 32 bits (`rng::seed_hash`), for the draws
        /// made during the run (`draw_u32` of `shaders/common.wgsl`).
        seed_hash: u32,
        /// The member's first obstacle (in the obstacle array; issue 22).
        obstacle_first: u32,
        /// The member's number of obstacles (0: no obstacle pass runs for it).
        obstacle_count: u32,
        /// `d_beta = |obstacle.d_beta|_sigma` (sigma-norm with `obstacle.eps`).
        beta_d_sigma: f32,
        /// `r_beta = |obstacle.r_beta|_sigma`.
        beta_r_sigma: f32,
        /// 1 where the analysis reads the sensed estimates (`perceived_pos`,
        /// written by `detect`) instead of the true positions: `sensing.noise_sigma > 0`.
        sensing_estimate: u32,
        /// 1 when the `[network]` table constrains the network (a key off its
        /// default), else 0: the `network` pass's condition (`When::NonZero`).
        network_on: f32,
    }
} } } } } } }

/// The WGSL declarations of the structs above, prepended to every shader
/// with the shared constants (`crate::gpu::shader::wgsl_header`).
pub fn wgsl_structs() -> String {
    [GpuLaw::wgsl_struct(), GpuThreat::wgsl_struct(), GpuParams::wgsl_struct()].join("\n")
}

/// Where one member's obstacles lie in the obstacle arrays, and its index's
/// geometry (made by `crate::obstacle::ObstacleSet`; all zero without obstacles).
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct ObstacleLayout {
    /// First obstacle.
    pub first: u32,
    /// Number of obstacles.
    pub count: u32,
    /// The index's lowest corner and inverse cell edge (`GpuParams::obstacle_origin`).
    pub origin: Vec4,
    /// The index's cells per axis and first cell entry (`GpuParams::obstacle_grid`).
    pub grid: [u32; 4],
}

/// Where one member lies in the shared buffers of a GPU simulation.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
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
    /// Its obstacles (none unless set, [`MemberLayout::with_obstacles`]).
    pub obstacles: ObstacleLayout,
}

impl MemberLayout {
    /// The same layout with the member's obstacles at `o`.
    pub fn with_obstacles(self, o: ObstacleLayout) -> Self {
        MemberLayout { obstacles: o, ..self }
    }

    /// The layout of a simulation alone in its buffers (`n` agents, the first
    /// `n_defense` of them defense) with grid and coarse tables of `table` and
    /// `coarse` buckets, as the GPU lays out a single member.
    pub fn alone(n_defense: usize, n: usize, table: u32, coarse: u32) -> Self {
        MemberLayout {
            first: 0,
            n_defense: n_defense as u32,
            n: n as u32,
            table_start: 0,
            table,
            coarse_start: 0,
            coarse,
            n_all: n as u32,
            table_all: table,
            obstacles: ObstacleLayout::default(),
        }
    }
}

impl GpuParams {
    /// Constants of one member laid out as `at`: the one translation of the
    /// scenario that both backends' kernels read.
    pub fn new(sc: &Scenario, at: &MemberLayout) -> Self {
        let dv = &Derived::new(sc);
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
            exponent: match d.exponent {
                SkinExponent::Normalised => 0,
                SkinExponent::Literal => 1,
            },
            alignment: match d.alignment {
                Alignment::Uniform => 0,
                Alignment::Bump => 1,
            },
            r_max: dv.r_max,
            d_max: dv.d_max,
            rho_threat_max: dv.rho_threat_max,
            coarse_inv: 1.0 / sc.coarse_cell_size(),
            coarse_mask: at.coarse - 1,
            first: at.first,
            n_all: at.n_all,
            table_start: at.table_start,
            coarse_start: at.coarse_start,
            table_all: at.table_all,
            n_threat_groups: sc.threat_groups().len() as u32,
            analysis: (r.analysis == Analysis::Clustered) as u32,
            seed_hash: crate::rng::seed_hash(sc.seed),
            obstacle_first: at.obstacles.first,
            obstacle_count: at.obstacles.count,
            obstacle_origin: at.obstacles.origin,
            obstacle_grid: at.obstacles.grid,
            beta_d_sigma: crate::model::sigma_norm(sc.obstacle.d_beta, sc.obstacle.eps),
            beta_r_sigma: crate::model::sigma_norm(sc.obstacle.r_beta, sc.obstacle.eps),
            sensing_estimate: (sc.sensing.noise_sigma > 0.0) as u32,
            network_on: if sc.network.is_ideal() { 0.0 } else { 1.0 },
            defense_law: GpuLaw::from(&sc.traditional.law),
            threat: std::array::from_fn(|g| match sc.threat_groups().get(g) {
                Some(t) => GpuThreat::new(t, &dv.os_threat[g]),
                None => GpuThreat::default(),
            }),
            ..GpuParams::kernel_params(sc)
        }
    }
}

impl GpuThreat {
    /// The group's Olfati-Saber ranges.
    #[inline]
    pub fn os_ranges(&self) -> OsRanges {
        OsRanges { r: self.r, r_alpha: self.r_alpha, d_alpha: self.d_alpha, d: self.d }
    }
}

impl GpuLaw {
    /// The scalars of the law's pair terms (`distance` 0: sigma-norm).
    #[inline]
    pub fn pair_law(&self) -> OsPairLaw {
        OsPairLaw::new(self.a, self.b, self.eps, self.h, self.distance == 0)
    }

    /// The gains of the law's navigation term (`navigation` 1: bounded).
    #[inline]
    pub fn navigation(&self) -> OsNavigation {
        OsNavigation { c1: self.c1, c2: self.c2, bounded: self.navigation == 1 }
    }
}

impl GpuParams {
    /// The form of the skin potential's repulsive exponential (`exponent` 1: literal).
    #[inline]
    pub fn skin_exponent(&self) -> SkinExponent {
        if self.exponent == 1 {
            SkinExponent::Literal
        } else {
            SkinExponent::Normalised
        }
    }

    /// The skin pair coefficients of (class `k`, class `l`).
    #[inline]
    pub fn skin_pair(&self, k: usize, l: usize) -> SkinPair {
        SkinPair {
            a: self.a,
            b: self.b,
            lambda: self.lambda,
            d: self.pair_d[k][l],
            r: self.pair_r[k][l],
            exponent: self.skin_exponent(),
        }
    }

    /// The constants of the threat group of class `class` (`THREAT_CLASS + g`).
    #[inline]
    pub fn threat_group(&self, class: u32) -> &GpuThreat {
        &self.threat[(class - THREAT_CLASS) as usize]
    }

    /// The Olfati-Saber ranges of the traditional defense's class `k`.
    #[inline]
    pub fn os_defense(&self, k: usize) -> OsRanges {
        OsRanges {
            r: self.os_def_r[k],
            r_alpha: self.os_def_r_alpha[k],
            d_alpha: self.os_def_d_alpha[k],
            d: self.os_def_d[k],
        }
    }
}
