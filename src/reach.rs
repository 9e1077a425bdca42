//! `skinswarm fit FILE --reach OVERLAY`: for every claim of the report that
//! the calibrated set (OVERLAY) misses, a search aimed at that claim alone
//! over the fit's parameters and bounds, started from the calibrated point.
//! It answers whether a claim is within reach of the model's unstated
//! choices: met by some setting in the bounds (and then which claims that
//! setting breaks), or not reached by the search. `reach.csv` has a row per
//! missed claim; `reproduce --reach` shows its best value in a column of its
//! own and sorts the claims into met by one set, met only by a set that breaks
//! another, and met by none.
//!
//! A search is CMA-ES (the fit's optimiser and seed) with the `[reach]`
//! budget; it stops early once the claim is met. It is a search, not a proof:
//! "not reached" means that no point it visited met the claim.

use std::fmt::Write as _;
use std::path::Path;

use serde::Serialize;

use crate::claims::Claim;
use crate::error::{Error, Result};
use crate::fit::{optimise, Budget, Evaluation, Evaluator, Fit, Measure, Objective, ReachSpec, Role, Stop};
use crate::output::write_atomic;
use crate::run::BackendChoice;

/// One missed claim's search.
#[derive(Clone, Debug, PartialEq)]
pub struct ReachRow {
    /// The claim's id.
    pub claim: String,
    /// Its value at the calibrated point.
    pub start: f64,
    /// The best value the search reached (nearest to the band).
    pub best: f64,
    /// Whether the best value is in the band.
    pub met: bool,
    /// Evaluations made.
    pub evaluations: usize,
    /// Wall time in seconds.
    pub seconds: f64,
    /// The claims the calibrated set meets and the best point breaks.
    pub breaks: Vec<String>,
    /// The best point's parameters (first key of each, value).
    pub params: Vec<(String, f64)>,
}

impl ReachRow {
    /// The report's cell: the best value and what it means.
    pub fn cell(&self) -> String {
        let d = crate::claims::digits(self.best);
        if !self.met {
            return format!("{:.*}: not reached ({} evaluations)", d, self.best, self.evaluations);
        }
        if self.breaks.is_empty() {
            format!("{:.*}: met, breaks none", d, self.best)
        } else {
            format!(
                "{:.*}: met, breaks {}",
                d,
                self.best,
                self.breaks.iter().map(|b| format!("`{b}`")).collect::<Vec<_>>().join(", ")
            )
        }
    }
}

fn num(x: f64) -> String {
    if x.is_infinite() {
        if x > 0.0 {
            "inf".into()
        } else {
            "-inf".into()
        }
    } else {
        format!("{x}")
    }
}

/// The header of `reach.csv`, with the fit's parameters (first key of each).
fn header(params: &[String]) -> String {
    let mut cols: Vec<String> =
        ["claim", "start", "best", "met", "evaluations", "seconds", "breaks"].map(String::from).to_vec();
    cols.extend(params.iter().cloned());
    cols.join(",")
}

/// `reach.csv` for the rows so far.
pub fn csv(params: &[String], rows: &[ReachRow]) -> String {
    let mut s = header(params);
    s.push('\n');
    for r in rows {
        let mut cols = vec![
            r.claim.clone(),
            num(r.start),
            num(r.best),
            r.met.to_string(),
            r.evaluations.to_string(),
            format!("{:.3}", r.seconds),
            r.breaks.join(";"),
        ];
        cols.extend(r.params.iter().map(|(_, x)| (*x as f32).to_string()));
        s.push_str(&cols.join(","));
        s.push('\n');
    }
    s
}

