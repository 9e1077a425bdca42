//! Tests of the grid: dense against hashed visits, the occupancy tests, `floor_i32`.

use super::*;
use crate::rng::mix32;

/// Every visit of a query, in order.
fn visits(grid: &Grid, p: Vec2, r: f32, group: u32) -> Vec<(usize, Vec2)> {
    let mut v = Vec::new();
    grid.visit(p, r, group, |j, pj| v.push((j, pj)));
    v
}

/// The dense tables visit exactly the agents of the hashed table, in the
/// same order, for both groups, before and after a renumbering.
#[test]
fn dense_visits_equal_hashed_visits() {
    let mut seed = 12345u32;
    let mut rnd = || {
        seed = mix32(seed.wrapping_add(0x9e37_79b9));
        seed as f32 / u32::MAX as f32
    };
    for case in 0..40 {
        let n = 1 + (rnd() * 600.0) as usize;
        let n_def = (rnd() * n as f32) as usize;
        let cell = 0.5 + rnd() * 20.0;
        let span = cell * (1.0 + rnd() * 60.0);
        let mut pos: Vec<Vec2> = (0..n).map(|_| Vec2::new((rnd() - 0.5) * span, (rnd() - 0.3) * span * 0.5)).collect();
        // Coincident agents, agents on cell borders, and (some cases) a far
        // outlier that makes a group's box too large for its table.
        pos[n / 2] = pos[0];
        pos[n - 1] = Vec2::new(cell * 3.0, -cell * 2.0);
        if case % 5 == 4 {
            pos[n / 3] = Vec2::new(1e7, -3e6);
        }
        let mut grid = Grid::new(n, cell);
        build_grid(&mut grid, &pos, n_def);
        if case % 5 != 4 && n_def > 0 && n_def < n {
            assert!(grid.dense[0].get().is_some() && grid.dense[1].get().is_some(), "case {case}");
        }
        let mut agents = crate::state::Agents {
            n_defense: n_def,
            pos: pos.clone(),
            vel: vec![Vec2::ZERO; n],
            class: vec![0; n],
            alert: vec![0; n],
            barrier: vec![0; n],
            orig_id: (0..n as u32).collect(),
            sensed_since: vec![u32::MAX; n],
        };
        for round in 0..2 {
            // Flags on some agents (none in a few cases): may_have_flagged
            // says "no" exactly when the visit finds no flagged agent.
            let flags: Vec<u32> = (0..n).map(|j| (case % 3 != 0 && mix32(j as u32 ^ case) % 17 == 0) as u32).collect();
            grid.index_flags(&flags);
            for k in (0..n).step_by(3) {
                for r in [cell * 0.3, cell, cell * 2.5] {
                    let p = agents.pos[k];
                    let any = grid.visit_until(p, r, 0, |j, _| flags[j] != 0);
                    assert_eq!(
                        grid.may_have_flagged(p, r),
                        any || grid.dense[0].get().is_none(),
                        "case {case} agent {k}"
                    );
                }
            }
            for k in (0..n).step_by(7) {
                for r in [cell * 0.3, cell, cell * 2.5, 90.0] {
                    for g in 0..3 {
                        let p = agents.pos[k] + Vec2::new(0.25 * cell, -0.1 * cell) * (g as f32);
                        let got = visits(&grid, p, r, g);
                        let saved = [grid.dense[0].take(), grid.dense[1].take()];
                        let want = visits(&grid, p, r, g);
                        let [s0, s1] = saved;
                        grid.dense[0].put(s0);
                        grid.dense[1].put(s1);
                        assert_eq!(got, want, "case {case} round {round} agent {k} r {r} group {g}");
                        let near: Vec<(usize, Vec2)> = got
                            .iter()
                            .copied()
                            .filter(|&(_, pj)| not_beyond((pj - p).length_squared(), r * r))
                            .collect();
                        let mut near_got = Vec::new();
                        grid.visit_near(p, r, r * r, g, |j, pj| near_got.push((j, pj)));
                        assert_eq!(near_got, near, "visit_near: case {case} agent {k} r {r} group {g}");
                        // may_have: true exactly when the visited cells hold someone.
                        if g <= 1 && grid.dense[g as usize].get().is_some() {
                            assert_eq!(grid.may_have(p, r, g), !got.is_empty());
                        }
                    }
                }
            }
            let mut scratch = Vec::new();
            reorder_agents(&mut grid, &mut agents.as_slices(), &mut scratch);
        }
    }
}

#[test]
fn floor_i32_equals_floor_as_i32() {
    let specials = [
        0.0f32,
        -0.0,
        0.5,
        -0.5,
        1.0,
        -1.0,
        -1.5,
        f32::NAN,
        f32::INFINITY,
        f32::NEG_INFINITY,
        f32::MAX,
        f32::MIN,
        f32::MIN_POSITIVE,
        -f32::MIN_POSITIVE,
        2147483648.0,
        -2147483648.0,
        -2147483904.0,
        16777217.0,
        -8388608.5,
        -8388609.0,
    ];
    for &x in &specials {
        assert_eq!(floor_i32(x), x.floor() as i32, "{x}");
    }
    // Every 4099th bit pattern (covers all exponents and signs).
    for bits in (0..=u32::MAX).step_by(4099) {
        let x = f32::from_bits(bits);
        assert_eq!(floor_i32(x), x.floor() as i32, "{x} ({bits:#x})");
    }
}
