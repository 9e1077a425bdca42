//! `skinswarm sweep-merge`: the part files of a sharded sweep into one sweep.

use std::path::PathBuf;
use std::process::ExitCode;

use clap::Args;

/// The arguments of `sweep-merge`.
#[derive(Args)]
pub struct SweepMergeArgs {
    /// Directory holding sweep.part-I-of-N.csv files.
    dir: PathBuf,
    /// Replace an existing merged sweep.csv (and its summary, plot and sweep.json), when sweep.json
    /// lists them as skinswarm's and they are unchanged; no other file is removed or replaced.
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
    skinswarm::outdir::claim(&dir, a.force, &merge_plan(&dir))?;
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

/// What a merge in `dir` writes (the outputs of the parts' kind of sweep, or of
/// any kind when no part says), and its inputs: every part file there.
fn merge_plan(dir: &std::path::Path) -> skinswarm::outdir::Plan {
    let parts: Vec<PathBuf> = std::fs::read_dir(dir)
        .map(|d| d.filter_map(Result::ok).map(|e| e.path()).collect::<Vec<PathBuf>>())
        .unwrap_or_default()
        .into_iter()
        .filter(|p: &PathBuf| p.file_name().is_some_and(|n| n.to_string_lossy().starts_with("sweep.part-")))
        .collect();
    let kind = parts
        .iter()
        .filter(|p| p.extension().is_some_and(|e| e == "json"))
        .find_map(|p| skinswarm::infile::read_text(p, 64 << 20).ok())
        .and_then(|t: String| serde_json::from_str::<skinswarm::sweep::SweepManifest>(&t).ok());
    let outputs = match kind {
        Some(m) => m.sweep.outputs(),
        None => ["sweep.csv", "sweep_summary.csv", "fig3_robustness.png", skinswarm::sweep::FRONTS_PLOT]
            .map(String::from)
            .to_vec(),
    };
    skinswarm::outdir::Plan::new("sweep.json", outputs, &parts)
}
