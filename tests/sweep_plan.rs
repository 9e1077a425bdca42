//! General sweeps (issue 20): a `[grid]` over two keys (one indexed) and
//! seeds, a `[points]` file and a `[sample]` design run, and each row of
//! `sweep.csv` equals the same run made alone with `run --set` (every metric,
//! bit for bit: the CPU backend is deterministic and an ensemble member steps
//! exactly as a run alone). Shards merged equal the unsharded sweep byte for
//! byte; the library's chunks give the same `sweep.csv`; bad keys, values and
//! duplicates are refused before any run, naming the file, the line and the
//! key; a grid over `steps` runs one ensemble per step count. Every run is 20
//! or 30 steps of barrier.toml: the file takes about two to three seconds.

use std::path::{Path, PathBuf};

mod common;
use common::{bin, scenario_path, stderr};

use skinswarm::run::BackendChoice;
use skinswarm::sweep::SweepPlan;

/// Writes `name` with `text` in `dir`; returns its path.
fn write(dir: &Path, name: &str, text: &str) -> PathBuf {
    std::fs::create_dir_all(dir).unwrap();
    let p = dir.join(name);
    std::fs::write(&p, text).unwrap();
    p
}

/// Runs `skinswarm ARGS`; returns (exit code, stderr).
fn cli(args: &[&str]) -> (Option<i32>, String) {
    let o = bin().args(args).output().unwrap();
    (o.status.code(), stderr(&o))
}

fn sweep(file: &Path, out: &Path, extra: &[&str]) {
    let mut args = vec!["sweep", file.to_str().unwrap(), "--out", out.to_str().unwrap()];
    args.extend(extra);
    let (code, err) = cli(&args);
    assert_eq!(code, Some(0), "{err}");
    assert!(!err.contains('\r'), "a progress bar in a pipe: {err}");
}

/// `sweep.csv` as (header, rows of cells).
fn read_csv(path: &Path) -> (Vec<String>, Vec<Vec<String>>) {
    let text = std::fs::read_to_string(path).unwrap();
    let mut lines = text.lines();
    let head = lines.next().unwrap().split(',').map(str::to_string).collect();
    (head, lines.map(|l| l.split(',').map(str::to_string).collect()).collect())
}

/// The value of a metric column in `summary.json` (`final`, then the top level).
fn summary_value(s: &serde_json::Value, column: &str) -> serde_json::Value {
    if let Some(c) = column.strip_prefix("mean_radius_class_") {
        return s["mean_radius_by_class"][c.parse::<usize>().unwrap()].clone();
    }
    match column {
        "ct" | "max_rho_perception" | "alert_latency" => s[column].clone(),
        _ => s["final"][column].clone(),
    }
}

/// Asserts that every row equals the run of `scenario` made alone with
/// `--set KEY=VALUE` for its keys (the columns before `seed`) and `--set seed=S`.
fn rows_equal_runs_alone(csv: &Path, scenario: &Path, overrides: &[&str], tmp: &Path) {
    let (head, rows) = read_csv(csv);
    let k = head.iter().position(|h| h == "seed").unwrap();
    for h in ["dsr", "caip", "lqi", "lqi_strict", "psi_radial", "psi_angular", "drur", "tdt", "ct"] {
        assert!(head.iter().any(|c| c == h), "no column {h} in {head:?}");
    }
    for (n, row) in rows.iter().enumerate() {
        let out = tmp.join(format!("alone-{n}"));
        let mut args =
            vec!["run".to_string(), scenario.display().to_string(), "--out".into(), out.display().to_string()];
        for o in overrides {
            args.extend(["--set".into(), o.to_string()]);
        }
        for j in 0..k {
            args.extend(["--set".into(), format!("{}={}", head[j], row[j])]);
        }
        args.extend(["--set".into(), format!("seed={}", row[k])]);
        let refs: Vec<&str> = args.iter().map(String::as_str).collect();
        let (code, err) = cli(&refs);
        assert_eq!(code, Some(0), "{args:?}: {err}");
        let s: serde_json::Value =
            serde_json::from_str(&std::fs::read_to_string(out.join("summary.json")).unwrap()).unwrap();
        for (c, cell) in head.iter().zip(row).skip(k + 1) {
            let alone = summary_value(&s, c);
            let same = match (cell.as_str(), &alone) {
                ("never", serde_json::Value::Null) => true,
                // Both are the f32 in its shortest round-trip form: equal values parse to equal bits.
                (v, a) => a.as_f64().is_some_and(|a| v.parse::<f32>().unwrap().to_bits() == (a as f32).to_bits()),
            };
            assert!(same, "row {n} ({row:?}): {c} = {cell} in the sweep, {alone} alone");
        }
    }
}

