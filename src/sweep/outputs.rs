//! The files of a complete sweep: `sweep.csv` (a row per run),
//! `sweep_summary.csv` (a row per point) and the plot of figure 3.

use std::path::Path;

use super::SweepRow;
use crate::error::Result;

/// Header of `sweep.csv`: the point, the seed, then every final metric ([`super::FINALS_HEADER`]).
pub const SWEEP_HEADER: &str = concat!("delta_d,f_scale_factor,seed,", super::finals::finals_header!());
/// Header of `sweep_summary.csv`.
pub const SUMMARY_HEADER: &str = "delta_d,f_scale_factor,runs,lqi_mean,lqi_std,ct_mean,ct_std,converged";

/// One row of `sweep.csv` (without the index).
pub(crate) fn row_line(r: &SweepRow) -> String {
    format!("{},{},{},{}", r.point.delta_d, r.point.f_scale_factor, r.point.seed, r.finals.cells())
}

/// Mean and population standard deviation.
pub(super) fn mean_std(v: &[f64]) -> (f64, f64) {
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

impl PointSummary {
    /// The point as figure 3 draws it.
    pub fn plot_point(&self) -> crate::plots::RobustnessPoint {
        crate::plots::RobustnessPoint {
            delta_d: self.delta_d as f64,
            f_scale_factor: self.f_scale_factor as f64,
            lqi: self.lqi,
            ct: self.ct,
        }
    }
}

/// The rows grouped by `key`, the groups in the order of their first row.
pub(crate) fn group_in_order<R, K: PartialEq>(rows: &[R], key: impl Fn(&R) -> K) -> Vec<Vec<&R>> {
    let mut groups: Vec<(K, Vec<&R>)> = Vec::new();
    for r in rows {
        let k = key(r);
        match groups.iter_mut().find(|g| g.0 == k) {
            Some(g) => g.1.push(r),
            None => groups.push((k, vec![r])),
        }
    }
    groups.into_iter().map(|(_, g)| g).collect()
}

/// Summaries of the rows, in the sweep's order of points.
pub fn summarize(rows: &[SweepRow]) -> Vec<PointSummary> {
    group_in_order(rows, |r| (r.point.delta_d, r.point.f_scale_factor.to_bits()))
        .into_iter()
        .map(|g| {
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
    let points: Vec<_> = sums.iter().map(PointSummary::plot_point).collect();
    crate::plots::plot_robustness(&points, &dir.join("fig3_robustness.png"), (1100, 480))
}
