//! Output directories: where a command may write, and what `--force` may remove.
//!
//! A directory given by the user is first normalised ([`normalize`]): made
//! absolute, `.` and `..` resolved, so that `some/dir/newdir/..` is checked as
//! the `some/dir` it names. A non-empty directory is refused unless `--force`
//! is given; with `--force`, only the files the command itself writes are
//! removed ([`remove_owned`]): the known names and patterns of [`RUN_FILES`],
//! [`SWEEP_FILES`], [`FIGURE_FILES`] or [`BENCH_FILES`], never following a
//! symbolic link, and never any other file or directory.

use std::path::{Component, Path, PathBuf};

use crate::error::{Error, Result};

/// The files `run` writes into its output directory, as patterns relative to
/// it. `*` matches one or more characters other than `/`; `#` one or more
/// ASCII digits. Each also covers its temporary `NAME.partial`.
pub const RUN_FILES: &[&str] = &[
    "metrics.csv",
    "summary.json",
    "run.json",
    "checkpoint.bin",
    "frames.gif",
    "fig6_defense.png",
    "fig7_analysis.png",
    "fig8_symmetry.png",
    "snapshots/step_#.csv",
    "frames/frame_#.png",
];

/// The files `sweep` (and its shards, and `sweep-merge`) writes.
pub const SWEEP_FILES: &[&str] = &[
    "sweep.csv",
    "sweep_summary.csv",
    "sweep.json",
    "fig3_robustness.png",
    "fronts_sweep.png",
    "sweep.part-#-of-#.csv",
    "sweep.part-#-of-#.json",
];

/// The files `figures` writes at the top of its directory (each scenario's run
/// and the sweep have directories of their own, prepared as those commands do).
pub const FIGURE_FILES: &[&str] = &["fig#_*.png", "index.md", "figures.json"];

/// The files `bench` writes.
pub const BENCH_FILES: &[&str] = &["bench.csv", "passes.csv", "bench.json"];

/// The lock file of an output directory ([`lock`]): it holds the pid of the
/// command writing there, and is removed when that command ends.
pub const LOCK_FILE: &str = ".skinswarm.lock";

/// An exclusive lock on an output directory, held while it lives: an
/// advisory `flock` on [`LOCK_FILE`], released by the kernel however the
/// process ends (a crash or SIGKILL included); dropped, it removes the file.
#[must_use = "the directory is locked only while the lock lives"]
#[derive(Debug)]
pub struct DirLock {
    file: std::fs::File,
    path: PathBuf,
}

impl Drop for DirLock {
    fn drop(&mut self) {
        // Unlinked while still locked, so a command that opened it meanwhile
        // sees, once it has the lock, that the path names another file and retries.
        let _ = std::fs::remove_file(&self.path);
        // Closing the file (dropping it right after) releases the flock.
        let _ = &self.file;
    }
}

/// Takes the exclusive lock of the output directory `dir` (which exists).
/// A second command into the same directory is refused, naming the first one's pid.
pub fn lock(dir: &Path) -> Result<DirLock> {
    use std::io::{Read, Seek, Write};
    use std::os::unix::fs::MetadataExt;
    let path = dir.join(LOCK_FILE);
    for _ in 0..8 {
        let mut file = std::fs::OpenOptions::new()
            .read(true)
            .write(true)
            .create(true)
            .truncate(false)
            .open(&path)
            .map_err(|e| Error::io(&path, "opening the lock file", e))?;
        // flock(2) directly: std's File::try_lock is newer than this crate's MSRV.
        // SAFETY: a valid, open file descriptor owned by `file`.
        let rc = unsafe { libc::flock(std::os::fd::AsRawFd::as_raw_fd(&file), libc::LOCK_EX | libc::LOCK_NB) };
        let held = if rc == 0 { Ok(()) } else { Err(std::io::Error::last_os_error()) };
        match held {
            Ok(()) => {}
            Err(e) if e.raw_os_error() == Some(libc::EWOULDBLOCK) => {
                let mut pid = String::new();
                let _ = file.read_to_string(&mut pid);
                let pid = pid.trim();
                let who = if pid.is_empty() {
                    "another skinswarm command".to_string()
                } else {
                    format!("skinswarm (pid {pid})")
                };
                return Err(Error::Locked { dir: dir.to_path_buf(), holder: who });
            }
            Err(e) => return Err(Error::io(&path, "locking", e)),
        }
        // The file locked must still be the one at the path (not one a finishing command unlinked).
        let same = match (file.metadata(), std::fs::symlink_metadata(&path)) {
            (Ok(a), Ok(b)) => a.ino() == b.ino() && a.dev() == b.dev(),
            _ => false,
        };
        if !same {
            continue;
        }
        let pid = std::process::id().to_string();
        file.set_len(0)
            .and_then(|()| file.rewind())
            .and_then(|()| file.write_all(pid.as_bytes()))
            .map_err(|e| Error::io(&path, "writing the lock file", e))?;
        return Ok(DirLock { file, path });
    }
    Err(Error::Locked { dir: dir.to_path_buf(), holder: "commands starting and ending in it".into() })
}

