//! `sweep-merge` combines only the parts of one sweep: it refuses a missing,
//! duplicated, foreign, unfinished or malformed part (exit 2, naming the part
//! and the problem), and a good merge writes the unsharded sweep's files byte
//! for byte, with a `sweep.json` of the same fields. A six-run sweep of 20
//! steps keeps each case to a fraction of a second.

use std::path::{Path, PathBuf};

mod common;
use common::bin;

/// A sweep file in `dir` over `base.toml` (a copy of `layering.toml` with
/// time step `dt`), 2 shifts x 1 factor x `seeds`, 20 steps.
fn sweep_file(dir: &Path, seeds: &str, dt: &str) -> PathBuf {
    std::fs::create_dir_all(dir).unwrap();
    let layering =
        std::fs::read_to_string(Path::new(env!("CARGO_MANIFEST_DIR")).join("scenarios/layering.toml")).unwrap();
    assert!(layering.contains("\ndt = 0.1\n"));
    std::fs::write(dir.join("base.toml"), layering.replace("\ndt = 0.1\n", &format!("\ndt = {dt}\n"))).unwrap();
    let p = dir.join("sweep.toml");
    let text = format!(
        "scenario = \"base.toml\"\noverrides = [\"skin.k_damp=0.5\", \"steps=20\", \"output.snapshots=[]\"]\ndelta_d = [0, 1]\nf_scale_factor = [1.0]\nseeds = {seeds}\n"
    );
    std::fs::write(&p, text).unwrap();
    p
}

fn shard(file: &Path, out: &Path, s: &str) {
    let o = bin().arg("sweep").arg(file).args(["--shard", s, "--out"]).arg(out).output().unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
}

/// Both shards of the standard sweep in `root/parts`; returns (sweep file, parts dir).
fn two_parts(root: &Path) -> (PathBuf, PathBuf) {
    let file = sweep_file(&root.join("a"), "[1, 2, 3]", "0.1");
    let parts = root.join("parts");
    shard(&file, &parts, "0/2");
    shard(&file, &parts, "1/2");
    (file, parts)
}

/// Runs `sweep-merge dir`; returns (exit code, stderr).
fn merge(dir: &Path) -> (Option<i32>, String) {
    let o = bin().arg("sweep-merge").arg(dir).output().unwrap();
    (o.status.code(), String::from_utf8_lossy(&o.stderr).into_owned())
}

/// Asserts a refusal naming `part` and containing `problem`, and that nothing was merged.
fn refused(dir: &Path, part: &str, problem: &str) {
    let (code, err) = merge(dir);
    assert_eq!(code, Some(2), "{err}");
    assert!(err.contains(part) && err.contains(problem), "expected `{part}` and `{problem}` in: {err}");
    assert!(!err.contains("panicked"), "{err}");
    assert!(!dir.join("sweep.csv").exists() && !dir.join("sweep.json").exists(), "merged despite: {err}");
}

/// Replaces line `line` (0-based) of `path` by `f(line)`.
fn edit_line(path: &Path, line: usize, f: impl Fn(&str) -> String) {
    let text = std::fs::read_to_string(path).unwrap();
    let mut lines: Vec<String> = text.lines().map(str::to_string).collect();
    lines[line] = f(&lines[line]);
    std::fs::write(path, lines.join("\n") + "\n").unwrap();
}

/// Replaces field `field` of row line `line` of `path` by `value`.
fn edit_field(path: &Path, line: usize, field: usize, value: &str) {
    edit_line(path, line, |l| {
        let mut f: Vec<&str> = l.split(',').collect();
        f[field] = value;
        f.join(",")
    });
}

