// skin.wgsl: skin-effect radial force plus adaptive damping, twin of
// src/cpu/skin.rs. Adds to force[i] for defense agents.

var<storage, read> pos: array<vecN>;
var<storage, read> vel: array<vecN>;
var<storage, read> agent_class: array<u32>;
var<storage, read_write> force: array<vecN>;

fn skin_force(r_diff: f32, r_hat: vecN) -> vecN {
    let half = 0.5 * P.w_skin;
    var s: f32;
    if (r_diff > half) {
        s = -P.f_scale * abs(r_diff);
    } else if (r_diff < -half) {
        s = P.f_scale * abs(r_diff);
    } else {
        s = -P.f_scale * r_diff * P.a_fine;
    }
    return s * r_hat;
}

@compute @workgroup_size(WG)
fn skin(@builtin(workgroup_id) wid: vec3<u32>, @builtin(num_workgroups) nwg: vec3<u32>,
        @builtin(local_invocation_index) lid: u32) {
    let i = linear_index(wid, nwg, lid, WG);
    if (!enter_agent(i) || i >= P.n_defense || P.skin_enabled == 0u) {
        return;
    }
    let k = agent_class[i];
    let p = pos[i];
    let r_hat = radial_unit(p, S.q_d);
    let r_diff = length(p - S.q_d) - P.r_target[k];
    let xi = P.xi_base + P.k_damp * min(abs(r_diff) / P.w_skin, 1.0);
    force[i] = force[i] + (skin_force(r_diff, r_hat) - xi * P.f_scale * vel[i]);
}
