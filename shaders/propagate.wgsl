// propagate.wgsl: one hop of alert propagation, twin of src/cpu/propagate.rs.
// Linked when closer than the larger of the two communication radii r_k; the
// first alerted partner is enough. A member whose network is constrained
// (P.network_on != 0) returns at once: the network pass propagates for it.
// Entry points, in dispatch order:
//   propagate_index  per defense agent: count the sensed ones per grid bucket
//                    and per coarse bucket (into `flagged`, cleared before;
//                    twin of Grid::index_flags)
//   propagate        per defense agent: its alert after one hop
// The CPU twin's exact early exits are kept: a sensed agent is alerted without
// a visit; an agent with no sensed defender in the coarse cells covering its
// box (the detection's coarse table, edge at least the box's side, so at
// most four cells in 2-D, eight in 3-D) stops there, as the CPU's per-cell
// counts answer the same question for the whole box at once; and the visit
// skips every cell whose bucket holds no sensed defender. A bucket may also
// hold other cells (hashing): its count can only say "maybe", never skip a
// sensed partner, so the result is the full visit's, bit for bit.
//
// With P.line_of_sight an obstacle between two defense agents cuts their link
// (occluded, sight.wgsl).
// compose: obstacle sight
//
// `flagged` holds table_all() fine-bucket counts (the grid's buckets, group 0
// half used), then the coarse-bucket counts (indexed as `coarse`).

var<storage, read> pos: array<vecN>;
var<storage, read> agent_class: array<u32>;
var<storage, read> sensed: array<u32>;
var<storage, read_write> alert: array<u32>;
var<storage, read_write> flagged: array<atomic<u32>>;

@compute @workgroup_size(WG)
fn propagate_index(@builtin(workgroup_id) wid: vec3<u32>, @builtin(num_workgroups) nwg: vec3<u32>,
                   @builtin(local_invocation_index) lid: u32) {
    let i = linear_index(wid, nwg, lid, WG);
    if (!enter_agent(i) || i >= P.n_defense || P.network_on != 0.0) {
        return;
    }
    if (sensed[i] != 0u) {
        // The bucket grid_count gave agent i (its cell, group 0), and its
        // coarse bucket as grid_coarse counts it.
        let p = pos[i];
        atomicAdd(&flagged[bucket_of(cell_of(p), 0u)], 1u);
        atomicAdd(&flagged[table_all() + coarse_bucket_of(cell_at(p, P.coarse_inv), 0u)], 1u);
    }
}

// False when no sensed defender lies in the coarse cells that cover the
// box of half-side radius about p (twin of may_have in grid.wgsl over the
// coarse counts of sensed defenders).
fn may_be_flagged(p: vecN, radius: f32) -> bool {
    let lo = cell_at(p - vecN(radius), P.coarse_inv);
    let hi = cell_at(p + vecN(radius), P.coarse_inv);
    if (any(lo > hi)) {
        return false;
    }
    var c = lo;
    loop {
        if (atomicLoad(&flagged[table_all() + coarse_bucket_of(c, 0u)]) > 0u) {
            return true;
        }
        if (!next_cell(&c, lo, hi)) {
            return false;
        }
    }
    return false;
}

@compute @workgroup_size(WG)
fn propagate(@builtin(workgroup_id) wid: vec3<u32>, @builtin(num_workgroups) nwg: vec3<u32>,
             @builtin(local_invocation_index) lid: u32) {
    let i = linear_index(wid, nwg, lid, WG);
    if (!enter_agent(i) || i >= P.n_defense || P.network_on != 0.0) {
        return;
    }
    if (sensed[i] != 0u) {
        alert[i] = 1u;
        return;
    }
    let p = pos[i];
    if (!may_be_flagged(p, P.r_max)) {
        alert[i] = 0u;
        return;
    }
    let rc_i = P.r[agent_class[i]];
    // The cells of Grid::visit's box, in its order (next_cell), each
    // bucket's entries filtered by cell and group (as next_neighbour in
    // grid.wgsl), buckets without a sensed defender skipped.
    let cr = cell_range(p, P.r_max);
    if (any(cr.lo > cr.hi)) {
        alert[i] = 0u;
        return;
    }
    var c = cr.lo;
    loop {
        let b = bucket_of(c, 0u);
        if (atomicLoad(&flagged[b]) != 0u) {
            let end = bucket_start[b + 1u];
            for (var k = bucket_start[b]; k < end; k++) {
                let e = entries[k];
                let j = e.id;
                if (all(e.cell == c) && e.group == 0u && j != i && sensed[j] != 0u) {
                    let link = max(rc_i, P.r[agent_class[j]]);
                    if (length(e.pos - p) < link && (P.line_of_sight == 0u || !occluded(e.pos, p))) {
                        alert[i] = 1u;
                        return;
                    }
                }
            }
        }
        if (!next_cell(&c, cr.lo, cr.hi)) {
            break;
        }
    }
    alert[i] = 0u;
}
