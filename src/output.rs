//! Files a run writes, each complete or absent: every file is written under a
//! temporary name in the same directory and renamed when complete.

use std::fs::File;
use std::io::{BufWriter, Write};
use std::path::{Path, PathBuf};

use crate::buffers::Element;
use crate::space::Vector;

use crate::error::{Error, Result};
use crate::metrics::{GroupMetrics, StepMetrics, COLUMNS};
use crate::params::THREAT_CLASS;
use crate::state::Agents;

/// Writes `bytes` to `path` atomically (temporary file, then rename). On any
/// failure the temporary file is removed, so nothing half-written stays behind.
pub fn write_atomic(path: &Path, bytes: &[u8]) -> Result<()> {
    let tmp = tmp_name(path);
    let done = full_disk_fault(path)
        .map_or_else(|| std::fs::write(&tmp, bytes), Err)
        .map_err(|e| Error::io(&tmp, "writing", e))
        .and_then(|_| std::fs::rename(&tmp, path).map_err(|e| Error::io(path, "renaming into place", e)));
    if done.is_err() {
        let _ = std::fs::remove_file(&tmp);
    }
    done
}

/// A test seam: `SKINSWARM_FAULT=enospc:NAME[,NAME]...` makes every write of
/// a file named `NAME` (or of a file in a directory named `NAME`, such as
/// `snapshots`) fail as on a full disk (ENOSPC), so tests can check what a
/// full disk leaves without mounting a small file system. Read once per
/// process; unset, it costs one lookup.
fn full_disk_fault(path: &Path) -> Option<std::io::Error> {
    static NAMES: std::sync::OnceLock<Vec<String>> = std::sync::OnceLock::new();
    let names = NAMES.get_or_init(|| {
        std::env::var("SKINSWARM_FAULT")
            .ok()
            .and_then(|v| v.strip_prefix("enospc:").map(|l| l.split(',').map(str::to_owned).collect()))
            .unwrap_or_default()
    });
    let hit = |c: Option<&std::ffi::OsStr>| c.is_some_and(|c| names.iter().any(|n| c == n.as_str()));
    (hit(path.file_name()) || hit(path.parent().and_then(Path::file_name)))
        .then(|| std::io::Error::from_raw_os_error(28))
}

/// The temporary name under which `path` is written (`NAME.partial`).
pub fn tmp_name(path: &Path) -> PathBuf {
    let mut name = path.file_name().map(|n| n.to_os_string()).unwrap_or_default();
    name.push(".partial");
    path.with_file_name(name)
}

/// Streams `metrics.csv` rows to a temporary file; [`MetricsWriter::finish`]
/// renames it into place holding every row written.
pub struct MetricsWriter {
    path: PathBuf,
    tmp: PathBuf,
    out: BufWriter<File>,
}

impl MetricsWriter {
    /// Opens the temporary file and writes the header (with the per-group
    /// columns of [`GroupMetrics::columns`] where `n_groups` is more than one,
    /// and `n_fronts` where the threat analysis is clustered).
    pub fn create(path: &Path, n_groups: usize, clustered: bool) -> Result<Self> {
        let tmp = tmp_name(path);
        let file = File::create(&tmp).map_err(|e| Error::io(&tmp, "creating", e))?;
        let mut w = MetricsWriter { path: path.to_path_buf(), tmp, out: BufWriter::new(file) };
        let fronts = clustered.then(|| "n_fronts".to_string());
        let header = COLUMNS
            .iter()
            .map(|c| c.to_string())
            .chain(GroupMetrics::columns(n_groups))
            .chain(fronts)
            .collect::<Vec<_>>()
            .join(",");
        w.line(&header)?;
        Ok(w)
    }

    fn line(&mut self, s: &str) -> Result<()> {
        writeln!(self.out, "{s}").map_err(|e| Error::io(&self.tmp, "writing", e))
    }

    /// Appends one row.
    pub fn row(&mut self, m: &StepMetrics) -> Result<()> {
        self.line(&m.csv_row())
    }