#[test]
fn merged_parts_equal_the_unsharded_sweep_byte_for_byte() {
    let tmp = tempfile::tempdir().unwrap();
    let (file, parts) = two_parts(tmp.path());
    let whole = tmp.path().join("whole");
    let o = bin().arg("sweep").arg(&file).arg("--out").arg(&whole).output().unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let (code, err) = merge(&parts);
    assert_eq!(code, Some(0), "{err}");
    assert!(err.contains("merged 6 runs"), "{err}");
    for f in ["sweep.csv", "sweep_summary.csv", "fig3_robustness.png"] {
        assert_eq!(std::fs::read(whole.join(f)).unwrap(), std::fs::read(parts.join(f)).unwrap(), "{f} differs");
    }
    let read =
        |p: PathBuf| -> serde_json::Value { serde_json::from_str(&std::fs::read_to_string(p).unwrap()).unwrap() };
    let (a, b) = (read(whole.join("sweep.json")), read(parts.join("sweep.json")));
    let keys = |v: &serde_json::Value| v.as_object().unwrap().keys().cloned().collect::<Vec<_>>();
    assert_eq!(keys(&a), keys(&b), "the same fields");
    for k in
        ["status", "sweep_file", "sweep_hash", "base_scenario_hash", "points", "runs_here", "steps_completed", "shard"]
    {
        assert_eq!(a[k], b[k], "`{k}`");
    }
    assert_eq!(b["parts"], serde_json::json!(["sweep.part-0-of-2.csv", "sweep.part-1-of-2.csv"]));
    assert_eq!(b["run_indices"], serde_json::Value::Null);
    // Each part records its origin and its runs.
    let m = read(parts.join("sweep.part-1-of-2.json"));
    assert_eq!(m["shard"], "1/2");
    assert_eq!(m["run_indices"], serde_json::json!([1, 3, 5]));
    assert_eq!(m["sweep_hash"], a["sweep_hash"]);
    let head = std::fs::read_to_string(parts.join("sweep.part-1-of-2.csv")).unwrap();
    let sweep_hash = a["sweep_hash"].as_str().unwrap();
    assert!(
        head.starts_with(&format!("# skinswarm sweep part 1 of 2, 6 points, sweep {sweep_hash}, base fnv1a64:")),
        "{head}"
    );
}

#[test]
fn refuses_a_missing_part_naming_it() {
    let tmp = tempfile::tempdir().unwrap();
    let (_, parts) = two_parts(tmp.path());
    std::fs::remove_file(parts.join("sweep.part-1-of-2.csv")).unwrap();
    refused(&parts, "found 1/2 parts; missing sweep.part-1-of-2.csv (shard 1/2)", "--shard I/2");
    std::fs::remove_file(parts.join("sweep.part-0-of-2.csv")).unwrap();
    refused(&parts, "found 0/2 parts", "sweep.part-0-of-2.csv (shard 0/2), sweep.part-1-of-2.csv (shard 1/2)");
}

#[test]
fn refuses_a_part_without_its_manifest_or_with_a_broken_one() {
    let tmp = tempfile::tempdir().unwrap();
    let (_, parts) = two_parts(tmp.path());
    let json = parts.join("sweep.part-0-of-2.json");
    let saved = std::fs::read(&json).unwrap();
    std::fs::remove_file(&json).unwrap();
    refused(&parts, "sweep.part-0-of-2.csv", "its manifest sweep.part-0-of-2.json is missing");
    std::fs::write(&json, "{").unwrap();
    refused(&parts, "sweep.part-0-of-2.json", "not a sweep part manifest");
    std::fs::write(&json, &saved).unwrap();
    assert_eq!(merge(&parts).0, Some(0));
}

#[test]
fn refuses_a_duplicated_shard_in_place_of_another() {
    let tmp = tempfile::tempdir().unwrap();
    let (_, parts) = two_parts(tmp.path());
    for ext in ["csv", "json"] {
        std::fs::copy(parts.join(format!("sweep.part-0-of-2.{ext}")), parts.join(format!("sweep.part-1-of-2.{ext}")))
            .unwrap();
    }
    refused(&parts, "sweep.part-1-of-2.json", "holds shard 0/2, not 1/2");
}

#[test]
fn refuses_parts_of_two_shardings() {
    let tmp = tempfile::tempdir().unwrap();
    let (file, parts) = two_parts(tmp.path());
    shard(&file, &parts, "0/3");
    refused(&parts, "parts of different shardings", "sweep.part-0-of-3.csv");
}

#[test]
fn refuses_a_part_of_another_sweep_file() {
    let tmp = tempfile::tempdir().unwrap();
    let (_, parts) = two_parts(tmp.path());
    // Other seeds: another sweep file with the same base scenario and the same number of runs.
    let other = sweep_file(&tmp.path().join("b"), "[4, 5, 6]", "0.1");
    shard(&other, &parts, "1/2");
    refused(&parts, "sweep.part-1-of-2.json", "comes from another sweep file");
}

#[test]
fn refuses_a_part_of_another_base_scenario() {
    let tmp = tempfile::tempdir().unwrap();
    let (_, parts) = two_parts(tmp.path());
    // The same sweep file's text over a different base.toml: equal sweep hashes, different bases.
    let other = sweep_file(&tmp.path().join("c"), "[1, 2, 3]", "0.05");
    shard(&other, &parts, "1/2");
    refused(&parts, "sweep.part-1-of-2.json", "comes from another base scenario");
}

