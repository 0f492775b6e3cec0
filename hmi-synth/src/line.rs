//! Text-line samples for training and measuring the recogniser: a text from the samplers,
//! drawn in a vendored font and a screen palette, degraded as a camera sees it, cropped the way
//! the reader's segmentation crops a line.

use crate::augment::{self, Degradation};
use crate::draw::{self, Rect};
use crate::fonts::{FontKind, FontSpec, Split, fonts_of, training_fonts};
use crate::palette::Palette;
use crate::text::{TextKind, TextSampler};
use ab_glyph::FontRef;
use image::RgbImage;
use rand::Rng;

/// One rendered line and its truth.
#[derive(Debug, Clone)]
pub struct LineSample {
    /// The crop, in RGB, as the segmentation would hand it over.
    pub image: RgbImage,
    /// The exact text drawn.
    pub text: String,
    /// What kind of text it is.
    pub kind: TextKind,
    /// The font file it was drawn with.
    pub font: &'static str,
}

/// Draws training or held-out lines.
pub struct LineGenerator<'a> {
    sampler: TextSampler<'a>,
    fonts: Vec<(&'static FontSpec, FontRef<'static>)>,
    split: Split,
    camera_share: f32,
}

fn parsed(
    specs: Vec<&'static FontSpec>,
) -> Result<Vec<(&'static FontSpec, FontRef<'static>)>, crate::SynthError> {
    let fonts = specs
        .into_iter()
        .map(|s| s.font().map(|f| (s, f)))
        .collect::<Result<Vec<_>, _>>()?;
    if fonts.is_empty() {
        return Err(crate::SynthError::NoFonts);
    }
    Ok(fonts)
}

impl<'a> LineGenerator<'a> {
    /// A generator of one split's fonts and texts, with G-code lines from `corpus`.
    pub fn new(corpus: &'a [String], split: Split) -> Result<Self, crate::SynthError> {
        Ok(Self {
            sampler: TextSampler::new(corpus),
            fonts: parsed(fonts_of(split))?,
            split,
            camera_share: 0.0,
        })
    }

    /// Draws training lines with the extra training fonts too ([`crate::fonts::training_fonts`]);
    /// a held-out generator is left as it is. Without this a seed's data is as it always was.
    pub fn with_extra_fonts(mut self, extra: bool) -> Result<Self, crate::SynthError> {
        if extra && self.split == Split::Train {
            self.fonts = parsed(training_fonts(true))?;
        }
        Ok(self)
    }

    /// Draws this share of the lines (0..=1) as a camera across the cell sees them: the line is
    /// sampled down until its text is 5.5–9 px high, degraded at that size (blur, noise and JPEG
    /// act on the camera's pixels) and enlarged again, as the pipeline enlarges small screen
    /// crops. With the default 0 no extra random numbers are drawn, so the data of a seed is
    /// the same as before the option existed.
    pub fn with_camera_share(mut self, share: f32) -> Self {
        self.camera_share = share.clamp(0.0, 1.0);
        self
    }

    /// One sample.
    pub fn sample<R: Rng>(&self, rng: &mut R) -> LineSample {
        // Seven- and fourteen-segment fonts are rarer on real screens; weight them down.
        let (spec, font) = loop {
            let f = &self.fonts[rng.random_range(0..self.fonts.len())];
            let keep = match f.0.kind {
                FontKind::SevenSegment | FontKind::FourteenSegment => rng.random_bool(0.5),
                _ => true,
            };
            if keep {
                break f;
            }
        };
        let (text, kind) = self.sampler.sample(rng, spec.kind, self.split);
        let px = (rng.random_range(9f32.ln()..46f32.ln())).exp();
        let palette = Palette::random(rng);
        let spacing = if rng.random_bool(0.2) {
            rng.random_range(-0.04..0.15) * px
        } else {
            0.0
        };
        let m = draw::metrics(font, px);
        let line_gap = m.height * rng.random_range(1.0..1.5);
        let width = draw::text_width(font, px, &text, spacing);
        let pad = (m.height * 1.2).ceil();
        let (cw, ch) = (
            (width + 2.0 * pad).ceil() as u32,
            (m.height * 3.0 + 2.0 * pad).ceil() as u32,
        );
        let mut canvas = palette.background(cw, ch, rng);
        let baseline = pad + m.height + m.ascent;
        let x0 = pad;
        if spec.kind == FontKind::SevenSegment && rng.random_bool(0.5) {
            // Unlit segments behind the digits, as on an LCD.
            let ghost: String = text
                .chars()
                .map(|c| if c.is_ascii_digit() { '8' } else { c })
                .collect();
            draw::draw_text(
                &mut canvas,
                font,
                px,
                x0,
                baseline,
                &ghost,
                spacing,
                palette.fg,
                rng.random_range(0.05..0.18),
            );
        }
        let ink = draw::draw_text(
            &mut canvas,
            font,
            px,
            x0,
            baseline,
            &text,
            spacing,
            palette.fg,
            1.0,
        );
        if rng.random_bool(0.4) {
            for dir in [-1.0f32, 1.0] {
                if rng.random_bool(0.7) {
                    let (t, _) = self.sampler.sample(rng, spec.kind, self.split);
                    let dx = rng.random_range(-0.5..0.5) * m.height;
                    draw::draw_text(
                        &mut canvas,
                        font,
                        px,
                        x0 + dx,
                        baseline + dir * line_gap,
                        &t,
                        spacing,
                        palette.fg,
                        1.0,
                    );
                }
            }
        }
        if rng.random_bool(0.08) {
            // A widget border beside the field.
            let bx = if rng.random_bool(0.5) {
                ink.x - rng.random_range(0.2..0.6) * m.height
            } else {
                ink.x + ink.w + rng.random_range(0.2..0.6) * m.height
            };
            draw::fill_rect(
                &mut canvas,
                Rect {
                    x: bx,
                    y: 0.0,
                    w: 1.0 + (px / 20.0).floor(),
                    h: ch as f32,
                },
                palette.fg,
            );
        }
        let (canvas, ink) = if rng.random_bool(0.35) {
            perspective(&canvas, ink, m.height, rng)
        } else {
            (canvas, ink)
        };
        let severity = if rng.random_bool(0.2) {
            0.0
        } else {
            rng.random_range(0.0..1.0f32)
        };
        let camera_px = if self.camera_share > 0.0 && rng.random_bool(f64::from(self.camera_share))
        {
            Some(rng.random_range(5.5f32..9.0)).filter(|&c| c < px)
        } else {
            None
        };
        let canvas = if let Some(camera_px) = camera_px {
            let f = camera_px / px;
            let (w, h) = (canvas.width(), canvas.height());
            let small = augment::resize(
                &canvas,
                (w as f32 * f).round() as u32,
                (h as f32 * f).round() as u32,
            );
            // Milder than the full-size degradations: at this size they would make many lines
            // unreadable to a person too.
            let small = Degradation {
                severity: 0.1 + 0.5 * severity,
            }
            .apply(&small, rng, camera_px);
            augment::resize(&small, w, h)
        } else {
            Degradation { severity }.apply(&canvas, rng, px)
        };
        let image = crop_line(&canvas, ink, rng);
        LineSample {
            image,
            text,
            kind,
            font: spec.name,
        }
    }
}

