// build_grid.wgsl: the counting sort of agents into hashed grid buckets, twin
// of src/cpu/build_grid.rs. Entry points, in dispatch order:
//   grid_count       per agent: its bucket, and a count per bucket (atomics)
//   grid_scan_local  per bucket: exclusive prefix sum within blocks of REDUCE_WG
//   grid_scan_blocks one workgroup: exclusive prefix sum of the block totals
//   grid_scan_add    per bucket: add the block offsets; copy to the scatter cursor
//   grid_scatter     per agent: claim a slot in its bucket (atomics, any order)
//   grid_sort        per bucket: sort its slots by agent id (the CPU's stable order)
//   grid_fill        per slot: the GridEntry (id, group, cell, position)
//   grid_coarse      per agent: count in the coarse occupancy table (detection's quick test)
// Integer atomics are exact, and the per-bucket sort makes the result equal to
// the CPU's stable counting sort whatever order the atomics ran in.

@group(0) @binding(2) var<storage, read> pos: array<vec2<f32>>;
@group(0) @binding(3) var<storage, read_write> agent_bucket: array<u32>;
@group(0) @binding(4) var<storage, read_write> bucket_count: array<atomic<u32>>;
@group(0) @binding(5) var<storage, read_write> bucket_start: array<u32>;
@group(0) @binding(6) var<storage, read_write> block_sums: array<u32>;
@group(0) @binding(7) var<storage, read_write> cursor: array<atomic<u32>>;
@group(0) @binding(8) var<storage, read_write> sorted_ids: array<u32>;
@group(0) @binding(9) var<storage, read_write> entries: array<GridEntry>;
@group(0) @binding(10) var<storage, read_write> coarse: array<atomic<u32>>;

var<workgroup> scratch: array<u32, REDUCE_WG>;

@compute @workgroup_size(WG)
fn grid_count(@builtin(workgroup_id) wid: vec3<u32>, @builtin(num_workgroups) nwg: vec3<u32>,
              @builtin(local_invocation_index) lid: u32) {
    let i = linear_index(wid, nwg, lid, WG);
    if (!enter_agent(i)) {
        return;
    }
    let b = bucket_of(cell_of(pos[i]), group_of(i));
    agent_bucket[i] = b;
    atomicAdd(&bucket_count[b], 1u);
}

// Inclusive Hillis-Steele scan of `scratch` across the workgroup.
fn scan_scratch(lid: u32) {
    for (var off = 1u; off < REDUCE_WG; off = off * 2u) {
        workgroupBarrier();
        var add = 0u;
        if (lid >= off) {
            add = scratch[lid - off];
        }
        workgroupBarrier();
        scratch[lid] = scratch[lid] + add;
    }
    workgroupBarrier();
}

@compute @workgroup_size(REDUCE_WG)
fn grid_scan_local(@builtin(workgroup_id) wid: vec3<u32>, @builtin(num_workgroups) nwg: vec3<u32>,
                   @builtin(local_invocation_index) lid: u32) {
    let g = wid.y * nwg.x + wid.x;
    let n_buckets = table_all();
    if (g * REDUCE_WG >= n_buckets) {
        return;
    }
    let i = g * REDUCE_WG + lid;
    var v = 0u;
    if (i < n_buckets) {
        v = atomicLoad(&bucket_count[i]);
    }
    scratch[lid] = v;
    scan_scratch(lid);
    if (i < n_buckets) {
        bucket_start[i] = scratch[lid] - v;
    }
    if (lid == REDUCE_WG - 1u) {
        block_sums[g] = scratch[lid];
    }
}

@compute @workgroup_size(REDUCE_WG)
fn grid_scan_blocks(@builtin(local_invocation_index) lid: u32) {
    let n_blocks = (table_all() + REDUCE_WG - 1u) / REDUCE_WG;
    let per = (n_blocks + REDUCE_WG - 1u) / REDUCE_WG;
    let first = lid * per;
    var total = 0u;
    for (var k = 0u; k < per; k++) {
        if (first + k < n_blocks) {
            total = total + block_sums[first + k];
        }
    }
    scratch[lid] = total;
    scan_scratch(lid);
    var acc = scratch[lid] - total;
    for (var k = 0u; k < per; k++) {
        if (first + k < n_blocks) {
            let v = block_sums[first + k];
            block_sums[first + k] = acc;
            acc = acc + v;
        }
    }
    if (lid == REDUCE_WG - 1u) {
        bucket_start[table_all()] = scratch[lid];
    }
}

