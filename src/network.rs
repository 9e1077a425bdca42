//! The constrained network's host side (issue 22; docs/model.md, "A
//! constrained network (issue 22)"): what reaches the threat analysis.
//!
//! - [`Reports`]: a defender's report of a threat is lost with probability
//!   `network.loss`, one draw per (defender, threat, step) keyed by their
//!   original ids (`rng::Purpose::ReportLoss`); `detect`'s threat branch
//!   counts only the reports that arrive (a threat nobody's report reached is
//!   not perceived that step). The WGSL twin is `report_lost` in
//!   `shaders/common.wgsl`.
//! - [`ReportRing`]: the reports arrive `network.delay_steps` steps late: the
//!   host analysis of step `t` reads the threat reductions of step `t - k`
//!   (before step `k` nothing has arrived: the empty reductions); the counts
//!   of alerted defenders stay the step's own (`step::run` puts them back:
//!   the alert network's delay acts on them already). The ring holds the
//!   last `k` reductions of a member; a checkpoint carries it
//!   ([`ReportRing::encode`]).

use std::collections::VecDeque;

use glam::Vec2;

use crate::codec::{Reader, Truncated, Writer};
use crate::cpu::reduce_threats::cluster::{ClusterSums, Clusters};
use crate::cpu::reduce_threats::{SpreadSums, ThreatSums};
use crate::kernel::params::GpuParams;
use crate::params::MAX_THREAT_GROUPS;
use crate::rng::{draw01, ordered_key, Purpose};
use crate::space::Vector;

/// The loss of the reports to the threat analysis, as `detect` reads it.
pub struct Reports<'a> {
    /// The kernels' parameters (`net_loss`, `seed_hash`).
    pub p: &'a GpuParams,
    /// Original ids.
    pub orig: &'a [u32],
    /// The step.
    pub step: u32,
}

impl Reports<'_> {
    /// Whether defender `d`'s report of threat `t` (agent indices) is lost this
    /// step; never at `loss = 0` (no draw is made).
    #[inline]
    pub fn lost(&self, d: usize, t: usize) -> bool {
        self.p.net_loss > 0.0
            && draw01(self.p.seed_hash, ordered_key(self.orig[d], self.orig[t]), self.step, Purpose::ReportLoss)
                < self.p.net_loss
    }
}

/// One step's reductions, as the threat analysis reads them.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Reduction<V: Vector = Vec2> {
    /// The threat reduction.
    pub sums: ThreatSums<V>,
    /// The spread reduction.
    pub spread: SpreadSums,
    /// The clusters' reductions.
    pub clusters: ClusterSums<V>,
}

/// The reductions in flight to the analysis (oldest first), of one member.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct ReportRing<V: Vector = Vec2> {
    held: VecDeque<Reduction<V>>,
}

impl<V: Vector> ReportRing<V> {
    /// What the analysis sees this step, when `now` is this step's reduction
    /// and reports take `k` steps: `now` itself at `k = 0` (the ring is not
    /// touched), else the reduction of `k` steps ago (the empty one before).
    pub fn arrive(&mut self, now: Reduction<V>, k: usize) -> Reduction<V> {
        if k == 0 {
            return now;
        }
        self.held.push_back(now);
        if self.held.len() > k {
            self.held.pop_front().unwrap_or_default()
        } else {
            Reduction::default()
        }
    }

    /// Whether no reduction is in flight.
    pub fn is_empty(&self) -> bool {
        self.held.is_empty()
    }

