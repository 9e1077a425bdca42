//! A newcomer's first hour (issue 19): installing with the lock file, the
//! shipped scenarios by name from any directory, `reproduce` outside the
//! checkout, one camera for a run's frames, progress bars on a terminal only,
//! notes said once, one default backend, `run --resume DIR` alone, the
//! messages for mistyped keys and wrong types, and `--scale` with a threat
//! that keeps its gap to the defense.

use std::path::{Path, PathBuf};
use std::process::Output;

mod common;
use common::{bin, scenario_path, stderr};

fn root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

fn run_in(dir: &Path, args: &[&str]) -> Output {
    bin().current_dir(dir).args(args).output().unwrap()
}

#[test]
fn the_readme_installs_with_the_lock_file() {
    let readme = std::fs::read_to_string(root().join("README.md")).unwrap();
    assert!(readme.contains("cargo install --locked --path ."), "the README installs with --locked");
    assert!(!readme.contains("cargo install --path ."), "no install without the lock file is shown");
}

#[test]
fn shipped_scenarios_run_by_name_from_any_directory() {
    let tmp = tempfile::tempdir().unwrap();
    let o = run_in(tmp.path(), &["run", "barrier", "--steps", "3", "--backend", "cpu", "--out", "a", "--quiet"]);
    assert!(o.status.success(), "{}", stderr(&o));
    let m: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(tmp.path().join("a/run.json")).unwrap()).unwrap();
    assert_eq!(m["scenario_file"], "built-in:scenarios/barrier.toml");
    // The built-in copy is the file: the same metrics as the path, byte for byte.
    let file = scenario_path("barrier.toml");
    let o = run_in(
        tmp.path(),
        &["run", file.to_str().unwrap(), "--steps", "3", "--backend", "cpu", "--out", "b", "--quiet"],
    );
    assert!(o.status.success(), "{}", stderr(&o));
    let read = |d: &str| std::fs::read(tmp.path().join(d).join("metrics.csv")).unwrap();
    assert_eq!(read("a"), read("b"));
    // `barrier.toml` names it too; a sweep by name is recognised by validate.
    let o = run_in(tmp.path(), &["validate", "barrier.toml"]);
    assert!(o.status.success() && stderr(&o).contains("built-in:scenarios/barrier.toml: valid"), "{}", stderr(&o));
    let o = run_in(tmp.path(), &["validate", "sweep_robustness"]);
    assert!(stderr(&o).contains("run it with `skinswarm sweep sweep_robustness`"), "{}", stderr(&o));
    // A file path wins over the built-in name.
    std::fs::write(tmp.path().join("barrier"), "name = \"mine\"\nsteps = 2\n").unwrap();
    let o = run_in(tmp.path(), &["validate", "barrier"]);
    assert!(
        o.status.success() && stderr(&o).contains("barrier: valid (") && stderr(&o).contains("2 steps"),
        "{}",
        stderr(&o)
    );
    // A name that is neither: exit 2, naming the shipped ones.
    let o = run_in(tmp.path(), &["run", "barier", "--out", "c"]);
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
    assert!(stderr(&o).contains("no file `barier`") && stderr(&o).contains("two_fronts"), "{}", stderr(&o));
}

#[test]
fn reproduce_outside_the_checkout_says_where_its_inputs_are() {
    let tmp = tempfile::tempdir().unwrap();
    let o = run_in(tmp.path(), &["reproduce", "--out", "r", "--seeds", "1"]);
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
    let err = stderr(&o);
    assert!(err.contains("run it from the repository's root") && err.contains("--scenarios DIR"), "{err}");
    assert!(!tmp.path().join("r").exists(), "nothing written");
}

