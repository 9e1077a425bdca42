//! The final metrics of a run as the columns of `sweep.csv`: every value of
//! `summary.json`'s `final` (but the step), `ct`, `max_rho_perception` and the
//! mean radius per class, in one fixed order shared by every kind of sweep.
//! Floats are written as Rust's shortest round-trip form of the `f32`, so a
//! row parsed back (a shard's part file) writes the same bytes.

use crate::metrics::StepMetrics;
use crate::params::NUM_CLASSES;
use crate::run::Summary;

/// The final metrics of one run.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Finals {
    /// Metrics of the last step (`summary.json`'s `final`).
    pub last: StepMetrics,
    /// Convergence time (None: never; written `never`).
    pub ct: Option<u32>,
    /// Largest rho_perception of the run.
    pub max_rho_perception: f32,
    /// Mean distance to `q_d` per defense class at the last step.
    pub mean_radius_by_class: [f32; NUM_CLASSES],
    /// The alert latency (None: rho_perception never passed 0.9; written `never`).
    pub alert_latency: Option<u32>,
}

/// The literal of [`FINALS_HEADER`], for the headers that `concat!` it
/// (the robustness sweep's `SWEEP_HEADER`): the columns are written once.
macro_rules! finals_header {
    () => {
        "dsr,caip,lqi,lqi_strict,psi,psi_radial,psi_angular,drur,tdt,ct,rho_perception,\
n_perceived,kappa,i_threat,sigma_repel,beta_barrier,sigma_strength,n_barrier,core_intrusion,max_rho_perception,\
mean_radius_class_0,mean_radius_class_1,mean_radius_class_2,alert_latency"
    };
}
pub(crate) use finals_header;

/// The metric columns of `sweep.csv`, in order (the same for every form of sweep).
pub const FINALS_HEADER: &str = finals_header!();

/// Number of metric columns.
pub const FINALS_COLUMNS: usize = 21 + NUM_CLASSES;

impl Finals {
    /// The final metrics of a run's summary.
    pub fn of(s: &Summary) -> Self {
        Finals {
            last: s.last,
            ct: s.ct,
            max_rho_perception: s.max_rho_perception,
            mean_radius_by_class: s.mean_radius_by_class,
            alert_latency: s.alert_latency,
        }
    }

    /// The metric cells, comma separated, in [`FINALS_HEADER`]'s order.
    pub fn cells(&self) -> String {
        let m = &self.last;
        let ct = self.ct.map_or("never".to_string(), |c| c.to_string());
        let mut s = format!(
            "{},{},{},{},{},{},{},{},{},{ct},{},{},{},{},{},{},{},{},{},{}",
            m.dsr,
            m.caip,
            m.lqi,
            m.lqi_strict,
            m.psi,
            m.psi_radial,
            m.psi_angular,
            m.drur,
            m.tdt,
            m.rho_perception,
            m.n_perceived,
            m.kappa,
            m.i_threat,
            m.sigma_repel,
            m.beta_barrier,
            m.sigma_strength,
            m.n_barrier,
            m.core_intrusion,
            self.max_rho_perception
        );
        for r in self.mean_radius_by_class {
            s.push_str(&format!(",{r}"));
        }
        s.push_str(&format!(",{}", self.alert_latency.map_or("never".to_string(), |l| l.to_string())));
        s
    }

    /// Parses [`Finals::cells`] (the cells split at commas), checking the
    /// ranges a run can give: fractions in [0, 1], CT `never` or a step in
    /// 1..=`steps`, counts non-negative integers.
    pub fn parse(cells: &[&str], steps: u32) -> std::result::Result<Self, String> {
        if cells.len() != FINALS_COLUMNS {
            return Err(format!("{} metric columns, expected {FINALS_COLUMNS}", cells.len()));
        }
        let names: Vec<&str> = FINALS_HEADER.split(',').collect();
        let float = |i: usize| -> std::result::Result<f32, String> {
            cells[i].parse::<f32>().map_err(|_| format!("{} `{}` is not a number", names[i], cells[i]))
        };
        let frac = |i: usize| -> std::result::Result<f32, String> {
            let v = float(i)?;
            if (0.0..=1.0).contains(&v) {
                Ok(v)
            } else {
                Err(format!("{} `{}` is not a number in [0, 1]", names[i], cells[i]))
            }
        };
        let count = |i: usize| -> std::result::Result<u32, String> {
            cells[i].parse::<u32>().map_err(|_| format!("{} `{}` is not a non-negative integer", names[i], cells[i]))
        };
        let ct = match cells[9] {
            "never" => None,
            c => match c.parse::<u32>() {
                Ok(v) if (1..=steps).contains(&v) => Some(v),
                _ => return Err(format!("ct `{c}` is neither `never` nor a step in 1..={steps}")),
            },
        };
        let last = StepMetrics {
            step: steps,
            dsr: frac(0)?,
            caip: frac(1)?,
            lqi: frac(2)?,
            lqi_strict: frac(3)?,
            psi: float(4)?,
            psi_radial: float(5)?,
            psi_angular: float(6)?,
            drur: frac(7)?,
            tdt: float(8)?,
            rho_perception: frac(10)?,
            n_perceived: count(11)?,
            kappa: float(12)?,
            i_threat: float(13)?,
            sigma_repel: float(14)?,
            beta_barrier: float(15)?,
            sigma_strength: float(16)?,
            n_barrier: count(17)?,
            core_intrusion: count(18)?,
            ..StepMetrics::default()
        };
        let mut mean_radius_by_class = [0.0; NUM_CLASSES];
        for (c, r) in mean_radius_by_class.iter_mut().enumerate() {
            *r = float(20 + c)?;
        }
        let at = 20 + NUM_CLASSES;
        let alert_latency = match cells[at] {
            "never" => None,
            c => match c.parse::<u32>() {
                Ok(v) if v < steps => Some(v),
                _ => return Err(format!("alert_latency `{c}` is neither `never` nor a step count below {steps}")),
            },
        };
        Ok(Finals { last, ct, max_rho_perception: frac(19)?, mean_radius_by_class, alert_latency })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn header_has_a_name_per_column() {
        assert_eq!(FINALS_HEADER.split(',').count(), FINALS_COLUMNS);
        assert_eq!(super::super::SWEEP_HEADER.split(',').count(), 3 + FINALS_COLUMNS, "the robustness sweep's header");
    }

    #[test]
    fn cells_parse_back_to_the_same_text() {
        let mut f = Finals::default();
        f.last.lqi = 0.123_456_78;
        f.last.dsr = 1.0;
        f.last.tdt = 3.0;
        f.last.n_perceived = 17;
        f.ct = Some(42);
        f.alert_latency = Some(7);
        f.mean_radius_by_class = [1.5, 2.25, 1e-7];
        let text = f.cells();
        let cells: Vec<&str> = text.split(',').collect();
        let back = Finals::parse(&cells, 100).unwrap();
        assert_eq!(back.cells(), text);
        assert!(Finals::parse(&cells, 10).unwrap_err().contains("ct"));
    }
}
