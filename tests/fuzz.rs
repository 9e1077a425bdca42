//! Fuzz harness of scenario input: generated scenario files (every key of the
//! shipped scenarios mutated: wrong type, NaN, ±inf, 0, negative, huge, empty
//! and over-long arrays, unknown and duplicate keys) and generated flags; and
//! hostile sweep parts for `sweep-merge` (`fuzz/parts.rs`).
//! Every case must end in a scenario or a clear error (exit 0 or 2 with a
//! message), never a panic, a hang or a non-finite number in an output file.
//!
//! The validation cases run in process through the library (under
//! `catch_unwind`); a smaller number run as processes of the built binary:
//! `validate`, and short `run`s (few steps, few agents) on the CPU and, where
//! an adapter exists, the GPU backend. Each case is reproducible from its seed,
//! printed with the case on failure.

#[path = "fuzz/gen.rs"]
mod gen;
#[path = "fuzz/hostile.rs"]
mod hostile;
#[path = "fuzz/parts.rs"]
mod parts;

use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

use gen::{Flags, Rng, Seg};
use skinswarm::run::{BackendChoice, Engine};
use skinswarm::scenario::Overrides;
use skinswarm::Scenario;

/// Cases validated in process (the issue asks for at least 1,000 in all).
const IN_PROCESS_CASES: u64 = 1500;
/// `validate` cases run as processes.
const VALIDATE_PROCESSES: u64 = 24;
/// Short `run` cases on the CPU backend.
const CPU_RUNS: u64 = 16;
/// Short `run` cases on the GPU backend (lavapipe in CI).
const GPU_RUNS: u64 = 6;
/// The longest a case may take before it counts as a hang. A short run of at
/// most 63 agents for 5 steps takes well under a second; lavapipe's start-up
/// takes a few seconds on a loaded 2-core machine.
const CASE_TIMEOUT: Duration = Duration::from_secs(60);
/// The longest error message allowed: echoes of the input are cut (200
/// characters per quoted line, 1,000 per message line), so even the longest
/// legitimate message (a known-key list) stays far below this.
const MESSAGE_MAX_BYTES: usize = 4000;

/// The shipped scenario files (the sweep file is a scenario-shaped input that must be refused).
const SHIPPED: [&str; 6] =
    ["barrier.toml", "layering.toml", "scaling.toml", "threat_turn.toml", "traditional.toml", "sweep_robustness.toml"];

fn shipped(name: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("scenarios").join(name)
}

/// A shipped scenario resolved (every key present, the optional ones too), as a table.
fn resolved(name: &str) -> toml::Table {
    let mut sc = Scenario::load(&shipped(name), &[]).expect("shipped scenarios are valid");
    sc.render.camera_center = Some([1.0, -1.0].into());
    toml::Table::try_from(sc).expect("a scenario serializes")
}

/// One generated case: the file text, the flags and what was changed.
struct Case {
    seed: u64,
    base: &'static str,
    text: String,
    flags: Flags,
    changes: Vec<String>,
}

impl std::fmt::Display for Case {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "case seed {} on {}: {:?} flags {:?}", self.seed, self.base, self.changes, self.flags.args())
    }
}

/// Generates case `seed`: one of the shipped scenarios, resolved, with 0 to 3
/// mutations, and flags.
fn case(seed: u64, for_run: bool) -> Case {
    let mut rng = Rng::new(seed.wrapping_mul(0x2545_F491_4F6C_DD1D) ^ 0x5EED);
    let scenarios = if for_run { &SHIPPED[..5] } else { &SHIPPED[..] };
    let base = *rng.pick(scenarios);
    if base == "sweep_robustness.toml" {
        let text = std::fs::read_to_string(shipped(base)).unwrap();
        return Case { seed, base, text, flags: Flags::default(), changes: vec!["a sweep file".into()] };
    }
    let mut table = resolved(base);
    let leaves: Vec<Vec<Seg>> = gen::leaves(&table);
    let mut changes = Vec::new();
    // Runs get fewer mutations so that some of them pass validation and run.
    let n = if for_run { rng.below(3) } else { rng.below(4) };
    for _ in 0..n {
        changes.push(gen::mutate(&mut rng, &mut table, &leaves, if for_run { 0.85 } else { 0.5 }));
    }
    let text = gen::render(&mut rng, &table, &mut changes);
    let flags = gen::flags(&mut rng, &resolved(base), &leaves, for_run);
    Case { seed, base, text, flags, changes }
}

