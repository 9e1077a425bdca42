//! Keys of a scenario document: the line that sets a key, `--set key[i]=value`
//! applied to the document, partial documents (overlays) parsed.

use std::path::{Path, PathBuf};

use super::input;
use super::Scenario;
use crate::error::{Error, Result};

/// Parses a (partial) scenario document: checked against the scenario's keys
/// and types first, so that an error carries the file's line and column.
pub(super) fn parse_partial(text: &str, path: &Path) -> Result<toml::Table> {
    let parse_err = |e: toml::de::Error| Error::Parse {
        path: path.to_path_buf(),
        message: input::clip_message(e.to_string().trim_end()),
    };
    let _: Scenario = toml::from_str(text).map_err(parse_err)?;
    toml::from_str(text).map_err(parse_err)
}

/// Adds the line of the offending key to a range error on a key of the file.
pub(crate) fn with_line(e: Error, text: &str) -> Error {
    match e {
        // Errors on command-line values (`--set (over FILE)`, `--steps (over FILE)`) get no line.
        Error::Invalid { path, key, value, allowed } if !path.to_string_lossy().starts_with("--") => {
            let path = match key_line(text, &key) {
                Some(line) => PathBuf::from(format!("{}:{line}", path.display())),
                None => path,
            };
            Error::Invalid { path, key, value, allowed }
        }
        other => other,
    }
}

/// Line (1-based) where the dotted `key` (array indices ignored) is assigned in
/// `text`: under its `[table]` header, or as a dotted key at the top.
pub fn key_line(text: &str, key: &str) -> Option<usize> {
    let key: String = key.split('[').next().unwrap_or(key).to_string();
    let (table, leaf) = match key.rsplit_once('.') {
        Some((t, l)) => (t.to_string(), l.to_string()),
        None => (String::new(), key.clone()),
    };
    let mut current = String::new();
    for (n, raw) in text.lines().enumerate() {
        let line = raw.trim();
        if let Some(h) = line.strip_prefix('[') {
            current = h.trim_start_matches('[').split(']').next().unwrap_or("").trim().to_string();
            continue;
        }
        let Some((lhs, _)) = line.split_once('=') else { continue };
        let lhs = lhs.trim().trim_matches('"');
        let full = if current.is_empty() { lhs.to_string() } else { format!("{current}.{lhs}") };
        if full == key || (current == table && lhs == leaf) {
            return Some(n + 1);
        }
    }
    None
}

/// One step of a dotted override key: a table key or an array index.
enum KeyPart<'a> {
    Key(&'a str),
    Index(usize),
}

fn parse_key(key: &str) -> std::result::Result<Vec<KeyPart<'_>>, String> {
    let mut parts = Vec::new();
    for seg in key.split('.') {
        let (name, mut rest) = match seg.find('[') {
            Some(i) => (&seg[..i], &seg[i..]),
            None => (seg, ""),
        };
        if name.is_empty() {
            return Err(format!("empty key segment in `{key}`"));
        }
        parts.push(KeyPart::Key(name));
        while !rest.is_empty() {
            let close = rest.find(']').ok_or_else(|| format!("unclosed `[` in `{key}`"))?;
            let idx = rest[1..close]
                .parse::<usize>()
                .map_err(|_| format!("array index in `{key}` must be a non-negative integer"))?;
            parts.push(KeyPart::Index(idx));
            rest = &rest[close + 1..];
            if !rest.is_empty() && !rest.starts_with('[') {
                return Err(format!("unexpected `{rest}` in `{key}`"));
            }
        }
    }
    Ok(parts)
}

/// Applies `key=value` to `table`, checking the key against the reference
/// (default) scenario; returns the key.
pub(crate) fn apply_override(table: &mut toml::Table, reference: &toml::Table, arg: &str) -> Result<String> {
    let err = |message: String| Error::Override { arg: arg.to_string(), message };
    let (key, raw) =
        arg.split_once('=').ok_or_else(|| err("expected key=value, for example defense.v_max=8".into()))?;
    let key = key.trim();
    let raw = raw.trim();
    let value = match toml::from_str::<toml::Table>(&format!("v = {raw}")) {
        Ok(mut t) => t.remove("v").expect("parsed table has the key"),
        // A bare word is taken as a string, so `model=traditional` works without quotes.
        Err(_) => toml::Value::String(raw.to_string()),
    };
    let parts = parse_key(key).map_err(err)?;
    check_key(reference, &parts).map_err(err)?;
    insert_value(table, reference, &parts, value).map_err(err)?;
    Ok(key.to_string())
}