@compute @workgroup_size(REDUCE_WG)
fn grid_scan_add(@builtin(workgroup_id) wid: vec3<u32>, @builtin(num_workgroups) nwg: vec3<u32>,
                 @builtin(local_invocation_index) lid: u32) {
    let g = wid.y * nwg.x + wid.x;
    let i = g * REDUCE_WG + lid;
    let n_buckets = table_all();
    if (g * REDUCE_WG >= n_buckets) {
        return;
    }
    if (i < n_buckets) {
        let s = bucket_start[i] + block_sums[g];
        bucket_start[i] = s;
        atomicStore(&cursor[i], s);
    }
}

@compute @workgroup_size(WG)
fn grid_scatter(@builtin(workgroup_id) wid: vec3<u32>, @builtin(num_workgroups) nwg: vec3<u32>,
                @builtin(local_invocation_index) lid: u32) {
    let i = linear_index(wid, nwg, lid, WG);
    if (i >= n_all()) {
        return;
    }
    let slot = atomicAdd(&cursor[agent_bucket[i]], 1u);
    sorted_ids[slot] = i;
}

@compute @workgroup_size(WG)
fn grid_sort(@builtin(workgroup_id) wid: vec3<u32>, @builtin(num_workgroups) nwg: vec3<u32>,
             @builtin(local_invocation_index) lid: u32) {
    let b = linear_index(wid, nwg, lid, WG);
    if (b >= table_all()) {
        return;
    }
    let s = bucket_start[b];
    let e = bucket_start[b + 1u];
    // Insertion sort: buckets hold a handful of agents.
    for (var k = s + 1u; k < e; k++) {
        let v = sorted_ids[k];
        var m = k;
        while (m > s && sorted_ids[m - 1u] > v) {
            sorted_ids[m] = sorted_ids[m - 1u];
            m = m - 1u;
        }
        sorted_ids[m] = v;
    }
}

@compute @workgroup_size(WG)
fn grid_fill(@builtin(workgroup_id) wid: vec3<u32>, @builtin(num_workgroups) nwg: vec3<u32>,
             @builtin(local_invocation_index) lid: u32) {
    let k = linear_index(wid, nwg, lid, WG);
    if (k >= n_all()) {
        return;
    }
    let id = sorted_ids[k];
    _ = enter_agent(id);
    let p = pos[id];
    entries[k] = GridEntry(id, group_of(id), cell_of(p), p);
}

@compute @workgroup_size(WG)
fn grid_coarse(@builtin(workgroup_id) wid: vec3<u32>, @builtin(num_workgroups) nwg: vec3<u32>,
               @builtin(local_invocation_index) lid: u32) {
    let i = linear_index(wid, nwg, lid, WG);
    if (!enter_agent(i)) {
        return;
    }
    let c = cell_at(pos[i], P.coarse_inv);
    atomicAdd(&coarse[coarse_bucket_of(c, group_of(i))], 1u);
}

// Renumbering in grid order (twin of reorder_agents in build_grid.rs): every
// per-agent array is gathered through entries[k].id into a scratch buffer and
// copied back; then the entries are renumbered.
@group(0) @binding(11) var<storage, read> src2: array<vec2<f32>>;
@group(0) @binding(12) var<storage, read_write> dst2: array<vec2<f32>>;
@group(0) @binding(13) var<storage, read> src1: array<u32>;
@group(0) @binding(14) var<storage, read_write> dst1: array<u32>;

@compute @workgroup_size(WG)
fn reorder_vec2(@builtin(workgroup_id) wid: vec3<u32>, @builtin(num_workgroups) nwg: vec3<u32>,
                @builtin(local_invocation_index) lid: u32) {
    let k = linear_index(wid, nwg, lid, WG);
    if (k < n_all()) {
        dst2[k] = src2[entries[k].id];
    }
}

@compute @workgroup_size(WG)
fn reorder_u32(@builtin(workgroup_id) wid: vec3<u32>, @builtin(num_workgroups) nwg: vec3<u32>,
               @builtin(local_invocation_index) lid: u32) {
    let k = linear_index(wid, nwg, lid, WG);
    if (k < n_all()) {
        dst1[k] = src1[entries[k].id];
    }
}

@compute @workgroup_size(WG)
fn reorder_ids(@builtin(workgroup_id) wid: vec3<u32>, @builtin(num_workgroups) nwg: vec3<u32>,
               @builtin(local_invocation_index) lid: u32) {
    let k = linear_index(wid, nwg, lid, WG);
    if (k < n_all()) {
        entries[k].id = k;
    }
}
