//! The clustered analysis on the sphere of directions (the 3-D form of
//! [`super::cluster`]'s azimuth bins): the directions of the perceived threats
//! from the defended point fall in [`SPHERE_BINS`] bins of equal area, and the
//! occupied bins are clustered by the planar gap rule.
//!
//! **Bins.** Leopardi's recursive zonal equal-area partition of the sphere
//! (EQSP, 2006) for `N` regions: two polar caps of area `4 pi / N` and
//! collars between them whose bands hold whole numbers of regions of the same
//! area, each collar cut into equal azimuth sectors. Every bin has area
//! `4 pi / N` exactly and a width close to `sqrt(4 pi / N)` in both directions
//! (no slivers at the poles, unlike equal-area latitude-longitude cells). `N`
//! is chosen so that the bins are as wide as the planar analysis' 10-degree
//! azimuth bins: `N = round(4 pi / w^2)` with `w = 2 pi / CLUSTER_BINS`.
//! A band boundary is at `z = 1 - 2 k / N` after the first `k` regions, so
//! the band of a direction `u` is decided by comparing `u_z^2` with
//! `z_k^2 |u|^2` (no square root), and the sector by the cross-product test
//! of [`super::cluster::sector_bin`], the same in every dimension.
//!
//! **Clusters.** In the plane two occupied bins are in one cluster when fewer
//! than `gap` empty bins lie between them, i.e. when their centres are at most
//! `gap` bin widths apart. On the sphere two occupied bins are linked when the
//! angle between their centres is below `(gap + 1/2) w` (the half width keeps
//! the test away from the bins' exact spacing), and a cluster is a connected
//! set of linked bins. With more than `max` clusters the two nearest (the
//! smallest angle between any of their bins) merge, as the plane merges
//! across its smallest gaps, until `max` remain. Clusters are numbered by
//! their threat count, largest first, ties to the lower first bin, as in the
//! plane. All of this is integer work over the histogram except the link
//! test, which compares `f64` dot products of a fixed table of centres, so
//! every backend that feeds it the same histogram gets the same clusters.

use std::sync::OnceLock;

use glam::{Vec2, Vec3A};

use super::cluster::{bin_threats, relabel, sector_bin, Clusters, CLUSTER_BINS, MAX_CLUSTERS, NO_CLUSTER};

/// Bins of the sphere: `round(4 pi / w^2)` for the planar bin width
/// `w = 2 pi / CLUSTER_BINS` (412 for 36 azimuth bins of 10 degrees).
pub const SPHERE_BINS: usize = 412;
const _: () = assert!(CLUSTER_BINS == 36, "SPHERE_BINS is round(4 pi / w^2) for w = 10 degrees");

/// One band of the partition: bins `first..first + sectors`, from the band
/// before it (north) down to `z = z_lo`.
#[derive(Clone, Debug)]
struct Band {
    first: usize,
    z_lo: f32,
    /// The sectors' first edges (one sector: the whole band, a cap).
    edges: Vec<Vec2>,
}

/// The partition: its bands from north to south, and every bin's centre.
#[derive(Clone, Debug)]
pub struct Sphere {
    bands: Vec<Band>,
    /// Each bin's centre direction (unit, `f64`).
    centres: Vec<[f64; 3]>,
}

/// The unit vectors of `m` equal sectors' first edges, from `f64`; exact on
/// the axes when `m` is a multiple of 4 (quarter turns of the first quadrant).
fn sector_edges(m: usize) -> Vec<Vec2> {
    let mut e: Vec<Vec2> = (0..m)
        .map(|s| {
            let t = std::f64::consts::TAU * s as f64 / m as f64;
            Vec2::new(t.cos() as f32, t.sin() as f32)
        })
        .collect();
    e[0] = Vec2::X;
    if m % 4 == 0 {
        let q = m / 4;
        for s in q..m {
            let p = e[s - q];
            e[s] = Vec2::new(-p.y, p.x);
        }
    }
    e
}

