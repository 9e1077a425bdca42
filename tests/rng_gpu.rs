//! The counter-based generator's WGSL twins (`draw_u32`, `draw01`,
//! `pair_key`, `ordered_key` of `shaders/common.wgsl`) against `skinswarm::rng`:
//! a tiny compute shader composed with the simulation's header computes them
//! for 10 000 keys, four steps and every run-time purpose, under two seeds,
//! and every word must equal the CPU's. The generator uses 32-bit integer
//! operations only (and draw01 one exact conversion and one multiply by a
//! power of two), so there is no tolerance: one differing bit is a defect.
//! On lavapipe in CI (see tests/gpu.rs).

use skinswarm::gpu::context::{Bind, Members};
use skinswarm::rng::{draw01, draw_u32, ordered_key, pair_key, seed_hash, Purpose};

mod common;
use common::context;

/// Keys per run.
const N: u32 = 10_000;
/// Steps drawn at: the first, small ones, a long run's, the wrap-around.
const STEPS: [u32; 4] = [0, 1, 299, u32::MAX];
/// The purposes of the draws made during a run.
const PURPOSES: [Purpose; 7] = [
    Purpose::Detect,
    Purpose::NoiseRadius,
    Purpose::NoiseAngle,
    Purpose::NoiseElevation,
    Purpose::LinkLoss,
    Purpose::ReportLoss,
    Purpose::Relay,
];
/// Words per key: a draw_u32 and a draw01 (its bits) per (step, purpose),
/// then pair_key and ordered_key with a second id, and the reverse ordered key.
const PER_KEY: usize = 2 * STEPS.len() * PURPOSES.len() + 3;

/// The shader: one invocation per key index `k`; the key is `keys[k]` (ids
/// spread over the u32 range), the partner id `keys[(k + 1) % N]`.
fn shader(seed_hash: u32) -> String {
    let steps = STEPS.map(|s| format!("{s}u")).join(", ");
    let purposes = PURPOSES.map(|p| format!("{}u", p as u32)).join(", ");
    format!(
        "@group(0) @binding(0) var<storage, read> keys: array<u32>;
@group(0) @binding(1) var<storage, read_write> words: array<u32>;
const SEED: u32 = {seed_hash}u;
const N_KEYS: u32 = {N}u;
const PER_KEY: u32 = {PER_KEY}u;
@compute @workgroup_size(64)
fn rng_twins(@builtin(global_invocation_id) gid: vec3<u32>) {{
    let k = gid.x;
    if (k >= N_KEYS) {{
        return;
    }}
    var steps = array<u32, {ns}>({steps});
    var purposes = array<u32, {np}>({purposes});
    let key = keys[k];
    let other = keys[(k + 1u) % N_KEYS];
    var w = k * PER_KEY;
    for (var s = 0u; s < {ns}u; s = s + 1u) {{
        for (var p = 0u; p < {np}u; p = p + 1u) {{
            words[w] = draw_u32(SEED, key, steps[s], purposes[p]);
            words[w + 1u] = bitcast<u32>(draw01(SEED, key, steps[s], purposes[p]));
            w = w + 2u;
        }}
    }}
    words[w] = pair_key(key, other);
    words[w + 1u] = ordered_key(key, other);
    words[w + 2u] = ordered_key(other, key);
}}
",
        ns = STEPS.len(),
        np = PURPOSES.len(),
    )
}

/// The CPU's words in the shader's order.
fn expected(seed_hash: u32, keys: &[u32]) -> Vec<u32> {
    let mut out = Vec::with_capacity(keys.len() * PER_KEY);
    for (k, &key) in keys.iter().enumerate() {
        let other = keys[(k + 1) % keys.len()];
        for &s in &STEPS {
            for &p in &PURPOSES {
                out.push(draw_u32(seed_hash, key, s, p));
                out.push(draw01(seed_hash, key, s, p).to_bits());
            }
        }
        out.extend([pair_key(key, other), ordered_key(key, other), ordered_key(other, key)]);
    }
    out
}

#[test]
fn the_generators_wgsl_twins_equal_the_cpu_word_for_word() {
    let Some(ctx) = context() else { return };
    // Ids 0..N as the first agents' are, then spread over the whole range
    // (a Weyl sequence), so both small and large ids are drawn for.
    let keys: Vec<u32> = (0..N).map(|k| if k < N / 2 { k } else { k.wrapping_mul(0x9e37_79b9) }).collect();
    for seed in [1u64, 0xdead_beef_0000_0007] {
        let h = seed_hash(seed);
        let module = ctx.module("rng_twins", &shader(h), false, Members::One).unwrap_or_else(|e| panic!("{e}"));
        let pass =
            ctx.pass(&module, "rng_twins", &[(0, Bind::Read), (1, Bind::Write)]).unwrap_or_else(|e| panic!("{e}"));
        let key_buf = ctx.storage_init("keys", bytemuck::cast_slice(&keys), keys.len()).unwrap();
        let bytes = (keys.len() * PER_KEY * 4) as u64;
        let out = ctx.storage("words", bytes, keys.len(), (PER_KEY * 4) as u64).unwrap();
        let group = ctx.bind(&pass, &[&key_buf, &out]);
        let mut enc = ctx.device.create_command_encoder(&Default::default());
        {
            let mut cp = enc.begin_compute_pass(&Default::default());
            cp.set_pipeline(&pass.pipeline);
            cp.set_bind_group(0, &group, &[]);
            cp.dispatch_workgroups(N.div_ceil(64), 1, 1);
        }
        ctx.queue.submit([enc.finish()]);
        let got: Vec<u32> = bytemuck::cast_slice(&ctx.read(&out, 0, bytes).unwrap()).to_vec();
        let want = expected(h, &keys);
        assert_eq!(got.len(), want.len());
        let bad: Vec<(usize, u32, u32)> = got
            .iter()
            .zip(&want)
            .enumerate()
            .filter(|(_, (g, w))| g != w)
            .map(|(i, (g, w))| (i, *g, *w))
            .take(5)
            .collect();
        assert!(bad.is_empty(), "seed {seed}: (word, gpu, cpu) differ: {bad:?}");
    }
}
