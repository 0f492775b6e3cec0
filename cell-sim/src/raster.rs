//! Drawing a textured planar quad into a frame through the camera: near-plane clipping, one span
//! per row (the projected quad is convex), perspective-correct texture coordinates, a mip level per
//! row, and alpha blending.

use crate::camera::{Camera, NEAR};
use crate::math::{Vec3, v3};
use crate::texture::{Level, Texture};
use image::RgbImage;

/// A textured rectangle in the world: texel `(s, t)` of the texture's full-resolution level is at
/// `origin + s·axis_s + t·axis_t`.
#[derive(Debug, Clone, Copy)]
pub struct Quad {
    /// World position of the texture's top-left corner.
    pub origin: Vec3,
    /// World step per texel along the texture's width.
    pub axis_s: Vec3,
    /// World step per texel along the texture's height.
    pub axis_t: Vec3,
}

impl Quad {
    /// The four world corners (top-left, top-right, bottom-right, bottom-left) for a texture of
    /// `w × h` texels.
    pub fn corners(&self, w: f64, h: f64) -> [Vec3; 4] {
        [
            self.origin,
            self.origin + self.axis_s * w,
            self.origin + self.axis_s * w + self.axis_t * h,
            self.origin + self.axis_t * h,
        ]
    }
}

/// What a screen's glass does to its pixels: the pixel grid (which beats against the camera's
/// sampling into moiré) and a glare spot.
#[derive(Debug, Clone, Copy)]
pub struct Glass {
    /// Texels per screen pixel cell (the grid's period).
    pub pitch: f32,
    /// How dark the grid lines are, 0..1.
    pub grid_depth: f32,
    /// Glare centre in texels.
    pub glare_at: (f32, f32),
    /// Glare radius in texels.
    pub glare_radius: f32,
    /// Glare strength (added brightness at the centre, 0..255).
    pub glare: f32,
    /// Samples the grid at each pixel's centre only (full-contrast aliasing; how recordings were
    /// made before area sampling). Otherwise a pixel takes the grid's mean over its footprint,
    /// as a camera's sensor integrates the light over each pixel.
    pub point_sampled: bool,
}

/// Shading applied while drawing.
#[derive(Debug, Clone, Copy)]
pub struct Shade {
    /// Brightness multiplier (lighting of the face).
    pub gain: f32,
    /// Screen glass effects, for HMI screens.
    pub glass: Option<Glass>,
}

impl Shade {
    /// Plain, unlit texture.
    pub const PLAIN: Shade = Shade {
        gain: 1.0,
        glass: None,
    };
}

/// Projects the quad's corners, clipped to the near plane; the polygon in pixels (empty when the
/// quad is wholly behind the camera).
pub fn projected_polygon(cam: &Camera, corners: &[Vec3; 4]) -> Vec<(f64, f64)> {
    let cc: Vec<Vec3> = corners.iter().map(|&p| cam.to_camera(p)).collect();
    let mut poly = Vec::with_capacity(6);
    for i in 0..4 {
        let (a, b) = (cc[i], cc[(i + 1) % 4]);
        let (ina, inb) = (a.z > NEAR, b.z > NEAR);
        if ina {
            poly.push(a);
        }
        if ina != inb {
            let k = (NEAR - a.z) / (b.z - a.z);
            poly.push(v3(a.x + (b.x - a.x) * k, a.y + (b.y - a.y) * k, NEAR));
        }
    }
    poly.into_iter().map(|c| cam.pixel_of_camera(c)).collect()
}

/// A frame being drawn front to back: its pixels and which of them are already covered (a
/// covered pixel is never drawn again, so each pixel is sampled about once whatever the depth
/// complexity).
pub struct Canvas {
    /// The pixels.
    pub image: RgbImage,
    covered: Vec<bool>,
}

impl Canvas {
    /// A black canvas, nothing covered.
    pub fn new(w: u32, h: u32) -> Canvas {
        Canvas {
            image: RgbImage::new(w, h),
            covered: vec![false; (w * h) as usize],
        }
    }
}

