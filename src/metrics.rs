//! The paper's metrics (MODEL.md 6), computed per step from the state and the
//! step's threat analysis: LQI, CT, DSR, CAIP, DRUR, TDT, the symmetry indices
//! Psi, Psi_radial, Psi_angular, and the adaptive parameters.

use std::f32::consts::{PI, TAU};

use glam::Vec2;
use rayon::prelude::*;
use serde::Serialize;

use crate::analysis::ThreatAnalysis;
use crate::cpu::build_grid::PAR_CHUNK;
use crate::params::{TdtReading, NUM_CLASSES};
use crate::scenario::Scenario;
use crate::state::AgentSlices;

/// One row of `metrics.csv`.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize)]
pub struct StepMetrics {
    /// Steps taken (the row describes the state after this many steps).
    pub step: u32,
    /// LQI: fraction of defense agents with `|r_diff| <= w_skin`.
    pub lqi: f32,
    /// LQI with the skin force's own band, `|r_diff| <= w_skin / 2`.
    pub lqi_strict: f32,
    /// Psi = w_radial Psi_radial + w_angular Psi_angular.
    pub psi: f32,
    /// Psi_radial = exp(-k_sym sigma_r / mu_r), class-size weighted.
    pub psi_radial: f32,
    /// Psi_angular = exp(-Var(dtheta) / theta_ideal^2), class-size weighted.
    pub psi_angular: f32,
    /// Alerted defense agents / N_defense.
    pub rho_perception: f32,
    /// N_p: perceived threats.
    pub n_perceived: u32,
    /// kappa_p.
    pub kappa: f32,
    /// I_threat.
    pub i_threat: f32,
    /// sigma_repel.
    pub sigma_repel: f32,
    /// beta_barrier.
    pub beta_barrier: f32,
    /// sigma_strength.
    pub sigma_strength: f32,
    /// Barrier units this step.
    pub n_barrier: u32,
    /// DSR(t): steps so far without core intrusion / steps so far.
    pub dsr: f32,
    /// CAIP(t): steps so far with core intrusion / steps so far.
    pub caip: f32,
    /// DRUR(t): alerted defenders within the half-angle of the threat direction / N_defense.
    pub drur: f32,
    /// TDT(t) in the scenario's reading (`metrics.tdt_reading`); by default the
    /// steps so far at which the threat group's mean heading turned by more than the threshold.
    #[serde(serialize_with = "integral_as_integer")]
    pub tdt: f32,
    /// Threat agents inside the core radius at this step.
    pub core_intrusion: u32,
}

/// Writes an integral float as an integer (TDT's default reading is a count, written as before).
fn integral_as_integer<S: serde::Serializer>(x: &f32, s: S) -> std::result::Result<S::Ok, S::Error> {
    if x.fract() == 0.0 && x.abs() < 1e9 {
        s.serialize_i64(*x as i64)
    } else {
        s.serialize_f32(*x)
    }
}

/// Column names of `metrics.csv`, in order.
pub const COLUMNS: [&str; 19] = [
    "step",
    "lqi",
    "lqi_strict",
    "psi",
    "psi_radial",
    "psi_angular",
    "rho_perception",
    "n_perceived",
    "kappa",
    "i_threat",
    "sigma_repel",
    "beta_barrier",
    "sigma_strength",
    "n_barrier",
    "dsr",
    "caip",
    "drur",
    "tdt",
    "core_intrusion",
];

impl StepMetrics {
    /// Appends the row to a checkpoint, every field in [`COLUMNS`] order (floats as bits).
    pub fn encode(&self, w: &mut crate::checkpoint::Writer) {
        let f = |x: f32| x.to_bits();
        for x in [
            self.step,
            f(self.lqi),
            f(self.lqi_strict),
            f(self.psi),
            f(self.psi_radial),
            f(self.psi_angular),
            f(self.rho_perception),
            self.n_perceived,
            f(self.kappa),
            f(self.i_threat),
            f(self.sigma_repel),
            f(self.beta_barrier),
            f(self.sigma_strength),
            self.n_barrier,
            f(self.dsr),
            f(self.caip),
            f(self.drur),
            self.tdt.to_bits(),
            self.core_intrusion,
        ] {
            w.u32(x);
        }
    }

