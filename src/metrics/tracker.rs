//! The running state behind the time-series metrics (DSR, CAIP, TDT, CT):
//! each step's row follows from the step's sums, its threat analysis and this.
//! Generic over the dimension: a heading is the dimension's
//! ([`MetricSpace::Heading`]: an azimuth in the plane, a velocity vector in
//! space) and a turn the angle between two of them.

use glam::Vec2;

use super::{symmetry, GroupMetrics, MetricSpace, MetricSums, StepMetrics};
use crate::analysis::ThreatAnalysis;
use crate::params::TdtReading;
use crate::scenario::Scenario;

/// Running state of the time-series metrics, in the space of `V`.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct MetricsTracker<V: MetricSpace = Vec2> {
    steps: u32,
    intrusion_steps: u32,
    tdt: u32,
    prev_heading: Option<V::Heading>,
    /// Steps of the first and the latest group-heading turn (for the interval reading).
    turn_steps: Option<(u32, u32)>,
    /// Each threat agent's previous heading, by original id less N_defense (agent reading).
    agent_heading: Vec<Option<V::Heading>>,
    /// Turns of all threat agents so far (agent reading).
    agent_turns: u64,
    /// First step with LQI above the CT threshold.
    pub ct: Option<u32>,
    /// Largest rho_perception seen.
    pub max_rho_perception: f32,
    /// First step with a perceived threat of each threat group (several
    /// groups only; empty for one group). Kept in the checkpoint's group
    /// section, not in [`MetricsTracker::encode`].
    pub first_detected: Vec<Option<u32>>,
    /// First step with an alerted defender (`rho_perception > 0`: the first detection).
    pub first_alert: Option<u32>,
    /// First step with `rho_perception` above [`ALERT_LEVEL`].
    pub alerted: Option<u32>,
}

/// The `rho_perception` the alert latency waits for (issue 22: "steps from the
/// first detection until rho_perception > 0.9").
pub const ALERT_LEVEL: f32 = 0.9;

impl<V: MetricSpace> MetricsTracker<V> {
    /// Appends the accumulators to a checkpoint (floats as bits: a resumed run continues exactly).
    pub fn encode(&self, w: &mut crate::codec::Writer) {
        w.u32(self.steps);
        w.u32(self.intrusion_steps);
        w.u32(self.tdt);
        V::encode_heading(w, self.prev_heading);
        w.opt_u32(self.ct);
        w.f32(self.max_rho_perception);
        w.opt_u32(self.turn_steps.map(|t| t.0));
        w.opt_u32(self.turn_steps.map(|t| t.1));
        w.u32(self.agent_turns as u32);
        w.u32((self.agent_turns >> 32) as u32);
        w.u32(self.agent_heading.len() as u32);
        for h in &self.agent_heading {
            V::encode_heading(w, *h);
        }
        w.opt_u32(self.first_alert);
        w.opt_u32(self.alerted);
    }

    /// The alert latency: steps from the first detection (the first alerted
    /// defender) until `rho_perception` > [`ALERT_LEVEL`] (None: not reached).
    pub fn alert_latency(&self) -> Option<u32> {
        Some(self.alerted? - self.first_alert?)
    }

    /// Reads what [`MetricsTracker::encode`] wrote.
    pub fn decode(r: &mut crate::codec::Reader<'_>) -> Result<Self, crate::codec::Truncated> {
        Ok(MetricsTracker {
            steps: r.u32()?,
            intrusion_steps: r.u32()?,
            tdt: r.u32()?,
            prev_heading: V::decode_heading(r)?,
            ct: r.opt_u32()?,
            max_rho_perception: r.f32()?,
            turn_steps: match (r.opt_u32()?, r.opt_u32()?) {
                (Some(a), Some(b)) => Some((a, b)),
                _ => None,
            },
            agent_turns: r.u32()? as u64 | (r.u32()? as u64) << 32,
            agent_heading: {
                let n = r.u32()? as usize;
                let mut v = Vec::with_capacity(n.min(1 << 24));
                for _ in 0..n {
                    v.push(V::decode_heading(r)?);
                }
                v
            },
            first_detected: Vec::new(),
            first_alert: r.opt_u32()?,
            alerted: r.opt_u32()?,
        })
    }

    /// Whether every float accumulator is finite (checked on a checkpoint's).
    pub fn is_finite(&self) -> bool {
        self.max_rho_perception.is_finite()
            && self.prev_heading.is_none_or(V::heading_is_finite)
            && self.agent_heading.iter().all(|h| h.is_none_or(V::heading_is_finite))
    }

    /// Whether the accumulators' sizes fit a run of `n_threat` threat agents in
    /// `n_groups` groups (checked on a checkpoint's): a heading per threat agent
    /// at most, a first detection per group (several groups only).
    pub fn fits(&self, n_threat: usize, n_groups: usize) -> bool {
        self.agent_heading.len() <= n_threat && self.first_detected.len() == if n_groups > 1 { n_groups } else { 0 }
    }