impl Sphere {
    /// Leopardi's EQ partition of the sphere into `n` regions (`n >= 1`):
    /// for `n >= 3` two polar caps and collars; `n = 2` the two hemispheres
    /// (the caps alone), `n = 1` the whole sphere (one cap, centred on the
    /// north pole).
    pub fn new(n: usize) -> Sphere {
        use std::f64::consts::{PI, TAU};
        assert!(n >= 1, "a partition into at least one region");
        if n <= 2 {
            let bands: Vec<Band> = (0..n)
                .map(|k| Band { first: k, z_lo: (1.0 - 2.0 * (k + 1) as f64 / n as f64) as f32, edges: vec![Vec2::X] })
                .collect();
            let centres = (0..n).map(|k| [0.0, 0.0, if k == 0 { 1.0 } else { -1.0 }]).collect();
            return Sphere { bands, centres };
        }
        let area = 2.0 * TAU / n as f64;
        // The caps: 2 pi (1 - cos theta_c) = area.
        let theta_c = 2.0 * (1.0 / n as f64).sqrt().asin();
        let ideal = area.sqrt();
        let n_collars = (((PI - 2.0 * theta_c) / ideal).round() as usize).max(1);
        let fit = (PI - 2.0 * theta_c) / n_collars as f64;
        // Regions per collar, rounded with the remainder carried on.
        let mut counts = vec![1usize];
        let mut carry = 0.0;
        for i in 0..n_collars {
            let (a, b) = (theta_c + i as f64 * fit, theta_c + (i + 1) as f64 * fit);
            let y = TAU * (a.cos() - b.cos()) / area + carry;
            let m = y.round().max(1.0);
            carry = y - m;
            counts.push(m as usize);
        }
        counts.push(1);
        assert_eq!(counts.iter().sum::<usize>(), n, "the collars hold every region");
        // Bands: after `k` regions the boundary is at z = 1 - 2 k / n.
        let z_at = |k: usize| (1.0 - 2.0 * k as f64 / n as f64) as f32;
        let mut bands = Vec::with_capacity(counts.len());
        let mut centres = Vec::with_capacity(n);
        let mut k = 0;
        for &m in &counts {
            let z_lo = z_at(k + m);
            for s in 0..m {
                // Caps: the poles; collars: mid-band in z, mid-sector in azimuth.
                let z = if m == 1 {
                    if k == 0 {
                        1.0
                    } else {
                        -1.0
                    }
                } else {
                    1.0 - (2 * k + m) as f64 / n as f64
                };
                let r = (1.0 - z * z).max(0.0).sqrt();
                let phi = TAU * (s as f64 + 0.5) / m as f64;
                centres.push([r * phi.cos(), r * phi.sin(), z]);
            }
            bands.push(Band { first: k, z_lo, edges: sector_edges(m) });
            k += m;
        }
        Sphere { bands, centres }
    }

