//! `table1.csv` and `table1.md`: the paper's Table 1 for this renderer — each technique
//! against the one it replaces, its time, the baseline's, the speed-up and the image error
//! (Eq. 1 %) of the technique's result against the baseline's.
//!
//! | technique | baseline | measured |
//! |---|---|---|
//! | template rays | back sampling | the illumination (model less grid) |
//! | strip-filled entry/exit | per-ray entry/exit | the entry/exit layers of one template |
//! | selective re-illumination | full illumination | a probe move: the model edit against a new illumination |
//! | bilinear viewing | trilinear viewing | a full view |
//! | template viewing | bilinear viewing | a full view |
//! | adaptive termination | no termination | a full bilinear view |
//! | first response | full render | the refiner's first complete iteration from scratch against the full render |
//! | blur prevention, local update, view movement | from scratch | the refinement bench's colour change, probe move and translation: to converge (exact) and to an unnoticeable image (< 1.5 %), model update included |

use super::Bench;
use crate::cli::bench_refine::{InteractionResult, Report, after_scene, bench_scene};
use crate::cli::timing::{best_of, ms};
use crate::illumination::IllumOptions;
use crate::illumination::lattice::LightFrame;
use crate::illumination::template::{EntryExit, TemplatePath};
use crate::image_error::eq1_percent;
use crate::refine::measure::Run;
use crate::render::{Image, Model, Renderer};
use crate::scene::Camera;
use crate::viewing::Interp;
use anyhow::Context as _;
use std::sync::Arc;
use std::time::{Duration, Instant};

/// The CSV header.
pub const HEADER: &str = "technique,baseline,ms,baseline_ms,speedup,error_pct";

/// One row of Table 1.
#[derive(Clone, Debug, PartialEq)]
pub struct Row {
    /// The technique.
    pub technique: &'static str,
    /// What it replaces.
    pub baseline: &'static str,
    /// The technique's time, ms.
    pub ms: f64,
    /// The baseline's time, ms.
    pub baseline_ms: f64,
    /// The technique's result against the baseline's, Eq. 1 %.
    pub error_pct: f64,
}

impl Row {
    /// `baseline_ms / ms`.
    pub fn speedup(&self) -> f64 {
        self.baseline_ms / self.ms.max(1e-9)
    }
}

/// The mean time of one call of `f`, ms: `f` repeated for at least 50 ms per round (fast
/// steps cannot be timed one by one), best of `runs` rounds.
fn per_call_ms<T>(runs: u32, mut f: impl FnMut() -> T) -> anyhow::Result<f64> {
    let (_, per_call) = best_of(runs, || {
        let start = Instant::now();
        let mut calls = 0u32;
        while calls == 0 || start.elapsed() < Duration::from_millis(50) {
            std::hint::black_box(f());
            calls += 1;
        }
        Ok(ms(start.elapsed()) / f64::from(calls))
    })?;
    Ok(per_call)
}

/// The full view of `model` through `cam` with `interp`, timed (best of `runs`).
fn view(
    model: &Arc<Model>,
    cam: &Camera,
    interp: Interp,
    terminate: bool,
    runs: u32,
) -> anyhow::Result<(f64, Image)> {
    let mut r = Renderer::new(Arc::clone(model), cam, interp)?;
    if !terminate {
        r = r.without_termination();
    }
    let (took, image) = best_of(runs, || Ok(r.render_image()?))?;
    Ok((ms(took), image))
}

/// Eq. 1 of two linear images' display values.
fn error(a: &Image, b: &Image) -> f64 {
    eq1_percent(&a.to_rgb8(), &b.to_rgb8())
}

