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

use crate::error::{Error, Result};
use crate::experiment::{run_all, ExperimentSpec, Loaded, MemberResult, StatSpec, Statistic, Value};
use crate::run::BackendChoice;

const INF: f64 = f64::INFINITY;

/// One claim: where it is in the paper, what it says, how it is read and its band.
struct Claim {
    figure: &'static str,
    paper: &'static str,
    reading: String,
    stat: StatSpec,
    /// Subtracted from `stat` when present (claims about an ordering or a change).
    minus: Option<StatSpec>,
    band: (f64, f64),
    fitted: bool,
}

fn sweep_at(statistic: Statistic, d: i32, f: f32) -> StatSpec {
    StatSpec { delta_d: Some(d), f_scale_factor: Some(f), ..StatSpec::of("fig3", statistic) }
}

fn metric(experiment: &str, statistic: Statistic, name: &str, window: [u32; 2]) -> StatSpec {
    StatSpec { metric: Some(name.into()), window: Some(window), ..StatSpec::of(experiment, statistic) }
}

fn claim(figure: &'static str, paper: &'static str, reading: &str, stat: StatSpec, band: (f64, f64)) -> Claim {
    Claim { figure, paper, reading: reading.to_string(), stat, minus: None, band, fitted: false }
}

/// The claims, in the paper's order of figures. `steps` is the barrier scenarios' step count.
fn claims(steps: u32) -> Vec<Claim> {
    use Statistic::*;
    let end = [steps.saturating_sub(49).max(1), steps];
    let mut c = Vec::new();
    for d in [-2, -1, 0] {
        let paper = "LQI > 0.94, CT 42-80";
        c.push(Claim {
            fitted: true,
            ..claim("3a", paper, &format!("final LQI, delta_d = {d}"), sweep_at(Lqi, d, 1.0), (0.94, 1.0))
        });
        c.push(Claim {
            fitted: true,
            ..claim("3a", paper, &format!("CT, delta_d = {d}"), sweep_at(Ct, d, 1.0), (42.0, 80.0))
        });
    }
    c.push(Claim {
        minus: Some(sweep_at(Ct, -2, 1.0)),
        ..claim(
            "3a",
            "convergence faster for tighter formations",
            "CT(delta_d = 0) - CT(delta_d = -2) >= 0.5 steps",
            sweep_at(Ct, 0, 1.0),
            (0.5, INF),
        )
    });
    c.push(Claim {
        fitted: true,
        ..claim(
            "3a",
            "delta_d = +1: LQI 0.90",
            "final LQI, delta_d = +1 (+- 0.02)",
            sweep_at(Lqi, 1, 1.0),
            (0.88, 0.92),
        )
    });
    c.push(Claim {
        fitted: true,
        ..claim("3a", "delta_d = +1: CT 103", "CT, delta_d = +1 (+- 10 steps)", sweep_at(Ct, 1, 1.0), (93.0, 113.0))
    });
    c.push(Claim {
        fitted: true,
        ..claim(
            "3a",
            "delta_d = +2: partial collapse, LQI 0.68",
            "final LQI, delta_d = +2 (+- 0.03)",
            sweep_at(Lqi, 2, 1.0),
            (0.65, 0.71),
        )
    });
    for f in [0.8f32, 0.9, 1.0, 1.1, 1.2] {
        c.push(Claim {
            fitted: true,
            ..claim(
                "3b",
                "LQI stable at 0.94-0.95",
                &format!("final LQI, F_scale x {f}"),
                sweep_at(Lqi, 0, f),
                (0.94, 0.95),
            )
        });
        c.push(Claim {
            fitted: true,
            ..claim("3b", "CT between 48 and 78", &format!("CT, F_scale x {f}"), sweep_at(Ct, 0, f), (48.0, 78.0))
        });
    }
    c.push(claim(
        "2",
        "step 30: still converging",
        "CT > 30 (LQI <= 0.9 at step 30)",
        StatSpec::of("fig2", Ct),
        (31.0, INF),
    ));
    c.push(Claim {
        minus: Some(StatSpec { metric: Some("lqi_strict".into()), step: Some(30), ..StatSpec::of("fig2", Metric) }),
        ..claim(
            "2",
            "step 60: refines into layers",
            "lqi_strict(60) - lqi_strict(30) >= 0.01",
            StatSpec { metric: Some("lqi_strict".into()), step: Some(60), ..StatSpec::of("fig2", Metric) },
            (0.01, INF),
        )
    });
    for (k, r, name) in [(0usize, 12.0, "inner"), (1, 25.0, "middle"), (2, 35.0, "outer")] {
        c.push(claim(
            "2",
            "step 100: three stable rings near r = 12, 25, 35",
            &format!("{name} class mean radius at step 100 (+- 3)"),
            StatSpec { class: Some(k), ..StatSpec::of("fig2", Radius) },
            (r - 3.0, r + 3.0),
        ));
    }
    c.push(claim(
        "6 (sim 3)",
        "DSR 100 % throughout",
        "smallest DSR over the run",
        metric("sim34", MetricMin, "dsr", [1, steps]),
        (1.0, 1.0),
    ));
    c.push(claim(
        "6 (sim 3)",
        "CAIP 0 throughout",
        "largest CAIP over the run",
        metric("sim34", MetricMax, "caip", [1, steps]),
        (0.0, 0.0),
    ));
    c.push(claim(
        "6 (sim 3)",
        "DRUR dormant phase",
        "largest DRUR over steps 1-100 (before detection)",
        metric("sim34", MetricMax, "drur", [1, 100]),
        (0.0, 0.0),
    ));
    c.push(claim(
        "6 (sim 3)",
        "DRUR stabilises near 55 %",
        "mean DRUR over the last 50 steps (0.50-0.60)",
        metric("sim34", Metric, "drur", end),
        (0.5, 0.6),
    ));
    c.push(claim(
        "6 (sim 3)",
        "TDT grows from 0 to about 20",
        "TDT at the end, group_count reading (15-25)",
        metric("sim34", Metric, "tdt", [steps, steps]),
        (15.0, 25.0),
    ));
    c.push(claim(
        "6 (sim 3)",
        "TDT grows from 0 to about 20",
        "TDT at the end, agent_mean_count reading (15-25)",
        metric("sim34_agent", Metric, "tdt", [steps, steps]),
        (15.0, 25.0),
    ));
    c.push(claim(
        "6 (sim 3)",
        "TDT grows from 0 to about 20",
        "TDT at the end, group_interval reading (15-25)",
        metric("sim34_interval", Metric, "tdt", [steps, steps]),
        (15.0, 25.0),
    ));
    c.push(claim(
        "8 (sim 4)",
        "Psi_radial stays high",
        "smallest Psi_radial over steps 100-end (>= 0.7)",
        metric("sim34", MetricMin, "psi_radial", [100, steps]),
        (0.7, 1.0),
    ));
    c.push(Claim {
        minus: Some(metric("sim34", Metric, "psi_angular", [1, 1])),
        ..claim(
            "8 (sim 4)",
            "Psi_angular rises",
            "largest Psi_angular over steps 1-150 - Psi_angular(1) >= 0.05",
            metric("sim34", MetricMax, "psi_angular", [1, 150]),
            (0.05, INF),
        )
    });
    c.push(Claim {
        minus: Some(metric("sim34", Metric, "psi_angular", end)),
        ..claim(
            "8 (sim 4)",
            "then Psi_angular drops sharply and stays low",
            "largest Psi_angular over steps 1-150 - its mean over the last 50 steps >= 0.2",
            metric("sim34", MetricMax, "psi_angular", [1, 150]),
            (0.2, INF),
        )
    });
    c.push(claim(
        "sim 2",
        "the traditional defense is penetrated",
        "largest count of threats in the core over the run >= 1",
        metric("sim2", MetricMax, "core_intrusion", [1, steps]),
        (1.0, INF),
    ));
    c.push(claim(
        "sim 5",
        "the core stays safe after the threat turns",
        "largest CAIP over the run",
        metric("sim5", MetricMax, "caip", [1, steps]),
        (0.0, 0.0),
    ));
    c.push(claim(
        "sim 5",
        "the barrier re-forms toward the turned threat",
        "mean DRUR (alerted defenders within 45 deg of the threat's current direction) over the last 50 steps >= 0.2",
        metric("sim5", Metric, "drur", end),
        (0.2, 1.0),
    ));
    c
}

