//! The whole reading of a screen: rectify (photos) → gray → segment → recognise → lexicon.

use crate::binarize::background_level;
use crate::error::ReaderError;
use crate::geometry::BBox;
use crate::gray::to_gray;
use crate::lexicon::Lexicon;
use crate::line_input::prepare_line;
use crate::recognizer::{Decoder, Recognizer};
use crate::rectify::{self, Quad};
use crate::segment::{SegmentOptions, segment_leaves, small_word_blob};
use crate::vocab::{MatchOptions, Region, ScreenFields, Vocabulary, read_fields_on};
use image::{GrayImage, RgbImage, imageops};
use serde::Serialize;
use std::collections::HashSet;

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
    /// The gray level behind the text ([`crate::binarize::background_level`] of the box):
    /// a listing marks the block being run by a bar of another shade behind it (AXIS).
    #[serde(skip)]
    pub background: u8,
}

/// What was read from one image.
#[derive(Debug, Clone, PartialEq, Serialize, Default)]
pub struct HmiReading {
    /// The lines, in reading order.
    pub lines: Vec<TextLine>,
    /// What the vocabulary and the G-code reader made of the lines.
    pub fields: ScreenFields,
    /// The screen's corners in the input image: found there (the input was rectified), or
    /// carried over (see `screen_carried`).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub screen: Option<Quad>,
    /// Whether those corners are the ones the caller carried over ([`Reader::read_screen_or`])
    /// because none were found in this image.
    #[serde(skip_serializing_if = "std::ops::Not::not")]
    pub screen_carried: bool,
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
    /// The input is a box around one screen (a tracked box with its margin): look for the
    /// screen, and take only a quad that fills at least [`SCREEN_IN_CROP`] of the input. A
    /// smaller one is a panel on the screen (a dark tool-path plot on a light screen has the
    /// clearest outline in the view), and reading it alone would lose the rest of the screen.
    Crop,
    /// Use these corners (TL, TR, BR, BL).
    Quad(Quad),
}

/// The least share of a crop around a screen ([`Rectify::Crop`]) that its quad may cover: the
/// tracked box is the screen with its bezel and a margin, over half of it screen on the rendered
/// cells (59–62 %), and an AXIS-like screen's plot, the largest panel found instead, is 22 %.
pub const SCREEN_IN_CROP: f32 = 0.35;

/// The quad to read `img` through, if any, as `rectify` asks (`screenshot`: whether `img` is
/// one, [`rectify::looks_like_screenshot`]).
fn screen_quad(img: &RgbImage, rectify: Rectify, screenshot: bool) -> Option<Quad> {
    match rectify {
        Rectify::Off => None,
        Rectify::Quad(q) => Some(q),
        Rectify::On => rectify::find_screen(img, 0.1),
        Rectify::Crop => rectify::find_screen(img, SCREEN_IN_CROP),
        Rectify::Auto if screenshot => None,
        Rectify::Auto => rectify::find_screen(img, 0.1),
    }
}

/// A line's crop for the recogniser: its box, its gray pixels with margins, its ink height, and
/// whether it is a word blob on the mode line that is kept only if it reads as one of its words.
struct LineCrop {
    bbox: BBox,
    gray: GrayImage,
    ink_h: f32,
    tentative: bool,
}

/// A crop's recognised line, `None` when a tentative crop read as none of its words.
type Recognized = Result<Option<TextLine>, ReaderError>;

/// Options of a read.
#[derive(Debug, Clone)]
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
    /// Read a garbled short line as a phrase of the vocabularies when the network's own
    /// probabilities favour it clearly ([`rescore_as_phrase`]).
    pub phrase_rescoring: bool,
}

impl Default for ReadOptions {
    fn default() -> Self {
        Self {
            decoder: Decoder::default(),
            lexicon: None,
            rectify: Rectify::default(),
            segment: SegmentOptions::default(),
            threads: 0,
            min_confidence: 0.0,
            vocabularies: Vec::new(),
            matching: MatchOptions::default(),
            phrase_rescoring: true,
        }
    }
}

