//! Pass `detect`: threat detection (MODEL.md 3.1). A defense agent of class k
//! detects a threat closer than `rho_threat(k)` and raises its alert bit; a
//! threat is *perceived* (belongs to T_p) when at least one defense agent
//! detects it. Detection is isotropic: it depends on distance only.
//!
//! The search stops at the first agent found (the flag is all that is needed).
//!
//! Output `sensed[i]`: for a defense agent, its alert bit including this
//! step's detection (`alert_in` of `propagate`); for a threat, 1 if perceived.
//!
//! Uncertain sensing (`[sensing]`, issue 22; docs/model.md, "Uncertain
//! sensing and fused reports"): with `detection = "falloff"` each pair within
//! range detects with probability [`detect_probability`], drawn once per
//! (defender, threat, step) from the counter-based generator keyed by the
//! pair's original ids, so the defender's branch and the threat's branch see
//! the same draw. With `noise_sigma > 0` the threat's branch also writes the
//! estimate of its position that the analysis reads (`perceived_pos`): the
//! fusion of the noisy observations [`observation`] of it. With both off the
//! kernel is [`detect`], the paper's, and nothing is drawn.
//!
//! Line of sight (`sensing.line_of_sight`, docs/model.md, "Line of sight"):
//! both kernels take the member's obstacles where it is on; an obstacle
//! between the two agents then hides the threat (`sight::occluded`, symmetric
//! in its ends: the same test in both branches).

use super::view::View;
use crate::model::cos_pi;
use crate::network::Reports;
use crate::obstacle::ObstacleSet;
use crate::rng::{draw01, mix32, ordered_key, Purpose};
use crate::sight::occluded;
use crate::space::Vector;

/// `sensed[i]` for agent `i` of either group (in any dimension); `sight`: the
/// member's obstacles where `sensing.line_of_sight` is on (an obstacle between
/// the two agents then hides the threat, the same test in both branches); a
/// threat's reports that the network loses do not count (`Reports::lost`).
#[inline]
pub fn detect<V: Vector>(
    i: usize,
    v: &View<V>,
    alert: &[u32],
    sight: Option<&ObstacleSet>,
    reports: &Reports<'_>,
) -> u32 {
    let seen = |a: V, b: V| sight.is_none_or(|o| !occluded(o, a, b));
    let p = v.pos[i];
    if i < v.n_defense {
        let rho = v.p.rho_threat[v.class[i] as usize];
        let found = rho > 0.0
            && v.grid.may_have(p, rho, 1)
            && v.grid.visit_until(p, rho, 1, |_, pj| (pj - p).length() < rho && seen(p, pj));
        found as u32 | alert[i]
    } else {
        let rho = &v.p.rho_threat;
        let r = v.p.rho_threat_max;
        let found = v.grid.may_have(p, r, 0)
            && v.grid.visit_until(p, r, 0, |j, pj| {
                (p - pj).length() < rho[v.class[j] as usize] && seen(pj, p) && !reports.lost(j, i)
            });
        found as u32
    }
}

/// The falloff's detection probability at distance `d < rho`: 1 up to
/// `start * rho`, then a raised cosine down to `p_edge` at `rho` (WGSL twin
/// `detect_probability` of `shaders/detect.wgsl`).
#[inline]
pub fn detect_probability(d: f32, rho: f32, start: f32, p_edge: f32) -> f32 {
    let d0 = start * rho;
    if d <= d0 {
        return 1.0;
    }
    let u = ((d - d0) / (rho - d0)).clamp(0.0, 1.0);
    p_edge + (1.0 - p_edge) * (0.5 * (1.0 + cos_pi(u)))
}

/// `cos(2 pi u)` for `u` in [0, 1), from the polynomial `cos_pi` that both
/// backends evaluate alike (`2 u` and `2 - 2 u` are exact).
#[inline]
pub fn cos_2pi(u: f32) -> f32 {
    let v = 2.0 * u;
    if v <= 1.0 {
        cos_pi(v)
    } else {
        cos_pi(2.0 - v)
    }
}

/// `sin(2 pi u) = cos(2 pi (u - 1/4))` for `u` in [0, 1) (the shift is exact
/// for the generator's multiples of 2^-24).
#[inline]
pub fn sin_2pi(u: f32) -> f32 {
    cos_2pi(if u >= 0.25 { u - 0.25 } else { u + 0.75 })
}

/// The second key of the 3-D noise's second Box-Muller pair.
pub const ELEVATION_KEY: u32 = 0x68e3_1da4;

