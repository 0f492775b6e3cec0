//! The whole reading of a screen: rectify (photos) → gray → segment → recognise → lexicon.

use crate::error::ReaderError;
use crate::geometry::BBox;
use crate::gray::to_gray;
use crate::lexicon::Lexicon;
use crate::line_input::prepare_line;
use crate::recognizer::{Decoder, Recognizer};
use crate::rectify::{self, Quad};
use crate::segment::{SegmentOptions, segment_lines};
use crate::vocab::{MatchOptions, ScreenFields, Vocabulary, read_fields_on};
use image::{GrayImage, RgbImage, imageops};
use serde::Serialize;

/// One line of text read from the image.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct TextLine {
    /// The text (after lexicon correction, if a lexicon is set).
    pub text: String,
    /// Line confidence in 0..1 (geometric mean of the character confidences).
    pub confidence: f32,
    /// Box in the input image's pixels.
    pub bbox: BBox,
    /// Each character with its confidence (as recognised, before lexicon correction).
    #[serde(skip)]
    pub chars: Vec<(char, f32)>,
    /// The recognised text when the lexicon changed it.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub raw_text: Option<String>,
}

/// What was read from one image.
#[derive(Debug, Clone, PartialEq, Serialize, Default)]
pub struct HmiReading {
    /// The lines, in reading order.
    pub lines: Vec<TextLine>,
    /// What the vocabulary and the G-code reader made of the lines.
    pub fields: ScreenFields,
    /// The screen's corners in the input image when the input was rectified.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub screen: Option<Quad>,
}

/// Whether and how to rectify the input.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub enum Rectify {
    /// Rectify photos, not screenshots ([`rectify::looks_like_screenshot`]).
    #[default]
    Auto,
    /// Never rectify (the input is a screenshot or an already cropped screen).
    Off,
    /// Always look for the screen.
    On,
    /// Use these corners (TL, TR, BR, BL).
    Quad(Quad),
}

/// Options of a read.
#[derive(Debug, Clone, Default)]
pub struct ReadOptions {
    /// CTC decoder.
    pub decoder: Decoder,
    /// Lexicon applied to each line.
    pub lexicon: Option<Lexicon>,
    /// Rectification.
    pub rectify: Rectify,
    /// Segmentation parameters.
    pub segment: SegmentOptions,
    /// Recognition threads (0 = one per core, at most 4).
    pub threads: usize,
    /// Lines whose confidence is below this are dropped (0 keeps all).
    pub min_confidence: f32,
    /// Vocabularies to read fields with; the best-fitting one is used (empty: only G-code and
    /// axis positions are read).
    pub vocabularies: Vec<Vocabulary>,
    /// Vocabulary matching thresholds.
    pub matching: MatchOptions,
}

/// The reader: a recogniser plus the pipeline around it.
#[derive(Debug, Clone)]
pub struct Reader {
    recognizer: Recognizer,
    /// A recogniser for small text, and the ink height (px) under which a line goes to it.
    small: Option<(Recognizer, f32)>,
}

/// Lines whose ink is under this many pixels high go to the small-text model, which was
/// fine-tuned on text drawn 5.5–9 px high (font size) as a camera sees it. Measured in
/// BENCHMARKS.md: on clean held-out lines the general model is as good or better down to
/// 9 px crops, on camera-sized lines the small one is far better.
pub const SMALL_TEXT_BELOW: f32 = 8.0;

/// Margins around a segmented line's ink box, as shares of its height (what training used).
const MARGIN_V: f32 = 0.15;
const MARGIN_H: f32 = 0.35;

impl Reader {
    /// A reader with the bundled models: `crnn.onnx`, and `crnn_small.onnx` for lines whose
    /// ink is under [`SMALL_TEXT_BELOW`] pixels high.
    pub fn bundled() -> Result<Self, ReaderError> {
        Ok(Self::new(Recognizer::bundled()?)
            .with_small(Recognizer::bundled_small()?, SMALL_TEXT_BELOW))
    }

    /// A reader with the given recogniser for every line.
    pub fn new(recognizer: Recognizer) -> Self {
        Self {
            recognizer,
            small: None,
        }
    }

