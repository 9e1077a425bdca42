//! The metrics' definitions that depend on the dimension: [`MetricSpace`],
//! implemented by the vector type of a space (`Vec2`, `Vec3A`), so that
//! [`super::metric_sums`], [`super::symmetry`] and the tracker are each one
//! generic function, monomorphised per dimension (docs/model.md, "The metrics
//! in three dimensions").
//!
//! - **Angular uniformity.** The plane sorts each class's azimuths about `q_d`
//!   and sums `(gap - 2 pi / n)^2` over the gaps; space counts each class's
//!   directions in the `M_k` equal-area regions of Leopardi's partition of
//!   the sphere ([`angular_regions`]) and sums `(c_b - n_k / M_k)^2` over the
//!   regions, the index of dispersion's numerator.
//! - **DRUR.** The plane tests `|wrap(azimuth - theta)| <= half`; space tests
//!   the cone `dot(e, dir) >= |e| |dir| cos(half)` (f32, as written).
//! - **Headings (TDT).** The plane's heading is an azimuth and its turn the
//!   wrapped difference; space's heading is the velocity vector itself and its
//!   turn the angle between two of them, `acos(clamp(a . b / (|a| |b|)))`.

use std::fmt::Debug;
use std::sync::{Arc, Mutex};

use glam::{Vec2, Vec3A};
use rayon::prelude::*;

use super::wrap_angle;
use crate::codec::{Reader, Truncated, Writer};
use crate::cpu::dimension::Model;
use crate::cpu::reduce_threats::sphere::Sphere;
use crate::order::sort_total;
use crate::params::NUM_CLASSES;
use crate::state::{AgentSlices, PAR_CHUNK};

/// Agents per region of the sphere in the 3-D Psi_angular: a class of `n_k`
/// agents is counted in [`angular_regions`]`(n_k)` regions.
pub const AGENTS_PER_REGION: usize = 4;

/// The regions a class of `n_k` agents is counted in on the sphere:
/// `M_k = max(1, round(n_k / AGENTS_PER_REGION))` (halves rounded up).
pub fn angular_regions(n_k: usize) -> usize {
    ((n_k + AGENTS_PER_REGION / 2) / AGENTS_PER_REGION).max(1)
}

/// Leopardi's partition of the sphere into `m` regions, made once per `m`
/// and kept (the few latest sizes: a run's classes, an ensemble's members).
pub fn regions_sphere(m: usize) -> Arc<Sphere> {
    const KEPT: usize = 16;
    static CACHE: Mutex<Vec<Arc<Sphere>>> = Mutex::new(Vec::new());
    let mut cache = CACHE.lock().unwrap_or_else(|e| e.into_inner());
    if let Some(s) = cache.iter().find(|s| s.len() == m) {
        return Arc::clone(s);
    }
    let s = Arc::new(Sphere::new(m));
    if cache.len() == KEPT {
        cache.remove(0);
    }
    cache.push(Arc::clone(&s));
    s
}

/// The metrics' dimension-dependent definitions, for the space of `Self`.
pub trait MetricSpace: Model {
    /// A heading of TDT: the azimuth (plane), the velocity vector (space).
    type Heading: Copy + Debug + Default + PartialEq + Send + Sync + 'static;

    /// The vector of the first `DIM` components of `x` (rounded to f32).
    fn from_f64(x: [f64; 3]) -> Self;

    /// Per class of the defense agents (`pos`, `class`), the angular sum of
    /// Psi_angular about `q` ([`super::MetricSums::gap_dev2`]), and with the
    /// direction `dir` from `q` to the threat centre (not zero) the alerted
    /// agents within the DRUR half-angle `half` (radians) of it. `scratch`
    /// holds at least `3 n` floats (`n` the defense agents).
    fn angular_sums(
        a: &AgentSlices<'_, Self>,
        q: Self,
        dir: Option<Self>,
        half: f32,
        scratch: &mut [f32],
    ) -> ([f64; NUM_CLASSES], u32);

    /// Psi_angular of a class of `n` agents from its angular sum `dev2`.
    fn psi_angular(dev2: f64, n: f64) -> f64;

    /// The heading of a (summed or single) velocity, `None` for a zero one.
    fn heading(v: [f64; 3]) -> Option<Self::Heading>;

    /// The heading of one agent's velocity, `None` for a zero one.
    fn agent_heading(v: Self) -> Option<Self::Heading>;

    /// The turn from heading `prev` to `h` (radians, in [0, pi]).
    fn turn(prev: Self::Heading, h: Self::Heading) -> f32;

