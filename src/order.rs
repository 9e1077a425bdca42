//! Total-order keys of floats: `u32` keys whose unsigned order is the order
//! of `f32::total_cmp`, and an O(n) sort of floats on them. Barrier selection
//! ranks alignments by these keys, the metrics sort azimuths with them, and
//! the shaders' `order_key` (shaders/common.wgsl) is the same map.

/// Maps an `f32` to a `u32` whose unsigned order is `f32::total_cmp`'s order
/// (for non-NaN values, the float order).
#[inline]
pub fn order_key(x: f32) -> u32 {
    let b = x.to_bits();
    if b & 0x8000_0000 != 0 {
        !b
    } else {
        b | 0x8000_0000
    }
}

/// Inverse of [`order_key`].
#[inline]
pub fn from_order_key(k: u32) -> f32 {
    f32::from_bits(if k & 0x8000_0000 != 0 { k & 0x7fff_ffff } else { !k })
}

/// Sorts `v` by `f32::total_cmp` (LSD radix sort, 11 bits per pass, on the
/// total-order keys; `tmp` has the length of `v`). Elements that compare equal
/// under `total_cmp` have the same bits, so this is the one sorted sequence
/// that any sort gives, in O(n) instead of O(n log n).
pub fn sort_total(v: &mut [f32], tmp: &mut [f32]) {
    if v.len() < 512 {
        v.sort_unstable_by(f32::total_cmp);
        return;
    }
    let keys: &mut [u32] = bytemuck::cast_slice_mut(v);
    let other: &mut [u32] = bytemuck::cast_slice_mut(tmp);
    for k in keys.iter_mut() {
        *k = order_key(f32::from_bits(*k));
    }
    let (mut src, mut dst) = (keys, other);
    for shift in [0u32, 11, 22] {
        let mut count = [0u32; 2048];
        for &k in src.iter() {
            count[((k >> shift) & 0x7ff) as usize] += 1;
        }
        let mut acc = 0;
        for c in count.iter_mut() {
            let n = *c;
            *c = acc;
            acc += n;
        }
        for &k in src.iter() {
            let b = &mut count[((k >> shift) & 0x7ff) as usize];
            dst[*b as usize] = k;
            *b += 1;
        }
        std::mem::swap(&mut src, &mut dst);
    }
    // Three passes: the sorted keys are in `tmp`; decode them into `v`.
    for (o, &k) in dst.iter_mut().zip(src.iter()) {
        *o = from_order_key(k).to_bits();
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn radix_sort_equals_total_cmp_sort() {
        let mut x = 7u32;
        let mut v: Vec<f32> = (0..5000)
            .map(|i| {
                x = crate::rng::mix32(x.wrapping_add(i));
                match i % 50 {
                    0 => f32::NAN,
                    1 => -0.0,
                    2 => 0.0,
                    3 => f32::INFINITY,
                    4 => -f32::NAN,
                    5 => f32::from_bits(x),
                    _ => (x as f32 / u32::MAX as f32 - 0.5) * 7.0,
                }
            })
            .collect();
        v[10] = v[11];
        let mut want = v.clone();
        want.sort_unstable_by(f32::total_cmp);
        let mut tmp = vec![0.0; v.len()];
        sort_total(&mut v, &mut tmp);
        let bits = |v: &[f32]| v.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
        assert_eq!(bits(&v), bits(&want));
    }
}
