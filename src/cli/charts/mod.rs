//! `sfpview bench charts [PATH | --sample] [--quick] [--only PART,…] --out-dir DIR`: every speed/accuracy CSV
//! and chart in one run (issue 12 §2).
//!
//! | file | what |
//! |---|---|
//! | `interp.csv` / `.png` | every viewing method × zoom × view (oblique, along x, along z, grazing) ([`interp`]) |
//! | `illum.csv` / `.png` | template rays at hit density ρ × light-buffer reduction r, layer, back ([`illum`]) |
//! | `refine.csv` / `.png` | the four interactions of the refiner, model update included ([`refine`]) |
//! | `scaling.csv` / `.png` | illumination, full view and first response against volume and view size ([`scaling`]) |
//! | `table1.csv` / `.md` | the paper's Table 1: each technique against the one it replaces ([`table1`]) |
//!
//! Errors are Eq. 1 (SPEC §5) — the mean — and the 99th-percentile pixel error, against the
//! reference: `--interp reference --illum back` of the same scene and view. Everything is
//! measured through the renderer's public API (`render::{Model, Renderer}`,
//! `refine::Session`), so the bench measures whatever the renderer is.

pub mod illum;
pub mod interp;
pub mod refine;
pub mod scaling;
pub mod table1;

use super::VolumeSource;
use super::timing::{best_of, ms};
use crate::illumination::{IllumMethod, IllumOptions};
use crate::render::{Counters, Model};
use crate::scene::Scene;
use crate::volume::Volume;
use anyhow::Context as _;
use clap::Args;
use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::time::Instant;

/// Arguments of `sfpview bench charts`.
#[derive(Debug, Args)]
pub struct ChartsArgs {
    #[command(flatten)]
    pub source: VolumeSource,
    /// Every sweep's dials on small views and volumes, one run per measurement: the whole set
    /// in about two minutes on the sample on two quiet cores (for CI and a first look; the
    /// full run, what README shows, takes about half an hour on two busy cores).
    #[arg(long)]
    pub quick: bool,
    /// Folder for the CSV files, the charts and table1.md (created when missing).
    #[arg(long)]
    pub out_dir: PathBuf,
    /// Only these parts, comma-separated (every part when absent): the files of the others
    /// are left as they are. `table1` reads the refinement's figures, so it runs `refine`
    /// too.
    #[arg(long, value_enum, value_delimiter = ',')]
    pub only: Vec<Part>,
}

/// A part of the bench: the files it writes.
#[derive(Clone, Copy, Debug, PartialEq, Eq, clap::ValueEnum)]
pub enum Part {
    /// `interp.csv` / `.png`.
    Interp,
    /// `illum.csv` / `.png`.
    Illum,
    /// `refine.csv` / `.png`.
    Refine,
    /// `scaling.csv` / `.png`.
    Scaling,
    /// `table1.csv` / `.md`.
    Table1,
}

impl Part {
    /// Every part, in the order they run.
    pub const ALL: [Self; 5] = [
        Self::Interp,
        Self::Illum,
        Self::Refine,
        Self::Scaling,
        Self::Table1,
    ];
}

/// What one run measures: view sizes, the sweeps and the repetitions.
#[derive(Clone, Debug, PartialEq)]
pub struct Sweep {
    /// View side of the illum and Table 1 views, pixels.
    pub view_px: u32,
    /// View side of the interp sweep, pixels: smaller than `view_px` in the full run, since
    /// each of its 20 views needs its own reference image, and the reference integrates the
    /// light back from every sample point (at zoom 16 a pixel's ray meets the volume along
    /// its whole length).
    pub interp_px: u32,
    /// The zooms of interp.csv.
    pub zooms: Vec<f64>,
    /// Timed runs per measurement (the best is kept; fewer once one takes 5 s).
    pub runs: u32,
    /// Hit densities ρ of illum.csv.
    pub rhos: Vec<u32>,
    /// Light-buffer reductions r of illum.csv.
    pub reduces: Vec<u32>,
    /// View side of the refinement bench, pixels.
    pub refine_px: u32,
    /// Runs per interaction and mode of the refinement bench.
    pub refine_repeat: u32,
    /// Volume sides `n` (n³ voxels) of the scaling sweep.
    pub scaling_n: Vec<usize>,
    /// The view side of the volume sweep, pixels (one of `scaling_views`).
    pub scaling_view_px: u32,
    /// View sides of the view sweep, pixels.
    pub scaling_views: Vec<u32>,
    /// The volume side of the view sweep (one of `scaling_n`).
    pub scaling_view_n: usize,
}

