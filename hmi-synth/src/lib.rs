//! Synthetic HMI text for tend: the strings CNC controls show, drawn in the fonts they use,
//! degraded the way a camera on an arm sees a screen.
//!
//! # Brief overview
//!
//! * [`LineGenerator`] draws text-line crops with their exact text (training and measuring the
//!   recogniser). Its fonts and texts come in two disjoint splits, [`Split::Train`] and
//!   [`Split::Heldout`].
//! * [`text`] holds the samplers (G-code, status and alarm wording, DRO numbers, labels).
//! * [`augment`] holds the camera degradations; [`draw`] the font rasteriser.
#![warn(missing_docs)]

pub mod augment;
pub mod draw;
pub mod fonts;
mod line;
pub mod palette;
pub mod screen;
pub mod text;

pub use fonts::{FONTS, FontKind, FontSpec, Split};
pub use line::{LineGenerator, LineSample};

/// Errors of this crate.
#[derive(Debug, thiserror::Error)]
pub enum SynthError {
    /// A vendored font failed to parse.
    #[error("vendored font {0} failed to parse: the file under hmi-synth/fonts/ is damaged")]
    Font(&'static str),
    /// A split has no fonts (the font table is broken).
    #[error("no vendored fonts in the requested split")]
    NoFonts,
}
