//! The `bench` command's loop: every backend at every size (a row of
//! `bench.csv` and `passes.csv` after each), then the sweep's throughput as one ensemble and
//! one run at a time. It stops within a step once the interrupt is set;
//! `bench.csv` then holds the finished measurements (a size stopped after some
//! of its repetitions keeps those), `bench.json` says `interrupted`. A size that
//! cannot be measured (it does not fit memory, the backend cannot start) is
//! skipped with its reason in `bench.json`, which then says `partial`; nothing
//! measured at all is an error.

use std::path::Path;

use crate::error::{Error, Result};
use crate::interrupt::{CommandManifest, Interrupt, Signal};
use crate::run::BackendChoice;
use crate::scenario::{Scenario, MAX_SCALE_AGENTS};
use crate::sweep::Sweep;

/// What `bench` measures, checked and loaded.
pub struct Inputs {
    /// Agent counts.
    pub sizes: Vec<usize>,
    /// Backends, in order.
    pub backends: Vec<BackendChoice>,
    /// Timed steps per measurement.
    pub steps: u32,
    /// The scenario scaled to each size.
    pub base: Scenario,
    /// The sweep whose throughput is measured, with the name to print.
    pub sweep: Option<(Sweep, String)>,
    /// Skins of the CPU's neighbour lists to measure each size at (`grid.skin`;
    /// empty: the scenario's own).
    pub skins: Vec<f32>,
}

impl Inputs {
    /// Checks the options (sizes from the least that leaves a defense agent to
    /// [`MAX_SCALE_AGENTS`], steps at least 1, backends `cpu` or `gpu`) and loads
    /// the scenario and the sweep: the built-in
    /// `scaling.toml` and `sweep_robustness.toml` when no path is given,
    /// no sweep for an empty path.
    pub fn resolve(
        sizes: &[usize],
        backends: &[String],
        steps: u32,
        scenario: Option<&Path>,
        sweep: Option<&str>,
    ) -> Result<Self> {
        let max = MAX_SCALE_AGENTS as usize;
        if let Some(&z) = sizes.iter().find(|&&n| n == 0 || n > max) {
            let message = format!("{z} agents is out of range: allowed 1 to {max} (as `scale.agents`)");
            return Err(Error::BadOption { option: "--sizes", message });
        }
        if steps == 0 {
            let message = "0 timed steps measure nothing: allowed 1 or more".into();
            return Err(Error::BadOption { option: "--steps", message });
        }
        let backends = backends
            .iter()
            .map(|name| match name.as_str() {
                "cpu" => Ok(BackendChoice::Cpu),
                "gpu" => Ok(BackendChoice::Gpu),
                other => {
                    Err(Error::BadOption { option: "--backends", message: format!("`{other}`: expected cpu or gpu") })
                }
            })
            .collect::<Result<_>>()?;
        let base = match scenario {
            Some(p) => Scenario::load(p, &[])?,
            None => crate::shipped::scenario("scaling.toml", &[])?,
        };
        let min = crate::scenario::input::min_scale_agents(&base).unwrap_or(1) as usize;
        if let Some(&z) = sizes.iter().find(|&&n| n < min) {
            let message = format!(
                "{z} agents leaves no defense agent once {} is scaled to it (each group's count rounds): allowed \
                 {min} to {max}",
                scenario.map_or("scaling.toml".into(), |p| p.display().to_string())
            );
            return Err(Error::BadOption { option: "--sizes", message });
        }
        let sweep = match sweep {
            Some("") => None,
            Some(p) => Some((Sweep::load(Path::new(p))?, p.to_string())),
            None => Some((
                crate::sweep::shipped::sweep("sweep_robustness.toml")?,
                crate::shipped::label("sweep_robustness.toml").display().to_string(),
            )),
        };
        Ok(Inputs { sizes: sizes.to_vec(), backends, steps, base, sweep, skins: Vec::new() })
    }

    /// The CPU measured at each of `skins` (the neighbour lists' `grid.skin`:
    /// 0, or in (0, 1e6)) instead of the scenario's own.
    pub fn with_skins(mut self, skins: &[f32]) -> Result<Self> {
        if let Some(&s) = skins.iter().find(|&&s| !(s == 0.0 || (s > 0.0 && s < 1e6))) {
            let message = format!("skin {s} is out of range: allowed 0 (no lists) or a length in (0, 1e6)");
            return Err(Error::BadOption { option: "--skins", message });
        }
        self.skins = skins.to_vec();
        Ok(self)
    }
}

