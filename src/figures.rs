//! `skinswarm figures`: the paper's figures regenerated from the shipped
//! scenarios: the snapshot panels of figures 2, 4, 5 and 9 at the paper's
//! steps (MODEL.md section 7), the plots of figures 6-8, the robustness sweep
//! of figure 3, the two-fronts panel of issue 13 (figure 10, src/figures/fronts.rs), the obstacle field with line of sight (figure 15, issue 22), and an index. Without a scenario directory the built-in
//! copies of the shipped files are used ([`crate::shipped`]). The frames of
//! one panel share one camera: a first run without outputs, up to the panel's
//! last step, finds the box holding every agent of every panel (plus the
//! target rings), and the frames' run fits that box. SIGINT or
//! SIGTERM stops it after the current step of the current run: the figures
//! finished so far, `index.md` listing them and `figures.json` saying
//! `interrupted` are written.

use std::path::{Path, PathBuf};
use std::time::Instant;

use crate::error::{Error, Result};
use crate::interrupt::{CommandManifest, Interrupt, Signal};
use crate::render::{Bounds, FrameSchedule};
use crate::run::{BackendChoice, Engine, RunStatus};
use crate::rundir::{run_to_dir, FrameOptions, RunOptions};
use crate::scenario::Scenario;

pub mod dim3;
mod fronts;
pub mod network;
pub mod sensing;

/// One snapshot figure: the scenario, the paper's steps, the file and its caption.
struct SnapshotFigure {
    number: u32,
    scenario: &'static str,
    steps: &'static [u32],
    caption: &'static str,
    /// A figure beyond the paper's: skipped, like the other extensions' figures,
    /// when a scenario directory is given without its scenario.
    extension: bool,
}

const SNAPSHOTS: [SnapshotFigure; 5] = [
    SnapshotFigure {
        number: 2,
        scenario: "layering",
        steps: &[0, 30, 60, 100],
        extension: false,
        caption: "Layering from a random scatter: the three classes settle into concentric rings (simulation 1).",
    },
    SnapshotFigure {
        number: 4,
        scenario: "traditional",
        steps: &[100, 150, 180, 200],
        extension: false,
        caption: "Traditional aggregation defense: the threat penetrates and the structure erodes (simulation 2).",
    },
    SnapshotFigure {
        number: 5,
        scenario: "barrier",
        steps: &[100, 120, 150, 180, 210],
        extension: false,
        caption: "Adaptive barrier: alerts spread, outer agents slide into an arc toward the threat, which bypasses the flanks (simulation 3).",
    },
    SnapshotFigure {
        number: 9,
        scenario: "threat_turn",
        steps: &[100, 130, 160, 180, 210],
        extension: false,
        caption: "The threat turns mid-attack and the barrier re-forms toward its new direction (simulation 5).",
    },
    SnapshotFigure {
        number: 15,
        scenario: "obstacles",
        steps: &[60, 100, 150, 200],
        extension: true,
        caption: "Obstacles with line of sight (issue 22): the threat swarm flows around the field; the obstacles hide it from the defense and cut links until it clears them.",
    },
];

/// Places frames side by side into one panel image.
fn panel(frames: &[PathBuf], out: &Path) -> Result<()> {
    let imgs: Vec<image::RgbaImage> = frames
        .iter()
        .map(|p| {
            image::open(p).map(|i| i.to_rgba8()).map_err(|e| Error::Io {
                path: p.clone(),
                action: "reading a frame",
                source: std::io::Error::other(e),
            })
        })
        .collect::<Result<_>>()?;
    let (w, h) = (imgs[0].width(), imgs[0].height());
    let gap = 6;
    let mut canvas =
        image::RgbaImage::from_pixel(imgs.len() as u32 * (w + gap) - gap, h, image::Rgba([255, 255, 255, 255]));
    for (i, img) in imgs.iter().enumerate() {
        image::imageops::overlay(&mut canvas, img, (i as u32 * (w + gap)) as i64, 0);
    }
    let mut bytes = Vec::new();
    canvas.write_to(&mut std::io::Cursor::new(&mut bytes), image::ImageFormat::Png).map_err(|e| Error::Io {
        path: out.to_path_buf(),
        action: "encoding PNG",
        source: std::io::Error::other(e),
    })?;
    crate::output::write_atomic(out, &bytes)
}

/// How `figures` ended.
#[derive(Clone, Copy, Debug)]
pub struct FiguresRun {
    /// Wall time in seconds.
    pub secs: f64,
    /// The signal that stopped it before the end, if one did.
    pub interrupted: Option<Signal>,
}

