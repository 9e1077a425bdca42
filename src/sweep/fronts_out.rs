//! The files of a complete fronts sweep: `sweep.csv` (a row per run),
//! `sweep_summary.csv` (a row per point: angle and analysis, mean and
//! standard deviation over the seeds) and the plot `fronts_sweep.png` (DSR,
//! CAIP and DRUR against the angle, a line per analysis); the rows as part
//! files hold them; and the fronts figure of `skinswarm figures`.

use std::collections::BTreeMap;
use std::path::Path;

use super::fronts::{analysis_name, run_fronts_until, FrontsPoint, FrontsRow, FrontsSweep};
use super::outputs::mean_std;
use super::SweepSpec;
use crate::error::{Error, Result};
use crate::interrupt::Interrupt;
use crate::params::Analysis;
use crate::plots::{FrontsLine, FrontsStat};
use crate::run::BackendChoice;
use crate::sweep::shard::PartRow;

/// Header of a fronts sweep's `sweep.csv`.
pub const FRONTS_HEADER: &str =
    "angle,analysis,seed,dsr,caip,drur,drur_avg,first_detected_0,first_detected_1,core_steps_0,core_steps_1";
/// Header of a fronts sweep's `sweep_summary.csv`.
pub const FRONTS_SUMMARY_HEADER: &str = "angle,analysis,runs,dsr_mean,dsr_std,caip_mean,caip_std,drur_mean,drur_std,\
drur_avg_mean,drur_avg_std,detected_0,detected_1,first_detected_0_mean,first_detected_1_mean,core_steps_0_mean,\
core_steps_1_mean";
/// The plot a fronts sweep writes.
pub const FRONTS_PLOT: &str = "fronts_sweep.png";

/// `never` or the step.
fn step_or_never(s: Option<u32>) -> String {
    s.map_or("never".to_string(), |t| t.to_string())
}

impl PartRow for FrontsRow {
    type Point = FrontsPoint;

    fn header(_: &SweepSpec) -> String {
        FRONTS_HEADER.to_string()
    }

    fn points(spec: &SweepSpec) -> Option<Vec<FrontsPoint>> {
        match spec {
            SweepSpec::Fronts(f) => Some(super::fronts_points(f)),
            _ => None,
        }
    }

    fn index(&self) -> usize {
        self.point.index
    }

    fn line(&self) -> String {
        let p = &self.point;
        format!(
            "{},{},{},{},{},{},{},{},{},{},{}",
            p.angle,
            analysis_name(p.analysis),
            p.seed,
            self.dsr,
            self.caip,
            self.drur,
            self.drur_avg,
            step_or_never(self.first_detected[0]),
            step_or_never(self.first_detected[1]),
            self.core_steps[0],
            self.core_steps[1]
        )
    }

    fn parse(l: &str, steps: u32) -> std::result::Result<Self, String> {
        let f: Vec<&str> = l.split(',').collect();
        if f.len() != 12 {
            return Err(format!("`{l}` has {} columns, expected 12", f.len()));
        }
        let bad = |what: &str, v: &str| format!("{what} `{v}` is not valid");
        let frac = |k: usize, what: &str| -> std::result::Result<f32, String> {
            match f[k].parse::<f32>() {
                Ok(x) if (0.0..=1.0).contains(&x) => Ok(x),
                _ => Err(format!("{what} `{}` is not a number in [0, 1]", f[k])),
            }
        };
        let first = |k: usize| match f[k] {
            "never" => Ok(None),
            c => match c.parse::<u32>() {
                Ok(v) if (1..=steps).contains(&v) => Ok(Some(v)),
                _ => Err(format!("first_detected `{c}` is neither `never` nor a step in 1..={steps}")),
            },
        };
        let core = |k: usize| match f[k].parse::<u32>() {
            Ok(v) if v <= steps => Ok(v),
            _ => Err(format!("core_steps `{}` is not a count in 0..={steps}", f[k])),
        };
        let analysis = match f[2] {
            "single" => Analysis::Single,
            "clustered" => Analysis::Clustered,
            a => return Err(format!("analysis `{a}` is neither `single` nor `clustered`")),
        };
        Ok(FrontsRow {
            point: FrontsPoint {
                index: f[0].parse().map_err(|_| bad("index", f[0]))?,
                angle: f[1].parse().map_err(|_| bad("angle", f[1]))?,
                analysis,
                seed: f[3].parse().map_err(|_| bad("seed", f[3]))?,
            },
            dsr: frac(4, "dsr")?,
            caip: frac(5, "caip")?,
            drur: frac(6, "drur")?,
            drur_avg: frac(7, "drur_avg")?,
            first_detected: [first(8)?, first(9)?],
            core_steps: [core(10)?, core(11)?],
        })
    }