/// Draws `tex` on `quad` into the pixels of `canvas` not yet covered, and covers them (pixels of
/// an RGBA texture cover where their alpha is at least one half; the rest stays see-through).
/// Draw nearer quads first.
pub fn draw_quad(canvas: &mut Canvas, cam: &Camera, quad: &Quad, tex: &Texture, shade: Shade) {
    let frame = &mut canvas.image;
    let (tw, th) = (tex.width() as f64, tex.height() as f64);
    let poly = projected_polygon(cam, &quad.corners(tw, th));
    if poly.len() < 3 {
        return;
    }
    let Some(inv) = cam
        .image_from_plane(quad.origin, quad.axis_s, quad.axis_t)
        .inverse()
    else {
        return;
    };
    let (fw, fh) = (frame.width() as i64, frame.height() as i64);
    let ymin = poly.iter().map(|p| p.1).fold(f64::INFINITY, f64::min);
    let ymax = poly.iter().map(|p| p.1).fold(f64::NEG_INFINITY, f64::max);
    let y0 = ((ymin - 0.5).ceil() as i64).max(0);
    let y1 = ((ymax - 0.5).floor() as i64).min(fh - 1);
    let m = inv.0;
    let stride = fw as usize * 3;
    let buf: &mut [u8] = frame;
    for y in y0..=y1 {
        let yc = y as f64 + 0.5;
        let (mut xl, mut xr) = (f64::INFINITY, f64::NEG_INFINITY);
        for i in 0..poly.len() {
            let (a, b) = (poly[i], poly[(i + 1) % poly.len()]);
            if (a.1 <= yc && b.1 > yc) || (b.1 <= yc && a.1 > yc) {
                let x = a.0 + (yc - a.1) / (b.1 - a.1) * (b.0 - a.0);
                xl = xl.min(x);
                xr = xr.max(x);
            }
        }
        if xl > xr {
            continue;
        }
        let xa = ((xl - 0.5).ceil() as i64).max(0);
        let xb = ((xr - 0.5).floor() as i64).min(fw - 1);
        if xa > xb {
            continue;
        }
        // Texture coordinates along the row: (S, T, W) = inv · (x, y, 1), linear in x.
        let xc = xa as f64 + 0.5;
        let sv = m[0][0] * xc + m[0][1] * yc + m[0][2];
        let tv = m[1][0] * xc + m[1][1] * yc + m[1][2];
        let wv = m[2][0] * xc + m[2][1] * yc + m[2][2];
        let (ds, dt, dw) = (m[0][0], m[1][0], m[2][0]);
        // Mip level from the texel footprint of one pixel at the span's middle.
        let xm = (xa + xb) as f64 * 0.5 + 0.5;
        let (level, foot, dy) = {
            let at = |x: f64, y: f64| {
                let w = m[2][0] * x + m[2][1] * y + m[2][2];
                (
                    (m[0][0] * x + m[0][1] * y + m[0][2]) / w,
                    (m[1][0] * x + m[1][1] * y + m[1][2]) / w,
                )
            };
            let p = at(xm, yc);
            let px = at(xm + 1.0, yc);
            let py = at(xm, yc + 1.0);
            let fx = ((px.0 - p.0).powi(2) + (px.1 - p.1).powi(2)).sqrt();
            let fy = ((py.0 - p.0).powi(2) + (py.1 - p.1).powi(2)).sqrt();
            let foot = fx.max(fy);
            let level = (foot.max(1.0).log2().floor() as usize).min(tex.level_count() - 1);
            let dy = ((py.0 - p.0) as f32, (py.1 - p.1) as f32);
            (level, foot / f64::from(1u32 << level), dy)
        };
        let row = &mut buf[y as usize * stride..(y as usize + 1) * stride];
        let covered = &mut canvas.covered[y as usize * fw as usize..(y as usize + 1) * fw as usize];
        let lv = &tex.levels[level];
        let k = lv.w as f32 / tex.levels[0].w as f32;
        let span = Span {
            row,
            covered,
            xa: xa as usize,
            xb: xb as usize,
            sv: (sv, ds),
            tv: (tv, dt),
            wv: (wv, dw),
            dy,
            scale: k,
        };
        let gain = (shade.gain * 256.0) as u32;
        match (tex.channels, shade.glass) {
            // Minified opaque surfaces: the mip level already averages, nearest is enough.
            (3, None) if foot >= 1.0 => nearest_span(span, lv, gain),
            (3, None) => fill_span::<3, false>(span, lv, gain, None),
            (3, glass) => fill_span::<3, true>(span, lv, gain, glass),
            (_, glass) => fill_span::<4, false>(span, lv, gain, glass),
        }
    }
}

