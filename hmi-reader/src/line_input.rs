//! The recogniser's input contract: a line crop becomes a gray image 32 pixels high, dark text
//! on a light background, contrast stretched, its width a multiple of 4.
//!
//! Training data goes through this same function (`tend synth-lines`), so what the model sees
//! in training and in use cannot drift apart.

use crate::binarize::{invert, is_light_on_dark};
use crate::gray::stretch_contrast;
use image::{GrayImage, imageops};

/// Height of the recogniser's input.
pub const INPUT_HEIGHT: u32 = 32;
/// Widest input the recogniser takes (longer crops are squeezed to this).
pub const MAX_WIDTH: u32 = 1024;
/// Narrowest input.
pub const MIN_WIDTH: u32 = 16;

/// A prepared line: `INPUT_HEIGHT` rows of `width` gray pixels, row-major.
#[derive(Debug, Clone, PartialEq)]
pub struct LineInput {
    /// Width in pixels (a multiple of 4).
    pub width: u32,
    /// Width of the content before right padding.
    pub content_width: u32,
    /// Pixels, 0 = black.
    pub pixels: Vec<u8>,
    /// Whether the crop was inverted (it showed light text on a dark background).
    pub inverted: bool,
    /// Horizontal scale from the crop to the input (input px per crop px).
    pub scale: f32,
}

/// Prepares a gray line crop.
pub fn prepare_line(crop: &GrayImage) -> LineInput {
    let (w, h) = (crop.width().max(1), crop.height().max(1));
    let inverted = is_light_on_dark(crop);
    let norm = if inverted { invert(crop) } else { crop.clone() };
    let norm = stretch_contrast(&norm, 0.01);
    let scale = INPUT_HEIGHT as f32 / h as f32;
    let content = ((w as f32 * scale).round() as u32).clamp(MIN_WIDTH, MAX_WIDTH);
    let resized = imageops::resize(&norm, content, INPUT_HEIGHT, imageops::FilterType::Triangle);
    let width = content.div_ceil(4) * 4;
    let mut pixels = vec![255u8; (width * INPUT_HEIGHT) as usize];
    for y in 0..INPUT_HEIGHT {
        for x in 0..content {
            pixels[(y * width + x) as usize] = resized.get_pixel(x, y).0[0];
        }
    }
    LineInput {
        width,
        content_width: content,
        pixels,
        inverted,
        scale: content as f32 / w as f32,
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use image::Luma;

    #[test]
    fn dark_screens_are_inverted_and_shape_is_kept() {
        let crop = GrayImage::from_fn(100, 20, |x, y| {
            Luma([if (5..15).contains(&y) && x % 7 == 3 {
                240
            } else {
                10
            }])
        });
        let li = prepare_line(&crop);
        assert!(li.inverted);
        assert_eq!(li.width % 4, 0);
        assert_eq!(li.pixels.len(), (li.width * INPUT_HEIGHT) as usize);
        assert_eq!(li.content_width, 160);
        // Background became light.
        assert!(li.pixels[0] > 200);
    }

    #[test]
    fn tiny_and_huge_crops_are_clamped() {
        let thin = GrayImage::from_pixel(1, 40, Luma([0]));
        assert_eq!(prepare_line(&thin).width, MIN_WIDTH);
        let long = GrayImage::from_pixel(5000, 10, Luma([200]));
        assert_eq!(prepare_line(&long).width, MAX_WIDTH);
    }
}
