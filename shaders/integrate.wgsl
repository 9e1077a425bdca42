// integrate.wgsl: semi-implicit Euler with a speed limit, twin of
// src/cpu/integrate.rs.

@group(0) @binding(4) var<storage, read_write> pos: array<vec2<f32>>;
@group(0) @binding(5) var<storage, read_write> vel: array<vec2<f32>>;
@group(0) @binding(6) var<storage, read> agent_class: array<u32>;
@group(0) @binding(7) var<storage, read> force: array<vec2<f32>>;

@compute @workgroup_size(WG)
fn integrate(@builtin(workgroup_id) wid: vec3<u32>, @builtin(num_workgroups) nwg: vec3<u32>,
             @builtin(local_invocation_index) lid: u32) {
    let i = linear_index(wid, nwg, lid, WG);
    if (!enter_agent(i)) {
        return;
    }
    var mass = P.threat_mass;
    var v_max = P.v_max_threat;
    if (i < P.n_defense) {
        mass = P.mass[agent_class[i]];
        v_max = P.v_max_defense;
    }
    var v = vel[i] + force[i] / mass * P.dt;
    if (v_max > 0.0) {
        let s = length(v);
        if (s > v_max) {
            v = v * (v_max / s);
        }
    }
    vel[i] = v;
    pos[i] = pos[i] + v * P.dt;
}