/// Reads a `reach.csv`.
pub fn read(path: &Path) -> Result<Vec<ReachRow>> {
    // A row per claim: a few kilobytes; the cap of a scenario file is ample.
    let text = crate::infile::read_text(path, crate::infile::TOML_MAX_BYTES)?;
    let bad =
        |line: usize, what: &str| Error::Parse { path: path.to_path_buf(), message: format!("line {line}: {what}") };
    let mut lines = text.lines();
    let head: Vec<&str> = lines.next().ok_or_else(|| bad(1, "empty file"))?.split(',').collect();
    if head.len() < 7 || head[..7] != ["claim", "start", "best", "met", "evaluations", "seconds", "breaks"] {
        return Err(bad(1, "not a reach.csv header (claim,start,best,met,evaluations,seconds,breaks,...)"));
    }
    let mut rows = Vec::new();
    for (i, l) in lines.enumerate() {
        let c: Vec<&str> = l.split(',').collect();
        if c.len() != head.len() {
            return Err(bad(i + 2, &format!("{} columns, the header has {}", c.len(), head.len())));
        }
        let f = |k: usize| {
            c[k].parse::<f64>().map_err(|_| bad(i + 2, &format!("column {} = `{}` is not a number", head[k], c[k])))
        };
        rows.push(ReachRow {
            claim: c[0].to_string(),
            start: f(1)?,
            best: f(2)?,
            met: c[3] == "true",
            evaluations: c[4].parse().map_err(|_| bad(i + 2, "evaluations is not an integer"))?,
            seconds: f(5)?,
            breaks: c[6].split(';').filter(|s| !s.is_empty()).map(String::from).collect(),
            params: (7..c.len()).map(|k| Ok((head[k].to_string(), f(k)?))).collect::<Result<_>>()?,
        });
    }
    Ok(rows)
}

/// The report's verdict on every claim: met by the calibrated set, met only by
/// a set that breaks another, met by a set in the bounds that breaks none, or by none.
pub fn verdicts(claims: &[Claim], calibrated: &[crate::experiment::Value], reach: &[ReachRow]) -> String {
    let ids = |v: &[&str]| {
        if v.is_empty() {
            "none".to_string()
        } else {
            v.iter().map(|x| format!("`{x}`")).collect::<Vec<_>>().join(", ")
        }
    };
    let mut met = Vec::new();
    let mut breaking = Vec::new();
    let mut clean = Vec::new();
    let mut none = Vec::new();
    let mut unsearched = Vec::new();
    for (c, v) in claims.iter().zip(calibrated) {
        if c.met(v.mean) {
            met.push(c.id.as_str());
            continue;
        }
        match reach.iter().find(|r| r.claim == c.id) {
            Some(r) if r.met && r.breaks.is_empty() => clean.push(c.id.as_str()),
            Some(r) if r.met => breaking.push(c.id.as_str()),
            Some(_) => none.push(c.id.as_str()),
            None => unsearched.push(c.id.as_str()),
        }
    }
    let mut s = String::from("### Which claims one set meets\n\n");
    let _ = writeln!(s, "- Met by the calibrated set ({}): {}.", met.len(), ids(&met));
    let _ = writeln!(
        s,
        "- Met only by a set that breaks a claim the calibrated set meets ({}): {}.",
        breaking.len(),
        ids(&breaking)
    );
    let _ = writeln!(s, "- Met by a set in the bounds that breaks none of them ({}): {}.", clean.len(), ids(&clean));
    let _ = writeln!(s, "- Met by no set the search reached within the fit's bounds ({}): {}.", none.len(), ids(&none));
    if !unsearched.is_empty() {
        let _ = writeln!(s, "- Missed and not searched ({}): {}.", unsearched.len(), ids(&unsearched));
    }
    s
}

/// Every claim of the report as a target, for evaluating a point on all of them.
fn all_claims(fit: &Fit) -> Result<Vec<Objective>> {
    let u = fit.start_unit();
    let steps = crate::claims::barrier_steps(&fit.claim_dir(), &fit.overlays, &fit.overrides(&u))?;
    Ok(crate::claims::all(steps)
        .into_iter()
        .map(|c| Objective { name: c.id.clone(), role: Role::Target, measure: Measure::Claim(c), miss_cost: 0.0 })
        .collect())
}