/// Where the figures' scenarios come from, and the parameter set they are drawn with.
#[derive(Clone, Debug, Default)]
pub struct Inputs {
    /// The directory of the scenario files (None: the built-in copies of the shipped ones).
    pub dir: Option<PathBuf>,
    /// `figures --overlay`: the overlays' keys as overrides, applied after each
    /// scenario's and sweep's own (as `reproduce` applies the fitted set).
    pub extra: Vec<String>,
    /// The overlays, for the index and the manifest.
    pub overlays: Vec<PathBuf>,
}

impl Inputs {
    /// The inputs from `dir` (None: built in) drawn with `overlays` (applied as `reproduce` applies them).
    pub fn new(dir: Option<&Path>, overlays: &[PathBuf]) -> Result<Self> {
        let mut extra = Vec::new();
        for o in overlays {
            extra.extend(crate::scenario::overlay::to_overrides(o)?);
        }
        Ok(Inputs { dir: dir.map(Path::to_path_buf), extra, overlays: overlays.to_vec() })
    }
}

/// A figure's scenario `file` from the inputs' directory or the built-in copies, with the overlays.
fn load_source(src: &Inputs, file: &str) -> Result<(Scenario, PathBuf)> {
    match &src.dir {
        Some(d) => {
            let p = d.join(file);
            Ok((Scenario::load(&p, &src.extra)?, p))
        }
        None => Ok((crate::shipped::scenario(file, &src.extra)?, crate::shipped::label(file))),
    }
}

/// [`load_source`] for a figure beyond the paper's: None (the figure is
/// skipped) when a scenario directory is given without `file`.
fn optional_source(src: &Inputs, file: &str) -> Result<Option<(Scenario, PathBuf)>> {
    if absent(src, file) {
        return Ok(None);
    }
    load_source(src, file).map(Some)
}

/// Whether a scenario directory is given without `file`.
fn absent(src: &Inputs, file: &str) -> bool {
    src.dir.as_ref().is_some_and(|d| !d.join(file).exists())
}

/// The sweep of figure 3 from the inputs' directory (skipped when it has none) or the built-in one.
fn load_sweep(src: &Inputs) -> Result<Option<crate::sweep::Sweep>> {
    match &src.dir {
        Some(d) => {
            let p = d.join("sweep_robustness.toml");
            p.exists().then(|| crate::sweep::Sweep::load_with(&p, &[], &src.extra)).transpose()
        }
        None => crate::sweep::shipped::sweep_with("sweep_robustness.toml", &[], &src.extra).map(Some),
    }
}

/// Runs the shipped scenarios (from `scenarios_dir`, or the built-in copies
/// when `None`) and writes every figure, `index.md` and `figures.json` into
/// `out`. Stops after the current step once `interrupt` is set.
pub fn make_figures(
    src: &Inputs,
    out: &Path,
    backend: BackendChoice,
    size: (u32, u32),
    force: bool,
    interrupt: Option<&Interrupt>,
) -> Result<FiguresRun> {
    let t0 = Instant::now();
    let out = &crate::outdir::normalize(out)?;
    let outputs = figure_outputs();
    let mut inputs = src.overlays.clone();
    if let Some(d) = &src.dir {
        let names = SNAPSHOTS.iter().map(|f| format!("{}.toml", f.scenario));
        inputs.extend(
            names
                .chain(
                    [
                        "sweep_robustness.toml",
                        "sweep_fronts.toml",
                        "noisy_sensing.toml",
                        "lossy_network.toml",
                        "sweep_network.toml",
                    ]
                    .map(String::from),
                )
                .map(|n| d.join(n)),
        );
    }
    let plan = crate::outdir::Plan::new("figures.json", outputs.clone(), &inputs);
    let _lock = crate::outdir::prepare(out, force, &plan)?;
    let mut manifest = CommandManifest::start("figures");
    manifest.files = crate::ledger::Ledger::planned(&outputs);
    let manifest_path = out.join("figures.json");
    manifest.write(&manifest_path)?;
    let mut sections = std::collections::BTreeMap::new();
    let result = all_figures(src, out, backend, size, interrupt, &mut sections, &mut manifest.done);
    let signal = crate::interrupt::requested(interrupt).filter(|_| matches!(result, Ok(false)));
    let secs = t0.elapsed().as_secs_f64();
    let mut index = String::from(
        "# Figures of Ma et al. (2025), regenerated by skinswarm\n\nMade by `skinswarm figures`; each panel's frames are at the paper's steps.\n\n",
    );
    if !src.overlays.is_empty() {
        let names: Vec<String> = src.overlays.iter().map(|p| format!("`{}`", p.display())).collect();
        index.push_str(&format!(
            "Drawn with the parameter set {} (`--overlay`: its keys applied after each scenario's and sweep's own).\n\n",
            names.join(", ")
        ));
    }
    for text in sections.values() {
        index.push_str(text);
    }
    match signal {
        Some(sig) => index.push_str(&format!(
            "Interrupted by {sig} after {secs:.1} s: the figures above are complete, the others were not made.\n"
        )),
        None => index.push_str(&format!("Generated in {secs:.1} s.\n")),
    }
    if result.is_ok() {
        crate::output::write_atomic(&out.join("index.md"), index.as_bytes())?;
    }
    manifest.end(signal, result.as_ref().err());
    manifest.files = crate::ledger::Ledger::collect(out, &outputs);
    manifest.write(&manifest_path)?;
    result.map(|_| FiguresRun { secs, interrupted: signal })
}

