//! The metric sums of the agents on the CPU: the host reduction that the GPU
//! backend does in `shaders/metrics.wgsl`.

use rayon::prelude::*;

use super::{threat_centre, MetricSpace, MetricSums};
use crate::scenario::Scenario;
use crate::state::{AgentSlices, PAR_CHUNK};

/// The metric sums of the agents on the CPU, in the space of `V`. `scratch`
/// is reused between calls.
///
/// The per-agent values (distance about `q`, and the azimuth or the region
/// of the sphere) are computed in parallel; every floating-point sum is then
/// taken sequentially in agent (or region) order and every count is an
/// integer, so the sums do not depend on the thread count.
pub fn metric_sums<V: MetricSpace>(a: &AgentSlices<'_, V>, q: V, sc: &Scenario, scratch: &mut Vec<f32>) -> MetricSums {
    let n_def = a.n_defense;
    let mut s = MetricSums::default();
    let w = sc.skin.w_skin;
    // scratch: distances, then the angular sums' three buffers.
    scratch.clear();
    scratch.resize(4 * n_def, 0.0);
    let (radius, angular) = scratch.split_at_mut(n_def);
    radius.par_chunks_mut(PAR_CHUNK).enumerate().for_each(|(c, r)| {
        for (t, r) in r.iter_mut().enumerate() {
            *r = (a.pos[c * PAR_CHUNK + t] - q).length();
        }
    });
    for (i, &r) in radius.iter().enumerate() {
        let k = a.class[i] as usize;
        let r_diff = (r - sc.skin.r_target[k]).abs();
        s.in_band += (r_diff <= w) as u32;
        s.in_strict += (r_diff <= 0.5 * w) as u32;
        s.sum_r[k] += r as f64;
        s.sum_r2[k] += r as f64 * r as f64;
        s.n_barrier += (a.barrier[i] != 0) as u32;
        s.non_finite += !(a.pos[i].is_finite() && a.vel[i].is_finite()) as u32;
    }
    let core2 = sc.metrics.core_radius * sc.metrics.core_radius;
    for j in n_def..a.len() {
        let inside = ((a.pos[j] - q).length_squared() < core2) as u32;
        s.core += inside;
        s.group_core[(a.class[j] - crate::params::THREAT_CLASS) as usize] += inside;
        for d in 0..V::DIM {
            s.threat_sum_pos[d] += a.pos[j].component(d) as f64;
            s.threat_sum_vel[d] += a.vel[j].component(d) as f64;
        }
        s.non_finite += !(a.pos[j].is_finite() && a.vel[j].is_finite()) as u32;
    }
    let dir = threat_centre::<V>(&s, a.n_threat()).map(|c| c - q).filter(|&d| d != V::ZERO);
    let half = sc.metrics.drur_half_angle_deg.to_radians();
    (s.gap_dev2, s.drur_count) = V::angular_sums(a, q, dir, half, angular);
    s
}
