//! Sharded sweeps: the part files that `sweep --shard I/N` writes and the
//! checks `sweep-merge` makes before combining them.
//!
//! A shard writes `sweep.part-I-of-N.csv` (its rows, under a first line that
//! names the shard, the sweep's size and the hashes of the sweep file and of
//! the resolved base scenario) and `sweep.part-I-of-N.json` (its
//! [`SweepManifest`], with the shard's run indices and the digest of the part
//! file's bytes). The merge refuses a missing, duplicated, foreign, stray,
//! edited, unfinished or malformed part, and parts of different builds
//! (commit, version, backend) unless told to mix them, naming the part and
//! the problem, and writes the same `sweep.csv`, `sweep_summary.csv`, plot and
//! `sweep.json` fields as an unsharded sweep. Both kinds of sweep (the
//! robustness sweep and the fronts sweep) shard the same way: their rows are
//! [`PartRow`]s, and the first part's manifest says which kind to merge.

use std::collections::{BTreeMap, BTreeSet};
use std::path::{Path, PathBuf};

use crate::error::{Error, Result};
use crate::run::RunStatus;
use crate::sweep::{
    fnv1a64, hash_hex, points_of, row_line, scenario_hash, write_fronts_outputs, write_outputs, write_plan_outputs,
    Finals, FrontsRow, PartBuild, PlanRow, SweepManifest, SweepPoint, SweepRow, SweepSpec, SWEEP_HEADER,
};

/// The most runs a merged sweep may have, and so the largest shard count: far
/// above any sweep an ensemble holds (the shipped ones have at most 520 runs; ten
/// million rows are some 3 GB of part files). A part name or manifest claiming
/// more is refused before anything is listed or allocated for it.
pub const MAX_MERGE_RUNS: usize = 10_000_000;

/// The build fields every part of a merge must share (unless `--allow-mixed`).
const BUILD_FIELDS: [&str; 3] = ["git_commit", "crate_version", "backend"];

/// A row of `sweep.csv` of one kind of sweep, as its part files hold it.
pub trait PartRow: Sized {
    /// The sweep's run, as the sweep file defines it.
    type Point;
    /// Columns of `sweep.csv` of the sweep `spec` (the part file adds `index` in front).
    fn header(spec: &SweepSpec) -> String;
    /// The runs of `spec` in their fixed order (None: a sweep of another kind).
    fn points(spec: &SweepSpec) -> Option<Vec<Self::Point>>;
    /// The run's index in the sweep's fixed order.
    fn index(&self) -> usize;
    /// The row as `sweep.csv` writes it (without the index).
    fn line(&self) -> String;
    /// Parses `index,<line>`, checking every value's range (`steps`: the runs' steps).
    fn parse(line: &str, steps: u32) -> std::result::Result<Self, String>;
    /// None if the row is of run `p`; else what differs, for the message.
    fn mismatch(&self, p: &Self::Point) -> Option<String>;
}

impl PartRow for SweepRow {
    type Point = SweepPoint;

    fn header(_: &SweepSpec) -> String {
        SWEEP_HEADER.to_string()
    }

    fn points(spec: &SweepSpec) -> Option<Vec<SweepPoint>> {
        match spec {
            SweepSpec::Robustness(f) => Some(points_of(f)),
            _ => None,
        }
    }

    fn index(&self) -> usize {
        self.point.index
    }

    fn line(&self) -> String {
        row_line(self)
    }

    fn parse(line: &str, steps: u32) -> std::result::Result<Self, String> {
        parse_row(line, steps)
    }

    fn mismatch(&self, p: &SweepPoint) -> Option<String> {
        let q = &self.point;
        ((q.delta_d, q.f_scale_factor.to_bits(), q.seed) != (p.delta_d, p.f_scale_factor.to_bits(), p.seed)).then(
            || {
                format!(
                    "delta_d {}, f_scale_factor {}, seed {}; the sweep's run {} has {}, {}, {}",
                    q.delta_d, q.f_scale_factor, q.seed, p.index, p.delta_d, p.f_scale_factor, p.seed
                )
            },
        )
    }
}