/// Every file `figures` writes at the top of its directory and in `sweep/` and
/// `sweep_fronts/` (each scenario's run has a directory of its own, with its
/// own `run.json`).
fn figure_outputs() -> Vec<String> {
    let mut v: Vec<String> = SNAPSHOTS.iter().map(|f| format!("fig{}_{}.png", f.number, f.scenario)).collect();
    v.extend(["fig6_defense.png", "fig7_analysis.png", "fig8_symmetry.png", fronts::FILE].map(String::from));
    v.extend(["fig3_robustness.png", "fig11_fronts_sweep.png", "index.md"].map(String::from));
    v.extend(dim3::figure_3d_outputs());
    v.extend([sensing::FILE, sensing::CSV].map(String::from));
    v.extend(network::outputs());
    for (d, plot) in [("sweep", "fig3_robustness.png"), ("sweep_fronts", crate::sweep::FRONTS_PLOT)] {
        v.extend(["sweep.csv", "sweep_summary.csv", plot].map(|f| format!("{d}/{f}")));
    }
    v
}

/// The world box that the panels of a figure share: the agents, leaders and
/// rings of `sc` at each of `steps`, found by a run without outputs on
/// `backend` up to the last of them. `None`: interrupted.
pub fn panel_bounds(
    sc: &Scenario,
    steps: &[u32],
    backend: BackendChoice,
    interrupt: Option<&Interrupt>,
) -> Result<Option<Bounds>> {
    let mut short = sc.clone();
    short.steps = steps.iter().copied().max().unwrap_or(0);
    let (mut engine, _) = Engine::new(&short, backend)?;
    let mut b = Bounds::EMPTY;
    let bar = crate::progress::Progress::new(short.steps as u64, "steps", &format!("{}: fitting the camera", sc.name));
    let done = at_steps(&short, &mut engine, steps, interrupt, |s, a, leaders| {
        bar.set(s as u64);
        b = b.union(Bounds::of_frame(&short, leaders, &a.pos));
    })?;
    drop(bar);
    Ok(done.then_some(b))
}

/// The box every frame of `sc` at `steps` shows, in its dimension (what a
/// run's one camera fits, `run --camera run`); None when interrupted.
pub fn run_bounds(
    sc: &Scenario,
    steps: &[u32],
    backend: BackendChoice,
    interrupt: Option<&Interrupt>,
) -> Result<Option<crate::rundir::SharedBounds>> {
    use crate::render::Drawn;
    use crate::rundir::SharedBounds;
    if sc.dim != 3 {
        return Ok(panel_bounds(sc, steps, backend, interrupt)?.map(SharedBounds::Plane));
    }
    let mut short = sc.clone();
    short.steps = steps.iter().copied().max().unwrap_or(0);
    let (mut engine, _) = Engine::new(&short, backend)?;
    let mut b = crate::render::Bounds3::default();
    let bar = crate::progress::Progress::new(short.steps as u64, "steps", &format!("{}: fitting the camera", sc.name));
    let mut add = |e: &mut Engine| -> Result<()> {
        if let Some((a, l)) = e.state()?.of::<glam::Vec3A>() {
            let f = glam::Vec3A::bounds_of_frame(&short, &l, &a.pos);
            b = glam::Vec3A::union(b, f);
        }
        Ok(())
    };
    if steps.contains(&0) {
        add(&mut engine)?;
    }
    let (mut failed, mut stopped) = (None, false);
    crate::run::simulate_with(&short, &mut engine, |_, e| {
        bar.set(e.step_index() as u64);
        if steps.contains(&e.step_index()) {
            failed = add(e).err();
        }
        stopped = crate::interrupt::requested(interrupt).is_some();
        failed.is_none() && !stopped
    })?;
    drop(bar);
    match failed {
        Some(e) => Err(e),
        None => Ok((!stopped).then_some(SharedBounds::Space(b))),
    }
}

