//! The GPU backend on wgpu: WGSL twins of every CPU pass (`shaders/<pass>.wgsl`),
//! device setup with typed errors, and the step.

pub mod context;
pub mod external;
pub mod metrics;
pub mod render;
pub mod sim;
pub mod sort;
pub mod types;

pub use context::{backends, list_adapters, AdapterSummary, GpuContext};
pub use sim::GpuSim;
