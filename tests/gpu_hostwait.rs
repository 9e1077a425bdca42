//! Issue 23's host waits on the GPU backend: a step and its metric sums wait
//! on the device once ([`skinswarm::gpu::ahead`]: the metric sums of step t
//! come back in one map with the threat analysis's readback of step t + 1),
//! and the look-ahead changes no bit: every step's analyses and metric sums,
//! the agents read between steps (which undo a pending look-ahead) and the
//! final state equal those of the run without it, in 2-D and in 3-D, with
//! renumbering. The tests need an adapter (lavapipe in CI): without one they
//! fail when `CI` is set and otherwise say loudly that they skipped.

use std::path::Path;

use glam::{Vec2, Vec3A};
use skinswarm::cpu::dimension::Model;
use skinswarm::gpu::GpuSim;
use skinswarm::state::{initial_agents_in, Leaders};
use skinswarm::Scenario;

mod common;

fn scenario(name: &str, sets: &[&str]) -> Scenario {
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("scenarios").join(name);
    let sets: Vec<String> = ["output.snapshots=[]"].iter().chain(sets).map(|s| s.to_string()).collect();
    Scenario::load(&path, &sets).unwrap_or_else(|e| panic!("{e}"))
}

/// What a run shows: per step its analyses and metric sums (as `Debug` text,
/// which tells -0.0 from 0.0), its host waits (from before the step to after
/// its metric sums and reads), the agents read after the steps asked, and the
/// final agents.
#[derive(Debug, PartialEq)]
struct Record {
    rows: Vec<String>,
    waits: Vec<u64>,
    reads: Vec<(u32, String)>,
    last: String,
}

/// Runs `sc` on the GPU as the run loop does: each step, then its metric sums
/// (with the look-ahead on while another step follows, when `ahead`), then,
/// at the steps in `read_at`, the agents (a snapshot's readback). The
/// look-ahead runs where the model analyses threats (`adaptive`).
fn run<V: Model>(sc: &Scenario, ahead: bool, read_at: &[u32]) -> Option<Record> {
    let adaptive = sc.model == skinswarm::params::DefenseModel::Adaptive;
    let ctx = common::context()?;
    let mut g = GpuSim::<V>::from_state(sc, initial_agents_in(sc), Leaders::initial_in(sc), ctx)
        .unwrap_or_else(|e| panic!("{e}"));
    let mut r = Record { rows: Vec::new(), waits: Vec::new(), reads: Vec::new(), last: String::new() };
    for _ in 0..sc.steps {
        let w0 = g.round_trips();
        let an = format!("{:?}", g.step().unwrap_or_else(|e| panic!("{e}")));
        let step = g.step_index;
        g.set_lookahead(ahead && step < sc.steps).unwrap();
        let sums = format!("{:?}", g.metric_sums().unwrap_or_else(|e| panic!("{e}")));
        let pending = ahead && adaptive && step < sc.steps;
        assert_eq!(g.ahead_pending(), pending, "step {step}: the look-ahead ran as asked");
        if read_at.contains(&step) {
            r.reads.push((step, format!("{:?}", g.read_agents().unwrap())));
            assert!(!g.ahead_pending(), "step {step}: reading the agents undid the look-ahead");
        }
        r.rows.push(format!("{an} {sums}"));
        r.waits.push(g.round_trips() - w0);
    }
    r.last = format!("{:?}", g.read_agents().unwrap());
    Some(r)
}

/// The DRUR count in a row's metric sums.
fn drur(row: &str) -> u32 {
    let at = row.find("drur_count: ").expect("the sums' DRUR count") + "drur_count: ".len();
    row[at..].chars().take_while(char::is_ascii_digit).collect::<String>().parse().unwrap()
}

/// Checks that the run with the look-ahead (`on`) equals the run without it
/// (`off`), both reading the agents at `read_at`; `per_step` is the waits of
/// a step without the look-ahead.
fn check(off: &Record, on: &Record, read_at: &[u32], per_step: u64) {
    for (s, (a, b)) in off.rows.iter().zip(&on.rows).enumerate() {
        assert_eq!(a, b, "step {}: analyses and metric sums with the look-ahead", s + 1);
    }
    assert_eq!(off.rows.len(), on.rows.len());
    assert_eq!(off.reads, on.reads, "the agents read between steps");
    assert_eq!(off.last, on.last, "the final agents");
    // Without the look-ahead: the analysis's readback (adaptive model) and
    // the metric sums' one map, plus one map for the agents where read.
    for (s, &w) in off.waits.iter().enumerate() {
        let step = s as u32 + 1;
        assert_eq!(w, per_step + read_at.contains(&step) as u64, "step {step} without the look-ahead");
    }
    // With it: one wait per step, but for the first step (no metric sums
    // before it to join) and a step after a read (which undid the look-ahead:
    // it waits for its own readback).
    for (s, &w) in on.waits.iter().enumerate() {
        let step = s as u32 + 1;
        let undone = s == 0 || read_at.contains(&(step - 1));
        let expect = if undone { per_step } else { 1 } + read_at.contains(&step) as u64;
        assert_eq!(w, expect, "step {step} with the look-ahead and reads at {read_at:?}");
    }
}

#[test]
fn the_look_ahead_waits_once_per_step_and_changes_no_bit() {
    // The barrier scenario past its detection (~step 120: alerts, DRUR, the
    // barrier units), renumbered every 7 steps; reads on renumbering steps,
    // the steps after, and around the detection.
    let sc = scenario("barrier.toml", &["steps=140", "grid.reorder_every=7"]);
    let read_at = [1, 7, 8, 14, 60, 121, 122, 130];
    let Some(off) = run::<Vec2>(&sc, false, &read_at) else { return };
    let on = run::<Vec2>(&sc, true, &read_at).expect("an adapter");
    // The run reaches the DRUR count (alerted defenders about the threats'
    // centre, which `metrics_centre` now finds on the GPU).
    assert!(off.rows.iter().any(|r| drur(r) > 0), "no step counted DRUR");
    check(&off, &on, &read_at, 2);
}

#[test]
fn a_model_without_the_analysis_waits_once_for_its_metric_sums() {
    // The traditional model reads no analysis back: its steps wait only for
    // the metric sums, with or without the look-ahead (which has nothing to join).
    let sc = scenario("traditional.toml", &["steps=15"]);
    let Some(off) = run::<Vec2>(&sc, false, &[10]) else { return };
    let on = run::<Vec2>(&sc, true, &[10]).expect("an adapter");
    assert_eq!((&off.rows, &off.reads, &off.last), (&on.rows, &on.reads, &on.last));
    for r in [&off, &on] {
        assert!(r.waits.iter().enumerate().all(|(s, &w)| w == 1 + (s == 9) as u64), "{:?}", r.waits);
    }
}

#[test]
fn the_look_ahead_changes_no_bit_in_3d() {
    let sc = scenario("barrier_3d.toml", &["steps=20", "grid.reorder_every=5"]);
    let read_at = [5, 6, 15];
    let Some(off) = run::<Vec3A>(&sc, false, &read_at) else { return };
    let on = run::<Vec3A>(&sc, true, &read_at).expect("an adapter");
    check(&off, &on, &read_at, 2);
}