    /// Reads what [`StepMetrics::encode`] wrote.
    pub fn decode(r: &mut crate::checkpoint::Reader<'_>) -> Result<Self, crate::checkpoint::Truncated> {
        let mut v = [0u32; COLUMNS.len()];
        for x in &mut v {
            *x = r.u32()?;
        }
        let f = f32::from_bits;
        Ok(StepMetrics {
            step: v[0],
            lqi: f(v[1]),
            lqi_strict: f(v[2]),
            psi: f(v[3]),
            psi_radial: f(v[4]),
            psi_angular: f(v[5]),
            rho_perception: f(v[6]),
            n_perceived: v[7],
            kappa: f(v[8]),
            i_threat: f(v[9]),
            sigma_repel: f(v[10]),
            beta_barrier: f(v[11]),
            sigma_strength: f(v[12]),
            n_barrier: v[13],
            dsr: f(v[14]),
            caip: f(v[15]),
            drur: f(v[16]),
            tdt: f(v[17]),
            core_intrusion: v[18],
        })
    }

    /// The row as CSV (Rust's shortest round-trip float formatting, so the
    /// bytes are a pure function of the values).
    pub fn csv_row(&self) -> String {
        format!(
            "{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{}",
            self.step,
            self.lqi,
            self.lqi_strict,
            self.psi,
            self.psi_radial,
            self.psi_angular,
            self.rho_perception,
            self.n_perceived,
            self.kappa,
            self.i_threat,
            self.sigma_repel,
            self.beta_barrier,
            self.sigma_strength,
            self.n_barrier,
            self.dsr,
            self.caip,
            self.drur,
            self.tdt,
            self.core_intrusion
        )
    }
}

/// Symmetry indices of the defense group.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Symmetry {
    /// Combined index.
    pub psi: f32,
    /// Radial index.
    pub radial: f32,
    /// Angular index.
    pub angular: f32,
}

/// Fixed-size sums from which every metric of a step follows. The CPU
/// backend computes them from the agents ([`metric_sums`]); the GPU backend
/// by reductions on the GPU (`shaders/metrics.wgsl`), so that no agent state
/// is read back for the metrics.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct MetricSums {
    /// Defense agents with `|r_diff| <= w_skin`.
    pub in_band: u32,
    /// Defense agents with `|r_diff| <= w_skin / 2`.
    pub in_strict: u32,
    /// Per class: sum of the distances to `q_d`.
    pub sum_r: [f64; NUM_CLASSES],
    /// Per class: sum of the squared distances to `q_d`.
    pub sum_r2: [f64; NUM_CLASSES],
    /// Per class: sum over the n gaps between sorted azimuths of `(gap - 2 pi / n)^2`.
    pub gap_dev2: [f64; NUM_CLASSES],
    /// Threat agents inside the core radius.
    pub core: u32,
    /// Threat agents inside the core radius, per threat group.
    pub group_core: [u32; crate::params::MAX_THREAT_GROUPS],
    /// Sum of the threat agents' positions.
    pub threat_sum_pos: [f64; 2],
    /// Sum of the threat agents' velocities.
    pub threat_sum_vel: [f64; 2],
    /// Alerted defenders within the DRUR half-angle of the direction from `q_d`
    /// to the threat group's centre.
    pub drur_count: u32,
    /// Barrier units.
    pub n_barrier: u32,
    /// Agents (both groups) with a non-finite position or velocity component:
    /// the finite-state guard ([`crate::guard`]) stops a run when it is not 0.
    pub non_finite: u32,
}