/// Checks an error message: it names the file or the flag, and is bounded.
fn check_message(msg: &str, file: &str, case: &Case) {
    assert!(!msg.trim().is_empty(), "empty message for {case}");
    assert!(msg.len() <= MESSAGE_MAX_BYTES, "message of {} bytes for {case}: {}", msg.len(), &msg[..300]);
    // A sweep file's error may name its base scenario instead (resolved next to it).
    let names_a_file = msg.contains(file) || (case.base.starts_with("sweep") && msg.contains(".toml"));
    assert!(names_a_file || msg.contains("--"), "message names neither the file nor an option for {case}: {msg}");
}

/// Checks an accepted scenario: every number in it is finite and the derived sizes are usable.
fn check_accepted(sc: &Scenario, case: &Case) {
    let json = serde_json::to_value(sc).unwrap();
    let nulls = nulls_in(&json, "");
    assert!(nulls.iter().all(|k| k == "render.camera_center"), "non-finite {nulls:?} accepted in {case}");
    assert!(sc.n_defense() >= 1, "no defense agent accepted in {case}");
    for (what, v) in [("cell_size", sc.cell_size()), ("coarse_cell_size", sc.coarse_cell_size())] {
        assert!(v.is_finite() && v > 0.0, "{what} = {v} for {case}");
    }
    assert!(sc.output.snapshots.iter().all(|&s| s <= sc.steps), "snapshot past the last step in {case}");
    assert!(skinswarm::scenario::input::check_name(&sc.name).is_ok(), "bad name accepted in {case}");
}

/// Dotted paths of the `null`s in a JSON value (serde_json writes non-finite floats as null).
fn nulls_in(v: &serde_json::Value, at: &str) -> Vec<String> {
    let join = |k: &str| if at.is_empty() { k.to_string() } else { format!("{at}.{k}") };
    match v {
        serde_json::Value::Null => vec![at.to_string()],
        serde_json::Value::Object(m) => m.iter().flat_map(|(k, v)| nulls_in(v, &join(k))).collect(),
        serde_json::Value::Array(a) => {
            a.iter().enumerate().flat_map(|(i, v)| nulls_in(v, &format!("{at}[{i}]"))).collect()
        }
        _ => Vec::new(),
    }
}

#[test]
fn generated_scenarios_and_flags_validate_in_process_without_panics() {
    let start = Instant::now();
    let (mut accepted, mut refused) = (0, 0);
    let mut failures = Vec::new();
    // `FUZZ_CASES=N` runs more cases (a longer hunt than CI's).
    let cases = std::env::var("FUZZ_CASES").ok().and_then(|n| n.parse().ok()).unwrap_or(IN_PROCESS_CASES);
    for seed in 0..cases {
        let case = case(seed, false);
        let f = &case.flags;
        let ov = Overrides {
            set: f.set.clone(),
            seed: f.seed,
            steps: f.steps,
            snapshots: f.snapshots.clone(),
            scale: f.scale,
            overlays: Vec::new(),
        };
        let path = Path::new("fuzz.toml");
        let result = std::panic::catch_unwind(|| Scenario::from_toml_with(&case.text, path, &ov));
        match result {
            Err(_) => panic!("panic in validation: {case}"),
            Ok(Ok((sc, _notes))) => {
                check_accepted(&sc, &case);
                if let Err(why) = tiny_run(&sc) {
                    failures.push(format!("{why}: {case}"));
                }
                accepted += 1;
            }
            Ok(Err(e)) => {
                check_message(&e.to_string(), "fuzz.toml", &case);
                refused += 1;
            }
        }
    }
    eprintln!(
        "{cases} in-process cases: {accepted} accepted, {refused} refused, {:.2} s",
        start.elapsed().as_secs_f64()
    );
    assert!(failures.is_empty(), "{} accepted scenarios failed a short run:\n{}", failures.len(), failures.join("\n"));
    // The generator must reach both outcomes, or it tests nothing on one side.
    assert!(accepted >= cases / 20 && refused >= cases / 2, "{accepted} / {refused}");
}

