//! The threat-analysis stage (MODEL.md 3.2, 3.3): from the fixed-size
//! reductions of the sensing passes to the adaptive parameters and the barrier
//! decision. One function shared by every backend; it runs on the CPU.

use glam::Vec2;

use crate::cpu::reduce_threats::cluster::{cluster_centre, ClusterSums, MAX_CLUSTERS};
use crate::cpu::reduce_threats::{SpreadSums, ThreatSums};
use crate::model::radial_unit;
use crate::params::{Analysis, ResponseParams};
use crate::space::Vector;

/// One front of the threat analysis: the barrier arc it gets. The single
/// analysis has one (all perceived threats); the clustered one one per cluster.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Front<V: Vector = Vec2> {
    /// Perceived threats of the front.
    pub n_p: u32,
    /// Their centre.
    pub p_c: V,
    /// Their concentration `kappa`.
    pub kappa: f32,
    /// The front's intensity `I`.
    pub i_threat: f32,
    /// Unit direction from `q_d` toward the centre.
    pub d_threat: V,
    /// `sigma_repel` of its barrier units.
    pub sigma_repel: f32,
    /// `sigma_strength` of its barrier units.
    pub sigma_strength: f32,
    /// Barrier units it gets (its share of `n_barrier`).
    pub n_barrier: u32,
}

/// Result of the threat analysis of one step.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct ThreatAnalysis<V: Vector = Vec2> {
    /// `N_p`: threats perceived by at least one alerted defense agent.
    pub n_p: u32,
    /// `p_c`: mean position of the perceived threats (zero when `N_p = 0`).
    pub p_c: V,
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
    pub d_threat: V,
    /// Number of barrier units to select: `ceil(beta_barrier * alerted outer agents)`, 0 when inactive.
    pub n_barrier: u32,
    /// Alerted outer agents (the barrier's candidates).
    pub n_alerted_outer: u32,
    /// Perceived threats of each threat group (an observation for the
    /// metrics; the analysis itself uses the total `n_p`).
    pub group_perceived: [u32; crate::params::MAX_THREAT_GROUPS],
    /// Fronts (barrier arcs): 1 in the single analysis (0 with no perceived
    /// threat), the clusters in the clustered one.
    pub n_fronts: u32,
    /// The fronts; the barrier units of front `k` have `barrier = k + 1`.
    pub fronts: [Front<V>; MAX_CLUSTERS],
}

/// Centre of the perceived threats, `None` when there are none.
pub fn centroid<V: Vector>(s: &ThreatSums<V>) -> Option<V> {
    (s.n_perceived > 0).then(|| s.sum_pos / s.n_perceived as f32)
}

/// `(mu_d, sigma_d, kappa)` of `n` threats whose distances to their centre sum
/// to `sum_dist` (squares: `sum_dist2`), MODEL.md 3.2.
fn concentration(n: u32, sum_dist: f32, sum_dist2: f32, n_sat: f32) -> (f32, f32, f32) {
    let n = n as f64;
    let mu = sum_dist as f64 / n;
    let var = (sum_dist2 as f64 / n - mu * mu).max(0.0);
    let sigma = var.sqrt();
    let cv = if mu > 0.0 { sigma / mu } else { 0.0 };
    let kappa = (1.0 / (1.0 + cv)) * (n / n_sat as f64).min(1.0);
    (mu as f32, sigma as f32, kappa as f32)
}

/// `I = min(1, n / N_I) (w_base + w_kappa kappa)`.
fn intensity(n: u32, kappa: f32, r: &ResponseParams) -> f32 {
    (n as f32 / r.n_i).min(1.0) * (r.w_base + r.w_kappa * kappa)
}

/// The threat analysis of the scenario's `response.analysis`: the paper's
/// ([`analyse_threats`]), split into the clusters' fronts when clustered
/// ([`split_fronts`]).
pub fn analyse<V: Vector>(
    s: &ThreatSums<V>,
    spread: &SpreadSums,
    clusters: &ClusterSums<V>,
    n_defense: usize,
    q_d: V,
    r: &ResponseParams,
) -> ThreatAnalysis<V> {
    let mut an = analyse_threats(s, spread, n_defense, q_d, r);
    if r.analysis == Analysis::Clustered {
        split_fronts(&mut an, clusters, q_d, r);
    }
    an
}

