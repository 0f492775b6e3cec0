//! Drawing text with a vendored font onto a float RGB canvas.

use ab_glyph::{Font, FontRef, PxScale, ScaleFont, point};
use image::{Rgb, Rgb32FImage};

/// An axis-aligned box in pixels (x, y, w, h), top-left origin.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Rect {
    /// Left edge.
    pub x: f32,
    /// Top edge.
    pub y: f32,
    /// Width.
    pub w: f32,
    /// Height.
    pub h: f32,
}

impl Rect {
    /// The smallest rectangle holding both.
    pub fn union(self, o: Rect) -> Rect {
        if self.w <= 0.0 || self.h <= 0.0 {
            return o;
        }
        if o.w <= 0.0 || o.h <= 0.0 {
            return self;
        }
        let x0 = self.x.min(o.x);
        let y0 = self.y.min(o.y);
        let x1 = (self.x + self.w).max(o.x + o.w);
        let y1 = (self.y + self.h).max(o.y + o.h);
        Rect {
            x: x0,
            y: y0,
            w: x1 - x0,
            h: y1 - y0,
        }
    }

    /// An empty rectangle (the identity of [`Rect::union`]).
    pub const EMPTY: Rect = Rect {
        x: 0.0,
        y: 0.0,
        w: 0.0,
        h: 0.0,
    };
}

/// Metrics of a font at a pixel size.
#[derive(Debug, Clone, Copy)]
pub struct LineMetrics {
    /// Distance from the top of the line box to the baseline.
    pub ascent: f32,
    /// Height of the line box (ascent − descent).
    pub height: f32,
}

/// Line metrics of `font` at `px`.
pub fn metrics(font: &FontRef<'_>, px: f32) -> LineMetrics {
    let s = font.as_scaled(PxScale::from(px));
    LineMetrics {
        ascent: s.ascent(),
        height: s.ascent() - s.descent(),
    }
}

/// The advance width of `text` at `px` with extra `spacing` after each character.
pub fn text_width(font: &FontRef<'_>, px: f32, text: &str, spacing: f32) -> f32 {
    let s = font.as_scaled(PxScale::from(px));
    let mut x = 0.0;
    let mut prev = None;
    for c in text.chars() {
        let id = s.glyph_id(c);
        if let Some(p) = prev {
            x += s.kern(p, id);
        }
        x += s.h_advance(id) + spacing;
        prev = Some(id);
    }
    x
}

/// Draws `text` with its baseline at `(x, baseline)`, blending `color` by glyph coverage times
/// `alpha`. Returns the tight box of the ink drawn (empty for blank text).
#[allow(clippy::too_many_arguments)]
pub fn draw_text(
    canvas: &mut Rgb32FImage,
    font: &FontRef<'_>,
    px: f32,
    x: f32,
    baseline: f32,
    text: &str,
    spacing: f32,
    color: [f32; 3],
    alpha: f32,
) -> Rect {
    let s = font.as_scaled(PxScale::from(px));
    let (cw, ch) = (canvas.width() as i32, canvas.height() as i32);
    let mut pen = x;
    let mut prev = None;
    let mut ink = Rect::EMPTY;
    for c in text.chars() {
        let id = s.glyph_id(c);
        if let Some(p) = prev {
            pen += s.kern(p, id);
        }
        let glyph = id.with_scale_and_position(PxScale::from(px), point(pen, baseline));
        if let Some(outlined) = font.outline_glyph(glyph) {
            let b = outlined.px_bounds();
            let mut drawn = false;
            outlined.draw(|gx, gy, cov| {
                let px_x = b.min.x as i32 + gx as i32;
                let px_y = b.min.y as i32 + gy as i32;
                if cov <= 0.02 || px_x < 0 || px_y < 0 || px_x >= cw || px_y >= ch {
                    return;
                }
                drawn = true;
                let a = (cov * alpha).clamp(0.0, 1.0);
                let p = canvas.get_pixel_mut(px_x as u32, px_y as u32);
                for (v, c) in p.0.iter_mut().zip(color) {
                    *v = *v * (1.0 - a) + c * a;
                }
            });
            if drawn && c != ' ' {
                ink = ink.union(Rect {
                    x: b.min.x,
                    y: b.min.y,
                    w: b.width(),
                    h: b.height(),
                });
            }
        }
        pen += s.h_advance(id) + spacing;
        prev = Some(id);
    }
    ink
}

/// A canvas filled with one colour.
pub fn filled(w: u32, h: u32, color: [f32; 3]) -> Rgb32FImage {
    Rgb32FImage::from_pixel(w.max(1), h.max(1), Rgb(color))
}

/// Fills a rectangle with a colour (clipped to the canvas).
pub fn fill_rect(canvas: &mut Rgb32FImage, r: Rect, color: [f32; 3]) {
    let x0 = r.x.max(0.0) as u32;
    let y0 = r.y.max(0.0) as u32;
    let x1 = ((r.x + r.w).max(0.0) as u32).min(canvas.width());
    let y1 = ((r.y + r.h).max(0.0) as u32).min(canvas.height());
    for y in y0..y1 {
        for x in x0..x1 {
            canvas.put_pixel(x, y, Rgb(color));
        }
    }
}

/// Converts a float canvas (0..1) to 8-bit RGB.
pub fn to_rgb8(canvas: &Rgb32FImage) -> image::RgbImage {
    let mut out = image::RgbImage::new(canvas.width(), canvas.height());
    for (o, i) in out.pixels_mut().zip(canvas.pixels()) {
        for k in 0..3 {
            o.0[k] = (i.0[k].clamp(0.0, 1.0) * 255.0 + 0.5) as u8;
        }
    }
    out
}

/// Converts 8-bit RGB to a float canvas (0..1).
pub fn from_rgb8(img: &image::RgbImage) -> Rgb32FImage {
    let mut out = Rgb32FImage::new(img.width(), img.height());
    for (o, i) in out.pixels_mut().zip(img.pixels()) {
        for k in 0..3 {
            o.0[k] = f32::from(i.0[k]) / 255.0;
        }
    }
    out
}
