//! `sfpview bench perf`: how fast the program answers on today's stacks (issue 9), stage by
//! stage, through the same code paths as the window: the loader's statistics and label
//! detection, the worker's model builds, refiner steps of the window's budget.
//!
//! Without PATH three deterministic scenes are generated and written as uncompressed ImageJ
//! TIFFs (so `load` reads a real file): **P1** the bundled sample at 512², **P2**
//! 512×512×64×2 uint16 at 768², **P3** 1024×1024×128×3 uint16 at 1024² ([`crate::synth`]).
//! Each scene runs in a child process of its own, so its peak memory is its own. The base
//! view is the peer benchmark's (VTK: elevation −55°, azimuth 20°, the whole box in view):
//! yaw 20°, pitch −55°, zoom 1; no table and no probe unless a stage says so.
//!
//! Stages (each the median of `--runs` runs, at least 3): `load`, `model`, `open_usable`,
//! `full_render`, `full_render_rate` (M channel-samples/s per thread in that render),
//! `memory_bandwidth` (GB/s of a parallel read of 256 MiB) and `bandwidth_rate` (the
//! channel-samples/s per thread that bandwidth feeds if no sample reuses another's bytes:
//! [`super::bandwidth`]),
//! `table_full_render`, `rotate_usable`, `rotate_converged`, `light_usable`,
//! `light_converged`, `window_usable`, `window_converged`, `probe_converged`, `peak_rss_mb`.
//! `peak_rss_mb` is measured apart, over a window-like sequence of edits ([`window_peak_mb`]).
//! "Usable" is the first moment the shown image is within [`USABLE_PCT`] (Eq. 1) of the
//! converged one; "converged" is exact. Measuring the error is not counted in the time.

use super::render::{IllumArg, InterpArg};
use crate::illumination::IllumOptions;
use crate::image_error::eq1_percent;
use crate::refine::{Budget, RefinerOptions, Session};
use crate::render::{BuildLimits, Counters, Model, Renderer, display_u8};
use crate::scene::{Camera, Scene, defaults};
use crate::viewing::Interp;
use crate::volume::{self, LoadOptions, Volume};
use anyhow::Context as _;
use clap::Args;
use glam::DVec3;
use std::fmt::Write as _;
use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::time::{Duration, Instant};

/// The window's refinement step budget (`app::worker::STEP_BUDGET`, which the core cannot
/// name): the bench steps the refiner exactly as the window does.
pub const WINDOW_STEP: Duration = Duration::from_millis(6);

/// The budget of one of the window's refiner steps.
fn window_budget() -> Budget {
    Budget::Micros(WINDOW_STEP.as_micros() as u64)
}

/// "Usable": the shown image within this Eq. 1 error of the converged one, %.
pub const USABLE_PCT: f64 = 1.5;

/// The CSV header of `perf.csv`.
pub const CSV_HEADER: &str = "scene,stage,value,unit";

/// The line a measuring child prints with the size of its stack's samples.
const STACK_BYTES_LINE: &str = "# stack bytes";

/// The CLI name of an `--illum` value.
fn arg_name(arg: IllumArg) -> String {
    use clap::ValueEnum as _;
    arg.to_possible_value()
        .map_or_else(String::new, |v| v.get_name().to_owned())
}

/// Arguments of `sfpview bench perf`.
#[derive(Debug, Args)]
pub struct PerfArgs {
    /// A stack to measure (TIFF file or folder); without it the scenes P1, P2, P3 are
    /// generated.
    #[arg(conflicts_with_all = ["sample", "scenes"])]
    pub path: Option<PathBuf>,
    /// Measure the bundled sample only (scene P1).
    #[arg(long, conflicts_with = "scenes")]
    pub sample: bool,
    /// The generated scenes to measure, comma-separated (P1, P2, P3).
    #[arg(long, value_delimiter = ',')]
    pub scenes: Option<Vec<String>>,
    /// View width, pixels (default: the scene's, 768 for a PATH).
    #[arg(long)]
    pub width: Option<u32>,
    /// View height, pixels (default: the scene's, 768 for a PATH).
    #[arg(long)]
    pub height: Option<u32>,
    /// Runs of each stage; the median is reported (at least 3).
    #[arg(long, default_value_t = 3)]
    pub runs: u32,
    /// Sampling along view rays.
    #[arg(long, value_enum, default_value_t = InterpArg::Bilinear)]
    pub interp: InterpArg,
    /// How light fields are computed.
    #[arg(long, value_enum, default_value_t = IllumArg::Template)]
    pub illum: IllumArg,
    /// Only these stages, comma-separated (default: every stage).
    #[arg(long, value_delimiter = ',')]
    pub stages: Option<Vec<String>>,
    /// Folder for perf.csv and the generated stacks (created when missing).
    #[arg(long)]
    pub out_dir: PathBuf,
    /// Measure this one file in this process and print its CSV rows (what each child runs).
    #[arg(long, hide = true, requires = "path")]
    pub child_scene: Option<String>,
}

