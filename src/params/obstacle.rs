//! Obstacles (issue 22): the `[[obstacles]]` tables, one per obstacle (its
//! `shape` and that shape's keys), and the `[obstacle]` table of the
//! beta-agents' force (Olfati-Saber 2006, algorithm 3) that both groups feel
//! near an obstacle's surface. Plain parameters: the flattening into the
//! kernels' format is `crate::obstacle`'s, the checks across keys (a shape's
//! keys, convexity, the dimension) `crate::scenario`'s.

use serde::{Deserialize, Serialize};

use super::decl::param_table;
use super::Point;

/// The shape of an obstacle (`shape` of an `[[obstacles]]` table).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "snake_case")]
pub enum Shape {
    /// A disc (`center`, `radius`); a ball in 3-D.
    #[default]
    Disc,
    /// A wall between two points (`a`, `b`), 2-D only.
    Segment,
    /// A convex polygon (`vertices`, in either orientation), 2-D only.
    Polygon,
    /// An axis-aligned box (`min`, `max`): a rectangle in 2-D.
    Box,
}

impl Shape {
    /// Its name as the scenario writes it.
    pub fn name(self) -> &'static str {
        match self {
            Shape::Disc => "disc",
            Shape::Segment => "segment",
            Shape::Polygon => "polygon",
            Shape::Box => "box",
        }
    }

    /// The keys it takes besides `shape`.
    pub fn keys(self) -> &'static [&'static str] {
        match self {
            Shape::Disc => &["center", "radius"],
            Shape::Segment => &["a", "b"],
            Shape::Polygon => &["vertices"],
            Shape::Box => &["min", "max"],
        }
    }

    /// Whether it exists in 3-D (discs are balls there; boxes are boxes).
    pub fn in_space(self) -> bool {
        matches!(self, Shape::Disc | Shape::Box)
    }
}

param_table! {
    /// One obstacle (an `[[obstacles]]` table): its shape and that shape's
    /// keys; the other keys stay absent (a written scenario keeps only them).
    #[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
    #[serde(default, deny_unknown_fields)]
    pub struct ObstacleParams [o] {
        shape: Shape = Shape::Disc, any, "", extension, "`\"disc\"` (`center`, `radius`; a ball where `dim = 3`), `\"segment\"` (a wall `a`-`b`, 2-D only), `\"polygon\"` (convex `vertices`, 2-D only) or `\"box\"` (axis-aligned `min`, `max`)";
        #[serde(skip_serializing_if = "Option::is_none")]
        center: Option<Point> = None, real(> -1e7, < 1e7), "length", extension, "Disc (ball): its centre (`dim` components)";
        #[serde(skip_serializing_if = "Option::is_none")]
        radius: Option<f32> = None, real(> 0.0, < 1e7), "length", extension, "Disc (ball): its radius";
        #[serde(skip_serializing_if = "Option::is_none")]
        a: Option<Point> = None, real(> -1e7, < 1e7), "length", extension, "Segment: one end `[x, y]`";
        #[serde(skip_serializing_if = "Option::is_none")]
        b: Option<Point> = None, real(> -1e7, < 1e7), "length", extension, "Segment: the other end `[x, y]`";
        #[serde(skip_serializing_if = "Option::is_none")]
        vertices: Option<Vec<Point>> = None, real(> -1e7, < 1e7), "length", extension, "Polygon: its vertices `[[x, y], ...]` in order around it (either way), at least 3, strictly convex";
        #[serde(skip_serializing_if = "Option::is_none")]
        min: Option<Point> = None, real(> -1e7, < 1e7), "length", extension, "Box: its lowest corner (`dim` components)";
        #[serde(skip_serializing_if = "Option::is_none")]
        max: Option<Point> = None, real(> -1e7, < 1e7), "length", extension, "Box: its highest corner, above `min` in every component";
    }
}

impl ObstacleParams {
    /// A disc (ball) about `center`.
    pub fn disc(center: Point, radius: f32) -> Self {
        ObstacleParams { shape: Shape::Disc, center: Some(center), radius: Some(radius), ..Self::default() }
    }

