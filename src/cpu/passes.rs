//! The CPU twins of the step's passes, as the CPU runner calls them: each takes
//! the member's [`CpuStep`] (its agents, buffers and step values, under the
//! names the WGSL gives them) and runs its kernel of `src/cpu/<pass>.rs`
//! over every agent of its domain. [`crate::step::STEP`] names these.

use glam::Vec2;
use rayon::prelude::*;

use crate::analysis::{centroid, ThreatAnalysis};
use crate::buffers::{has_flag, step_buffers, Buf, Extent};
use crate::cpu::barrier::{BarrierOut, NO_TARGET};
use crate::cpu::build_grid::{build_grid_with, reorder_agents, Grid, PAR_CHUNK};
use crate::cpu::dimension::Model;
use crate::cpu::reduce_threats::cluster::{cluster_sums, ClusterSums};
use crate::cpu::reduce_threats::{reduce_spread, SpreadSums, ThreatSums};
use crate::cpu::view::View;
use crate::cpu::{alpha, barrier, contact, detect, integrate, olfati_saber, propagate, select_barrier, skin};
use crate::kernel::params::GpuParams;
use crate::scenario::Scenario;
use crate::space::Entry;
use crate::state::{AgentSlices, Leaders, MemberRange};
use crate::step::when::Conditions;
use crate::trace::{Trace, TraceData, TraceEntry};

