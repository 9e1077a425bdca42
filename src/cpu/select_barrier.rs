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
//!
//! With several fronts (the clustered analysis), every candidate joins the
//! lane of the front it is best aligned with, and each lane selects its
//! front's share among its own candidates (a share its lane cannot fill goes
//! to the lanes with candidates to spare, [`lane_shares`]); a unit's `barrier`
//! value is its lane + 1 (1 with one front).

use crate::analysis::ThreatAnalysis;
use crate::model::radial_unit;
use crate::params::{MAX_CLUSTERS, OUTER};
use crate::space::Vector;

/// Bits of the key one radix pass counts (a byte). Shared with WGSL.
pub const RADIX_BITS: u32 = 8;
/// Bins of one radix pass. Shared with WGSL.
pub const RADIX_BINS: usize = 1 << RADIX_BITS;
/// Shift of the first pass's byte: the top byte of the 64-bit composite key. Shared with WGSL.
pub const FIRST_SHIFT: u32 = 64 - RADIX_BITS;

pub use crate::order::order_key;

/// Alignment `r_hat . d_threat` of an agent at `p` about the centre `q_d`.
#[inline]
pub fn alignment<V: Vector>(p: V, q_d: V, d_threat: V) -> f32 {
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
pub fn barrier_key<V: Vector>(i: usize, pos: &[V], q_d: V, d_threat: V) -> u32 {
    order_key(alignment(pos[i], q_d, d_threat))
}

/// One radix pass of front lane `lane`: histogram of byte `shift / 8` of its
/// candidates' values that match `prefix` on the bits of `mask`.
pub fn barrier_histogram(
    hist: &mut [u32; RADIX_BINS],
    keys: &[u32],
    sector: &[u32],
    lane: u32,
    class: &[u32],
    alert: &[u32],
    sel: &RadixSelect,
) {
    hist.iter_mut().for_each(|h| *h = 0);
    let mask = sel.fixed_mask();
    for (i, &key) in keys.iter().enumerate() {
        if is_candidate(i, class, alert) && sector[i] == lane {
            let v = composite(key, i as u32);
            if v & mask == sel.prefix & mask {
                hist[((v >> sel.shift) & (RADIX_BINS as u64 - 1)) as usize] += 1;
            }
        }
    }
}

/// Per defense agent: its barrier value once its lane's threshold is known
/// (the pass `barrier_mark`): lane + 1 for a barrier unit, else 0.
#[inline]
pub fn barrier_mark(
    i: usize,
    keys: &[u32],
    sector: &[u32],
    class: &[u32],
    alert: &[u32],
    sel: &[RadixSelect; MAX_CLUSTERS],
) -> u32 {
    let lane = sector[i];
    let sel = &sel[lane as usize];
    let unit = sel.need_any && is_candidate(i, class, alert) && composite(keys[i], i as u32) >= sel.prefix;
    if unit {
        lane + 1
    } else {
        0
    }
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
            shift: FIRST_SHIFT,
            need: n,
            // Nothing to select, or everything: the threshold 0 is already right.
            done: n == 0 || n == candidates,
            need_any: n > 0,
        }
    }

    /// Mask of the bits above the byte counted next.
    pub fn fixed_mask(&self) -> u64 {
        if self.shift >= FIRST_SHIFT {
            0
        } else {
            !0u64 << (self.shift + RADIX_BITS)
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
                    self.shift -= RADIX_BITS;
                }
                return true;
            }
            above += hist[b];
        }
        false
    }
}

/// Per defense agent: its front lane and alignment key (the pass
/// `barrier_keys`). One front (the single analysis, or one cluster): lane 0,
/// aligned with `d_threat`. Several: the front with barrier units whose
/// direction it is best aligned with (ties to the lower lane), its key that
/// alignment.
#[inline]
pub fn front_key<V: Vector>(p: V, q_d: V, an: &ThreatAnalysis<V>) -> (u32, u32) {
    let r_hat = radial_unit(p, q_d);
    if an.n_fronts <= 1 {
        return (0, order_key(r_hat.dot(an.d_threat)));
    }
    let mut best: Option<(u32, f32)> = None;
    for (k, f) in an.fronts[..an.n_fronts as usize].iter().enumerate() {
        let a = r_hat.dot(f.d_threat);
        if f.n_barrier > 0 && best.is_none_or(|(_, b)| a > b) {
            best = Some((k as u32, a));
        }
    }
    match best {
        Some((k, a)) => (k, order_key(a)),
        None => (0, order_key(r_hat.dot(an.d_threat))),
    }
}