    /// The partition of [`SPHERE_BINS`] regions (made once).
    pub fn shared() -> &'static Sphere {
        static SPHERE: OnceLock<Sphere> = OnceLock::new();
        SPHERE.get_or_init(|| Sphere::new(SPHERE_BINS))
    }

    /// Number of bins.
    pub fn len(&self) -> usize {
        self.centres.len()
    }

    /// Whether it has no bins (never: at least three).
    pub fn is_empty(&self) -> bool {
        self.centres.is_empty()
    }

    /// The centre direction of bin `b`.
    pub fn centre(&self, b: usize) -> [f64; 3] {
        self.centres[b]
    }

    /// The bands from north to south, each as (its first bin, its lower
    /// boundary `z_lo`, its sectors' first edges): what [`Sphere::bin`] tests,
    /// for a twin of it (the GPU's metric regions).
    pub fn bands(&self) -> impl Iterator<Item = (usize, f32, &[Vec2])> {
        self.bands.iter().map(|b| (b.first, b.z_lo, b.edges.as_slice()))
    }

    /// The bin of the direction of `u` (bin 0, the north cap, for `u = 0`).
    pub fn bin(&self, u: Vec3A) -> u32 {
        if u == Vec3A::ZERO {
            return 0;
        }
        let len2 = u.length_squared();
        // `u_z / |u| < z` without the square root, by the signs and squares.
        let below = |z: f32| {
            if z >= 0.0 {
                u.z < 0.0 || u.z * u.z < z * z * len2
            } else {
                u.z < 0.0 && u.z * u.z > z * z * len2
            }
        };
        // The first band that `u` is not below, by bisection: `below` holds
        // for a prefix of the bands (their `z_lo` fall from north to south,
        // and `below(z)` implies `below(z')` for every `z' >= z`, the f32
        // products being monotone), so this is the first such band in order.
        let last = self.bands.len() - 1;
        let band = self.bands.partition_point(|b| below(b.z_lo)).min(last);
        let b = &self.bands[band];
        if b.edges.len() == 1 {
            return b.first as u32;
        }
        b.first as u32 + sector_bin(Vec2::new(u.x, u.y), &b.edges)
    }

    /// Whether bins `a` and `b` are linked at `gap`: their centres less than
    /// `(gap + 1/2)` planar bin widths apart.
    fn linked(&self, a: usize, b: usize, gap: u32) -> bool {
        dot(self.centres[a], self.centres[b]) > link_cos(gap)
    }

    /// The clusters of the occupied bins of `hist` (one count per bin): linked
    /// bins joined, at most `max` clusters (the nearest merged first),
    /// numbered by count, largest first, ties to the lower first bin. Returns
    /// the clusters (`label` is the planar table's and stays empty) and each
    /// bin's cluster ([`NO_CLUSTER`] for the empty ones).
    pub fn clusters(&self, hist: &[u32], gap: u32, max: u32) -> (Clusters, Vec<u32>) {
        assert_eq!(hist.len(), self.len(), "one count per bin");
        let mut label = vec![NO_CLUSTER; self.len()];
        let occupied: Vec<usize> = (0..self.len()).filter(|&b| hist[b] != 0).collect();
        let mut out = Clusters::default();
        if occupied.is_empty() {
            return (out, label);
        }
        // Connected sets of linked bins: union-find over the occupied bins,
        // each set's root its lowest bin.
        let mut root: Vec<usize> = (0..occupied.len()).collect();
        fn find(root: &mut [usize], mut i: usize) -> usize {
            while root[i] != i {
                root[i] = root[root[i]];
                i = root[i];
            }
            i
        }
        for i in 0..occupied.len() {
            for j in i + 1..occupied.len() {
                if self.linked(occupied[i], occupied[j], gap) {
                    let (a, b) = (find(&mut root, i), find(&mut root, j));
                    root[a.max(b)] = a.min(b);
                }
            }
        }
        let mut sets: Vec<Vec<usize>> = Vec::new();
        let mut set_of = vec![usize::MAX; occupied.len()];
        for (i, &bin) in occupied.iter().enumerate() {
            let r = find(&mut root, i);
            if set_of[r] == usize::MAX {
                set_of[r] = sets.len();
                sets.push(Vec::new());
            }
            sets[set_of[r]].push(bin);
        }
        // At most `max`: merge the two nearest sets (largest dot product of
        // any two of their centres; ties to the lower pair of sets, which are
        // in order of their first bins).
        let max = (max as usize).clamp(1, MAX_CLUSTERS);
        while sets.len() > max {
            let mut best = (f64::NEG_INFINITY, 0, 0);
            for a in 0..sets.len() {
                for b in a + 1..sets.len() {
                    let near = sets[a]
                        .iter()
                        .flat_map(|&p| sets[b].iter().map(move |&q| (p, q)))
                        .map(|(p, q)| dot(self.centres[p], self.centres[q]))
                        .fold(f64::NEG_INFINITY, f64::max);
                    if near > best.0 {
                        best = (near, a, b);
                    }
                }
            }
            let (_, a, b) = best;
            let moved = sets.remove(b);
            sets[a].extend(moved);
            sets[a].sort_unstable();
        }
        // Number by count, largest first (ties: the lower first bin; the sets
        // are in order of their first bins).
        let count: Vec<u32> = sets.iter().map(|s| s.iter().map(|&b| hist[b]).sum()).collect();
        let mut order: Vec<usize> = (0..sets.len()).collect();
        order.sort_by(|&a, &b| count[b].cmp(&count[a]).then(a.cmp(&b)));
        for (rank, &s) in order.iter().enumerate() {
            for &b in &sets[s] {
                label[b] = rank as u32;
            }
            out.count[rank] = count[s];
        }
        out.n = sets.len() as u32;
        (out, label)
    }
}

