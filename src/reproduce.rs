//! `skinswarm reproduce`: every quantitative claim of the paper, run for the
//! default parameters and for a fitted overlay over several seeds, written as
//! a Markdown report (one row per claim: the paper's value, the band we test,
//! each set's mean and spread, and whether it lies in the band) with figures.
//!
//! The claims of figure 3 are the fit's targets; all the others (figure 2,
//! simulations 2 to 5) are held out. How each qualitative claim is made
//! measurable is written in its row (`reading`).

use std::fmt::Write as _;
use std::path::{Path, PathBuf};

use crate::claims::{self, digits, fmt_band};
use crate::error::{Error, Result};
use crate::experiment::{run_all, Loaded, MemberResult, Value};
use crate::run::BackendChoice;

/// One parameter set's results.
struct SetResult {
    values: Vec<Value>,
    loaded: Vec<Loaded>,
    results: Vec<Vec<MemberResult>>,
}

fn run_set(
    scenarios: &Path,
    overlays: &[PathBuf],
    seeds: &[u64],
    backend: BackendChoice,
    interrupt: Option<&crate::interrupt::Interrupt>,
) -> Result<Option<SetResult>> {
    let file = scenarios.join("(reproduce)");
    // The overlay applies after each experiment's own overrides (the sweep's
    // damping among them), as `fit` applied the fitted keys.
    let mut extra = Vec::new();
    for o in overlays {
        extra.extend(crate::scenario::overlay::to_overrides(o)?);
    }
    let loaded = claims::load_experiments(scenarios, &[], &extra, seeds, None, &file)?;
    let steps = loaded.iter().find(|l| l.name == "sim34").map_or(300, |l| l.members[0].steps);
    let Some(results) = run_all(&loaded, backend, interrupt)? else { return Ok(None) };
    let values = claims::all(steps).iter().map(|c| c.value(&loaded, &results)).collect();
    Ok(Some(SetResult { values, loaded, results }))
}

fn fmt_value(v: &Value, band: (f64, f64)) -> String {
    let ok = v.mean >= band.0 - 1e-9 && v.mean <= band.1 + 1e-9;
    let digits = digits(v.mean);
    let spread = if v.std.is_nan() { String::new() } else { format!(" +- {:.*}", digits, v.std) };
    format!("{:.*}{spread} | {}", digits, v.mean, if ok { "yes" } else { "**no**" })
}

/// Options of [`reproduce`].
pub struct ReproduceOptions {
    /// Directory of the shipped scenarios.
    pub scenarios: PathBuf,
    /// The fitted overlay (None: only the defaults).
    pub overlay: Option<PathBuf>,
    /// Seeds 1..=seeds.
    pub seeds: u64,
    /// Directory of the figures.
    pub out: PathBuf,
    /// The report's path.
    pub report: PathBuf,
    /// Backend of the ensembles.
    pub backend: BackendChoice,
    /// Replace the report and figures of an earlier `reproduce` (otherwise a
    /// non-empty `out` and an existing report are refused).
    pub force: bool,
    /// Set to stop between runs (nothing is written then).
    pub interrupt: Option<crate::interrupt::Interrupt>,
    /// The fit file whose `[claims]` give each row its role (None: every claim held out).
    pub fit: Option<PathBuf>,
    /// The `reach.csv` of `skinswarm fit --reach` (None: no best reachable values).
    pub reach: Option<PathBuf>,
}

