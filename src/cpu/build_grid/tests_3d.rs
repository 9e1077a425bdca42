//! Tests of the grid's 3-D instance against a brute force over the agents:
//! the visits (set and order), `visit_near` (NaN kept), `may_have` (and
//! `may_have_flagged`), the batches against the scalar visit, before and after
//! a renumbering, on the dense tables and on the hashed fallback.

use glam::{IVec3, Vec3A};

use super::*;
use crate::rng::mix32;

/// A visit as comparable values: the id and the position's bits (NaN-safe).
type Seen = (usize, [u32; 3]);

fn seen(j: usize, p: Vec3A) -> Seen {
    (j, p.to_array().map(f32::to_bits))
}

/// The agents of group `g` whose cell lies in the cube of cells of the query,
/// in the stated order: cells by z, then y, then x, agents by id.
fn brute_visit(pos: &[Vec3A], n_def: usize, inv: f32, p: Vec3A, r: f32, g: u32) -> Vec<Seen> {
    let (lo, hi) = ((p - Vec3A::splat(r)).cell_of(inv), (p + Vec3A::splat(r)).cell_of(inv));
    let mut hits: Vec<(IVec3, usize)> = (0..pos.len())
        .filter(|&j| group_of(j, n_def) == g)
        .map(|j| (pos[j].cell_of(inv), j))
        .filter(|&(c, _)| c.cmpge(lo).all() && c.cmple(hi).all())
        .collect();
    hits.sort_by_key(|&(c, j)| (c.z, c.y, c.x, j));
    hits.into_iter().map(|(_, j)| seen(j, pos[j])).collect()
}

fn visits(grid: &Grid<Vec3A>, p: Vec3A, r: f32, g: u32) -> Vec<Seen> {
    let mut v = Vec::new();
    grid.visit(p, r, g, |j, pj| v.push(seen(j, pj)));
    v
}

/// One random state: `n` agents in a box of `span` about `centre`, group 1
/// offset by `apart`; some coincident, some on cell borders, one NaN about
/// the origin (group 0, in cell x = 0) and, with `outlier`, one group-1 agent far away (its
/// group then has no dense table: the hashed fallback).
fn state(
    rnd: &mut impl FnMut() -> f32,
    n: usize,
    n_def: usize,
    cell: f32,
    centre: Vec3A,
    apart: Vec3A,
    outlier: bool,
) -> Vec<Vec3A> {
    let span = cell * (1.0 + rnd() * 8.0);
    let mut pos: Vec<Vec3A> = (0..n)
        .map(|j| {
            let u = Vec3A::new(rnd() - 0.5, rnd() - 0.5, (rnd() - 0.5) * 0.6) * span + centre;
            if j >= n_def {
                u + apart
            } else {
                u
            }
        })
        .collect();
    pos[n / 2] = pos[n / 2 + 1];
    pos[1] = (pos[1] / cell).round() * cell;
    if centre == Vec3A::ZERO {
        pos[2] = Vec3A::new(f32::NAN, 0.25 * cell, -0.5 * cell);
    }
    if outlier {
        pos[n - 1] = Vec3A::new(1e7, -3e6, 5e6);
    }
    pos
}

/// One built state and the inputs the queries read.
struct World<'a> {
    grid: &'a Grid<Vec3A>,
    pos: &'a [Vec3A],
    vel: &'a [Vec3A],
    class: &'a [u32],
    flags: &'a [u32],
    n_def: usize,
}

/// How much the checks compared (so that no test passes on empty lists).
#[derive(Default)]
struct Tally {
    visited: usize,
    hashed: usize,
    batched: usize,
    nan_kept: usize,
}

