// barrier.wgsl: barrier forces, twin of src/cpu/barrier.rs.
//   barrier           per defense agent: tangential force toward its front's axis, push on the nearest
//                     threat, and its equal and opposite reaction
//   barrier_reaction  per threat: the sum of the pushes aimed at it (a gather)

var<storage, read> pos: array<vecN>;
var<storage, read> agent_class: array<u32>;
var<storage, read> barrier_bits: array<u32>;
var<storage, read_write> force: array<vecN>;
var<storage, read_write> target_id: array<u32>;
var<storage, read_write> push: array<vecN>;

@compute @workgroup_size(WG)
fn barrier(@builtin(workgroup_id) wid: vec3<u32>, @builtin(num_workgroups) nwg: vec3<u32>,
           @builtin(local_invocation_index) lid: u32) {
    let i = linear_index(wid, nwg, lid, WG);
    if (!enter_agent(i) || i >= P.n_defense) {
        return;
    }
    var tgt = NO_TARGET;
    var pu = vecN(0.0);
    if (barrier_bits[i] != 0u) {
        let p = pos[i];
        // Its front (lane barrier - 1): its direction, sigma_repel, sigma_strength.
        let lane = barrier_bits[i] - 1u;
        let r_hat = radial_unit(p, S.q_d);
        // The tangential push (the header's, per dimension: Model::tangential_force).
        var f = tangential_force(r_hat, front_dir(lane), P.f_tan, front_sigma_strength(lane));
        var best_z = 3.4028235e38;
        var it = neighbours(p, P.repel_cutoff, 1u);
        while (next_neighbour(&it)) {
            let e = entries[it.cur];
            let j = e.id;
            if (j < P.n_defense) { continue; }
            let z = length(e.pos - p);
            if (z < P.repel_cutoff && (z < best_z || (z == best_z && j < tgt))) {
                best_z = z;
                tgt = j;
            }
        }
        if (tgt != NO_TARGET) {
            let ratio = P.mass[agent_class[i]] / P.threat[agent_class[tgt] - THREAT_CLASS].mass;
            let mag = min(P.f_base * exp_poly(-2.0 * best_z / P.rho_repel) * ratio * front_sigma_repel(lane), P.f_max);
            let ev = pos[tgt] - p;
            var u = vecN(0.0);
            if (best_z > 0.0) {
                u = ev / best_z;
            }
            pu = mag * u;
            f = f - pu;
        }
        force[i] = force[i] + f;
    }
    target_id[i] = tgt;
    push[i] = pu;
}

@compute @workgroup_size(WG)
fn barrier_reaction(@builtin(workgroup_id) wid: vec3<u32>, @builtin(num_workgroups) nwg: vec3<u32>,
                    @builtin(local_invocation_index) lid: u32) {
    let j = linear_index(wid, nwg, lid, WG);
    if (!enter_agent(j) || j < P.n_defense || S.reaction == 0u) {
        return;
    }
    var f = vecN(0.0);
    var it = neighbours(pos[j], P.repel_cutoff, 0u);
    while (next_neighbour(&it)) {
        let e = entries[it.cur];
        if (e.id < P.n_defense && target_id[e.id] == j) {
            f = f + push[e.id];
        }
    }
    force[j] = force[j] + f;
}
