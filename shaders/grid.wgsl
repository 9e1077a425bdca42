// grid.wgsl: read access to the neighbour grid built by build_grid.wgsl (the
// twin of Grid::visit in src/cpu/build_grid.rs). A pass visits the cells of
// the square [p - radius, p + radius] by rows, then columns, and the agents of
// each cell's bucket in id order, skipping entries of other cells that share
// the bucket.

@group(0) @binding(2) var<storage, read> bucket_start: array<u32>;
@group(0) @binding(3) var<storage, read> entries: array<GridEntry>;

struct CellRange { lo: vec2<i32>, hi: vec2<i32> }

fn cell_range(p: vec2<f32>, radius: f32) -> CellRange {
    return CellRange(cell_of(p - vec2<f32>(radius)), cell_of(p + vec2<f32>(radius)));
}

// [start, end) of the bucket of cell c in `entries`.
fn bucket_span(c: vec2<i32>) -> vec2<u32> {
    let b = bucket_of(c);
    return vec2<u32>(bucket_start[b], bucket_start[b + 1u]);
}
