// render.wgsl: a frame (or one view of a 3-D frame) drawn from the agents'
// storage buffers, twin of src/render/cpu.rs (planar) and src/render/cpu3.rs
// (a 3-D view): same order and geometry. Draws, in order: the circles under
// the agents (target rings; in 3-D the shells' outlines and the waypoints,
// vs_circle), links (planar frames, vs_link) or path segments (3-D views,
// vs_segment), agents with their barrier outline (vs_agent; threats in their
// group's shade, outlines in their cluster's; in 3-D instance k draws agent
// order[k], back to front, shaded and sized by depth), leaders (vs_circle).
// Positions are vecN: a view sees the plane of two of their components
// (V.axis_u, V.axis_v; x and y in a planar frame, which is then the same
// arithmetic as before) and, with V.cue, the depth along a third. With
// P.line_of_sight a link cut by an obstacle is not drawn (the links that are
// up; the obstacle buffers are bound only where vs_link is drawn).
// compose: obstacle sight

var<storage, read> pos: array<vecN>;
var<storage, read> vel: array<vecN>;
var<storage, read> agent_class: array<u32>;
var<storage, read> alert: array<u32>;
var<storage, read> barrier_bits: array<u32>;
var<storage, read> circles: array<Circle>;
var<storage, read> segments: array<Segment>;
var<storage, read> order: array<u32>;
var<uniform> V: View;

struct Out {
    @builtin(position) clip: vec4<f32>,
    @location(0) color: vec4<f32>,
    @location(1) @interpolate(flat) circle: u32,
}

// The point's coordinates in the view's plane.
fn plane(p: vecN) -> vec2<f32> {
    return vec2<f32>(p[V.axis_u], p[V.axis_v]);
}

fn to_px(p: vecN) -> vec2<f32> {
    let d = (plane(p) - V.center) * V.scale;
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

// The depth cue of a point: (shade, size), linear in its nearness between
// the far (V.shade_far, V.size_far) and the near face (1, 1) of the view's
// box (render::view3::depth_cue); (1, 1) without the cue.
fn depth_cue(p: vecN) -> vec2<f32> {
    if (V.cue == 0u) {
        return vec2<f32>(1.0, 1.0);
    }
    let span = V.depth_near - V.depth_far;
    var t = 1.0;
    if (span > 0.0) {
        t = clamp((V.depth_sign * p[V.axis_d] - V.depth_far) / span, 0.0, 1.0);
    }
    return vec2<f32>(V.shade_far + (1.0 - V.shade_far) * t, V.size_far + (1.0 - V.size_far) * t);
}

@vertex
fn vs_agent(@builtin(vertex_index) vi: u32, @builtin(instance_index) inst: u32) -> Out {
    var o: Out;
    o.circle = 0u;
    var i = inst;
    if (V.sorted != 0u) {
        i = order[inst];
    }
    let defense = i < V.n_defense;
    let cue = depth_cue(pos[i]);
    var s = V.size_px;
    if (!defense) {
        s = s * V.threat_size;
    }
    s = s * cue.y;
    let c = to_px(pos[i]);
    let w = plane(vel[i]);
    if (vi < 3u) {
        // The barrier outline, behind the agent.
        if (!defense || barrier_bits[i] == 0u) {
            o.clip = HIDDEN;
            o.color = vec4<f32>(0.0);
            return o;
        }
        o.clip = px_to_clip(triangle_corner(c, w, s * V.outline_scale, vi));
        // Clusters past the last shade take it (render::barrier_outline clamps alike).
        o.color = V.barrier[min(barrier_bits[i] - 1u, MAX_CLUSTERS - 1u)];
        return o;
    }
    o.clip = px_to_clip(triangle_corner(c, w, s, vi - 3u));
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
    o.color = vec4<f32>(o.color.rgb * cue.x, o.color.a);
    return o;
}

@vertex
fn vs_segment(@builtin(vertex_index) vi: u32, @builtin(instance_index) k: u32) -> Out {
    var o: Out;
    o.circle = 0u;
    let seg = segments[k];
    o.color = seg.color;
    if (vi == 0u) {
        o.clip = px_to_clip(seg.a);
    } else {
        o.clip = px_to_clip(seg.b);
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
            if (length(e.pos - p) < max(ri, P.r[agent_class[j]]) && (P.line_of_sight == 0u || !occluded(p, e.pos))) {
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
