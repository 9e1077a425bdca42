//! `skinswarm sweep`: the paper's robustness analysis (MODEL.md section 7,
//! simulation 1): every d_k shifted by `delta_d` times `F_scale` scaled by a
//! factor, several seeds per point, LQI and CT of each run; a summary per
//! point; the two-panel plot of figure 3. The runs are one ensemble (every
//! run a member, in one set of buffers, stepped together); `--shard I/N` runs a deterministic share of
//! them and `sweep-merge` combines the shards into the same files as an
//! unsharded run.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};

use crate::error::{Error, Result};
use crate::run::{simulate_members, BackendChoice, Engine};
use crate::scenario::Scenario;

/// A sweep file.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SweepFile {
    /// Base scenario, relative to the sweep file.
    pub scenario: PathBuf,
    /// Overrides applied to the base scenario (`key=value`, as `--set`).
    #[serde(default)]
    pub overrides: Vec<String>,
    /// Integer shifts of every safety radius d_k.
    pub delta_d: Vec<i32>,
    /// Factors of F_scale.
    pub f_scale_factor: Vec<f32>,
    /// Seeds per point.
    pub seeds: Vec<u64>,
}

/// One run of the sweep.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SweepPoint {
    /// Index in the sweep's fixed order (delta, factor, seed).
    pub index: usize,
    /// Shift of every d_k.
    pub delta_d: i32,
    /// Factor of F_scale.
    pub f_scale_factor: f32,
    /// Seed.
    pub seed: u64,
}

/// The result of one run.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SweepRow {
    /// The run.
    pub point: SweepPoint,
    /// Final LQI.
    pub lqi: f32,
    /// Convergence time (None: never converged).
    pub ct: Option<u32>,
}

/// A loaded sweep: the file, the base scenario and every point.
pub struct Sweep {
    /// The sweep file as read.
    pub file: SweepFile,
    /// The base scenario (with the overrides).
    pub base: Scenario,
    /// The runs, in the fixed order.
    pub points: Vec<SweepPoint>,
    /// Overlays merged over the base scenario (recorded in the manifest).
    pub overlays: Vec<PathBuf>,
}

impl Sweep {
    /// Reads a sweep file and its base scenario.
    pub fn load(path: &Path) -> Result<Self> {
        Self::load_with(path, &[], &[])
    }

    /// Reads a sweep file and its base scenario with `overlays` merged over the
    /// base scenario and `extra` overrides applied after the sweep file's own.
    pub fn load_with(path: &Path, overlays: &[PathBuf], extra: &[String]) -> Result<Self> {
        let text = std::fs::read_to_string(path).map_err(|e| Error::io(path, "reading", e))?;
        let f: SweepFile = toml::from_str(&text)
            .map_err(|e| Error::Parse { path: path.to_path_buf(), message: e.to_string().trim_end().to_string() })?;
        let invalid = |key: &str, value: String, allowed: &str| Error::Invalid {
            path: path.to_path_buf(),
            key: key.into(),
            value,
            allowed: allowed.into(),
        };
        if f.delta_d.is_empty() || f.f_scale_factor.is_empty() || f.seeds.is_empty() {
            return Err(invalid("delta_d / f_scale_factor / seeds", "[]".into(), "non-empty lists"));
        }
        for (i, x) in f.f_scale_factor.iter().enumerate() {
            if !(x.is_finite() && *x > 0.0 && *x <= 10.0) {
                return Err(invalid(&format!("f_scale_factor[{i}]"), x.to_string(), "a finite number in (0, 10]"));
            }
        }
        let base_path = path.parent().unwrap_or(Path::new(".")).join(&f.scenario);
        let overrides: Vec<String> = f.overrides.iter().chain(extra).cloned().collect();
        let base = Scenario::load_with(&base_path, overlays, &overrides)?;
        let min_d = base.defense.safety_radius.iter().copied().fold(f32::INFINITY, f32::min);
        let mut points = Vec::new();
        for &delta_d in &f.delta_d {
            if min_d + delta_d as f32 <= 0.0 {
                return Err(invalid(
                    "delta_d",
                    delta_d.to_string(),
                    &format!("shifts that keep every d_k > 0 (smallest d_k is {min_d})"),
                ));
            }
            for &f_scale_factor in &f.f_scale_factor {
                for &seed in &f.seeds {
                    points.push(SweepPoint { index: points.len(), delta_d, f_scale_factor, seed });
                }
            }
        }
        // Every point must be a valid scenario (for example the damping stability bound).
        for p in &points {
            point_scenario(&base, p).validate(&base_path, &[])?;
        }
        Ok(Sweep { file: f, base, points, overlays: overlays.to_vec() })
    }
}

