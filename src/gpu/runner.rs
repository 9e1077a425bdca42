//! The GPU runner's plan: the step list [`crate::step::STEP`] turned into
//! pipelines and bind groups once per run. Each dispatch's bindings are read
//! from its entry point with naga ([`crate::gpu::reflect`]) and bound by name
//! to the run's [`Buffers`]; its workgroup size is the entry point's. The
//! simulation ([`crate::gpu::sim::GpuSim`]) executes the plan.

use std::collections::HashMap;

use crate::buffers::{Buf, ElemKind};
use crate::error::{Error, Result};
use crate::gpu::bind::Bound;
use crate::gpu::bind::{resolve, unbound};
use crate::gpu::buffers::{element_bytes, Buffers};
use crate::gpu::context::{GpuContext, Members};
use crate::gpu::reflect::Reflection;
use crate::gpu::shader::{compose_in, Dim};
use crate::state::AGENT_ARRAYS;
use crate::step::{Domain, Gpu, Out, Pass, Slot, Stage, When, STEP};

/// How many invocations each domain has in this run.
#[derive(Clone, Copy, Debug)]
pub(crate) struct Extents {
    /// Agents of all members.
    pub n: usize,
    /// Invocations of a defense pass (a single simulation's defense; every agent in an ensemble).
    pub nd: usize,
    /// Buckets of all grid tables.
    pub table: usize,
    /// Members.
    pub members: usize,
}

/// One GPU operation of a pass, resolved against the run's buffers.
pub(crate) enum Op {
    /// Zero these buffers.
    Clear(Vec<Buf>),
    /// A dispatch.
    Dispatch(Bound),
    /// A dispatch over the workgroup counts in the buffer.
    Indirect(Bound, Buf),
    /// A dispatch that cannot be bound yet (a buffer it needs is created later).
    Unbound { entry: &'static str, var: String },
    /// Copy the members' values into the readback.
    Save(Slot),
    /// For each per-agent array: gather it into `scratch` and copy it back
    /// (bytes per agent); then renumber the grid's ids.
    Renumber(Vec<(Bound, Buf, u64)>, Bound),
    /// Operations run when the condition holds.
    If(When, Vec<Op>),
    /// Operations repeated.
    Rounds(u32, Vec<Op>),
    /// A trace point: when tracing, submit and record these buffers.
    Point(&'static str, &'static [Out]),
}

/// One stage of the plan.
pub(crate) enum PlanStage {
    /// A pass and its operations.
    Pass(&'static Pass, Vec<Op>),
    /// A host stage (run by [`crate::step::run::run_step`] itself).
    Host,
}

/// The step as the GPU runs it.
pub(crate) struct Plan {
    /// The stages, in [`STEP`]'s order.
    pub stages: Vec<PlanStage>,
}

/// Compiled modules, each with its reflection.
pub(crate) type Modules = HashMap<(&'static str, bool), (wgpu::ShaderModule, Reflection)>;

/// What building a plan needs.
pub(crate) struct Builder<'a> {
    /// The device.
    pub ctx: &'a GpuContext,
    /// The run's buffers.
    pub buf: &'a Buffers,
    /// How the members' constants are bound.
    pub mode: Members,
    /// The domains' sizes.
    pub ext: Extents,
    /// The dimension the modules are composed in.
    pub dim: Dim,
}

impl Builder<'_> {
    /// The plan of the whole step.
    pub fn plan(&self) -> Result<Plan> {
        let mut modules = Modules::new();
        let mut stages = Vec::with_capacity(STEP.len());
        for stage in STEP {
            stages.push(match stage {
                Stage::Pass(p) => PlanStage::Pass(p, self.pass_ops(p, &mut modules)?),
                Stage::Host(_) => PlanStage::Host,
            });
        }
        self.ctx.check("creating the pipelines")?;
        Ok(Plan { stages })
    }

    /// The operations of pass `p` (also to rebind one pass once a buffer exists).
    pub fn pass_ops(&self, p: &'static Pass, modules: &mut Modules) -> Result<Vec<Op>> {
        let key = (p.shader, p.grid);
        if let std::collections::hash_map::Entry::Vacant(slot) = modules.entry(key) {
            let source = crate::gpu::sources::shader_source(p.shader).ok_or_else(|| Error::Internal {
                message: format!("pass {} names shaders/{}.wgsl, which is not built in", p.name, p.shader),
            })?;
            let full = compose_in(self.dim, source, p.grid, self.mode);
            let reflection = Reflection::new(p.shader, &full)?;
            let module = self.ctx.module_in(self.dim, p.shader, source, p.grid, self.mode)?;
            slot.insert((module, reflection));
        }
        let (module, refl) = &modules[&key];
        self.ops(p.gpu, module, refl)
    }