impl World<'_> {
    /// Every query of agent `k`'s neighbourhood (about `p`, half-side `r`,
    /// group `g`) against the brute force.
    fn check(&self, k: usize, p: Vec3A, r: f32, g: u32, tally: &mut Tally, what: &str) {
        let (grid, pos) = (self.grid, self.pos);
        let want = brute_visit(pos, self.n_def, grid.inv_cell, p, r, g);
        assert_eq!(visits(grid, p, r, g), want, "visit: {what}");
        tally.visited += want.len();
        if g <= 1 && grid.dense[g as usize].get().is_none() {
            tally.hashed += want.len();
        }
        // visit_near: the brute list filtered, NaN distances kept.
        let kept = |j: usize| not_beyond((pos[j] - p).length_squared(), r * r);
        let near: Vec<Seen> = want.iter().copied().filter(|&(j, _)| kept(j)).collect();
        let mut near_got = Vec::new();
        grid.visit_near(p, r, r * r, g, |j, pj| near_got.push(seen(j, pj)));
        assert_eq!(near_got, near, "visit_near: {what}");
        tally.nan_kept += near.iter().filter(|&&(j, _)| pos[j].is_nan()).count();
        if g > 1 {
            return;
        }
        // may_have: never false with an agent within r (a NaN one counts:
        // its cell is in the box); exact on a dense table.
        let may = grid.may_have(p, r, g);
        assert!(may || near.is_empty(), "may_have: {what}");
        if grid.dense[g as usize].get().is_some() {
            assert_eq!(may, !want.is_empty(), "may_have (dense): {what}");
        }
        if g == 0 {
            let any = want.iter().any(|&(j, _)| self.flags[j] != 0);
            assert_eq!(grid.may_have_flagged(p, r), any, "may_have_flagged: {what}");
        }
        // Batches: the scalar visit's accepted neighbours, in order.
        let range = |j: usize, cj: u32| (j != k).then_some(r * (0.5 + 0.25 * cj as f32));
        let mut scalar = Vec::new();
        grid.visit_near(p, r, r * r, g, |j, pj| {
            let e = pj - p;
            if let Some(z) = range(j, self.class[j]).and_then(|rj| within(e, rj)) {
                scalar.push((e.to_array().map(f32::to_bits), z.to_bits(), self.vel[j], self.class[j]));
            }
        });
        let mut batched = Vec::new();
        grid.for_each_near_batch(p, (r, r * r, g), range, |b| {
            assert!(b.n >= 1 && b.n <= LANES);
            for t in 0..b.n {
                batched.push((b.e[t].to_array().map(f32::to_bits), b.z[t].to_bits(), b.vel[t], b.class[t]));
            }
        });
        assert_eq!(batched, scalar, "batches: {what}");
        tally.batched += batched.len();
    }
}