impl Sweep {
    /// The full run: the sweeps, best of 3.
    pub fn full() -> Self {
        Self {
            view_px: 256,
            interp_px: 128,
            zooms: vec![1.0, 2.0, 4.0, 8.0, 16.0],
            runs: 3,
            rhos: vec![1, 2, 4, 8],
            reduces: vec![1, 2, 4],
            refine_px: 512,
            refine_repeat: 3,
            scaling_n: vec![32, 64, 128, 256],
            scaling_view_px: 256,
            scaling_views: vec![128, 256, 512, 1024],
            scaling_view_n: 128,
        }
    }

    /// `--quick`: every sweep's dials, on small views and volumes, one run each.
    pub fn quick() -> Self {
        Self {
            view_px: 64,
            interp_px: 64,
            runs: 1,
            refine_px: 128,
            refine_repeat: 1,
            scaling_n: vec![32, 48, 64, 96],
            scaling_view_px: 128,
            scaling_views: vec![128, 256, 512],
            scaling_view_n: 64,
            ..Self::full()
        }
    }
}

/// What every part of the bench shares: the volume, its scene (oblique camera) and the
/// reference model (`--illum back`), built once.
pub struct Bench {
    /// The name of the volume in the CSV files (`sample`, or the file's name).
    pub name: String,
    /// The volume.
    pub volume: Arc<Volume>,
    /// The default scene of the volume, seen obliquely.
    pub scene: Scene,
    /// The scene lit by back sampling: the reference's model.
    pub back: Arc<Model>,
    /// The illumination's part of building `back` (less the grid alone), ms (one run).
    pub back_ms: f64,
    /// The sweeps.
    pub sweep: Sweep,
}

/// The oblique view of the bench's scene (no mode is favoured by an axis view).
pub const OBLIQUE_DEG: (f64, f64) = (30.0, -25.0);

impl Bench {
    /// The bench on `volume`: its default scene seen at [`OBLIQUE_DEG`] and the reference
    /// model.
    pub fn new(name: String, volume: Volume, sweep: Sweep) -> anyhow::Result<Self> {
        let volume = Arc::new(volume);
        let mut scene = crate::scene::defaults::default_scene(&volume);
        (scene.camera.yaw_deg, scene.camera.pitch_deg) = OBLIQUE_DEG;
        scene.camera.width = sweep.view_px;
        scene.camera.height = sweep.view_px;
        let (grid_only, _) = best_of(sweep.runs, || {
            model(&volume, &scene, illum(IllumMethod::None))
        })?;
        let t0 = Instant::now();
        let back = model(&volume, &scene, illum(IllumMethod::Back))?;
        let back_ms = (ms(t0.elapsed()) - ms(grid_only)).max(1e-3);
        Ok(Self {
            name,
            volume,
            scene,
            back: Arc::new(back),
            back_ms,
            sweep,
        })
    }

    /// The volume's name and size, for titles: `sample (167×153×33)`.
    pub fn what(&self) -> String {
        let [nx, ny, nz] = self.volume.dims;
        format!("{} ({nx}×{ny}×{nz})", self.name)
    }

    /// The bench's scene lit with `options`.
    pub fn model(&self, options: IllumOptions) -> anyhow::Result<Model> {
        model(&self.volume, &self.scene, options)
    }

    /// The time of building the model with `options` less that of the grid alone
    /// (`--illum none`), best of the runs each, ms: the illumination's own time.
    pub fn illumination_ms(&self, options: IllumOptions) -> anyhow::Result<(f64, Model)> {
        illumination_ms(&self.volume, &self.scene, options, self.sweep.runs)
    }
}

/// The options of `method` with ρ = r = 1.
pub fn illum(method: IllumMethod) -> IllumOptions {
    IllumOptions {
        method,
        ..IllumOptions::default()
    }
}

/// `scene` on `volume` lit with `options`, with its own counters and its light fields built
/// (back sampling builds them only when a view first reads them: here, so its time is
/// counted like every other method's).
pub fn model(volume: &Arc<Volume>, scene: &Scene, options: IllumOptions) -> anyhow::Result<Model> {
    let m = Model::new(
        Arc::clone(volume),
        scene.clone(),
        options,
        Arc::new(Counters::default()),
    )
    .with_context(|| {
        format!(
            "cannot prepare --illum {} --rho {} --light-reduce {}",
            options.method.name(),
            options.rho,
            options.light_reduce
        )
    })?;
    m.light()?;
    Ok(m)
}

/// [`Bench::illumination_ms`] on any volume and scene. The difference of two best-of times
/// is at least 1 µs, so a log axis can show it.
pub fn illumination_ms(
    volume: &Arc<Volume>,
    scene: &Scene,
    options: IllumOptions,
    runs: u32,
) -> anyhow::Result<(f64, Model)> {
    let (grid_only, _) = best_of(runs, || model(volume, scene, illum(IllumMethod::None)))?;
    let (lit, m) = best_of(runs, || model(volume, scene, options))?;
    Ok(((ms(lit) - ms(grid_only)).max(1e-3), m))
}

