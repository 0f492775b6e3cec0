//! The CRNN recogniser (CNN + BiLSTM + CTC, seed 002 §3.2), run with tract.

use crate::ctc::{self, DecodedChar, Probs};
use crate::error::{ReaderError, model_err};
use crate::line_input::{INPUT_HEIGHT, LineInput};
use serde::Deserialize;
use std::collections::{HashMap, HashSet};
use std::path::Path;
use std::sync::{Arc, Mutex, PoisonError};
use tract::prelude::*;

/// The alphabet of the bundled model: printable ASCII. Class 0 is the CTC blank, class `i + 1`
/// is `ALPHABET[i]`.
pub const ALPHABET: &str = " !\"#$%&'()*+,-./0123456789:;<=>?@ABCDEFGHIJKLMNOPQRSTUVWXYZ[\\]^_`abcdefghijklmnopqrstuvwxyz{|}~";

const BUNDLED_MODEL: &[u8] = include_bytes!("../models/crnn.onnx");
const BUNDLED_CARD: &str = include_str!("../models/crnn.json");
const BUNDLED_SMALL_MODEL: &[u8] = include_bytes!("../models/crnn_small.onnx");
const BUNDLED_SMALL_CARD: &str = include_str!("../models/crnn_small.json");

/// The parts of the model card the runtime needs.
#[derive(Debug, Clone, Deserialize)]
pub struct ModelCard {
    /// Input height in pixels.
    pub input_height: u32,
    /// Width stride: frames = width / stride.
    pub width_stride: u32,
    /// The characters of classes 1.. (class 0 is blank).
    pub alphabet: String,
    /// Input normalisation `(x / 255 - mean) / std`.
    pub normalisation: Normalisation,
}

/// Input normalisation.
#[derive(Debug, Clone, Copy, Deserialize)]
pub struct Normalisation {
    /// Subtracted after scaling to 0..1.
    pub mean: f32,
    /// Divided by after subtracting the mean.
    pub std: f32,
}

/// A decoding strategy.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum Decoder {
    /// Best path.
    #[default]
    Greedy,
    /// Prefix beam search with this many beams.
    Beam(usize),
}

/// Lines are padded on the right with background to a multiple of this many pixels before they
/// are recognised, so that fewer input widths cover every line and a plan built for each width
/// serves many lines (see [`PlanCache`]). Wider steps cost accuracy: on the 2000 held-out
/// lines of the OCR benchmark, 8 px reads 83.25 % of them exactly against 83.30 % unpadded,
/// 16 px 82.90 % (BENCHMARKS.md).
pub const PLAN_STEP: u32 = 8;

/// Fixed-width plans kept per model. Each holds its own packed weights and buffers, about
/// 2.6 MB for the bundled CRNN; a 1280×800 screen's lines fall in about 40 widths, of which
/// the ones holding most of the pixels get plans.
pub const MAX_PLANS: usize = 32;

/// A width gets a plan once it has been asked for this many times: often enough to be likely
/// to come again, so that a one-off screen does not pay for plans it will not use.
pub const BUILD_AFTER: u64 = 3;

/// No plan is built before the recogniser has read this many lines: a one-shot read of a
/// screen or two (20–45 lines each) would pay for builds it does not live to use, on the same
/// cores that read (measured 0.90–0.92× without this), while a reader that keeps running gets
/// its plans within its first few screens.
pub const WARM_UP_LINES: u64 = 100;

/// The recogniser: a loaded, optimised model. Cheap to share between threads (`Clone` shares
/// the plans).
#[derive(Clone)]
pub struct Recognizer {
    runnable: Runnable,
    plans: Arc<PlanCache>,
    alphabet: Vec<char>,
    norm: Normalisation,
    stride: u32,
}

