//! Pass `propagate`: one hop of alert propagation per step (MODEL.md 3.1).
//! `I_i(t+1) = I_i(t) OR (OR of I_j(t) over linked j)`. Two defense agents are
//! linked when their distance is below the larger of their communication
//! radii `r_c(k) = r_k` (\[choice\]: links are mutual, so the larger radius
//! serves both ends). Alerts are sticky. A constrained network (`[network]`)
//! propagates in the `network` pass instead (`src/cpu/network.rs`).

use super::view::View;
use crate::obstacle::ObstacleSet;
use crate::sight::occluded;
use crate::space::Vector;

/// Defense agent `i`: its alert bit after one hop, from `alert_in` (which
/// already includes this step's detections). In any dimension. `sight`: the
/// member's obstacles where `sensing.line_of_sight` is on (an obstacle between
/// two defense agents then cuts their link).
#[inline]
pub fn propagate<V: Vector>(i: usize, v: &View<V>, alert_in: &[u32], sight: Option<&ObstacleSet>) -> u32 {
    if alert_in[i] != 0 {
        return 1;
    }
    let p = v.pos[i];
    // Exact early exit: no alerted agent at all in the cells the visit below
    // reads (a per-cell count, so most agents away from alerts stop here).
    if !v.grid.may_have_flagged(p, v.p.r_max) {
        return 0;
    }
    let rc_i = v.p.r[v.class[i] as usize];
    // The first alerted partner is enough.
    v.grid.visit_until(p, v.p.r_max, 0, |j, pj| {
        j != i
            && alert_in[j] != 0
            && (pj - p).length() < rc_i.max(v.p.r[v.class[j] as usize])
            && sight.is_none_or(|o| !occluded(o, pj, p))
    }) as u32
}
