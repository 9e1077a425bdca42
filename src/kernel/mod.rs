//! The passes layer shared by both backends: the parameter struct that every
//! kernel reads ([`params::GpuParams`], WGSL `Params`), built once from the
//! scenario; the declaration of the structs shared with WGSL ([`wgsl`]); and
//! the constants both backends' kernels use ([`consts`]); the dimension a
//! WGSL module is composed for and its part of the header ([`dim`]).

pub mod consts;
pub mod dim;
pub mod params;
pub mod wgsl;
