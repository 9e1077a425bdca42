//! The fronts sweep (issue 13): a base scenario with two threat groups, the
//! angle between their approach directions and the threat analysis
//! (`response.analysis`) swept, several seeds per point, the defense metrics
//! DSR, CAIP and DRUR of each run. The angle is applied by rotating threat
//! group 1's waypoints (its placement follows its first waypoint) about the
//! defense leader's start position `q_d` (`defense.leader_position`) so that
//! group 1's first waypoint lies `angle` degrees counter-clockwise of group
//! 0's, both seen from `q_d`; group 0 stays. The runs are one ensemble, as
//! the robustness sweep's ([`super::run_points_until`]).

use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};

use super::{drive_to_dir, fnv1a64, scenario_hash, EnsembleRun, SweepManifest, SweepOrigin, SweepSpec};
use crate::error::{Error, Result};
use crate::interrupt::Interrupt;
use crate::params::{Analysis, Point};
use crate::run::{simulate_members, BackendChoice, Engine};
use crate::scenario::Scenario;

/// A fronts sweep file.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct FrontsFile {
    /// Base scenario (exactly two `[[threats]]` groups), relative to the sweep file.
    pub scenario: PathBuf,
    /// Overrides applied to the base scenario (`key=value`, as `--set`).
    #[serde(default)]
    pub overrides: Vec<String>,
    /// Angles in degrees, in [0, 180], between group 0's and group 1's approach directions.
    pub angle: Vec<f32>,
    /// Threat analyses (`response.analysis`).
    pub analysis: Vec<Analysis>,
    /// Seeds per point.
    pub seeds: Vec<u64>,
}

/// One run of the fronts sweep.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct FrontsPoint {
    /// Index in the sweep's fixed order (angle, analysis, seed).
    pub index: usize,
    /// Angle between the two groups' approach directions, degrees.
    pub angle: f32,
    /// The threat analysis.
    pub analysis: Analysis,
    /// Seed.
    pub seed: u64,
}

/// The result of one run of the fronts sweep.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct FrontsRow {
    /// The run.
    pub point: FrontsPoint,
    /// DSR at the end of the run: steps without core intrusion / steps.
    pub dsr: f32,
    /// CAIP at the end of the run: steps with core intrusion / steps.
    pub caip: f32,
    /// DRUR at the last step.
    pub drur: f32,
    /// DRUR averaged over every step of the run.
    pub drur_avg: f32,
    /// Per threat group, the first step it was perceived (None: never).
    pub first_detected: [Option<u32>; 2],
    /// Per threat group, the steps with at least one of its threats inside the core radius.
    pub core_steps: [u32; 2],
}

/// A loaded fronts sweep: the file, the base scenario and every point.
pub struct FrontsSweep {
    /// The sweep file as read.
    pub file: FrontsFile,
    /// The base scenario (with the overrides).
    pub base: Scenario,
    /// The runs, in the fixed order.
    pub points: Vec<FrontsPoint>,
    /// FNV-1a 64 hash of the sweep file's bytes.
    pub sweep_hash: u64,
    /// [`scenario_hash`] of the resolved base scenario.
    pub base_hash: u64,
    /// Overlays merged over the base scenario (recorded in the manifest).
    pub overlays: Vec<PathBuf>,
}

/// Whether a sweep file's text is a fronts sweep (it has `angle` or `analysis` at the top level).
pub fn is_fronts(text: &str) -> bool {
    toml::from_str::<toml::Table>(text).is_ok_and(|t| t.contains_key("angle") || t.contains_key("analysis"))
}

/// The runs of a fronts sweep file in its fixed order: every angle, every analysis, every seed.
pub fn fronts_points(f: &FrontsFile) -> Vec<FrontsPoint> {
    let mut points = Vec::with_capacity(f.angle.len() * f.analysis.len() * f.seeds.len());
    for &angle in &f.angle {
        for &analysis in &f.analysis {
            for &seed in &f.seeds {
                points.push(FrontsPoint { index: points.len(), angle, analysis, seed });
            }
        }
    }
    points
}

/// Azimuth (radians) of a point about `c`.
fn azimuth(p: Point, c: Point) -> f64 {
    (p[1] as f64 - c[1] as f64).atan2(p[0] as f64 - c[0] as f64)
}