/// A scene the bench generates.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct GeneratedScene {
    /// `P1`, `P2` or `P3`.
    pub name: &'static str,
    /// The stack's voxels and channels (P1: the bundled sample's).
    pub dims: [usize; 3],
    /// Channels.
    pub channels: usize,
    /// The default view size, pixels.
    pub view_px: u32,
}

/// The three scenes of issue 9.
pub const SCENES: [GeneratedScene; 3] = [
    GeneratedScene {
        name: "P1",
        dims: crate::sample::DIMS,
        channels: 2,
        view_px: 512,
    },
    GeneratedScene {
        name: "P2",
        dims: [512, 512, 64],
        channels: 2,
        view_px: 768,
    },
    GeneratedScene {
        name: "P3",
        dims: [1024, 1024, 128],
        channels: 3,
        view_px: 1024,
    },
];

impl GeneratedScene {
    /// The scene's volume.
    pub fn volume(&self) -> Volume {
        if self.name == "P1" {
            crate::sample::bundled()
        } else {
            crate::synth::stack(self.dims, self.channels)
        }
    }

    /// Where the scene's stack is kept in `dir` (the generator's version in the name, so
    /// a changed generator never reuses an old file).
    fn path(&self, dir: &Path) -> PathBuf {
        let [x, y, z] = self.dims;
        dir.join(format!(
            "{}_{x}x{y}x{z}x{}_u16_v1.tif",
            self.name, self.channels
        ))
    }
}

/// One measured figure.
#[derive(Clone, Debug, PartialEq)]
pub struct Row {
    /// The scene name.
    pub scene: String,
    /// The stage.
    pub stage: &'static str,
    /// The value (median of the runs).
    pub value: f64,
    /// `ms` or `MB`.
    pub unit: &'static str,
}

impl Row {
    /// The CSV line (no newline).
    pub fn csv(&self) -> String {
        format!(
            "{},{},{:.3},{}",
            self.scene, self.stage, self.value, self.unit
        )
    }

    /// Parses a CSV line written by [`Self::csv`].
    fn parse(line: &str) -> Option<Self> {
        let mut it = line.split(',');
        let scene = it.next()?.to_owned();
        let stage_name = it.next()?;
        let stage = STAGES.iter().find(|s| **s == stage_name)?;
        let value = it.next()?.parse().ok()?;
        let unit = match it.next()? {
            "ms" => "ms",
            "MB" => "MB",
            RATE_UNIT => RATE_UNIT,
            BANDWIDTH_UNIT => BANDWIDTH_UNIT,
            _ => return None,
        };
        Some(Self {
            scene,
            stage,
            value,
            unit,
        })
    }
}

/// Every stage, in the CSV's order.
pub const STAGES: [&str; 16] = [
    "load",
    "model",
    "open_usable",
    "full_render",
    "full_render_rate",
    "memory_bandwidth",
    "bandwidth_rate",
    "table_full_render",
    "rotate_usable",
    "rotate_converged",
    "light_usable",
    "light_converged",
    "window_usable",
    "window_converged",
    "probe_converged",
    "peak_rss_mb",
];

/// The unit of `full_render_rate`: millions of channel-samples (a density sample of one
/// channel) per second per rayon thread, in the plain render of a new view.
const RATE_UNIT: &str = "M/s/core";

/// The unit of `memory_bandwidth`: 10⁹ bytes per second.
const BANDWIDTH_UNIT: &str = "GB/s";

/// Is `stage` a rate, whose target is a least value (the others' are a most)?
fn is_rate(stage: &str) -> bool {
    stage.ends_with("_rate")
}