/// Plans built for one input width. tract runs the model with a symbolic width; a plan made
/// for one width runs 1.3–1.5× faster (BENCHMARKS.md) and takes about 5 ms to build. Once the
/// recogniser has read [`WARM_UP_LINES`] lines and a padded width has been asked for
/// [`BUILD_AFTER`] times, that width's plan is built on a background thread; until
/// it is ready the symbolic plan reads those lines, so no line ever waits for a build. At most
/// [`MAX_PLANS`] are kept, chosen by the pixels read at each width (requests × width, which is
/// what a plan saves time on): when full, a width with twice as many replaces the plan with
/// the fewest.
pub struct PlanCache {
    model: Model,
    /// At most this many plans (0: none, and lines are read at their own width).
    capacity: usize,
    state: Mutex<PlanState>,
}

/// What the plans did so far.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct PlanStats {
    /// Plans built (evicted ones included).
    pub builds: u64,
    /// Input columns read with a fixed-width plan.
    pub fixed_columns: u64,
    /// Input columns read with the symbolic-width plan.
    pub symbolic_columns: u64,
}

#[derive(Default)]
struct PlanState {
    stats: PlanStats,
    /// Lines asked for, of every width.
    requests: u64,
    ready: HashMap<u32, Runnable>,
    /// How often each padded width was asked for.
    uses: HashMap<u32, u64>,
    building: HashSet<u32>,
}

impl PlanCache {
    fn new(model: Model, capacity: usize) -> Self {
        Self {
            model,
            capacity,
            state: Mutex::new(PlanState::default()),
        }
    }

    /// Widths with a plan ready, ascending.
    pub fn ready_widths(&self) -> Vec<u32> {
        let st = self.state.lock().unwrap_or_else(PoisonError::into_inner);
        let mut w: Vec<u32> = st.ready.keys().copied().collect();
        w.sort_unstable();
        w
    }

    /// Counts of builds and of the columns each kind of plan read.
    pub fn stats(&self) -> PlanStats {
        self.state
            .lock()
            .unwrap_or_else(PoisonError::into_inner)
            .stats
    }

    /// The plan for `width` if one is ready; starts building one when this width is worth it.
    fn plan_for(self: &Arc<Self>, width: u32) -> Option<Runnable> {
        let mut st = self.state.lock().unwrap_or_else(PoisonError::into_inner);
        let n = {
            let n = st.uses.entry(width).or_insert(0);
            *n += 1;
            *n
        };
        if let Some(r) = st.ready.get(&width).cloned() {
            st.stats.fixed_columns += u64::from(width);
            return Some(r);
        }
        st.stats.symbolic_columns += u64::from(width);
        st.requests += 1;
        // One build at a time: a burst of new widths must not take the cores from reading.
        if n >= BUILD_AFTER
            && st.requests > WARM_UP_LINES
            && st.building.is_empty()
            && self.has_room_for(&st, n * u64::from(width))
        {
            st.building.insert(width);
            let me = Arc::clone(self);
            let spawned = std::thread::Builder::new()
                .name("tend-plan".into())
                .spawn(move || me.build(width));
            if spawned.is_err() {
                st.building.remove(&width);
            }
        }
        None
    }

    /// Whether a width whose requests came to `pixels` columns may get a plan now. When the
    /// cache is full it must have twice the columns of the least read plan, so that widths read
    /// about equally often do not take each other's places (each build costs ~5 ms of a core).
    fn has_room_for(&self, st: &PlanState, pixels: u64) -> bool {
        st.ready.len() < self.capacity
            || (self.capacity > 0 && self.least_used(st).is_some_and(|(_, p)| 2 * p < pixels))
    }

    /// The ready plan with the fewest columns read, and that count.
    fn least_used(&self, st: &PlanState) -> Option<(u32, u64)> {
        st.ready
            .keys()
            .map(|&w| (w, st.uses.get(&w).copied().unwrap_or(0) * u64::from(w)))
            .min_by_key(|&(w, p)| (p, w))
    }

