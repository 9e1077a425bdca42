// metrics.wgsl: the metric sums of a step on the GPU (the twin of
// metric_sums in src/metrics.rs), for every member of the ensemble at once,
// so that no agent state is read back for the metrics. Sums use the fixed
// summation tree of reduce_threats.wgsl (one tree per member, described by
// `blocks`), on vec4 values; counts use atomics, one set per member.
//   metrics_agents   per block of a member's agents (counts per workgroup, then one atomic
//                    add each): LQI counts, per-class sums of r and r^2 (trees 0, 1),
//                    threat position and velocity sums (tree 2), core count, barrier count,
//                    the count of agents with a non-finite position or velocity (the guard)
//   metrics_level    further levels of a tree
//   metrics_centre   per member: the centre of its threats from tree 2's final sum (for DRUR),
//                    into its view, so that the host need not read tree 2 before the keys
//   metrics_keys     per defense agent: sort key (4 member + class, order_key(azimuth)) in the
//                    member's slots; the DRUR count
//   (the keys are then sorted by the radix sort of sort.wgsl, src/gpu/sort.rs)
//   metrics_gaps     per block of a member's sorted keys: (gap - 2 pi / n_k)^2 into lane k of tree 3
//   metrics_regions  3-D, per defense agent: its direction's region in its class's equal-area
//                    partition of the sphere (twin of Sphere::bin), counted

// A threat's position and velocity reach trees 0-2 through the header's
// threat_sums (2-D: (p, v) in tree 2; 3-D: also lane 3 of trees 0 and 1), the
// DRUR test is the header's in_drur (2-D: azimuths; 3-D: the cone). The sort
// keys and tree 3 (the azimuth gaps) are the plane's Psi_angular; in 3-D the
// counts in the classes' equal-area regions replace them (metrics_regions).
var<storage, read> pos: array<vecN>;
var<storage, read> vel: array<vecN>;
var<storage, read> agent_class: array<u32>;
var<storage, read> alert: array<u32>;
var<storage, read> barrier_bits: array<u32>;
var<storage, read_write> mpartials: array<vec4<f32>>;
var<storage, read_write> mcounters: array<MetricCounters>;
var<storage, read_write> sort_keys: array<vec2<u32>>;
var<storage, read_write> views: array<MetricView>;
var<storage, read> blocks: array<Block>;

// Psi_angular's regions in 3-D (metrics_regions): per member and class slot
// [first band, bands, first count, regions]; per band [first region, sectors,
// first edge, bitcast z_lo], north to south; the sectors' first edges; the counts.
var<storage, read> region_class: array<vec4<u32>>;
var<storage, read> region_band: array<vec4<u32>>;
var<storage, read> region_edge: array<vec2<f32>>;
var<storage, read_write> region_count: array<atomic<u32>>;

var<workgroup> block: array<vec4<f32>, REDUCE_WG>;

// Sums the workgroup's values by halving strides into mpartials[out].
fn tree_block4(lid: u32, v: vec4<f32>, out: u32) {
    block[lid] = v;
    for (var s = REDUCE_WG / 2u; s > 0u; s = s / 2u) {
        workgroupBarrier();
        if (lid < s) {
            block[lid] = block[lid] + block[lid + s];
        }
    }
    workgroupBarrier();
    if (lid == 0u) {
        mpartials[out] = block[0];
    }
}

var<workgroup> block3: array<array<vec4<f32>, 3>, REDUCE_WG>;

// Three trees of tree_block4 at once (the same additions in the same order,
// one set of barriers): v[t] into mpartials[t * stride + out].
fn tree_block3x4(lid: u32, v: array<vec4<f32>, 3>, stride: u32, out: u32) {
    block3[lid] = v;
    for (var s = REDUCE_WG / 2u; s > 0u; s = s / 2u) {
        workgroupBarrier();
        if (lid < s) {
            for (var t = 0u; t < 3u; t = t + 1u) {
                block3[lid][t] = block3[lid][t] + block3[lid + s][t];
            }
        }
    }
    workgroupBarrier();
    if (lid < 3u) {
        mpartials[lid * stride + out] = block3[0][lid];
    }
}

// The workgroup's counts of metrics_agents (in_band, in_strict, core,
// n_barrier, non_finite), added to the member's once.
var<workgroup> wg_counts: array<atomic<u32>, 5>;

fn lane(k: u32, x: f32) -> vec4<f32> {
    var v = vec4<f32>(0.0);
    v[k] = x;
    return v;
}

