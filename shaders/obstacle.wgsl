// obstacle.wgsl: the obstacles (issue 22) as the passes read them, twin of
// src/obstacle.rs and src/obstacle/index.rs. Composed into a pass whose
// source has the line `// compose: obstacle` (src/gpu/shader.rs, MODULES),
// after common.wgsl and grid.wgsl. `Obstacle` is declared in the header
// (crate::obstacle::GpuObstacle): kind 0 ball (a: centre, a.w: radius),
// 1 segment (a, b: its ends), 2 polygon (first, count: its vertices in
// obstacle_verts, counter-clockwise; a, b: its bounding box), 3 box (a: min,
// b: max). Every member's obstacles lie back to back; the member's are
// P.obstacle_first .. + P.obstacle_count, its index P.obstacle_origin /
// P.obstacle_grid. The same text in 2-D and 3-D (vec_of, uvec_of: the
// header's).

var<storage, read> obstacles: array<Obstacle>;
var<storage, read> obstacle_verts: array<vec4<f32>>;
var<storage, read> obstacle_cells: array<u32>;
var<storage, read> obstacle_ids: array<u32>;

const OBSTACLE_BALL: u32 = 0u;
const OBSTACLE_SEGMENT: u32 = 1u;
const OBSTACLE_POLYGON: u32 = 2u;
const OBSTACLE_BOX: u32 = 3u;

// The lowest corner of obstacle o's bounding box.
fn obstacle_lo(o: Obstacle) -> vecN {
    let a = vec_of(o.a);
    if (o.kind == OBSTACLE_BALL) {
        return a - vecN(o.a.w);
    }
    if (o.kind == OBSTACLE_SEGMENT) {
        return min(a, vec_of(o.b));
    }
    return a;
}

// The highest corner of obstacle o's bounding box.
fn obstacle_hi(o: Obstacle) -> vecN {
    let a = vec_of(o.a);
    if (o.kind == OBSTACLE_BALL) {
        return a + vecN(o.a.w);
    }
    return max(a, vec_of(o.b));
}

// The closest point to p of segment a-b (a when degenerate).
fn closest_on_segment(a: vecN, b: vecN, p: vecN) -> vecN {
    let e = b - a;
    let l2 = dot(e, e);
    if (l2 <= 0.0) {
        return a;
    }
    let t = clamp(dot(p - a, e) / l2, 0.0, 1.0);
    return a + e * t;
}

// (b - a) x (p - a) in the plane of the first two components: positive when
// p lies left of the directed line a to b.
fn cross2(a: vecN, b: vecN, p: vecN) -> f32 {
    let ex = b.x - a.x;
    let ey = b.y - a.y;
    let fx = p.x - a.x;
    let fy = p.y - a.y;
    return ex * fy - ey * fx;
}

// Vertex i of obstacle o (a polygon).
fn obstacle_vertex(o: Obstacle, i: u32) -> vecN {
    return vec_of(obstacle_verts[o.first + i]);
}

// The closest point to p of obstacle o's surface (its boundary; for a
// segment the segment itself). A ball's centre maps to its point along +x.
fn closest_point(o: Obstacle, p: vecN) -> vecN {
    let a = vec_of(o.a);
    let b = vec_of(o.b);
    if (o.kind == OBSTACLE_BALL) {
        let e = p - a;
        let l = length(e);
        if (l > 0.0) {
            return a + e * (o.a.w / l);
        }
        var x = vecN(0.0);
        x.x = o.a.w;
        return a + x;
    }
    if (o.kind == OBSTACLE_SEGMENT) {
        return closest_on_segment(a, b, p);
    }
    if (o.kind == OBSTACLE_POLYGON) {
        var best = obstacle_vertex(o, 0u);
        var best_d = 3.4028235e38;
        var found = false;
        for (var i = 0u; i < o.count; i = i + 1u) {
            let u = obstacle_vertex(o, i);
            let w = obstacle_vertex(o, (i + 1u) % o.count);
            let q = closest_on_segment(u, w, p);
            let d = dot(q - p, q - p);
            if (!found || d < best_d) {
                found = true;
                best_d = d;
                best = q;
            }
        }
        return best;
    }
    // A box: outside, the point clamped into it; inside, moved to its nearest
    // face (the lowest axis on a tie, the min face first).
    let c = min(max(p, a), b);
    if (any(c != p)) {
        return c;
    }
    var axis = 0u;
    var to_max = false;
    var best = 3.4028235e38;
    var found = false;
    for (var i = 0u; i < DIM; i = i + 1u) {
        let lo = p[i] - a[i];
        let hi = b[i] - p[i];
        if (!found || lo < best) {
            found = true;
            axis = i;
            to_max = false;
            best = lo;
        }
        if (hi < best) {
            axis = i;
            to_max = true;
            best = hi;
        }
    }
    var x = p;
    x[axis] = select(a[axis], b[axis], to_max);
    return x;
}

