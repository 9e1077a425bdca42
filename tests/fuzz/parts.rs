//! The fuzz harness's sweep-part cases (issue 19): the two parts of a real
//! sharded sweep, mutated as a hostile user would (manifest fields of the wrong
//! type, out of range, removed or duplicated; part files with hostile fields,
//! lines cut, doubled or swapped, bytes that are not UTF-8; stray and missing
//! files), sometimes with the rows digest recomputed so that the checks behind
//! it are reached. Every merge must end in a refusal naming a part (exit 2 as a
//! process), never a panic; a merge that succeeds must write exactly the
//! unmutated parts' `sweep.csv` (or, where a digest was recomputed, six rows
//! that passed every row check); and a mutation of the rows or of a field that
//! ties a part to its sweep and build must be refused.

use std::path::Path;

use super::gen::Rng;

/// Merges run in process (through the library, under `catch_unwind`).
pub const IN_PROCESS_CASES: u64 = 240;
/// Merges run as processes of the built binary.
pub const PROCESS_CASES: u64 = 12;

/// The manifest fields that tie a part to its sweep, its shard and its build:
/// a change to any of them must be refused (the build fields unless `--allow-mixed`).
/// A change inside `sweep` or `base_scenario` may be none once parsed (a key
/// removed that holds its default, a value set to the one it had); those are held
/// to the stricter check that a merge writes exactly the shards' rows.
const IDENTITY: [&str; 8] =
    ["status", "sweep_hash", "base_scenario_hash", "points", "steps_requested", "runs_here", "shard", "run_indices"];
const BUILD: [&str; 3] = ["git_commit", "crate_version", "backend"];

/// The template: both parts of a six-run sweep of 20 steps, and their merged `sweep.csv`.
pub struct Template {
    /// The directory holding the two parts.
    pub parts: tempfile::TempDir,
    /// `sweep.csv` merged from them.
    pub merged: Vec<u8>,
}

/// Shards a small sweep over `layering.toml` into a template directory (well under a second).
pub fn template() -> Template {
    let work = tempfile::tempdir().unwrap();
    let layering = Path::new(env!("CARGO_MANIFEST_DIR")).join("scenarios/layering.toml");
    let sweep = work.path().join("sweep.toml");
    std::fs::write(
        &sweep,
        format!(
            "scenario = {:?}\noverrides = [\"steps=20\", \"output.snapshots=[]\"]\ndelta_d = [0, 1]\n\
             f_scale_factor = [1.0]\nseeds = [1, 2, 3]\n",
            layering.display().to_string()
        ),
    )
    .unwrap();
    let parts = tempfile::tempdir().unwrap();
    for s in ["0/2", "1/2"] {
        let o = std::process::Command::new(env!("CARGO_BIN_EXE_skinswarm"))
            .arg("sweep")
            .arg(&sweep)
            .args(["--shard", s, "--out"])
            .arg(parts.path())
            .output()
            .unwrap();
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    }
    let check = tempfile::tempdir().unwrap();
    copy_dir(parts.path(), check.path());
    skinswarm::sweep::merge(check.path(), false).expect("the template's parts merge");
    let merged = std::fs::read(check.path().join("sweep.csv")).unwrap();
    Template { parts, merged }
}

fn copy_dir(from: &Path, to: &Path) {
    for e in std::fs::read_dir(from).unwrap() {
        let p = e.unwrap().path();
        std::fs::copy(&p, to.join(p.file_name().unwrap())).unwrap();
    }
}

/// One generated case, in `dir`: what was changed, whether it must be refused,
/// and whether `--allow-mixed` is given.
pub struct Case {
    pub seed: u64,
    pub changes: Vec<String>,
    pub must_refuse: bool,
    pub allow_mixed: bool,
    /// A rows digest was recomputed: an in-range forgery then passes, as FNV-1a is a
    /// check against edits, not a signature.
    pub rehashed: bool,
}

impl std::fmt::Display for Case {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "part case seed {} (allow_mixed {}): {:?}", self.seed, self.allow_mixed, self.changes)
    }
}

/// A hostile JSON value.
fn bad_json(rng: &mut Rng) -> serde_json::Value {
    use serde_json::json;
    match rng.below(12) {
        0 => json!(1e300),
        1 => json!(-1),
        2 => json!(0),
        3 => json!(u64::MAX),
        4 => json!(1.5),
        5 => json!(""),
        6 => json!("x".repeat(5000)),
        7 => serde_json::Value::Null,
        8 => json!(true),
        9 => json!([]),
        10 => json!({}),
        _ => json!([1e300, -1, "x"]),
    }
}

/// Hostile CSV fields.
const BAD_FIELDS: [&str; 14] =
    ["NaN", "inf", "-inf", "-0", "1e39", "", "never", "18446744073709551616", "-1", "0.5", "1", "\u{0}", "é", "7"];

/// A hostile CSV field.
fn bad_field(rng: &mut Rng) -> &'static str {
    BAD_FIELDS[rng.below(BAD_FIELDS.len())]
}