/// One row's run of pixels and its texture coordinates `(value at xa, step per pixel)`.
struct Span<'a> {
    row: &'a mut [u8],
    covered: &'a mut [bool],
    xa: usize,
    xb: usize,
    sv: (f64, f64),
    tv: (f64, f64),
    wv: (f64, f64),
    /// Texel step (level 0) from one pixel to the one below, at the span's middle.
    dy: (f32, f32),
    scale: f32,
}

/// Pixels between exact perspective divisions (texture coordinates are interpolated linearly
/// in between; the error is far below a texel at the sizes drawn here).
const SUBDIV: usize = 16;

/// Fills the uncovered pixels of a span with the nearest texels of an opaque level, times
/// `gain/256`.
fn nearest_span(sp: Span<'_>, lv: &Level, gain: u32) {
    let (xmax, ymax) = (lv.w as i32 - 1, lv.h as i32 - 1);
    let n = sp.xb + 1 - sp.xa;
    let at = |i: usize| {
        let k = i as f64;
        let wv = sp.wv.0 + sp.wv.1 * k;
        (
            ((sp.sv.0 + sp.sv.1 * k) / wv) as f32 * sp.scale,
            ((sp.tv.0 + sp.tv.1 * k) / wv) as f32 * sp.scale,
        )
    };
    let mut i = 0;
    let mut p0 = at(0);
    while i < n {
        let e = (i + SUBDIV).min(n);
        let p1 = at(e);
        let inv = 1.0 / (e - i) as f32;
        let (ds, dt) = ((p1.0 - p0.0) * inv, (p1.1 - p0.1) * inv);
        let (mut s, mut t) = p0;
        for px in sp.xa + i..sp.xa + e {
            let (x, y) = (
                (s as i32).clamp(0, xmax) as usize,
                (t as i32).clamp(0, ymax) as usize,
            );
            s += ds;
            t += dt;
            if sp.covered[px] {
                continue;
            }
            sp.covered[px] = true;
            let src = &lv.data[(y * lv.w + x) * 3..(y * lv.w + x) * 3 + 3];
            let o = &mut sp.row[px * 3..px * 3 + 3];
            for k in 0..3 {
                o[k] = ((u32::from(src[k]) * gain) >> 8).min(255) as u8;
            }
        }
        i = e;
        p0 = p1;
    }
}