/// One evaluation of every claim at `u`; None if interrupted.
fn probe(
    fit: &Fit,
    all: &[Objective],
    u: &[f64],
    backend: BackendChoice,
    interrupt: Option<crate::interrupt::Interrupt>,
) -> Result<Option<Evaluation>> {
    let f = fit.aimed_at(all.to_vec(), u.to_vec(), Budget { evaluations: 1, seconds: None }, false);
    let mut ev = Evaluator::new(&f, backend, interrupt, Box::new(|_| {}));
    ev.eval(u);
    if let Some(e) = ev.error.take() {
        return Err(e);
    }
    Ok(ev.records.pop().filter(|r| r.invalid.is_none()))
}

/// What `fit --reach` did.
#[derive(Clone, Debug)]
pub struct ReachReport {
    /// A row per missed claim searched.
    pub rows: Vec<ReachRow>,
    /// Claims the calibrated set misses (of those `[reach] claims` names).
    pub missed: usize,
    /// Evaluations in all (probes included).
    pub evaluations: usize,
    /// Wall time in seconds.
    pub secs: f64,
    /// Whether a signal stopped it.
    pub interrupted: bool,
}

/// Runs the searches and writes `reach.csv` (after each claim) and `reach.json` into `out`.
pub fn run_reach(
    fit: &Fit,
    from: &Path,
    out: &Path,
    backend: BackendChoice,
    interrupt: Option<crate::interrupt::Interrupt>,
    progress: bool,
) -> Result<ReachReport> {
    let t0 = std::time::Instant::now();
    let u0 = fit.unit_of_overlay(from)?;
    let all = all_claims(fit)?;
    let params: Vec<String> = fit.file.parameters.iter().map(|p| p.keys[0].clone()).collect();
    let spec = fit.file.reach.clone().unwrap_or_default();
    let budget = Budget { evaluations: spec.evaluations, seconds: spec.seconds };
    let stopped = |i: &Option<crate::interrupt::Interrupt>| i.as_ref().is_some_and(|f| f.is_set());
    let mut report = ReachReport { rows: Vec::new(), missed: 0, evaluations: 0, secs: 0.0, interrupted: false };
    let Some(start) = probe(fit, &all, &u0, backend, interrupt.clone())? else {
        return Err(Error::BadOption {
            option: "--reach",
            message: format!("{}: the calibrated point is not a valid scenario", from.display()),
        });
    };
    report.evaluations += 1;
    let wanted = |k: usize| spec.claims.iter().any(|p| crate::claims::matches(&all[k].name, p));
    let missed: Vec<usize> = (0..all.len()).filter(|&k| !all[k].met(start.targets[k]) && wanted(k)).collect();
    report.missed = missed.len();
    for (n, &k) in missed.iter().enumerate() {
        if stopped(&interrupt) {
            report.interrupted = true;
            break;
        }
        let one = fit.aimed_at(vec![all[k].clone()], u0.clone(), budget.clone(), true);
        let mut ev = Evaluator::new(&one, backend, interrupt.clone(), Box::new(|_| {}));
        optimise(&mut ev);
        if let Some(e) = ev.error.take() {
            return Err(e);
        }
        report.interrupted |= ev.stop == Some(Stop::Interrupted);
        // The point nearest the band (the first on ties). Not the lowest loss: a point the
        // optimiser proposed outside the cube is run at the nearest bound (its recorded
        // parameters) and pays a bound penalty, yet its value is one the bounds reach.
        let objective = &all[k];
        let nearest = ev.records.iter().filter(|r| r.invalid.is_none() && !r.targets.is_empty()).min_by(|a, b| {
            objective.loss(a.targets[0]).total_cmp(&objective.loss(b.targets[0])).then(a.index.cmp(&b.index))
        });
        let Some(best) = nearest.cloned() else { continue };
        report.evaluations += ev.records.len();
        let evaluations = ev.records.len();
        let seconds = ev.elapsed();
        let unit = ev.unit_of(&best);
        drop(ev);
        let met = all[k].met(best.targets[0]);
        // What the best point breaks among the claims the calibrated set meets.
        let mut breaks = Vec::new();
        if met {
            match probe(fit, &all, &unit, backend, interrupt.clone())? {
                Some(at) => {
                    report.evaluations += 1;
                    for (j, claim) in all.iter().enumerate() {
                        if claim.met(start.targets[j]) && !claim.met(at.targets[j]) {
                            breaks.push(claim.name.clone());
                        }
                    }
                }
                None => {
                    report.interrupted = true;
                    break;
                }
            }
        }
        let row = ReachRow {
            claim: all[k].name.clone(),
            start: start.targets[k],
            best: best.targets[0],
            met,
            evaluations,
            seconds,
            breaks,
            params: params.iter().cloned().zip(best.params.iter().copied()).collect(),
        };
        if progress {
            eprintln!(
                "reach {}/{}  {:<28} start {:>10.4}  best {:>10.4}  {}  ({} evaluations, {:.1} s)",
                n + 1,
                missed.len(),
                row.claim,
                row.start,
                row.best,
                if row.met { format!("met, breaks {}", row.breaks.len()) } else { "not reached".into() },
                row.evaluations,
                row.seconds
            );
        }
        report.rows.push(row);
        write_atomic(&out.join("reach.csv"), csv(&params, &report.rows).as_bytes())?;
    }
    report.secs = t0.elapsed().as_secs_f64();
    write_atomic(&out.join("reach.csv"), csv(&params, &report.rows).as_bytes())?;
    write_manifest(fit, from, out, (&budget, &spec), &report, backend)?;
    Ok(report)
}

