//! The files of a general sweep ([`super::plan`]): `sweep.csv` (a row per
//! run), `sweep_summary.csv` (a row per point, over its seeds), the part
//! files of a shard, and the run of a whole sweep or a shard into a directory.

use std::path::Path;

use super::finals::Finals;
use super::outputs::{group_in_order, mean_std};
use super::plan::{csv_cell, csv_text, row_line, PlanRow, PlanRun, SweepPlan};
use super::plan_input::split_csv;
use super::{drive_to_dir, EnsembleRun, SweepManifest, SweepOrigin, SweepSpec};
use crate::error::Result;
use crate::interrupt::Interrupt;
use crate::run::BackendChoice;
use crate::sweep::shard::PartRow;

/// The metrics `sweep_summary.csv` gives the mean and standard deviation of, per point.
pub const SUMMARY_METRICS: [&str; 8] = ["dsr", "caip", "lqi", "lqi_strict", "psi_radial", "psi_angular", "drur", "tdt"];

fn summary_value(f: &Finals, name: &str) -> f64 {
    let m = &f.last;
    (match name {
        "dsr" => m.dsr,
        "caip" => m.caip,
        "lqi" => m.lqi,
        "lqi_strict" => m.lqi_strict,
        "psi_radial" => m.psi_radial,
        "psi_angular" => m.psi_angular,
        "drur" => m.drur,
        _ => m.tdt,
    }) as f64
}

impl PartRow for PlanRow {
    type Point = PlanRun;

    fn header(spec: &SweepSpec) -> String {
        match spec {
            SweepSpec::General(s) => super::plan::header_of(&s.keys),
            _ => String::new(),
        }
    }

    fn points(spec: &SweepSpec) -> Option<Vec<PlanRun>> {
        match spec {
            SweepSpec::General(s) => Some(s.runs.clone()),
            _ => None,
        }
    }

    fn index(&self) -> usize {
        self.run.index
    }

    fn line(&self) -> String {
        row_line(self)
    }

    fn parse(line: &str, steps: u32) -> std::result::Result<Self, String> {
        let cells = split_csv(line)?;
        let nf = super::finals::FINALS_COLUMNS;
        if cells.len() < nf + 2 {
            return Err(format!("`{line}` has {} columns, expected at least {}", cells.len(), nf + 2));
        }
        let index = cells[0].parse().map_err(|_| format!("index `{}` is not valid", cells[0]))?;
        let k = cells.len() - nf - 1;
        let seed = cells[k].parse().map_err(|_| format!("seed `{}` is not valid", cells[k]))?;
        let metrics: Vec<&str> = cells[k + 1..].iter().map(String::as_str).collect();
        let finals = Finals::parse(&metrics, steps)?;
        Ok(PlanRow { run: PlanRun { index, values: cells[1..k].to_vec(), seed }, finals })
    }

    fn mismatch(&self, p: &PlanRun) -> Option<String> {
        let q = &self.run;
        ((&q.values, q.seed) != (&p.values, p.seed)).then(|| {
            format!(
                "values {:?}, seed {}; the sweep's run {} has {:?}, {}",
                q.values, q.seed, p.index, p.values, p.seed
            )
        })
    }
}

/// Writes `sweep.csv` and `sweep_summary.csv` of a complete set of rows of the sweep with `keys`.
pub fn write_plan_outputs(keys: &[String], rows: &mut [PlanRow], dir: &Path) -> Result<()> {
    rows.sort_by_key(|r| r.run.index);
    crate::output::write_atomic(&dir.join("sweep.csv"), csv_text(keys, rows).as_bytes())?;
    crate::output::write_atomic(&dir.join("sweep_summary.csv"), summary_text(keys, rows).as_bytes())
}