    fn build(&self, width: u32) {
        let plan = fixed_width_plan(&self.model, width);
        let mut st = self.state.lock().unwrap_or_else(PoisonError::into_inner);
        st.building.remove(&width);
        // A failed build leaves the width to the symbolic plan, which reads it just as well.
        if let Ok(plan) = plan {
            if st.ready.len() >= self.capacity
                && let Some((w, _)) = self.least_used(&st)
            {
                st.ready.remove(&w);
            }
            st.ready.insert(width, plan);
            st.stats.builds += 1;
        }
    }
}

fn fixed_width_plan(model: &Model, width: u32) -> Result<Runnable, String> {
    let mut m = model.clone();
    m.transform(format!(
        r#"{{"name":"set_symbols","values":{{"W":{width}}}}}"#
    ))
    .and_then(|()| m.into_runnable())
    .map_err(|e| e.to_string())
}

/// `width` rounded up to the next multiple of [`PLAN_STEP`].
pub fn padded_width(width: u32) -> u32 {
    width.div_ceil(PLAN_STEP).max(1) * PLAN_STEP
}

impl std::fmt::Debug for Recognizer {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Recognizer")
            .field("classes", &(self.alphabet.len() + 1))
            .finish()
    }
}

/// One recognised line before it is placed in the image.
#[derive(Debug, Clone)]
pub struct Recognized {
    /// Decoded characters with confidences and frame spans.
    pub chars: Vec<(char, DecodedChar)>,
    /// Line confidence.
    pub confidence: f32,
}

impl Recognized {
    /// The text.
    pub fn text(&self) -> String {
        self.chars.iter().map(|(c, _)| *c).collect()
    }
}

impl Recognizer {
    /// The model bundled with this crate (`hmi-reader/models/crnn.onnx`).
    pub fn bundled() -> Result<Self, ReaderError> {
        Self::bundled_named(BUNDLED_MODEL, BUNDLED_CARD, "crnn.json")
    }

    /// The bundled model for small text (`hmi-reader/models/crnn_small.onnx`): the same network
    /// fine-tuned on lines drawn 5.5–9 px high, as a camera sees a screen across a cell.
    pub fn bundled_small() -> Result<Self, ReaderError> {
        Self::bundled_named(BUNDLED_SMALL_MODEL, BUNDLED_SMALL_CARD, "crnn_small.json")
    }

    fn bundled_named(onnx: &[u8], card: &str, name: &str) -> Result<Self, ReaderError> {
        let card: ModelCard = serde_json::from_str(card).map_err(|e| ReaderError::Card {
            path: format!("hmi-reader/models/{name} (bundled)"),
            detail: e.to_string(),
        })?;
        Self::from_bytes(onnx, card)
    }

    /// A model from an ONNX file and its card (`crnn.json` beside `crnn.onnx`).
    pub fn from_file(onnx: &Path) -> Result<Self, ReaderError> {
        let card_path = onnx.with_extension("json");
        let card_text = std::fs::read_to_string(&card_path).map_err(|source| ReaderError::Io {
            path: card_path.display().to_string(),
            source,
        })?;
        let card: ModelCard = serde_json::from_str(&card_text).map_err(|e| ReaderError::Card {
            path: card_path.display().to_string(),
            detail: e.to_string(),
        })?;
        let bytes = std::fs::read(onnx).map_err(|source| ReaderError::Io {
            path: onnx.display().to_string(),
            source,
        })?;
        Self::from_bytes(&bytes, card)
    }

    /// A model from ONNX bytes and its card.
    pub fn from_bytes(onnx: &[u8], card: ModelCard) -> Result<Self, ReaderError> {
        if card.input_height != INPUT_HEIGHT {
            return Err(ReaderError::Card {
                path: "model card".into(),
                detail: format!(
                    "input_height {} but the reader prepares {INPUT_HEIGHT}",
                    card.input_height
                ),
            });
        }
        let mut model = tract::onnx()
            .and_then(|o| o.load_buffer(onnx))
            .map_err(|e| model_err("load", e))?;
        model
            .set_input_fact(0, format!("1,1,{INPUT_HEIGHT},W,f32").as_str())
            .map_err(|e| model_err("input fact", e))?;
        let model = model.into_model().map_err(|e| model_err("optimise", e))?;
        let runnable = model
            .clone()
            .into_runnable()
            .map_err(|e| model_err("optimise", e))?;
        Ok(Self {
            runnable,
            plans: Arc::new(PlanCache::new(model, MAX_PLANS)),
            alphabet: card.alphabet.chars().collect(),
            norm: card.normalisation,
            stride: card.width_stride.max(1),
        })
    }

