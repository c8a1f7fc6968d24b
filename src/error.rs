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
    /// Refused before allocating: the decoded stack would exceed the memory budget.
    #[error(
        "this stack needs {}; the memory budget allows {} (the smallest of the available memory, the address-space and the cgroup limit, or --memory-limit); try a smaller stack, or --memory-limit SIZE if more memory is free",
        crate::memory::format_bytes(*needed_bytes),
        crate::memory::format_bytes(*budget_bytes)
    )]
    TooLarge {
        needed_bytes: u64,
        budget_bytes: u64,
    },
    /// An allocation the budget let through failed all the same.
    #[error(transparent)]
    OutOfMemory(#[from] crate::memory::MemoryError),
    #[error("pages differ: {0}")]
    Inconsistent(String),
    #[error("unsupported: {0}")]
    Unsupported(String),
    #[error("loading cancelled")]
    Cancelled,
    /// The load options ask for a time point the file does not hold.
    #[error("time point {asked} was asked; the file holds {count} (0 to {})", count - 1)]
    NoTimePoint { asked: usize, count: usize },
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
// Illumination (owned by `illumination`).

/// Why light fields could not be computed: an illumination option that means nothing, or a
/// grid or light the illuminators cannot work on.
#[derive(Clone, Debug, Error, PartialEq)]
#[non_exhaustive]
pub enum IllumError {
    #[error("--rho must be at least 1")]
    RhoZero,
    #[error("hit density rho = {rho} is beyond {max}")]
    RhoTooLarge { rho: u32, max: u32 },
    #[error("--rho applies to --illum template only")]
    RhoWithoutTemplate,
    #[error("--light-reduce must be at least 1")]
    ReduceZero,
    #[error("--illum layer works on the full lattice; --light-reduce must be 1")]
    LayerReduced,
    #[error("empty volume {}×{}×{}", dims[0], dims[1], dims[2])]
    EmptyVolume { dims: [usize; 3] },
    #[error("volume {}×{}×{} is too large", dims[0], dims[1], dims[2])]
    VolumeTooLarge { dims: [usize; 3] },
    #[error("voxel size {spacing_um:?} µm must be finite and positive")]
    Spacing { spacing_um: [f64; 3] },
    #[error("light direction {direction} must be finite and non-zero")]
    Direction { direction: glam::DVec3 },
    #[error("volume too deep along the light")]
    TooDeep,
    /// A σ grid whose slice does not hold one value per voxel.
    #[error("σ grid has {len} values, {}×{}×{} voxels need {need}", dims[0], dims[1], dims[2])]
    SigmaLength {
        len: usize,
        dims: [usize; 3],
        need: usize,
    },
    /// A σ grid of another shape than the illuminator was built for.
    #[error("σ grid is {sigma:?}, the illuminator was built for {built:?}")]
    SigmaShape {
        sigma: [usize; 3],
        built: [usize; 3],
    },
    /// A light field's buffer could not be allocated (what the model's estimate missed).
    #[error(transparent)]
    OutOfMemory(#[from] crate::memory::MemoryError),
}

// ---------------------------------------------------------------------------------------
// Rendering (owned by `render`).

/// Why a render could not be made.
#[derive(Debug, Error)]
#[non_exhaustive]
pub enum RenderError {
    #[error("the volume has no voxels")]
    EmptyVolume,
    #[error("the image must be at least 1×1 pixels")]
    EmptyImage,
    #[error("zoom must be a positive number, found {zoom}")]
    Zoom { zoom: f64 },
    #[error("too many materials ({count}); at most {max} are supported")]
    TooManyMaterials { count: usize, max: usize },
    #[error(transparent)]
    Scene(#[from] SceneError),
    #[error(transparent)]
    Illum(#[from] IllumError),
    /// The model would exceed the memory budget (refused before it is built).
    #[error(transparent)]
    OutOfMemory(#[from] crate::memory::MemoryError),
    /// A newer edit made the model being built stale: its build stopped.
    #[error("the model build was cancelled")]
    Cancelled,
    /// A caller's bug, not the user's: `Renderer::render_pixels` got output slots of another
    /// number than the pixels.
    #[error("render_pixels: {pixels} pixels but {slots} output slots")]
    PixelSlots { pixels: usize, slots: usize },
}
