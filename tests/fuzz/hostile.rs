//! The fuzz harness's hostile files (issue 19): checkpoints whose checksum is
//! valid but whose fields are not (classes out of range, duplicate or
//! out-of-range original ids, non-finite or out-of-range metrics rows, a NaN
//! wall time, counts that do not fit the sizes, a forged list of outputs), and
//! paths that are not regular files (a FIFO, `/dev/zero`, a directory, a
//! symbolic link to each) for every input flag. Each must be refused with exit
//! code 2 and a message, never a panic or a hang, and nothing may change in the
//! run's directory. Every case is reproducible from its seed.

use std::path::{Path, PathBuf};

use super::gen::Rng;
use skinswarm::checkpoint::{fnv1a64, Checkpoint};

/// Generated hostile checkpoints resumed as processes (a process each: about 0.1 s).
const CHECKPOINT_PROCESSES: u64 = 40;
/// Byte-level forgeries (random bytes, checksum recomputed) decoded in process.
const BYTE_CASES: u64 = 3000;

fn bin() -> std::process::Command {
    std::process::Command::new(env!("CARGO_BIN_EXE_skinswarm"))
}

fn shipped(name: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("scenarios").join(name)
}

/// A finished run of barrier.toml with a checkpoint at its last step (20),
/// snapshots at 0, 10 and 20 and frames every 10 steps: what the forgeries start from.
fn checkpointed(dir: &Path) {
    let o = bin()
        .args(["run", "-q", "--backend", "cpu", "--steps", "20", "--snapshots", "0,10,20", "--checkpoint-every", "10"])
        .args(["--frames", "every=10", "--size", "64x64", "--out"])
        .arg(dir)
        .arg(shipped("barrier.toml"))
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
}

/// One hostile change to a checkpoint, each certain to make it invalid; returns what it did.
fn forge(rng: &mut Rng, c: &mut Checkpoint) -> String {
    let a = &mut c.agents;
    let n = a.len();
    let nd = a.n_defense;
    let i = rng.below(n);
    let bad_float = *rng.pick(&[f32::NAN, f32::INFINITY, f32::NEG_INFINITY]);
    let k = rng.below(c.rows.len());
    match rng.below(22) {
        0 => {
            let d = rng.below(nd);
            a.class[d] = 3 + rng.below(1 << 20) as u32;
            format!("defense agent {d} class {}", a.class[d])
        }
        1 => {
            let t = nd + rng.below(n - nd);
            a.class[t] = *rng.pick(&[0, 1, 2, 4, 99, u32::MAX]);
            format!("threat agent {t} class {}", a.class[t])
        }
        2 => {
            let j = (i + 1 + rng.below(n - 1)) % n;
            a.orig_id[i] = a.orig_id[j];
            format!("orig_id {i} duplicates {j}")
        }
        3 => {
            a.orig_id[i] = n as u32 + rng.below(1 << 20) as u32;
            format!("orig_id {i} = {}", a.orig_id[i])
        }
        4 => {
            a.pos[i].x = bad_float;
            format!("pos {i} {bad_float}")
        }
        5 => {
            a.vel[i].y = bad_float;
            format!("vel {i} {bad_float}")
        }
        6 => {
            a.alert[i] = 2 + rng.below(1000) as u32;
            format!("alert {i}")
        }
        7 => {
            a.barrier[i] = 5 + rng.below(1000) as u32;
            format!("barrier {i}")
        }
        8 => {
            let r = &mut c.rows[k];
            let f = match rng.below(3) {
                0 => &mut r.lqi,
                1 => &mut r.psi,
                _ => &mut r.tdt,
            };
            *f = bad_float;
            format!("row {k} non-finite")
        }
        9 => {
            c.rows[k].lqi = 1.5 + rng.below(100) as f32;
            format!("row {k} lqi {}", c.rows[k].lqi)
        }
        10 => {
            c.rows[k].n_perceived = (n - nd) as u32 + 1 + rng.below(1000) as u32;
            format!("row {k} n_perceived {}", c.rows[k].n_perceived)
        }
        11 => {
            c.rows[k].n_barrier = nd as u32 + 1 + rng.below(1000) as u32;
            format!("row {k} n_barrier")
        }
        12 => {
            c.rows[k].dsr = -0.5;
            format!("row {k} dsr -0.5")
        }
        13 => {
            c.wall_time_s = *rng.pick(&[f64::NAN, f64::INFINITY, -1.0]);
            format!("wall time {}", c.wall_time_s)
        }
        14 => {
            let j = (k + 1) % c.rows.len();
            c.rows[k].step = c.rows[j].step;
            format!("row {k} step {}", c.rows[k].step)
        }
        15 => {
            c.snapshots_written.push(c.step + 1 + rng.below(100) as u32);
            "snapshot after the step".into()
        }
        16 => {
            c.frames_written += 1 + rng.below(100);
            format!("frames_written {}", c.frames_written)
        }
        17 => {
            let e = rng.below(c.outputs.len());
            c.outputs.remove(e);
            format!("output {e} left out")
        }
        18 => {
            let e = rng.below(c.outputs.len());
            c.outputs[e].0 =
                rng.pick(&["../../etc/passwd", "/etc/passwd", "metrics.csv", "snapshots/step_.csv"]).to_string();
            format!("output {e} renamed {}", c.outputs[e].0)
        }
        19 => {
            let e = rng.below(c.outputs.len());
            c.outputs[e].1 = rng.pick(&["", "fnv1a64:xyz", "sha256:00", "fnv1a64:0123456789abcdef0"]).to_string();
            format!("output {e} digest {:?}", c.outputs[e].1)
        }
        20 => {
            c.tracker.ct = Some(c.step + 1 + rng.below(1000) as u32);
            format!("ct {:?}", c.tracker.ct)
        }
        _ => {
            // One agent fewer, every array consistent: the sizes no longer fit the scenario.
            let last = a.orig_id.iter().position(|&id| id as usize == n - 1).unwrap();
            for v in [&mut a.class, &mut a.alert, &mut a.barrier, &mut a.orig_id] {
                v.remove(last);
            }
            a.pos.remove(last);
            a.vel.remove(last);
            "one agent fewer".into()
        }
    }
}