@compute @workgroup_size(REDUCE_WG)
fn metrics_agents(@builtin(workgroup_id) wid: vec3<u32>, @builtin(num_workgroups) nwg: vec3<u32>,
                  @builtin(local_invocation_index) lid: u32) {
    let g = wid.y * nwg.x + wid.x;
    if (g >= arrayLength(&blocks)) {
        return;
    }
    let b = blocks[g];
    enter_member(b.member);
    let M = views[b.member];
    let i = b.first + lid;
    if (lid < 5u) {
        atomicStore(&wg_counts[lid], 0u);
    }
    workgroupBarrier();
    // Trees 0, 1 and 2.
    var t = array<vec4<f32>, 3>(vec4<f32>(0.0), vec4<f32>(0.0), vec4<f32>(0.0));
    if (lid < b.count) {
        // The finite-state guard: an exponent of all ones is inf or NaN (a
        // bit test, which no fast-math assumption removes).
        let exp_p = bitcast<uvecN>(pos[i]) & uvecN(0x7f800000u);
        let exp_v = bitcast<uvecN>(vel[i]) & uvecN(0x7f800000u);
        if (any(exp_p == uvecN(0x7f800000u)) || any(exp_v == uvecN(0x7f800000u))) { atomicAdd(&wg_counts[4], 1u); }
        if (i < P.n_defense) {
            let k = agent_class[i];
            let r = length(pos[i] - S.q_d);
            let r_diff = abs(r - P.r_target[k]);
            if (r_diff <= M.w_skin) { atomicAdd(&wg_counts[0], 1u); }
            if (r_diff <= 0.5 * M.w_skin) { atomicAdd(&wg_counts[1], 1u); }
            if (barrier_bits[i] != 0u) { atomicAdd(&wg_counts[3], 1u); }
            t[0] = lane(k, r);
            t[1] = lane(k, r * r);
        } else {
            let e = pos[i] - S.q_d;
            if (dot(e, e) < M.core_radius * M.core_radius) {
                atomicAdd(&wg_counts[2], 1u);
                atomicAdd(&mcounters[b.member].group_core[agent_class[i] - THREAT_CLASS], 1u);
            }
            t = threat_sums(pos[i], vel[i]);
        }
    }
    tree_block3x4(lid, t, M.tree_stride, b.out);
    // (tree_block3x4 ends on a barrier: every count is in.)
    if (lid < 5u) {
        let c = atomicLoad(&wg_counts[lid]);
        if (c != 0u) {
            switch lid {
                case 0u: { atomicAdd(&mcounters[b.member].in_band, c); }
                case 1u: { atomicAdd(&mcounters[b.member].in_strict, c); }
                case 2u: { atomicAdd(&mcounters[b.member].core, c); }
                case 3u: { atomicAdd(&mcounters[b.member].n_barrier, c); }
                default: { atomicAdd(&mcounters[b.member].non_finite, c); }
            }
        }
    }
}

// The centre of member m's threats for DRUR, the host's threat_centre_of:
// tree 2's final sum (the threats' positions) over their count, kept when it
// differs from q_d in some component. The host divided in f64 and rounded to
// f32, which is the correctly rounded f32 quotient (an f64 quotient rounded to
// f32 rounds once: 53 >= 2 * 24 + 2); the f32 division here equals it where
// division is correctly rounded (lavapipe; the count, below 2^24, is exact in
// f32), as threat_centroid's does the analysis's.
@compute @workgroup_size(WG)
fn metrics_centre(@builtin(workgroup_id) wid: vec3<u32>, @builtin(num_workgroups) nwg: vec3<u32>,
                  @builtin(local_invocation_index) lid: u32) {
    let m = linear_index(wid, nwg, lid, WG);
    if (m >= n_members()) {
        return;
    }
    enter_member(m);
    var v = views[m];
    v.centre = vec3<f32>(0.0);
    v.has_centre = 0u;
    if (v.n_threat > 0u) {
        let s = mpartials[2u * v.tree_stride + v.tree_final + m];
        var c = s.xyz / f32(v.n_threat);
        if (DIM == 2u) {
            c.z = 0.0;
        }
        if (any(to_vecN(c) != S.q_d)) {
            v.centre = c;
            v.has_centre = 1u;
        }
    }
    views[m] = v;
}

@compute @workgroup_size(REDUCE_WG)
fn metrics_level(@builtin(workgroup_id) wid: vec3<u32>, @builtin(num_workgroups) nwg: vec3<u32>,
                 @builtin(local_invocation_index) lid: u32) {
    let g = wid.y * nwg.x + wid.x;
    if (g >= arrayLength(&blocks)) {
        return;
    }
    let b = blocks[g];
    var v = vec4<f32>(0.0);
    if (lid < b.count) {
        v = mpartials[b.first + lid];
    }
    tree_block4(lid, v, b.out);
}

fn from_key(b: u32) -> f32 {
    if ((b & 0x80000000u) != 0u) {
        return bitcast<f32>(b & 0x7fffffffu);
    }
    return bitcast<f32>(~b);
}