/// The sub-directories holding owned files; removed only when empty afterwards.
const OWNED_DIRS: &[&str] = &["snapshots", "frames"];

/// `path` made absolute and free of `.` and `..`: the longest existing
/// prefix is resolved by the operating system (symbolic links included), the
/// rest lexically (it does not exist, so it holds no links).
pub fn normalize(path: &Path) -> Result<PathBuf> {
    if path.as_os_str().is_empty() {
        return Err(Error::BadOption { option: "--out", message: "the output directory is an empty path".into() });
    }
    let abs = std::path::absolute(path).map_err(|e| Error::io(path, "resolving", e))?;
    let comps: Vec<Component> = abs.components().collect();
    // The longest prefix that exists, canonicalised.
    let mut k = comps.len();
    let mut base = None;
    while k > 0 {
        let prefix: PathBuf = comps[..k].iter().collect();
        if let Ok(c) = std::fs::canonicalize(&prefix) {
            base = Some(c);
            break;
        }
        k -= 1;
    }
    let mut out = base.unwrap_or_else(|| comps[..1].iter().collect());
    let start = k.max(1);
    for c in &comps[start..] {
        match c {
            Component::CurDir => {}
            Component::ParentDir => {
                out.pop();
            }
            Component::Normal(n) => out.push(n),
            Component::RootDir | Component::Prefix(_) => out.push(c.as_os_str()),
        }
    }
    Ok(out)
}

/// Whether `name` (a path relative to the output directory, `/`-separated)
/// matches one of the `owned` patterns or their `.partial` files.
pub fn is_owned(name: &str, owned: &[&str]) -> bool {
    let name = name.strip_suffix(".partial").unwrap_or(name);
    owned.iter().any(|p| matches(p.as_bytes(), name.as_bytes()))
}

/// A tiny glob: `*` one or more characters other than `/`, `#` one or more digits.
fn matches(p: &[u8], s: &[u8]) -> bool {
    match p.split_first() {
        None => s.is_empty(),
        Some((&c @ (b'*' | b'#'), rest)) => {
            let ok = |b: u8| if c == b'#' { b.is_ascii_digit() } else { b != b'/' };
            let mut i = 0;
            while i < s.len() && ok(s[i]) {
                i += 1;
                if matches(rest, &s[i..]) {
                    return true;
                }
            }
            false
        }
        Some((&c, rest)) => s.first() == Some(&c) && matches(rest, &s[1..]),
    }
}