/// Issue 9's targets: `(scene, stage, at most)` in ms or MB, or at least for a rate
/// ([`is_rate`]); `table_full_render`'s is a
/// factor of the scene's `full_render`, peak memory a factor of the stack's bytes (both
/// resolved in [`target_of`]).
const TARGETS: &[(&str, &str, f64)] = &[
    ("P1", "rotate_usable", 10.0),
    ("P1", "rotate_converged", 60.0),
    ("P1", "light_usable", 20.0),
    ("P1", "probe_converged", 10.0),
    ("P1", "open_usable", 50.0),
    ("P2", "rotate_usable", 60.0),
    ("P2", "rotate_converged", 190.0),
    ("P2", "full_render", 150.0),
    ("P2", "full_render_rate", 150.0),
    ("P2", "table_full_render", 1.25),
    ("P2", "light_usable", 100.0),
    ("P2", "light_converged", 500.0),
    ("P2", "window_usable", 100.0),
    ("P2", "window_converged", 500.0),
    ("P2", "probe_converged", 40.0),
    ("P2", "load", 60.0),
    ("P2", "model", 300.0),
    ("P2", "open_usable", 300.0),
    ("P2", "peak_rss_mb", 2.5),
    ("P3", "rotate_usable", 150.0),
    ("P3", "rotate_converged", 1500.0),
    ("P3", "light_usable", 300.0),
    ("P3", "load", 600.0),
    ("P3", "model", 3000.0),
    ("P3", "open_usable", 2000.0),
    ("P3", "peak_rss_mb", 2.5),
];

/// The target of `row` in its own unit, given the scene's other rows and stack size.
fn target_of(row: &Row, rows: &[Row], stack_mb: Option<f64>) -> Option<f64> {
    let &(_, _, t) = TARGETS
        .iter()
        .find(|(s, st, _)| *s == row.scene && *st == row.stage)?;
    match row.stage {
        "table_full_render" => rows
            .iter()
            .find(|r| r.scene == row.scene && r.stage == "full_render")
            .map(|r| t * r.value),
        "peak_rss_mb" => stack_mb.map(|mb| t * mb),
        _ => Some(t),
    }
}

/// Run `sfpview bench perf`.
pub fn run(args: &PerfArgs) -> anyhow::Result<()> {
    let runs = args.runs.max(3);
    if let (Some(name), Some(path)) = (&args.child_scene, &args.path) {
        let size = (args.width.unwrap_or(768), args.height.unwrap_or(768));
        let (rows, stack_bytes) = measure(name, path, size, runs, args)?;
        for row in rows {
            println!("{}", row.csv());
        }
        println!("{STACK_BYTES_LINE} {stack_bytes}");
        return Ok(());
    }
    std::fs::create_dir_all(&args.out_dir)
        .with_context(|| format!("{}: cannot create the folder", args.out_dir.display()))?;
    // (scene name, file, view size, stack bytes) of each scene to measure.
    let mut jobs = Vec::new();
    match &args.path {
        Some(path) => {
            let name = path
                .file_stem()
                .map_or_else(|| "stack".to_owned(), |s| s.to_string_lossy().into_owned());
            let size = (args.width.unwrap_or(768), args.height.unwrap_or(768));
            jobs.push((name, path.clone(), size));
        }
        None => {
            for scene in selected_scenes(args)? {
                let path = scene.path(&args.out_dir);
                if !path.exists() {
                    eprintln_status(&format!("writing {}", path.display()));
                    write_imagej(&scene.volume(), &path)?;
                }
                let size = (
                    args.width.unwrap_or(scene.view_px),
                    args.height.unwrap_or(scene.view_px),
                );
                jobs.push((scene.name.to_owned(), path, size));
            }
        }
    }
    let exe = std::env::current_exe().context("cannot find the sfpview binary")?;
    let mut rows = Vec::new();
    let mut stack_mb = Vec::new();
    for (name, path, (w, h)) in &jobs {
        eprintln_status(&format!("measuring {name} ({}) at {w}×{h}", path.display()));
        let output = std::process::Command::new(&exe)
            .arg("bench")
            .arg("perf")
            .arg(path)
            .args(["--child-scene", name])
            .args(["--width", &w.to_string(), "--height", &h.to_string()])
            .args(["--runs", &runs.to_string()])
            .args(
                args.stages
                    .as_ref()
                    .map(|s| vec!["--stages".to_owned(), s.join(",")])
                    .unwrap_or_default(),
            )
            .args(["--interp", Interp::from(args.interp).name()])
            .args(["--illum", &arg_name(args.illum)])
            .arg("--out-dir")
            .arg(&args.out_dir)
            .stderr(std::process::Stdio::inherit())
            .output()
            .context("cannot run the measuring process")?;
        if !output.status.success() {
            anyhow::bail!("{name}: the measuring process failed ({})", output.status);
        }
        let text = String::from_utf8_lossy(&output.stdout);
        rows.extend(text.lines().filter_map(Row::parse));
        if let Some(bytes) = text
            .lines()
            .find_map(|l| l.strip_prefix(STACK_BYTES_LINE)?.trim().parse::<f64>().ok())
        {
            stack_mb.push((name.clone(), bytes / 1e6));
        }
    }
    let mut csv = String::from(CSV_HEADER);
    csv.push('\n');
    for row in &rows {
        csv.push_str(&row.csv());
        csv.push('\n');
    }
    super::write_atomic(&args.out_dir.join("perf.csv"), csv.as_bytes())?;
    print!("{}", table(&rows, &stack_mb));
    Ok(())
}

