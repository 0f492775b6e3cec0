//! Camera-like degradations of an image of a screen: perspective, defocus and motion blur,
//! noise, JPEG, moiré, glare, low contrast, scanlines and partial occlusion.

use image::{Rgb, Rgb32FImage};
use rand::Rng;

/// A 3×3 homography, row-major, mapping `dst` pixel coordinates to `src` coordinates.
pub type Homography = [f64; 9];

/// The homography that maps the four points `from` onto the four points `to`
/// (`None` if the points are degenerate).
pub fn homography(from: [(f64, f64); 4], to: [(f64, f64); 4]) -> Option<Homography> {
    // Solve the 8×8 linear system of the direct linear transform with h33 = 1.
    let mut a = [[0.0f64; 9]; 8];
    for i in 0..4 {
        let (x, y) = from[i];
        let (u, v) = to[i];
        a[2 * i] = [x, y, 1.0, 0.0, 0.0, 0.0, -u * x, -u * y, u];
        a[2 * i + 1] = [0.0, 0.0, 0.0, x, y, 1.0, -v * x, -v * y, v];
    }
    for col in 0..8 {
        let pivot = (col..8).max_by(|&r, &s| a[r][col].abs().total_cmp(&a[s][col].abs()))?;
        if a[pivot][col].abs() < 1e-12 {
            return None;
        }
        a.swap(col, pivot);
        for r in 0..8 {
            if r != col {
                let f = a[r][col] / a[col][col];
                let pivot_row = a[col];
                for (v, p) in a[r][col..].iter_mut().zip(&pivot_row[col..]) {
                    *v -= f * p;
                }
            }
        }
    }
    let mut h = [0.0; 9];
    for i in 0..8 {
        h[i] = a[i][8] / a[i][i];
    }
    h[8] = 1.0;
    Some(h)
}

/// Applies a homography to a point.
pub fn apply(h: &Homography, x: f64, y: f64) -> (f64, f64) {
    let w = h[6] * x + h[7] * y + h[8];
    (
        (h[0] * x + h[1] * y + h[2]) / w,
        (h[3] * x + h[4] * y + h[5]) / w,
    )
}

/// Bilinear sample with edge clamping.
pub fn sample(img: &Rgb32FImage, x: f64, y: f64) -> [f32; 3] {
    let (w, h) = (img.width() as i64, img.height() as i64);
    let x = x.clamp(0.0, (w - 1) as f64);
    let y = y.clamp(0.0, (h - 1) as f64);
    let (x0, y0) = (x.floor() as i64, y.floor() as i64);
    let (x1, y1) = ((x0 + 1).min(w - 1), (y0 + 1).min(h - 1));
    let (fx, fy) = ((x - x0 as f64) as f32, (y - y0 as f64) as f32);
    let p = |xx: i64, yy: i64| img.get_pixel(xx as u32, yy as u32).0;
    let (a, b, c, d) = (p(x0, y0), p(x1, y0), p(x0, y1), p(x1, y1));
    let mut out = [0.0; 3];
    for k in 0..3 {
        let top = a[k] + (b[k] - a[k]) * fx;
        let bot = c[k] + (d[k] - c[k]) * fx;
        out[k] = top + (bot - top) * fy;
    }
    out
}

/// Warps `img` into a `w × h` canvas; `dst_to_src` maps output pixels to input pixels.
pub fn warp(img: &Rgb32FImage, dst_to_src: &Homography, w: u32, h: u32) -> Rgb32FImage {
    let mut out = Rgb32FImage::new(w.max(1), h.max(1));
    for (x, y, p) in out.enumerate_pixels_mut() {
        let (sx, sy) = apply(dst_to_src, f64::from(x) + 0.5, f64::from(y) + 0.5);
        *p = Rgb(sample(img, sx - 0.5, sy - 0.5));
    }
    out
}

fn gaussian_kernel(sigma: f32) -> Vec<f32> {
    let r = (sigma * 3.0).ceil().max(1.0) as i32;
    let mut k: Vec<f32> = (-r..=r)
        .map(|i| (-(i * i) as f32 / (2.0 * sigma * sigma)).exp())
        .collect();
    let s: f32 = k.iter().sum();
    k.iter_mut().for_each(|v| *v /= s);
    k
}

/// Separable convolution with clamped edges; `kx`/`ky` are centred kernels.
fn convolve(img: &Rgb32FImage, kx: &[f32], ky: &[f32]) -> Rgb32FImage {
    let (w, h) = (img.width() as i32, img.height() as i32);
    let mut tmp = Rgb32FImage::new(w as u32, h as u32);
    let rx = (kx.len() / 2) as i32;
    for y in 0..h {
        for x in 0..w {
            let mut acc = [0.0f32; 3];
            for (i, kv) in kx.iter().enumerate() {
                let sx = (x + i as i32 - rx).clamp(0, w - 1);
                let p = img.get_pixel(sx as u32, y as u32).0;
                for c in 0..3 {
                    acc[c] += p[c] * kv;
                }
            }
            tmp.put_pixel(x as u32, y as u32, Rgb(acc));
        }
    }
    let ry = (ky.len() / 2) as i32;
    let mut out = Rgb32FImage::new(w as u32, h as u32);
    for y in 0..h {
        for x in 0..w {
            let mut acc = [0.0f32; 3];
            for (i, kv) in ky.iter().enumerate() {
                let sy = (y + i as i32 - ry).clamp(0, h - 1);
                let p = tmp.get_pixel(x as u32, sy as u32).0;
                for c in 0..3 {
                    acc[c] += p[c] * kv;
                }
            }
            out.put_pixel(x as u32, y as u32, Rgb(acc));
        }
    }
    out
}

