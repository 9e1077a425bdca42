// common.wgsl: the model's equations (twins of src/model.rs) and the
// helpers every pass uses. The constants WG, REDUCE_WG, NUM_CLASSES, OUTER,
// THREAT_CLASS, MAX_THREAT_GROUPS, NO_TARGET, CLUSTER_BINS, MAX_CLUSTERS,
// NO_CLUSTER, RANGE_SLACK, the azimuth bins' edges BIN_EDGES and every struct
// shared with Rust (Params, Law, ThreatGroup in src/kernel/params.rs; Step,
// Select, Block, Counters and the metrics', renderer's and sort's structs in
// src/gpu/types.rs, all declared once with gpu_struct!, their layouts checked
// through naga) are prepended from Rust (src/gpu/shader.rs), and so is the dimension's part
// (src/kernel/dim.rs): DIM, the aliases vecN (a vector of the space) and
// ivecN (a grid cell), GridEntry, and the grid's morton, coarse_key and
// next_cell. This file and the passes are the same text in 2-D and 3-D: a
// spatial vector is written vecN; what is planar by nature (pairs of scalars
// held as a vec2, azimuths) says so where it stays vec2. Step is declared per
// dimension in Rust (GpuStep, GpuStep3): its leaders and the analysis' vectors
// are vecN, and the threat leaders' and fronts' lanes are read through the
// header's accessors leader_q, leader_p, front_dir, front_sigma_repel,
// front_sigma_strength. What the model defines per dimension comes from the
// header too: the barrier's tangential_force, the trees' pair_n (a pair of
// scalars as a vecN), the DRUR test in_drur and the metric sums' threat_sums.

// P (the constants) and S (the step's values) of the agent's simulation come
// from the prelude composed before this file: members_one.wgsl (a single
// simulation: uniforms) or members_many.wgsl (an ensemble: one Params and one
// Step per member in storage, loaded per agent). Both define n_all(),
// table_all(), member_index(i), enter_member(m) and enter_agent(i). Agent
// indices in P are global: the member's agents are P.first..P.n_total, its
// defense P.first..P.n_defense.

// Linear invocation index over a 2-D grid of workgroups (more than 65535 groups).
fn linear_index(wid: vec3<u32>, nwg: vec3<u32>, lid: u32, size: u32) -> u32 {
    return (wid.y * nwg.x + wid.x) * size + lid;
}

fn mix32(x0: u32) -> u32 {
    var x = x0;
    x = x ^ (x >> 16u);
    x = x * 0x7feb352du;
    x = x ^ (x >> 15u);
    x = x * 0x846ca68bu;
    x = x ^ (x >> 16u);
    return x;
}

// Counter-based draws during a run, twins of src/rng.rs (the same 32-bit
// operations): uniform u32 and [0, 1) for (P.seed_hash, key, step, purpose);
// `purpose` is the value of `rng::Purpose`.
fn draw_u32(seed_hash: u32, key: u32, step: u32, purpose: u32) -> u32 {
    let h = mix32(seed_hash ^ key);
    let h2 = mix32(h ^ (step * 0xc2b2ae35u));
    return mix32(h2 ^ (purpose * 0x85ebca6bu));
}

fn draw01(seed_hash: u32, key: u32, step: u32, purpose: u32) -> f32 {
    return f32(draw_u32(seed_hash, key, step, purpose) >> 8u) * (1.0 / 16777216.0);
}

// The key of an unordered pair of original ids (both ends draw alike).
fn pair_key(a: u32, b: u32) -> u32 {
    return mix32(min(a, b) ^ mix32(max(a, b) ^ 0x27d4eb2fu));
}

// The key of an ordered pair (observer, observed) of original ids.
fn ordered_key(a: u32, b: u32) -> u32 {
    return mix32(a ^ mix32(b ^ 0x165667b1u));
}

// The constrained network (issue 22): whether defender d's report of threat t
// (original ids) is lost this step (ReportLoss = 9), twin of
// cpu::network::Reports::lost; never at P.net_loss = 0 (no draw).
fn report_lost(d: u32, t: u32) -> bool {
    return P.net_loss > 0.0 && draw01(P.seed_hash, ordered_key(d, t), S.step, 9u) < P.net_loss;
}

// Maps an f32 to a u32 whose unsigned order is the float order (twin of
// select_barrier::order_key).
fn order_key(x: f32) -> u32 {
    let b = bitcast<u32>(x);
    if ((b & 0x80000000u) != 0u) {
        return ~b;
    }
    return b | 0x80000000u;
}

// Cell of p at 1 / inv cells, clamped to +-CELL_CLAMP (twin of cell_of in
// build_grid.rs): a position at infinity or NaN still gives a cell whose
// neighbour c + 1 does not wrap, so loops over cells end.
fn cell_at(p: vecN, inv: f32) -> ivecN {
    return ivecN(floor(clamp(p * inv, vecN(-CELL_CLAMP), vecN(CELL_CLAMP))));
}

fn cell_of(p: vecN) -> ivecN {
    return cell_at(p, P.inv_cell);
}

// Group of agent i of the entered member: 0 defense, 1 threat.
fn group_of(i: u32) -> u32 {
    return select(0u, 1u, i >= P.n_defense);
}

// Morton order of the cell (the header's morton) in its group's half of the
// member's table (twin of bucket_of in build_grid.rs); each member's table
// follows the previous one's.
fn bucket_of(c: ivecN, g: u32) -> u32 {
    let half = P.mask >> 1u;
    return P.table_start + ((morton(c) & half) | ((g & 1u) * (half + 1u)));
}

