//! Structs that cross to WGSL, declared once: [`gpu_struct!`] turns a list of
//! fields (name, type, doc) into the `#[repr(C)]` Pod struct with its trailing
//! padding computed, the WGSL `struct` text that the GPU prepends to every
//! shader ([`crate::kernel::params::wgsl_structs`]) and the field list that
//! tests/gpu_layout.rs checks against naga's reflection of that text.
//!
//! The layout rules are WGSL's for the uniform address space (the stricter
//! one; a storage buffer lays the same struct out alike): a `u32`/`f32` aligns
//! to 4, a `vec4` to 16, a struct member and an array to 16, an array's stride
//! is its element's size (a multiple of 16), and a struct's size rounds up to
//! 16. Rust's `repr(C)` puts no padding between fields of these types (their
//! Rust alignment is 4), so a field must already sit at a multiple of its WGSL
//! alignment: a compile-time check names the field that does not (declare it
//! after fields that fill the 16-byte row). The padding at the end is computed.
//!
//! A `vec2<f32>` (`[f32; 2]`) aligns to 8, a `vec4<u32>` (`[u32; 4]`) to 16, a
//! `vec3<f32>` (`[f32; 3]`) to 16 with 12 bytes (a scalar may follow in its row), and
//! an `array<vec3<f32>, N>` is `[glam::Vec3A; N]` (stride 16).
//! A struct of counters that the shaders add to atomically (storage only) is
//! declared `as atomic "Name"`: its `u32` fields are `atomic<u32>` in WGSL and
//! its `[u32; N]` fields `array<atomic<u32>, N>` (stride 4, the storage address
//! space's rule for an array of scalars); it does not nest in other structs.

/// A type with a WGSL twin: its name there and its alignment under the
/// uniform address space's rules.
pub trait Wgsl {
    /// Alignment in bytes.
    const ALIGN: usize;
    /// The WGSL type (`vec4<f32>`, `array<Law, 4>`).
    fn wgsl_type() -> String;
}

/// A type whose WGSL array stride equals its size (a multiple of 16), so that
/// `[T; N]` is `array<T, N>` in the uniform address space.
pub trait WgslElem: Wgsl {}

impl Wgsl for u32 {
    const ALIGN: usize = 4;
    fn wgsl_type() -> String {
        "u32".into()
    }
}

impl Wgsl for i32 {
    const ALIGN: usize = 4;
    fn wgsl_type() -> String {
        "i32".into()
    }
}

impl Wgsl for f32 {
    const ALIGN: usize = 4;
    fn wgsl_type() -> String {
        "f32".into()
    }
}

impl Wgsl for [f32; 2] {
    const ALIGN: usize = 8;
    fn wgsl_type() -> String {
        "vec2<f32>".into()
    }
}

/// A `vec3<f32>` member (16-aligned, 12 bytes: a scalar may follow it in its row).
impl Wgsl for [f32; 3] {
    const ALIGN: usize = 16;
    fn wgsl_type() -> String {
        "vec3<f32>".into()
    }
}

/// A `vec3<f32>` of 16 bytes (its fourth word the padding WGSL gives a
/// `vec3<f32>` array element): the element of `array<vec3<f32>, N>`.
impl Wgsl for glam::Vec3A {
    const ALIGN: usize = 16;
    fn wgsl_type() -> String {
        "vec3<f32>".into()
    }
}
impl WgslElem for glam::Vec3A {}

impl Wgsl for [f32; 4] {
    const ALIGN: usize = 16;
    fn wgsl_type() -> String {
        "vec4<f32>".into()
    }
}
impl WgslElem for [f32; 4] {}

impl Wgsl for [u32; 4] {
    const ALIGN: usize = 16;
    fn wgsl_type() -> String {
        "vec4<u32>".into()
    }
}
impl WgslElem for [u32; 4] {}

impl<T: WgslElem, const N: usize> Wgsl for [T; N] {
    const ALIGN: usize = 16;
    fn wgsl_type() -> String {
        format!("array<{}, {N}>", T::wgsl_type())
    }
}

/// A field type of a struct declared `as atomic` (see the module's docs): its
/// WGSL twin made of atomics, laid out by the storage address space's rules.
pub trait WgslAtomic {
    /// Alignment in bytes.
    const ALIGN: usize;
    /// The WGSL type (`atomic<u32>`, `array<atomic<u32>, 4>`).
    fn wgsl_type() -> String;
}

impl WgslAtomic for u32 {
    const ALIGN: usize = 4;
    fn wgsl_type() -> String {
        "atomic<u32>".into()
    }
}

