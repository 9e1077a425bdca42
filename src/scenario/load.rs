//! Loading a scenario: the file, its overlays, `--set` and the flags, merged,
//! deserialized, scaled (`scale.agents`) and validated.

use std::path::{Path, PathBuf};

use super::input;
use super::keys::{apply_override, clip_override, parse_partial, with_line};
use super::validate::Checker;
use super::{Overrides, Scenario};
use crate::error::{Error, Result};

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
        let text = crate::infile::read_toml_text(path)?;
        Self::from_toml_overlaid(&text, path, overrides)
    }

    /// [`Scenario::load_with`] of a scenario's text (`path` names it in
    /// messages): the overlays (files) merge over it, then `--set` and the flags.
    pub fn from_toml_overlaid(text: &str, path: &Path, overrides: &Overrides) -> Result<(Self, Vec<String>)> {
        if overrides.overlays.is_empty() {
            return Self::from_toml_with(text, path, overrides);
        }
        let mut table = parse_partial(text, path)?;
        let mut layers = Vec::with_capacity(overrides.overlays.len());
        for o in &overrides.overlays {
            let otext = crate::infile::read_toml_text(o)?;
            crate::scenario::overlay::merge(&mut table, parse_partial(&otext, o)?);
            layers.push((o.as_path(), otext));
        }
        let merged = toml::to_string(&table)
            .map_err(|e| Error::Parse { path: path.to_path_buf(), message: format!("merging the overlays: {e}") })?;
        Self::from_toml_located(&merged, path, overrides, &|e| {
            crate::scenario::overlay::attribute(e, path, text, &layers)
        })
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
        // The shapes serde would cut silently, on the file as written (its own parse
        // errors are left to the typed pass below, which gives line and column).
        if let Ok(table) = toml::from_str::<toml::Table>(text) {
            check_point_shapes(&table, &Checker { path, overridden: &[] }).map_err(locate)?;
        }
        // First pass on the file alone: the parser's errors carry line and column.
        let mut scenario: Scenario = toml::from_str(text).map_err(parse_err)?;
        let mut sources: Vec<(String, &'static str)> = Vec::new();
        if !ov.set.is_empty() {
            let mut table: toml::Table = toml::from_str(text).map_err(parse_err)?;
            let reference = input::reference_table();
            for arg in &ov.set {
                sources.push((apply_override(&mut table, &reference, arg).map_err(clip_override)?, "--set"));
            }
            check_point_shapes(&table, &Checker { path, overridden: &sources })?;
            scenario = toml::Value::Table(table).try_into().map_err(|e: toml::de::Error| {
                clip_override(Error::Override { arg: ov.set.join(" "), message: e.message().to_string() })
            })?;
        }
        // The points not written take their default's components: a 3-D
        // scenario's defaults get z = 0, so the scenario reads back as written.
        if scenario.dim == 3 {
            scenario.set_point_dims(3);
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
        c.int("scale.agents", n as f64, 1.0, super::MAX_SCALE_AGENTS as f64)?;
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

    /// Gives every point of the scenario (waypoints, the defense leader's
    /// position and velocity, the camera centre) `n` components.
    pub fn set_point_dims(&mut self, n: usize) {
        let d = &mut self.defense;
        d.leader_position = d.leader_position.with_dim(n);
        d.leader_velocity = d.leader_velocity.with_dim(n);
        self.render.camera_center = self.render.camera_center.map(|c| c.with_dim(n));
        // The groups that run (an unused `[threat]` stays at its defaults, as validation requires).
        let groups: Vec<&mut crate::params::ThreatParams> =
            if self.threats.is_empty() { vec![&mut self.threat] } else { self.threats.iter_mut().collect() };
        for t in groups {
            t.waypoints.iter_mut().for_each(|w| *w = w.with_dim(n));
        }
    }

    /// Scales the scenario to about `n` agents in all (see [`ScaleParams`]).
    /// Idempotent: scaling to the current total changes nothing.
    pub fn scale_to(&mut self, n: usize) {
        let n0 = (self.n_defense() + self.n_threat()).max(1) as f64;
        let ratio = n as f64 / n0;
        if ratio == 1.0 {
            return;
        }
        // Constant density: lengths scale by (N / N0)^(1 / dim).
        let s = if self.dim == 3 { ratio.cbrt() as f32 } else { ratio.sqrt() as f32 };
        for c in self.defense.counts.iter_mut() {
            *c = (*c as f64 * ratio).round() as u32;
        }
        let q = self.defense.leader_position;
        let keep_gap = self.scale.threat_path == super::ThreatPath::KeepGap;
        // The defense's extent before scaling (its outer ring, or its initial scatter
        // where that is wider), growing by s. A `keep_gap` waypoint beyond the reach
        // (that extent plus the swarm's placement radius) keeps its distance beyond the
        // extent, so the leader starts as far from the defense as at the file's size;
        // and the swarm's disk, growing by s too, grows behind the first waypoint (its
        // `swarm_behind`), so that its front starts as far ahead of the leader, and as
        // far from the defense, as at the file's size. (Centred on the leader, the front
        // of a large swarm starts far ahead of it and falls back to it before it
        // advances: at 1e5 agents it lost some 270 length units to step 150, issue 19.)
        let extent = self.skin.r_target.iter().copied().fold(self.placement.defense_radius, f32::max);
        let radius = self.placement.threat_radius;
        let reach = extent + radius;
        // The groups that run: `[threat]`, or the `[[threats]]` tables (the unused
        // `[threat]` stays at its defaults, as validation requires).
        let groups: Vec<&mut crate::params::ThreatParams> =
            if self.threats.is_empty() { vec![&mut self.threat] } else { self.threats.iter_mut().collect() };
        for t in groups {
            t.count = (t.count as f64 * ratio).round() as u32;
            for (i, w) in t.waypoints.iter_mut().enumerate() {
                let dq: Vec<f32> = w.as_slice().iter().zip(q.as_slice()).map(|(w, q)| w - q).collect();
                let d = dq.iter().map(|x| x * x).reduce(|a, b| a + b).unwrap_or(0.0).sqrt();
                // Distance from q_d after scaling: times s within the reach; beyond it,
                // the extent's growth added to the distance (the gap stays).
                let beyond = keep_gap && d > reach;
                let f = if beyond { (d + extent * (s - 1.0)) / d } else { s };
                for (i, x) in w.as_mut_slice().iter_mut().enumerate() {
                    *x = q[i] + dq[i] * f;
                }
                if beyond && i == 0 {
                    t.swarm_behind += radius * (s - 1.0);
                } else if i == 0 {
                    t.swarm_behind *= s;
                }
            }
        }
        // The obstacles (issue 22) scale with the picture: every point about q_d, every size, by s.
        for o in &mut self.obstacles {
            o.scale_about(&q, s);
        }
        self.skin.r_target = self.skin.r_target.map(|r| r * s);
        self.skin.w_skin *= s;
        self.placement.defense_radius *= s;
        self.placement.threat_radius *= s;
        self.metrics.core_radius *= s;
        self.render.camera_width *= s;
        self.scale.agents = n as u64;
    }
}

/// Refuses a point (a waypoint in `[threat]` or a `[[threats]]` group,
/// `defense.leader_position`, `defense.leader_velocity`,
/// `render.camera_center`) whose number of components is not the scenario's
/// `dim` (2 unless written), naming the key (`threat.waypoints[2]`): a point of
/// space in a planar scenario, or a planar one in space, is a mistake the
/// typed pass cannot see. Other shapes (not an array, not numbers) are left to
/// the typed pass, whose messages say what was expected.
fn check_point_shapes(table: &toml::Table, c: &Checker) -> Result<()> {
    // A `dim` that is not 2 or 3 is the range check's to refuse; the shapes are
    // checked against 2 until then.
    let dim = match table.get("dim") {
        Some(toml::Value::Integer(3)) => 3,
        _ => 2,
    };
    fn of_table<'a>(
        points: &mut Vec<(String, &'a toml::Value)>,
        name: &str,
        t: Option<&'a toml::Value>,
        keys: &[&str],
    ) {
        if let Some(toml::Value::Table(t)) = t {
            for k in keys {
                if let Some(v) = t.get(*k) {
                    points.push((format!("{name}.{k}"), v));
                }
            }
            if let Some(toml::Value::Array(ws)) = t.get("waypoints") {
                points.extend(ws.iter().enumerate().map(|(i, w)| (format!("{name}.waypoints[{i}]"), w)));
            }
        }
    }
    let mut points = Vec::new();
    of_table(&mut points, "defense", table.get("defense"), &["leader_position", "leader_velocity"]);
    of_table(&mut points, "render", table.get("render"), &["camera_center"]);
    of_table(&mut points, "threat", table.get("threat"), &[]);
    if let Some(toml::Value::Array(a)) = table.get("threats") {
        for (g, v) in a.iter().enumerate() {
            of_table(&mut points, &format!("threats[{g}]"), Some(v), &[]);
        }
    }
    // The obstacles' points (issue 22): a polygon's vertices too.
    if let Some(toml::Value::Array(a)) = table.get("obstacles") {
        for (i, v) in a.iter().enumerate() {
            let name = format!("obstacles[{i}]");
            of_table(&mut points, &name, Some(v), &["center", "a", "b", "min", "max"]);
            if let Some(toml::Value::Array(vs)) = v.get("vertices") {
                points.extend(vs.iter().enumerate().map(|(j, w)| (format!("{name}.vertices[{j}]"), w)));
            }
        }
    }
    for (key, p) in points {
        if let toml::Value::Array(xs) = p {
            if xs.len() != dim {
                let (shape, space) =
                    if dim == 2 { ("[x, y]", "a point in the plane") } else { ("[x, y, z]", "a point in space") };
                return Err(c.invalid(
                    &key,
                    &input::clip_message(&p.to_string()),
                    &format!("exactly {dim} components {shape} ({space}, `dim = {dim}`); this one has {}", xs.len()),
                ));
            }
        }
    }
    Ok(())
}