/// Rotates threat group 1's waypoints about `q_d` so that its first waypoint
/// lies `angle` degrees counter-clockwise of group 0's first waypoint, seen
/// from `q_d` (each waypoint keeps its distance to `q_d`). The scenario must
/// have two groups ([`FrontsSweep::from_toml`] checks it). In 3-D the rotation
/// is about the vertical axis through `q_d` (heights unchanged).
pub fn rotate_group_1(sc: &mut Scenario, angle: f32) {
    let q = sc.defense.leader_position;
    let a0 = azimuth(sc.threats[0].waypoints[0], q);
    let a1 = azimuth(sc.threats[1].waypoints[0], q);
    let (s, c) = (a0 + (angle as f64).to_radians() - a1).sin_cos();
    for w in sc.threats[1].waypoints.iter_mut() {
        let (x, y) = (w[0] as f64 - q[0] as f64, w[1] as f64 - q[1] as f64);
        (w[0], w[1]) = ((q[0] as f64 + c * x - s * y) as f32, (q[1] as f64 + s * x + c * y) as f32);
    }
}

/// The scenario of one fronts sweep point: the seed, group 1 rotated to the
/// angle, the analysis set, no snapshots.
pub fn fronts_point_scenario(base: &Scenario, p: &FrontsPoint) -> Scenario {
    let mut sc = base.clone();
    sc.seed = p.seed;
    rotate_group_1(&mut sc, p.angle);
    sc.response.analysis = p.analysis;
    sc.output.snapshots.clear();
    sc
}

/// The name of an analysis as sweep files and CSV columns write it.
pub fn analysis_name(a: Analysis) -> &'static str {
    match a {
        Analysis::Single => "single",
        Analysis::Clustered => "clustered",
    }
}

/// Checks a fronts sweep file's axes and its base scenario (`base_path` names it).
fn check(f: &FrontsFile, path: &Path, base: &Scenario, base_path: &Path) -> Result<()> {
    let invalid = |key: &str, value: String, allowed: &str| Error::Invalid {
        path: path.to_path_buf(),
        key: key.into(),
        value,
        allowed: allowed.into(),
    };
    if f.angle.is_empty() || f.analysis.is_empty() || f.seeds.is_empty() {
        return Err(invalid("angle / analysis / seeds", "[]".into(), "non-empty lists"));
    }
    crate::sweep::check_distinct(path, "angle", &f.angle)?;
    crate::sweep::check_distinct(path, "analysis", &f.analysis)?;
    crate::sweep::check_distinct(path, "seeds", &f.seeds)?;
    for (i, a) in f.angle.iter().enumerate() {
        if !(a.is_finite() && (0.0..=180.0).contains(a)) {
            return Err(invalid(&format!("angle[{i}]"), a.to_string(), "degrees in [0, 180]"));
        }
        if f.angle[..i].contains(a) {
            return Err(invalid(&format!("angle[{i}]"), a.to_string(), "distinct angles"));
        }
    }
    for (i, a) in f.analysis.iter().enumerate() {
        if f.analysis[..i].contains(a) {
            return Err(invalid(&format!("analysis[{i}]"), analysis_name(*a).into(), "distinct analyses"));
        }
    }
    // `threats` empty: the one group `[threat]`.
    let groups = base.threat_groups().len();
    if base.threats.len() != 2 {
        return Err(invalid(
            "scenario",
            format!("{} ({groups} threat group{})", base_path.display(), if groups == 1 { "" } else { "s" }),
            "a base scenario with exactly 2 [[threats]] groups (the angle is between their approach directions)",
        ));
    }
    let q = base.defense.leader_position;
    for (g, t) in base.threats.iter().enumerate() {
        let w = t.waypoints[0];
        if w == q {
            return Err(Error::Invalid {
                path: base_path.to_path_buf(),
                key: format!("threats[{g}].waypoints[0]"),
                value: format!("{w:?}"),
                allowed: "a first waypoint away from defense.leader_position, which gives the group's approach \
                          direction in a fronts sweep"
                    .into(),
            });
        }
    }
    Ok(())
}

impl FrontsSweep {
    /// Reads a fronts sweep file and its base scenario (relative to the sweep
    /// file) with `overlays` merged over the base scenario and `extra`
    /// overrides applied after the sweep file's own.
    pub fn load_with(path: &Path, overlays: &[PathBuf], extra: &[String]) -> Result<Self> {
        let text = crate::infile::read_toml_text(path)?;
        let dir = path.parent().unwrap_or(Path::new(".")).to_path_buf();
        let mut sw = Self::from_toml(&text, path, |base: &Path, overrides: &[String]| {
            let p = dir.join(base);
            let all: Vec<String> = overrides.iter().chain(extra).cloned().collect();
            Ok((Scenario::load_overlaid(&p, overlays, &all)?, p))
        })?;
        sw.overlays = overlays.to_vec();
        Ok(sw)
    }