/// Every row of the table on the bench's scene; the refinement rows from `report`.
pub fn measure(bench: &Bench, report: &Report) -> anyhow::Result<Vec<Row>> {
    let runs = bench.sweep.runs;
    let cam = bench.scene.camera;
    let mut rows = Vec::new();

    // Illumination: template rays against back sampling.
    let (template_ms, template) = bench.illumination_ms(IllumOptions::default())?;
    let template = Arc::new(template);
    let (_, lit_by_template) = view(&template, &cam, Interp::Bilinear, true, 1)?;
    let (_, lit_by_back) = view(&bench.back, &cam, Interp::Bilinear, true, 1)?;
    rows.push(Row {
        technique: "template rays",
        baseline: "back sampling",
        ms: template_ms,
        baseline_ms: bench.back_ms,
        error_pct: error(&lit_by_template, &lit_by_back),
    });
    rows.push(entry_exit_row(bench)?);
    rows.push(selective_row(bench)?);

    // Viewing.
    let (bilinear_ms, bilinear) = view(&template, &cam, Interp::Bilinear, true, runs)?;
    let (trilinear_ms, trilinear) = view(&template, &cam, Interp::Trilinear, true, runs)?;
    let (template_view_ms, template_view) = view(&template, &cam, Interp::Template, true, runs)?;
    let (endless_ms, endless) = view(&template, &cam, Interp::Bilinear, false, runs)?;
    rows.push(Row {
        technique: "bilinear viewing",
        baseline: "trilinear viewing",
        ms: bilinear_ms,
        baseline_ms: trilinear_ms,
        error_pct: error(&bilinear, &trilinear),
    });
    rows.push(Row {
        technique: "template viewing",
        baseline: "bilinear viewing",
        ms: template_view_ms,
        baseline_ms: bilinear_ms,
        error_pct: error(&template_view, &bilinear),
    });
    rows.push(Row {
        technique: "adaptive termination",
        baseline: "no termination",
        ms: bilinear_ms,
        baseline_ms: endless_ms,
        error_pct: error(&bilinear, &endless),
    });

    rows.extend(refinement_rows(bench, report)?);
    Ok(rows)
}

/// Strip-filled entry/exit layers against per-ray intersection, for the templates of the
/// bench's light; the error is the share of rays whose layers differ (0: the same light).
fn entry_exit_row(bench: &Bench) -> anyhow::Result<Row> {
    let v = &bench.volume;
    let direction = bench.scene.light.direction;
    let frame = LightFrame::new(v.dims, v.spacing_um(), direction, 1)
        .map_err(|e| anyhow::anyhow!("the light frame: {e}"))?;
    let path = TemplatePath::new(&frame, [0.0, 0.0]);
    let runs = bench.sweep.runs;
    let strips_ms = per_call_ms(runs, || EntryExit::by_strips(&path))?;
    let per_ray_ms = per_call_ms(runs, || EntryExit::by_ray(&path))?;
    let (a, b) = (EntryExit::by_strips(&path), EntryExit::by_ray(&path));
    let rays = a.entry.len().max(1);
    let differing = (0..a.entry.len())
        .filter(|&r| a.span(r) != b.span(r))
        .count();
    Ok(Row {
        technique: "strip-filled entry/exit",
        baseline: "per-ray entry/exit",
        ms: strips_ms,
        baseline_ms: per_ray_ms,
        error_pct: 100.0 * differing as f64 / rays as f64,
    })
}

/// A probe move: the model edit (selective re-illumination of the rays through the probe's
/// old and new blocks) against illuminating the moved scene anew.
fn selective_row(bench: &Bench) -> anyhow::Result<Row> {
    let v = &bench.volume;
    let cam = bench.scene.camera;
    let before = bench_scene(bench.scene.clone(), v, cam.width, cam.height);
    let after = after_scene("probe_move", &before, v);
    let runs = bench.sweep.runs;
    let options = IllumOptions::default();
    let old = bench_model(bench, &before, options)?;
    let (edit_took, (edited, _)) =
        best_of(runs, || Ok(old.update(after.clone(), options)?)).context("the probe move")?;
    let (full_ms, fresh) = super::illumination_ms(v, &after, options, runs)?;
    let (_, a) = view(&Arc::new(edited), &cam, Interp::Bilinear, true, 1)?;
    let (_, b) = view(&Arc::new(fresh), &cam, Interp::Bilinear, true, 1)?;
    Ok(Row {
        technique: "selective re-illumination",
        baseline: "full illumination",
        ms: ms(edit_took),
        baseline_ms: full_ms,
        error_pct: error(&a, &b),
    })
}

/// The bench's volume with `scene` lit by `options`.
fn bench_model(
    bench: &Bench,
    scene: &crate::scene::Scene,
    options: IllumOptions,
) -> anyhow::Result<Model> {
    super::model(&bench.volume, scene, options)
}

/// The elapsed time and error of the first frame of `run` within 1.5 % of the final image: the
/// first after a refinement step (what the window shows first), not the old image before it.
fn unnoticeable(run: &Run) -> Option<(f64, f64)> {
    run.rows
        .iter()
        .find(|r| r.step >= 1 && r.error_pct < crate::refine::BLUR_TOLERANCE_PERCENT)
        .map(|r| (r.elapsed_ms, r.error_pct))
}

