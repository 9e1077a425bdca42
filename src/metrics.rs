//! The paper's metrics (MODEL.md 6), computed per step from the state and the
//! step's threat analysis: LQI, CT, DSR, CAIP, DRUR, TDT, the symmetry indices
//! Psi, Psi_radial, Psi_angular, and the adaptive parameters.

use std::f32::consts::{PI, TAU};

use glam::Vec2;
use serde::Serialize;

use crate::analysis::ThreatAnalysis;
use crate::params::NUM_CLASSES;
use crate::scenario::Scenario;
use crate::state::{Agents, Leaders};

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
    /// TDT(t): steps so far at which the threat group's mean heading turned by more than the threshold.
    pub tdt: u32,
    /// Threat agents inside the core radius at this step.
    pub core_intrusion: u32,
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

/// Radial and angular symmetry of one set of points about `c`:
/// `(exp(-k_sym sigma_r / mu_r), exp(-Var(dtheta) / theta_ideal^2))`, with
/// `dtheta` the n gaps between sorted azimuths (the last wraps around) and
/// `theta_ideal = 2 pi / n`. `azimuths` is scratch space.
pub fn ring_symmetry(points: &[Vec2], c: Vec2, k_sym: f32, azimuths: &mut Vec<f32>) -> (f32, f32) {
    let n = points.len();
    if n == 0 {
        return (0.0, 0.0);
    }
    let mut sum = 0.0f64;
    let mut sum2 = 0.0f64;
    azimuths.clear();
    for &p in points {
        let e = p - c;
        let r = e.length() as f64;
        sum += r;
        sum2 += r * r;
        azimuths.push(e.y.atan2(e.x));
    }
    let mu = sum / n as f64;
    let sigma = (sum2 / n as f64 - mu * mu).max(0.0).sqrt();
    let radial = if mu > 0.0 { (-(k_sym as f64) * sigma / mu).exp() as f32 } else { 0.0 };
    azimuths.sort_unstable_by(f32::total_cmp);
    let ideal = std::f64::consts::TAU / n as f64;
    let mut var = 0.0f64;
    for w in 0..n {
        let gap = if w + 1 < n {
            (azimuths[w + 1] - azimuths[w]) as f64
        } else {
            (azimuths[0] as f64 + std::f64::consts::TAU) - azimuths[n - 1] as f64
        };
        var += (gap - ideal) * (gap - ideal);
    }
    var /= n as f64;
    let angular = (-var / (ideal * ideal)).exp() as f32;
    (radial, angular)
}

/// Signed angle difference wrapped to (-pi, pi].
fn wrap_angle(a: f32) -> f32 {
    let mut a = a % TAU;
    if a > PI {
        a -= TAU;
    } else if a <= -PI {
        a += TAU;
    }
    a
}

/// Running state of the time-series metrics.
#[derive(Clone, Debug, Default)]
pub struct MetricsTracker {
    steps: u32,
    intrusion_steps: u32,
    tdt: u32,
    prev_heading: Option<f32>,
    /// First step with LQI above the CT threshold.
    pub ct: Option<u32>,
    /// Largest rho_perception seen.
    pub max_rho_perception: f32,
    class_points: Vec<Vec2>,
    azimuths: Vec<f32>,
}

