//! `skinswarm sweep-merge`: the part files of a sharded sweep into one sweep.

use std::path::PathBuf;
use std::process::ExitCode;

use clap::Args;

/// The arguments of `sweep-merge`.
#[derive(Args)]
pub struct SweepMergeArgs {
    /// Directory holding sweep.part-I-of-N.csv files.
    dir: PathBuf,
}

/// Runs `sweep-merge`.
pub fn exec(a: SweepMergeArgs) -> anyhow::Result<ExitCode> {
    let n = skinswarm::sweep::merge(&a.dir)?;
    eprintln!("merged {n} runs -> {}", a.dir.join("sweep.csv").display());
    Ok(ExitCode::SUCCESS)
}
