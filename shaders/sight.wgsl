// sight.wgsl: line of sight, twin of src/sight.rs (composed after obstacle.wgsl
// into the passes that test it, `// compose: obstacle sight`: detect, propagate). occluded(a, b): does the
// segment a-b meet an obstacle of the member? Decided exactly on a lattice
// (src/sight.rs's docs): the points of the query relative to a, scaled by the
// power of two that holds them below 2^13 and floored, then integer arithmetic
// with bounded values (i32; the 64-bit products as (lo, hi) pairs of u32), so
// the answer is the CPU's whatever the compiler fuses. The only float operations
// are a subtraction, a multiply by a power of two and a floor.

const SIGHT_ERODE: i32 = 2;

// The power of two s with m s < 2^13 (lattice_scale in src/sight.rs).
fn sight_scale(m: f32) -> f32 {
    let e = max((bitcast<u32>(m) >> 23u) & 0xffu, 12u);
    return bitcast<f32>((127u + 126u + 13u - e) << 23u);
}

fn sight_span(x: vecN, a: vecN, m: f32) -> f32 {
    let d = abs(x - a);
    var out = m;
    for (var k = 0u; k < DIM; k++) {
        out = max(out, d[k]);
    }
    return out;
}

fn sight_sign(x: i32) -> i32 {
    return select(select(0, -1, x < 0), 1, x > 0);
}

fn sight_dot(u: ivecN, v: ivecN) -> i32 {
    var out = 0;
    for (var k = 0u; k < DIM; k++) {
        out += u[k] * v[k];
    }
    return out;
}

fn sight_lattice(x: vecN, a: vecN, s: f32) -> ivecN {
    return ivecN(floor((x - a) * s));
}

// x * y as a 64-bit (lo, hi) pair.
fn sight_mul(x: u32, y: u32) -> vec2<u32> {
    let x0 = x & 0xffffu;
    let x1 = x >> 16u;
    let y0 = y & 0xffffu;
    let y1 = y >> 16u;
    let p00 = x0 * y0;
    let p01 = x0 * y1;
    let p10 = x1 * y0;
    let mid = (p00 >> 16u) + (p01 & 0xffffu) + (p10 & 0xffffu);
    let lo = (p00 & 0xffffu) | (mid << 16u);
    let hi = x1 * y1 + (p01 >> 16u) + (p10 >> 16u) + (mid >> 16u);
    return vec2(lo, hi);
}

fn sight_add(a: vec2<u32>, b: vec2<u32>) -> vec2<u32> {
    let lo = a.x + b.x;
    return vec2(lo, a.y + b.y + select(0u, 1u, lo < a.x));
}

fn sight_lt(a: vec2<u32>, b: vec2<u32>) -> bool {
    return a.y < b.y || (a.y == b.y && a.x < b.x);
}

// a * b < c * d, exactly (|a b|, |c d| < 2^63).
fn sight_prod_lt(a: i32, b: i32, c: i32, d: i32) -> bool {
    let sp = sight_sign(a) * sight_sign(b);
    let sq = sight_sign(c) * sight_sign(d);
    if (sp != sq) {
        return sp < sq;
    }
    let mp = sight_mul(u32(abs(a)), u32(abs(b)));
    let mq = sight_mul(u32(abs(c)), u32(abs(d)));
    if (sp > 0) {
        return sight_lt(mp, mq);
    }
    return sight_lt(mq, mp);
}

// The open parameter interval lower < t < upper of the segment t d, as
// fractions (num, den), den > 0 (Clip in src/sight.rs).
struct SightClip {
    lower: vec2<i32>,
    upper: vec2<i32>,
    empty: bool,
}

fn sight_cut(c: ptr<function, SightClip>, den: i32, num: i32) {
    if (den > 0) {
        if (sight_prod_lt(num, (*c).upper.y, (*c).upper.x, den)) {
            (*c).upper = vec2(num, den);
        }
    } else if (den < 0) {
        if (sight_prod_lt((*c).lower.x, -den, -num, (*c).lower.y)) {
            (*c).lower = vec2(-num, -den);
        }
    } else if (num <= 0) {
        (*c).empty = true;
    }
}

fn sight_open(c: SightClip) -> bool {
    return !c.empty && sight_prod_lt(c.lower.x, c.upper.y, c.upper.x, c.lower.y);
}

fn sight_orient(p: ivecN, q: ivecN, r: ivecN) -> i32 {
    let u = q - p;
    let v = r - p;
    return u.x * v.y - u.y * v.x;
}

