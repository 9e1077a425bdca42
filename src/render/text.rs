//! Text for frame labels and legends, rasterised with ab_glyph from a font
//! embedded in the binary (Ubuntu Light, from `epaint_default_fonts`), so no
//! system fonts are needed.

use ab_glyph::{Font, FontRef, PxScale, ScaleFont};
use glam::Vec2;

/// The embedded font.
pub fn font() -> FontRef<'static> {
    FontRef::try_from_slice(epaint_default_fonts::UBUNTU_LIGHT).expect("the embedded font parses")
}

/// Draws `s` with its baseline starting at `origin` (pixels), height `px`, in `color`.
pub fn draw_text(pm: &mut tiny_skia::PixmapMut, s: &str, origin: Vec2, px: f32, color: [u8; 4]) {
    let font = font();
    let scaled = font.as_scaled(PxScale::from(px));
    let (w, h) = (pm.width() as i32, pm.height() as i32);
    let data = pm.data_mut();
    let mut x = origin.x;
    let mut prev = None;
    for ch in s.chars() {
        let id = scaled.glyph_id(ch);
        if let Some(p) = prev {
            x += scaled.kern(p, id);
        }
        let glyph = id.with_scale_and_position(PxScale::from(px), ab_glyph::point(x, origin.y));
        x += scaled.h_advance(id);
        prev = Some(id);
        let Some(outline) = font.outline_glyph(glyph) else { continue };
        let b = outline.px_bounds();
        outline.draw(|gx, gy, cov| {
            let (px_x, px_y) = (b.min.x as i32 + gx as i32, b.min.y as i32 + gy as i32);
            if px_x < 0 || px_y < 0 || px_x >= w || px_y >= h {
                return;
            }
            let i = 4 * (px_y * w + px_x) as usize;
            let a = cov.clamp(0.0, 1.0);
            for c in 0..3 {
                let d = data[i + c] as f32;
                data[i + c] = (d + (color[c] as f32 - d) * a).round() as u8;
            }
        });
    }
}

/// Width in pixels of `s` drawn at height `px` (advances and kerning, as [`draw_text`] places it).
pub fn text_width(s: &str, px: f32) -> f32 {
    let font = font();
    let scaled = font.as_scaled(PxScale::from(px));
    let mut x = 0.0;
    let mut prev = None;
    for ch in s.chars() {
        let id = scaled.glyph_id(ch);
        if let Some(p) = prev {
            x += scaled.kern(p, id);
        }
        x += scaled.h_advance(id);
        prev = Some(id);
    }
    x
}
