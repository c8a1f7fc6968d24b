//! `sfpview bench refine`: error against time of the four interactions, from scratch and
//! accelerated (issue 4; the paper's Fig. 11a/b), as `refine.csv` and `refine.png`.

use super::VolumeSource;
use super::render::{IllumArg, InterpArg};
use crate::illumination::IllumOptions;
use crate::refine::measure::{self, CSV_HEADER, Mode, Run};
use crate::refine::{Budget, Clock, Plan, Redraw, RefinerOptions, Session, SystemClock};
use crate::render::{Counters, Model};
use crate::scene::file::CameraFile;
use crate::scene::{Camera, Scene, defaults, json};
use crate::viewing::Interp;
use crate::volume::Volume;
use anyhow::Context as _;
use clap::Args;
use glam::DVec3;
use std::path::{Path, PathBuf};
use std::sync::Arc;

/// Arguments of `sfpview bench refine`.
#[derive(Debug, Args)]
pub struct RefineBenchArgs {
    #[command(flatten)]
    pub source: VolumeSource,
    /// Folder for `refine.csv` and `refine.png` (created when missing).
    #[arg(long)]
    pub out_dir: PathBuf,
    /// Scene file (SPEC §7); a table and a probe are added when it has none.
    #[arg(long)]
    pub scene: Option<PathBuf>,
    /// Image width in pixels (1..=16384).
    #[arg(long, default_value_t = 512)]
    pub width: u32,
    /// Image height in pixels (1..=16384).
    #[arg(long, default_value_t = 512)]
    pub height: u32,
    /// Sampling along view rays.
    #[arg(long, value_enum, default_value = "bilinear")]
    pub interp: InterpArg,
    /// How light fields are computed.
    #[arg(long, value_enum, default_value = "template")]
    pub illum: IllumArg,
    /// Time budget of one refinement step (one GUI frame), ms (at least 1).
    #[arg(long, default_value_t = 20)]
    pub step_ms: u64,
    /// Runs of each interaction in each mode (alternating; at least 1), and of each mode's
    /// model update; the fastest of each is reported, so that a run slowed by other
    /// processes on a shared machine does not decide the comparison.
    #[arg(long, default_value_t = 3)]
    pub repeat: u32,
}

/// The four interactions, in the CSV's order: name, chart title.
pub const INTERACTIONS: [(&str, &str); 4] = [
    ("view_angle", "View angle (yaw +10°)"),
    ("colour", "Colour change"),
    ("probe_move", "Probe move"),
    ("translation", "33 % horizontal translation"),
];

/// Run `sfpview bench refine`.
pub fn run(args: &RefineBenchArgs) -> anyhow::Result<()> {
    // The options through their scene keys' rules, before any work.
    let camera_keys = CameraFile {
        width: Some(f64::from(args.width)).into(),
        height: Some(f64::from(args.height)).into(),
        ..CameraFile::default()
    };
    super::camera_with_options(Camera::default(), &camera_keys, super::option_of_key)?;
    super::at_least_one("--step-ms", args.step_ms)?;
    super::at_least_one("--repeat", args.repeat.into())?;
    let volume = args.source.load()?;
    let scene = match &args.scene {
        Some(path) => {
            let text = std::fs::read_to_string(path)
                .with_context(|| format!("{}: cannot read the scene file", path.display()))?;
            json::parse(&text, &volume).with_context(|| path.display().to_string())?
        }
        None => {
            let mut s = defaults::default_scene(&volume);
            // A GUI-like oblique view that shows the table.
            s.camera.yaw_deg = 25.0;
            s.camera.pitch_deg = -20.0;
            s
        }
    };
    let settings = Settings {
        width: args.width,
        height: args.height,
        interp: args.interp.into(),
        illum: IllumOptions {
            method: args.illum.into(),
            ..IllumOptions::default()
        },
        step: Budget::Micros(args.step_ms.saturating_mul(1000)),
        options: RefinerOptions::default(),
        repeat: args.repeat,
        clock: Arc::new(SystemClock::new()),
    };
    let report = bench(volume, scene, &settings)?;
    write_outputs(&report, &args.out_dir)?;
    print!("{}", report.summary());
    report.ensure_exact()
}

/// How the bench runs.
#[derive(Clone, Debug)]
pub struct Settings {
    /// Image width, pixels.
    pub width: u32,
    /// Image height, pixels.
    pub height: u32,
    /// View sampling.
    pub interp: Interp,
    /// Illumination.
    pub illum: IllumOptions,
    /// The budget of one step.
    pub step: Budget,
    /// The refiner's options.
    pub options: RefinerOptions,
    /// Runs per interaction and mode (at least 1); the fastest to converge is reported.
    pub repeat: u32,
    /// The refiners' clock: the real one ([`SystemClock`]), or a test's
    /// [`crate::refine::ManualClock`] so that a timed schedule takes the same path every run.
    /// (The times the bench reports are always read from the real clock.)
    pub clock: Arc<dyn Clock>,
}