/// The generated scenes `--scenes` names (all three by default; `--sample`: P1).
fn selected_scenes(args: &PerfArgs) -> anyhow::Result<Vec<GeneratedScene>> {
    if args.sample {
        return Ok(vec![SCENES[0]]);
    }
    let Some(names) = &args.scenes else {
        return Ok(SCENES.to_vec());
    };
    names
        .iter()
        .map(|n| {
            SCENES
                .iter()
                .find(|s| s.name.eq_ignore_ascii_case(n.trim()))
                .copied()
                .with_context(|| format!("--scenes: unknown scene {n:?} (P1, P2 or P3)"))
        })
        .collect()
}

/// A progress line on stderr (the bench's stdout is the table).
#[expect(clippy::print_stderr)] // Progress of a long benchmark, for the person running it.
fn eprintln_status(line: &str) {
    eprintln!("bench perf: {line}");
}

/// The printed table: every figure with its target, where issue 9 sets one.
pub fn table(rows: &[Row], stack_mb: &[(String, f64)]) -> String {
    let mut out = String::new();
    let _ = writeln!(
        out,
        "{:<8} {:<20} {:>18} {:>20}  ",
        "scene", "stage", "value", "target"
    );
    for row in rows {
        let mb = stack_mb.iter().find(|(s, _)| *s == row.scene).map(|s| s.1);
        let target = target_of(row, rows, mb);
        let rate = is_rate(row.stage);
        let verdict = match target {
            Some(t) if (rate && row.value >= t) || (!rate && row.value <= t) => "met",
            Some(_) => "MISSED",
            None => "",
        };
        let sign = if rate { "≥" } else { "≤" };
        let target = target.map_or_else(String::new, |t| format!("{sign} {t:.1} {}", row.unit));
        let _ = writeln!(
            out,
            "{:<8} {:<20} {:>9.1} {:<8} {:>20}  {verdict}",
            row.scene, row.stage, row.value, row.unit, target
        );
    }
    for (scene, mb) in stack_mb {
        let _ = writeln!(out, "{scene}: the stack holds {mb:.1} MB");
    }
    out
}

/// Write `volume` as an uncompressed ImageJ hyperstack (uint16 channels only).
pub fn write_imagej(volume: &Volume, path: &Path) -> anyhow::Result<()> {
    use tiff::encoder::{TiffEncoder, colortype};
    use tiff::tags::Tag;
    let [nx, ny, nz] = volume.dims;
    let planes: Vec<&[u16]> = volume
        .channels
        .iter()
        .map(|c| match &c.data {
            volume::ChannelData::U16(v) => Ok(v.as_slice()),
            _ => Err(anyhow::anyhow!("only uint16 stacks are written")),
        })
        .collect::<anyhow::Result<_>>()?;
    let nc = planes.len();
    let [sx, sy, sz] = volume.spacing_um();
    let desc = format!(
        "ImageJ=1.54f\nimages={}\nchannels={nc}\nslices={nz}\nhyperstack=true\nmode=composite\nunit=micron\nspacing={sz}\n",
        nc * nz
    );
    let mut bytes = Vec::new();
    {
        let mut enc = TiffEncoder::new(std::io::Cursor::new(&mut bytes))?;
        for z in 0..nz {
            for (c, data) in planes.iter().enumerate() {
                let mut img = enc.new_image::<colortype::Gray16>(nx as u32, ny as u32)?;
                if z == 0 && c == 0 {
                    img.encoder()
                        .write_tag(Tag::ImageDescription, desc.as_str())?;
                }
                // ImageJ: pixels per unit (µm), no resolution unit.
                let per_um = |s: f64| tiff::encoder::Rational {
                    n: (1e6 / s).round() as u32,
                    d: 1_000_000,
                };
                img.resolution_unit(tiff::tags::ResolutionUnit::None);
                img.x_resolution(per_um(sx));
                img.y_resolution(per_um(sy));
                img.write_data(&data[z * nx * ny..(z + 1) * nx * ny])?;
            }
        }
    }
    super::write_atomic(path, &bytes)
}

