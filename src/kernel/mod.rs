//! The passes layer shared by both backends: the parameter struct that every
//! kernel reads ([`params::GpuParams`], WGSL `Params`), built once from the
//! scenario; the declaration of the structs shared with WGSL ([`wgsl`]); and
//! the constants both backends' kernels use ([`consts`]).

pub mod consts;
pub mod params;
pub mod wgsl;
