//! Sampled designs in the unit cube for `[sample]` sweeps: Latin hypercube,
//! Sobol and plain random, each a function of `(n, dims, seed)` alone.
//!
//! The random numbers are SplitMix64 (Steele, Lea and Flood 2014) from the
//! design's seed, one stream per design, so a design never depends on the
//! platform or the thread count.
//!
//! The Sobol sequence is the Antonov-Saleev (Gray code) construction with 32
//! bits, the direction numbers of Joe and Kuo, "Constructing Sobol sequences
//! with better two-dimensional projections", SIAM J. Sci. Comput. 30 (2008),
//! file `new-joe-kuo-6.21201`: dimension 1 is van der Corput's sequence (every
//! m_i = 1), dimensions 2 to 21 take their primitive polynomial (degree s,
//! coefficients a) and initial m_i from [`JOE_KUO`]. The first points, the
//! origin included, are those of SciPy's `qmc.Sobol(d, scramble=False)`. A
//! nonzero seed adds a random digital shift (every coordinate's 32 bits XORed
//! with a random word per dimension), which keeps the net properties.

/// SplitMix64: a tiny, well-mixed 64-bit generator.
pub(crate) struct SplitMix64(u64);

impl SplitMix64 {
    /// The generator started from `seed`.
    pub(crate) fn new(seed: u64) -> Self {
        SplitMix64(seed)
    }

    /// The next 64 random bits.
    pub(crate) fn next_u64(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^ (z >> 31)
    }

    /// A uniform number in [0, 1) (53 random bits).
    pub(crate) fn next_f64(&mut self) -> f64 {
        (self.next_u64() >> 11) as f64 / (1u64 << 53) as f64
    }

    /// A uniform integer in 0..n (n > 0), by rejection (no modulo bias).
    fn below(&mut self, n: u64) -> u64 {
        let zone = u64::MAX - u64::MAX % n;
        loop {
            let x = self.next_u64();
            if x < zone {
                return x % n;
            }
        }
    }
}

/// Dimensions 2..=21 of Joe and Kuo's `new-joe-kuo-6.21201`: (s, a, m_1..m_s).
pub const JOE_KUO: [(u32, u32, &[u32]); 20] = [
    (1, 0, &[1]),
    (2, 1, &[1, 3]),
    (3, 1, &[1, 3, 1]),
    (3, 2, &[1, 1, 1]),
    (4, 1, &[1, 1, 3, 3]),
    (4, 4, &[1, 3, 5, 13]),
    (5, 2, &[1, 1, 5, 5, 17]),
    (5, 4, &[1, 1, 5, 5, 5]),
    (5, 7, &[1, 1, 7, 11, 19]),
    (5, 11, &[1, 1, 5, 1, 1]),
    (5, 13, &[1, 1, 1, 3, 11]),
    (5, 14, &[1, 3, 5, 5, 31]),
    (6, 1, &[1, 3, 3, 9, 7, 49]),
    (6, 13, &[1, 1, 1, 15, 21, 21]),
    (6, 16, &[1, 3, 1, 13, 27, 49]),
    (6, 19, &[1, 1, 1, 15, 7, 5]),
    (6, 22, &[1, 3, 1, 15, 13, 25]),
    (6, 25, &[1, 1, 5, 5, 19, 61]),
    (7, 1, &[1, 3, 7, 11, 23, 15, 103]),
    (7, 4, &[1, 3, 7, 13, 13, 15, 69]),
];

/// The most dimensions a Sobol design has.
pub const SOBOL_MAX_DIMS: usize = JOE_KUO.len() + 1;

const BITS: usize = 32;

/// The 32 direction numbers V_1..V_32 of Sobol dimension `d` (0-based).
fn directions(d: usize) -> [u32; BITS] {
    let mut v = [0u32; BITS];
    if d == 0 {
        for (i, x) in v.iter_mut().enumerate() {
            *x = 1 << (BITS - 1 - i);
        }
        return v;
    }
    let (s, a, m) = JOE_KUO[d - 1];
    let s = s as usize;
    for i in 0..BITS {
        v[i] = if i < s {
            m[i] << (BITS - 1 - i)
        } else {
            let mut x = v[i - s] ^ (v[i - s] >> s);
            for k in 1..s {
                if (a >> (s - 1 - k)) & 1 == 1 {
                    x ^= v[i - k];
                }
            }
            x
        };
    }
    v
}

/// The first `n` points of the `dims`-dimensional Sobol sequence (dims <=
/// [`SOBOL_MAX_DIMS`], n <= 2^32), digitally shifted when `seed` is not 0.
pub fn sobol(n: usize, dims: usize, seed: u64) -> Vec<Vec<f64>> {
    assert!(dims <= SOBOL_MAX_DIMS, "at most {SOBOL_MAX_DIMS} Sobol dimensions");
    let dirs: Vec<[u32; BITS]> = (0..dims).map(directions).collect();
    let mut rng = SplitMix64::new(seed);
    let shift: Vec<u32> = (0..dims).map(|_| if seed == 0 { 0 } else { (rng.next_u64() >> 32) as u32 }).collect();
    let mut x = vec![0u32; dims];
    let mut out = Vec::with_capacity(n);
    for i in 0..n {
        if i > 0 {
            // Gray code: point i flips the direction of the lowest zero bit of i - 1.
            let c = (!(i - 1)).trailing_zeros() as usize;
            for (xd, v) in x.iter_mut().zip(&dirs) {
                *xd ^= v[c];
            }
        }
        out.push(x.iter().zip(&shift).map(|(&xd, &s)| (xd ^ s) as f64 / 4_294_967_296.0).collect());
    }
    out
}