/// A line is rescored only when it decodes to at most this many characters (status words,
/// modes, short messages; not listings).
const RESCORE_MAX_CHARS: usize = 32;
/// How far below the decoded text's log-likelihood a phrase may lie, per phrase character …
const RESCORE_NATS_PER_CHAR: f64 = 3.0;
/// … and at most.
const RESCORE_MAX_NATS: f64 = 15.0;
/// How far the best phrase must lie above the next one.
const RESCORE_MARGIN: f64 = 5.0;
/// The least Levenshtein similarity of the text to a phrase for the phrase to be scored.
const RESCORE_MIN_SIMILARITY: f64 = 0.4;
/// A word on a vocabulary's mode line is rescored against its state words and modes however
/// little of the text it shares, when it decodes to at most this many characters (one word,
/// not a line of them).
const MODE_LINE_RESCORE_MAX_CHARS: usize = 14;

/// Phrases a line may be read as ([`rescore_as_phrase`]), each as written and in capitals
/// (the screen's case is not known), with the capitals kept for comparing.
#[derive(Debug, Clone, Default)]
pub struct Phrases {
    /// (form, the form in capitals), each form once.
    forms: Vec<(String, String)>,
}

impl Phrases {
    /// The given words and phrases (runs of spaces collapsed), each as written and in capitals.
    pub fn new<I, S>(words: I) -> Self
    where
        I: IntoIterator<Item = S>,
        S: AsRef<str>,
    {
        let mut seen = HashSet::new();
        let mut forms = Vec::new();
        for w in words {
            let w = w.as_ref().split_whitespace().collect::<Vec<_>>().join(" ");
            for form in [w.clone(), w.to_uppercase()] {
                if !form.is_empty() && seen.insert(form.clone()) {
                    let upper = form.to_uppercase();
                    forms.push((form, upper));
                }
            }
        }
        Self { forms }
    }

    /// Whether `text` is one of the phrases (in any case, runs of spaces collapsed).
    pub fn contains(&self, text: &str) -> bool {
        let upper = text
            .split_whitespace()
            .collect::<Vec<_>>()
            .join(" ")
            .to_uppercase();
        self.forms.iter().any(|(_, up)| *up == upper)
    }

    /// No phrases.
    pub fn is_empty(&self) -> bool {
        self.forms.is_empty()
    }

    /// The forms, each once.
    pub fn forms(&self) -> impl Iterator<Item = &str> {
        self.forms.iter().map(|(f, _)| f.as_str())
    }
}

/// The phrases of `vocabularies` a line may be read as: execution states, modes, ignored
/// button texts and alarm texts.
pub fn rescoring_phrases(vocabularies: &[Vocabulary]) -> Phrases {
    Phrases::new(vocabularies.iter().flat_map(|v| {
        v.execution
            .iter()
            .flat_map(|(_, w)| w)
            .chain(v.mode.iter().flat_map(|(_, w)| w))
            .chain(&v.ignore)
            .chain(&v.alarm_texts)
    }))
}

/// The words a mode line shows (execution states, modes and the buttons it ignores) of each
/// of `vocabularies` whose mode line holds the point (`x`, `y`), in fractions of the screen.
pub fn mode_line_phrases(vocabularies: &[Vocabulary], x: f32, y: f32) -> Phrases {
    Phrases::new(
        vocabularies
            .iter()
            .filter(|v| on_mode_line(v, x, y))
            .flat_map(|v| {
                v.execution
                    .iter()
                    .flat_map(|(_, w)| w)
                    .chain(v.mode.iter().flat_map(|(_, w)| w))
                    .chain(&v.ignore)
            }),
    )
}

/// Whether the point `(x, y)` (fractions of the screen) lies on `v`'s mode line.
fn on_mode_line(v: &Vocabulary, x: f32, y: f32) -> bool {
    v.region_at(x, y) == Some(Region::ModeLine)
}

/// Whether `a` and `b` are the same but for one letter at the start or the end (`STOP` and
/// `ESTOP`, `RUN` and `RUNS`). For short words that is another word, not a misreading (the
/// matcher's rule too): a clean `STOP` must not become `ESTOP` because its first frames hold a
/// trace of an `E`.
fn one_letter_more_or_less(a: &str, b: &str) -> bool {
    let (short, long) = if a.len() < b.len() { (a, b) } else { (b, a) };
    long.chars().count() == short.chars().count() + 1
        && (long.starts_with(short) || long.ends_with(short))
}