/// Runs an accepted scenario for 3 steps at no more than 100 agents on the CPU
/// backend, in process: it must end, without a panic, and every metric it
/// reports must be finite (a typed error, such as the finite-state guard's, is a clean end).
fn tiny_run(sc: &Scenario) -> Result<(), String> {
    let mut sc = sc.clone();
    sc.steps = 3;
    sc.output.snapshots.clear();
    if sc.n_defense() + sc.n_threat() > 100 {
        sc.scale_to(100);
    }
    if sc.n_defense() == 0 {
        return Ok(());
    }
    // On a thread of its own, so that a hang is a failure after the timeout, not a stalled test.
    let (tx, rx) = std::sync::mpsc::channel();
    std::thread::spawn(move || {
        let mut bad = None;
        let r = std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| {
            let (mut engine, _) = Engine::new(&sc, BackendChoice::Cpu)?;
            skinswarm::run::simulate(&sc, &mut engine, |m, _, _| {
                let nulls = nulls_in(&serde_json::to_value(m).unwrap(), "");
                if !nulls.is_empty() && bad.is_none() {
                    bad = Some(format!("non-finite {nulls:?} at step {}", m.step));
                }
                true
            })
        }));
        let _ = tx.send(match (r, bad) {
            (Err(_), _) => Err("panic in a short CPU run".to_string()),
            (Ok(_), Some(b)) => Err(b),
            // A typed error (the finite-state guard's, for one) is a clean end.
            (Ok(Err(e)), None) if !e.to_string().is_empty() => Ok(()),
            (Ok(Err(_)), None) => Err("an error without a message".to_string()),
            (Ok(Ok(_)), None) => Ok(()),
        });
    });
    rx.recv_timeout(CASE_TIMEOUT).unwrap_or_else(|_| Err(format!("no end of a short CPU run after {CASE_TIMEOUT:?}")))
}

/// Runs the binary with `args`, killing it after [`CASE_TIMEOUT`]; returns (exit code, stderr).
fn run_bin(args: &[String], case: &Case) -> (i32, String) {
    let tmp_err = tempfile::NamedTempFile::new().unwrap();
    let mut child = Command::new(env!("CARGO_BIN_EXE_skinswarm"))
        .args(args)
        .stdout(Stdio::null())
        .stderr(tmp_err.reopen().unwrap())
        .spawn()
        .unwrap();
    let start = Instant::now();
    let status = loop {
        if let Some(s) = child.try_wait().unwrap() {
            break s;
        }
        if start.elapsed() > CASE_TIMEOUT {
            let _ = child.kill();
            let _ = child.wait();
            panic!("hang: no exit after {CASE_TIMEOUT:?} for {case}");
        }
        std::thread::sleep(Duration::from_millis(10));
    };
    let err = std::fs::read_to_string(tmp_err.path()).unwrap_or_default();
    (status.code().unwrap_or(-1), err)
}

/// Checks that a process ended with exit 0, or 2 with an error message; never a panic or a signal.
fn check_exit(code: i32, err: &str, file: &str, case: &Case) {
    assert!(!err.contains("panicked"), "panic for {case}:\n{err}");
    match code {
        0 => {}
        2 => {
            assert!(err.contains("error: "), "exit 2 without an error message for {case}:\n{err}");
            check_message(err, file, case);
        }
        other => panic!("exit {other} for {case}:\n{err}"),
    }
}

#[test]
fn generated_validate_processes_exit_0_or_2() {
    let tmp = tempfile::tempdir().unwrap();
    for seed in 0..VALIDATE_PROCESSES {
        let case = case(1_000_000 + seed, false);
        let file = tmp.path().join(format!("fuzz{seed}.toml"));
        std::fs::write(&file, &case.text).unwrap();
        let mut args = vec!["validate".to_string(), file.display().to_string()];
        for s in &case.flags.set {
            args.extend(["--set".to_string(), s.clone()]);
        }
        if seed % 3 == 0 {
            args.push("--print".into());
        }
        let (code, err) = run_bin(&args, &case);
        check_exit(code, &err, &format!("fuzz{seed}.toml"), &case);
    }
}

/// Runs `count` generated short runs on `backend` and checks their exits and output files.
fn short_runs(backend: &str, first_seed: u64, count: u64) -> (u64, u64) {
    let tmp = tempfile::tempdir().unwrap();
    let (mut ran, mut refused) = (0, 0);
    for seed in first_seed..first_seed + count {
        let case = case(seed, true);
        let file = tmp.path().join(format!("fuzz{seed}.toml"));
        std::fs::write(&file, &case.text).unwrap();
        let out = tmp.path().join(format!("out{seed}"));
        let mut args: Vec<String> =
            ["run", "-q", "--backend", backend, "--out"].iter().map(|s| s.to_string()).collect();
        args.push(out.display().to_string());
        args.push(file.display().to_string());
        args.extend(case.flags.args());
        if seed % 4 == 0 {
            args.extend(["--frames", "every=2", "--size", "96x64"].iter().map(|s| s.to_string()));
        }
        let (code, err) = run_bin(&args, &case);
        check_exit(code, &err, &format!("fuzz{seed}.toml"), &case);
        if code == 0 {
            check_outputs(&out, &case);
            ran += 1;
        } else {
            if std::env::var_os("FUZZ_VERBOSE").is_some() {
                eprintln!("refused: {}", err.lines().next().unwrap_or(""));
            }
            refused += 1;
        }
    }
    (ran, refused)
}

