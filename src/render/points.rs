//! The scenario's points as a 3-D frame reads them: the fixed camera's centre
//! (`render.camera_center`) and the threat groups' waypoints. The only place
//! the renderer reads the scenario's point keys in 3-D: the keys are planar
//! (`[f32; 2]`) until the scenario carries its dimension, and a planar point
//! lies in the plane `z = 0`; when the keys take three components this is
//! the one function to change.

use glam::Vec3A;

use crate::scenario::Scenario;

/// A scenario point as a 3-D point (a planar one at `z = 0`).
fn point3(p: &[f32]) -> Vec3A {
    Vec3A::new(p[0], p[1], p.get(2).copied().unwrap_or(0.0))
}

/// The fixed camera's centre in 3-D, if the scenario fixes one.
pub fn camera_center_3d(sc: &Scenario) -> Option<Vec3A> {
    sc.render.camera_center.as_ref().map(|c| point3(c.as_slice()))
}

/// Each threat group's waypoints in 3-D (every group, used or not, in order).
pub fn waypoints_3d(sc: &Scenario) -> Vec<Vec<Vec3A>> {
    sc.threat_groups().iter().map(|g| g.waypoints.iter().map(|w| point3(w.as_slice())).collect()).collect()
}