/// Runs every claim for the defaults and the overlay, writes the figures and the report.
/// Returns false if interrupted (nothing written).
pub fn reproduce(o: &ReproduceOptions) -> Result<bool> {
    let t0 = std::time::Instant::now();
    let roles = read_roles(o)?;
    // Refused before the (long) runs: nothing of the user's is overwritten, with --force or not.
    let out = crate::outdir::normalize(&o.out)?;
    let report_path = crate::outdir::normalize(&o.report)?;
    let sets_named: Vec<&str> = if o.overlay.is_some() { vec!["defaults", "fitted"] } else { vec!["defaults"] };
    let mut outputs: Vec<String> =
        sets_named.iter().flat_map(|s| FIGURES.iter().map(move |f| format!("{s}/{f}"))).collect();
    let report_rel = report_path.strip_prefix(&out).ok().map(|r| r.to_string_lossy().into_owned());
    outputs.extend(report_rel.clone());
    let inputs: Vec<PathBuf> = o.overlay.iter().chain(&o.fit).chain(&o.reach).cloned().collect();
    let plan = crate::outdir::Plan::new(MANIFEST, outputs.clone(), &inputs);
    if report_rel.is_none() {
        check_outside_report(&out.join(MANIFEST), &report_path, o.force, &inputs)?;
    }
    let _lock = crate::outdir::prepare(&out, o.force, &plan)?;
    let write_manifest = |status: &str, files: crate::ledger::Ledger| -> Result<()> {
        let manifest = serde_json::json!({
            "command": "reproduce",
            "status": status,
            "crate_version": env!("CARGO_PKG_VERSION"),
            "git_commit": env!("SKINSWARM_GIT_COMMIT"),
            "report": report_path.display().to_string(),
            "files": files,
        });
        let text = serde_json::to_string_pretty(&manifest).expect("the manifest serializes");
        crate::output::write_atomic(&out.join(MANIFEST), text.as_bytes())
    };
    // Until it ends, the files it may write (a killed reproduce's are known as its own).
    write_manifest("running", crate::ledger::Ledger::planned(&outputs))?;
    let seeds: Vec<u64> = (1..=o.seeds.max(1)).collect();
    let mut sets = vec![("defaults", Vec::new())];
    if let Some(p) = &o.overlay {
        sets.push(("fitted", vec![p.clone()]));
    }
    let mut results = Vec::new();
    for (name, overlays) in &sets {
        let Some(r) = run_set(&o.scenarios, overlays, &seeds, o.backend, o.interrupt.as_ref())? else {
            write_manifest("interrupted", crate::ledger::Ledger::collect(&out, &outputs))?;
            return Ok(false);
        };
        write_figures(&r, &o.out.join(name))?;
        results.push(r);
    }
    let report = render(o, (&sets, &results), roles, &seeds, t0.elapsed().as_secs_f64())?;
    if let Some(parent) = o.report.parent().filter(|p| !p.as_os_str().is_empty()) {
        std::fs::create_dir_all(parent).map_err(|e| Error::io(parent, "creating", e))?;
    }
    crate::output::write_atomic(&o.report, report.as_bytes())?;
    let mut files = crate::ledger::Ledger::collect(&out, &outputs);
    if report_rel.is_none() {
        files.wrote(&report_path.display().to_string(), report.as_bytes());
    }
    write_manifest("completed", files)?;
    Ok(true)
}

/// `reproduce`'s manifest in its `--out`: the files it wrote there (and the
/// report, by its absolute path, when that is elsewhere), with their digests.
const MANIFEST: &str = "reproduce.json";

/// The figures of each parameter set, in `OUT/<set>/`.
const FIGURES: [&str; 3] = ["fig3_robustness.png", "fig6_defense.png", "fig8_symmetry.png"];

/// A `--report` outside `--out` that exists is replaced only with `force`, and
/// only when `manifest` (the previous `reproduce.json` there) lists it with
/// the bytes it holds now: a file reproduce did not write is never overwritten.
fn check_outside_report(manifest: &Path, report: &Path, force: bool, inputs: &[PathBuf]) -> Result<()> {
    if std::fs::symlink_metadata(report).is_err() {
        return Ok(());
    }
    let ours = crate::ledger::read_manifest_files(manifest).ok().and_then(|l| {
        let d = l.digest_of(&report.display().to_string())?.to_string();
        crate::ledger::digest_file(report).ok().filter(|now| *now == d)
    });
    let is_input = inputs.iter().any(|i| std::fs::canonicalize(i).ok() == std::fs::canonicalize(report).ok());
    if force && ours.is_some() && !is_input {
        return Ok(());
    }
    let why = if !force {
        "it exists, and --force was not given".to_string()
    } else if is_input {
        "it is an input of this command".to_string()
    } else {
        format!("{} does not list it as a report skinswarm wrote (unchanged)", manifest.display())
    };
    Err(Error::NotOwned { path: report.to_path_buf(), why })
}

