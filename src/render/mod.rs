//! The render pipeline: prepared model (windowed density grid, materials, light fields) →
//! viewing of any set of pixels → an image.

pub mod counters;

pub use counters::{CounterSnapshot, Counters};
