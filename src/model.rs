//! The model's equations as pure scalar functions (MODEL.md sections 2-4).
//!
//! The per-agent kernels of `src/cpu/` call these; the WGSL twins carry the
//! same functions under the same names. Sign convention of `phi_skin`:
//! positive attracts.
//!
//! The `*_x8` functions are the lane forms the batched pair loops call (see
//! `Grid::for_each_near_batch`): each lane is the scalar function's own
//! expression, written without branches between lanes so that a batch
//! vectorises, so lane `t` has the bits of the scalar call on lane `t`.

use glam::Vec2;

use crate::space::Vector;

use crate::params::{Navigation, OlfatiSaberParams, OsDistance, SkinExponent};

/// Coefficients of the skin pair potential for one pair.
#[derive(Clone, Copy, Debug)]
pub struct SkinPair {
    /// Repulsion coefficient `a`.
    pub a: f32,
    /// Attraction coefficient `b`.
    pub b: f32,
    /// Skin factor `lambda_skin`.
    pub lambda: f32,
    /// Safety radius `d`.
    pub d: f32,
    /// Perception radius `r > d`.
    pub r: f32,
    /// Form of the repulsive exponential.
    pub exponent: SkinExponent,
}

/// Magnitude of the repulsive branch of `phi_skin` at `z < d` (a positive number;
/// `phi_skin = -phi_repulsive`). Zero for `z >= d`.
#[inline]
pub fn phi_repulsive(z: f32, a: f32, lambda: f32, d: f32, exponent: SkinExponent) -> f32 {
    if z >= d {
        return 0.0;
    }
    let e = match exponent {
        SkinExponent::Normalised => exp_poly(lambda * (d - z) / d),
        SkinExponent::Literal => exp_poly(-lambda * z / d),
    };
    a * e * (d - z)
}

/// The skin pair potential `phi_skin(z)` (MODEL.md 2.1): repulsive below `d`,
/// attractive on `[d, r]`, zero beyond `r`.
#[inline]
pub fn phi_skin(z: f32, p: &SkinPair) -> f32 {
    if z < p.d {
        -phi_repulsive(z, p.a, p.lambda, p.d, p.exponent)
    } else if z <= p.r {
        p.b * (1.0 - exp_poly(-(z - p.d) / (p.r - p.d))) * (z - p.d)
    } else {
        0.0
    }
}

/// Soft-core factor `1 / sqrt(1 + eps z^2)` applied to the pair direction.
#[inline]
pub fn soft_core(z: f32, eps: f32) -> f32 {
    1.0 / (1.0 + eps * z * z).sqrt()
}

/// [`soft_core`] of eight lanes.
#[inline]
pub fn soft_core_x8(z: &[f32; 8], eps: f32) -> [f32; 8] {
    let mut out = [0.0f32; 8];
    for (o, &z) in out.iter_mut().zip(z) {
        *o = soft_core(z, eps);
    }
    out
}

/// Unit vector from `c` to `p`, or zero when they coincide (no NaN).
#[inline]
pub fn radial_unit<V: Vector>(p: V, c: V) -> V {
    let r = p - c;
    let len = r.length();
    if len > 0.0 {
        r / len
    } else {
        V::ZERO
    }
}

/// Skin-effect radial force (MODEL.md 2.3), given `r_diff = |p - q_d| - r_target`
/// and the outward unit vector `r_hat`.
#[inline]
pub fn skin_force<V: Vector>(r_diff: f32, r_hat: V, f_scale: f32, w_skin: f32, a_fine: f32) -> V {
    let half = 0.5 * w_skin;
    let s = if r_diff > half {
        -f_scale * r_diff.abs()
    } else if r_diff < -half {
        f_scale * r_diff.abs()
    } else {
        -f_scale * r_diff * a_fine
    };
    // `r_hat * s` is `s * r_hat` component for component (IEEE products commute).
    r_hat * s
}

/// Adaptive damping coefficient `xi = xi_base + k_damp min(1, |r_diff| / w_skin)`.
#[inline]
pub fn damping_xi(r_diff: f32, w_skin: f32, xi_base: f32, k_damp: f32) -> f32 {
    xi_base + k_damp * (r_diff.abs() / w_skin).min(1.0)
}