    /// Lines whose ink is under `below_px` high go to `small` instead.
    pub fn with_small(mut self, small: Recognizer, below_px: f32) -> Self {
        self.small = Some((small, below_px));
        self
    }

    /// The reader with room for at most `n` fixed-width plans per model
    /// ([`Recognizer::with_max_plans`]).
    pub fn with_max_plans(mut self, n: usize) -> Self {
        self.recognizer = self.recognizer.with_max_plans(n);
        self.small = self.small.map(|(r, below)| (r.with_max_plans(n), below));
        self
    }

    /// The recogniser for a line whose ink is `ink_h` pixels high.
    fn recognizer_for(&self, ink_h: f32) -> &Recognizer {
        match &self.small {
            Some((small, below)) if ink_h < *below => small,
            _ => &self.recognizer,
        }
    }

    /// The recogniser.
    pub fn recognizer(&self) -> &Recognizer {
        &self.recognizer
    }

    /// Reads a whole screen (screenshot or photo).
    pub fn read_screen(
        &self,
        img: &RgbImage,
        opts: &ReadOptions,
    ) -> Result<HmiReading, ReaderError> {
        check_size(img)?;
        let rect = match opts.rectify {
            Rectify::Off => None,
            Rectify::Quad(q) => Some(rectify::warp_screen(img, q)?),
            Rectify::On => rectify::find_screen(img, 0.1)
                .map(|q| rectify::warp_screen(img, q))
                .transpose()?,
            Rectify::Auto if rectify::looks_like_screenshot(img) => None,
            Rectify::Auto => rectify::find_screen(img, 0.1)
                .map(|q| rectify::warp_screen(img, q))
                .transpose()?,
        };
        let view = rect.as_ref().map_or(img, |r| &r.image);
        let gray = to_gray(view);
        let boxes = segment_lines(&gray, &opts.segment);
        let crops: Vec<(BBox, GrayImage, f32)> = boxes
            .iter()
            .map(|b| {
                let (b, crop) = crop_with_margin(&gray, *b);
                (b, crop, b.h)
            })
            .collect();
        let mut lines = self.recognize_all(&crops, opts)?;
        lines.retain(|l| !l.text.trim().is_empty() && l.confidence >= opts.min_confidence);
        // Fields first, in the screen's own coordinates (where the vocabularies' regions are).
        let screen = BBox::new(0.0, 0.0, view.width() as f32, view.height() as f32);
        let fields = read_fields_on(&lines, screen, &opts.vocabularies, &opts.matching);
        if let Some(r) = &rect {
            for l in &mut lines {
                l.bbox = rectify::box_to_frame(&r.frame_from_screen, l.bbox);
            }
        }
        Ok(HmiReading {
            lines,
            fields,
            screen: rect.map(|r| r.quad),
        })
    }

    /// Reads an image that holds one line of text (a crop).
    pub fn read_line(&self, img: &RgbImage, opts: &ReadOptions) -> Result<TextLine, ReaderError> {
        check_size(img)?;
        let gray = to_gray(img);
        let bbox = BBox::new(0.0, 0.0, img.width() as f32, img.height() as f32);
        // A crop holds the line with margins; its ink is about the height a cut line's box
        // would have (the margins the reader adds, MARGIN_V each side).
        let ink_h = img.height() as f32 / (1.0 + 2.0 * MARGIN_V);
        let mut lines = self.recognize_all(&[(bbox, gray, ink_h)], opts)?;
        lines.pop().ok_or_else(|| ReaderError::Image {
            what: "line".into(),
            detail: "nothing recognised".into(),
        })
    }

