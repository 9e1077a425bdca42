//! The files of `skinswarm fit`: `fit.csv` (every evaluation, rewritten after
//! each one, so an interrupted fit keeps what it evaluated), `best.toml` (an
//! overlay of the fitted keys at the best evaluation), `fit_convergence.png`
//! and `fit.json` (the manifest).

use std::path::{Path, PathBuf};

use serde::Serialize;

use crate::error::{Error, Result};
use crate::fit::{optimise, Evaluation, Evaluator, Fit, FitFile, Role, Stop};
use crate::output::{rfc3339, write_atomic};
use crate::run::BackendChoice;

/// What a finished (or stopped) fit reports.
#[derive(Clone, Debug)]
pub struct FitReport {
    /// Evaluations made.
    pub evaluations: usize,
    /// Why it stopped.
    pub stop: Stop,
    /// The best evaluation.
    pub best: Option<Evaluation>,
    /// Wall time in seconds.
    pub secs: f64,
}

fn has_constraints(fit: &Fit) -> bool {
    fit.objectives.iter().any(|o| o.role == Role::Constraint)
}

/// The header of `fit.csv`: `eval`, the parameters (first key of each), the
/// objectives (targets, then constraints), `loss`, `feasible` (only when the fit
/// has constraints), `seconds, invalid`.
pub fn csv_header(fit: &Fit) -> String {
    let mut cols = vec!["eval".to_string()];
    cols.extend(fit.file.parameters.iter().map(|p| p.keys[0].clone()));
    cols.extend(fit.objectives.iter().map(|o| o.name.clone()));
    cols.push("loss".into());
    if has_constraints(fit) {
        cols.push("feasible".into());
    }
    cols.extend(["seconds", "invalid"].map(String::from));
    cols.join(",")
}

/// `fit.csv` for the evaluations so far.
pub fn csv(fit: &Fit, records: &[Evaluation]) -> String {
    let mut s = csv_header(fit);
    s.push('\n');
    for e in records {
        let mut cols = vec![e.index.to_string()];
        cols.extend(e.params.iter().map(|x| (*x as f32).to_string()));
        if e.targets.is_empty() {
            cols.extend(fit.objectives.iter().map(|_| "nan".to_string()));
        } else {
            cols.extend(e.targets.iter().map(|x| format!("{x:.6}")));
        }
        cols.push(format!("{:.6}", e.loss));
        if has_constraints(fit) {
            cols.push(e.feasible.to_string());
        }
        cols.push(format!("{:.3}", e.secs));
        // The reason, without the characters that would break the row.
        cols.push(e.invalid.as_deref().unwrap_or("").replace([',', '"', '\n'], " "));
        s.push_str(&cols.join(","));
        s.push('\n');
    }
    s
}

/// `command` with its program named by its file name only (`skinswarm fit
/// ...`, not the temporary or build path it ran from), so the header says
/// what to type.
pub fn command_name(command: &str) -> String {
    let (prog, rest) = command.split_once(' ').unwrap_or((command, ""));
    let name = std::path::Path::new(prog).file_name().map_or(prog.into(), |n| n.to_string_lossy().into_owned());
    if rest.is_empty() {
        name
    } else {
        format!("{name} {rest}")
    }
}

/// The overlay of the fitted keys at `best`, with a header saying where it came from.
pub fn best_overlay(fit: &Fit, best: &Evaluation, command: &str) -> Result<String> {
    let u: Vec<f64> = fit.file.parameters.iter().zip(&best.params).map(|(p, &x)| p.unit(x)).collect();
    let base = fit
        .start
        .first()
        .and_then(|e| e.members.first())
        .ok_or_else(|| Error::BadOption { option: "fit", message: "the fit has no experiment members".into() })?;
    let reference = toml::Table::try_from(base).expect("a scenario serializes to TOML");
    let table = crate::scenario::overlay::overlay_from_overrides(&reference, &fit.overrides(&u))?;
    let body = toml::to_string(&table).expect("an overlay serializes to TOML");
    let command = command_name(command);
    let mut head = format!(
        "# Overlay written by `skinswarm fit` (skinswarm {}, commit {}).\n# Fit file: {}\n# Command: {command}\n\
         # Best loss {:.6} at evaluation {} of the fit.\n",
        env!("CARGO_PKG_VERSION"),
        env!("SKINSWARM_GIT_COMMIT"),
        fit.path.display(),
        best.loss,
        best.index
    );
    if has_constraints(fit) {
        let kept = if best.feasible { "keeps every constraint" } else { "MISSES a constraint" };
        head.push_str(&format!("# The best point {kept}.\n"));
    }
    for (o, v) in fit.objectives.iter().zip(&best.targets) {
        let role = match o.role {
            Role::Target => "",
            Role::Constraint => " (constraint)",
        };
        head.push_str(&format!("#   {} = {v:.4}{role}\n", o.name));
    }
    Ok(format!("{head}\n{body}"))
}