/// The pixel centroid of the defense leader's circle (its own colour) in a frame.
fn leader_centroid(png: &Path) -> (f64, f64) {
    let img = image::open(png).unwrap().to_rgba8();
    let want = skinswarm::render::palette::DEFENSE_LEADER;
    let (mut sx, mut sy, mut n) = (0.0, 0.0, 0.0);
    for (x, y, p) in img.enumerate_pixels() {
        if p.0 == want {
            sx += x as f64;
            sy += y as f64;
            n += 1.0;
        }
    }
    assert!(n > 0.0, "{}: no pixel of the defense leader's colour", png.display());
    (sx / n, sy / n)
}

#[test]
fn a_runs_frames_share_one_camera_by_default() {
    let tmp = tempfile::tempdir().unwrap();
    let frames = |camera: Option<&str>, out: &str| {
        let mut args = vec!["run", "barrier", "--steps", "160", "--backend", "cpu", "--quiet", "--out", out];
        args.extend(["--frames", "at=0,160", "--size", "320x240"]);
        if let Some(c) = camera {
            args.extend(["--camera", c]);
        }
        let o = run_in(tmp.path(), &args);
        assert!(o.status.success(), "{}", stderr(&o));
        let f = |s: u32| leader_centroid(&tmp.path().join(out).join(format!("frames/frame_{s:06}.png")));
        (f(0), f(160))
    };
    // The defended point q_d does not move in barrier.toml: with one camera it
    // stays on the same pixel (the circle is drawn at the same place; agents
    // over it move the centroid of its visible pixels by under a pixel here).
    let (a, b) = frames(None, "run");
    assert!((a.0 - b.0).abs() < 1.0 && (a.1 - b.1).abs() < 1.0, "{a:?} {b:?}");
    // Fitted per frame, the box shrinks as the threat comes in from x = 295,
    // so q_d moves across the frame (by tens of pixels at 320 x 240).
    let (a, b) = frames(Some("frame"), "frame");
    assert!((a.0 - b.0).abs() > 10.0, "{a:?} {b:?}");
}

/// A small robustness sweep of `steps` steps in `dir`.
fn small_sweep(dir: &Path, steps: u32) -> PathBuf {
    let p = dir.join("small_sweep.toml");
    let base = scenario_path("layering.toml");
    std::fs::write(
        &p,
        format!(
            "scenario = {:?}\noverrides = [\"skin.k_damp=0.5\", \"steps={steps}\", \"output.snapshots=[]\"]\ndelta_d = [-1, 0]\nf_scale_factor = [1.0]\nseeds = [1, 2]\n",
            base.display().to_string()
        ),
    )
    .unwrap();
    p
}

#[test]
fn progress_bars_draw_on_a_terminal_and_stay_out_of_pipes() {
    let tmp = tempfile::tempdir().unwrap();
    let sweep = small_sweep(tmp.path(), 600);
    // In a pipe: the one-line result, no bar, no escape codes.
    let o = run_in(tmp.path(), &["sweep", sweep.to_str().unwrap(), "--out", "p", "--backend", "cpu"]);
    let err = stderr(&o);
    assert!(o.status.success(), "{err}");
    assert!(!err.contains('\x1b') && !err.contains('\r') && !err.contains("steps ("), "{err}");
    // On a terminal (a pty from `script`): the sweep's bar.
    if std::process::Command::new("script").arg("--version").output().is_err() {
        eprintln!("SKIPPED the terminal half: no `script` (util-linux) to give the command a pty");
        return;
    }
    let cmd = format!("{} sweep {} --out t --backend cpu", env!("CARGO_BIN_EXE_skinswarm"), sweep.display());
    let o = std::process::Command::new("script")
        .current_dir(tmp.path())
        .args(["-qec", &cmd, "/dev/null"])
        .output()
        .unwrap();
    let out = String::from_utf8_lossy(&o.stdout);
    assert!(o.status.success(), "{out}");
    assert!(out.contains("sweep of 4 runs") && out.contains("/600 steps"), "{out}");
}

