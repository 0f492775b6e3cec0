//! Rendered machine-cell recordings with frame-by-frame ground truth.
//!
//! A camera on an arm moves across a shop floor with a row of similar CNC machines; one of them is
//! the target. Every machine has a control pendant whose HMI screen is drawn by `hmi-synth` in the
//! style of a controller family and changes as the machine runs, holds, stops, alarms and finishes.
//! The renderer writes the video (MJPEG AVI in pure Rust, H.264 MP4 through ffmpeg, or a frame
//! folder) and a JSON truth: per frame the boxes of the target machine, its HMI and the
//! distractors, the screen's corners, and the target's true state and fields.
//!
//! # What it models and what it does not
//!
//! Planar geometry seen through a pinhole camera: the floor, the back wall, the machines' fronts
//! and visible sides, swung pendants, stack lights and a passer-by are textured quads, drawn with
//! perspective-correct sampling and mipmaps, so parallax, perspective and scale changes are real.
//! Camera defects: motion blur along the image motion of the gaze point, defocus that lags the
//! gaze distance and hunts, exposure swings and steps, vignetting, sensor noise, JPEG
//! compression, glare on the screen glass moving with the camera, and the screen's pixel grid
//! (averaged over each pixel's footprint, it aliases into moiré where it is about as fine as the
//! pixels; `RecordParams::point_sampled_grid` samples it at pixel centres). Not modelled: lighting and shadows beyond baked shading, lens
//! distortion, rolling shutter, reflections of the scene in the glass, 3-D clutter on the floor.
#![warn(missing_docs)]

pub mod avi;
mod camera;
mod effects;
mod materials;
mod math;
mod path;
mod raster;
mod record;
mod render;
mod scene;
mod texture;
mod timeline;
mod truth;

pub use avi::{AviError, AviReader, AviWriter};
pub use camera::Camera;
pub use path::Preset;
pub use record::{Format, RecordSummary, record};
pub use render::{RecordParams, Renderer};
pub use timeline::{Span, status_words};
pub use truth::{BoxTruth, FrameTruth, MachineTruth, Manifest, ScreenTruth, StateTruth, Truth};

use std::path::PathBuf;

/// Errors of the renderer.
#[derive(Debug, thiserror::Error)]
pub enum SimError {
    /// Parameters out of range (all problems listed).
    #[error("bad recording parameters: {0}")]
    Params(String),
    /// The vendored font for the brand plates is missing or damaged.
    #[error("the vendored DejaVu font of hmi-synth is missing or damaged (hmi-synth/fonts/)")]
    Font,
    /// An HMI screen failed to draw.
    #[error("drawing an HMI screen failed: {0}")]
    Screen(String),
    /// A rendering thread panicked.
    #[error("a rendering thread stopped unexpectedly")]
    Worker,
    /// A frame was rendered before its screens were prepared (a bug in the caller).
    #[error("frame {0} was rendered before Renderer::prepare covered it")]
    NotPrepared(usize),
    /// Writing or reading the video failed.
    #[error(transparent)]
    Avi(#[from] AviError),
    /// A file could not be written.
    #[error("{path}: {source}")]
    Io {
        /// The file.
        path: PathBuf,
        /// Why.
        source: std::io::Error,
    },
    /// ffmpeg is missing or failed (MP4 output).
    #[error("{0}")]
    Ffmpeg(String),
    /// Encoding a frame failed.
    #[error("encoding frame {0} as JPEG failed: {1}")]
    Jpeg(usize, String),
}