/// One interaction measured both ways.
#[derive(Clone, Debug)]
pub struct InteractionResult {
    /// The CSV name.
    pub interaction: &'static str,
    /// The chart title.
    pub title: &'static str,
    /// Time to prepare the new model and renderer by editing the old model
    /// ([`Session::plan`]), ms, best of [`Settings::repeat`]; counted in the accelerated
    /// run's times.
    pub prepare_ms: f64,
    /// Time to prepare them from nothing ([`Model::new`] when the interaction changes the
    /// scene, else only the renderer), ms, best of [`Settings::repeat`]; counted in the
    /// scratch run's times.
    pub scratch_prepare_ms: f64,
    /// Pixels the accelerated redraw marks (the changed-pixel mask, or the uncovered part).
    pub marked_px: Option<usize>,
    /// From scratch.
    pub scratch: Run,
    /// Accelerated.
    pub accelerated: Run,
}

impl InteractionResult {
    /// Converged time from scratch over converged time accelerated.
    pub fn speedup(&self) -> f64 {
        self.scratch.converged_ms() / self.accelerated.converged_ms().max(1e-9)
    }

    /// Error of the first frame (the image after one step, what a GUI shows first),
    /// scratch and accelerated, %.
    pub fn first_frame_pct(&self) -> (f64, f64) {
        let first = |r: &Run| {
            r.rows
                .get(1)
                .or(r.rows.first())
                .map_or(0.0, |r| r.error_pct)
        };
        (first(&self.scratch), first(&self.accelerated))
    }

    /// Error and time of the first response (the first iteration complete), scratch and
    /// accelerated: `((error %, ms), (error %, ms))`.
    pub fn first_response(&self) -> ((f64, f64), (f64, f64)) {
        let first = |r: &Run| {
            r.first_response()
                .map_or((0.0, 0.0), |row| (row.error_pct, row.elapsed_ms))
        };
        (first(&self.scratch), first(&self.accelerated))
    }
}

/// The measurements of a bench run.
#[derive(Clone, Debug)]
pub struct Report {
    /// Image size.
    pub size: (u32, u32),
    /// One per interaction, in [`INTERACTIONS`] order.
    pub results: Vec<InteractionResult>,
}

impl Report {
    /// `refine.csv`: [`CSV_HEADER`] and one row per refinement step.
    pub fn csv(&self) -> String {
        let mut out = format!("{CSV_HEADER}\n");
        for r in &self.results {
            out.push_str(&r.scratch.csv_rows(r.interaction));
            out.push_str(&r.accelerated.csv_rows(r.interaction));
        }
        out
    }

    /// An error naming every run whose converged image differs from the full render.
    pub fn ensure_exact(&self) -> anyhow::Result<()> {
        let inexact: Vec<String> = self
            .results
            .iter()
            .flat_map(|r| {
                [&r.scratch, &r.accelerated]
                    .into_iter()
                    .filter(|run| !run.exact)
                    .map(|run| format!("{} {}", r.interaction, run.mode.name()))
            })
            .collect();
        if inexact.is_empty() {
            Ok(())
        } else {
            anyhow::bail!(
                "converged images differ from the full render: {}",
                inexact.join(", ")
            )
        }
    }

    /// A human-readable table of the figures.
    pub fn summary(&self) -> String {
        let mut out = format!(
            "bench refine, {}×{} pixels (errors: scratch / accelerated; first frame = after one \
             step, first iteration = error % at ms)\n\
             prepare = model update, scratch / accelerated, ms (counted in the times)\n\
             {:<12} {:>15} {:>11} {:>14} {:>8} {:>15} {:>27} {:>10} {:>6}\n",
            self.size.0,
            self.size.1,
            "interaction",
            "prepare ms",
            "scratch_ms",
            "accelerated_ms",
            "speedup",
            "first frame",
            "first iteration",
            "marked_px",
            "exact"
        );
        for r in &self.results {
            let (fs, fa) = r.first_frame_pct();
            let ((es, ts), (ea, ta)) = r.first_response();
            let frame = format!("{fs:.2} / {fa:.2}");
            let first = format!("{es:.2}%@{ts:.0} / {ea:.2}%@{ta:.0}");
            out.push_str(&format!(
                "{:<12} {:>15} {:>11.1} {:>14.1} {:>7.2}× {:>15} {:>27} {:>10} {:>6}\n",
                r.interaction,
                format!("{:.1} / {:.1}", r.scratch_prepare_ms, r.prepare_ms),
                r.scratch.converged_ms(),
                r.accelerated.converged_ms(),
                r.speedup(),
                frame,
                first,
                r.marked_px
                    .map_or_else(|| "-".to_owned(), |n| n.to_string()),
                r.scratch.exact && r.accelerated.exact
            ));
        }
        out
    }
}

