//! Per-pass traces of one step: the output buffers of every pass, recorded by
//! each backend when asked, so that `skinswarm verify` and the equivalence
//! tests can compare the CPU twin and the GPU pass by pass and buffer by buffer.

use glam::{Vec2, Vec3A};

use crate::analysis::ThreatAnalysis;
use crate::buffers::ElemKind;
use crate::cpu::build_grid::GridEntry;
use crate::cpu::reduce_threats::cluster::{ClusterSums, MAX_CLUSTERS};
use crate::cpu::reduce_threats::{SpreadSums, ThreatSums};
use crate::space::Vector;

/// The content of one traced buffer.
#[derive(Clone, Debug, PartialEq)]
pub enum TraceData {
    /// Integers and flags: compared exactly.
    U32(Vec<u32>),
    /// Vectors (forces, positions): compared with a tolerance.
    Vec2(Vec<Vec2>),
    /// Vectors of a 3-D space, compared as [`TraceData::Vec2`].
    Vec3(Vec<Vec3A>),
    /// Named scalars (reduction results, analysis): compared with a tolerance.
    Scalars(Vec<(&'static str, f64)>),
}

impl TraceData {
    /// A buffer's elements of kind `kind`, from their bytes, in the space of `V`.
    pub fn of<V: Vector + bytemuck::Pod>(kind: ElemKind, bytes: &[u8]) -> TraceData {
        match kind {
            ElemKind::U32 => TraceData::U32(bytemuck::pod_collect_to_vec(bytes)),
            ElemKind::Vector => TraceData::vectors::<V>(&bytemuck::pod_collect_to_vec(bytes)),
        }
    }

    /// Vectors of the space of `V` (2-D: [`TraceData::Vec2`], 3-D: [`TraceData::Vec3`]).
    pub fn vectors<V: Vector>(v: &[V]) -> TraceData {
        let c = |p: &V, i: usize| if i < V::DIM { p.component(i) } else { 0.0 };
        match V::DIM {
            2 => TraceData::Vec2(v.iter().map(|p| Vec2::new(c(p, 0), c(p, 1))).collect()),
            _ => TraceData::Vec3(v.iter().map(|p| Vec3A::new(c(p, 0), c(p, 1), c(p, 2))).collect()),
        }
    }
}

/// One traced buffer after one pass.
#[derive(Clone, Debug, PartialEq)]
pub struct TraceEntry {
    /// The pass that wrote it.
    pub pass: &'static str,
    /// The buffer.
    pub buffer: &'static str,
    /// Its content.
    pub data: TraceData,
}

/// The trace of one step.
pub type Trace = Vec<TraceEntry>;

/// Records `data` under (`pass`, `buffer`) when tracing.
pub fn record(
    trace: &mut Option<&mut Trace>,
    pass: &'static str,
    buffer: &'static str,
    data: impl FnOnce() -> TraceData,
) {
    if let Some(t) = trace.as_deref_mut() {
        t.push(TraceEntry { pass, buffer, data: data() });
    }
}

/// Largest differences between two traced buffers.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Diff {
    /// Elements compared.
    pub len: usize,
    /// Integer elements that differ.
    pub mismatches: usize,
    /// Largest absolute difference of a float component.
    pub max_abs: f64,
    /// Largest relative difference `|a - b| / max(|a|, |b|, floor)`.
    pub max_rel: f64,
}

/// Compares two buffers; `floor` keeps relative differences of tiny values meaningful.
pub fn diff(a: &TraceData, b: &TraceData, floor: f64) -> Option<Diff> {
    let mut d = Diff::default();
    let mut float = |x: f64, y: f64| {
        let abs = (x - y).abs();
        let scale = x.abs().max(y.abs()).max(floor);
        d.max_abs = d.max_abs.max(abs);
        d.max_rel = d.max_rel.max(abs / scale);
        if x.is_nan() != y.is_nan() {
            d.max_abs = f64::INFINITY;
            d.max_rel = f64::INFINITY;
        }
    };
    match (a, b) {
        (TraceData::U32(x), TraceData::U32(y)) if x.len() == y.len() => {
            d.len = x.len();
            d.mismatches = x.iter().zip(y).filter(|(p, q)| p != q).count();
        }
        (TraceData::Vec2(x), TraceData::Vec2(y)) if x.len() == y.len() => {
            d.len = x.len();
            for (p, q) in x.iter().zip(y) {
                float(p.x as f64, q.x as f64);
                float(p.y as f64, q.y as f64);
            }
        }
        (TraceData::Vec3(x), TraceData::Vec3(y)) if x.len() == y.len() => {
            d.len = x.len();
            for (p, q) in x.iter().zip(y) {
                for i in 0..3 {
                    float(p[i] as f64, q[i] as f64);
                }
            }
        }
        (TraceData::Scalars(x), TraceData::Scalars(y)) if x.len() == y.len() => {
            d.len = x.len();
            for ((na, p), (nb, q)) in x.iter().zip(y) {
                if na != nb {
                    return None;
                }
                float(*p, *q);
            }
        }
        _ => return None,
    }
    Some(d)
}

/// Records the grid entries as ids, cells and positions.
pub fn trace_entries(trace: &mut Option<&mut Trace>, entries: &[GridEntry]) {
    trace_entries_of::<Vec2>(trace, entries);
}

/// [`trace_entries`] in the space of `V` (a cell's components in order, as
/// the entry lays them out: words 2-3 of a 2-D entry, 0-2 of a 3-D one).
pub fn trace_entries_of<V: Vector>(trace: &mut Option<&mut Trace>, entries: &[V::Entry]) {
    use crate::space::Entry;
    record(trace, "build_grid", "entries.id", || TraceData::U32(entries.iter().map(|e| e.id()).collect()));
    record(trace, "build_grid", "entries.cell", || {
        let cell = if V::DIM == 2 { 2..4 } else { 0..3 };
        TraceData::U32(
            entries
                .iter()
                .flat_map(|e| bytemuck::cast_slice::<_, u32>(std::slice::from_ref(e))[cell.clone()].to_vec())
                .collect(),
        )
    });
    record(trace, "build_grid", "entries.pos", || {
        TraceData::vectors(&entries.iter().map(|e| e.pos()).collect::<Vec<V>>())
    });
}

/// Names of the clustered reductions' scalars, per cluster.
const CLUSTER_SCALARS: [[&str; 5]; MAX_CLUSTERS] = [
    ["cluster0_count", "cluster0_sum_x", "cluster0_sum_y", "cluster0_dist", "cluster0_dist2"],
    ["cluster1_count", "cluster1_sum_x", "cluster1_sum_y", "cluster1_dist", "cluster1_dist2"],
    ["cluster2_count", "cluster2_sum_x", "cluster2_sum_y", "cluster2_dist", "cluster2_dist2"],
    ["cluster3_count", "cluster3_sum_x", "cluster3_sum_y", "cluster3_dist", "cluster3_dist2"],
];

/// Names of the analysis' scalars, per front.
const FRONT_SCALARS: [[&str; 4]; MAX_CLUSTERS] = [
    ["front0_n_barrier", "front0_d_x", "front0_d_y", "front0_i_threat"],
    ["front1_n_barrier", "front1_d_x", "front1_d_y", "front1_i_threat"],
    ["front2_n_barrier", "front2_d_x", "front2_d_y", "front2_i_threat"],
    ["front3_n_barrier", "front3_d_x", "front3_d_y", "front3_i_threat"],
];

/// The reduction results as named scalars (the clusters' always, zero in the
/// single analysis); in 3-D the `z` components follow the planar list.
pub fn sums_scalars<V: Vector>(s: &ThreatSums<V>, sp: &SpreadSums, c: &ClusterSums<V>) -> TraceData {
    let mut v = vec![
        ("n_perceived", s.n_perceived as f64),
        ("n_alerted", s.n_alerted as f64),
        ("n_alerted_outer", s.n_alerted_outer as f64),
        ("sum_x", s.sum_pos.component(0) as f64),
        ("sum_y", s.sum_pos.component(1) as f64),
        ("sum_dist", sp.sum_dist as f64),
        ("sum_dist2", sp.sum_dist2 as f64),
        ("n_clusters", c.clusters.n as f64),
    ];
    for (k, names) in CLUSTER_SCALARS.iter().enumerate() {
        let values = [c.clusters.count[k] as f64, c.sum_pos[k].component(0) as f64, c.sum_pos[k].component(1) as f64];
        let spread = [c.spread[k].x as f64, c.spread[k].y as f64];
        v.extend(names.iter().copied().zip(values.into_iter().chain(spread)));
    }
    if V::DIM > 2 {
        v.push(("sum_z", s.sum_pos.component(2) as f64));
        for (k, name) in CLUSTER_Z.iter().enumerate() {
            v.push((name, c.sum_pos[k].component(2) as f64));
        }
    }
    TraceData::Scalars(v)
}

/// Names of the clusters' `z` sums (3-D).
const CLUSTER_Z: [&str; MAX_CLUSTERS] = ["cluster0_sum_z", "cluster1_sum_z", "cluster2_sum_z", "cluster3_sum_z"];

/// Names of the fronts' `z` directions (3-D).
const FRONT_Z: [&str; MAX_CLUSTERS] = ["front0_d_z", "front1_d_z", "front2_d_z", "front3_d_z"];

/// The analysis as named scalars; in 3-D the `z` components follow the planar list.
pub fn analysis_scalars<V: Vector>(a: &ThreatAnalysis<V>) -> TraceData {
    let mut v = vec![
        ("n_p", a.n_p as f64),
        ("kappa", a.kappa as f64),
        ("i_threat", a.i_threat as f64),
        ("sigma_repel", a.sigma_repel as f64),
        ("beta_barrier", a.beta_barrier as f64),
        ("sigma_strength", a.sigma_strength as f64),
        ("rho_perception", a.rho_perception as f64),
        ("n_barrier", a.n_barrier as f64),
        ("d_threat_x", a.d_threat.component(0) as f64),
        ("d_threat_y", a.d_threat.component(1) as f64),
        ("n_fronts", a.n_fronts as f64),
    ];
    for (f, names) in a.fronts.iter().zip(FRONT_SCALARS) {
        let values =
            [f.n_barrier as f64, f.d_threat.component(0) as f64, f.d_threat.component(1) as f64, f.i_threat as f64];
        v.extend(names.into_iter().zip(values));
    }
    if V::DIM > 2 {
        v.push(("d_threat_z", a.d_threat.component(2) as f64));
        for (f, name) in a.fronts.iter().zip(FRONT_Z) {
            v.push((name, f.d_threat.component(2) as f64));
        }
    }
    TraceData::Scalars(v)
}