/// Gaussian defocus blur.
pub fn gaussian_blur(img: &Rgb32FImage, sigma: f32) -> Rgb32FImage {
    if sigma < 0.2 {
        return img.clone();
    }
    let k = gaussian_kernel(sigma);
    convolve(img, &k, &k)
}

/// Motion blur along x and y by box kernels of the given lengths (in pixels).
pub fn motion_blur(img: &Rgb32FImage, len_x: usize, len_y: usize) -> Rgb32FImage {
    let bx = vec![1.0 / len_x.max(1) as f32; len_x.max(1) | 1];
    let by = vec![1.0 / len_y.max(1) as f32; len_y.max(1) | 1];
    let norm = |k: Vec<f32>| {
        let s: f32 = k.iter().sum();
        k.into_iter().map(|v| v / s).collect::<Vec<_>>()
    };
    convolve(img, &norm(bx), &norm(by))
}

fn gauss<R: Rng>(rng: &mut R) -> f32 {
    let u1: f32 = rng.random_range(1e-6..1.0);
    let u2: f32 = rng.random();
    (-2.0 * u1.ln()).sqrt() * (std::f32::consts::TAU * u2).cos()
}

/// Adds Gaussian sensor noise of standard deviation `sigma` (0..1 scale).
pub fn noise<R: Rng>(img: &mut Rgb32FImage, rng: &mut R, sigma: f32) {
    for p in img.pixels_mut() {
        let luma = gauss(rng) * sigma;
        for c in 0..3 {
            p.0[c] += luma + gauss(rng) * sigma * 0.3;
        }
    }
}

/// Moiré: the beat of two fine gratings, as a camera sees a pixel grid.
pub fn moire<R: Rng>(img: &mut Rgb32FImage, rng: &mut R, amplitude: f32) {
    let f1 = rng.random_range(0.3f32..0.5);
    let f2 = f1 + rng.random_range(0.01f32..0.05);
    let angle = rng.random_range(-0.4f32..0.4);
    let (sa, ca) = angle.sin_cos();
    for (x, y, p) in img.enumerate_pixels_mut() {
        let t = x as f32 * ca + y as f32 * sa;
        let m = (t * f1 * std::f32::consts::TAU).sin() * (t * f2 * std::f32::consts::TAU).sin();
        for c in 0..3 {
            p.0[c] += m * amplitude;
        }
    }
}

/// Glare: a soft bright blob (a lamp reflected in the screen glass).
pub fn glare<R: Rng>(img: &mut Rgb32FImage, rng: &mut R, strength: f32) {
    let (w, h) = (img.width() as f32, img.height() as f32);
    let cx = rng.random_range(0.0..w);
    let cy = rng.random_range(-0.5 * h..1.5 * h);
    let r = rng.random_range(0.3..1.5) * h.max(w * 0.2);
    for (x, y, p) in img.enumerate_pixels_mut() {
        let d2 = ((x as f32 - cx).powi(2) + (y as f32 - cy).powi(2)) / (r * r);
        let g = strength * (-d2).exp();
        for c in 0..3 {
            p.0[c] = p.0[c] + (1.0 - p.0[c]) * g;
        }
    }
}

/// Contrast around the mean and gamma.
pub fn contrast(img: &mut Rgb32FImage, factor: f32, gamma: f32) {
    let n = (img.width() * img.height()).max(1) as f32;
    let mean: f32 = img
        .pixels()
        .map(|p| (p.0[0] + p.0[1] + p.0[2]) / 3.0)
        .sum::<f32>()
        / n;
    for p in img.pixels_mut() {
        for c in 0..3 {
            let v = (mean + (p.0[c] - mean) * factor).clamp(0.0, 1.0);
            p.0[c] = v.powf(gamma);
        }
    }
}

/// Darkens every `period`-th row (CRT and LCD scanlines seen by a camera).
pub fn scanlines(img: &mut Rgb32FImage, period: u32, depth: f32) {
    let period = period.max(2);
    for (_, y, p) in img.enumerate_pixels_mut() {
        if y % period == 0 {
            for c in 0..3 {
                p.0[c] *= 1.0 - depth;
            }
        }
    }
}