/// The points of shard `i` of `n` (every n-th point, starting at i).
pub fn shard_points(points: &[SweepPoint], i: usize, n: usize) -> Vec<SweepPoint> {
    points.iter().filter(|p| p.index % n == i).copied().collect()
}

/// File name of a shard's rows.
pub fn part_name(i: usize, n: usize) -> String {
    format!("sweep.part-{i}-of-{n}.csv")
}

/// File name of a shard's manifest.
pub fn part_manifest_name(i: usize, n: usize) -> String {
    format!("sweep.part-{i}-of-{n}.json")
}

/// The first line of a part file.
fn part_header(i: usize, n: usize, m: &SweepManifest) -> String {
    format!(
        "# skinswarm sweep part {i} of {n}, {} points, sweep {}, base {}",
        m.points, m.sweep_hash, m.base_scenario_hash
    )
}

/// The digest of a part file's bytes, as its manifest's `rows_digest` records it.
pub fn rows_digest(bytes: &[u8]) -> String {
    hash_hex(fnv1a64(bytes))
}

/// Writes shard `i` of `n`'s rows (with their run indices) to its part file;
/// `m` is the shard's manifest (its hashes head the file). Returns the file's
/// [`rows_digest`], for the manifest.
pub fn write_part<R: PartRow>(rows: &[R], dir: &Path, i: usize, n: usize, m: &SweepManifest) -> Result<String> {
    let mut s = format!("{}\nindex,{}\n", part_header(i, n, m), R::header(&m.sweep));
    for r in rows {
        s.push_str(&format!("{},{}\n", r.index(), r.line()));
    }
    crate::output::write_atomic(&dir.join(part_name(i, n)), s.as_bytes())?;
    Ok(rows_digest(s.as_bytes()))
}

fn refuse(path: &Path, problem: impl Into<String>) -> Error {
    Error::SweepMerge { path: path.to_path_buf(), problem: problem.into() }
}

/// `(i, n)` of a part file name with extension `ext`.
fn parse_part_name(name: &str, ext: &str) -> Option<(usize, usize)> {
    let rest = name.strip_prefix("sweep.part-")?.strip_suffix(ext)?;
    let (i, n) = rest.split_once("-of-")?;
    Some((i.parse().ok()?, n.parse().ok()?))
}

/// The part files in `dir`: rows and manifests, keyed by `(n, i)`.
type Found = (BTreeMap<(usize, usize), PathBuf>, BTreeMap<(usize, usize), PathBuf>);

/// The part files in `dir`. A file that looks like a part (`sweep.part-*.csv` or
/// `.json`) but is not one a shard writes (`sweep.part-I-of-N` with 0 <= I < N, no
/// leading zeros or signs, N at most [`MAX_MERGE_RUNS`]) is refused, naming it: it
/// is a stray (a renamed copy, or a part of another sharding), never skipped.
fn list_parts(dir: &Path) -> Result<Found> {
    let (mut csv, mut json) = (BTreeMap::new(), BTreeMap::new());
    for e in std::fs::read_dir(dir).map_err(|e| Error::io(dir, "listing", e))? {
        let p = e.map_err(|e| Error::io(dir, "listing", e))?.path();
        let name = p.file_name().unwrap_or_default().to_string_lossy().into_owned();
        let Some(ext) = [".csv", ".json"].into_iter().find(|x| name.starts_with("sweep.part-") && name.ends_with(x))
        else {
            continue;
        };
        let parsed = parse_part_name(&name, ext)
            .filter(|&(i, n)| i < n && n <= MAX_MERGE_RUNS && format!("sweep.part-{i}-of-{n}{ext}") == name);
        let Some((i, n)) = parsed else {
            return Err(refuse(
                &p,
                format!(
                    "is not a part that `sweep --shard I/N` writes (sweep.part-I-of-N{ext} with 0 <= I < N <= \
                     {MAX_MERGE_RUNS}): a stray or renamed file; move it out of the directory"
                ),
            ));
        };
        if ext == ".csv" { &mut csv } else { &mut json }.insert((n, i), p);
    }
    Ok((csv, json))
}

