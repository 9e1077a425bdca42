//! The `bench` command's loop: every backend at every size (a row of
//! `bench.csv` and `passes.csv` after each), then the sweep's throughput as one ensemble and
//! one run at a time. It stops between measurements once the interrupt is
//! set; `bench.csv` then holds the finished ones.

use std::path::Path;

use crate::error::{Error, Result};
use crate::interrupt::{CommandManifest, Interrupt, Signal};
use crate::run::BackendChoice;
use crate::scenario::Scenario;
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
}

impl Inputs {
    /// Checks the options (sizes and steps at least 1, backends `cpu` or
    /// `gpu`) and loads the scenario and the sweep: the built-in
    /// `scaling.toml` and `sweep_robustness.toml` when no path is given,
    /// no sweep for an empty path.
    pub fn resolve(
        sizes: &[usize],
        backends: &[String],
        steps: u32,
        scenario: Option<&Path>,
        sweep: Option<&str>,
    ) -> Result<Self> {
        if let Some(&z) = sizes.iter().find(|&&n| n == 0) {
            let message = format!("{z} agents: every size must be at least 1");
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
        let sweep = match sweep {
            Some("") => None,
            Some(p) => Some((Sweep::load(Path::new(p))?, p.to_string())),
            None => Some((
                crate::shipped::sweep("sweep_robustness.toml")?,
                crate::shipped::label("sweep_robustness.toml").display().to_string(),
            )),
        };
        Ok(Inputs { sizes: sizes.to_vec(), backends, steps, base, sweep })
    }
}

/// Runs every measurement into `out` (which must exist): `bench.csv` after
/// each, `bench.json` saying `running`, then how it ended. Returns the signal
/// that stopped it early, if one did, and the number of finished measurements.
pub fn bench_to_dir(out: &Path, inputs: &Inputs, stop: &Interrupt) -> Result<(Option<Signal>, usize)> {
    let mut manifest = CommandManifest::start("bench");
    manifest.files = crate::ledger::Ledger::planned(OUTPUTS);
    let manifest_path = out.join("bench.json");
    manifest.write(&manifest_path)?;
    let sweep = inputs.sweep.as_ref().map(|(s, l)| (s, l.as_str()));
    let i = inputs;
    let result = run_all(out, &i.sizes, &i.backends, i.steps, &i.base, sweep, stop, &mut manifest.done);
    let signal = stop.signal().filter(|_| matches!(result, Ok(false)));
    manifest.end(signal, result.as_ref().err());
    manifest.files = crate::ledger::Ledger::collect(out, OUTPUTS);
    manifest.write(&manifest_path)?;
    result.map(|_| (signal, manifest.done.len()))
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

/// The measurements of `bench`, each finished one named in `done`; returns
/// whether all were made (false: interrupted).
#[allow(clippy::too_many_arguments, reason = "the bench command's options, passed through once")]
pub fn run_all(
    out: &Path,
    sizes: &[usize],
    backends: &[BackendChoice],
    steps: u32,
    base: &Scenario,
    sweep: Option<(&Sweep, &str)>,
    stop: &Interrupt,
    done: &mut Vec<String>,
) -> Result<bool> {
    let mut rows = Vec::new();
    println!(
        "{:<4} {:<34} {:>9} {:>6} {:>10} {:>13} {:>10} {:>10} {:>5} {:>10}",
        "", "adapter", "N", "steps", "steps/s", "agent-steps/s", "host B/ag", "gpu B/ag", "reps", "trips/step"
    );
    let extra = sweep.map_or(0, |_| backends.len());
    let bar = crate::progress::Progress::new((backends.len() * sizes.len() + extra) as u64, "measurements", "bench");
    for &backend in backends {
        for &n in sizes {
            if stop.is_set() {
                return Ok(false);
            }
            bar.label(&format!("bench {} N = {n}", name_of(backend)));
            let r = match crate::bench::measure(base, n, backend, (steps / 3).max(2), steps) {
                Ok(r) => r,
                Err(e) => {
                    bar.println(&format!("{} at N = {n}: {e}", name_of(backend)));
                    bar.inc(1);
                    continue;
                }
            };
            bar.inc(1);
            bar.suspend(|| {
                println!(
                    "{:<4} {:<34} {:>9} {:>6} {:>10.2} {:>13.3e} {:>10.1} {:>10.1} {:>5} {:>10}",
                    r.backend,
                    r.adapter,
                    r.n,
                    r.steps,
                    r.steps_per_s,
                    r.agent_steps_per_s,
                    r.host_bytes_per_agent,
                    r.gpu_bytes_per_agent,
                    r.reps,
                    r.round_trips_per_step.map_or("-".to_string(), |t| format!("{t:.2}"))
                )
            });
            if !r.pass_ms.is_empty() {
                let parts: Vec<String> = r.pass_ms.iter().map(|(p, ms)| format!("{p} {ms:.2}")).collect();
                bar.suspend(|| println!("     ms/step by pass: {}", parts.join(", ")));
            }
            done.push(format!("{} N={}", r.backend, r.n));
            rows.push(r);
            crate::bench::write_csv(&rows, out)?;
        }
    }
    if let Some((sw, label)) = sweep {
        for &b in backends {
            bar.label(&format!("bench sweep {}", name_of(b)));
            if !sweep_throughput(sw, label, b, stop, done) {
                return Ok(false);
            }
            bar.inc(1);
        }
    }
    Ok(true)
}

/// The sweep as one ensemble on backend `b` (one set of buffers), then a few
/// of its runs one at a time, for the ratio; returns false when interrupted.
fn sweep_throughput(sw: &Sweep, label: &str, b: BackendChoice, stop: &Interrupt, done: &mut Vec<String>) -> bool {
    if stop.is_set() {
        return false;
    }
    let t0 = std::time::Instant::now();
    let e = match crate::sweep::run_points_until(&sw.base, &sw.points, b, Some(stop)) {
        Ok(e) if e.interrupted.is_none() => e,
        Ok(_) => return false,
        Err(e) => {
            eprintln!("sweep on {}: {e}", name_of(b));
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
    done.push(format!("sweep {used} ensemble"));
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
    done.push(format!("sweep {used} one at a time"));
    true
}
