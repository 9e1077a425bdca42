// grid.wgsl: read access to the neighbour grid built by build_grid.wgsl (the
// twin of Grid::visit in src/cpu/build_grid.rs). A pass visits the cells of
// the box [p - radius, p + radius] in the header's next_cell order (x first,
// then y, then z in 3-D), and the agents of each cell's bucket in id order,
// skipping entries of other cells that share the bucket. The same text in
// 2-D and 3-D: cells are ivecN, the step between cells is the header's.

var<storage, read> bucket_start: array<u32>;
var<storage, read> entries: array<GridEntry>;

struct CellRange { lo: ivecN, hi: ivecN }

fn cell_range(p: vecN, radius: f32) -> CellRange {
    return CellRange(cell_of(p - vecN(radius)), cell_of(p + vecN(radius)));
}

// [start, end) of the bucket of cell c of group g in `entries` (a pair of
// indices, not a vector of the space).
fn bucket_span(c: ivecN, g: u32) -> vec2<u32> {
    let b = bucket_of(c, g);
    return vec2<u32>(bucket_start[b], bucket_start[b + 1u]);
}

// Iteration over the neighbour candidates of a point, in the fixed order
// (cells by next_cell, then agent id):
//     var it = neighbours(p, radius, group);
//     while (next_neighbour(&it)) { let e = entries[it.cur]; ... }
struct Neighbours {
    lo: ivecN, hi: ivecN,
    cell: ivecN,
    k: u32, end: u32, cur: u32, group: u32,
}

// The agents of group `g` whose cells overlap the box of half-side `radius` about p.
fn neighbours(p: vecN, radius: f32, g: u32) -> Neighbours {
    let cr = cell_range(p, radius);
    // Starts just before the first cell; the first call moves onto it.
    var before = cr.lo;
    before.x = before.x - 1;
    return Neighbours(cr.lo, cr.hi, before, 0u, 0u, 0u, g);
}

// Moves to the next entry of the visited cells, skipping entries of other
// cells that share a bucket; false when every cell has been visited.
fn next_neighbour(n: ptr<function, Neighbours>) -> bool {
    loop {
        while ((*n).k < (*n).end) {
            let k = (*n).k;
            (*n).k = k + 1u;
            if (all(entries[k].cell == (*n).cell) && entries[k].group == (*n).group) {
                (*n).cur = k;
                return true;
            }
        }
        var c = (*n).cell;
        if (!next_cell(&c, (*n).lo, (*n).hi)) {
            return false;
        }
        (*n).cell = c;
        let span = bucket_span(c, (*n).group);
        (*n).k = span.x;
        (*n).end = span.y;
    }
    return false;
}

// The coarse occupancy table (counts per coarse cell and group) for quick rejects.
var<storage, read> coarse: array<u32>;

// False when the coarse occupancy table says no agent of group g is within
// radius of p (twin of Grid::may_have): the coarse cells of the box, in
// next_cell order.
fn may_have(p: vecN, radius: f32, g: u32) -> bool {
    let lo = cell_at(p - vecN(radius), P.coarse_inv);
    let hi = cell_at(p + vecN(radius), P.coarse_inv);
    if (any(lo > hi)) {
        return false;
    }
    var c = lo;
    loop {
        if (coarse[coarse_bucket_of(c, g)] > 0u) {
            return true;
        }
        if (!next_cell(&c, lo, hi)) {
            return false;
        }
    }
    return false;
}