/// Removes, in `dir`, the files a command writes (`owned`, see [`is_owned`]) and the owned
/// sub-directories left empty by that. Symbolic links are removed as links,
/// never followed; an owned sub-directory that is a link is refused (skinswarm
/// would write through it). Everything else stays. Returns what was removed.
pub fn remove_owned(dir: &Path, owned: &[&str]) -> Result<Vec<PathBuf>> {
    let mut removed = Vec::new();
    let visit = |sub: &str, removed: &mut Vec<PathBuf>| -> Result<()> {
        let d = if sub.is_empty() { dir.to_path_buf() } else { dir.join(sub) };
        for entry in std::fs::read_dir(&d).map_err(|e| Error::io(&d, "listing", e))? {
            let entry = entry.map_err(|e| Error::io(&d, "listing", e))?;
            let ft = entry.file_type().map_err(|e| Error::io(entry.path(), "inspecting", e))?;
            let Some(name) = entry.file_name().to_str().map(str::to_owned) else { continue };
            let rel = if sub.is_empty() { name } else { format!("{sub}/{name}") };
            if (ft.is_file() || ft.is_symlink()) && is_owned(&rel, owned) {
                let p = entry.path();
                std::fs::remove_file(&p).map_err(|e| Error::io(&p, "removing", e))?;
                removed.push(p);
            }
        }
        Ok(())
    };
    visit("", &mut removed)?;
    for sub in
        OWNED_DIRS.iter().filter(|d| owned.iter().any(|p| p.strip_prefix(**d).is_some_and(|r| r.starts_with('/'))))
    {
        let d = dir.join(sub);
        let Ok(meta) = std::fs::symlink_metadata(&d) else { continue };
        if meta.file_type().is_symlink() {
            return Err(Error::BadOption {
                option: "--force",
                message: format!(
                    "{} is a symbolic link; skinswarm does not write through links. Remove it or choose another --out",
                    d.display()
                ),
            });
        }
        if meta.is_dir() {
            visit(sub, &mut removed)?;
            // Only when nothing else is left in it.
            if std::fs::read_dir(&d).map(|mut e| e.next().is_none()).unwrap_or(false) {
                std::fs::remove_dir(&d).map_err(|e| Error::io(&d, "removing", e))?;
            }
        }
    }
    Ok(removed)
}

/// Makes sure `dir` exists, locks it ([`lock`]) and makes sure it holds
/// nothing; with `force`, removes the files the command writes there
/// (`owned`, see [`remove_owned`]) and leaves every other file. The
/// directory stays locked while the returned lock lives.
pub fn prepare(dir: &Path, force: bool, owned: &[&str]) -> Result<DirLock> {
    let dir = normalize(dir)?;
    if let Ok(m) = std::fs::symlink_metadata(&dir) {
        if !m.is_dir() && !m.file_type().is_symlink() {
            return Err(Error::BadOption {
                option: "--out",
                message: format!("{} exists and is not a directory", dir.display()),
            });
        }
    }
    std::fs::create_dir_all(&dir).map_err(|e| Error::io(&dir, "creating", e))?;
    let lock = lock(&dir)?;
    let mut entries = std::fs::read_dir(&dir).map_err(|e| Error::io(&dir, "listing", e))?;
    if entries.any(|e| e.map_or(true, |e| e.file_name() != LOCK_FILE)) {
        if !force {
            return Err(Error::OutputNotEmpty(dir));
        }
        remove_owned(&dir, owned)?;
    }
    Ok(lock)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn owned_patterns() {
        for yes in [
            "metrics.csv",
            "metrics.csv.partial",
            "snapshots/step_000120.csv",
            "frames/frame_000010.png",
            "sweep.part-3-of-16.csv",
            "checkpoint.bin.partial",
        ] {
            assert!(is_owned(yes, RUN_FILES) || is_owned(yes, SWEEP_FILES), "{yes}");
        }
        assert!(is_owned("fig2_layering.png", FIGURE_FILES) && !is_owned("fig2_layering.png", RUN_FILES));
        assert!(is_owned("index.md", FIGURE_FILES) && !is_owned("index.md", RUN_FILES));
        for no in ["fig_x.png", "figX_a.png", "fig2_.png"] {
            assert!(!is_owned(no, FIGURE_FILES), "{no}");
        }
        for no in [
            "notes.txt",
            "metrics.csv.bak",
            "snapshots/mine.csv",
            "snapshots/step_.csv",
            "frames/frame_12a.png",
            "sub/metrics.csv",
            "sweep.part-a-of-2.csv",
        ] {
            assert!(!is_owned(no, RUN_FILES) && !is_owned(no, SWEEP_FILES), "{no}");
        }
    }

    #[test]
    fn normalize_resolves_dot_dot_of_missing_directories() {
        let tmp = tempfile::tempdir().unwrap();
        let base = std::fs::canonicalize(tmp.path()).unwrap();
        let n = normalize(&tmp.path().join("a/new/../b/./c/..")).unwrap();
        assert_eq!(n, base.join("a/b"));
        let n = normalize(&tmp.path().join("x/..")).unwrap();
        assert_eq!(n, base);
    }
}