/// The base scenario: barrier.toml next to the sweep files.
fn base(dir: &Path) -> PathBuf {
    write(dir, "barrier.toml", &std::fs::read_to_string(scenario_path("barrier.toml")).unwrap())
}

const OVERRIDES: [&str; 2] = ["output.snapshots=[]", "steps=30"];

#[test]
fn grid_rows_equal_runs_alone_and_shards_merge_byte_for_byte() {
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path().join("s");
    let scenario = base(&dir);
    let file = write(
        &dir,
        "grid.toml",
        "scenario = \"barrier.toml\"\noverrides = [\"steps=30\"]\nseeds = [1, 2]\n[grid]\n\"defense.v_max\" = [3.0, 6.0]\n\"defense.c1a[2][2]\" = [0.5, 1.0]\n",
    );
    let whole = tmp.path().join("whole");
    sweep(&file, &whole, &[]);
    let (head, rows) = read_csv(&whole.join("sweep.csv"));
    assert_eq!(&head[..3], ["defense.v_max", "defense.c1a[2][2]", "seed"]);
    // The first key outermost, the seed innermost.
    let points: Vec<(&str, &str, &str)> = rows.iter().map(|r| (r[0].as_str(), r[1].as_str(), r[2].as_str())).collect();
    assert_eq!(points[..3], [("3.0", "0.5", "1"), ("3.0", "0.5", "2"), ("3.0", "1.0", "1")]);
    assert_eq!(rows.len(), 8);
    rows_equal_runs_alone(&whole.join("sweep.csv"), &scenario, &OVERRIDES, tmp.path());
    let parts = tmp.path().join("parts");
    for s in ["0/3", "1/3", "2/3"] {
        sweep(&file, &parts, &["--shard", s]);
    }
    let (code, err) = cli(&["sweep-merge", parts.to_str().unwrap()]);
    assert_eq!(code, Some(0), "{err}");
    for f in ["sweep.csv", "sweep_summary.csv"] {
        assert_eq!(std::fs::read(whole.join(f)).unwrap(), std::fs::read(parts.join(f)).unwrap(), "{f} differs");
    }
    // The library's chunks, joined, are the CLI's sweep.csv.
    let plan = SweepPlan::load(&file, &[], &[]).unwrap();
    let mut rows = plan.run_chunk(5..8, BackendChoice::Cpu).unwrap();
    rows.extend(plan.run_chunk(0..5, BackendChoice::Cpu).unwrap());
    assert_eq!(plan.csv_text(&rows).into_bytes(), std::fs::read(whole.join("sweep.csv")).unwrap());
    assert_eq!(plan.runs()[5].values, ["6.0", "0.5"]);
    assert_eq!(plan.runs()[5].seed, 2);
}

#[test]
fn points_file_rows_equal_runs_alone_and_shards_merge() {
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path().join("s");
    // A shipped scenario by name: no barrier.toml next to the sweep file.
    write(&dir, "design.csv", "response.k_repel,defense.v_max,seed\n1.0,3.0,1\n# a comment\n2.5, 6 ,3\n0.75,4.5,2\n");
    let file =
        write(&dir, "p.toml", "scenario = \"barrier\"\noverrides = [\"steps=30\"]\n[points]\nfile = \"design.csv\"\n");
    let whole = tmp.path().join("whole");
    sweep(&file, &whole, &[]);
    let (head, rows) = read_csv(&whole.join("sweep.csv"));
    assert_eq!(&head[..3], ["response.k_repel", "defense.v_max", "seed"]);
    assert_eq!(rows.iter().map(|r| r[..3].join(",")).collect::<Vec<_>>(), ["1.0,3.0,1", "2.5,6,3", "0.75,4.5,2"]);
    rows_equal_runs_alone(&whole.join("sweep.csv"), &scenario_path("barrier.toml"), &OVERRIDES, tmp.path());
    let parts = tmp.path().join("parts");
    sweep(&file, &parts, &["--shard", "0/2"]);
    sweep(&file, &parts, &["--shard", "1/2"]);
    assert_eq!(cli(&["sweep-merge", parts.to_str().unwrap()]).0, Some(0));
    assert_eq!(std::fs::read(whole.join("sweep.csv")).unwrap(), std::fs::read(parts.join("sweep.csv")).unwrap());
}

