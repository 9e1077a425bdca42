//! Pass `barrier` and its twin `barrier_reaction` (MODEL.md 3.3): each
//! barrier unit feels the tangential force toward its front's threat axis and pushes
//! its nearest threat (within `response.repel_cutoff`) away with `F_rep`; the
//! unit receives the equal and opposite reaction. `barrier_reaction` gathers,
//! for each threat, the pushes of the units that chose it, so no two agents
//! write the same slot.
//!
//! Generic over the dimension: the tangential force is the space's
//! ([`Model::tangential_force`]: the tangent of the ring in the plane), the
//! push on the nearest threat ([`barrier_push`]) and the reaction are
//! dimension-free.

use glam::Vec2;

use super::dimension::Model;
use super::view::View;
use crate::analysis::{Front, ThreatAnalysis};
use crate::model::{radial_unit, repulsion_magnitude};
use crate::space::Vector;

/// No repulsion target.
pub const NO_TARGET: u32 = u32::MAX;

/// Output of `barrier` for one defense agent.
#[derive(Clone, Copy, Debug, PartialEq, Default)]
pub struct BarrierOut<V: Vector = Vec2> {
    /// Force on the barrier unit: tangential plus the reaction of the push.
    pub force: V,
    /// The threat it pushes ([`NO_TARGET`] if none).
    pub target: u32,
    /// Force applied to the target threat.
    pub push: V,
}

/// Defense agent `i` with barrier bit `barrier[i]`.
#[inline]
pub fn barrier<V: Model>(i: usize, v: &View<V>, an: &ThreatAnalysis<V>, barrier: &[u32]) -> BarrierOut<V> {
    let mut out = BarrierOut { target: NO_TARGET, ..Default::default() };
    if barrier[i] == 0 {
        return out;
    }
    let r = v.p;
    let p = v.pos[i];
    // Its front: lane `barrier - 1` (the only one in the single analysis).
    let front = &an.fronts[barrier[i] as usize - 1];
    let r_hat = radial_unit(p, v.leaders.q_d);
    out.force = V::tangential_force(r_hat, front.d_threat, r.f_tan, front.sigma_strength);
    if let Some((target, push)) = barrier_push(i, v, front) {
        out.target = target;
        out.push = push;
        out.force -= push;
    }
    out
}

/// Barrier unit `i` of front `front`: its nearest threat within
/// `response.repel_cutoff` (ties to the lower id) and the push `F_rep` on it,
/// None when there is none (in any dimension).
#[inline]
pub fn barrier_push<V: Vector>(i: usize, v: &View<V>, front: &Front<V>) -> Option<(u32, V)> {
    let r = v.p;
    let p = v.pos[i];
    // Nearest threat, ties to the lower id.
    let mut best = (f32::INFINITY, NO_TARGET);
    v.grid.visit(p, r.repel_cutoff, 1, |j, pj| {
        if j < v.n_defense {
            return;
        }
        let z = (pj - p).length();
        if z < r.repel_cutoff && (z < best.0 || (z == best.0 && (j as u32) < best.1)) {
            best = (z, j as u32);
        }
    });
    if best.1 == NO_TARGET {
        return None;
    }
    let z = best.0;
    let ratio = r.mass[v.class[i] as usize] / r.threat_group(v.class[best.1 as usize]).mass;
    let mag = repulsion_magnitude(z, r.f_base, r.f_max, r.rho_repel, ratio, front.sigma_repel);
    let e = v.pos[best.1 as usize] - p;
    let u = if z > 0.0 { e / z } else { V::ZERO };
    // `u mag`: the planar `mag * u`, component by component.
    Some((best.1, u * mag))
}

/// Threat agent `j`: the sum of the pushes of the barrier units that target
/// it (in any dimension).
#[inline]
pub fn barrier_reaction<V: Vector>(j: usize, v: &View<V>, target: &[u32], push: &[V]) -> V {
    let mut f = V::ZERO;
    v.grid.visit(v.pos[j], v.p.repel_cutoff, 0, |i, _| {
        if i < v.n_defense && target[i] == j as u32 {
            f += push[i];
        }
    });
    f
}
