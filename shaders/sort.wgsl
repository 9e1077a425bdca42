// sort.wgsl: a stable LSD radix sort of (segment, key) pairs, 8 bits a pass
// (driven by src/gpu/sort.rs, which prepends RADIX, SORT_WG, TILE_ITEMS and
// TILE). One pass orders the pairs by the digit (SP.word's bits SP.shift ..
// SP.shift + 7) and keeps the order of equal digits, so the passes over key
// bits 0-31, then segment bits 0-7, 8-15, ... sort by (segment, key) with ties
// in their input order. Each pass is three dispatches, all O(n):
//   radix_histogram per tile of TILE pairs: the count of each digit, into
//                   hist[digit * tiles + tile] (digit-major: the table's scan order)
//   radix_scan      per digit: the exclusive scan of its row of hist (where its
//                   pairs of each tile start among the digit's pairs), and the
//                   digit's total
//   radix_scatter   per tile: each pair to the start of its digit (the scan of
//                   the totals) plus its tile's offset plus its rank among the
//                   tile's earlier pairs of the same digit (from bit masks in
//                   shared memory, which makes the scatter stable)

struct SortPass {
    n: u32, shift: u32, word: u32, tiles: u32,
}

@group(0) @binding(20) var<uniform> SP: SortPass;
@group(0) @binding(21) var<storage, read> src: array<vec2<u32>>;
@group(0) @binding(22) var<storage, read_write> dst: array<vec2<u32>>;
@group(0) @binding(23) var<storage, read_write> hist: array<u32>;
@group(0) @binding(24) var<storage, read_write> totals: array<u32>;

fn digit_of(p: vec2<u32>) -> u32 {
    return (p[SP.word] >> SP.shift) & (RADIX - 1u);
}

var<workgroup> counts: array<atomic<u32>, RADIX>;

@compute @workgroup_size(SORT_WG)
fn radix_histogram(@builtin(workgroup_id) wid: vec3<u32>, @builtin(num_workgroups) nwg: vec3<u32>,
                   @builtin(local_invocation_index) lid: u32) {
    let tile = wid.y * nwg.x + wid.x;
    if (tile >= SP.tiles) {
        return;
    }
    atomicStore(&counts[lid], 0u);
    workgroupBarrier();
    for (var c = 0u; c < TILE_ITEMS; c = c + 1u) {
        let s = tile * TILE + c * SORT_WG + lid;
        if (s < SP.n) {
            atomicAdd(&counts[digit_of(src[s])], 1u);
        }
    }
    workgroupBarrier();
    hist[lid * SP.tiles + tile] = atomicLoad(&counts[lid]);
}

var<workgroup> sh: array<u32, SORT_WG>;
var<workgroup> sh_total: u32;

// The exclusive prefix sum of v over the workgroup (Blelloch's up- and
// down-sweep, O(SORT_WG) additions); the total lands in sh_total.
fn wg_exclusive_scan(lid: u32, v: u32) -> u32 {
    workgroupBarrier();
    sh[lid] = v;
    for (var d = 1u; d < SORT_WG; d = d * 2u) {
        workgroupBarrier();
        let i = (lid + 1u) * 2u * d - 1u;
        if (i < SORT_WG) {
            sh[i] = sh[i] + sh[i - d];
        }
    }
    workgroupBarrier();
    if (lid == 0u) {
        sh_total = sh[SORT_WG - 1u];
        sh[SORT_WG - 1u] = 0u;
    }
    for (var d = SORT_WG / 2u; d > 0u; d = d / 2u) {
        workgroupBarrier();
        let i = (lid + 1u) * 2u * d - 1u;
        if (i < SORT_WG) {
            let t = sh[i - d];
            sh[i - d] = sh[i];
            sh[i] = sh[i] + t;
        }
    }
    workgroupBarrier();
    return sh[lid];
}

// One workgroup per digit: each thread rakes a run of `chunk` tiles (sum,
// then prefixes), the workgroup scans the runs' sums.
@compute @workgroup_size(SORT_WG)
fn radix_scan(@builtin(workgroup_id) wid: vec3<u32>, @builtin(num_workgroups) nwg: vec3<u32>,
              @builtin(local_invocation_index) lid: u32) {
    let d = wid.y * nwg.x + wid.x;
    if (d >= RADIX) {
        return;
    }
    let row = d * SP.tiles;
    let chunk = (SP.tiles + SORT_WG - 1u) / SORT_WG;
    let first = min(lid * chunk, SP.tiles);
    let last = min(first + chunk, SP.tiles);
    var sum = 0u;
    for (var t = first; t < last; t = t + 1u) {
        sum = sum + hist[row + t];
    }
    var acc = wg_exclusive_scan(lid, sum);
    for (var t = first; t < last; t = t + 1u) {
        let c = hist[row + t];
        hist[row + t] = acc;
        acc = acc + c;
    }
    if (lid == 0u) {
        totals[d] = sh_total;
    }
}

// Where the tile's next pair of each digit goes.
var<workgroup> next_slot: array<u32, RADIX>;
// Per digit, a bit per thread of the current chunk: whose pair has that digit.
var<workgroup> masks: array<atomic<u32>, RADIX * (SORT_WG / 32u)>;

const MASK_WORDS: u32 = SORT_WG / 32u;

@compute @workgroup_size(SORT_WG)
fn radix_scatter(@builtin(workgroup_id) wid: vec3<u32>, @builtin(num_workgroups) nwg: vec3<u32>,
                 @builtin(local_invocation_index) lid: u32) {
    let tile = wid.y * nwg.x + wid.x;
    if (tile >= SP.tiles) {
        return;
    }
    // Thread lid owns digit lid (RADIX == SORT_WG).
    let start = wg_exclusive_scan(lid, totals[lid]);
    next_slot[lid] = start + hist[lid * SP.tiles + tile];
    for (var c = 0u; c < TILE_ITEMS; c = c + 1u) {
        for (var w = 0u; w < MASK_WORDS; w = w + 1u) {
            atomicStore(&masks[lid * MASK_WORDS + w], 0u);
        }
        workgroupBarrier();
        let s = tile * TILE + c * SORT_WG + lid;
        let live = s < SP.n;
        var p = vec2<u32>(0u);
        var d = 0u;
        let word = lid / 32u;
        let bit = 1u << (lid % 32u);
        if (live) {
            p = src[s];
            d = digit_of(p);
            atomicOr(&masks[d * MASK_WORDS + word], bit);
        }
        workgroupBarrier();
        if (live) {
            var rank = countOneBits(atomicLoad(&masks[d * MASK_WORDS + word]) & (bit - 1u));
            for (var w = 0u; w < word; w = w + 1u) {
                rank = rank + countOneBits(atomicLoad(&masks[d * MASK_WORDS + w]));
            }
            dst[next_slot[d] + rank] = p;
        }
        workgroupBarrier();
        var n_d = 0u;
        for (var w = 0u; w < MASK_WORDS; w = w + 1u) {
            n_d = n_d + countOneBits(atomicLoad(&masks[lid * MASK_WORDS + w]));
        }
        next_slot[lid] = next_slot[lid] + n_d;
    }
}