    fn recognize_all(
        &self,
        crops: &[(BBox, GrayImage, f32)],
        opts: &ReadOptions,
    ) -> Result<Vec<TextLine>, ReaderError> {
        let threads = match opts.threads {
            0 => std::thread::available_parallelism()
                .map_or(1, |n| n.get())
                .min(4),
            n => n,
        }
        .min(crops.len().max(1));
        let one = |(bbox, crop, ink_h): &(BBox, GrayImage, f32)| -> Result<TextLine, ReaderError> {
            let input = prepare_line(crop);
            let rec = self
                .recognizer_for(*ink_h)
                .recognize(&input, opts.decoder)?;
            let raw = rec.text();
            let chars: Vec<(char, f32)> =
                rec.chars.iter().map(|(c, d)| (*c, d.confidence)).collect();
            let (text, raw_text) = match opts.lexicon.as_ref().and_then(|l| l.correct(&raw)) {
                Some(c) => (c.text, Some(raw)),
                None => (raw, None),
            };
            Ok(TextLine {
                text,
                confidence: rec.confidence,
                bbox: *bbox,
                chars,
                raw_text,
            })
        };
        if threads <= 1 {
            return crops.iter().map(one).collect();
        }
        // Longest lines first, dealt round-robin, so the threads finish together.
        let mut order: Vec<usize> = (0..crops.len()).collect();
        order.sort_by_key(|&i| {
            std::cmp::Reverse(crops[i].1.width() * 32 / crops[i].1.height().max(1))
        });
        let results: Vec<Vec<(usize, Result<TextLine, ReaderError>)>> = std::thread::scope(|s| {
            let handles: Vec<_> = (0..threads)
                .map(|t| {
                    let mine: Vec<usize> = order.iter().copied().skip(t).step_by(threads).collect();
                    let one = &one;
                    s.spawn(move || {
                        mine.into_iter()
                            .map(|i| (i, one(&crops[i])))
                            .collect::<Vec<_>>()
                    })
                })
                .collect();
            handles
                .into_iter()
                .map(|h| h.join().unwrap_or_else(|_| Vec::new()))
                .collect()
        });
        let mut slots: Vec<Option<TextLine>> = vec![None; crops.len()];
        for (i, r) in results.into_iter().flatten() {
            slots[i] = Some(r?);
        }
        slots
            .into_iter()
            .map(|s| {
                s.ok_or_else(|| ReaderError::Model {
                    what: "run".into(),
                    detail: "a recognition thread failed".into(),
                })
            })
            .collect()
    }
}

fn check_size(img: &RgbImage) -> Result<(), ReaderError> {
    if img.width() < 4 || img.height() < 4 {
        return Err(ReaderError::Image {
            what: format!("{}x{}", img.width(), img.height()),
            detail: "too small to hold text (need at least 4×4 pixels)".into(),
        });
    }
    Ok(())
}

/// Crops a line box with the margins the recogniser was trained with; returns the ink box and
/// the crop.
fn crop_with_margin(gray: &GrayImage, b: BBox) -> (BBox, GrayImage) {
    let (mv, mh) = (b.h * MARGIN_V, b.h * MARGIN_H);
    let x0 = (b.x - mh).max(0.0) as u32;
    let y0 = (b.y - mv).max(0.0) as u32;
    let x1 = ((b.x + b.w + mh).ceil() as u32).min(gray.width());
    let y1 = ((b.y + b.h + mv).ceil() as u32).min(gray.height());
    let crop = imageops::crop_imm(
        gray,
        x0,
        y0,
        x1.saturating_sub(x0).max(1),
        y1.saturating_sub(y0).max(1),
    )
    .to_image();
    (b, crop)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn lines_under_the_small_text_height_go_to_the_small_text_model() {
        let r = Reader::bundled().unwrap();
        let (small, below) = r.small.as_ref().unwrap();
        assert_eq!(*below, SMALL_TEXT_BELOW);
        assert!(std::ptr::eq(
            r.recognizer_for(SMALL_TEXT_BELOW - 0.5),
            small
        ));
        assert!(std::ptr::eq(
            r.recognizer_for(SMALL_TEXT_BELOW),
            &r.recognizer
        ));
        assert!(std::ptr::eq(r.recognizer_for(40.0), &r.recognizer));
        // A reader given one model reads every line with it.
        let one = Reader::new(Recognizer::bundled().unwrap());
        assert!(std::ptr::eq(one.recognizer_for(3.0), &one.recognizer));
    }
}