/// The files `fit --reach` writes besides `reach.json`.
pub const OUTPUTS: [&str; 1] = ["reach.csv"];

fn write_manifest(
    fit: &Fit,
    from: &Path,
    out: &Path,
    (budget, spec): (&Budget, &ReachSpec),
    r: &ReachReport,
    backend: BackendChoice,
) -> Result<()> {
    #[derive(Serialize)]
    struct Manifest<'a> {
        fit_file: String,
        from: String,
        budget_per_claim: &'a Budget,
        claims: &'a [String],
        optimiser: String,
        missed: usize,
        searched: usize,
        met: Vec<&'a str>,
        not_reached: Vec<&'a str>,
        evaluations: usize,
        interrupted: bool,
        backend: String,
        crate_version: &'static str,
        git_commit: &'static str,
        wall_time_s: f64,
        /// The files it wrote, with their digests: what `fit --reach --force` may remove.
        files: crate::ledger::Ledger,
    }
    let m = Manifest {
        files: crate::ledger::Ledger::collect(out, OUTPUTS),
        fit_file: fit.path.display().to_string(),
        from: from.display().to_string(),
        budget_per_claim: budget,
        claims: &spec.claims,
        optimiser: format!("{:?}, seed {}, initial step {}", fit.file.optimiser, fit.file.seed, fit.file.initial_step),
        missed: r.missed,
        searched: r.rows.len(),
        met: r.rows.iter().filter(|x| x.met).map(|x| x.claim.as_str()).collect(),
        not_reached: r.rows.iter().filter(|x| !x.met).map(|x| x.claim.as_str()).collect(),
        evaluations: r.evaluations,
        interrupted: r.interrupted,
        backend: format!("{backend:?}").to_lowercase(),
        crate_version: env!("CARGO_PKG_VERSION"),
        git_commit: env!("SKINSWARM_GIT_COMMIT"),
        wall_time_s: r.secs,
    };
    let text = serde_json::to_string_pretty(&m).expect("the manifest serializes");
    write_atomic(&out.join("reach.json"), text.as_bytes())
}
