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
            // A GPU step and its metric sums wait on the device once in the
            // steady state (issue 23): the metric sums of step t come back in
            // one map with the threat analysis's readback of step t + 1.
            assert_eq!(trips, 1.0, "gpu: {trips} round trips per step");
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

/// `bench` on the CPU without the sweep, 2 timed steps, into `out`: (exit code, stderr).
fn bench_cpu(out: &std::path::Path, sizes: &str, memory_limit: Option<&str>) -> (Option<i32>, String) {
    let mut cmd = bin();
    cmd.args(["bench", "--backends", "cpu", "--steps", "2", "--sweep", "", "--sizes", sizes, "--out"]).arg(out);
    if let Some(l) = memory_limit {
        cmd.env("SKINSWARM_MEMORY_LIMIT", l);
    }
    let o = cmd.output().unwrap();
    (o.status.code(), String::from_utf8_lossy(&o.stderr).into_owned())
}

fn manifest(dir: &std::path::Path) -> serde_json::Value {
    serde_json::from_str(&std::fs::read_to_string(dir.join("bench.json")).unwrap()).unwrap()
}

#[test]
fn a_rounded_size_is_labelled_with_the_count_measured_and_said() {
    // scaling.toml holds 12 + 52 + 62 defense and 126 threat agents (252); scaled to 3,
    // each group's count rounds on its own: 12 x 3/252 = 0.14 -> 0, 0.62 -> 1, 0.74 -> 1
    // and 1.5 -> 2 threats, so 4 agents are measured.
    let tmp = tempfile::tempdir().unwrap();
    let (code, err) = bench_cpu(tmp.path(), "3", None);
    assert_eq!(code, Some(0), "{err}");
    assert!(err.contains("--sizes 3: the scenario scaled to 3 agents has 4"), "{err}");
    let (header, rows) = read_csv(&tmp.path().join("bench.csv"));
    let col = |name: &str| rows[0][header.iter().position(|h| h == name).unwrap()].clone();
    assert_eq!((col("n"), col("n_requested")), ("4".to_string(), "3".to_string()));
    assert_eq!(manifest(tmp.path())["done"], serde_json::json!(["cpu N=4"]));
}

#[test]
fn a_size_out_of_range_is_refused_naming_the_flag_and_range() {
    let tmp = tempfile::tempdir().unwrap();
    for (size, allowed) in [("1000000000000", "allowed 1 to 100000000"), ("0", "allowed 1 to"), ("2", "allowed 3 to")] {
        let (code, err) = bench_cpu(&tmp.path().join("b"), size, None);
        assert_eq!(code, Some(2), "{size}: {err}");
        assert!(err.contains("--sizes") && err.contains(&format!("{size} agents")) && err.contains(allowed), "{err}");
        assert!(!tmp.path().join("b").exists(), "nothing written for a refused size");
    }
}

#[test]
fn sizes_that_do_not_fit_memory_are_skipped_and_said_and_none_measured_fails() {
    // 100,000 agents need some 25 MB (256 B per agent on the CPU, `validate`'s estimate);
    // 300 need 77 kB: a 5 MB limit fits the one, not the other.
    let tmp = tempfile::tempdir().unwrap();
    let some = tmp.path().join("some");
    let (code, err) = bench_cpu(&some, "300,100000", Some("5000000"));
    assert_eq!(code, Some(0), "{err}");
    assert!(err.contains("bench partial: 1 measured, 1 skipped"), "{err}");
    let m = manifest(&some);
    assert_eq!(m["status"], "partial");
    assert_eq!(m["done"], serde_json::json!(["cpu N=300"]));
    let skipped = m["skipped"].as_array().unwrap();
    assert_eq!(skipped.len(), 1, "{skipped:?}");
    let why = skipped[0].as_str().unwrap();
    assert!(why.starts_with("cpu N=100000: ") && why.contains("at most") && why.contains("agents fit"), "{why}");
    assert_eq!(read_csv(&some.join("bench.csv")).1.len(), 1);
    // Nothing measured: exit 2, the manifest says failed, naming the skipped size.
    let none = tmp.path().join("none");
    let (code, err) = bench_cpu(&none, "100000", Some("5000000"));
    assert_eq!(code, Some(2), "{err}");
    assert!(err.contains("nothing was measured: cpu N=100000"), "{err}");
    let m = manifest(&none);
    assert_eq!(m["status"], "failed");
    assert!(m["error"].as_str().unwrap().contains("nothing was measured"), "{m}");
    assert_eq!(m["skipped"].as_array().unwrap().len(), 1);
}
