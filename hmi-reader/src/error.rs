//! Errors of the reader.

/// What can go wrong while reading a screen.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum ReaderError {
    /// The recogniser model could not be loaded or run.
    #[error("recogniser model {what}: {detail}")]
    Model {
        /// Which model or step.
        what: String,
        /// The runtime's message.
        detail: String,
    },
    /// The model card (the JSON beside the model) is missing a field or wrong.
    #[error("model card {path}: {detail}; regenerate it with hmi-reader/train/export.py")]
    Card {
        /// The card's path.
        path: String,
        /// What is wrong.
        detail: String,
    },
    /// An image is too small or otherwise unusable.
    #[error("image {what}: {detail}")]
    Image {
        /// Which image.
        what: String,
        /// What is wrong with it.
        detail: String,
    },
    /// A caller-supplied screen quad is degenerate.
    #[error("screen quad {0:?} is degenerate: give four distinct corners in order TL, TR, BR, BL")]
    BadQuad([(f32, f32); 4]),
    /// A file could not be read.
    #[error("reading {path}: {source}")]
    Io {
        /// The path.
        path: String,
        /// The I/O error.
        #[source]
        source: std::io::Error,
    },
}

pub(crate) fn model_err(what: &str, e: impl std::fmt::Display) -> ReaderError {
    ReaderError::Model {
        what: what.to_string(),
        detail: format!("{e:#}"),
    }
}
