//! Scenario files: TOML documents that set every parameter of a run.
//!
//! A scenario deserializes into [`Scenario`]; every key is optional and takes
//! the paper's value (or the documented `[choice]`) when absent. Unknown keys,
//! wrong types, non-finite numbers and out-of-range values are rejected with
//! an [`crate::Error`] that names the file, the key and the allowed range.
//! Command-line overrides (`--set key=value`, with `key[i]` for array items)
//! are merged into the document before it is deserialized and validated.

use serde::{Deserialize, Serialize};

use crate::params::decl::{self, param_table};
use crate::params::*;

pub mod input;
mod keys;
mod load;
pub mod overlay;
mod validate;

pub use input::Overrides;
pub(crate) use keys::{apply_override, with_line};
pub use keys::{key_line, value_at};

param_table! {
    /// Output options stored with the scenario.
    #[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
    #[serde(default, deny_unknown_fields)]
    pub struct OutputParams [o] {
        snapshots: Vec<u32> = Vec::new(), code("[0, steps]"), "", choice, "Steps at which agent snapshots are written (0 is the initial state)";
    }
}

/// The most agents a scenario may be scaled to (`scale.agents`, `--scale`, `bench --sizes`).
pub const MAX_SCALE_AGENTS: u64 = 100_000_000;

param_table! {
    /// Scaling of a scenario to another number of agents (`[scale]`, or `--scale N`).
    #[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
    #[serde(default, deny_unknown_fields)]
    pub struct ScaleParams [s] {
        agents: u64 = 0, code("0, or [1, 1e8]"), "", option, "Scale the scenario to this many agents (both groups) at constant density (0: as written): class proportions are kept; ring radii, layer width, placement radii, the core radius and the threat's path scale by sqrt(N / N0); interaction and sensing ranges do not; see \"Scale, sweeps and benchmarks\"";
        #[serde(skip_serializing_if = "ThreatPath::is_scaled")]
        threat_path: ThreatPath = ThreatPath::Scaled, any, "", option, "How the threat's path scales: `\"scaled\"` (every waypoint's distance from `q_d` times sqrt(N / N0)) or `\"keep_gap\"` (a waypoint beyond the defense's extent plus the threat swarm's placement radius keeps its distance beyond it, and the swarm's placement disk grows behind its leader, `threat.swarm_behind`: the swarm's front starts as far ahead of its leader and as far from the defense as at the scenario's own size, so it meets the defense after about as many steps, at any N)";
    }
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

param_table! {
    /// A complete, resolved scenario.
    #[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
    #[serde(default, deny_unknown_fields)]
    pub struct Scenario [sc] {
        name: String = String::new(), code("a file-name component"), "", choice, "Scenario name; empty means the file stem; the default output directory is `output/<name>/`";
        description: String = String::new(), any, "", choice, "One line on what the scenario shows";
        seed: u64 = 1, any, "", choice, "Seed of every random number of the run (initial placement)";
        steps: u32 = 300, int(1, 1e8), "", choice, "Number of steps to simulate";
        dt: f32 = 0.1, real(> 0.0, <= 1.0), "time", choice, "Time step `dt`";
        #[serde(skip_serializing_if = "is_planar")]
        dim: u32 = 2, int(2, 3), "", option, "Dimension of the space: 2 (the paper's plane) or 3 (shells, a spherical barrier cap, fronts on the sphere; every point then has three components); see \"The model in three dimensions\" in docs/model.md";
        model: DefenseModel = DefenseModel::Adaptive, any, "", option, "Defense law: `\"adaptive\"` (the paper's model) or `\"traditional\"` (Table 2 baseline)";
        defense: DefenseParams = DefenseParams::default(), table, "The defense group";
        skin: SkinParams = SkinParams::default(), table, "Skin-effect radial force and damping";
        response: ResponseParams = ResponseParams::default(), table, "Threat response";
        threat: ThreatParams = ThreatParams::default(), groups, "The threat swarm (one group; ignored where `threats` is given)";
        #[serde(skip_serializing_if = "Vec::is_empty")]
        threats: Vec<ThreatParams> = Vec::new(), hidden, "Several threat groups (`[[threats]]`, at most `MAX_THREAT_GROUPS`); empty: the one group `threat`";
        traditional: TraditionalParams = TraditionalParams::default(), table, "The traditional baseline defense";
        placement: PlacementParams = PlacementParams::default(), table, "Initial placement";
        metrics: MetricParams = MetricParams::default(), table, "Metric definitions";
        grid: GridParams = GridParams::default(), table, "Neighbour grid";
        output: OutputParams = OutputParams::default(), table, "Output options";
        render: RenderParams = RenderParams::default(), table, "Frame rendering options";
        #[serde(skip_serializing_if = "SensingParams::is_default")]
        sensing: SensingParams = SensingParams::default(), table, "Sensing: line of sight, uncertain detection and fused reports (issue 22)";
        scale: ScaleParams = ScaleParams::default(), table, "Scaling to N agents";
        #[serde(skip_serializing_if = "Vec::is_empty")]
        obstacles: Vec<ObstacleParams> = Vec::new(), hidden, "The obstacles (`[[obstacles]]`, one table each; none by default): both groups avoid them (`[obstacle]`) and never enter them; see docs/model.md, \"Obstacles (issue 22)\"";
        #[serde(skip_serializing_if = "BetaParams::is_default")]
        obstacle: BetaParams = BetaParams::default(), table, "The beta-agents' force near obstacles";
        #[serde(skip_serializing_if = "NetworkParams::is_ideal")]
        network: NetworkParams = NetworkParams::default(), table, "The network's delay, loss and bandwidth (issue 22)";
    }
}

/// Whether `dim` is the default 2 (left out of written scenarios, so a planar
/// scenario's identity and its written files are what they were before 3-D).
fn is_planar(dim: &u32) -> bool {
    *dim == 2
}

/// The parameter tables of every scenario key, with the defaults of
/// [`Scenario::default`]: what the README's "Parameters" section shows (one
/// section per table; the top level is named `top`).
pub fn parameter_sections() -> Vec<decl::Section> {
    let mut out = Vec::new();
    decl::Table::sections(&Scenario::default(), "", &mut out);
    // The keys of an `[[obstacles]]` table (the list is empty by default).
    decl::Table::sections(&ObstacleParams::default(), "obstacles[]", &mut out);
    for s in &mut out {
        if s.table.is_empty() {
            s.table = "top".into();
        }
    }
    out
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
