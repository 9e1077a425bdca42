//! Pass `select_barrier` (MODEL.md 3.3): among the alerted outer-class agents,
//! the `n` best aligned with the threat direction (largest `r_hat . d_threat`)
//! become barrier units for this step; ties go to the lower agent id
//! ([choice]). The alignment is mapped to an order-preserving `u32` key so a
//! GPU radix select can reproduce the choice exactly.

use glam::Vec2;

use crate::model::radial_unit;
use crate::params::OUTER;

/// Maps an `f32` to a `u32` whose unsigned order is the float order.
#[inline]
pub fn order_key(x: f32) -> u32 {
    let b = x.to_bits();
    if b & 0x8000_0000 != 0 {
        !b
    } else {
        b | 0x8000_0000
    }
}

/// Alignment `r_hat . d_threat` of agent at `p` about the centre `q_d`.
#[inline]
pub fn alignment(p: Vec2, q_d: Vec2, d_threat: Vec2) -> f32 {
    radial_unit(p, q_d).dot(d_threat)
}

/// Sets `barrier[i] = 1` for the `n` best-aligned alerted outer agents and 0
/// for every other agent. `scratch` is reused between steps.
#[allow(clippy::too_many_arguments, reason = "mirrors the pass's bindings one to one")]
pub fn select_barrier(
    barrier: &mut [u32],
    scratch: &mut Vec<(u32, u32)>,
    pos: &[Vec2],
    class: &[u32],
    alert: &[u32],
    n_defense: usize,
    q_d: Vec2,
    d_threat: Vec2,
    n: usize,
) {
    barrier.iter_mut().for_each(|b| *b = 0);
    if n == 0 {
        return;
    }
    scratch.clear();
    for i in 0..n_defense {
        if class[i] as usize == OUTER && alert[i] != 0 {
            scratch.push((order_key(alignment(pos[i], q_d, d_threat)), i as u32));
        }
    }
    // Total order: key descending, then id ascending; the top n is unique.
    let cmp = |a: &(u32, u32), b: &(u32, u32)| b.0.cmp(&a.0).then(a.1.cmp(&b.1));
    let n = n.min(scratch.len());
    if n < scratch.len() {
        scratch.select_nth_unstable_by(n, cmp);
    }
    for &(_, i) in &scratch[..n] {
        barrier[i as usize] = 1;
    }
}