impl MetricsTracker {
    /// Metrics of the state after `step` steps, with that step's analysis.
    pub fn observe(&mut self, step: u32, a: &Agents, l: &Leaders, an: &ThreatAnalysis, sc: &Scenario) -> StepMetrics {
        let m = &sc.metrics;
        let n_def = a.n_defense;
        let q = l.q_d;

        // Layering quality.
        let w = sc.skin.w_skin;
        let (mut in_band, mut in_strict) = (0u32, 0u32);
        for i in 0..n_def {
            let r_diff = ((a.pos[i] - q).length() - sc.skin.r_target[a.class[i] as usize]).abs();
            in_band += (r_diff <= w) as u32;
            in_strict += (r_diff <= 0.5 * w) as u32;
        }
        let frac = |c: u32| if n_def > 0 { c as f32 / n_def as f32 } else { 0.0 };
        let lqi = frac(in_band);
        if self.ct.is_none() && lqi > m.ct_threshold {
            self.ct = Some(step);
        }

        // Symmetry, per class, weighted by class size.
        let sym = self.symmetry(a, q, sc);

        // Core intrusion, DSR, CAIP.
        let core2 = m.core_radius * m.core_radius;
        let core_intrusion = a.pos[n_def..].iter().filter(|p| (**p - q).length_squared() < core2).count() as u32;
        self.steps += 1;
        self.intrusion_steps += (core_intrusion > 0) as u32;
        let caip = self.intrusion_steps as f32 / self.steps as f32;
        let dsr = (self.steps - self.intrusion_steps) as f32 / self.steps as f32;

        // DRUR: direction from q_d to the threat group's centre (ground truth).
        let n_thr = a.n_threat();
        let mut drur = 0.0;
        let mut mean_v = Vec2::ZERO;
        if n_thr > 0 {
            let mut c = Vec2::ZERO;
            for j in n_def..a.len() {
                c += a.pos[j];
                mean_v += a.vel[j];
            }
            c /= n_thr as f32;
            let dir = c - q;
            if dir != Vec2::ZERO {
                let theta = dir.y.atan2(dir.x);
                let half = m.drur_half_angle_deg.to_radians();
                let count = (0..n_def)
                    .filter(|&i| {
                        let e = a.pos[i] - q;
                        a.alert[i] != 0 && wrap_angle(e.y.atan2(e.x) - theta).abs() <= half
                    })
                    .count();
                drur = frac(count as u32);
            }
        }
        // TDT: turns of the threat group's mean heading above the threshold.
        if mean_v != Vec2::ZERO {
            let h = mean_v.y.atan2(mean_v.x);
            if let Some(prev) = self.prev_heading {
                if wrap_angle(h - prev).abs() > m.tdt_threshold_deg.to_radians() {
                    self.tdt += 1;
                }
            }
            self.prev_heading = Some(h);
        }
        self.max_rho_perception = self.max_rho_perception.max(an.rho_perception);

        StepMetrics {
            step,
            lqi,
            lqi_strict: frac(in_strict),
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
            n_barrier: a.barrier[..n_def].iter().sum(),
            dsr,
            caip,
            drur,
            tdt: self.tdt,
            core_intrusion,
        }
    }

    /// Symmetry indices of the defense group about `q`.
    pub fn symmetry(&mut self, a: &Agents, q: Vec2, sc: &Scenario) -> Symmetry {
        let m = &sc.metrics;
        let mut start = 0usize;
        let (mut rad, mut ang, mut total) = (0.0f64, 0.0f64, 0usize);
        for k in 0..NUM_CLASSES {
            let n_k = sc.defense.counts[k] as usize;
            self.class_points.clear();
            self.class_points.extend_from_slice(&a.pos[start..start + n_k]);
            start += n_k;
            if n_k == 0 {
                continue;
            }
            let (r, g) = ring_symmetry(&self.class_points, q, m.k_sym, &mut self.azimuths);
            rad += r as f64 * n_k as f64;
            ang += g as f64 * n_k as f64;
            total += n_k;
        }
        if total == 0 {
            return Symmetry::default();
        }
        let radial = (rad / total as f64) as f32;
        let angular = (ang / total as f64) as f32;
        Symmetry { psi: m.w_radial * radial + m.w_angular * angular, radial, angular }
    }
}

/// Mean distance to `q_d` per defense class (0 for an empty class).
pub fn mean_radius_by_class(a: &Agents, q: Vec2, sc: &Scenario) -> [f32; NUM_CLASSES] {
    let mut sum = [0.0f64; NUM_CLASSES];
    for i in 0..a.n_defense {
        sum[a.class[i] as usize] += (a.pos[i] - q).length() as f64;
    }
    std::array::from_fn(|k| {
        let n = sc.defense.counts[k];
        if n > 0 {
            (sum[k] / n as f64) as f32
        } else {
            0.0
        }
    })
}
