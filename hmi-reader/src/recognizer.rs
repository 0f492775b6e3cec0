//! The CRNN recogniser (CNN + BiLSTM + CTC, seed 002 §3.2), run with tract.

use crate::ctc::{self, DecodedChar, Probs};
use crate::error::{ReaderError, model_err};
use crate::line_input::{INPUT_HEIGHT, LineInput};
use serde::Deserialize;
use std::path::Path;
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

/// The recogniser: a loaded, optimised model. Cheap to share between threads (`Clone` shares
/// the plan).
#[derive(Clone)]
pub struct Recognizer {
    runnable: Runnable,
    alphabet: Vec<char>,
    norm: Normalisation,
    stride: u32,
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
        let runnable = model
            .into_model()
            .and_then(|m| m.into_runnable())
            .map_err(|e| model_err("optimise", e))?;
        Ok(Self {
            runnable,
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

    /// Per-frame probabilities `[frames × classes]` for a prepared line.
    pub fn probabilities(&self, line: &LineInput) -> Result<Vec<f32>, ReaderError> {
        let (m, s) = (self.norm.mean, self.norm.std);
        let x: Vec<f32> = line
            .pixels
            .iter()
            .map(|&p| (f32::from(p) / 255.0 - m) / s)
            .collect();
        let t = Tensor::from_slice(&[1, 1, INPUT_HEIGHT as usize, line.width as usize], &x)
            .map_err(|e| model_err("input", e))?;
        let out = self.runnable.run([t]).map_err(|e| model_err("run", e))?;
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

    /// Recognises a prepared line.
    pub fn recognize(&self, line: &LineInput, decoder: Decoder) -> Result<Recognized, ReaderError> {
        let probs = self.probabilities(line)?;
        Ok(self.decode(&probs, decoder))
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
