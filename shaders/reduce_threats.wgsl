// reduce_threats.wgsl: the fixed-size reductions for the threat analysis,
// twin of src/cpu/reduce_threats.rs. Counts by atomics (exact, one set per
// member); sums by the fixed summation tree: blocks of REDUCE_WG values summed
// by halving strides. Each workgroup sums one block, described by `blocks`
// (its member, its first input, how many inputs it has, where its sum goes),
// so every member's tree is exactly the tree of that member run alone.
//   reduce_threats  per block of a member's agents: counts; level 0 of the sum of perceived threat positions
//   threat_centroid per member: p_c, the mean of the perceived threats' positions
//                   (analysis::centroid), from the saved sum and count
//   reduce_spread   per block of a member's agents: level 0 of the sums of (|p - p_c|, |p - p_c|^2)
//   reduce_level    further levels over the block sums, until one value per member remains

@group(0) @binding(4) var<storage, read> pos: array<vec2<f32>>;
@group(0) @binding(5) var<storage, read> agent_class: array<u32>;
@group(0) @binding(6) var<storage, read> alert: array<u32>;
@group(0) @binding(7) var<storage, read> sensed: array<u32>;
@group(0) @binding(8) var<storage, read_write> partials: array<vec2<f32>>;
@group(0) @binding(9) var<storage, read_write> counters: array<Counters>;
@group(0) @binding(10) var<storage, read> blocks: array<Block>;
// The host stage's readback: the members' sums of positions first (Slot::SumPos).
@group(0) @binding(11) var<storage, read_write> readback: array<vec2<f32>>;
@group(0) @binding(12) var<storage, read_write> centroid: array<vec2<f32>>;

var<workgroup> block: array<vec2<f32>, REDUCE_WG>;

// Sums the workgroup's values `v` by halving strides and writes the block sum
// to partials[out].
fn tree_block(lid: u32, v: vec2<f32>, out: u32) {
    block[lid] = v;
    for (var s = REDUCE_WG / 2u; s > 0u; s = s / 2u) {
        workgroupBarrier();
        if (lid < s) {
            block[lid] = block[lid] + block[lid + s];
        }
    }
    workgroupBarrier();
    if (lid == 0u) {
        partials[out] = block[0];
    }
}

@compute @workgroup_size(REDUCE_WG)
fn reduce_threats(@builtin(workgroup_id) wid: vec3<u32>, @builtin(num_workgroups) nwg: vec3<u32>,
                  @builtin(local_invocation_index) lid: u32) {
    let g = wid.y * nwg.x + wid.x;
    if (g >= arrayLength(&blocks)) {
        return;
    }
    let b = blocks[g];
    enter_member(b.member);
    let i = b.first + lid;
    var v = vec2<f32>(0.0);
    if (lid < b.count) {
        if (i < P.n_defense) {
            if (alert[i] != 0u) {
                atomicAdd(&counters[b.member].n_alerted, 1u);
                if (agent_class[i] == OUTER) {
                    atomicAdd(&counters[b.member].n_alerted_outer, 1u);
                }
            }
        } else if (sensed[i] != 0u) {
            atomicAdd(&counters[b.member].n_perceived, 1u);
            atomicAdd(&counters[b.member].group_perceived[agent_class[i] - THREAT_CLASS], 1u);
            v = pos[i];
        }
    }
    tree_block(lid, v, b.out);
}

@compute @workgroup_size(REDUCE_WG)
fn reduce_spread(@builtin(workgroup_id) wid: vec3<u32>, @builtin(num_workgroups) nwg: vec3<u32>,
                 @builtin(local_invocation_index) lid: u32) {
    let g = wid.y * nwg.x + wid.x;
    if (g >= arrayLength(&blocks)) {
        return;
    }
    let b = blocks[g];
    enter_member(b.member);
    let i = b.first + lid;
    var v = vec2<f32>(0.0);
    if (lid < b.count && i >= P.n_defense && sensed[i] != 0u) {
        let d = length(pos[i] - centroid[b.member]);
        v = vec2<f32>(d, d * d);
    }
    tree_block(lid, v, b.out);
}

@compute @workgroup_size(REDUCE_WG)
fn reduce_level(@builtin(workgroup_id) wid: vec3<u32>, @builtin(num_workgroups) nwg: vec3<u32>,
                @builtin(local_invocation_index) lid: u32) {
    let g = wid.y * nwg.x + wid.x;
    if (g >= arrayLength(&blocks)) {
        return;
    }
    let b = blocks[g];
    var v = vec2<f32>(0.0);
    if (lid < b.count) {
        v = partials[b.first + lid];
    }
    tree_block(lid, v, b.out);
}

@compute @workgroup_size(WG)
fn threat_centroid(@builtin(workgroup_id) wid: vec3<u32>, @builtin(num_workgroups) nwg: vec3<u32>,
                   @builtin(local_invocation_index) lid: u32) {
    let m = linear_index(wid, nwg, lid, WG);
    if (m >= n_members()) {
        return;
    }
    let count = atomicLoad(&counters[m].n_perceived);
    var c = vec2<f32>(0.0);
    if (count > 0u) {
        c = readback[m] / f32(count);
    }
    centroid[m] = c;
}
