//! The neighbour grid's hashed-table element per dimension ([`Entry`]): an
//! agent's id, group, cell and position, laid out as the WGSL `GridEntry` of
//! that dimension (the GPU builds the same table), with accessors so that the
//! grid's generic code reads the cell as the dimension's cell type and the
//! position as its vector.

use std::fmt::Debug;

use bytemuck::{Pod, Zeroable};
use glam::{IVec2, IVec3, Vec2, Vec3, Vec3A};

use super::Vector;

/// An element of the hashed grid table of vector type `V` (the WGSL
/// `GridEntry` of that dimension): an agent's id, group, cell and position.
pub trait Entry<V: Vector>: Pod + Default + Debug + PartialEq + Send + Sync {
    /// The entry of agent `id` of group `group` in cell `cell` at `pos`.
    fn new(id: u32, group: u32, cell: V::Cell, pos: V) -> Self;
    /// Agent id.
    fn id(&self) -> u32;
    /// Sets the agent id (renumbering).
    fn set_id(&mut self, id: u32);
    /// Group: 0 defense, 1 threat.
    fn group(&self) -> u32;
    /// Integer cell coordinates.
    fn cell(&self) -> V::Cell;
    /// Position.
    fn pos(&self) -> V;
}

/// One agent in cell order, 2-D: its id, cell and position (the WGSL
/// `GridEntry`, 24 B).
#[repr(C)]
#[derive(Clone, Copy, Debug, Default, PartialEq, Pod, Zeroable)]
pub struct GridEntry {
    /// Agent id.
    pub id: u32,
    /// Group: 0 defense, 1 threat.
    pub group: u32,
    /// Integer cell coordinates.
    pub cell: IVec2,
    /// Position.
    pub pos: Vec2,
}
const _: () = assert!(std::mem::size_of::<GridEntry>() == 24);

impl Entry<Vec2> for GridEntry {
    #[inline]
    fn new(id: u32, group: u32, cell: IVec2, pos: Vec2) -> Self {
        GridEntry { id, group, cell, pos }
    }
    #[inline]
    fn id(&self) -> u32 {
        self.id
    }
    #[inline]
    fn set_id(&mut self, id: u32) {
        self.id = id;
    }
    #[inline]
    fn group(&self) -> u32 {
        self.group
    }
    #[inline]
    fn cell(&self) -> IVec2 {
        self.cell
    }
    #[inline]
    fn pos(&self) -> Vec2 {
        self.pos
    }
}

/// One agent in cell order, 3-D (the WGSL `GridEntry` of 3-D, 32 B: `cell`
/// at 0, `id` at 12, `pos` at 16, `group` at 28; no padding).
#[repr(C)]
#[derive(Clone, Copy, Debug, Default, PartialEq, Pod, Zeroable)]
pub struct GridEntry3 {
    /// Integer cell coordinates.
    pub cell: IVec3,
    /// Agent id.
    pub id: u32,
    /// Position (three packed `f32`; [`Entry::pos`] gives the `Vec3A`).
    pub pos: Vec3,
    /// Group: 0 defense, 1 threat.
    pub group: u32,
}
const _: () = {
    assert!(std::mem::size_of::<GridEntry3>() == 32);
    assert!(std::mem::offset_of!(GridEntry3, cell) == 0);
    assert!(std::mem::offset_of!(GridEntry3, id) == 12);
    assert!(std::mem::offset_of!(GridEntry3, pos) == 16);
    assert!(std::mem::offset_of!(GridEntry3, group) == 28);
};

impl Entry<Vec3A> for GridEntry3 {
    #[inline]
    fn new(id: u32, group: u32, cell: IVec3, pos: Vec3A) -> Self {
        GridEntry3 { cell, id, pos: pos.into(), group }
    }
    #[inline]
    fn id(&self) -> u32 {
        self.id
    }
    #[inline]
    fn set_id(&mut self, id: u32) {
        self.id = id;
    }
    #[inline]
    fn group(&self) -> u32 {
        self.group
    }
    #[inline]
    fn cell(&self) -> IVec3 {
        self.cell
    }
    #[inline]
    fn pos(&self) -> Vec3A {
        self.pos.into()
    }
}