/// Checks the key `parts` against the reference (default) scenario: every name
/// a key there, every index into an array.
fn check_key(reference: &toml::Table, parts: &[KeyPart<'_>]) -> std::result::Result<(), String> {
    let mut refv = reference;
    let mut ref_item: Option<&toml::Value> = None;
    for (n, part) in parts.iter().enumerate() {
        match part {
            KeyPart::Key(k) => {
                let t = match ref_item {
                    None => refv,
                    Some(toml::Value::Table(t)) => t,
                    Some(_) => return Err(format!("`{}` is not a table", key_prefix(parts, n))),
                };
                let item = t.get(*k).ok_or_else(|| {
                    let known: Vec<&str> = t.keys().map(String::as_str).collect();
                    format!("unknown key `{k}`; known keys here: {}", known.join(", "))
                })?;
                refv = t;
                ref_item = Some(item);
            }
            KeyPart::Index(i) => match ref_item {
                Some(toml::Value::Array(a)) => {
                    // Arrays of fixed length (per-class values) are checked; open-ended ones (waypoints, snapshots) are not.
                    if let Some(first) = a.first() {
                        ref_item = Some(a.get(*i).unwrap_or(first));
                    }
                }
                _ => return Err(format!("`{}` is not an array", key_prefix(parts, n))),
            },
        }
    }
    Ok(())
}

/// Puts `value` at the key `parts` of the document, creating the tables (and
/// the reference's arrays) on the way.
fn insert_value(
    table: &mut toml::Table,
    reference: &toml::Table,
    parts: &[KeyPart<'_>],
    value: toml::Value,
) -> std::result::Result<(), String> {
    let mut slot: &mut toml::Value = match &parts[0] {
        KeyPart::Key(k) => {
            if parts.len() == 1 {
                table.insert((*k).to_string(), value);
                return Ok(());
            }
            let fill = match &parts[1] {
                KeyPart::Key(_) => toml::Value::Table(Default::default()),
                KeyPart::Index(_) => reference.get(*k).cloned().unwrap_or(toml::Value::Array(vec![])),
            };
            table.entry((*k).to_string()).or_insert(fill)
        }
        KeyPart::Index(_) => unreachable!("a key starts with a name"),
    };
    let mut ref_slot: Option<&toml::Value> = reference.get(match &parts[0] {
        KeyPart::Key(k) => *k,
        KeyPart::Index(_) => unreachable!(),
    });
    for (n, part) in parts.iter().enumerate().skip(1) {
        let last = n + 1 == parts.len();
        match part {
            KeyPart::Key(k) => {
                let t = slot
                    .as_table_mut()
                    .ok_or_else(|| format!("`{}` is not a table in the file", key_prefix(parts, n)))?;
                ref_slot = ref_slot.and_then(|r| r.get(*k));
                if last {
                    t.insert((*k).to_string(), value);
                    return Ok(());
                }
                let fill = ref_slot.cloned().unwrap_or(toml::Value::Table(Default::default()));
                slot = t.entry((*k).to_string()).or_insert(fill);
            }
            KeyPart::Index(i) => {
                let a = slot
                    .as_array_mut()
                    .ok_or_else(|| format!("`{}` is not an array in the file", key_prefix(parts, n)))?;
                ref_slot = ref_slot.and_then(|r| r.get(*i));
                if *i >= a.len() {
                    return Err(format!(
                        "index {i} is past the end of `{}` (length {})",
                        key_prefix(parts, n),
                        a.len()
                    ));
                }
                if last {
                    a[*i] = value;
                    return Ok(());
                }
                slot = &mut a[*i];
            }
        }
    }
    unreachable!("the loop returns at the last key part")
}

/// Cuts the echoed argument and message of an override error.
pub(super) fn clip_override(e: Error) -> Error {
    match e {
        Error::Override { arg, message } => {
            Error::Override { arg: input::clip_line(&arg), message: input::clip_message(&message) }
        }
        other => other,
    }
}

fn key_prefix(parts: &[KeyPart<'_>], n: usize) -> String {
    let mut s = String::new();
    for p in &parts[..n] {
        match p {
            KeyPart::Key(k) => {
                if !s.is_empty() {
                    s.push('.');
                }
                s.push_str(k);
            }
            KeyPart::Index(i) => s.push_str(&format!("[{i}]")),
        }
    }
    s
}

/// The value at the dotted `key` (with array indices) of `table`, if it has one.
pub fn value_at(table: &toml::Table, key: &str) -> Option<toml::Value> {
    let parts = parse_key(key).ok()?;
    let mut cur: Option<&toml::Value> = None;
    for part in &parts {
        cur = match (part, cur) {
            (KeyPart::Key(k), None) => table.get(*k),
            (KeyPart::Key(k), Some(v)) => v.get(*k),
            (KeyPart::Index(i), Some(v)) => v.get(*i),
            (KeyPart::Index(_), None) => None,
        };
        cur?;
    }
    cur.cloned()
}