/// The experiments of the claims, with `seeds`.
fn experiments(seeds: &[u64]) -> Vec<ExperimentSpec> {
    let ex = |name: &str, file: &str, overrides: &[&str]| ExperimentSpec {
        name: name.into(),
        sweep: None,
        scenario: Some(PathBuf::from(file)),
        seeds: seeds.to_vec(),
        overrides: overrides.iter().map(|s| s.to_string()).collect(),
    };
    vec![
        ExperimentSpec { sweep: Some("sweep_robustness.toml".into()), scenario: None, ..ex("fig3", "", &[]) },
        ex("fig2", "layering.toml", &["steps=100"]),
        ex("sim2", "traditional.toml", &[]),
        ex("sim34", "barrier.toml", &[]),
        ex("sim34_agent", "barrier.toml", &["metrics.tdt_reading=agent_mean_count"]),
        ex("sim34_interval", "barrier.toml", &["metrics.tdt_reading=group_interval"]),
        ex("sim5", "threat_turn.toml", &[]),
    ]
}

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
        extra.extend(crate::overlay::to_overrides(o)?);
    }
    let mut loaded = Vec::new();
    for e in experiments(seeds) {
        let mut l = e.load(scenarios, &[], &extra, &file)?;
        if e.sweep.is_some() {
            // The sweep's own seeds, cut to the ones asked for.
            let keep: Vec<bool> = l.labels.iter().map(|lb| seeds.contains(&lb.seed)).collect();
            let mut k = keep.iter();
            l.members.retain(|_| *k.next().expect("one flag per member"));
            let mut k = keep.iter();
            l.labels.retain(|_| *k.next().expect("one flag per member"));
        }
        loaded.push(l);
    }
    let steps = loaded.iter().find(|l| l.name == "sim34").map_or(300, |l| l.members[0].steps);
    let Some(results) = run_all(&loaded, backend, interrupt)? else { return Ok(None) };
    let values = claims(steps)
        .iter()
        .map(|c| {
            let v = c.stat.value(&loaded, &results);
            match &c.minus {
                // A difference of two means: no spread is given.
                Some(m) => Value { mean: v.mean - m.value(&loaded, &results).mean, std: f64::NAN, ..v },
                None => v,
            }
        })
        .collect();
    Ok(Some(SetResult { values, loaded, results }))
}

