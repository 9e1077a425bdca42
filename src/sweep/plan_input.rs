//! The runs of a general sweep file ([`super::plan`]): its `[grid]`,
//! `[points]` file or `[sample]` design read into keys, runs and, per run,
//! the `--set` value of each key and the file and line that gave it.

use std::path::{Path, PathBuf};

use super::design;
use super::plan::{PlanFile, PlanForm, PlanRun, SampleMethod, SampleSpec};
use crate::error::{Error, Result};
use crate::scenario::Scenario;

/// The most runs a sampled design may have.
pub const MAX_SAMPLE: usize = 100_000;

/// Where a run's values come from, for messages, and what `--set` gets.
pub(super) struct Located {
    /// Per key, the text given to `--set key=...`.
    pub sets: Vec<String>,
    /// Per key, the file and line of its value.
    pub keys: Vec<PathBuf>,
    /// The file and line of the run as a whole.
    pub run: PathBuf,
}

/// The runs of a sweep file.
pub(super) struct Design {
    /// The form.
    pub form: PlanForm,
    /// The keys as written.
    pub keys: Vec<String>,
    /// Every run.
    pub runs: Vec<PlanRun>,
    /// Per run, its origin and `--set` values.
    pub located: Vec<Located>,
    /// The points file's bytes (hashed with the sweep file's), empty otherwise.
    pub extra_bytes: Vec<u8>,
    /// Per key of a sampled design, the ends of its range as `--set` takes them (empty otherwise).
    pub range_ends: Vec<(String, String)>,
}

/// `path:LINE` where `key` is set in `text` under the table `table` (None: at
/// the top, before any table), else `path` alone.
pub(super) fn at_line(path: &Path, text: &str, table: Option<&str>, key: &str) -> PathBuf {
    let want = table.unwrap_or("");
    let mut current = String::new();
    for (n, raw) in text.lines().enumerate() {
        let line = raw.trim();
        if let Some(h) = line.strip_prefix('[') {
            current = h.trim_start_matches('[').split(']').next().unwrap_or("").trim().to_string();
            if table.is_some_and(|t| t == current) && key.is_empty() {
                return PathBuf::from(format!("{}:{}", path.display(), n + 1));
            }
            continue;
        }
        let Some((lhs, _)) = line.split_once('=') else { continue };
        let lhs = lhs.trim();
        let lhs = lhs.strip_prefix('"').and_then(|l| l.strip_suffix('"')).unwrap_or(lhs);
        if current == want && lhs == key {
            return PathBuf::from(format!("{}:{}", path.display(), n + 1));
        }
    }
    path.to_path_buf()
}

fn refuse(path: PathBuf, key: &str, message: impl Into<String>) -> Error {
    Error::SweepKey { path, key: key.to_string(), message: message.into() }
}

/// A grid value as `sweep.csv` writes it (a string without quotes) and as `--set` takes it (TOML).
fn value_texts(v: &toml::Value) -> (String, String) {
    match v {
        toml::Value::String(s) => (s.clone(), toml::Value::String(s.clone()).to_string()),
        other => (other.to_string(), other.to_string()),
    }
}

/// The seeds of the file (`seeds`, else the scenario's seed), with their line.
fn seeds_of(file: &PlanFile, path: &Path, text: &str, base: &Scenario) -> Result<(Vec<u64>, PathBuf)> {
    let at = at_line(path, text, None, "seeds");
    match &file.seeds {
        Some(s) if s.is_empty() => {
            Err(refuse(at, "seeds", "an empty list: give at least one seed, or leave `seeds` out"))
        }
        Some(s) => match s.iter().enumerate().find(|(i, x)| s[..*i].contains(x)) {
            Some((_, x)) => Err(refuse(at, "seeds", format!("seed {x} is given twice: every run is made once"))),
            None => Ok((s.clone(), at)),
        },
        None => Ok((vec![base.seed], at)),
    }
}

