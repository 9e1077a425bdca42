// grid.wgsl: read access to the neighbour grid built by build_grid.wgsl (the
// twin of Grid::visit in src/cpu/build_grid.rs). A pass visits the cells of
// the square [p - radius, p + radius] by rows, then columns, and the agents of
// each cell's bucket in id order, skipping entries of other cells that share
// the bucket.

var<storage, read> bucket_start: array<u32>;
var<storage, read> entries: array<GridEntry>;

struct CellRange { lo: vec2<i32>, hi: vec2<i32> }

fn cell_range(p: vec2<f32>, radius: f32) -> CellRange {
    return CellRange(cell_of(p - vec2<f32>(radius)), cell_of(p + vec2<f32>(radius)));
}

// [start, end) of the bucket of cell c of group g in `entries`.
fn bucket_span(c: vec2<i32>, g: u32) -> vec2<u32> {
    let b = bucket_of(c, g);
    return vec2<u32>(bucket_start[b], bucket_start[b + 1u]);
}

// Iteration over the neighbour candidates of a point, in the fixed order
// (cell rows, then columns, then agent id):
//     var it = neighbours(p, radius, group);
//     while (next_neighbour(&it)) { let e = entries[it.cur]; ... }
struct Neighbours {
    lo: vec2<i32>, hi: vec2<i32>,
    cell: vec2<i32>,
    k: u32, end: u32, cur: u32, group: u32,
}

// The agents of group `g` whose cells overlap the square of half-side `radius` about p.
fn neighbours(p: vec2<f32>, radius: f32, g: u32) -> Neighbours {
    let cr = cell_range(p, radius);
    // Starts just before the first cell; the first call moves onto it.
    return Neighbours(cr.lo, cr.hi, vec2<i32>(cr.lo.x - 1, cr.lo.y), 0u, 0u, 0u, g);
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
        c.x = c.x + 1;
        if (c.x > (*n).hi.x) {
            c.x = (*n).lo.x;
            c.y = c.y + 1;
        }
        if (c.y > (*n).hi.y) {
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
// radius of p (twin of Grid::may_have).
fn may_have(p: vec2<f32>, radius: f32, g: u32) -> bool {
    let lo = cell_at(p - vec2<f32>(radius), P.coarse_inv);
    let hi = cell_at(p + vec2<f32>(radius), P.coarse_inv);
    for (var cy = lo.y; cy <= hi.y; cy++) {
        for (var cx = lo.x; cx <= hi.x; cx++) {
            if (coarse[coarse_bucket_of(vec2<i32>(cx, cy), g)] > 0u) {
                return true;
            }
        }
    }
    return false;
}
