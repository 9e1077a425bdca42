//! The constrained network (issue 22; docs/model.md, "A constrained network
//! (issue 22)"): an ideal `[network]` table changes nothing, the network pass
//! at zero delay, loss and bandwidth is `propagate` bit for bit, and on small
//! hand-built formations (a chain of defenders one link apart, a star) the
//! alert and report timings are the ones the equations give: one hop per
//! step plus the delay, a geometric wait per lossy hop, exactly `m` relays
//! from a sender of more than `m` neighbours, reports `k` steps late.
//! Resumed runs equal straight ones; on the GPU (lavapipe in CI) `verify`
//! agrees pass by pass and ensembles of mixed networks equal their members.

use glam::Vec2;
use skinswarm::cpu::CpuSim;
use skinswarm::params::THREAT_CLASS;
use skinswarm::state::{Agents, Leaders};
use skinswarm::Scenario;

mod common;
use common::{bin, run_files, scenario_path, stderr};

fn shipped(name: &str, sets: &[&str]) -> Scenario {
    let sets: Vec<String> = ["output.snapshots=[]"].iter().chain(sets).map(|s| s.to_string()).collect();
    Scenario::load(&scenario_path(name), &sets).unwrap_or_else(|e| panic!("{e}"))
}

/// Every step's metrics and the final agents of `sc` on the CPU, with the
/// member's kernel parameters changed by `tweak` first.
fn run(sc: &Scenario, tweak: impl Fn(&mut skinswarm::kernel::params::GpuParams)) -> (Vec<String>, Agents) {
    let mut sim = CpuSim::new(sc);
    tweak(&mut sim.members[0].params);
    let mut rows = Vec::new();
    for _ in 0..sc.steps {
        let a = sim.step()[0];
        rows.push(format!("{a:?}"));
    }
    (rows, sim.agents.clone())
}

/// A `[network]` table at its "off" values is the run without it, byte for byte.
#[test]
fn an_ideal_network_table_changes_nothing() {
    let plain = shipped("barrier.toml", &["steps=160"]);
    let zeros =
        shipped("barrier.toml", &["steps=160", "network.delay_steps=0", "network.loss=0.0", "network.bandwidth=0"]);
    assert_eq!(plain, zeros, "an ideal table is the default table");
    assert!(!toml::to_string(&zeros).unwrap().contains("[network]"), "left out of written scenarios");
    let (a, fa) = run(&plain, |_| {});
    let (b, fb) = run(&zeros, |_| {});
    assert!(a == b && fa == fb);
}

/// A scenario file with `[network]` written at its "off" values runs to the
/// same `metrics.csv` and snapshots, byte for byte, as the file without it.
#[test]
fn a_file_with_the_off_table_writes_the_same_bytes() {
    let tmp = tempfile::tempdir().unwrap();
    let text = std::fs::read_to_string(scenario_path("barrier.toml")).unwrap();
    let off = tmp.path().join("off.toml");
    std::fs::write(&off, format!("{text}\n[network]\ndelay_steps = 0\nloss = 0.0\nbandwidth = 0\n")).unwrap();
    let run = |sc: &std::path::Path, out: &str| {
        let dir = tmp.path().join(out);
        let o = bin()
            .args(["run", "-q", "--backend", "cpu", "--steps", "150", "--snapshots=0,120,150", "--out"])
            .arg(&dir)
            .arg(sc)
            .output()
            .unwrap();
        assert!(o.status.success(), "{}", stderr(&o));
        run_files(&dir)
    };
    assert!(run(&scenario_path("barrier.toml"), "plain") == run(&off, "off"));
}

/// The network pass forced on at delay 0, loss 0 and unlimited bandwidth
/// (the `network_on` switch set by hand) is `propagate` bit for bit: every
/// analysis and the final state, through detection (~step 120) and the barrier.
#[test]
fn the_network_pass_at_zero_is_propagate() {
    let sc = shipped("barrier.toml", &["steps=170"]);
    let (a, fa) = run(&sc, |_| {});
    let (b, fb) = run(&sc, |p| p.network_on = 1.0);
    assert!(a == b, "the analyses differ");
    assert!(fa.pos == fb.pos && fa.alert == fb.alert, "the final state differs");
    assert!(fa.alert.iter().filter(|&&x| x != 0).count() > 100, "the run got alerted");
    // The network pass kept its own state: the first sensing of every alerted defender.
    assert!(fb.sensed_since.iter().zip(&fb.alert).all(|(&s, &x)| (s != u32::MAX) == (x != 0)));
}

