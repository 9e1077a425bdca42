//! Issue 22's features together, all off: a scenario file that writes every
//! new table at its "off" values (`[sensing]` with the disc, no noise and no
//! line of sight; `[network]` with no delay, loss or bandwidth limit;
//! `[obstacle]` at its defaults and an empty `obstacles` list) runs to the same
//! `metrics.csv` and snapshots, byte for byte, as the file without them: on
//! the CPU, and on the GPU (lavapipe in CI). Each feature's own tests check it
//! alone (tests/obstacles.rs, tests/sight.rs, tests/sensing.rs,
//! tests/network.rs); this one checks that they stay off together.

mod common;
use common::{bin, run_files, scenario_path, stderr};

/// Every issue-22 table at its off values, as a user would write it.
const OFF_TABLES: &str = "
obstacles = []

[sensing]
line_of_sight = false
detection = \"disc\"
noise_sigma = 0.0
fusion = \"fused\"

[network]
delay_steps = 0
loss = 0.0
bandwidth = 0

[obstacle]
c1 = 20.0
";

/// `metrics.csv` and the snapshots of `file` run on `backend` for 150 steps
/// (detection starts near step 120 in barrier.toml: the barrier's first steps
/// are inside the window).
fn run(tmp: &std::path::Path, file: &std::path::Path, backend: &str, out: &str) -> Vec<(String, Vec<u8>)> {
    let dir = tmp.join(out);
    let o = bin()
        .args(["run", "-q", "--backend", backend, "--steps", "150", "--snapshots=0,120,150", "--out"])
        .arg(&dir)
        .arg(file)
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", stderr(&o));
    run_files(&dir)
}

/// `barrier.toml` with [`OFF_TABLES`] appended (the top-level `obstacles`
/// key before the file's first table).
fn off_file(tmp: &std::path::Path) -> std::path::PathBuf {
    let text = std::fs::read_to_string(scenario_path("barrier.toml")).unwrap();
    let (top, tables) = OFF_TABLES.split_once("\n[sensing]").unwrap();
    let off = tmp.join("off.toml");
    std::fs::write(&off, format!("{top}\n{text}\n[sensing]{tables}")).unwrap();
    off
}

#[test]
fn every_new_table_off_is_the_run_without_them_on_the_cpu() {
    let tmp = tempfile::tempdir().unwrap();
    let off = off_file(tmp.path());
    let plain = run(tmp.path(), &scenario_path("barrier.toml"), "cpu", "plain");
    assert!(plain == run(tmp.path(), &off, "cpu", "off"), "the CPU run moved with the off tables");
}

#[test]
fn every_new_table_off_is_the_run_without_them_on_the_gpu() {
    // Skips loudly without an adapter (and fails under CI, as every GPU test).
    if common::context().is_none() {
        return;
    }
    let tmp = tempfile::tempdir().unwrap();
    let off = off_file(tmp.path());
    let plain = run(tmp.path(), &scenario_path("barrier.toml"), "gpu", "plain");
    assert!(plain == run(tmp.path(), &off, "gpu", "off"), "the GPU run moved with the off tables");
}
