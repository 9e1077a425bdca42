//! skinswarm: a simulator of heterogeneous swarms that defend themselves, after
//! Ma, Yu, Li, Chen, "Heterogeneous Group Adaptive Defense Model Based on
//! Symmetry-Breaking and Skin Effect", Symmetry 2025, 17(9), 1555
//! (doi:10.3390/sym17091555).
//!
//! Layout: [`params`] and [`scenario`] hold the parameters, [`model`] the
//! equations, [`cpu`] the per-agent passes of the CPU backend, [`analysis`]
//! the threat-analysis stage shared by every backend, [`metrics`] the paper's
//! metrics, [`run`] the step loop, [`rundir`] its output files. The modules
//! form layers (docs/developing.md, "Layers"), checked by `scripts/check-layers`.

pub mod analysis;
pub mod bench;
pub mod bench_run;
pub mod buffers;
pub mod checkpoint;
pub mod claims;
pub mod codec;
pub mod cpu;
pub mod error;
pub mod experiment;
pub mod figures;
pub mod fit;
pub mod fit_out;
pub mod gpu;
pub mod guard;
pub mod infile;
pub mod interrupt;
pub mod kernel;
pub mod ledger;
pub mod metrics;
pub mod model;
pub mod network;
pub mod obstacle;
pub mod order;
pub mod outdir;
pub mod output;
pub mod params;
pub mod plots;
pub mod preflight;
pub mod progress;
pub mod reach;
pub mod render;
pub mod reproduce;
pub mod rng;
pub mod run;
pub mod rundir;
pub mod scenario;
pub mod shipped;
pub mod sight;
pub mod space;
pub mod state;
pub mod step;
pub mod sweep;
pub mod trace;
pub mod verify;

pub use error::{Error, Result};
pub use rundir::session::Session;
pub use scenario::Scenario;
