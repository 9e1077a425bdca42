//! Binding an entry point by the names naga reflects from its WGSL: each
//! variable the entry point reaches is looked up by name (the caller's own
//! buffers first, then the step's [`crate::gpu::buffers::Buffers`]), bound at
//! the `@binding` the shader gives it, with the access it declares; a compute
//! dispatch's workgroup size is the entry point's. No binding number is kept
//! on the Rust side.

use crate::error::{Error, Result};
use crate::gpu::context::{compose, Bind, GpuContext, Members};
use crate::gpu::reflect::{Binding, Reflection};
use crate::gpu::sim::Bound;

/// How much work a dispatch does.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub(crate) enum Extent {
    /// This many invocations (rounded up to whole workgroups).
    Invocations(usize),
    /// This many workgroups of the entry point's size.
    Workgroups(usize),
}

/// The module `name` (`source` composed with the shared WGSL, the grid's when
/// `grid`) compiled, with the reflection of the same composed source.
pub(crate) fn reflected_module(
    ctx: &GpuContext,
    name: &str,
    source: &str,
    grid: bool,
    mode: Members,
) -> Result<(wgpu::ShaderModule, Reflection)> {
    let reflection = Reflection::new(name, &compose(source, grid, mode))?;
    Ok((ctx.module(name, source, grid, mode)?, reflection))
}

/// A layout of (binding, access) pairs and the buffer bound at each.
pub(crate) type Resolved<'a> = (Vec<(u32, Bind)>, Vec<&'a wgpu::Buffer>);

/// The layout (binding, access) of `bindings` and the buffer of each, looked
/// up by the WGSL variable's name; `Err` names the first variable `lookup`
/// does not know.
pub(crate) fn resolve<'a>(
    bindings: &[Binding],
    lookup: impl Fn(&str) -> Option<&'a wgpu::Buffer>,
) -> std::result::Result<Resolved<'a>, String> {
    let mut layout = Vec::with_capacity(bindings.len());
    let mut bufs = Vec::with_capacity(bindings.len());
    for b in bindings {
        let buffer = lookup(&b.name).ok_or_else(|| b.name.clone())?;
        layout.push((b.binding, b.kind));
        bufs.push(buffer);
    }
    Ok((layout, bufs))
}

/// The error for an entry point binding a variable no buffer provides.
pub(crate) fn unbound(entry: &str, var: &str, owner: &str) -> Error {
    Error::Internal { message: format!("entry point {entry} binds `{var}`, which no buffer of {owner} provides") }
}

/// The compute entry point `entry` of `module`, its bindings (reflected in
/// `refl`) bound to the buffers `lookup` names, over `extent`; `owner` names
/// the buffers' owner in the error for a variable `lookup` does not know.
pub(crate) fn bind_entry<'a>(
    ctx: &GpuContext,
    (module, refl): (&wgpu::ShaderModule, &Reflection),
    entry: &str,
    owner: &str,
    lookup: impl Fn(&str) -> Option<&'a wgpu::Buffer>,
    extent: Extent,
) -> Result<Bound> {
    let iface = refl.entry(entry)?;
    let (layout, bufs) = resolve(&iface.bindings, lookup).map_err(|var| unbound(entry, &var, owner))?;
    let size = iface.workgroup_size;
    let invocations = match extent {
        Extent::Invocations(n) => n,
        Extent::Workgroups(g) => g * size as usize,
    };
    let pass = ctx.pass(module, entry, &layout)?;
    let group = ctx.bind(&pass, &bufs);
    Ok(Bound { pass, group, invocations, size })
}