/// Every path (object keys and array indices) of the nodes of `v` under `at`.
fn paths(v: &serde_json::Value, at: Vec<String>, out: &mut Vec<Vec<String>>) {
    let children: Vec<(String, &serde_json::Value)> = match v {
        serde_json::Value::Object(m) => m.iter().map(|(k, v)| (k.clone(), v)).collect(),
        serde_json::Value::Array(a) => a.iter().enumerate().map(|(i, v)| (i.to_string(), v)).collect(),
        _ => return,
    };
    for (k, c) in children {
        let mut p = at.clone();
        p.push(k);
        out.push(p.clone());
        paths(c, p, out);
    }
}

/// The parent of `path` in `v` and the last key.
fn parent<'a>(v: &'a mut serde_json::Value, path: &'a [String]) -> (&'a mut serde_json::Value, &'a str) {
    let mut cur = v;
    for k in &path[..path.len() - 1] {
        cur = match cur {
            serde_json::Value::Object(m) => m.get_mut(k).unwrap(),
            serde_json::Value::Array(a) => &mut a[k.parse::<usize>().unwrap()],
            _ => unreachable!("a path goes through containers"),
        };
    }
    (cur, path.last().unwrap())
}

/// Mutates one node of the manifest `v`: a hostile value, removed, or (in an array) doubled.
/// Returns the change and its top-level field.
fn mutate_json(rng: &mut Rng, v: &mut serde_json::Value) -> (String, String) {
    let mut all = Vec::new();
    paths(v, Vec::new(), &mut all);
    let path = rng.pick(&all).clone();
    let top = path[0].clone();
    let op = rng.below(4);
    let value = bad_json(rng);
    let (p, k) = parent(v, &path);
    let what = match (p, op) {
        (serde_json::Value::Object(m), 0) => {
            m.remove(k);
            "removed".to_string()
        }
        (serde_json::Value::Array(a), 0) => {
            let i: usize = k.parse().unwrap();
            let x = a[i].clone();
            a.insert(i, x);
            "doubled".to_string()
        }
        (serde_json::Value::Object(m), _) => {
            let s = value.to_string().chars().take(40).collect::<String>();
            m.insert(k.to_string(), value);
            format!("= {s}")
        }
        (serde_json::Value::Array(a), _) => {
            let s = value.to_string().chars().take(40).collect::<String>();
            a[k.parse::<usize>().unwrap()] = value;
            format!("= {s}")
        }
        _ => unreachable!(),
    };
    (format!("{}: {what}", path.join(".")), top)
}

/// Mutates the bytes of a part file.
fn mutate_csv(rng: &mut Rng, bytes: &mut Vec<u8>) -> String {
    let text = String::from_utf8_lossy(bytes).into_owned();
    let mut lines: Vec<String> = text.lines().map(str::to_string).collect();
    let l = rng.below(lines.len());
    let what = match rng.below(8) {
        0..=2 => {
            let mut f: Vec<String> = lines[l].split(',').map(str::to_string).collect();
            let k = rng.below(f.len());
            let v = bad_field(rng);
            f[k] = v.to_string();
            lines[l] = f.join(",");
            format!("line {l} field {k} = {v:?}")
        }
        3 => {
            lines.remove(l);
            format!("line {l} removed")
        }
        4 => {
            let x = lines[l].clone();
            lines.insert(l, x);
            format!("line {l} doubled")
        }
        5 => {
            let m = rng.below(lines.len());
            lines.swap(l, m);
            format!("lines {l} and {m} swapped")
        }
        6 => {
            let at = rng.below(bytes.len());
            bytes.truncate(at);
            return format!("cut at byte {at}");
        }
        _ => {
            let at = rng.below(bytes.len());
            bytes.insert(at, 0xFF);
            return format!("byte 0xFF at {at}");
        }
    };
    *bytes = (lines.join("\n") + "\n").into_bytes();
    what
}

