// detect.wgsl: threat detection, twin of src/cpu/detect.rs. sensed[i] is the
// alert bit including this step's detection for a defense agent, and 1 for a
// threat perceived by at least one defense agent. The search stops at the
// first agent found.

var<storage, read> pos: array<vecN>;
var<storage, read> agent_class: array<u32>;
var<storage, read> alert: array<u32>;
var<storage, read> orig_id: array<u32>;
var<storage, read_write> sensed: array<u32>;

@compute @workgroup_size(WG)
fn detect(@builtin(workgroup_id) wid: vec3<u32>, @builtin(num_workgroups) nwg: vec3<u32>,
          @builtin(local_invocation_index) lid: u32) {
    let i = linear_index(wid, nwg, lid, WG);
    if (!enter_agent(i)) {
        return;
    }
    let p = pos[i];
    var found = 0u;
    if (i < P.n_defense) {
        let rho = P.rho_threat[agent_class[i]];
        if (rho > 0.0 && may_have(p, rho, 1u)) {
            var it = neighbours(p, rho, 1u);
            while (next_neighbour(&it)) {
                let e = entries[it.cur];
                if (length(e.pos - p) < rho) {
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
                if (length(p - e.pos) < P.rho_threat[agent_class[e.id]] && !report_lost(orig_id[e.id], orig_id[i])) {
                    found = 1u;
                    break;
                }
            }
        }
        sensed[i] = found;
    }
}
