// detect.wgsl: threat detection, twin of src/cpu/detect.rs. sensed[i] is the
// alert bit including this step's detection for a defense agent, and 1 for a
// threat perceived by at least one defense agent. The search stops at the
// first agent found.
//
// Uncertain sensing ([sensing], issue 22; twin of detect::sense): with
// P.detection = 1 (falloff) each pair within range detects with the falloff's
// probability, one Detect draw per (defender, threat, step) keyed by the
// pair's original ids; with P.sensing_estimate = 1 (noise_sigma > 0) a
// threat's branch visits every defender in range and writes the estimate of
// its position (perceived_pos): the inverse-variance weighted mean of the
// noisy observations (P.fusion = 0) or the nearest detecting defender's (1).
//
// With P.line_of_sight an obstacle between the two agents hides the threat
// (occluded, sight.wgsl; the same test, defender first, in both branches).
// compose: obstacle sight

var<storage, read> pos: array<vecN>;
var<storage, read> agent_class: array<u32>;
var<storage, read> alert: array<u32>;
var<storage, read> orig_id: array<u32>;
var<storage, read_write> sensed: array<u32>;
var<storage, read_write> perceived_pos: array<vecN>;

// The falloff's detection probability at distance d < rho (twin of
// detect::detect_probability).
fn detect_probability(d: f32, rho: f32, start: f32, p_edge: f32) -> f32 {
    let d0 = start * rho;
    if (d <= d0) {
        return 1.0;
    }
    let u = clamp((d - d0) / (rho - d0), 0.0, 1.0);
    return p_edge + (1.0 - p_edge) * (0.5 * (1.0 + cos_pi(u)));
}

// cos(2 pi u), sin(2 pi u) for u in [0, 1) (twins of detect::cos_2pi, sin_2pi).
fn cos_2pi(u: f32) -> f32 {
    let v = 2.0 * u;
    if (v <= 1.0) {
        return cos_pi(v);
    }
    return cos_pi(2.0 - v);
}

fn sin_2pi(u: f32) -> f32 {
    if (u >= 0.25) {
        return cos_2pi(u - 0.25);
    }
    return cos_2pi(u + 0.75);
}

// A standard normal vector of the space (twin of detect::gauss; purposes
// NoiseRadius 5, NoiseAngle 6, NoiseElevation 7; ELEVATION_KEY 0x68e31da4).
fn gauss_n(key: u32, step: u32) -> vecN {
    let r = sqrt(-2.0 * log(1.0 - draw01(P.seed_hash, key, step, 5u)));
    let a = draw01(P.seed_hash, key, step, 6u);
    var n = vecN(0.0);
    n[0] = r * cos_2pi(a);
    n[1] = r * sin_2pi(a);
    if (DIM == 3u) {
        let r3 = sqrt(-2.0 * log(1.0 - draw01(P.seed_hash, key, step, 7u)));
        let k = DIM - 1u;
        n[k] = r3 * cos_2pi(draw01(P.seed_hash, mix32(key ^ 0x68e31da4u), step, 7u));
    }
    return n;
}

// Whether nothing hides threat b from defender a (line of sight).
fn seen(a: vecN, b: vecN) -> bool {
    return P.line_of_sight == 0u || !occluded(a, b);
}

// Whether the pair within range at distance d detects this step (Detect = 4).
fn detected(key: u32, step: u32, d: f32, rho: f32) -> bool {
    return P.detection == 0u
        || draw01(P.seed_hash, key, step, 4u) < detect_probability(d, rho, P.falloff_start, P.p_edge);
}

// The defender's flag under uncertain sensing.
fn sense_defender(i: u32, p: vecN) -> u32 {
    let rho = P.rho_threat[agent_class[i]];
    if (rho > 0.0 && may_have(p, rho, 1u)) {
        var it = neighbours(p, rho, 1u);
        while (next_neighbour(&it)) {
            let e = entries[it.cur];
            let d = length(e.pos - p);
            if (d < rho && seen(p, e.pos) && detected(ordered_key(orig_id[i], orig_id[e.id]), S.step, d, rho)) {
                return 1u;
            }
        }
    }
    return 0u;
}

// The threat's flag and estimate under uncertain sensing.
fn sense_threat(i: u32, p: vecN) {
    let estimate = P.sensing_estimate != 0u;
    var found = false;
    var acc = vecN(0.0);
    var wsum = 0.0;
    var best = 3.4028235e38;
    var own = vecN(0.0);
    if (may_have(p, P.rho_threat_max, 0u)) {
        var it = neighbours(p, P.rho_threat_max, 0u);
        while (next_neighbour(&it)) {
            let e = entries[it.cur];
            let rho = P.rho_threat[agent_class[e.id]];
            let d = length(p - e.pos);
            let key = ordered_key(orig_id[e.id], orig_id[i]);
            if (!(d < rho) || !seen(e.pos, p) || !detected(key, S.step, d, rho)
                || report_lost(orig_id[e.id], orig_id[i])) {
                continue;
            }
            found = true;
            if (!estimate) {
                break;
            }
            let s = P.noise_near + (1.0 - P.noise_near) * (d / rho);
            let o = gauss_n(key, S.step) * (P.noise_sigma * s);
            if (P.fusion == 0u) {
                let w = 1.0 / (s * s);
                acc = acc + o * w;
                wsum = wsum + w;
            } else if (d < best) {
                best = d;
                own = o;
            }
        }
    }
    sensed[i] = u32(found);
    var est = p;
    if (found && estimate) {
        if (P.fusion == 0u) {
            est = p + acc / wsum;
        } else {
            est = p + own;
        }
    }
    perceived_pos[i] = est;
}

@compute @workgroup_size(WG)
fn detect(@builtin(workgroup_id) wid: vec3<u32>, @builtin(num_workgroups) nwg: vec3<u32>,
          @builtin(local_invocation_index) lid: u32) {
    let i = linear_index(wid, nwg, lid, WG);
    if (!enter_agent(i)) {
        return;
    }
    let p = pos[i];
    if (P.detection != 0u || P.sensing_estimate != 0u) {
        if (i < P.n_defense) {
            sensed[i] = sense_defender(i, p) | alert[i];
            perceived_pos[i] = vecN(0.0);
        } else {
            sense_threat(i, p);
        }
        return;
    }
    var found = 0u;
    if (i < P.n_defense) {
        let rho = P.rho_threat[agent_class[i]];
        if (rho > 0.0 && may_have(p, rho, 1u)) {
            var it = neighbours(p, rho, 1u);
            while (next_neighbour(&it)) {
                let e = entries[it.cur];
                if (length(e.pos - p) < rho && seen(p, e.pos)) {
                    found = 1u;
                    break;
                }
            }
        }
        sensed[i] = found | alert[i];
    } else {
        if (may_have(p, P.rho_threat_max, 0u)) {
            var it = neighbours(p, P.rho_threat_max, 0u);
            while (next_neighbour(&it)) {
                let e = entries[it.cur];
                if (length(p - e.pos) < P.rho_threat[agent_class[e.id]] && seen(e.pos, p)
                    && !report_lost(orig_id[e.id], orig_id[i])) {
                    found = 1u;
                    break;
                }
            }
        }
        sensed[i] = found;
    }
}