/// Runs a fit and writes its files into `out` (which must be empty unless `force`).
pub fn run_fit(
    fit: &Fit,
    out: &Path,
    backend: BackendChoice,
    interrupt: Option<crate::interrupt::Interrupt>,
    command: &str,
    progress: bool,
) -> Result<FitReport> {
    let start_time = rfc3339(now_s());
    let csv_path = out.join("fit.csv");
    let mut write_err: Option<Error> = None;
    let budget = fit.file.budget.evaluations;
    // One bar over the evaluations (the ensembles they run draw none); the eval lines print above it.
    let bar = crate::progress::Progress::maybe(progress, budget as u64, "evaluations", "fit");
    let on_eval = Box::new(|records: &[Evaluation]| {
        if let Err(e) = write_atomic(&csv_path, csv(fit, records).as_bytes()) {
            write_err.get_or_insert(e);
        }
        if progress {
            let e = records.last().expect("one record");
            let best = records.iter().map(|r| r.loss).fold(f64::INFINITY, f64::min);
            bar.println(&format!(
                "eval {:>4}/{budget}  loss {:>12.4}  best {:>12.4}  {:.2} s",
                e.index + 1,
                e.loss,
                best,
                e.secs
            ));
            bar.set(records.len() as u64);
        }
    });
    let mut ev = Evaluator::new(fit, backend, interrupt, on_eval);
    optimise(&mut ev);
    let secs = ev.elapsed();
    let (records, stop, error) = (std::mem::take(&mut ev.records), ev.stop, ev.error.take());
    drop(ev);
    drop(bar);
    let best = records.iter().min_by(|a, b| a.loss.total_cmp(&b.loss).then(a.index.cmp(&b.index))).cloned();
    let ended = Ended { start_time, command, backend };
    if let Some(e) = error.or(write_err) {
        // As a failed run leaves run.json: fit.csv and fit.json with the evaluations so far
        // (best-effort: the first error is the one reported).
        let _ = write_atomic(&csv_path, csv(fit, &records).as_bytes());
        let report = FitReport { evaluations: records.len(), stop: stop.unwrap_or(Stop::Evaluations), best, secs };
        let _ = write_manifest(fit, out, &report, &ended, Some(&e));
        return Err(e);
    }
    let stop = stop.unwrap_or(Stop::Evaluations);
    write_atomic(&csv_path, csv(fit, &records).as_bytes())?;
    if let Some(b) = &best {
        write_atomic(&out.join("best.toml"), best_overlay(fit, b, command)?.as_bytes())?;
    }
    let losses: Vec<f64> = records.iter().map(|r| r.loss).collect();
    crate::plots::plot_convergence(&losses, &out.join("fit_convergence.png"), (800, 480))?;
    let report = FitReport { evaluations: records.len(), stop, best, secs };
    write_manifest(fit, out, &report, &ended, None)?;
    Ok(report)
}

fn now_s() -> f64 {
    std::time::SystemTime::now().duration_since(std::time::UNIX_EPOCH).map_or(0.0, |d| d.as_secs_f64())
}

/// The optimiser and its settings, as `fit.json` records them.
fn optimiser_settings(f: &FitFile) -> String {
    match f.optimiser {
        crate::fit::Optimiser::NelderMead => format!(
            "argmin {} Nelder-Mead (alpha 1, gamma 2, rho 0.5, sigma 0.5, sd_tolerance 1e-6), initial simplex edge {} \
             in the unit cube, restarted from the best point with half the edge (at least 0.02) on convergence",
            "0.11", f.initial_step
        ),
        crate::fit::Optimiser::Cmaes => format!(
            "cmaes 0.2 CMA-ES (default population, tol_fun 1e-9), sigma {} in the unit cube, seed {} (+1 per \
             restart), restarted from the best point with half the sigma (at least 0.02) on convergence",
            f.initial_step, f.seed
        ),
    }
}