/// A translucent band of a colour across part of the image (a cable, a finger, a reflection).
pub fn occlusion<R: Rng>(img: &mut Rgb32FImage, rng: &mut R, alpha: f32) {
    let (w, h) = (img.width() as f32, img.height() as f32);
    let color = [
        rng.random::<f32>(),
        rng.random::<f32>(),
        rng.random::<f32>(),
    ];
    let vertical = rng.random_bool(0.5);
    let thick = rng.random_range(0.05..0.25) * if vertical { w.min(h * 2.0) } else { h };
    let pos = rng.random_range(0.0..if vertical { w } else { h });
    let slope = rng.random_range(-0.3f32..0.3);
    for (x, y, p) in img.enumerate_pixels_mut() {
        let d = if vertical {
            x as f32 - (pos + slope * y as f32)
        } else {
            y as f32 - (pos + slope * x as f32)
        };
        if d.abs() < thick / 2.0 {
            for (v, c) in p.0.iter_mut().zip(color) {
                *v = *v * (1.0 - alpha) + c * alpha;
            }
        }
    }
}

/// JPEG round trip at `quality` (1..=100).
pub fn jpeg(img: &Rgb32FImage, quality: u8) -> Rgb32FImage {
    let rgb = crate::draw::to_rgb8(img);
    let mut buf = Vec::new();
    let enc = image::codecs::jpeg::JpegEncoder::new_with_quality(&mut buf, quality.clamp(1, 100));
    if rgb.write_with_encoder(enc).is_err() {
        return img.clone();
    }
    match image::load_from_memory_with_format(&buf, image::ImageFormat::Jpeg) {
        Ok(d) => crate::draw::from_rgb8(&d.to_rgb8()),
        Err(_) => img.clone(),
    }
}

/// Resizes with a box/bilinear filter (area averaging when shrinking).
pub fn resize(img: &Rgb32FImage, w: u32, h: u32) -> Rgb32FImage {
    image::imageops::resize(
        img,
        w.max(1),
        h.max(1),
        image::imageops::FilterType::Triangle,
    )
}

/// How strongly to degrade: `0` is a clean screenshot, `1` a hard camera view.
#[derive(Debug, Clone, Copy)]
pub struct Degradation {
    /// Overall severity 0..1.
    pub severity: f32,
}

impl Degradation {
    /// Applies a random mix of the degradations above, scaled by severity. `text_px` is the
    /// text height in pixels, which sets the blur scale.
    pub fn apply<R: Rng>(&self, img: &Rgb32FImage, rng: &mut R, text_px: f32) -> Rgb32FImage {
        let s = self.severity.clamp(0.0, 1.0);
        let mut out = img.clone();
        if rng.random_bool((0.5 * s) as f64) {
            contrast(
                &mut out,
                rng.random_range(0.25..1.0),
                rng.random_range(0.6..1.6),
            );
        }
        if rng.random_bool((0.2 * s) as f64) {
            let a = rng.random_range(0.02..0.08);
            moire(&mut out, rng, a);
        }
        if rng.random_bool((0.25 * s) as f64) {
            let a = rng.random_range(0.2..0.7);
            glare(&mut out, rng, a);
        }
        if rng.random_bool((0.15 * s) as f64) {
            scanlines(
                &mut out,
                rng.random_range(2..5),
                rng.random_range(0.1..0.35),
            );
        }
        if rng.random_bool((0.12 * s) as f64) {
            let a = rng.random_range(0.15..0.4);
            occlusion(&mut out, rng, a);
        }
        if rng.random_bool((0.5 * s) as f64) {
            let sigma = rng.random_range(0.2..0.09 * text_px.max(4.0)) * s.max(0.3);
            out = gaussian_blur(&out, sigma);
        }
        if rng.random_bool((0.25 * s) as f64) {
            let len = (rng.random_range(0.0..0.18) * text_px * s) as usize;
            let vertical = rng.random_bool(0.3);
            out = if vertical {
                motion_blur(&out, 1, len)
            } else {
                motion_blur(&out, len, 1)
            };
        }
        if rng.random_bool((0.6 * s) as f64) {
            let sigma = rng.random_range(0.0..0.06) * s;
            noise(&mut out, rng, sigma);
        }
        if rng.random_bool((0.4 * s) as f64) {
            out = jpeg(&out, rng.random_range(25..90));
        }
        out
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn homography_maps_corners() {
        let from = [(0.0, 0.0), (10.0, 0.0), (10.0, 5.0), (0.0, 5.0)];
        let to = [(1.0, 2.0), (12.0, 1.0), (11.0, 7.0), (0.0, 6.0)];
        let h = homography(from, to).unwrap();
        for (f, t) in from.iter().zip(to.iter()) {
            let (x, y) = apply(&h, f.0, f.1);
            assert!((x - t.0).abs() < 1e-9 && (y - t.1).abs() < 1e-9);
        }
        assert!(homography([(0.0, 0.0); 4], to).is_none());
    }

    #[test]
    fn blur_keeps_mean_and_lowers_contrast() {
        let mut img = Rgb32FImage::new(20, 20);
        for (x, _, p) in img.enumerate_pixels_mut() {
            *p = Rgb(if x % 2 == 0 { [1.0; 3] } else { [0.0; 3] });
        }
        let b = gaussian_blur(&img, 1.5);
        let v = b.get_pixel(10, 10).0[0];
        assert!((v - 0.5).abs() < 0.1, "{v}");
    }
}