/// `scene` made ready for the bench: `width × height`, and the scene module's default table
/// and probe when it has none (the probe as a short segment through the middle of the box).
pub fn bench_scene(mut scene: Scene, volume: &Volume, width: u32, height: u32) -> Scene {
    scene.camera.width = width;
    scene.camera.height = height;
    let e = DVec3::from(volume.extent_um());
    if scene.table.is_none() {
        scene.table = Some(defaults::default_table(volume.extent_um()));
    }
    if scene.probe.is_none() {
        let mut probe = defaults::default_probe(volume);
        probe.a_um = e * DVec3::new(0.35, 0.4, 0.4);
        probe.b_um = Some(e * DVec3::new(0.5, 0.5, 0.5));
        scene.probe = Some(probe);
    }
    scene
}

/// The scene after each interaction of [`INTERACTIONS`].
pub fn after_scene(interaction: &str, before: &Scene, volume: &Volume) -> Scene {
    let mut after = before.clone();
    match interaction {
        "view_angle" => after.camera.yaw_deg += 10.0,
        "colour" => {
            // A colour slider moved: the first channel (else the probe) turns a bit greener.
            let style = match after.channels.first_mut() {
                Some(c) => Some(&mut c.material),
                None => after.probe.as_mut().map(|p| &mut p.material),
            };
            if let Some(m) = style {
                m.color = [m.color[0] * 0.8, (m.color[1] + 0.2).min(1.0), m.color[2]];
            }
        }
        "probe_move" => {
            // The probe dragged by a few per cent of the box.
            let e = DVec3::from(volume.extent_um());
            let shift = e * DVec3::new(0.04, 0.025, 0.0);
            if let Some(p) = after.probe.as_mut() {
                p.a_um += shift;
                p.b_um = p.b_um.map(|b| b + shift);
            }
        }
        _ => {
            // A third of the width, in whole pixels.
            let dx = (0.33 * f64::from(after.camera.width)).round();
            after.camera.pan_x_px += dx;
        }
    }
    after
}

/// Measures every interaction on `volume` with `scene` (made ready by [`bench_scene`]). Each
/// run's times start at the edit and include the model update of its mode, the best of
/// `settings.repeat` like the runs: editing the old model (accelerated) or building the new
/// one from nothing (scratch; nothing for a camera change, whose model is the old one).
pub fn bench(
    volume: impl Into<Arc<Volume>>,
    scene: Scene,
    settings: &Settings,
) -> anyhow::Result<Report> {
    let volume: Arc<Volume> = volume.into();
    let scene = bench_scene(scene, &volume, settings.width, settings.height);
    let model = Model::new(
        Arc::clone(&volume),
        scene.clone(),
        settings.illum,
        Arc::new(Counters::default()),
    )
    .context("cannot prepare the scene")?;
    let mut before = Session::with_clock(
        Arc::new(model),
        &scene.camera,
        settings.interp,
        settings.options,
        Arc::clone(&settings.clock),
    )
    .context("cannot prepare the view")?;
    before.converge();
    let mut results = Vec::new();
    for (interaction, title) in INTERACTIONS {
        let after = after_scene(interaction, &scene, &volume);
        let (took, plan) = super::timing::best_of(settings.repeat, || {
            Ok(before.plan(after.clone(), settings.illum, settings.interp)?)
        })
        .with_context(|| format!("{interaction}: cannot prepare the new view"))?;
        let prepare_ms = super::timing::ms(took);
        let marked_px = plan.redraws.iter().find_map(|r| match r {
            Redraw::Invalidate(mask) => Some(mask.count()),
            Redraw::Translate { dx_px, dy_px } => {
                let (w, h) = (i64::from(settings.width), i64::from(settings.height));
                let kept = (w - dx_px.abs()).max(0) * (h - dy_px.abs()).max(0);
                usize::try_from(w * h - kept).ok()
            }
            _ => None,
        });
        let scratch_prepare_ms = scratch_prepare_ms(before.model(), &after, settings)
            .with_context(|| format!("{interaction}: cannot prepare the new view from scratch"))?;
        let (mut scratch, mut accelerated) = fastest_runs(&before, &plan, settings)?;
        for (run, offset) in [
            (&mut scratch, scratch_prepare_ms),
            (&mut accelerated, prepare_ms),
        ] {
            run.rows.iter_mut().for_each(|r| r.elapsed_ms += offset);
        }
        results.push(InteractionResult {
            interaction,
            title,
            prepare_ms,
            scratch_prepare_ms,
            marked_px,
            scratch,
            accelerated,
        });
    }
    Ok(Report {
        size: (settings.width, settings.height),
        results,
    })
}

