//! The CPU and GPU backends agree in distribution over long chaotic runs.
//!
//! A single long run legitimately diverges between the backends in the last
//! digits (the GPU's fused multiply-adds and transcendental functions round
//! differently; `verify` bounds one step, not 300 of chaotic dynamics), so the
//! two are compared as samples: the final angular symmetry Psi_angular of
//! `barrier.toml` (300 steps: the barrier arc has broken the symmetry by then,
//! by an amount that differs from seed to seed; the final LQI is 1.0 at every
//! seed on both backends and would compare nothing) over 16 seeds, each
//! backend running the seeds as one ensemble, by a two-sample
//! Kolmogorov-Smirnov test.

mod common;
use common::{context, scenario_path};

use skinswarm::run::{simulate_members, BackendChoice, Engine};

/// Seeds of the sample on each backend.
const SEEDS: u64 = 16;

/// The two-sided Kolmogorov-Smirnov statistic of two samples: the largest
/// distance between their empirical distribution functions.
fn ks_statistic(a: &[f64], b: &[f64]) -> f64 {
    let (mut a, mut b) = (a.to_vec(), b.to_vec());
    a.sort_by(f64::total_cmp);
    b.sort_by(f64::total_cmp);
    let (mut i, mut j, mut d) = (0usize, 0usize, 0.0f64);
    while i < a.len() && j < b.len() {
        let x = a[i].min(b[j]);
        while i < a.len() && a[i] <= x {
            i += 1;
        }
        while j < b.len() && b[j] <= x {
            j += 1;
        }
        d = d.max((i as f64 / a.len() as f64 - j as f64 / b.len() as f64).abs());
    }
    d
}

#[test]
fn ks_statistic_of_known_samples() {
    // Equal samples: 0. Disjoint samples: 1. Interleaved halves: 1/n steps.
    assert_eq!(ks_statistic(&[1.0, 2.0, 3.0], &[1.0, 2.0, 3.0]), 0.0);
    assert_eq!(ks_statistic(&[1.0, 2.0], &[3.0, 4.0]), 1.0);
    assert!((ks_statistic(&[1.0, 3.0], &[2.0, 4.0]) - 0.5).abs() < 1e-12);
}

#[test]
fn cpu_and_gpu_agree_in_distribution_over_long_chaotic_runs() {
    if context().is_none() {
        return;
    }
    let base = skinswarm::Scenario::load(&scenario_path("barrier.toml"), &["output.snapshots=[]".into()]).unwrap();
    let members: Vec<skinswarm::Scenario> =
        (1..=SEEDS).map(|seed| skinswarm::Scenario { seed, ..base.clone() }).collect();
    let psi = |b: BackendChoice| -> Vec<f64> {
        let (mut engine, _) = Engine::ensemble(&members, b).unwrap();
        assert_eq!(engine.backend(), if b == BackendChoice::Cpu { "cpu" } else { "gpu" });
        let sums = simulate_members(&members, &mut engine, |_, _| true).unwrap();
        sums.iter().map(|s| s.last.psi_angular as f64).collect()
    };
    let (cpu, gpu) = (psi(BackendChoice::Cpu), psi(BackendChoice::Gpu));
    let mean = |v: &[f64]| v.iter().sum::<f64>() / v.len() as f64;
    let d = ks_statistic(&cpu, &gpu);
    eprintln!(
        "final psi_angular over {SEEDS} seeds: cpu mean {:.4}, gpu mean {:.4}, KS D = {d:.3}",
        mean(&cpu),
        mean(&gpu)
    );
    // The runs diverge: were they equal, the test would say nothing about distributions.
    assert!(cpu.iter().zip(&gpu).any(|(a, b)| a != b), "cpu {cpu:?} gpu {gpu:?}");
    // The critical value of the two-sample KS test at significance alpha is
    // c(alpha) sqrt((n + m) / (n m)), with c(0.001) = 1.949 (Smirnov's
    // asymptotic distribution, an approximation at n = m = 16): 0.689 here.
    // The runs are deterministic on each backend, so this is not a flaky
    // test: it fails only where the backends' final LQIs are farther apart in
    // distribution than two samples of one distribution are once in a
    // thousand draws. For normal samples, a shift of two standard deviations
    // has a population D of 2 Phi(1) - 1 = 0.68 and fails nearly always; one of
    // one standard deviation (D = 0.38) usually passes: this catches a backend
    // whose dynamics are biased, not last-digit noise; `verify` checks each pass.
    let n = SEEDS as f64;
    let critical = 1.949 * ((n + n) / (n * n)).sqrt();
    assert!(d < critical, "KS D = {d:.3} >= {critical:.3}: cpu {cpu:?} gpu {gpu:?}");
}
