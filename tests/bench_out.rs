//! What `bench` writes besides its throughput: the host round trips per step
//! (a column of `bench.csv`) and the per-pass times (`passes.csv`), and the
//! GPU context's round-trip counter they come from.

use std::process::Command;

use skinswarm::bench::{HEADER, PASSES_HEADER};

mod common;

fn bin() -> Command {
    Command::new(env!("CARGO_BIN_EXE_skinswarm"))
}

/// The rows of a CSV file as (header, rows of fields).
fn read_csv(path: &std::path::Path) -> (Vec<String>, Vec<Vec<String>>) {
    let text = std::fs::read_to_string(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    let mut lines = text.lines();
    let header = lines.next().expect("a header").split(',').map(str::to_string).collect();
    // The adapter column is quoted and may hold commas: split around it.
    let rows = lines
        .map(|l| {
            let mut fields = Vec::new();
            let mut rest = l;
            while !rest.is_empty() {
                let (field, tail) = if let Some(q) = rest.strip_prefix('"') {
                    let end = q.find('"').expect("closing quote");
                    (&q[..end], q[end + 1..].strip_prefix(',').unwrap_or(""))
                } else {
                    rest.split_once(',').unwrap_or((rest, ""))
                };
                fields.push(field.to_string());
                rest = tail;
            }
            fields
        })
        .collect();
    (header, rows)
}

#[test]
fn bench_writes_round_trips_per_step_and_the_pass_times() {
    let gpu = common::context().is_some();
    let tmp = tempfile::tempdir().unwrap();
    let backends = if gpu { "cpu,gpu" } else { "cpu" };
    let o = bin()
        .args(["bench", "--backends", backends, "--sizes", "300", "--steps", "2", "--sweep", "", "--out"])
        .arg(tmp.path())
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let (header, rows) = read_csv(&tmp.path().join("bench.csv"));
    assert_eq!(header.join(","), HEADER);
    let col = |row: &[String], name: &str| row[header.iter().position(|h| h == name).unwrap()].clone();
    let (ph, passes) = read_csv(&tmp.path().join("passes.csv"));
    assert_eq!(ph.join(","), PASSES_HEADER);
    assert_eq!(rows.len(), if gpu { 2 } else { 1 });
    for row in &rows {
        let backend = col(row, "backend");
        let trips: f64 = col(row, "round_trips_per_step").parse().unwrap();
        if backend == "cpu" {
            assert_eq!(trips, 0.0, "the CPU backend waits on no device");
        } else {
            // A GPU step reads the threat-analysis inputs back at least once,
            // and the metric sums once (DESIGN.md: the fewest the model allows).
            assert!(trips >= 2.0, "gpu: {trips} round trips per step");
        }
        let mine: Vec<&Vec<String>> = passes.iter().filter(|p| p[0] == backend && p[1] == col(row, "n")).collect();
        if backend == "gpu" && mine.is_empty() {
            continue; // an adapter without timestamp queries times no pass
        }
        let names: Vec<&str> = mine.iter().map(|p| p[2].as_str()).collect();
        assert!(names.contains(&"propagate"), "{backend}: {names:?}");
        let mut unique = names.clone();
        unique.sort_unstable();
        unique.dedup();
        assert_eq!(unique.len(), names.len(), "one row per pass: {names:?}");
        if backend == "gpu" {
            continue; // device passes may overlap in time: no bound by the wall clock
        }
        // The CPU passes run inside the timed steps, one after another: their
        // times add up to at most the step's, up to the rounding of the
        // written values (half a unit of the last digit each: 3 decimals for
        // the step, 4 for each pass).
        let sum: f64 = mine.iter().map(|p| p[3].parse::<f64>().unwrap()).sum();
        let step: f64 = col(row, "ms_per_step").parse().unwrap();
        let rounding = 0.0005 + 0.00005 * mine.len() as f64;
        assert!(sum <= step + rounding, "{backend}: passes {sum} ms > step {step} ms");
    }
}

#[test]
fn round_trips_count_every_readback_and_wait() {
    let Some(ctx) = common::context() else { return };
    let data: Vec<u8> = (0..64u8).collect();
    let b = ctx.storage_init("test", &data, 1).unwrap();
    let t0 = ctx.round_trips();
    assert_eq!(ctx.read(&b, 0, 64).unwrap(), data);
    assert_eq!(ctx.round_trips(), t0 + 1, "a readback is one round trip");
    ctx.wait().unwrap();
    assert_eq!(ctx.round_trips(), t0 + 2, "a blocking poll is one round trip");
}
