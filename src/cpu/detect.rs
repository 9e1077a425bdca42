//! Pass `detect`: threat detection (MODEL.md 3.1). A defense agent of class k
//! detects a threat closer than `rho_threat(k)` and raises its alert bit; a
//! threat is *perceived* (belongs to T_p) when at least one defense agent
//! detects it. Detection is isotropic: it depends on distance only.
//!
//! The search stops at the first agent found (the flag is all that is needed).
//!
//! Output `sensed[i]`: for a defense agent, its alert bit including this
//! step's detection (`alert_in` of `propagate`); for a threat, 1 if perceived.

use super::view::View;
use crate::network::Reports;
use crate::space::Vector;

/// `sensed[i]` for agent `i` of either group (in any dimension); a threat's
/// reports that the network loses do not count (`Reports::lost`).
#[inline]
pub fn detect<V: Vector>(i: usize, v: &View<V>, alert: &[u32], reports: &Reports<'_>) -> u32 {
    let p = v.pos[i];
    if i < v.n_defense {
        let rho = v.p.rho_threat[v.class[i] as usize];
        let found =
            rho > 0.0 && v.grid.may_have(p, rho, 1) && v.grid.visit_until(p, rho, 1, |_, pj| (pj - p).length() < rho);
        found as u32 | alert[i]
    } else {
        let rho = &v.p.rho_threat;
        let r = v.p.rho_threat_max;
        let found = v.grid.may_have(p, r, 0)
            && v.grid.visit_until(p, r, 0, |j, pj| (p - pj).length() < rho[v.class[j] as usize] && !reports.lost(j, i));
        found as u32
    }
}