/// The bench's scene on `volume`: the default scene through the peer's view.
fn base_scene(volume: &Volume, (width, height): (u32, u32)) -> Scene {
    let mut scene = defaults::default_scene(volume);
    scene.camera = Camera {
        yaw_deg: 20.0,
        pitch_deg: -55.0,
        zoom: 1.0,
        pan_x_px: 0.0,
        pan_y_px: 0.0,
        width,
        height,
    };
    scene
}

/// The median of `values` (0 when empty).
fn median(mut values: Vec<f64>) -> f64 {
    values.sort_by(f64::total_cmp);
    values.get(values.len() / 2).copied().unwrap_or(0.0)
}

/// Milliseconds of a duration.
fn ms(d: Duration) -> f64 {
    d.as_secs_f64() * 1e3
}

/// What the window's loader does: the file to a volume, with statistics and label detection.
fn load_as_window(path: &Path) -> anyhow::Result<Volume> {
    let options = LoadOptions::default();
    let volume = volume::load(path, &options).with_context(|| path.display().to_string())?;
    let stats = volume::stats::volume_stats(&volume);
    let labels = volume::stats::label_candidates(&volume);
    std::hint::black_box((stats, labels));
    Ok(volume)
}

/// A session at `scene`'s view, converged in the window's steps (so its timed schedule is
/// tuned as the window's is when the next edit comes).
fn converged_session(model: Arc<Model>, scene: &Scene, interp: Interp) -> anyhow::Result<Session> {
    let mut s = Session::new(model, &scene.camera, interp, RefinerOptions::default())?;
    let budget = window_budget();
    while !s.step(budget).done {}
    Ok(s)
}

/// Steps `session` with the window's budget until its image is exact, timing only the
/// steps. Returns `(usable, converged)`: when the image first came within [`USABLE_PCT`]
/// of `exact` and when it was done, each counted from `start_offset` (time already spent).
fn refine_timed(
    session: &mut Session,
    exact: &[u8],
    start_offset: Duration,
) -> (Duration, Duration) {
    let budget = window_budget();
    let mut spent = start_offset;
    let mut usable = None;
    loop {
        let t = Instant::now();
        let progress = session.step(budget);
        spent += t.elapsed();

        if usable.is_none() {
            let shown: Vec<u8> = session
                .refiner()
                .linear()
                .iter()
                .flat_map(|p| p.map(display_u8))
                .collect();
            if eq1_percent(&shown, exact) <= USABLE_PCT {
                usable = Some(spent);
            }
        }
        if progress.done {
            return (usable.unwrap_or(spent), spent);
        }
    }
}

/// The plain render of `scene`'s view of `model`, 8-bit.
fn exact_image(model: &Arc<Model>, scene: &Scene, interp: Interp) -> anyhow::Result<Vec<u8>> {
    Ok(Renderer::new(Arc::clone(model), &scene.camera, interp)?
        .render_image()?
        .to_rgb8())
}

/// The light direction of `scene` turned by `deg` about the volume's y axis.
fn turned_light(scene: &Scene, deg: f64) -> DVec3 {
    let (s, c) = deg.to_radians().sin_cos();
    let d = scene.light.direction;
    DVec3::new(c * d.x + s * d.z, d.y, -s * d.x + c * d.z)
}

/// One interaction from a converged view: `edit` makes the new scene; the time runs from
/// the plan (model update included) to the usable and the exact image. `(usable, converged)`
/// medians over `runs`, ms.
fn interaction(
    base: &Arc<Model>,
    scene: &Scene,
    ctx: &Ctx,
    edit: impl Fn(&Scene) -> Scene,
) -> anyhow::Result<(f64, f64)> {
    let new_scene = edit(scene);
    let exact = {
        let model = Arc::new(Model::new(
            Arc::clone(base.volume()),
            new_scene.clone(),
            ctx.illum,
            Arc::new(Counters::default()),
        )?);
        exact_image(&model, &new_scene, ctx.interp)?
    };
    let (mut usable, mut converged) = (Vec::new(), Vec::new());
    for _ in 0..ctx.runs {
        let mut session = converged_session(Arc::clone(base), scene, ctx.interp)?;
        let t = Instant::now();
        let plan = session.plan(new_scene.clone(), ctx.illum, ctx.interp)?;
        session.commit(plan);
        let (u, c) = refine_timed(&mut session, &exact, t.elapsed());
        usable.push(ms(u));
        converged.push(ms(c));
    }
    Ok((median(usable), median(converged)))
}

