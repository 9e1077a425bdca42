//! `skinswarm verify`: both backends from the same state, compared pass by
//! pass and buffer by buffer, and over a free-running trajectory.
//!
//! Tolerances (stated here, used by the command and the tests):
//! - integer and flag buffers (grid, alerts, barrier units, targets, counts): exact;
//! - float buffers of one pass from identical inputs: `|a - b| <= REL_TOL * scale`,
//!   where `scale` is the largest magnitude in the buffer, and for the force
//!   buffer (which accumulates alpha, skin, barrier, Olfati-Saber, contact in
//!   turn) the largest magnitude it has held so far in the step: near
//!   equilibrium the terms cancel, and the rounding is that of the terms; for
//!   the velocity after integration, likewise the scale of the velocity
//!   increments `force * dt / m` (`dt_over_m`). A pass sums up to a few
//!   hundred neighbour terms in f32 in the same order on both backends; only the
//!   rounding of `exp`, `sqrt`, `cos` and the contraction of multiply-adds may
//!   differ (a few ulp per term, ~1e-7 relative each), so 1e-5 of the buffer's
//!   scale leaves a margin of ~10x over an error of a few ulp times ~100 terms.
//! - the threat-analysis scalars: the same relative 1e-5 (they are tree sums of
//!   the same inputs, identical in IEEE arithmetic; the margin covers `sqrt`).

use crate::cpu::CpuSim;
use crate::error::Result;
use crate::gpu::GpuSim;
use crate::metrics::MetricSpace;
use crate::scenario::Scenario;
use crate::trace::{diff, Diff, Trace, TraceData};

/// Relative tolerance of one pass's float outputs, against the buffer's scale.
pub const REL_TOL: f64 = 1e-5;

/// The comparison of one buffer of one pass, over the steps compared.
#[derive(Clone, Debug, PartialEq)]
pub struct PassReport {
    /// Pass.
    pub pass: &'static str,
    /// Buffer.
    pub buffer: &'static str,
    /// Whether the buffer holds integers (compared exactly).
    pub integer: bool,
    /// Largest differences over the steps.
    pub diff: Diff,
    /// Largest magnitude in the buffer (the scale of the relative tolerance).
    pub scale: f64,
    /// Whether it is within tolerance.
    pub ok: bool,
}

fn scale_of(d: &TraceData) -> f64 {
    match d {
        TraceData::U32(_) => 1.0,
        TraceData::Vec2(v) => v.iter().map(|p| p.abs().max_element() as f64).fold(0.0, f64::max),
        TraceData::Vec3(v) => v.iter().map(|p| p.abs().max_element() as f64).fold(0.0, f64::max),
        TraceData::Scalars(v) => v.iter().map(|(_, x)| x.abs()).fold(0.0, f64::max),
    }
}

/// Compares two traces of one step into `reports` (merging with earlier steps).
pub fn compare(cpu: &Trace, gpu: &Trace, dt_over_m: f64, reports: &mut Vec<PassReport>) {
    assert_eq!(cpu.len(), gpu.len(), "the two backends trace the same passes");
    let mut force_scale = 0.0f64;
    for (c, g) in cpu.iter().zip(gpu) {
        assert_eq!((c.pass, c.buffer), (g.pass, g.buffer), "trace order differs");
        let integer = matches!(c.data, TraceData::U32(_));
        let mut scale = scale_of(&c.data).max(scale_of(&g.data));
        if c.buffer == "force" {
            force_scale = force_scale.max(scale);
            scale = force_scale;
        }
        if c.buffer == "vel" {
            scale = scale.max(force_scale * dt_over_m);
        }
        let d = diff(&c.data, &g.data, scale.max(f64::MIN_POSITIVE)).unwrap_or(Diff {
            len: 0,
            mismatches: usize::MAX,
            max_abs: f64::INFINITY,
            max_rel: f64::INFINITY,
        });
        let ok = if integer { d.mismatches == 0 } else { d.max_abs <= REL_TOL * scale };
        match reports.iter_mut().find(|r| r.pass == c.pass && r.buffer == c.buffer) {
            Some(r) => {
                r.diff.len = r.diff.len.max(d.len);
                r.diff.mismatches = r.diff.mismatches.saturating_add(d.mismatches);
                r.diff.max_abs = r.diff.max_abs.max(d.max_abs);
                r.diff.max_rel = r.diff.max_rel.max(d.max_rel);
                r.scale = r.scale.max(scale);
                r.ok &= ok;
            }
            None => reports.push(PassReport { pass: c.pass, buffer: c.buffer, integer, diff: d, scale, ok }),
        }
    }
}

