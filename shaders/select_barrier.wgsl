// select_barrier.wgsl: exact radix select of the barrier units, twin of
// src/cpu/select_barrier.rs, wholly on the GPU. A candidate (alerted, outer
// agent_class) has the 64-bit value (key << 32) | !id (the member's own id),
// larger is better. With several fronts (the clustered analysis) every
// candidate is in the lane of the front it is best aligned with, and each
// (member, lane) runs its own select: its state is select_state[MAX_CLUSTERS m + lane].
//   barrier_keys       per defense agent: its lane (sector) and the order-preserving key of
//                      its alignment r_hat . d (select_barrier::front_key); counts the lanes'
//                      candidates when there are several fronts
//   barrier_init       per member and lane (a workgroup): the state for the lane's share
//                      among its counted candidates; zeroes its histogram
//   barrier_histogram  per defense agent: count the current byte of matching candidates
//                      (members whose selection is done skip; dispatched indirectly
//                      over select_args, so not at all once every member is done)
//   barrier_select     per member and lane (a workgroup of RADIX_BINS): a suffix scan of the
//                      histogram picks the byte (RadixSelect::feed), zeroes the histogram
//   barrier_mark       per defense agent: barrier = lane + 1 if candidate && value >= its
//                      lane's threshold, else 0

var<storage, read> pos: array<vecN>;
var<storage, read_write> keys: array<u32>;
var<storage, read> agent_class: array<u32>;
var<storage, read> alert: array<u32>;
var<storage, read_write> hist: array<atomic<u32>>;
var<storage, read_write> barrier_bits: array<u32>;
var<storage, read_write> select_state: array<Select>;
var<storage, read_write> counters: array<Counters>;
// The next round's histogram dispatch: (x, y, 1) workgroups while a member's
// select needs it, all zero (cleared before) when none does.
var<storage, read_write> select_args: array<atomic<u32>, 3>;
var<storage, read> select_grid: array<u32, 2>;
// Per defense agent: its front lane.
var<storage, read_write> sector: array<u32>;
// Per member and lane: the lane's candidates (counted with several fronts).
var<storage, read_write> lane_count: array<atomic<u32>>;

// Asks for a full histogram round (called by a member whose select is not done).
fn need_round() {
    atomicMax(&select_args[0], select_grid[0]);
    atomicMax(&select_args[1], select_grid[1]);
    atomicMax(&select_args[2], 1u);
}

var<workgroup> suffix: array<u32, RADIX_BINS>;
// barrier_select: the member's state at the start of the round (read by every
// invocation before any writes the new one).
var<workgroup> round_state: Select;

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
    let r_hat = radial_unit(pos[i], S.q_d);
    var lane = 0u;
    var best = dot(r_hat, S.d_threat);
    if (S.n_fronts > 1u) {
        var found = false;
        for (var k = 0u; k < S.n_fronts; k = k + 1u) {
            let a = dot(r_hat, front_dir(k));
            if (S.front_n[k] > 0u && (!found || a > best)) {
                best = a;
                lane = k;
                found = true;
            }
        }
        if (!found) {
            best = dot(r_hat, S.d_threat);
        }
        if (is_candidate(i)) {
            atomicAdd(&lane_count[MAX_CLUSTERS * member_index(i) + lane], 1u);
        }
    }
    keys[i] = order_key(best);
    sector[i] = lane;
}

@compute @workgroup_size(WG)
fn barrier_histogram(@builtin(workgroup_id) wid: vec3<u32>, @builtin(num_workgroups) nwg: vec3<u32>,
                     @builtin(local_invocation_index) lid: u32) {
    let i = linear_index(wid, nwg, lid, WG);
    if (!enter_agent(i) || i >= P.n_defense || !is_candidate(i)) {
        return;
    }
    let m = MAX_CLUSTERS * member_index(i) + sector[i];
    let st = select_state[m];
    if (st.done != 0u) {
        return;
    }
    // The bits above the byte counted are fixed (none in the first round).
    var mask_hi = 0u;
    var mask_lo = 0u;
    if (st.shift < FIRST_SHIFT) {
        let s = st.shift + RADIX_BITS;
        if (s >= 32u) {
            mask_hi = 0xffffffffu << (s - 32u);
        } else {
            mask_hi = 0xffffffffu;
            mask_lo = 0xffffffffu << s;
        }
    }
    let hi = keys[i];
    let lo = ~(i - P.first);
    if ((hi & mask_hi) != (st.prefix_hi & mask_hi) || (lo & mask_lo) != (st.prefix_lo & mask_lo)) {
        return;
    }
    var byte: u32;
    if (st.shift >= 32u) {
        byte = (hi >> (st.shift - 32u)) & (RADIX_BINS - 1u);
    } else {
        byte = (lo >> st.shift) & (RADIX_BINS - 1u);
    }
    atomicAdd(&hist[RADIX_BINS * m + byte], 1u);
}

