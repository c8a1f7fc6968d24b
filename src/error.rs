//! Typed errors of the core. The CLI adds the file's path as context and prints one
//! `error:` line (STYLE habit 8).

use thiserror::Error;

// ---------------------------------------------------------------------------------------
// Loading volumes (owned by `volume`).

/// Why a volume could not be loaded.
#[derive(Debug, Error)]
#[non_exhaustive]
pub enum LoadError {
    /// The I/O error's message is part of this one (not a `source`, which the CLI's
    /// context chain would print a second time).
    #[error("cannot read: {0}")]
    Io(std::io::Error),
    #[error("file is empty")]
    Empty,
    #[error("not a TIFF file")]
    NotTiff,
    #[error("{0}")]
    Malformed(String),
    #[error("truncated: {0}")]
    Truncated(String),
    #[error("IFD loop: page {page} points back to an earlier page")]
    IfdLoop { page: usize },
    #[error(
        "volume too large: {needed_bytes} bytes needed, the memory budget is {budget_bytes} bytes"
    )]
    TooLarge {
        needed_bytes: u64,
        budget_bytes: u64,
    },
    #[error("pages differ: {0}")]
    Inconsistent(String),
    #[error("unsupported: {0}")]
    Unsupported(String),
    #[error("loading cancelled")]
    Cancelled,
}

// ---------------------------------------------------------------------------------------
// Scene files (owned by `scene`).

/// A scene file error; `key` is the JSON path of the offending key, e.g. `channels[1].window`.
#[derive(Debug, Error)]
#[non_exhaustive]
pub enum SceneError {
    #[error("invalid JSON: {0}")]
    Json(String),
    #[error("unknown key `{key}`")]
    UnknownKey { key: String },
    #[error("`{key}`: {message}")]
    Invalid { key: String, message: String },
}

impl From<std::io::Error> for LoadError {
    fn from(e: std::io::Error) -> Self {
        Self::Io(e)
    }
}

// ---------------------------------------------------------------------------------------
// Rendering (owned by `render`).

/// Why a render could not be made.
#[derive(Debug, Error)]
#[non_exhaustive]
pub enum RenderError {
    #[error("{0}")]
    InvalidOptions(String),
    #[error(transparent)]
    Scene(#[from] SceneError),
    /// A caller's bug, not the user's: `Renderer::render_pixels` got output slots of another
    /// number than the pixels.
    #[error("render_pixels: {pixels} pixels but {slots} output slots")]
    PixelSlots { pixels: usize, slots: usize },
}
