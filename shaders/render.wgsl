// render.wgsl: the frame drawn straight from the simulation's storage buffers,
// twin of src/render/cpu.rs (same order and geometry). Draws, in order:
// target rings (vs_circle), links (vs_link), agents with their barrier
// outline (vs_agent; threats in their group's shade, outlines in their
// cluster's), leaders (vs_circle). Pictures are planar: positions and
// velocities stay vec2 here (the renderer composes in 2-D only).

var<storage, read> pos: array<vec2<f32>>;
var<storage, read> vel: array<vec2<f32>>;
var<storage, read> agent_class: array<u32>;
var<storage, read> alert: array<u32>;
var<storage, read> barrier_bits: array<u32>;
var<storage, read> circles: array<Circle>;
var<uniform> V: View;

struct Out {
    @builtin(position) clip: vec4<f32>,
    @location(0) color: vec4<f32>,
    @location(1) @interpolate(flat) circle: u32,
}

fn to_px(p: vec2<f32>) -> vec2<f32> {
    let d = (p - V.center) * V.scale;
    return vec2<f32>(V.viewport.x * 0.5 + d.x, V.viewport.y * 0.5 - d.y);
}

fn px_to_clip(px: vec2<f32>) -> vec4<f32> {
    let ndc = vec2<f32>(px.x / V.viewport.x * 2.0 - 1.0, 1.0 - px.y / V.viewport.y * 2.0);
    return vec4<f32>(ndc, 0.0, 1.0);
}

// Outside the view: a degenerate primitive that draws nothing.
const HIDDEN: vec4<f32> = vec4<f32>(-10.0, -10.0, 0.0, 1.0);

// Corner v (0..3) of the agent triangle at pixel c heading along world velocity w.
fn triangle_corner(c: vec2<f32>, w: vec2<f32>, s: f32, v: u32) -> vec2<f32> {
    var dir = vec2<f32>(1.0, 0.0);
    if (dot(w, w) > 0.0) {
        dir = normalize(vec2<f32>(w.x, -w.y));
    }
    let perp = vec2<f32>(-dir.y, dir.x);
    if (v == 0u) {
        return c + dir * s;
    } else if (v == 1u) {
        return c - dir * (0.6 * s) + perp * (0.55 * s);
    }
    return c - dir * (0.6 * s) - perp * (0.55 * s);
}

@vertex
fn vs_agent(@builtin(vertex_index) vi: u32, @builtin(instance_index) i: u32) -> Out {
    var o: Out;
    o.circle = 0u;
    let defense = i < P.n_defense;
    var s = V.size_px;
    if (!defense) {
        s = s * V.threat_size;
    }
    let c = to_px(pos[i]);
    if (vi < 3u) {
        // The barrier outline, behind the agent.
        if (!defense || barrier_bits[i] == 0u) {
            o.clip = HIDDEN;
            o.color = vec4<f32>(0.0);
            return o;
        }
        o.clip = px_to_clip(triangle_corner(c, vel[i], s * V.outline_scale, vi));
        // Clusters past the last shade take it (render::barrier_outline clamps alike).
        o.color = V.barrier[min(barrier_bits[i] - 1u, MAX_CLUSTERS - 1u)];
        return o;
    }
    o.clip = px_to_clip(triangle_corner(c, vel[i], s, vi - 3u));
    if (defense) {
        let k = agent_class[i];
        if (alert[i] != 0u) {
            o.color = V.alerted[k];
        } else {
            o.color = V.defense[k];
        }
    } else {
        // The group's shade; past the last group the last (render::threat_color clamps alike).
        o.color = V.threat[min(agent_class[i] - THREAT_CLASS, MAX_THREAT_GROUPS - 1u)];
    }
    return o;
}

@vertex
fn vs_link(@builtin(vertex_index) vi: u32, @builtin(instance_index) inst: u32) -> Out {
    var o: Out;
    o.circle = 0u;
    o.color = V.link;
    o.clip = HIDDEN;
    let i = inst / V.max_links;
    let slot = inst % V.max_links;
    if (i >= P.n_defense) {
        return o;
    }
    let p = pos[i];
    let ri = P.r[agent_class[i]];
    var count = 0u;
    var partner = NO_TARGET;
    var it = neighbours(p, P.r_max, 0u);
    while (next_neighbour(&it)) {
        let e = entries[it.cur];
        let j = e.id;
        if (j < P.n_defense && j > i && count < V.max_links) {
            if (length(e.pos - p) < max(ri, P.r[agent_class[j]])) {
                if (count == slot) {
                    partner = j;
                }
                count = count + 1u;
            }
        }
    }
    if (partner == NO_TARGET) {
        return o;
    }
    if (vi == 0u) {
        o.clip = px_to_clip(to_px(p));
    } else {
        o.clip = px_to_clip(to_px(pos[partner]));
    }
    return o;
}

@vertex
fn vs_circle(@builtin(vertex_index) vi: u32, @builtin(instance_index) ci: u32) -> Out {
    var o: Out;
    let c = circles[ci];
    let h = c.radius + c.thickness + 1.0;
    var corner = vec2<f32>(-1.0, -1.0);
    switch (vi) {
        case 1u: { corner = vec2<f32>(1.0, -1.0); }
        case 2u, 3u: { corner = vec2<f32>(1.0, 1.0); }
        case 4u: { corner = vec2<f32>(-1.0, 1.0); }
        default: {}
    }
    o.clip = px_to_clip(c.center + corner * h);
    o.color = c.color;
    o.circle = ci;
    return o;
}

@fragment
fn fs_flat(o: Out) -> @location(0) vec4<f32> {
    return o.color;
}

@fragment
fn fs_circle(o: Out) -> @location(0) vec4<f32> {
    let c = circles[o.circle];
    let d = length(o.clip.xy - c.center);
    if (abs(d - c.radius) > 0.5 * c.thickness) {
        discard;
    }
    return c.color;
}