/// Up to four of `names`, then how many more.
fn some_of(names: &[String]) -> String {
    let shown = names.iter().take(4).cloned().collect::<Vec<_>>().join(", ");
    match names.len() {
        0..=4 => shown,
        k => format!("{shown} and {} more", k - 4),
    }
}

fn read_manifest(path: &Path) -> Result<SweepManifest> {
    let text = crate::infile::read_toml_text(path)?;
    // The parser's message may quote a long value of the file: cut as every input's echo.
    let clip = |e: serde_json::Error| crate::scenario::input::clip_message(&e.to_string());
    serde_json::from_str(&text).map_err(|e| refuse(path, format!("not a sweep part manifest ({})", clip(e))))
}

/// What a shard's manifest says about why it has no part file.
fn unfinished(json: Option<&PathBuf>) -> String {
    match json.map(|p| read_manifest(p)) {
        Some(Ok(m)) if m.status != RunStatus::Completed => format!(
            ", its manifest says {} at step {} of {}",
            serde_json::to_value(m.status).ok().and_then(|v| v.as_str().map(str::to_string)).unwrap_or_default(),
            m.steps_completed,
            m.steps_requested
        ),
        _ => String::new(),
    }
}

/// Checks that every part of one sharding is there; returns `n`.
fn complete_set(dir: &Path, found: &Found) -> Result<usize> {
    let (csv, json) = found;
    let ns: BTreeSet<usize> = csv.keys().chain(json.keys()).map(|k| k.0).collect();
    let n = match ns.len() {
        0 => {
            return Err(refuse(dir, "no part files (sweep.part-I-of-N.csv) here; write them with `sweep --shard I/N`"))
        }
        1 => *ns.iter().next().expect("one"),
        _ => {
            // Each sharding's files by name, the smaller shardings (the strays, most often) first.
            let mut by_n: Vec<(usize, Vec<String>)> = ns
                .iter()
                .map(|&k| {
                    let files = csv.iter().chain(json.iter()).filter(|e| e.0 .0 == k);
                    let mut names: Vec<String> =
                        files.map(|e| e.1.file_name().unwrap_or_default().to_string_lossy().into_owned()).collect();
                    names.sort();
                    (k, names)
                })
                .collect();
            by_n.sort_by_key(|(k, names)| (names.len(), *k));
            let said: Vec<String> = by_n.iter().map(|(k, names)| format!("N = {k}: {}", some_of(names))).collect();
            return Err(refuse(
                dir,
                format!("parts of different shardings ({}): keep the parts of one N", said.join("; ")),
            ));
        }
    };
    // At most five described (the manifest read for each), the rest counted.
    let absent = n - csv.len();
    let mut missing: Vec<String> = (0..n)
        .filter(|&i| !csv.contains_key(&(n, i)))
        .take(5)
        .map(|i| format!("{} (shard {i}/{n}{})", part_name(i, n), unfinished(json.get(&(n, i)))))
        .collect();
    if absent > 5 {
        missing.push(format!("and {} more", absent - 5));
    }
    if !missing.is_empty() {
        return Err(refuse(
            dir,
            format!(
                "found {}/{n} parts; missing {}: run `skinswarm sweep SWEEP --shard I/{n} --out DIR` for each",
                n - absent,
                missing.join(", ")
            ),
        ));
    }
    if let Some(i) = (0..n).find(|&i| !json.contains_key(&(n, i))) {
        return Err(refuse(
            &dir.join(part_name(i, n)),
            format!("its manifest {} is missing (the shard writes both)", part_manifest_name(i, n)),
        ));
    }
    Ok(n)
}

