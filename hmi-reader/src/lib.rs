//! Reads a CNC machine's HMI screen: a screenshot, a camera photo or a crop becomes text lines
//! in the input image's coordinates.
//!
//! # Brief overview
//!
//! * [`Reader`] holds the recogniser and reads whole screens ([`Reader::read_screen`]) or single
//!   line crops ([`Reader::read_line`]), returning [`TextLine`]s.
//! * The stages are public for callers that need one of them: [`rectify`] (find the screen in a
//!   photo and warp it top-down), [`binarize`] and [`gray`] (cleanup), [`segment`] (projection
//!   segmentation as a recursive X–Y cut), [`ctc`] (greedy and beam decoding), [`lexicon`].
#![warn(missing_docs)]

pub mod binarize;
pub mod ctc;
mod error;
pub mod gcode;
mod geometry;
pub mod gray;
pub mod lexicon;
mod line_input;
mod reader;
mod recognizer;
pub mod rectify;
pub mod segment;
pub mod vocab;

pub use error::ReaderError;
pub use geometry::BBox;
pub use line_input::{INPUT_HEIGHT, LineInput, MAX_WIDTH, prepare_line};
pub use reader::Rectify;
pub use reader::{
    HmiReading, Phrases, ReadOptions, Reader, SCREEN_IN_CROP, SMALL_TEXT_BELOW, TextLine,
    mode_line_phrases, rescore_as_phrase, rescore_on_mode_line, rescoring_phrases,
};
pub use recognizer::{
    ALPHABET, BUILD_AFTER, Decoder, MAX_PLANS, PLAN_STEP, PlanCache, PlanStats, Recognizer,
    WARM_UP_LINES, padded_width,
};
