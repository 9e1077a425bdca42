// sort.wgsl: a stable LSD radix sort of (segment, key) pairs, 8 bits a pass
// (driven by src/gpu/sort.rs, which prepends RADIX, SORT_WG, TILE_ITEMS, TILE,
// SCAN_ITEMS and SCAN_BLOCK). One pass orders the pairs by the digit (SP.word's bits SP.shift ..
// SP.shift + 7) and keeps the order of equal digits, so the passes over key
// bits 0-31, then segment bits 0-7, 8-15, ... sort by (segment, key) with ties
// in their input order. Each pass is five dispatches, all O(n):
//   radix_histogram per tile of TILE pairs: the count of each digit, into
//                   hist[digit * tiles + tile] (digit-major: the table's scan order)
//   radix_reduce    per block of SCAN_BLOCK entries of hist: their sum
//   radix_spine     one workgroup: the exclusive scan of the block sums
//   radix_down      per block: the exclusive scan of hist over the whole table,
//                   in place: where the pairs of each (digit, tile) start
//   radix_scatter   per tile: each pair to its (digit, tile)'s start plus its
//                   rank among the tile's earlier pairs of the same digit (from
//                   bit masks in shared memory, which makes the scatter stable)

var<uniform> SP: SortPass;
var<storage, read> src: array<vec2<u32>>;
var<storage, read_write> dst: array<vec2<u32>>;
var<storage, read_write> hist: array<u32>;
var<storage, read_write> block_sums: array<u32>;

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

// The table's length and its scan blocks of SCAN_BLOCK entries.
fn table_len() -> u32 {
    return RADIX * SP.tiles;
}

fn scan_blocks() -> u32 {
    return (table_len() + SCAN_BLOCK - 1u) / SCAN_BLOCK;
}

// The sum of thread lid's run of SCAN_ITEMS entries of `hist` from `first`.
fn run_sum(first: u32, lid: u32) -> u32 {
    var sum = 0u;
    let end = min(first + (lid + 1u) * SCAN_ITEMS, table_len());
    for (var i = first + lid * SCAN_ITEMS; i < end; i = i + 1u) {
        sum = sum + hist[i];
    }
    return sum;
}

// Per scan block: the sum of its entries.
@compute @workgroup_size(SORT_WG)
fn radix_reduce(@builtin(workgroup_id) wid: vec3<u32>, @builtin(num_workgroups) nwg: vec3<u32>,
                @builtin(local_invocation_index) lid: u32) {
    let b = wid.y * nwg.x + wid.x;
    if (b >= scan_blocks()) {
        return;
    }
    _ = wg_exclusive_scan(lid, run_sum(b * SCAN_BLOCK, lid));
    if (lid == 0u) {
        block_sums[b] = sh_total;
    }
}

// One workgroup: the exclusive scan of the blocks' sums, SCAN_BLOCK at a time.
@compute @workgroup_size(SORT_WG)
fn radix_spine(@builtin(local_invocation_index) lid: u32) {
    let n = scan_blocks();
    var carry = 0u;
    for (var c = 0u; c < n; c = c + SCAN_BLOCK) {
        let first = c + lid * SCAN_ITEMS;
        let end = min(first + SCAN_ITEMS, n);
        var sum = 0u;
        for (var i = first; i < end; i = i + 1u) {
            sum = sum + block_sums[i];
        }
        var acc = carry + wg_exclusive_scan(lid, sum);
        for (var i = first; i < end; i = i + 1u) {
            let v = block_sums[i];
            block_sums[i] = acc;
            acc = acc + v;
        }
        carry = carry + sh_total;
    }
}

// Per scan block: its entries replaced by their exclusive prefix over the
// whole table (the block's offset from the spine plus the prefix inside it).
@compute @workgroup_size(SORT_WG)
fn radix_down(@builtin(workgroup_id) wid: vec3<u32>, @builtin(num_workgroups) nwg: vec3<u32>,
              @builtin(local_invocation_index) lid: u32) {
    let b = wid.y * nwg.x + wid.x;
    if (b >= scan_blocks()) {
        return;
    }
    let first = b * SCAN_BLOCK;
    var acc = block_sums[b] + wg_exclusive_scan(lid, run_sum(first, lid));
    let end = min(first + (lid + 1u) * SCAN_ITEMS, table_len());
    for (var i = first + lid * SCAN_ITEMS; i < end; i = i + 1u) {
        let v = hist[i];
        hist[i] = acc;
        acc = acc + v;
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
    next_slot[lid] = hist[lid * SP.tiles + tile];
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
