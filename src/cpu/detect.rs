//! Pass `detect`: threat detection (MODEL.md 3.1). A defense agent of class k
//! detects a threat closer than `rho_threat(k)`; a threat is *perceived*
//! (belongs to T_p) when at least one defense agent detects it. Detection is
//! isotropic: it depends on distance only.

use super::View;

/// Defense agent `i`: 1 if some threat lies within its class's `rho_threat`.
#[inline]
pub fn detect(i: usize, v: &View) -> u32 {
    let p = v.pos[i];
    let rho = v.sc.response.rho_threat[v.class[i] as usize];
    let mut found = 0u32;
    if rho > 0.0 {
        v.grid.visit(p, rho, |j, pj| {
            if j >= v.n_defense && (pj - p).length() < rho {
                found = 1;
            }
        });
    }
    found
}

/// Threat agent `j`: 1 if some defense agent `i` lies within `rho_threat(k_i)` of it.
#[inline]
pub fn perceive(j: usize, v: &View) -> u32 {
    let p = v.pos[j];
    let mut found = 0u32;
    v.grid.visit(p, v.derived.rho_threat_max, |i, pi| {
        if i < v.n_defense && (p - pi).length() < v.sc.response.rho_threat[v.class[i] as usize] {
            found = 1;
        }
    });
    found
}
