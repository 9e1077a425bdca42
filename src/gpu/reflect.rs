//! What a compute entry point binds, read from its WGSL with naga (the
//! version wgpu itself uses): for every global resource the entry point
//! reaches (directly or through the functions it calls), the variable's name,
//! binding number and access; and the entry point's workgroup size. The GPU
//! runner binds buffers by these names, so no binding number is kept by hand.

use crate::error::{Error, Result};
use crate::gpu::context::Bind;

/// One resource an entry point uses.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Binding {
    /// The WGSL variable's name (`pos`, `agent_class`, `P`, ...).
    pub name: String,
    /// Its `@binding` number (group 0).
    pub binding: u32,
    /// How it is declared: uniform, read-only or read-write storage.
    pub kind: Bind,
}

/// The interface of one compute entry point.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct EntryInterface {
    /// The entry point.
    pub entry: String,
    /// The resources it uses, by binding number.
    pub bindings: Vec<Binding>,
    /// Invocations per workgroup (x; the passes use one dimension).
    pub workgroup_size: u32,
}

/// A parsed and validated shader module, for reflecting its entry points.
pub struct Reflection {
    module: naga::Module,
    info: naga::valid::ModuleInfo,
}

impl Reflection {
    /// Parses and validates the composed source of the module `name`.
    pub fn new(name: &str, source: &str) -> Result<Self> {
        let invalid = |message: String| Error::ShaderValidation {
            pass: name.to_string(),
            adapter: "naga (reflection)".into(),
            message,
        };
        let module = naga::front::wgsl::parse_str(source).map_err(|e| invalid(e.emit_to_string(source)))?;
        let info = naga::valid::Validator::new(naga::valid::ValidationFlags::all(), naga::valid::Capabilities::all())
            .validate(&module)
            .map_err(|e| invalid(e.emit_to_string(source)))?;
        Ok(Reflection { module, info })
    }

    /// The names of the module's compute entry points.
    pub fn entries(&self) -> Vec<&str> {
        self.module
            .entry_points
            .iter()
            .filter(|e| e.stage == naga::ShaderStage::Compute)
            .map(|e| e.name.as_str())
            .collect()
    }

    /// The interface of entry point `entry`.
    pub fn entry(&self, entry: &str) -> Result<EntryInterface> {
        let (index, ep) = self
            .module
            .entry_points
            .iter()
            .enumerate()
            .find(|(_, e)| e.name == entry && e.stage == naga::ShaderStage::Compute)
            .ok_or_else(|| Error::ShaderValidation {
                pass: entry.to_string(),
                adapter: "naga (reflection)".into(),
                message: format!("no compute entry point `{entry}` (the module has: {})", self.entries().join(", ")),
            })?;
        let bindings = self.bindings_at(index);
        Ok(EntryInterface { entry: entry.to_string(), bindings, workgroup_size: ep.workgroup_size[0] })
    }

    /// The resources any of `entries` (entry points of any stage, such as the
    /// vertex and fragment entries of render pipelines sharing one layout)
    /// uses, by binding number, each once.
    pub fn bindings(&self, entries: &[&str]) -> Result<Vec<Binding>> {
        let mut all: Vec<Binding> = Vec::new();
        for &entry in entries {
            let index = self.module.entry_points.iter().position(|e| e.name == entry).ok_or_else(|| {
                Error::ShaderValidation {
                    pass: entry.to_string(),
                    adapter: "naga (reflection)".into(),
                    message: format!("no entry point `{entry}` in the module"),
                }
            })?;
            for b in self.bindings_at(index) {
                if !all.iter().any(|a| a.binding == b.binding) {
                    all.push(b);
                }
            }
        }
        all.sort_by_key(|b| b.binding);
        Ok(all)
    }

    /// The resources entry point number `index` reaches, by binding number.
    fn bindings_at(&self, index: usize) -> Vec<Binding> {
        let uses = self.info.get_entry_point(index);
        let mut bindings: Vec<Binding> = self
            .module
            .global_variables
            .iter()
            .filter(|(h, _)| !uses[*h].is_empty())
            .filter_map(|(_, var)| {
                let rb = var.binding.as_ref()?;
                let kind = match var.space {
                    naga::AddressSpace::Uniform => Bind::Uniform,
                    naga::AddressSpace::Storage { access } if access.contains(naga::StorageAccess::STORE) => {
                        Bind::Write
                    }
                    naga::AddressSpace::Storage { .. } => Bind::Read,
                    _ => return None,
                };
                debug_assert_eq!(rb.group, 0, "the passes use bind group 0 only");
                Some(Binding { name: var.name.clone().unwrap_or_default(), binding: rb.binding, kind })
            })
            .collect();
        bindings.sort_by_key(|b| b.binding);
        bindings
    }
}