fn write_figures(r: &SetResult, dir: &Path) -> Result<()> {
    std::fs::create_dir_all(dir).map_err(|e| Error::io(dir, "creating", e))?;
    let find = |name: &str| r.loaded.iter().position(|l| l.name == name).expect("a reproduce experiment");
    let f3 = find("fig3");
    let mut rows: Vec<crate::sweep::SweepRow> = r.loaded[f3]
        .labels
        .iter()
        .zip(&r.results[f3])
        .enumerate()
        .map(|(i, (l, m))| crate::sweep::SweepRow {
            point: crate::sweep::SweepPoint {
                index: i,
                delta_d: l.delta_d.unwrap_or(0),
                f_scale_factor: l.f_scale_factor.unwrap_or(1.0),
                seed: l.seed,
            },
            lqi: m.series.last().map_or(0.0, |x| x.lqi),
            ct: m.ct,
            // Only the plot's LQI and CT are read of these rows.
            finals: crate::sweep::Finals {
                last: m.series.last().copied().unwrap_or_default(),
                ct: m.ct,
                ..Default::default()
            },
        })
        .collect();
    rows.sort_by_key(|x| x.point.index);
    let sums = crate::sweep::summarize(&rows);
    let points: Vec<_> = sums.iter().map(crate::sweep::PointSummary::plot_point).collect();
    crate::plots::plot_robustness(&points, &dir.join("fig3_robustness.png"), (1100, 480))?;
    let s34 = find("sim34");
    let tdt = r.loaded[s34].members[0].metrics.tdt_reading;
    crate::plots::plot_defense(&r.results[s34][0].series, tdt, &dir.join("fig6_defense.png"), (900, 600))?;
    crate::plots::plot_symmetry(&r.results[s34][0].series, &dir.join("fig8_symmetry.png"), (900, 450))?;
    Ok(())
}

/// The claims' roles (`--fit`) and best reachable values (`--reach`): read
/// before the runs, so that a bad file is refused at once, not after them.
fn read_roles(o: &ReproduceOptions) -> Result<(crate::fit::ClaimRoles, Vec<crate::reach::ReachRow>)> {
    let roles = match &o.fit {
        Some(p) => crate::fit::claim_roles(p)?,
        None => Default::default(),
    };
    let reach = match &o.reach {
        Some(p) => crate::reach::read(p)?,
        None => Vec::new(),
    };
    Ok((roles, reach))
}

