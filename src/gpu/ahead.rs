//! The GPU's look-ahead (issue 23): the host waits on the device once per
//! step, for the metric sums of step t and the threat analysis's readback of
//! step t + 1 together.
//!
//! A run computes step t, then the metric sums of its state, then step t + 1.
//! The first half of step t + 1 (the passes before the host stage of the
//! threat analysis: the grid, detection, propagation and the reductions)
//! depends only on the state after step t, its leaders and step index. So
//! [`GpuSim::metric_sums`], when the look-ahead is on, records the metric
//! passes and that first half into one submission and reads the metric
//! results and the step's readback in one map ([`crate::gpu::context::GpuContext::read_many`]).
//! The next [`GpuSim::step`] skips the passes already run and starts at the
//! host stage with the readback in hand: it does not wait at all.
//!
//! The first half renumbers the agents and writes their flags, so the state
//! of step t is not on the GPU while a look-ahead is pending. It is kept: the
//! agent arrays are copied aside (GPU to GPU) before the first half runs, and
//! anything that reads or changes the state before the next step (reading the
//! agents for a snapshot, frame or checkpoint, a frame drawn on the GPU,
//! setting the state or the external force, a traced step, the metric sums
//! again) first undoes the look-ahead ([`GpuSim::settle`]): the arrays are
//! copied back, and the next step runs whole. The first half is a function
//! of the agent arrays, the `Step` values and the parameters alone (every
//! other buffer it reads it writes first, or holds the previous step's
//! selection, which it only reads), so redoing it gives the same bits: the
//! outputs are those of the run without the look-ahead.
//!
//! The look-ahead is off unless asked ([`GpuSim::set_lookahead`]); the run
//! loops ask for it before each step's metric sums when another step follows.

use crate::cpu::dimension::Model;
use crate::error::Result;
use crate::gpu::buffers::element_bytes;
use crate::gpu::runner::PlanStage;
use crate::gpu::sim::{GpuSim, Readback};
use crate::state::AGENT_ARRAYS;
use crate::step::{Conditions, Host, Stage, STEP};

/// The index in [`STEP`] of the host stage of the threat analysis, when it is
/// the step's first host stage (the look-ahead runs the passes before it).
pub(crate) fn host_stage() -> Option<usize> {
    STEP.iter()
        .position(|s| matches!(s, Stage::Host(_)))
        .filter(|&i| matches!(STEP[i], Stage::Host(Host::AnalyseThreats)))
}

impl<V: Model> GpuSim<V> {
    /// Turns the look-ahead on or off (off undoes a pending one).
    pub fn set_lookahead(&mut self, on: bool) -> Result<()> {
        if !on {
            self.settle()?;
        }
        self.lookahead = on;
        Ok(())
    }

    /// Host waits on the device so far ([`crate::gpu::context::GpuContext::round_trips`]).
    pub fn round_trips(&self) -> u64 {
        self.ctx.round_trips()
    }

    /// Whether a look-ahead is pending (the next step's first half has run).
    pub fn ahead_pending(&self) -> bool {
        self.ahead.borrow().is_some()
    }

    /// Undoes a pending look-ahead: the agent arrays of the state after the
    /// last step are copied back (queued, no wait) and the next step runs whole.
    pub(crate) fn settle(&self) -> Result<()> {
        if self.ahead.borrow_mut().take().is_none() {
            return Ok(());
        }
        let mut enc = self.ctx.device.create_command_encoder(&Default::default());
        for (&a, saved) in AGENT_ARRAYS.iter().zip(&self.backup) {
            let bytes = (element_bytes(a.kind(), Self::DIM) * self.len()) as u64;
            enc.copy_buffer_to_buffer(saved, 0, self.buf.get(a.buf()), 0, bytes);
        }
        self.ctx.queue.submit([enc.finish()]);
        self.ctx.check("undoing the look-ahead")
    }

    /// The conditions of the next step and the index of its analysis stage,
    /// when the look-ahead is on and that step analyses threats (otherwise
    /// there is no readback to join); makes the backup arrays the first time.
    pub(crate) fn plan_ahead(&mut self) -> Result<Option<(Conditions, usize)>> {
        if !self.lookahead {
            return Ok(None);
        }
        let Some(host) = host_stage() else { return Ok(None) };
        let members = self.members.iter().map(|m| &m.sc).zip(&self.params);
        let cond = Conditions::of_step(members, self.step_index, self.external);
        if !STEP[host].when().holds(&cond) {
            return Ok(None);
        }
        if self.backup.is_empty() {
            let n = self.len();
            self.backup = AGENT_ARRAYS
                .iter()
                .map(|&a| {
                    let bytes = element_bytes(a.kind(), Self::DIM) as u64;
                    self.ctx.storage("look-ahead backup", bytes * n as u64, n, bytes)
                })
                .collect::<Result<_>>()?;
        }
        Ok(Some((cond, host)))
    }

    /// Records the backup of the agent arrays and the next step's passes
    /// before stage `host` under `cond` into `enc`.
    pub(crate) fn record_ahead(&self, enc: &mut wgpu::CommandEncoder, cond: &Conditions, host: usize) -> Result<()> {
        for (&a, saved) in AGENT_ARRAYS.iter().zip(&self.backup) {
            let bytes = (element_bytes(a.kind(), Self::DIM) * self.len()) as u64;
            enc.copy_buffer_to_buffer(self.buf.get(a.buf()), 0, saved, 0, bytes);
        }
        for (stage, planned) in STEP.iter().zip(&self.plan.stages).take(host) {
            if let (Stage::Pass(p), PlanStage::Pass(_, ops)) = (stage, planned) {
                if p.when.holds(cond) {
                    self.exec(enc, ops, cond, &mut None)?;
                }
            }
        }
        Ok(())
    }

    /// Keeps the next step's readback `rb`, read with the metric sums.
    pub(crate) fn keep_ahead(&self, rb: Readback<V>) {
        *self.ahead.borrow_mut() = Some(rb);
    }

    /// The pending look-ahead's readback (the next step goes on from it).
    pub(crate) fn take_ahead(&mut self) -> Option<Readback<V>> {
        self.ahead.get_mut().take()
    }
}