    /// A wall from `a` to `b`.
    pub fn segment(a: Point, b: Point) -> Self {
        ObstacleParams { shape: Shape::Segment, a: Some(a), b: Some(b), ..Self::default() }
    }

    /// A convex polygon.
    pub fn polygon(vertices: Vec<Point>) -> Self {
        ObstacleParams { shape: Shape::Polygon, vertices: Some(vertices), ..Self::default() }
    }

    /// An axis-aligned box.
    pub fn cuboid(min: Point, max: Point) -> Self {
        ObstacleParams { shape: Shape::Box, min: Some(min), max: Some(max), ..Self::default() }
    }

    /// The keys written besides `shape`, by name.
    pub fn written(&self) -> Vec<&'static str> {
        let all: [(&str, bool); 7] = [
            ("center", self.center.is_some()),
            ("radius", self.radius.is_some()),
            ("a", self.a.is_some()),
            ("b", self.b.is_some()),
            ("vertices", self.vertices.is_some()),
            ("min", self.min.is_some()),
            ("max", self.max.is_some()),
        ];
        all.iter().filter(|k| k.1).map(|k| k.0).collect()
    }

    /// The obstacle scaled by `s` about `c` (every point moved to `c + s (p - c)`,
    /// the radius times `s`): `--scale`'s constant-density picture.
    pub fn scale_about(&mut self, c: &Point, s: f32) {
        let singles = [&mut self.center, &mut self.a, &mut self.b, &mut self.min, &mut self.max];
        for p in singles.into_iter().flatten().chain(self.vertices.iter_mut().flatten()) {
            for i in 0..p.dim() {
                p[i] = c[i] + (p[i] - c[i]) * s;
            }
        }
        if let Some(r) = &mut self.radius {
            *r *= s;
        }
    }

    /// Every point it holds.
    pub fn points(&self) -> impl Iterator<Item = &Point> {
        let singles = [&self.center, &self.a, &self.b, &self.min, &self.max];
        singles.into_iter().flatten().chain(self.vertices.iter().flatten())
    }
}

param_table! {
    /// The beta-agents' force (Olfati-Saber 2006, algorithm 3; `[obstacle]`):
    /// the closest point of a nearby obstacle's surface acts on an agent of
    /// either group as a virtual neighbour, `u_beta = c1 phi_beta(|q_hat - q|_sigma)
    /// n_hat + c2 b(q) (p_hat - p)`, repulsive only. Ranges are Euclidean (their
    /// sigma-norms are what the law reads); see docs/model.md, "Obstacles (issue 22)".
    #[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
    #[serde(default, deny_unknown_fields)]
    pub struct BetaParams [o] kernel(obstacle_kernel) {
        c1: f32 = 20.0, real(>= 0.0, <= 1e4), "", extension, "Position gain `c1_beta` of the repulsion from the surface (per unit mass; at most `2 c1` at the surface)" => kernel as beta_c1;
        c2: f32 = 2.0, real(>= 0.0, <= 1e4), "1 / time", extension, "Velocity gain `c2_beta`: damps the velocity along the surface's normal (`p_hat - p`)" => kernel as beta_c2;
        d_beta: f32 = 4.0, real(> 0.0, < 1e6), "length", extension, "Distance `d'` from the surface beyond which the force vanishes (`d_beta = |d'|_sigma`)" => kernel as beta_d;
        r_beta: f32 = 6.0, real(>= o.d_beta, < 1e6), "length", extension, "Range `r'`: the obstacles whose surface lies within it are an agent's beta-neighbours (the index's query radius)" => kernel as beta_r;
        h: f32 = 0.2, real(>= 0.0, < 1.0), "", extension, "Bump-function parameter `h` of `rho_h(z / d_beta)`" => kernel as beta_h;
        eps: f32 = 0.1, real(> 0.0, < 1.0), "", extension, "Sigma-norm parameter `eps` of the beta terms" => kernel as beta_eps;
    }
}

impl BetaParams {
    /// Whether every value is the default (the table is then left out of a written scenario).
    pub fn is_default(&self) -> bool {
        *self == BetaParams::default()
    }
}
