//! The external force of the GPU backend: a buffer of one force per agent (by
//! member and original id), `external_force`, created on the first
//! [`GpuSim::set_external_force`], when the `integrate` pass is bound again
//! so that its `integrate_external` entry point can run; until then (and after
//! the force is removed) the step dispatches the plain `integrate`.

use crate::cpu::dimension::Model;
use crate::error::Result;
use crate::gpu::runner::{Builder, PlanStage};
use crate::gpu::sim::GpuSim;

impl<V: Model> GpuSim<V> {
    /// Sets the external force added to every agent's total force before
    /// integration from the next step on: `force[first + id]` for the agent of
    /// original id `id` of the member whose agents start at `first`; `None`
    /// removes it. Panics if `force` does not hold one value per agent.
    pub fn set_external_force(&mut self, force: Option<&[V]>) -> Result<()> {
        // The force decides the step's conditions: a look-ahead made without it is undone.
        self.settle()?;
        let Some(f) = force else {
            self.external = false;
            return Ok(());
        };
        assert_eq!(f.len(), self.len(), "one external force per agent");
        let made = match &self.buf.external_force {
            Some(buf) => {
                self.ctx.queue.write_buffer(buf, 0, bytemuck::cast_slice(f));
                false
            }
            None => {
                let n = self.len();
                let buf = self.ctx.storage(
                    "external_force",
                    (std::mem::size_of::<V>() * n) as u64,
                    n,
                    std::mem::size_of::<V>() as u64,
                )?;
                self.ctx.queue.write_buffer(&buf, 0, bytemuck::cast_slice(f));
                self.buf.external_force = Some(buf);
                true
            }
        };
        if made {
            self.rebind("integrate")?;
        }
        self.external = true;
        Ok(())
    }

    /// Binds pass `name` again (after a buffer it needs was created).
    fn rebind(&mut self, name: &str) -> Result<()> {
        let builder = Builder { ctx: &self.ctx, buf: &self.buf, mode: self.mode, ext: self.extents(), dim: Self::DIM };
        let mut modules = Default::default();
        for stage in &mut self.plan.stages {
            if let PlanStage::Pass(p, ops) = stage {
                if p.name == name {
                    *ops = builder.pass_ops(p, &mut modules)?;
                }
            }
        }
        self.ctx.check("binding the external force")
    }
}