/// The clustered analysis (docs/model.md, "Clustered threat analysis"), from
/// the paper's analysis `an` of all perceived threats. With one cluster it
/// changes nothing. With several, each cluster `k` is a front with its own
/// centre, `kappa_k`, `I_k` (the formulas of MODEL.md 3.2 over its threats),
/// direction, `sigma_repel` and `sigma_strength`; the pooled intensity is
/// `min(1, N_p / N_I) (w_base + w_kappa kappa_bar)` with `kappa_bar` the
/// fronts' concentrations weighted by their threats (a split attack is as
/// concentrated as its fronts, not as its pooled centroid), which sets
/// `beta_barrier` and so `n_barrier`; the units are shared among the fronts in
/// proportion to `I_k` (largest remainders, ties to the lower front).
pub fn split_fronts<V: Vector>(an: &mut ThreatAnalysis<V>, c: &ClusterSums<V>, q_d: V, r: &ResponseParams) {
    let n = c.clusters.n as usize;
    if n < 2 {
        return;
    }
    let mut kappa_bar = 0.0f64;
    for k in 0..n {
        let n_k = c.clusters.count[k];
        let p_k = cluster_centre(c, k);
        let (_, _, kappa) = concentration(n_k, c.spread[k].x, c.spread[k].y, r.n_sat);
        let i = intensity(n_k, kappa, r);
        an.fronts[k] = Front {
            n_p: n_k,
            p_c: p_k,
            kappa,
            i_threat: i,
            d_threat: radial_unit(p_k, q_d),
            sigma_repel: r.sigma_repel_base + r.k_repel * i,
            sigma_strength: r.sigma_strength_base + r.k_strength * i,
            n_barrier: 0,
        };
        kappa_bar += n_k as f64 * kappa as f64;
    }
    an.n_fronts = n as u32;
    an.i_threat = intensity(an.n_p, (kappa_bar / an.n_p as f64) as f32, r);
    an.sigma_repel = r.sigma_repel_base + r.k_repel * an.i_threat;
    an.beta_barrier = r.beta_barrier_base + r.k_barrier * an.i_threat;
    an.sigma_strength = r.sigma_strength_base + r.k_strength * an.i_threat;
    if an.barrier_active {
        an.n_barrier = barrier_units(an.beta_barrier, an.n_alerted_outer);
    }
    let weights: Vec<f64> = an.fronts[..n].iter().map(|f| f.i_threat as f64).collect();
    let shares = apportion(an.n_barrier, &weights, &c.clusters.count[..n]);
    for (f, share) in an.fronts.iter_mut().zip(shares) {
        f.n_barrier = share;
    }
}

/// `ceil(beta * candidates)`, at most the candidates.
fn barrier_units(beta: f32, candidates: u32) -> u32 {
    // The relative slack of 1e-6 absorbs the f32 representation error of
    // beta (0.2f32 * 10 is 2.00000003, whose ceil would be 3).
    (((beta as f64) * candidates as f64 * (1.0 - 1e-6)).ceil() as u32).min(candidates)
}

/// `n` units shared in proportion to `weights` by largest remainders (ties to
/// the lower index); all-zero weights share in proportion to `counts`.
pub fn apportion(n: u32, weights: &[f64], counts: &[u32]) -> Vec<u32> {
    let total: f64 = weights.iter().sum();
    let w: Vec<f64> = if total > 0.0 { weights.to_vec() } else { counts.iter().map(|&c| c as f64).collect() };
    let total: f64 = w.iter().sum();
    if total <= 0.0 {
        return vec![0; w.len()];
    }
    let quota: Vec<f64> = w.iter().map(|x| n as f64 * x / total).collect();
    let mut share: Vec<u32> = quota.iter().map(|q| q.floor() as u32).collect();
    let mut left = n.saturating_sub(share.iter().sum());
    while left > 0 {
        // The largest remainder among those not yet rounded up (ties: the lower index).
        let mut best: Option<usize> = None;
        for k in 0..w.len() {
            let rem = quota[k] - share[k] as f64;
            if rem > 0.0 && best.is_none_or(|b| rem > quota[b] - share[b] as f64) {
                best = Some(k);
            }
        }
        let Some(b) = best else { break };
        share[b] += 1;
        left -= 1;
    }
    share
}

/// The paper's threat analysis (MODEL.md 3.2-3.3, `response.analysis =
/// "single"`): `kappa_p`, `I_threat`, the three adaptive parameters, and the
/// barrier decision; one front.
pub fn analyse_threats<V: Vector>(
    s: &ThreatSums<V>,
    spread: &SpreadSums,
    n_defense: usize,
    q_d: V,
    r: &ResponseParams,
) -> ThreatAnalysis<V> {
    let n_p = s.n_perceived;
    let rho_perception = if n_defense > 0 { s.n_alerted as f32 / n_defense as f32 } else { 0.0 };
    let (p_c, mu_d, sigma_d, kappa) = match centroid(s) {
        None => (V::ZERO, 0.0, 0.0, 0.0),
        Some(p_c) => {
            let (mu, sigma, kappa) = concentration(n_p, spread.sum_dist, spread.sum_dist2, r.n_sat);
            (p_c, mu, sigma, kappa)
        }
    };
    let i_threat = intensity(n_p, kappa, r);
    let sigma_repel = r.sigma_repel_base + r.k_repel * i_threat;
    let beta_barrier = r.beta_barrier_base + r.k_barrier * i_threat;
    let sigma_strength = r.sigma_strength_base + r.k_strength * i_threat;
    let barrier_active = rho_perception > r.theta_barrier && n_p > 0;
    let d_threat = if n_p > 0 { radial_unit(p_c, q_d) } else { V::ZERO };
    let n_barrier = if barrier_active { barrier_units(beta_barrier, s.n_alerted_outer) } else { 0 };
    let mut fronts = [Front::default(); MAX_CLUSTERS];
    fronts[0] = Front { n_p, p_c, kappa, i_threat, d_threat, sigma_repel, sigma_strength, n_barrier };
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
        n_barrier,
        n_alerted_outer: s.n_alerted_outer,
        group_perceived: s.group_perceived,
        n_fronts: (n_p > 0) as u32,
        fronts,
    }
}