/// Reads a garbled line as one of `phrases` when the recogniser's probabilities say so: the
/// phrase's log-likelihood over every CTC alignment must lie within 3 nats per character (at
/// most 15) of the decoded text's, and 5 nats above any other phrase's. At the camera's
/// distance the status word is 5–6 px high and decodes as `OLE` or `DLE` for `IDLE`, `AUNNING`
/// for `RUNNING`, yet the network's probabilities still hold the word: on the bundled
/// recording the likeliest phrase was the true one in every frame whose bottom line was the
/// status word, the next one 16 nats or more behind (BENCHMARKS.md). A line that is not one of
/// the phrases (a listing line, a number) lies far more than 15 nats below its decoded text
/// and is kept as decoded. Returns the phrase, or `None` to keep the decoded text.
pub fn rescore_as_phrase(
    recognizer: &Recognizer,
    probs: &[f32],
    decoded: &str,
    phrases: &Phrases,
) -> Option<String> {
    rescore(recognizer, probs, decoded, phrases, ANYWHERE)
}

/// As [`rescore_as_phrase`], for a word on the mode line, where the screen's layout says a
/// state word stands: `phrases` ([`mode_line_phrases`]) are scored however little of the text
/// they share, when the text is one word's length (at most 14 characters). At seed 31's
/// distance AXIS's `Paused` decodes as `(euner`, 33 % like it, which the prefilter of
/// [`rescore_as_phrase`] rightly keeps from a listing's labels elsewhere on the screen. The
/// likelihood's slack and margin still decide.
pub fn rescore_on_mode_line(
    recognizer: &Recognizer,
    probs: &[f32],
    decoded: &str,
    phrases: &Phrases,
) -> Option<String> {
    rescore(recognizer, probs, decoded, phrases, ON_MODE_LINE)
}

/// Which lines are rescored, and against which phrases: the longest decoded text (characters)
/// and the least similarity of a phrase to it.
#[derive(Clone, Copy)]
struct Reach {
    max_chars: usize,
    min_similarity: f64,
}

const ANYWHERE: Reach = Reach {
    max_chars: RESCORE_MAX_CHARS,
    min_similarity: RESCORE_MIN_SIMILARITY,
};

const ON_MODE_LINE: Reach = Reach {
    max_chars: MODE_LINE_RESCORE_MAX_CHARS,
    min_similarity: 0.0,
};