/// The 3-D grid visits, for both groups and a group past the last (nobody),
/// exactly the agents of the brute force in its order; `visit_near` is that
/// list filtered by `!(d2 > max)`; `may_have` is never false when an agent is
/// in range (and exact on a dense table); batches are the scalar visit's
/// accepted neighbours in order; all of it again after a renumbering.
#[test]
fn grid_3d_equals_brute_force() {
    let mut seed = 777u32;
    let mut rnd = || {
        seed = mix32(seed.wrapping_add(0x9e37_79b9));
        seed as f32 / u32::MAX as f32
    };
    // (centre, group 1 offset): near the origin, at negative coordinates,
    // groups far apart from each other.
    let places = [
        (Vec3A::ZERO, Vec3A::ZERO),
        (Vec3A::new(-3.0e4, -1.2e4, -7.5e3), Vec3A::new(5.0, -2.0, 1.0)),
        (Vec3A::new(250.0, -90.0, 40.0), Vec3A::new(-4.0e5, 2.0e5, -1.0e5)),
    ];
    let mut tally = Tally::default();
    for case in 0..12u32 {
        let n = 40 + (rnd() * 260.0) as usize;
        let n_def = n / 3 + (rnd() * (n / 3) as f32) as usize;
        let cell = 0.5 + rnd() * 6.0;
        let (centre, apart) = places[case as usize % places.len()];
        let outlier = case % 4 == 3;
        let mut pos = state(&mut rnd, n, n_def, cell, centre, apart, outlier);
        let mut vel: Vec<Vec3A> = (0..n).map(|j| Vec3A::new(j as f32, -(j as f32), 0.5)).collect();
        let mut class: Vec<u32> = (0..n).map(|j| mix32(j as u32) % 3).collect();
        let mut grid = Grid::<Vec3A>::with_coarse(n, cell, cell * 4.0);
        build_grid(&mut grid, &pos, n_def);
        assert!(grid.dense[0].get().is_some(), "case {case}: group 0 fits a dense table");
        assert_eq!(grid.dense[1].get().is_none(), outlier, "case {case}: the outlier turns group 1's table off");
        for round in 0..2 {
            grid.gather_agents(&vel, &class);
            let flags: Vec<u32> = (0..n).map(|j| (mix32(j as u32 ^ case) % 11 == 0) as u32).collect();
            grid.index_flags(&flags);
            let world = World { grid: &grid, pos: &pos, vel: &vel, class: &class, flags: &flags, n_def };
            for k in (0..n).step_by(5) {
                for r in [cell * 0.4, cell, cell * 2.2] {
                    for g in 0..3u32 {
                        let at = if pos[k].is_nan() { Vec3A::ZERO } else { pos[k] };
                        let p = at + Vec3A::new(0.2, -0.1, 0.3) * (cell * g as f32);
                        world.check(
                            k,
                            p,
                            r,
                            g,
                            &mut tally,
                            &format!("case {case} round {round} agent {k} r {r} group {g}"),
                        );
                    }
                }
            }
            // Renumber in grid order (the agents' arrays follow), as a step does.
            let order: Vec<usize> = grid.entries.iter().map(|e| e.id() as usize).collect();
            pos = order.iter().map(|&j| pos[j]).collect();
            vel = order.iter().map(|&j| vel[j]).collect();
            class = order.iter().map(|&j| class[j]).collect();
            grid.renumber();
            assert!(
                grid.gathered.get().is_none() && grid.flag_sat.get().is_none(),
                "renumbering makes the copies stale"
            );
        }
    }
    // The comparisons above are not of empty lists: crowded queries, on both tables.
    let Tally { visited, hashed, batched, nan_kept } = tally;
    assert!(nan_kept > 0, "some query reached the NaN agent and kept it");
    assert!(visited > 100_000 && batched > 30_000 && hashed > 20_000, "{visited} {batched} {hashed}");
}

/// The hashed table alone (both dense tables taken out) visits the same
/// agents in the same order as the dense tables, as in 2-D.
#[test]
fn grid_3d_dense_visits_equal_hashed_visits() {
    let mut seed = 4242u32;
    let mut rnd = || {
        seed = mix32(seed.wrapping_add(0x9e37_79b9));
        seed as f32 / u32::MAX as f32
    };
    let (n, n_def, cell) = (300, 170, 1.5);
    let pos = state(&mut rnd, n, n_def, cell, Vec3A::new(-40.0, 12.0, -3.0), Vec3A::ZERO, false);
    let mut grid = Grid::<Vec3A>::new(n, cell);
    build_grid(&mut grid, &pos, n_def);
    for k in (0..n).step_by(3) {
        for r in [cell * 0.3, cell * 1.7] {
            for g in 0..2 {
                let p = if pos[k].is_nan() { Vec3A::ZERO } else { pos[k] };
                let got = visits(&grid, p, r, g);
                let saved = [grid.dense[0].take(), grid.dense[1].take()];
                let want = visits(&grid, p, r, g);
                let [s0, s1] = saved;
                grid.dense[0].put(s0);
                grid.dense[1].put(s1);
                assert_eq!(got, want, "agent {k} r {r} group {g}");
            }
        }
    }
}