    /// Whether every component of `h` is finite.
    fn heading_is_finite(h: Self::Heading) -> bool;

    /// Appends an optional heading to a checkpoint (floats as bits).
    fn encode_heading(w: &mut Writer, h: Option<Self::Heading>);

    /// Reads what [`MetricSpace::encode_heading`] wrote.
    fn decode_heading(r: &mut Reader<'_>) -> Result<Option<Self::Heading>, Truncated>;
}

/// The plane: sorted-azimuth gaps, the azimuth sector of DRUR, azimuth headings.
impl MetricSpace for Vec2 {
    type Heading = f32;

    fn from_f64(x: [f64; 3]) -> Vec2 {
        Vec2::new(x[0] as f32, x[1] as f32)
    }

    fn angular_sums(
        a: &AgentSlices<'_, Vec2>,
        q: Vec2,
        dir: Option<Vec2>,
        half: f32,
        scratch: &mut [f32],
    ) -> ([f64; NUM_CLASSES], u32) {
        let n_def = a.n_defense;
        let (azimuth, rest) = scratch[..3 * n_def].split_at_mut(n_def);
        let (sort_a, sort_b) = rest.split_at_mut(n_def);
        azimuth.par_chunks_mut(PAR_CHUNK).enumerate().for_each(|(c, az)| {
            for (t, az) in az.iter_mut().enumerate() {
                let e = a.pos[c * PAR_CHUNK + t] - q;
                *az = e.y.atan2(e.x);
            }
        });
        let dev2 = gap_deviations(&a.class[..n_def], azimuth, sort_a, sort_b);
        let drur = dir.map_or(0, |dir| {
            let theta = dir.y.atan2(dir.x);
            // Within the DRUR half-angle of the threat direction, on the azimuth
            // computed above (`atan2` of `p - q`); an integer count in any order.
            (0..n_def)
                .into_par_iter()
                .with_min_len(PAR_CHUNK)
                .filter(|&i| a.alert[i] != 0 && wrap_angle(azimuth[i] - theta).abs() <= half)
                .count() as u32
        });
        (dev2, drur)
    }

    fn psi_angular(dev2: f64, n: f64) -> f64 {
        let ideal = std::f64::consts::TAU / n;
        (-(dev2 / n) / (ideal * ideal)).exp()
    }

    fn heading(v: [f64; 3]) -> Option<f32> {
        (v[0] != 0.0 || v[1] != 0.0).then(|| (v[1] as f32).atan2(v[0] as f32))
    }

    fn agent_heading(v: Vec2) -> Option<f32> {
        (v != Vec2::ZERO).then(|| v.y.atan2(v.x))
    }

    fn turn(prev: f32, h: f32) -> f32 {
        wrap_angle(h - prev).abs()
    }

    fn heading_is_finite(h: f32) -> bool {
        h.is_finite()
    }

    fn encode_heading(w: &mut Writer, h: Option<f32>) {
        w.opt_u32(h.map(f32::to_bits));
    }

    fn decode_heading(r: &mut Reader<'_>) -> Result<Option<f32>, Truncated> {
        Ok(r.opt_u32()?.map(f32::from_bits))
    }
}

/// Space: counts in equal-area regions of the sphere, the DRUR cone,
/// headings as velocity vectors.
impl MetricSpace for Vec3A {
    type Heading = Vec3A;

    fn from_f64(x: [f64; 3]) -> Vec3A {
        Vec3A::new(x[0] as f32, x[1] as f32, x[2] as f32)
    }