    /// The step's per-group values (several groups only), and the first detections so far.
    fn observe_groups(&mut self, step: u32, s: &MetricSums, an: &ThreatAnalysis<V>, sc: &Scenario) -> GroupMetrics {
        let n = sc.threat_groups().len();
        if n < 2 {
            return GroupMetrics::default();
        }
        self.first_detected.resize(n, None);
        let mut g = GroupMetrics {
            n_groups: n as u32,
            core: s.group_core,
            perceived: an.group_perceived,
            ..Default::default()
        };
        for (k, first) in self.first_detected.iter_mut().enumerate() {
            if first.is_none() && an.group_perceived[k] > 0 {
                *first = Some(step);
            }
            g.first_detected[k] = *first;
        }
        g
    }

    /// Metrics of the state after `step` steps, from its sums and that step's analysis.
    pub fn observe(&mut self, step: u32, s: &MetricSums, an: &ThreatAnalysis<V>, sc: &Scenario) -> StepMetrics {
        let m = &sc.metrics;
        let n_def = sc.n_defense();
        let frac = |c: u32| if n_def > 0 { c as f32 / n_def as f32 } else { 0.0 };
        let lqi = frac(s.in_band);
        if self.ct.is_none() && lqi > m.ct_threshold {
            self.ct = Some(step);
        }
        let sym = symmetry::<V>(s, sc);
        self.steps += 1;
        self.intrusion_steps += (s.core > 0) as u32;
        let caip = self.intrusion_steps as f32 / self.steps as f32;
        let dsr = (self.steps - self.intrusion_steps) as f32 / self.steps as f32;
        // TDT: turns of the threat group's mean heading above the threshold
        // (the heading of the summed velocity: the mean's direction).
        if let Some(h) = V::heading(s.threat_sum_vel).filter(|_| sc.n_threat() > 0) {
            if let Some(prev) = self.prev_heading {
                if V::turn(prev, h) > m.tdt_threshold_deg.to_radians() {
                    self.tdt += 1;
                    let first = self.turn_steps.map_or(step, |t| t.0);
                    self.turn_steps = Some((first, step));
                }
            }
            self.prev_heading = Some(h);
        }
        self.max_rho_perception = self.max_rho_perception.max(an.rho_perception);
        if self.first_alert.is_none() && an.rho_perception > 0.0 {
            self.first_alert = Some(step);
        }
        if self.alerted.is_none() && an.rho_perception > ALERT_LEVEL {
            self.alerted = Some(step);
        }
        StepMetrics {
            step,
            lqi,
            lqi_strict: frac(s.in_strict),
            psi: sym.psi,
            psi_radial: sym.radial,
            psi_angular: sym.angular,
            rho_perception: an.rho_perception,
            n_perceived: an.n_p,
            kappa: an.kappa,
            i_threat: an.i_threat,
            sigma_repel: an.sigma_repel,
            beta_barrier: an.beta_barrier,
            sigma_strength: an.sigma_strength,
            n_barrier: s.n_barrier,
            dsr,
            caip,
            drur: frac(s.drur_count),
            tdt: self.tdt_value(sc),
            core_intrusion: s.core,
            groups: self.observe_groups(step, s, an, sc),
            n_fronts: (sc.response.analysis == crate::params::Analysis::Clustered).then_some(an.n_fronts),
        }
    }
}

impl<V: MetricSpace> MetricsTracker<V> {
    /// TDT in the scenario's reading.
    fn tdt_value(&self, sc: &Scenario) -> f32 {
        match sc.metrics.tdt_reading {
            TdtReading::GroupCount => self.tdt as f32,
            TdtReading::AgentMeanCount => {
                let n = sc.n_threat();
                if n == 0 {
                    0.0
                } else {
                    (self.agent_turns as f64 / n as f64) as f32
                }
            }
            TdtReading::GroupInterval => match self.turn_steps {
                Some((first, last)) if self.tdt >= 2 => (last - first) as f32 / (self.tdt - 1) as f32,
                _ => 0.0,
            },
        }
    }

    /// Counts the turns of each threat agent's own heading (the `agent_mean_count`
    /// reading), from the velocities of one simulation's agents (`range` of `a`)
    /// after a step; call it before [`MetricsTracker::observe`] of that step.
    pub fn observe_agents(&mut self, a: &crate::state::Agents<V>, range: std::ops::Range<usize>, sc: &Scenario) {
        let n_def = sc.n_defense();
        let threshold = sc.metrics.tdt_threshold_deg.to_radians();
        self.agent_heading.resize(sc.n_threat(), None);
        for i in range {
            if a.class[i] < crate::params::THREAT_CLASS {
                continue;
            }
            let v = a.vel[i];
            let Some(slot) = (a.orig_id[i] as usize).checked_sub(n_def).and_then(|j| self.agent_heading.get_mut(j))
            else {
                continue;
            };
            let Some(h) = V::agent_heading(v) else {
                continue;
            };
            if let Some(prev) = *slot {
                self.agent_turns += (V::turn(prev, h) > threshold) as u64;
            }
            *slot = Some(h);
        }
    }
}
