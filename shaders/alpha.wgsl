// alpha.wgsl: F_alpha + alpha_gamma F_gamma of the adaptive defense, twin of
// src/cpu/alpha.rs. Writes force[i] for defense agents.

var<storage, read> pos: array<vecN>;
var<storage, read> vel: array<vecN>;
var<storage, read> agent_class: array<u32>;
var<storage, read_write> force: array<vecN>;

@compute @workgroup_size(WG)
fn alpha(@builtin(workgroup_id) wid: vec3<u32>, @builtin(num_workgroups) nwg: vec3<u32>,
         @builtin(local_invocation_index) lid: u32) {
    let i = linear_index(wid, nwg, lid, WG);
    if (!enter_agent(i) || i >= P.n_defense) {
        return;
    }
    let k = agent_class[i];
    let p = pos[i];
    let v = vel[i];
    var f = vecN(0.0);
    var it = neighbours(p, P.pair_query[k], 0u);
    while (next_neighbour(&it)) {
        let e = entries[it.cur];
        let j = e.id;
        if (j >= P.n_defense || j == i) { continue; }
        let l = agent_class[j];
        let d = P.pair_d[k][l];
        let r = P.pair_r[k][l];
        let ev = e.pos - p;
        // Cheap reject before the square root (see the CPU twin).
        if (dot(ev, ev) > r * r * RANGE_SLACK) { continue; }
        let z = length(ev);
        if (z >= r) { continue; }
        f = f + P.c1a[k][l] * phi_skin(z, d, r) * soft_core(z, P.eps) * ev;
        var a_ij = 1.0;
        if (P.alignment == 1u) {
            a_ij = bump(z / r, P.bump_h);
        }
        f = f + P.c2a[k][l] * a_ij * (vel[j] - v);
    }
    let g = -P.c1g[k] * (p - S.q_d) - P.c2g[k] * (v - S.p_d);
    force[i] = f + P.alpha_gamma * g;
}
