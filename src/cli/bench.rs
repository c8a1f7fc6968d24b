//! `sfpview bench`: CSV files and PNG charts of speed against accuracy.
//!
//! * `bench methods` — every viewing mode × every illumination method, zoom 1 and 4: time
//!   (best of a few runs), Eq. 1 error against `reference` + `back` (SPEC §5), rays and
//!   samples; `methods.csv` and the chart `methods.png`.
//! * `bench refine` — the four interactions of the progressive refiner, from scratch and
//!   accelerated: `refine.csv` and `refine.png` (see [`super::bench_refine`]).

use super::chart::{self, FONT};
use crate::illumination::{IllumMethod, IllumOptions};
use crate::render::{Counters, Model, Renderer};
use crate::scene::file::CameraFile;
use crate::scene::{Camera, Scene};
use crate::viewing::Interp;
use crate::volume::Volume;
use anyhow::Context as _;
use clap::{Args, Subcommand};
use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::time::{Duration, Instant};

/// The `sfpview bench` subcommands.
#[derive(Debug, Subcommand)]
pub enum BenchArgs {
    /// Every viewing mode × illumination method at zoom 1 and 4: time and Eq. 1 error
    /// against `--interp reference --illum back`; writes methods.csv and methods.png.
    Methods(MethodsArgs),
    /// Progressive refinement: error against time of the four interactions, from scratch and
    /// accelerated; writes refine.csv and refine.png.
    Refine(super::bench_refine::RefineBenchArgs),
    /// How fast the program answers, stage by stage (load, model, render, the interactions,
    /// memory) on generated scenes P1–P3 or a stack; writes perf.csv.
    Perf(super::bench_perf::PerfArgs),
}

/// Arguments of `sfpview bench methods`.
#[derive(Debug, Args)]
pub struct MethodsArgs {
    /// TIFF file or folder of single-plane TIFFs (the bundled sample when none is given).
    #[arg(conflicts_with = "sample")]
    pub path: Option<PathBuf>,
    /// Use the bundled sample (the default when no PATH is given).
    #[arg(long)]
    pub sample: bool,
    /// Folder for methods.csv and methods.png (created when missing).
    #[arg(long = "out-dir")]
    pub out_dir: PathBuf,
    /// View width and height, pixels (1..=16384).
    #[arg(long, default_value_t = 256)]
    pub size: u32,
    /// Camera yaw, degrees (oblique by default, so no mode is favoured by an axis view).
    #[arg(long, default_value_t = 30.0, allow_hyphen_values = true)]
    pub yaw: f64,
    /// Camera pitch, degrees.
    #[arg(long, default_value_t = -25.0, allow_hyphen_values = true)]
    pub pitch: f64,
    /// Timed runs per measurement (the best is kept; fewer when one run takes over 5 s).
    #[arg(long, default_value_t = 3)]
    pub runs: u32,
}

/// Run `sfpview bench`.
pub fn run(args: &BenchArgs) -> anyhow::Result<()> {
    match args {
        BenchArgs::Methods(a) => run_methods(a),
        BenchArgs::Refine(a) => super::bench_refine::run(a),
        BenchArgs::Perf(a) => super::bench_perf::run(a),
    }
}

/// The volume of `path`, or the bundled sample.
fn load_volume(path: Option<&Path>) -> anyhow::Result<Volume> {
    match path {
        None => Ok(crate::sample::bundled()),
        Some(path) => {
            let options = crate::volume::LoadOptions::default();
            crate::volume::load(path, &options).with_context(|| path.display().to_string())
        }
    }
}

/// Time `f` (best of `runs`, stopping early once the runs so far took 5 s), with its last result.
fn best_of<T>(
    runs: u32,
    mut f: impl FnMut() -> anyhow::Result<T>,
) -> anyhow::Result<(Duration, T)> {
    let mut best = Duration::MAX;
    let mut spent = Duration::ZERO;
    let mut last = None;
    for _ in 0..runs.max(1) {
        let start = Instant::now();
        let out = f()?;
        let took = start.elapsed();
        best = best.min(took);
        spent += took;
        last = Some(out);
        if spent > Duration::from_secs(5) {
            break;
        }
    }
    let out = last.context("no run")?;
    Ok((best, out))
}

