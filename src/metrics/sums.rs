//! The metric sums of the agents on the CPU: the host reduction that the GPU
//! backend does in `shaders/metrics.wgsl`.

use glam::Vec2;
use rayon::prelude::*;

use super::{threat_centre, wrap_angle, MetricSums};
use crate::order::sort_total;
use crate::params::NUM_CLASSES;
use crate::scenario::Scenario;
use crate::state::{AgentSlices, PAR_CHUNK};

/// The metric sums of the agents on the CPU. `scratch` is reused between calls.
///
/// The per-agent values (distance and azimuth about `q`) are computed in
/// parallel; every floating-point sum is then taken sequentially in agent
/// order, so the sums do not depend on the thread count.
pub fn metric_sums<V: crate::cpu::dimension::Model>(a: &AgentSlices<'_, V>, q: V, sc: &Scenario, scratch: &mut Vec<f32>) -> MetricSums {
    let n_def = a.n_defense;
    let mut s = MetricSums::default();
    let w = sc.skin.w_skin;
    // scratch: distances, azimuths, then two sort buffers.
    scratch.clear();
    scratch.resize(4 * n_def, 0.0);
    let (radius, rest) = scratch.split_at_mut(n_def);
    let (azimuth, rest) = rest.split_at_mut(n_def);
    let (sort_a, sort_b) = rest.split_at_mut(n_def);
    radius.par_chunks_mut(PAR_CHUNK).zip(azimuth.par_chunks_mut(PAR_CHUNK)).enumerate().for_each(|(c, (r, az))| {
        for (t, (r, az)) in r.iter_mut().zip(az.iter_mut()).enumerate() {
            let e = a.pos[c * PAR_CHUNK + t] - q;
            *r = e.length();
            *az = e.component(1).atan2(e.component(0));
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
    s.gap_dev2 = gap_deviations(&a.class[..n_def], azimuth, sort_a, sort_b);
    let core2 = sc.metrics.core_radius * sc.metrics.core_radius;
    for j in n_def..a.len() {
        let inside = ((a.pos[j] - q).length_squared() < core2) as u32;
        s.core += inside;
        s.group_core[(a.class[j] - crate::params::THREAT_CLASS) as usize] += inside;
        s.threat_sum_pos[0] += a.pos[j].component(0) as f64;
        s.threat_sum_pos[1] += a.pos[j].component(1) as f64;
        s.threat_sum_vel[0] += a.vel[j].component(0) as f64;
        s.threat_sum_vel[1] += a.vel[j].component(1) as f64;
        s.non_finite += !(a.pos[j].is_finite() && a.vel[j].is_finite()) as u32;
    }
    if let Some(c) = threat_centre(&s, a.n_threat()) {
        let dir = c - Vec2::new(q.component(0), q.component(1));
        if dir != Vec2::ZERO {
            let theta = dir.y.atan2(dir.x);
            let half = sc.metrics.drur_half_angle_deg.to_radians();
            // Within the DRUR half-angle of the threat direction, on the azimuth
            // computed above (`atan2` of `p - q`); an integer count in any order.
            s.drur_count = (0..n_def)
                .into_par_iter()
                .with_min_len(PAR_CHUNK)
                .filter(|&i| a.alert[i] != 0 && wrap_angle(azimuth[i] - theta).abs() <= half)
                .count() as u32;
        }
    }
    s
}

/// Per class, the sum over the gaps between its sorted azimuths of
/// `(gap - 2 pi / n)^2` (the agents of a class need not be contiguous: the
/// azimuths are gathered by class in one pass, each class's run sorted).
/// `class` and `azimuth` are the defense agents'; `sort_a` and `sort_b` are
/// scratch of their length.
fn gap_deviations(class: &[u32], azimuth: &[f32], sort_a: &mut [f32], sort_b: &mut [f32]) -> [f64; NUM_CLASSES] {
    let mut dev2 = [0.0f64; NUM_CLASSES];
    let mut start = [0usize; NUM_CLASSES + 1];
    for &c in class {
        start[c as usize + 1] += 1;
    }
    for k in 0..NUM_CLASSES {
        start[k + 1] += start[k];
    }
    let mut next = start;
    for (&c, &az) in class.iter().zip(azimuth.iter()) {
        let k = c as usize;
        sort_a[next[k]] = az;
        next[k] += 1;
    }
    for k in 0..NUM_CLASSES {
        let n_k = start[k + 1] - start[k];
        if n_k == 0 {
            continue;
        }
        let azimuths = &mut sort_a[start[k]..start[k + 1]];
        sort_total(azimuths, &mut sort_b[start[k]..start[k + 1]]);
        let ideal = std::f64::consts::TAU / n_k as f64;
        for m in 0..n_k {
            let gap = if m + 1 < n_k {
                (azimuths[m + 1] - azimuths[m]) as f64
            } else {
                (azimuths[0] as f64 + std::f64::consts::TAU) - azimuths[n_k - 1] as f64
            };
            dev2[k] += (gap - ideal) * (gap - ideal);
        }
    }
    dev2
}