/// `a . b`.
fn dot(a: [f64; 3], b: [f64; 3]) -> f64 {
    a[0] * b[0] + a[1] * b[1] + a[2] * b[2]
}

/// The cosine of the link angle `(gap + 1/2) w` at `gap` (`w` the planar bin
/// width), -1 beyond half a turn.
fn link_cos(gap: u32) -> f64 {
    let w = std::f64::consts::TAU / CLUSTER_BINS as f64;
    let angle = (gap as f64 + 0.5) * w;
    if angle >= std::f64::consts::PI {
        -1.0
    } else {
        angle.cos()
    }
}

/// The clusters of the perceived threats (`sensed` among agents
/// `n_defense..`) by their direction from `q_d` on the sphere; `of` gets
/// every agent's cluster ([`NO_CLUSTER`] for all but the perceived threats).
pub fn sphere_clusters(
    pos: &[Vec3A],
    sensed: &[u32],
    n_defense: usize,
    q_d: Vec3A,
    (gap, max): (u32, u32),
    of: &mut Vec<u32>,
) -> Clusters {
    let sphere = Sphere::shared();
    let mut hist = vec![0u32; sphere.len()];
    bin_threats(pos, sensed, n_defense, |p| sphere.bin(p - q_d), &mut hist, of);
    let (clusters, label) = sphere.clusters(&hist, gap, max);
    relabel(of, &label);
    clusters
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The unit vector at polar angle `theta` and azimuth `phi` (degrees).
    fn dir(theta: f64, phi: f64) -> Vec3A {
        let (t, p) = (theta.to_radians(), phi.to_radians());
        Vec3A::new((t.sin() * p.cos()) as f32, (t.sin() * p.sin()) as f32, t.cos() as f32)
    }

    #[test]
    fn the_partition_has_equal_areas_and_round_bins() {
        let s = Sphere::shared();
        assert_eq!(s.len(), SPHERE_BINS);
        // Every band's area (2 pi (z_hi - z_lo)) is its bins' count times 4 pi / N.
        // z is rounded to f32 (at most 6e-8 near |z| = 1), and a cap's band is
        // 2 / 412 tall, so a band's height is exact to 2 * 6e-8 * 206 = 2.5e-5
        // relative; 5e-5 allows for that.
        let mut z_hi = 1.0f32;
        for b in &s.bands {
            let per_bin = 2.0 * std::f64::consts::PI * (z_hi - b.z_lo) as f64 / b.edges.len() as f64;
            assert!((per_bin / (4.0 * std::f64::consts::PI / SPHERE_BINS as f64) - 1.0).abs() < 5e-5, "{b:?}");
            z_hi = b.z_lo;
        }
        // The caps are the poles' bins; a collar at the equator has about
        // 360 / 10 = 36 sectors (EQSP's collars are about as wide as tall).
        assert_eq!(s.bin(Vec3A::Z), 0);
        assert_eq!(s.bin(-Vec3A::Z) as usize, SPHERE_BINS - 1);
        let equator = s.bands.iter().find(|b| b.z_lo <= 0.0).expect("a band down to the equator");
        assert!((33..=39).contains(&equator.edges.len()), "{}", equator.edges.len());
    }

    #[test]
    fn every_size_partitions_the_sphere_and_bisection_finds_the_band() {
        // Every n from 1 (the metrics' partitions of n_k / 4 regions): n
        // regions in bands of equal area per region (as above), and the band
        // found by bisection is the first not above the direction, as a scan
        // finds it.
        let dirs: Vec<Vec3A> =
            (0..400).map(|i| dir(0.45 * i as f64 + 0.01, 137.5 * i as f64) * (1.0 + i as f32 * 0.5)).collect();
        for n in (1..=1200).chain([4093, 25_000]) {
            let s = Sphere::new(n);
            assert_eq!(s.len(), n);
            let mut z_hi = 1.0f32;
            for b in &s.bands {
                let per_bin = 2.0 * (z_hi - b.z_lo) as f64 / b.edges.len() as f64;
                // As above: the band heights are exact to ~6e-8 n relative.
                assert!((per_bin * n as f64 / 4.0 - 1.0).abs() < 5e-5 + 1.2e-7 * n as f64, "n {n}: {b:?}");
                z_hi = b.z_lo;
            }
            for &u in &dirs {
                let len2 = u.length_squared();
                let below = |z: f32| {
                    if z >= 0.0 {
                        u.z < 0.0 || u.z * u.z < z * z * len2
                    } else {
                        u.z < 0.0 && u.z * u.z > z * z * len2
                    }
                };
                let scan = s.bands.iter().position(|b| !below(b.z_lo)).unwrap_or(s.bands.len() - 1);
                let b = s.bin(u) as usize;
                assert!(
                    (s.bands[scan].first..s.bands[scan].first + s.bands[scan].edges.len()).contains(&b),
                    "n {n}, {u}"
                );
            }
        }
        assert_eq!(
            (Sphere::new(1).bin(-Vec3A::Z), Sphere::new(2).bin(Vec3A::Z), Sphere::new(2).bin(-Vec3A::Z)),
            (0, 0, 1)
        );
    }

    #[test]
    fn every_direction_falls_in_the_bin_whose_centre_is_near() {
        // Over a grid of directions, the bin found holds the direction: its
        // centre is within the bin's diameter (at most ~1.5 of the 10-degree
        // widths away), and the direction is nearer to it than to most bins.
        let s = Sphere::shared();
        let w = 10f64.to_radians();
        for t in (1..180).step_by(7) {
            for p in (0..360).step_by(11) {
                let u = dir(t as f64, p as f64 + 0.3);
                let b = s.bin(u * 37.0) as usize;
                let c = s.centre(b);
                let cos = dot(c, [u.x as f64, u.y as f64, u.z as f64]);
                assert!(
                    cos.acos() < 1.5 * w,
                    "theta {t}, phi {p}: bin {b} is {} degrees away",
                    cos.acos().to_degrees()
                );
            }
        }
        assert_eq!(s.bin(Vec3A::ZERO), 0);
    }

    #[test]
    fn gaps_on_the_sphere_separate_clusters_as_in_the_plane() {
        let s = Sphere::shared();
        let mut hist = vec![0u32; s.len()];
        // Two fronts: one near the north pole (three bins across the pole),
        // one on the equator at azimuth 180 (two adjacent bins).
        for u in [dir(4.0, 0.0), dir(12.0, 180.0), dir(12.0, 90.0)] {
            hist[s.bin(u) as usize] += 2;
        }
        for u in [dir(90.0, 180.0), dir(90.0, 170.0)] {
            hist[s.bin(u) as usize] += 3;
        }
        let (c, label) = s.clusters(&hist, 2, 4);
        assert_eq!(c.n, 2);
        // The equatorial front has 6, the polar 6: ties go to the lower first
        // bin, the north cap (bin 0).
        assert_eq!(&c.count[..2], &[6, 6]);
        assert_eq!(label[0], 0);
        assert_eq!(label[s.bin(dir(90.0, 180.0)) as usize], 1);
        // At most one: they merge.
        let (c, _) = s.clusters(&hist, 2, 1);
        assert_eq!((c.n, c.count[0]), (1, 12));
        // Bins 20 degrees apart (one empty bin between) link at gap 2, not at gap 1.
        let mut hist = vec![0u32; s.len()];
        hist[s.bin(dir(90.0, 5.0)) as usize] = 1;
        hist[s.bin(dir(90.0, 25.0)) as usize] = 1;
        assert_eq!(s.clusters(&hist, 2, 4).0.n, 1);
        assert_eq!(s.clusters(&hist, 1, 4).0.n, 2);
    }
}