/// Checks that a key is not the seed (which has its own column).
fn check_key_name(key: &str, at: &Path) -> Result<()> {
    if key.trim() == "seed" {
        return Err(refuse(
            at.to_path_buf(),
            key,
            "the seed is not a key of the design: give `seeds = [...]` (or a `seed` column in a points file)",
        ));
    }
    if key.trim().is_empty() || key != key.trim() {
        return Err(refuse(at.to_path_buf(), key, "a key is a dotted scenario key without spaces, e.g. defense.v_max"));
    }
    Ok(())
}

/// Reads the design of `file` (the sweep file `path` with text `text`; `base`
/// the scenario before any run's keys).
pub(super) fn read_design(file: &PlanFile, path: &Path, text: &str, base: &Scenario) -> Result<Design> {
    let forms = [file.grid.is_some(), file.points.is_some(), file.sample.is_some()];
    if forms.iter().filter(|&&f| f).count() != 1 {
        return Err(refuse(
            path.to_path_buf(),
            "grid / points / sample",
            "a sweep file has exactly one of `[grid]`, `[points]` and `[sample]`",
        ));
    }
    if let Some(g) = &file.grid {
        grid(g, file, path, text, base)
    } else if let Some(p) = &file.points {
        points(&p.file, file, path, text, base)
    } else {
        sample(file.sample.as_ref().expect("one form"), file, path, text, base)
    }
}

/// The keys of a table in the order the file writes them.
fn keys_in_file_order(t: &toml::Table, path: &Path, text: &str, table: &str) -> Vec<(String, PathBuf)> {
    let mut keys: Vec<(usize, String, PathBuf)> = t
        .keys()
        .map(|k| {
            let at = at_line(path, text, Some(table), k);
            let line = at.to_string_lossy().rsplit(':').next().and_then(|l| l.parse().ok()).unwrap_or(usize::MAX);
            (line, k.clone(), at)
        })
        .collect();
    keys.sort();
    keys.into_iter().map(|(_, k, at)| (k, at)).collect()
}

/// One key of a grid: its name, where the file sets it, its values (as written, as `--set` takes them).
struct Axis {
    key: String,
    at: PathBuf,
    values: Vec<(String, String)>,
}

fn grid(g: &toml::Table, file: &PlanFile, path: &Path, text: &str, base: &Scenario) -> Result<Design> {
    if g.is_empty() {
        return Err(refuse(
            at_line(path, text, Some("grid"), ""),
            "grid",
            "no keys: give at least one `\"key\" = [values]`",
        ));
    }
    let (seeds, _) = seeds_of(file, path, text, base)?;
    let mut axes: Vec<Axis> = Vec::new();
    for (k, at) in keys_in_file_order(g, path, text, "grid") {
        check_key_name(&k, &at)?;
        let vals: Vec<(String, String)> = match &g[&k] {
            toml::Value::Array(a) if !a.is_empty() => a.iter().map(value_texts).collect(),
            toml::Value::Array(_) => return Err(refuse(at, &k, "an empty list of values")),
            other => {
                return Err(refuse(
                    at,
                    &k,
                    format!("`{other}` is not a list: write `\"{k}\" = [{other}]` for one value"),
                ))
            }
        };
        if let Some((_, v)) = vals.iter().enumerate().find(|(i, v)| vals[..*i].iter().any(|w| w.0 == v.0)) {
            return Err(refuse(at, &k, format!("the value {} is given twice: every point is made once", v.0)));
        }
        axes.push(Axis { key: k, at, values: vals });
    }
    let keys: Vec<String> = axes.iter().map(|a| a.key.clone()).collect();
    let total = axes.iter().map(|a| a.values.len()).product::<usize>() * seeds.len();
    let mut runs = Vec::with_capacity(total);
    let mut located = Vec::with_capacity(total);
    let grid_at = at_line(path, text, Some("grid"), "");
    for i in 0..total / seeds.len() {
        // Mixed radix, the first key outermost.
        let mut rest = i;
        let mut pick = vec![0; axes.len()];
        for (j, a) in axes.iter().enumerate().rev() {
            pick[j] = rest % a.values.len();
            rest /= a.values.len();
        }
        for &seed in &seeds {
            let values = axes.iter().zip(&pick).map(|(a, &p)| a.values[p].0.clone()).collect();
            let sets = axes.iter().zip(&pick).map(|(a, &p)| a.values[p].1.clone()).collect();
            runs.push(PlanRun { index: runs.len(), values, seed });
            let key_at = axes.iter().map(|a| a.at.clone()).collect();
            located.push(Located { sets, keys: key_at, run: grid_at.clone() });
        }
    }
    Ok(Design { form: PlanForm::Grid, keys, runs, located, extra_bytes: Vec::new(), range_ends: Vec::new() })
}

