//! The clustered threat analysis' grouping (`response.analysis = "clustered"`,
//! docs/model.md "Clustered threat analysis"), part of pass `reduce_threats`:
//! every perceived threat falls in one of [`CLUSTER_BINS`] azimuth bins about
//! the defended point `q_d`; the circular histogram of those bins is cut at its
//! runs of at least `cluster_gap` empty bins (single-linkage clustering of the
//! azimuths, quantised to the bins), at most `max_clusters` arcs kept (the
//! arcs across the smallest gaps merge); every arc is a cluster. Counting and
//! cutting are integer work, so both backends get the same clusters from the
//! same bins; each cluster's sums use the summation tree of
//! [`super::reduce_threats`], so they have the same bits too.

use glam::Vec2;

pub use crate::params::{CLUSTER_BINS, MAX_CLUSTERS};
use crate::space::Vector;

/// The label of a bin outside every cluster (an empty bin).
pub const NO_CLUSTER: u32 = u32::MAX;

/// The unit vectors of the bins' first edges: bin `b` holds the azimuths in
/// `[2 pi b / B, 2 pi (b + 1) / B)`. The first quadrant is rounded from f64;
/// the others are its exact quarter turns, so the axes are exact.
pub fn bin_edges() -> [Vec2; CLUSTER_BINS] {
    const Q: usize = CLUSTER_BINS / 4;
    const _: () = assert!(CLUSTER_BINS % 4 == 0, "the edges are built by quarter turns");
    let mut e = [Vec2::ZERO; CLUSTER_BINS];
    for (b, v) in e.iter_mut().enumerate().take(Q) {
        let t = std::f64::consts::TAU * b as f64 / CLUSTER_BINS as f64;
        *v = Vec2::new(t.cos() as f32, t.sin() as f32);
    }
    e[0] = Vec2::X;
    for b in Q..CLUSTER_BINS {
        let p = e[b - Q];
        e[b] = Vec2::new(-p.y, p.x);
    }
    e
}

/// `e x u`: positive when `u` lies counter-clockwise of `e` (less than half a turn).
#[inline]
fn cross(e: Vec2, u: Vec2) -> f32 {
    e.x * u.y - e.y * u.x
}

/// The bin of the azimuth of `u = p - q_d` (bin 0 for `u = 0`). `atan2` only
/// guesses it; the bin is the one whose edge `u` lies at or counter-clockwise
/// of and whose next edge it lies clockwise of, decided by the signs of two
/// cross products with the table's edges (the same on every backend whatever
/// its `atan2`).
#[inline]
pub fn azimuth_bin(u: Vec2, edges: &[Vec2; CLUSTER_BINS]) -> u32 {
    sector_bin(u, edges)
}

/// [`azimuth_bin`] over any number of equal sectors, `edges[s]` the unit
/// vector of sector `s`'s first edge (at least one sector).
#[inline]
pub fn sector_bin(u: Vec2, edges: &[Vec2]) -> u32 {
    let nb = edges.len() as i32;
    if u == Vec2::ZERO {
        return 0;
    }
    let t = u.y.atan2(u.x) / std::f32::consts::TAU * nb as f32;
    let mut b = (t.floor() as i32).rem_euclid(nb);
    // A guess is at most one bin off; two corrections bound the loop.
    for _ in 0..2 {
        if cross(edges[b as usize], u) < 0.0 {
            b = (b + nb - 1) % nb;
        } else if cross(edges[((b + 1) % nb) as usize], u) >= 0.0 {
            b = (b + 1) % nb;
        } else {
            break;
        }
    }
    b as u32
}

/// The clusters of one histogram.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Clusters {
    /// How many clusters (0 when no threat is perceived).
    pub n: u32,
    /// The cluster of each bin ([`NO_CLUSTER`] for the empty ones).
    pub label: [u32; CLUSTER_BINS],
    /// The perceived threats of each cluster (clusters `n..` hold none).
    pub count: [u32; MAX_CLUSTERS],
}

