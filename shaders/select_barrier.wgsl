// select_barrier.wgsl: exact radix select of the barrier units, twin of
// src/cpu/select_barrier.rs. A candidate (alerted, outer agent_class) has the 64-bit
// value (key << 32) | !id (the member's own id), larger is better.
//   barrier_keys       per defense agent: the order-preserving key of r_hat . d_threat
//   barrier_histogram  per defense agent: count the current byte of matching candidates
//                      (a histogram per member; members whose selection is done skip)
//   barrier_mark       per defense agent: barrier = candidate && value >= threshold

@group(0) @binding(4) var<storage, read> pos: array<vec2<f32>>;
@group(0) @binding(5) var<storage, read_write> keys: array<u32>;
@group(0) @binding(6) var<storage, read> agent_class: array<u32>;
@group(0) @binding(7) var<storage, read> alert: array<u32>;
@group(0) @binding(8) var<storage, read_write> hist: array<atomic<u32>>;
@group(0) @binding(9) var<storage, read_write> barrier: array<u32>;

fn is_candidate(i: u32) -> bool {
    return agent_class[i] == OUTER && alert[i] != 0u;
}

@compute @workgroup_size(WG)
fn barrier_keys(@builtin(workgroup_id) wid: vec3<u32>, @builtin(num_workgroups) nwg: vec3<u32>,
                @builtin(local_invocation_index) lid: u32) {
    let i = linear_index(wid, nwg, lid, WG);
    if (!enter_agent(i) || i >= P.n_defense) {
        return;
    }
    keys[i] = order_key(dot(radial_unit(pos[i], S.q_d), S.d_threat));
}

@compute @workgroup_size(WG)
fn barrier_histogram(@builtin(workgroup_id) wid: vec3<u32>, @builtin(num_workgroups) nwg: vec3<u32>,
                     @builtin(local_invocation_index) lid: u32) {
    let i = linear_index(wid, nwg, lid, WG);
    if (!enter_agent(i) || i >= P.n_defense || S.sel_active == 0u || !is_candidate(i)) {
        return;
    }
    let hi = keys[i];
    let lo = ~(i - P.first);
    if ((hi & S.sel_mask_hi) != (S.sel_prefix_hi & S.sel_mask_hi)
        || (lo & S.sel_mask_lo) != (S.sel_prefix_lo & S.sel_mask_lo)) {
        return;
    }
    var byte: u32;
    if (S.sel_shift >= 32u) {
        byte = (hi >> (S.sel_shift - 32u)) & 0xffu;
    } else {
        byte = (lo >> S.sel_shift) & 0xffu;
    }
    atomicAdd(&hist[256u * member_index(i) + byte], 1u);
}

@compute @workgroup_size(WG)
fn barrier_mark(@builtin(workgroup_id) wid: vec3<u32>, @builtin(num_workgroups) nwg: vec3<u32>,
                @builtin(local_invocation_index) lid: u32) {
    let i = linear_index(wid, nwg, lid, WG);
    if (!enter_agent(i) || i >= P.n_defense) {
        return;
    }
    var b = 0u;
    if (S.sel_need_any != 0u && is_candidate(i)) {
        let hi = keys[i];
        let lo = ~(i - P.first);
        if (hi > S.sel_prefix_hi || (hi == S.sel_prefix_hi && lo >= S.sel_prefix_lo)) {
            b = 1u;
        }
    }
    barrier[i] = b;
}