#[test]
fn a_command_of_many_runs_says_its_backend_once() {
    let tmp = tempfile::tempdir().unwrap();
    // figures over small copies of the shipped scenarios (60 agents, one seed per sweep point).
    let sc = tmp.path().join("sc");
    std::fs::create_dir(&sc).unwrap();
    for (name, text) in skinswarm::shipped::FILES {
        let text = match name {
            n if n.starts_with("sweep") => text
                .lines()
                .map(|l| if l.starts_with("seeds") { "seeds = [1]" } else { l })
                .collect::<Vec<_>>()
                .join("\n"),
            n if n.starts_with("fit") || n.starts_with("scaling") || n.ends_with("_large.toml") => text.to_string(),
            _ => format!("{text}\n[scale]\nagents = 60\n"),
        };
        std::fs::write(sc.join(name), text).unwrap();
    }
    let o = run_in(tmp.path(), &["figures", "--scenarios", "sc", "--out", "f", "--backend", "cpu"]);
    let err = stderr(&o);
    assert!(o.status.success(), "{err}");
    assert_eq!(err.matches("requested with --backend cpu").count(), 1, "{err}");
    // Not requested: the default is `auto` for every command, which says what it found.
    let o = run_in(tmp.path(), &["sweep", small_sweep(tmp.path(), 5).to_str().unwrap(), "--out", "s"]);
    let err = stderr(&o);
    assert!(o.status.success(), "{err}");
    assert!(!err.contains("requested with"), "{err}");
    assert!(err.contains("--backend auto"), "{err}");
}

#[test]
fn resume_needs_only_the_directory_and_its_hint_says_so() {
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path().join("r");
    let d = dir.to_str().unwrap();
    // Stopped after step 10 by the test seam (a panic): no checkpoint; so use
    // --steps to stop and --resume with more steps, with --scale given first.
    let args = ["run", "barrier", "--scale", "400", "--steps", "10", "--backend", "cpu", "--quiet", "--out", d];
    let o = run_in(tmp.path(), &[&args[..], &["--checkpoint-every", "10"]].concat());
    assert!(o.status.success(), "{}", stderr(&o));
    let o = run_in(tmp.path(), &["run", "--resume", d, "--steps", "20", "--backend", "cpu", "--quiet"]);
    assert!(o.status.success(), "{}", stderr(&o));
    // The same as a straight run of 20 steps at that scale.
    let straight = tmp.path().join("s");
    let o = run_in(
        tmp.path(),
        &[
            "run",
            "barrier",
            "--scale",
            "400",
            "--steps",
            "20",
            "--backend",
            "cpu",
            "--quiet",
            "--out",
            straight.to_str().unwrap(),
        ],
    );
    assert!(o.status.success(), "{}", stderr(&o));
    assert_eq!(std::fs::read(dir.join("metrics.csv")).unwrap(), std::fs::read(straight.join("metrics.csv")).unwrap());
    // With the scenario and a --set that does not match, the check stays.
    let o = run_in(tmp.path(), &["run", "barrier", "--resume", d, "--steps", "30", "--set", "seed=9", "--quiet"]);
    assert_ne!(o.status.code(), Some(0));
    assert!(stderr(&o).contains("another scenario"), "{}", stderr(&o));
    // Alone, a flag that changes the scenario is refused with what to do.
    let o = run_in(tmp.path(), &["run", "--resume", d, "--steps", "30", "--set", "seed=9"]);
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
    assert!(stderr(&o).contains("give the scenario"), "{}", stderr(&o));
}