/// Checks one part's manifest against its file name and the first part's.
fn check_manifest(path: &Path, m: &SweepManifest, i: usize, n: usize, first: &SweepManifest) -> Result<()> {
    if m.status != RunStatus::Completed {
        return Err(refuse(path, format!("the shard did not complete (status {:?}); rerun it", m.status)));
    }
    if m.shard.as_deref() != Some(&format!("{i}/{n}")) {
        return Err(refuse(
            path,
            format!(
                "holds shard {}, not {i}/{n} as its name says (a copy of another part?)",
                m.shard.as_deref().unwrap_or("none")
            ),
        ));
    }
    // The part and the first one must come from the same input: its text and its recorded hash.
    let another = |what: &str, hash: &str, theirs: &str, first: &str| {
        refuse(path, format!("comes from another {what} ({hash} {theirs}, the first part's is {first})"))
    };
    if m.sweep_hash != first.sweep_hash || m.sweep != first.sweep {
        return Err(another("sweep file", "sweep hash", &m.sweep_hash, &first.sweep_hash));
    }
    if m.base_scenario_hash != first.base_scenario_hash || m.base_scenario != first.base_scenario {
        return Err(another("base scenario", "hash", &m.base_scenario_hash, &first.base_scenario_hash));
    }
    if hash_hex(scenario_hash(&m.base_scenario)) != m.base_scenario_hash {
        return Err(refuse(path, "its base scenario does not match its recorded hash (edited, or another version)"));
    }
    // Counted before listed: a manifest may claim any number of runs.
    let points = match m.sweep.run_count() {
        Some(p) if p <= MAX_MERGE_RUNS && p == m.points => p,
        count => {
            return Err(refuse(
                path,
                format!(
                    "its sweep has {} runs and its `points` says {}: they must agree, and be at most {MAX_MERGE_RUNS}",
                    count.map_or("more than usize::MAX".into(), |c| c.to_string()),
                    m.points
                ),
            ))
        }
    };
    let want: Vec<usize> = (i..points).step_by(n).collect();
    if m.points != points || m.run_indices.as_ref() != Some(&want) {
        return Err(refuse(path, format!("its run indices are not those of shard {i}/{n} of a {points}-run sweep")));
    }
    // What a completed shard's manifest says of its runs must agree with itself
    // (the row checks read the steps: a CT is a step of the run).
    if (m.steps_requested, m.runs_here) != (m.base_scenario.steps, want.len()) {
        return Err(refuse(
            path,
            format!(
                "says {} steps and {} runs here; shard {i}/{n} of this sweep runs {} steps (its base scenario's) and {}",
                m.steps_requested,
                m.runs_here,
                m.base_scenario.steps,
                want.len()
            ),
        ));
    }
    Ok(())
}

/// Parses and checks one part file's rows against its manifest.
fn check_rows<R: PartRow>(path: &Path, i: usize, n: usize, m: &SweepManifest) -> Result<Vec<R>> {
    let text = crate::infile::read_text(path, crate::infile::PART_MAX_BYTES)?;
    let mut lines = text.lines();
    let want = part_header(i, n, m);
    let head = lines.next().unwrap_or_default();
    if head != want {
        return Err(refuse(
            path,
            format!(
                "its first line is `{head}`, expected `{want}` (from its manifest): a copy of another part, or the \
                 rows of another sweep?"
            ),
        ));
    }
    let cols = format!("index,{}", R::header(&m.sweep));
    let got = lines.next().unwrap_or_default();
    if got != cols {
        return Err(refuse(path, format!("its columns are `{got}`, expected `{cols}`")));
    }
    let points = R::points(&m.sweep).unwrap_or_default();
    let expected = m.run_indices.as_deref().unwrap_or_default();
    let mut rows = Vec::with_capacity(expected.len());
    for (k, l) in lines.enumerate() {
        let row = R::parse(l, m.steps_requested).map_err(|p| refuse(path, format!("row {}: {p}", k + 1)))?;
        let Some(&idx) = expected.get(k) else {
            return Err(refuse(path, format!("row {}: more rows than the shard's {} runs", k + 1, expected.len())));
        };
        if row.index() != idx {
            return Err(refuse(path, format!("row {}: run index {}, expected {idx}", k + 1, row.index())));
        }
        let Some(p) = points.get(idx) else {
            return Err(refuse(path, format!("row {}: run index {idx} is not a run of this sweep", k + 1)));
        };
        if let Some(d) = row.mismatch(p) {
            return Err(refuse(path, format!("row {} (run {idx}): {d}", k + 1)));
        }
        rows.push(row);
    }
    if rows.len() != expected.len() {
        return Err(refuse(path, format!("holds {} rows; shard {i}/{n} has {} runs", rows.len(), expected.len())));
    }
    // Rows in range may still have been edited: the bytes must be those the shard wrote.
    let digest = rows_digest(text.as_bytes());
    match m.rows_digest.as_deref() {
        Some(d) if d == digest => Ok(rows),
        Some(d) => Err(refuse(
            path,
            format!(
                "its bytes are not those its shard wrote (the manifest's rows_digest is {d}, the file's {digest}): \
                 edited or replaced after the shard ran; rerun `sweep --shard {i}/{n}`"
            ),
        )),
        None => Err(refuse(
            path,
            format!(
                "its manifest {} records no rows_digest (written before parts carried one, or edited): rerun \
                 `sweep --shard {i}/{n}`",
                part_manifest_name(i, n)
            ),
        )),
    }
}