// The coarse table's bucket of cell c of group g: the header's key, mixed.
fn coarse_bucket_of(c: ivecN, g: u32) -> u32 {
    return P.coarse_start + (mix32(coarse_key(c, g)) & P.coarse_mask);
}

fn radial_unit(p: vecN, c: vecN) -> vecN {
    let r = p - c;
    let len = length(r);
    if (len > 0.0) {
        return r / len;
    }
    return vecN(0.0);
}

fn phi_repulsive(z: f32, d: f32) -> f32 {
    if (z >= d) {
        return 0.0;
    }
    var e: f32;
    if (P.exponent == 0u) {
        e = exp_poly(P.lambda * (d - z) / d);
    } else {
        e = exp_poly(-P.lambda * z / d);
    }
    return P.a * e * (d - z);
}

fn phi_skin(z: f32, d: f32, r: f32) -> f32 {
    if (z < d) {
        return -phi_repulsive(z, d);
    } else if (z <= r) {
        return P.b * (1.0 - exp_poly(-(z - d) / (r - d))) * (z - d);
    }
    return 0.0;
}

fn soft_core(z: f32, eps: f32) -> f32 {
    return 1.0 / sqrt(1.0 + eps * z * z);
}

fn sigma_norm(z: f32, eps: f32) -> f32 {
    return (sqrt(1.0 + eps * z * z) - 1.0) / eps;
}

fn sigma_1(z: f32) -> f32 {
    return z / sqrt(1.0 + z * z);
}

// e^x: the expression of exp_poly in src/model.rs (range reduction by ln 2,
// Taylor polynomial to r^7, 2^n from the exponent bits). n uses round()
// (ties to even, as the CPU's shifter trick): shader compilers may fold
// (a + c) - c to a.
fn exp_poly(x0: f32) -> f32 {
    let x = clamp(x0, -87.0, 88.0);
    let n = round(x * 1.44269504);
    let r = (x - n * 0.69314575) - n * 1.4286068e-6;
    let p = 1.0
        + r * (1.0
            + r * (0.5
                + r * (0.16666667 + r * (0.041666668 + r * (0.008333334 + r * (0.0013888889 + r * 0.0001984127))))));
    return p * bitcast<f32>(u32(i32(n) + 127) << 23u);
}

// cos(pi u) for u in [0, 1]: the polynomial of cos_pi in src/model.rs.
fn cos_pi(u: f32) -> f32 {
    var v = u;
    var sign = 1.0;
    if (u > 0.5) {
        v = 1.0 - u;
        sign = -1.0;
    }
    let x = v * v;
    let p = 1.0
        + x * (-4.934802
            + x * (4.058712 + x * (-1.3352628 + x * (0.23533063 + x * (-0.02580689 + x * 0.0019295743)))));
    return sign * p;
}

fn bump(s: f32, h: f32) -> f32 {
    if (s < 0.0) {
        return 0.0;
    } else if (s < h) {
        return 1.0;
    } else if (s <= 1.0) {
        return 0.5 * (1.0 + cos_pi(clamp((s - h) / (1.0 - h), 0.0, 1.0)));
    }
    return 0.0;
}

fn os_phi(z: f32, a: f32, b: f32) -> f32 {
    let c = abs(a - b) / sqrt(4.0 * a * b);
    return 0.5 * ((a + b) * sigma_1(z + c) + (a - b));
}

// (phi_alpha, a_ij) of an Olfati-Saber pair at Euclidean distance z (two
// scalars held as a vec2, not a vector of the space).
fn os_pair(z: f32, law: Law, r: f32, r_alpha: f32, d_alpha: f32, d: f32) -> vec2<f32> {
    let zs = sigma_norm(z, law.eps);
    var phi_a: f32;
    if (law.distance == 0u) {
        phi_a = bump(zs / r_alpha, law.h) * os_phi(zs - d_alpha, law.a, law.b);
    } else {
        phi_a = bump(z / r, law.h) * os_phi(z - d, law.a, law.b);
    }
    return vec2<f32>(phi_a, bump(zs / r_alpha, law.h));
}

fn os_navigation(p: vecN, v: vecN, q_r: vecN, p_r: vecN, law: Law) -> vecN {
    let dq = p - q_r;
    var pos_term = dq;
    if (law.navigation == 1u) {
        pos_term = dq / sqrt(1.0 + dot(dq, dq));
    }
    return -law.c1 * pos_term - law.c2 * (v - p_r);
}

// The bin of the azimuth of u (twin of cluster::azimuth_bin): atan2 guesses,
// the signs of two cross products with the edges decide.
fn azimuth_bin(u: vec2<f32>) -> u32 {
    let nb = i32(CLUSTER_BINS);
    if (u.x == 0.0 && u.y == 0.0) {
        return 0u;
    }
    let t = atan2(u.y, u.x) / 6.28318530717958647692 * f32(CLUSTER_BINS);
    var b = i32(floor(t)) % nb;
    if (b < 0) {
        b = b + nb;
    }
    for (var k = 0; k < 2; k = k + 1) {
        let e0 = BIN_EDGES[b];
        let e1 = BIN_EDGES[(b + 1) % nb];
        if (e0.x * u.y - e0.y * u.x < 0.0) {
            b = (b + nb - 1) % nb;
        } else if (e1.x * u.y - e1.y * u.x >= 0.0) {
            b = (b + 1) % nb;
        } else {
            break;
        }
    }
    return u32(b);
}