/// Generates case `seed` in `dir` (a copy of the template's parts).
pub fn case(seed: u64, dir: &Path) -> Case {
    let mut rng = Rng::new(seed.wrapping_mul(0x9E37_79B9_7F4A_7C15) ^ 0x9A87);
    let allow_mixed = rng.chance(0.3);
    let mut changes = Vec::new();
    let mut must_refuse = false;
    let mut rehashed = false;
    for _ in 0..1 + rng.below(2) {
        let i = rng.below(2);
        let (csv, json) = (dir.join(format!("sweep.part-{i}-of-2.csv")), dir.join(format!("sweep.part-{i}-of-2.json")));
        match rng.below(10) {
            // A manifest field.
            0..=3 => {
                let Ok(text) = std::fs::read_to_string(&json) else { continue };
                let Ok(mut v) = serde_json::from_str::<serde_json::Value>(&text) else { continue };
                let (what, top) = mutate_json(&mut rng, &mut v);
                let out = serde_json::to_string_pretty(&v).unwrap();
                if out != text {
                    must_refuse |= IDENTITY.contains(&top.as_str()) || (!allow_mixed && BUILD.contains(&top.as_str()));
                    must_refuse |= top == "rows_digest";
                    std::fs::write(&json, out).unwrap();
                }
                changes.push(format!("part {i} manifest {what}"));
            }
            // The rows, with the digest recomputed half the time.
            4..=7 => {
                let Ok(mut bytes) = std::fs::read(&csv) else { continue };
                let before = bytes.clone();
                let what = mutate_csv(&mut rng, &mut bytes);
                std::fs::write(&csv, &bytes).unwrap();
                let rehash = rng.chance(0.5);
                rehashed |= rehash;
                if rehash {
                    if let Ok(text) = std::fs::read_to_string(&json) {
                        if let Ok(mut v) = serde_json::from_str::<serde_json::Value>(&text) {
                            v["rows_digest"] = skinswarm::sweep::shard::rows_digest(&bytes).into();
                            std::fs::write(&json, serde_json::to_string_pretty(&v).unwrap()).unwrap();
                        }
                    }
                }
                // Changed bytes without a new digest are an edit the digest catches.
                must_refuse |= bytes != before && !rehash;
                changes.push(format!("part {i} rows {what}{}", if rehash { ", digest recomputed" } else { "" }));
            }
            // A manifest that is not JSON.
            8 => {
                let all: [&[u8]; 6] = [b"{", b"", b"\xff\xfe", b"[]", b"null", b"{\"status\": \"completed\"}"];
                let junk = *rng.pick(&all);
                std::fs::write(&json, junk).unwrap();
                must_refuse = true;
                changes.push(format!("part {i} manifest = {:?}", String::from_utf8_lossy(junk)));
            }
            // Files gone, strays and a directory in place of a part.
            _ => {
                let what = match rng.below(4) {
                    0 => {
                        let _ = std::fs::remove_file(&csv);
                        "rows removed"
                    }
                    1 => {
                        let _ = std::fs::copy(&csv, dir.join("sweep.part-2-of-2.csv"));
                        "stray sweep.part-2-of-2.csv"
                    }
                    2 => {
                        let _ = std::fs::copy(&json, dir.join("sweep.part-0-of-1.json"));
                        "stray sweep.part-0-of-1.json"
                    }
                    _ => {
                        let _ = std::fs::remove_file(&csv);
                        std::fs::create_dir(&csv).unwrap();
                        "a directory in place of the rows"
                    }
                };
                must_refuse = true;
                changes.push(format!("part {i}: {what}"));
            }
        }
    }
    Case { seed, changes, must_refuse, allow_mixed, rehashed }
}

/// Runs case `seed` in process: no panic; a refusal names a part file or the
/// directory; a merge writes exactly the template's `sweep.csv`.
pub fn check_in_process(t: &Template, seed: u64) -> Result<bool, String> {
    let dir = tempfile::tempdir().unwrap();
    copy_dir(t.parts.path(), dir.path());
    let c = case(seed, dir.path());
    let result = std::panic::catch_unwind(|| skinswarm::sweep::merge(dir.path(), c.allow_mixed));
    match result {
        Err(_) => Err(format!("panic in sweep-merge: {c}")),
        Ok(Err(e)) => {
            let msg = e.to_string();
            let names = msg.contains(&dir.path().display().to_string());
            if !names || msg.len() > 4000 {
                return Err(format!("a refusal that names no part (or of {} bytes): {msg}: {c}", msg.len()));
            }
            Ok(false)
        }
        Ok(Ok(_)) if c.must_refuse => Err(format!("merged despite a change it must refuse: {c}")),
        Ok(Ok(_)) => match std::fs::read(dir.path().join("sweep.csv")) {
            Ok(b) if b == t.merged => Ok(true),
            // A forgery with its digest recomputed: the rows are checked, not trusted.
            Ok(b) if c.rehashed && String::from_utf8_lossy(&b).lines().count() == 7 => Ok(true),
            _ => Err(format!("merged rows other than the shards': {c}")),
        },
    }
}

/// Runs case `seed` as a process: exit 0 or 2 with an error message, never a panic.
pub fn check_process(t: &Template, seed: u64) -> Result<(), String> {
    let dir = tempfile::tempdir().unwrap();
    copy_dir(t.parts.path(), dir.path());
    let c = case(seed, dir.path());
    let mut cmd = std::process::Command::new(env!("CARGO_BIN_EXE_skinswarm"));
    cmd.arg("sweep-merge").arg(dir.path());
    if c.allow_mixed {
        cmd.arg("--allow-mixed");
    }
    let o = cmd.output().unwrap();
    let err = String::from_utf8_lossy(&o.stderr);
    match o.status.code() {
        _ if err.contains("panicked") => Err(format!("panic: {err}: {c}")),
        Some(0) if !c.must_refuse => Ok(()),
        Some(2) if err.contains("error: ") && err.contains(&dir.path().display().to_string()) => Ok(()),
        code => Err(format!("exit {code:?}: {err}: {c}")),
    }
}
