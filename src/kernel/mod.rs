//! The passes layer shared by both backends: the parameter struct that every
//! kernel reads ([`params::GpuParams`], WGSL `Params`), built once from the
//! scenario.

pub mod params;