    /// Number of classes (alphabet + blank).
    pub fn classes(&self) -> usize {
        self.alphabet.len() + 1
    }

    /// Frames per input width.
    pub fn stride(&self) -> u32 {
        self.stride
    }

    /// The fixed-width plans of this model (shared by its clones).
    pub fn plans(&self) -> &PlanCache {
        &self.plans
    }

    /// This recogniser with room for at most `n` fixed-width plans (the default is
    /// [`MAX_PLANS`]); with 0 it keeps none and reads each line at its own width, unpadded, as
    /// the symbolic plan alone would (for memory-tight hosts and for benchmarks).
    pub fn with_max_plans(mut self, n: usize) -> Self {
        self.plans = Arc::new(PlanCache::new(self.plans.model.clone(), n));
        self
    }

    /// Per-frame probabilities `[frames × classes]` for a prepared line, at its own width, with
    /// the symbolic-width plan.
    pub fn probabilities(&self, line: &LineInput) -> Result<Vec<f32>, ReaderError> {
        self.run(&self.runnable, line)
    }

    /// Per-frame probabilities for `line` padded with background to [`padded_width`], with the
    /// fixed-width plan for that width when one is ready: what [`Recognizer::recognize`] reads.
    /// (Unpadded when the recogniser keeps no plans.)
    pub fn padded_probabilities(&self, line: &LineInput) -> Result<Vec<f32>, ReaderError> {
        if self.plans.capacity == 0 {
            return self.probabilities(line);
        }
        let width = padded_width(line.width);
        let padded;
        let input = if width > line.width {
            padded = pad_right(line, width);
            &padded
        } else {
            line
        };
        match self.plans.plan_for(width) {
            Some(plan) => self.run(&plan, input),
            None => self.run(&self.runnable, input),
        }
    }

    fn run(&self, plan: &Runnable, line: &LineInput) -> Result<Vec<f32>, ReaderError> {
        let (m, s) = (self.norm.mean, self.norm.std);
        let x: Vec<f32> = line
            .pixels
            .iter()
            .map(|&p| (f32::from(p) / 255.0 - m) / s)
            .collect();
        let t = Tensor::from_slice(&[1, 1, INPUT_HEIGHT as usize, line.width as usize], &x)
            .map_err(|e| model_err("input", e))?;
        let out = plan.run([t]);
        // tract's kernels leave the vector registers' upper halves dirty; the decoding after
        // this is SSE code, which would pay for that state.
        vector_state::clear_upper_vector_state();
        let out = out.map_err(|e| model_err("run", e))?;
        let first = out.first().ok_or_else(|| model_err("run", "no output"))?;
        let probs = first
            .as_slice::<f32>()
            .map_err(|e| model_err("output", e))?;
        if probs.len() % self.classes() != 0 {
            return Err(model_err(
                "output",
                format!(
                    "{} values is not a multiple of {} classes",
                    probs.len(),
                    self.classes()
                ),
            ));
        }
        Ok(probs.to_vec())
    }

    /// Recognises a prepared line (padded to [`padded_width`]; the frames over the padding are
    /// not decoded).
    pub fn recognize(&self, line: &LineInput, decoder: Decoder) -> Result<Recognized, ReaderError> {
        Ok(self.recognize_with_probabilities(line, decoder)?.0)
    }