/// One row `index,delta_d,f_scale_factor,seed,<final metrics>` with every
/// metric in its range ([`Finals::parse`]: LQI in [0, 1], CT `never` or a step in 1..=`steps`, ...).
fn parse_row(l: &str, steps: u32) -> std::result::Result<SweepRow, String> {
    let f: Vec<&str> = l.split(',').collect();
    let want = 4 + crate::sweep::finals::FINALS_COLUMNS;
    if f.len() != want {
        return Err(format!("`{l}` has {} columns, expected {want}", f.len()));
    }
    let bad = |what: &str, v: &str| format!("{what} `{v}` is not valid");
    let finals = Finals::parse(&f[4..], steps)?;
    let (lqi, ct) = (finals.last.lqi, finals.ct);
    Ok(SweepRow {
        point: SweepPoint {
            index: f[0].parse().map_err(|_| bad("index", f[0]))?,
            delta_d: f[1].parse().map_err(|_| bad("delta_d", f[1]))?,
            f_scale_factor: f[2].parse().map_err(|_| bad("f_scale_factor", f[2]))?,
            seed: f[3].parse().map_err(|_| bad("seed", f[3]))?,
        },
        lqi,
        ct,
        finals,
    })
}

/// A build field of a part's manifest (one of [`BUILD_FIELDS`]).
fn build_field<'a>(m: &'a SweepManifest, field: &str) -> &'a str {
    match field {
        "git_commit" => &m.git_commit,
        "crate_version" => &m.crate_version,
        _ => &m.backend,
    }
}

/// The build fields the parts differ in, each described (its values and the parts holding them).
fn build_differences(parts: &[(String, SweepManifest)]) -> Vec<(&'static str, String)> {
    let mut out = Vec::new();
    for field in BUILD_FIELDS {
        let mut by_value: BTreeMap<&str, Vec<String>> = BTreeMap::new();
        for (name, m) in parts {
            by_value.entry(build_field(m, field)).or_default().push(name.clone());
        }
        if by_value.len() > 1 {
            let says: Vec<String> = by_value.iter().map(|(v, names)| format!("`{v}` in {}", some_of(names))).collect();
            out.push((field, format!("{field} differs: {}", says.join("; "))));
        }
    }
    out
}

/// Refuses parts of different builds unless `allow_mixed`; returns the fields they differ in.
fn check_builds(dir: &Path, parts: &[(String, SweepManifest)], allow_mixed: bool) -> Result<Vec<String>> {
    let diffs = build_differences(parts);
    if !diffs.is_empty() && !allow_mixed {
        let said: Vec<String> = diffs.iter().map(|d| d.1.clone()).collect();
        return Err(refuse(
            dir,
            format!(
                "parts of different builds ({}); rerun the odd parts with one build, or pass --allow-mixed to merge \
                 them and record the mix in sweep.json",
                said.join("; ")
            ),
        ));
    }
    Ok(diffs.into_iter().map(|d| d.0.to_string()).collect())
}