/// Signed angle difference wrapped to (-pi, pi].
pub fn wrap_angle(a: f32) -> f32 {
    let mut a = a % TAU;
    if a > PI {
        a -= TAU;
    } else if a <= -PI {
        a += TAU;
    }
    a
}

/// Centre of the threat group from the sums (None without threats).
pub fn threat_centre(s: &MetricSums, n_threat: usize) -> Option<Vec2> {
    (n_threat > 0).then(|| {
        Vec2::new((s.threat_sum_pos[0] / n_threat as f64) as f32, (s.threat_sum_pos[1] / n_threat as f64) as f32)
    })
}

/// Whether a defender at `p` counts for DRUR given the threat direction angle `theta`.
#[inline]
pub fn in_drur_sector(p: Vec2, q: Vec2, theta: f32, half_angle: f32) -> bool {
    let e = p - q;
    wrap_angle(e.y.atan2(e.x) - theta).abs() <= half_angle
}

/// Key of `x` whose unsigned order is `f32::total_cmp`'s order.
#[inline]
fn total_order_key(x: f32) -> u32 {
    let b = x.to_bits();
    if b >> 31 != 0 {
        !b
    } else {
        b | 0x8000_0000
    }
}

/// Inverse of [`total_order_key`].
#[inline]
fn from_total_order_key(k: u32) -> f32 {
    f32::from_bits(if k >> 31 != 0 { k & 0x7fff_ffff } else { !k })
}

/// Sorts `v` by `f32::total_cmp` (LSD radix sort, 11 bits per pass, on the
/// total-order keys; `tmp` has the length of `v`). Elements that compare equal
/// under `total_cmp` have the same bits, so this is the one sorted sequence
/// that any sort gives, in O(n) instead of O(n log n).
fn sort_total(v: &mut [f32], tmp: &mut [f32]) {
    if v.len() < 512 {
        v.sort_unstable_by(f32::total_cmp);
        return;
    }
    let keys: &mut [u32] = bytemuck::cast_slice_mut(v);
    let other: &mut [u32] = bytemuck::cast_slice_mut(tmp);
    for k in keys.iter_mut() {
        *k = total_order_key(f32::from_bits(*k));
    }
    let (mut src, mut dst) = (keys, other);
    for shift in [0u32, 11, 22] {
        let mut count = [0u32; 2048];
        for &k in src.iter() {
            count[((k >> shift) & 0x7ff) as usize] += 1;
        }
        let mut acc = 0;
        for c in count.iter_mut() {
            let n = *c;
            *c = acc;
            acc += n;
        }
        for &k in src.iter() {
            let b = &mut count[((k >> shift) & 0x7ff) as usize];
            dst[*b as usize] = k;
            *b += 1;
        }
        std::mem::swap(&mut src, &mut dst);
    }
    // Three passes: the sorted keys are in `tmp`; decode them into `v`.
    for (o, &k) in dst.iter_mut().zip(src.iter()) {
        *o = from_total_order_key(k).to_bits();
    }
}

