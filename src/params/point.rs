//! A point (or vector) of a scenario: `[x, y]` in the plane, `[x, y, z]` in
//! space (the scenario's `dim`). It is written as the array of its components,
//! so a 2-D scenario reads and writes exactly as before; the loader refuses a
//! point whose number of components is not the scenario's dimension, naming
//! the key (src/scenario/load.rs).

use std::fmt;

use serde::de::{self, SeqAccess, Visitor};
use serde::ser::SerializeSeq;
use serde::{Deserialize, Deserializer, Serialize, Serializer};

use super::decl::{Checked, Reals};
use crate::space::Vector;

/// A point of the scenario's space: 2 or 3 components (unused ones 0).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Point {
    c: [f32; 3],
    n: u8,
}

impl Point {
    /// The planar point `[x, y]`.
    pub const fn xy(x: f32, y: f32) -> Point {
        Point { c: [x, y, 0.0], n: 2 }
    }

    /// The point `[x, y, z]` of space.
    pub const fn xyz(x: f32, y: f32, z: f32) -> Point {
        Point { c: [x, y, z], n: 3 }
    }

    /// Number of components written (2 or 3).
    pub fn dim(&self) -> usize {
        self.n as usize
    }

    /// The components written.
    pub fn as_slice(&self) -> &[f32] {
        &self.c[..self.n as usize]
    }

    /// The components written, mutable.
    pub fn as_mut_slice(&mut self) -> &mut [f32] {
        &mut self.c[..self.n as usize]
    }

    /// All three components (a planar point has `z = 0`).
    pub fn xyz_array(&self) -> [f32; 3] {
        self.c
    }

    /// The point as a vector of space `V`: its first `V::DIM` components (a
    /// planar point lifted to space has `z = 0`).
    pub fn to<V: Vector>(&self) -> V {
        V::from_slice(&self.c[..V::DIM])
    }

    /// The point of vector `v` (`V::DIM` components).
    pub fn of<V: Vector>(v: V) -> Point {
        let mut c = [0.0; 3];
        for (i, x) in c.iter_mut().enumerate().take(V::DIM) {
            *x = v.component(i);
        }
        Point { c, n: V::DIM as u8 }
    }

    /// The same point with `n` components (dropping `z`, or adding `z = 0`).
    pub fn with_dim(mut self, n: usize) -> Point {
        assert!(n == 2 || n == 3, "a point has 2 or 3 components");
        if n == 2 {
            self.c[2] = 0.0;
        }
        self.n = n as u8;
        self
    }
}

impl From<[f32; 2]> for Point {
    fn from(p: [f32; 2]) -> Point {
        Point::xy(p[0], p[1])
    }
}

impl From<[f32; 3]> for Point {
    fn from(p: [f32; 3]) -> Point {
        Point::xyz(p[0], p[1], p[2])
    }
}

/// A point's first two components (a planar scenario's point).
impl From<Point> for glam::Vec2 {
    fn from(p: Point) -> glam::Vec2 {
        p.to()
    }
}

/// A point's three components (`z = 0` for a planar one).
impl From<Point> for glam::Vec3A {
    fn from(p: Point) -> glam::Vec3A {
        glam::Vec3A::from_array(p.xyz_array())
    }
}

impl std::ops::Index<usize> for Point {
    type Output = f32;
    fn index(&self, i: usize) -> &f32 {
        &self.as_slice()[i]
    }
}

impl std::ops::IndexMut<usize> for Point {
    fn index_mut(&mut self, i: usize) -> &mut f32 {
        &mut self.as_mut_slice()[i]
    }
}

impl Reals for Point {
    fn each_real(&self, key: &str, f: &mut dyn FnMut(&str, f32) -> Checked) -> Checked {
        self.as_slice().each_real(key, f)
    }
}

impl Serialize for Point {
    fn serialize<S: Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        let mut seq = s.serialize_seq(Some(self.dim()))?;
        for x in self.as_slice() {
            seq.serialize_element(x)?;
        }
        seq.end()
    }
}

impl<'de> Deserialize<'de> for Point {
    fn deserialize<D: Deserializer<'de>>(d: D) -> Result<Point, D::Error> {
        struct Components;
        impl<'de> Visitor<'de> for Components {
            type Value = Point;
            fn expecting(&self, f: &mut fmt::Formatter) -> fmt::Result {
                f.write_str("a point [x, y] or [x, y, z]")
            }
            fn visit_seq<A: SeqAccess<'de>>(self, mut seq: A) -> Result<Point, A::Error> {
                let mut c = [0.0f32; 3];
                let mut n = 0;
                while let Some(x) = seq.next_element::<f32>()? {
                    if n == 3 {
                        return Err(de::Error::invalid_length(4, &self));
                    }
                    c[n] = x;
                    n += 1;
                }
                if n < 2 {
                    return Err(de::Error::invalid_length(n, &self));
                }
                Ok(Point { c, n: n as u8 })
            }
        }
        d.deserialize_seq(Components)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use glam::{Vec2, Vec3A};

    #[test]
    fn a_point_reads_and_writes_its_components() {
        let p: Point = serde_json::from_str("[1.5, -2]").unwrap();
        assert_eq!(p, Point::xy(1.5, -2.0));
        assert_eq!(serde_json::to_string(&p).unwrap(), "[1.5,-2.0]");
        let q: Point = serde_json::from_str("[1, 2, 3]").unwrap();
        assert_eq!((q.dim(), q.to::<Vec3A>()), (3, Vec3A::new(1.0, 2.0, 3.0)));
        assert_eq!(p.to::<Vec3A>(), Vec3A::new(1.5, -2.0, 0.0));
        assert_eq!(q.to::<Vec2>(), Vec2::new(1.0, 2.0));
        assert_eq!(Point::of(Vec3A::new(4.0, 5.0, 6.0)), Point::xyz(4.0, 5.0, 6.0));
        assert!(serde_json::from_str::<Point>("[1]").is_err());
        assert!(serde_json::from_str::<Point>("[1, 2, 3, 4]").is_err());
    }
}