/// A name fit for a CSV field: no commas, quotes or line breaks.
pub fn csv_field(name: &str) -> String {
    name.chars()
        .map(|c| {
            if matches!(c, ',' | '"' | '\n' | '\r') {
                '_'
            } else {
                c
            }
        })
        .collect()
}

/// The volume's name: `sample`, or the file's (or folder's) name.
fn volume_name(source: &VolumeSource) -> String {
    match (&source.path, source.sample) {
        (Some(p), false) => p.file_name().map_or_else(
            || p.display().to_string(),
            |n| n.to_string_lossy().into_owned(),
        ),
        _ => "sample".to_owned(),
    }
}

/// Write `bytes` to `dir/file` atomically, with the path as context.
fn write(dir: &Path, file: &str, bytes: &[u8]) -> anyhow::Result<()> {
    let path = dir.join(file);
    super::write_atomic(&path, bytes).with_context(|| path.display().to_string())
}

/// Run `sfpview bench charts`.
pub fn run(args: &ChartsArgs) -> anyhow::Result<()> {
    let started = Instant::now();
    let volume = args.source.load()?;
    std::fs::create_dir_all(&args.out_dir)
        .with_context(|| format!("{}: cannot create the folder", args.out_dir.display()))?;
    let sweep = if args.quick {
        Sweep::quick()
    } else {
        Sweep::full()
    };
    let name = csv_field(&volume_name(&args.source));
    let bench = Bench::new(name, volume, sweep)?;
    let parts = if args.only.is_empty() {
        &Part::ALL[..]
    } else {
        &args.only[..]
    };
    write_parts(&bench, &args.out_dir, parts, |text| print!("{text}"))?;
    println!(
        "bench charts{} on {}: {:.1} s",
        if args.quick { " --quick" } else { "" },
        bench.what(),
        started.elapsed().as_secs_f64()
    );
    Ok(())
}

/// Measure everything on `bench` and write the files into `dir` (which exists), each
/// atomically as soon as it is measured; `report` gets what is printed on the way (the
/// refinement summary, the fitted exponents, Table 1, and the wall time of each part).
pub fn write_all(bench: &Bench, dir: &Path, report: impl FnMut(&str)) -> anyhow::Result<()> {
    write_parts(bench, dir, &Part::ALL, report)
}

/// [`write_all`] for `parts` only (and the refinement when Table 1 is asked for: it reads
/// the refinement's figures).
pub fn write_parts(
    bench: &Bench,
    dir: &Path,
    parts: &[Part],
    mut report: impl FnMut(&str),
) -> anyhow::Result<()> {
    let what = bench.what();
    let mut part = Instant::now();
    let mut took = || {
        let s = part.elapsed().as_secs_f64();
        part = Instant::now();
        s
    };
    let wants = |part| parts.contains(&part);
    if wants(Part::Interp) {
        let rows = interp::measure(bench)?;
        write(dir, "interp.csv", interp::csv(&rows).as_bytes())?;
        write(dir, "interp.png", &interp::chart(&rows, &what, bench)?)?;
        report(&format!(
            "interp.csv: {} rows, {:.0} s\n",
            rows.len(),
            took()
        ));
    }
    if wants(Part::Illum) {
        let rows = illum::measure(bench)?;
        write(dir, "illum.csv", illum::csv(&rows).as_bytes())?;
        write(dir, "illum.png", &illum::chart(&rows, &what, bench)?)?;
        report(&format!(
            "illum.csv: {} rows, {:.0} s\n",
            rows.len(),
            took()
        ));
    }
    let refined = if wants(Part::Refine) || wants(Part::Table1) {
        let refined = refine::measure(bench)?;
        super::bench_refine::write_outputs(&refined, dir)?;
        report(&refined.summary());
        report(&format!("refine.csv: {:.0} s\n", took()));
        Some(refined)
    } else {
        None
    };
    if wants(Part::Scaling) {
        let rows = scaling::measure(&bench.sweep, bench.sweep.runs)?;
        write(dir, "scaling.csv", scaling::csv(&rows).as_bytes())?;
        write(dir, "scaling.png", &scaling::chart(&rows, &bench.sweep)?)?;
        report(&scaling::exponents_text(&rows, &bench.sweep));
        report(&format!("scaling.csv: {:.0} s\n", took()));
    }
    let Some(refined) = refined.filter(|_| wants(Part::Table1)) else {
        return Ok(());
    };
    let table = table1::measure(bench, &refined)?;
    write(dir, "table1.csv", table1::csv(&table).as_bytes())?;
    let markdown = table1::markdown(&table, &what, bench);
    write(dir, "table1.md", markdown.as_bytes())?;
    report(&markdown);
    report(&format!("table1.csv: {:.0} s\n", took()));
    Ok(())
}