/// The metric sums of the agents on the CPU. `scratch` is reused between calls.
///
/// The per-agent values (distance and azimuth about `q`) are computed in
/// parallel; every floating-point sum is then taken sequentially in agent
/// order, so the sums do not depend on the thread count.
pub fn metric_sums(a: &AgentSlices<'_>, q: Vec2, sc: &Scenario, scratch: &mut Vec<f32>) -> MetricSums {
    let n_def = a.n_defense;
    let mut s = MetricSums::default();
    let w = sc.skin.w_skin;
    // scratch: distances, azimuths, then two sort buffers.
    scratch.clear();
    scratch.resize(4 * n_def, 0.0);
    let (radius, rest) = scratch.split_at_mut(n_def);
    let (azimuth, rest) = rest.split_at_mut(n_def);
    let (sort_a, sort_b) = rest.split_at_mut(n_def);
    radius.par_chunks_mut(PAR_CHUNK).zip(azimuth.par_chunks_mut(PAR_CHUNK)).enumerate().for_each(|(c, (r, az))| {
        for (t, (r, az)) in r.iter_mut().zip(az.iter_mut()).enumerate() {
            let e = a.pos[c * PAR_CHUNK + t] - q;
            *r = e.length();
            *az = e.y.atan2(e.x);
        }
    });
    for (i, &r) in radius.iter().enumerate() {
        let k = a.class[i] as usize;
        let r_diff = (r - sc.skin.r_target[k]).abs();
        s.in_band += (r_diff <= w) as u32;
        s.in_strict += (r_diff <= 0.5 * w) as u32;
        s.sum_r[k] += r as f64;
        s.sum_r2[k] += r as f64 * r as f64;
        s.n_barrier += a.barrier[i];
        s.non_finite += !(a.pos[i].is_finite() && a.vel[i].is_finite()) as u32;
    }
    // Angular gaps per class (the agents of a class need not be contiguous):
    // the azimuths gathered by class in one pass, each class's run sorted.
    let mut start = [0usize; NUM_CLASSES + 1];
    for i in 0..n_def {
        start[a.class[i] as usize + 1] += 1;
    }
    for k in 0..NUM_CLASSES {
        start[k + 1] += start[k];
    }
    let mut next = start;
    for (&c, &az) in a.class[..n_def].iter().zip(azimuth.iter()) {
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
            s.gap_dev2[k] += (gap - ideal) * (gap - ideal);
        }
    }
    let core2 = sc.metrics.core_radius * sc.metrics.core_radius;
    for j in n_def..a.len() {
        let inside = ((a.pos[j] - q).length_squared() < core2) as u32;
        s.core += inside;
        s.group_core[(a.class[j] - crate::params::THREAT_CLASS) as usize] += inside;
        s.threat_sum_pos[0] += a.pos[j].x as f64;
        s.threat_sum_pos[1] += a.pos[j].y as f64;
        s.threat_sum_vel[0] += a.vel[j].x as f64;
        s.threat_sum_vel[1] += a.vel[j].y as f64;
        s.non_finite += !(a.pos[j].is_finite() && a.vel[j].is_finite()) as u32;
    }
    if let Some(c) = threat_centre(&s, a.n_threat()) {
        let dir = c - q;
        if dir != Vec2::ZERO {
            let theta = dir.y.atan2(dir.x);
            let half = sc.metrics.drur_half_angle_deg.to_radians();
            // in_drur_sector's test, on the azimuth computed above (the same
            // `atan2` of the same `p - q`); an integer count in any order.
            s.drur_count = (0..n_def)
                .into_par_iter()
                .with_min_len(PAR_CHUNK)
                .filter(|&i| a.alert[i] != 0 && wrap_angle(azimuth[i] - theta).abs() <= half)
                .count() as u32;
        }
    }
    s
}

/// Symmetry indices from the sums: per class `exp(-k_sym sigma_r / mu_r)` and
/// `exp(-Var(dtheta) / theta_ideal^2)`, averaged weighted by class size.
pub fn symmetry(s: &MetricSums, sc: &Scenario) -> Symmetry {
    let m = &sc.metrics;
    let (mut rad, mut ang, mut total) = (0.0f64, 0.0f64, 0.0f64);
    for k in 0..NUM_CLASSES {
        let n = sc.defense.counts[k] as f64;
        if n == 0.0 {
            continue;
        }
        let mu = s.sum_r[k] / n;
        let sigma = (s.sum_r2[k] / n - mu * mu).max(0.0).sqrt();
        let radial = if mu > 0.0 { (-(m.k_sym as f64) * sigma / mu).exp() } else { 0.0 };
        let ideal = std::f64::consts::TAU / n;
        let angular = (-(s.gap_dev2[k] / n) / (ideal * ideal)).exp();
        rad += radial * n;
        ang += angular * n;
        total += n;
    }
    if total == 0.0 {
        return Symmetry::default();
    }
    let radial = (rad / total) as f32;
    let angular = (ang / total) as f32;
    Symmetry { psi: m.w_radial * radial + m.w_angular * angular, radial, angular }
}