fn render(
    o: &ReproduceOptions,
    (sets, results): (&[(&str, Vec<PathBuf>)], &[SetResult]),
    (roles, reach): (crate::fit::ClaimRoles, Vec<crate::reach::ReachRow>),
    seeds: &[u64],
    secs: f64,
) -> Result<String> {
    let steps = results[0].loaded.iter().find(|l| l.name == "sim34").map_or(300, |l| l.members[0].steps);
    let cl = claims::all(steps);
    let mut s = String::new();
    let _ = writeln!(s, "# Reproduction of Ma et al. (2025)\n");
    let counts: Vec<String> = sets
        .iter()
        .zip(results)
        .map(|((name, _), r)| {
            let met = cl.iter().zip(&r.values).filter(|(c, v)| c.met(v.mean)).count();
            format!("{name} {met} of {}", cl.len())
        })
        .collect();
    let _ = writeln!(s, "Claims met: {}.\n", counts.join(", "));
    let _ = writeln!(
        s,
        "Generated by `skinswarm reproduce` (skinswarm {}, commit {}) in {secs:.1} s: every claim run for the \
         default parameters{} over seeds {}..={} (CPU-backend ensembles unless `--backend` says otherwise). \
         Values are the mean +- the population standard deviation over the seeds (for the sweep claims, over \
         the seeds of that sweep point; a difference of two means has no spread); the overlay applies after each \
         experiment's own overrides (as in the fit); a row is met (`yes`) when the mean lies in the band. A \
         non-converged run counts with CT = its step count. The column `role` says what the fit file{} made of \
         each claim: a *target* it fitted, a *constraint* the fitted set had to keep, or *held out*. The column \
         `best reachable` is, for a claim the fitted set misses, the best value that a search aimed at that \
         claim alone reached within the fit's bounds (`skinswarm fit --reach`{}).\n",
        env!("CARGO_PKG_VERSION"),
        env!("SKINSWARM_GIT_COMMIT"),
        o.overlay.as_ref().map_or(String::new(), |p| format!(" and for the overlay `{}`", p.display())),
        seeds[0],
        seeds[seeds.len() - 1],
        o.fit.as_ref().map_or(String::new(), |p| format!(" `{}`", p.display())),
        o.reach.as_ref().map_or(String::new(), |p| format!(", `{}`", p.display())),
    );
    if let Some(p) = &o.overlay {
        if let Ok(text) = crate::infile::read_toml_text(p) {
            let _ = writeln!(s, "The overlay's own header (what the fit reached):\n\n```text");
            for l in text.lines().take_while(|l| l.starts_with('#')) {
                let _ = writeln!(s, "{}", l.trim_start_matches('#').trim());
            }
            let _ = writeln!(s, "```\n");
        }
    }
    let mut head = String::from("| figure | claim | paper | reading | band | role |");
    let mut rule = String::from("|---|---|---|---|---|---|");
    for (name, _) in sets {
        head.push_str(&format!(" {name} | in band |"));
        rule.push_str("---|---|");
    }
    head.push_str(" best reachable |");
    rule.push_str("---|");
    let _ = writeln!(s, "{head}\n{rule}");
    let last = results.len() - 1;
    for (i, c) in cl.iter().enumerate() {
        let mut row = format!(
            "| {} | `{}` | {} | {} | {} | {} |",
            c.figure,
            c.id,
            c.paper,
            c.reading,
            fmt_band(c.band),
            roles.of(c)
        );
        for r in results {
            row.push_str(&format!(" {} |", fmt_value(&r.values[i], c.band)));
        }
        let reached = reach.iter().find(|x| x.claim == c.id);
        let cell = match reached {
            _ if c.met(results[last].values[i].mean) => String::new(),
            Some(x) => x.cell(),
            None => "not searched".into(),
        };
        let _ = writeln!(s, "{row} {cell} |");
    }
    for (k, r) in results.iter().enumerate() {
        let met = cl.iter().zip(&r.values).filter(|(c, v)| c.met(v.mean)).count();
        let _ = writeln!(s, "\n{}: {met} of {} claims met.", sets[k].0, cl.len());
    }
    if !reach.is_empty() {
        let _ = writeln!(s, "\n{}", crate::reach::verdicts(&cl, &results[last].values, &reach));
    }
    let rel = |name: &str, file: &str| {
        let dir = o.report.parent().unwrap_or(Path::new("."));
        let p = o.out.join(name).join(file);
        p.strip_prefix(dir).map(Path::to_path_buf).unwrap_or(p).display().to_string()
    };
    let _ = writeln!(
        s,
        "\nHow the fit was made, the ranges tried and what the rows above mean for the model: \
         [docs/model.md](model.md), section \"Fitting the unstated parameters\".\n"
    );
    let _ = writeln!(s, "## Figures\n");
    for (name, _) in sets {
        let _ = writeln!(s, "{name}: figure 3 (all seeds), figures 6 and 8 (simulation 3, seed 1)\n");
        for f in ["fig3_robustness.png", "fig6_defense.png", "fig8_symmetry.png"] {
            let _ = writeln!(s, "![{name} {f}]({})", rel(name, f));
        }
        let _ = writeln!(s);
    }
    Ok(s)
}
