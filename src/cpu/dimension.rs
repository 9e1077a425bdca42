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
//! (the component perpendicular to the threat axis; bins on the sphere) are
//! model definitions of the 3-D issue, which implements [`Model`] for
//! `glam::Vec3A`.

use glam::Vec2;

use crate::buffers::Element;
use crate::cpu::reduce_threats::cluster::{azimuth_clusters, Clusters};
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