/// A formation of `class.len()` defenders at `pos` (classes given) and one
/// threat at `threat`, at rest, with a step so short that nobody moves
/// measurably in the steps a test takes (dt = 0.001: a displacement below
/// 0.01 in 40 steps at the largest force of the model), all radii r_k = 13.2
/// (d_k = 11) and only class 0 detecting (rho_threat = 14.3).
fn formation(pos: &[Vec2], class: &[u32], threat: Vec2, sets: &[String]) -> (Scenario, Agents, Leaders) {
    let mut counts = [0u32; 3];
    class.iter().for_each(|&c| counts[c as usize] += 1);
    let mut all = vec![
        format!("defense.counts=[{}, {}, {}]", counts[0], counts[1], counts[2]),
        "defense.safety_radius=[11.0, 11.0, 11.0]".into(),
        "response.rho_threat=[14.3, 0.0, 0.0]".into(),
        "threat.count=1".into(),
        "dt=0.001".into(),
        "grid.reorder_every=0".into(),
    ];
    all.extend(sets.iter().cloned());
    let sets: Vec<&str> = all.iter().map(String::as_str).collect();
    let sc = shipped("barrier.toml", &sets);
    let n = class.len();
    // The agents in class order (the placement's order): defense by class, then the threat.
    let mut order: Vec<usize> = (0..n).collect();
    order.sort_by_key(|&i| class[i]);
    let mut a = Agents::filled(n + 1, n);
    for (slot, &i) in order.iter().enumerate() {
        a.pos[slot] = pos[i];
        a.class[slot] = class[i];
        a.orig_id[slot] = i as u32;
    }
    a.pos[n] = threat;
    a.class[n] = THREAT_CLASS;
    a.orig_id[n] = n as u32;
    let leaders = Leaders::initial(&sc);
    (sc, a, leaders)
}

/// The step at which each defender (by original id) was first alerted, over
/// `steps` steps, and each step's perceived count in the analysis.
fn alert_steps(sc: &Scenario, a: Agents, l: Leaders, steps: u32) -> (Vec<Option<u32>>, Vec<u32>) {
    let n = a.n_defense;
    let mut sim = CpuSim::from_state(sc, a, l);
    let mut first = vec![None; n];
    let mut perceived = Vec::new();
    for t in 0..steps {
        perceived.push(sim.step()[0].n_p);
        for i in 0..n {
            let id = sim.agents.orig_id[i] as usize;
            if sim.agents.alert[i] != 0 && first[id].is_none() {
                first[id] = Some(t);
            }
        }
    }
    (first, perceived)
}

/// A chain of `n` defenders 9.9 apart (0.75 r: each linked to its two
/// neighbours only), the threat 8 from defender 0 (only it detects).
fn chain(n: usize, sets: &[String]) -> (Scenario, Agents, Leaders) {
    let pos: Vec<Vec2> = (0..n).map(|h| Vec2::new(9.9 * h as f32, 0.0)).collect();
    formation(&pos, &vec![0; n], Vec2::new(-8.0, 0.0), sets)
}

/// With delay k an alert takes one step per hop plus k (the paper's hop with
/// the neighbours' states k steps old): hop h is alerted h k + h - 1 steps
/// after defender 0 detects (h >= 1), for the network off, forced on at 0,
/// and k = 2, 5; and the analysis hears of the threat k steps after its
/// detection (the reports' delay).
#[test]
fn alerts_take_one_step_per_hop_plus_the_delay() {
    let n = 8;
    for (k, sets) in [
        (0u32, vec![]),
        (0, vec!["network.bandwidth=32".to_string()]),
        (2, vec!["network.delay_steps=2".to_string()]),
        (5, vec!["network.delay_steps=5".to_string()]),
    ] {
        let (sc, a, l) = chain(n, &sets);
        let (first, perceived) = alert_steps(&sc, a, l, 60);
        let s0 = first[0].expect("defender 0 detects");
        for (h, f) in first.iter().enumerate().skip(1) {
            let want = s0 + h as u32 * k + h as u32 - 1;
            assert_eq!(*f, Some(want), "k = {k} {sets:?}: hop {h}");
        }
        let heard = perceived.iter().position(|&p| p > 0).map(|t| t as u32);
        assert_eq!(heard, Some(s0 + k), "k = {k}: the analysis hears of the threat k steps late");
    }
}