/// One row of methods.csv.
#[derive(Clone, Debug, PartialEq)]
pub struct MethodRow {
    /// The viewing mode.
    pub view: Interp,
    /// The illumination method.
    pub illum: IllumMethod,
    /// The camera zoom.
    pub zoom: f64,
    /// Illumination time (best of the runs), ms.
    pub illum_ms: f64,
    /// Viewing time (best of the runs), ms.
    pub view_ms: f64,
    /// Eq. 1 against `reference` + `back`, %.
    pub error_pct: f64,
    /// View rays traced (one render).
    pub view_rays: u64,
    /// Density samples taken by the viewing (one render).
    pub samples: u64,
}

impl MethodRow {
    /// The total time of a render by this method: illumination + viewing, ms.
    pub fn ms(&self) -> f64 {
        self.illum_ms + self.view_ms
    }
}

fn model(volume: &Arc<Volume>, scene: &Scene, method: IllumMethod) -> anyhow::Result<Model> {
    let options = IllumOptions {
        method,
        ..IllumOptions::default()
    };
    Model::new(
        Arc::clone(volume),
        scene.clone(),
        options,
        Arc::new(Counters::default()),
    )
    .with_context(|| format!("cannot prepare --illum {}", method.name()))
}

/// Measure every viewing mode × illumination method on `volume` with `scene` at zoom 1 and
/// 4 (`size`×`size` views, best of `runs`).
pub fn measure_methods(
    volume: Volume,
    scene: &Scene,
    size: u32,
    runs: u32,
) -> anyhow::Result<Vec<MethodRow>> {
    let volume = Arc::new(volume);
    // The illumination of each method, timed once for both zooms.
    let mut lit = Vec::new();
    for method in IllumMethod::ALL {
        let (took, m) = best_of(runs, || model(&volume, scene, method))?;
        lit.push((method, took, Arc::new(m)));
    }
    let reference_model = match lit.iter().find(|(m, _, _)| *m == IllumMethod::Back) {
        Some((_, _, m)) => Arc::clone(m),
        None => Arc::new(model(&volume, scene, IllumMethod::Back)?),
    };
    let mut rows = Vec::new();
    for zoom in [1.0, 4.0] {
        let camera = Camera {
            zoom,
            width: size,
            height: size,
            ..scene.camera
        };
        let reference = Renderer::new(Arc::clone(&reference_model), &camera, Interp::Reference)?
            .render_image()
            .to_rgb8();
        for (method, illum_took, m) in &lit {
            for view in Interp::ALL {
                let r = Renderer::new(Arc::clone(m), &camera, view)?;
                let counters = m.counters();
                let mut counts = (0, 0);
                let (took, image) = best_of(runs, || {
                    let before = counters.snapshot();
                    let image = r.render_image();
                    let after = counters.snapshot();
                    counts = (
                        after.view_rays - before.view_rays,
                        after.samples - before.samples,
                    );
                    Ok(image)
                })?;
                let row = MethodRow {
                    view,
                    illum: *method,
                    zoom,
                    illum_ms: illum_took.as_secs_f64() * 1e3,
                    view_ms: took.as_secs_f64() * 1e3,
                    error_pct: crate::image_error::eq1_percent(&image.to_rgb8(), &reference),
                    view_rays: counts.0,
                    samples: counts.1,
                };
                rows.push(row);
            }
        }
    }
    Ok(rows)
}

/// methods.csv: `view,illum,zoom,ms,error_pct,view_rays,samples` (ms = illumination +
/// viewing).
pub fn methods_csv(rows: &[MethodRow]) -> String {
    let mut out = String::from("view,illum,zoom,ms,error_pct,view_rays,samples\n");
    for r in rows {
        out.push_str(&format!(
            "{},{},{},{:.3},{:.4},{},{}\n",
            r.view.name(),
            r.illum.name(),
            r.zoom,
            r.ms(),
            r.error_pct,
            r.view_rays,
            r.samples
        ));
    }
    out
}