/// Splits one CSV line into trimmed cells (RFC 4180 quotes, no line breaks inside).
pub(super) fn split_csv(line: &str) -> std::result::Result<Vec<String>, String> {
    let mut cells = Vec::new();
    let mut cur = String::new();
    let mut chars = line.chars().peekable();
    let mut quoted = false;
    let mut was_quoted = false;
    while let Some(c) = chars.next() {
        match (quoted, c) {
            (true, '"') if chars.peek() == Some(&'"') => {
                cur.push('"');
                chars.next();
            }
            (true, '"') => quoted = false,
            (true, c) => cur.push(c),
            (false, '"') if cur.trim().is_empty() => {
                cur.clear();
                quoted = true;
                was_quoted = true;
            }
            (false, ',') => {
                cells.push(if was_quoted {
                    std::mem::take(&mut cur)
                } else {
                    std::mem::take(&mut cur).trim().to_string()
                });
                was_quoted = false;
            }
            (false, c) => {
                if was_quoted && !c.is_whitespace() {
                    return Err("text after a closing quote".into());
                }
                cur.push(c);
            }
        }
    }
    if quoted {
        return Err("an unclosed quote".into());
    }
    cells.push(if was_quoted { cur } else { cur.trim().to_string() });
    Ok(cells)
}

fn points(rel: &Path, file: &PlanFile, path: &Path, text: &str, base: &Scenario) -> Result<Design> {
    let dir = path.parent().unwrap_or(Path::new("."));
    let p = dir.join(rel);
    let file_at = at_line(path, text, Some("points"), "file");
    let bytes =
        std::fs::read(&p).map_err(|e| refuse(file_at.clone(), "points.file", format!("{}: {e}", p.display())))?;
    let csv = String::from_utf8(bytes.clone())
        .map_err(|_| refuse(file_at.clone(), "points.file", format!("{} is not UTF-8 text", p.display())))?;
    let line_at = |n: usize| PathBuf::from(format!("{}:{n}", p.display()));
    let mut lines = csv
        .lines()
        .enumerate()
        .map(|(n, l)| (n + 1, l))
        .filter(|(_, l)| !l.trim().is_empty() && !l.trim_start().starts_with('#'));
    let Some((hn, head)) = lines.next() else {
        return Err(refuse(
            line_at(1),
            "header",
            "an empty points file: give a header of keys (and `seed`), then a point per line",
        ));
    };
    let header = split_csv(head).map_err(|m| refuse(line_at(hn), "header", m))?;
    let seed_col = header.iter().position(|h| h == "seed");
    let keys: Vec<String> = header.iter().filter(|h| *h != "seed").cloned().collect();
    if keys.is_empty() {
        return Err(refuse(line_at(hn), "header", "no key columns: name at least one scenario key"));
    }
    for (j, k) in header.iter().enumerate() {
        if k != "seed" {
            check_key_name(k, &line_at(hn))?;
        }
        if header[..j].contains(k) {
            return Err(refuse(line_at(hn), k, "a column named twice"));
        }
    }
    let (seeds, _) = match (seed_col, &file.seeds) {
        (Some(_), Some(_)) => {
            return Err(refuse(
                at_line(path, text, None, "seeds"),
                "seeds",
                format!("{} has a `seed` column: give the seeds there or in `seeds`, not both", p.display()),
            ))
        }
        _ => seeds_of(file, path, text, base)?,
    };
    let mut runs = Vec::new();
    let mut located = Vec::new();
    for (n, l) in lines {
        let cells = split_csv(l).map_err(|m| refuse(line_at(n), "row", m))?;
        if cells.len() != header.len() {
            return Err(refuse(line_at(n), "row", format!("{} cells, the header has {}", cells.len(), header.len())));
        }
        if let Some((j, _)) = cells.iter().enumerate().find(|(_, c)| c.is_empty()) {
            return Err(refuse(line_at(n), &header[j], "an empty cell: every point gives every key a value"));
        }
        let row_seeds = match seed_col {
            Some(c) => vec![cells[c].parse::<u64>().map_err(|_| {
                refuse(
                    line_at(n),
                    "seed",
                    format!("`{}` is not a seed (an integer in 0..=18446744073709551615)", cells[c]),
                )
            })?],
            None => seeds.clone(),
        };
        let values: Vec<String> =
            cells.iter().enumerate().filter(|(j, _)| Some(*j) != seed_col).map(|(_, c)| c.clone()).collect();
        for seed in row_seeds {
            runs.push(PlanRun { index: runs.len(), values: values.clone(), seed });
            located.push(Located { sets: values.clone(), keys: vec![line_at(n); keys.len()], run: line_at(n) });
        }
    }
    if runs.is_empty() {
        return Err(refuse(line_at(hn), "rows", "no points under the header"));
    }
    Ok(Design { form: PlanForm::Points, keys, runs, located, extra_bytes: bytes, range_ends: Vec::new() })
}

