//! The frames of a run: PNGs in `frames/`, optionally `frames.gif`, and the
//! rendering of an engine's current state with its step label and legend.

use std::path::{Path, PathBuf};

use crate::error::{Error, Result};
use crate::render::Drawn;
use crate::run::Engine;
use crate::scenario::Scenario;

/// Which frames a run renders, and how.
#[derive(Clone, Debug)]
pub struct FrameOptions {
    /// The steps that get a frame.
    pub schedule: crate::render::FrameSchedule,
    /// Width in pixels.
    pub width: u32,
    /// Height in pixels.
    pub height: u32,
    /// Also write `frames.gif`.
    pub gif: bool,
    /// The world box every frame's camera fits (a figure's panels share it);
    /// `None`: each frame fits its own state's agents.
    pub camera: Option<SharedBounds>,
}

/// The world box a run's frames share, in the run's dimension.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum SharedBounds {
    /// 2-D.
    Plane(crate::render::Bounds),
    /// 3-D (both views).
    Space(crate::render::Bounds3),
}

impl SharedBounds {
    /// The box of the space of `V`, when it is of that space.
    fn of<V: Drawn>(&self) -> Option<&V::Bounds> {
        use std::any::Any;
        match self {
            SharedBounds::Plane(b) => (b as &dyn Any).downcast_ref(),
            SharedBounds::Space(b) => (b as &dyn Any).downcast_ref(),
        }
    }
}

/// A state's frame by the CPU renderer with its overlay, seen by the camera
/// of `shared` (or of the state itself).
fn cpu_frame<V: Drawn + crate::cpu::dimension::Model>(
    sc: &Scenario,
    step: u32,
    agents: &crate::state::Agents<V>,
    leaders: &crate::state::Leaders<V>,
    shared: Option<&SharedBounds>,
    (width, height): (u32, u32),
) -> crate::render::Frame {
    let cam = V::camera(sc, leaders, &agents.pos, shared.and_then(|b| b.of::<V>()), width, height);
    let mut frame = V::render_cpu(sc, agents, leaders, &cam);
    V::overlay(&mut frame, step, sc, &cam);
    frame
}

/// Writes the frames of a run: PNGs in `frames/`, and optionally `frames.gif`.
pub(super) struct FrameWriter {
    dir: PathBuf,
    opts: Option<FrameOptions>,
    gif: Option<(PathBuf, image::codecs::gif::GifEncoder<std::io::BufWriter<std::fs::File>>)>,
    /// Frames written so far.
    pub(super) written: usize,
}

impl FrameWriter {
    pub(super) fn new(dir: &Path, opts: Option<FrameOptions>) -> Result<Self> {
        let mut gif = None;
        if let Some(o) = &opts {
            let fdir = dir.join("frames");
            std::fs::create_dir_all(&fdir).map_err(|e| Error::io(&fdir, "creating", e))?;
            if o.gif {
                let tmp = dir.join("frames.gif.partial");
                let f = std::fs::File::create(&tmp).map_err(|e| Error::io(&tmp, "creating", e))?;
                let mut enc = image::codecs::gif::GifEncoder::new_with_speed(std::io::BufWriter::new(f), 20);
                enc.set_repeat(image::codecs::gif::Repeat::Infinite).map_err(|e| gif_err(&tmp, e))?;
                gif = Some((tmp, enc));
            }
        }
        Ok(FrameWriter { dir: dir.to_path_buf(), opts, gif, written: 0 })
    }

    fn path(&self, step: u32) -> PathBuf {
        self.dir.join("frames").join(format!("frame_{step:06}.png"))
    }

    fn add_to_gif(&mut self, rgba: image::RgbaImage) -> Result<()> {
        if let Some((tmp, enc)) = &mut self.gif {
            let f = image::Frame::from_parts(rgba, 0, 0, image::Delay::from_numer_denom_ms(100, 1));
            enc.encode_frame(f).map_err(|e| gif_err(tmp, e))?;
        }
        Ok(())
    }