fn sight_ball(d: ivecN, c: ivecN, r: i32) -> bool {
    if (r <= 0) {
        return false;
    }
    let r2 = r * r;
    let e = d - c;
    if (sight_dot(c, c) < r2 || sight_dot(e, e) < r2) {
        return true;
    }
    let cd = sight_dot(c, d);
    let dd = sight_dot(d, d);
    if (cd <= 0 || cd >= dd) {
        return false;
    }
    let lhs = sight_mul(u32(sight_dot(c, c)), u32(dd));
    let rhs = sight_add(sight_mul(u32(cd), u32(cd)), sight_mul(u32(r2), u32(dd)));
    return sight_lt(lhs, rhs);
}

fn sight_wall(d: ivecN, w0: ivecN, w1: ivecN) -> bool {
    let z = ivecN(0);
    let o1 = sight_sign(sight_orient(w0, w1, z));
    let o2 = sight_sign(sight_orient(w0, w1, d));
    let o3 = sight_sign(sight_orient(z, d, w0));
    let o4 = sight_sign(sight_orient(z, d, w1));
    return o1 * o2 < 0 && o3 * o4 < 0;
}

fn sight_box(d: ivecN, lo: ivecN, hi: ivecN) -> bool {
    var c = SightClip(vec2(0, 1), vec2(1, 1), false);
    for (var k = 0u; k < DIM; k++) {
        sight_cut(&c, d[k], hi[k] - SIGHT_ERODE);
        sight_cut(&c, -d[k], -(lo[k] + SIGHT_ERODE));
    }
    return sight_open(c);
}

fn sight_polygon(d: ivecN, a: vecN, s: f32, first: u32, n: u32) -> bool {
    if (n < 3u) {
        return false;
    }
    let v0 = sight_lattice(vec_of(obstacle_verts[first]), a, s);
    var area = 0;
    for (var k = 1u; k + 1u < n; k++) {
        let vk = sight_lattice(vec_of(obstacle_verts[first + k]), a, s);
        let vl = sight_lattice(vec_of(obstacle_verts[first + k + 1u]), a, s);
        area += sight_orient(v0, vk, vl);
    }
    let o = sight_sign(area);
    if (o == 0) {
        return false;
    }
    var c = SightClip(vec2(0, 1), vec2(1, 1), false);
    for (var k = 0u; k < n; k++) {
        let p = sight_lattice(vec_of(obstacle_verts[first + k]), a, s);
        let q = sight_lattice(vec_of(obstacle_verts[first + (k + 1u) % n]), a, s);
        let e = q - p;
        let nx = e.y * o;
        let ny = -e.x * o;
        let h = nx * p.x + ny * p.y - SIGHT_ERODE * (abs(e.x) + abs(e.y));
        sight_cut(&c, nx * d.x + ny * d.y, h);
    }
    return sight_open(c);
}

// Whether the segment a-b is blocked by obstacle o (occluded_by in src/sight.rs).
fn occluded_by(o: Obstacle, a: vecN, b: vecN) -> bool {
    let oa = vec_of(o.a);
    let ob = vec_of(o.b);
    var m = sight_span(b, a, 0.0);
    switch o.kind {
        case 0u: {
            m = max(sight_span(oa, a, m), o.a.w);
        }
        case 1u, 3u: {
            m = sight_span(ob, a, sight_span(oa, a, m));
        }
        case 2u: {
            for (var k = 0u; k < o.count; k++) {
                m = sight_span(vec_of(obstacle_verts[o.first + k]), a, m);
            }
        }
        default: {
            return false;
        }
    }
    let s = sight_scale(m);
    let d = sight_lattice(b, a, s);
    switch o.kind {
        case 0u: {
            return sight_ball(d, sight_lattice(oa, a, s), i32(floor(o.a.w * s)) - SIGHT_ERODE);
        }
        case 1u: {
            return sight_wall(d, sight_lattice(oa, a, s), sight_lattice(ob, a, s));
        }
        case 3u: {
            return sight_box(d, sight_lattice(oa, a, s), sight_lattice(ob, a, s));
        }
        default: {
            return sight_polygon(d, a, s, o.first, o.count);
        }
    }
}

// Whether a comes first of a segment's two ends (first_end in src/sight.rs).
fn sight_first(a: vecN, b: vecN) -> bool {
    for (var k = 0u; k < DIM; k++) {
        if (a[k] != b[k]) {
            return a[k] < b[k];
        }
    }
    return true;
}

// Whether an obstacle of the member blocks the segment a-b (either order): those the index
// finds near a within 1.25 times the segment's largest component (occluded in
// src/sight.rs).
fn occluded(a0: vecN, b0: vecN) -> bool {
    let first = sight_first(a0, b0);
    let a = select(b0, a0, first);
    let b = select(a0, b0, first);
    let r = sight_span(b, a, 0.0) * 1.25;
    var it = obstacles_near(a, r);
    while (next_obstacle(&it)) {
        if (occluded_by(obstacles[it.k], a, b)) {
            return true;
        }
    }
    return false;
}
