//! The host stage's readback (`readback`, what the GPU backend waits for once
//! per step), declared once: the slots [`Slot`] in their order, each with its
//! element type and elements per member. Slot `s` holds every member's values
//! back to back (`k` members: `k` times its per-member bytes), after the slots
//! before it; both the writer (`Gpu::Save`, `gpu::step`) and the parser of the
//! readback use [`Slot::range`], and the buffer's size is [`Slot::PER_MEMBER`]
//! per member. `shaders/reduce_threats.wgsl` reads two of them in place (the
//! sums of positions at 0, the clusters' sums after the two sums), which a
//! test pins. The vector slots (the trees' final sums) hold a vector of the
//! GPU's space: `vec2<f32>` in 2-D (the types below), `vec3<f32>` (16 bytes)
//! in 3-D; [`Slot::range_in`] and [`Slot::values_in`] place them per dimension.

use crate::gpu::types::{GpuCounters, GpuSelect};
use crate::kernel::dim::Dim;
use crate::params::MAX_CLUSTERS;
use glam::Vec2;

/// Declares the slots: the enum, their list and their sizes.
macro_rules! slots {
    ($($(#[$doc:meta])* $slot:ident: $t:ty, $per:expr;)*) => {
        /// A region of the host stage's readback (`readback`, one value per member).
        #[derive(Clone, Copy, Debug, PartialEq, Eq)]
        pub enum Slot {
            $($(#[$doc])* $slot,)*
        }

        impl Slot {
            /// The slots, in the readback's order.
            pub const ALL: &'static [Slot] = &[$(Slot::$slot,)*];

            /// Bytes of one element.
            pub const fn elem_bytes(self) -> usize {
                match self {
                    $(Slot::$slot => std::mem::size_of::<$t>(),)*
                }
            }

            /// Elements per member.
            pub const fn per_member(self) -> usize {
                match self {
                    $(Slot::$slot => $per,)*
                }
            }
        }
    };
}

slots! {
    /// The sum of the perceived threats' positions (a tree's final sums).
    SumPos: Vec2, 1;
    /// The sums of `|p - p_c|` and `|p - p_c|^2` (a tree's final sums).
    Spread: Vec2, 1;
    /// The clusters' sums of positions (a front tree's final sums, per lane).
    FrontSums: Vec2, MAX_CLUSTERS;
    /// The clusters' spread sums (a front tree's final sums, per lane).
    FrontSpread: Vec2, MAX_CLUSTERS;
    /// The reduction's counters.
    Counters: GpuCounters, 1;
    /// The previous step's barrier selection state (its consistency flag, per lane).
    Select: GpuSelect, MAX_CLUSTERS;
}

impl Slot {
    /// Bytes of one member's values.
    pub const fn bytes_per_member(self) -> usize {
        self.elem_bytes() * self.per_member()
    }

    /// Whether the slot holds vectors of the space (a tree's final sums).
    pub const fn is_vector(self) -> bool {
        matches!(self, Slot::SumPos | Slot::Spread | Slot::FrontSums | Slot::FrontSpread)
    }

    /// Bytes of one element in dimension `dim`.
    pub const fn elem_bytes_in(self, dim: Dim) -> usize {
        if self.is_vector() {
            dim.vector_bytes()
        } else {
            self.elem_bytes()
        }
    }

    /// Bytes of one member's values in dimension `dim`.
    pub const fn bytes_per_member_in(self, dim: Dim) -> usize {
        self.elem_bytes_in(dim) * self.per_member()
    }

    /// Bytes of the readback per member in dimension `dim`.
    pub const fn per_member_in(dim: Dim) -> usize {
        let (mut sum, mut i) = (0, 0);
        while i < Slot::ALL.len() {
            sum += Slot::ALL[i].bytes_per_member_in(dim);
            i += 1;
        }
        sum
    }

    /// Where the slot lies in the readback of `members` members in dimension
    /// `dim`: (byte offset, bytes).
    pub fn range_in(self, dim: Dim, members: usize) -> (u64, u64) {
        let before: usize = Slot::ALL.iter().take_while(|&&s| s != self).map(|s| s.bytes_per_member_in(dim)).sum();
        ((before * members) as u64, (self.bytes_per_member_in(dim) * members) as u64)
    }

    /// The slot's values in a readback `raw` of `members` members in dimension
    /// `dim` (`T` of the slot's element bytes there: `None` otherwise, or when
    /// `raw` is short).
    pub fn values_in<T: bytemuck::Pod>(self, dim: Dim, raw: &[u8], members: usize) -> Option<&[T]> {
        let (at, bytes) = self.range_in(dim, members);
        let part = raw.get(at as usize..(at + bytes) as usize)?;
        (std::mem::size_of::<T>() == self.elem_bytes_in(dim)).then(|| bytemuck::try_cast_slice(part).ok()).flatten()
    }

    /// Bytes of the readback per member: every slot's.
    pub const PER_MEMBER: usize = {
        let (mut sum, mut i) = (0, 0);
        while i < Slot::ALL.len() {
            sum += Slot::ALL[i].bytes_per_member();
            i += 1;
        }
        sum
    };

    /// Where the slot lies in the readback of `members` members: (byte offset, bytes).
    pub fn range(self, members: usize) -> (u64, u64) {
        let before: usize = Slot::ALL.iter().take_while(|&&s| s != self).map(|s| s.bytes_per_member()).sum();
        ((before * members) as u64, (self.bytes_per_member() * members) as u64)
    }

    /// The slot's values in a readback `raw` of `members` members (`T` must be
    /// the slot's element type: `None` otherwise, or when `raw` is short).
    pub fn values<T: bytemuck::Pod>(self, raw: &[u8], members: usize) -> Option<&[T]> {
        let (at, bytes) = self.range(members);
        let part = raw.get(at as usize..(at + bytes) as usize)?;
        (std::mem::size_of::<T>() == self.elem_bytes()).then(|| bytemuck::try_cast_slice(part).ok()).flatten()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_layout_is_what_the_shader_reads() {
        // 8 + 8 + 2 * 8 * 4 lanes + 48 (counters: 12 atomic words) + 32 * 4 lanes.
        assert_eq!(Slot::PER_MEMBER, 8 + 8 + 2 * 8 * MAX_CLUSTERS + 48 + 32 * MAX_CLUSTERS);
        for k in [1usize, 3] {
            // reduce_threats.wgsl: `readback[m]` is member m's sum of positions, and
            // `readback[2 * n_members + MAX_CLUSTERS * m + lane]` its clusters' sums.
            assert_eq!(Slot::SumPos.range(k), (0, 8 * k as u64));
            assert_eq!(Slot::FrontSums.range(k).0, (2 * k * 8) as u64);
            // The slots tile the readback without gaps.
            let mut at = 0;
            for &s in Slot::ALL {
                let (o, b) = s.range(k);
                assert_eq!(o, at, "{s:?}");
                at += b;
            }
            assert_eq!(at, (Slot::PER_MEMBER * k) as u64);
        }
    }

    #[test]
    fn the_3d_layout_holds_vec3_sums_at_the_same_indices() {
        // 16-byte vectors: reduce_threats.wgsl's indices (in vectors) are unchanged.
        let d = Dim::Three;
        assert_eq!(Slot::per_member_in(d), 16 + 16 + 2 * 16 * MAX_CLUSTERS + 48 + 32 * MAX_CLUSTERS);
        assert_eq!(Slot::per_member_in(Dim::Two), Slot::PER_MEMBER);
        for k in [1usize, 3] {
            assert_eq!(Slot::SumPos.range_in(d, k), (0, 16 * k as u64));
            assert_eq!(Slot::FrontSums.range_in(d, k).0, (2 * k * 16) as u64);
            for &s in Slot::ALL {
                assert_eq!(s.range_in(Dim::Two, k), s.range(k), "{s:?}");
            }
        }
        let raw = vec![0u8; Slot::per_member_in(d) * 2];
        assert_eq!(Slot::FrontSums.values_in::<glam::Vec3A>(d, &raw, 2).map(<[_]>::len), Some(2 * MAX_CLUSTERS));
        assert!(Slot::FrontSums.values_in::<Vec2>(d, &raw, 2).is_none());
    }

    #[test]
    fn values_check_the_element_type() {
        let raw = vec![0u8; Slot::PER_MEMBER * 2];
        assert_eq!(Slot::Counters.values::<GpuCounters>(&raw, 2).map(<[_]>::len), Some(2));
        assert_eq!(Slot::FrontSums.values::<Vec2>(&raw, 2).map(<[_]>::len), Some(2 * MAX_CLUSTERS));
        assert!(Slot::Counters.values::<Vec2>(&raw, 2).is_none());
        assert!(Slot::Select.values::<GpuSelect>(&raw[..100], 2).is_none());
    }
}
