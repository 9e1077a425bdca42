//! The GPU runner: one step of [`GpuSim`], the plan of [`crate::step::STEP`]
//! executed stage by stage. Dispatches are recorded into one encoder; the
//! host stage of the threat analysis submits it and waits for the one
//! fixed-size readback of the step (counters, tree sums, the selection's
//! flags), runs the shared analysis and writes the members' `Step` values
//! for the passes after it. With the look-ahead ([`crate::gpu::ahead`]) that
//! readback came with the last metric sums, and the passes before the host
//! stage have run already: the step then does not wait at all. Tracing
//! (`verify`) reads each pass's outputs.

use crate::analysis::ThreatAnalysis;
use crate::buffers::ElemKind;
use crate::cpu::dimension::Model;
use crate::cpu::reduce_threats::cluster::{ClusterSums, Clusters, MAX_CLUSTERS};
use crate::cpu::reduce_threats::{SpreadSums, ThreatSums};
use crate::error::{Error, Result};
use crate::gpu::runner::{Op, Plan, PlanStage};
use crate::gpu::sim::{GpuSim, Readback};
use crate::gpu::types::{push_step, GpuCounters, GpuSelect};
use crate::params::Analysis;
use crate::scenario::Scenario;
use crate::state::Leaders;
use crate::step::run::{run_step, Reduced, Runner};
use crate::step::{Conditions, Extent, Out, Pass, Slot};
use crate::trace::{analysis_scalars, record, sums_scalars, trace_entries_of, Trace, TraceData};

/// The `(d, d^2)` pair of a spread tree's sum (its first two components).
fn pair<V: Model>(v: V) -> glam::Vec2 {
    glam::Vec2::new(v.component(0), v.component(1))
}

impl<V: Model> GpuSim<V> {
    /// Advances one step; with `trace` (single simulations), records every
    /// pass's outputs. Returns each member's threat analysis.
    pub fn step_traced(&mut self, trace: Option<&mut Trace>) -> Result<&[ThreatAnalysis<V>]> {
        if self.profiler_on() {
            // Fold the previous step's timestamps into the totals, freeing the queries.
            self.pass_milliseconds()?;
        }
        let k = self.members.len();
        assert!(trace.is_none() || k == 1, "traces are recorded for single simulations");
        // The first half of this step already ran with the last metric sums
        // (the look-ahead, crate::gpu::ahead): go on from its readback. A traced
        // step runs whole (its passes' outputs are recorded as they run).
        let prefetched = if trace.is_some() {
            self.settle()?;
            None
        } else {
            self.take_ahead()
        };
        let members = self.members.iter().map(|m| &m.sc).zip(&self.params);
        let mut cond = Conditions::of_step(members, self.step_index, self.external);
        let mut analyses = std::mem::take(&mut self.analyses);
        analyses.clear();
        analyses.resize(k, ThreatAnalysis::default());
        self.write_steps(&analyses);
        let enc = self.ctx.device.create_command_encoder(&Default::default());
        let plan = std::mem::replace(&mut self.plan, crate::gpu::runner::Plan { stages: Vec::new() });
        let skip = if prefetched.is_some() { crate::gpu::ahead::host_stage().unwrap_or(0) } else { 0 };
        let mut run = GpuRun { sim: self, plan: &plan, enc: Some(enc), trace, analyses, prefetched, skip };
        let result = run_step(&mut run, &mut cond);
        let (enc, analyses) = (run.enc.take(), std::mem::take(&mut run.analyses));
        self.plan = plan;
        self.analyses = analyses;
        result?;
        if let Some(enc) = enc {
            self.ctx.queue.submit([enc.finish()]);
        }
        self.ctx.check("running a step")?;
        self.step_index += 1;
        Ok(&self.analyses)
    }

