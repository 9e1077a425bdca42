//! What a resumed run checks of the files it continues: every snapshot and
//! frame that its checkpoint lists as written must be there, a regular file
//! holding the bytes written (their digest is in the checkpoint). One of the
//! checkpoint's own step is rebuilt from the checkpoint's state; one of an
//! earlier step cannot be, and the resume is refused, naming it, before
//! anything is written.

use std::path::Path;

use super::{frame_name, snapshot_name, RunOptions};
use crate::checkpoint::Checkpoint;
use crate::error::{Error, Result};
use crate::metrics::MetricSpace;
use crate::run::Engine;
use crate::scenario::Scenario;

/// What is wrong with an output file, if anything.
fn problem(path: &Path, digest: &str) -> Option<&'static str> {
    match std::fs::symlink_metadata(path) {
        Err(_) => Some("it is missing"),
        Ok(m) if !m.is_file() => Some("it is not a regular file"),
        Ok(_) => match crate::ledger::digest_file(path) {
            Ok(d) if d == digest => None,
            Ok(_) => Some("its bytes are not the ones the run wrote (its digest differs from the checkpoint's)"),
            Err(_) => Some("it cannot be read"),
        },
    }
}

/// Checks, in `dir`, the snapshots and frames that `ck` lists; rewrites those
/// of the checkpoint's step from `engine` (restored to it) when they are
/// missing or changed, and records their new digests in `ck`. Refuses a bad
/// one of an earlier step. Returns the files rewritten.
pub(super) fn check_outputs<V: MetricSpace>(
    sc: &Scenario,
    opts: &RunOptions,
    dir: &Path,
    engine: &mut Engine,
    ck: &mut Checkpoint<V>,
) -> Result<Vec<String>> {
    let mut rewritten = Vec::new();
    let step = ck.step;
    for (rel, digest) in ck.outputs.iter_mut() {
        let path = dir.join(rel.as_str());
        let Some(why) = problem(&path, digest) else { continue };
        let snapshot = *rel == snapshot_name(step);
        let frame = *rel == frame_name(step) && opts.frames.is_some();
        if !(snapshot || frame) {
            let advice = if rel.starts_with("frames/") && *rel == frame_name(step) {
                "resume with the same --frames (and --size) to have it drawn again".to_string()
            } else {
                format!(
                    "the checkpoint, at step {step}, can rebuild only the files of its own step: put the file back, \
                     or start the run again (delete {rel}, then `skinswarm run SCENARIO --out {} --force`)",
                    dir.display()
                )
            };
            return Err(Error::Checkpoint {
                path,
                message: format!("{why}, and checkpoint.bin lists it as written by the run; {advice}"),
            });
        }
        if std::fs::symlink_metadata(&path).is_ok_and(|m| !m.is_file()) {
            return Err(Error::Checkpoint {
                path,
                message: format!("{why}; move it away and resume again (the run writes a file there)"),
            });
        }
        *digest = if snapshot {
            let csv = crate::with_state!(engine.state()?, |a, _l| crate::output::snapshot_csv(a));
            crate::output::write_atomic(&path, csv.as_bytes())?;
            crate::ledger::digest(csv.as_bytes())
        } else {
            let f = opts.frames.as_ref().expect("checked");
            engine.render(sc, f.width, f.height, f.camera.as_ref())?.write_png(&path)?
        };
        rewritten.push(rel.clone());
    }
    Ok(rewritten)
}
