//! Output directories: where a command may write, and what `--force` may remove.
//!
//! A directory given by the user is first normalised ([`normalize`]): made
//! absolute, `.` and `..` resolved, so that `some/dir/newdir/..` is checked as
//! the `some/dir` it names. A non-empty directory is refused unless `--force`
//! is given; with `--force`, only the files that the previous manifest there
//! lists as the command's own ([`crate::ledger`]) and that still hold the bytes
//! it wrote are removed ([`claim`]), never a symbolic link, a directory, an
//! input of the command or any other file; and a file that stays is never
//! overwritten: the command is refused, naming it.

use std::path::{Component, Path, PathBuf};

use crate::error::{Error, Result};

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

/// What a command is about to write into its output directory, and what it reads.
#[derive(Clone, Debug, Default)]
pub struct Plan {
    /// The command's manifest (`run.json`, `sweep.json`, ...): the previous
    /// one there says which files are skinswarm's ([`crate::ledger`]).
    pub manifest: String,
    /// Every file it may write, relative to the directory (`/`-separated), its manifest aside.
    pub outputs: Vec<String>,
    /// Its input files (scenario, overlays, fit file, sweep parts ...): never
    /// removed or overwritten, even when the previous manifest lists them.
    pub inputs: Vec<PathBuf>,
}

impl Plan {
    /// A plan writing `outputs` (and `manifest`), reading `inputs`.
    pub fn new<S: Into<String>>(manifest: &str, outputs: impl IntoIterator<Item = S>, inputs: &[PathBuf]) -> Self {
        Plan {
            manifest: manifest.to_string(),
            outputs: outputs.into_iter().map(Into::into).collect(),
            inputs: inputs.to_vec(),
        }
    }
}

/// The temporary under which a command writes `p` (`NAME.partial`, as `output::write_atomic` does).
fn partial(p: &Path) -> PathBuf {
    let mut name = p.file_name().map(|n| n.to_os_string()).unwrap_or_default();
    name.push(".partial");
    p.with_file_name(name)
}

/// Whether `p`'s parent directories, up to `dir`, are real directories inside
/// `dir` (no symbolic link on the way that would lead outside).
fn inside(dir: &Path, p: &Path) -> bool {
    p.parent().and_then(|d| std::fs::canonicalize(d).ok()).is_some_and(|d| d.starts_with(dir))
}

/// What `--force` found of a file in the way, for the refusal's message.
enum Kept {
    Input,
    Changed,
    NotRegular,
}