    /// The host stage's readback `rb`, checked.
    fn checked(&self, rb: Readback<V>) -> Result<Readback<V>> {
        for m in 0..self.members.len() {
            if rb.select[m * MAX_CLUSTERS..(m + 1) * MAX_CLUSTERS].iter().any(|s| s.error != 0) {
                return Err(Error::Gpu {
                    during: "selecting the barrier units".into(),
                    message: format!(
                        "member {m}: a radix histogram held fewer candidates than still needed in the \
                         previous step (the GPU's counts disagree with its own histograms)"
                    ),
                });
            }
        }
        Ok(rb)
    }

    /// Records the operations `ops` into `enc`.
    /// When tracing, each trace point submits what was recorded and reads its buffers.
    pub(crate) fn exec(
        &self,
        enc: &mut wgpu::CommandEncoder,
        ops: &[Op],
        cond: &Conditions,
        trace: &mut Option<&mut Trace>,
    ) -> Result<()> {
        for op in ops {
            match op {
                Op::Clear(bufs) => {
                    for &b in bufs {
                        enc.clear_buffer(self.buf.get(b), 0, None);
                    }
                }
                Op::Dispatch(b) => self.dispatch(enc, b),
                Op::Indirect(b, args) => self.dispatch_with(enc, b, Some(self.buf.get(*args))),
                Op::Unbound { entry, var } => {
                    return Err(Error::Internal {
                        message: format!("entry point {entry} ran before its buffer `{var}` was created"),
                    })
                }
                Op::Save(slot) => self.save(enc, *slot),
                Op::Renumber(gathers, ids) => {
                    for &(ref pass, array, bytes) in gathers {
                        self.dispatch(enc, pass);
                        enc.copy_buffer_to_buffer(
                            &self.buf.scratch,
                            0,
                            self.buf.get(array),
                            0,
                            bytes * self.len() as u64,
                        );
                    }
                    self.dispatch(enc, ids);
                }
                Op::Point(point, outs) if trace.is_some() => {
                    let recorded = std::mem::replace(enc, self.ctx.device.create_command_encoder(&Default::default()));
                    self.ctx.queue.submit([recorded.finish()]);
                    self.record_outs(trace, point, outs)?;
                }
                Op::Point(..) => {}
                Op::If(w, inner) if w.holds(cond) => self.exec(enc, inner, cond, trace)?,
                Op::If(..) => {}
                Op::Rounds(n, inner) => {
                    for _ in 0..*n {
                        self.exec(enc, inner, cond, trace)?;
                    }
                }
            }
        }
        Ok(())
    }

    /// Copies the members' values of `slot` into the readback (where [`Slot::range`] puts them).
    fn save(&self, enc: &mut wgpu::CommandEncoder, slot: Slot) {
        let (at, bytes) = slot.range_in(Self::DIM, self.members.len());
        // The trees' final sums are vectors of `partials`.
        let sum = std::mem::size_of::<V>() as u64;
        let (src, from) = match slot {
            Slot::SumPos | Slot::Spread => (&self.buf.partials, sum * self.finals),
            Slot::FrontSums | Slot::FrontSpread => (&self.buf.partials, sum * self.front_finals),
            Slot::Counters => (&self.buf.counters, 0),
            Slot::Select => (&self.buf.select_state, 0),
        };
        enc.copy_buffer_to_buffer(src, from, &self.buf.readback, at, bytes);
    }

    /// Bytes of the host stage's readback (all members).
    pub(crate) fn readback_bytes(&self) -> u64 {
        (Slot::per_member_in(Self::DIM) * self.members.len()) as u64
    }

    /// Reads the host stage's readback: the step's one wait for the device.
    fn read_readback(&self) -> Result<Readback<V>> {
        let raw = self.ctx.read(&self.buf.readback, 0, self.readback_bytes())?;
        self.parse_readback(&raw)
    }