fn fmt_band(b: (f64, f64)) -> String {
    match b {
        (lo, hi) if lo == hi => format!("= {lo}"),
        (lo, hi) if hi.is_infinite() => format!(">= {lo}"),
        (lo, hi) => format!("{lo} - {hi}"),
    }
}

fn fmt_value(v: &Value, band: (f64, f64)) -> String {
    let ok = v.mean >= band.0 - 1e-9 && v.mean <= band.1 + 1e-9;
    let digits = if v.mean.abs() >= 10.0 { 1 } else { 3 };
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
}

/// Runs every claim for the defaults and the overlay, writes the figures and the report.
/// Returns false if interrupted (nothing written).
pub fn reproduce(o: &ReproduceOptions) -> Result<bool> {
    let t0 = std::time::Instant::now();
    // Refused before the (long) runs: nothing of the user's is overwritten without --force.
    let out = crate::outdir::normalize(&o.out)?;
    let nonempty = std::fs::read_dir(&out).is_ok_and(|mut e| e.next().is_some());
    if nonempty && !o.force {
        return Err(Error::OutputNotEmpty(out));
    }
    if o.report.exists() && !o.force {
        return Err(Error::BadOption {
            option: "--report",
            message: format!("{} exists; pass --force to replace it or choose another file", o.report.display()),
        });
    }
    let seeds: Vec<u64> = (1..=o.seeds.max(1)).collect();
    let mut sets = vec![("defaults", Vec::new())];
    if let Some(p) = &o.overlay {
        sets.push(("fitted", vec![p.clone()]));
    }
    let mut results = Vec::new();
    for (name, overlays) in &sets {
        let Some(r) = run_set(&o.scenarios, overlays, &seeds, o.backend, o.interrupt.as_ref())? else {
            return Ok(false);
        };
        write_figures(&r, &o.out.join(name))?;
        results.push(r);
    }
    let report = render(o, &sets, &results, &seeds, t0.elapsed().as_secs_f64())?;
    if let Some(parent) = o.report.parent().filter(|p| !p.as_os_str().is_empty()) {
        std::fs::create_dir_all(parent).map_err(|e| Error::io(parent, "creating", e))?;
    }
    crate::output::write_atomic(&o.report, report.as_bytes())?;
    Ok(true)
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

fn render(
    o: &ReproduceOptions,
    sets: &[(&str, Vec<PathBuf>)],
    results: &[SetResult],
    seeds: &[u64],
    secs: f64,
) -> Result<String> {
    let steps = results[0].loaded.iter().find(|l| l.name == "sim34").map_or(300, |l| l.members[0].steps);
    let cl = claims(steps);
    let mut s = String::new();
    let _ = writeln!(s, "# Reproduction of Ma et al. (2025)\n");
    let _ = writeln!(
        s,
        "Generated by `skinswarm reproduce` (skinswarm {}, commit {}) in {secs:.1} s: every claim run for the \
         default parameters{} over seeds {}..={} (CPU-backend ensembles unless `--backend` says otherwise). \
         Values are the mean +- the population standard deviation over the seeds (for the sweep claims, over \
         the seeds of that sweep point; a difference of two means has no spread); the overlay applies after each \
         experiment's own overrides (as in the fit); a row is met (`yes`) when the mean lies in the band. A non-converged \
         run counts with CT = its step count. Rows marked *fit* are the fit's targets; all others are held out.\n",
        env!("CARGO_PKG_VERSION"),
        env!("SKINSWARM_GIT_COMMIT"),
        o.overlay.as_ref().map_or(String::new(), |p| format!(" and for the overlay `{}`", p.display())),
        seeds[0],
        seeds[seeds.len() - 1]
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
    let mut head = String::from("| figure | paper | reading | band | fit? |");
    let mut rule = String::from("|---|---|---|---|---|");
    for (name, _) in sets {
        head.push_str(&format!(" {name} | in band |"));
        rule.push_str("---|---|");
    }
    let _ = writeln!(s, "{head}\n{rule}");
    for (i, c) in cl.iter().enumerate() {
        let mut row = format!(
            "| {} | {} | {} | {} | {} |",
            c.figure,
            c.paper,
            c.reading,
            fmt_band(c.band),
            if c.fitted { "fit" } else { "held out" }
        );
        for r in results {
            row.push_str(&format!(" {} |", fmt_value(&r.values[i], c.band)));
        }
        let _ = writeln!(s, "{row}");
    }
    for (k, r) in results.iter().enumerate() {
        let met =
            cl.iter().zip(&r.values).filter(|(c, v)| v.mean >= c.band.0 - 1e-9 && v.mean <= c.band.1 + 1e-9).count();
        let _ = writeln!(s, "\n{}: {met} of {} claims met.", sets[k].0, cl.len());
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
