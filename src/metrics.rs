//! The paper's metrics (MODEL.md 6), computed per step from the state and the
//! step's threat analysis: LQI, CT, DSR, CAIP, DRUR, TDT, the symmetry indices
//! Psi, Psi_radial, Psi_angular, and the adaptive parameters.

use std::f32::consts::{PI, TAU};

use glam::Vec2;
use serde::Serialize;

use crate::params::{MAX_THREAT_GROUPS, NUM_CLASSES};
use crate::scenario::Scenario;

mod sums;
mod tracker;

pub use sums::metric_sums;
pub use tracker::MetricsTracker;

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
    /// Per threat group values: extra columns of `metrics.csv` only where the
    /// scenario has several groups (not in the summary's JSON).
    #[serde(skip)]
    pub groups: GroupMetrics,
    /// The fronts of the clustered threat analysis this step (`n_fronts`, an
    /// extra column of `metrics.csv` only where `response.analysis = "clustered"`).
    #[serde(skip)]
    pub n_fronts: Option<u32>,
}

/// One step's metrics per threat group (several groups only; `n_groups` 0 otherwise).
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct GroupMetrics {
    /// Threat groups (0 for a one-group scenario: no extra columns).
    pub n_groups: u32,
    /// Threats of each group inside the core radius at this step.
    pub core: [u32; MAX_THREAT_GROUPS],
    /// Threats of each group perceived by the defense at this step.
    pub perceived: [u32; MAX_THREAT_GROUPS],
    /// First step at which each group had a perceived threat, if any yet.
    pub first_detected: [Option<u32>; MAX_THREAT_GROUPS],
}

impl GroupMetrics {
    /// The extra column names for `n_groups` groups (none for fewer than two):
    /// `core_intrusion_g`, `n_perceived_g`, `first_detected_g` for each group `g`.
    pub fn columns(n_groups: usize) -> Vec<String> {
        if n_groups < 2 {
            return Vec::new();
        }
        let names = ["core_intrusion", "n_perceived", "first_detected"];
        (0..n_groups).flat_map(|g| names.iter().map(move |n| format!("{n}_{g}"))).collect()
    }

    /// The extra CSV fields (each preceded by a comma; `first_detected` empty until detected).
    fn csv(&self) -> String {
        let mut s = String::new();
        for g in 0..self.n_groups as usize {
            let first = self.first_detected[g].map_or(String::new(), |t| t.to_string());
            s.push_str(&format!(",{},{},{first}", self.core[g], self.perceived[g]));
        }
        s
    }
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
    pub fn encode(&self, w: &mut crate::codec::Writer) {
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

    /// The first float column that is not finite (a forged or damaged
    /// checkpoint's row), by its name in `metrics.csv`.
    pub fn first_non_finite(&self) -> Option<&'static str> {
        let cols = [
            ("lqi", self.lqi),
            ("lqi_strict", self.lqi_strict),
            ("psi", self.psi),
            ("psi_radial", self.psi_radial),
            ("psi_angular", self.psi_angular),
            ("rho_perception", self.rho_perception),
            ("kappa", self.kappa),
            ("i_threat", self.i_threat),
            ("sigma_repel", self.sigma_repel),
            ("beta_barrier", self.beta_barrier),
            ("sigma_strength", self.sigma_strength),
            ("dsr", self.dsr),
            ("caip", self.caip),
            ("drur", self.drur),
            ("tdt", self.tdt),
        ];
        cols.iter().find(|(_, x)| !x.is_finite()).map(|(c, _)| *c)
    }

    /// Reads what [`StepMetrics::encode`] wrote.
    pub fn decode(r: &mut crate::codec::Reader<'_>) -> Result<Self, crate::codec::Truncated> {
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
            groups: GroupMetrics::default(),
            n_fronts: None,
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
        ) + &self.groups.csv()
            + &self.n_fronts.map_or(String::new(), |n| format!(",{n}"))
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
    /// Sum of the threat agents' positions (`z` 0 in 2-D).
    pub threat_sum_pos: [f64; 3],
    /// Sum of the threat agents' velocities (`z` 0 in 2-D).
    pub threat_sum_vel: [f64; 3],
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