    /// [`Recognizer::recognize`], and the per-frame probabilities of the line's own frames
    /// (those over the padding cut off).
    pub fn recognize_with_probabilities(
        &self,
        line: &LineInput,
        decoder: Decoder,
    ) -> Result<(Recognized, Vec<f32>), ReaderError> {
        let mut probs = self.padded_probabilities(line)?;
        let frames = line.width.div_ceil(self.stride) as usize;
        probs.truncate(frames * self.classes());
        Ok((self.decode(&probs, decoder), probs))
    }

    /// The class indices of `text`, or `None` when a character is not in the alphabet.
    pub fn encode(&self, text: &str) -> Option<Vec<usize>> {
        text.chars()
            .map(|c| self.alphabet.iter().position(|&a| a == c).map(|i| i + 1))
            .collect()
    }

    /// The probabilities `probs` (from [`Recognizer::recognize_with_probabilities`]) as
    /// logarithms, for [`Recognizer::log_likelihood`].
    pub fn log_probs(&self, probs: &[f32]) -> ctc::LogProbs {
        ctc::LogProbs::new(Probs {
            data: probs,
            classes: self.classes(),
        })
    }

    /// The log-probability that the frames spell `text`, over every CTC alignment; `None` when
    /// `text` has a character the model does not know.
    pub fn log_likelihood(&self, lp: &ctc::LogProbs, text: &str) -> Option<f64> {
        Some(ctc::log_likelihood(lp, &self.encode(text)?))
    }

    /// Decodes probabilities from [`Recognizer::probabilities`].
    pub fn decode(&self, probs: &[f32], decoder: Decoder) -> Recognized {
        let p = Probs {
            data: probs,
            classes: self.classes(),
        };
        let decoded = match decoder {
            Decoder::Greedy => ctc::greedy(p),
            Decoder::Beam(w) => ctc::beam_search(p, w),
        };
        let chars: Vec<(char, DecodedChar)> = decoded
            .into_iter()
            .filter_map(|d| self.alphabet.get(d.class - 1).map(|&c| (c, d)))
            .collect();
        let dc: Vec<DecodedChar> = chars.iter().map(|(_, d)| *d).collect();
        Recognized {
            confidence: ctc::line_confidence(&dc),
            chars,
        }
    }
}

