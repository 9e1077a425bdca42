//! Typed model parameters: every parameter of MODEL.md section 5 with the
//! paper's value as its default, and every `[choice]` parameter with the
//! default documented on its field.
//!
//! These structs are what a scenario file deserializes into (unknown keys are
//! rejected); [`crate::scenario`] validates their ranges. Units: lengths in the
//! model's length unit, time in the model's time unit (one step is `dt`),
//! forces per unit mass where masses are 1.

use serde::{Deserialize, Serialize};

pub mod render;
pub use render::RenderParams;

/// Number of defense classes (inner, middle, outer).
pub const NUM_CLASSES: usize = 3;
/// Class index of the inner ring (largest agents).
pub const INNER: usize = 0;
/// Class index of the middle ring.
pub const MIDDLE: usize = 1;
/// Class index of the outer ring (smallest agents, the barrier units).
pub const OUTER: usize = 2;
/// Class value stored for threat agents (they have no defense class).
pub const THREAT_CLASS: u32 = NUM_CLASSES as u32;
/// Most threat groups a scenario may hold (`[[threats]]`); threat agents of
/// group `g` store class `THREAT_CLASS + g`. Shared with WGSL.
pub const MAX_THREAT_GROUPS: usize = 4;

/// Per-class array: index with [`INNER`], [`MIDDLE`], [`OUTER`].
pub type PerClass<T> = [T; NUM_CLASSES];

/// Which defense law drives the defense group.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "snake_case")]
pub enum DefenseModel {
    /// The paper's model: skin effect, threat analysis, symmetry-breaking barrier.
    #[default]
    Adaptive,
    /// The traditional aggregation defense of simulation 2 (Table 2): the
    /// classic Olfati-Saber law only, no skin force, no alerts, no barrier.
    Traditional,
}

/// How TDT is read (the paper defines it as an average interval between
/// forced path changes but computes a count of turns above pi/6).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "snake_case")]
pub enum TdtReading {
    /// Steps so far at which the threat group's mean heading turned by more than the threshold.
    #[default]
    GroupCount,
    /// Mean over threat agents of each agent's own count of steps at which its heading turned by more than the threshold.
    AgentMeanCount,
    /// Mean interval (steps) between successive turns of the group's mean heading (0 until the second turn).
    GroupInterval,
}

/// Form of the exponential in the repulsive branch of `phi_skin` (MODEL.md 2.1 \[choice\]).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "snake_case")]
pub enum SkinExponent {
    /// `-a exp(lambda (d - z) / d) (d - z)`: follows the paper's prose (default).
    #[default]
    Normalised,
    /// `-a exp(-lambda z / d) (d - z)`: the literal reading of the extracted tokens.
    Literal,
}

/// Which safety radius a pair of defense agents uses (MODEL.md 2.1 \[choice\]).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "snake_case")]
pub enum PairRadius {
    /// Each agent uses its own class's `d_k`, `r_k` (the "exclusive safety radius", default).
    #[default]
    Own,
    /// Both agents use `d_kl = (d_k + d_l) / 2` and `r_kl = perception_factor * d_kl`,
    /// so the pair force is reciprocal.
    Symmetric,
}

/// Velocity-alignment weights `a_ij` of `F_alpha` (MODEL.md 2.1 \[choice\]).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "snake_case")]
pub enum Alignment {
    /// `a_ij = 1` for every neighbour (default).
    #[default]
    Uniform,
    /// `a_ij = rho_h(z / r_k)` with the bump function of Olfati-Saber (2006), `h = defense.bump_h`.
    Bump,
}

/// Distance fed to Olfati-Saber's `phi_alpha` (MODEL.md 4).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "snake_case")]
pub enum OsDistance {
    /// The sigma-norm, as in Olfati-Saber (2006), Algorithm 2 (default).
    #[default]
    Sigma,
    /// The Euclidean distance, as in the seed paper's restatement.
    Euclidean,
}

