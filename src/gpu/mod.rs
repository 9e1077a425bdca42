//! The GPU backend on wgpu: WGSL twins of every CPU pass (`shaders/<pass>.wgsl`),
//! device setup with typed errors, and the step.

pub mod ahead;
pub(crate) mod bind;
pub mod buffers;
pub mod context;
pub mod draw;
pub mod external;
pub mod metric_sums;
pub mod metrics;
pub mod reflect;
pub mod render;
pub(crate) mod runner;
pub mod shader;
pub mod sim;
pub mod sort;
pub mod sources;
mod step;
pub mod types;

pub use context::{backends, list_adapters, AdapterSummary, GpuContext};
pub use sim::GpuSim;