/// The chart's colours (Okabe–Ito, colour-blind safe), handed out in list order.
const PALETTE: [plotters::style::RGBColor; 7] = {
    use plotters::style::RGBColor;
    [
        RGBColor(230, 159, 0),
        RGBColor(86, 180, 233),
        RGBColor(0, 158, 115),
        RGBColor(0, 114, 178),
        RGBColor(204, 121, 167),
        RGBColor(213, 94, 0),
        RGBColor(240, 228, 66),
    ]
};

/// The colour of a viewing mode in the chart: by its place in [`Interp::ALL`], so a new mode
/// gets one without a change here.
fn view_colour(view: Interp) -> plotters::style::RGBColor {
    let i = Interp::ALL.iter().position(|&v| v == view).unwrap_or(0);
    PALETTE[i % PALETTE.len()]
}

/// One panel of the chart: labelled points `(ms, error %, label, colour)`.
type Panel<'a> = (
    String,
    &'a str,
    Vec<(f64, f64, String, plotters::style::RGBColor)>,
);

/// methods.png: error against time (log axis), one labelled point per method, a row per
/// zoom: on the left the viewing modes (with `back` light, x = viewing time), on the right
/// the illumination methods (with `bilinear` viewing, x = illumination + viewing time).
/// Returns the PNG file's bytes.
pub fn methods_chart(rows: &[MethodRow], title: &str) -> anyhow::Result<Vec<u8>> {
    use plotters::prelude::*;
    chart::register_font()?;
    let mut panels: Vec<Panel<'_>> = Vec::new();
    for zoom in [1.0, 4.0] {
        let at_zoom = || rows.iter().filter(move |r| r.zoom == zoom);
        panels.push((
            format!("viewing modes, back light, zoom {zoom}"),
            "viewing time, ms (log scale)",
            at_zoom()
                .filter(|r| r.illum == IllumMethod::Back)
                .map(|r| {
                    (
                        r.view_ms,
                        r.error_pct,
                        r.view.name().to_owned(),
                        view_colour(r.view),
                    )
                })
                .collect(),
        ));
        panels.push((
            format!("illumination methods, bilinear viewing, zoom {zoom}"),
            "illumination + viewing time, ms (log scale)",
            at_zoom()
                .filter(|r| r.view == Interp::Bilinear)
                .map(|r| {
                    (
                        r.ms(),
                        r.error_pct,
                        r.illum.name().to_owned(),
                        illum_colour(r.illum),
                    )
                })
                .collect(),
        ));
    }
    let (w, h) = (1400u32, 1000u32);
    let mut rgb = vec![255u8; (w * h * 3) as usize];
    {
        let root = BitMapBackend::with_buffer(&mut rgb, (w, h)).into_drawing_area();
        root.fill(&WHITE)?;
        let root = root.titled(title, (FONT, 24))?;
        for (area, (caption, x_desc, pts)) in root.split_evenly((2, 2)).iter().zip(&panels) {
            let t_min = pts.iter().map(|p| p.0).fold(f64::INFINITY, f64::min);
            let t_max = pts.iter().map(|p| p.0).fold(0.0, f64::max);
            let e_max = pts.iter().map(|p| p.1).fold(1.6, f64::max);
            if !(t_min.is_finite() && t_min > 0.0) {
                continue;
            }
            let (x0, x1) = (t_min / 2.0, t_max * 4.0);
            let mut chart = ChartBuilder::on(area)
                .caption(caption, (FONT, 19))
                .margin(14)
                .x_label_area_size(44)
                .y_label_area_size(56)
                .build_cartesian_2d((x0..x1).log_scale(), -0.04 * e_max..e_max * 1.12)?;
            chart
                .configure_mesh()
                .x_desc(*x_desc)
                .y_desc("error vs reference + back, Eq. 1 %")
                .label_style((FONT, 14))
                .axis_desc_style((FONT, 15))
                .draw()?;
            // The "unnoticeable" bound of SPEC §5.
            chart.draw_series(LineSeries::new(
                [(x0, 1.5), (x1, 1.5)],
                RGBColor(200, 60, 60).stroke_width(1),
            ))?;
            chart.draw_series(std::iter::once(Text::new(
                "1.5 % (unnoticeable)",
                (x0 * 1.05, 1.5 + 0.03 * e_max),
                (FONT, 13).into_font().color(&RGBColor(200, 60, 60)),
            )))?;
            let texts: Vec<String> = pts
                .iter()
                .map(|(_, y, label, _)| format!("{label} ({y:.2} %)"))
                .collect();
            let font = (FONT, 15).into_font();
            let at: Vec<(i32, i32)> = pts
                .iter()
                .map(|p| chart.backend_coord(&(p.0, p.1)))
                .collect();
            let sizes = texts
                .iter()
                .map(|t| area.estimate_text_size(t, &TextStyle::from(font.clone())))
                .collect::<Result<Vec<_>, _>>()?;
            let (xs, ys) = chart.plotting_area().get_pixel_range();
            let offsets = place_labels(&at, &sizes, (xs.start, ys.start, xs.end, ys.end));
            for (((x, y, _, colour), text), offset) in pts.iter().zip(&texts).zip(offsets) {
                chart.draw_series(std::iter::once(
                    EmptyElement::at((*x, *y))
                        + Circle::new((0, 0), POINT_RADIUS_PX, colour.filled())
                        + Text::new(text.clone(), offset, font.clone().color(colour)),
                ))?;
            }
        }
        root.present()?;
    }
    let mut png = Vec::new();
    image::ImageEncoder::write_image(
        image::codecs::png::PngEncoder::new(&mut png),
        &rgb,
        w,
        h,
        image::ExtendedColorType::Rgb8,
    )
    .context("cannot encode the chart")?;
    Ok(png)
}

