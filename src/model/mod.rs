//! The data every algorithm of the core reads and none owns: the windowed density grid, the
//! material coefficients laid out for the inner loops, the work counters, boxes of indices and
//! the two frames of the volume box. Below `illumination` and `viewing`, above `volume` and
//! `scene`; [`crate::render::Model`] assembles these parts with the light fields.

pub mod boxes;
pub mod clear;
pub mod coeffs;
pub mod counters;
pub mod grid;
pub mod sigma_means;
pub mod space;
pub mod view_cells;

pub use boxes::IndexBox;
pub use clear::ClearCells;
pub use coeffs::Coeffs;
pub use counters::{CounterSnapshot, Counters};
pub use grid::{DensityGrid, DensitySample, ProbeBlock};
pub use sigma_means::SigmaMeans;
pub use space::VolumeBox;
pub use view_cells::{CellMap, CellShape, ViewCells};