    /// The ring's bytes: a count, then every reduction's words (floats as
    /// their bits; vectors with `V::DIM` components).
    pub fn encode(&self, w: &mut Writer) {
        w.u32(self.held.len() as u32);
        let vec = |w: &mut Writer, v: V| (0..V::DIM).for_each(|i| w.f32(v.component(i)));
        for r in &self.held {
            let s = &r.sums;
            w.u32(s.n_perceived);
            vec(w, s.sum_pos);
            w.u32(s.n_alerted);
            w.u32(s.n_alerted_outer);
            s.group_perceived.iter().for_each(|&g| w.u32(g));
            w.f32(r.spread.sum_dist);
            w.f32(r.spread.sum_dist2);
            let c = &r.clusters;
            w.u32(c.clusters.n);
            c.clusters.label.iter().for_each(|&l| w.u32(l));
            c.clusters.count.iter().for_each(|&n| w.u32(n));
            c.sum_pos.iter().for_each(|&v| vec(w, v));
            c.spread.iter().for_each(|v| {
                w.f32(v.x);
                w.f32(v.y);
            });
        }
    }

    /// Reads what [`ReportRing::encode`] wrote.
    pub fn decode(r: &mut Reader<'_>) -> Result<Self, Truncated> {
        let n = r.u32()? as usize;
        let vec = |r: &mut Reader<'_>| -> Result<V, Truncated> {
            let c: Vec<f32> = (0..V::DIM).map(|_| r.f32()).collect::<Result<_, _>>()?;
            Ok(V::from_slice(&c))
        };
        let mut held = VecDeque::with_capacity(n.min(crate::params::network::MAX_DELAY));
        for _ in 0..n {
            let n_perceived = r.u32()?;
            let sum_pos = vec(r)?;
            let (n_alerted, n_alerted_outer) = (r.u32()?, r.u32()?);
            let mut group_perceived = [0; MAX_THREAT_GROUPS];
            for g in &mut group_perceived {
                *g = r.u32()?;
            }
            let spread = SpreadSums { sum_dist: r.f32()?, sum_dist2: r.f32()? };
            let mut clusters = Clusters { n: r.u32()?, ..Clusters::default() };
            for l in &mut clusters.label {
                *l = r.u32()?;
            }
            for c in &mut clusters.count {
                *c = r.u32()?;
            }
            let mut sums = ClusterSums { clusters, ..ClusterSums::default() };
            for v in &mut sums.sum_pos {
                *v = vec(r)?;
            }
            for v in &mut sums.spread {
                *v = Vec2::new(r.f32()?, r.f32()?);
            }
            held.push_back(Reduction {
                sums: ThreatSums { n_perceived, sum_pos, n_alerted, n_alerted_outer, group_perceived },
                spread,
                clusters: sums,
            });
        }
        Ok(ReportRing { held })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// With `k` steps of delay the analysis sees step `t - k`'s reduction,
    /// the empty one before; `k = 0` is the reduction itself.
    #[test]
    fn reports_arrive_k_steps_late() {
        let at = |t: u32| Reduction::<Vec2> {
            sums: ThreatSums { n_perceived: t, ..Default::default() },
            ..Default::default()
        };
        let mut ring = ReportRing::default();
        assert_eq!(ring.arrive(at(7), 0), at(7));
        assert!(ring.is_empty());
        let seen: Vec<u32> = (1..=6).map(|t| ring.arrive(at(t), 3).sums.n_perceived).collect();
        assert_eq!(seen, [0, 0, 0, 1, 2, 3]);
    }

    /// A ring written and read back is the same ring, in 2-D and 3-D.
    #[test]
    fn the_ring_round_trips() {
        fn check<V: Vector>(v: V) {
            let mut ring = ReportRing::<V>::default();
            let mut r = Reduction::<V>::default();
            r.sums.sum_pos = v;
            r.sums.group_perceived[1] = 4;
            r.spread.sum_dist2 = 2.5;
            r.clusters.clusters.n = 2;
            r.clusters.sum_pos[1] = v;
            r.clusters.spread[2] = Vec2::new(1.0, -3.0);
            ring.arrive(r, 5);
            ring.arrive(Reduction::default(), 5);
            let mut w = Writer(Vec::new());
            ring.encode(&mut w);
            let back = ReportRing::<V>::decode(&mut Reader::new(&w.0, 0)).unwrap();
            assert_eq!(back, ring);
        }
        check(Vec2::new(1.5, -2.0));
        check(glam::Vec3A::new(1.5, -2.0, 0.25));
    }
}