impl<const N: usize> WgslAtomic for [u32; N] {
    const ALIGN: usize = 4;
    fn wgsl_type() -> String {
        format!("array<atomic<u32>, {N}>")
    }
}

/// Words of padding that round `size` bytes up to a multiple of 16.
pub const fn pad_words(size: usize) -> usize {
    (size.next_multiple_of(16) - size) / 4
}

/// Declares a struct shared with WGSL once (see the module's docs):
///
/// ```text
/// gpu_struct! {
///     /// One Olfati-Saber law.
///     pub struct GpuLaw as "Law" {
///         /// Attraction bound `a`.
///         a: f32,
///         ...
///     }
/// }
/// ```
///
/// gives `GpuLaw` (`#[repr(C)]`, Pod, with a computed `_pad` at the end),
/// `GpuLaw::wgsl_struct()` (the WGSL `struct Law { ... }`) and
/// `GpuLaw::wgsl_fields()` (each field's name and byte offset). A struct of
/// atomic counters is declared `pub struct GpuCounters as atomic "Counters"`.
/// Further derives go in the struct's attributes (`#[derive(Eq)]`).
macro_rules! gpu_struct {
    (
        $(#[$sattr:meta])*
        pub struct $name:ident as atomic $wgsl:literal {
            $( $(#[$fattr:meta])* $field:ident : $ty:ty, )*
        }
    ) => {
        $crate::kernel::wgsl::gpu_struct! {
            @def [$crate::kernel::wgsl::WgslAtomic]
            $(#[$sattr])*
            pub struct $name as $wgsl { $( $(#[$fattr])* $field: $ty, )* }
        }
    };
    (
        $(#[$sattr:meta])*
        pub struct $name:ident as $wgsl:literal {
            $( $(#[$fattr:meta])* $field:ident : $ty:ty, )*
        }
    ) => {
        $crate::kernel::wgsl::gpu_struct! {
            @def [$crate::kernel::wgsl::Wgsl]
            $(#[$sattr])*
            pub struct $name as $wgsl { $( $(#[$fattr])* $field: $ty, )* }
        }

        // A plain struct nests in others and makes arrays (16-byte aligned, size a multiple of 16).
        impl $crate::kernel::wgsl::Wgsl for $name {
            const ALIGN: usize = 16;
            fn wgsl_type() -> String {
                $wgsl.into()
            }
        }
        impl $crate::kernel::wgsl::WgslElem for $name {}
    };
    (
        @def [$tr:path]
        $(#[$sattr:meta])*
        pub struct $name:ident as $wgsl:literal {
            $( $(#[$fattr:meta])* $field:ident : $ty:ty, )*
        }
    ) => {
        $(#[$sattr])*
        #[repr(C)]
        #[derive(Clone, Copy, Debug, Default, PartialEq, bytemuck::Pod, bytemuck::Zeroable)]
        pub struct $name {
            $( $(#[$fattr])* pub $field: $ty, )*
            /// Padding to the WGSL size (a multiple of 16 bytes), computed from the fields.
            pub _pad: [u32; $crate::kernel::wgsl::pad_words(0 $(+ std::mem::size_of::<$ty>())*)],
        }

        // Every field at a multiple of its WGSL alignment (no implicit WGSL padding).
        const _: () = {
            $(
                assert!(
                    std::mem::offset_of!($name, $field) % <$ty as $tr>::ALIGN == 0,
                    concat!(
                        stringify!($name), ".", stringify!($field),
                        " is not at a multiple of its WGSL alignment: declare it after fields that fill the 16-byte row"
                    )
                );
            )*
            assert!(std::mem::size_of::<$name>() % 16 == 0);
        };

        impl $name {
            /// The WGSL twin's name.
            pub const WGSL_NAME: &'static str = $wgsl;

            /// The WGSL declaration of the struct (its padding as `_padN: u32` members).
            pub fn wgsl_struct() -> String {
                let mut s = format!("struct {} {{\n", $wgsl);
                $(
                    s.push_str(&format!("    {}: {},\n", stringify!($field), <$ty as $tr>::wgsl_type()));
                )*
                let pad = (std::mem::size_of::<Self>() - std::mem::offset_of!(Self, _pad)) / 4;
                for i in 0..pad {
                    s.push_str(&format!("    _pad{i}: u32,\n"));
                }
                s.push_str("}\n");
                s
            }

            /// Each field's name and byte offset, in declaration order.
            pub fn wgsl_fields() -> Vec<(&'static str, usize)> {
                vec![$((stringify!($field), std::mem::offset_of!($name, $field))),*]
            }
        }
    };
}
pub(crate) use gpu_struct;