/// Runs every measurement into `out` (which must exist): `bench.csv` after
/// each, `bench.json` saying `running`, then how it ended (`completed`,
/// `partial` with what was skipped and why, `interrupted`, or `failed`, which
/// nothing measured is). Returns the signal that stopped it early, if one did,
/// and the manifest.
pub fn bench_to_dir(out: &Path, inputs: &Inputs, stop: &Interrupt) -> Result<(Option<Signal>, CommandManifest)> {
    let mut manifest = CommandManifest::start("bench");
    manifest.files = crate::ledger::Ledger::planned(OUTPUTS);
    let manifest_path = out.join("bench.json");
    manifest.write(&manifest_path)?;
    let sweep = inputs.sweep.as_ref().map(|(s, l)| (s, l.as_str()));
    let result = run_all(out, inputs, sweep, stop, &mut manifest).and_then(|finished| {
        if finished && manifest.done.is_empty() && !manifest.skipped.is_empty() {
            let message = format!(
                "nothing was measured: {} (bench.json lists every skipped size)",
                manifest.skipped.first().map_or("", String::as_str)
            );
            return Err(Error::BadOption { option: "--sizes", message });
        }
        Ok(finished)
    });
    let signal = stop.signal().filter(|_| matches!(result, Ok(false)));
    manifest.end(signal, result.as_ref().err());
    manifest.files = crate::ledger::Ledger::collect(out, OUTPUTS);
    manifest.write(&manifest_path)?;
    result.map(|_| (signal, manifest))
}

/// The files `bench` writes besides `bench.json`.
pub const OUTPUTS: [&str; 2] = ["bench.csv", "passes.csv"];

/// A backend as named on the command line.
fn name_of(b: BackendChoice) -> &'static str {
    match b {
        BackendChoice::Cpu => "cpu",
        BackendChoice::Gpu => "gpu",
        BackendChoice::Auto => "auto",
    }
}

/// Prints a measurement's line (and its per-pass times) above the bar.
fn print_row(bar: &crate::progress::Progress, r: &crate::bench::BenchRow) {
    bar.suspend(|| {
        println!(
            "{:<4} {:<34} {:>9} {:>6} {:>10.2} {:>13.3e} {:>10.1} {:>10.1} {:>5} {:>10} {:>3}",
            r.backend,
            r.adapter,
            r.n,
            r.steps,
            r.steps_per_s,
            r.agent_steps_per_s,
            r.host_bytes_per_agent,
            r.gpu_bytes_per_agent,
            r.reps,
            r.round_trips_per_step.map_or("-".to_string(), |t| format!("{t:.2}")),
            format!("{}d", r.dim)
        )
    });
    if !r.pass_ms.is_empty() {
        let parts: Vec<String> = r.pass_ms.iter().map(|(p, ms)| format!("{p} {ms:.2}")).collect();
        bar.suspend(|| println!("     ms/step by pass: {}", parts.join(", ")));
    }
    if let Some(l) = r.lists {
        bar.suspend(|| {
            println!(
                "     neighbour lists: skin {}, rebuilds per 100 steps {:.1} (defense) {:.1} (threat), {:.1} entries and {:.1} B per agent",
                l.skin, l.rebuilds_per_100[0], l.rebuilds_per_100[1], l.entries_per_agent, l.bytes_per_agent
            )
        });
    }
}

/// Says, once per size, where the scaled scenario has another count than asked for.
fn rounding_notes(inputs: &Inputs) {
    let mut said = Vec::new();
    for &n in &inputs.sizes {
        let real = crate::bench::scaled_count(&inputs.base, n);
        if real != n && !said.contains(&n) {
            eprintln!(
                "note: --sizes {n}: the scenario scaled to {n} agents has {real} (each group's count rounds); \
                 that size is measured and labelled {real} (bench.csv's n; n_requested is {n})"
            );
            said.push(n);
        }
    }
}

