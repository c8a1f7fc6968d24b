//! Error against time of one interaction, from scratch and accelerated — the measurement
//! behind `sfpview bench refine` (issue 4) and the paper's Fig. 11. Generic over the tracer, so
//! the command runs it on the renderer and the tests on synthetic pictures.

use super::{Budget, Plan, Redraw, Refiner, RefinerOptions, Session, Tracer};
use crate::error::RenderError;
use crate::image_error::eq1_percent;
use crate::memory::MemoryError;
use crate::render::display_u8;
use std::time::{Duration, Instant};

/// The CSV header of [`Run::csv_rows`].
pub const CSV_HEADER: &str = "interaction,mode,step,elapsed_ms,rays,error_pct";

/// How an interaction is answered.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Mode {
    /// Restart the refinement: every pixel is new.
    Scratch,
    /// Apply the interaction's [`Redraw`] (blur prevention, local update, view movement).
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
    /// The refinement iteration the refiner is in after the step (0 until the first
    /// response is complete); not in the CSV.
    pub iteration: u32,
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
    /// The first response: the first row at which the first iteration (threshold `a₀`) is
    /// complete, or the image converged.
    pub fn first_response(&self) -> Option<&Row> {
        let n = self.rows.len();
        self.rows
            .iter()
            .enumerate()
            .find(|(i, r)| r.iteration > 0 || *i + 1 == n)
            .map(|(_, r)| r)
    }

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
    let pixels: Vec<[u32; 2]> = (0..h).flat_map(|y| (0..w).map(move |x| [x, y])).collect();
    let mut out = vec![[0.0; 3]; pixels.len()];
    tracer.trace(&pixels, &mut out);
    out
}

/// Converges on `before`, then answers the change to `after` in `mode` — `redraw` says what
/// the two views share — stepping with `budget` until converged, and records the error of each
/// step against `after`'s full render.
pub fn run_interaction<B: Tracer + ?Sized, A: Tracer + ?Sized>(
    before: &B,
    after: &A,
    redraw: &Redraw,
    mode: Mode,
    options: RefinerOptions,
    budget: Budget,
) -> Result<Run, MemoryError> {
    let final_image = trace_all(after);
    let final_display: Vec<u8> = final_image
        .iter()
        .flat_map(|&c| c.map(display_u8))
        .collect();
    let error = |r: &Refiner| {
        let shown: Vec<u8> = r.display().iter().flatten().copied().collect();
        eq1_percent(&shown, &final_display)
    };
    let mut refiner = Refiner::with_options(before, options)?;
    while !refiner.step(before, Budget::Rays(u64::MAX)).done {}
    let rays_before = refiner.rays_total();

    let t0 = Instant::now();
    match mode {
        Mode::Scratch => refiner.restart(after),
        Mode::Accelerated => refiner.redraw(redraw, after),
    }
    let mut active = t0.elapsed();
    let mut rows = vec![Row {
        step: 0,
        elapsed_ms: ms(active),
        rays: 0,
        error_pct: error(&refiner),
        iteration: 0,
    }];
    let mut step = 0;
    while !refiner.is_done() {
        let t = Instant::now();
        let progress = refiner.step(after, budget);
        active += t.elapsed();
        step += 1;
        rows.push(Row {
            step,
            elapsed_ms: ms(active),
            rays: refiner.rays_total() - rays_before,
            error_pct: error(&refiner),
            iteration: progress.iteration,
        });
    }
    let exact = refiner.linear().len() == final_image.len()
        && refiner
            .linear()
            .iter()
            .zip(&final_image)
            .all(|(a, b)| a.map(f32::to_bits) == b.map(f32::to_bits));
    Ok(Run { mode, rows, exact })
}

fn ms(d: Duration) -> f64 {
    d.as_secs_f64() * 1e3
}

/// Answers `plan` on a copy of the converged session `before` in `mode` — [`Mode::Accelerated`]
/// commits the plan's redraws, [`Mode::Scratch`] starts a fresh refiner on a blank image —
/// stepping with `budget` until converged, and records the error of each step against the
/// plan's full render ([`crate::render::Renderer::render_image`]). The model update is in the
/// plan already and not timed here (both modes need it).
pub fn run_plan(
    before: &Session,
    plan: &Plan,
    mode: Mode,
    budget: Budget,
) -> Result<Run, RenderError> {
    let final_image = plan.final_renderer()?.render_image()?;
    let final_display = final_image.to_rgb8();
    let error = |s: &Session| {
        let shown: Vec<u8> = s.refiner().display().iter().flatten().copied().collect();
        eq1_percent(&shown, &final_display)
    };
    let mut session = before.clone();
    let t0 = Instant::now();
    match mode {
        Mode::Scratch => session.commit_from_scratch(plan.clone())?,
        Mode::Accelerated => session.commit(plan.clone()),
    }
    // A fresh refiner (scratch) counts from 0; the committed one goes on counting.
    let rays_before = match mode {
        Mode::Scratch => 0,
        Mode::Accelerated => before.refiner().rays_total(),
    };
    let mut active = t0.elapsed();
    let mut rows = vec![Row {
        step: 0,
        elapsed_ms: ms(active),
        rays: 0,
        error_pct: error(&session),
        iteration: 0,
    }];
    let mut step = 0;
    while !session.is_done() {
        let t = Instant::now();
        let progress = session.step(budget);
        active += t.elapsed();
        step += 1;
        rows.push(Row {
            step,
            elapsed_ms: ms(active),
            rays: session.refiner().rays_total() - rays_before,
            error_pct: error(&session),
            iteration: progress.iteration,
        });
    }
    let exact = session.refiner().linear().len() == final_image.rgb.len()
        && session
            .refiner()
            .linear()
            .iter()
            .zip(&final_image.rgb)
            .all(|(a, b)| a.map(f32::to_bits) == b.map(f32::to_bits));
    Ok(Run { mode, rows, exact })
}
