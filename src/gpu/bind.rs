//! Binding an entry point by the names naga reflects from its WGSL: each
//! variable the entry point reaches is looked up by name (the caller's own
//! buffers first, then the step's [`crate::gpu::buffers::Buffers`]), bound at
//! the `@binding` the shader gives it, with the access it declares; a compute
//! dispatch's workgroup size is the entry point's. No binding number is kept
//! on the Rust side.

use crate::error::{Error, Result};
use crate::gpu::context::{Bind, GpuContext, Members, Pass};
use crate::gpu::reflect::{Binding, Reflection};
use crate::gpu::shader::{compose_in, Dim};

/// A pass with its bind group and how many invocations it runs.
pub(crate) struct Bound {
    pub(crate) pass: Pass,
    pub(crate) group: wgpu::BindGroup,
    pub(crate) invocations: usize,
    pub(crate) size: u32,
}

/// How much work a dispatch does.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub(crate) enum Extent {
    /// This many invocations (rounded up to whole workgroups).
    Invocations(usize),
    /// This many workgroups of the entry point's size.
    Workgroups(usize),
}

/// The module `name` (`source` composed with the shared WGSL, the grid's when
/// `grid`) compiled in the plane, with the reflection of the same composed source.
pub(crate) fn reflected_module(
    ctx: &GpuContext,
    name: &str,
    source: &str,
    grid: bool,
    mode: Members,
) -> Result<(wgpu::ShaderModule, Reflection)> {
    reflected_module_in(ctx, Dim::Two, name, source, grid, mode)
}

/// [`reflected_module`] composed in dimension `dim`.
pub(crate) fn reflected_module_in(
    ctx: &GpuContext,
    dim: Dim,
    name: &str,
    source: &str,
    grid: bool,
    mode: Members,
) -> Result<(wgpu::ShaderModule, Reflection)> {
    let reflection = Reflection::new(name, &compose_in(dim, source, grid, mode))?;
    Ok((ctx.module_in(dim, name, source, grid, mode)?, reflection))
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

#[cfg(test)]
mod tests {
    use super::*;

    /// A module with a render pair and a compute entry, each reaching part of the globals.
    const WGSL: &str = "
@group(0) @binding(0) var<uniform> a: vec4<f32>;
@group(0) @binding(1) var<storage, read_write> c: array<u32>;
@group(0) @binding(3) var<storage, read> b: array<vec4<f32>>;
@group(0) @binding(5) var<storage, read> unused: array<u32>;
@vertex fn vs() -> @builtin(position) vec4<f32> { return a; }
@fragment fn fs() -> @location(0) vec4<f32> { return a + b[0]; }
@compute @workgroup_size(64) fn cs(@builtin(global_invocation_id) id: vec3<u32>) { c[id.x] = 1u; }
";

    fn binding(name: &str, binding: u32, kind: Bind) -> Binding {
        Binding { name: name.into(), binding, kind }
    }

    #[test]
    fn a_render_pair_binds_the_union_of_what_its_entries_reach_once_each() {
        let refl = Reflection::new("test", WGSL).expect("the test module is valid WGSL");
        let both = refl.bindings(&["vs", "fs"]).expect("both entries exist");
        assert_eq!(both, vec![binding("a", 0, Bind::Uniform), binding("b", 3, Bind::Read)]);
        assert_eq!(refl.bindings(&["vs"]).expect("vs exists"), vec![binding("a", 0, Bind::Uniform)]);
        let cs = refl.entry("cs").expect("cs is a compute entry");
        assert_eq!((cs.bindings, cs.workgroup_size), (vec![binding("c", 1, Bind::Write)], 64));
        assert!(refl.bindings(&["vs", "nope"]).is_err());
    }

    #[test]
    fn resolving_names_the_first_variable_no_buffer_provides() {
        let refl = Reflection::new("test", WGSL).expect("the test module is valid WGSL");
        let both = refl.bindings(&["fs", "vs"]).expect("both entries exist");
        assert_eq!(resolve(&both, |_| None).err().as_deref(), Some("a"));
        let message = unbound("fs", "b", "the renderer").to_string();
        assert!(message.contains("fs") && message.contains("`b`") && message.contains("the renderer"), "{message}");
    }
}