/// Every number in every output file of a finished run is finite.
fn check_outputs(dir: &Path, case: &Case) {
    let mut files = vec![dir.join("metrics.csv"), dir.join("summary.json"), dir.join("run.json")];
    if let Ok(rd) = std::fs::read_dir(dir.join("snapshots")) {
        files.extend(rd.map(|e| e.unwrap().path()));
    }
    for f in files {
        let text = std::fs::read_to_string(&f).unwrap_or_else(|e| panic!("{}: {e} for {case}", f.display()));
        if f.extension().is_some_and(|e| e == "json") {
            let v: serde_json::Value = serde_json::from_str(&text).unwrap();
            // serde_json writes a non-finite float as null. The numbers checked: the
            // whole summary (its `ct` and `alert_latency` are null for "never") and the scenario of the
            // manifest (its `render.camera_center` is null for "follow the groups");
            // the manifest's other nulls mean "none" (adapter, error, checkpoint).
            let checked = |k: &String| {
                let summary = f.ends_with("summary.json") && k != "ct" && k != "alert_latency";
                summary || (k.starts_with("scenario.") && k != "scenario.render.camera_center")
            };
            let bad: Vec<String> = nulls_in(&v, "").into_iter().filter(checked).collect();
            assert!(bad.is_empty(), "{}: null (non-finite) at {bad:?} for {case}", f.display());
        } else {
            for (n, line) in text.lines().enumerate().skip(1) {
                for field in line.split(',') {
                    let bad = field.parse::<f64>().is_ok_and(|x| !x.is_finite());
                    assert!(!bad, "{}:{}: non-finite `{field}` for {case}", f.display(), n + 1);
                }
            }
        }
    }
}

#[test]
fn generated_short_cpu_runs_exit_0_or_2_with_finite_outputs() {
    let (ran, refused) = short_runs("cpu", 2_000_000, CPU_RUNS);
    eprintln!("{CPU_RUNS} cpu runs: {ran} ran, {refused} refused");
    assert!(ran >= 1, "no generated run passed validation: the harness runs nothing");
}

#[test]
fn generated_short_gpu_runs_exit_0_or_2_with_finite_outputs() {
    if skinswarm::gpu::list_adapters().is_empty() {
        assert!(std::env::var_os("CI").is_none(), "CI is set but wgpu sees no adapter");
        eprintln!("\n*** SKIPPED: no GPU adapter ***\n");
        return;
    }
    let (ran, refused) = short_runs("gpu", 3_000_000, GPU_RUNS);
    eprintln!("{GPU_RUNS} gpu runs: {ran} ran, {refused} refused");
    assert!(ran >= 1, "no generated GPU run passed validation: the harness runs nothing");
}

#[test]
fn hostile_sweep_parts_are_refused_naming_a_part_never_a_panic() {
    let start = Instant::now();
    let t = parts::template();
    let (mut merged, mut failures) = (0, Vec::new());
    for seed in 0..parts::IN_PROCESS_CASES {
        match parts::check_in_process(&t, seed) {
            Ok(m) => merged += m as u64,
            Err(why) => failures.push(why),
        }
    }
    for seed in 0..parts::PROCESS_CASES {
        if let Err(why) = parts::check_process(&t, 1_000_000 + seed) {
            failures.push(why);
        }
    }
    eprintln!(
        "{} sweep-part cases: {merged} merged, the rest refused, {:.2} s",
        parts::IN_PROCESS_CASES + parts::PROCESS_CASES,
        start.elapsed().as_secs_f64()
    );
    assert!(failures.is_empty(), "{} sweep-part cases failed:\n{}", failures.len(), failures.join("\n"));
    // Most cases are refused, and the benign ones (a wall time, a thread count) still merge.
    assert!((1..parts::IN_PROCESS_CASES / 2).contains(&merged), "{merged} merged");
}

/// Prints case `FUZZ_CASE` (its seed; runs use seeds from 2,000,000) and its
/// file, to reproduce a failure: `FUZZ_CASE=2000001 cargo test --release --test
/// fuzz print_case -- --ignored --nocapture`.
#[test]
#[ignore = "a tool to reproduce a case, not a check"]
fn print_case() {
    let seed: u64 = std::env::var("FUZZ_CASE").expect("set FUZZ_CASE").parse().expect("FUZZ_CASE is a seed");
    let case = case(seed, seed >= 2_000_000);
    println!("{case}\n{}", case.text);
}