fn perspective<R: Rng>(
    img: &image::Rgb32FImage,
    ink: Rect,
    text_h: f32,
    rng: &mut R,
) -> (image::Rgb32FImage, Rect) {
    let (w, h) = (img.width() as f64, img.height() as f64);
    let j = f64::from(text_h) * 0.12;
    let rot = rng.random_range(-0.025..0.025f64);
    let (cx, cy) = (w / 2.0, h / 2.0);
    let mut dst = [(0.0, 0.0), (w, 0.0), (w, h), (0.0, h)];
    for p in &mut dst {
        let (dx, dy) = (p.0 - cx, p.1 - cy);
        p.0 = cx + dx * rot.cos() - dy * rot.sin() + rng.random_range(-j..=j);
        p.1 = cy + dx * rot.sin() + dy * rot.cos() + rng.random_range(-j..=j);
    }
    let src = [(0.0, 0.0), (w, 0.0), (w, h), (0.0, h)];
    let (Some(fwd), Some(inv)) = (augment::homography(src, dst), augment::homography(dst, src))
    else {
        return (img.clone(), ink);
    };
    let out = augment::warp(img, &inv, img.width(), img.height());
    let corners = [
        (ink.x, ink.y),
        (ink.x + ink.w, ink.y),
        (ink.x + ink.w, ink.y + ink.h),
        (ink.x, ink.y + ink.h),
    ];
    let mut r = Rect::EMPTY;
    for (x, y) in corners {
        let (u, v) = augment::apply(&fwd, f64::from(x), f64::from(y));
        r = r.union(Rect {
            x: u as f32,
            y: v as f32,
            w: 0.01,
            h: 0.01,
        });
    }
    (out, r)
}

/// Crops the ink box with margins like the segmentation leaves (a little above and below,
/// more at the ends), jittered.
fn crop_line<R: Rng>(img: &image::Rgb32FImage, ink: Rect, rng: &mut R) -> RgbImage {
    let mv_top = ink.h * rng.random_range(0.03..0.3);
    let mv_bot = ink.h * rng.random_range(0.03..0.3);
    let mh_l = ink.h * rng.random_range(0.05..0.7);
    let mh_r = ink.h * rng.random_range(0.05..0.7);
    let x0 = (ink.x - mh_l).max(0.0) as u32;
    let y0 = (ink.y - mv_top).max(0.0) as u32;
    let x1 = ((ink.x + ink.w + mh_r).ceil() as u32).min(img.width());
    let y1 = ((ink.y + ink.h + mv_bot).ceil() as u32).min(img.height());
    let sub = image::imageops::crop_imm(
        img,
        x0,
        y0,
        x1.saturating_sub(x0).max(1),
        y1.saturating_sub(y0).max(1),
    )
    .to_image();
    draw::to_rgb8(&sub)
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;
    use rand_chacha::ChaCha8Rng;

    #[test]
    fn samples_are_deterministic_per_seed_and_non_empty() {
        let g = LineGenerator::new(&[], Split::Train).unwrap();
        let a = g.sample(&mut ChaCha8Rng::seed_from_u64(3));
        let b = g.sample(&mut ChaCha8Rng::seed_from_u64(3));
        assert_eq!(a.text, b.text);
        assert_eq!(a.image, b.image);
        assert!(a.image.width() > 2 && a.image.height() > 2);
    }

    #[test]
    fn heldout_lines_use_only_heldout_fonts() {
        let g = LineGenerator::new(&[], Split::Heldout).unwrap();
        let mut rng = ChaCha8Rng::seed_from_u64(9);
        for _ in 0..40 {
            let s = g.sample(&mut rng);
            assert_eq!(
                crate::fonts::font_named(s.font).unwrap().split,
                Split::Heldout
            );
        }
    }
}