/// Fills the uncovered pixels of a span with bilinear samples of `lv` (fixed-point weights),
/// multiplied by `gain/256`, with the glass effects when `GLASS`; with 4 channels, only texels at
/// least half opaque are drawn.
fn fill_span<const CH: usize, const GLASS: bool>(
    sp: Span<'_>,
    lv: &Level,
    gain: u32,
    glass: Option<Glass>,
) {
    let glass = glass.unwrap_or(Glass {
        pitch: 1.0,
        grid_depth: 0.0,
        glare_at: (0.0, 0.0),
        glare_radius: 1.0,
        glare: 0.0,
        point_sampled: true,
    });
    let glass_k = 256.0 / glass.pitch;
    let grid_keep = ((1.0 - glass.grid_depth) * 256.0) as u32;
    // The glare falls off as (1 − r²/R²)³ out to twice its radius.
    let glare_inv = 1.0 / (4.0 * glass.glare_radius * glass.glare_radius);
    let (w, h) = (lv.w as i32, lv.h as i32);
    let (xmax, ymax) = ((w - 1) * 256, (h - 1) * 256);
    let data = &lv.data[..];
    let at = |i: usize| {
        let n = (i - sp.xa) as f64;
        let wv = sp.wv.0 + sp.wv.1 * n;
        (
            ((sp.sv.0 + sp.sv.1 * n) / wv) as f32,
            ((sp.tv.0 + sp.tv.1 * n) / wv) as f32,
        )
    };
    let mut x = sp.xa;
    let mut p0 = at(x);
    while x <= sp.xb {
        let xe = (x + SUBDIV).min(sp.xb + 1);
        let p1 = at(xe);
        let inv = 1.0 / (xe - x) as f32;
        let (dss, dts) = ((p1.0 - p0.0) * inv, (p1.1 - p0.1) * inv);
        let (mut s, mut t) = (p0.0, p0.1);
        for px in x..xe {
            let (ss, tt) = (s, t);
            s += dss;
            t += dts;
            if sp.covered[px] {
                continue;
            }
            let (ls, lt) = (ss * sp.scale - 0.5, tt * sp.scale - 0.5);
            let xi = ((ls * 256.0) as i32).clamp(0, xmax);
            let yi = ((lt * 256.0) as i32).clamp(0, ymax);
            let (x0, y0) = ((xi >> 8) as usize, (yi >> 8) as usize);
            let (fx, fy) = ((xi & 255) as u32, (yi & 255) as u32);
            let dx = if x0 + 1 < lv.w { CH } else { 0 };
            let dy = if y0 + 1 < lv.h { lv.w * CH } else { 0 };
            let i00 = (y0 * lv.w + x0) * CH;
            let top = &data[i00..i00 + dx + CH];
            let bot = &data[i00 + dy..i00 + dy + dx + CH];
            let mut c = [0u32; CH];
            for k in 0..CH {
                let a = u32::from(top[k]) * (256 - fx) + u32::from(top[dx + k]) * fx;
                let b = u32::from(bot[k]) * (256 - fx) + u32::from(bot[dx + k]) * fx;
                c[k] = (a * (256 - fy) + b * fy) >> 16;
            }
            if CH == 4 && c[CH - 1] < 128 {
                continue;
            }
            let (mut g, mut add) = (gain, 0u32);
            if GLASS {
                // The pixel grid: dark lines over a fifth of each cell.
                if glass.point_sampled {
                    let (gs, gt) = ((ss * glass_k) as i32 & 255, (tt * glass_k) as i32 & 255);
                    if gs < GRID_LINE_256 || gt < GRID_LINE_256 {
                        g = (g * grid_keep) >> 8;
                    }
                } else {
                    // The pixel's footprint spans |ds/dx| + |ds/dy| texels along s (and so for t).
                    let cs = line_cover(ss, dss.abs() + sp.dy.0.abs(), glass.pitch);
                    let ct = line_cover(tt, dts.abs() + sp.dy.1.abs(), glass.pitch);
                    let dark = cs + ct - cs * ct;
                    g = (g as f32 * (1.0 - glass.grid_depth * dark)) as u32;
                }
                let (ddx, ddy) = (ss - glass.glare_at.0, tt - glass.glare_at.1);
                let r2 = (ddx * ddx + ddy * ddy) * glare_inv;
                if r2 < 1.0 {
                    let f = 1.0 - r2;
                    add = (glass.glare * f * f * f) as u32;
                }
            }
            sp.covered[px] = true;
            let o = &mut sp.row[px * 3..px * 3 + 3];
            for k in 0..3 {
                o[k] = (((c[k] * g) >> 8) + add).min(255) as u8;
            }
        }
        x = xe;
        p0 = p1;
    }
}

/// Width of the grid's line in 256ths of a cell, and as a fraction of a cell.
const GRID_LINE_256: i32 = 51;
const GRID_LINE: f32 = GRID_LINE_256 as f32 / 256.0;