impl Default for Clusters {
    fn default() -> Self {
        Clusters { n: 0, label: [NO_CLUSTER; CLUSTER_BINS], count: [0; MAX_CLUSTERS] }
    }
}

/// Cuts the circular histogram `hist` into clusters: the runs of at least
/// `gap` empty bins separate them; when more than `max` such runs exist, the
/// `max` longest are kept (ties to the lower first bin). Clusters are numbered
/// by their threat count, largest first (ties to the lower first bin).
pub fn cluster_bins(hist: &[u32; CLUSTER_BINS], gap: u32, max: u32) -> Clusters {
    let nb = CLUSTER_BINS;
    let mut out = Clusters::default();
    let total: u32 = hist.iter().sum();
    if total == 0 {
        return out;
    }
    // The separating gaps, by their first bin: (first, length). A run of empty
    // bins starts where the bin before it is occupied.
    let mut gaps = [(0usize, 0usize); CLUSTER_BINS];
    let mut n_gaps = 0;
    for b in 0..nb {
        if hist[b] == 0 && hist[(b + nb - 1) % nb] != 0 {
            let mut len = 0;
            while len < nb && hist[(b + len) % nb] == 0 {
                len += 1;
            }
            if len >= gap as usize {
                gaps[n_gaps] = (b, len);
                n_gaps += 1;
            }
        }
    }
    // Keep the `max` longest gaps (ties: the lower first bin), in bin order.
    let mut keep = [false; CLUSTER_BINS];
    for _ in 0..n_gaps.min(max as usize) {
        let mut best = usize::MAX;
        for (j, g) in gaps[..n_gaps].iter().enumerate() {
            if !keep[j] && (best == usize::MAX || g.1 > gaps[best].1) {
                best = j;
            }
        }
        keep[best] = true;
    }
    // Arcs: from the end of each kept gap to the start of the next; none kept: one arc.
    let mut arc_first = [0usize; MAX_CLUSTERS];
    let mut arc_count = [0u32; MAX_CLUSTERS];
    let mut arc_of = [NO_CLUSTER; CLUSTER_BINS];
    let mut n_arcs = 0;
    let start = match (0..n_gaps).find(|&j| keep[j]) {
        Some(j) => (gaps[j].0 + gaps[j].1) % nb,
        None => 0,
    };
    let mut current = NO_CLUSTER;
    for s in 0..nb {
        let b = (start + s) % nb;
        let gap_here = (0..n_gaps).any(|j| keep[j] && gaps[j].0 == b);
        if gap_here {
            current = NO_CLUSTER;
        }
        if hist[b] != 0 {
            if current == NO_CLUSTER {
                current = n_arcs as u32;
                arc_first[n_arcs] = b;
                n_arcs += 1;
            }
            arc_of[b] = current;
            arc_count[current as usize] += hist[b];
        }
    }
    // Number the arcs by count, largest first (ties: the lower first bin).
    let mut rank = [0u32; MAX_CLUSTERS];
    for a in 0..n_arcs {
        rank[a] = (0..n_arcs)
            .filter(|&o| arc_count[o] > arc_count[a] || (arc_count[o] == arc_count[a] && arc_first[o] < arc_first[a]))
            .count() as u32;
    }
    out.n = n_arcs as u32;
    for b in 0..nb {
        if arc_of[b] != NO_CLUSTER {
            out.label[b] = rank[arc_of[b] as usize];
        }
    }
    for a in 0..n_arcs {
        out.count[rank[a] as usize] = arc_count[a];
    }
    out
}

/// The clustered analysis' reductions of one member: the clusters, and per
/// cluster the sum of its threats' positions and the sums of `|p - p_k|` and
/// `|p - p_k|^2` about its centre `p_k` (zero beyond `clusters.n`).
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct ClusterSums<V: Vector = Vec2> {
    /// The clusters.
    pub clusters: Clusters,
    /// Sum of each cluster's threats' positions.
    pub sum_pos: [V; MAX_CLUSTERS],
    /// Each cluster's `(sum |p - p_k|, sum |p - p_k|^2)`.
    pub spread: [Vec2; MAX_CLUSTERS],
}

