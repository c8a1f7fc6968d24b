//! # sfpview
//!
//! Shadowed volume rendering of confocal microscopy stacks on the CPU, after Noordmans,
//! Smeulders & van der Voort (1997): the simulated fluorescence process (SFP).
//!
//! ## Brief overview
//! * [`volume`]: the multi-channel voxel grid and the TIFF reader.
//! * [`scene`]: materials, light, camera, table and probe (the scene file).
//! * [`model`]: the data the algorithms share: density grid, coefficients, counters, index
//!   boxes, the volume box and its frames.
//! * [`illumination`]: light fields (template rays, back sampling, layers).
//! * [`viewing`]: view rays for any set of pixels (template, nearest, bilinear, trilinear,
//!   reference).
//! * [`render`]: the prepared model tying these together.
//! * [`refine`]: successive adaptive refinement on a refresh surface.
//! * [`synth`]: deterministic confocal-like test stacks of any size (benchmarks).
//! * [`cli`]: the command line.
//! * `app` (feature `gui`): the eframe window; the only module that names egui.

#[cfg(feature = "gui")]
pub mod app;
pub mod cli;
pub mod error;
pub mod hugepages;
pub mod illumination;
pub mod image_error;
pub mod memory;
pub mod model;
pub mod prefetch;
pub mod probe;
pub mod refine;
pub mod render;
pub mod sample;
pub mod scene;
pub mod synth;
pub mod viewing;
pub mod volume;