/// Virtual-leader force `F_gamma = -c1 (p - q) - c2 (v - pv)`.
#[inline]
pub fn gamma_force<V: Vector>(p: V, v: V, q: V, pv: V, c1: f32, c2: f32) -> V {
    (p - q) * -c1 - (v - pv) * c2
}

/// `sign` with `sign(0) = 0`.
#[inline]
pub fn sign0(x: f32) -> f32 {
    if x > 0.0 {
        1.0
    } else if x < 0.0 {
        -1.0
    } else {
        0.0
    }
}

/// Tangential barrier force `F_tan sigma_strength sign(t_hat . d_threat) t_hat`,
/// with `t_hat = r_hat` rotated by +90 degrees (MODEL.md 3.3). Planar by nature
/// (the tangent of a circle), so on `Vec2` only.
#[inline]
pub fn tangential_force(r_hat: Vec2, d_threat: Vec2, f_tan: f32, sigma_strength: f32) -> Vec2 {
    let t_hat = r_hat.perp();
    f_tan * sigma_strength * sign0(t_hat.dot(d_threat)) * t_hat
}

/// Barrier repulsion magnitude
/// `min(F_max, F_base exp(-2 d_min / rho_repel) (m_i / m_threat) sigma_repel)`.
#[inline]
pub fn repulsion_magnitude(
    d_min: f32,
    f_base: f32,
    f_max: f32,
    rho_repel: f32,
    mass_ratio: f32,
    sigma_repel: f32,
) -> f32 {
    (f_base * exp_poly(-2.0 * d_min / rho_repel) * mass_ratio * sigma_repel).min(f_max)
}

/// Olfati-Saber's sigma-norm of a length `z`: `(sqrt(1 + eps z^2) - 1) / eps`.
#[inline]
pub fn sigma_norm(z: f32, eps: f32) -> f32 {
    ((1.0 + eps * z * z).sqrt() - 1.0) / eps
}

/// `sigma_1(z) = z / sqrt(1 + z^2)`.
#[inline]
pub fn sigma_1(z: f32) -> f32 {
    z / (1.0 + z * z).sqrt()
}

/// `e^x` in f32 without a libm call (so batches vectorise and both backends
/// evaluate the same expression; the WGSL twin is `exp_poly` in common.wgsl):
/// `x = n ln 2 + r` with `n` the nearest integer to `x / ln 2` and
/// `|r| <= ln 2 / 2`, `e^r` by its Taylor polynomial to `r^7` (truncation
/// below 6e-9 relative), times `2^n` built in the exponent bits. Within 3e-7
/// relative of the true value for `x` in `[-87, 88]` (clamped there: results
/// stay finite and normal).
#[inline]
pub fn exp_poly(x: f32) -> f32 {
    const LOG2_E: f32 = std::f32::consts::LOG2_E;
    // ln 2 in two parts, so that n ln2_hi is exact for |n| < 2^11.
    const LN2_HI: f32 = 0.693_145_75;
    const LN2_LO: f32 = 1.428_606_8e-6;
    // 1.5 * 2^23: adding and subtracting it rounds to the nearest integer (ties
    // to even) for |v| < 2^22, exactly, without `round` (a libm call on baseline x86-64).
    const SHIFTER: f32 = 12_582_912.0;
    let x = x.clamp(-87.0, 88.0);
    let n = (x * LOG2_E + SHIFTER) - SHIFTER;
    let r = (x - n * LN2_HI) - n * LN2_LO;
    let p = 1.0
        + r * (1.0
            + r * (0.5
                + r * (1.0 / 6.0 + r * (1.0 / 24.0 + r * (1.0 / 120.0 + r * (1.0 / 720.0 + r * (1.0 / 5040.0)))))));
    p * f32::from_bits(((n as i32 + 127) as u32) << 23)
}

/// `cos(pi u)` for `u` in `[0, 1]`, by its Taylor polynomial to `u^12` on
/// `[0, 1/2]` (truncation error below 7e-9) mirrored by `cos(pi u) = -cos(pi (1 - u))`:
/// within 2e-7 of the true value (f32 rounding), with no libm call, so a
/// batch of them vectorises. The WGSL twin (`cos_pi` in common.wgsl) is the
/// same expression.
#[inline]
pub fn cos_pi(u: f32) -> f32 {
    let (v, sign) = if u <= 0.5 { (u, 1.0) } else { (1.0 - u, -1.0) };
    let x = v * v;
    // (-1)^k pi^(2k) / (2k)!, k = 0..6.
    let p = 1.0
        + x * (-4.934_802
            + x * (4.058_712 + x * (-1.335_262_8 + x * (0.235_330_63 + x * (-0.025_806_89 + x * 0.001_929_574_3)))));
    sign * p
}

