//! The GPU runner: one step of [`GpuSim`], the plan of [`crate::step::STEP`]
//! executed stage by stage. Dispatches are recorded into one encoder; the
//! host stage of the threat analysis submits it and waits for the one
//! fixed-size readback of the step (counters, tree sums, the selection's
//! flags), runs the shared analysis and writes the members' `Step` values
//! for the passes after it. Tracing (`verify`) reads each pass's outputs.

use glam::Vec2;

use crate::analysis::{analyse, ThreatAnalysis};
use crate::buffers::{ElemKind, Vector};
use crate::cpu::build_grid::GridEntry;
use crate::cpu::reduce_threats::cluster::{ClusterSums, Clusters, MAX_CLUSTERS};
use crate::cpu::reduce_threats::{SpreadSums, ThreatSums};
use crate::error::{Error, Result};
use crate::gpu::runner::{Op, PlanStage};
use crate::gpu::sim::GpuSim;
use crate::gpu::types::{GpuCounters, GpuSelect, GpuStep};
use crate::params::{Analysis, DefenseModel};
use crate::step::{Conditions, Extent, Host, Out, Pass, Slot};
use crate::trace::{analysis_scalars, record, sums_scalars, trace_entries, Trace, TraceData};

/// The host stage's readback, parsed: per member.
struct Readback {
    sums: Vec<ThreatSums>,
    spread: Vec<SpreadSums>,
    clusters: Vec<ClusterSums>,
    select: Vec<GpuSelect>,
}

impl GpuSim {
    /// Advances one step; with `trace` (single simulations), records every
    /// pass's outputs. Returns each member's threat analysis.
    pub fn step_traced(&mut self, mut trace: Option<&mut Trace>) -> Result<&[ThreatAnalysis]> {
        if self.profiler_on() {
            // Fold the previous step's timestamps into the totals, freeing the queries.
            self.pass_milliseconds()?;
        }
        let k = self.members.len();
        assert!(trace.is_none() || k == 1, "traces are recorded for single simulations");
        let sc0 = &self.members[0].sc;
        let every = sc0.grid.reorder_every;
        let mut cond = Conditions {
            adaptive: sc0.model == DefenseModel::Adaptive,
            skin: self.members.iter().any(|m| m.sc.skin.enabled),
            reaction: false,
            renumber: every > 0 && self.step_index % every == 0,
            external: self.external,
            clustered: self.members.iter().any(|m| m.sc.response.analysis == Analysis::Clustered),
        };
        let mut analyses = std::mem::take(&mut self.analyses);
        analyses.clear();
        analyses.resize(k, ThreatAnalysis::default());
        self.write_steps(&analyses);
        let enc = self.ctx.device.create_command_encoder(&Default::default());
        let plan = std::mem::replace(&mut self.plan, crate::gpu::runner::Plan { stages: Vec::new() });
        let result = self.run_stages(&plan, enc, &mut trace, &mut cond, &mut analyses);
        self.plan = plan;
        self.ctx.queue.submit([result?.finish()]);
        self.ctx.check("running a step")?;
        self.step_index += 1;
        self.analyses = analyses;
        Ok(&self.analyses)
    }

    /// Runs the plan's stages, recording into `enc` and submitting at the host
    /// stage (and after each pass when tracing); returns the open encoder.
    fn run_stages(
        &mut self,
        plan: &crate::gpu::runner::Plan,
        mut enc: wgpu::CommandEncoder,
        trace: &mut Option<&mut Trace>,
        cond: &mut Conditions,
        analyses: &mut [ThreatAnalysis],
    ) -> Result<wgpu::CommandEncoder> {
        for stage in &plan.stages {
            match stage {
                PlanStage::Pass(p, ops) if p.when.holds(cond) => {
                    self.exec(&mut enc, ops, cond)?;
                    if trace.is_some() {
                        enc = self.submit(enc);
                        self.trace_pass(trace, p)?;
                    }
                }
                PlanStage::Pass(..) => {}
                PlanStage::Host(Host::AnalyseThreats) if cond.adaptive => {
                    enc = self.submit(enc);
                    self.analyse(trace, analyses)?;
                    cond.reaction = analyses.iter().any(|a| a.n_barrier > 0);
                    self.write_steps(analyses);
                }
                PlanStage::Host(Host::AnalyseThreats) => {}
                PlanStage::Host(Host::AdvanceLeaders) => {
                    for m in &mut self.members {
                        m.leaders.advance(&m.sc);
                    }
                }
            }
        }
        Ok(enc)
    }

    /// The host stage of the threat analysis, from the step's one readback.
    fn analyse(&self, trace: &mut Option<&mut Trace>, analyses: &mut [ThreatAnalysis]) -> Result<()> {
        let rb = self.read_readback()?;
        for (m, an) in analyses.iter_mut().enumerate() {
            if rb.select[m * MAX_CLUSTERS..(m + 1) * MAX_CLUSTERS].iter().any(|s| s.error != 0) {
                return Err(Error::Gpu {
                    during: "selecting the barrier units".into(),
                    message: format!(
                        "member {m}: a radix histogram held fewer candidates than still needed in the \
                         previous step (the GPU's counts disagree with its own histograms)"
                    ),
                });
            }
            let mb = &self.members[m];
            let (n_def, q_d) = (mb.range.n_defense, mb.leaders.q_d);
            *an = analyse(&rb.sums[m], &rb.spread[m], &rb.clusters[m], n_def, q_d, &mb.sc.response);
            record(trace, "analyse_threats", "analysis", || analysis_scalars(an));
        }
        Ok(())
    }