/// What every stage shares.
struct Ctx {
    runs: u32,
    interp: Interp,
    illum: IllumOptions,
}

/// The stages asked for and the rows measured so far, for one scene.
struct Stages<'a> {
    scene: &'a str,
    wanted: Option<&'a [String]>,
    rows: Vec<Row>,
}

impl Stages<'_> {
    /// Is any of `stages` asked for?
    fn want(&self, stages: &[&str]) -> bool {
        self.wanted
            .is_none_or(|w| stages.iter().any(|s| w.iter().any(|x| x == s)))
    }

    /// Records `stage`.
    fn push(&mut self, stage: &'static str, value: f64, unit: &'static str) {
        self.rows.push(Row {
            scene: self.scene.to_owned(),
            stage,
            value,
            unit,
        });
    }
}

/// Every stage on one file, in this process: the rows and the stack's bytes.
fn measure(
    name: &str,
    path: &Path,
    size: (u32, u32),
    runs: u32,
    args: &PerfArgs,
) -> anyhow::Result<(Vec<Row>, usize)> {
    let ctx = Ctx {
        runs,
        interp: args.interp.into(),
        illum: IllumOptions {
            method: args.illum.into(),
            ..IllumOptions::default()
        },
    };
    let mut st = Stages {
        scene: name,
        wanted: args.stages.as_deref(),
        rows: Vec::new(),
    };
    // Load, as the window's loader does (once at least: the other stages need the volume).
    let (load_ms, volume) = timed(if st.want(&["load"]) { runs } else { 1 }, || {
        load_as_window(path)
    })?;
    if st.want(&["load"]) {
        st.push("load", load_ms, "ms");
    }
    let volume = Arc::new(volume);
    let scene = base_scene(&volume, size);
    // The model: windows from the histograms, densities, light.
    let (model_ms, model) = timed(if st.want(&["model"]) { runs } else { 1 }, || {
        build(&volume, &base_scene(&volume, size), &ctx)
    })?;
    if st.want(&["model"]) {
        st.push("model", model_ms, "ms");
    }
    let model = Arc::new(model);
    if st.want(&["open_usable"]) {
        st.push("open_usable", open_usable(path, size, &model, &ctx)?, "ms");
    }
    renders(&mut st, &model, &scene, &ctx)?;
    interactions(&mut st, &model, &scene, &ctx)?;
    let stack_bytes = volume
        .channels
        .iter()
        .map(|c| c.data.sample_type().bytes() * volume.voxel_count())
        .sum();
    // The window holds one stack: the measured sequence loads its own.
    drop(model);
    drop(volume);
    if st.want(&["peak_rss_mb"]) {
        st.push("peak_rss_mb", window_peak_mb(path, size, &ctx)?, "MB");
    }
    Ok((st.rows, stack_bytes))
}

/// The median time of `runs` calls of `f` (at least one), ms, and the last result.
fn timed<T>(runs: u32, mut f: impl FnMut() -> anyhow::Result<T>) -> anyhow::Result<(f64, T)> {
    let mut times = Vec::new();
    let mut last = None;
    for _ in 0..runs.max(1) {
        let t = Instant::now();
        last = Some(f()?);
        times.push(ms(t.elapsed()));
    }
    Ok((median(times), last.context("no run")?))
}

/// The model of `scene` on `volume`, as the window's worker builds it.
fn build(volume: &Arc<Volume>, scene: &Scene, ctx: &Ctx) -> anyhow::Result<Model> {
    Ok(Model::new(
        Arc::clone(volume),
        scene.clone(),
        ctx.illum,
        Arc::new(Counters::default()),
    )?)
}

/// From the file to a usable first image, as the window opens it: the median, ms.
fn open_usable(
    path: &Path,
    size: (u32, u32),
    model: &Arc<Model>,
    ctx: &Ctx,
) -> anyhow::Result<f64> {
    let exact = exact_image(model, model.scene(), ctx.interp)?;
    let mut times = Vec::new();
    for _ in 0..ctx.runs {
        let t = Instant::now();
        let v = Arc::new(load_as_window(path)?);
        let s = base_scene(&v, size);
        let mut session = Session::open(
            v,
            s,
            ctx.illum,
            ctx.interp,
            RefinerOptions::default(),
            BuildLimits::program(),
        )?;
        let (usable, _) = refine_timed(&mut session, &exact, t.elapsed());
        times.push(ms(usable));
    }
    Ok(median(times))
}

