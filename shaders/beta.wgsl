// beta.wgsl: the obstacles' passes (issue 22), twins of src/obstacle/beta.rs
// (src/cpu/obstacle.rs, src/cpu/obstacle_clamp.rs): `obstacle`, the
// beta-agents' force of Olfati-Saber (2006, algorithm 3) on both groups, and
// `obstacle_clamp`, after integration, which puts an agent that ended the
// step inside an obstacle (or crossed a wall) back outside it. A member
// without obstacles (P.obstacle_count == 0) adds nothing and moves nothing.
// compose: obstacle

var<storage, read_write> pos: array<vecN>;
var<storage, read_write> vel: array<vecN>;
var<storage, read_write> force: array<vecN>;

// The clamp's band and rounds (crate::obstacle::beta::{CLAMP_BAND, CLAMP_BAND_SLOPE, CLAMP_ROUNDS}).
const CLAMP_BAND: f32 = 1e-3;
const CLAMP_BAND_SLOPE: f32 = 1e-6;
const CLAMP_ROUNDS: u32 = 4u;

fn beta_force(q: vecN, v: vecN) -> vecN {
    var f = vecN(0.0);
    var it = obstacles_near(q, P.beta_r);
    while (next_obstacle(&it)) {
        let o = obstacles[it.k];
        if (inside(o, q)) {
            continue;
        }
        let z = closest_point(o, q) - q;
        let d = length(z);
        if (!(d < P.beta_r) || d == 0.0) {
            continue;
        }
        let zs = sigma_norm(d, P.beta_eps);
        let b = bump(zs / P.beta_d_sigma, P.beta_h);
        if (b == 0.0) {
            continue;
        }
        let n_hat = z / sqrt(1.0 + P.beta_eps * d * d);
        let phi = b * (sigma_1(zs - P.beta_d_sigma) - 1.0);
        let a = z / -d;
        var mu = 1.0;
        if (o.kind == OBSTACLE_BALL) {
            mu = o.a.w / length(q - vec_of(o.a));
        }
        let v_hat = (v - a * dot(a, v)) * mu;
        f = f + (n_hat * (P.beta_c1 * phi) + (v_hat - v) * (P.beta_c2 * b));
    }
    return f;
}

@compute @workgroup_size(WG)
fn obstacle(@builtin(workgroup_id) wid: vec3<u32>, @builtin(num_workgroups) nwg: vec3<u32>,
            @builtin(local_invocation_index) lid: u32) {
    let i = linear_index(wid, nwg, lid, WG);
    if (!enter_agent(i) || P.obstacle_count == 0u) {
        return;
    }
    force[i] = force[i] + beta_force(pos[i], vel[i]);
}

fn clamp_band(x: vecN) -> f32 {
    var m = 0.0;
    for (var i = 0u; i < DIM; i = i + 1u) {
        m = max(m, abs(x[i]));
    }
    return CLAMP_BAND + CLAMP_BAND_SLOPE * m;
}

// Whether x lies inside obstacle o grown by `band` (a segment: never).
fn inside_grown(o: Obstacle, x: vecN, band: f32) -> bool {
    let a = vec_of(o.a);
    let b = vec_of(o.b);
    if (o.kind == OBSTACLE_BALL) {
        let e = x - a;
        return dot(e, e) < (o.a.w + band) * (o.a.w + band);
    }
    if (o.kind == OBSTACLE_SEGMENT) {
        return false;
    }
    if (o.kind == OBSTACLE_POLYGON) {
        for (var i = 0u; i < o.count; i = i + 1u) {
            let u = obstacle_vertex(o, i);
            let w = obstacle_vertex(o, (i + 1u) % o.count);
            if (!(cross2(u, w, x) > -band * length(w - u))) {
                return false;
            }
        }
        return true;
    }
    return all(x > a - vecN(band)) && all(x < b + vecN(band));
}

