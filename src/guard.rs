//! The finite-state guard and the stability bounds behind it.
//!
//! Every step's metric sums carry a count of the agents whose position or
//! velocity has an infinite or NaN component (`MetricSums::non_finite`,
//! counted in the pass over the agents that the sums already make: the serial
//! loops of `metrics::metric_sums` on the CPU, `metrics_agents` in
//! `shaders/metrics.wgsl` on the GPU), so the guard costs no pass of its own.
//! When a count is not zero, [`non_finite_error`] finds the agent (the one
//! with the smallest original id among the non-finite ones, the same on both
//! backends) and builds [`Error::NonFinite`] with the likely cause from
//! [`likely_causes`].
//!
//! [`stability_warnings`] are the bounds a scenario can be checked against
//! before it runs (`validate` and `run` print them as warnings; they are not
//! refusals, since a speed cap can keep a run that breaks them finite).

use crate::buffers::Element;
use crate::error::Error;
use crate::params::DefenseModel;
use crate::scenario::Scenario;
use crate::space::Vector;
use crate::state::{Agents, MemberRange};

/// Largest `dt (xi_base + k_damp) F_scale / m` for which explicit damping is
/// stable (MODEL.md 2.3, docs/model.md): the damping term alone multiplies the
/// velocity by `1 - dt xi F_scale / m` per step.
pub const DAMPING_BOUND: f32 = 1.0;

/// Largest `dt^2 F_scale / m` for which the skin spring is stable under the
/// semi-implicit Euler step: a spring of stiffness `k` is stable while
/// `dt sqrt(k / m) < 2` (the update matrix of `v += -k/m x dt, x += v dt` has
/// trace `2 - dt^2 k / m`, and stays on the unit circle while that is above -2).
pub const SPRING_BOUND: f32 = 4.0;

/// The stability bounds the scenario breaks, one sentence per bound (empty when none).
pub fn stability_warnings(sc: &Scenario) -> Vec<String> {
    let mut out = Vec::new();
    let s = &sc.skin;
    if !(s.enabled && sc.model == DefenseModel::Adaptive) {
        return out;
    }
    // The populated classes breaking a bound, with the largest value (at the smallest mass).
    let worst = |f: &dyn Fn(f32) -> f32, bound: f32| -> Option<(Vec<String>, f32, f32)> {
        let bad: Vec<usize> = (0..sc.defense.mass.len())
            .filter(|&k| sc.defense.counts[k] > 0 && f(sc.defense.mass[k]) >= bound)
            .collect();
        let m = bad.iter().map(|&k| sc.defense.mass[k]).fold(f32::INFINITY, f32::min);
        (!bad.is_empty()).then(|| (bad.iter().map(|k| k.to_string()).collect(), m, f(m)))
    };
    let damping = |m: f32| sc.dt * (s.xi_base + s.k_damp) * s.f_scale / m;
    if let Some((classes, m, x)) = worst(&damping, DAMPING_BOUND) {
        out.push(format!(
            "explicit damping is unstable for class {}: dt (xi_base + k_damp) F_scale / m = \
             {} x ({} + {}) x {} / {m} = {x} >= {DAMPING_BOUND} (docs/model.md); lower dt or skin.f_scale, \
             lower skin.xi_base + skin.k_damp, or raise defense.mass",
            classes.join(", "),
            sc.dt,
            s.xi_base,
            s.k_damp,
            s.f_scale
        ));
    }
    let spring = |m: f32| sc.dt * sc.dt * s.f_scale / m;
    if let Some((classes, m, x)) = worst(&spring, SPRING_BOUND) {
        out.push(format!(
            "the skin spring is too stiff for the step for class {}: dt^2 F_scale / m = {}^2 x {} / {m} = {x} \
             >= {SPRING_BOUND} (semi-implicit Euler needs dt sqrt(F_scale / m) < 2); lower dt or skin.f_scale, \
             or raise defense.mass",
            classes.join(", "),
            sc.dt,
            s.f_scale
        ));
    }
    out
}

/// Why a run of `sc` most likely blew up: the broken stability bounds, the
/// missing speed limits, tiny masses; a smaller `dt` when nothing else is found.
pub fn likely_causes(sc: &Scenario) -> String {
    let mut causes = stability_warnings(sc);
    if sc.skin.enabled && sc.skin.xi_base + sc.skin.k_damp == 0.0 {
        causes.push("the skin force is undamped (skin.xi_base = skin.k_damp = 0)".into());
    }
    let groups = sc.threat_groups().iter().enumerate();
    let threat_v = groups.clone().map(|(g, t)| (format!("{}.v_max", sc.threat_key(g)), t.v_max));
    for (key, v) in std::iter::once(("defense.v_max".to_string(), sc.defense.v_max)).chain(threat_v) {
        if v == 0.0 {
            causes.push(format!("{key} = 0 turns the speed limit off, so nothing bounds the velocities"));
        }
    }
    let masses = sc.defense.mass.iter().enumerate().map(|(k, &m)| (format!("defense.mass[{k}]"), m));
    let threat_m = groups.map(|(g, t)| (format!("{}.mass", sc.threat_key(g)), t.mass));
    for (key, m) in masses.chain(threat_m) {
        if m < 1e-3 {
            causes.push(format!("{key} = {m} is tiny, so the accelerations F / m are huge"));
        }
    }
    if causes.is_empty() {
        causes.push(format!("the explicit step is too large for the forces: try a smaller dt (now {})", sc.dt));
    }
    causes.join("; ")
}

/// The first non-finite component of an agent, as (name, value).
fn non_finite_component<V: Vector + Element>(a: &Agents<V>, i: usize) -> Option<(&'static str, f32)> {
    let (p, v) = (a.pos[i], a.vel[i]);
    let (pos, vel) = (["x", "y", "z"], ["vx", "vy", "vz"]);
    let of = |names: [&'static str; 3], u: V| (0..V::DIM).map(move |k| (names[k], u.component(k)));
    of(pos, p).chain(of(vel, v)).find(|(_, x)| !x.is_finite())
}

/// The error for a member whose metric sums counted `count` non-finite agents
/// after `step` steps: the non-finite agent of `range` in `agents` with the
/// smallest original id, its group, class and offending component, and the
/// likely cause. `member` names the member in an ensemble.
pub fn non_finite_error<V: Vector + Element>(
    step: u32,
    member: Option<usize>,
    count: u32,
    sc: &Scenario,
    range: MemberRange,
    agents: &Agents<V>,
) -> Error {
    let first = (range.start..range.start + range.len)
        .filter_map(|i| non_finite_component(agents, i).map(|c| (agents.orig_id[i], i, c)))
        .min_by_key(|&(id, _, _)| id);
    let (orig_id, i, (quantity, value)) = first.unwrap_or((u32::MAX, range.start, ("state", f32::NAN)));
    let class = (i < range.start + range.n_defense).then(|| agents.class.get(i).copied().unwrap_or(0));
    Error::NonFinite {
        step,
        member: member.map(|m| (m, sc.name.clone())),
        orig_id,
        class,
        quantity,
        value,
        count,
        cause: likely_causes(sc),
    }
}

/// `e` with the ensemble member it names described by `describe(m)` instead
/// of its scenario name (a sweep names the point: shift, factor, seed).
pub fn describe_member(e: Error, describe: impl Fn(usize) -> String) -> Error {
    match e {
        Error::NonFinite { step, member: Some((m, _)), orig_id, class, quantity, value, count, cause } => {
            Error::NonFinite { step, member: Some((m, describe(m))), orig_id, class, quantity, value, count, cause }
        }
        other => other,
    }
}
