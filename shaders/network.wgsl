// network.wgsl: alert propagation over a constrained network (issue 22), twin
// of src/cpu/network.rs (the equations there and in docs/model.md, "A
// constrained network (issue 22)"). A member whose network is ideal
// (P.network_on == 0) returns at once: propagate served it. Entry points, in
// dispatch order, each over the defense agents, each writing its own slots:
//   network_cut    per defender j: its sensed_since (the step of a first
//                  sensing), then, for a sender, the m-th smallest relay key
//                  over its linked defenders (relay_cut, relay_cut_id),
//                  m = P.net_bandwidth
//   network        per defender i: its alert after the step's messages (reads
//                  the others' sensed_since, written by the dispatch before)
// The selections are sets (the m smallest distinct (key, id) pairs; an "any"
// over the senders), so the visit's order cannot change a result.
// With P.line_of_sight an obstacle between two defenders cuts their link
// (occluded(sender, receiver), sight.wgsl, as in propagate).
// compose: obstacle sight

var<storage, read> pos: array<vecN>;
var<storage, read> agent_class: array<u32>;
var<storage, read> orig_id: array<u32>;
var<storage, read> sensed: array<u32>;
var<storage, read_write> alert: array<u32>;
var<storage, read_write> sensed_since: array<u32>;
var<storage, read_write> relay_cut: array<u32>;
var<storage, read_write> relay_cut_id: array<u32>;

// Defender j's alert of step S.step - k arrives now: first sensed k = net_delay
// steps ago or earlier.
fn sent(since: u32) -> bool {
    return since != NEVER && S.step - min(since, S.step) >= P.net_delay;
}

// The relay key of the message from j to i (original ids): (draw, recipient id).
fn relay_key(oj: u32, oi: u32) -> vec2<u32> {
    return vec2<u32>(draw_u32(P.seed_hash, ordered_key(oj, oi), S.step, 10u), oi);
}

fn key_lt(a: vec2<u32>, b: vec2<u32>) -> bool {
    return a.x < b.x || (a.x == b.x && a.y < b.y);
}

// Whether the link between original ids a and b drops this step's message (LinkLoss = 8).
fn link_drops(a: u32, b: u32) -> bool {
    return P.net_loss > 0.0 && draw01(P.seed_hash, pair_key(a, b), S.step, 8u) < P.net_loss;
}

fn linked(i: u32, j: u32, pi: vecN, pj: vecN) -> bool {
    return length(pj - pi) < max(P.r[agent_class[i]], P.r[agent_class[j]])
        && (P.line_of_sight == 0u || !occluded(pj, pi));
}

@compute @workgroup_size(WG)
fn network_cut(@builtin(workgroup_id) wid: vec3<u32>, @builtin(num_workgroups) nwg: vec3<u32>,
               @builtin(local_invocation_index) lid: u32) {
    let j = linear_index(wid, nwg, lid, WG);
    if (!enter_agent(j) || j >= P.n_defense || P.network_on == 0.0) {
        return;
    }
    var since = sensed_since[j];
    if (sensed[j] != 0u && since == NEVER) {
        since = S.step;
        sensed_since[j] = since;
    }
    let m = P.net_bandwidth;
    var cut = vec2<u32>(0xffffffffu, 0xffffffffu);
    if (m > 0u && sent(since)) {
        var best: array<vec2<u32>, MAX_RELAY>;
        for (var k = 0u; k < MAX_RELAY; k++) {
            best[k] = vec2<u32>(0xffffffffu, 0xffffffffu);
        }
        var count = 0u;
        let pj = pos[j];
        let oj = orig_id[j];
        var it = neighbours(pj, P.r_max, 0u);
        while (next_neighbour(&it)) {
            let e = entries[it.cur];
            let i = e.id;
            if (i == j || !linked(i, j, e.pos, pj)) {
                continue;
            }
            let key = relay_key(oj, orig_id[i]);
            count += 1u;
            if (key_lt(key, best[m - 1u])) {
                var k = m - 1u;
                while (k > 0u && key_lt(key, best[k - 1u])) {
                    best[k] = best[k - 1u];
                    k -= 1u;
                }
                best[k] = key;
            }
        }
        if (count > m) {
            cut = best[m - 1u];
        }
    }
    relay_cut[j] = cut.x;
    relay_cut_id[j] = cut.y;
}

@compute @workgroup_size(WG)
fn network(@builtin(workgroup_id) wid: vec3<u32>, @builtin(num_workgroups) nwg: vec3<u32>,
           @builtin(local_invocation_index) lid: u32) {
    let i = linear_index(wid, nwg, lid, WG);
    if (!enter_agent(i) || i >= P.n_defense || P.network_on == 0.0) {
        return;
    }
    if (sensed[i] != 0u) {
        alert[i] = 1u;
        return;
    }
    let pi = pos[i];
    let oi = orig_id[i];
    var got = 0u;
    var it = neighbours(pi, P.r_max, 0u);
    while (next_neighbour(&it)) {
        let e = entries[it.cur];
        let j = e.id;
        if (j == i || !sent(sensed_since[j]) || !linked(i, j, pi, e.pos)) {
            continue;
        }
        let oj = orig_id[j];
        if (P.net_bandwidth > 0u && key_lt(vec2<u32>(relay_cut[j], relay_cut_id[j]), relay_key(oj, oi))) {
            continue;
        }
        if (!link_drops(oi, oj)) {
            got = 1u;
            break;
        }
    }
    alert[i] = got;
}
