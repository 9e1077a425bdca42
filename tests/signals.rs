//! SIGINT and SIGTERM end every long command (run, sweep, a shard, verify,
//! bench, figures) after the current step or run: exit code 130 / 143, the
//! finished files complete, the manifest saying `interrupted`, no `.partial`
//! file left. Each test starts the binary, waits until it is under way (a file
//! it writes first, or a line on stderr), then sends the signal.
#![cfg(unix)]

use std::io::{BufRead, BufReader};
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

fn bin() -> Command {
    Command::new(env!("CARGO_BIN_EXE_skinswarm"))
}

fn scenario(name: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("scenarios").join(name)
}

fn json(path: &Path) -> serde_json::Value {
    let text = std::fs::read_to_string(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    serde_json::from_str(&text).unwrap()
}

/// A started command whose stderr is collected.
struct Running {
    child: Child,
    stderr: Arc<Mutex<String>>,
}

fn start(cmd: &mut Command) -> Running {
    let mut child = cmd.stdout(Stdio::null()).stderr(Stdio::piped()).spawn().unwrap();
    let stderr = Arc::new(Mutex::new(String::new()));
    let pipe = child.stderr.take().unwrap();
    let sink = stderr.clone();
    std::thread::spawn(move || {
        for line in BufReader::new(pipe).lines().map_while(Result::ok) {
            let mut s = sink.lock().unwrap();
            s.push_str(&line);
            s.push('\n');
        }
    });
    Running { child, stderr }
}

impl Running {
    /// Waits (60 s at most) until `ready` holds.
    fn wait_for(&mut self, what: &str, ready: impl Fn(&str) -> bool) {
        let deadline = Instant::now() + Duration::from_secs(60);
        while !ready(&self.stderr.lock().unwrap()) {
            if let Some(s) = self.child.try_wait().unwrap() {
                panic!("exited ({s}) before {what}: {}", self.stderr.lock().unwrap());
            }
            assert!(Instant::now() < deadline, "no {what} within 60 s");
            std::thread::sleep(Duration::from_millis(10));
        }
    }

    fn signal(&self, sig: &str) {
        let ok = Command::new("kill").args([&format!("-{sig}"), &self.child.id().to_string()]).status().unwrap();
        assert!(ok.success());
    }

    /// The exit code (60 s at most) and stderr.
    fn finish(mut self) -> (Option<i32>, String) {
        let deadline = Instant::now() + Duration::from_secs(60);
        let status = loop {
            if let Some(s) = self.child.try_wait().unwrap() {
                break s;
            }
            if Instant::now() > deadline {
                let _ = self.child.kill();
                panic!("did not stop within 60 s of the signal");
            }
            std::thread::sleep(Duration::from_millis(10));
        };
        // The reader thread ends with the pipe; give it a moment to drain.
        std::thread::sleep(Duration::from_millis(50));
        let err = self.stderr.lock().unwrap().clone();
        (status.code(), err)
    }
}

/// No `.partial` file anywhere under `dir`.
fn assert_no_partial(dir: &Path) {
    for e in std::fs::read_dir(dir).unwrap() {
        let p = e.unwrap().path();
        assert!(!p.to_string_lossy().ends_with(".partial"), "{} left behind", p.display());
        if p.is_dir() {
            assert_no_partial(&p);
        }
    }
}

/// A sweep file over `layering.toml` whose runs take `steps` steps (6 runs).
fn long_sweep(dir: &Path, steps: u32) -> PathBuf {
    let p = dir.join("long_sweep.toml");
    let text = format!(
        "scenario = {:?}\noverrides = [\"skin.k_damp=0.5\", \"steps={steps}\"]\ndelta_d = [0, 1]\nf_scale_factor = [1.0]\nseeds = [1, 2, 3]\n",
        scenario("layering.toml").display().to_string()
    );
    std::fs::write(&p, text).unwrap();
    p
}

#[test]
fn sigterm_stops_a_run_with_complete_files_and_exit_143() {
    let tmp = tempfile::tempdir().unwrap();
    let out = tmp.path().join("out");
    let mut r = start(
        bin()
            .args(["run", "-q", "--backend", "cpu", "--steps", "2000000", "--out"])
            .arg(&out)
            .arg(scenario("barrier.toml")),
    );
    let manifest = out.join("run.json");
    r.wait_for("run.json", |_| manifest.exists());
    r.signal("TERM");
    let (code, err) = r.finish();
    assert_eq!(code, Some(143), "{err}");
    assert!(err.contains("interrupted by SIGTERM"), "{err}");
    let run = json(&manifest);
    assert_eq!(run["status"], "interrupted");
    let done = run["steps_completed"].as_u64().unwrap();
    // The run checks after each step, so at least the step under way when the signal came is complete.
    assert!((1..2_000_000).contains(&done), "{done}");
    let rows = std::fs::read_to_string(out.join("metrics.csv")).unwrap().lines().count() as u64 - 1;
    assert_eq!(rows, done, "one complete row per completed step");
    assert!(out.join("summary.json").exists());
    assert_no_partial(&out);
    // The interrupted run left a checkpoint of its last complete step: resumed
    // a little further, it equals the straight run of that length, byte for byte.
    assert_eq!(run["checkpoint"], done);
    let further = (done + 7).to_string();
    let o = bin()
        .args(["run", "-q", "--backend", "cpu", "--steps", &further, "--resume"])
        .arg(&out)
        .arg(scenario("barrier.toml"))
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let straight = tmp.path().join("straight");
    let o = bin()
        .args(["run", "-q", "--backend", "cpu", "--steps", &further, "--out"])
        .arg(&straight)
        .arg(scenario("barrier.toml"))
        .output()
        .unwrap();
    assert!(o.status.success());
    assert!(std::fs::read(out.join("metrics.csv")).unwrap() == std::fs::read(straight.join("metrics.csv")).unwrap());
}

#[test]
fn a_second_signal_ends_the_process_at_once() {
    // A step of a million agents takes far longer than the 20 ms between the two signals.
    let tmp = tempfile::tempdir().unwrap();
    let out = tmp.path().join("out");
    let mut r = start(
        bin()
            .args(["run", "-q", "--backend", "cpu", "--scale", "1000000", "--steps", "1000", "--out"])
            .arg(&out)
            .arg(scenario("scaling.toml")),
    );
    let manifest = out.join("run.json");
    r.wait_for("run.json", |_| manifest.exists());
    r.signal("INT");
    std::thread::sleep(Duration::from_millis(20));
    r.signal("TERM");
    let (code, err) = r.finish();
    // Ended by a signal's code (the second's, unless a loaded machine delivered both at
    // once in either order), without the graceful stop: run.json was never closed.
    assert!(code == Some(143) || code == Some(130), "{code:?}: {err}");
    assert!(!err.contains("interrupted by"), "the graceful stop ran: {err}");
    assert_eq!(json(&manifest)["status"], "running", "the process did not wait for the step to finish");
}

#[test]
fn sigint_stops_a_sweep_without_rows_of_unfinished_runs() {
    let tmp = tempfile::tempdir().unwrap();
    let file = long_sweep(tmp.path(), 1_000_000);
    let out = tmp.path().join("sweep");
    let mut r = start(bin().arg("sweep").arg(&file).arg("--out").arg(&out));
    let manifest = out.join("sweep.json");
    r.wait_for("sweep.json", |_| manifest.exists());
    r.signal("INT");
    let (code, err) = r.finish();
    assert_eq!(code, Some(130), "{err}");
    let m = json(&manifest);
    assert_eq!(m["status"], "interrupted");
    assert_eq!(m["signal"], "SIGINT");
    assert_eq!(m["runs_here"], 0);
    assert_eq!(m["steps_requested"], 1_000_000);
    let done = m["steps_completed"].as_u64().unwrap();
    assert!((1..1_000_000).contains(&done), "{done}");
    for f in ["sweep.csv", "sweep_summary.csv", "fig3_robustness.png"] {
        assert!(!out.join(f).exists(), "{f} written from unfinished runs");
    }
    assert_no_partial(&out);
}

#[test]
fn sigterm_stops_a_shard_and_the_merge_names_it() {
    let tmp = tempfile::tempdir().unwrap();
    let file = long_sweep(tmp.path(), 1_000_000);
    let out = tmp.path().join("parts");
    let mut r = start(bin().arg("sweep").arg(&file).args(["--shard", "1/2", "--out"]).arg(&out));
    let manifest = out.join("sweep.part-1-of-2.json");
    r.wait_for("the part's manifest", |_| manifest.exists());
    r.signal("TERM");
    let (code, err) = r.finish();
    assert_eq!(code, Some(143), "{err}");
    let m = json(&manifest);
    assert_eq!(m["status"], "interrupted");
    assert_eq!(m["signal"], "SIGTERM");
    assert_eq!(m["shard"], "1/2");
    assert_eq!(m["run_indices"], serde_json::json!([1, 3, 5]));
    assert!(!out.join("sweep.part-1-of-2.csv").exists(), "a part file from unfinished runs");
    assert_no_partial(&out);
    let o = bin().arg("sweep-merge").arg(&out).output().unwrap();
    assert_eq!(o.status.code(), Some(2));
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(err.contains("sweep.part-0-of-2.csv (shard 0/2)"), "{err}");
    assert!(err.contains("sweep.part-1-of-2.csv (shard 1/2, its manifest says interrupted at step"), "{err}");
}

#[test]
fn sigint_stops_bench_between_measurements_from_any_directory() {
    // From a directory without scenarios/: the built-in scaling.toml is used.
    let tmp = tempfile::tempdir().unwrap();
    let sizes = vec!["600"; 400].join(",");
    let mut r = start(bin().current_dir(tmp.path()).args([
        "bench",
        "--out",
        "b",
        "--backends",
        "cpu",
        "--steps",
        "2",
        "--sweep",
        "",
        "--sizes",
        &sizes,
    ]));
    let csv = tmp.path().join("b/bench.csv");
    r.wait_for("bench.csv", |_| csv.exists());
    r.signal("INT");
    let (code, err) = r.finish();
    assert_eq!(code, Some(130), "{err}");
    let m = json(&tmp.path().join("b/bench.json"));
    assert_eq!(m["status"], "interrupted");
    assert_eq!(m["signal"], "SIGINT");
    let done = m["done"].as_array().unwrap().len();
    let text = std::fs::read_to_string(&csv).unwrap();
    let rows: Vec<&str> = text.lines().skip(1).collect();
    assert_eq!(rows.len(), done, "bench.csv holds every finished measurement");
    assert!((1..400).contains(&done), "{done}");
    let columns = skinswarm::bench::HEADER.split(',').count();
    assert!(rows.iter().all(|r| r.starts_with("cpu,") && r.split(',').count() == columns), "{text}");
    assert_no_partial(tmp.path());
}

#[test]
fn sigterm_stops_figures_with_the_finished_figures_listed() {
    // From a directory without scenarios/: the built-in copies are used.
    let tmp = tempfile::tempdir().unwrap();
    let mut r =
        start(bin().current_dir(tmp.path()).args(["figures", "--backend", "cpu", "--size", "96x72", "--out", "f"]));
    let manifest = tmp.path().join("f/figures.json");
    r.wait_for("figures.json", |_| manifest.exists());
    r.signal("TERM");
    let (code, err) = r.finish();
    assert_eq!(code, Some(143), "{err}");
    let m = json(&manifest);
    assert_eq!(m["status"], "interrupted");
    assert_eq!(m["signal"], "SIGTERM");
    let done = m["done"].as_array().unwrap();
    assert!(done.len() < 10, "not every one of the 10 figure files: {m}");
    for f in done {
        assert!(tmp.path().join("f").join(f.as_str().unwrap()).is_file(), "{f} listed but missing");
    }
    let index = std::fs::read_to_string(tmp.path().join("f/index.md")).unwrap();
    assert!(index.contains("Interrupted by SIGTERM"), "{index}");
    // The run that was under way says so in its own manifest.
    let layering = tmp.path().join("f/layering/run.json");
    if layering.exists() {
        let run = json(&layering);
        assert!(run["status"] == "interrupted" || run["status"] == "completed", "{run}");
    }
    assert_no_partial(tmp.path());
}

#[test]
fn sigint_stops_verify_between_steps() {
    if skinswarm::gpu::list_adapters().is_empty() {
        assert!(std::env::var_os("CI").is_none(), "CI is set but wgpu sees no adapter");
        eprintln!("\n*** SKIPPED: no GPU adapter ***\n");
        return;
    }
    let mut r = start(bin().args(["verify", "--steps", "1000000"]).arg(scenario("barrier.toml")));
    r.wait_for("the verify line", |e| e.contains("adapter + pipelines"));
    r.signal("INT");
    let (code, err) = r.finish();
    assert_eq!(code, Some(130), "{err}");
    assert!(err.contains("interrupted by SIGINT") && err.contains("of 1000000 steps compared"), "{err}");
}

#[test]
fn a_signal_during_benchs_last_size_stops_it_as_interrupted() {
    // One size large enough that its measurement takes seconds (5 warm-up and 15 timed
    // steps of 200,000 agents at some 5e6 agent-steps/s on 2 cores, then repetitions up
    // to 3 s of timed steps): the signal arrives while it is measured.
    let tmp = tempfile::tempdir().unwrap();
    let out = tmp.path().join("b");
    let mut r = start(bin().args([
        "bench",
        "--out",
        out.to_str().unwrap(),
        "--backends",
        "cpu",
        "--steps",
        "15",
        "--sweep",
        "",
        "--sizes",
        "200000",
    ]));
    let json_path = out.join("bench.json");
    r.wait_for("bench.json", |_| json_path.exists());
    std::thread::sleep(Duration::from_millis(300));
    r.signal("TERM");
    let (code, err) = r.finish();
    assert_eq!(code, Some(143), "{err}");
    let m = json(&json_path);
    assert_eq!(m["status"], "interrupted", "{m}");
    assert_eq!(m["signal"], "SIGTERM");
    // What it measured is written: a finished repetition makes the row (reps says how many).
    let done = m["done"].as_array().unwrap().len();
    let rows = std::fs::read_to_string(out.join("bench.csv")).map_or(0, |t| t.lines().count().saturating_sub(1));
    assert_eq!(rows, done, "bench.csv holds what bench.json lists");
    assert!(err.contains("bench interrupted by SIGTERM"), "{err}");
    assert_no_partial(tmp.path());
}
