//! Pass `network`: alert propagation over a constrained network (issue 22;
//! docs/model.md, "A constrained network (issue 22)"), the twin of
//! `shaders/network.wgsl`. It replaces `propagate` for a member whose
//! `[network]` table is not ideal (`propagate` then returns at once).
//!
//! The paper's hop `I_i(t+1) = I_i(t) OR (OR of I_j(t) over linked j)` with
//! the neighbours' states `k = network.delay_steps` steps old, a lossy link
//! and a bounded relay: defender `i` (not sensed itself) is alerted at step
//! `t` when some linked defender `j` (closer than the larger of their radii
//! `r_k`, as in `propagate`; the link as it is at arrival, step `t`)
//!
//! - sent at `t - k`: it was sensed then, i.e. first sensed at `s_j <= t - k`
//!   (`s_j` is `sensed_since`; with `k = 0` every sensed defender sends, as in
//!   `propagate`);
//! - chose `i` among its at most `m = network.bandwidth` recipients: its
//!   linked defenders in the order of the relay key `(draw_u32(seed,
//!   ordered_key(o_j, o_i), t, Relay), o_i)`, the `m` smallest (`m = 0`: all);
//! - and the link did not drop the message: `draw01(seed, pair_key(o_i, o_j),
//!   t, LinkLoss) >= p` (`p = network.loss`; one draw per link and step, the
//!   same for both ends).
//!
//! `o` are the original ids, so renumbering changes nothing. Two kernels, in
//! order: [`relay_cut`] (per defender: its own `sensed_since`, then, for a
//! sender, its `m`-th smallest relay key) and [`receive`]; each writes only
//! its own agent's slots. The reports to the analysis (their loss and delay)
//! are the host's: [`crate::network`].

use rayon::prelude::*;

use super::dimension::Model;
use super::passes::CpuStep;
use super::view::View;
use crate::kernel::params::GpuParams;
use crate::obstacle::ObstacleSet;
use crate::params::network::MAX_RELAY;
use crate::rng::{draw01, draw_u32, ordered_key, pair_key, Purpose};
use crate::sight::occluded;
use crate::space::Vector;

pub use crate::kernel::consts::NEVER;

/// What the network kernels read besides the view.
pub struct Net<'a> {
    /// Original ids (the draws' keys).
    pub orig: &'a [u32],
    /// `sensed` of the step (detect's output).
    pub sensed: &'a [u32],
    /// `sensed_since`, this step's included.
    pub since: &'a [u32],
    /// The step (the draws' counter).
    pub step: u32,
    /// The member's obstacles where `sensing.line_of_sight` is on: an
    /// obstacle between two defenders cuts their link (as in `propagate`).
    pub sight: Option<&'a ObstacleSet>,
}

impl Net<'_> {
    /// Whether defender `j`'s alert of step `t - k` arrives now: first sensed
    /// `k = net_delay` steps ago or earlier.
    #[inline]
    pub fn sends(&self, p: &GpuParams, j: usize) -> bool {
        self.since[j] != NEVER && self.step - self.since[j].min(self.step) >= p.net_delay
    }
}

/// `sensed_since` after this step's detection: the step, for a first sensing.
#[inline]
pub fn sensed_since(sensed: u32, since: u32, step: u32) -> u32 {
    if sensed != 0 && since == NEVER {
        step
    } else {
        since
    }
}

/// The relay key of the message from `j` to `i` (original ids), as a pair
/// ordered lexicographically (key, then recipient id): distinct for distinct
/// recipients, so the `m` smallest are a set whatever the visit's order.
#[inline]
pub fn relay_key(p: &GpuParams, step: u32, oj: u32, oi: u32) -> (u32, u32) {
    (draw_u32(p.seed_hash, ordered_key(oj, oi), step, Purpose::Relay), oi)
}

/// Whether the link between original ids `a` and `b` drops this step's message.
#[inline]
pub fn link_drops(p: &GpuParams, step: u32, a: u32, b: u32) -> bool {
    p.net_loss > 0.0 && draw01(p.seed_hash, pair_key(a, b), step, Purpose::LinkLoss) < p.net_loss
}

