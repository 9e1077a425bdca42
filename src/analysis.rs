//! The threat-analysis stage (MODEL.md 3.2, 3.3): from the fixed-size
//! reductions of the sensing passes to the adaptive parameters and the barrier
//! decision. One function shared by every backend; it runs on the CPU.

use glam::Vec2;

use crate::cpu::reduce_threats::{SpreadSums, ThreatSums};
use crate::model::radial_unit;
use crate::params::ResponseParams;

/// Result of the threat analysis of one step.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct ThreatAnalysis {
    /// `N_p`: threats perceived by at least one alerted defense agent.
    pub n_p: u32,
    /// `p_c`: mean position of the perceived threats (zero when `N_p = 0`).
    pub p_c: Vec2,
    /// `mu_d`: mean distance of perceived threats to `p_c`.
    pub mu_d: f32,
    /// `sigma_d`: standard deviation of those distances.
    pub sigma_d: f32,
    /// `kappa_p`: concentration of the perceived threat.
    pub kappa: f32,
    /// `I_threat`: threat intensity in [0, 1].
    pub i_threat: f32,
    /// `sigma_repel` (adaptive).
    pub sigma_repel: f32,
    /// `beta_barrier` (adaptive): fraction of alerted outer agents deployed.
    pub beta_barrier: f32,
    /// `sigma_strength` (adaptive).
    pub sigma_strength: f32,
    /// `rho_perception`: alerted defense agents / N_defense.
    pub rho_perception: f32,
    /// Whether the barrier is formed this step (`rho_perception > theta_barrier` and `N_p > 0`).
    pub barrier_active: bool,
    /// `d_threat`: unit vector from `q_d` toward `p_c` (zero when they coincide).
    pub d_threat: Vec2,
    /// Number of barrier units to select: `ceil(beta_barrier * alerted outer agents)`, 0 when inactive.
    pub n_barrier: u32,
    /// Perceived threats of each threat group (an observation for the
    /// metrics; the analysis itself uses the total `n_p`).
    pub group_perceived: [u32; crate::params::MAX_THREAT_GROUPS],
}

/// Centre of the perceived threats, `None` when there are none.
pub fn centroid(s: &ThreatSums) -> Option<Vec2> {
    (s.n_perceived > 0).then(|| s.sum_pos / s.n_perceived as f32)
}

/// The threat analysis: `kappa_p`, `I_threat`, the three adaptive parameters,
/// and the barrier decision.
pub fn analyse_threats(
    s: &ThreatSums,
    spread: &SpreadSums,
    n_defense: usize,
    q_d: Vec2,
    r: &ResponseParams,
) -> ThreatAnalysis {
    let n_p = s.n_perceived;
    let rho_perception = if n_defense > 0 { s.n_alerted as f32 / n_defense as f32 } else { 0.0 };
    let (p_c, mu_d, sigma_d, kappa) = match centroid(s) {
        None => (Vec2::ZERO, 0.0, 0.0, 0.0),
        Some(p_c) => {
            let n = n_p as f64;
            let mu = spread.sum_dist as f64 / n;
            let var = (spread.sum_dist2 as f64 / n - mu * mu).max(0.0);
            let sigma = var.sqrt();
            let cv = if mu > 0.0 { sigma / mu } else { 0.0 };
            let kappa = (1.0 / (1.0 + cv)) * (n / r.n_sat as f64).min(1.0);
            (p_c, mu as f32, sigma as f32, kappa as f32)
        }
    };
    let i_threat = (n_p as f32 / r.n_i).min(1.0) * (r.w_base + r.w_kappa * kappa);
    let sigma_repel = r.sigma_repel_base + r.k_repel * i_threat;
    let beta_barrier = r.beta_barrier_base + r.k_barrier * i_threat;
    let sigma_strength = r.sigma_strength_base + r.k_strength * i_threat;
    let barrier_active = rho_perception > r.theta_barrier && n_p > 0;
    let d_threat = if n_p > 0 { radial_unit(p_c, q_d) } else { Vec2::ZERO };
    let n_barrier = if barrier_active {
        // The relative slack of 1e-6 absorbs the f32 representation error of
        // beta (0.2f32 * 10 is 2.00000003, whose ceil would be 3).
        ((beta_barrier as f64) * s.n_alerted_outer as f64 * (1.0 - 1e-6)).ceil() as u32
    } else {
        0
    };
    ThreatAnalysis {
        n_p,
        p_c,
        mu_d,
        sigma_d,
        kappa,
        i_threat,
        sigma_repel,
        beta_barrier,
        sigma_strength,
        rho_perception,
        barrier_active,
        d_threat,
        n_barrier: n_barrier.min(s.n_alerted_outer),
        group_perceived: s.group_perceived,
    }
}
