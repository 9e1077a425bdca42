//! The pair forces' neighbour lists with a skin (`src/cpu/build_grid/nlist.rs`)
//! against a brute force, in 2-D and 3-D, over steps that move the agents
//! (small moves, a common translation of a group, large moves that force a
//! rebuild, a renumbering): each list is a superset of the true neighbours
//! within its radius, and a query over the lists hands the force loops
//! exactly the grid visit's accepted neighbours, in the visit's order at the
//! current step (cells row-major, then agent index), with the same bits; the
//! rebuild criterion rebuilds when and only when it must; and the kernels
//! give the same bits with and without lists. Tolerance: none (bits).

use glam::{IVec2, IVec3, Vec2, Vec3A};
use skinswarm::cpu::build_grid::{build_grid, cell_of, within, ById, Entry, Grid, NearBatch, LANES};
use skinswarm::kernel::consts::RANGE_SLACK;
use skinswarm::rng::mix32;
use skinswarm::space::Vector;

/// The grid's query order of a cell: (z,) y, x.
trait Key {
    fn key(self) -> Vec<i32>;
}
impl Key for IVec2 {
    fn key(self) -> Vec<i32> {
        vec![self.y, self.x]
    }
}
impl Key for IVec3 {
    fn key(self) -> Vec<i32> {
        vec![self.z, self.y, self.x]
    }
}

/// A vector of either space built from uniform numbers in [0, 1).
trait Space: Vector<Cell: Key> {
    fn random(r: &mut impl FnMut() -> f32) -> Self;
}
impl Space for Vec2 {
    fn random(r: &mut impl FnMut() -> f32) -> Self {
        Vec2::new(r(), r())
    }
}
impl Space for Vec3A {
    fn random(r: &mut impl FnMut() -> f32) -> Self {
        Vec3A::new(r(), r(), r())
    }
}

/// One accepted neighbour as the force loops see it: (j, e bits, z bits, vel bits, class).
type Seen = (usize, Vec<u32>, u32, Vec<u32>, u32);

fn bits<V: Vector>(v: V) -> Vec<u32> {
    (0..V::DIM).map(|k| v.component(k).to_bits()).collect()
}

/// The accepted neighbours of a pair query by brute force, in the visit's
/// order: every agent of `group` in the cells of the query box, kept by the
/// squared-distance reject, the range and `within`, sorted by (cell, index).
fn brute<V: Space>(
    by: &ById<'_, V>,
    inv: f32,
    i: usize,
    (radius, max_d2, group): (f32, f32, u32),
    n_def: usize,
    range: impl Fn(usize, u32) -> Option<f32>,
) -> Vec<Seen> {
    let p = by.pos[i];
    let (lo, hi) = (cell_of(p - V::splat(radius), inv).key(), cell_of(p + V::splat(radius), inv).key());
    let members = if group == 0 { 0..n_def } else { n_def..by.pos.len() };
    let mut out: Vec<(Vec<i32>, Seen)> = Vec::new();
    for j in members {
        let e = by.pos[j] - p;
        #[allow(clippy::neg_cmp_op_on_partial_ord, reason = "the grid's reject keeps NaN")]
        let kept = !(e.length_squared() > max_d2);
        let c = cell_of(by.pos[j], inv).key();
        let in_box = (0..c.len()).all(|k| lo[k] <= c[k] && c[k] <= hi[k]);
        if let (true, true, Some(z)) = (kept, in_box, range(j, by.class[j]).and_then(|r| within(e, r))) {
            out.push((c, (j, bits(e), z.to_bits(), bits(by.vel[j]), by.class[j])));
        }
    }
    out.sort_by(|a, b| (&a.0, a.1 .0).cmp(&(&b.0, b.1 .0)));
    out.into_iter().map(|x| x.1).collect()
}

/// What a batched query hands over, flattened (checking the batches' shape).
fn batches<V: Vector>(run: impl FnOnce(&mut dyn FnMut(&NearBatch<V>))) -> Vec<(Vec<u32>, u32, Vec<u32>, u32)> {
    let mut out = Vec::new();
    let mut last_full = true;
    run(&mut |b| {
        assert!(b.n >= 1 && b.n <= LANES && last_full, "full batches, then one partial");
        last_full = b.n == LANES;
        for t in 0..b.n {
            out.push((bits(b.e[t]), b.z[t].to_bits(), bits(b.vel[t]), b.class[t]));
        }
    });
    out
}