/// One key's sampling range: `[low, high]`, integers when the key is.
struct Range1 {
    lo: f64,
    hi: f64,
    integer: bool,
}

impl Range1 {
    /// An end of the range as `--set` takes it.
    fn end(&self, x: f64) -> String {
        if self.integer {
            format!("{}", x as i64)
        } else {
            format!("{:?}", x as f32)
        }
    }
}

fn range_of(key: &str, v: &toml::Value, at: &Path, base_table: &toml::Table) -> Result<Range1> {
    let integer = matches!(crate::scenario::value_at(base_table, key), Some(toml::Value::Integer(_)));
    let bad = |m: &str| refuse(at.to_path_buf(), key, m.to_string());
    let Some(a) = v.as_array().filter(|a| a.len() == 2) else {
        return Err(bad("a range is `[low, high]`"));
    };
    let num = |x: &toml::Value| match x {
        toml::Value::Integer(i) => Some(*i as f64),
        toml::Value::Float(f) if !integer => Some(*f),
        _ => None,
    };
    let (Some(lo), Some(hi)) = (num(&a[0]), num(&a[1])) else {
        return Err(bad(if integer {
            "the key is an integer: give integer ends `[low, high]`"
        } else {
            "a range is two numbers `[low, high]`"
        }));
    };
    if !(lo.is_finite() && hi.is_finite() && lo < hi) {
        return Err(bad("a range `[low, high]` with finite low < high"));
    }
    Ok(Range1 { lo, hi, integer })
}

/// The value of coordinate `u` in [0, 1) within range `r`, as written: an
/// integer for an integer key, else the nearest `f32` (the scenario's floats
/// are `f32`), kept within the range, in its shortest round-trip form.
fn place(u: f64, r: &Range1) -> String {
    if r.integer {
        let span = r.hi - r.lo + 1.0;
        let v = (r.lo + (u * span).floor()).min(r.hi);
        format!("{}", v as i64)
    } else {
        let v = ((r.lo + u * (r.hi - r.lo)) as f32).clamp(r.lo as f32, r.hi as f32);
        format!("{v:?}")
    }
}