/// The plain render of a new view (light cached), without and with the table, and beside
/// its samples per second what the memory's bandwidth would feed (in the CSV's order).
fn renders(
    st: &mut Stages<'_>,
    model: &Arc<Model>,
    scene: &Scene,
    ctx: &Ctx,
) -> anyhow::Result<()> {
    let mut rotated = scene.clone();
    rotated.camera.yaw_deg += 10.0;
    // The median time of a render, and the density samples one render takes.
    let full = |model: &Arc<Model>| -> anyhow::Result<(f64, u64)> {
        let mut times = Vec::new();
        let mut samples = 0;
        for _ in 0..ctx.runs {
            let renderer = Renderer::new(Arc::clone(model), &rotated.camera, ctx.interp)?;
            let before = model.counters().snapshot().samples;
            let t = Instant::now();
            std::hint::black_box(renderer.render_image()?);
            times.push(ms(t.elapsed()));
            samples = model.counters().snapshot().samples - before;
        }
        Ok((median(times), samples))
    };
    if st.want(&["full_render", "full_render_rate"]) {
        let (took_ms, samples) = full(model)?;
        st.push("full_render", took_ms, "ms");
        // Every view sample reads every channel; the work is spread over rayon's threads.
        let channels = model.volume().channels.len().max(1) as f64;
        let cores = rayon::current_num_threads().max(1) as f64;
        let rate = samples as f64 * channels / (took_ms * 1e-3) / cores / 1e6;
        st.push("full_render_rate", rate, RATE_UNIT);
    }
    if st.want(&["memory_bandwidth", "bandwidth_rate"]) {
        let gb_per_s = super::bandwidth::read_gb_per_s(ctx.runs)?;
        st.push("memory_bandwidth", gb_per_s, BANDWIDTH_UNIT);
        let volume = model.volume();
        let raw_bytes = volume
            .channels
            .first()
            .map_or(1, |c| c.data.sample_type().bytes());
        let bytes = super::bandwidth::bytes_per_channel_sample(
            ctx.interp,
            raw_bytes,
            volume.channels.len(),
        );
        let threads = rayon::current_num_threads();
        let fed = super::bandwidth::fed_rate(gb_per_s, bytes, threads);
        st.push("bandwidth_rate", fed, RATE_UNIT);
    }
    if st.want(&["table_full_render"]) {
        let mut with_table = scene.clone();
        with_table.table = Some(defaults::default_table(model.volume().extent_um()));
        let table_model = Arc::new(build(model.volume(), &with_table, ctx)?);
        st.push("table_full_render", full(&table_model)?.0, "ms");
    }
    Ok(())
}

/// The interactions from a converged view: rotation, light, window, probe move.
fn interactions(
    st: &mut Stages<'_>,
    model: &Arc<Model>,
    scene: &Scene,
    ctx: &Ctx,
) -> anyhow::Result<()> {
    if st.want(&["rotate_usable", "rotate_converged"]) {
        let (u, c) = interaction(model, scene, ctx, |s| {
            let mut s = s.clone();
            s.camera.yaw_deg += 10.0;
            s
        })?;
        st.push("rotate_usable", u, "ms");
        st.push("rotate_converged", c, "ms");
    }
    if st.want(&["light_usable", "light_converged"]) {
        let (u, c) = interaction(model, scene, ctx, |s| {
            let mut s = s.clone();
            s.light.direction = turned_light(&s, 10.0);
            s
        })?;
        st.push("light_usable", u, "ms");
        st.push("light_converged", c, "ms");
    }
    if st.want(&["window_usable", "window_converged"]) {
        let (u, c) = interaction(model, scene, ctx, |s| {
            let mut s = s.clone();
            if let Some(ch) = s.channels.first_mut() {
                let [lo, hi] = ch.window;
                ch.window = [lo, lo + 0.8 * (hi - lo)];
            }
            s
        })?;
        st.push("window_usable", u, "ms");
        st.push("window_converged", c, "ms");
    }
    if st.want(&["probe_converged"]) {
        // A probe added, then moved by 5 voxels along x.
        let mut with_probe = scene.clone();
        with_probe.probe = Some(defaults::default_probe(model.volume()));
        let probe_model = Arc::new(build(model.volume(), &with_probe, ctx)?);
        let step_um = 5.0 * model.volume().spacing_um()[0];
        let (_, c) = interaction(&probe_model, &with_probe, ctx, |s| {
            let mut s = s.clone();
            if let Some(p) = s.probe.as_mut() {
                p.a_um.x += step_um;
                if let Some(b) = p.b_um.as_mut() {
                    b.x += step_um;
                }
            }
            s
        })?;
        st.push("probe_converged", c, "ms");
    }
    Ok(())
}