/// Runs `engine` (of `sc`, at its initial state) up to `sc.steps`, calling
/// `at(step, agents, leaders)` at each of `steps` (step 0 first when listed; a
/// readback at each on the GPU). Returns false when interrupted.
pub(crate) fn at_steps(
    sc: &Scenario,
    engine: &mut Engine,
    steps: &[u32],
    interrupt: Option<&Interrupt>,
    mut at: impl FnMut(u32, &crate::state::Agents, &crate::state::Leaders),
) -> Result<bool> {
    if steps.contains(&0) {
        let leaders = engine.leaders()?;
        at(0, engine.agents()?, &leaders);
    }
    let mut failed = None;
    let mut stopped = false;
    crate::run::simulate_with(sc, engine, |_, e| {
        let step = e.step_index();
        if steps.contains(&step) {
            match e.leaders().and_then(|l| Ok((l, e.agents()?))) {
                Ok((leaders, a)) => at(step, a, &leaders),
                Err(err) => failed = Some(err),
            }
        }
        stopped = crate::interrupt::requested(interrupt).is_some();
        failed.is_none() && !stopped
    })?;
    match failed {
        Some(e) => Err(e),
        None => Ok(!stopped),
    }
}

/// Makes the snapshot panel of `f` (and, for the barrier scenario, figures
/// 6-8 from the same run); returns false when interrupted.
fn snapshot_figure(
    f: &SnapshotFigure,
    src: &Inputs,
    out: &Path,
    (backend, size): (BackendChoice, (u32, u32)),
    interrupt: Option<&Interrupt>,
    sections: &mut std::collections::BTreeMap<u32, String>,
    done: &mut Vec<String>,
) -> Result<bool> {
    let (sc, path) = load_source(src, &format!("{}.toml", f.scenario))?;
    let Some(camera) = panel_bounds(&sc, f.steps, backend, interrupt)? else { return Ok(false) };
    let run_dir = out.join(f.scenario);
    let is_barrier = f.scenario == "barrier";
    let opts = RunOptions {
        scenario_file: path.clone(),
        overlays: src.overlays.clone(),
        out_dir: run_dir.clone(),
        force: true,
        progress: false,
        interrupt: interrupt.cloned(),
        backend,
        frames: Some(FrameOptions {
            schedule: FrameSchedule::At(f.steps.to_vec()),
            width: size.0,
            height: size.1,
            gif: false,
            camera: Some(crate::rundir::SharedBounds::Plane(camera)),
        }),
        plots: is_barrier,
        checkpoint_every: 0,
    };
    if run_to_dir(&sc, &opts)?.0 == RunStatus::Interrupted {
        return Ok(false);
    }
    let frames: Vec<PathBuf> =
        f.steps.iter().map(|s| run_dir.join("frames").join(format!("frame_{s:06}.png"))).collect();
    let name = format!("fig{}_{}.png", f.number, f.scenario);
    panel(&frames, &out.join(&name))?;
    done.push(name.clone());
    let steps: Vec<String> = f.steps.iter().map(|s| s.to_string()).collect();
    sections.insert(
        f.number,
        format!(
            "## Figure {}: `{}` at steps {}\n\n{}\n\n![figure {}]({name})\n\n",
            f.number,
            f.scenario,
            steps.join(", "),
            f.caption,
            f.number
        ),
    );
    if is_barrier {
        for (n, file, caption) in [
            (6, "fig6_defense.png", "DSR stays at 1 and CAIP at 0 while DRUR rises as alerted defenders face the threat (simulation 3)."),
            (7, "fig7_analysis.png", "The online threat analysis: perceived threats N_p, concentration kappa_p, the adaptive repulsion gain sigma_repel and the number of barrier units (simulation 3)."),
            (8, "fig8_symmetry.png", "Symmetry analysis: angular symmetry drops when the barrier forms while radial symmetry stays high; rho_perception on the right axis (simulation 4)."),
        ] {
            std::fs::copy(run_dir.join(file), out.join(file)).map_err(|e| Error::io(out.join(file), "copying", e))?;
            sections.insert(n, format!("## Figure {n}\n\n{caption}\n\n![figure {n}]({file})\n\n"));
            done.push(file.to_string());
        }
    }
    Ok(true)
}