/// Whether defenders `i` (receiving) and `j` (sending) are linked: the larger
/// communication radius, and no obstacle between them where the line of
/// sight is on (`sight::occluded(sender, receiver)`, as `propagate` asks it).
#[inline]
fn linked<V: Vector>(v: &View<V>, net: &Net<'_>, i: usize, j: usize, pi: V, pj: V) -> bool {
    (pj - pi).length() < v.p.r[v.class[i] as usize].max(v.p.r[v.class[j] as usize])
        && net.sight.is_none_or(|o| !occluded(o, pj, pi))
}

/// Sender `j`'s relay cut: the `m`-th smallest relay key over its linked
/// defenders; `(u32::MAX, u32::MAX)` (every neighbour) when the bandwidth is
/// unlimited, when `j` sends nothing, or when it has at most `m` neighbours.
pub fn relay_cut<V: Vector>(j: usize, v: &View<V>, net: &Net<'_>) -> (u32, u32) {
    let m = v.p.net_bandwidth as usize;
    if m == 0 || !net.sends(v.p, j) {
        return (u32::MAX, u32::MAX);
    }
    let pj = v.pos[j];
    // The m smallest keys, ascending (an insertion into a fixed array, as the shader's).
    let mut best = [(u32::MAX, u32::MAX); MAX_RELAY];
    let mut count = 0usize;
    v.grid.visit(pj, v.p.r_max, 0, |i, pi| {
        if i == j || !linked(v, net, i, j, pi, pj) {
            return;
        }
        let key = relay_key(v.p, net.step, net.orig[j], net.orig[i]);
        count += 1;
        if key < best[m - 1] {
            let mut k = m - 1;
            while k > 0 && key < best[k - 1] {
                best[k] = best[k - 1];
                k -= 1;
            }
            best[k] = key;
        }
    });
    if count <= m {
        (u32::MAX, u32::MAX)
    } else {
        best[m - 1]
    }
}

/// Defender `i`'s alert after the step's messages arrived.
pub fn receive<V: Vector>(i: usize, v: &View<V>, net: &Net<'_>, cut: &[u32], cut_id: &[u32]) -> u32 {
    if net.sensed[i] != 0 {
        return 1;
    }
    let pi = v.pos[i];
    let oi = net.orig[i];
    v.grid.visit_until(pi, v.p.r_max, 0, |j, pj| {
        j != i
            && net.sends(v.p, j)
            && linked(v, net, i, j, pi, pj)
            && (v.p.net_bandwidth == 0 || relay_key(v.p, net.step, net.orig[j], oi) <= (cut[j], cut_id[j]))
            && !link_drops(v.p, net.step, oi, net.orig[j])
    }) as u32
}

/// The `network` pass: `sensed_since` and the relay cuts, then the alerts (a
/// member with an ideal network returns at once: `propagate` served it).
pub fn network<V: Model>(s: &mut CpuStep<'_, '_, V>) {
    if s.p.network_on == 0.0 {
        return;
    }
    let (n, step) = (s.a.n_defense, s.cond.step);
    for (since, &sensed) in s.a.sensed_since[..n].iter_mut().zip(&s.b.sensed) {
        *since = sensed_since(sensed, *since, step);
    }
    let view = View {
        p: s.p,
        pos: &*s.a.pos,
        vel: &*s.a.vel,
        class: &*s.a.class,
        n_defense: n,
        grid: &s.b.grid,
        leaders: *s.leaders,
    };
    let sight = (s.p.line_of_sight != 0).then_some(s.obstacles);
    let net = Net { orig: &*s.a.orig_id, sensed: &s.b.sensed, since: &*s.a.sensed_since, step, sight };
    let chunk = super::build_grid::PAR_CHUNK;
    let (cut, cut_id): (Vec<u32>, Vec<u32>) =
        (0..n).into_par_iter().with_min_len(chunk).map(|j| relay_cut(j, &view, &net)).unzip();
    let alert: Vec<u32> =
        (0..n).into_par_iter().with_min_len(chunk).map(|i| receive(i, &view, &net, &cut, &cut_id)).collect();
    s.b.relay_cut.copy_from_slice(&cut);
    s.b.relay_cut_id.copy_from_slice(&cut_id);
    s.a.alert[..n].copy_from_slice(&alert);
    use crate::trace::TraceData::U32;
    s.point("network:cut", "sensed_since", |s| U32(s.a.sensed_since[..s.a.n_defense].to_vec()));
    s.point("network:cut", "relay_cut", |s| U32(s.b.relay_cut.clone()));
    s.point("network:cut", "relay_cut_id", |s| U32(s.b.relay_cut_id.clone()));
}
