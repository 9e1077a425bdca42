//! Scenario files: TOML documents that set every parameter of a run.
//!
//! A scenario deserializes into [`Scenario`]; every key is optional and takes
//! the paper's value (or the documented `[choice]`) when absent. Unknown keys,
//! wrong types, non-finite numbers and out-of-range values are rejected with
//! an [`Error`] that names the file, the key and the allowed range.
//! Command-line overrides (`--set key=value`, with `key[i]` for array items)
//! are merged into the document before it is deserialized and validated.

use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};

use crate::error::{Error, Result};
use crate::params::*;

pub mod input;
pub use input::Overrides;

/// Output options stored with the scenario.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize, Default)]
#[serde(default, deny_unknown_fields)]
pub struct OutputParams {
    /// Steps at which agent snapshots are written (0 is the initial state). Default: none.
    pub snapshots: Vec<u32>,
}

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
    /// Reads, overrides and validates a scenario file.
    pub fn load(path: &Path, overrides: &[String]) -> Result<Self> {
        Self::load_with(path, &Overrides::from_set(overrides)).map(|(sc, _)| sc)
    }

    /// [`Scenario::load`] with flag overrides and overlays too; returns the
    /// notes for the user with the scenario. The overlays
    /// ([`Overrides::overlays`]) merge over the file in order (each a partial
    /// scenario: its tables merge key by key, its values and arrays replace the
    /// file's), then `--set` and the flags apply and the result is validated.
    /// A range error names the file (with the line) that set the key last:
    /// the last overlay holding it, else the scenario file.
    pub fn load_with(path: &Path, overrides: &Overrides) -> Result<(Self, Vec<String>)> {
        let text = std::fs::read_to_string(path).map_err(|e| Error::io(path, "reading", e))?;
        if overrides.overlays.is_empty() {
            return Self::from_toml_with(&text, path, overrides);
        }
        let mut table = parse_partial(&text, path)?;
        let mut layers = Vec::with_capacity(overrides.overlays.len());
        for o in &overrides.overlays {
            let otext = std::fs::read_to_string(o).map_err(|e| Error::io(o, "reading", e))?;
            crate::overlay::merge(&mut table, parse_partial(&otext, o)?);
            layers.push((o.as_path(), otext));
        }
        let merged = toml::to_string(&table)
            .map_err(|e| Error::Parse { path: path.to_path_buf(), message: format!("merging the overlays: {e}") })?;
        Self::from_toml_located(&merged, path, overrides, &|e| crate::overlay::attribute(e, path, &text, &layers))
    }

    /// [`Scenario::load`] over `overlays` (see [`Scenario::load_with`]).
    pub fn load_overlaid(path: &Path, overlays: &[PathBuf], overrides: &[String]) -> Result<Self> {
        let ov = Overrides { overlays: overlays.to_vec(), ..Overrides::from_set(overrides) };
        Self::load_with(path, &ov).map(|(sc, _)| sc)
    }

    /// Parses a scenario from TOML text; `path` is used in messages and for the default name.
    pub fn from_toml(text: &str, path: &Path, overrides: &[String]) -> Result<Self> {
        Self::from_toml_with(text, path, &Overrides::from_set(overrides)).map(|(sc, _)| sc)
    }

    /// [`Scenario::from_toml`] with flag overrides, applied after `--set` and before
    /// validation; returns the notes for the user with the scenario.
    pub fn from_toml_with(text: &str, path: &Path, overrides: &Overrides) -> Result<(Self, Vec<String>)> {
        Self::from_toml_located(text, path, overrides, &|e| with_line(e, text))
    }

    /// [`Scenario::from_toml_with`] with `locate` adding the file and line to range errors.
    fn from_toml_located(
        text: &str,
        path: &Path,
        overrides: &Overrides,
        locate: &dyn Fn(Error) -> Error,
    ) -> Result<(Self, Vec<String>)> {
        let parse_err = |e: toml::de::Error| Error::Parse {
            path: path.to_path_buf(),
            message: input::clip_message(e.to_string().trim_end()),
        };
        let mut ov = overrides.clone();
        ov.take_seed_sets();
        // First pass on the file alone: the parser's errors carry line and column.
        let mut scenario: Scenario = toml::from_str(text).map_err(parse_err)?;
        let mut sources: Vec<(String, &'static str)> = Vec::new();
        if !ov.set.is_empty() {
            let mut table: toml::Table = toml::from_str(text).map_err(parse_err)?;
            let reference = input::reference_table();
            for arg in &ov.set {
                sources.push((apply_override(&mut table, &reference, arg).map_err(clip_override)?, "--set"));
            }
            scenario = toml::Value::Table(table).try_into().map_err(|e: toml::de::Error| {
                clip_override(Error::Override { arg: ov.set.join(" "), message: e.message().to_string() })
            })?;
        }
        let (flag_keys, notes) = ov.apply_flags(&mut scenario);
        sources.extend(flag_keys);
        if scenario.name.is_empty() {
            scenario.name =
                path.file_stem().map(|s| s.to_string_lossy().into_owned()).unwrap_or_else(|| "scenario".into());
        }
        if scenario.scale.agents > 0 {
            scenario.scale_checked(path, &sources).map_err(locate)?;
        }
        scenario.validate_from(path, &sources).map_err(locate)?;
        Ok((scenario, notes))
    }

    /// Checks `scale.agents` (the range, and that a defense agent remains) and scales to it.
    fn scale_checked(&mut self, path: &Path, sources: &[(String, &'static str)]) -> Result<()> {
        let c = Checker { path, overridden: sources };
        let n = self.scale.agents;
        c.int("scale.agents", n as f64, 1.0, 1e8)?;
        if let Some(min) = input::min_scale_agents(self) {
            if n < min {
                return Err(c.invalid(
                    "scale.agents",
                    &n.to_string(),
                    &format!(
                        "at least {min}: scaling {} agents ({:?} defense, {} threat) to fewer leaves no defense agent",
                        self.n_defense() + self.n_threat(),
                        self.defense.counts,
                        self.n_threat()
                    ),
                ));
            }
        }
        self.scale_to(n as usize);
        Ok(())
    }

    /// Scales the scenario to about `n` agents in all (see [`ScaleParams`]).
    /// Idempotent: scaling to the current total changes nothing.
    pub fn scale_to(&mut self, n: usize) {
        let n0 = (self.n_defense() + self.n_threat()).max(1) as f64;
        let ratio = n as f64 / n0;
        if ratio == 1.0 {
            return;
        }
        let s = ratio.sqrt() as f32;
        for c in self.defense.counts.iter_mut() {
            *c = (*c as f64 * ratio).round() as u32;
        }
        let q = self.defense.leader_position;
        let groups = std::iter::once(&mut self.threat).chain(self.threats.iter_mut());
        for t in groups {
            t.count = (t.count as f64 * ratio).round() as u32;
            for w in &mut t.waypoints {
                *w = [q[0] + (w[0] - q[0]) * s, q[1] + (w[1] - q[1]) * s];
            }
        }
        self.skin.r_target = self.skin.r_target.map(|r| r * s);
        self.skin.w_skin *= s;
        self.placement.defense_radius *= s;
        self.placement.threat_radius *= s;
        self.metrics.core_radius *= s;
        self.render.camera_width *= s;
        self.scale.agents = n as u64;
    }

    /// Checks every value against its allowed range. `overridden` lists the keys
    /// set on the command line, whose errors are attributed to `--set`.
    pub fn validate(&self, path: &Path, overridden: &[String]) -> Result<()> {
        let sources: Vec<(String, &'static str)> = overridden.iter().map(|k| (k.clone(), "--set")).collect();
        self.validate_from(path, &sources)
    }

    /// [`Scenario::validate`] with the flag (`--set`, `--steps`, ...) that set each overridden key.
    fn validate_from(&self, path: &Path, overridden: &[(String, &'static str)]) -> Result<()> {
        let c = Checker { path, overridden };
        if let Err(why) = input::check_name(&self.name) {
            let allowed = format!("{} ({why}; without `name`, the file's stem is used)", input::NAME_RULE);
            return Err(c.invalid("name", &input::show_name(&self.name), &allowed));
        }
        c.int("steps", self.steps as f64, 1.0, 1e8)?;
        c.real("dt", self.dt, Lo::Open(0.0), Hi::Closed(1.0))?;

        let d = &self.defense;
        for k in 0..NUM_CLASSES {
            c.int(&format!("defense.counts[{k}]"), d.counts[k] as f64, 0.0, 5e7)?;
            c.real(&format!("defense.safety_radius[{k}]"), d.safety_radius[k], Lo::Open(0.0), Hi::Open(1e6))?;
            c.real(&format!("defense.mass[{k}]"), d.mass[k], Lo::Open(0.0), Hi::Open(1e6))?;
            c.real(&format!("defense.c1g[{k}]"), d.c1g[k], Lo::Closed(0.0), Hi::Closed(1e3))?;
            c.real(&format!("defense.c2g[{k}]"), d.c2g[k], Lo::Closed(0.0), Hi::Closed(1e3))?;
            for l in 0..NUM_CLASSES {
                c.real(&format!("defense.c1a[{k}][{l}]"), d.c1a[k][l], Lo::Closed(0.0), Hi::Closed(1e3))?;
                c.real(&format!("defense.c2a[{k}][{l}]"), d.c2a[k][l], Lo::Closed(0.0), Hi::Closed(1e3))?;
            }
        }
        if d.total() == 0 {
            return Err(c.invalid("defense.counts", &format!("{:?}", d.counts), "at least one defense agent"));
        }
        c.real("defense.perception_factor", d.perception_factor, Lo::Open(1.0), Hi::Closed(10.0))?;
        c.real("defense.v_max", d.v_max, Lo::Closed(0.0), Hi::Open(1e6))?;
        c.real("defense.a", d.a, Lo::Closed(0.0), Hi::Open(1e6))?;
        c.real("defense.b", d.b, Lo::Closed(0.0), Hi::Open(1e6))?;
        c.real("defense.lambda_skin", d.lambda_skin, Lo::Closed(0.0), Hi::Closed(50.0))?;
        c.real("defense.eps", d.eps, Lo::Open(0.0), Hi::Open(1.0))?;
        c.real("defense.bump_h", d.bump_h, Lo::Closed(0.0), Hi::Open(1.0))?;
        c.real("defense.alpha_gamma", d.alpha_gamma, Lo::Closed(0.0), Hi::Closed(1e3))?;
        for i in 0..2 {
            c.real(&format!("defense.leader_position[{i}]"), d.leader_position[i], Lo::Open(-1e7), Hi::Open(1e7))?;
            c.real(&format!("defense.leader_velocity[{i}]"), d.leader_velocity[i], Lo::Open(-1e6), Hi::Open(1e6))?;
        }

        let s = &self.skin;
        c.real("skin.f_scale", s.f_scale, Lo::Closed(0.0), Hi::Closed(1e4))?;
        c.real("skin.w_skin", s.w_skin, Lo::Open(0.0), Hi::Open(1e6))?;
        c.real("skin.a_fine", s.a_fine, Lo::Closed(0.0), Hi::Closed(10.0))?;
        c.real("skin.xi_base", s.xi_base, Lo::Closed(0.0), Hi::Closed(10.0))?;
        c.real("skin.k_damp", s.k_damp, Lo::Closed(0.0), Hi::Closed(10.0))?;
        for k in 0..NUM_CLASSES {
            c.real(&format!("skin.r_target[{k}]"), s.r_target[k], Lo::Closed(0.0), Hi::Open(1e7))?;
        }
        // The stability bounds (explicit damping, the skin spring) are warnings,
        // not refusals: see `crate::guard::stability_warnings`.

        let r = &self.response;
        for k in 0..NUM_CLASSES {
            c.real(&format!("response.rho_threat[{k}]"), r.rho_threat[k], Lo::Closed(0.0), Hi::Open(1e7))?;
        }
        c.real("response.n_sat", r.n_sat, Lo::Open(0.0), Hi::Closed(1e9))?;
        c.real("response.n_i", r.n_i, Lo::Open(0.0), Hi::Closed(1e9))?;
        for (key, v) in [
            ("response.w_base", r.w_base),
            ("response.w_kappa", r.w_kappa),
            ("response.sigma_repel_base", r.sigma_repel_base),
            ("response.k_repel", r.k_repel),
            ("response.sigma_strength_base", r.sigma_strength_base),
            ("response.k_strength", r.k_strength),
            ("response.k_contact", r.k_contact),
        ] {
            c.real(key, v, Lo::Closed(0.0), Hi::Closed(1e3))?;
        }
        for (key, v) in [
            ("response.beta_barrier_base", r.beta_barrier_base),
            ("response.k_barrier", r.k_barrier),
            ("response.theta_barrier", r.theta_barrier),
        ] {
            c.real(key, v, Lo::Closed(0.0), Hi::Closed(1.0))?;
        }
        for (key, v) in [("response.f_tan", r.f_tan), ("response.f_base", r.f_base), ("response.f_max", r.f_max)] {
            c.real(key, v, Lo::Closed(0.0), Hi::Closed(1e6))?;
        }
        c.real("response.rho_repel", r.rho_repel, Lo::Open(0.0), Hi::Open(1e6))?;
        c.real("response.repel_cutoff", r.repel_cutoff, Lo::Closed(0.0), Hi::Open(1e7))?;

        if self.threats.len() > MAX_THREAT_GROUPS {
            let n = self.threats.len().to_string();
            return Err(c.invalid("threats", &n, &format!("at most {MAX_THREAT_GROUPS} [[threats]] tables")));
        }
        if !self.threats.is_empty() && self.threat != ThreatParams::default() {
            return Err(c.invalid("threat", "[threat] with [[threats]]", "either one [threat] table or [[threats]] tables"));
        }
        for (g, t) in self.threat_groups().iter().enumerate() {
            let k = self.threat_key(g);
            c.int(&format!("{k}.count"), t.count as f64, 0.0, 5e7)?;
            c.real(&format!("{k}.mass"), t.mass, Lo::Open(0.0), Hi::Open(1e6))?;
            c.real(&format!("{k}.v_max"), t.v_max, Lo::Closed(0.0), Hi::Open(1e6))?;
            c.real(&format!("{k}.d"), t.d, Lo::Open(0.0), Hi::Open(1e6))?;
            c.real(&format!("{k}.r"), t.r, Lo::Open(t.d), Hi::Open(1e6))?;
            c.real(&format!("{k}.leader_speed"), t.leader_speed, Lo::Closed(0.0), Hi::Open(1e6))?;
            c.int(&format!("{k}.start_step"), t.start_step as f64, 0.0, 1e9)?;
            c.law(&format!("{k}.law"), &t.law)?;
            if t.waypoints.is_empty() {
                return Err(c.invalid(&format!("{k}.waypoints"), "[]", "at least one waypoint [x, y]"));
            }
            for (i, w) in t.waypoints.iter().enumerate() {
                for (j, v) in w.iter().enumerate() {
                    c.real(&format!("{k}.waypoints[{i}][{j}]"), *v, Lo::Open(-1e7), Hi::Open(1e7))?;
                }
            }
        }
        c.law("traditional.law", &self.traditional.law)?;

        let p = &self.placement;
        c.real("placement.defense_radius", p.defense_radius, Lo::Closed(0.0), Hi::Open(1e7))?;
        c.real("placement.threat_radius", p.threat_radius, Lo::Closed(0.0), Hi::Open(1e7))?;

        let m = &self.metrics;
        c.real("metrics.core_radius", m.core_radius, Lo::Closed(0.0), Hi::Open(1e7))?;
        c.real("metrics.k_sym", m.k_sym, Lo::Closed(0.0), Hi::Closed(100.0))?;
        c.real("metrics.w_radial", m.w_radial, Lo::Closed(0.0), Hi::Closed(1.0))?;
        c.real("metrics.w_angular", m.w_angular, Lo::Closed(0.0), Hi::Closed(1.0))?;
        if (m.w_radial + m.w_angular - 1.0).abs() > 1e-6 {
            return Err(c.invalid(
                "metrics.w_angular",
                &m.w_angular.to_string(),
                &format!("1 - metrics.w_radial = {} (the weights sum to 1)", 1.0 - m.w_radial),
            ));
        }
        c.real("metrics.drur_half_angle_deg", m.drur_half_angle_deg, Lo::Open(0.0), Hi::Closed(180.0))?;
        c.real("metrics.tdt_threshold_deg", m.tdt_threshold_deg, Lo::Open(0.0), Hi::Closed(180.0))?;
        c.real("metrics.ct_threshold", m.ct_threshold, Lo::Open(0.0), Hi::Closed(1.0))?;

        let g = &self.grid;
        if g.cell_size != 0.0 {
            c.real("grid.cell_size", g.cell_size, Lo::Closed(0.1), Hi::Open(1e6))?;
        }
        let (widest, radius) = input::widest_query(self);
        let cell = self.cell_size();
        if radius > input::MAX_QUERY_CELLS * cell {
            let (key, value) =
                if g.cell_size != 0.0 { ("grid.cell_size", g.cell_size) } else { (widest.as_str(), radius) };
            return Err(c.invalid(
                key,
                &value.to_string(),
                &format!(
                    "a neighbour query radius ({widest} gives {radius}) of at most {} grid cells of {cell}: \
                     set grid.cell_size to at least {}",
                    input::MAX_QUERY_CELLS,
                    radius / input::MAX_QUERY_CELLS
                ),
            ));
        }
        let rp = &self.render;
        c.int("render.max_links", rp.max_links as f64, 0.0, 64.0)?;
        c.real("render.camera_width", rp.camera_width, Lo::Open(0.0), Hi::Open(1e8))?;
        c.real("render.agent_size_px", rp.agent_size_px, Lo::Closed(0.5), Hi::Closed(100.0))?;
        if let Some(cc) = rp.camera_center {
            for (i, v) in cc.iter().enumerate() {
                c.real(&format!("render.camera_center[{i}]"), *v, Lo::Open(-1e8), Hi::Open(1e8))?;
            }
        }
        for (i, &s) in self.output.snapshots.iter().enumerate() {
            c.int(&format!("output.snapshots[{i}]"), s as f64, 0.0, self.steps as f64)?;
        }
        Ok(())
    }

    /// Number of defense agents.
    pub fn n_defense(&self) -> usize {
        self.defense.total()
    }

    /// Number of threat agents.
    pub fn n_threat(&self) -> usize {
        self.threat_groups().iter().map(|t| t.count as usize).sum()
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

/// Parses a (partial) scenario document: checked against the scenario's keys
/// and types first, so that an error carries the file's line and column.
fn parse_partial(text: &str, path: &Path) -> Result<toml::Table> {
    let parse_err =
        |e: toml::de::Error| Error::Parse { path: path.to_path_buf(), message: e.to_string().trim_end().to_string() };
    let _: Scenario = toml::from_str(text).map_err(parse_err)?;
    toml::from_str(text).map_err(parse_err)
}

/// Adds the line of the offending key to a range error on a key of the file.
pub(crate) fn with_line(e: Error, text: &str) -> Error {
    match e {
        // Errors on command-line values (`--set (over FILE)`, `--steps (over FILE)`) get no line.
        Error::Invalid { path, key, value, allowed } if !path.to_string_lossy().starts_with("--") => {
            let path = match key_line(text, &key) {
                Some(line) => PathBuf::from(format!("{}:{line}", path.display())),
                None => path,
            };
            Error::Invalid { path, key, value, allowed }
        }
        other => other,
    }
}

/// Line (1-based) where the dotted `key` (array indices ignored) is assigned in
/// `text`: under its `[table]` header, or as a dotted key at the top.
pub fn key_line(text: &str, key: &str) -> Option<usize> {
    let key: String = key.split('[').next().unwrap_or(key).to_string();
    let (table, leaf) = match key.rsplit_once('.') {
        Some((t, l)) => (t.to_string(), l.to_string()),
        None => (String::new(), key.clone()),
    };
    let mut current = String::new();
    for (n, raw) in text.lines().enumerate() {
        let line = raw.trim();
        if let Some(h) = line.strip_prefix('[') {
            current = h.trim_start_matches('[').split(']').next().unwrap_or("").trim().to_string();
            continue;
        }
        let Some((lhs, _)) = line.split_once('=') else { continue };
        let lhs = lhs.trim().trim_matches('"');
        let full = if current.is_empty() { lhs.to_string() } else { format!("{current}.{lhs}") };
        if full == key || (current == table && lhs == leaf) {
            return Some(n + 1);
        }
    }
    None
}

/// Lower bound of an allowed interval.
#[derive(Clone, Copy)]
enum Lo {
    Open(f32),
    Closed(f32),
}

/// Upper bound of an allowed interval.
#[derive(Clone, Copy)]
enum Hi {
    Open(f32),
    Closed(f32),
}

/// Produces range errors that name the file (or `--set`) and the key.
struct Checker<'a> {
    path: &'a Path,
    /// Keys set on the command line, each with its flag (the last one wins).
    overridden: &'a [(String, &'static str)],
}

impl Checker<'_> {
    fn invalid(&self, key: &str, value: &str, allowed: &str) -> Error {
        let base = key.split('[').next().unwrap_or(key);
        let from_cli = self.overridden.iter().rev().find(|(o, _)| {
            o == key || o == base || key.starts_with(&format!("{o}.")) || key.starts_with(&format!("{o}["))
        });
        Error::Invalid {
            path: match from_cli {
                Some((_, flag)) => PathBuf::from(format!("{flag} (over {})", self.path.display())),
                None => self.path.to_path_buf(),
            },
            key: key.to_string(),
            value: value.to_string(),
            allowed: allowed.to_string(),
        }
    }

    fn real(&self, key: &str, v: f32, lo: Lo, hi: Hi) -> Result<()> {
        let ok_lo = match lo {
            Lo::Open(a) => v > a,
            Lo::Closed(a) => v >= a,
        };
        let ok_hi = match hi {
            Hi::Open(b) => v < b,
            Hi::Closed(b) => v <= b,
        };
        if v.is_finite() && ok_lo && ok_hi {
            return Ok(());
        }
        let (l, a) = match lo {
            Lo::Open(a) => ("(", a),
            Lo::Closed(a) => ("[", a),
        };
        let (h, b) = match hi {
            Hi::Open(b) => (")", b),
            Hi::Closed(b) => ("]", b),
        };
        Err(self.invalid(key, &v.to_string(), &format!("a finite number in {l}{a}, {b}{h}")))
    }

    fn int(&self, key: &str, v: f64, lo: f64, hi: f64) -> Result<()> {
        if v >= lo && v <= hi {
            Ok(())
        } else {
            Err(self.invalid(key, &v.to_string(), &format!("an integer in [{lo}, {hi}]")))
        }
    }

    fn law(&self, key: &str, law: &OlfatiSaberParams) -> Result<()> {
        self.real(&format!("{key}.a"), law.a, Lo::Open(0.0), Hi::Open(1e6))?;
        self.real(&format!("{key}.b"), law.b, Lo::Closed(law.a), Hi::Open(1e6))?;
        self.real(&format!("{key}.eps"), law.eps, Lo::Open(0.0), Hi::Open(1.0))?;
        self.real(&format!("{key}.h"), law.h, Lo::Closed(0.0), Hi::Open(1.0))?;
        self.real(&format!("{key}.c1"), law.c1, Lo::Closed(0.0), Hi::Closed(1e3))?;
        self.real(&format!("{key}.c2"), law.c2, Lo::Closed(0.0), Hi::Closed(1e3))
    }
}

/// One step of a dotted override key: a table key or an array index.
enum KeyPart<'a> {
    Key(&'a str),
    Index(usize),
}

fn parse_key(key: &str) -> std::result::Result<Vec<KeyPart<'_>>, String> {
    let mut parts = Vec::new();
    for seg in key.split('.') {
        let (name, mut rest) = match seg.find('[') {
            Some(i) => (&seg[..i], &seg[i..]),
            None => (seg, ""),
        };
        if name.is_empty() {
            return Err(format!("empty key segment in `{key}`"));
        }
        parts.push(KeyPart::Key(name));
        while !rest.is_empty() {
            let close = rest.find(']').ok_or_else(|| format!("unclosed `[` in `{key}`"))?;
            let idx = rest[1..close]
                .parse::<usize>()
                .map_err(|_| format!("array index in `{key}` must be a non-negative integer"))?;
            parts.push(KeyPart::Index(idx));
            rest = &rest[close + 1..];
            if !rest.is_empty() && !rest.starts_with('[') {
                return Err(format!("unexpected `{rest}` in `{key}`"));
            }
        }
    }
    Ok(parts)
}

/// Applies `key=value` to `table`, checking the key against the reference
/// (default) scenario; returns the key.
pub(crate) fn apply_override(table: &mut toml::Table, reference: &toml::Table, arg: &str) -> Result<String> {
    let err = |message: String| Error::Override { arg: arg.to_string(), message };
    let (key, raw) =
        arg.split_once('=').ok_or_else(|| err("expected key=value, for example defense.v_max=8".into()))?;
    let key = key.trim();
    let raw = raw.trim();
    let value = match toml::from_str::<toml::Table>(&format!("v = {raw}")) {
        Ok(mut t) => t.remove("v").expect("parsed table has the key"),
        // A bare word is taken as a string, so `model=traditional` works without quotes.
        Err(_) => toml::Value::String(raw.to_string()),
    };
    let parts = parse_key(key).map_err(err)?;

    // Check the key against the reference scenario.
    let mut refv = reference;
    let mut ref_item: Option<&toml::Value> = None;
    for (n, part) in parts.iter().enumerate() {
        match part {
            KeyPart::Key(k) => {
                let t = match ref_item {
                    None => refv,
                    Some(toml::Value::Table(t)) => t,
                    Some(_) => return Err(err(format!("`{}` is not a table", key_prefix(&parts, n)))),
                };
                let item = t.get(*k).ok_or_else(|| {
                    let known: Vec<&str> = t.keys().map(String::as_str).collect();
                    err(format!("unknown key `{k}`; known keys here: {}", known.join(", ")))
                })?;
                refv = t;
                ref_item = Some(item);
            }
            KeyPart::Index(i) => match ref_item {
                Some(toml::Value::Array(a)) => {
                    // Arrays of fixed length (per-class values) are checked; open-ended ones (waypoints, snapshots) are not.
                    if let Some(first) = a.first() {
                        ref_item = Some(a.get(*i).unwrap_or(first));
                    }
                }
                _ => return Err(err(format!("`{}` is not an array", key_prefix(&parts, n)))),
            },
        }
    }

    // Insert into the document.
    let mut slot: &mut toml::Value = match &parts[0] {
        KeyPart::Key(k) => {
            if parts.len() == 1 {
                table.insert((*k).to_string(), value);
                return Ok(key.to_string());
            }
            let fill = match &parts[1] {
                KeyPart::Key(_) => toml::Value::Table(Default::default()),
                KeyPart::Index(_) => reference.get(*k).cloned().unwrap_or(toml::Value::Array(vec![])),
            };
            table.entry((*k).to_string()).or_insert(fill)
        }
        KeyPart::Index(_) => unreachable!("a key starts with a name"),
    };
    let mut ref_slot: Option<&toml::Value> = reference.get(match &parts[0] {
        KeyPart::Key(k) => *k,
        KeyPart::Index(_) => unreachable!(),
    });
    for (n, part) in parts.iter().enumerate().skip(1) {
        let last = n + 1 == parts.len();
        match part {
            KeyPart::Key(k) => {
                let t = slot
                    .as_table_mut()
                    .ok_or_else(|| err(format!("`{}` is not a table in the file", key_prefix(&parts, n))))?;
                ref_slot = ref_slot.and_then(|r| r.get(*k));
                if last {
                    t.insert((*k).to_string(), value);
                    return Ok(key.to_string());
                }
                let fill = ref_slot.cloned().unwrap_or(toml::Value::Table(Default::default()));
                slot = t.entry((*k).to_string()).or_insert(fill);
            }
            KeyPart::Index(i) => {
                let a = slot
                    .as_array_mut()
                    .ok_or_else(|| err(format!("`{}` is not an array in the file", key_prefix(&parts, n))))?;
                ref_slot = ref_slot.and_then(|r| r.get(*i));
                if *i >= a.len() {
                    return Err(err(format!(
                        "index {i} is past the end of `{}` (length {})",
                        key_prefix(&parts, n),
                        a.len()
                    )));
                }
                if last {
                    a[*i] = value;
                    return Ok(key.to_string());
                }
                slot = &mut a[*i];
            }
        }
    }
    unreachable!("the loop returns at the last key part")
}

/// Cuts the echoed argument and message of an override error.
fn clip_override(e: Error) -> Error {
    match e {
        Error::Override { arg, message } => {
            Error::Override { arg: input::clip_line(&arg), message: input::clip_message(&message) }
        }
        other => other,
    }
}

fn key_prefix(parts: &[KeyPart<'_>], n: usize) -> String {
    let mut s = String::new();
    for p in &parts[..n] {
        match p {
            KeyPart::Key(k) => {
                if !s.is_empty() {
                    s.push('.');
                }
                s.push_str(k);
            }
            KeyPart::Index(i) => s.push_str(&format!("[{i}]")),
        }
    }
    s
}