fn rescore(
    recognizer: &Recognizer,
    probs: &[f32],
    decoded: &str,
    phrases: &Phrases,
    reach: Reach,
) -> Option<String> {
    let text = decoded.split_whitespace().collect::<Vec<_>>().join(" ");
    let upper = text.to_uppercase();
    let n = text.chars().count();
    if n == 0 || n > reach.max_chars || phrases.forms.iter().any(|(_, up)| *up == upper) {
        return None;
    }
    // Only phrases within reach of the text are scored: of about the same length, and (but on
    // the mode line) with at least 40 % of their letters in common (OLE – IDLE 50 %, AUNIONG –
    // RUNNING 57 %).
    let near: Vec<&(String, String)> = phrases
        .forms
        .iter()
        .filter(|(p, up)| {
            let m = p.chars().count();
            m + 2 >= n.div_ceil(2)
                && m <= 2 * n + 2
                && strsim::normalized_levenshtein(&upper, up) >= reach.min_similarity
                && !(m < 6 && one_letter_more_or_less(&upper, up))
        })
        .collect();
    if near.is_empty() {
        return None;
    }
    let lp = recognizer.log_probs(probs);
    let base = recognizer.log_likelihood(&lp, decoded)?;
    let mut scored: Vec<(f64, &(String, String))> = near
        .into_iter()
        .filter_map(|f| Some((recognizer.log_likelihood(&lp, &f.0)?, f)))
        .filter(|(ll, _)| ll.is_finite())
        .collect();
    scored.sort_by(|a, b| b.0.total_cmp(&a.0));
    let (best, (phrase, phrase_upper)) = *scored.first()?;
    let rival = scored
        .iter()
        .find(|(_, (_, up))| up != phrase_upper)
        .map_or(f64::NEG_INFINITY, |r| r.0);
    let slack = (RESCORE_NATS_PER_CHAR * phrase.chars().count() as f64).min(RESCORE_MAX_NATS);
    (best >= base - slack && best - rival >= RESCORE_MARGIN).then(|| phrase.clone())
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
        self.read_screen_or(img, opts, None)
    }

    /// Reads a whole screen; when rectifying finds no screen in it, `carried` (corners in `img`,
    /// where an earlier frame found them: a tracked box holds its screen at the same place) tells
    /// where the screen lies for its layout's regions. The image is then read as it is, not
    /// warped: resampling would blur text a few pixels high.
    pub fn read_screen_or(
        &self,
        img: &RgbImage,
        opts: &ReadOptions,
        carried: Option<Quad>,
    ) -> Result<HmiReading, ReaderError> {
        check_size(img)?;
        // A tracked box is a camera's; otherwise a screenshot is told by its flat runs.
        let screenshot = opts.rectify != Rectify::Crop && rectify::looks_like_screenshot(img);
        let found = screen_quad(img, opts.rectify, screenshot);
        let carried = carried.filter(|_| found.is_none());
        let rect = found.map(|q| rectify::warp_screen(img, q)).transpose()?;
        let view = rect.as_ref().map_or(img, |r| &r.image);
        // Where the screen lies in the view: all of it when straightened (or taken whole),
        // else the carried corners' bounding box.
        let screen = carried.as_ref().map_or(
            BBox::new(0.0, 0.0, view.width() as f32, view.height() as f32),
            rectify::quad_bounds,
        );
        let gray = to_gray(view);
        let segment = SegmentOptions {
            camera: Some(!screenshot),
            ..opts.segment
        };
        // The text lines, and the word blobs where the layout puts the status word (read, and
        // kept only if they read as one of its words).
        let on_a_mode_line = |b: &BBox| {
            let (x, y) = b.centre_in(screen);
            opts.vocabularies.iter().any(|v| on_mode_line(v, x, y))
        };
        let crops: Vec<LineCrop> = segment_leaves(&gray, &segment)
            .into_iter()
            .filter_map(|l| {
                let tentative = !l.is_text;
                (l.is_text || (small_word_blob(&l.features, &segment) && on_a_mode_line(&l.bbox)))
                    .then(|| {
                        let (bbox, gray) = crop_with_margin(&gray, l.bbox);
                        LineCrop {
                            bbox,
                            gray,
                            ink_h: bbox.h,
                            tentative,
                        }
                    })
            })
            .collect();
        let mut lines = self.recognize_all(&crops, opts, Some(screen))?;
        lines.retain(|l| !l.text.trim().is_empty() && l.confidence >= opts.min_confidence);
        for l in &mut lines {
            let [x, y, w, h] = l.bbox.rounded().map(|v| v.max(0) as u32);
            l.background = background_level(&gray, x, y, w, h);
        }
        // Fields first, in the view's coordinates (where the vocabularies' regions are).
        let fields = read_fields_on(&lines, screen, &opts.vocabularies, &opts.matching);
        if let Some(r) = &rect {
            for l in &mut lines {
                l.bbox = rectify::box_to_frame(&r.frame_from_screen, l.bbox);
            }
        }
        Ok(HmiReading {
            lines,
            fields,
            screen: rect.map(|r| r.quad).or(carried),
            screen_carried: carried.is_some(),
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
        let background = background_level(&gray, 0, 0, gray.width(), gray.height());
        let crop = LineCrop {
            bbox,
            gray,
            ink_h,
            tentative: false,
        };
        let mut lines = self.recognize_all(&[crop], opts, None)?;
        lines
            .pop()
            .map(|l| TextLine { background, ..l })
            .ok_or_else(|| ReaderError::Image {
                what: "line".into(),
                detail: "nothing recognised".into(),
            })
    }

    /// Recognises each crop. `screen` is where the screen lies in the image the crops' boxes lie
    /// in, when that image is a screen's (where the vocabularies' mode lines are).
    fn recognize_all(
        &self,
        crops: &[LineCrop],
        opts: &ReadOptions,
        screen: Option<BBox>,
    ) -> Result<Vec<TextLine>, ReaderError> {
        let threads = match opts.threads {
            0 => std::thread::available_parallelism()
                .map_or(1, |n| n.get())
                .min(4),
            n => n,
        }
        .min(crops.len().max(1));
        let phrases = if opts.phrase_rescoring {
            rescoring_phrases(&opts.vocabularies)
        } else {
            Phrases::default()
        };
        // The mode line's words for a box whose centre lies on a vocabulary's mode line.
        let on_mode_line = |b: &BBox| -> Option<Phrases> {
            let (x, y) = b.centre_in(screen?);
            Some(mode_line_phrases(&opts.vocabularies, x, y)).filter(|p| !p.is_empty())
        };
        let one = |c: &LineCrop| -> Recognized {
            let bbox = &c.bbox;
            let input = prepare_line(&c.gray);
            let recognizer = self.recognizer_for(c.ink_h);
            let (rec, probs) = recognizer.recognize_with_probabilities(&input, opts.decoder)?;
            let raw = rec.text();
            let chars: Vec<(char, f32)> =
                rec.chars.iter().map(|(c, d)| (*c, d.confidence)).collect();
            let rescored = if phrases.is_empty() {
                None
            } else {
                rescore_as_phrase(recognizer, &probs, &raw, &phrases).or_else(|| {
                    on_mode_line(bbox)
                        .and_then(|p| rescore_on_mode_line(recognizer, &probs, &raw, &p))
                })
            };
            let corrected = rescored.or_else(|| {
                opts.lexicon
                    .as_ref()
                    .and_then(|l| l.correct(&raw))
                    .map(|c| c.text)
            });
            let (text, raw_text) = match corrected {
                Some(c) => (c, Some(raw)),
                None => (raw, None),
            };
            if c.tentative && !on_mode_line(bbox).is_some_and(|p| p.contains(&text)) {
                return Ok(None);
            }
            Ok(Some(TextLine {
                text,
                confidence: rec.confidence,
                bbox: *bbox,
                chars,
                raw_text,
                background: 0,
            }))
        };
        if threads <= 1 {
            return crops.iter().filter_map(|c| one(c).transpose()).collect();
        }
        // Longest lines first, dealt round-robin, so the threads finish together.
        let mut order: Vec<usize> = (0..crops.len()).collect();
        order.sort_by_key(|&i| {
            std::cmp::Reverse(crops[i].gray.width() * 32 / crops[i].gray.height().max(1))
        });
        let results: Vec<Vec<(usize, Recognized)>> = std::thread::scope(|s| {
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
        let mut slots: Vec<Option<Option<TextLine>>> = vec![None; crops.len()];
        for (i, r) in results.into_iter().flatten() {
            slots[i] = Some(r?);
        }
        let mut lines = Vec::with_capacity(crops.len());
        for s in slots {
            let line = s.ok_or_else(|| ReaderError::Model {
                what: "run".into(),
                detail: "a recognition thread failed".into(),
            })?;
            lines.extend(line);
        }
        Ok(lines)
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
    fn a_crop_is_not_read_through_a_panel_on_its_screen() {
        // A tracked box: a light screen on 60 % of it inside a dark bezel, and on the screen a
        // dark plot panel of 20 % of the box (AXIS's tool-path view).
        let img = RgbImage::from_fn(400, 300, |x, y| {
            let on = |x0, y0, x1, y1| (x0..x1).contains(&x) && (y0..y1).contains(&y);
            image::Rgb(if on(140, 60, 340, 180) {
                [20, 20, 20]
            } else if on(40, 30, 360, 255) {
                [225, 225, 225]
            } else {
                [90, 90, 90]
            })
        });
        let area = |q: Quad| {
            let (xs, ys): (Vec<f32>, Vec<f32>) = q.iter().copied().unzip();
            let span = |v: &[f32]| {
                v.iter().copied().fold(f32::MIN, f32::max)
                    - v.iter().copied().fold(f32::MAX, f32::min)
            };
            span(&xs) * span(&ys) / (400.0 * 300.0)
        };
        let crop = screen_quad(&img, Rectify::Crop, false).expect("the screen");
        assert!((0.55..0.65).contains(&area(crop)), "{crop:?}");
        // Without the screen's outline (it leaves the box), the panel is not taken for it.
        let no_outline = RgbImage::from_fn(400, 300, |x, y| {
            let panel = (140..340).contains(&x) && (60..180).contains(&y);
            image::Rgb(if panel { [20, 20, 20] } else { [225, 225, 225] })
        });
        assert_eq!(screen_quad(&no_outline, Rectify::Crop, false), None);
        let any =
            screen_quad(&no_outline, Rectify::On, false).expect("the panel, for a plain search");
        assert!(area(any) < 0.25, "{any:?}");
    }

    /// Frames that spell `path` (one character or blank `-` per frame), each frame putting
    /// `p` on its character and sharing the rest; `mix` moves part of a frame's mass to
    /// another character: (frame, character, share).
    fn frames(rec: &Recognizer, path: &str, mix: &[(usize, char, f32)]) -> Vec<f32> {
        let k = rec.classes();
        let mut v = vec![0.0f32; path.chars().count() * k];
        for (t, c) in path.chars().enumerate() {
            let class = if c == '-' {
                0
            } else {
                rec.encode(&c.to_string()).unwrap()[0]
            };
            let row = &mut v[t * k..(t + 1) * k];
            row.iter_mut().for_each(|x| *x = 0.02 / (k - 1) as f32);
            row[class] = 0.98;
            for &(ft, other, share) in mix {
                if ft == t {
                    let o = rec.encode(&other.to_string()).unwrap()[0];
                    row[class] -= share;
                    row[o] += share;
                }
            }
        }
        v
    }

    #[test]
    fn a_garbled_status_word_is_read_as_the_phrase_its_frames_hold() {
        let rec = Recognizer::bundled().unwrap();
        let words = |w: &[&str]| Phrases::new(w);
        // "IDLE" whose I frame leans to O (0.50 against 0.48) and whose D frame leans to C.
        let p = frames(&rec, "-I-D-L-E-", &[(1, 'O', 0.50), (3, 'C', 0.30)]);
        let decoded = rec.decode(&p, Decoder::Greedy).text();
        assert_eq!(decoded, "ODLE");
        let phrases = words(&["RUNNING", "IDLE", "ALARM", "FEED HOLD"]);
        assert_eq!(
            rescore_as_phrase(&rec, &p, &decoded, &phrases).as_deref(),
            Some("IDLE")
        );
        // Two phrases the frames hold about equally: too close to call, the text stays.
        let close = words(&["IDLE", "ICLE", "RUNNING"]);
        assert_eq!(rescore_as_phrase(&rec, &p, &decoded, &close), None);
        // A line that is none of the phrases stays as decoded.
        let dro = frames(&rec, "-X- -1-1-.-2-6-0-", &[]);
        let text = rec.decode(&dro, Decoder::Greedy).text();
        assert_eq!(text, "X 11.260");
        assert_eq!(rescore_as_phrase(&rec, &dro, &text, &phrases), None);
        // A word read cleanly is left alone (even in another case).
        let idle = frames(&rec, "-I-d-l-e-", &[]);
        assert_eq!(rescore_as_phrase(&rec, &idle, "Idle", &phrases), None);
        // A short word with a letter more at an end is another word: a clean STOP whose first
        // frame holds a trace of an E stays STOP.
        let mut stop = frames(&rec, "--S-T-O-P-", &[]);
        let (k, e) = (rec.classes(), rec.encode("E").unwrap()[0]);
        stop[k + e] = 0.10;
        stop[k] = 0.88;
        let read = rec.decode(&stop, Decoder::Greedy).text();
        assert_eq!(read, "STOP");
        let lp = rec.log_probs(&stop);
        let gap =
            rec.log_likelihood(&lp, "STOP").unwrap() - rec.log_likelihood(&lp, "ESTOP").unwrap();
        assert!(gap < 15.0, "ESTOP is {gap} nats behind: within the slack");
        let estop = words(&["ESTOP", "RUNNING", "IDLE"]);
        assert_eq!(rescore_as_phrase(&rec, &stop, &read, &estop), None);
        // Three letters of a four-letter word missing is not a misreading.
        let l = frames(&rec, "---L----", &[]);
        assert_eq!(rescore_as_phrase(&rec, &l, "L", &phrases), None);
    }

    #[test]
    fn a_word_on_the_mode_line_is_rescored_however_little_of_it_was_read() {
        let rec = Recognizer::bundled().unwrap();
        // `Paused` whose frames each lean to another letter, as seed 31's at 5 px: it decodes
        // as `(euner`, too unlike the word for the prefilter of the rest of the screen.
        let mix = [(1, '(', 0.5), (3, 'e', 0.5), (7, 'n', 0.5), (11, 'r', 0.5)];
        let p = frames(&rec, "-P-a-u-s-e-d-", &mix);
        let decoded = rec.decode(&p, Decoder::Greedy).text();
        assert_eq!(decoded, "(euner");
        let v = [Vocabulary::bundled("linuxcnc").unwrap()];
        assert_eq!(
            rescore_as_phrase(&rec, &p, &decoded, &rescoring_phrases(&v)),
            None
        );
        // AXIS's status bar is at the bottom left: there, the state words are scored.
        let on_bar = mode_line_phrases(&v, 0.1, 0.96);
        assert!(on_bar.forms().any(|f| f == "Running"));
        assert_eq!(
            rescore_on_mode_line(&rec, &p, &decoded, &on_bar).as_deref(),
            Some("Paused")
        );
        // Off the bar, no words; nor a vocabulary without a mode line.
        assert!(mode_line_phrases(&v, 0.1, 0.5).is_empty());
        assert!(mode_line_phrases(&v, 0.8, 0.96).is_empty());
        let mut no_regions = v[0].clone();
        no_regions.regions.clear();
        assert!(mode_line_phrases(&[no_regions], 0.1, 0.96).is_empty());
        // A line longer than a word is left as decoded, even on the bar, however faint the
        // rest of it: `Vel: 0.00` after the word, each of its frames nearly a blank.
        let path = "-P-a-u-s-e-d- -V-e-l-:- -0-.-0-0-";
        let mut long = frames(&rec, path, &mix);
        let k = rec.classes();
        for t in 13..path.len() {
            let row = &mut long[t * k..(t + 1) * k];
            if let Some(c) = (1..k).find(|&c| row[c] > 0.9) {
                row[c] = 0.50;
                row[0] = 0.48;
            }
        }
        let text = rec.decode(&long, Decoder::Greedy).text();
        assert_eq!(text, "(euner Vel: 0.00");
        assert_eq!(rescore_on_mode_line(&rec, &long, &text, &on_bar), None);
        // The likelihood still decides: frames that hold another word are not made a state.
        let dro = frames(&rec, "-X-:- -1-2-", &[]);
        let text = rec.decode(&dro, Decoder::Greedy).text();
        assert_eq!(rescore_on_mode_line(&rec, &dro, &text, &on_bar), None);
    }

    #[test]
    fn rescoring_phrases_come_from_the_vocabularies_in_both_cases() {
        let v = Vocabulary::bundled("linuxcnc").unwrap();
        let p = rescoring_phrases(&[v]);
        for want in [
            "Running",
            "RUNNING",
            "Idle",
            "IDLE",
            "MDI",
            "Machine On",
            "MACHINE ON",
        ] {
            assert!(p.forms().any(|f| f == want), "{want} not in {p:?}");
        }
        assert_eq!(p.forms().filter(|x| *x == "MDI").count(), 1);
    }

    #[test]
    fn a_blob_on_the_mode_line_is_kept_only_if_it_reads_as_one_of_its_words() {
        let path = format!(
            "{}/tests/fixtures/axis_camera_status_blob.png",
            env!("CARGO_MANIFEST_DIR")
        );
        let gray = to_gray(&image::open(&path).unwrap().to_rgb8());
        let r = Reader::bundled().unwrap();
        let opts = ReadOptions {
            vocabularies: vec![Vocabulary::bundled("linuxcnc").unwrap()],
            ..ReadOptions::default()
        };
        let crop = |b: BBox, tentative: bool| {
            let (bbox, gray) = crop_with_margin(&gray, b);
            LineCrop {
                bbox,
                gray,
                ink_h: bbox.h,
                tentative,
            }
        };
        // A screen box that puts `b`'s centre at 10 % across and 96 % down: on AXIS's bar.
        let bar_at = |b: BBox| {
            let (cx, cy) = (b.x + b.w * 0.5, b.y + b.h * 0.5);
            BBox::new(cx - 0.1 * 400.0, cy - 0.96 * 300.0, 400.0, 300.0)
        };
        let status = BBox::new(41.0, 280.0, 22.0, 6.0);
        let dro = BBox::new(147.0, 64.0, 38.0, 6.0);
        let texts = |c: LineCrop, screen: BBox| -> Vec<String> {
            r.recognize_all(&[c], &opts, Some(screen))
                .unwrap()
                .into_iter()
                .map(|l| l.text)
                .collect()
        };
        assert_eq!(texts(crop(status, true), bar_at(status)), ["Running"]);
        // The DRO's `Z: -5.2388` as a blob on the bar reads as no word of it: dropped; as a
        // line it is kept as read.
        assert!(texts(crop(dro, true), bar_at(dro)).is_empty());
        assert_eq!(texts(crop(dro, false), bar_at(dro)).len(), 1);
    }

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