/// `sweep_summary.csv`: per point (the runs with the same values, over their
/// seeds), in the order of its first run: the values, the runs, the mean and
/// population standard deviation of [`SUMMARY_METRICS`], CT's over the runs
/// that converged (`never` if none did) and how many did, and the alert
/// latency's likewise over the runs whose rho_perception passed 0.9.
pub fn summary_text(keys: &[String], rows: &[PlanRow]) -> String {
    let mut head: Vec<String> = keys.iter().map(|k| csv_cell(k)).collect();
    head.push("runs".into());
    for m in SUMMARY_METRICS {
        head.push(format!("{m}_mean,{m}_std"));
    }
    head.push("ct_mean,ct_std,converged,alert_latency_mean,alert_latency_std,alerted".into());
    let mut s = head.join(",") + "\n";
    for g in group_in_order(rows, |r| r.run.values.clone()) {
        let mut cells: Vec<String> = g[0].run.values.iter().map(|v| csv_cell(v)).collect();
        cells.push(g.len().to_string());
        for m in SUMMARY_METRICS {
            let v: Vec<f64> = g.iter().map(|r| summary_value(&r.finals, m)).collect();
            let (mean, sd) = mean_std(&v);
            cells.push(format!("{mean:.6},{sd:.6}"));
        }
        let ct: Vec<f64> = g.iter().filter_map(|r| r.finals.ct.map(f64::from)).collect();
        if ct.is_empty() {
            cells.push("never,never".into());
        } else {
            let (m, sd) = mean_std(&ct);
            cells.push(format!("{m:.3},{sd:.3}"));
        }
        cells.push(ct.len().to_string());
        // The alert latency over the runs whose rho_perception passed 0.9 (`never` if none did).
        let lat: Vec<f64> = g.iter().filter_map(|r| r.finals.alert_latency.map(f64::from)).collect();
        if lat.is_empty() {
            cells.push("never,never".into());
        } else {
            let (m, sd) = mean_std(&lat);
            cells.push(format!("{m:.3},{sd:.3}"));
        }
        cells.push(lat.len().to_string());
        s.push_str(&cells.join(","));
        s.push('\n');
    }
    s
}

impl SweepPlan {
    /// What the manifest records of this sweep.
    pub fn origin(&self) -> SweepOrigin<'_> {
        SweepOrigin {
            spec: SweepSpec::General(self.spec.clone()),
            sweep_hash: self.sweep_hash,
            base_hash: self.base_hash,
            overlays: &self.overlays,
            base: &self.base,
        }
    }

    /// The run indices of shard `(i, n)` (every n-th run from i), or every run.
    pub fn shard_indices(&self, shard: Option<(usize, usize)>) -> Vec<usize> {
        let all = 0..self.spec.runs.len();
        match shard {
            Some((i, n)) => all.filter(|k| k % n == i).collect(),
            None => all.collect(),
        }
    }

    /// Member-steps of the runs `indices` (for a progress bar).
    pub fn member_steps(&self, indices: &[usize]) -> u64 {
        indices.iter().map(|&i| self.member(i).steps as u64).sum()
    }

    /// Runs the whole sweep (`shard` None) or shard `(i, n)` of it into `dir`
    /// (which must exist), in ensembles of at most `batch` runs, as
    /// [`super::run_sweep_to_dir`] does for the robustness sweep: the
    /// manifest, then `sweep.csv` and `sweep_summary.csv` (or the shard's part
    /// file); `progress` hears the member-steps done.
    #[allow(clippy::too_many_arguments, reason = "the run's inputs, each named at the call")]
    pub fn run_to_dir(
        &self,
        sweep_file: &Path,
        dir: &Path,
        shard: Option<(usize, usize)>,
        backend: BackendChoice,
        batch: usize,
        interrupt: Option<&Interrupt>,
        progress: &mut dyn FnMut(u64),
    ) -> Result<EnsembleRun<PlanRow>> {
        let indices = self.shard_indices(shard);
        let m = SweepManifest::start_of(self.origin(), sweep_file, shard);
        let keys = self.spec.keys.clone();
        let run = || {
            let mut out = EnsembleRun { rows: Vec::new(), backend: "cpu", steps_completed: 0, interrupted: None };
            for chunk in indices.chunks(batch.max(1)) {
                let e = self.run_indices(chunk, backend, interrupt, progress)?;
                out.backend = e.backend;
                out.steps_completed = e.steps_completed;
                if e.interrupted.is_some() {
                    out.interrupted = e.interrupted;
                    out.rows.clear();
                    return Ok(out);
                }
                out.rows.extend(e.rows);
            }
            Ok(out)
        };
        drive_to_dir(m, dir, shard, run, |rows: &mut [PlanRow], d: &Path| write_plan_outputs(&keys, rows, d))
    }
}
