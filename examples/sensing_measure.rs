//! Prints figure 16's measurements (uncertain sensing, issue 22): the table of
//! means ± standard deviations over seeds 1-3 of the estimate's errors and the
//! defense's outcome against `sensing.noise_sigma`, fused and own, the first
//! detection steps (disc against falloff) and every run as CSV. docs/model.md,
//! "Uncertain sensing and fused reports", quotes it.
//!
//! `cargo run --release --example sensing_measure [scenario.toml]`

use std::path::PathBuf;

use skinswarm::figures::sensing::{csv, first_detection, measure, members, table};
use skinswarm::Scenario;

fn main() -> anyhow::Result<()> {
    let path = std::env::args().nth(1).map_or_else(|| PathBuf::from("scenarios/noisy_sensing.toml"), PathBuf::from);
    let sc = Scenario::load(&path, &[])?;
    let t0 = std::time::Instant::now();
    let runs = measure(&members(&sc), None)?.expect("not interrupted");
    println!("{}", table(&runs, sc.sensing.detection));
    println!("{}\n", first_detection(&runs, sc.sensing.detection));
    print!("{}", csv(&runs));
    eprintln!("{} runs in {:.1} s", runs.len(), t0.elapsed().as_secs_f64());
    Ok(())
}
