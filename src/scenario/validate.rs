//! Range checks of a scenario: every value against its allowed interval, with
//! errors that name the file (or the flag that set the key) and the key.

use std::path::{Path, PathBuf};

use super::input;
use super::Scenario;
use crate::error::{Error, Result};
use crate::params::*;

impl Scenario {
    /// Checks every value against its allowed range. `overridden` lists the keys
    /// set on the command line, whose errors are attributed to `--set`.
    pub fn validate(&self, path: &Path, overridden: &[String]) -> Result<()> {
        let sources: Vec<(String, &'static str)> = overridden.iter().map(|k| (k.clone(), "--set")).collect();
        self.validate_from(path, &sources)
    }

    /// [`Scenario::validate`] with the flag (`--set`, `--steps`, ...) that set each overridden key.
    pub(super) fn validate_from(&self, path: &Path, overridden: &[(String, &'static str)]) -> Result<()> {
        let c = Checker { path, overridden };
        if let Err(why) = input::check_name(&self.name) {
            let allowed = format!("{} ({why}; without `name`, the file's stem is used)", input::NAME_RULE);
            return Err(c.invalid("name", &input::show_name(&self.name), &allowed));
        }
        c.int("steps", self.steps as f64, 1.0, 1e8)?;
        c.real("dt", self.dt, Lo::Open(0.0), Hi::Closed(1.0))?;
        self.check_defense(&c)?;
        self.check_response_and_threat(&c)?;
        self.check_placement_to_output(&c)
    }

    /// The `defense` and `skin` tables.
    fn check_defense(&self, c: &Checker<'_>) -> Result<()> {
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
        Ok(())
    }

    /// The `response` and `threat` tables.
    fn check_response_and_threat(&self, c: &Checker<'_>) -> Result<()> {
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
        c.int("response.cluster_gap", r.cluster_gap as f64, 1.0, (CLUSTER_BINS / 2) as f64)?;
        c.int("response.max_clusters", r.max_clusters as f64, 1.0, MAX_CLUSTERS as f64)?;

        self.check_threat_groups(c)?;
        c.law("traditional.law", &self.traditional.law)?;
        Ok(())
    }

    /// The `placement`, `metrics`, `grid`, `render` and `output` tables.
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
            c.int(&format!("{k}.count"), t.count as f64, 0.0, 5e7)?;
            c.real(&format!("{k}.mass"), t.mass, Lo::Open(0.0), Hi::Open(1e6))?;
            c.real(&format!("{k}.v_max"), t.v_max, Lo::Closed(0.0), Hi::Open(1e6))?;
            c.real(&format!("{k}.d"), t.d, Lo::Open(0.0), Hi::Open(1e6))?;
            c.real(&format!("{k}.r"), t.r, Lo::Open(t.d), Hi::Open(1e6))?;
            c.real(&format!("{k}.leader_speed"), t.leader_speed, Lo::Closed(0.0), Hi::Open(1e6))?;
            c.int(&format!("{k}.start_step"), t.start_step as f64, 0.0, 1e9)?;
            c.real(&format!("{k}.swarm_behind"), t.swarm_behind, Lo::Closed(0.0), Hi::Open(1e7))?;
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
        Ok(())
    }

    fn check_placement_to_output(&self, c: &Checker<'_>) -> Result<()> {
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

    pub(super) fn int(&self, key: &str, v: f64, lo: f64, hi: f64) -> Result<()> {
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