// Whether p lies strictly inside obstacle o (a segment has no inside).
fn inside(o: Obstacle, p: vecN) -> bool {
    let a = vec_of(o.a);
    let b = vec_of(o.b);
    if (o.kind == OBSTACLE_BALL) {
        let e = p - a;
        return dot(e, e) < o.a.w * o.a.w;
    }
    if (o.kind == OBSTACLE_SEGMENT) {
        return false;
    }
    if (o.kind == OBSTACLE_POLYGON) {
        for (var i = 0u; i < o.count; i = i + 1u) {
            if (!(cross2(obstacle_vertex(o, i), obstacle_vertex(o, (i + 1u) % o.count), p) > 0.0)) {
                return false;
            }
        }
        return true;
    }
    return all(p > a) && all(p < b);
}

// The index's cell (per axis, clamped to the grid) of coordinate vector x.
fn obstacle_cell(x: vecN) -> ivecN {
    let g = vec_of(vec4<f32>(vec4<u32>(P.obstacle_grid.xyz, 1u)));
    let c = clamp(floor((x - vec_of(P.obstacle_origin)) * P.obstacle_origin.w), vecN(0.0), g - vecN(1.0));
    return ivecN(c);
}

// Iteration over the obstacles of the member whose bounding box's cells meet
// the box of half-edge r about p, each once, in the index's order (cells by
// next_cell, then obstacle number; an obstacle in several cells of the box
// only in the first):
//     var it = obstacles_near(p, r);
//     while (next_obstacle(&it)) { let o = obstacles[it.k]; ... }
struct ObstacleIter {
    lo: ivecN, hi: ivecN,
    cell: ivecN,
    j: u32, end: u32, k: u32, live: bool,
}

fn obstacles_near(p: vecN, r: f32) -> ObstacleIter {
    let g = vec_of(vec4<f32>(vec4<u32>(P.obstacle_grid.xyz, 1u)));
    let a = (p - vecN(r) - vec_of(P.obstacle_origin)) * P.obstacle_origin.w;
    let b = (p + vecN(r) - vec_of(P.obstacle_origin)) * P.obstacle_origin.w;
    // Past either end, or not a number: nothing is near.
    let live = P.obstacle_count > 0u && all(b >= vecN(0.0)) && all(a < g);
    let lo = ivecN(clamp(floor(a), vecN(0.0), g - vecN(1.0)));
    let hi = ivecN(clamp(floor(b), vecN(0.0), g - vecN(1.0)));
    var before = lo;
    before.x = before.x - 1;
    return ObstacleIter(lo, hi, before, 0u, 0u, 0u, live);
}

// Moves to the next obstacle (its absolute number in it.k); false when done.
fn next_obstacle(it: ptr<function, ObstacleIter>) -> bool {
    if (!(*it).live) {
        return false;
    }
    loop {
        while ((*it).j < (*it).end) {
            let k = obstacle_ids[(*it).j];
            (*it).j = (*it).j + 1u;
            let first = max(obstacle_cell(obstacle_lo(obstacles[k])), (*it).lo);
            if (all(first == (*it).cell)) {
                (*it).k = k;
                return true;
            }
        }
        var c = (*it).cell;
        if (!next_cell(&c, (*it).lo, (*it).hi)) {
            (*it).live = false;
            return false;
        }
        (*it).cell = c;
        let g = P.obstacle_grid;
        let u = vec4<u32>(vec4<i32>(c.x, c.y, select(0, c[DIM - 1u], DIM == 3u), 0));
        let e = P.obstacle_grid.w + u.x + g.x * (u.y + g.y * u.z);
        (*it).j = obstacle_cells[e];
        (*it).end = obstacle_cells[e + 1u];
    }
    return false;
}
