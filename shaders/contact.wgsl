// contact.wgsl: contact repulsion between the groups, twin of
// src/cpu/contact.rs. Both ends use the vector p_threat - p_defense, so the
// pair's forces are exactly opposite.

var<storage, read> pos: array<vecN>;
var<storage, read> agent_class: array<u32>;
var<storage, read_write> force: array<vecN>;

fn contact_push(z: f32, k: u32) -> f32 {
    return P.k_contact * phi_repulsive(z, P.d[k]);
}

@compute @workgroup_size(WG)
fn contact(@builtin(workgroup_id) wid: vec3<u32>, @builtin(num_workgroups) nwg: vec3<u32>,
           @builtin(local_invocation_index) lid: u32) {
    let i = linear_index(wid, nwg, lid, WG);
    if (!enter_agent(i) || P.k_contact == 0.0) {
        return;
    }
    let p = pos[i];
    var f = vecN(0.0);
    // Most of the time the groups are apart: the coarse table says so at once.
    if (!may_have(p, P.d_max, select(0u, 1u, i < P.n_defense))) {
        return;
    }
    if (i < P.n_defense) {
        let k = agent_class[i];
        let dk = P.d[k];
        var it = neighbours(p, dk, 1u);
        while (next_neighbour(&it)) {
            let e = entries[it.cur];
            if (e.id >= P.n_defense) {
                let ev = e.pos - p;
                let z = length(ev);
                if (z < dk && z > 0.0) {
                    f = f - contact_push(z, k) / z * ev;
                }
            }
        }
    } else {
        var it = neighbours(p, P.d_max, 0u);
        while (next_neighbour(&it)) {
            let e = entries[it.cur];
            if (e.id < P.n_defense) {
                let k = agent_class[e.id];
                let ev = p - e.pos;
                let z = length(ev);
                if (z < P.d[k] && z > 0.0) {
                    f = f + contact_push(z, k) / z * ev;
                }
            }
        }
    }
    force[i] = force[i] + f;
}