/// The peak memory of what the window holds for this stack: the high-water mark of the
/// resident set is reset (Linux: `5` into `/proc/self/clear_refs`), then the stack is opened
/// and shown as the window does — loaded, modelled, refined to the exact image, then turned,
/// relit, rewindowed and given a probe, each edit planned next to the model it replaces and
/// refined to the end. MB.
fn window_peak_mb(path: &Path, size: (u32, u32), ctx: &Ctx) -> anyhow::Result<f64> {
    // Where the reset is not possible the figure includes the earlier stages: an upper bound.
    let _ = std::fs::write("/proc/self/clear_refs", "5");
    let volume = Arc::new(load_as_window(path)?);
    let scene = base_scene(&volume, size);
    let model = Model::new(
        Arc::clone(&volume),
        scene.clone(),
        ctx.illum,
        Arc::new(Counters::default()),
    )?;
    let mut session = converged_session(Arc::new(model), &scene, ctx.interp)?;
    let mut next = scene;
    for edit in 0..4 {
        match edit {
            0 => next.camera.yaw_deg += 10.0,
            1 => next.light.direction = turned_light(&next, 10.0),
            2 => {
                if let Some(ch) = next.channels.first_mut() {
                    ch.window[1] = ch.window[0] + 0.8 * (ch.window[1] - ch.window[0]);
                }
            }
            _ => next.probe = Some(defaults::default_probe(&volume)),
        }
        let plan = session.plan(next.clone(), ctx.illum, ctx.interp)?;
        session.commit(plan);
        session.converge();
    }
    drop(session);
    Ok(peak_rss_mb())
}

/// This process's peak resident memory, MB (0 where the system does not say).
fn peak_rss_mb() -> f64 {
    // VmHWM: the high-water mark of the resident set.
    std::fs::read_to_string("/proc/self/status")
        .ok()
        .and_then(|s| {
            s.lines()
                .find(|l| l.starts_with("VmHWM:"))
                .and_then(|l| l.split_whitespace().nth(1)?.parse::<f64>().ok())
        })
        .map_or(0.0, |kib| kib * 1024.0 / 1e6)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn rows_round_trip_through_csv() {
        let row = Row {
            scene: "P2".to_owned(),
            stage: "rotate_usable",
            value: 12.5,
            unit: "ms",
        };
        assert_eq!(Row::parse(&row.csv()), Some(row));
        assert_eq!(Row::parse("P2,no_such_stage,1,ms"), None);
        assert_eq!(Row::parse("P2,load,1,s"), None);
    }

    #[test]
    fn targets_resolve_factors_against_the_scene() {
        let full = Row {
            scene: "P2".to_owned(),
            stage: "full_render",
            value: 100.0,
            unit: "ms",
        };
        let table = Row {
            stage: "table_full_render",
            value: 130.0,
            ..full.clone()
        };
        let rss = Row {
            stage: "peak_rss_mb",
            value: 100.0,
            unit: "MB",
            ..full.clone()
        };
        let rows = vec![full.clone(), table.clone()];
        assert_eq!(target_of(&table, &rows, None), Some(125.0));
        assert_eq!(target_of(&rss, &rows, Some(67.1)), Some(2.5 * 67.1));
        assert_eq!(target_of(&full, &rows, None), Some(150.0));
        let text = table_text(&rows);
        assert!(text.contains("MISSED"), "{text}");
        // A rate's target is a least value: 160 meets ≥ 150, 140 misses it.
        let rate = |value| Row {
            stage: "full_render_rate",
            value,
            unit: RATE_UNIT,
            ..full.clone()
        };
        assert_eq!(Row::parse(&rate(160.0).csv()), Some(rate(160.0)));
        let met = table_text(&[rate(160.0)]);
        assert!(met.contains("≥ 150.0") && met.contains("met"), "{met}");
        assert!(table_text(&[rate(140.0)]).contains("MISSED"));
    }

    fn table_text(rows: &[Row]) -> String {
        table(rows, &[("P2".to_owned(), 67.1)])
    }
}
