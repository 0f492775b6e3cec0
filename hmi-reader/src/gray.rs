//! Grayscale conversion and contrast correction.

use image::{GrayImage, RgbImage};

/// Luma (ITU-R BT.601 weights) of an RGB image.
pub fn to_gray(img: &RgbImage) -> GrayImage {
    let mut out = GrayImage::new(img.width(), img.height());
    for (o, p) in out.iter_mut().zip(img.as_raw().chunks_exact(3)) {
        let (r, g, b) = (u32::from(p[0]), u32::from(p[1]), u32::from(p[2]));
        // At most (299 + 587 + 114) × 255 + 500, so the quotient is at most 255.
        *o = ((299 * r + 587 * g + 114 * b + 500) / 1000) as u8;
    }
    out
}

/// The values below which `lo` and above which `hi` of the pixels lie.
pub fn percentiles(img: &GrayImage, lo: f32, hi: f32) -> (u8, u8) {
    let mut hist = [0u64; 256];
    for p in img.pixels() {
        hist[usize::from(p.0[0])] += 1;
    }
    let n = (img.width() as u64 * img.height() as u64).max(1) as f64;
    let (mut acc, mut a, mut b) = (0u64, 0u8, 255u8);
    let mut found_a = false;
    for (v, &c) in hist.iter().enumerate() {
        acc += c;
        let q = acc as f64 / n;
        if !found_a && q > f64::from(lo) {
            a = v as u8;
            found_a = true;
        }
        if q >= f64::from(hi) {
            b = v as u8;
            break;
        }
    }
    (a, b.max(a))
}

/// Linear contrast stretch with `clip` (e.g. 0.02 for 2 %) of the pixels clipped at each end
/// (seed 001 §4.3). A flat image is returned unchanged.
pub fn stretch_contrast(img: &GrayImage, clip: f32) -> GrayImage {
    let (lo, hi) = percentiles(img, clip, 1.0 - clip);
    if hi <= lo {
        return img.clone();
    }
    let scale = 255.0 / f32::from(hi - lo);
    let mut lut = [0u8; 256];
    for (v, l) in lut.iter_mut().enumerate() {
        *l = ((v as f32 - f32::from(lo)) * scale)
            .round()
            .clamp(0.0, 255.0) as u8;
    }
    let mut out = img.clone();
    for p in out.pixels_mut() {
        p.0[0] = lut[usize::from(p.0[0])];
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn stretch_spreads_a_narrow_range_and_keeps_order() {
        let mut img = GrayImage::new(100, 1);
        for (x, _, p) in img.enumerate_pixels_mut() {
            p.0[0] = 100 + (x / 2) as u8; // 100..149
        }
        let s = stretch_contrast(&img, 0.02);
        assert_eq!(s.get_pixel(0, 0).0[0], 0);
        assert_eq!(s.get_pixel(99, 0).0[0], 255);
        let v: Vec<u8> = s.pixels().map(|p| p.0[0]).collect();
        assert!(v.windows(2).all(|w| w[0] <= w[1]));
        let flat = GrayImage::from_pixel(5, 5, image::Luma([7]));
        assert_eq!(stretch_contrast(&flat, 0.02), flat);
    }

    #[test]
    fn gray_weights_green_most() {
        let img = RgbImage::from_fn(3, 1, |x, _| {
            image::Rgb(match x {
                0 => [255, 0, 0],
                1 => [0, 255, 0],
                _ => [0, 0, 255],
            })
        });
        let g = to_gray(&img);
        assert!(g.get_pixel(1, 0).0[0] > g.get_pixel(0, 0).0[0]);
        assert!(g.get_pixel(0, 0).0[0] > g.get_pixel(2, 0).0[0]);
    }
}