/// The scenario of one sweep point.
pub fn point_scenario(base: &Scenario, p: &SweepPoint) -> Scenario {
    let mut sc = base.clone();
    sc.seed = p.seed;
    for d in sc.defense.safety_radius.iter_mut() {
        *d += p.delta_d as f32;
    }
    sc.skin.f_scale *= p.f_scale_factor;
    sc.output.snapshots.clear();
    sc
}

/// Runs `points` as one ensemble on the CPU backend (members stepped together
/// on all cores, each bit-for-bit as if alone).
pub fn run_points(base: &Scenario, points: &[SweepPoint]) -> Vec<SweepRow> {
    run_points_on(base, points, BackendChoice::Cpu).expect("the CPU backend does not fail").0
}

/// Runs `points` as one ensemble on `backend` (one set of buffers; on the GPU,
/// one dispatch per pass and one readback per analysis stage for all members).
/// Also returns the backend that ran them.
pub fn run_points_on(
    base: &Scenario,
    points: &[SweepPoint],
    backend: BackendChoice,
) -> Result<(Vec<SweepRow>, &'static str)> {
    let members: Vec<Scenario> = points.iter().map(|p| point_scenario(base, p)).collect();
    if members.is_empty() {
        return Ok((Vec::new(), "cpu"));
    }
    let (mut engine, note) = Engine::ensemble(&members, backend)?;
    if let Some(n) = note {
        eprintln!("note: {n}");
    }
    let summaries = simulate_members(&members, &mut engine, |_, _| true)?;
    let rows = points.iter().zip(summaries).map(|(p, s)| SweepRow { point: *p, lqi: s.last.lqi, ct: s.ct }).collect();
    Ok((rows, engine.backend()))
}
/// Header of `sweep.csv`.
pub const SWEEP_HEADER: &str = "delta_d,f_scale_factor,seed,lqi,ct";
/// Header of `sweep_summary.csv`.
pub const SUMMARY_HEADER: &str = "delta_d,f_scale_factor,runs,lqi_mean,lqi_std,ct_mean,ct_std,converged";

fn row_line(r: &SweepRow) -> String {
    let ct = r.ct.map_or("never".to_string(), |c| c.to_string());
    format!("{},{},{},{},{}", r.point.delta_d, r.point.f_scale_factor, r.point.seed, r.lqi, ct)
}

/// Mean and population standard deviation.
fn mean_std(v: &[f64]) -> (f64, f64) {
    let n = v.len() as f64;
    let m = v.iter().sum::<f64>() / n;
    let var = v.iter().map(|x| (x - m) * (x - m)).sum::<f64>() / n;
    (m, var.sqrt())
}

/// Per-point summary of the runs: (delta_d, factor, runs, lqi mean/std, ct mean/std over converged runs, converged).
#[derive(Clone, Debug, PartialEq)]
pub struct PointSummary {
    /// Shift.
    pub delta_d: i32,
    /// Factor.
    pub f_scale_factor: f32,
    /// Runs.
    pub runs: usize,
    /// LQI mean and standard deviation.
    pub lqi: (f64, f64),
    /// CT mean and standard deviation over the runs that converged (None if none did).
    pub ct: Option<(f64, f64)>,
    /// Runs that converged.
    pub converged: usize,
}

/// Summaries of the rows, in the sweep's order of points.
pub fn summarize(rows: &[SweepRow]) -> Vec<PointSummary> {
    let mut groups: Vec<((i32, u32), Vec<&SweepRow>)> = Vec::new();
    for r in rows {
        let key = (r.point.delta_d, r.point.f_scale_factor.to_bits());
        match groups.iter_mut().find(|g| g.0 == key) {
            Some(g) => g.1.push(r),
            None => groups.push((key, vec![r])),
        }
    }
    groups
        .into_iter()
        .map(|(_, g)| {
            let lqi: Vec<f64> = g.iter().map(|r| r.lqi as f64).collect();
            let ct: Vec<f64> = g.iter().filter_map(|r| r.ct.map(|c| c as f64)).collect();
            PointSummary {
                delta_d: g[0].point.delta_d,
                f_scale_factor: g[0].point.f_scale_factor,
                runs: g.len(),
                lqi: mean_std(&lqi),
                ct: (!ct.is_empty()).then(|| mean_std(&ct)),
                converged: ct.len(),
            }
        })
        .collect()
}

