//! Typed model parameters: every parameter of MODEL.md section 5 with the
//! paper's value as its default, and every `[choice]` parameter with the
//! default documented on its field.
//!
//! These structs are what a scenario file deserializes into (unknown keys are
//! rejected). Each parameter is declared once, on one line of a
//! [`param_table!`] (src/params/decl.rs): its default, allowed range, unit,
//! source and meaning; [`crate::scenario`] runs the generated range checks and
//! the checks across fields. Units: lengths in the model's length unit, time in
//! the model's time unit (one step is `dt`), forces per unit mass where masses are 1.

use serde::{Deserialize, Serialize};

pub mod decl;
pub mod network;
pub mod obstacle;
mod point;
pub mod render;
pub mod sensing;
use decl::param_table;
pub use network::NetworkParams;
pub use obstacle::{BetaParams, ObstacleParams, Shape};
pub use point::Point;
pub use render::RenderParams;
pub(crate) use sensing::sensing_kernel;
pub use sensing::{Detection, Fusion, SensingParams};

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

/// Bins of the clustered analysis' circular histogram of azimuths (10 degrees each).
pub const CLUSTER_BINS: usize = 36;

/// Most clusters the clustered analysis forms (also the barrier selection's lanes).
pub const MAX_CLUSTERS: usize = 4;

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

// Each line below is one parameter: `name: type = default, range, "unit",
// source, "meaning"` (src/params/decl.rs). The README's parameter tables are
// generated from these lines (tests/docs.rs keeps them equal). A line ending
// `=> kernel` (or `=> kernel as NAME`) is also a field of `GpuParams` that the
// kernels read as it is (`P.NAME` in WGSL, `p.NAME` on the CPU): the table's
// `kernel(...)` macro lists them for src/kernel/params.rs.