/// Navigation (gamma-agent) term of the Olfati-Saber law (MODEL.md 4).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "snake_case")]
pub enum Navigation {
    /// `-c1 (q_i - q_r) - c2 (p_i - p_r)` (Algorithm 2, default).
    #[default]
    Linear,
    /// `-c1 sigma_1(q_i - q_r) - c2 (p_i - p_r)` (Algorithm 3, bounded attraction).
    Bounded,
}

/// The defense group: composition, pair potential `phi_skin`, `F_alpha`, `F_gamma`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct DefenseParams {
    /// Agents per class [inner, middle, outer]. Paper: [12, 52, 62].
    pub counts: PerClass<u32>,
    /// Safety radius `d_k` per class (length). Paper: [11, 7, 4].
    pub safety_radius: PerClass<f32>,
    /// `r_k = perception_factor * d_k` (perception and communication radius). Paper: 1.2.
    pub perception_factor: f32,
    /// Mass per class. \[choice\] 1.
    pub mass: PerClass<f32>,
    /// Speed limit (length / time); 0 disables it. \[choice\] 10.
    pub v_max: f32,
    /// Repulsion coefficient `a` of `phi_skin`. Paper: 4.
    pub a: f32,
    /// Attraction coefficient `b` of `phi_skin`. Paper: 10.
    pub b: f32,
    /// Skin factor `lambda_skin` of the repulsive branch. Paper: 1.2.
    pub lambda_skin: f32,
    /// Form of the repulsive exponential. \[choice\] `normalised`.
    pub exponent: SkinExponent,
    /// Which safety radius a pair uses. \[choice\] `own`.
    pub pair_radius: PairRadius,
    /// Soft-core parameter `eps` in `1 / sqrt(1 + eps z^2)`, in (0, 1). \[choice\] 0.1.
    pub eps: f32,
    /// Position coupling `c1a[k][l]` (row: class of agent i). \[choice\] see MODEL.md.
    pub c1a: PerClass<PerClass<f32>>,
    /// Velocity coupling `c2a[k][l]`. \[choice\] 0.1 same class, 0.05 across.
    pub c2a: PerClass<PerClass<f32>>,
    /// Velocity-alignment weights. \[choice\] `uniform` (`a_ij = 1`).
    pub alignment: Alignment,
    /// Bump-function parameter `h` when `alignment = "bump"`, in [0, 1). \[choice\] 0.2.
    pub bump_h: f32,
    /// Weight `alpha_gamma` of the virtual-leader term. \[choice\] 1.
    pub alpha_gamma: f32,
    /// Leader position gain `c1g(k)`. \[choice\] 0.02.
    pub c1g: PerClass<f32>,
    /// Leader velocity gain `c2g(k)`. \[choice\] 0.3.
    pub c2g: PerClass<f32>,
    /// Virtual leader position `q_d` (the symmetry centre). \[choice\] (0, 0).
    pub leader_position: [f32; 2],
    /// Virtual leader velocity `p_d`. \[choice\] (0, 0): the leader is fixed.
    pub leader_velocity: [f32; 2],
}

impl Default for DefenseParams {
    fn default() -> Self {
        Self {
            counts: [12, 52, 62],
            safety_radius: [11.0, 7.0, 4.0],
            perception_factor: 1.2,
            mass: [1.0; 3],
            v_max: 10.0,
            a: 4.0,
            b: 10.0,
            lambda_skin: 1.2,
            exponent: SkinExponent::Normalised,
            pair_radius: PairRadius::Own,
            eps: 0.1,
            c1a: [[0.15, 0.3, 0.3], [0.3, 0.1, 0.05], [0.3, 0.05, 1.5]],
            c2a: [[0.1, 0.05, 0.05], [0.05, 0.1, 0.05], [0.05, 0.05, 0.1]],
            alignment: Alignment::Uniform,
            bump_h: 0.2,
            alpha_gamma: 1.0,
            c1g: [0.02; 3],
            c2g: [0.3; 3],
            leader_position: [0.0, 0.0],
            leader_velocity: [0.0, 0.0],
        }
    }
}

impl DefenseParams {
    /// Total number of defense agents.
    pub fn total(&self) -> usize {
        self.counts.iter().map(|&c| c as usize).sum()
    }
    /// Perception / communication radius `r_k` of class `k`.
    pub fn perception_radius(&self, k: usize) -> f32 {
        self.perception_factor * self.safety_radius[k]
    }
}

