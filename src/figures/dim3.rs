//! The 3-D figures of `skinswarm figures` (issue 21): the snapshot panels of
//! simulations 1 and 3 in 3-D (`layering_3d`, `barrier_3d` at the paper's
//! steps, each frame the top and side views of [`crate::render::view3`]) and
//! the 3-D symmetry indices, drawn from recorded 3-D states and metric rows.
//! Every frame of a panel shares ONE camera: the box of every agent, both
//! leaders and the target shells at every recorded step ([`panel_bounds_3d`]),
//! as the planar panels share theirs. The frames go in a grid of
//! [`PANEL_COLS`] columns (a 3-D frame is two views wide), in step order.
//!
//! The runner calls [`panels_3d`] with the states it recorded at
//! [`FIGURES_3D`]'s steps (`Agents<Vec3A>`, `Leaders<Vec3A>`) and
//! [`crate::plots::plot_symmetry_3d`] with the run's metric rows; the files
//! are [`figure_3d_outputs`].

use std::path::Path;

use glam::Vec3A;

use crate::error::Result;
use crate::gpu::render::GpuFrames3;
use crate::render::dim::Drawn;
use crate::render::view3::{Bounds3, Camera3};
use crate::render::Frame;
use crate::scenario::Scenario;
use crate::state::{Agents, Leaders};

/// Columns of a 3-D panel's grid.
pub const PANEL_COLS: usize = 2;

/// One recorded 3-D state: (step, agents, leaders).
pub type State3 = (u32, Agents<Vec3A>, Leaders<Vec3A>);

/// A 3-D snapshot figure: its number in `index.md`, the scenario, the steps, the file and caption.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Figure3 {
    /// Number in `index.md` (after the planar figures 2-11).
    pub number: u32,
    /// The shipped scenario's name (`scenarios/<name>.toml`).
    pub scenario: &'static str,
    /// The steps drawn (the paper's, as for the planar figure).
    pub steps: &'static [u32],
    /// The panel's file name.
    pub file: &'static str,
    /// Its caption.
    pub caption: &'static str,
}

/// The 3-D snapshot figures: simulations 1 and 3 at the planar figures' steps.
pub const FIGURES_3D: [Figure3; 2] = [
    Figure3 {
        number: 12,
        scenario: "layering_3d",
        steps: &[0, 30, 60, 100],
        file: "fig12_layering_3d.png",
        caption: "Layering in 3-D from a random scatter in a ball: the three classes settle onto concentric shells \
                  (outlines: the target radii), top and side views (simulation 1 in 3-D).",
    },
    Figure3 {
        number: 13,
        scenario: "barrier_3d",
        steps: &[100, 120, 150, 180, 210],
        file: "fig13_barrier_3d.png",
        caption: "The adaptive barrier in 3-D: the outer shell's units facing the elevated threat form a spherical \
                  cap (outlined), seen from above and from the side (simulation 3 in 3-D).",
    },
];

/// The 3-D symmetry plot's number and file.
pub const SYMMETRY_3D: (u32, &str) = (14, "fig14_symmetry_3d.png");

/// Every file the 3-D figures write at the top of `figures`' directory.
pub fn figure_3d_outputs() -> Vec<String> {
    FIGURES_3D.iter().map(|f| f.file.to_string()).chain([SYMMETRY_3D.1.to_string()]).collect()
}

/// The box every frame of a 3-D panel shares: every agent, both leaders and
/// the target shells of each recorded state.
pub fn panel_bounds_3d(sc: &Scenario, states: &[State3]) -> Bounds3 {
    states.iter().fold(Bounds3::EMPTY, |b, (_, a, l)| b.union(Bounds3::of_frame(sc, l, &a.pos)))
}

/// The frames of a 3-D panel of `sc`: each state drawn with its overlay by
/// the GPU when `gpu` is given, else by the CPU, all seen by the one camera
/// of [`panel_bounds_3d`].
pub fn panel_frames_3d(
    sc: &Scenario,
    states: &[State3],
    (width, height): (u32, u32),
    mut gpu: Option<&mut GpuFrames3>,
) -> Result<Vec<Frame>> {
    let cam = Camera3::for_frame(sc, &panel_bounds_3d(sc, states), width, height);
    let mut frames = Vec::with_capacity(states.len());
    for (step, agents, leaders) in states {
        let mut f = match gpu.as_deref_mut() {
            Some(g) => g.render(sc, agents, leaders, &cam)?,
            None => <Vec3A as Drawn>::render_cpu(sc, agents, leaders, &cam),
        };
        <Vec3A as Drawn>::overlay(&mut f, *step, sc, &cam);
        frames.push(f);
    }
    Ok(frames)
}

