//! The counting-sort grid finds exactly the neighbours that brute force finds,
//! on random configurations, on cell borders and with coincident agents.

use glam::Vec2;
use proptest::prelude::*;
use skinswarm::cpu::build_grid::{build_grid, Grid};

fn brute(pos: &[Vec2], p: Vec2, r: f32) -> Vec<usize> {
    (0..pos.len()).filter(|&j| (pos[j] - p).length() < r).collect()
}

fn via_grid(grid: &Grid, p: Vec2, r: f32) -> Vec<usize> {
    let mut v = Vec::new();
    grid.visit(p, r, 0, |j, pj| {
        if (pj - p).length() < r {
            v.push(j);
        }
    });
    v
}

fn check(pos: &[Vec2], cell: f32, radii: &[f32]) {
    let mut grid = Grid::new(pos.len(), cell);
    build_grid(&mut grid, pos, pos.len());
    // Stable counting sort: every agent once, ids ascending within a bucket.
    let mut seen = vec![false; pos.len()];
    for b in 0..=grid.mask as usize {
        let (s, e) = (grid.bucket_start[b] as usize, grid.bucket_start[b + 1] as usize);
        for k in s..e {
            assert!(!seen[grid.entries[k].id as usize]);
            seen[grid.entries[k].id as usize] = true;
            if k > s {
                assert!(grid.entries[k - 1].id < grid.entries[k].id, "bucket {b} not sorted by id");
            }
        }
    }
    assert!(seen.iter().all(|&s| s));
    for &r in radii {
        for &p in pos.iter().take(60) {
            let mut g = via_grid(&grid, p, r);
            let n_raw = g.len();
            g.sort_unstable();
            g.dedup();
            assert_eq!(g.len(), n_raw, "an agent was visited twice");
            assert_eq!(g, brute(pos, p, r), "query at {p} radius {r}");
        }
    }
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(64))]
    #[test]
    fn grid_equals_brute_force_random(
        pts in prop::collection::vec((-200.0f32..200.0, -200.0f32..200.0), 1..400),
        cell in 1.0f32..20.0,
    ) {
        let pos: Vec<Vec2> = pts.iter().map(|&(x, y)| Vec2::new(x, y)).collect();
        check(&pos, cell, &[cell * 0.5, cell, cell * 2.7, 90.0]);
    }

    #[test]
    fn grid_equals_brute_force_on_cell_borders(
        cells in prop::collection::vec((-20i32..20, -20i32..20, 0u8..4), 1..300),
    ) {
        // Agents exactly on cell corners and edges (multiples of the cell size),
        // and some duplicated (coincident agents).
        let cell = 4.0f32;
        let pos: Vec<Vec2> = cells
            .iter()
            .map(|&(x, y, k)| {
                let base = Vec2::new(x as f32 * cell, y as f32 * cell);
                match k {
                    0 => base,
                    1 => base + Vec2::new(cell * 0.5, 0.0),
                    2 => base + Vec2::new(0.0, cell * 0.5),
                    _ => base,
                }
            })
            .collect();
        check(&pos, cell, &[cell, cell * 1.5, 2.0 * cell]);
    }
}

#[test]
fn coincident_agents_and_exact_radius() {
    // Three agents on one point and one at exactly the radius (strictly-less
    // neighbourhoods exclude it).
    let pos = vec![Vec2::new(1.0, 1.0), Vec2::new(1.0, 1.0), Vec2::new(1.0, 1.0), Vec2::new(5.0, 1.0)];
    let mut grid = Grid::new(pos.len(), 4.0);
    build_grid(&mut grid, &pos, pos.len());
    assert_eq!(via_grid(&grid, pos[0], 4.0), vec![0, 1, 2]);
    assert_eq!(via_grid(&grid, pos[0], 4.0001), vec![0, 1, 2, 3]);
}

/// After the agents are renumbered in cell order (every 5 steps of a real run),
/// the grid still finds exactly the neighbours brute force finds, the original
/// ids are a permutation, and each class keeps its size.
#[test]
fn neighbour_search_is_correct_after_reordering() {
    use skinswarm::cpu::CpuSim;
    let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("scenarios/barrier.toml");
    let sc = skinswarm::Scenario::load(&path, &["grid.reorder_every=5".into()]).unwrap();
    let mut sim = CpuSim::new(&sc);
    for _ in 0..12 {
        sim.step();
    }
    let a = &sim.agents;
    let mut ids = a.orig_id.clone();
    ids.sort_unstable();
    assert_eq!(ids, (0..a.len() as u32).collect::<Vec<_>>());
    assert_ne!(a.orig_id, (0..a.len() as u32).collect::<Vec<_>>(), "the run was reordered");
    for k in 0..3u32 {
        let n = a.class[..a.n_defense].iter().filter(|&&c| c == k).count();
        assert_eq!(n as u32, sc.defense.counts[k as usize]);
    }
    assert!(a.class[a.n_defense..].iter().all(|&c| c == skinswarm::params::THREAT_CLASS));
    let mut grid = Grid::new(a.len(), sc.cell_size());
    build_grid(&mut grid, &a.pos, a.n_defense);
    for group in [0u32, 1] {
        let members: Vec<usize> = (0..a.len()).filter(|&j| (j >= a.n_defense) as u32 == group).collect();
        for &i in a.pos.iter().enumerate().step_by(7).map(|(i, _)| i).collect::<Vec<_>>().iter() {
            let p = a.pos[i];
            for r in [4.8f32, 13.2, 90.0] {
                let mut got = Vec::new();
                grid.visit(p, r, group, |j, pj| {
                    if (pj - p).length() < r {
                        got.push(j);
                    }
                });
                got.sort_unstable();
                let want: Vec<usize> = members.iter().copied().filter(|&j| (a.pos[j] - p).length() < r).collect();
                assert_eq!(got, want, "agent {i}, radius {r}, group {group}");
            }
        }
    }
}
