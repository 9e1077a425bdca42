//! `skinswarm verify`: both backends from the same state, every pass's outputs compared.

use std::path::PathBuf;
use std::process::ExitCode;

use clap::Args;

use skinswarm::interrupt::Interrupt;
use skinswarm::Error;

use super::common::{exit_for, load, sets, warn_stability};

/// The arguments of `verify`.
#[derive(Args)]
pub struct VerifyArgs {
    /// Scenario file (TOML), or a shipped scenario by name (`barrier`): a file path wins.
    scenario: PathBuf,
    /// Steps to compare (each from the CPU's state at that step).
    #[arg(long, default_value_t = 3)]
    steps: u32,
    /// Override any scenario key, as for `run`.
    #[arg(long = "set", value_name = "KEY=VALUE")]
    set: Vec<String>,
}

/// Runs `verify`: exit 0 when every buffer agrees, 1 when some do not.
pub fn exec(a: VerifyArgs) -> anyhow::Result<ExitCode> {
    let VerifyArgs { scenario, steps, set } = a;
    if steps == 0 {
        return Err(Error::BadOption {
            option: "--steps",
            message: "0 steps compares nothing: allowed 1 or more".into(),
        }
        .into());
    }
    let (sc, _) = load(&scenario, &sets(&set))?;
    warn_stability(&sc);
    let stop = Interrupt::install()?;
    let t0 = std::time::Instant::now();
    let one = std::slice::from_ref(&sc);
    skinswarm::preflight::check_cpu("verify (the cpu side)", one)?;
    let ctx = skinswarm::gpu::GpuContext::new()?;
    let desc = format!("verify (the gpu side, {})", ctx.summary.name);
    skinswarm::preflight::check_gpu(&desc, one, &ctx.summary.device_type)?;
    let (reports, compared) = match sc.dim {
        3 => passes::<glam::Vec3A>(&sc, steps, ctx, &stop, t0)?,
        _ => passes::<glam::Vec2>(&sc, steps, ctx, &stop, t0)?,
    };
    skinswarm::verify::print_reports(&reports);
    if let Some(sig) = stop.signal().filter(|_| compared < steps) {
        eprintln!("interrupted by {sig}: {compared} of {steps} steps compared (the table covers those)");
        return Ok(exit_for(sig));
    }
    let bad = reports.iter().filter(|r| !r.ok).count();
    if bad > 0 {
        eprintln!(
            "{bad} buffers beyond tolerance (integers exact; floats within {:e} of the buffer's scale)",
            skinswarm::verify::REL_TOL
        );
        return Ok(ExitCode::from(1));
    }
    eprintln!("all passes agree within tolerance");
    Ok(ExitCode::SUCCESS)
}

/// The per-pass reports of `steps` steps of `sc` in the space of `V` (its `dim`), and the steps compared.
fn passes<V: skinswarm::metrics::MetricSpace>(
    sc: &skinswarm::Scenario,
    steps: u32,
    ctx: skinswarm::gpu::GpuContext,
    stop: &Interrupt,
    t0: std::time::Instant,
) -> skinswarm::Result<(Vec<skinswarm::verify::PassReport>, u32)> {
    let mut gpu = skinswarm::gpu::GpuSim::<V>::from_state(
        sc,
        skinswarm::state::initial_agents_in(sc),
        skinswarm::state::Leaders::initial_in(sc),
        ctx,
    )?;
    eprintln!(
        "verify {} ({}-D): {} steps, cpu vs gpu ({}), adapter + pipelines {:.0} ms",
        sc.name,
        V::DIM,
        steps,
        gpu.adapter_name(),
        t0.elapsed().as_secs_f64() * 1e3
    );
    skinswarm::verify::verify_passes_until(sc, steps, &mut gpu, Some(stop))
}