/// The skin-effect radial force and adaptive damping (MODEL.md 2.3).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct SkinParams {
    /// `I_skin`: whether the skin force and damping act. Paper: on.
    pub enabled: bool,
    /// Skin force scale `F_scale`. Paper: 12.
    pub f_scale: f32,
    /// Layer width `w_skin` (length). Paper: 6.
    pub w_skin: f32,
    /// In-band fine-tuning coefficient `a_fine`. Paper: 0.8.
    pub a_fine: f32,
    /// Target ring radius per class (length). Paper: about [12, 25, 35].
    pub r_target: PerClass<f32>,
    /// Base damping `xi_base`. \[choice\] 0.15.
    pub xi_base: f32,
    /// Adaptive damping gain `k_damp`. \[choice\] 0.65.
    pub k_damp: f32,
}

impl Default for SkinParams {
    fn default() -> Self {
        Self {
            enabled: true,
            f_scale: 12.0,
            w_skin: 6.0,
            a_fine: 0.8,
            r_target: [12.0, 25.0, 35.0],
            xi_base: 0.15,
            k_damp: 0.65,
        }
    }
}

/// Threat response: detection, alert propagation, threat analysis, barrier
/// selection and barrier forces, contact between groups (MODEL.md 3).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct ResponseParams {
    /// Threat detection radius `rho_threat(k)` (length). Paper: [14.3, 84, 90].
    pub rho_threat: PerClass<f32>,
    /// Saturation count `N_sat` of `kappa_p`. \[choice\] 50.
    pub n_sat: f32,
    /// Saturation count `N_I` of `I_threat`. \[choice\] 100.
    pub n_i: f32,
    /// `w_base` of `I_threat`. Paper: 0.3.
    pub w_base: f32,
    /// `w_kappa` of `I_threat`. Paper: 0.7.
    pub w_kappa: f32,
    /// `sigma_repel_base`. Paper: 1.
    pub sigma_repel_base: f32,
    /// `k_repel`. Paper: 1.5.
    pub k_repel: f32,
    /// `beta_barrier_base`. Paper: 0.2.
    pub beta_barrier_base: f32,
    /// `k_barrier`. Paper: 0.6.
    pub k_barrier: f32,
    /// `sigma_strength_base`. Paper: 1.
    pub sigma_strength_base: f32,
    /// `k_strength`. Paper: 0.4.
    pub k_strength: f32,
    /// Barrier activation threshold `theta_barrier` on `rho_perception`. Paper: 0.2.
    pub theta_barrier: f32,
    /// Tangential force scale `F_tan`. \[choice\] 12.
    pub f_tan: f32,
    /// Repulsion scale `F_base`. \[choice\] 150.
    pub f_base: f32,
    /// Repulsion clamp `F_max`. \[choice\] 25.
    pub f_max: f32,
    /// Repulsion decay length `rho_repel` (length). \[choice\] 10.
    pub rho_repel: f32,
    /// Barrier repulsion cut-off (length): beyond it a barrier unit ignores threats.
    /// \[choice\] 50 = 5 rho_repel, where `F_base exp(-10)` is below 0.01 (per unit sigma_repel).
    pub repel_cutoff: f32,
    /// Contact repulsion gain `k_contact` between groups; 0 turns contact off. \[choice\] 3.
    pub k_contact: f32,
    /// The threat analysis: `single` (the paper's) or `clustered`. \[extension\] single.
    pub analysis: Analysis,
    /// Clustered analysis: the fewest consecutive empty azimuth bins (of 10 degrees)
    /// that separate two clusters. \[choice\] 2.
    pub cluster_gap: u32,
    /// Clustered analysis: the most clusters; beyond it the clusters across the
    /// smallest gaps merge. \[choice\] 4.
    pub max_clusters: u32,
}