/// The time to prepare `after` from nothing, ms (best of `settings.repeat`): a new model
/// when anything but the camera changed from `before`'s scene, and the renderer.
fn scratch_prepare_ms(
    before: &Arc<Model>,
    after: &Scene,
    settings: &Settings,
) -> anyhow::Result<f64> {
    let mut model_scene = after.clone();
    model_scene.camera = before.scene().camera;
    let camera_only = model_scene == *before.scene();
    let (took, _) = super::timing::best_of(settings.repeat, || {
        let model = if camera_only {
            Arc::clone(before)
        } else {
            Arc::new(Model::new(
                Arc::clone(before.volume()),
                after.clone(),
                settings.illum,
                Arc::new(Counters::default()),
            )?)
        };
        Ok(crate::render::Renderer::new(
            model,
            &after.camera,
            settings.interp,
        )?)
    })?;
    Ok(super::timing::ms(took))
}

/// `settings.repeat` runs of `plan` from scratch and accelerated, alternating so both meet
/// the same machine load; the fastest to converge of each mode, marked exact only when every
/// run of that mode was.
fn fastest_runs(before: &Session, plan: &Plan, settings: &Settings) -> anyhow::Result<(Run, Run)> {
    let mut best: [Option<Run>; 2] = [None, None];
    for _ in 0..settings.repeat.max(1) {
        for (slot, mode) in best.iter_mut().zip([Mode::Scratch, Mode::Accelerated]) {
            let mut run = measure::run_plan(before, plan, mode, settings.step)?;
            if let Some(old) = slot.take() {
                let exact = old.exact && run.exact;
                if old.converged_ms() <= run.converged_ms() {
                    run = old;
                }
                run.exact = exact;
            }
            *slot = Some(run);
        }
    }
    let [scratch, accelerated] = best;
    let empty = |mode| Run {
        mode,
        rows: Vec::new(),
        exact: false,
    };
    Ok((
        scratch.unwrap_or_else(|| empty(Mode::Scratch)),
        accelerated.unwrap_or_else(|| empty(Mode::Accelerated)),
    ))
}

/// Writes `refine.csv` and `refine.png` into `dir`, each atomically.
pub fn write_outputs(report: &Report, dir: &Path) -> anyhow::Result<()> {
    std::fs::create_dir_all(dir).with_context(|| format!("{}: cannot create", dir.display()))?;
    let csv_path = dir.join("refine.csv");
    super::write_atomic(&csv_path, report.csv().as_bytes())
        .with_context(|| csv_path.display().to_string())?;
    let png_path = dir.join("refine.png");
    let png = chart_png(report).with_context(|| format!("{}: cannot draw", png_path.display()))?;
    super::write_atomic(&png_path, &png).with_context(|| png_path.display().to_string())?;
    Ok(())
}

/// Chart size in pixels.
const CHART_PX: (u32, u32) = (1200, 900);

/// `refine.png`: a 2×2 grid, one panel per interaction, error (%, log axis) against time
/// (ms, model update included), from scratch and accelerated.
pub fn chart_png(report: &Report) -> anyhow::Result<Vec<u8>> {
    use super::chart::{Line, LinePanel, lines_png};
    let panels: Vec<LinePanel> = report
        .results
        .iter()
        .map(|r| LinePanel {
            caption: format!("{} — {:.1}× faster", r.title, r.speedup()),
            x_desc: "time since the edit, ms (model update included)".to_owned(),
            y_desc: "error vs final image, Eq. 1 % (log; 0 at 0.001)".to_owned(),
            lines: [&r.scratch, &r.accelerated]
                .into_iter()
                .map(|run| Line {
                    name: run.mode.name().to_owned(),
                    points: run
                        .rows
                        .iter()
                        .map(|row| (row.elapsed_ms, row.error_pct))
                        .collect(),
                })
                .collect(),
            x_log: false,
            y_error: true,
        })
        .collect();
    let title = format!(
        "Error against the final image vs time, {}×{} pixels (Fig. 11)",
        report.size.0, report.size.1
    );
    lines_png(&title, &panels, (2, 2), CHART_PX)
}