    fn mismatch(&self, p: &FrontsPoint) -> Option<String> {
        let q = &self.point;
        ((q.angle.to_bits(), q.analysis, q.seed) != (p.angle.to_bits(), p.analysis, p.seed)).then(|| {
            format!(
                "angle {}, analysis {}, seed {}; the sweep's run {} has {}, {}, {}",
                q.angle,
                analysis_name(q.analysis),
                q.seed,
                p.index,
                p.angle,
                analysis_name(p.analysis),
                p.seed
            )
        })
    }
}

/// One point (angle, analysis) of the fronts sweep over its seeds.
#[derive(Clone, Debug, PartialEq)]
pub struct FrontsSummary {
    /// Angle between the fronts, degrees.
    pub angle: f32,
    /// The threat analysis.
    pub analysis: Analysis,
    /// Runs (seeds).
    pub runs: usize,
    /// DSR mean and population standard deviation.
    pub dsr: (f64, f64),
    /// CAIP mean and standard deviation.
    pub caip: (f64, f64),
    /// Final DRUR mean and standard deviation.
    pub drur: (f64, f64),
    /// Run-averaged DRUR mean and standard deviation.
    pub drur_avg: (f64, f64),
    /// Per group, the runs in which it was detected.
    pub detected: [usize; 2],
    /// Per group, the mean first detection step over the runs that detected it.
    pub first_detected: [Option<f64>; 2],
    /// Per group, the mean number of steps with a core intrusion.
    pub core_steps: [f64; 2],
}

/// Summaries of the rows, in the sweep's order of points.
pub fn summarize_fronts(rows: &[FrontsRow]) -> Vec<FrontsSummary> {
    super::outputs::group_in_order(rows, |r| (r.point.angle.to_bits(), r.point.analysis))
        .into_iter()
        .map(|g| {
            let stat = |f: fn(&FrontsRow) -> f32| mean_std(&g.iter().map(|r| f(r) as f64).collect::<Vec<_>>());
            let firsts = |k: usize| g.iter().filter_map(|r| r.first_detected[k].map(f64::from)).collect::<Vec<_>>();
            let (f0, f1) = (firsts(0), firsts(1));
            let core = |k: usize| g.iter().map(|r| r.core_steps[k] as f64).sum::<f64>() / g.len() as f64;
            FrontsSummary {
                angle: g[0].point.angle,
                analysis: g[0].point.analysis,
                runs: g.len(),
                dsr: stat(|r| r.dsr),
                caip: stat(|r| r.caip),
                drur: stat(|r| r.drur),
                drur_avg: stat(|r| r.drur_avg),
                detected: [f0.len(), f1.len()],
                first_detected: [(!f0.is_empty()).then(|| mean_std(&f0).0), (!f1.is_empty()).then(|| mean_std(&f1).0)],
                core_steps: [core(0), core(1)],
            }
        })
        .collect()
}

/// One summary row of `sweep_summary.csv`.
fn summary_line(p: &FrontsSummary) -> String {
    let first = |x: Option<f64>| x.map_or("never".to_string(), |v| format!("{v:.3}"));
    format!(
        "{},{},{},{:.6},{:.6},{:.6},{:.6},{:.6},{:.6},{:.6},{:.6},{},{},{},{},{:.3},{:.3}",
        p.angle,
        analysis_name(p.analysis),
        p.runs,
        p.dsr.0,
        p.dsr.1,
        p.caip.0,
        p.caip.1,
        p.drur.0,
        p.drur.1,
        p.drur_avg.0,
        p.drur_avg.1,
        p.detected[0],
        p.detected[1],
        first(p.first_detected[0]),
        first(p.first_detected[1]),
        p.core_steps[0],
        p.core_steps[1]
    )
}