/// Runs `steps` steps on the CPU; before each, the GPU is set to the CPU's
/// state and both trace the step. Returns the per-pass reports and the GPU
/// simulation (for further use).
pub fn verify_passes<V: MetricSpace>(sc: &Scenario, steps: u32, gpu: &mut GpuSim<V>) -> Result<Vec<PassReport>> {
    Ok(verify_passes_until(sc, steps, gpu, None)?.0)
}

/// [`verify_passes`], stopping between steps once `interrupt` is set; also
/// returns the number of steps compared.
pub fn verify_passes_until<V: MetricSpace>(
    sc: &Scenario,
    steps: u32,
    gpu: &mut GpuSim<V>,
    interrupt: Option<&crate::interrupt::Interrupt>,
) -> Result<(Vec<PassReport>, u32)> {
    let mut cpu = CpuSim::<V>::new_in(sc);
    let mut reports = Vec::new();
    let m_min = sc
        .defense
        .mass
        .iter()
        .copied()
        .fold(sc.threat_groups().iter().map(|t| t.mass).fold(f32::INFINITY, f32::min), f32::min);
    let dt_over_m = (sc.dt / m_min) as f64;
    let mut compared = 0;
    for _ in 0..steps {
        if crate::interrupt::requested(interrupt).is_some() {
            break;
        }
        // The finite-state guard (on the CPU's state, which both backends start from).
        guard(&mut cpu)?;
        gpu.set_state(&cpu.agents, cpu.leaders(), cpu.step_index)?;
        let mut tc = Trace::new();
        let mut tg = Trace::new();
        cpu.step_traced(Some(&mut tc));
        gpu.step_traced(Some(&mut tg))?;
        compare(&tc, &tg, dt_over_m, &mut reports);
        compared += 1;
    }
    guard(&mut cpu)?;
    Ok((reports, compared))
}

/// Fails with [`crate::Error::NonFinite`] when the CPU's state is not finite.
fn guard<V: MetricSpace>(cpu: &mut CpuSim<V>) -> Result<()> {
    let count = cpu.metric_sums()[0].non_finite;
    if count == 0 {
        return Ok(());
    }
    let m = &cpu.members[0];
    Err(crate::guard::non_finite_error(cpu.step_index, None, count, &m.sc, m.range, &cpu.agents))
}

/// Prints the reports as a table.
pub fn print_reports(reports: &[PassReport]) {
    println!(
        "{:<24} {:<14} {:>9} {:>10} {:>12} {:>12} {:>12}  result",
        "pass", "buffer", "elements", "mismatch", "max |diff|", "max rel", "scale"
    );
    for r in reports {
        let (abs, rel) = if r.integer {
            ("-".to_string(), "-".to_string())
        } else {
            (format!("{:.3e}", r.diff.max_abs), format!("{:.3e}", r.diff.max_rel))
        };
        println!(
            "{:<24} {:<14} {:>9} {:>10} {:>12} {:>12} {:>12.4e}  {}",
            r.pass,
            r.buffer,
            r.diff.len,
            if r.integer { r.diff.mismatches.to_string() } else { "-".into() },
            abs,
            rel,
            r.scale,
            if r.ok { "ok" } else { "BEYOND TOLERANCE" }
        );
    }
}