/// Radius of a method's point in the chart, px.
const POINT_RADIUS_PX: i32 = 6;

/// Where to put each point's label (its top-left corner, relative to the point, px) so that
/// no label covers another or a point and all stay inside `area` (x0, y0, x1, y1): for each
/// point in turn, the first of a few places around it (right above, right below, left above,
/// left below, then further up or down) that is free; when none is, the first.
fn place_labels(
    points: &[(i32, i32)],
    sizes: &[(u32, u32)],
    area: (i32, i32, i32, i32),
) -> Vec<(i32, i32)> {
    type Rect = (i32, i32, i32, i32);
    let overlaps = |a: Rect, b: Rect| a.0 < b.2 && b.0 < a.2 && a.1 < b.3 && b.1 < a.3;
    let r = POINT_RADIUS_PX;
    let dots: Vec<Rect> = points
        .iter()
        .map(|&(x, y)| (x - r, y - r, x + r, y + r))
        .collect();
    let mut placed: Vec<Rect> = Vec::new();
    points
        .iter()
        .zip(sizes)
        .enumerate()
        .map(|(i, (&(x, y), &(w, h)))| {
            let (w, h) = (w as i32, h as i32);
            let gap = r + 3;
            let candidates = [
                (gap, -h - 2),
                (gap, 2),
                (-gap - w, -h - 2),
                (-gap - w, 2),
                (gap, -2 * h - 4),
                (gap, h + 4),
                (-gap - w, -2 * h - 4),
                (-gap - w, h + 4),
            ];
            let free = |&(dx, dy): &(i32, i32)| {
                let rect = (x + dx, y + dy, x + dx + w, y + dy + h);
                let inside =
                    rect.0 >= area.0 && rect.1 >= area.1 && rect.2 <= area.2 && rect.3 <= area.3;
                inside
                    && !placed.iter().any(|&p| overlaps(p, rect))
                    && !dots
                        .iter()
                        .enumerate()
                        .any(|(j, &d)| j != i && overlaps(d, rect))
            };
            let (dx, dy) = candidates
                .iter()
                .copied()
                .find(|c| free(c))
                .unwrap_or(candidates[0]);
            placed.push((x + dx, y + dy, x + dx + w, y + dy + h));
            (dx, dy)
        })
        .collect()
}

/// The colour of an illumination method in the chart.
fn illum_colour(method: IllumMethod) -> plotters::style::RGBColor {
    use plotters::style::RGBColor;
    match method {
        IllumMethod::Template => RGBColor(0, 158, 115),
        IllumMethod::Layer => RGBColor(230, 159, 0),
        IllumMethod::Back => RGBColor(0, 114, 178),
        IllumMethod::None => RGBColor(120, 120, 120),
    }
}