struct Tally {
    list_queries: usize,
    neighbours: usize,
    reordered: usize,
}

/// `steps` steps of a random state of `n` agents in a box of side `side`
/// (groups of `n_def` and the rest); lists of skin `skin` for query radius
/// `r` (defense) and `0.8 r` (threats); the moves of step `t` from `moves(t)`
/// (per-agent jitter scale, common translation of the threats), a
/// renumbering at step 3; an outlier far away in group 0 when `hashed`.
#[allow(clippy::too_many_arguments, reason = "the knobs of one test case, named at each call")]
fn run_case<V: Space>(
    seed: u32,
    n: usize,
    n_def: usize,
    side: f32,
    r: f32,
    skin: f32,
    hashed: bool,
    steps: usize,
    tally: &mut Tally,
) -> [u64; 2] {
    let mut s = seed;
    let mut rnd = move || {
        s = mix32(s.wrapping_add(0x9e37_79b9));
        s as f32 / u32::MAX as f32
    };
    let mut pos: Vec<V> = (0..n).map(|_| V::random(&mut rnd) * side).collect();
    let mut vel: Vec<V> = (0..n).map(|_| V::random(&mut rnd) - V::splat(0.5)).collect();
    let mut class: Vec<u32> = (0..n).map(|j| mix32(j as u32) % 3).collect();
    pos[n / 2] = pos[n / 2 + 1]; // coincident agents
    if hashed {
        // Far out, so group 0 has no dense table: its queries read the hashed one.
        pos[0] = V::splat(1e7);
    }
    let radius = |i: usize| if i < n_def { r } else { 0.8 * r };
    let cell = r * 1.3;
    let mut grid = Grid::<V>::with_coarse(n, cell, cell * 4.0).with_skin(Some(skin));
    for t in 0..steps {
        build_grid(&mut grid, &pos, n_def);
        if t == 3 {
            // Renumber in grid order, as a step does (arrays first, then the grid).
            let order: Vec<usize> = grid.entries.iter().map(|e| Entry::id(e) as usize).collect();
            pos = order.iter().map(|&j| pos[j]).collect();
            vel = order.iter().map(|&j| vel[j]).collect();
            class = order.iter().map(|&j| class[j]).collect();
            grid.renumber();
        }
        grid.gather_agents(&vel, &class);
        grid.refresh_lists(&pos, radius);
        let by = ById { pos: &pos, vel: &vel, class: &class };
        for i in 0..n {
            let g = (i >= n_def) as u32;
            let ri = radius(i);
            // The list is a superset of the true neighbours within its radius
            // (a group without a dense table, the outlier's, has none).
            let list = grid.neighbour_list(i, ri, g);
            assert_eq!(list.is_none(), hashed && g == 0, "step {t}: agent {i}: a list where there is a dense table");
            let members = if g == 0 { 0..n_def } else { n_def..n };
            for j in members.filter(|_| list.is_some()) {
                if (pos[j] - pos[i]).length() < ri {
                    assert!(list.is_some_and(|l| l.contains(&(j as u32))), "step {t}: agent {i} lacks neighbour {j}");
                }
            }
            // Queries at the list's radius and below, with a class-dependent range.
            for q in [ri, 0.7 * ri] {
                let query = (q, q * q * RANGE_SLACK, g);
                let range = |j: usize, c: u32| (j != i).then_some(q * (0.6 + 0.2 * c as f32));
                let want = brute(&by, grid.inv_cell, i, query, n_def, range);
                let over_lists = batches(|f| grid.for_each_near_batch_of(i, &by, query, range, f));
                let over_grid = batches(|f| grid.for_each_near_batch(pos[i], query, range, f));
                let want_flat: Vec<_> = want.iter().map(|w| (w.1.clone(), w.2, w.3.clone(), w.4)).collect();
                assert_eq!(over_grid, want_flat, "step {t} agent {i} radius {q}: the grid against brute force");
                assert_eq!(over_lists, want_flat, "step {t} agent {i} radius {q}: the lists against brute force");
                tally.list_queries += 1;
                tally.neighbours += want.len();
                // Neighbours whose index order is not the visit order (cells first).
                tally.reordered += want.windows(2).filter(|w| w[1].0 < w[0].0).count();
            }
            // A radius above the list's is served by the grid: no list.
            assert!(grid.neighbour_list(i, ri * 1.5, g).is_none());
        }
        // The moves: jitter of 0.1 skin, a common drift of the threats by
        // 3 skins (no rebuild), and at step 5 one defender jumps by a skin.
        for (k, p) in pos.iter_mut().enumerate() {
            *p += (V::random(&mut rnd) - V::splat(0.5)) * (0.1 * skin);
            if k >= n_def {
                *p += V::splat(3.0 * skin);
            }
        }
        if t == 5 {
            pos[1] += V::splat(skin);
        }
    }
    grid.list_stats().rebuilds
}