/// A standard normal vector of the space for (seed, key, step): Box-Muller
/// from `NoiseRadius` and `NoiseAngle`, the third component (3-D) from a
/// second pair of `NoiseElevation` draws (keys `key` and `mix32(key ^
/// ELEVATION_KEY)`). WGSL twin `gauss_n`.
#[inline]
pub fn gauss<V: Vector>(seed_hash: u32, key: u32, step: u32) -> V {
    let radius = |u: f32| (-2.0 * (1.0 - u).ln()).sqrt();
    let r = radius(draw01(seed_hash, key, step, Purpose::NoiseRadius));
    let a = draw01(seed_hash, key, step, Purpose::NoiseAngle);
    let mut c = [r * cos_2pi(a), r * sin_2pi(a), 0.0];
    if V::DIM == 3 {
        let r3 = radius(draw01(seed_hash, key, step, Purpose::NoiseElevation));
        c[2] = r3 * cos_2pi(draw01(seed_hash, mix32(key ^ ELEVATION_KEY), step, Purpose::NoiseElevation));
    }
    V::from_slice(&c)
}

/// The noise's relative standard deviation at distance `d` of a sensor of
/// range `rho`: `noise_near + (1 - noise_near) d / rho` (times `noise_sigma`).
#[inline]
pub fn noise_scale(d: f32, rho: f32, noise_near: f32) -> f32 {
    noise_near + (1.0 - noise_near) * (d / rho)
}

/// The observation error of the pair `key` at distance `d` (sensor range
/// `rho`) this step: `sigma(d) g` with `g` [`gauss`], and its relative
/// standard deviation `s` (`sigma = noise_sigma s`).
#[inline]
pub fn observation<V: Vector>(v: &View<V>, key: u32, step: u32, d: f32, rho: f32) -> (V, f32) {
    let s = noise_scale(d, rho, v.p.noise_near);
    (gauss::<V>(v.p.seed_hash, key, step) * (v.p.noise_sigma * s), s)
}

/// Whether the pair within range at distance `d` detects this step: always
/// for the disc, the draw below [`detect_probability`] for the falloff.
#[inline]
fn detected<V: Vector>(v: &View<V>, key: u32, step: u32, d: f32, rho: f32) -> bool {
    v.p.detection == 0
        || draw01(v.p.seed_hash, key, step, Purpose::Detect) < detect_probability(d, rho, v.p.falloff_start, v.p.p_edge)
}

/// `(sensed[i], perceived_pos[i])` for agent `i` under uncertain sensing:
/// the defender's flag as [`detect`]'s (its pairs' draws decide), and for a
/// threat its flag and the estimate of its position: the inverse-variance
/// weighted mean of the successful observations (`fusion = "fused"`, weights
/// `1 / s^2`), or the nearest detecting defender's (`"own"`); the true
/// position where it is not perceived or the noise is off. `sight` and
/// `reports` as for [`detect`]: a lost report is an observation that did not
/// arrive (it neither perceives the threat nor enters its estimate).
#[inline]
pub fn sense<V: Vector>(
    i: usize,
    v: &View<V>,
    alert: &[u32],
    sight: Option<&ObstacleSet>,
    reports: &Reports<'_>,
) -> (u32, V) {
    let (orig, step) = (reports.orig, reports.step);
    let seen = |a: V, b: V| sight.is_none_or(|o| !occluded(o, a, b));
    let p = v.pos[i];
    if i < v.n_defense {
        let rho = v.p.rho_threat[v.class[i] as usize];
        let found = rho > 0.0
            && v.grid.may_have(p, rho, 1)
            && v.grid.visit_until(p, rho, 1, |j, pj| {
                let d = (pj - p).length();
                d < rho && seen(p, pj) && detected(v, ordered_key(orig[i], orig[j]), step, d, rho)
            });
        return (found as u32 | alert[i], V::ZERO);
    }
    let estimate = v.p.sensing_estimate != 0;
    let (mut found, mut acc, mut wsum, mut best, mut own) = (false, V::ZERO, 0.0f32, f32::INFINITY, V::ZERO);
    if v.grid.may_have(p, v.p.rho_threat_max, 0) {
        v.grid.visit_until(p, v.p.rho_threat_max, 0, |j, pj| {
            let rho = v.p.rho_threat[v.class[j] as usize];
            let d = (p - pj).length();
            let key = ordered_key(orig[j], orig[i]);
            let in_range = d < rho;
            if !in_range || !seen(pj, p) || !detected(v, key, step, d, rho) || reports.lost(j, i) {
                return false;
            }
            found = true;
            if estimate {
                let (e, s) = observation(v, key, step, d, rho);
                if v.p.fusion == 0 {
                    let w = 1.0 / (s * s);
                    acc += e * w;
                    wsum += w;
                } else if d < best {
                    best = d;
                    own = e;
                }
            }
            !estimate
        });
    }
    let est = match (found && estimate, v.p.fusion) {
        (false, _) => p,
        (true, 0) => p + acc / wsum,
        (true, _) => p + own,
    };
    (found as u32, est)
}
