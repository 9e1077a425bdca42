//! Overlays: partial scenario files merged over a scenario before `--set`
//! (`run`, `validate`, `sweep` and `fit` take `--overlay FILE`, repeatable).
//!
//! An overlay holds any subset of a scenario's keys, checked against the
//! scenario's keys and types like a scenario file. Tables merge key by key;
//! any other value (numbers, strings, whole arrays) replaces the value below
//! it. Overlays apply in the order given, so a later one wins; `--set`
//! overrides apply after all of them. `skinswarm fit` writes its result as
//! an overlay (`best.toml`), and `scenarios/overlays/paper_fit.toml` is one.

use std::path::{Path, PathBuf};

use crate::error::Error;
use crate::scenario::{key_line, with_line};

/// Merges `over` into `base`: tables recursively, every other value replaced.
pub fn merge(base: &mut toml::Table, over: toml::Table) {
    for (k, v) in over {
        match (base.get_mut(&k), v) {
            (Some(toml::Value::Table(b)), toml::Value::Table(o)) => merge(b, o),
            (_, v) => {
                base.insert(k, v);
            }
        }
    }
}

/// Names the file (and line) that set the key of a range error: the last
/// overlay that holds the key, else the scenario file. Errors on `--set`
/// keys and other errors pass unchanged.
pub fn attribute(e: Error, path: &Path, text: &str, layers: &[(&Path, String)]) -> Error {
    let Error::Invalid { key, .. } = &e else { return e };
    let from_cli = match &e {
        Error::Invalid { path: p, .. } => p.starts_with("--set"),
        _ => false,
    };
    if from_cli {
        return e;
    }
    let holder = layers.iter().rev().find_map(|(p, t)| key_line(t, key).map(|line| (*p, line)));
    match (holder, e) {
        (Some((p, line)), Error::Invalid { key, value, allowed, .. }) => {
            Error::Invalid { path: PathBuf::from(format!("{}:{line}", p.display())), key, value, allowed }
        }
        (None, Error::Invalid { key, value, allowed, .. }) => {
            with_line(Error::Invalid { path: path.to_path_buf(), key, value, allowed }, text)
        }
        (_, other) => other,
    }
}

/// Renders `key=value` overrides as an overlay document: each key applied
/// over `reference` (the resolved scenario as a TOML table), so that an
/// indexed key (`defense.c1a[2][2]`) writes its whole array with the other
/// items taken from the reference.
pub fn overlay_from_overrides(reference: &toml::Table, overrides: &[String]) -> crate::Result<toml::Table> {
    let mut out = toml::Table::new();
    for arg in overrides {
        crate::scenario::apply_override(&mut out, reference, arg)?;
    }
    shortest_f32(&mut out);
    Ok(out)
}

/// Rewrites every float as the shortest decimal of its f32 (the scenario's
/// precision), so `0.05` reads `0.05` rather than `0.05000000074505806`.
fn shortest_f32(t: &mut toml::Table) {
    fn fix(v: &mut toml::Value) {
        match v {
            toml::Value::Float(x) => *x = (*x as f32).to_string().parse().unwrap_or(*x),
            toml::Value::Array(a) => a.iter_mut().for_each(fix),
            toml::Value::Table(t) => t.iter_mut().for_each(|(_, v)| fix(v)),
            _ => {}
        }
    }
    t.iter_mut().for_each(|(_, v)| fix(v));
}

/// The overlay at `path` as `key=value` overrides (every leaf value, arrays
/// whole), so it can be applied after an experiment's own overrides, the way
/// `fit` applied the fitted keys.
pub fn to_overrides(path: &Path) -> crate::Result<Vec<String>> {
    let text = crate::infile::read_toml_text(path)?;
    let _: crate::Scenario = toml::from_str(&text)
        .map_err(|e| Error::Parse { path: path.to_path_buf(), message: e.to_string().trim_end().to_string() })?;
    let table: toml::Table = toml::from_str(&text)
        .map_err(|e| Error::Parse { path: path.to_path_buf(), message: e.to_string().trim_end().to_string() })?;
    fn walk(prefix: &str, t: &toml::Table, out: &mut Vec<String>) {
        for (k, v) in t {
            let key = if prefix.is_empty() { k.clone() } else { format!("{prefix}.{k}") };
            match v {
                toml::Value::Table(sub) => walk(&key, sub, out),
                other => out.push(format!("{key}={other}")),
            }
        }
    }
    let mut out = Vec::new();
    walk("", &table, &mut out);
    Ok(out)
}