/// The CPU buffers from the `member` rows of the buffer table
/// ([`crate::buffers::step_buffers!`]): [`MemberBuffers`] gets a field per row
/// (with the CPU's own buffers beside them), sized by the row's extent, and
/// [`CpuStep::buffer_bytes`] finds a state array or member buffer by its id.
macro_rules! member_buffers {
    (
        state { $( $(#[$d1:meta])* $v1:ident $n1:ident $([$($a1:literal),+])? : $t1:ty = $i1:expr $(, $f1:ident)* ; )* }
        member { $( $(#[$d2:meta])* $v2:ident $n2:ident $([$($a2:literal),+])? : $t2:ty [$e2:ident] = $i2:expr $(, $f2:ident)* ; )* }
        gpu { $($gpu:tt)* }
    ) => {
        /// The step's buffers of one member (besides its agents), allocated
        /// once, in the space of vector `V`.
        pub struct MemberBuffers<V: Model = Vec2> {
            /// The neighbour grid.
            pub grid: Grid<V>,
            $($(#[$d2])* pub $n2: Vec<$t2>,)*
            /// The barrier pass's outputs per defense agent.
            pub barrier_out: Vec<BarrierOut<V>>,
            /// Integration's new (position, velocity), written back after the pass.
            new_state: Vec<(V, V)>,
            /// The reductions' tree scratch (vectors).
            reduce_scratch: Vec<V>,
            /// The reductions' tree scratch (pairs of scalars).
            pair_scratch: Vec<Vec2>,
            /// The renumbering's scratch.
            reorder_scratch: Vec<u8>,
        }

        impl<V: Model> MemberBuffers<V> {
            /// The buffers of a member laid out as `range` (the rows flagged
            /// `clustered` only for the clustered analysis).
            pub fn new(sc: &Scenario, range: &MemberRange) -> Self {
                let len = |e: Extent| match e {
                    Extent::Agents => range.len,
                    Extent::Defense => range.n_defense,
                };
                let sized = |e: Extent, clustered_only: bool| if clustered_only && !sc.clustered() { 0 } else { len(e) };
                MemberBuffers {
                    grid: Grid::with_coarse(range.len, sc.cell_size(), sc.coarse_cell_size())
                        .with_skin((sc.grid.skin > 0.0).then_some(sc.grid.skin)),
                    $($n2: vec![$i2; sized(Extent::$e2, has_flag!(clustered [$($f2)*]))],)*
                    barrier_out: vec![BarrierOut::default(); range.n_defense],
                    new_state: vec![(V::ZERO, V::ZERO); range.len],
                    reduce_scratch: Vec::new(),
                    pair_scratch: Vec::new(),
                    reorder_scratch: Vec::new(),
                }
            }
        }

        impl<V: Model> CpuStep<'_, '_, V> {
            /// The member's buffer `b` as bytes: a state array or a member
            /// buffer (`None` for the GPU's own buffers, which no pass traces).
            pub fn buffer_bytes(&self, b: Buf) -> Option<&[u8]> {
                match b {
                    $(Buf::$v1 => Some(bytemuck::cast_slice(&*self.a.$n1)),)*
                    $(Buf::$v2 => Some(bytemuck::cast_slice(&self.b.$n2)),)*
                    _ => None,
                }
            }
        }
    };
}

step_buffers!(member_buffers);

/// One member's step as its passes see it, in the space of vector `V`.
pub struct CpuStep<'s, 'a, V: Model = Vec2> {
    /// The scenario.
    pub sc: &'s Scenario,
    /// The kernels' parameters (the WGSL `Params`).
    pub p: &'s GpuParams,
    /// The leaders (advanced by the last host stage).
    pub leaders: &'s mut Leaders<V>,
    /// The member's agents.
    pub a: &'s mut AgentSlices<'a, V>,
    /// The member's buffers.
    pub b: &'s mut MemberBuffers<V>,
    /// The member's obstacles and their index (issue 22).
    pub obstacles: &'s crate::obstacle::ObstacleSet,
    /// The external force by original id, if one is set.
    pub external: Option<&'s [V]>,
    /// What decides which passes run.
    pub cond: Conditions,
    /// The trace, when the step is traced (the grid then keeps its hashed entries).
    pub trace: Option<&'s mut Trace>,
    /// The threat reduction's results.
    pub sums: ThreatSums<V>,
    /// The spread reduction's results.
    pub spread: SpreadSums,
    /// The clustered analysis' reductions (default in the single analysis).
    pub clusters: ClusterSums<V>,
    /// The threat analysis.
    pub analysis: ThreatAnalysis<V>,
}

impl<V: Model> CpuStep<'_, '_, V> {
    /// Records buffer `buffer` at trace point `point` of the running pass
    /// (its entry of [`crate::step::STEP`] declares the point,
    /// [`crate::step::Gpu::Point`]), when tracing; `data` is not called otherwise.
    pub fn point(&mut self, point: &'static str, buffer: &'static str, data: impl FnOnce(&Self) -> TraceData) {
        if self.trace.is_some() {
            let data = data(self);
            if let Some(t) = self.trace.as_deref_mut() {
                t.push(TraceEntry { pass: point, buffer, data });
            }
        }
    }
}

/// The kernels' read-only inputs (a macro: the borrows stay per field, so a
/// pass may write its outputs while the view is alive).
macro_rules! view {
    ($s:ident) => {
        View {
            p: $s.p,
            pos: &*$s.a.pos,
            vel: &*$s.a.vel,
            class: &*$s.a.class,
            n_defense: $s.a.n_defense,
            grid: &$s.b.grid,
            leaders: *$s.leaders,
        }
    };
}

/// Runs `f(i)` for every index and stores the result in `out[i]`, in parallel.
fn par_map<T: Send>(out: &mut [T], f: impl Fn(usize) -> T + Sync) {
    out.par_iter_mut().with_min_len(PAR_CHUNK).enumerate().for_each(|(i, o)| *o = f(i));
}

/// Runs `f(i)` for every index and adds the result to `out[i]`, in parallel.
fn par_add<V: Model>(out: &mut [V], f: impl Fn(usize) -> V + Sync) {
    out.par_iter_mut().with_min_len(PAR_CHUNK).enumerate().for_each(|(i, o)| *o += f(i));
}

/// `build_grid`: the neighbour grid, and the renumbering by cell when due.
pub fn build_grid<V: Model>(s: &mut CpuStep<'_, '_, V>) {
    build_grid_with(&mut s.b.grid, s.a.pos, s.a.n_defense, s.cond.renumber || s.trace.is_some());
    // The GPU's stages of the hashed table, as its trace points read them.
    s.point("build_grid:count", "agent_bucket", |s| TraceData::U32(s.b.grid.agent_bucket.clone()));
    s.point("build_grid:count", "bucket_count", |s| {
        TraceData::U32(s.b.grid.bucket_start.windows(2).map(|w| w[1] - w[0]).collect())
    });
    s.point("build_grid:scan", "bucket_start", |s| {
        let start = &s.b.grid.bucket_start;
        TraceData::U32(start[..start.len() - 1].to_vec())
    });
    s.point("build_grid:sort", "sorted_ids", |s| TraceData::U32(s.b.grid.entries.iter().map(|e| e.id()).collect()));
    if s.cond.renumber {
        reorder_agents(&mut s.b.grid, s.a, &mut s.b.reorder_scratch);
    }
    // Dense-order copies of the velocities and classes for the force passes.
    s.b.grid.gather_agents(s.a.vel, s.a.class);
    // Their neighbour lists, checked against this build (rebuilt when due).
    let (p, class, n_def, adaptive) = (s.p, &*s.a.class, s.a.n_defense, s.cond.adaptive);
    s.b.grid.refresh_lists(s.a.pos, |i| olfati_saber::pair_radius(i, p, class, n_def, adaptive));
}

/// `detect`: the sensed flags, then their index for propagate's early exit.
/// Under uncertain sensing (`[sensing]`) also each perceived threat's
/// estimated position; with its keys at their defaults the paper's kernel.
pub fn detect<V: Model>(s: &mut CpuStep<'_, '_, V>) {
    let view = view!(s);
    let alert = &*s.a.alert;
    let sight = (s.p.line_of_sight != 0).then_some(s.obstacles);
    let reports = crate::network::Reports { p: s.p, orig: &*s.a.orig_id, step: s.cond.step };
    if s.p.detection == 0 && s.p.sensing_estimate == 0 {
        par_map(&mut s.b.sensed, |i| detect::detect(i, &view, alert, sight, &reports));
    } else {
        let out = s.b.sensed.par_iter_mut().zip(s.b.perceived_pos.par_iter_mut());
        out.with_min_len(PAR_CHUNK)
            .enumerate()
            .for_each(|(i, (f, e))| (*f, *e) = detect::sense(i, &view, alert, sight, &reports));
    }
    s.b.grid.index_flags(&s.b.sensed);
}

/// `propagate`: the alert bits of the defense.
pub fn propagate<V: Model>(s: &mut CpuStep<'_, '_, V>) {
    // A constrained network: the `network` pass propagates instead.
    if s.p.network_on != 0.0 {
        return;
    }
    let view = view!(s);
    let sensed = &s.b.sensed;
    let sight = (s.p.line_of_sight != 0).then_some(s.obstacles);
    par_map(&mut s.a.alert[..s.a.n_defense], |i| propagate::propagate(i, &view, sensed, sight));
}

/// `reduce_threats`: the counts and sums of the threat analysis.
/// The perceived threats' positions are their sensed estimates where
/// `sensing.noise_sigma > 0` (`perceived_pos`, written by `detect`).
pub fn reduce_threats<V: Model>(s: &mut CpuStep<'_, '_, V>) {
    let n_def = s.a.n_defense;
    let pos: &[V] = if s.p.sensing_estimate != 0 { &s.b.perceived_pos } else { s.a.pos };
    let sums = crate::cpu::reduce_threats::reduce_threats(
        pos,
        s.a.class,
        s.a.alert,
        &s.b.sensed,
        n_def,
        &mut s.b.reduce_scratch,
    );
    let p_c = centroid(&sums).unwrap_or(V::ZERO);
    s.point("reduce_threats:centroid", "centroid", |_| TraceData::vectors(&[p_c]));
    let pos: &[V] = if s.p.sensing_estimate != 0 { &s.b.perceived_pos } else { s.a.pos };
    s.spread = reduce_spread(pos, &s.b.sensed, n_def, p_c, &mut s.b.pair_scratch);
    s.sums = sums;
    if s.p.analysis == 1 {
        let b = &mut *s.b;
        let pos: &[V] = if s.p.sensing_estimate != 0 { &b.perceived_pos } else { s.a.pos };
        let (gap, max) = (s.p.cluster_gap, s.p.max_clusters);
        let clusters = V::front_clusters(pos, &b.sensed, n_def, s.leaders.q_d, (gap, max), &mut b.front_of);
        s.clusters = cluster_sums(pos, &b.front_of, clusters, &mut b.reduce_scratch, &mut b.pair_scratch);
        s.point("reduce_threats:assign", "front_of", |s| TraceData::U32(s.b.front_of.clone()));
    }
}

/// `select_barrier`: the barrier units of the step.
pub fn select_barrier<V: Model>(s: &mut CpuStep<'_, '_, V>) {
    let n_def = s.a.n_defense;
    select_barrier::select_barrier(
        &mut s.a.barrier[..n_def],
        &mut s.b.keys,
        &mut s.b.sector,
        s.a.pos,
        s.a.class,
        s.a.alert,
        s.leaders.q_d,
        &s.analysis,
    );
}

/// `alpha`: the pair forces on the defense (the pass sets the defense's force).
pub fn alpha<V: Model>(s: &mut CpuStep<'_, '_, V>) {
    let view = view!(s);
    par_map(&mut s.b.force[..s.a.n_defense], |i| alpha::alpha(i, &view));
}

/// `skin`: the skin force, added.
pub fn skin<V: Model>(s: &mut CpuStep<'_, '_, V>) {
    let view = view!(s);
    par_add(&mut s.b.force[..s.a.n_defense], |i| skin::skin(i, &view));
}

/// `barrier`: the barrier units' forces, added, with their targets and pushes.
pub fn barrier<V: Model>(s: &mut CpuStep<'_, '_, V>) {
    let view = view!(s);
    let (analysis, bits) = (&s.analysis, &*s.a.barrier);
    par_map(&mut s.b.barrier_out, |i| barrier::barrier(i, &view, analysis, bits));
    let b = &mut *s.b;
    for (i, o) in b.barrier_out.iter().enumerate() {
        b.force[i] += o.force;
        b.target[i] = o.target;
        b.push[i] = o.push;
    }
}

/// `olfati_saber`: the threats' law (and the traditional defense's); sets the force.
pub fn olfati_saber<V: Model>(s: &mut CpuStep<'_, '_, V>) {
    let view = view!(s);
    let first = if s.cond.adaptive { s.a.n_defense } else { 0 };
    par_map(&mut s.b.force[first..], |j| olfati_saber::olfati_saber(j + first, &view));
}

/// `barrier_reaction`: the reactions of the barrier units' pushes on the threats, added.
pub fn barrier_reaction<V: Model>(s: &mut CpuStep<'_, '_, V>) {
    let view = view!(s);
    let n_def = s.a.n_defense;
    let (target, push) = (&s.b.target, &s.b.push);
    par_add(&mut s.b.force[n_def..], |j| barrier::barrier_reaction(j + n_def, &view, target, push));
}

/// `contact`: contact between the groups, added at both ends.
pub fn contact<V: Model>(s: &mut CpuStep<'_, '_, V>) {
    let view = view!(s);
    par_add(&mut s.b.force, |i| contact::contact(i, &view));
}

/// `obstacle` (issue 22): the beta-agents' force of the obstacles near each
/// agent of either group, added (`crate::obstacle::beta::beta_force`).
pub fn obstacle<V: Model>(s: &mut CpuStep<'_, '_, V>) {
    let (set, p, pos, vel) = (s.obstacles, s.p, &*s.a.pos, &*s.a.vel);
    par_add(&mut s.b.force, |i| crate::obstacle::beta::beta_force(set, p, pos[i], vel[i]));
}

/// `obstacle_clamp` (issue 22): every agent back outside every obstacle after
/// integration (`crate::obstacle::beta::clamp_agent`).
pub fn obstacle_clamp<V: Model>(s: &mut CpuStep<'_, '_, V>) {
    let (set, dt) = (s.obstacles, s.p.dt);
    let (pos, vel) = (&mut *s.a.pos, &mut *s.a.vel);
    pos.par_iter_mut().zip(vel.par_iter_mut()).with_min_len(PAR_CHUNK).for_each(|(x, v)| {
        (*x, *v) = crate::obstacle::beta::clamp_agent(set, *x, *v, dt);
    });
}

/// `integrate`: the new velocities and positions.
pub fn integrate<V: Model>(s: &mut CpuStep<'_, '_, V>) {
    let view = view!(s);
    let orig_id = &*s.a.orig_id;
    let (force, external) = (&s.b.force, s.external);
    par_map(&mut s.b.new_state, |i| {
        let f = match external {
            Some(e) => integrate::with_external(force[i], e[orig_id[i] as usize]),
            None => force[i],
        };
        integrate::integrate_agent(i, &view, f)
    });
    for (i, &(p, v)) in s.b.new_state.iter().enumerate() {
        s.a.pos[i] = p;
        s.a.vel[i] = v;
    }
}
