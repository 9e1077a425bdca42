//! The files a command wrote into its output directory, as its manifest lists
//! them (`files` in `run.json`, `sweep.json`, `figures.json`, `fit.json`,
//! `bench.json`, `reproduce.json`): each path relative to the directory with
//! the digest of the bytes written, or `null` while it is still to be written
//! (a manifest saying `running` lists every file the command is about to
//! write, so that what a killed command left behind is known as its own).
//!
//! `--force` removes only the files the previous manifest lists, and of those
//! only the ones whose bytes are still the ones written (see
//! [`crate::outdir::claim`]); a resumed run checks its snapshots and frames
//! against the digests its checkpoint records. The digest is FNV-1a 64
//! ([`crate::codec::fnv1a64`]): it tells a file changed or garbled since it was
//! written from the one written, which is what it is for; it is no defence
//! against a forger who writes a matching manifest by hand.

use std::collections::BTreeMap;
use std::path::Path;

use serde::{Deserialize, Serialize};

use crate::error::{Error, Result};

/// The digest of `bytes` as a ledger writes it (`fnv1a64:` and 16 hex digits).
pub fn digest(bytes: &[u8]) -> String {
    format!("fnv1a64:{:016x}", crate::codec::fnv1a64(bytes))
}

/// The digest of the file at `path` ([`digest`] of its bytes).
pub fn digest_file(path: &Path) -> Result<String> {
    let bytes = std::fs::read(path).map_err(|e| Error::io(path, "reading", e))?;
    Ok(digest(&bytes))
}

/// A command's own files: relative path (`/`-separated) to the digest of the
/// bytes it wrote, `None` for a file it is about to write.
#[derive(Clone, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(transparent)]
pub struct Ledger(pub BTreeMap<String, Option<String>>);

impl Ledger {
    /// The files a command is about to write, none written yet.
    pub fn planned<S: AsRef<str>>(names: impl IntoIterator<Item = S>) -> Self {
        Ledger(names.into_iter().map(|n| (n.as_ref().to_string(), None)).collect())
    }

    /// Records that `rel` was written with `bytes`.
    pub fn wrote(&mut self, rel: &str, bytes: &[u8]) {
        self.0.insert(rel.to_string(), Some(digest(bytes)));
    }

    /// Records that `rel` (in `dir`) was written, reading its bytes back.
    pub fn wrote_file(&mut self, dir: &Path, rel: &str) -> Result<()> {
        let d = digest_file(&dir.join(rel))?;
        self.0.insert(rel.to_string(), Some(d));
        Ok(())
    }

    /// The ledger of the files among `names` that exist in `dir` now, with
    /// their digests: for a command that checked, before it wrote anything,
    /// that none of `names` was there but its own (see
    /// [`crate::outdir::claim`]), every one found was written by it.
    pub fn collect<S: AsRef<str>>(dir: &Path, names: impl IntoIterator<Item = S>) -> Self {
        let mut l = Ledger::default();
        for n in names {
            let p = dir.join(n.as_ref());
            if std::fs::symlink_metadata(&p).is_ok_and(|m| m.is_file()) {
                if let Ok(d) = digest_file(&p) {
                    l.0.insert(n.as_ref().to_string(), Some(d));
                }
            }
        }
        l
    }

    /// Only the files written (a finished command's list).
    pub fn written(&self) -> Ledger {
        Ledger(self.0.iter().filter(|(_, d)| d.is_some()).map(|(k, v)| (k.clone(), v.clone())).collect())
    }

    /// The recorded digest of `rel`, if it was written.
    pub fn digest_of(&self, rel: &str) -> Option<&str> {
        self.0.get(rel).and_then(|d| d.as_deref())
    }
}

/// Whether `rel` is a plain relative path of one to three components, none of
/// them `.`, `..`, empty or a `.partial` temporary: the only kind of name a
/// ledger may list (an edited manifest naming `../x` or `/etc/x` is ignored).
pub fn is_plain_relative(rel: &str) -> bool {
    let parts: Vec<&str> = rel.split('/').collect();
    (1..=3).contains(&parts.len())
        && parts.iter().all(|p| !p.is_empty() && *p != "." && *p != ".." && !p.contains('\\') && !p.contains('\0'))
        && !rel.ends_with(".partial")
}

/// The `files` of the manifest at `path`, or why there is no such list
/// (no manifest, not one of skinswarm's, written before manifests listed their files).
pub fn read_manifest_files(path: &Path) -> std::result::Result<Ledger, String> {
    let name = path.file_name().map_or_else(|| path.display().to_string(), |n| n.to_string_lossy().into_owned());
    match std::fs::symlink_metadata(path) {
        Err(_) => return Err(format!("there is no {name} listing the files skinswarm wrote there")),
        Ok(m) if !m.is_file() => return Err(format!("{name} is not a regular file")),
        Ok(_) => {}
    }
    let text = crate::infile::read_text(path, 64 << 20)
        .map_err(|e| format!("{name} could not be read as skinswarm's manifest ({e})"))?;
    let v: serde_json::Value =
        serde_json::from_str(&text).map_err(|_| format!("{name} is not a skinswarm manifest (not JSON)"))?;
    let files = v.get("files").ok_or_else(|| {
        format!("{name} lists no files (it was not written by this version of skinswarm, or by skinswarm at all)")
    })?;
    serde_json::from_value(files.clone()).map_err(|_| format!("{name} has a `files` list skinswarm did not write"))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn plain_relative_names() {
        for yes in ["metrics.csv", "snapshots/step_000010.csv", "sweep/fig3_robustness.png"] {
            assert!(is_plain_relative(yes), "{yes}");
        }
        for no in ["", "/etc/passwd", "../x", "a/../b", "./a", "a//b", "a/b/c/d", "metrics.csv.partial"] {
            assert!(!is_plain_relative(no), "{no}");
        }
    }

    #[test]
    fn collect_lists_existing_files_with_digests() {
        let tmp = tempfile::tempdir().unwrap();
        std::fs::write(tmp.path().join("a.csv"), b"x,y\n").unwrap();
        let l = Ledger::collect(tmp.path(), ["a.csv", "b.csv"]);
        assert_eq!(l.0.len(), 1);
        assert_eq!(l.digest_of("a.csv"), Some(digest(b"x,y\n").as_str()));
        assert_eq!(digest(b""), "fnv1a64:cbf29ce484222325", "FNV-1a 64's offset basis");
    }
}
