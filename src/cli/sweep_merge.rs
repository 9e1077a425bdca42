//! `skinswarm sweep-merge`: the part files of a sharded sweep into one sweep.

use std::path::PathBuf;
use std::process::ExitCode;

use clap::Args;

/// The arguments of `sweep-merge`.
#[derive(Args)]
pub struct SweepMergeArgs {
    /// Directory holding sweep.part-I-of-N.csv files.
    dir: PathBuf,
    /// Replace an existing merged sweep.csv (and its summary, plot and sweep.json).
    #[arg(long)]
    force: bool,
    /// Merge parts of different builds (git commit, crate version or backend), recording
    /// the mix in sweep.json (`mixed`, `part_builds`); without it they are refused.
    #[arg(long)]
    allow_mixed: bool,
}

/// Runs `sweep-merge`.
pub fn exec(a: SweepMergeArgs) -> anyhow::Result<ExitCode> {
    let dir = skinswarm::outdir::normalize(&a.dir)?;
    let _lock = skinswarm::outdir::lock(&dir)?;
    if dir.join("sweep.csv").exists() && !a.force {
        return Err(skinswarm::Error::SweepMerge {
            path: dir.join("sweep.csv"),
            problem: "it exists already (an earlier merge or an unsharded sweep); pass --force to replace it".into(),
        }
        .into());
    }
    let (n, mixed) = skinswarm::sweep::merge(&dir, a.allow_mixed)?;
    eprintln!("merged {n} runs -> {}", a.dir.join("sweep.csv").display());
    if !mixed.is_empty() {
        eprintln!(
            "note: the parts differ in {} (--allow-mixed); sweep.json records each part's build (`part_builds`) \
             and the fields (`mixed`)",
            mixed.join(", ")
        );
    }
    Ok(ExitCode::SUCCESS)
}