/// Olfati-Saber's bump function `rho_h(s)`. Written without branches around
/// the cosine (it is computed and then selected), so batches vectorise.
#[inline]
pub fn bump(s: f32, h: f32) -> f32 {
    let c = 0.5 * (1.0 + cos_pi(((s - h) / (1.0 - h)).clamp(0.0, 1.0)));
    if s < 0.0 {
        0.0
    } else if s < h {
        1.0
    } else if s <= 1.0 {
        c
    } else {
        0.0
    }
}

/// Olfati-Saber's uneven sigmoid `phi(z) = 0.5 [(a + b) sigma_1(z + c) + (a - b)]`,
/// `c = |a - b| / sqrt(4 a b)`.
#[inline]
pub fn os_phi(z: f32, a: f32, b: f32) -> f32 {
    let c = (a - b).abs() / (4.0 * a * b).sqrt();
    0.5 * ((a + b) * sigma_1(z + c) + (a - b))
}

/// Ranges of one Olfati-Saber interaction, precomputed from Euclidean `d`, `r`.
#[derive(Clone, Copy, Debug)]
pub struct OsRanges {
    /// Euclidean interaction range `r`.
    pub r: f32,
    /// `r_alpha = |r|_sigma`.
    pub r_alpha: f32,
    /// `d_alpha = |d|_sigma` (or `d` for the Euclidean option).
    pub d_alpha: f32,
    /// Euclidean `d`.
    pub d: f32,
}

impl OsRanges {
    /// Ranges for Euclidean desired distance `d` and range `r`.
    pub fn new(d: f32, r: f32, eps: f32) -> Self {
        Self { r, r_alpha: sigma_norm(r, eps), d_alpha: sigma_norm(d, eps), d }
    }
}

/// The scalars of one Olfati-Saber law that its pair terms use.
#[derive(Clone, Copy, Debug)]
pub struct OsPairLaw {
    /// Attraction bound `a`.
    pub a: f32,
    /// Repulsion bound `b`.
    pub b: f32,
    /// Sigma-norm `eps`.
    pub eps: f32,
    /// Bump `h`.
    pub h: f32,
    /// Whether `phi_alpha` reads sigma-norm distances (else Euclidean).
    pub sigma: bool,
    /// [`os_phi`]'s offset `c = |a - b| / sqrt(4 a b)` (the same expression, once).
    pub c: f32,
}

impl OsPairLaw {
    /// The pair scalars of a law with bounds `a`, `b`, sigma-norm `eps` and bump `h`.
    pub fn new(a: f32, b: f32, eps: f32, h: f32, sigma: bool) -> Self {
        OsPairLaw { a, b, eps, h, sigma, c: (a - b).abs() / (4.0 * a * b).sqrt() }
    }
}

impl From<&OlfatiSaberParams> for OsPairLaw {
    fn from(l: &OlfatiSaberParams) -> Self {
        OsPairLaw::new(l.a, l.b, l.eps, l.h, l.distance == OsDistance::Sigma)
    }
}

/// One pair's Olfati-Saber terms: `phi_alpha`, the adjacency `a_ij` and the
/// soft-core root `sqrt(1 + eps z^2)` (the pair's force is
/// `phi_alpha / root n + a_ij (p_j - p_i)`, as in the WGSL loop).
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct OsPairTerms {
    /// `phi_alpha`.
    pub phi_a: f32,
    /// `a_ij`.
    pub a_ij: f32,
    /// `sqrt(1 + eps z^2)`.
    pub root: f32,
}