#[test]
fn refuses_an_unfinished_part() {
    let tmp = tempfile::tempdir().unwrap();
    let (_, parts) = two_parts(tmp.path());
    let json = parts.join("sweep.part-1-of-2.json");
    let text = std::fs::read_to_string(&json).unwrap().replacen("\"completed\"", "\"interrupted\"", 1);
    std::fs::write(&json, text).unwrap();
    refused(&parts, "sweep.part-1-of-2.json", "the shard did not complete");
}

#[test]
fn refuses_malformed_rows_naming_part_row_and_problem() {
    let tmp = tempfile::tempdir().unwrap();
    let (_, parts) = two_parts(tmp.path());
    let csv = parts.join("sweep.part-1-of-2.csv");
    let good = std::fs::read(&csv).unwrap();
    let restore = || std::fs::write(&csv, &good).unwrap();
    // Row lines start at line 2 (after the origin line and the column names); fields:
    // index, delta_d, f_scale_factor, seed, then the final metrics (lqi at 6, ct at 13).
    edit_field(&csv, 2, 6, "NaN");
    refused(&parts, "sweep.part-1-of-2.csv", "row 1: lqi `NaN` is not a number in [0, 1]");
    restore();
    edit_field(&csv, 3, 6, "inf");
    refused(&parts, "sweep.part-1-of-2.csv", "row 2: lqi `inf`");
    restore();
    edit_field(&csv, 2, 3, "7");
    refused(
        &parts,
        "sweep.part-1-of-2.csv",
        "row 1 (run 1): delta_d 0, f_scale_factor 1, seed 7; the sweep's run 1 has 0, 1, 2",
    );
    restore();
    edit_field(&csv, 2, 0, "0");
    refused(&parts, "sweep.part-1-of-2.csv", "row 1: run index 0, expected 1");
    restore();
    edit_field(&csv, 2, 13, "21");
    refused(&parts, "sweep.part-1-of-2.csv", "ct `21` is neither `never` nor a step in 1..=20");
    restore();
    // One column more than a row has (the count taken from the row itself).
    let columns = std::fs::read_to_string(&csv).unwrap().lines().nth(2).unwrap().split(',').count();
    edit_line(&csv, 2, |l| format!("{l},1"));
    refused(&parts, "sweep.part-1-of-2.csv", &format!("has {} columns, expected {columns}", columns + 1));
    restore();
    edit_line(&csv, 1, |_| "index,delta_d,f_scale_factor,seed,lqi".into());
    refused(&parts, "sweep.part-1-of-2.csv", "its columns are `index,delta_d,f_scale_factor,seed,lqi`");
    restore();
    edit_line(&csv, 0, |l| l.replace("6 points", "7 points"));
    refused(&parts, "sweep.part-1-of-2.csv", "its first line is");
    restore();
    // A row missing.
    let text = String::from_utf8(good.clone()).unwrap();
    let short: Vec<&str> = text.lines().take(4).collect();
    std::fs::write(&csv, short.join("\n") + "\n").unwrap();
    refused(&parts, "sweep.part-1-of-2.csv", "holds 2 rows; shard 1/2 has 3 runs");
    restore();
    assert_eq!(merge(&parts).0, Some(0), "the restored parts merge");
}

#[test]
fn refuses_an_empty_directory() {
    let tmp = tempfile::tempdir().unwrap();
    refused(tmp.path(), "no part files", "--shard I/N");
}

/// Edits the JSON manifest at `path` with `f`.
fn edit_json(path: &Path, f: impl FnOnce(&mut serde_json::Value)) {
    let mut v: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(path).unwrap()).unwrap();
    f(&mut v);
    std::fs::write(path, serde_json::to_string_pretty(&v).unwrap()).unwrap();
}