    /// Records the operations `ops` into `enc`.
    pub(crate) fn exec(&self, enc: &mut wgpu::CommandEncoder, ops: &[Op], cond: &Conditions) -> Result<()> {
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
                Op::If(w, inner) if w.holds(cond) => self.exec(enc, inner, cond)?,
                Op::If(..) => {}
                Op::Rounds(n, inner) => {
                    for _ in 0..*n {
                        self.exec(enc, inner, cond)?;
                    }
                }
            }
        }
        Ok(())
    }

    /// Copies the members' values of `slot` into the readback (where [`Slot::range`] puts them).
    fn save(&self, enc: &mut wgpu::CommandEncoder, slot: Slot) {
        let (at, bytes) = slot.range(self.members.len());
        // The trees' final sums are `Vector`s of `partials`.
        let sum = std::mem::size_of::<Vector>() as u64;
        let (src, from) = match slot {
            Slot::SumPos | Slot::Spread => (&self.buf.partials, sum * self.finals),
            Slot::FrontSums | Slot::FrontSpread => (&self.buf.partials, sum * self.front_finals),
            Slot::Counters => (&self.buf.counters, 0),
            Slot::Select => (&self.buf.select_state, 0),
        };
        enc.copy_buffer_to_buffer(src, from, &self.buf.readback, at, bytes);
    }

    /// Reads the host stage's readback: the step's one wait for the device.
    fn read_readback(&self) -> Result<Readback> {
        let k = self.members.len();
        let raw = self.ctx.read(&self.buf.readback, 0, (Slot::PER_MEMBER * k) as u64)?;
        fn part<T: bytemuck::Pod>(raw: &[u8], slot: Slot, k: usize) -> Result<&[T]> {
            slot.values(raw, k).ok_or_else(|| Error::Internal {
                message: format!("the readback's slot {slot:?} does not hold {k} members' values of its type"),
            })
        }
        let sum_pos: &[Vec2] = part(&raw, Slot::SumPos, k)?;
        let spread: &[Vec2] = part(&raw, Slot::Spread, k)?;
        let counters: &[GpuCounters] = part(&raw, Slot::Counters, k)?;
        let select: &[GpuSelect] = part(&raw, Slot::Select, k)?;
        let front_sums: &[Vec2] = part(&raw, Slot::FrontSums, k)?;
        let front_spread: &[Vec2] = part(&raw, Slot::FrontSpread, k)?;
        let lanes = |v: &[Vec2], m: usize| -> [Vec2; MAX_CLUSTERS] { std::array::from_fn(|l| v[m * MAX_CLUSTERS + l]) };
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
            spread: spread.iter().map(|v| SpreadSums { sum_dist: v.x, sum_dist2: v.y }).collect(),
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
                        sum_pos: lanes(front_sums, m),
                        spread: lanes(front_spread, m),
                    }
                })
                .collect(),
            select: select.to_vec(),
        })
    }

    /// Uploads every member's Step: its leaders and analysis.
    fn write_steps(&mut self, an: &[ThreatAnalysis]) {
        for (m, st) in self.steps.iter_mut().enumerate() {
            *st = GpuStep::from((&self.members[m].leaders, &an[m]));
        }
        self.ctx.queue.write_buffer(&self.buf.step, 0, bytemuck::cast_slice(&self.steps));
    }

    /// Records what `verify` traces after pass `p` (all submitted).
    fn trace_pass(&self, trace: &mut Option<&mut Trace>, p: &Pass) -> Result<()> {
        let (n, n_def) = (self.len(), self.n_defense());
        let len = |e: Extent| if e == Extent::Defense { n_def } else { n };
        for out in p.traces {
            match *out {
                Out::Buf(b, e) => {
                    let data = match b.kind() {
                        Some(ElemKind::U32) => TraceData::U32(self.read_u32(self.buf.get(b), len(e))?),
                        Some(ElemKind::Vector) => TraceData::Vec2(self.read_vec2(self.buf.get(b), len(e))?),
                        None => {
                            return Err(Error::Internal {
                                message: format!("pass {} traces `{}`, which has no element type", p.name, b.name()),
                            })
                        }
                    };
                    record(trace, p.name, b.name(), || data);
                }
                Out::Grid => {
                    let raw = self.ctx.read(&self.buf.entries, 0, (std::mem::size_of::<GridEntry>() * n) as u64)?;
                    let entries: Vec<GridEntry> = bytemuck::cast_slice(&raw).to_vec();
                    let start = self.read_u32(&self.buf.bucket_start, self.table_len() + 1)?;
                    record(trace, p.name, "bucket_start", || TraceData::U32(start));
                    trace_entries(trace, &entries);
                }
                Out::Sums => {
                    let rb = self.read_readback()?;
                    record(trace, p.name, "sums", || sums_scalars(&rb.sums[0], &rb.spread[0], &rb.clusters[0]));
                }
                Out::Analysis => {
                    let a = self.analyses.first().copied().unwrap_or_default();
                    record(trace, p.name, "analysis", || analysis_scalars(&a));
                }
            }
        }
        Ok(())
    }
}