/// Running state of the time-series metrics.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct MetricsTracker {
    steps: u32,
    intrusion_steps: u32,
    tdt: u32,
    prev_heading: Option<f32>,
    /// Steps of the first and the latest group-heading turn (for the interval reading).
    turn_steps: Option<(u32, u32)>,
    /// Each threat agent's previous heading, by original id less N_defense (agent reading).
    agent_heading: Vec<Option<f32>>,
    /// Turns of all threat agents so far (agent reading).
    agent_turns: u64,
    /// First step with LQI above the CT threshold.
    pub ct: Option<u32>,
    /// Largest rho_perception seen.
    pub max_rho_perception: f32,
}

impl MetricsTracker {
    /// Appends the accumulators to a checkpoint (floats as bits: a resumed run continues exactly).
    pub fn encode(&self, w: &mut crate::checkpoint::Writer) {
        w.u32(self.steps);
        w.u32(self.intrusion_steps);
        w.u32(self.tdt);
        w.opt_u32(self.prev_heading.map(f32::to_bits));
        w.opt_u32(self.ct);
        w.f32(self.max_rho_perception);
        w.opt_u32(self.turn_steps.map(|t| t.0));
        w.opt_u32(self.turn_steps.map(|t| t.1));
        w.u32(self.agent_turns as u32);
        w.u32((self.agent_turns >> 32) as u32);
        w.u32(self.agent_heading.len() as u32);
        for h in &self.agent_heading {
            w.opt_u32(h.map(f32::to_bits));
        }
    }

    /// Reads what [`MetricsTracker::encode`] wrote.
    pub fn decode(r: &mut crate::checkpoint::Reader<'_>) -> Result<Self, crate::checkpoint::Truncated> {
        Ok(MetricsTracker {
            steps: r.u32()?,
            intrusion_steps: r.u32()?,
            tdt: r.u32()?,
            prev_heading: r.opt_u32()?.map(f32::from_bits),
            ct: r.opt_u32()?,
            max_rho_perception: r.f32()?,
            turn_steps: match (r.opt_u32()?, r.opt_u32()?) {
                (Some(a), Some(b)) => Some((a, b)),
                _ => None,
            },
            agent_turns: r.u32()? as u64 | (r.u32()? as u64) << 32,
            agent_heading: {
                let n = r.u32()? as usize;
                let mut v = Vec::with_capacity(n.min(1 << 24));
                for _ in 0..n {
                    v.push(r.opt_u32()?.map(f32::from_bits));
                }
                v
            },
        })
    }

    /// Metrics of the state after `step` steps, from its sums and that step's analysis.
    pub fn observe(&mut self, step: u32, s: &MetricSums, an: &ThreatAnalysis, sc: &Scenario) -> StepMetrics {
        let m = &sc.metrics;
        let n_def = sc.n_defense();
        let frac = |c: u32| if n_def > 0 { c as f32 / n_def as f32 } else { 0.0 };
        let lqi = frac(s.in_band);
        if self.ct.is_none() && lqi > m.ct_threshold {
            self.ct = Some(step);
        }
        let sym = symmetry(s, sc);
        self.steps += 1;
        self.intrusion_steps += (s.core > 0) as u32;
        let caip = self.intrusion_steps as f32 / self.steps as f32;
        let dsr = (self.steps - self.intrusion_steps) as f32 / self.steps as f32;
        // TDT: turns of the threat group's mean heading above the threshold.
        let v = s.threat_sum_vel;
        if sc.n_threat() > 0 && (v[0] != 0.0 || v[1] != 0.0) {
            let h = (v[1] as f32).atan2(v[0] as f32);
            if let Some(prev) = self.prev_heading {
                if wrap_angle(h - prev).abs() > m.tdt_threshold_deg.to_radians() {
                    self.tdt += 1;
                    let first = self.turn_steps.map_or(step, |t| t.0);
                    self.turn_steps = Some((first, step));
                }
            }
            self.prev_heading = Some(h);
        }
        self.max_rho_perception = self.max_rho_perception.max(an.rho_perception);
        StepMetrics {
            step,
            lqi,
            lqi_strict: frac(s.in_strict),
            psi: sym.psi,
            psi_radial: sym.radial,
            psi_angular: sym.angular,
            rho_perception: an.rho_perception,
            n_perceived: an.n_p,
            kappa: an.kappa,
            i_threat: an.i_threat,
            sigma_repel: an.sigma_repel,
            beta_barrier: an.beta_barrier,
            sigma_strength: an.sigma_strength,
            n_barrier: s.n_barrier,
            dsr,
            caip,
            drur: frac(s.drur_count),
            tdt: self.tdt_value(sc),
            core_intrusion: s.core,
        }
    }
}

