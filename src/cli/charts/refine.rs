//! `refine.csv` / `refine.png`: `bench refine`'s four interactions (view angle, colour, probe
//! move, translation) on the bench's volume, from scratch and accelerated, with each mode's
//! model update counted in its times (see [`crate::cli::bench_refine`]).

use super::Bench;
use crate::cli::bench_refine::{self, Report, Settings};
use crate::illumination::IllumOptions;
use crate::refine::{Budget, RefinerOptions, SystemClock};
use crate::viewing::Interp;

/// The budget of one refinement step (one GUI frame), µs.
pub const STEP_US: u64 = 20_000;

/// The refinement bench's settings in this sweep: the default interpolation and illumination.
pub fn settings(bench: &Bench) -> Settings {
    Settings {
        width: bench.sweep.refine_px,
        height: bench.sweep.refine_px,
        interp: Interp::default(),
        illum: IllumOptions::default(),
        step: Budget::Micros(STEP_US),
        options: RefinerOptions::default(),
        repeat: bench.sweep.refine_repeat,
        clock: std::sync::Arc::new(SystemClock::new()),
    }
}

/// The four interactions on the bench's volume and scene (oblique; a default table and probe
/// added). Refuses a converged image that differs from the full render.
pub fn measure(bench: &Bench) -> anyhow::Result<Report> {
    let report = bench_refine::bench(
        std::sync::Arc::clone(&bench.volume),
        bench.scene.clone(),
        &settings(bench),
    )?;
    report.ensure_exact()?;
    Ok(report)
}
