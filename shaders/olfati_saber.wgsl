// olfati_saber.wgsl: the Olfati-Saber (2006) alpha/gamma-agent law, twin of
// src/cpu/olfati_saber.rs. Writes force[i] for threats, and for defense agents
// under the traditional model. A threat flocks with its own group, toward
// its group's leader, under its group's law.

var<storage, read> pos: array<vecN>;
var<storage, read> vel: array<vecN>;
var<storage, read> agent_class: array<u32>;
var<storage, read_write> force: array<vecN>;

@compute @workgroup_size(WG)
fn olfati_saber(@builtin(workgroup_id) wid: vec3<u32>, @builtin(num_workgroups) nwg: vec3<u32>,
                @builtin(local_invocation_index) lid: u32) {
    let i = linear_index(wid, nwg, lid, WG);
    if (!enter_agent(i)) {
        return;
    }
    let defense = i < P.n_defense;
    if (defense && P.adaptive != 0u) {
        return;
    }
    let p = pos[i];
    let v = vel[i];
    var law: Law;
    var r: f32; var r_alpha: f32; var d_alpha: f32; var d: f32;
    var q_r: vecN; var p_r: vecN;
    let ci = agent_class[i];
    if (defense) {
        law = P.defense_law;
        r = P.os_def_r[ci]; r_alpha = P.os_def_r_alpha[ci]; d_alpha = P.os_def_d_alpha[ci]; d = P.os_def_d[ci];
        q_r = S.q_d; p_r = S.p_d;
    } else {
        let g = ci - THREAT_CLASS;
        let tg = P.threat[g];
        law = tg.law;
        r = tg.r; r_alpha = tg.r_alpha; d_alpha = tg.d_alpha; d = tg.d;
        // The group's leader (Step's lane g).
        q_r = leader_q(g); p_r = leader_p(g);
    }
    var f = vecN(0.0);
    var it = neighbours(p, r, group_of(i));
    while (next_neighbour(&it)) {
        let e = entries[it.cur];
        let j = e.id;
        // Defense with defense; a threat with its own group only.
        if ((j < P.n_defense) != defense || j == i || (!defense && agent_class[j] != ci)) { continue; }
        let ev = e.pos - p;
        // Cheap reject before the square root (see the CPU twin).
        if (dot(ev, ev) > r * r * RANGE_SLACK) { continue; }
        let z = length(ev);
        if (z >= r) { continue; }
        let pa = os_pair(z, law, r, r_alpha, d_alpha, d);
        f = f + pa.x / sqrt(1.0 + law.eps * z * z) * ev;
        f = f + pa.y * (vel[j] - v);
    }
    force[i] = f + os_navigation(p, v, q_r, p_r, law);
}
