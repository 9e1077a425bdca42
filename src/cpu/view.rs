//! What every CPU pass kernel reads: the member's parameters (the WGSL
//! `Params`), the agents' state at the start of the step and the grid (the
//! kernels' read-only inputs, the twin of a shader's read bindings).
//!
//! Generic over the dimension's vector `V` (`Vec2` by default), the leaders
//! included.

use glam::Vec2;

use crate::cpu::build_grid::{ById, Grid};
use crate::kernel::params::GpuParams;
use crate::space::Vector;
use crate::state::Leaders;

/// Read-only inputs of a step's kernels, in the space of vector `V`.
pub struct View<'a, V: Vector = Vec2> {
    /// The parameters (the WGSL `Params`, one translation of the scenario).
    pub p: &'a GpuParams,
    /// Positions at the start of the step.
    pub pos: &'a [V],
    /// Velocities at the start of the step.
    pub vel: &'a [V],
    /// Classes.
    pub class: &'a [u32],
    /// Number of defense agents.
    pub n_defense: usize,
    /// The grid built from `pos`.
    pub grid: &'a Grid<V>,
    /// Leaders at the start of the step.
    pub leaders: Leaders<V>,
}

impl<'a, V: Vector> View<'a, V> {
    /// The per-agent arrays a neighbour-list query reads.
    #[inline]
    pub fn by_id(&self) -> ById<'a, V> {
        ById { pos: self.pos, vel: self.vel, class: self.class }
    }
}
