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
// The clustered analysis (P.analysis == 1; twin of src/cpu/reduce_threats/cluster.rs):
//   reduce_threats  also: each perceived threat's azimuth bin about S.q_d (front_of) and the
//                   member's circular histogram of them (azimuths[0..CLUSTER_BINS])
//   cluster_label   per member: cuts the histogram into clusters (cluster_bins), writes each
//                   bin's label (azimuths[CLUSTER_BINS..]) and the clusters' counts
//   cluster_assign  per agent: its bin becomes its cluster
//   cluster_sum     per block of a member's agents and front lane: level 0 of the lane's
//                   cluster's sum of positions (a tree per member and lane, `blocks`)
//   cluster_centre  per member: each cluster's centre from the saved sums
//   cluster_spread  per block and lane: level 0 of the cluster's (|p - p_k|, |p - p_k|^2)

// The trees sum positions and the spread's pairs of scalars (d, d^2, as
// pair_n) alike as vecN. The azimuth bins are angles in the plane: a
// direction's bin is the header's front_bin (2-D: azimuth_bin; the GPU
// backend refuses the clustered analysis in 3-D, whose bins are the sphere's).
var<storage, read> pos: array<vecN>;
var<storage, read> agent_class: array<u32>;
var<storage, read> alert: array<u32>;
var<storage, read> sensed: array<u32>;
var<storage, read> perceived_pos: array<vecN>;

// A perceived threat's position as the analysis reads it: its sensed estimate
// (written by detect) where sensing.noise_sigma > 0, its true position otherwise.
fn threat_pos(i: u32) -> vecN {
    if (P.sensing_estimate != 0u) {
        return perceived_pos[i];
    }
    return pos[i];
}
var<storage, read_write> partials: array<vecN>;
var<storage, read_write> counters: array<Counters>;
var<storage, read> blocks: array<Block>;
// The host stage's readback: the members' sums of positions first (Slot::SumPos).
var<storage, read_write> readback: array<vecN>;
var<storage, read_write> centroid: array<vecN>;
// Per member: the histogram of azimuth bins (atomics), then each bin's cluster.
var<storage, read_write> azimuths: array<atomic<u32>>;
// Per agent: the azimuth bin, then the cluster, of a perceived threat (NO_CLUSTER otherwise).
var<storage, read_write> front_of: array<u32>;
// Per member and lane: the cluster's centre.
var<storage, read_write> front_centre: array<vecN>;

var<workgroup> block: array<vecN, REDUCE_WG>;

// Sums the workgroup's values `v` by halving strides and writes the block sum
// to partials[out].
fn tree_block(lid: u32, v: vecN, out: u32) {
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
    var v = vecN(0.0);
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
            v = threat_pos(i);
        }
        if (P.analysis == 1u) {
            var f = NO_CLUSTER;
            if (i >= P.n_defense && sensed[i] != 0u) {
                f = front_bin(threat_pos(i) - S.q_d);
                atomicAdd(&azimuths[2u * CLUSTER_BINS * b.member + f], 1u);
            }
            front_of[i] = f;
        }
    }
    tree_block(lid, v, b.out);
}

// Member m's histogram cut into clusters (twin of cluster::cluster_bins).
@compute @workgroup_size(WG)
fn cluster_label(@builtin(workgroup_id) wid: vec3<u32>, @builtin(num_workgroups) nwg: vec3<u32>,
                 @builtin(local_invocation_index) lid: u32) {
    let m = linear_index(wid, nwg, lid, WG);
    if (m >= n_members()) {
        return;
    }
    enter_member(m);
    if (P.analysis != 1u) {
        return;
    }
    let base = 2u * CLUSTER_BINS * m;
    var hist: array<u32, CLUSTER_BINS>;
    var total = 0u;
    for (var b = 0u; b < CLUSTER_BINS; b = b + 1u) {
        hist[b] = atomicLoad(&azimuths[base + b]);
        total = total + hist[b];
        atomicStore(&azimuths[base + CLUSTER_BINS + b], NO_CLUSTER);
    }
    for (var k = 0u; k < MAX_CLUSTERS; k = k + 1u) {
        atomicStore(&counters[m].cluster_count[k], 0u);
    }
    atomicStore(&counters[m].n_clusters, 0u);
    if (total == 0u) {
        return;
    }
    // The separating gaps (runs of at least cluster_gap empty bins), by first bin.
    var gap_first: array<u32, CLUSTER_BINS>;
    var gap_len: array<u32, CLUSTER_BINS>;
    var keep: array<bool, CLUSTER_BINS>;
    var n_gaps = 0u;
    for (var b = 0u; b < CLUSTER_BINS; b = b + 1u) {
        if (hist[b] == 0u && hist[(b + CLUSTER_BINS - 1u) % CLUSTER_BINS] != 0u) {
            var len = 0u;
            while (len < CLUSTER_BINS && hist[(b + len) % CLUSTER_BINS] == 0u) {
                len = len + 1u;
            }
            if (len >= P.cluster_gap) {
                gap_first[n_gaps] = b;
                gap_len[n_gaps] = len;
                keep[n_gaps] = false;
                n_gaps = n_gaps + 1u;
            }
        }
    }
    // The max_clusters longest (ties: the lower first bin).
    for (var r = 0u; r < min(n_gaps, min(P.max_clusters, MAX_CLUSTERS)); r = r + 1u) {
        var best = NO_CLUSTER;
        for (var j = 0u; j < n_gaps; j = j + 1u) {
            if (!keep[j] && (best == NO_CLUSTER || gap_len[j] > gap_len[best])) {
                best = j;
            }
        }
        keep[best] = true;
    }
    var start = 0u;
    for (var j = 0u; j < n_gaps; j = j + 1u) {
        if (keep[j]) {
            start = (gap_first[j] + gap_len[j]) % CLUSTER_BINS;
            break;
        }
    }
    // The arcs, walking the circle from the end of the first kept gap.
    var arc_first: array<u32, MAX_CLUSTERS>;
    var arc_count: array<u32, MAX_CLUSTERS>;
    var arc_of: array<u32, CLUSTER_BINS>;
    var n_arcs = 0u;
    var current = NO_CLUSTER;
    for (var s = 0u; s < CLUSTER_BINS; s = s + 1u) {
        let b = (start + s) % CLUSTER_BINS;
        arc_of[b] = NO_CLUSTER;
        for (var j = 0u; j < n_gaps; j = j + 1u) {
            if (keep[j] && gap_first[j] == b) {
                current = NO_CLUSTER;
            }
        }
        if (hist[b] != 0u) {
            if (current == NO_CLUSTER) {
                current = n_arcs;
                arc_first[n_arcs] = b;
                arc_count[n_arcs] = 0u;
                n_arcs = n_arcs + 1u;
            }
            arc_of[b] = current;
            arc_count[current] = arc_count[current] + hist[b];
        }
    }
    // Numbered by count, largest first (ties: the lower first bin).
    var rank: array<u32, MAX_CLUSTERS>;
    for (var a = 0u; a < n_arcs; a = a + 1u) {
        var r = 0u;
        for (var o = 0u; o < n_arcs; o = o + 1u) {
            if (arc_count[o] > arc_count[a] || (arc_count[o] == arc_count[a] && arc_first[o] < arc_first[a])) {
                r = r + 1u;
            }
        }
        rank[a] = r;
        atomicStore(&counters[m].cluster_count[r], arc_count[a]);
    }
    for (var b = 0u; b < CLUSTER_BINS; b = b + 1u) {
        if (arc_of[b] != NO_CLUSTER) {
            atomicStore(&azimuths[base + CLUSTER_BINS + b], rank[arc_of[b]]);
        }
    }
    atomicStore(&counters[m].n_clusters, n_arcs);
}