/// [`os_pair`] with the soft-core root kept. Branch-free: both distances'
/// bumps are computed and one selected, so lanes of [`os_pair_x8`] vectorise.
/// The same expressions as [`sigma_norm`], [`bump`] and [`os_phi`] (the root
/// is `sigma_norm`'s), so the bits are those of the functions called one by one.
#[inline(always)]
pub fn os_pair_terms(z: f32, law: &OsPairLaw, rg: &OsRanges) -> OsPairTerms {
    let root = (1.0 + law.eps * z * z).sqrt();
    let zs = (root - 1.0) / law.eps;
    let sa = zs / rg.r_alpha;
    let (s, x) = if law.sigma { (sa, zs - rg.d_alpha) } else { (z / rg.r, z - rg.d) };
    // os_phi(x, a, b) = 0.5 [(a + b) sigma_1(x + c) + (a - b)].
    let y = x + law.c;
    let phi = 0.5 * ((law.a + law.b) * (y / (1.0 + y * y).sqrt()) + (law.a - law.b));
    let b_phi = bump(s, law.h);
    let a_ij = if law.sigma { b_phi } else { bump(sa, law.h) };
    OsPairTerms { phi_a: b_phi * phi, a_ij, root }
}

/// Olfati-Saber's action function `phi_alpha` at pair distance `z` (Euclidean),
/// and the adjacency `a_ij`, as (phi_alpha, a_ij).
#[inline]
pub fn os_pair(z: f32, law: &OsPairLaw, rg: &OsRanges) -> (f32, f32) {
    let t = os_pair_terms(z, law, rg);
    (t.phi_a, t.a_ij)
}

/// [`os_pair_terms`] of eight lanes, as arrays of `phi_alpha`, `a_ij` and roots.
/// On an x86-64 processor with AVX the eight lanes are one 256-bit register
/// ([`os_pair_x8_avx`]: the same IEEE operations, no fused multiply-add, so
/// the same bits; a test compares the two), else two SSE2 halves.
#[inline]
pub fn os_pair_x8(z: &[f32; 8], law: &OsPairLaw, rg: &OsRanges) -> ([f32; 8], [f32; 8], [f32; 8]) {
    #[cfg(target_arch = "x86_64")]
    if std::arch::is_x86_feature_detected!("avx") {
        // SAFETY: the processor has AVX (detected above).
        return unsafe { os_pair_x8_avx(z, law, rg) };
    }
    os_pair_x8_lanes(z, law, rg)
}

/// [`os_pair_x8`] compiled for AVX (called only where it was detected).
///
/// # Safety
/// The processor must support AVX.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx")]
pub unsafe fn os_pair_x8_avx(z: &[f32; 8], law: &OsPairLaw, rg: &OsRanges) -> ([f32; 8], [f32; 8], [f32; 8]) {
    os_pair_x8_lanes(z, law, rg)
}

/// The lanes of [`os_pair_x8`] for the baseline instruction set.
#[inline(always)]
pub fn os_pair_x8_lanes(z: &[f32; 8], law: &OsPairLaw, rg: &OsRanges) -> ([f32; 8], [f32; 8], [f32; 8]) {
    let (mut phi_a, mut a_ij, mut root) = ([0.0f32; 8], [0.0f32; 8], [0.0f32; 8]);
    for t in 0..8 {
        let p = os_pair_terms(z[t], law, rg);
        (phi_a[t], a_ij[t], root[t]) = (p.phi_a, p.a_ij, p.root);
    }
    (phi_a, a_ij, root)
}

/// The gains of Olfati-Saber's navigation (gamma-agent) term.
#[derive(Clone, Copy, Debug)]
pub struct OsNavigation {
    /// Leader position gain `c1`.
    pub c1: f32,
    /// Leader velocity gain `c2`.
    pub c2: f32,
    /// Bounded position term `dq / sqrt(1 + |dq|^2)` (else linear `dq`).
    pub bounded: bool,
}

impl From<&OlfatiSaberParams> for OsNavigation {
    fn from(l: &OlfatiSaberParams) -> Self {
        OsNavigation { c1: l.c1, c2: l.c2, bounded: l.navigation == Navigation::Bounded }
    }
}

/// Olfati-Saber navigation (gamma-agent) term toward the leader (q_r, p_r).
#[inline]
pub fn os_navigation<V: Vector>(p: V, v: V, q_r: V, p_r: V, nav: &OsNavigation) -> V {
    let dq = p - q_r;
    let pos_term = if nav.bounded { dq / (1.0 + dq.length_squared()).sqrt() } else { dq };
    pos_term * -nav.c1 - (v - p_r) * nav.c2
}