#[test]
fn sampled_rows_equal_runs_alone_stay_in_range_and_shards_merge() {
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path().join("s");
    let scenario = base(&dir);
    let text = "scenario = \"barrier.toml\"\noverrides = [\"steps=30\"]\nseeds = [4]\n[sample]\nmethod = \"METHOD\"\nn = 4\nseed = 11\n[sample.ranges]\n\"defense.v_max\" = [3.0, 6.0]\n\"defense.counts[0]\" = [10, 20]\n";
    for method in ["lhs", "sobol", "random"] {
        let file = write(&dir, &format!("{method}.toml"), &text.replace("METHOD", method));
        let whole = tmp.path().join(format!("whole-{method}"));
        sweep(&file, &whole, &[]);
        let (_, rows) = read_csv(&whole.join("sweep.csv"));
        assert_eq!(rows.len(), 4, "{method}");
        for r in &rows {
            let v: f32 = r[0].parse().unwrap();
            let c: u32 = r[1].parse().unwrap();
            assert!((3.0..=6.0).contains(&v) && (10..=20).contains(&c), "{method}: {r:?}");
        }
        if method == "lhs" {
            // Latin hypercube: one point in each quarter of every range.
            let mut q: Vec<usize> =
                rows.iter().map(|r| ((r[0].parse::<f64>().unwrap() - 3.0) / 0.75) as usize).collect();
            q.sort_unstable();
            assert_eq!(q, [0, 1, 2, 3]);
            rows_equal_runs_alone(&whole.join("sweep.csv"), &scenario, &OVERRIDES, tmp.path());
            let parts = tmp.path().join("parts");
            sweep(&file, &parts, &["--shard", "0/2"]);
            sweep(&file, &parts, &["--shard", "1/2"]);
            assert_eq!(cli(&["sweep-merge", parts.to_str().unwrap()]).0, Some(0));
            assert_eq!(
                std::fs::read(whole.join("sweep.csv")).unwrap(),
                std::fs::read(parts.join("sweep.csv")).unwrap()
            );
        }
        // The design depends on its seed alone.
        let again = tmp.path().join(format!("again-{method}"));
        sweep(&file, &again, &[]);
        assert_eq!(std::fs::read(whole.join("sweep.csv")).unwrap(), std::fs::read(again.join("sweep.csv")).unwrap());
    }
}

/// Asserts that `sweep FILE` exits 2 naming `at` (file:line), the key and `problem`, and writes no rows.
fn refused(file: &Path, at: &str, key: &str, problem: &str) {
    let out = file.with_extension("out");
    let (code, err) = cli(&["sweep", file.to_str().unwrap(), "--out", out.to_str().unwrap()]);
    assert_eq!(code, Some(2), "{err}");
    assert!(
        err.contains(at) && err.contains(&format!("key `{key}`")) && err.contains(problem),
        "expected {at}, {key}, {problem} in: {err}"
    );
    assert!(!out.join("sweep.csv").exists() && !out.join("sweep.json").exists(), "ran despite: {err}");
}