    /// The host stage's readback from its bytes `raw`.
    pub(crate) fn parse_readback(&self, raw: &[u8]) -> Result<Readback<V>> {
        let k = self.members.len();
        let dim = Self::DIM;
        fn part<T: bytemuck::Pod>(raw: &[u8], slot: Slot, dim: crate::gpu::shader::Dim, k: usize) -> Result<Vec<T>> {
            let (at, bytes) = slot.range_in(dim, k);
            let fits = std::mem::size_of::<T>() == slot.elem_bytes_in(dim) && raw.len() as u64 >= at + bytes;
            // Unaligned-safe: the vectors of 3-D are 16-byte aligned in Rust.
            fits.then(|| bytemuck::pod_collect_to_vec(&raw[at as usize..(at + bytes) as usize])).ok_or_else(|| {
                Error::Internal {
                    message: format!("the readback's slot {slot:?} does not hold {k} members' values of its type"),
                }
            })
        }
        let sum_pos: Vec<V> = part(raw, Slot::SumPos, dim, k)?;
        let spread: Vec<V> = part(raw, Slot::Spread, dim, k)?;
        let counters: Vec<GpuCounters> = part(raw, Slot::Counters, dim, k)?;
        let select: Vec<GpuSelect> = part(raw, Slot::Select, dim, k)?;
        let front_sums: Vec<V> = part(raw, Slot::FrontSums, dim, k)?;
        let front_spread: Vec<V> = part(raw, Slot::FrontSpread, dim, k)?;
        let lanes = |v: &[V], m: usize| -> [V; MAX_CLUSTERS] { std::array::from_fn(|l| v[m * MAX_CLUSTERS + l]) };
        Ok(Readback {
            sums: (0..k)
                .map(|m| ThreatSums {
                    n_perceived: counters[m].n_perceived,
                    sum_pos: sum_pos[m],
                    n_alerted: counters[m].n_alerted,
                    n_alerted_outer: counters[m].n_alerted_outer,
                    group_perceived: counters[m].group_perceived,
                })
                .collect(),
            spread: spread
                .iter()
                .map(|&v| SpreadSums { sum_dist: v.component(0), sum_dist2: v.component(1) })
                .collect(),
            clusters: (0..k)
                .map(|m| {
                    let c = &counters[m];
                    let n = c.n_clusters;
                    // The clusters exist only where the clustered analysis ran this step.
                    if self.members[m].sc.response.analysis != Analysis::Clustered {
                        return ClusterSums::default();
                    }
                    ClusterSums {
                        clusters: Clusters { n, count: c.cluster_count, ..Default::default() },
                        sum_pos: lanes(&front_sums, m),
                        spread: lanes(&front_spread, m).map(pair),
                    }
                })
                .collect(),
            select,
        })
    }

    /// Uploads every member's Step: its leaders and analysis.
    pub(crate) fn write_steps(&mut self, an: &[ThreatAnalysis<V>]) {
        self.steps.clear();
        for (m, a) in self.members.iter().zip(an) {
            push_step(&mut self.steps, &m.leaders, a, self.step_index);
        }
        self.ctx.queue.write_buffer(&self.buf.step, 0, &self.steps);
    }

    /// Records `outs` under `label` (a pass's name after it, or a trace point's; all submitted).
    fn record_outs(&self, trace: &mut Option<&mut Trace>, label: &'static str, outs: &[Out]) -> Result<()> {
        let n = self.len();
        let len = |e: Extent| match e {
            Extent::Agents => n,
            Extent::Defense => self.n_defense(),
            Extent::Cells => self.table_len(),
            Extent::Members => self.members.len(),
        };
        for out in outs {
            match *out {
                Out::Buf(b, e) | Out::Words(b, e) | Out::Vectors(b, e) => {
                    let data = match out.kind() {
                        Some(ElemKind::U32) => TraceData::U32(self.read_u32(self.buf.get(b), len(e))?),
                        Some(ElemKind::Vector) => TraceData::vectors(&self.read_vectors(self.buf.get(b), len(e))?),
                        None => {
                            return Err(Error::Internal {
                                message: format!("{label} traces `{}`, which has no element type", b.name()),
                            })
                        }
                    };
                    record(trace, label, b.name(), || data);
                }
                Out::Grid => {
                    let raw = self.ctx.read(&self.buf.entries, 0, (std::mem::size_of::<V::Entry>() * n) as u64)?;
                    let entries: Vec<V::Entry> = bytemuck::pod_collect_to_vec(&raw);
                    let start = self.read_u32(&self.buf.bucket_start, self.table_len() + 1)?;
                    record(trace, label, "bucket_start", || TraceData::U32(start));
                    trace_entries_of::<V>(trace, &entries);
                }
                Out::Sums => {
                    let rb = self.read_readback()?;
                    record(trace, label, "sums", || sums_scalars(&rb.sums[0], &rb.spread[0], &rb.clusters[0]));
                }
                Out::Analysis => {
                    let a = self.analyses.first().copied().unwrap_or_default();
                    record(trace, label, "analysis", || analysis_scalars(&a));
                }
            }
        }
        Ok(())
    }
}