impl MetricsTracker {
    /// TDT in the scenario's reading.
    fn tdt_value(&self, sc: &Scenario) -> f32 {
        match sc.metrics.tdt_reading {
            TdtReading::GroupCount => self.tdt as f32,
            TdtReading::AgentMeanCount => {
                let n = sc.n_threat();
                if n == 0 {
                    0.0
                } else {
                    (self.agent_turns as f64 / n as f64) as f32
                }
            }
            TdtReading::GroupInterval => match self.turn_steps {
                Some((first, last)) if self.tdt >= 2 => (last - first) as f32 / (self.tdt - 1) as f32,
                _ => 0.0,
            },
        }
    }

    /// Counts the turns of each threat agent's own heading (the `agent_mean_count`
    /// reading), from the velocities of one simulation's agents (`range` of `a`)
    /// after a step; call it before [`MetricsTracker::observe`] of that step.
    pub fn observe_agents(&mut self, a: &crate::state::Agents, range: std::ops::Range<usize>, sc: &Scenario) {
        let n_def = sc.n_defense();
        let threshold = sc.metrics.tdt_threshold_deg.to_radians();
        self.agent_heading.resize(sc.n_threat(), None);
        for i in range {
            if a.class[i] < crate::params::THREAT_CLASS {
                continue;
            }
            let v = a.vel[i];
            let Some(slot) = (a.orig_id[i] as usize).checked_sub(n_def).and_then(|j| self.agent_heading.get_mut(j))
            else {
                continue;
            };
            if v == Vec2::ZERO {
                continue;
            }
            let h = v.y.atan2(v.x);
            if let Some(prev) = *slot {
                self.agent_turns += (wrap_angle(h - prev).abs() > threshold) as u64;
            }
            *slot = Some(h);
        }
    }
}

/// Mean distance to `q_d` per defense class (0 for an empty class).
pub fn mean_radius_by_class(s: &MetricSums, sc: &Scenario) -> [f32; NUM_CLASSES] {
    std::array::from_fn(|k| {
        let n = sc.defense.counts[k];
        if n > 0 {
            (s.sum_r[k] / n as f64) as f32
        } else {
            0.0
        }
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn radix_sort_equals_total_cmp_sort() {
        let mut x = 7u32;
        let mut v: Vec<f32> = (0..5000)
            .map(|i| {
                x = crate::rng::mix32(x.wrapping_add(i));
                match i % 50 {
                    0 => f32::NAN,
                    1 => -0.0,
                    2 => 0.0,
                    3 => f32::INFINITY,
                    4 => -f32::NAN,
                    5 => f32::from_bits(x),
                    _ => (x as f32 / u32::MAX as f32 - 0.5) * 7.0,
                }
            })
            .collect();
        v[10] = v[11];
        let mut want = v.clone();
        want.sort_unstable_by(f32::total_cmp);
        let mut tmp = vec![0.0; v.len()];
        sort_total(&mut v, &mut tmp);
        let bits = |v: &[f32]| v.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
        assert_eq!(bits(&v), bits(&want));
    }
}
