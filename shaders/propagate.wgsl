// propagate.wgsl: one hop of alert propagation, twin of src/cpu/propagate.rs.
// Linked when closer than the larger of the two communication radii r_k; the
// first alerted partner is enough.

@group(0) @binding(4) var<storage, read> pos: array<vec2<f32>>;
@group(0) @binding(5) var<storage, read> agent_class: array<u32>;
@group(0) @binding(6) var<storage, read> sensed: array<u32>;
@group(0) @binding(7) var<storage, read_write> alert: array<u32>;

@compute @workgroup_size(WG)
fn propagate(@builtin(workgroup_id) wid: vec3<u32>, @builtin(num_workgroups) nwg: vec3<u32>,
             @builtin(local_invocation_index) lid: u32) {
    let i = linear_index(wid, nwg, lid, WG);
    if (!enter_agent(i) || i >= P.n_defense) {
        return;
    }
    if (sensed[i] != 0u) {
        alert[i] = 1u;
        return;
    }
    let p = pos[i];
    let rc_i = P.r[agent_class[i]];
    var heard = 0u;
    var it = neighbours(p, P.r_max, 0u);
    while (next_neighbour(&it)) {
        let e = entries[it.cur];
        let j = e.id;
        if (j < P.n_defense && j != i && sensed[j] != 0u) {
            let link = max(rc_i, P.r[agent_class[j]]);
            if (length(e.pos - p) < link) {
                heard = 1u;
                break;
            }
        }
    }
    alert[i] = heard;
}