#[test]
fn bad_keys_values_and_duplicates_are_refused_naming_file_line_and_key() {
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path();
    base(dir);
    let grid = |name: &str, seeds: &str, body: &str| {
        write(
            dir,
            name,
            &format!("scenario = \"barrier.toml\"\nseeds = {seeds}\n[grid]\n\"defense.v_max\" = [3.0]\n{body}\n"),
        )
    };
    refused(&grid("a.toml", "[1]", "\"defense.nope\" = [1]"), "a.toml:5", "defense.nope", "unknown key `nope`");
    refused(&grid("b.toml", "[1]", "\"skin.k_damp\" = [0.5, -2.0]"), "b.toml:5", "skin.k_damp", "-2");
    refused(&grid("c.toml", "[1]", "\"defense.c1a[7][0]\" = [1.0]"), "c.toml:5", "defense.c1a[7][0]", "past the end");
    refused(&grid("d.toml", "[1, 2, 1]", ""), "d.toml:2", "seeds", "seed 1 is given twice");
    refused(&grid("d2.toml", "[1]", "\"skin.k_damp\" = [0.5, 0.5]"), "d2.toml:5", "skin.k_damp", "given twice");
    refused(&grid("e.toml", "[1]", "\"response.k_repel\" = [1.0, 1]"), "e.toml:5", "response.k_repel", "repeats run 0");
    refused(&grid("f.toml", "[1]", "seed = [1]"), "f.toml:5", "seed", "seeds = [...]");
    write(dir, "bad.csv", "defense.v_max,seed\n3.0,1\n-4.0,1\n");
    let p = write(dir, "g.toml", "scenario = \"barrier.toml\"\n[points]\nfile = \"bad.csv\"\n");
    refused(&p, "bad.csv:3", "defense.v_max", "-4");
    write(dir, "dup.csv", "defense.v_max,seed\n3.0,1\n4.0,1\n3.0,1\n");
    let p = write(dir, "h.toml", "scenario = \"barrier.toml\"\n[points]\nfile = \"dup.csv\"\n");
    refused(&p, "dup.csv:4", "defense.v_max", "repeats run 0");
    let sample = |name: &str, range: &str| {
        write(
            dir,
            name,
            &format!(
                "scenario = \"barrier.toml\"\n[sample]\nmethod = \"lhs\"\nn = 8\nseed = 1\n[sample.ranges]\n{range}\n"
            ),
        )
    };
    refused(&sample("i.toml", "\"defense.v_max\" = [-3.0, 6.0]"), "i.toml:7", "defense.v_max", "range [-3.0, 6.0]");
    refused(&sample("j.toml", "\"defense.counts[0]\" = [1.5, 6]"), "j.toml:7", "defense.counts[0]", "integer ends");
    refused(&sample("k.toml", "\"defense.counts[0]\" = [10, 12]"), "k.toml:2", "defense.counts[0]", "repeats");
    refused(
        &sample("l.toml", "\"defense.v_max\" = [3.0, 6.0]\n\"x.y\" = [0.0, 1.0]"),
        "l.toml:8",
        "x.y",
        "unknown key `x`",
    );
}

#[test]
fn the_robustness_sweep_writes_every_final_metric() {
    let tmp = tempfile::tempdir().unwrap();
    let layering = std::fs::read_to_string(scenario_path("layering.toml")).unwrap();
    write(tmp.path(), "layering.toml", &layering);
    let file = write(
        tmp.path(),
        "r.toml",
        "scenario = \"layering.toml\"\noverrides = [\"skin.k_damp=0.5\", \"steps=20\", \"output.snapshots=[]\"]\ndelta_d = [0]\nf_scale_factor = [1.0]\nseeds = [1]\n",
    );
    let out = tmp.path().join("out");
    sweep(&file, &out, &[]);
    // The point's scenario is layering.toml itself (shift 0, factor 1): its run alone.
    rows_equal_runs_alone_robustness(&out.join("sweep.csv"), &tmp.path().join("layering.toml"), tmp.path());
}

/// The robustness sweep's one row (delta_d 0, factor 1) equals the run alone.
fn rows_equal_runs_alone_robustness(csv: &Path, scenario: &Path, tmp: &Path) {
    let (head, rows) = read_csv(csv);
    assert_eq!(&head[..4], ["delta_d", "f_scale_factor", "seed", "dsr"]);
    let trimmed = tmp.join("trimmed.csv");
    let text: Vec<String> = std::iter::once(head[2..].join(",")).chain(rows.iter().map(|r| r[2..].join(","))).collect();
    std::fs::write(&trimmed, text.join("\n") + "\n").unwrap();
    rows_equal_runs_alone(&trimmed, scenario, &["skin.k_damp=0.5", "steps=20", "output.snapshots=[]"], tmp);
}

#[test]
fn a_grid_over_steps_and_a_string_key_runs_as_separate_ensembles_equal_to_runs_alone() {
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path().join("s");
    let scenario = base(&dir);
    let file = write(
        &dir,
        "g.toml",
        "scenario = \"barrier.toml\"\nseeds = [3]\n[grid]\nsteps = [20, 30]\n\"response.analysis\" = [\"single\", \"clustered\"]\n",
    );
    let out = tmp.path().join("out");
    sweep(&file, &out, &[]);
    let (head, rows) = read_csv(&out.join("sweep.csv"));
    assert_eq!(&head[..3], ["steps", "response.analysis", "seed"]);
    let points: Vec<String> = rows.iter().map(|r| r[..2].join(",")).collect();
    assert_eq!(points, ["20,single", "20,clustered", "30,single", "30,clustered"]);
    rows_equal_runs_alone(&out.join("sweep.csv"), &scenario, &["output.snapshots=[]"], tmp.path());
}