/// The interaction `name` of `report`.
fn interaction<'a>(report: &'a Report, name: &str) -> anyhow::Result<&'a InteractionResult> {
    report
        .results
        .iter()
        .find(|r| r.interaction == name)
        .with_context(|| format!("the refinement bench has no {name}"))
}

/// The refinement rows: the first response against the full render (the view-angle change
/// from scratch), and blur prevention, local update and view movement against refining from
/// scratch, to converge and to an unnoticeable image.
fn refinement_rows(bench: &Bench, report: &Report) -> anyhow::Result<Vec<Row>> {
    let mut rows = Vec::new();
    let turned = interaction(report, "view_angle")?;
    let first = turned
        .scratch
        .first_response()
        .context("the view-angle change has no first response")?;
    // The full render of the same view: the refinement bench's scene after the turn.
    let v = &bench.volume;
    let settings = super::refine::settings(bench);
    let before = bench_scene(bench.scene.clone(), v, settings.width, settings.height);
    let after = after_scene("view_angle", &before, v);
    let m = Arc::new(bench_model(bench, &after, settings.illum)?);
    let (full_ms, _) = view(&m, &after.camera, settings.interp, true, bench.sweep.runs)?;
    rows.push(Row {
        technique: "first response",
        baseline: "full render",
        ms: first.elapsed_ms,
        baseline_ms: full_ms,
        error_pct: first.error_pct,
    });
    let techniques = [
        (
            "colour",
            "blur prevention (converged)",
            "blur prevention (< 1.5 %)",
        ),
        (
            "probe_move",
            "local update (converged)",
            "local update (< 1.5 %)",
        ),
        (
            "translation",
            "view movement (converged)",
            "view movement (< 1.5 %)",
        ),
    ];
    for (name, converged, seen) in techniques {
        let r = interaction(report, name)?;
        let exact_pct = if r.accelerated.exact { 0.0 } else { f64::NAN };
        rows.push(Row {
            technique: converged,
            baseline: "from scratch (converged)",
            ms: r.accelerated.converged_ms(),
            baseline_ms: r.scratch.converged_ms(),
            error_pct: exact_pct,
        });
        if let (Some((ms, err)), Some((baseline_ms, _))) =
            (unnoticeable(&r.accelerated), unnoticeable(&r.scratch))
        {
            rows.push(Row {
                technique: seen,
                baseline: "from scratch (< 1.5 %)",
                ms,
                baseline_ms,
                error_pct: err,
            });
        }
    }
    Ok(rows)
}

/// table1.csv: [`HEADER`] and one line per row.
pub fn csv(rows: &[Row]) -> String {
    let mut out = format!("{HEADER}\n");
    for r in rows {
        out.push_str(&format!(
            "{},{},{:.6},{:.6},{:.3},{:.4}\n",
            r.technique,
            r.baseline,
            r.ms,
            r.baseline_ms,
            r.speedup(),
            r.error_pct
        ));
    }
    out
}

/// table1.md: the rows as a Markdown table, with what was measured.
pub fn markdown(rows: &[Row], what: &str, bench: &Bench) -> String {
    let s = &bench.sweep;
    let mut out = format!(
        "Table 1 on {what}: {v}×{v} views (yaw {y}°, pitch {p}°), refinement at {r}×{r}, \
         best of {n} run(s); error = Eq. 1 % of the technique's result against the \
         baseline's. Times on a shared machine: compare the ratios of one run.\n\n\
         | technique | baseline | ms | baseline ms | speed-up | error % |\n\
         |---|---|---|---|---|---|\n",
        v = s.view_px,
        y = super::OBLIQUE_DEG.0,
        p = super::OBLIQUE_DEG.1,
        r = s.refine_px,
        n = s.runs,
    );
    for r in rows {
        out.push_str(&format!(
            "| {} | {} | {} | {} | {:.1}× | {:.3} |\n",
            r.technique,
            r.baseline,
            short_ms(r.ms),
            short_ms(r.baseline_ms),
            r.speedup(),
            r.error_pct
        ));
    }
    out
}

/// A time with three significant figures or so.
fn short_ms(ms: f64) -> String {
    if ms >= 100.0 {
        format!("{ms:.0}")
    } else if ms >= 1.0 {
        format!("{ms:.1}")
    } else {
        format!("{ms:.3}")
    }
}