/// Makes every figure into `sections` (by number) and `done` (file names);
/// returns whether all were made (false: interrupted).
fn all_figures(
    src: &Inputs,
    out: &Path,
    backend: BackendChoice,
    size: (u32, u32),
    interrupt: Option<&Interrupt>,
    sections: &mut std::collections::BTreeMap<u32, String>,
    done: &mut Vec<String>,
) -> Result<bool> {
    // One bar over the figures (the runs they make draw none of their own).
    let bar = crate::progress::Progress::new(SNAPSHOTS.len() as u64 + 6, "figures", "figures");
    for f in &SNAPSHOTS {
        bar.label(&format!("figure {} ({})", f.number, f.scenario));
        if f.extension && absent(src, &format!("{}.toml", f.scenario)) {
            bar.inc(1);
            continue;
        }
        if crate::interrupt::requested(interrupt).is_some()
            || !snapshot_figure(f, src, out, (backend, size), interrupt, sections, done)?
        {
            return Ok(false);
        }
        bar.inc(1);
    }
    // Figure 10: the two-fronts panel, single and clustered analysis (issue 13).
    bar.label("figure 10 (two_fronts)");
    if crate::interrupt::requested(interrupt).is_some()
        || !fronts::two_fronts_figure(src, out, (backend, size), interrupt, sections, done)?
    {
        return Ok(false);
    }
    bar.inc(1);
    // Figure 3: the robustness sweep of simulation 1.
    bar.label("figure 3 (the robustness sweep)");
    if let Some(sw) = load_sweep(src)? {
        if crate::interrupt::requested(interrupt).is_some() {
            return Ok(false);
        }
        let e = crate::sweep::run_points_until(&sw.base, &sw.points, backend, interrupt)?;
        if e.interrupted.is_some() {
            return Ok(false);
        }
        let mut rows = e.rows;
        let dir = out.join("sweep");
        std::fs::create_dir_all(&dir).map_err(|e| Error::io(&dir, "creating", e))?;
        crate::sweep::write_outputs(&mut rows, &dir)?;
        std::fs::copy(dir.join("fig3_robustness.png"), out.join("fig3_robustness.png"))
            .map_err(|e| Error::io(out.join("fig3_robustness.png"), "copying", e))?;
        done.push("fig3_robustness.png".into());
        sections.insert(
            3,
            format!(
                "## Figure 3: robustness sweep\n\nLQI and CT of layering with every d_k shifted by delta_d and F_scale scaled, {} runs (data in `sweep/`).\n\n![figure 3](fig3_robustness.png)\n\n",
                rows.len()
            ),
        );
    }
    bar.inc(1);
    // The fronts sweep (issue 13), its code in src/sweep/fronts_out.rs.
    bar.label("figure 11 (the fronts sweep)");
    if !crate::sweep::fronts_figure(src.dir.as_deref(), &src.extra, out, backend, interrupt, sections, done)? {
        return Ok(false);
    }
    bar.inc(1);
    // Figures 12-14: the model in 3-D (issue 21).
    bar.label("figures 12-14 (3-D)");
    if !dim3::figures_3d(src, out, (backend, size), interrupt, sections, done)? {
        return Ok(false);
    }
    bar.inc(1);
    // Figure 16: uncertain sensing, fused and own reports (issue 22).
    bar.label("figure 16 (uncertain sensing)");
    if !sensing::sensing_figure(src, out, size, interrupt, sections, done)? {
        return Ok(false);
    }
    bar.inc(1);
    // Figures 17-18: the constrained network (issue 22), src/figures/network.rs.
    bar.label("figures 17-18 (the network)");
    network::network_figures(src, out, (backend, size), interrupt, sections, done)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn an_overlay_applies_after_each_scenario_and_sweep_as_reproduce_applies_it() {
        let tmp = tempfile::tempdir().unwrap();
        let o = tmp.path().join("set.toml");
        std::fs::write(&o, "[defense]\nv_max = 3.5\n[skin]\nk_damp = 0.3\n").unwrap();
        let src = Inputs::new(None, &[o]).unwrap();
        let (sc, _) = load_source(&src, "barrier.toml").unwrap();
        assert_eq!(sc.defense.v_max, 3.5);
        // The robustness sweep sets k_damp = 0.5 itself; the overlay comes after, as in `reproduce`.
        let sw = load_sweep(&src).unwrap().unwrap();
        assert_eq!((sw.base.defense.v_max, sw.base.skin.k_damp), (3.5, 0.3));
        // Without an overlay: the shipped values (v_max 10, the sweep's k_damp 0.5).
        let plain = Inputs::new(None, &[]).unwrap();
        assert_eq!(load_source(&plain, "barrier.toml").unwrap().0.defense.v_max, 10.0);
        assert_eq!(load_sweep(&plain).unwrap().unwrap().base.skin.k_damp, 0.5);
    }
}
