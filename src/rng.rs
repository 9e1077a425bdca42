//! Counter-based random numbers: every draw is a pure function of
//! (seed, key, purpose) — and, for the draws made during a run, of the step —
//! so a draw needs no generator state and does not depend on the order or the
//! thread it is made in. Only 32-bit integer operations are used, so the
//! shaders compute the same draws: [`draw_u32`] and [`draw01`] have their WGSL
//! twins of the same names in `shaders/common.wgsl` (the seed reaches them as
//! `P.seed_hash`, [`seed_hash`], and the step as `S.step`). The initial
//! placement is drawn on the host for both backends (and uploaded to the
//! GPU); [`mix32`] also hashes the grid's cells and the ensembles' member order.
//!
//! The key of a draw is an agent's original id (so renumbering changes
//! nothing), or a pair's [`pair_key`] of two original ids.

/// What a random number is for; each purpose gets an independent stream.
#[repr(u32)]
#[derive(Clone, Copy, Debug)]
pub enum Purpose {
    /// Radius of the initial placement in a disk.
    PlaceRadius = 1,
    /// Angle of the initial placement in a disk.
    PlaceAngle = 2,
    /// Height `z` of the initial placement in a ball (3-D).
    PlaceElevation = 3,
    /// A detection of a threat by a defender (sensing, per pair and step).
    Detect = 4,
    /// The noise on a perceived threat position, first Box-Muller uniform.
    NoiseRadius = 5,
    /// The noise on a perceived threat position, second Box-Muller uniform.
    NoiseAngle = 6,
    /// The noise's third component in 3-D (a second Box-Muller pair's radius).
    NoiseElevation = 7,
    /// A message lost on a communication link (per link and step).
    LinkLoss = 8,
    /// A threat report lost on its way to the analysis (per pair and step).
    ReportLoss = 9,
    /// The order in which a defender relays its messages (per link and step).
    Relay = 10,
}

/// A 32-bit integer finalizer (xorshift-multiply; the constants are chosen
/// for low bias). Bijective on `u32`.
#[inline]
pub fn mix32(mut x: u32) -> u32 {
    x ^= x >> 16;
    x = x.wrapping_mul(0x7feb_352d);
    x ^= x >> 15;
    x = x.wrapping_mul(0x846c_a68b);
    x ^= x >> 16;
    x
}

/// Uniform `u32` for (seed, id, purpose).
#[inline]
pub fn random_u32(seed: u64, id: u32, purpose: Purpose) -> u32 {
    let mut h = mix32(seed as u32 ^ 0x9e37_79b9);
    h = mix32(h ^ (seed >> 32) as u32);
    h = mix32(h ^ id);
    mix32(h ^ (purpose as u32).wrapping_mul(0x85eb_ca6b))
}

/// The seed folded to 32 bits, as the shaders receive it (`P.seed_hash`).
#[inline]
pub fn seed_hash(seed: u64) -> u32 {
    mix32(mix32(seed as u32 ^ 0x9e37_79b9) ^ (seed >> 32) as u32)
}

/// Uniform `u32` for (seed, key, step, purpose), from the seed's
/// [`seed_hash`]: the draws made during a run. WGSL twin: `draw_u32` of
/// `shaders/common.wgsl`, the same operations.
#[inline]
pub fn draw_u32(seed_hash: u32, key: u32, step: u32, purpose: Purpose) -> u32 {
    let h = mix32(seed_hash ^ key);
    let h = mix32(h ^ step.wrapping_mul(0xc2b2_ae35));
    mix32(h ^ (purpose as u32).wrapping_mul(0x85eb_ca6b))
}

/// Uniform in [0, 1) with 24 bits of resolution, for (seed, key, step,
/// purpose) (WGSL twin `draw01`): exact in `f32`, so both backends compare it
/// with a threshold alike.
#[inline]
pub fn draw01(seed_hash: u32, key: u32, step: u32, purpose: Purpose) -> f32 {
    (draw_u32(seed_hash, key, step, purpose) >> 8) as f32 * (1.0 / 16_777_216.0)
}

/// The key of an unordered pair of original ids: the same for (a, b) and
/// (b, a), so that both ends of a link draw the same number (WGSL twin
/// `pair_key`).
#[inline]
pub fn pair_key(a: u32, b: u32) -> u32 {
    let (lo, hi) = if a < b { (a, b) } else { (b, a) };
    mix32(lo ^ mix32(hi ^ 0x27d4_eb2f))
}

/// The key of an ordered pair (observer, observed) of original ids (WGSL twin
/// `ordered_key`): a defender's draw about a threat.
#[inline]
pub fn ordered_key(a: u32, b: u32) -> u32 {
    mix32(a ^ mix32(b ^ 0x1656_67b1))
}

/// Uniform in [0, 1) with 24 bits of resolution (exact in `f32`).
#[inline]
pub fn uniform01(seed: u64, id: u32, purpose: Purpose) -> f32 {
    (random_u32(seed, id, purpose) >> 8) as f32 * (1.0 / 16_777_216.0)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn streams_are_reproducible_and_distinct() {
        assert_eq!(random_u32(7, 3, Purpose::PlaceAngle), random_u32(7, 3, Purpose::PlaceAngle));
        assert_ne!(random_u32(7, 3, Purpose::PlaceAngle), random_u32(7, 3, Purpose::PlaceRadius));
        assert_ne!(random_u32(7, 3, Purpose::PlaceAngle), random_u32(8, 3, Purpose::PlaceAngle));
        assert_ne!(random_u32(7, 3, Purpose::PlaceAngle), random_u32(7, 4, Purpose::PlaceAngle));
    }

    #[test]
    fn step_draws_are_keyed_and_pairs_symmetric() {
        let h = seed_hash(7);
        assert_eq!(draw_u32(h, 3, 5, Purpose::LinkLoss), draw_u32(h, 3, 5, Purpose::LinkLoss));
        assert_ne!(draw_u32(h, 3, 5, Purpose::LinkLoss), draw_u32(h, 3, 6, Purpose::LinkLoss));
        assert_ne!(draw_u32(h, 3, 5, Purpose::LinkLoss), draw_u32(h, 4, 5, Purpose::LinkLoss));
        assert_ne!(draw_u32(h, 3, 5, Purpose::LinkLoss), draw_u32(h, 3, 5, Purpose::Detect));
        assert_ne!(draw_u32(h, 3, 5, Purpose::LinkLoss), draw_u32(seed_hash(8), 3, 5, Purpose::LinkLoss));
        assert_eq!(pair_key(11, 40), pair_key(40, 11));
        assert_ne!(pair_key(11, 40), pair_key(11, 41));
        assert_ne!(ordered_key(11, 40), ordered_key(40, 11));
        // The mean of 1e5 draws over steps: standard error 9e-4, bound over five of them.
        let sum: f64 = (0..100_000u32).map(|t| draw01(h, 9, t, Purpose::Detect) as f64).sum();
        assert!((sum / 1e5 - 0.5).abs() < 5e-3);
    }

    #[test]
    fn uniform_mean_and_range() {
        // 1e5 draws: the mean of U(0,1) has standard error 1/sqrt(12e5) ~ 9e-4,
        // so 5e-3 is over five standard errors.
        let n = 100_000u32;
        let mut sum = 0.0f64;
        for i in 0..n {
            let u = uniform01(42, i, Purpose::PlaceRadius);
            assert!((0.0..1.0).contains(&u));
            sum += u as f64;
        }
        assert!((sum / n as f64 - 0.5).abs() < 5e-3);
    }
}
