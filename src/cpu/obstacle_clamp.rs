//! Pass `obstacle_clamp` (issue 22): after integration, an agent that ended
//! the step inside an obstacle (or crossed a wall) is put back outside it
//! with its inward normal velocity removed (`crate::obstacle::beta::clamp_agent`;
//! the twin of `obstacle_clamp` in shaders/beta.wgsl). Runs where the member
//! has obstacles (`When::Obstacles`).

use rayon::prelude::*;

use crate::cpu::build_grid::PAR_CHUNK;
use crate::cpu::dimension::Model;
use crate::cpu::passes::CpuStep;
use crate::obstacle::beta::clamp_agent;

/// `obstacle_clamp`: every agent's position and velocity, outside every obstacle.
pub fn obstacle_clamp<V: Model>(s: &mut CpuStep<'_, '_, V>) {
    let (set, dt) = (s.obstacles, s.p.dt);
    let (pos, vel) = (&mut *s.a.pos, &mut *s.a.vel);
    pos.par_iter_mut().zip(vel.par_iter_mut()).with_min_len(PAR_CHUNK).for_each(|(x, v)| {
        (*x, *v) = clamp_agent(set, *x, *v, dt);
    });
}
