// build_grid.wgsl: the counting sort of agents into hashed grid buckets, twin
// of src/cpu/build_grid.rs. Entry points, in dispatch order:
//   grid_count       per agent: its bucket, and a count per bucket (atomics)
//   grid_scan_local  per block of SCAN_BLOCK buckets: exclusive prefix sum within it
//   grid_scan_blocks one workgroup: exclusive prefix sum of the block totals
//   grid_scan_add    per bucket: add the block offsets; copy to the scatter cursor
//   grid_scatter     per agent: claim a slot in its bucket (atomics, any order)
//   grid_sort        per bucket: sort its slots by agent id (the CPU's stable order)
//   grid_fill        per slot: the GridEntry (id, group, cell, position; the header's layout)
//   grid_coarse      per agent: count in the coarse occupancy table (detection's quick test)
// Integer atomics are exact, and the per-bucket sort makes the result equal to
// the CPU's stable counting sort whatever order the atomics ran in.

var<storage, read> pos: array<vecN>;
var<storage, read_write> agent_bucket: array<u32>;
var<storage, read_write> bucket_count: array<atomic<u32>>;
var<storage, read_write> bucket_start: array<u32>;
var<storage, read_write> block_sums: array<u32>;
var<storage, read_write> cursor: array<atomic<u32>>;
var<storage, read_write> sorted_ids: array<u32>;
var<storage, read_write> entries: array<GridEntry>;
var<storage, read_write> coarse: array<atomic<u32>>;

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

// The bucket scan is work-efficient (O(table) additions in all, a constant
// number of barriers per workgroup): grid_scan_local gives each invocation
// SCAN_PER consecutive buckets to sum serially, and the workgroup scans its
// REDUCE_WG invocation totals by raking (RAKE invocations each scan a run of
// them serially, one invocation scans the RAKE run totals): three barriers
// per block of SCAN_BLOCK buckets, where a Hillis-Steele scan of one bucket
// per invocation took 2 log2(REDUCE_WG) barriers per REDUCE_WG buckets.

// Buckets per workgroup of grid_scan_local (one entry of block_sums each).
const SCAN_BLOCK: u32 = REDUCE_WG * SCAN_PER;
// Invocations that rake the workgroup's totals, and the run each scans.
const RAKE: u32 = 16u;
const RAKE_RUN: u32 = (REDUCE_WG + RAKE - 1u) / RAKE;

var<workgroup> rake: array<u32, RAKE>;
var<workgroup> rake_total: u32;

// Exclusive prefix sum of `scratch` (one value per invocation, written by the
// caller) across the workgroup, by raking; returns this invocation's prefix.
// The workgroup's total is left in `rake_total`. Integer sums are exact, so
// the result is the serial prefix sum whatever the partition.
fn scan_scratch(lid: u32) -> u32 {
    workgroupBarrier();
    if (lid < RAKE) {
        var acc = 0u;
        for (var k = lid * RAKE_RUN; k < min((lid + 1u) * RAKE_RUN, REDUCE_WG); k++) {
            let v = scratch[k];
            scratch[k] = acc;
            acc = acc + v;
        }
        rake[lid] = acc;
    }
    workgroupBarrier();
    if (lid == 0u) {
        var acc = 0u;
        for (var r = 0u; r < RAKE; r++) {
            let v = rake[r];
            rake[r] = acc;
            acc = acc + v;
        }
        rake_total = acc;
    }
    workgroupBarrier();
    return scratch[lid] + rake[lid / RAKE_RUN];
}

// Per block of SCAN_BLOCK buckets (one workgroup): the exclusive prefix sum of
// the counts within the block into bucket_start, the block's total into
// block_sums. Invocation lid owns buckets first + lid SCAN_PER + [0, SCAN_PER).
@compute @workgroup_size(REDUCE_WG)
fn grid_scan_local(@builtin(workgroup_id) wid: vec3<u32>, @builtin(num_workgroups) nwg: vec3<u32>,
                   @builtin(local_invocation_index) lid: u32) {
    let g = wid.y * nwg.x + wid.x;
    let n_buckets = table_all();
    if (g * SCAN_BLOCK >= n_buckets) {
        return;
    }
    let base = g * SCAN_BLOCK + lid * SCAN_PER;
    var v: array<u32, SCAN_PER>;
    var sum = 0u;
    for (var k = 0u; k < SCAN_PER; k++) {
        var c = 0u;
        if (base + k < n_buckets) {
            c = atomicLoad(&bucket_count[base + k]);
        }
        v[k] = c;
        sum = sum + c;
    }
    scratch[lid] = sum;
    var acc = scan_scratch(lid);
    for (var k = 0u; k < SCAN_PER; k++) {
        if (base + k < n_buckets) {
            bucket_start[base + k] = acc;
        }
        acc = acc + v[k];
    }
    if (lid == 0u) {
        block_sums[g] = rake_total;
    }
}

// One workgroup: the exclusive prefix sum of the block totals in place (each
// invocation a run of consecutive blocks, serially, around the raking scan of
// the run totals), and the grand total into bucket_start[table_all()].
@compute @workgroup_size(REDUCE_WG)
fn grid_scan_blocks(@builtin(local_invocation_index) lid: u32) {
    let n_blocks = (table_all() + SCAN_BLOCK - 1u) / SCAN_BLOCK;
    let per = (n_blocks + REDUCE_WG - 1u) / REDUCE_WG;
    let first = lid * per;
    let last = min(first + per, n_blocks);
    var total = 0u;
    for (var k = first; k < last; k++) {
        total = total + block_sums[k];
    }
    scratch[lid] = total;
    var acc = scan_scratch(lid);
    for (var k = first; k < last; k++) {
        let v = block_sums[k];
        block_sums[k] = acc;
        acc = acc + v;
    }
    if (lid == 0u) {
        bucket_start[table_all()] = rake_total;
    }
}

// Per bucket: its block's offset added to the local prefix; the scatter
// cursor starts there.
@compute @workgroup_size(REDUCE_WG)
fn grid_scan_add(@builtin(workgroup_id) wid: vec3<u32>, @builtin(num_workgroups) nwg: vec3<u32>,
                 @builtin(local_invocation_index) lid: u32) {
    let i = linear_index(wid, nwg, lid, REDUCE_WG);
    if (i < table_all()) {
        let s = bucket_start[i] + block_sums[i / SCAN_BLOCK];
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
    entries[k] = grid_entry(id, group_of(id), cell_of(p), p);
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
// copied back (reorder_vector for the vector arrays, reorder_u32 for the
// integer ones); then the entries are renumbered.
var<storage, read> src_vec: array<vecN>;
var<storage, read_write> dst_vec: array<vecN>;
var<storage, read> src1: array<u32>;
var<storage, read_write> dst1: array<u32>;

@compute @workgroup_size(WG)
fn reorder_vector(@builtin(workgroup_id) wid: vec3<u32>, @builtin(num_workgroups) nwg: vec3<u32>,
                  @builtin(local_invocation_index) lid: u32) {
    let k = linear_index(wid, nwg, lid, WG);
    if (k < n_all()) {
        dst_vec[k] = src_vec[entries[k].id];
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