/// The centre of cluster `k`: its sum over its count (zero when empty), as
/// [`crate::analysis::centroid`] for all threats.
#[inline]
pub fn cluster_centre<V: Vector>(s: &ClusterSums<V>, k: usize) -> V {
    let n = s.clusters.count[k];
    if n > 0 {
        s.sum_pos[k] / n as f32
    } else {
        V::ZERO
    }
}

/// The planar clusters of a member's perceived threats: the histogram of
/// their azimuth bins about `q_d` and its clusters ([`cluster_bins`]). `of`
/// is reused: the cluster of every agent, [`NO_CLUSTER`] for all but the
/// perceived threats.
pub fn azimuth_clusters(
    pos: &[Vec2],
    sensed: &[u32],
    n_defense: usize,
    q_d: Vec2,
    (gap, max): (u32, u32),
    of: &mut Vec<u32>,
) -> Clusters {
    let edges = bin_edges();
    let mut hist = [0u32; CLUSTER_BINS];
    bin_threats(pos, sensed, n_defense, |p| azimuth_bin(p - q_d, &edges), &mut hist, of);
    let clusters = cluster_bins(&hist, gap, max.min(MAX_CLUSTERS as u32));
    relabel(of, &clusters.label);
    clusters
}

/// Bins the perceived threats (`sensed` among agents `n_defense..`) by
/// `bin(p)`: counts them in `hist` and leaves each one's bin in `of`
/// ([`NO_CLUSTER`] for every other agent). The first half of a clustering,
/// in any dimension.
pub fn bin_threats<V: Vector>(
    pos: &[V],
    sensed: &[u32],
    n_defense: usize,
    bin: impl Fn(V) -> u32,
    hist: &mut [u32],
    of: &mut Vec<u32>,
) {
    of.clear();
    of.resize(pos.len(), NO_CLUSTER);
    for i in n_defense..pos.len() {
        if sensed[i] != 0 {
            let b = bin(pos[i]);
            hist[b as usize] += 1;
            of[i] = b;
        }
    }
}

/// The second half: each binned agent's bin in `of` replaced by its
/// cluster, `label[bin]`.
pub fn relabel(of: &mut [u32], label: &[u32]) {
    for c in of.iter_mut().filter(|c| **c != NO_CLUSTER) {
        *c = label[*c as usize];
    }
}

/// The clustered reductions of `clusters` (each agent's cluster in `of`, as
/// [`azimuth_clusters`] leaves it): one summation tree per cluster over every
/// agent (the value zero outside the cluster: the tree of all threats,
/// masked), of the positions, then of `(|p - p_k|, |p - p_k|^2)` about the
/// cluster's centre `p_k`. Dimension-free.
pub fn cluster_sums<V: Vector>(
    pos: &[V],
    of: &[u32],
    clusters: Clusters,
    scratch: &mut Vec<V>,
    pair_scratch: &mut Vec<Vec2>,
) -> ClusterSums<V> {
    use super::tree_sum;
    let mut s = ClusterSums { clusters, ..Default::default() };
    for k in 0..clusters.n as usize {
        let mine = |i: usize| of[i] == k as u32;
        s.sum_pos[k] = tree_sum(pos.len(), |i| if mine(i) { pos[i] } else { V::ZERO }, scratch);
        let p_k = cluster_centre(&s, k);
        s.spread[k] = tree_sum(
            pos.len(),
            |i| {
                if mine(i) {
                    let d = (pos[i] - p_k).length();
                    Vec2::new(d, d * d)
                } else {
                    Vec2::ZERO
                }
            },
            pair_scratch,
        );
    }
    s
}

#[cfg(test)]
mod tests {
    use super::*;

    fn hist(bins: &[(usize, u32)]) -> [u32; CLUSTER_BINS] {
        let mut h = [0; CLUSTER_BINS];
        for &(b, c) in bins {
            h[b] = c;
        }
        h
    }