/// Resumes each generated forgery: exit 2 naming checkpoint.bin, no panic, nothing changed.
#[test]
fn hostile_checkpoints_with_valid_checksums_are_refused() {
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path().join("run");
    checkpointed(&dir);
    let good = std::fs::read(dir.join("checkpoint.bin")).unwrap();
    let kept: Vec<(&str, Vec<u8>)> = ["run.json", "metrics.csv", "snapshots/step_000020.csv"]
        .map(|f| (f, std::fs::read(dir.join(f)).unwrap()))
        .into();
    for seed in 0..CHECKPOINT_PROCESSES {
        let mut rng = Rng::new(seed ^ 0xC4EC_4901);
        let mut ck = Checkpoint::<glam::Vec2>::decode(&good, Path::new("checkpoint.bin")).unwrap();
        let changes: Vec<String> = (0..1 + rng.below(3)).map(|_| forge(&mut rng, &mut ck)).collect();
        std::fs::write(dir.join("checkpoint.bin"), ck.encode()).unwrap();
        let o = bin()
            .args([
                "run",
                "-q",
                "--backend",
                "cpu",
                "--steps",
                "30",
                "--frames",
                "every=10",
                "--size",
                "64x64",
                "--resume",
            ])
            .arg(&dir)
            .output()
            .unwrap();
        let e = String::from_utf8_lossy(&o.stderr);
        assert_eq!(o.status.code(), Some(2), "seed {seed} {changes:?}: {e}");
        assert!(e.contains("checkpoint.bin") && !e.contains("panicked"), "seed {seed} {changes:?}: {e}");
        for (f, bytes) in &kept {
            assert_eq!(&std::fs::read(dir.join(f)).unwrap(), bytes, "seed {seed} {changes:?}: {f} changed");
        }
    }
}