/// `line` with background columns added on the right up to `width`.
fn pad_right(line: &LineInput, width: u32) -> LineInput {
    let (old, new) = (line.width as usize, width as usize);
    let mut pixels = vec![255u8; new * INPUT_HEIGHT as usize];
    for (dst, src) in pixels
        .chunks_exact_mut(new)
        .zip(line.pixels.chunks_exact(old))
    {
        dst[..old].copy_from_slice(src);
    }
    LineInput {
        width,
        content_width: line.content_width,
        pixels,
        inverted: line.inverted,
        scale: line.scale,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn line(width: u32) -> LineInput {
        // Vertical strokes every 9 px on white: something for the network to see.
        let pixels = (0..INPUT_HEIGHT * width)
            .map(|i| {
                let (x, y) = (i % width, i / width);
                if (8..24).contains(&y) && x % 9 < 2 {
                    0
                } else {
                    255
                }
            })
            .collect();
        LineInput {
            width,
            content_width: width,
            pixels,
            inverted: false,
            scale: 1.0,
        }
    }

    fn wait_for(rec: &Recognizer, width: u32) {
        let t0 = std::time::Instant::now();
        while !rec.plans().ready_widths().contains(&width) {
            assert!(
                t0.elapsed().as_secs() < 60,
                "no plan built for width {width}"
            );
            std::thread::sleep(std::time::Duration::from_millis(5));
        }
    }

    #[test]
    fn a_fixed_width_plan_computes_what_the_symbolic_plan_does() {
        let rec = Recognizer::bundled().unwrap();
        for w in [16, 96, 400] {
            let x = line(w);
            let plan = fixed_width_plan(&rec.plans.model, w).unwrap();
            let (a, b) = (rec.probabilities(&x).unwrap(), rec.run(&plan, &x).unwrap());
            assert_eq!(a.len(), b.len());
            let d = a
                .iter()
                .zip(&b)
                .map(|(p, q)| (p - q).abs())
                .fold(0.0, f32::max);
            assert!(d < 1e-4, "width {w}: max diff {d}");
        }
    }

    #[test]
    fn padding_rounds_up_to_the_plan_step() {
        assert_eq!(padded_width(1), PLAN_STEP);
        assert_eq!(padded_width(PLAN_STEP), PLAN_STEP);
        assert_eq!(padded_width(PLAN_STEP + 4), 2 * PLAN_STEP);
        let p = pad_right(&line(20), 32);
        assert_eq!(p.pixels.len(), (32 * INPUT_HEIGHT) as usize);
        // The strokes stay where they were and the new columns are background.
        assert_eq!(
            &p.pixels[8 * 32..8 * 32 + 20],
            &line(20).pixels[8 * 20..9 * 20]
        );
        assert!(p.pixels[8 * 32 + 20..9 * 32].iter().all(|&v| v == 255));
    }

    #[test]
    fn a_plan_is_built_once_a_width_recurs_and_the_most_read_are_kept() {
        let rec = Recognizer::bundled().unwrap();
        let ask = |w: u32, times: u64| {
            for _ in 0..times {
                rec.recognize(&line(w), Decoder::Greedy).unwrap();
            }
        };
        let first = padded_width(44);
        assert_eq!(first, 48);
        // A young reader builds no plan: its first WARM_UP_LINES lines (here of a width too
        // wide to read, so only the requests are counted) are read with the symbolic plan.
        ask(44, BUILD_AFTER);
        for _ in 0..WARM_UP_LINES - BUILD_AFTER {
            assert!(rec.plans.plan_for(4096).is_none());
        }
        std::thread::sleep(std::time::Duration::from_millis(50));
        assert!(rec.plans().ready_widths().is_empty());
        // Then a width asked for fewer than BUILD_AFTER times gets no plan …
        ask(40, BUILD_AFTER - 1);
        std::thread::sleep(std::time::Duration::from_millis(50));
        assert!(rec.plans().ready_widths().is_empty());
        // … and one asked for more gets it (44, asked for again).
        ask(44, 1);
        wait_for(&rec, first);
        // Clones share the plans.
        assert_eq!(rec.clone().plans().ready_widths(), vec![first]);
        // Fill the cache with wide lines.
        let widths: Vec<u32> = (1..MAX_PLANS as u32).map(|k| 400 + PLAN_STEP * k).collect();
        for &w in &widths {
            ask(w, BUILD_AFTER);
            wait_for(&rec, w);
        }
        assert_eq!(rec.plans().ready_widths().len(), MAX_PLANS);
        // The plan with the fewest columns read is 48's (asked for BUILD_AFTER + 1 times). A
        // narrow width whose requests come to less than twice that does not displace it …
        let narrow = 32;
        let enough = 2 * (BUILD_AFTER + 1) * u64::from(first) / u64::from(narrow) + 1;
        ask(narrow, enough - 1);
        std::thread::sleep(std::time::Duration::from_millis(50));
        assert!(!rec.plans().ready_widths().contains(&narrow));
        // … but once they come to more, it takes its place.
        ask(narrow, 1);
        wait_for(&rec, narrow);
        let ready = rec.plans().ready_widths();
        assert_eq!(ready.len(), MAX_PLANS);
        assert!(!ready.contains(&first), "{ready:?}");
        assert!(widths.iter().all(|w| ready.contains(w)), "{ready:?}");
    }

    #[test]
    fn without_plans_lines_are_read_unpadded() {
        let rec = Recognizer::bundled().unwrap().with_max_plans(0);
        let x = line(44);
        for _ in 0..BUILD_AFTER + 1 {
            let p = rec.padded_probabilities(&x).unwrap();
            assert_eq!(p, rec.probabilities(&x).unwrap());
        }
        std::thread::sleep(std::time::Duration::from_millis(50));
        assert!(rec.plans().ready_widths().is_empty());
    }
}