/// Run `sfpview bench methods`.
pub fn run_methods(args: &MethodsArgs) -> anyhow::Result<()> {
    // The options through their scene keys' rules, before any work.
    let camera_keys = CameraFile {
        yaw: Some(args.yaw).into(),
        pitch: Some(args.pitch).into(),
        width: Some(f64::from(args.size)).into(),
        height: Some(f64::from(args.size)).into(),
        ..CameraFile::default()
    };
    let camera = super::camera_with_options(Camera::default(), &camera_keys, |key| match key {
        "width" | "height" => "--size".to_owned(),
        key => super::option_of_key(key),
    })?;
    super::at_least_one("--runs", args.runs.into())?;
    std::fs::create_dir_all(&args.out_dir)
        .with_context(|| format!("{}: cannot create the folder", args.out_dir.display()))?;
    let path = if args.sample {
        None
    } else {
        args.path.as_deref()
    };
    let volume = load_volume(path)?;
    let name = path.map_or_else(
        || "bundled sample".to_owned(),
        |p| {
            p.file_name().map_or_else(
                || p.display().to_string(),
                |n| n.to_string_lossy().into_owned(),
            )
        },
    );
    let mut scene = crate::scene::defaults::default_scene(&volume);
    scene.camera.yaw_deg = camera.yaw_deg;
    scene.camera.pitch_deg = camera.pitch_deg;
    let dims = volume.dims;
    let rows = measure_methods(volume, &scene, args.size, args.runs)?;
    super::write_atomic(
        &args.out_dir.join("methods.csv"),
        methods_csv(&rows).as_bytes(),
    )?;
    let title = format!(
        "{name} ({}×{}×{}), {}×{} view, yaw {}° pitch {}°: error against time per method",
        dims[0], dims[1], dims[2], args.size, args.size, args.yaw, args.pitch
    );
    super::write_atomic(
        &args.out_dir.join("methods.png"),
        &methods_chart(&rows, &title)?,
    )?;
    print!("{}", methods_table(&rows));
    Ok(())
}

/// A Markdown table of the rows (for README and stdout).
pub fn methods_table(rows: &[MethodRow]) -> String {
    let mut out = String::from(
        "| view | illum | zoom | illum ms | view ms | total ms | error % | samples |\n|---|---|---|---|---|---|---|---|\n",
    );
    for r in rows {
        out.push_str(&format!(
            "| {} | {} | {} | {:.1} | {:.1} | {:.1} | {:.3} | {} |\n",
            r.view.name(),
            r.illum.name(),
            r.zoom,
            r.illum_ms,
            r.view_ms,
            r.ms(),
            r.error_pct,
            r.samples
        ));
    }
    out
}

#[cfg(test)]
mod tests {
    #[test]
    fn labels_of_crowded_points_do_not_overlap() {
        // Three points a few pixels apart (as the viewing modes at zoom 1), and a far one.
        let points = [(100, 200), (104, 212), (120, 205), (400, 50)];
        let sizes = [(110, 15), (90, 15), (100, 15), (80, 15)];
        let offsets = super::place_labels(&points, &sizes, (0, 0, 600, 400));
        let rects: Vec<(i32, i32, i32, i32)> = points
            .iter()
            .zip(&sizes)
            .zip(&offsets)
            .map(|((&(x, y), &(w, h)), &(dx, dy))| {
                (x + dx, y + dy, x + dx + w as i32, y + dy + h as i32)
            })
            .collect();
        for (i, a) in rects.iter().enumerate() {
            for b in &rects[i + 1..] {
                assert!(
                    !(a.0 < b.2 && b.0 < a.2 && a.1 < b.3 && b.1 < a.3),
                    "{a:?} overlaps {b:?}"
                );
            }
        }
        // A lone point keeps the first place, right of it and above; at the right edge of the
        // plot its label goes to the left.
        let area = (0, 0, 600, 400);
        assert_eq!(
            super::place_labels(&[(50, 50)], &[(40, 15)], area),
            [(9, -17)]
        );
        assert_eq!(
            super::place_labels(&[(590, 50)], &[(40, 15)], area),
            [(-49, -17)]
        );
    }
}