impl Default for ResponseParams {
    fn default() -> Self {
        Self {
            rho_threat: [14.3, 84.0, 90.0],
            n_sat: 50.0,
            n_i: 100.0,
            w_base: 0.3,
            w_kappa: 0.7,
            sigma_repel_base: 1.0,
            k_repel: 1.5,
            beta_barrier_base: 0.2,
            k_barrier: 0.6,
            sigma_strength_base: 1.0,
            k_strength: 0.4,
            theta_barrier: 0.2,
            f_tan: 12.0,
            f_base: 150.0,
            f_max: 25.0,
            rho_repel: 10.0,
            repel_cutoff: 50.0,
            k_contact: 3.0,
            analysis: Analysis::Single,
            cluster_gap: 2,
            max_clusters: MAX_CLUSTERS as u32,
        }
    }
}

/// How the threat analysis reads the perceived threats (issue 13; docs/model.md,
/// "Clustered threat analysis").
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "snake_case")]
pub enum Analysis {
    /// The paper's: one centroid, one direction, one barrier arc (default).
    #[default]
    Single,
    /// The perceived threats grouped by azimuth about the defended point (a
    /// circular histogram cut at its empty gaps): one direction, intensity,
    /// share of the barrier units and arc per cluster.
    Clustered,
}

/// Bins of the clustered analysis' circular histogram of azimuths (10 degrees each).
pub const CLUSTER_BINS: usize = 36;

/// Most clusters the clustered analysis forms (also the barrier selection's lanes).
pub const MAX_CLUSTERS: usize = 4;

/// Parameters of one Olfati-Saber (2006) alpha/gamma-agent law. Note the
/// naming of the 2006 paper: `a` bounds the attraction and `b` the repulsion,
/// `0 < a <= b` (the reverse of the seed paper's Table 1 labels).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct OlfatiSaberParams {
    /// Attraction bound `a` of `phi`.
    pub a: f32,
    /// Repulsion bound `b` of `phi` (`b >= a`).
    pub b: f32,
    /// Sigma-norm parameter `eps`, in (0, 1).
    pub eps: f32,
    /// Bump-function parameter `h`, in [0, 1).
    pub h: f32,
    /// Leader position gain `c1`.
    pub c1: f32,
    /// Leader velocity gain `c2`.
    pub c2: f32,
    /// Distance fed to `phi_alpha`.
    pub distance: OsDistance,
    /// Navigation term form.
    pub navigation: Navigation,
}

impl Default for OlfatiSaberParams {
    fn default() -> Self {
        Self {
            a: 5.0,
            b: 5.0,
            eps: 0.1,
            h: 0.2,
            c1: 0.05,
            c2: 0.2,
            distance: OsDistance::Sigma,
            navigation: Navigation::Linear,
        }
    }
}

/// The threat swarm: Olfati-Saber agents following a leader along waypoints (MODEL.md 4).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct ThreatParams {
    /// Number of threat agents. Paper: 126.
    pub count: u32,
    /// Mass of a threat agent `m_threat`. \[choice\] 1.
    pub mass: f32,
    /// Speed limit (length / time); 0 disables it. \[choice\] 20.
    pub v_max: f32,
    /// Desired distance `d` (Euclidean; `d_alpha` is its sigma-norm). \[choice\] 6.
    pub d: f32,
    /// Interaction range `r` (Euclidean; `r_alpha` is its sigma-norm). \[choice\] 7.2.
    pub r: f32,
    /// The Olfati-Saber law. \[choice\] a = b = 5, eps = 0.1, h = 0.2, c1 = 0.05, c2 = 0.2.
    pub law: OlfatiSaberParams,
    /// Leader path: the leader starts at the first waypoint and moves along
    /// the polyline, stopping at the last. \[choice\] (295, 0) -> (0, 0).
    pub waypoints: Vec<[f32; 2]>,
    /// Leader speed (length / time). \[choice\] 13 (1.3 per step at dt = 0.1).
    pub leader_speed: f32,
    /// Step at which the leader starts moving (it holds at its first waypoint
    /// until then). \[choice\] 0.
    pub start_step: u32,
    /// How far (length) behind the leader's start the swarm's placement disk is
    /// centred, against the first leg of its path (toward `q_d` when the path has
    /// one waypoint): 0 centres it on the first waypoint. `scale.threat_path =
    /// "keep_gap"` sets it, so that the swarm's front starts as far ahead of its
    /// leader as at the file's own size. \[choice\] 0.
    pub swarm_behind: f32,
}

