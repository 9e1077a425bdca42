//! Pass `select_barrier` (MODEL.md 3.3): among the alerted outer-class agents
//! (the candidates), the `n` best aligned with the threat direction (largest
//! `r_hat . d_threat`) become barrier units for this step; ties go to the lower
//! agent id (\[choice\]).
//!
//! The selection is an exact radix select, the same on every backend: each
//! candidate has a unique 64-bit value `(order_key(alignment) << 32) | !id`
//! (larger is better); up to eight passes histogram one byte of the values
//! that match the prefix found so far (256 bins, a small readback on the GPU),
//! and [`RadixSelect`] (shared) picks the bin, until the threshold value `T`
//! is known. Then `barrier = candidate && value >= T` selects exactly `n`.

use glam::Vec2;

use crate::model::radial_unit;
use crate::params::OUTER;

/// Bins of one radix pass.
pub const RADIX_BINS: usize = 256;

pub use crate::order::order_key;

/// Alignment `r_hat . d_threat` of an agent at `p` about the centre `q_d`.
#[inline]
pub fn alignment(p: Vec2, q_d: Vec2, d_threat: Vec2) -> f32 {
    radial_unit(p, q_d).dot(d_threat)
}

/// Whether defense agent `i` is a candidate: alerted and of the outer class.
#[inline]
pub fn is_candidate(i: usize, class: &[u32], alert: &[u32]) -> bool {
    class[i] as usize == OUTER && alert[i] != 0
}

/// The 64-bit selection value of a candidate: key high, inverted id low.
#[inline]
pub fn composite(key: u32, id: u32) -> u64 {
    ((key as u64) << 32) | (!id) as u64
}

/// Per defense agent: its alignment key (the pass `barrier_keys`).
#[inline]
pub fn barrier_key(i: usize, pos: &[Vec2], q_d: Vec2, d_threat: Vec2) -> u32 {
    order_key(alignment(pos[i], q_d, d_threat))
}

/// One radix pass: histogram of byte `shift / 8` of the candidates' values that
/// match `prefix` on the bits of `mask`.
pub fn barrier_histogram(hist: &mut [u32; RADIX_BINS], keys: &[u32], class: &[u32], alert: &[u32], sel: &RadixSelect) {
    hist.iter_mut().for_each(|h| *h = 0);
    let mask = sel.fixed_mask();
    for (i, &key) in keys.iter().enumerate() {
        if is_candidate(i, class, alert) {
            let v = composite(key, i as u32);
            if v & mask == sel.prefix & mask {
                hist[((v >> sel.shift) & 0xff) as usize] += 1;
            }
        }
    }
}

/// Per defense agent: the barrier bit once the threshold is known (the pass `barrier_mark`).
#[inline]
pub fn barrier_mark(i: usize, keys: &[u32], class: &[u32], alert: &[u32], sel: &RadixSelect) -> u32 {
    (sel.need_any && is_candidate(i, class, alert) && composite(keys[i], i as u32) >= sel.prefix) as u32
}

/// State of the radix select, advanced by [`RadixSelect::feed`] with each histogram.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct RadixSelect {
    /// Bits found so far (the threshold once `done`).
    pub prefix: u64,
    /// Shift of the byte the next histogram counts (56, 48, ..., 0).
    pub shift: u32,
    /// Candidates still to select among those matching the prefix.
    pub need: u32,
    /// Whether the threshold is known.
    pub done: bool,
    /// Whether anything is selected at all.
    pub need_any: bool,
}

impl RadixSelect {
    /// A select of the best `n` among `candidates` candidates.
    pub fn new(n: u32, candidates: u32) -> Self {
        let n = n.min(candidates);
        RadixSelect {
            prefix: 0,
            shift: 56,
            need: n,
            // Nothing to select, or everything: the threshold 0 is already right.
            done: n == 0 || n == candidates,
            need_any: n > 0,
        }
    }

    /// Mask of the bits above the byte counted next.
    pub fn fixed_mask(&self) -> u64 {
        if self.shift >= 56 {
            0
        } else {
            !0u64 << (self.shift + 8)
        }
    }

    /// Takes the histogram of the current byte and fixes it. Returns false (and
    /// changes nothing) when the histogram holds fewer candidates than still
    /// needed, which consistent inputs never do.
    #[must_use]
    pub fn feed(&mut self, hist: &[u32; RADIX_BINS]) -> bool {
        debug_assert!(!self.done);
        let mut above = 0u32;
        for b in (0..RADIX_BINS).rev() {
            if above + hist[b] >= self.need {
                self.prefix |= (b as u64) << self.shift;
                self.need -= above;
                // Every candidate of this bin is taken (or it is the last byte): T is found.
                if hist[b] == self.need || self.shift == 0 {
                    self.done = true;
                } else {
                    self.shift -= 8;
                }
                return true;
            }
            above += hist[b];
        }
        false
    }
}

/// Runs the whole selection on the CPU: keys, radix passes, mark.
#[allow(clippy::too_many_arguments, reason = "mirrors the pass's bindings one to one")]
pub fn select_barrier(
    barrier: &mut [u32],
    keys: &mut [u32],
    pos: &[Vec2],
    class: &[u32],
    alert: &[u32],
    q_d: Vec2,
    d_threat: Vec2,
    n: u32,
    candidates: u32,
) {
    let mut sel = RadixSelect::new(n, candidates);
    if sel.need_any {
        for (i, k) in keys.iter_mut().enumerate() {
            *k = barrier_key(i, pos, q_d, d_threat);
        }
    }
    let mut hist = [0u32; RADIX_BINS];
    while !sel.done {
        barrier_histogram(&mut hist, keys, class, alert, &sel);
        let consistent = sel.feed(&hist);
        assert!(consistent, "the candidates counted by the analysis are the ones histogrammed");
    }
    for (i, b) in barrier.iter_mut().enumerate() {
        *b = barrier_mark(i, keys, class, alert, &sel);
    }
}