/// Writes the 3-D panel of `sc`'s recorded `states` (one frame of `size`
/// each, in a grid of [`PANEL_COLS`] columns, 6 px apart) as PNG at `out`.
pub fn panels_3d(
    sc: &Scenario,
    states: &[State3],
    size: (u32, u32),
    gpu: Option<&mut GpuFrames3>,
    out: &Path,
) -> Result<()> {
    let frames = panel_frames_3d(sc, states, size, gpu)?;
    let rows: Vec<Vec<Frame>> = frames.chunks(PANEL_COLS).map(<[Frame]>::to_vec).collect();
    super::fronts::write_png(&super::fronts::compose_rows(&rows), out)
}

/// The `index.md` section of a 3-D figure.
pub fn section_3d(f: &Figure3) -> String {
    let steps: Vec<String> = f.steps.iter().map(u32::to_string).collect();
    format!(
        "## Figure {}: `{}` at steps {}\n\n{}\n\n![figure {}]({})\n\n",
        f.number,
        f.scenario,
        steps.join(", "),
        f.caption,
        f.number,
        f.file
    )
}

/// The `index.md` section of the 3-D symmetry plot.
pub fn symmetry_section_3d() -> String {
    let (n, file) = SYMMETRY_3D;
    format!(
        "## Figure {n}: symmetry indices in 3-D\n\nPsi, Psi_radial and Psi_angular of `barrier_3d` over time \
         (Psi_angular in 3-D: exp(-Var/mean) of the counts in equal-area regions of the sphere); \
         rho_perception on the right axis.\n\n![figure {n}]({file})\n\n"
    )
}

/// Runs the 3-D figures' scenarios and writes figures 12 and 13 (their
/// snapshots in the two views) and 14 (the symmetry indices of `barrier_3d`
/// over its whole run); frames by the CPU renderer. With `--scenarios DIR` a
/// figure whose scenario is absent from `DIR` is skipped. Returns false when
/// interrupted.
pub(crate) fn figures_3d(
    src: &super::Inputs,
    out: &Path,
    (backend, size): (crate::run::BackendChoice, (u32, u32)),
    interrupt: Option<&crate::interrupt::Interrupt>,
    sections: &mut std::collections::BTreeMap<u32, String>,
    done: &mut Vec<String>,
) -> Result<bool> {
    for f in &FIGURES_3D {
        let file = format!("{}.toml", f.scenario);
        let Some((mut sc, _)) = super::optional_source(src, &file)? else { continue };
        let symmetry = f.scenario == "barrier_3d";
        if !symmetry {
            sc.steps = f.steps.iter().copied().max().unwrap_or(0).max(1);
        }
        sc.output.snapshots.clear();
        let (mut engine, _) = crate::run::Engine::new(&sc, backend)?;
        let mut states: Vec<State3> = Vec::new();
        let record = |e: &mut crate::run::Engine, states: &mut Vec<State3>| -> Result<()> {
            let step = e.step_index();
            if let Some((a, l)) = e.state()?.of::<Vec3A>() {
                states.push((step, a.clone(), l));
            }
            Ok(())
        };
        if f.steps.contains(&0) {
            record(&mut engine, &mut states)?;
        }
        let (mut rows, mut failed, mut stopped) = (Vec::new(), None, false);
        crate::run::simulate_with(&sc, &mut engine, |m, e| {
            rows.push(*m);
            if f.steps.contains(&e.step_index()) {
                failed = record(e, &mut states).err();
            }
            stopped = crate::interrupt::requested(interrupt).is_some();
            failed.is_none() && !stopped
        })?;
        if let Some(e) = failed {
            return Err(e);
        }
        if stopped {
            return Ok(false);
        }
        panels_3d(&sc, &states, size, None, &out.join(f.file))?;
        done.push(f.file.to_string());
        sections.insert(f.number, section_3d(f));
        if symmetry {
            crate::plots::plot_symmetry_3d(&rows, &out.join(SYMMETRY_3D.1), size)?;
            done.push(SYMMETRY_3D.1.to_string());
            sections.insert(SYMMETRY_3D.0, symmetry_section_3d());
        }
    }
    Ok(true)
}
