//! The picture per dimension, behind one trait: [`Drawn`] gives a space's
//! vector type its world box, its camera, its CPU frame and its overlay. The
//! plane's are today's (`Bounds`, `Camera`, [`super::cpu::render_cpu`],
//! [`super::overlay`]: a planar frame is the same code, byte for byte); the
//! space's draw two orthographic views side by side ([`super::view3`],
//! [`super::cpu3`]). Code generic over `V: Drawn` (a run's frames, a figure's
//! panels) fits, shares and draws a camera without naming the dimension.

use glam::{Vec2, Vec3A};

use super::camera::{Bounds, Camera};
use super::view3::{Bounds3, Camera3};
use super::Frame;
use crate::buffers::Element;
use crate::scenario::Scenario;
use crate::space::Vector;
use crate::state::{Agents, Leaders};

/// A space whose states can be drawn.
pub trait Drawn: Vector + Element {
    /// The world box a camera fits (shared by a run's or a panel's frames).
    type Bounds: Copy + Default + PartialEq + std::fmt::Debug + Send + Sync;
    /// The camera of a frame.
    type Camera: Copy + PartialEq + std::fmt::Debug;

    /// What a frame must show of a state: every agent, both leaders and the
    /// target rings (shells in 3-D) where they are drawn.
    fn bounds_of_frame(sc: &Scenario, leaders: &Leaders<Self>, pos: &[Self]) -> Self::Bounds;
    /// The box holding both.
    fn union(a: Self::Bounds, b: Self::Bounds) -> Self::Bounds;
    /// The camera of a `width` x `height` frame: fixed when the scenario
    /// says so, else fitted to `shared` when given, or to the state itself.
    fn camera(
        sc: &Scenario,
        leaders: &Leaders<Self>,
        pos: &[Self],
        shared: Option<&Self::Bounds>,
        width: u32,
        height: u32,
    ) -> Self::Camera;
    /// The frame drawn by the CPU renderer (without the overlay).
    fn render_cpu(sc: &Scenario, agents: &Agents<Self>, leaders: &Leaders<Self>, cam: &Self::Camera) -> Frame;
    /// Adds the border, the step label, the scale bar and the legend (and in
    /// 3-D the views' labels).
    fn overlay(frame: &mut Frame, step: u32, sc: &Scenario, cam: &Self::Camera);
}

impl Drawn for Vec2 {
    type Bounds = Bounds;
    type Camera = Camera;

    fn bounds_of_frame(sc: &Scenario, leaders: &Leaders, pos: &[Vec2]) -> Bounds {
        Bounds::of_frame(sc, leaders, pos)
    }

    fn union(a: Bounds, b: Bounds) -> Bounds {
        a.union(b)
    }

    fn camera(sc: &Scenario, leaders: &Leaders, pos: &[Vec2], shared: Option<&Bounds>, w: u32, h: u32) -> Camera {
        super::frame_camera(sc, leaders, pos, shared, w, h)
    }

    fn render_cpu(sc: &Scenario, agents: &Agents, leaders: &Leaders, cam: &Camera) -> Frame {
        super::cpu::render_cpu(sc, agents, leaders, cam)
    }

    fn overlay(frame: &mut Frame, step: u32, sc: &Scenario, cam: &Camera) {
        super::overlay(frame, step, sc, cam)
    }
}

impl Drawn for Vec3A {
    type Bounds = Bounds3;
    type Camera = Camera3;

    fn bounds_of_frame(sc: &Scenario, leaders: &Leaders<Vec3A>, pos: &[Vec3A]) -> Bounds3 {
        Bounds3::of_frame(sc, leaders, pos)
    }

    fn union(a: Bounds3, b: Bounds3) -> Bounds3 {
        a.union(b)
    }

    fn camera(
        sc: &Scenario,
        leaders: &Leaders<Vec3A>,
        pos: &[Vec3A],
        shared: Option<&Bounds3>,
        w: u32,
        h: u32,
    ) -> Camera3 {
        let b = match shared {
            Some(b) => *b,
            None => Bounds3::of_frame(sc, leaders, pos),
        };
        Camera3::for_frame(sc, &b, w, h)
    }

    fn render_cpu(sc: &Scenario, agents: &Agents<Vec3A>, leaders: &Leaders<Vec3A>, cam: &Camera3) -> Frame {
        super::cpu3::render_cpu_3d(sc, agents, leaders, cam)
    }

    fn overlay(frame: &mut Frame, step: u32, sc: &Scenario, cam: &Camera3) {
        super::cpu3::overlay3(frame, step, sc, cam)
    }
}

/// A state drawn by the CPU renderer with its overlay: the camera fits
/// `shared` when given (a run's or a panel's box), else the state.
pub fn draw_cpu<V: Drawn>(
    sc: &Scenario,
    step: u32,
    agents: &Agents<V>,
    leaders: &Leaders<V>,
    shared: Option<&V::Bounds>,
    (width, height): (u32, u32),
) -> Frame {
    let cam = V::camera(sc, leaders, &agents.pos, shared, width, height);
    let mut frame = V::render_cpu(sc, agents, leaders, &cam);
    V::overlay(&mut frame, step, sc, &cam);
    frame
}