#[test]
fn mistyped_keys_get_a_suggestion_and_types_are_said_plainly() {
    let tmp = tempfile::tempdir().unwrap();
    let bad = tmp.path().join("bad.toml");
    std::fs::write(&bad, "[defense]\nv_mx = 3\n").unwrap();
    let o = run_in(tmp.path(), &["validate", "bad.toml"]);
    assert_eq!(o.status.code(), Some(2));
    assert!(stderr(&o).contains("did you mean `v_max`?"), "{}", stderr(&o));
    let o = run_in(tmp.path(), &["validate", "barrier", "--set", "defense.vmax=3"]);
    assert!(stderr(&o).contains("did you mean `v_max`?"), "{}", stderr(&o));
    let o = run_in(tmp.path(), &["validate", "barrier", "--set", "defense.v_max=fast"]);
    assert!(stderr(&o).contains("expected a number") && !stderr(&o).contains("f32"), "{}", stderr(&o));
    let o = run_in(tmp.path(), &["validate", "barrier", "--set", "steps=1.5"]);
    assert!(stderr(&o).contains("expected a whole number") && !stderr(&o).contains("u32"), "{}", stderr(&o));
    // A key far from every known one gets no guess.
    let o = run_in(tmp.path(), &["validate", "barrier", "--set", "defense.zzzzzz=3"]);
    assert!(!stderr(&o).contains("did you mean"), "{}", stderr(&o));
}

#[test]
fn keep_gap_scaling_brings_the_threat_to_the_ring_at_any_size() {
    use skinswarm::scenario::Overrides;
    let load = |n: u64, mode: &str| {
        let ov = Overrides { scale: Some(n), set: vec![format!("scale.threat_path={mode}")], ..Default::default() };
        skinswarm::Scenario::load_with(&scenario_path("barrier.toml"), &ov).unwrap().0
    };
    let base = skinswarm::Scenario::load(&scenario_path("barrier.toml"), &[]).unwrap();
    let n0 = (base.n_defense() + base.n_threat()) as f64;
    // The threat swarm's front to the defense's extent (barrier.toml: its initial scatter,
    // placement radius 45, wider than the outer ring, 35): the disk's centre is
    // `swarm_behind` behind the leader's start, on the x axis, so the front is at
    // start - (swarm radius - swarm_behind); and the front's lead on the leader.
    let extent_of = |sc: &skinswarm::Scenario| sc.skin.r_target[2].max(sc.placement.defense_radius);
    let lead_of = |sc: &skinswarm::Scenario| sc.placement.threat_radius - sc.threat.swarm_behind;
    let gap_of = |sc: &skinswarm::Scenario| sc.threat.waypoints[0][0] - lead_of(sc) - extent_of(sc);
    let (gap0, lead0) = (gap_of(&base), lead_of(&base));
    assert_eq!(base.threat.swarm_behind, 0.0);
    for n in [10_000u64, 1_000_000] {
        let s = (n as f64 / n0).sqrt() as f32;
        let kept = load(n, "keep_gap");
        // The swarm's front starts as far from the (scaled) defense, and as far ahead of
        // its leader, as at 252 agents (its disk grows behind the leader); the end, q_d, stays.
        let gap = gap_of(&kept);
        assert!((gap - gap0).abs() < 1e-3 * gap0, "N = {n}: gap {gap} vs {gap0}");
        assert!((lead_of(&kept) - lead0).abs() < 1e-3 * lead0, "N = {n}: lead {} vs {lead0}", lead_of(&kept));
        assert!(
            (kept.placement.threat_radius - base.placement.threat_radius * s).abs()
                < 1e-3 * kept.placement.threat_radius
        );
        assert_eq!(kept.threat.waypoints[1], base.threat.waypoints[1]);
        // The default scales the whole path.
        let scaled = load(n, "scaled");
        assert!(
            (scaled.threat.waypoints[0][0] - base.threat.waypoints[0][0] * s).abs()
                < 1e-3 * scaled.threat.waypoints[0][0]
        );
    }
    // The shipped large scenario uses it.
    let big = skinswarm::shipped::scenario("barrier_large.toml", &[]).unwrap();
    assert_eq!(big.scale.threat_path, skinswarm::scenario::ThreatPath::KeepGap);
}

