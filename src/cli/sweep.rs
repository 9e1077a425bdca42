//! `skinswarm sweep`: a general sweep (`[grid]`, `[points]`, `[sample]`), the
//! robustness sweep or the fronts sweep, whole or one shard of it, with a
//! progress bar on a terminal.

use std::path::{Path, PathBuf};
use std::process::ExitCode;

use clap::Args;

use skinswarm::interrupt::Interrupt;
use skinswarm::run::BackendChoice;
use skinswarm::sweep::{AnySweep, EnsembleRun};
use skinswarm::Error;

use super::common::exit_for;

/// The arguments of `sweep`.
#[derive(Args)]
pub struct SweepArgs {
    /// Sweep file (TOML), e.g. scenarios/sweep_robustness.toml, or a shipped sweep by name (`sweep_robustness`).
    sweep: PathBuf,
    /// Partial scenario merged over the sweep's base scenario before its overrides (repeatable; later ones win).
    #[arg(long = "overlay", value_name = "FILE")]
    overlay: Vec<PathBuf>,
    /// Override a key of the base scenario after the sweep file's `overrides` (repeatable), as `run --set`.
    #[arg(long = "set", value_name = "KEY=VALUE")]
    set: Vec<String>,
    /// Runs per ensemble of a general sweep (members stepped together in one set of buffers).
    #[arg(long, default_value_t = 256, value_parser = clap::value_parser!(u32).range(1..=100_000))]
    batch: u32,
    /// Output directory [default: output/sweep/].
    #[arg(long, default_value = "output/sweep")]
    out: PathBuf,
    /// Run only shard I of N (every N-th run) and write its part file; merge with `sweep-merge`.
    #[arg(long, value_name = "I/N")]
    shard: Option<String>,
    /// Overwrite a non-empty output directory (not needed for shards writing their parts).
    #[arg(long)]
    force: bool,
    /// Backend: `auto` (the default of every command): a hardware GPU if wgpu finds one, else the CPU; `cpu` is bit-for-bit reproducible on any machine; or `gpu`.
    #[arg(long, value_enum, default_value_t = BackendChoice::Auto)]
    backend: BackendChoice,
}

/// Runs `sweep`: the whole sweep, or one shard's part file.
pub fn exec(a: SweepArgs) -> anyhow::Result<ExitCode> {
    let out = &skinswarm::outdir::normalize(&a.out)?;
    let src = skinswarm::shipped::resolve(&a.sweep);
    let sweep_file = src.label();
    let sw = skinswarm::sweep::shipped::load_sweep(&src, &a.overlay, &a.set)?;
    let shard = a.shard.as_deref().map(skinswarm::sweep::parse_shard).transpose()?;
    let mut inputs = vec![sweep_file.clone()];
    inputs.extend(a.overlay.iter().cloned());
    let plan = skinswarm::outdir::Plan::new("sweep.json", sweep_outputs(&sw), &inputs);
    let (manifest_name, _lock) = prepare(out, shard, a.force, &plan)?;
    let stop = Interrupt::install()?;
    let t0 = std::time::Instant::now();
    let e = match &sw {
        AnySweep::Robustness(s) => {
            strip(skinswarm::sweep::run_sweep_to_dir(s, &sweep_file, out, shard, a.backend, Some(&stop))?)
        }
        AnySweep::Fronts(s) => {
            strip(skinswarm::sweep::fronts::run_fronts_to_dir(s, &sweep_file, out, shard, a.backend, Some(&stop))?)
        }
        AnySweep::General(p) => {
            let bar = progress_bar(p.member_steps(&p.shard_indices(shard)), p.shard_indices(shard).len());
            let mut tick = |k: u64| {
                if let Some(b) = &bar {
                    b.inc(k);
                }
            };
            let e = p.run_to_dir(&a.sweep, out, shard, a.backend, a.batch as usize, Some(&stop), &mut tick);
            if let Some(b) = &bar {
                b.finish_and_clear();
            }
            strip(e?)
        }
    };
    let secs = t0.elapsed().as_secs_f64();
    if let Some(sig) = e.interrupted {
        eprintln!(
            "sweep interrupted by {sig} at step {} of {}: no run finished, no rows written ({} says interrupted)",
            e.steps_completed,
            sw.base().steps,
            out.join(&manifest_name).display()
        );
        return Ok(exit_for(sig));
    }
    match shard {
        Some((i, n)) => {
            let p = out.join(skinswarm::sweep::part_name(i, n));
            eprintln!("shard {i}/{n}: {} of {} runs in {secs:.2} s -> {}", e.rows.len(), sw.runs(), p.display());
        }
        None => {
            eprintln!(
                "sweep: {} runs in {secs:.2} s ({:.1} simulations/s, {} ensemble) -> {}",
                e.rows.len(),
                e.rows.len() as f64 / secs,
                e.backend,
                out.display()
            );
        }
    }
    Ok(ExitCode::SUCCESS)
}

/// A bar over the member-steps of a sweep's `runs` runs, on a terminal only (quiet in a pipe).
fn progress_bar(member_steps: u64, runs: usize) -> Option<indicatif::ProgressBar> {
    use std::io::IsTerminal;
    std::io::stderr().is_terminal().then(|| {
        let b = indicatif::ProgressBar::new(member_steps);
        b.set_style(
            indicatif::ProgressStyle::with_template("sweep [{bar:40}] {percent}% of {msg} runs ({elapsed}, eta {eta})")
                .expect("valid template")
                .progress_chars("=> "),
        );
        b.set_message(runs.to_string());
        b
    })
}

/// The files an unsharded sweep of `sw`'s kind writes besides `sweep.json`.
fn sweep_outputs(sw: &AnySweep) -> Vec<String> {
    let plot = match sw {
        AnySweep::Robustness(_) => Some("fig3_robustness.png"),
        AnySweep::Fronts(_) => Some(skinswarm::sweep::FRONTS_PLOT),
        AnySweep::General(_) => None,
    };
    ["sweep.csv", "sweep_summary.csv"].into_iter().chain(plot).map(String::from).collect()
}

/// How an ensemble ended, without its rows' values (their count kept).
fn strip<R>(e: EnsembleRun<R>) -> EnsembleRun<()> {
    EnsembleRun {
        rows: vec![(); e.rows.len()],
        backend: e.backend,
        steps_completed: e.steps_completed,
        interrupted: e.interrupted,
    }
}

/// Prepares `out` for the whole sweep or for one shard; returns the name of the manifest it writes.
/// The whole sweep also locks `out` while the returned lock lives (shards of one sweep run side by side in it).
fn prepare(
    out: &Path,
    shard: Option<(usize, usize)>,
    force: bool,
    plan: &skinswarm::outdir::Plan,
) -> anyhow::Result<(String, Option<skinswarm::outdir::DirLock>)> {
    Ok(match shard {
        Some((i, n)) => {
            std::fs::create_dir_all(out).map_err(|e| Error::io(out, "creating", e))?;
            // A part file from an earlier try is stale until this shard completes.
            let old = out.join(skinswarm::sweep::part_name(i, n));
            if old.is_file() {
                std::fs::remove_file(&old).map_err(|e| Error::io(&old, "removing", e))?;
            }
            (skinswarm::sweep::shard::part_manifest_name(i, n), None)
        }
        None => {
            let lock = skinswarm::outdir::prepare(out, force, plan)?;
            ("sweep.json".to_string(), Some(lock))
        }
    })
}