/// The GPU's side of the step loop: the plan's operations recorded into one
/// encoder, submitted at the host stage (and at each trace point and after
/// each pass when tracing).
struct GpuRun<'g, 't, V: Model> {
    sim: &'g mut GpuSim<V>,
    plan: &'g Plan,
    /// The open encoder (taken by the caller at the end).
    enc: Option<wgpu::CommandEncoder>,
    trace: Option<&'t mut Trace>,
    analyses: Vec<ThreatAnalysis<V>>,
    /// The readback of this step's reductions when the look-ahead read it.
    prefetched: Option<Readback<V>>,
    /// Stages before this one already ran (the look-ahead's first half).
    skip: usize,
}

impl<V: Model> GpuRun<'_, '_, V> {
    /// Submits what was recorded, opening a new encoder.
    fn submit(&mut self) {
        if let Some(enc) = self.enc.take() {
            self.enc = Some(self.sim.submit(enc));
        }
    }
}

impl<V: Model> Runner<V> for GpuRun<'_, '_, V> {
    type Error = Error;

    fn run_pass(&mut self, stage: usize, p: &'static Pass, cond: &Conditions) -> Result<()> {
        if stage < self.skip {
            return Ok(());
        }
        let Some(PlanStage::Pass(_, ops)) = self.plan.stages.get(stage) else {
            return Err(Error::Internal { message: format!("the GPU plan has no stage {stage} for pass {}", p.name) });
        };
        let enc = self.enc.get_or_insert_with(|| self.sim.ctx.device.create_command_encoder(&Default::default()));
        self.sim.exec(enc, ops, cond, &mut self.trace)?;
        if self.trace.is_some() {
            self.submit();
            self.sim.record_outs(&mut self.trace, p.name, p.traces)?;
        }
        Ok(())
    }

    fn reductions(&mut self, f: &mut dyn FnMut(Reduced<'_, V>)) -> Result<()> {
        let rb = match self.prefetched.take() {
            Some(rb) => rb,
            None => {
                // The step's one wait for the device.
                self.submit();
                self.sim.read_readback()?
            }
        };
        let rb = self.sim.checked(rb)?;
        for (m, (mb, analysis)) in self.sim.members.iter_mut().zip(self.analyses.iter_mut()).enumerate() {
            f(Reduced {
                sc: &mb.sc,
                leaders: &mb.leaders,
                n_defense: mb.range.n_defense,
                sums: &rb.sums[m],
                spread: &rb.spread[m],
                clusters: &rb.clusters[m],
                analysis,
                reports: &mut mb.reports,
            });
        }
        self.sim.write_steps(&self.analyses);
        if self.trace.is_some() {
            // A pass after the analysis may trace it (`Out::Analysis`).
            self.sim.analyses.clone_from(&self.analyses);
        }
        Ok(())
    }

    fn leaders(&mut self, f: &mut dyn FnMut(&Scenario, &mut Leaders<V>)) {
        for m in &mut self.sim.members {
            f(&m.sc, &mut m.leaders);
        }
    }

    fn analyses(&self) -> &[ThreatAnalysis<V>] {
        &self.analyses
    }

    fn trace(&mut self) -> Option<&mut Trace> {
        self.trace.as_deref_mut()
    }
}
