//! Constants that both backends' kernels use, declared once: the CPU twins
//! read them here and the GPU prepends them to every shader
//! ([`wgsl_consts`], composed into `crate::gpu::shader::wgsl_header`).

/// Margin of the cheap reject before a pair's exact distance test: a
/// neighbour at offset `e` is dropped without a square root when
/// `|e|^2 > r^2 * RANGE_SLACK`, and otherwise the exact `|e| < r` decides. The
/// margin (1e-6 relative) exceeds the f32 rounding of both squares (2 x 6e-8),
/// so the reject never drops a pair the exact test keeps, on either backend
/// (`cpu::build_grid::batch::within`, the grid queries of `alpha` and
/// `olfati_saber`, and their WGSL loops).
pub const RANGE_SLACK: f32 = 1.000_001;

/// `sensed_since` of an agent never sensed (the constrained network, `NEVER` in WGSL).
pub const NEVER: u32 = u32::MAX;

/// The WGSL declarations of this module's constants.
pub fn wgsl_consts() -> String {
    format!(
        "const RANGE_SLACK: f32 = {RANGE_SLACK:?};\nconst MAX_RELAY: u32 = {}u;\nconst NEVER: u32 = {}u;\n",
        crate::params::network::MAX_RELAY,
        NEVER
    )
}