    fn ops(&self, gpu: &[Gpu], module: &wgpu::ShaderModule, refl: &Reflection) -> Result<Vec<Op>> {
        let mut out = Vec::with_capacity(gpu.len());
        for g in gpu {
            match *g {
                Gpu::Clear(names) => out.push(Op::Clear(names.to_vec())),
                Gpu::Run(entry, domain) => out.push(self.kernel(module, refl, entry, Some(domain), &[])?),
                Gpu::RunIndirect(entry, domain, args) => match self.kernel(module, refl, entry, Some(domain), &[])? {
                    Op::Dispatch(b) => out.push(Op::Indirect(b, args)),
                    other => out.push(other),
                },
                Gpu::Tree(entry) | Gpu::FrontTree(entry) => {
                    let levels = if matches!(g, Gpu::Tree(_)) { &self.buf.tree } else { &self.buf.front_tree };
                    for (level, blocks) in levels.iter().enumerate() {
                        let e = if level == 0 { entry } else { "reduce_level" };
                        out.push(self.kernel(module, refl, e, None, &[("blocks", blocks)])?);
                    }
                }
                Gpu::Save(slot) => out.push(Op::Save(slot)),
                Gpu::Renumber => out.push(self.renumber(module, refl)?),
                Gpu::If(w, inner) => out.push(Op::If(w, self.ops(inner, module, refl)?)),
                Gpu::Rounds(n, inner) => out.push(Op::Rounds(n, self.ops(inner, module, refl)?)),
                Gpu::Point(point, outs) => out.push(Op::Point(point, outs)),
            }
        }
        Ok(out)
    }

    /// The renumbering of every per-agent array, then of the ids.
    fn renumber(&self, module: &wgpu::ShaderModule, refl: &Reflection) -> Result<Op> {
        let scratch = &self.buf.scratch;
        let mut gathers = Vec::with_capacity(AGENT_ARRAYS.len());
        for &a in AGENT_ARRAYS {
            let array = self.buf.get(a.buf());
            let (entry, src, dst) = match a.kind() {
                ElemKind::Vector => ("reorder_vector", "src_vec", "dst_vec"),
                ElemKind::U32 => ("reorder_u32", "src1", "dst1"),
            };
            match self.kernel(module, refl, entry, Some(Domain::Agents), &[(src, array), (dst, scratch)])? {
                Op::Dispatch(b) => gathers.push((b, a.buf(), element_bytes(a.kind(), self.dim) as u64)),
                _ => unreachable!("the renumbering binds only the step's buffers"),
            }
        }
        match self.kernel(module, refl, "reorder_ids", Some(Domain::Agents), &[])? {
            Op::Dispatch(ids) => Ok(Op::Renumber(gathers, ids)),
            _ => unreachable!("the renumbering binds only the step's buffers"),
        }
    }

    /// One dispatch of `entry`, its buffers bound by name (`with` first).
    /// `domain` None: a tree level, one workgroup per block of `blocks`.
    fn kernel(
        &self,
        module: &wgpu::ShaderModule,
        refl: &Reflection,
        entry: &'static str,
        domain: Option<Domain>,
        with: &[(&str, &wgpu::Buffer)],
    ) -> Result<Op> {
        let iface = refl.entry(entry)?;
        let lookup = |var: &str| with.iter().find(|w| w.0 == var).map(|w| w.1).or_else(|| self.buf.by_wgsl(var));
        let (layout, bufs) = match resolve(&iface.bindings, lookup) {
            Ok(found) => found,
            Err(var) if var == "external_force" => return Ok(Op::Unbound { entry, var }),
            Err(var) => return Err(unbound(entry, &var, "the step")),
        };
        let size = iface.workgroup_size;
        let e = &self.ext;
        let invocations = match domain {
            Some(Domain::Agents) => e.n,
            Some(Domain::Defense) => e.nd,
            Some(Domain::Cells) => e.table,
            Some(Domain::ScanBlocks) => crate::gpu::context::scan_invocations(e.table),
            Some(Domain::One) => 1,
            Some(Domain::Members) => e.members,
            Some(Domain::MemberGroups) => e.members * size as usize,
            Some(Domain::LaneGroups) => e.members * crate::params::MAX_CLUSTERS * size as usize,
            None => {
                let blocks = with.iter().find(|w| w.0 == "blocks").expect("a tree level binds its blocks").1;
                blocks.size() as usize / std::mem::size_of::<crate::gpu::types::GpuBlock>() * size as usize
            }
        };
        let pass = self.ctx.pass(module, entry, &layout)?;
        let group = self.ctx.bind(&pass, &bufs);
        Ok(Op::Dispatch(Bound { pass, group, invocations, size }))
    }
}