    /// Parses a fronts sweep file's text (`path` names it in messages);
    /// `load_base` resolves its `scenario` with the overrides.
    pub fn from_toml(
        text: &str,
        path: &Path,
        load_base: impl FnOnce(&Path, &[String]) -> Result<(Scenario, PathBuf)>,
    ) -> Result<Self> {
        let f: FrontsFile = toml::from_str(text)
            .map_err(|e| Error::Parse { path: path.to_path_buf(), message: e.to_string().trim_end().to_string() })?;
        let (base, base_path) = load_base(&f.scenario, &f.overrides)?;
        check(&f, path, &base, &base_path)?;
        let points = fronts_points(&f);
        for p in &points {
            fronts_point_scenario(&base, p).validate(&base_path, &[])?;
        }
        let base_hash = scenario_hash(&base);
        Ok(FrontsSweep { file: f, base, points, sweep_hash: fnv1a64(text.as_bytes()), base_hash, overlays: Vec::new() })
    }

    /// What the manifest records of this sweep.
    pub fn origin(&self) -> SweepOrigin<'_> {
        SweepOrigin {
            spec: SweepSpec::Fronts(self.file.clone()),
            sweep_hash: self.sweep_hash,
            base_hash: self.base_hash,
            overlays: &self.overlays,
            base: &self.base,
        }
    }
}

/// Per member, what the fronts rows add up over the steps.
#[derive(Clone, Copy, Default)]
struct Tally {
    drur_sum: f64,
    steps: u32,
    core_steps: [u32; 2],
}

/// Runs `points` of the fronts sweep as one ensemble on `backend`, stopping
/// after the current step once `interrupt` is set.
pub fn run_fronts_until(
    base: &Scenario,
    points: &[FrontsPoint],
    backend: BackendChoice,
    interrupt: Option<&Interrupt>,
) -> Result<EnsembleRun<FrontsRow>> {
    let members: Vec<Scenario> = points.iter().map(|p| fronts_point_scenario(base, p)).collect();
    if members.is_empty() {
        return Ok(EnsembleRun { rows: Vec::new(), backend: "cpu", steps_completed: 0, interrupted: None });
    }
    let (mut engine, note) = Engine::ensemble(&members, backend)?;
    if let Some(n) = note {
        crate::progress::note_once("backend", &n);
    }
    let mut tally = vec![Tally::default(); members.len()];
    let mut interrupted = None;
    let bar =
        crate::progress::Progress::new(base.steps as u64, "steps", &format!("fronts sweep of {} runs", members.len()));
    let summaries = simulate_members(&members, &mut engine, |ms, _| {
        bar.inc(1);
        for (t, m) in tally.iter_mut().zip(ms) {
            t.drur_sum += m.drur as f64;
            t.steps += 1;
            for (c, &n) in t.core_steps.iter_mut().zip(&m.groups.core) {
                *c += u32::from(n > 0);
            }
        }
        interrupted = crate::interrupt::requested(interrupt);
        interrupted.is_none()
    })
    .map_err(|e| {
        crate::guard::describe_member(e, |m| {
            let p = &points[m];
            format!(
                "fronts sweep point angle = {}, analysis = {}, seed = {}",
                p.angle,
                analysis_name(p.analysis),
                p.seed
            )
        })
    })?;
    let steps_completed = engine.step_index();
    if steps_completed >= base.steps {
        interrupted = None;
    }
    let rows = points
        .iter()
        .zip(summaries)
        .zip(&tally)
        .map(|((p, s), t)| FrontsRow {
            point: *p,
            dsr: s.last.dsr,
            caip: s.last.caip,
            drur: s.last.drur,
            drur_avg: if t.steps == 0 { 0.0 } else { (t.drur_sum / t.steps as f64) as f32 },
            first_detected: [s.last.groups.first_detected[0], s.last.groups.first_detected[1]],
            core_steps: t.core_steps,
        })
        .collect();
    Ok(EnsembleRun { rows, backend: engine.backend(), steps_completed, interrupted })
}

/// Runs the whole fronts sweep (`shard` None) or shard `(i, n)` of it into
/// `dir` (which must exist), as [`super::run_sweep_to_dir`] does for the robustness sweep.
pub fn run_fronts_to_dir(
    sw: &FrontsSweep,
    sweep_file: &Path,
    dir: &Path,
    shard: Option<(usize, usize)>,
    backend: BackendChoice,
    interrupt: Option<&Interrupt>,
) -> Result<EnsembleRun<FrontsRow>> {
    let points: Vec<FrontsPoint> = match shard {
        Some((i, n)) => sw.points.iter().filter(|p| p.index % n == i).copied().collect(),
        None => sw.points.clone(),
    };
    let m = SweepManifest::start_of(sw.origin(), sweep_file, shard);
    drive_to_dir(m, dir, shard, || run_fronts_until(&sw.base, &points, backend, interrupt), super::write_fronts_outputs)
}