/// The merged `sweep.json`: the first part's origin, every part's backend and time,
/// each part's build and the build fields they differ in (`mixed`).
fn merged_manifest(parts: &[(String, SweepManifest)], mixed: Vec<String>) -> SweepManifest {
    let mut m = parts[0].1.clone();
    let backends: BTreeSet<&str> = parts.iter().map(|p| p.1.backend.as_str()).collect();
    let threads: BTreeSet<Option<usize>> = parts.iter().map(|p| p.1.threads).collect();
    m.backend = backends.into_iter().collect::<Vec<_>>().join(",");
    m.threads = if threads.len() == 1 { m.threads } else { None };
    m.wall_time_s = parts.iter().map(|p| p.1.wall_time_s).sum();
    m.runs_here = m.points;
    m.shard = None;
    m.run_indices = None;
    m.parts = parts.iter().map(|p| p.0.clone()).collect();
    m.part_builds = parts
        .iter()
        .map(|(part, p)| PartBuild {
            part: part.clone(),
            backend: p.backend.clone(),
            crate_version: p.crate_version.clone(),
            git_commit: p.git_commit.clone(),
            rows_digest: p.rows_digest.clone(),
        })
        .collect();
    m.rows_digest = None;
    m.mixed = mixed;
    m.crate_version = env!("CARGO_PKG_VERSION").to_string();
    m.git_commit = env!("SKINSWARM_GIT_COMMIT").to_string();
    m
}

/// Reads every part in `dir`, checks that the shards are complete, of one
/// sweep, of one build (unless `allow_mixed`), unedited and well formed, and
/// writes the same outputs as an unsharded sweep (`sweep.json` included).
/// Returns the number of runs and the build fields the parts differ in (empty
/// unless `allow_mixed`).
pub fn merge(dir: &Path, allow_mixed: bool) -> Result<(usize, Vec<String>)> {
    let found = list_parts(dir)?;
    let n = complete_set(dir, &found)?;
    let first = read_manifest(&found.1[&(n, 0)])?;
    match first.sweep {
        SweepSpec::Robustness(_) => merge_rows::<SweepRow>(dir, &found, n, allow_mixed, write_outputs),
        SweepSpec::Fronts(_) => merge_rows::<FrontsRow>(dir, &found, n, allow_mixed, write_fronts_outputs),
        SweepSpec::General(spec) => {
            merge_rows::<PlanRow>(dir, &found, n, allow_mixed, |rows: &mut [PlanRow], d: &Path| {
                write_plan_outputs(&spec.keys, rows, d)
            })
        }
    }
}

/// [`merge`] of the parts of a sweep whose rows are `R`, written by `write`.
fn merge_rows<R: PartRow>(
    dir: &Path,
    found: &Found,
    n: usize,
    allow_mixed: bool,
    write: impl FnOnce(&mut [R], &Path) -> Result<()>,
) -> Result<(usize, Vec<String>)> {
    let mut manifests: Vec<(String, SweepManifest)> = Vec::new();
    for i in 0..n {
        let json = &found.1[&(n, i)];
        let m = read_manifest(json)?;
        check_manifest(json, &m, i, n, manifests.first().map_or(&m, |f| &f.1))?;
        manifests.push((part_name(i, n), m));
    }
    let mixed = check_builds(dir, &manifests, allow_mixed)?;
    let mut rows = Vec::new();
    for (i, (_, m)) in manifests.iter().enumerate() {
        rows.extend(check_rows::<R>(&found.0[&(n, i)], i, n, m)?);
    }
    write(&mut rows, dir)?;
    merged_manifest(&manifests, mixed.clone()).write(dir, "sweep.json")?;
    Ok((rows.len(), mixed))
}