    #[test]
    fn edges_are_unit_and_exact_on_the_axes() {
        let e = bin_edges();
        assert_eq!(e[0], Vec2::X);
        assert_eq!(e[CLUSTER_BINS / 4], Vec2::Y);
        assert_eq!(e[CLUSTER_BINS / 2], -Vec2::X);
        for v in e {
            // Rounded from f64: within 2 ulp of unit length.
            assert!((v.length() - 1.0).abs() < 2.5e-7, "{v}");
        }
    }

    #[test]
    fn bins_follow_the_azimuth() {
        let e = bin_edges();
        let w = 360.0 / CLUSTER_BINS as f64;
        for deg10 in 0..3600 {
            // Azimuths a twentieth of a bin inside each bin's interior: far from the edges.
            let deg = deg10 as f64 / 10.0;
            let frac = (deg / w).fract();
            if !(0.05..0.95).contains(&frac) {
                continue;
            }
            let t = deg.to_radians();
            let u = Vec2::new((50.0 * t.cos()) as f32, (50.0 * t.sin()) as f32);
            assert_eq!(azimuth_bin(u, &e), (deg / w).floor() as u32, "{deg} degrees");
        }
        // On an edge: the bin it opens.
        assert_eq!(azimuth_bin(Vec2::new(0.0, 3.0), &e), (CLUSTER_BINS / 4) as u32);
        assert_eq!(azimuth_bin(Vec2::new(-3.0, 0.0), &e), (CLUSTER_BINS / 2) as u32);
        assert_eq!(azimuth_bin(Vec2::ZERO, &e), 0);
    }

    #[test]
    fn gaps_cut_the_circle() {
        // Two arcs: bins 35, 0, 1 (wrapping) and 9..=11; gaps of 7 and 23 bins.
        let h = hist(&[(35, 2), (0, 5), (1, 1), (9, 3), (10, 4), (11, 4)]);
        let c = cluster_bins(&h, 2, 4);
        assert_eq!(c.n, 2);
        // The larger arc (11 threats) is cluster 0.
        assert_eq!(c.count, [11, 8, 0, 0]);
        assert_eq!([c.label[9], c.label[10], c.label[11]], [0, 0, 0]);
        assert_eq!([c.label[35], c.label[0], c.label[1]], [1, 1, 1]);
        assert_eq!(c.label[5], NO_CLUSTER);
        // A one-bin hole inside an arc does not split it at gap 2, does at gap 1.
        let h = hist(&[(3, 1), (5, 1)]);
        assert_eq!(cluster_bins(&h, 2, 4).n, 1);
        assert_eq!(cluster_bins(&h, 1, 4).n, 2);
    }

    #[test]
    fn the_smallest_gaps_merge_beyond_max() {
        // Three arcs at bins 0, 4 and 20: gaps of 3 (1..=3), 15 (5..=19) and 15 (21..=35).
        let h = hist(&[(0, 1), (4, 2), (20, 3)]);
        let c = cluster_bins(&h, 1, 4);
        assert_eq!((c.n, c.count), (3, [3, 2, 1, 0]));
        // At most two: the 3-bin gap closes, bins 0 and 4 are one cluster of 3 (ties: lower first bin, 0).
        let c = cluster_bins(&h, 1, 2);
        assert_eq!((c.n, c.count), (2, [3, 3, 0, 0]));
        assert_eq!((c.label[0], c.label[4], c.label[20]), (0, 0, 1));
        // One: everything.
        let c = cluster_bins(&h, 1, 1);
        assert_eq!((c.n, c.count), (1, [6, 0, 0, 0]));
    }

    #[test]
    fn full_and_empty_circles() {
        assert_eq!(cluster_bins(&[0; CLUSTER_BINS], 2, 4), Clusters::default());
        let c = cluster_bins(&[1; CLUSTER_BINS], 1, 4);
        assert_eq!((c.n, c.count[0]), (1, CLUSTER_BINS as u32));
        assert!(c.label.iter().all(|&l| l == 0));
    }
}