/// Fraction of the texel interval `[x − w/2, x + w/2]` under the grid's lines (the first
/// [`GRID_LINE`] of each cell of `pitch` texels); at `x` itself for a footprint under a
/// thousandth of a texel.
fn line_cover(x: f32, w: f32, pitch: f32) -> f32 {
    let l = GRID_LINE * pitch;
    // Line length in [0, v): whole cells, then the part of the last one.
    let under = |v: f32| {
        let k = (v / pitch).floor();
        k * l + (v - k * pitch).clamp(0.0, l)
    };
    if w < 1e-3 {
        let f = x / pitch - (x / pitch).floor();
        return if f < GRID_LINE { 1.0 } else { 0.0 };
    }
    ((under(x + 0.5 * w) - under(x - 0.5 * w)) / w).clamp(0.0, 1.0)
}

#[cfg(test)]
mod tests {
    use super::*;
    use image::Rgb;

    /// A camera `d` m in front of the origin looking along +Z, `w × h` pixels.
    fn facing(d: f64, width: u32, height: u32) -> Camera {
        Camera {
            pos: [0.0, 0.0, -d],
            yaw: 0.0,
            pitch: 0.0,
            roll: 0.0,
            hfov: 1.2,
            width,
            height,
        }
    }

    #[test]
    fn a_facing_quad_lands_where_its_corners_project() {
        let cam = facing(2.0, 200, 100);
        let tex = Texture::rgb(&RgbImage::from_pixel(100, 50, Rgb([200, 10, 10])));
        // A 1 m × 0.5 m quad centred on the optical axis.
        let quad = Quad {
            origin: v3(-0.5, 0.25, 0.0),
            axis_s: v3(0.01, 0.0, 0.0),
            axis_t: v3(0.0, -0.01, 0.0),
        };
        let mut canvas = Canvas::new(200, 100);
        draw_quad(&mut canvas, &cam, &quad, &tex, Shade::PLAIN);
        let frame = canvas.image;
        let corners = quad.corners(100.0, 50.0);
        let tl = cam.project(corners[0]).unwrap();
        let br = cam.project(corners[2]).unwrap();
        // Inside is red, outside untouched.
        let mid = frame.get_pixel(100, 50);
        assert_eq!(mid.0, [200, 10, 10]);
        assert_eq!(frame.get_pixel((tl.0 - 3.0) as u32, 50).0, [0, 0, 0]);
        assert_eq!(frame.get_pixel((br.0 + 3.0) as u32, 50).0, [0, 0, 0]);
        assert_eq!(
            frame.get_pixel((tl.0 + 2.0) as u32, (tl.1 + 2.0) as u32).0,
            [200, 10, 10]
        );
    }

    /// A white screen behind a pixel grid (period 1.6 texels, lines 0.3 deep), seen face on from
    /// `d` m: the gray levels of the middle 60 × 30 pixels.
    fn screen_through_glass(d: f64, point_sampled: bool) -> Vec<f64> {
        let cam = facing(d, 400, 300);
        let tex = Texture::rgb(&RgbImage::from_pixel(256, 160, Rgb([200, 200, 200])));
        let quad = Quad {
            origin: v3(-0.512, 0.32, 0.0),
            axis_s: v3(0.004, 0.0, 0.0),
            axis_t: v3(0.0, -0.004, 0.0),
        };
        let glass = Glass {
            pitch: 1.6,
            grid_depth: 0.3,
            glare_at: (0.0, 0.0),
            glare_radius: 1.0,
            glare: 0.0,
            point_sampled,
        };
        let mut canvas = Canvas::new(400, 300);
        let shade = Shade {
            gain: 1.0,
            glass: Some(glass),
        };
        draw_quad(&mut canvas, &cam, &quad, &tex, shade);
        let mut out = Vec::new();
        for y in 135..165 {
            for x in 170..230 {
                out.push(f64::from(canvas.image.get_pixel(x, y).0[1]));
            }
        }
        out
    }

