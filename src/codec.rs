//! The little-endian field codec of checkpoints: a [`Writer`] and a
//! bounds-checked [`Reader`] of integers, floats (as their bits), strings and
//! arrays, and the FNV-1a hash of checkpoints and sweeps. Below every module
//! that stores state in a checkpoint.

use glam::Vec2;

/// FNV-1a, 64 bits: the small stable hash of checkpoints (their checksum and
/// scenario identity) and sweeps (what ties a sweep's parts to their origin);
/// not a defence against forgery.
pub fn fnv1a64(bytes: &[u8]) -> u64 {
    bytes.iter().fold(0xcbf2_9ce4_8422_2325u64, |h, &b| (h ^ b as u64).wrapping_mul(0x0000_0100_0000_01b3))
}

/// Little-endian writer of the checkpoint fields.
#[derive(Default)]
pub struct Writer(pub Vec<u8>);

impl Writer {
    /// A u32.
    pub fn u32(&mut self, x: u32) {
        self.0.extend_from_slice(&x.to_le_bytes());
    }
    /// A u64.
    pub fn u64(&mut self, x: u64) {
        self.0.extend_from_slice(&x.to_le_bytes());
    }
    /// An f32, as its bits.
    pub fn f32(&mut self, x: f32) {
        self.u32(x.to_bits());
    }
    /// An f64, as its bits.
    pub fn f64(&mut self, x: f64) {
        self.u64(x.to_bits());
    }
    /// An optional u32 (a flag, then the value).
    pub fn opt_u32(&mut self, x: Option<u32>) {
        self.u32(x.is_some() as u32);
        self.u32(x.unwrap_or(0));
    }
    /// A string (length, then UTF-8 bytes).
    pub fn str(&mut self, s: &str) {
        self.u64(s.len() as u64);
        self.0.extend_from_slice(s.as_bytes());
    }
    /// A slice of u32 (length, then the values).
    pub fn u32s(&mut self, v: &[u32]) {
        self.u64(v.len() as u64);
        v.iter().for_each(|&x| self.u32(x));
    }
    /// A slice of Vec2 (length, then x, y bits).
    pub fn vec2s(&mut self, v: &[Vec2]) {
        self.u64(v.len() as u64);
        for p in v {
            self.f32(p.x);
            self.f32(p.y);
        }
    }
}

/// Little-endian reader of the checkpoint fields; every read is bounds-checked.
pub struct Reader<'a> {
    buf: &'a [u8],
    at: usize,
}

/// Why a checkpoint could not be read (turned into [`crate::Error::Checkpoint`]).
#[derive(Debug)]
pub struct Truncated;

impl<'a> Reader<'a> {
    /// A reader of `buf` from byte `at`.
    pub fn new(buf: &'a [u8], at: usize) -> Self {
        Reader { buf, at }
    }

    /// Whether every byte has been read.
    pub fn at_end(&self) -> bool {
        self.at == self.buf.len()
    }

    fn take(&mut self, n: usize) -> std::result::Result<&'a [u8], Truncated> {
        let end = self.at.checked_add(n).filter(|&e| e <= self.buf.len()).ok_or(Truncated)?;
        let s = &self.buf[self.at..end];
        self.at = end;
        Ok(s)
    }
    /// A u32.
    pub fn u32(&mut self) -> std::result::Result<u32, Truncated> {
        Ok(u32::from_le_bytes(self.take(4)?.try_into().map_err(|_| Truncated)?))
    }
    /// A u64.
    pub fn u64(&mut self) -> std::result::Result<u64, Truncated> {
        Ok(u64::from_le_bytes(self.take(8)?.try_into().map_err(|_| Truncated)?))
    }
    /// An f32.
    pub fn f32(&mut self) -> std::result::Result<f32, Truncated> {
        self.u32().map(f32::from_bits)
    }
    /// An f64.
    pub fn f64(&mut self) -> std::result::Result<f64, Truncated> {
        self.u64().map(f64::from_bits)
    }
    /// An optional u32.
    pub fn opt_u32(&mut self) -> std::result::Result<Option<u32>, Truncated> {
        let some = self.u32()? != 0;
        let x = self.u32()?;
        Ok(some.then_some(x))
    }
    /// A length prefix of elements of `elem` bytes, refused when longer than the bytes left.
    pub fn len(&mut self, elem: usize) -> std::result::Result<usize, Truncated> {
        let n = usize::try_from(self.u64()?).map_err(|_| Truncated)?;
        // A length the rest of the file cannot hold is corruption, not an allocation.
        if n.checked_mul(elem).is_none_or(|b| b > self.buf.len() - self.at) {
            return Err(Truncated);
        }
        Ok(n)
    }
    /// A string.
    pub fn str(&mut self) -> std::result::Result<String, Truncated> {
        let n = self.len(1)?;
        String::from_utf8(self.take(n)?.to_vec()).map_err(|_| Truncated)
    }
    /// A vector of u32.
    pub fn u32s(&mut self) -> std::result::Result<Vec<u32>, Truncated> {
        let n = self.len(4)?;
        (0..n).map(|_| self.u32()).collect()
    }
    /// A vector of Vec2.
    pub fn vec2s(&mut self) -> std::result::Result<Vec<Vec2>, Truncated> {
        let n = self.len(8)?;
        (0..n).map(|_| Ok(Vec2::new(self.f32()?, self.f32()?))).collect()
    }
}