/// The measurements of `bench`, each finished one named in `m.done` and each
/// skipped one, with its reason, in `m.skipped`; returns whether all were made
/// (false: interrupted).
pub fn run_all(
    out: &Path,
    inputs: &Inputs,
    sweep: Option<(&Sweep, &str)>,
    stop: &Interrupt,
    m: &mut CommandManifest,
) -> Result<bool> {
    let (sizes, backends, steps, base) = (&inputs.sizes, &inputs.backends, inputs.steps, &inputs.base);
    rounding_notes(inputs);
    let mut rows = Vec::new();
    println!(
        "{:<4} {:<34} {:>9} {:>6} {:>10} {:>13} {:>10} {:>10} {:>5} {:>10} {:>3}",
        "", "adapter", "N", "steps", "steps/s", "agent-steps/s", "host B/ag", "gpu B/ag", "reps", "trips/step", "dim"
    );
    let extra = sweep.map_or(0, |_| backends.len());
    let runs = backends.len() + inputs.skins.len().saturating_sub(1) * backends.contains(&BackendChoice::Cpu) as usize;
    let bar = crate::progress::Progress::new((runs * sizes.len() + extra) as u64, "measurements", "bench");
    // The CPU at each skin asked for (the GPU has no lists: once).
    let skinned: Vec<(BackendChoice, Scenario)> = backends
        .iter()
        .flat_map(|&b| {
            let skins = if b == BackendChoice::Cpu { inputs.skins.clone() } else { Vec::new() };
            let scs: Vec<Scenario> = if skins.is_empty() {
                vec![base.clone()]
            } else {
                skins
                    .iter()
                    .map(|&s| Scenario { grid: crate::params::GridParams { skin: s, ..base.grid }, ..base.clone() })
                    .collect()
            };
            scs.into_iter().map(move |sc| (b, sc))
        })
        .collect();
    for (backend, base) in &skinned {
        let (backend, base) = (*backend, base);
        for &n in sizes {
            if stop.is_set() {
                return Ok(false);
            }
            let real = crate::bench::scaled_count(base, n);
            bar.label(&format!("bench {} N = {real}", name_of(backend)));
            let r = match crate::bench::measure(base, n, backend, (steps / 3).max(2), steps, Some(stop)) {
                Ok(Some(r)) => r,
                Ok(None) => return Ok(false),
                Err(e) => {
                    bar.println(&format!("{} at N = {real}: skipped: {e}", name_of(backend)));
                    m.skipped.push(format!("{} N={real}: {e}", name_of(backend)));
                    bar.inc(1);
                    continue;
                }
            };
            bar.inc(1);
            print_row(&bar, &r);
            m.done.push(format!("{} N={}", r.backend, r.n));
            rows.push(r);
            crate::bench::write_csv(&rows, out)?;
            // Stopped during this size's later repetitions: the finished ones are its row.
            if stop.is_set() {
                return Ok(false);
            }
        }
    }
    if let Some((sw, label)) = sweep {
        for &b in backends {
            bar.label(&format!("bench sweep {}", name_of(b)));
            if !sweep_throughput(sw, label, b, stop, m) {
                return Ok(false);
            }
            bar.inc(1);
        }
    }
    Ok(!stop.is_set())
}

/// The sweep as one ensemble on backend `b` (one set of buffers), then a few
/// of its runs one at a time, for the ratio; returns false when interrupted.
fn sweep_throughput(sw: &Sweep, label: &str, b: BackendChoice, stop: &Interrupt, m: &mut CommandManifest) -> bool {
    if stop.is_set() {
        return false;
    }
    let t0 = std::time::Instant::now();
    let e = match crate::sweep::run_points_until(&sw.base, &sw.points, b, Some(stop)) {
        Ok(e) if e.interrupted.is_none() => e,
        Ok(_) => return false,
        Err(e) => {
            eprintln!("sweep on {}: skipped: {e}", name_of(b));
            m.skipped.push(format!("sweep {}: {e}", name_of(b)));
            return true;
        }
    };
    let (r, used) = (e.rows, e.backend);
    let secs = t0.elapsed().as_secs_f64();
    let agents: usize = sw.base.n_defense() + sw.base.n_threat();
    println!(
        "sweep {label} ({used} ensemble of {} members, {} agents): {secs:.2} s = {:.1} simulations/s, \
         {:.3e} agent-steps/s",
        r.len(),
        r.len() * agents,
        r.len() as f64 / secs,
        (r.len() * agents) as f64 * sw.base.steps as f64 / secs
    );
    m.done.push(format!("sweep {used} ensemble"));
    let few = &sw.points[..sw.points.len().min(5)];
    let t0 = std::time::Instant::now();
    let mut ran = 0;
    for p in few {
        if stop.is_set() {
            return false;
        }
        if crate::sweep::run_points_on(&sw.base, std::slice::from_ref(p), b).is_ok() {
            ran += 1;
        }
    }
    let one_by_one = ran as f64 / t0.elapsed().as_secs_f64();
    println!(
        "     one simulation at a time on {used}: {one_by_one:.1} simulations/s ({ran} runs); \
         ensemble / separate = {:.1}x",
        r.len() as f64 / secs / one_by_one
    );
    m.done.push(format!("sweep {used} one at a time"));
    true
}