param_table! {
    /// The defense group: composition, pair potential `phi_skin`, `F_alpha`, `F_gamma`.
    #[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
    #[serde(default, deny_unknown_fields)]
    pub struct DefenseParams [d] kernel(defense_kernel) {
        counts: PerClass<u32> = [12, 52, 62], int(0, 5e7), "", paper, "Agents per class [inner, middle, outer]; at least one in all";
        safety_radius: PerClass<f32> = [11.0, 7.0, 4.0], real(> 0.0, < 1e6), "length", paper, "Safety radius `d_k` per class";
        perception_factor: f32 = 1.2, real(> 1.0, <= 10.0), "", paper, "`r_k = perception_factor * d_k`, the perception and communication radius";
        mass: PerClass<f32> = [1.0; 3], real(> 0.0, < 1e6), "", choice, "Mass per class";
        v_max: f32 = 10.0, real(>= 0.0, < 1e6), "length / time", choice, "Speed limit; 0 disables it" => kernel as v_max_defense;
        a: f32 = 4.0, real(>= 0.0, < 1e6), "", paper, "Repulsion coefficient `a` of `phi_skin`" => kernel;
        b: f32 = 10.0, real(>= 0.0, < 1e6), "", paper, "Attraction coefficient `b` of `phi_skin`" => kernel;
        lambda_skin: f32 = 1.2, real(>= 0.0, <= 50.0), "", paper, "Skin factor `lambda_skin` of the repulsive branch" => kernel as lambda;
        exponent: SkinExponent = SkinExponent::Normalised, any, "", option, "Form of the repulsive exponential: `\"normalised\"` or `\"literal\"`";
        pair_radius: PairRadius = PairRadius::Own, any, "", option, "Safety radius a pair uses: `\"own\"` (each agent its class's `d_k`) or `\"symmetric\"` (`d_kl`)";
        eps: f32 = 0.1, real(> 0.0, < 1.0), "", choice, "Soft-core parameter `eps` in `1 / sqrt(1 + eps z^2)`" => kernel;
        c1a: PerClass<PerClass<f32>> = [[0.15, 0.3, 0.3], [0.3, 0.1, 0.05], [0.3, 0.05, 1.5]], real(>= 0.0, <= 1e3), "", choice, "Position coupling `c1a[k][l]` (row: class of agent i)";
        c2a: PerClass<PerClass<f32>> = [[0.1, 0.05, 0.05], [0.05, 0.1, 0.05], [0.05, 0.05, 0.1]], real(>= 0.0, <= 1e3), "", choice, "Velocity coupling `c2a[k][l]` (0.1 same class, 0.05 across)";
        alignment: Alignment = Alignment::Uniform, any, "", option, "Velocity-alignment weights: `\"uniform\"` (`a_ij = 1`) or `\"bump\"` (`rho_h(z / r_k)`)";
        bump_h: f32 = 0.2, real(>= 0.0, < 1.0), "", choice, "Bump-function parameter `h` when `alignment = \"bump\"`" => kernel;
        alpha_gamma: f32 = 1.0, real(>= 0.0, <= 1e3), "", choice, "Weight `alpha_gamma` of the virtual-leader term" => kernel;
        c1g: PerClass<f32> = [0.02; 3], real(>= 0.0, <= 1e3), "", choice, "Leader position gain `c1g(k)` per class";
        c2g: PerClass<f32> = [0.3; 3], real(>= 0.0, <= 1e3), "", choice, "Leader velocity gain `c2g(k)` per class";
        leader_position: Point = Point::xy(0.0, 0.0), real(> -1e7, < 1e7), "length", choice, "Virtual leader position `q_d`, the symmetry centre (`[x, y]`; `[x, y, z]` where `dim = 3`)";
        leader_velocity: Point = Point::xy(0.0, 0.0), real(> -1e6, < 1e6), "length / time", choice, "Virtual leader velocity `p_d`; 0 keeps the leader fixed (`dim` components)";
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

param_table! {
    /// The skin-effect radial force and adaptive damping (MODEL.md 2.3).
    #[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
    #[serde(default, deny_unknown_fields)]
    pub struct SkinParams [s] kernel(skin_kernel) {
        enabled: bool = true, any, "", paper, "`I_skin`: whether the skin force and damping act (on in the paper's model)" => kernel as skin_enabled;
        f_scale: f32 = 12.0, real(>= 0.0, <= 1e4), "", paper, "Skin force scale `F_scale`" => kernel;
        w_skin: f32 = 6.0, real(> 0.0, < 1e6), "length", paper, "Layer width `w_skin`" => kernel;
        a_fine: f32 = 0.8, real(>= 0.0, <= 10.0), "", paper, "In-band fine-tuning coefficient `a_fine`" => kernel;
        r_target: PerClass<f32> = [12.0, 25.0, 35.0], real(>= 0.0, < 1e7), "length", paper, "Target ring radius per class; the paper gives about these values";
        xi_base: f32 = 0.15, real(>= 0.0, <= 10.0), "", choice, "Base damping `xi_base`" => kernel;
        k_damp: f32 = 0.65, real(>= 0.0, <= 10.0), "", choice, "Adaptive damping gain `k_damp`" => kernel;
    }
}

param_table! {
    /// Threat response: detection, alert propagation, threat analysis, barrier
    /// selection and barrier forces, contact between groups (MODEL.md 3).
    #[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
    #[serde(default, deny_unknown_fields)]
    pub struct ResponseParams [r] kernel(response_kernel) {
        rho_threat: PerClass<f32> = [14.3, 84.0, 90.0], real(>= 0.0, < 1e7), "length", paper, "Threat detection radius `rho_threat(k)` per class";
        n_sat: f32 = 50.0, real(> 0.0, <= 1e9), "", choice, "Saturation count `N_sat` of `kappa_p`";
        n_i: f32 = 100.0, real(> 0.0, <= 1e9), "", choice, "Saturation count `N_I` of `I_threat`";
        w_base: f32 = 0.3, real(>= 0.0, <= 1e3), "", paper, "`w_base` of `I_threat`";
        w_kappa: f32 = 0.7, real(>= 0.0, <= 1e3), "", paper, "`w_kappa` of `I_threat`";
        sigma_repel_base: f32 = 1.0, real(>= 0.0, <= 1e3), "", paper, "`sigma_repel_base`";
        k_repel: f32 = 1.5, real(>= 0.0, <= 1e3), "", paper, "`k_repel` (gain of `sigma_repel` on `I_threat`)";
        beta_barrier_base: f32 = 0.2, real(>= 0.0, <= 1.0), "", paper, "`beta_barrier_base`";
        k_barrier: f32 = 0.6, real(>= 0.0, <= 1.0), "", paper, "`k_barrier` (gain of `beta_barrier` on `I_threat`)";
        sigma_strength_base: f32 = 1.0, real(>= 0.0, <= 1e3), "", paper, "`sigma_strength_base`";
        k_strength: f32 = 0.4, real(>= 0.0, <= 1e3), "", paper, "`k_strength` (gain of `sigma_strength` on `I_threat`)";
        theta_barrier: f32 = 0.2, real(>= 0.0, <= 1.0), "", paper, "Barrier activation threshold `theta_barrier` on `rho_perception`";
        f_tan: f32 = 12.0, real(>= 0.0, <= 1e6), "", choice, "Tangential force scale `F_tan`" => kernel;
        f_base: f32 = 150.0, real(>= 0.0, <= 1e6), "", choice, "Repulsion scale `F_base`" => kernel;
        f_max: f32 = 25.0, real(>= 0.0, <= 1e6), "", choice, "Repulsion clamp `F_max`" => kernel;
        rho_repel: f32 = 10.0, real(> 0.0, < 1e6), "length", choice, "Repulsion decay length `rho_repel`" => kernel;
        repel_cutoff: f32 = 50.0, real(>= 0.0, < 1e7), "length", choice, "Barrier repulsion cut-off, 5 `rho_repel` (where `F_base exp(-10)` is below 0.01 per unit `sigma_repel`): beyond it a barrier unit ignores threats" => kernel;
        k_contact: f32 = 3.0, real(>= 0.0, <= 1e3), "", choice, "Contact repulsion gain `k_contact` between groups; 0 turns contact off" => kernel;
        analysis: Analysis = Analysis::Single, any, "", extension, "The threat analysis: `\"single\"` (the paper's: one centroid, one direction, one arc) or `\"clustered\"` (the perceived threats grouped by azimuth about `q_d`; one direction, intensity, share of the barrier units and arc per cluster; docs/model.md, \"Clustered threat analysis\")";
        cluster_gap: u32 = 2, int(1, CLUSTER_BINS / 2), "", choice, "Clustered analysis: the fewest consecutive empty azimuth bins (of the 36 bins of 10 degrees) that separate two clusters" => kernel;
        max_clusters: u32 = MAX_CLUSTERS as u32, int(1, MAX_CLUSTERS), "", choice, "Clustered analysis: the most clusters; beyond it the clusters across the smallest gaps merge" => kernel;
    }
}

param_table! {
    /// Parameters of one Olfati-Saber (2006) alpha/gamma-agent law. Note the
    /// naming of the 2006 paper: `a` bounds the attraction and `b` the repulsion,
    /// `0 < a <= b` (the reverse of the seed paper's Table 1 labels).
    #[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
    #[serde(default, deny_unknown_fields)]
    pub struct OlfatiSaberParams [l] {
        a: f32 = 5.0, real(> 0.0, < 1e6), "", choice, "Attraction bound `a` of Olfati-Saber's `phi`";
        b: f32 = 5.0, real(>= l.a, < 1e6), "", choice, "Repulsion bound `b` of `phi`";
        eps: f32 = 0.1, real(> 0.0, < 1.0), "", choice, "Sigma-norm parameter `eps`";
        h: f32 = 0.2, real(>= 0.0, < 1.0), "", choice, "Bump-function parameter `h`";
        c1: f32 = 0.05, real(>= 0.0, <= 1e3), "", choice, "Leader position gain `c1`";
        c2: f32 = 0.2, real(>= 0.0, <= 1e3), "", choice, "Leader velocity gain `c2`";
        distance: OsDistance = OsDistance::Sigma, any, "", option, "Distance fed to `phi_alpha`: `\"sigma\"` (sigma-norm) or `\"euclidean\"`";
        navigation: Navigation = Navigation::Linear, any, "", option, "Navigation term form: `\"linear\"` (Algorithm 2) or `\"bounded\"` (Algorithm 3)";
    }
}

param_table! {
    /// The threat swarm: Olfati-Saber agents following a leader along waypoints (MODEL.md 4).
    #[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
    #[serde(default, deny_unknown_fields)]
    pub struct ThreatParams [t] {
        count: u32 = 126, int(0, 5e7), "", paper, "Number of threat agents";
        mass: f32 = 1.0, real(> 0.0, < 1e6), "", choice, "Mass of a threat agent `m_threat`";
        v_max: f32 = 20.0, real(>= 0.0, < 1e6), "length / time", choice, "Speed limit; 0 disables it";
        d: f32 = 6.0, real(> 0.0, < 1e6), "length", choice, "Desired distance `d` (Euclidean; `d_alpha` is its sigma-norm)";
        r: f32 = 7.2, real(> t.d, < 1e6), "length", choice, "Interaction range `r` (Euclidean; `r_alpha` is its sigma-norm)";
        law: OlfatiSaberParams = OlfatiSaberParams::default(), table, "The Olfati-Saber law";
        waypoints: Vec<Point> = vec![Point::xy(295.0, 0.0), Point::xy(0.0, 0.0)], real(> -1e7, < 1e7), "length", choice, "Leader path: starts at the first waypoint, follows the polyline, stops at the last; at least one waypoint, each `[x, y]` (`[x, y, z]` where `dim = 3`)";
        leader_speed: f32 = 13.0, real(>= 0.0, < 1e6), "length / time", choice, "Leader speed; 1.3 per step at `dt = 0.1`";
        start_step: u32 = 0, int(0, 1e9), "", choice, "Step at which the leader starts moving; until then it holds at its first waypoint";
        swarm_behind: f32 = 0.0, real(>= 0.0, < 1e7), "length", choice, "How far behind the leader's start the swarm's placement disk is centred, against the first leg of its path (toward `q_d` when the path has one waypoint); 0 centres it on the first waypoint. `scale.threat_path = \"keep_gap\"` sets it, so that the swarm's front starts as far ahead of its leader as at the file's own size";
    }
}

param_table! {
    /// The traditional aggregation defense (MODEL.md 4, Table 2): each defense
    /// agent runs the Olfati-Saber law with `d_alpha = |d_k|_sigma`,
    /// `r_alpha = |perception_factor d_k|_sigma`, and a gamma term toward `q_d`.
    #[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
    #[serde(default, deny_unknown_fields)]
    pub struct TraditionalParams [t] {
        law: OlfatiSaberParams = OlfatiSaberParams { a: 4.0, b: 10.0, c1: 0.05, c2: 0.3, ..OlfatiSaberParams::default() },
            table(paper: a, b), "The law: the paper's a = 4, b = 10 (Table 2, Olfati-Saber naming)";
    }
}

param_table! {
    /// Initial placement (MODEL.md 5 \[choice\]).
    #[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
    #[serde(default, deny_unknown_fields)]
    pub struct PlacementParams [p] {
        defense_radius: f32 = 45.0, real(>= 0.0, < 1e7), "length", choice, "Defense agents uniform in a disk of this radius about `q_d`";
        threat_radius: f32 = 30.0, real(>= 0.0, < 1e7), "length", choice, "Threat agents uniform in a disk of this radius about the first waypoint";
    }
}

param_table! {
    /// Metric definitions (MODEL.md 6 \[choice\]s).
    #[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
    #[serde(default, deny_unknown_fields)]
    pub struct MetricParams [m] {
        core_radius: f32 = 15.0, real(>= 0.0, < 1e7), "length", choice, "Core radius about `q_d` for DSR / CAIP; r_target(inner) + w_skin / 2";
        k_sym: f32 = 5.0, real(>= 0.0, <= 100.0), "", choice, "`k_sym` of `Psi_radial`";
        w_radial: f32 = 0.5, real(>= 0.0, <= 1.0), "", choice, "`w_radial` of `Psi` (`w_radial + w_angular = 1`)";
        w_angular: f32 = 0.5, real(>= 0.0, <= 1.0), "", choice, "`w_angular` of `Psi`";
        drur_half_angle_deg: f32 = 45.0, real(> 0.0, <= 180.0), "degrees", paper, "DRUR half-angle about the threat direction";
        tdt_threshold_deg: f32 = 30.0, real(> 0.0, <= 180.0), "degrees", paper, "TDT heading-change threshold (pi / 6)";
        tdt_reading: TdtReading = TdtReading::GroupCount, any, "", option, "TDT reading: `\"group_count\"` (steps at which the group's mean heading turned above the threshold, the paper's computation), `\"agent_mean_count\"` (mean over threat agents of each one's own such turns; reads the agents back every step on the GPU) or `\"group_interval\"` (mean steps between successive group turns, the paper's definition; 0 until the second turn)";
        ct_threshold: f32 = 0.9, real(> 0.0, <= 1.0), "", paper, "LQI convergence threshold of CT";
    }
}

param_table! {
    /// Neighbour grid options.
    #[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
    #[serde(default, deny_unknown_fields)]
    pub struct GridParams [g] {
        cell_size: f32 = 0.0, zero_or(>= 0.1, < 1e6), "length", choice, "Neighbour-grid cell edge; 0 picks the largest short-range interaction radius; every neighbour query stays within 32 cells of it";
        skin: f32 = 0.0, zero_or(> 0.0, < 1e6), "length", choice, "Skin of the CPU pair forces' neighbour lists (HOOMD `r_buff`, LAMMPS `neighbor`): each agent lists its own group's agents within its query radius plus this, rebuilt when an agent has moved more than half of it from its group's common translation; 0 (the default, by measurement: at the shipped speeds of 1-2 per step the lists are rebuilt nearly every step and cost more than the grid, BENCHMARKS.md) visits the grid. Outputs do not depend on it";
        reorder_every: u32 = 0, any, "", choice, "Renumber the agents in cell order at step 0 and every this many steps (0: never; 10 in `scaling.toml`), so that neighbours are near each other in memory; outputs keep the original ids, and ties broken \"by lower id\" use the current numbering";
    }
}
