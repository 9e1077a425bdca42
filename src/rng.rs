//! Counter-based random numbers: every draw is a pure function of
//! (seed, agent id, purpose), so a draw needs no generator state and does not
//! depend on the order or the thread it is made in. Only 32-bit integer
//! operations are used, so a shader could compute the same draws; none does
//! today: the initial placement is drawn on the host for both backends (and
//! uploaded to the GPU), and [`mix32`] also hashes the grid's cells and the
//! ensembles' member order.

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
