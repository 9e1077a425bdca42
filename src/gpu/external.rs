//! The external force of the GPU backend: a buffer of one force per agent (by
//! member and original id) and the `integrate_external` pass that adds it,
//! both created on the first [`GpuSim::set_external_force`]; until then (and
//! after it is removed) the step dispatches the plain `integrate` pass.

use glam::Vec2;

use crate::error::Result;
use crate::gpu::context::Bind::{Read as R, Write as W};
use crate::gpu::sim::{bind_pass, member_bindings, Bound, GpuSim};
use crate::gpu::types::workgroup_size;

/// The external force's buffer and pass.
pub(crate) struct ExternalForce {
    /// One force per agent, at `member's first agent + original id`.
    buf: wgpu::Buffer,
    /// `integrate_external`, bound to the simulation's buffers and `buf`.
    pub(crate) pass: Bound,
    /// Whether the step dispatches `pass` instead of `integrate`.
    pub(crate) active: bool,
}

impl GpuSim {
    /// Sets the external force added to every agent's total force before
    /// integration from the next step on: `force[first + id]` for the agent of
    /// original id `id` of the member whose agents start at `first`; `None`
    /// removes it. Panics if `force` does not hold one value per agent.
    pub fn set_external_force(&mut self, force: Option<&[Vec2]>) -> Result<()> {
        let Some(f) = force else {
            if let Some(x) = &mut self.external {
                x.active = false;
            }
            return Ok(());
        };
        assert_eq!(f.len(), self.len(), "one external force per agent");
        if self.external.is_none() {
            self.external = Some(self.external_pass()?);
        }
        let x = self.external.as_mut().expect("created above");
        self.ctx.queue.write_buffer(&x.buf, 0, bytemuck::cast_slice(f));
        x.active = true;
        Ok(())
    }

    fn external_pass(&self) -> Result<ExternalForce> {
        let n = self.len();
        let buf = self.ctx.device.create_buffer(&wgpu::BufferDescriptor {
            label: Some("external_force"),
            size: (8 * n.max(1)) as u64,
            usage: wgpu::BufferUsages::STORAGE | wgpu::BufferUsages::COPY_DST,
            mapped_at_creation: false,
        });
        let m = self.ctx.module("integrate", include_str!("../../shaders/integrate.wgsl"), false, self.mode)?;
        let b = &self.buf;
        let (l, v) = member_bindings(
            b,
            self.mode,
            &[(4, W), (5, W), (6, R), (7, R), (8, R), (9, R)],
            &[&b.pos, &b.vel, &b.class, &b.force, &b.orig_id, &buf],
        );
        let pass = bind_pass(&self.ctx, &m, "integrate_external", &l, &v, n, workgroup_size())?;
        self.ctx.check("creating the external-force pass")?;
        Ok(ExternalForce { buf, pass, active: false })
    }
}