/// The units each lane selects: its front's share, at most its candidates;
/// what a lane short of candidates cannot take goes, in lane order (the
/// largest front first), to the lanes with candidates to spare, so the barrier
/// has `min(sum of the shares, candidates)` units as with one front (the
/// selection's `barrier_init` computes the same in every lane's workgroup).
pub fn lane_shares(wanted: [u32; MAX_CLUSTERS], candidates: [u32; MAX_CLUSTERS]) -> [u32; MAX_CLUSTERS] {
    let mut take: [u32; MAX_CLUSTERS] = std::array::from_fn(|k| wanted[k].min(candidates[k]));
    let mut left = wanted.iter().sum::<u32>() - take.iter().sum::<u32>();
    for (t, c) in take.iter_mut().zip(candidates) {
        let extra = left.min(c - *t);
        *t += extra;
        left -= extra;
    }
    take
}

/// Runs the whole selection on the CPU: keys and lanes, then per front lane
/// the radix passes over its candidates, then the mark (`barrier` = lane + 1).
#[allow(clippy::too_many_arguments, reason = "mirrors the pass's bindings one to one")]
pub fn select_barrier<V: Vector>(
    barrier: &mut [u32],
    keys: &mut [u32],
    sector: &mut [u32],
    pos: &[V],
    class: &[u32],
    alert: &[u32],
    q_d: V,
    an: &ThreatAnalysis<V>,
) {
    let n_def = barrier.len();
    let wanted = |k: usize| if an.n_fronts <= 1 && k == 0 { an.n_barrier } else { an.fronts[k].n_barrier };
    let any = (0..MAX_CLUSTERS).any(|k| wanted(k) > 0);
    if any {
        for i in 0..n_def {
            (sector[i], keys[i]) = front_key(pos[i], q_d, an);
        }
    } else {
        sector.iter_mut().for_each(|s| *s = 0);
    }
    // Candidates per lane: all of them in lane 0 with one front.
    let mut candidates = [0u32; MAX_CLUSTERS];
    if an.n_fronts <= 1 {
        candidates[0] = an.n_alerted_outer;
    } else {
        for i in (0..n_def).filter(|&i| is_candidate(i, class, alert)) {
            candidates[sector[i] as usize] += 1;
        }
    }
    let take = lane_shares(std::array::from_fn(wanted), candidates);
    let mut hist = [0u32; RADIX_BINS];
    let sel: [RadixSelect; MAX_CLUSTERS] = std::array::from_fn(|k| {
        let mut sel = RadixSelect::new(take[k], candidates[k]);
        while !sel.done {
            barrier_histogram(&mut hist, keys, sector, k as u32, class, alert, &sel);
            let consistent = sel.feed(&hist);
            assert!(consistent, "the candidates counted by the analysis are the ones histogrammed");
        }
        sel
    });
    for (i, b) in barrier.iter_mut().enumerate() {
        *b = barrier_mark(i, keys, sector, class, alert, &sel);
    }
}

/// The selection of one front (the paper's single analysis): the `n` best
/// aligned with `d_threat` among `candidates` candidates (tests and tools).
#[allow(clippy::too_many_arguments, reason = "the selection's inputs, one to one")]
pub fn select_toward<V: Vector>(
    barrier: &mut [u32],
    keys: &mut [u32],
    pos: &[V],
    class: &[u32],
    alert: &[u32],
    q_d: V,
    d_threat: V,
    n: u32,
    candidates: u32,
) {
    let an = ThreatAnalysis { n_fronts: 1, d_threat, n_barrier: n, n_alerted_outer: candidates, ..Default::default() };
    let mut sector = vec![0; barrier.len()];
    select_barrier(barrier, keys, &mut sector, pos, class, alert, q_d, &an);
}