@compute @workgroup_size(WG)
fn barrier_mark(@builtin(workgroup_id) wid: vec3<u32>, @builtin(num_workgroups) nwg: vec3<u32>,
                @builtin(local_invocation_index) lid: u32) {
    let i = linear_index(wid, nwg, lid, WG);
    if (!enter_agent(i) || i >= P.n_defense) {
        return;
    }
    let lane = sector[i];
    let st = select_state[MAX_CLUSTERS * member_index(i) + lane];
    var b = 0u;
    if (st.need_any != 0u && is_candidate(i)) {
        let hi = keys[i];
        let lo = ~(i - P.first);
        if (hi > st.prefix_hi || (hi == st.prefix_hi && lo >= st.prefix_lo)) {
            b = lane + 1u;
        }
    }
    barrier_bits[i] = b;
}

@compute @workgroup_size(RADIX_BINS)
fn barrier_init(@builtin(workgroup_id) wid: vec3<u32>, @builtin(num_workgroups) nwg: vec3<u32>,
                @builtin(local_invocation_index) lid: u32) {
    // One workgroup per (member, lane): ml = MAX_CLUSTERS m + lane.
    let ml = wid.y * nwg.x + wid.x;
    let m = ml / MAX_CLUSTERS;
    let lane = ml % MAX_CLUSTERS;
    if (m >= n_members()) {
        return;
    }
    enter_member(m);
    atomicStore(&hist[RADIX_BINS * ml + lid], 0u);
    if (lid == 0u) {
        // RadixSelect::new(the lane's share, its candidates): one front has them all in
        // lane 0; with several, select_barrier::lane_shares over every lane of the member
        // (the same integers in each lane's workgroup).
        var cand: array<u32, MAX_CLUSTERS>;
        var take: array<u32, MAX_CLUSTERS>;
        var left = 0u;
        for (var k = 0u; k < MAX_CLUSTERS; k = k + 1u) {
            var wanted = 0u;
            cand[k] = 0u;
            if (S.n_fronts > 1u) {
                cand[k] = atomicLoad(&lane_count[MAX_CLUSTERS * m + k]);
                wanted = S.front_n[k];
            } else if (k == 0u) {
                cand[k] = atomicLoad(&counters[m].n_alerted_outer);
                wanted = S.n_barrier;
            }
            take[k] = min(wanted, cand[k]);
            left = left + wanted - take[k];
        }
        for (var k = 0u; k < MAX_CLUSTERS; k = k + 1u) {
            let extra = min(left, cand[k] - take[k]);
            take[k] = take[k] + extra;
            left = left - extra;
        }
        let candidates = cand[lane];
        let n = take[lane];
        var st: Select;
        st.prefix_hi = 0u;
        st.prefix_lo = 0u;
        st.shift = FIRST_SHIFT;
        st.need = n;
        // Nothing to select, or everything: the threshold 0 is already right.
        st.done = select(0u, 1u, n == 0u || n == candidates);
        st.need_any = select(0u, 1u, n > 0u);
        st.error = 0u;
        select_state[ml] = st;
        if (st.done == 0u) {
            need_round();
        }
    }
}

@compute @workgroup_size(RADIX_BINS)
fn barrier_select(@builtin(workgroup_id) wid: vec3<u32>, @builtin(num_workgroups) nwg: vec3<u32>,
                  @builtin(local_invocation_index) lid: u32) {
    let m = wid.y * nwg.x + wid.x;
    if (m >= MAX_CLUSTERS * n_members()) {
        return;
    }
    let h = atomicLoad(&hist[RADIX_BINS * m + lid]);
    atomicStore(&hist[RADIX_BINS * m + lid], 0u);
    if (lid == 0u) {
        round_state = select_state[m];
    }
    // Inclusive suffix sums: suffix[b] = sum of the bins b..RADIX_BINS-1 (Hillis-Steele).
    suffix[lid] = h;
    workgroupBarrier();
    for (var off = 1u; off < RADIX_BINS; off = off * 2u) {
        var v = 0u;
        if (lid + off < RADIX_BINS) {
            v = suffix[lid + off];
        }
        workgroupBarrier();
        suffix[lid] = suffix[lid] + v;
        workgroupBarrier();
    }
    let st = round_state;
    if (st.done != 0u) {
        return;
    }
    // RadixSelect::feed: the highest bin whose candidates, with those above it, reach need.
    let above = suffix[lid] - h;
    if (above < st.need && above + h >= st.need) {
        var next = st;
        if (st.shift >= 32u) {
            next.prefix_hi = st.prefix_hi | (lid << (st.shift - 32u));
        } else {
            next.prefix_lo = st.prefix_lo | (lid << st.shift);
        }
        next.need = st.need - above;
        // Every candidate of this bin is taken (or it is the last byte): the threshold is found.
        if (h == next.need || st.shift == 0u) {
            next.done = 1u;
        } else {
            next.shift = st.shift - RADIX_BITS;
            need_round();
        }
        select_state[m] = next;
    }
    if (lid == 0u && suffix[0] < st.need) {
        // Fewer candidates than needed: inconsistent inputs (the host reports it).
        var bad = st;
        bad.done = 1u;
        bad.error = 1u;
        select_state[m] = bad;
    }
}
