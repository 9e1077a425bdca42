//! A stable LSD radix sort of `(segment, key)` pairs of `u32` on the GPU
//! (`shaders/sort.wgsl`): 8 bits a pass, key bits first, then as many passes
//! over the segment as its largest value needs. Each pass is a histogram per
//! tile, a work-efficient scan of the (digit, tile) table (reduce per block,
//! scan of the block sums, down-sweep) and a stable scatter: O(n) work and
//! five dispatches a pass, whatever n.

use crate::error::Result;
use crate::gpu::bind::Bound;
use crate::gpu::bind::{bind_entry, reflected_module, Extent};
use crate::gpu::context::{GpuContext, Members};
pub use crate::gpu::types::GpuSortPass;

/// Digit values of one pass (8 bits).
pub const RADIX: usize = 256;
/// Threads of a sort workgroup; each owns one digit in the scan and scatter.
pub const SORT_WG: usize = 256;
/// Pairs each thread of a tile handles.
pub const TILE_ITEMS: usize = 8;
/// Pairs of one tile (one workgroup of the histogram and scatter).
pub const TILE: usize = SORT_WG * TILE_ITEMS;
/// Entries of the (digit, tile) table each thread of a scan workgroup adds up.
pub const SCAN_ITEMS: usize = 16;
/// Entries of one scan block (one workgroup of the reduce and down-sweep).
pub const SCAN_BLOCK: usize = SORT_WG * SCAN_ITEMS;
const _: () = assert!(RADIX == SORT_WG && SORT_WG % 32 == 0);

/// Passes over the key (a `u32`, 8 bits a pass).
const KEY_PASSES: u32 = 4;

/// The sort's passes for `n` pairs: their uniforms, bound to two ping-pong buffers.
pub struct GpuRadixSort {
    /// Histogram, scan (reduce, spine, down-sweep) and scatter of each pass.
    passes: Vec<[Bound; 5]>,
    /// Where the pairs to sort are written.
    keys: wgpu::Buffer,
    /// The other half of the ping-pong.
    other: wgpu::Buffer,
    bytes: u64,
    n: usize,
}

/// The WGSL of the sort with its constants from this module.
pub fn sort_wgsl() -> String {
    format!(
        "const RADIX: u32 = {RADIX}u;\nconst SORT_WG: u32 = {SORT_WG}u;\nconst TILE_ITEMS: u32 = {TILE_ITEMS}u;\n\
         const TILE: u32 = {TILE}u;\nconst SCAN_ITEMS: u32 = {SCAN_ITEMS}u;\n\
         const SCAN_BLOCK: u32 = {SCAN_BLOCK}u;\n{}",
        include_str!("../../shaders/sort.wgsl")
    )
}

/// Sort passes for pairs whose segments lie below `segments`.
pub fn pass_count(segments: usize) -> u32 {
    let bits = u32::BITS - (segments.max(2) as u32 - 1).leading_zeros();
    KEY_PASSES + bits.div_ceil(8)
}

/// Bytes of the buffers a sort of `n` pairs allocates (for the memory pre-flight).
pub fn buffer_bytes(n: u64, segments: usize) -> u64 {
    let buf = |b: u64| b.max(16).next_multiple_of(16);
    let table = RADIX as u64 * n.div_ceil(TILE as u64);
    2 * buf(8 * n) + buf(4 * table) + buf(4 * table.div_ceil(SCAN_BLOCK as u64)) + 16 * pass_count(segments) as u64
}

impl GpuRadixSort {
    /// The passes sorting `n` pairs with segments below `segments`.
    pub fn new(ctx: &GpuContext, n: usize, segments: usize) -> Result<Self> {
        let tiles = n.div_ceil(TILE);
        let keys = ctx.storage("sort keys", 8 * n as u64, n, 16)?;
        let other = ctx.storage("sort keys (ping-pong)", 8 * n as u64, n, 16)?;
        let table = RADIX * tiles;
        let hist = ctx.storage("sort histograms", 4 * table as u64, n, 4)?;
        let block_sums = ctx.storage("sort scan blocks", 4 * table.div_ceil(SCAN_BLOCK) as u64, n, 1)?;
        let (m, refl) = reflected_module(ctx, "sort", &sort_wgsl(), false, Members::One)?;
        let blocks = table.div_ceil(SCAN_BLOCK);
        let mut passes = Vec::new();
        for p in 0..pass_count(segments) {
            let (word, shift) = if p < KEY_PASSES { (1, 8 * p) } else { (0, 8 * (p - KEY_PASSES)) };
            let sp = GpuSortPass { n: n as u32, shift, word, tiles: tiles as u32, _pad: Default::default() };
            let u = ctx.uniform("sort pass", bytemuck::bytes_of(&sp));
            let (src, dst) = if p % 2 == 0 { (&keys, &other) } else { (&other, &keys) };
            let lookup = |var: &str| match var {
                "SP" => Some(&u),
                "src" => Some(src),
                "dst" => Some(dst),
                "hist" => Some(&hist),
                "block_sums" => Some(&block_sums),
                _ => None,
            };
            let bind =
                |entry, groups| bind_entry(ctx, (&m, &refl), entry, "the sort", lookup, Extent::Workgroups(groups));
            passes.push([
                bind("radix_histogram", tiles)?,
                bind("radix_reduce", blocks)?,
                bind("radix_spine", 1)?,
                bind("radix_down", blocks)?,
                bind("radix_scatter", tiles)?,
            ]);
        }
        let bytes = keys.size() + other.size() + hist.size() + block_sums.size() + 16 * passes.len() as u64;
        Ok(GpuRadixSort { passes, keys, other, bytes, n })
    }

    /// Where the caller writes the pairs to sort.
    pub fn keys(&self) -> &wgpu::Buffer {
        &self.keys
    }

    /// Where the sorted pairs are after [`GpuRadixSort::encode`].
    pub fn sorted(&self) -> &wgpu::Buffer {
        if self.passes.len() % 2 == 0 {
            &self.keys
        } else {
            &self.other
        }
    }

    /// Bytes of the sort's buffers.
    pub fn bytes(&self) -> u64 {
        self.bytes
    }

    /// Records the sort's dispatches through `dispatch` (nothing for no pairs).
    pub(crate) fn encode(&self, mut dispatch: impl FnMut(&Bound)) {
        if self.n == 0 {
            return;
        }
        for pass in &self.passes {
            for b in pass {
                dispatch(b);
            }
        }
    }
}