// Agent i's azimuth bin becomes its cluster.
@compute @workgroup_size(WG)
fn cluster_assign(@builtin(workgroup_id) wid: vec3<u32>, @builtin(num_workgroups) nwg: vec3<u32>,
                  @builtin(local_invocation_index) lid: u32) {
    let i = linear_index(wid, nwg, lid, WG);
    if (!enter_agent(i) || P.analysis != 1u) {
        return;
    }
    let f = front_of[i];
    if (f != NO_CLUSTER) {
        front_of[i] = atomicLoad(&azimuths[2u * CLUSTER_BINS * member_index(i) + CLUSTER_BINS + f]);
    }
}

// Whether input lid of block g of a clusters' tree is a threat of the block's
// lane's cluster (the block's `member` is its segment MAX_CLUSTERS m + lane);
// enters member m.
fn in_lane(g: u32, lid: u32) -> bool {
    let b = blocks[g];
    enter_member(b.member / MAX_CLUSTERS);
    return P.analysis == 1u && lid < b.count && front_of[b.first + lid] == b.member % MAX_CLUSTERS;
}

@compute @workgroup_size(REDUCE_WG)
fn cluster_sum(@builtin(workgroup_id) wid: vec3<u32>, @builtin(num_workgroups) nwg: vec3<u32>,
               @builtin(local_invocation_index) lid: u32) {
    let g = wid.y * nwg.x + wid.x;
    if (g >= arrayLength(&blocks)) {
        return;
    }
    var v = vecN(0.0);
    if (in_lane(g, lid)) {
        v = threat_pos(blocks[g].first + lid);
    }
    tree_block(lid, v, blocks[g].out);
}

@compute @workgroup_size(REDUCE_WG)
fn cluster_spread(@builtin(workgroup_id) wid: vec3<u32>, @builtin(num_workgroups) nwg: vec3<u32>,
                  @builtin(local_invocation_index) lid: u32) {
    let g = wid.y * nwg.x + wid.x;
    if (g >= arrayLength(&blocks)) {
        return;
    }
    var v = vecN(0.0);
    if (in_lane(g, lid)) {
        let d = length(threat_pos(blocks[g].first + lid) - front_centre[blocks[g].member]);
        v = pair_n(d, d * d);
    }
    tree_block(lid, v, blocks[g].out);
}

// Each cluster's centre (cluster::cluster_centre) from the saved sums: the
// readback holds the members' sums of positions, their spreads, then the
// clusters' sums (Slot::FrontSums).
@compute @workgroup_size(WG)
fn cluster_centre(@builtin(workgroup_id) wid: vec3<u32>, @builtin(num_workgroups) nwg: vec3<u32>,
                  @builtin(local_invocation_index) lid: u32) {
    let m = linear_index(wid, nwg, lid, WG);
    if (m >= n_members()) {
        return;
    }
    for (var k = 0u; k < MAX_CLUSTERS; k = k + 1u) {
        let count = atomicLoad(&counters[m].cluster_count[k]);
        var c = vecN(0.0);
        if (count > 0u) {
            c = readback[2u * n_members() + MAX_CLUSTERS * m + k] / f32(count);
        }
        front_centre[MAX_CLUSTERS * m + k] = c;
    }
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
    var v = vecN(0.0);
    if (lid < b.count && i >= P.n_defense && sensed[i] != 0u) {
        let d = length(threat_pos(i) - centroid[b.member]);
        v = pair_n(d, d * d);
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
    var v = vecN(0.0);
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
    var c = vecN(0.0);
    if (count > 0u) {
        c = readback[m] / f32(count);
    }
    centroid[m] = c;
}