/// Makes room in `dir` (normalised, locked by the caller) for the outputs of
/// `plan`: with `force`, removes the files that the previous manifest
/// (`plan.manifest`) lists as skinswarm's and that still hold the bytes
/// skinswarm wrote (or, listed as about to be written by a command that did
/// not finish, any bytes), with their `.partial` temporaries; never an input
/// of the command, never a symbolic link or a directory, never a file the
/// manifest does not list. Then refuses (naming the file, and why it stays)
/// if an output of `plan`, its manifest or a temporary of them would
/// overwrite something still there. Returns the files removed.
pub fn claim(dir: &Path, force: bool, plan: &Plan) -> Result<Vec<PathBuf>> {
    let inputs: Vec<PathBuf> = plan.inputs.iter().filter_map(|p| std::fs::canonicalize(p).ok()).collect();
    let is_input = |p: &Path| std::fs::canonicalize(p).is_ok_and(|c| inputs.contains(&c));
    let manifest = dir.join(&plan.manifest);
    let listed = crate::ledger::read_manifest_files(&manifest);
    let mut kept: std::collections::BTreeMap<String, Kept> = Default::default();
    let mut removed = Vec::new();
    let remove = |p: &Path, removed: &mut Vec<PathBuf>| -> Result<()> {
        std::fs::remove_file(p).map_err(|e| Error::io(p, "removing", e))?;
        removed.push(p.to_path_buf());
        Ok(())
    };
    if let (true, Ok(ledger)) = (force, &listed) {
        for (rel, digest) in &ledger.0 {
            let p = dir.join(rel);
            if !crate::ledger::is_plain_relative(rel) || !inside(dir, &p) {
                continue;
            }
            if is_input(&p) {
                kept.insert(rel.clone(), Kept::Input);
                continue;
            }
            let tmp = partial(&p);
            if std::fs::symlink_metadata(&tmp).is_ok_and(|m| m.is_file()) && !is_input(&tmp) {
                remove(&tmp, &mut removed)?;
            }
            let Ok(meta) = std::fs::symlink_metadata(&p) else { continue };
            if !meta.is_file() {
                kept.insert(rel.clone(), Kept::NotRegular);
            } else if digest.as_ref().is_none_or(|d| crate::ledger::digest_file(&p).is_ok_and(|now| now == *d)) {
                remove(&p, &mut removed)?;
            } else {
                kept.insert(rel.clone(), Kept::Changed);
            }
        }
        // The manifest's own temporary, and the sub-directories emptied (snapshots/, frames/ ...).
        let tmp = partial(&manifest);
        if std::fs::symlink_metadata(&tmp).is_ok_and(|m| m.is_file()) {
            remove(&tmp, &mut removed)?;
        }
        let subs: std::collections::BTreeSet<PathBuf> =
            removed.iter().filter_map(|p| p.parent()).filter(|d| *d != dir).map(Path::to_path_buf).collect();
        for d in subs {
            let _ = std::fs::remove_dir(&d); // only when empty
        }
    }
    // What would be overwritten: the outputs, their temporaries, and a manifest that is not skinswarm's.
    let mut names: Vec<&str> = plan.outputs.iter().map(String::as_str).collect();
    names.push(&plan.manifest);
    for rel in names {
        let p = dir.join(rel);
        let ours_manifest = rel == plan.manifest && listed.is_ok() && !is_input(&p);
        for cand in [p.clone(), partial(&p)] {
            if std::fs::symlink_metadata(&cand).is_err() || (ours_manifest && cand == p) {
                continue;
            }
            let why = if is_input(&cand) {
                "it is an input of this command".to_string()
            } else if !force {
                "it exists, and --force was not given".to_string()
            } else {
                match (&listed, kept.get(rel)) {
                    (_, Some(Kept::Changed)) => {
                        format!(
                            "it changed since skinswarm wrote it (its digest is not the one {} records)",
                            plan.manifest
                        )
                    }
                    (_, Some(Kept::NotRegular)) => "it is not a regular file skinswarm wrote".to_string(),
                    (_, Some(Kept::Input)) => "it is an input of this command".to_string(),
                    (Err(why), None) => format!("{why}, so --force removes nothing there"),
                    (Ok(_), None) => format!("{} does not list it as a file skinswarm wrote", plan.manifest),
                }
            };
            return Err(Error::NotOwned { path: cand, why });
        }
    }
    Ok(removed)
}

/// Makes sure `dir` exists, locks it ([`lock`]) and makes sure it holds
/// nothing; with `force`, removes what the previous manifest lists as
/// skinswarm's and refuses what of the rest `plan` would overwrite
/// ([`claim`]); every other file stays. The directory stays locked while the
/// returned lock lives.
pub fn prepare(dir: &Path, force: bool, plan: &Plan) -> Result<DirLock> {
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
        for sub in ["snapshots", "frames"] {
            let d = dir.join(sub);
            if std::fs::symlink_metadata(&d).is_ok_and(|m| m.file_type().is_symlink()) {
                return Err(Error::BadOption {
                    option: "--force",
                    message: format!(
                        "{} is a symbolic link; skinswarm does not write through links. Remove it or choose another --out",
                        d.display()
                    ),
                });
            }
        }
        claim(&dir, force, plan)?;
    }
    Ok(lock)
}

#[cfg(test)]
mod tests {
    use super::*;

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