    /// Flushes and renames into place. On failure the temporary file is removed.
    pub fn finish(mut self) -> Result<()> {
        let flushed = full_disk_fault(&self.path).map_or_else(|| self.out.flush(), Err);
        let done = flushed.map_err(|e| Error::io(&self.tmp, "writing", e)).and_then(|_| {
            std::fs::rename(&self.tmp, &self.path).map_err(|e| Error::io(&self.path, "renaming into place", e))
        });
        if done.is_err() {
            let _ = std::fs::remove_file(&self.tmp);
        }
        done
    }

    /// Gives up: removes the temporary file (a run whose metrics cannot be written).
    pub fn abandon(self) {
        let MetricsWriter { tmp, out, .. } = self;
        drop(out);
        let _ = std::fs::remove_file(&tmp);
    }
}

/// Header of a snapshot CSV (2-D).
pub const SNAPSHOT_COLUMNS: &str = "id,group,class,x,y,vx,vy,alerted,barrier";

/// Header of a snapshot CSV of a 3-D run: the 2-D columns with `z` after `y`
/// and `vz` after `vy`.
pub const SNAPSHOT_COLUMNS_3D: &str = "id,group,class,x,y,z,vx,vy,vz,alerted,barrier";

/// A snapshot of every agent as CSV: `id, group (defense|threat), class
/// (0..2 for defense; for threats their threat group, 1..3, empty for the
/// first group, so one-group files are unchanged), x, y, vx, vy, alerted,
/// barrier`; in 3-D `x, y, z` and `vx, vy, vz` ([`SNAPSHOT_COLUMNS_3D`]).
pub fn snapshot_csv<V: Vector + Element>(a: &Agents<V>) -> String {
    let mut s = String::with_capacity(64 * a.len() + 64);
    s.push_str(if V::DIM == 3 { SNAPSHOT_COLUMNS_3D } else { SNAPSHOT_COLUMNS });
    s.push('\n');
    // Rows in the order of the original ids (the state may have been reordered).
    let mut order: Vec<usize> = (0..a.len()).collect();
    order.sort_unstable_by_key(|&i| a.orig_id[i]);
    for i in order {
        let (group, class) = match a.class[i].checked_sub(THREAT_CLASS) {
            Some(0) => ("threat", String::new()),
            Some(g) => ("threat", g.to_string()),
            None => ("defense", a.class[i].to_string()),
        };
        let (p, v) = (a.pos[i], a.vel[i]);
        s.push_str(&format!("{},{group},{class}", a.orig_id[i]));
        for u in [p, v] {
            for k in 0..V::DIM {
                s.push_str(&format!(",{}", u.component(k)));
            }
        }
        s.push_str(&format!(",{},{}\n", a.alert[i], a.barrier[i]));
    }
    s
}

/// Path of the snapshot of `step` in `dir`.
pub fn snapshot_path(dir: &Path, step: u32) -> PathBuf {
    dir.join("snapshots").join(format!("step_{step:06}.csv"))
}

/// Seconds since the Unix epoch as an RFC 3339 UTC time.
pub fn rfc3339(unix_s: f64) -> String {
    let secs = unix_s.floor() as i64;
    let (days, rem) = (secs.div_euclid(86_400), secs.rem_euclid(86_400));
    // Civil date from days since 1970-01-01 (Howard Hinnant's algorithm).
    let z = days + 719_468;
    let era = z.div_euclid(146_097);
    let doe = z - era * 146_097;
    let yoe = (doe - doe / 1460 + doe / 36_524 - doe / 146_096) / 365;
    let doy = doe - (365 * yoe + yoe / 4 - yoe / 100);
    let mp = (5 * doy + 2) / 153;
    let d = doy - (153 * mp + 2) / 5 + 1;
    let m = if mp < 10 { mp + 3 } else { mp - 9 };
    let y = yoe + era * 400 + (m <= 2) as i64;
    format!("{y:04}-{m:02}-{d:02}T{:02}:{:02}:{:02}Z", rem / 3600, (rem / 60) % 60, rem % 60)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn rfc3339_known_dates() {
        assert_eq!(rfc3339(0.0), "1970-01-01T00:00:00Z");
        // 2000-03-01 is day 11017 after the epoch (leap-year boundary).
        assert_eq!(rfc3339(11_017.0 * 86_400.0 + 3_723.0), "2000-03-01T01:02:03Z");
    }
}