/// A Latin hypercube of `n` points in `dims` dimensions: per dimension, the
/// `n` strata [k/n, (k+1)/n) in a random order, each point uniform in its stratum.
pub fn lhs(n: usize, dims: usize, seed: u64) -> Vec<Vec<f64>> {
    let mut rng = SplitMix64::new(seed);
    let mut out = vec![vec![0.0; dims]; n];
    for d in 0..dims {
        // Fisher-Yates shuffle of the strata.
        let mut perm: Vec<usize> = (0..n).collect();
        for i in (1..n).rev() {
            perm.swap(i, rng.below(i as u64 + 1) as usize);
        }
        for (p, &k) in out.iter_mut().zip(&perm) {
            p[d] = (k as f64 + rng.next_f64()) / n as f64;
        }
    }
    out
}

/// `n` points uniform in the unit cube, independent.
pub fn random(n: usize, dims: usize, seed: u64) -> Vec<Vec<f64>> {
    let mut rng = SplitMix64::new(seed);
    (0..n).map(|_| (0..dims).map(|_| rng.next_f64()).collect()).collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Every 1-D projection of the first 2^m Sobol points puts one point in
    /// each interval [k/2^m, (k+1)/2^m): true of any Sobol sequence, shifted or not.
    #[test]
    fn sobol_projections_are_stratified() {
        for seed in [0, 7] {
            let p = sobol(64, SOBOL_MAX_DIMS, seed);
            for d in 0..SOBOL_MAX_DIMS {
                let mut cells: Vec<usize> = p.iter().map(|x| (x[d] * 64.0) as usize).collect();
                cells.sort_unstable();
                assert_eq!(cells, (0..64).collect::<Vec<_>>(), "dimension {d}, seed {seed}");
            }
        }
    }

    /// The first points of the unshifted sequence (SciPy's `Sobol(3, scramble=False)`).
    #[test]
    fn sobol_first_points() {
        let p = sobol(4, 3, 0);
        assert_eq!(p[0], vec![0.0, 0.0, 0.0]);
        assert_eq!(p[1], vec![0.5, 0.5, 0.5]);
        assert_eq!(p[2], vec![0.75, 0.25, 0.25]);
        assert_eq!(p[3], vec![0.25, 0.75, 0.75]);
    }

    /// Points 5, 11 and 1000 in all 21 dimensions, as 32-bit integers, from
    /// SciPy 1.18's `qmc.Sobol(21, scramble=False).random(1024)` (which uses the
    /// same Joe-Kuo table): they pin every dimension's direction numbers.
    #[test]
    fn sobol_matches_scipy_in_every_dimension() {
        let want: [(usize, [u32; 21]); 3] = [
            (
                5,
                [
                    3758096384, 3758096384, 536870912, 1610612736, 3758096384, 2684354560, 3758096384, 1610612736,
                    1610612736, 536870912, 1610612736, 3758096384, 3758096384, 536870912, 3758096384, 1610612736,
                    3758096384, 1610612736, 1610612736, 2684354560, 2684354560,
                ],
            ),
            (
                11,
                [
                    1879048192, 2415919104, 805306368, 2952790016, 3489660928, 268435456, 2952790016, 2952790016,
                    2952790016, 268435456, 4026531840, 1342177280, 805306368, 805306368, 2415919104, 805306368,
                    2415919104, 268435456, 2952790016, 2415919104, 4026531840,
                ],
            ),
            (
                1000,
                [
                    943718400, 415236096, 2227175424, 2906652672, 1203765248, 3896508416, 197132288, 3862953984,
                    2151677952, 297795584, 364904448, 1094713344, 692060160, 1648361472, 616562688, 1589641216,
                    3091202048, 1480589312, 4257218560, 3116367872, 2243952640,
                ],
            ),
        ];
        let p = sobol(1001, SOBOL_MAX_DIMS, 0);
        for (i, w) in want {
            let got: Vec<u32> = p[i].iter().map(|x| (x * 4_294_967_296.0) as u32).collect();
            assert_eq!(got, w, "point {i}");
        }
    }

    #[test]
    fn lhs_has_one_point_per_stratum_and_depends_on_the_seed_only() {
        let p = lhs(10, 3, 5);
        for d in 0..3 {
            let mut cells: Vec<usize> = p.iter().map(|x| (x[d] * 10.0) as usize).collect();
            cells.sort_unstable();
            assert_eq!(cells, (0..10).collect::<Vec<_>>());
        }
        assert_eq!(p, lhs(10, 3, 5));
        assert_ne!(p, lhs(10, 3, 6));
    }
}