    /// Renders and writes a frame if the schedule asks for this step; returns
    /// the digest of the PNG written, if one was.
    pub(super) fn maybe(&mut self, engine: &mut Engine, sc: &Scenario) -> Result<Option<String>> {
        let Some(o) = &self.opts else { return Ok(None) };
        let step = engine.step_index();
        if !o.schedule.contains(step) {
            return Ok(None);
        }
        let (digest, frame) = self.render_png(engine, sc)?;
        if self.gif.is_some() {
            let img = image::RgbaImage::from_raw(frame.width, frame.height, frame.rgba).expect("frame size");
            self.add_to_gif(img)?;
        }
        self.written += 1;
        Ok(Some(digest))
    }

    /// Renders the engine's current step and writes its PNG, whether the
    /// schedule asks for it or not (a resumed run rewriting a frame); returns
    /// its digest and the frame.
    pub(super) fn render_png(&mut self, engine: &mut Engine, sc: &Scenario) -> Result<(String, crate::render::Frame)> {
        let o = self.opts.as_ref().ok_or_else(|| Error::Internal { message: "a frame without --frames".into() })?;
        let frame = engine.render(sc, o.width, o.height, o.camera.as_ref())?;
        let digest = frame.write_png(&self.path(engine.step_index()))?;
        Ok((digest, frame))
    }

    /// A resumed run: the frames of steps `0..=step` are on disk already; the
    /// GIF gets them again, read back from their PNGs.
    pub(super) fn replay(&mut self, step: u32, written: usize) -> Result<()> {
        self.written = written;
        let Some(o) = self.opts.clone() else { return Ok(()) };
        if self.gif.is_none() {
            return Ok(());
        }
        for s in (0..=step).filter(|&s| o.schedule.contains(s)) {
            let p = self.path(s);
            let img = image::open(&p).map_err(|e| Error::Io {
                path: p.clone(),
                action: "reading a frame back for frames.gif (resume without --gif, or with the frames in place)",
                source: std::io::Error::other(e),
            })?;
            self.add_to_gif(img.to_rgba8())?;
        }
        Ok(())
    }

    /// Where `frames.gif` is being written, if it is.
    pub(super) fn gif_path(&self) -> Option<PathBuf> {
        self.gif.as_ref().map(|_| self.dir.join("frames.gif"))
    }

    /// Completes `frames.gif` (or, after an error, removes its temporary file)
    /// and reports how many frames were written.
    pub(super) fn finish(self, ok: bool, written: &mut usize) -> Result<()> {
        *written = self.written;
        if let Some((tmp, enc)) = self.gif {
            drop(enc);
            if !ok {
                let _ = std::fs::remove_file(&tmp);
                return Ok(());
            }
            let path = self.dir.join("frames.gif");
            if let Err(e) = std::fs::rename(&tmp, &path) {
                let _ = std::fs::remove_file(&tmp);
                return Err(Error::io(&path, "renaming into place", e));
            }
        }
        Ok(())
    }
}

fn gif_err(path: &Path, e: image::ImageError) -> Error {
    Error::Io { path: path.to_path_buf(), action: "encoding GIF", source: std::io::Error::other(e) }
}

impl Engine {
    /// Renders the current state as a frame with its overlay (border, step
    /// label, scale bar, legend; in 3-D the top and side views, each
    /// labelled). The camera fits `shared` when given (the box of a run's or a
    /// figure's frames), else every agent of this state (a readback on the
    /// GPU). A 2-D GPU run draws with the GPU's renderer from its own buffers;
    /// a 3-D GPU run's frame is drawn by the CPU renderer from the read-back
    /// state (the GPU's 3-D renderer, `gpu::render::GpuFrames3`, draws the
    /// same pictures from a host state: tests/render_3d.rs).
    pub fn render(
        &mut self,
        sc: &Scenario,
        width: u32,
        height: u32,
        shared: Option<&SharedBounds>,
    ) -> Result<crate::render::Frame> {
        let step = self.step_index();
        if let Engine::Gpu(s) = self {
            let leaders = s.leaders();
            let b = shared.and_then(|b| b.of::<glam::Vec2>());
            let cam = if b.is_none() && sc.render.camera_center.is_none() {
                crate::render::frame_camera(sc, &leaders, &s.read_agents()?.pos, None, width, height)
            } else {
                crate::render::frame_camera(sc, &leaders, &[], b, width, height)
            };
            let mut frame = s.render(&cam)?;
            crate::render::overlay(&mut frame, step, sc, &cam);
            return Ok(frame);
        }
        Ok(crate::with_state!(self.state()?, |a, l| cpu_frame(sc, step, a, &l, shared, (width, height))))
    }
}
