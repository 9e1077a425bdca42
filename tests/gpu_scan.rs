//! The GPU grid's bucket scan and propagate's early exit at a size where
//! every level of the scan has several parts: more blocks than one
//! workgroup of `grid_scan_blocks` has invocations, so each of them scans a
//! run of block totals; and many alerted defenders in a table whose buckets
//! each hold several cells (hashing), so propagate's per-bucket counts are
//! read both where they skip a cell and where they only say "maybe".
//! CPU against GPU pass by pass, on lavapipe in CI (see tests/gpu.rs).

use std::path::Path;

use skinswarm::cpu::build_grid::Grid;
use skinswarm::cpu::reduce_threats::REDUCE_WG;
use skinswarm::cpu::CpuSim;
use skinswarm::gpu::context::SCAN_PER;
use skinswarm::gpu::GpuSim;
use skinswarm::rng::mix32;
use skinswarm::state::{initial_agents, Leaders};
use skinswarm::trace::Trace;
use skinswarm::verify::{compare, REL_TOL};
use skinswarm::Scenario;

mod common;
use common::context;

#[test]
fn the_bucket_scan_and_propagate_agree_at_a_multi_level_size() {
    let Some(ctx) = context() else { return };
    // 270 000 agents: a table of 2^20 buckets, 512 blocks of
    // REDUCE_WG * SCAN_PER = 2048, two per invocation of grid_scan_blocks.
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("scenarios/scaling.toml");
    let sc = Scenario::load(&path, &["scale.agents=270000".into()]).unwrap_or_else(|e| panic!("{e}"));
    let n = sc.n_defense() + sc.n_threat();
    let blocks = Grid::table_size(n).div_ceil(REDUCE_WG * SCAN_PER as usize);
    assert!(blocks > REDUCE_WG, "{blocks} blocks: the block scan needs runs of several per invocation");
    let mut agents = initial_agents(&sc);
    // One defender in ten alerted (a deterministic choice): the alert flags
    // feed detect's sensed flags, which propagate spreads by one hop.
    for (i, a) in agents.alert.iter_mut().enumerate().take(sc.n_defense()) {
        *a = (mix32(i as u32 ^ 0x5ca7) % 10 == 0) as u32;
    }
    let leaders = Leaders::initial(&sc);
    let mut cpu = CpuSim::from_state(&sc, agents.clone(), leaders);
    let mut gpu = GpuSim::from_state(&sc, agents, leaders, ctx).unwrap_or_else(|e| panic!("{e}"));
    let (mut tc, mut tg) = (Trace::new(), Trace::new());
    cpu.step_traced(Some(&mut tc));
    gpu.step_traced(Some(&mut tg)).unwrap_or_else(|e| panic!("{e}"));
    let mut reports = Vec::new();
    compare(&tc, &tg, (sc.dt / sc.defense.mass[0].min(sc.threat.mass)) as f64, &mut reports);
    // Integer buffers (bucket starts, entries, sensed, alert) must match
    // exactly; float ones within the suite's REL_TOL (summation order only).
    let bad: Vec<String> =
        reports.iter().filter(|r| !r.ok).map(|r| format!("{}.{}: {:?}", r.pass, r.buffer, r.diff)).collect();
    assert!(bad.is_empty(), "beyond tolerance (REL_TOL {REL_TOL}): {bad:?}");
    // The configuration exercised what it is for: the scan covered every
    // bucket, and the hop alerted defenders that were not sensed themselves.
    let find = |pass: &str, buffer: &str| {
        let r = reports.iter().find(|r| r.pass == pass && r.buffer == buffer);
        r.unwrap_or_else(|| panic!("{pass}.{buffer} traced")).diff.len
    };
    assert_eq!(find("build_grid", "bucket_start"), Grid::table_size(n) + 1);
    let sensed = tc.iter().find(|t| t.pass == "detect" && t.buffer == "sensed").expect("sensed traced");
    let alert = tc.iter().find(|t| t.pass == "propagate" && t.buffer == "alert").expect("alert traced");
    let count = |d: &skinswarm::trace::TraceData| match d {
        skinswarm::trace::TraceData::U32(v) => v.iter().take(sc.n_defense()).filter(|&&x| x != 0).count(),
        _ => panic!("flags are u32"),
    };
    let (s, a) = (count(&sensed.data), count(&alert.data));
    assert!(s > 0 && a > s, "{s} sensed, {a} alerted after the hop");
}