@compute @workgroup_size(WG)
fn metrics_keys(@builtin(workgroup_id) wid: vec3<u32>, @builtin(num_workgroups) nwg: vec3<u32>,
                @builtin(local_invocation_index) lid: u32) {
    let t = linear_index(wid, nwg, lid, WG);
    if (!enter_agent(t) || t >= P.n_defense) {
        return;
    }
    let m = member_index(t);
    let M = views[m];
    let e = pos[t] - S.q_d;
    sort_keys[M.def_start + t - P.first] = vec2<u32>(4u * m + agent_class[t], order_key(atan2(e.y, e.x)));
    // DRUR: the agent is alerted and in the sector about the threat direction.
    if (M.has_centre != 0u && alert[t] != 0u) {
        let dir = to_vecN(M.centre) - S.q_d;
        if (in_drur(e, dir, M.half_angle, M.cos_half)) {
            atomicAdd(&mcounters[m].drur, 1u);
        }
    }
}

@compute @workgroup_size(REDUCE_WG)
fn metrics_gaps(@builtin(workgroup_id) wid: vec3<u32>, @builtin(num_workgroups) nwg: vec3<u32>,
                @builtin(local_invocation_index) lid: u32) {
    let g = wid.y * nwg.x + wid.x;
    if (g >= arrayLength(&blocks)) {
        return;
    }
    let b = blocks[g];
    let M = views[b.member];
    let s = b.first + lid;
    var v = vec4<f32>(0.0);
    if (lid < b.count) {
        let key = sort_keys[s];
        let k = key.x & 3u;
        let az = from_key(key.y);
        let start = M.def_start + M.class_start[k];
        let end = start + M.class_count[k];
        var next: f32;
        if (s + 1u < end) {
            next = from_key(sort_keys[s + 1u].y);
        } else {
            next = from_key(sort_keys[start].y) + 6.2831853071795864;
        }
        let ideal = 6.2831853071795864 / f32(M.class_count[k]);
        let dev = (next - az) - ideal;
        v = lane(k, dev * dev);
    }
    tree_block4(lid, v, b.out);
}

// The sector of u among nb equal sectors whose first edges start at
// region_edge[first] (twin of cluster::sector_bin): atan2 guesses, the
// signs of two cross products with the edges decide.
fn region_sector(u: vec2<f32>, first: u32, nb: u32) -> u32 {
    let n = i32(nb);
    if (u.x == 0.0 && u.y == 0.0) {
        return 0u;
    }
    let t = atan2(u.y, u.x) / 6.28318530717958647692 * f32(nb);
    var b = i32(floor(t)) % n;
    if (b < 0) {
        b = b + n;
    }
    for (var k = 0; k < 2; k = k + 1) {
        let e0 = region_edge[first + u32(b)];
        let e1 = region_edge[first + u32((b + 1) % n)];
        if (e0.x * u.y - e0.y * u.x < 0.0) {
            b = (b + n - 1) % n;
        } else if (e1.x * u.y - e1.y * u.x >= 0.0) {
            b = (b + 1) % n;
        } else {
            break;
        }
    }
    return u32(b);
}

// The region of the direction of u in the partition `cls` (twin of
// Sphere::bin): the first band whose lower boundary u is not below (by signs
// and squares, no square root), then its sector.
fn region_bin(u: vec3<f32>, cls: vec4<u32>) -> u32 {
    if (u.x == 0.0 && u.y == 0.0 && u.z == 0.0) {
        return 0u;
    }
    let len2 = dot(u, u);
    var band = cls.x + cls.y - 1u;
    for (var b = cls.x; b < cls.x + cls.y; b = b + 1u) {
        let z = bitcast<f32>(region_band[b].w);
        var below: bool;
        if (z >= 0.0) {
            below = u.z < 0.0 || u.z * u.z < z * z * len2;
        } else {
            below = u.z < 0.0 && u.z * u.z > z * z * len2;
        }
        if (!below) {
            band = b;
            break;
        }
    }
    let bd = region_band[band];
    if (bd.y == 1u) {
        return bd.x;
    }
    return bd.x + region_sector(u.xy, bd.z, bd.y);
}

@compute @workgroup_size(WG)
fn metrics_regions(@builtin(workgroup_id) wid: vec3<u32>, @builtin(num_workgroups) nwg: vec3<u32>,
                   @builtin(local_invocation_index) lid: u32) {
    let t = linear_index(wid, nwg, lid, WG);
    if (!enter_agent(t) || t >= P.n_defense) {
        return;
    }
    let cls = region_class[4u * member_index(t) + agent_class[t]];
    let u = to_vec3(pos[t] - S.q_d);
    atomicAdd(&region_count[cls.z + region_bin(u, cls)], 1u);
}