/// Distance from `q_d` of the threat swarm's front (its agent nearest `q_d`).
fn threat_front(a: &skinswarm::state::Agents, q_d: glam::Vec2) -> f32 {
    let threat = |i: &usize| a.class[*i] >= skinswarm::params::THREAT_CLASS;
    (0..a.pos.len()).filter(threat).map(|i| (a.pos[i] - q_d).length()).fold(f32::INFINITY, f32::min)
}

#[test]
fn keep_gap_places_the_swarm_front_ahead_of_its_leader_at_1e5_agents() {
    // No stepping: the initial placement of `barrier_large` (100,000 agents). Its front
    // must start as far from the defense's extent, and as far ahead of its leader, as
    // barrier.toml's own at 252 agents (the disk's edge: 30 ahead of the leader, which
    // starts at 295; the extent is 45). Tolerance: the nearest of 50,000 points uniform
    // in a disk of radius R = 598 lies within about (3 pi R^2 / (4 n sqrt(2 R)))^(2/3)
    // = 0.6 of the disk's edge; 3 is five times that.
    let big = skinswarm::shipped::scenario("barrier_large.toml", &[]).unwrap();
    let q_d = glam::Vec2::from(big.defense.leader_position);
    let a = skinswarm::state::initial_agents(&big);
    let front = threat_front(&a, q_d);
    let extent = big.skin.r_target[2].max(big.placement.defense_radius);
    let leader = (glam::Vec2::from(big.threat.waypoints[0]) - q_d).length();
    let (gap0, lead0) = (295.0 - 30.0 - 45.0, 30.0);
    assert!((front - extent - gap0).abs() < 3.0, "front {front} - extent {extent} vs gap {gap0}");
    assert!((leader - front - lead0).abs() < 3.0, "leader {leader}, front {front}: lead vs {lead0}");
    // Every threat agent starts outside the defense's scatter.
    let defense = (0..a.pos.len()).filter(|&i| a.class[i] < skinswarm::params::THREAT_CLASS);
    let defense_max = defense.map(|i| (a.pos[i] - q_d).length()).fold(0.0, f32::max);
    assert!(defense_max <= extent + 1e-3 && front > extent, "defense to {defense_max}, front {front}");
}

#[test]
fn keep_gap_fronts_advance_as_at_the_files_size() {
    // barrier.toml at 252 agents: its front advances 113 toward q_d in the first 100
    // steps (266.0 -> 152.7, CPU, seed 1), its leader 130 (1.3 per step). Scaled to
    // 10,000 agents with `keep_gap` the front must advance too, by at least half the
    // leader's travel: centred on its leader (the placement before issue 19's fix) it
    // fell back instead, by 188 at 100,000 agents. 1e6 agent-steps: well under a second.
    use skinswarm::run::{BackendChoice, Engine};
    let ov = skinswarm::scenario::Overrides {
        scale: Some(10_000),
        set: vec!["scale.threat_path=keep_gap".into(), "steps=100".into(), "output.snapshots=[]".into()],
        ..Default::default()
    };
    let sc = skinswarm::Scenario::load_with(&scenario_path("barrier.toml"), &ov).unwrap().0;
    let q_d = glam::Vec2::from(sc.defense.leader_position);
    let start = threat_front(&skinswarm::state::initial_agents(&sc), q_d);
    let (mut engine, _) = Engine::new(&sc, BackendChoice::Cpu).unwrap();
    let mut fronts = Vec::new();
    skinswarm::run::simulate(&sc, &mut engine, |m, a, _| {
        if m.step % 25 == 0 {
            fronts.push(threat_front(a, q_d));
        }
        true
    })
    .unwrap();
    let end = *fronts.last().unwrap();
    assert!(start - end >= 65.0, "the front went from {start} to {end} in 100 steps ({fronts:?})");
    // It never falls back on the way.
    assert!(fronts.iter().all(|&f| f <= start + 1.0), "{fronts:?} from {start}");
}
