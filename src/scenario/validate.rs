//! Checks of a scenario: every value against its declared range (the
//! declarations' [`Table::check`]) and the checks across fields, with errors
//! that name the file (or the flag that set the key) and the key.

use std::path::{Path, PathBuf};

use super::input;
use super::Scenario;
use crate::error::{Error, Result};
use crate::params::decl::{check_int, Table, Violation};
use crate::params::*;

impl Scenario {
    /// Checks every value against its allowed range. `overridden` lists the keys
    /// set on the command line, whose errors are attributed to `--set`.
    pub fn validate(&self, path: &Path, overridden: &[String]) -> Result<()> {
        let sources: Vec<(String, &'static str)> = overridden.iter().map(|k| (k.clone(), "--set")).collect();
        self.validate_from(path, &sources)
    }

    /// [`Scenario::validate`] with the flag (`--set`, `--steps`, ...) that set each overridden key.
    ///
    /// The ranges come from the declarations (`param_table!`, src/params.rs);
    /// what follows them here is what a range cannot say: the name's rule, the
    /// threat groups, the checks across fields and the neighbour grid's reach.
    pub(super) fn validate_from(&self, path: &Path, overridden: &[(String, &'static str)]) -> Result<()> {
        let c = Checker { path, overridden };
        if let Err(why) = input::check_name(&self.name) {
            let allowed = format!("{} ({why}; without `name`, the file's stem is used)", input::NAME_RULE);
            return Err(c.invalid("name", &input::show_name(&self.name), &allowed));
        }
        self.check("").map_err(|v| c.violation(v))?;
        let d = &self.defense;
        if d.total() == 0 {
            return Err(c.invalid("defense.counts", &format!("{:?}", d.counts), "at least one defense agent"));
        }
        // The stability bounds (explicit damping, the skin spring) are warnings,
        // not refusals: see `crate::guard::stability_warnings`.
        self.check_threat_groups(&c)?;
        self.check_obstacles(&c)?;
        self.check_across(&c)
    }

    /// Each `[[obstacles]]` table: its declared ranges, exactly its shape's
    /// keys, a shape of the scenario's dimension, and no degenerate shape (a
    /// wall of two distinct ends, a strictly convex polygon, a box with
    /// `min < max`). A message names `obstacles[i].key`.
    fn check_obstacles(&self, c: &Checker<'_>) -> Result<()> {
        for (i, o) in self.obstacles.iter().enumerate() {
            let key = |k: &str| format!("obstacles[{i}].{k}");
            o.check(&format!("obstacles[{i}]")).map_err(|v| c.violation(v))?;
            let (name, want) = (o.shape.name(), o.shape.keys());
            if !o.shape.in_space() && self.dim == 3 {
                return Err(c.invalid(
                    &key("shape"),
                    &format!("{name:?}"),
                    "\"disc\" (a ball) or \"box\" where dim = 3 (segments and polygons are planar)",
                ));
            }
            let written = o.written();
            if let Some(k) = written.iter().find(|k| !want.contains(k)) {
                let allowed = format!("absent: a {name} takes {} (besides `shape`)", want.join(" and "));
                return Err(c.invalid(&key(k), "a value", &allowed));
            }
            if let Some(k) = want.iter().find(|k| !written.contains(k)) {
                let allowed = format!("a value: a {name} takes {}", want.join(" and "));
                return Err(c.invalid(&key(k), "absent", &allowed));
            }
            if let (Some(a), Some(b)) = (o.a, o.b) {
                if a == b {
                    return Err(c.invalid(&key("b"), &format!("{:?}", b.as_slice()), "a point other than `a`"));
                }
            }
            if let (Some(lo), Some(hi)) = (o.min, o.max) {
                if let Some(d) = (0..lo.dim()).find(|&d| lo[d].partial_cmp(&hi[d]) != Some(std::cmp::Ordering::Less)) {
                    let allowed = format!("above `min` in every component (component {d}: {} <= {})", hi[d], lo[d]);
                    return Err(c.invalid(&key("max"), &format!("{:?}", hi.as_slice()), &allowed));
                }
            }
            if let Some(v) = &o.vertices {
                if let Err(why) = convex(v) {
                    let shown =
                        input::clip_message(&format!("{:?}", v.iter().map(|p| p.as_slice()).collect::<Vec<_>>()));
                    return Err(c.invalid(&key("vertices"), &shown, &format!("a strictly convex polygon ({why})")));
                }
            }
        }
        Ok(())
    }

    /// `[threat]` or each `[[threats]]` table (`threats[g].key` in messages).
    fn check_threat_groups(&self, c: &Checker<'_>) -> Result<()> {
        if self.threats.len() > MAX_THREAT_GROUPS {
            let n = self.threats.len().to_string();
            return Err(c.invalid("threats", &n, &format!("at most {MAX_THREAT_GROUPS} [[threats]] tables")));
        }
        if !self.threats.is_empty() && self.threat != ThreatParams::default() {
            let allowed = "either one [threat] table or [[threats]] tables";
            return Err(c.invalid("threat", "[threat] with [[threats]]", allowed));
        }
        for (g, t) in self.threat_groups().iter().enumerate() {
            let k = self.threat_key(g);
            t.check(&k).map_err(|v| c.violation(v))?;
            if t.waypoints.is_empty() {
                return Err(c.invalid(&format!("{k}.waypoints"), "[]", "at least one waypoint [x, y]"));
            }
        }
        Ok(())
    }

    /// The metric weights' sum, the neighbour grid's reach and the snapshot steps.
    fn check_across(&self, c: &Checker<'_>) -> Result<()> {
        let m = &self.metrics;
        if (m.w_radial + m.w_angular - 1.0).abs() > 1e-6 {
            return Err(c.invalid(
                "metrics.w_angular",
                &m.w_angular.to_string(),
                &format!("1 - metrics.w_radial = {} (the weights sum to 1)", 1.0 - m.w_radial),
            ));
        }
        let g = &self.grid;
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
        for (i, &s) in self.output.snapshots.iter().enumerate() {
            c.int(&format!("output.snapshots[{i}]"), s as f64, 0.0, self.steps as f64)?;
        }
        Ok(())
    }
}

/// Whether the polygon `v` (in order around it, either way) is strictly
/// convex: at least 3 vertices, every turn the same way and none straight,
/// and one turn around in all (no star). The reason when not.
fn convex(v: &[Point]) -> std::result::Result<(), String> {
    let n = v.len();
    if n < 3 {
        return Err(format!("at least 3 vertices; this one has {n}"));
    }
    let (mut sign, mut turning) = (0.0f64, 0.0f64);
    for i in 0..n {
        let (p, q, r) = (v[i], v[(i + 1) % n], v[(i + 2) % n]);
        let (ex, ey) = (q[0] as f64 - p[0] as f64, q[1] as f64 - p[1] as f64);
        let (fx, fy) = (r[0] as f64 - q[0] as f64, r[1] as f64 - q[1] as f64);
        let cross = ex * fy - ey * fx;
        if cross == 0.0 || (ex == 0.0 && ey == 0.0) {
            return Err(format!("vertices {} to {} are in a line or repeated", i, (i + 2) % n));
        }
        if sign != 0.0 && cross.signum() != sign {
            return Err(format!("it turns the other way at vertex {}", (i + 1) % n));
        }
        sign = cross.signum();
        turning += cross.atan2(ex * fx + ey * fy);
    }
    if (turning.abs() - std::f64::consts::TAU).abs() > 1e-6 {
        return Err(format!("it winds {:.0} times around (a star)", turning.abs() / std::f64::consts::TAU));
    }
    Ok(())
}

/// Produces range errors that name the file (or `--set`) and the key.
pub(super) struct Checker<'a> {
    /// The file the scenario came from.
    pub(super) path: &'a Path,
    /// Keys set on the command line, each with its flag (the last one wins).
    pub(super) overridden: &'a [(String, &'static str)],
}

impl Checker<'_> {
    pub(super) fn invalid(&self, key: &str, value: &str, allowed: &str) -> Error {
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

    /// The error of a declared range that a value left.
    pub(super) fn violation(&self, v: Violation) -> Error {
        self.invalid(&v.key, &v.value, &v.allowed)
    }

    pub(super) fn int(&self, key: &str, v: f64, lo: f64, hi: f64) -> Result<()> {
        check_int(key, v, lo, hi).map_err(|v| self.violation(v))
    }
}