// The outward unit normal at surface point s where x - s gives no direction.
fn surface_normal(o: Obstacle, s: vecN) -> vecN {
    let a = vec_of(o.a);
    let b = vec_of(o.b);
    var e = vecN(0.0);
    if (o.kind == OBSTACLE_BALL) {
        return (s - a) / o.a.w;
    }
    if (o.kind == OBSTACLE_POLYGON) {
        var best = 0u;
        var best_d = 3.4028235e38;
        var found = false;
        for (var i = 0u; i < o.count; i = i + 1u) {
            let u = obstacle_vertex(o, i);
            let w = obstacle_vertex(o, (i + 1u) % o.count);
            let c = closest_on_segment(u, w, s);
            let d = dot(c - s, c - s);
            if (!found || d < best_d) {
                found = true;
                best = i;
                best_d = d;
            }
        }
        let u = obstacle_vertex(o, best);
        let w = obstacle_vertex(o, (best + 1u) % o.count);
        let ex = w.x - u.x;
        let ey = w.y - u.y;
        let l = sqrt(ex * ex + ey * ey);
        e.x = ey / l;
        e.y = -ex / l;
        return e;
    }
    var axis = 0u;
    for (var i = 0u; i < DIM; i = i + 1u) {
        if (s[i] <= a[i] || s[i] >= b[i]) {
            axis = i;
            break;
        }
    }
    e[axis] = select(1.0, -1.0, s[axis] <= a[axis]);
    return e;
}

struct Clamped { x: vecN, v: vecN }

fn put_out(s: vecN, n: vecN, band: f32, v: vecN) -> Clamped {
    let vn = dot(v, n);
    var w = v;
    if (vn < 0.0) {
        w = v - n * vn;
    }
    return Clamped(s + n * (2.0 * band), w);
}

@compute @workgroup_size(WG)
fn obstacle_clamp(@builtin(workgroup_id) wid: vec3<u32>, @builtin(num_workgroups) nwg: vec3<u32>,
                  @builtin(local_invocation_index) lid: u32) {
    let i = linear_index(wid, nwg, lid, WG);
    if (!enter_agent(i) || P.obstacle_count == 0u) {
        return;
    }
    var x = pos[i];
    var v = vel[i];
    let old = x - v * P.dt;
    for (var round = 0u; round < CLAMP_ROUNDS; round = round + 1u) {
        var moved = false;
        var it = obstacles_near(x, length(x - old) + 2.0 * clamp_band(x));
        while (next_obstacle(&it)) {
            let o = obstacles[it.k];
            let bd = clamp_band(x);
            if (o.kind == OBSTACLE_SEGMENT) {
                // A wall: crossed by the step, or within the band of its end point.
                let a = vec_of(o.a);
                let b = vec_of(o.b);
                let s_old = cross2(a, b, old);
                let s_new = cross2(a, b, x);
                let opposite = (s_old > 0.0 && s_new <= 0.0) || (s_old < 0.0 && s_new >= 0.0);
                let m_a = cross2(old, x, a);
                let m_b = cross2(old, x, b);
                let crossed = opposite && !((m_a > 0.0 && m_b > 0.0) || (m_a < 0.0 && m_b < 0.0));
                let q = closest_on_segment(a, b, x);
                if (!crossed && !(length(x - q) < bd)) {
                    continue;
                }
                var side = 1.0;
                if (s_old != 0.0) {
                    side = sign(s_old);
                } else if (s_new != 0.0) {
                    side = sign(s_new);
                }
                let ex = b.x - a.x;
                let ey = b.y - a.y;
                let l = sqrt(ex * ex + ey * ey);
                var n = vecN(0.0);
                n.x = -ey / l * side;
                n.y = ex / l * side;
                var at = q;
                if (crossed) {
                    at = closest_on_segment(a, b, old + (x - old) * (s_old / (s_old - s_new)));
                }
                let c = put_out(at, n, bd, v);
                x = c.x;
                v = c.v;
                moved = true;
                continue;
            }
            if (!inside_grown(o, x, bd)) {
                continue;
            }
            let s = closest_point(o, x);
            var d = x - s;
            if (inside(o, x)) {
                d = s - x;
            }
            let l = length(d);
            var n: vecN;
            if (l > 0.0) {
                n = d / l;
            } else {
                n = surface_normal(o, s);
            }
            let c = put_out(s, n, bd, v);
            x = c.x;
            v = c.v;
            moved = true;
        }
        if (!moved) {
            break;
        }
    }
    pos[i] = x;
    vel[i] = v;
}