/// Random bytes over a real checkpoint's, its checksum recomputed, decoded in
/// process: an error or a checkpoint whose fields passed the checks, never a
/// panic or an allocation of the sizes the bytes claim.
#[test]
fn random_bytes_with_a_valid_checksum_never_panic_the_decoder() {
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path().join("run");
    checkpointed(&dir);
    let good = std::fs::read(dir.join("checkpoint.bin")).unwrap();
    let sc = skinswarm::Scenario::load(&shipped("barrier.toml"), &[]).unwrap();
    let (mut ok, mut refused) = (0, 0);
    for seed in 0..BYTE_CASES {
        let mut rng = Rng::new(seed ^ 0xB17E);
        let mut body = good[..good.len() - 8].to_vec();
        for _ in 0..1 + rng.below(4) {
            // Past the magic and version, so that the fields are reached.
            if body.len() <= 12 {
                break;
            }
            let at = 12 + rng.below(body.len() - 12);
            let end = (at + 8).min(body.len());
            match rng.below(3) {
                0 => body[at] = rng.next_u64() as u8,
                1 => body[at..end].fill(0xff),
                _ => body.truncate(at),
            }
        }
        let h = fnv1a64(&body);
        body.extend_from_slice(&h.to_le_bytes());
        let r = std::panic::catch_unwind(|| {
            Checkpoint::<glam::Vec2>::decode(&body, Path::new("checkpoint.bin"))
                .map(|c| c.check_matches(&sc, Path::new("c")))
        });
        match r {
            Err(_) => panic!("seed {seed}: the decoder panicked"),
            Ok(Ok(_)) => ok += 1,
            Ok(Err(e)) => {
                assert!(e.to_string().contains("checkpoint.bin"), "seed {seed}: {e}");
                refused += 1;
            }
        }
    }
    // Most forgeries are refused; the few accepted changed a bit no check can see (a float's low bits).
    assert!(refused > BYTE_CASES as usize / 2, "{ok} accepted, {refused} refused");
}

/// What a non-regular input is, made in `dir`: a FIFO, `/dev/zero`, a directory, and a link to each.
fn non_regular(dir: &Path) -> Vec<(PathBuf, &'static str)> {
    std::fs::create_dir_all(dir).unwrap();
    let fifo = dir.join("fifo.toml");
    let made = std::process::Command::new("mkfifo").arg(&fifo).status().unwrap();
    assert!(made.success());
    let sub = dir.join("adir.toml");
    std::fs::create_dir(&sub).unwrap();
    let mut v =
        vec![(fifo.clone(), "FIFO"), (PathBuf::from("/dev/zero"), "character device"), (sub.clone(), "directory")];
    for (target, what, name) in [
        (&fifo, "FIFO", "to_fifo.toml"),
        (&PathBuf::from("/dev/zero"), "character device", "to_zero.toml"),
        (&sub, "directory", "to_dir.toml"),
    ] {
        let link = dir.join(name);
        std::os::unix::fs::symlink(target, &link).unwrap();
        v.push((link, what));
    }
    v
}

/// Runs `args`, killing the process after 20 s (a hang); returns (code, stderr).
fn run_bounded(args: &[String]) -> (Option<i32>, String) {
    let err = tempfile::NamedTempFile::new().unwrap();
    let mut child = bin().args(args).stdout(std::process::Stdio::null()).stderr(err.reopen().unwrap()).spawn().unwrap();
    let t0 = std::time::Instant::now();
    let status = loop {
        if let Some(s) = child.try_wait().unwrap() {
            break s;
        }
        if t0.elapsed() > std::time::Duration::from_secs(20) {
            let _ = child.kill();
            let _ = child.wait();
            panic!("hang: {args:?}");
        }
        std::thread::sleep(std::time::Duration::from_millis(5));
    };
    (status.code(), std::fs::read_to_string(err.path()).unwrap_or_default())
}

