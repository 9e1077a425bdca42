//! Scenario files: TOML documents that set every parameter of a run.
//!
//! A scenario deserializes into [`Scenario`]; every key is optional and takes
//! the paper's value (or the documented `[choice]`) when absent. Unknown keys,
//! wrong types, non-finite numbers and out-of-range values are rejected with
//! an [`crate::Error`] that names the file, the key and the allowed range.
//! Command-line overrides (`--set key=value`, with `key[i]` for array items)
//! are merged into the document before it is deserialized and validated.

use serde::{Deserialize, Serialize};

use crate::params::*;

pub mod input;
mod keys;
mod load;
mod validate;

pub use input::Overrides;
pub(crate) use keys::{apply_override, with_line};
pub use keys::{key_line, value_at};

/// Output options stored with the scenario.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize, Default)]
#[serde(default, deny_unknown_fields)]
pub struct OutputParams {
    /// Steps at which agent snapshots are written (0 is the initial state). Default: none.
    pub snapshots: Vec<u32>,
}

/// The most agents a scenario may be scaled to (`scale.agents`, `--scale`, `bench --sizes`).
pub const MAX_SCALE_AGENTS: u64 = 100_000_000;

/// Scaling of a scenario to another number of agents (`[scale]`, or `--scale N`).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize, Default)]
#[serde(default, deny_unknown_fields)]
pub struct ScaleParams {
    /// Total agents (both groups) to scale to; 0 keeps the scenario as written.
    /// Class proportions are kept; ring radii, layer width, placement radii, the
    /// core radius and the threat's path (about `q_d`) scale by sqrt(N / N0), so
    /// the density stays constant. Interaction and sensing ranges do not scale
    /// (they are the agents' own), so the cost per agent-step stays constant.
    pub agents: u64,
    /// How the threat's path scales: `scaled` (the default: every waypoint's
    /// distance from `q_d` times sqrt(N / N0), so the threat travels that much
    /// longer to arrive) or `keep_gap` (a waypoint beyond the reach, the defense's
    /// extent, the larger of its outer ring and its placement radius, plus the
    /// threat swarm's placement radius, keeps its distance beyond the extent while
    /// the extent grows by sqrt(N / N0), and the swarm's placement disk grows
    /// behind its leader (`swarm_behind`): the swarm's front starts as far ahead of
    /// its leader and as far from the defense as at the scenario's own size, so it
    /// meets the defense after about as many steps, at any N).
    #[serde(skip_serializing_if = "ThreatPath::is_scaled")]
    pub threat_path: ThreatPath,
}

/// How `--scale` moves the threat's waypoints (`scale.threat_path`).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum ThreatPath {
    /// Distances from `q_d` scale by sqrt(N / N0) (the whole picture at constant density).
    #[default]
    Scaled,
    /// A waypoint beyond the defense's extent plus the threat swarm's radius keeps its distance beyond the
    /// extent, the swarm's disk growing behind its leader; one within scales.
    KeepGap,
}

impl ThreatPath {
    /// Whether this is the default (left out of written scenarios, so their identity is unchanged).
    pub fn is_scaled(&self) -> bool {
        *self == ThreatPath::Scaled
    }
}

/// A complete, resolved scenario.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct Scenario {
    /// Name; the default output directory is `output/<name>/`. Default: the file stem.
    pub name: String,
    /// One line on what the scenario shows.
    pub description: String,
    /// Seed of every random number of the run (initial placement).
    pub seed: u64,
    /// Number of steps to simulate, at least 1.
    pub steps: u32,
    /// Time step `dt`. \[choice\] 0.1.
    pub dt: f32,
    /// Which defense law runs: `adaptive` (the paper's model) or `traditional` (Table 2).
    pub model: DefenseModel,
    /// The defense group.
    pub defense: DefenseParams,
    /// Skin-effect radial force and damping.
    pub skin: SkinParams,
    /// Threat response.
    pub response: ResponseParams,
    /// The threat swarm (one group; ignored where `threats` is given).
    pub threat: ThreatParams,
    /// Several threat groups (`[[threats]]`, at most [`MAX_THREAT_GROUPS`]);
    /// empty: the one group `threat`.
    #[serde(skip_serializing_if = "Vec::is_empty")]
    pub threats: Vec<ThreatParams>,
    /// The traditional baseline defense.
    pub traditional: TraditionalParams,
    /// Initial placement.
    pub placement: PlacementParams,
    /// Metric definitions.
    pub metrics: MetricParams,
    /// Neighbour grid.
    pub grid: GridParams,
    /// Output options.
    pub output: OutputParams,
    /// Frame rendering options.
    pub render: RenderParams,
    /// Scaling to N agents.
    pub scale: ScaleParams,
}

impl Default for Scenario {
    fn default() -> Self {
        Self {
            name: String::new(),
            description: String::new(),
            seed: 1,
            steps: 300,
            dt: 0.1,
            model: DefenseModel::Adaptive,
            defense: DefenseParams::default(),
            skin: SkinParams::default(),
            response: ResponseParams::default(),
            threat: ThreatParams::default(),
            threats: Vec::new(),
            traditional: TraditionalParams::default(),
            placement: PlacementParams::default(),
            metrics: MetricParams::default(),
            grid: GridParams::default(),
            output: OutputParams::default(),
            render: RenderParams::default(),
            scale: ScaleParams::default(),
        }
    }
}

impl Scenario {
    /// Number of defense agents.
    pub fn n_defense(&self) -> usize {
        self.defense.total()
    }

    /// Number of threat agents.
    pub fn n_threat(&self) -> usize {
        self.threat_groups().iter().map(|t| t.count as usize).sum()
    }

    /// Whether the threat analysis is the clustered one (`response.analysis`).
    pub fn clustered(&self) -> bool {
        self.response.analysis == crate::params::Analysis::Clustered
    }

    /// The threat groups: `threats`, or the one group `threat` where it is empty.
    pub fn threat_groups(&self) -> &[ThreatParams] {
        if self.threats.is_empty() {
            std::slice::from_ref(&self.threat)
        } else {
            &self.threats
        }
    }

    /// The table name of threat group `g` in messages: `threat`, or `threats[g]`.
    pub fn threat_key(&self, g: usize) -> String {
        if self.threats.is_empty() {
            "threat".to_string()
        } else {
            format!("threats[{g}]")
        }
    }

    /// Largest short-range (same-group and contact) interaction radius: the
    /// grid's default cell edge.
    pub fn short_range(&self) -> f32 {
        let d = &self.defense;
        let r_def =
            (0..NUM_CLASSES).filter(|&k| d.counts[k] > 0).map(|k| d.perception_radius(k)).fold(0.0f32, f32::max);
        self.threat_groups().iter().map(|t| t.r).fold(r_def, f32::max).max(1e-3)
    }

    /// Cell edge of the coarse occupancy table used by detection: the largest
    /// detection radius (at least the grid's cell).
    pub fn coarse_cell_size(&self) -> f32 {
        self.response.rho_threat.iter().copied().fold(self.cell_size(), f32::max)
    }

    /// Cell edge of the neighbour grid.
    pub fn cell_size(&self) -> f32 {
        if self.grid.cell_size > 0.0 {
            self.grid.cell_size
        } else {
            self.short_range()
        }
    }
}