    fn mean_and_spread(v: &[f64]) -> (f64, f64) {
        let m = v.iter().sum::<f64>() / v.len() as f64;
        let var = v.iter().map(|x| (x - m) * (x - m)).sum::<f64>() / v.len() as f64;
        (m, var.sqrt())
    }

    #[test]
    fn the_pixel_grid_is_averaged_over_each_pixel_and_resolved_close_up() {
        // From 2.6 m a pixel spans 2.2 texels (1.4 grid cells), as the AXIS-like screens of
        // rendered recordings do: the sensor averages the lines into an even veil; sampling a
        // point per pixel beats them into moiré of their full depth.
        let (area_mean, area_spread) = mean_and_spread(&screen_through_glass(2.6, false));
        let (point_mean, point_spread) = mean_and_spread(&screen_through_glass(2.6, true));
        // The lines cover 36 % of the glass: 200 · (1 − 0.3 · 0.36) = 178.4 on average either way.
        assert!((area_mean - 178.4).abs() < 2.0, "area mean {area_mean}");
        assert!((point_mean - 178.4).abs() < 6.0, "point mean {point_mean}");
        // What is left is the box filter's own aliasing (about 4 levels here, against 29).
        assert!(area_spread < 5.0, "area-sampled grid spread {area_spread}");
        assert!(
            point_spread > 20.0,
            "point-sampled grid spread {point_spread}"
        );
        // From 0.3 m a grid cell is 6 pixels wide: its lines are seen, nearly at full depth.
        let near = screen_through_glass(0.3, false);
        let darkest = near.iter().cloned().fold(f64::INFINITY, f64::min);
        let lightest = near.iter().cloned().fold(0.0, f64::max);
        assert!(darkest <= 150.0, "the resolved lines reach only {darkest}");
        assert_eq!(lightest, 200.0);
    }

    #[test]
    fn a_quad_behind_the_camera_draws_nothing_and_one_crossing_it_is_clipped() {
        let cam = Camera {
            pos: [0.0, 1.0, 0.0],
            yaw: 0.0,
            pitch: 0.0,
            roll: 0.0,
            hfov: 1.2,
            width: 64,
            height: 48,
        };
        let tex = Texture::rgb(&RgbImage::from_pixel(40, 40, Rgb([9, 9, 9])));
        let mut canvas = Canvas::new(64, 48);
        let behind = Quad {
            origin: v3(-1.0, 2.0, -3.0),
            axis_s: v3(0.05, 0.0, 0.0),
            axis_t: v3(0.0, -0.05, 0.0),
        };
        draw_quad(&mut canvas, &cam, &behind, &tex, Shade::PLAIN);
        assert!(canvas.image.pixels().all(|p| p.0 == [0, 0, 0]));
        // A floor running from behind the camera to far ahead: the lower half gets drawn.
        let floor = Quad {
            origin: v3(-20.0, 0.0, -20.0),
            axis_s: v3(1.0, 0.0, 0.0),
            axis_t: v3(0.0, 0.0, 1.0),
        };
        draw_quad(&mut canvas, &cam, &floor, &tex, Shade::PLAIN);
        assert_eq!(canvas.image.get_pixel(32, 47).0, [9, 9, 9]);
        assert_eq!(canvas.image.get_pixel(32, 5).0, [0, 0, 0]);
        // A second quad over covered pixels leaves them alone: nearer quads are drawn first.
        let red = Texture::rgb(&RgbImage::from_pixel(40, 40, Rgb([200, 0, 0])));
        let wall = Quad {
            origin: v3(-20.0, 20.0, 5.0),
            axis_s: v3(1.0, 0.0, 0.0),
            axis_t: v3(0.0, -1.0, 0.0),
        };
        draw_quad(&mut canvas, &cam, &wall, &red, Shade::PLAIN);
        assert_eq!(canvas.image.get_pixel(32, 47).0, [9, 9, 9]);
        assert_eq!(canvas.image.get_pixel(32, 5).0, [200, 0, 0]);
    }
}