    fn angular_sums(
        a: &AgentSlices<'_, Vec3A>,
        q: Vec3A,
        dir: Option<Vec3A>,
        half: f32,
        scratch: &mut [f32],
    ) -> ([f64; NUM_CLASSES], u32) {
        let n_def = a.n_defense;
        let class = &a.class[..n_def];
        let mut n = [0usize; NUM_CLASSES];
        for &c in class {
            n[c as usize] += 1;
        }
        let spheres: [Arc<Sphere>; NUM_CLASSES] = std::array::from_fn(|k| regions_sphere(angular_regions(n[k])));
        // Each agent's region in its class's partition, in parallel; then the
        // integer counts, and the f64 sums over the regions in region order.
        let region: &mut [u32] = bytemuck::cast_slice_mut(&mut scratch[..n_def]);
        region.par_chunks_mut(PAR_CHUNK).enumerate().for_each(|(c, r)| {
            for (t, r) in r.iter_mut().enumerate() {
                let i = c * PAR_CHUNK + t;
                *r = spheres[class[i] as usize].bin(a.pos[i] - q);
            }
        });
        let mut dev2 = [0.0f64; NUM_CLASSES];
        let mut counts: [Vec<u32>; NUM_CLASSES] = std::array::from_fn(|k| vec![0; spheres[k].len()]);
        for (&c, &r) in class.iter().zip(region.iter()) {
            counts[c as usize][r as usize] += 1;
        }
        for k in 0..NUM_CLASSES {
            if n[k] == 0 {
                continue;
            }
            let mean = n[k] as f64 / spheres[k].len() as f64;
            dev2[k] = counts[k].iter().map(|&c| (c as f64 - mean) * (c as f64 - mean)).sum();
        }
        let drur = dir.map_or(0, |dir| {
            // Within the cone of half-angle `half` about the threat direction,
            // `e . dir >= |e| |dir| cos(half)` as written (f32).
            let (len, cos) = (dir.length(), half.cos());
            (0..n_def)
                .into_par_iter()
                .with_min_len(PAR_CHUNK)
                .filter(|&i| {
                    let e = a.pos[i] - q;
                    a.alert[i] != 0 && e.dot(dir) >= e.length() * len * cos
                })
                .count() as u32
        });
        (dev2, drur)
    }

    fn psi_angular(dev2: f64, n: f64) -> f64 {
        // exp(-Var(c) / mean(c)) over the M regions of the class.
        let m = angular_regions(n as usize) as f64;
        (-(dev2 / m) / (n / m)).exp()
    }

    fn heading(v: [f64; 3]) -> Option<Vec3A> {
        (v[0] != 0.0 || v[1] != 0.0 || v[2] != 0.0).then(|| Self::from_f64(v))
    }

    fn agent_heading(v: Vec3A) -> Option<Vec3A> {
        (v != Vec3A::ZERO).then_some(v)
    }

    fn turn(prev: Vec3A, h: Vec3A) -> f32 {
        let (a, b) = (prev.as_dvec3(), h.as_dvec3());
        let lengths = a.length() * b.length();
        if lengths == 0.0 {
            // A velocity too small for its square in f64 (never for a heading
            // taken from a non-zero f32 vector): no turn.
            return 0.0;
        }
        (a.dot(b) / lengths).clamp(-1.0, 1.0).acos() as f32
    }

    fn heading_is_finite(h: Vec3A) -> bool {
        h.is_finite()
    }

    fn encode_heading(w: &mut Writer, h: Option<Vec3A>) {
        w.u32(h.is_some() as u32);
        for x in h.unwrap_or(Vec3A::ZERO).to_array() {
            w.f32(x);
        }
    }

    fn decode_heading(r: &mut Reader<'_>) -> Result<Option<Vec3A>, Truncated> {
        let some = r.u32()? != 0;
        let v = Vec3A::new(r.f32()?, r.f32()?, r.f32()?);
        Ok(some.then_some(v))
    }
}

/// Per class, the sum over the gaps between its sorted azimuths of
/// `(gap - 2 pi / n)^2` (the agents of a class need not be contiguous: the
/// azimuths are gathered by class in one pass, each class's run sorted).
/// `class` and `azimuth` are the defense agents'; `sort_a` and `sort_b` are
/// scratch of their length.
fn gap_deviations(class: &[u32], azimuth: &[f32], sort_a: &mut [f32], sort_b: &mut [f32]) -> [f64; NUM_CLASSES] {
    let mut dev2 = [0.0f64; NUM_CLASSES];
    let mut start = [0usize; NUM_CLASSES + 1];
    for &c in class {
        start[c as usize + 1] += 1;
    }
    for k in 0..NUM_CLASSES {
        start[k + 1] += start[k];
    }
    let mut next = start;
    for (&c, &az) in class.iter().zip(azimuth.iter()) {
        let k = c as usize;
        sort_a[next[k]] = az;
        next[k] += 1;
    }
    for k in 0..NUM_CLASSES {
        let n_k = start[k + 1] - start[k];
        if n_k == 0 {
            continue;
        }
        let azimuths = &mut sort_a[start[k]..start[k + 1]];
        sort_total(azimuths, &mut sort_b[start[k]..start[k + 1]]);
        let ideal = std::f64::consts::TAU / n_k as f64;
        for m in 0..n_k {
            let gap = if m + 1 < n_k {
                (azimuths[m + 1] - azimuths[m]) as f64
            } else {
                (azimuths[0] as f64 + std::f64::consts::TAU) - azimuths[n_k - 1] as f64
            };
            dev2[k] += (gap - ideal) * (gap - ideal);
        }
    }
    dev2
}
