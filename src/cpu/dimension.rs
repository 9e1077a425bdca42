//! The model's definitions that depend on the dimension of its space, as the
//! step's passes use them: [`Model`] is implemented by the vector type of a
//! space (`Vec2` here). The passes, the kernels, the grid and the state are
//! generic over it and monomorphised, so each dimension's step is its own
//! code, with no cost in 2-D. Everything else the model defines is
//! dimension-free (radial units, the skin potential, the pair forces, the
//! Olfati-Saber flock, the reductions, the alignment of the barrier
//! selection) and is written once over [`Vector`].
//!
//! Two definitions are planar by nature: the barrier's tangential push (the
//! tangent of a circle) and the clustered analysis' azimuth bins (the circle
//! of directions about the defended point, cut at its gaps). Their 3-D forms
//! (`glam::Vec3A`), each reducing to the planar one in the plane:
//!
//! - the push is along the great circle from the unit's direction `r_hat`
//!   toward the threat direction `d_threat`: `t = d - (d . r) r`, normalised
//!   (zero on the threat axis). In the plane `t` is `r_hat` turned by 90
//!   degrees with the sign of `t_hat . d_threat`, the planar rule; units slide
//!   toward the threat axis in every dimension.
//! - the bins are an equal-area partition of the sphere of directions, as
//!   wide as the planar bins, cut by the same gap rule
//!   ([`crate::cpu::reduce_threats::sphere`]).
//!
//! The runners instantiate the plane only so far; the 3-D step is built on
//! these by the 3-D issue.

use glam::{Vec2, Vec3A};

use crate::buffers::Element;
use crate::cpu::reduce_threats::cluster::{azimuth_clusters, Clusters};
use crate::cpu::reduce_threats::sphere::sphere_clusters;
use crate::space::Vector;

/// The dimension-dependent definitions of the model, for the space of `Self`.
pub trait Model: Vector + Element {
    /// The barrier's tangential push on a unit at radial direction `r_hat`
    /// from the defended point, for a threat in direction `d_threat`
    /// (MODEL.md 3.3).
    fn tangential_force(r_hat: Self, d_threat: Self, f_tan: f32, sigma_strength: f32) -> Self;

    /// The clustered analysis' clusters of the perceived threats (`sensed`
    /// among agents `n_defense..`) by their direction from `q_d`, cut at gaps
    /// of at least `gap` empty bins, at most `max` of them; `of` gets every
    /// agent's cluster (`NO_CLUSTER` for all but the perceived threats).
    fn front_clusters(
        pos: &[Self],
        sensed: &[u32],
        n_defense: usize,
        q_d: Self,
        gap_max: (u32, u32),
        of: &mut Vec<u32>,
    ) -> Clusters;
}

/// The plane: the tangent is `r_hat` turned by +90 degrees; the bins are
/// azimuths.
impl Model for Vec2 {
    #[inline]
    fn tangential_force(r_hat: Vec2, d_threat: Vec2, f_tan: f32, sigma_strength: f32) -> Vec2 {
        crate::model::tangential_force(r_hat, d_threat, f_tan, sigma_strength)
    }

    fn front_clusters(
        pos: &[Vec2],
        sensed: &[u32],
        n_defense: usize,
        q_d: Vec2,
        gap_max: (u32, u32),
        of: &mut Vec<u32>,
    ) -> Clusters {
        azimuth_clusters(pos, sensed, n_defense, q_d, gap_max, of)
    }
}

/// Space: the push along the great circle toward the threat axis; the bins
/// on the sphere.
impl Model for Vec3A {
    #[inline]
    fn tangential_force(r_hat: Vec3A, d_threat: Vec3A, f_tan: f32, sigma_strength: f32) -> Vec3A {
        let t = d_threat - r_hat * r_hat.dot(d_threat);
        let len = t.length();
        if len > 0.0 {
            t * (f_tan * sigma_strength / len)
        } else {
            Vec3A::ZERO
        }
    }

    fn front_clusters(
        pos: &[Vec3A],
        sensed: &[u32],
        n_defense: usize,
        q_d: Vec3A,
        gap_max: (u32, u32),
        of: &mut Vec<u32>,
    ) -> Clusters {
        sphere_clusters(pos, sensed, n_defense, q_d, gap_max, of)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_push_in_space_reduces_to_the_planar_push() {
        // In the plane z = 0 the 3-D push equals the planar one to rounding: a
        // normalisation replaces the sign. `t = d - (d . r) r` carries an
        // absolute rounding error of a few f32 epsilons (unit inputs), so its
        // direction is off by about that over `|t| = |sin(r, d)|`: the bound
        // is 8 epsilon / |t| of F_tan sigma (large only next to the axis, where
        // the push flips sign in both forms).
        let (f_tan, sigma) = (12.0, 1.3);
        for k in 0..72 {
            let a = (k as f32 * 5.0 + 0.7).to_radians();
            let r = Vec2::new(a.cos(), a.sin());
            for d_deg in [0.0f32, 33.0, 90.0, 181.0, 270.0] {
                let d = Vec2::new(d_deg.to_radians().cos(), d_deg.to_radians().sin());
                let planar = <Vec2 as Model>::tangential_force(r, d, f_tan, sigma);
                let space =
                    <Vec3A as Model>::tangential_force(r.extend(0.0).into(), d.extend(0.0).into(), f_tan, sigma);
                assert_eq!(space.z, 0.0);
                let sin = r.perp_dot(d).abs();
                let bound = 8.0 * f32::EPSILON / sin * f_tan * sigma;
                assert!((Vec2::new(space.x, space.y) - planar).length() <= bound, "r {r}, d {d}");
            }
        }
        // Off the plane: a unit on the equator, the threat at the north pole:
        // pushed straight north with magnitude F_tan sigma; on the axis, none.
        let up = <Vec3A as Model>::tangential_force(Vec3A::X, Vec3A::Z, f_tan, sigma);
        assert_eq!(up, Vec3A::Z * (f_tan * sigma));
        assert_eq!(<Vec3A as Model>::tangential_force(Vec3A::Z, Vec3A::Z, f_tan, sigma), Vec3A::ZERO);
    }
}