fn check_space<V: Space>() {
    let mut tally = Tally { list_queries: 0, neighbours: 0, reordered: 0 };
    for (case, hashed) in [false, true].into_iter().enumerate() {
        let (n, n_def) = if V::DIM == 2 { (700, 400) } else { (900, 500) };
        let side = if V::DIM == 2 { 60.0 } else { 22.0 };
        let rebuilds = run_case::<V>(11 + case as u32, n, n_def, side, 4.0, 1.0, hashed, 9, &mut tally);
        // Defense: the first build, the renumbering's remap needs none, the
        // jump at step 5 one (the jitter of 0.1 skin per step adds up past half
        // the skin after ~5 steps at worst, so allow one more); none without
        // its dense table.
        let want = if hashed { 0..=0 } else { 2..=3 };
        assert!(want.contains(&rebuilds[0]), "case {case}: defense rebuilds {rebuilds:?}");
        // Threats drift together: only the jitter can rebuild them.
        assert!((1..=2).contains(&rebuilds[1]), "case {case}: threat rebuilds {rebuilds:?}");
    }
    // Not empty comparisons: crowded queries, and agents whose visit order
    // is not their index order (the reorder by cell is exercised).
    let Tally { list_queries, neighbours, reordered } = tally;
    assert!(
        list_queries > 10_000 && neighbours > 50_000 && reordered > 1_000,
        "{list_queries} {neighbours} {reordered}"
    );
}

#[test]
fn lists_equal_the_grid_and_brute_force_2d() {
    check_space::<Vec2>();
}

#[test]
fn lists_equal_the_grid_and_brute_force_3d() {
    check_space::<Vec3A>();
}

/// The rebuild criterion: nothing moved, or a whole group translated by any
/// amount, keeps the lists; one agent moving by just over the skin while the
/// rest stand (its group's common translation is then half its move, and
/// every agent has moved half the skin from it) rebuilds its group's lists
/// only, and just under the skin does not; a NaN position
/// rebuilds; a larger query radius than the lists were built for rebuilds.
#[test]
fn rebuilds_exactly_when_an_agent_moved_half_the_skin() {
    let (n, n_def, skin) = (200usize, 120usize, 2.0f32);
    let mut pos: Vec<Vec2> = (0..n).map(|j| Vec2::new((j % 20) as f32 * 1.5, (j / 20) as f32 * 1.5)).collect();
    let mut grid = Grid::new(n, 5.0).with_skin(Some(skin));
    let mut step = |pos: &[Vec2], r: f32| {
        build_grid(&mut grid, pos, n_def);
        grid.refresh_lists(pos, |_| r);
        grid.list_stats().rebuilds
    };
    assert_eq!(step(&pos, 3.0), [1, 1], "the first build");
    assert_eq!(step(&pos, 3.0), [1, 1], "nothing moved");
    for p in &mut pos[n_def..] {
        *p += Vec2::new(250.0, -40.0);
    }
    assert_eq!(step(&pos, 3.0), [1, 1], "the threats translated together");
    pos[7].x += 0.98 * skin;
    assert_eq!(step(&pos, 3.0), [1, 1], "one agent, under the skin");
    pos[7].x += 0.04 * skin;
    assert_eq!(step(&pos, 3.0), [2, 1], "one agent, past the skin: the defense only");
    pos[n_def + 3].y = f32::NAN;
    assert_eq!(step(&pos, 3.0), [2, 2], "a NaN position");
    pos[n_def + 3].y = 0.0;
    assert_eq!(step(&pos, 3.0), [2, 3], "back to finite (NaN was its reference)");
    assert_eq!(step(&pos, 3.5), [3, 4], "a larger query radius");
    assert_eq!(grid.list_stats().checks, 8);
}
