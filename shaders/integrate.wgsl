// integrate.wgsl: semi-implicit Euler with a speed limit, twin of
// src/cpu/integrate.rs. `integrate_external` also adds the caller's external
// force (by original id; bound only when one is set, src/gpu/external.rs).

var<storage, read_write> pos: array<vecN>;
var<storage, read_write> vel: array<vecN>;
var<storage, read> agent_class: array<u32>;
var<storage, read> force: array<vecN>;
var<storage, read> orig_id: array<u32>;
var<storage, read> external_force: array<vecN>;

// Integrates agent i under the total force f.
fn integrate_agent(i: u32, f: vecN) {
    var mass: f32;
    var v_max: f32;
    if (i < P.n_defense) {
        mass = P.mass[agent_class[i]];
        v_max = P.v_max_defense;
    } else {
        let tg = P.threat[agent_class[i] - THREAT_CLASS];
        mass = tg.mass;
        v_max = tg.v_max;
    }
    var v = vel[i] + f / mass * P.dt;
    if (v_max > 0.0) {
        let s = length(v);
        if (s > v_max) {
            v = v * (v_max / s);
        }
    }
    vel[i] = v;
    pos[i] = pos[i] + v * P.dt;
}

@compute @workgroup_size(WG)
fn integrate(@builtin(workgroup_id) wid: vec3<u32>, @builtin(num_workgroups) nwg: vec3<u32>,
             @builtin(local_invocation_index) lid: u32) {
    let i = linear_index(wid, nwg, lid, WG);
    if (!enter_agent(i)) {
        return;
    }
    integrate_agent(i, force[i]);
}

// The external force of agent i lies at its member's first agent plus its
// original id; a zero component adds nothing (with_external on the CPU).
@compute @workgroup_size(WG)
fn integrate_external(@builtin(workgroup_id) wid: vec3<u32>, @builtin(num_workgroups) nwg: vec3<u32>,
                      @builtin(local_invocation_index) lid: u32) {
    let i = linear_index(wid, nwg, lid, WG);
    if (!enter_agent(i)) {
        return;
    }
    let e = external_force[P.first + orig_id[i]];
    let f = force[i];
    integrate_agent(i, select(f + e, f, e == vecN(0.0)));
}