fn sample(s: &SampleSpec, file: &PlanFile, path: &Path, text: &str, base: &Scenario) -> Result<Design> {
    let at_sample = |k: &str| at_line(path, text, Some("sample"), k);
    if !(1..=MAX_SAMPLE).contains(&s.n) {
        return Err(refuse(at_sample("n"), "sample.n", format!("{}: allowed 1..={MAX_SAMPLE} points", s.n)));
    }
    if s.ranges.is_empty() {
        return Err(refuse(
            at_sample("ranges"),
            "sample.ranges",
            "no keys: give `[sample.ranges]` with `\"key\" = [low, high]`",
        ));
    }
    let base_table = toml::Table::try_from(base).expect("a scenario serializes to TOML");
    let mut keys = Vec::new();
    let mut key_at = Vec::new();
    let mut ranges = Vec::new();
    for (k, at) in keys_in_file_order(&s.ranges, path, text, "sample.ranges") {
        check_key_name(&k, &at)?;
        ranges.push(range_of(&k, &s.ranges[&k], &at, &base_table)?);
        keys.push(k);
        key_at.push(at);
    }
    if s.method == SampleMethod::Sobol && keys.len() > design::SOBOL_MAX_DIMS {
        return Err(refuse(
            at_sample("method"),
            "sample.method",
            format!(
                "sobol takes at most {} keys here ({} given); use lhs or random",
                design::SOBOL_MAX_DIMS,
                keys.len()
            ),
        ));
    }
    let unit = match s.method {
        SampleMethod::Lhs => design::lhs(s.n, keys.len(), s.seed),
        SampleMethod::Sobol => design::sobol(s.n, keys.len(), s.seed),
        SampleMethod::Random => design::random(s.n, keys.len(), s.seed),
    };
    let (seeds, _) = seeds_of(file, path, text, base)?;
    let mut runs = Vec::with_capacity(s.n * seeds.len());
    let mut located = Vec::with_capacity(s.n * seeds.len());
    let run_at = at_line(path, text, Some("sample"), "");
    for u in &unit {
        let values: Vec<String> = u.iter().zip(&ranges).map(|(&x, r)| place(x, r)).collect();
        for &seed in &seeds {
            runs.push(PlanRun { index: runs.len(), values: values.clone(), seed });
            located.push(Located { sets: values.clone(), keys: key_at.clone(), run: run_at.clone() });
        }
    }
    let range_ends = ranges.iter().map(|r| (r.end(r.lo), r.end(r.hi))).collect();
    Ok(Design { form: PlanForm::Sample, keys, runs, located, extra_bytes: Vec::new(), range_ends })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn csv_cells_split_with_quotes() {
        assert_eq!(split_csv(" a , 1.5,\"x, \"\"y\"\"\"").unwrap(), vec!["a", "1.5", "x, \"y\""]);
        assert!(split_csv("\"open").is_err());
    }

    #[test]
    fn lines_of_keys_in_tables() {
        let text = "scenario = \"a.toml\"\nseeds = [1]\n[grid]\n\"defense.v_max\" = [1.0]\nresponse.k = [2]\n";
        let p = Path::new("s.toml");
        assert_eq!(at_line(p, text, None, "seeds"), PathBuf::from("s.toml:2"));
        assert_eq!(at_line(p, text, Some("grid"), "defense.v_max"), PathBuf::from("s.toml:4"));
        assert_eq!(at_line(p, text, Some("grid"), ""), PathBuf::from("s.toml:3"));
    }

    #[test]
    fn placed_values_stay_in_their_range() {
        let f = Range1 { lo: 0.1, hi: 0.3, integer: false };
        for u in [0.0, 0.5, 0.999_999_999] {
            let v: f32 = place(u, &f).parse().unwrap();
            assert!((0.1f32..=0.3f32).contains(&v), "{v}");
        }
        let i = Range1 { lo: 2.0, hi: 4.0, integer: true };
        let got: Vec<String> = [0.0, 0.34, 0.67, 0.999].iter().map(|&u| place(u, &i)).collect();
        assert_eq!(got, ["2", "3", "4", "4"]);
    }
}