/// Writes `sweep.csv`, `sweep_summary.csv` and `fig3_robustness.png` for a complete set of rows.
pub fn write_outputs(rows: &mut [SweepRow], dir: &Path) -> Result<()> {
    rows.sort_by_key(|r| r.point.index);
    let mut csv = String::from(SWEEP_HEADER);
    csv.push('\n');
    for r in rows.iter() {
        csv.push_str(&row_line(r));
        csv.push('\n');
    }
    crate::output::write_atomic(&dir.join("sweep.csv"), csv.as_bytes())?;
    let sums = summarize(rows);
    let mut s = String::from(SUMMARY_HEADER);
    s.push('\n');
    for p in &sums {
        let (cm, cs) = match p.ct {
            Some((m, sd)) => (format!("{m:.3}"), format!("{sd:.3}")),
            None => ("never".into(), "never".into()),
        };
        s.push_str(&format!(
            "{},{},{},{:.6},{:.6},{cm},{cs},{}\n",
            p.delta_d, p.f_scale_factor, p.runs, p.lqi.0, p.lqi.1, p.converged
        ));
    }
    crate::output::write_atomic(&dir.join("sweep_summary.csv"), s.as_bytes())?;
    crate::plots::plot_robustness(&sums, &dir.join("fig3_robustness.png"), (1100, 480))
}

/// What ran: the runs, their wall time and the backend (for the manifest).
#[derive(Clone, Copy, Debug)]
pub struct Ran {
    /// Runs simulated here.
    pub runs: usize,
    /// Wall time in seconds.
    pub secs: f64,
    /// Backend of the ensemble.
    pub backend: &'static str,
}

/// Writes the manifest of a sweep (or of one shard) as `name` in `dir`: the
/// sweep file, the resolved base scenario, the build and the timing.
pub fn write_manifest(
    sw: &Sweep,
    sweep_file: &Path,
    dir: &Path,
    name: &str,
    shard: Option<(usize, usize)>,
    ran: Ran,
) -> Result<()> {
    let Ran { runs, secs, backend } = ran;
    #[derive(Serialize)]
    struct Manifest<'a> {
        sweep_file: String,
        sweep: &'a SweepFile,
        overlays: Vec<String>,
        base_scenario: &'a Scenario,
        points: usize,
        runs_here: usize,
        shard: Option<String>,
        backend: &'static str,
        threads: usize,
        crate_version: &'static str,
        git_commit: &'static str,
        wall_time_s: f64,
    }
    let m = Manifest {
        sweep_file: sweep_file.display().to_string(),
        sweep: &sw.file,
        overlays: sw.overlays.iter().map(|p| p.display().to_string()).collect(),
        base_scenario: &sw.base,
        points: sw.points.len(),
        runs_here: runs,
        shard: shard.map(|(i, n)| format!("{i}/{n}")),
        backend,
        threads: rayon::current_num_threads(),
        crate_version: env!("CARGO_PKG_VERSION"),
        git_commit: env!("SKINSWARM_GIT_COMMIT"),
        wall_time_s: secs,
    };
    let text = serde_json::to_string_pretty(&m).expect("manifest serializes");
    crate::output::write_atomic(&dir.join(name), text.as_bytes())
}

/// Parses `I/N` (0 <= I < N).
pub fn parse_shard(s: &str) -> Result<(usize, usize)> {
    let bad = || Error::BadOption {
        option: "--shard",
        message: format!("`{s}`: expected I/N with integers 0 <= I < N, e.g. 0/4"),
    };
    let (i, n) = s.split_once('/').ok_or_else(bad)?;
    let (i, n): (usize, usize) = (i.trim().parse().map_err(|_| bad())?, n.trim().parse().map_err(|_| bad())?);
    if n == 0 || i >= n {
        return Err(bad());
    }
    Ok((i, n))
}