/// Each lossy hop waits a geometric number of steps, P(wait = w) = p^w (1 -
/// p), mean p / (1 - p) = 1 at p = 0.5: measured over 7 hops x 24 seeds (168
/// waits, standard deviation of one wait sqrt(p) / (1 - p) = 1.41, of their
/// mean 0.11: the band 0.45 is four of them). At p = 1 no link carries and
/// no report arrives: defender 0 alone is alerted and nothing is perceived.
#[test]
fn a_lossy_link_waits_geometrically_and_a_dead_one_isolates() {
    let n = 8;
    let mut waits = Vec::new();
    for seed in 1..=24 {
        let (sc, a, l) = chain(n, &[format!("seed={seed}"), "network.loss=0.5".into()]);
        let (first, _) = alert_steps(&sc, a, l, 80);
        let f: Vec<u32> = first.iter().map(|f| f.expect("every hop gets the alert in 80 steps")).collect();
        waits.push(f[1] - f[0]);
        waits.extend(f.windows(2).skip(1).map(|w| w[1] - w[0] - 1));
    }
    let mean = waits.iter().sum::<u32>() as f64 / waits.len() as f64;
    assert!((mean - 1.0).abs() < 0.45, "mean wait {mean} over {} hops", waits.len());
    let (sc, a, l) = chain(n, &["network.loss=1.0".into()]);
    let (first, perceived) = alert_steps(&sc, a, l, 40);
    assert!(first[0].is_some() && first[1..].iter().all(Option::is_none), "{first:?}");
    assert!(perceived.iter().all(|&p| p == 0), "every report is lost");
}

/// A sender of 12 linked neighbours relays to exactly m of them in a step
/// (the m smallest relay keys), to all 12 when m = 0 (unlimited) or m >= 12.
#[test]
fn a_defender_relays_to_at_most_bandwidth_neighbours_per_step() {
    // The centre (class 0, the only detector) and a ring of 12 (class 1) at 6.6 = r / 2:
    // every ring member is linked to the centre.
    let mut pos = vec![Vec2::ZERO];
    pos.extend((0..12).map(|j| Vec2::from_angle(j as f32 * std::f32::consts::TAU / 12.0) * 6.6));
    let mut class = vec![1; 13];
    class[0] = 0;
    for (m, want) in [(0, 12), (1, 1), (3, 3), (11, 11), (12, 12), (20, 12)] {
        let (sc, a, l) = formation(&pos, &class, Vec2::new(0.0, -4.0), &[format!("network.bandwidth={m}")]);
        let (first, _) = alert_steps(&sc, a, l, 1);
        let relayed = first[1..].iter().filter(|f| f.is_some()).count();
        assert_eq!((first[0], relayed), (Some(0), want), "bandwidth {m}");
    }
}

/// A run over the lossy network stopped after detection (~step 120, with
/// reports in flight and defenders alerted) and resumed writes the same files.
#[test]
fn a_lossy_run_resumes_exactly() {
    let tmp = tempfile::tempdir().unwrap();
    let sc = scenario_path("lossy_network.toml");
    let cli = |args: &[&str], out: &std::path::Path| {
        let o =
            bin().args(["run", "-q", "--backend", "cpu"]).args(args).arg("--out").arg(out).arg(&sc).output().unwrap();
        assert!(o.status.success(), "{}", stderr(&o));
    };
    let (straight, parts) = (tmp.path().join("straight"), tmp.path().join("parts"));
    cli(&["--snapshots=0,150", "--steps", "170"], &straight);
    // The stopped run writes the snapshots up to its stop.
    cli(&["--snapshots=0", "--steps", "131", "--checkpoint-every", "1000"], &parts);
    let o = bin()
        .args(["run", "-q", "--backend", "cpu", "--snapshots=0,150", "--steps", "170", "--resume"])
        .arg(&parts)
        .arg(&sc)
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", stderr(&o));
    assert!(run_files(&straight) == run_files(&parts), "the resumed lossy run differs");
}

/// Members with different networks (one ideal) in one ensemble equal their
/// runs alone, on the CPU and on the GPU.
#[test]
fn mixed_network_ensembles_equal_their_members() {
    let members = vec![
        shipped("lossy_network.toml", &["steps=150"]),
        shipped("lossy_network.toml", &["steps=150", "seed=2", "network.delay_steps=0", "network.bandwidth=0"]),
        shipped("barrier.toml", &["steps=150"]),
        shipped("lossy_network.toml", &["steps=150", "network.loss=0.0", "network.bandwidth=2"]),
    ];
    let (together, alone) = common::cpu_together_and_alone(&members);
    assert!(together == alone, "a CPU member differs from its run alone");
    assert_ne!(together[0], together[2], "the networks change the runs");
    let Some(ctx) = common::context() else { return };
    let (together, alone) = common::gpu_together_and_alone(&members, ctx);
    assert!(together == alone, "a GPU member differs from its run alone");
}

/// `verify` compares the network pass (its trace point of the relay cuts, the
/// alerts, the first sensings) and every other pass on the adapter with the CPU.
#[test]
fn verify_agrees_with_the_network_on() {
    if common::context().is_none() {
        return;
    }
    let o = bin().args(["verify", "--steps", "150"]).arg(scenario_path("lossy_network.toml")).output().unwrap();
    let out = String::from_utf8_lossy(&o.stdout);
    assert!(o.status.success(), "{out}\n{}", stderr(&o));
    assert!(out.contains("network"), "{out}");
}