#[test]
fn refuses_rows_edited_within_their_ranges_by_the_parts_digest() {
    let tmp = tempfile::tempdir().unwrap();
    let (_, parts) = two_parts(tmp.path());
    let csv = parts.join("sweep.part-1-of-2.csv");
    let good = std::fs::read(&csv).unwrap();
    // Each part's manifest carries the digest of its file's bytes.
    let m: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(parts.join("sweep.part-1-of-2.json")).unwrap()).unwrap();
    let digest = m["rows_digest"].as_str().unwrap().to_string();
    assert!(digest.starts_with("fnv1a64:") && digest.len() == 8 + 16, "{digest}");
    // Values still in range (an LQI of 0.5, a CT of 7 of the 20 steps) pass every row
    // check; only the digest tells them from the shard's.
    for (field, value) in [(6, "0.5"), (13, "7")] {
        edit_field(&csv, 2, field, value);
        refused(&parts, "sweep.part-1-of-2.csv", "its bytes are not those its shard wrote");
        refused(&parts, "sweep.part-1-of-2.csv", &format!("rows_digest is {digest}"));
        std::fs::write(&csv, &good).unwrap();
    }
    // A manifest without a digest is refused, not trusted.
    let json = parts.join("sweep.part-0-of-2.json");
    edit_json(&json, |v| v["rows_digest"] = serde_json::Value::Null);
    refused(&parts, "sweep.part-0-of-2.csv", "records no rows_digest");
    edit_json(&json, |v| {
        v.as_object_mut().unwrap().remove("rows_digest");
    });
    refused(&parts, "sweep.part-0-of-2.csv", "records no rows_digest");
}

#[test]
fn refuses_parts_of_other_builds_unless_allow_mixed_which_records_the_mix() {
    let tmp = tempfile::tempdir().unwrap();
    let (_, parts) = two_parts(tmp.path());
    let json = parts.join("sweep.part-1-of-2.json");
    let good = std::fs::read(&json).unwrap();
    for (field, value) in [("git_commit", "0123abc"), ("crate_version", "0.0.9"), ("backend", "gpu")] {
        edit_json(&json, |v| v[field] = value.into());
        // The message names the field, both parts and their values.
        refused(&parts, "parts of different builds", &format!("{field} differs"));
        refused(&parts, "sweep.part-0-of-2.csv", &format!("`{value}` in sweep.part-1-of-2.csv"));
        refused(&parts, "--allow-mixed", field);
        // With --allow-mixed they merge, and sweep.json says what was mixed, part by part.
        let o = bin().arg("sweep-merge").arg(&parts).arg("--allow-mixed").output().unwrap();
        let err = String::from_utf8_lossy(&o.stderr);
        assert!(o.status.success(), "{err}");
        assert!(err.contains(&format!("the parts differ in {field}")), "{err}");
        let m: serde_json::Value =
            serde_json::from_str(&std::fs::read_to_string(parts.join("sweep.json")).unwrap()).unwrap();
        assert_eq!(m["mixed"], serde_json::json!([field]));
        let builds = m["part_builds"].as_array().unwrap();
        assert_eq!(builds.len(), 2);
        assert_eq!(builds[1]["part"], "sweep.part-1-of-2.csv");
        assert_eq!(builds[1][field], value);
        assert_ne!(builds[0][field], value);
        for f in ["sweep.csv", "sweep.json", "sweep_summary.csv", "fig3_robustness.png"] {
            std::fs::remove_file(parts.join(f)).unwrap();
        }
        std::fs::write(&json, &good).unwrap();
    }
    // One build: nothing mixed, both parts recorded.
    assert_eq!(merge(&parts).0, Some(0));
    let m: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(parts.join("sweep.json")).unwrap()).unwrap();
    assert_eq!(m["mixed"], serde_json::json!([]));
    assert_eq!(m["part_builds"].as_array().unwrap().len(), 2);
}

#[test]
fn refuses_a_stray_part_file_naming_it() {
    let tmp = tempfile::tempdir().unwrap();
    let (_, parts) = two_parts(tmp.path());
    let one = parts.join("sweep.part-1-of-2.csv");
    // A shard index past the sharding, a name with a leading zero or a sign: no shard writes
    // them, and a merge that skipped them would drop or double rows without a word.
    for stray in ["sweep.part-2-of-2.csv", "sweep.part-01-of-2.csv", "sweep.part-+1-of-2.json", "sweep.part-x-of-2.csv"]
    {
        std::fs::copy(&one, parts.join(stray)).unwrap();
        refused(&parts, stray, "is not a part that `sweep --shard I/N` writes");
        std::fs::remove_file(parts.join(stray)).unwrap();
    }
    // A part of another sharding is named too (its count differs).
    std::fs::copy(parts.join("sweep.part-0-of-2.json"), parts.join("sweep.part-0-of-3.json")).unwrap();
    refused(&parts, "parts of different shardings (N = 3: sweep.part-0-of-3.json; N = 2: ", "keep the parts of one N");
    std::fs::remove_file(parts.join("sweep.part-0-of-3.json")).unwrap();
    assert_eq!(merge(&parts).0, Some(0));
}
