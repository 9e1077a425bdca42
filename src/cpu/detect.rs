//! Pass `detect`: threat detection (MODEL.md 3.1). A defense agent of class k
//! detects a threat closer than `rho_threat(k)` and raises its alert bit; a
//! threat is *perceived* (belongs to T_p) when at least one defense agent
//! detects it. Detection is isotropic: it depends on distance only.
//!
//! The search stops at the first agent found (the flag is all that is needed).
//!
//! Output `sensed[i]`: for a defense agent, its alert bit including this
//! step's detection (`alert_in` of `propagate`); for a threat, 1 if perceived.

use super::View;

/// `sensed[i]` for agent `i` of either group.
#[inline]
pub fn detect(i: usize, v: &View, alert: &[u32]) -> u32 {
    let p = v.pos[i];
    let mut found = 0u32;
    if i < v.n_defense {
        let rho = v.sc.response.rho_threat[v.class[i] as usize];
        if rho > 0.0 {
            v.grid.visit(p, rho, 1, |j, pj| {
                if j >= v.n_defense && (pj - p).length() < rho {
                    found = 1;
                }
            });
        }
        found | alert[i]
    } else {
        v.grid.visit(p, v.derived.rho_threat_max, 0, |j, pj| {
            if j < v.n_defense && (pj - p).length() < v.sc.response.rho_threat[v.class[j] as usize] {
                found = 1;
            }
        });
        found
    }
}