/// The plot's lines: one per analysis, in the order the summaries first name them.
fn plot_lines(sums: &[FrontsSummary]) -> Vec<FrontsLine> {
    let mut lines: BTreeMap<usize, FrontsLine> = BTreeMap::new();
    let mut order: Vec<Analysis> = Vec::new();
    for s in sums {
        let k = order.iter().position(|a| *a == s.analysis).unwrap_or_else(|| {
            order.push(s.analysis);
            order.len() - 1
        });
        let line = lines
            .entry(k)
            .or_insert_with(|| FrontsLine { label: analysis_name(s.analysis).to_string(), points: Vec::new() });
        line.points.push(FrontsStat { angle: s.angle as f64, dsr: s.dsr, caip: s.caip, drur: s.drur });
    }
    lines.into_values().collect()
}

/// Writes `sweep.csv`, `sweep_summary.csv` and `fronts_sweep.png` for a complete set of rows.
pub fn write_fronts_outputs(rows: &mut [FrontsRow], dir: &Path) -> Result<()> {
    rows.sort_by_key(|r| r.point.index);
    let mut csv = format!("{FRONTS_HEADER}\n");
    for r in rows.iter() {
        csv.push_str(&r.line());
        csv.push('\n');
    }
    crate::output::write_atomic(&dir.join("sweep.csv"), csv.as_bytes())?;
    let sums = summarize_fronts(rows);
    let mut s = format!("{FRONTS_SUMMARY_HEADER}\n");
    for p in &sums {
        s.push_str(&summary_line(p));
        s.push('\n');
    }
    crate::output::write_atomic(&dir.join("sweep_summary.csv"), s.as_bytes())?;
    let seeds = sums.iter().map(|p| p.runs).max().unwrap_or(0);
    crate::plots::plot_fronts_sweep(&plot_lines(&sums), seeds, &dir.join(FRONTS_PLOT), (1200, 420))
}

/// The fronts figure of `skinswarm figures`: the fronts sweep from
/// `scenarios_dir` (skipped when the directory has no `sweep_fronts.toml`)
/// or the built-in one, with `extra` overrides after its own (`figures --overlay`), every run of it (520 runs of 300 steps: about 16 s on
/// two cores), on `backend` (the one `figures` was given), into
/// `out/sweep_fronts/`, and its plot copied to `out/fig11_fronts_sweep.png`.
/// Returns false when interrupted.
pub fn fronts_figure(
    scenarios_dir: Option<&Path>,
    extra: &[String],
    out: &Path,
    backend: BackendChoice,
    interrupt: Option<&Interrupt>,
    sections: &mut BTreeMap<u32, String>,
    done: &mut Vec<String>,
) -> Result<bool> {
    let sw = match scenarios_dir {
        Some(d) => {
            let p = d.join("sweep_fronts.toml");
            if !p.exists() {
                return Ok(true);
            }
            FrontsSweep::load_with(&p, &[], extra)?
        }
        None => crate::sweep::shipped::fronts_sweep_with("sweep_fronts.toml", &[], extra)?,
    };
    if crate::interrupt::requested(interrupt).is_some() {
        return Ok(false);
    }
    let e = run_fronts_until(&sw.base, &sw.points, backend, interrupt)?;
    if e.interrupted.is_some() {
        return Ok(false);
    }
    let mut rows = e.rows;
    let dir = out.join("sweep_fronts");
    std::fs::create_dir_all(&dir).map_err(|e| Error::io(&dir, "creating", e))?;
    write_fronts_outputs(&mut rows, &dir)?;
    let name = "fig11_fronts_sweep.png";
    std::fs::copy(dir.join(FRONTS_PLOT), out.join(name)).map_err(|e| Error::io(out.join(name), "copying", e))?;
    done.push(name.into());
    sections.insert(
        11,
        format!(
            "## Fronts sweep (issue 13)\n\nDSR, CAIP and DRUR at the end of `{}` with threat group 1 rotated to each \
             angle from group 0, for each threat analysis (mean and standard deviation over seeds {}): {} runs of {} \
             steps, the runs of `skinswarm sweep scenarios/sweep_fronts.toml`. Data in `sweep_fronts/`.\n\n\
             ![fronts sweep]({name})\n\n",
            sw.base.name,
            sw.file.seeds.iter().map(u64::to_string).collect::<Vec<_>>().join(", "),
            rows.len(),
            sw.base.steps
        ),
    );
    Ok(true)
}