/// The points of shard `i` of `n` (every n-th point, starting at i).
pub fn shard_points(points: &[SweepPoint], i: usize, n: usize) -> Vec<SweepPoint> {
    points.iter().filter(|p| p.index % n == i).copied().collect()
}

/// File name of a shard's partial results.
pub fn part_name(i: usize, n: usize) -> String {
    format!("sweep.part-{i}-of-{n}.csv")
}

/// Writes a shard's rows (with their point indices) to its part file.
pub fn write_part(rows: &[SweepRow], dir: &Path, i: usize, n: usize, total: usize) -> Result<PathBuf> {
    let mut s = format!("# skinswarm sweep part {i} of {n}, {total} points\nindex,{SWEEP_HEADER}\n");
    for r in rows {
        s.push_str(&format!("{},{}\n", r.point.index, row_line(r)));
    }
    let path = dir.join(part_name(i, n));
    crate::output::write_atomic(&path, s.as_bytes())?;
    Ok(path)
}

/// Reads every part file in `dir`, checks that the shards are complete and
/// consistent, and writes the same outputs as an unsharded sweep.
pub fn merge(dir: &Path) -> Result<usize> {
    let mut parts: BTreeMap<usize, (usize, usize, PathBuf)> = BTreeMap::new();
    let entries = std::fs::read_dir(dir).map_err(|e| Error::io(dir, "listing", e))?;
    for e in entries {
        let p = e.map_err(|e| Error::io(dir, "listing", e))?.path();
        let name = p.file_name().unwrap_or_default().to_string_lossy().into_owned();
        if let Some(rest) = name.strip_prefix("sweep.part-").and_then(|r| r.strip_suffix(".csv")) {
            if let Some((i, n)) = rest.split_once("-of-") {
                if let (Ok(i), Ok(n)) = (i.parse::<usize>(), n.parse::<usize>()) {
                    parts.insert(i, (i, n, p.clone()));
                }
            }
        }
    }
    let bad = |m: String| Error::BadOption { option: "sweep-merge", message: m };
    let n = parts
        .values()
        .next()
        .map(|v| v.1)
        .ok_or_else(|| bad(format!("no sweep.part-*-of-*.csv files in {}", dir.display())))?;
    if parts.values().any(|v| v.1 != n) || parts.len() != n {
        let have: Vec<String> = parts.values().map(|v| format!("{}/{}", v.0, v.1)).collect();
        return Err(bad(format!("incomplete or mixed shards in {}: found {}", dir.display(), have.join(", "))));
    }
    let mut rows = Vec::new();
    let mut total = None;
    for (_, (_, _, path)) in parts {
        let text = std::fs::read_to_string(&path).map_err(|e| Error::io(&path, "reading", e))?;
        let mut lines = text.lines();
        let head = lines.next().unwrap_or_default();
        let t: usize = head
            .rsplit(", ")
            .next()
            .and_then(|x| x.strip_suffix(" points"))
            .and_then(|x| x.parse().ok())
            .ok_or_else(|| bad(format!("{}: not a sweep part file", path.display())))?;
        if *total.get_or_insert(t) != t {
            return Err(bad(format!("{}: the parts come from different sweeps", path.display())));
        }
        lines.next();
        for l in lines {
            let f: Vec<&str> = l.split(',').collect();
            let parse_err = || bad(format!("{}: bad row `{l}`", path.display()));
            if f.len() != 6 {
                return Err(parse_err());
            }
            rows.push(SweepRow {
                point: SweepPoint {
                    index: f[0].parse().map_err(|_| parse_err())?,
                    delta_d: f[1].parse().map_err(|_| parse_err())?,
                    f_scale_factor: f[2].parse().map_err(|_| parse_err())?,
                    seed: f[3].parse().map_err(|_| parse_err())?,
                },
                lqi: f[4].parse().map_err(|_| parse_err())?,
                ct: if f[5] == "never" { None } else { Some(f[5].parse().map_err(|_| parse_err())?) },
            });
        }
    }
    let total = total.unwrap_or(0);
    if rows.len() != total {
        return Err(bad(format!("the parts hold {} of the sweep's {total} runs", rows.len())));
    }
    write_outputs(&mut rows, dir)?;
    Ok(total)
}