/// Every input flag given each non-regular path: exit 2, a message naming the
/// path and what it is, within seconds (a FIFO never opened for writing would
/// block a reader forever, `/dev/zero` never ends).
#[test]
fn non_regular_paths_for_every_input_flag_are_refused() {
    let tmp = tempfile::tempdir().unwrap();
    let paths = non_regular(&tmp.path().join("inputs"));
    let out = tmp.path().join("out").display().to_string();
    let s = |p: &str| shipped(p).display().to_string();
    let scs = shipped("").display().to_string();
    // `X` stands for the non-regular path.
    let flags: Vec<Vec<String>> = [
        vec!["run", "--backend", "cpu", "-q", "X", "--out", &out],
        vec!["run", "--backend", "cpu", "-q", "--overlay", "X", &s("barrier.toml"), "--out", &out],
        vec!["validate", "X"],
        vec!["validate", "--overlay", "X", &s("barrier.toml")],
        vec!["verify", "X", "--steps", "2"],
        vec!["sweep", "--backend", "cpu", "X", "--out", &out],
        vec!["sweep", "--backend", "cpu", "--overlay", "X", "sweep_robustness", "--out", &out],
        vec!["fit", "--backend", "cpu", "X", "--out", &out],
        vec!["fit", "--backend", "cpu", "--overlay", "X", &s("fit_paper.toml"), "--out", &out],
        vec!["fit", "--backend", "cpu", &s("fit_paper.toml"), "--reach", "X", "--out", &out],
        vec!["bench", "--backends", "cpu", "--sizes", "300", "--steps", "2", "--scenario", "X", "--out", &out],
        vec!["bench", "--backends", "cpu", "--sizes", "300", "--steps", "2", "--sweep", "X", "--out", &out],
        vec!["figures", "--backend", "cpu", "--overlay", "X", "--out", &out],
        vec!["reproduce", "--backend", "cpu", "--scenarios", &scs, "--overlay", "X", "--out", &out],
        vec!["reproduce", "--backend", "cpu", "--scenarios", &scs, "--overlay", "none", "--fit", "X", "--out", &out],
        vec!["reproduce", "--backend", "cpu", "--scenarios", &scs, "--overlay", "none", "--reach", "X", "--out", &out],
    ]
    .into_iter()
    .map(|v| v.into_iter().map(String::from).collect())
    .collect();
    for (path, what) in &paths {
        let p = path.display().to_string();
        for f in &flags {
            let args: Vec<String> = f.iter().map(|a| if a == "X" { p.clone() } else { a.clone() }).collect();
            let (code, e) = run_bounded(&args);
            assert_eq!(code, Some(2), "{args:?}: {e}");
            assert!(e.contains(&p) && e.contains(what) && !e.contains("panicked"), "{args:?}: {e}");
            let _ = std::fs::remove_dir_all(&out);
        }
    }
    // Files inside a directory given: a run's checkpoint.bin and run.json, a sweep part.
    let run_dir = tmp.path().join("run");
    checkpointed(&run_dir);
    for name in ["checkpoint.bin", "run.json"] {
        for (path, what) in &paths {
            let target = run_dir.join(name);
            let saved = tmp.path().join("saved");
            std::fs::rename(&target, &saved).unwrap();
            std::os::unix::fs::symlink(path, &target).unwrap();
            let args: Vec<String> = ["run", "-q", "--backend", "cpu", "--steps", "30", "--resume"]
                .into_iter()
                .map(String::from)
                .chain([run_dir.display().to_string()])
                .collect();
            let (code, e) = run_bounded(&args);
            assert_eq!(code, Some(2), "{name} -> {}: {e}", path.display());
            assert!(e.contains(name) && e.contains(what), "{name} -> {}: {e}", path.display());
            std::fs::remove_file(&target).unwrap();
            std::fs::rename(&saved, &target).unwrap();
        }
    }
    let parts = tmp.path().join("parts");
    std::fs::create_dir(&parts).unwrap();
    for (k, (path, what)) in paths.iter().enumerate() {
        let part = parts.join(format!("sweep.part-0-of-{}.json", k + 1));
        std::os::unix::fs::symlink(path, &part).unwrap();
        let (code, e) = run_bounded(&["sweep-merge".into(), parts.display().to_string()]);
        assert_eq!(code, Some(2), "part -> {}: {e}", path.display());
        // The part set is incomplete too; whichever is said first, the part is named.
        assert!(e.contains("sweep.part-0-of-") && !e.contains("panicked"), "part -> {} ({what}): {e}", path.display());
        std::fs::remove_file(&part).unwrap();
    }
}