/// What `fit.json` records of the command besides the report.
struct Ended<'a> {
    start_time: String,
    command: &'a str,
    backend: BackendChoice,
}

/// Writes `fit.json`: `status` `completed`, `interrupted` (a signal; the
/// evaluations so far are kept) or `failed` with `error` (an evaluation's backend
/// failed, a state blew up, a file could not be written), then the evaluations so far.
fn write_manifest(fit: &Fit, out: &Path, r: &FitReport, e: &Ended, error: Option<&Error>) -> Result<()> {
    let (start_time, command, backend) = (e.start_time.clone(), e.command, e.backend);
    let status = match (error, r.stop) {
        (Some(_), _) => crate::run::RunStatus::Failed,
        (None, Stop::Interrupted) => crate::run::RunStatus::Interrupted,
        (None, _) => crate::run::RunStatus::Completed,
    };
    #[derive(Serialize)]
    struct Experiment {
        name: String,
        members: usize,
        seeds: Vec<u64>,
        steps: u32,
    }
    #[derive(Serialize)]
    struct Best<'a> {
        evaluation: usize,
        loss: f64,
        params: Vec<(String, f64)>,
        feasible: bool,
        targets: Vec<(&'a str, Role, f64)>,
    }
    #[derive(Serialize)]
    struct Manifest<'a> {
        status: crate::run::RunStatus,
        error: Option<String>,
        fit_file: String,
        command: &'a str,
        fit: &'a FitFile,
        overlays: Vec<String>,
        experiments: Vec<Experiment>,
        optimiser: String,
        evaluations: usize,
        stop: Option<Stop>,
        best: Option<Best<'a>>,
        backend: String,
        threads: usize,
        crate_version: &'static str,
        git_commit: &'static str,
        /// The files the fit wrote, with their digests: what `fit --force` may remove.
        files: crate::ledger::Ledger,
        start_time: String,
        end_time: String,
        wall_time_s: f64,
    }
    let f = &fit.file;
    let opt = optimiser_settings(f);
    let m = Manifest {
        status,
        error: error.map(|e| e.to_string()),
        fit_file: fit.path.display().to_string(),
        command,
        fit: f,
        overlays: fit.overlays.iter().map(|p| p.display().to_string()).collect(),
        experiments: fit
            .start
            .iter()
            .map(|e| Experiment {
                name: e.name.clone(),
                members: e.members.len(),
                seeds: e.labels.iter().map(|l| l.seed).collect(),
                steps: e.members.first().map_or(0, |m| m.steps),
            })
            .collect(),
        optimiser: opt,
        evaluations: r.evaluations,
        stop: error.is_none().then_some(r.stop),
        best: r.best.as_ref().map(|b| Best {
            evaluation: b.index,
            loss: b.loss,
            params: f.parameters.iter().zip(&b.params).map(|(p, &x)| (p.keys.join(" "), x)).collect(),
            feasible: b.feasible,
            targets: fit.objectives.iter().zip(&b.targets).map(|(o, &v)| (o.name.as_str(), o.role, v)).collect(),
        }),
        backend: format!("{backend:?}").to_lowercase(),
        threads: rayon::current_num_threads(),
        crate_version: env!("CARGO_PKG_VERSION"),
        git_commit: env!("SKINSWARM_GIT_COMMIT"),
        files: crate::ledger::Ledger::collect(out, OUTPUTS),
        start_time,
        end_time: rfc3339(now_s()),
        wall_time_s: r.secs,
    };
    let text = serde_json::to_string_pretty(&m).expect("the manifest serializes");
    write_atomic(&out.join("fit.json"), text.as_bytes())
}

/// The files a fit writes besides `fit.json`.
pub const OUTPUTS: [&str; 3] = ["fit.csv", "best.toml", "fit_convergence.png"];

/// The default output directory of a fit file: `output/fit-<stem>/`.
pub fn default_out(path: &Path) -> PathBuf {
    let stem = path.file_stem().map_or("fit".into(), |s| s.to_string_lossy().into_owned());
    PathBuf::from("output").join(format!("fit-{stem}"))
}
