//! Error against time of one interaction, from scratch and accelerated — the measurement
//! behind `sfpview bench refine` (issue 4) and the paper's Fig. 11. Generic over the tracer, so
//! the command runs it on the renderer and the tests on synthetic pictures.

use super::{Budget, Edit, Refiner, RefinerOptions, Tracer, display_u8};
use crate::image_error::eq1_percent;
use std::time::{Duration, Instant};

/// The CSV header of [`Run::csv_rows`].
pub const CSV_HEADER: &str = "interaction,mode,step,elapsed_ms,rays,error_pct";

/// How an interaction is answered.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Mode {
    /// Restart the refinement: every pixel is new.
    Scratch,
    /// Apply the interaction's [`Edit`] (blur prevention, local update, view movement).
    Accelerated,
}

impl Mode {
    /// The name in the CSV: `scratch` or `accelerated`.
    pub fn name(self) -> &'static str {
        match self {
            Self::Scratch => "scratch",
            Self::Accelerated => "accelerated",
        }
    }
}

/// The state after one refinement step.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Row {
    /// Step number; 0 is the image right after the edit.
    pub step: u32,
    /// Active time since the edit (the edit and the steps; not the error measurement), ms.
    pub elapsed_ms: f64,
    /// Rays traced since the edit.
    pub rays: u64,
    /// Eq. 1 (SPEC §5) of the shown display image against the final one, %.
    pub error_pct: f64,
}

/// One interaction answered in one mode until convergence.
#[derive(Clone, Debug, PartialEq)]
pub struct Run {
    /// How it was answered.
    pub mode: Mode,
    /// One row per step.
    pub rows: Vec<Row>,
    /// True when the converged image is bit-identical to tracing every pixel of the new view.
    pub exact: bool,
}

impl Run {
    /// Active time until convergence.
    pub fn converged_ms(&self) -> f64 {
        self.rows.last().map_or(0.0, |r| r.elapsed_ms)
    }

    /// The rows as CSV lines under [`CSV_HEADER`], each ending in a newline.
    pub fn csv_rows(&self, interaction: &str) -> String {
        self.rows
            .iter()
            .map(|r| {
                format!(
                    "{interaction},{},{},{:.4},{},{:.6}\n",
                    self.mode.name(),
                    r.step,
                    r.elapsed_ms,
                    r.rays,
                    r.error_pct
                )
            })
            .collect()
    }
}

/// Every pixel of `tracer`'s view traced in one call: the non-progressive image.
pub fn trace_all<T: Tracer + ?Sized>(tracer: &T) -> Vec<[f32; 3]> {
    let (w, h) = tracer.size();
    let pixels: Vec<(u32, u32)> = (0..h).flat_map(|y| (0..w).map(move |x| (x, y))).collect();
    let mut out = vec![[0.0; 3]; pixels.len()];
    tracer.trace(&pixels, &mut out);
    out
}

/// Converges on `before`, then answers the change to `after` in `mode` — `edit` says what the
/// two views share — stepping with `budget` until converged, and records the error of each
/// step against `after`'s full render.
pub fn run_interaction<B: Tracer + ?Sized, A: Tracer + ?Sized>(
    before: &B,
    after: &A,
    edit: &Edit<'_>,
    mode: Mode,
    options: RefinerOptions,
    budget: Budget,
) -> Run {
    let final_image = trace_all(after);
    let final_display: Vec<u8> = final_image.iter().flat_map(|&c| display_u8(c)).collect();
    let error = |r: &Refiner| {
        let shown: Vec<u8> = r.display().iter().flatten().copied().collect();
        eq1_percent(&shown, &final_display)
    };
    let mut refiner = Refiner::with_options(before, options);
    while !refiner.step(before, Budget::Rays(u64::MAX)).done {}
    let rays_before = refiner.rays_total();

    let t0 = Instant::now();
    match mode {
        Mode::Scratch => refiner.restart(after),
        Mode::Accelerated => refiner.apply(edit, after),
    }
    let mut active = t0.elapsed();
    let mut rows = vec![Row {
        step: 0,
        elapsed_ms: ms(active),
        rays: 0,
        error_pct: error(&refiner),
    }];
    let mut step = 0;
    while !refiner.is_done() {
        let t = Instant::now();
        refiner.step(after, budget);
        active += t.elapsed();
        step += 1;
        rows.push(Row {
            step,
            elapsed_ms: ms(active),
            rays: refiner.rays_total() - rays_before,
            error_pct: error(&refiner),
        });
    }
    let exact = refiner.linear().len() == final_image.len()
        && refiner
            .linear()
            .iter()
            .zip(&final_image)
            .all(|(a, b)| a.map(f32::to_bits) == b.map(f32::to_bits));
    Run { mode, rows, exact }
}

fn ms(d: Duration) -> f64 {
    d.as_secs_f64() * 1e3
}