impl Default for ThreatParams {
    fn default() -> Self {
        Self {
            count: 126,
            mass: 1.0,
            v_max: 20.0,
            d: 6.0,
            r: 7.2,
            law: OlfatiSaberParams::default(),
            waypoints: vec![[295.0, 0.0], [0.0, 0.0]],
            leader_speed: 13.0,
            start_step: 0,
            swarm_behind: 0.0,
        }
    }
}

/// The traditional aggregation defense (MODEL.md 4, Table 2): each defense
/// agent runs the Olfati-Saber law with `d_alpha = |d_k|_sigma`,
/// `r_alpha = |perception_factor d_k|_sigma`, and a gamma term toward `q_d`.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct TraditionalParams {
    /// The law. Paper: a = 4, b = 10 (Olfati-Saber naming); \[choice\] eps = 0.1,
    /// h = 0.2, c1 = 0.05, c2 = 0.3.
    pub law: OlfatiSaberParams,
}

impl Default for TraditionalParams {
    fn default() -> Self {
        Self { law: OlfatiSaberParams { a: 4.0, b: 10.0, c1: 0.05, c2: 0.3, ..OlfatiSaberParams::default() } }
    }
}

/// Initial placement (MODEL.md 5 \[choice\]).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct PlacementParams {
    /// Defense agents uniform in a disk of this radius about `q_d`. \[choice\] 45.
    pub defense_radius: f32,
    /// Threat agents uniform in a disk of this radius about the first waypoint. \[choice\] 30.
    pub threat_radius: f32,
}

impl Default for PlacementParams {
    fn default() -> Self {
        Self { defense_radius: 45.0, threat_radius: 30.0 }
    }
}

/// Metric definitions (MODEL.md 6 \[choice\]s).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct MetricParams {
    /// Core radius about `q_d` for DSR / CAIP. \[choice\] r_target(inner) + w_skin / 2 = 15.
    pub core_radius: f32,
    /// `k_sym` of Psi_radial. \[choice\] 5.
    pub k_sym: f32,
    /// `w_radial` of Psi (w_radial + w_angular = 1). \[choice\] 0.5.
    pub w_radial: f32,
    /// `w_angular` of Psi. \[choice\] 0.5.
    pub w_angular: f32,
    /// DRUR half-angle about the threat direction (degrees). Paper: 45.
    pub drur_half_angle_deg: f32,
    /// TDT heading-change threshold (degrees). Paper: 30 (pi / 6).
    pub tdt_threshold_deg: f32,
    /// How TDT is read: `group_count` (the paper's computation), `agent_mean_count` or `group_interval`.
    pub tdt_reading: TdtReading,
    /// LQI convergence threshold of CT. Paper: 0.9.
    pub ct_threshold: f32,
}

impl Default for MetricParams {
    fn default() -> Self {
        Self {
            core_radius: 15.0,
            k_sym: 5.0,
            w_radial: 0.5,
            w_angular: 0.5,
            drur_half_angle_deg: 45.0,
            tdt_threshold_deg: 30.0,
            tdt_reading: TdtReading::GroupCount,
            ct_threshold: 0.9,
        }
    }
}

/// Neighbour grid and output options.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct GridParams {
    /// Cell edge (length); 0 picks the largest short-range interaction radius
    /// (max of the defense perception radii and the threat range). \[choice\] 0.
    /// Validation keeps every neighbour query within 32 cells of this edge
    /// (see [`crate::scenario::input::MAX_QUERY_CELLS`]).
    pub cell_size: f32,
    /// Renumber the agents in cell order at step 0 and every this many steps (0: never), so
    /// that neighbours are near each other in memory. Results stay deterministic;
    /// ties broken "by lower id" then use the current numbering. \[choice\] 0.
    pub reorder_every: u32,
}

impl Default for GridParams {
    fn default() -> Self {
        Self { cell_size: 0.0, reorder_every: 0 }
    }
}
