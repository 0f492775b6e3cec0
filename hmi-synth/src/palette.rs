//! Screen colour schemes: dark and light themes, coloured panels, low-contrast cases.

use crate::draw;
use image::Rgb32FImage;
use rand::Rng;
use rand::seq::IndexedRandom;

/// A text colour on a background colour.
#[derive(Debug, Clone, Copy)]
pub struct Palette {
    /// Text colour (0..1 RGB).
    pub fg: [f32; 3],
    /// Background colour (0..1 RGB).
    pub bg: [f32; 3],
}

const DARK_FG: &[[u8; 3]] = &[
    [0, 255, 0],
    [80, 255, 80],
    [255, 255, 255],
    [230, 230, 230],
    [255, 255, 0],
    [0, 255, 255],
    [255, 60, 60],
    [255, 176, 0],
    [120, 200, 255],
    [180, 255, 180],
];
const LIGHT_FG: &[[u8; 3]] = &[
    [0, 0, 0],
    [30, 30, 30],
    [0, 0, 140],
    [140, 0, 0],
    [0, 100, 0],
    [60, 60, 60],
    [0, 0, 255],
];

fn f(c: [u8; 3]) -> [f32; 3] {
    [
        f32::from(c[0]) / 255.0,
        f32::from(c[1]) / 255.0,
        f32::from(c[2]) / 255.0,
    ]
}

fn luma(c: [f32; 3]) -> f32 {
    0.299 * c[0] + 0.587 * c[1] + 0.114 * c[2]
}

impl Palette {
    /// A random scheme, in the proportions seen on controls.
    pub fn random<R: Rng>(rng: &mut R) -> Palette {
        let r: f32 = rng.random();
        let jitter = |rng: &mut R, c: [f32; 3], a: f32| {
            c.map(|v| (v + rng.random_range(-a..a)).clamp(0.0, 1.0))
        };
        if r < 0.4 {
            let bg = jitter(rng, [0.05, 0.05, 0.07], 0.05);
            let c = f(*DARK_FG.choose(rng).unwrap_or(&[255, 255, 255]));
            let fg = jitter(rng, c, 0.08);
            Palette { fg, bg }
        } else if r < 0.75 {
            let g = rng.random_range(0.72..1.0);
            let bg = jitter(rng, [g, g, g], 0.04);
            let c = f(*LIGHT_FG.choose(rng).unwrap_or(&[0, 0, 0]));
            let fg = jitter(rng, c, 0.05);
            Palette { fg, bg }
        } else if r < 0.82 {
            Palette {
                fg: f([255, 255, 0]),
                bg: jitter(rng, f([0, 0, 140]), 0.08),
            }
        } else {
            // Any two colours with enough luminance difference (sometimes little).
            let min_diff = if rng.random_bool(0.2) { 0.18 } else { 0.35 };
            loop {
                let a = [rng.random(), rng.random(), rng.random()];
                let b = [rng.random(), rng.random(), rng.random()];
                if (luma(a) - luma(b)).abs() >= min_diff {
                    return Palette { fg: a, bg: b };
                }
            }
        }
    }

    /// A background canvas: flat, or with a soft gradient.
    pub fn background<R: Rng>(&self, w: u32, h: u32, rng: &mut R) -> Rgb32FImage {
        let mut img = draw::filled(w, h, self.bg);
        if rng.random_bool(0.3) {
            let g = rng.random_range(-0.12f32..0.12);
            let horizontal = rng.random_bool(0.5);
            let (wf, hf) = (w.max(1) as f32, h.max(1) as f32);
            for (x, y, p) in img.enumerate_pixels_mut() {
                let t = if horizontal {
                    x as f32 / wf
                } else {
                    y as f32 / hf
                } - 0.5;
                for c in 0..3 {
                    p.0[c] = (p.0[c] + g * t).clamp(0.0, 1.0);
                }
            }
        }
        img
    }
}
