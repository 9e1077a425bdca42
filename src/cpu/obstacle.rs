//! Pass `obstacle` (issue 22): the beta-agents' force of the obstacles near
//! each agent of either group, added to its force
//! (`crate::obstacle::beta::beta_force`; the twin of `obstacle` in
//! shaders/beta.wgsl). Runs where the member has obstacles (`When::Obstacles`).

use rayon::prelude::*;

use crate::cpu::build_grid::PAR_CHUNK;
use crate::cpu::dimension::Model;
use crate::cpu::passes::CpuStep;
use crate::obstacle::beta::beta_force;

/// `obstacle`: the beta-agents' force, added for every agent.
pub fn obstacle<V: Model>(s: &mut CpuStep<'_, '_, V>) {
    let (set, p, pos, vel) = (s.obstacles, s.p, &*s.a.pos, &*s.a.vel);
    s.b.force.par_iter_mut().with_min_len(PAR_CHUNK).enumerate().for_each(|(i, f)| {
        *f += beta_force(set, p, pos[i], vel[i]);
    });
}
