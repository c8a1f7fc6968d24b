//! `interp.csv` / `interp.png`: every viewing method at every zoom of the sweep, seen
//! obliquely, along x, along z and grazing (pitch 89°), lit by back sampling; time of the view
//! and error against the reference image (the paper's Figs. 7–8).

use super::Bench;
use crate::cli::chart::{Mark, ScatterPanel, scatter_png};
use crate::cli::timing::{best_of, ms};
use crate::image_error::{ErrorStats, eq1_stats};
use crate::render::Renderer;
use crate::scene::Camera;
use crate::viewing::Interp;
use std::sync::Arc;

/// The views: name, yaw and pitch (degrees).
pub const VIEWS: [(&str, f64, f64); 4] = [
    ("oblique", super::OBLIQUE_DEG.0, super::OBLIQUE_DEG.1),
    ("along x", 90.0, 0.0),
    ("along z", 0.0, 0.0),
    ("grazing", 0.0, 89.0),
];

/// The CSV header.
pub const HEADER: &str = "scene,method,zoom,yaw,pitch,width,height,ms,error_pct,error_p99_pct";

/// One row of interp.csv.
#[derive(Clone, Debug, PartialEq)]
pub struct Row {
    /// The volume's name.
    pub scene: String,
    /// The viewing method.
    pub method: Interp,
    /// The camera.
    pub camera: Camera,
    /// The view's time (best of the runs), ms.
    pub ms: f64,
    /// Against the reference image.
    pub error: ErrorStats,
}

/// The camera of view `(yaw, pitch)` at `zoom`, `side`² pixels.
pub fn camera(yaw_deg: f64, pitch_deg: f64, zoom: f64, side: u32) -> Camera {
    Camera {
        yaw_deg,
        pitch_deg,
        zoom,
        width: side,
        height: side,
        ..Camera::default()
    }
}

/// Every method × zoom × view on the bench's back-lit model. The reference row is the
/// reference image itself (error 0; its time is that of the reference).
pub fn measure(bench: &Bench) -> anyhow::Result<Vec<Row>> {
    let sweep = &bench.sweep;
    let mut rows = Vec::new();
    for &(_, yaw, pitch) in &VIEWS {
        for &zoom in &sweep.zooms {
            let cam = camera(yaw, pitch, zoom, sweep.interp_px);
            let reference = Renderer::new(Arc::clone(&bench.back), &cam, Interp::Reference)?;
            let (took, image) = best_of(sweep.runs, || Ok(reference.render_image()?))?;
            let reference_rgb = image.to_rgb8();
            rows.push(Row {
                scene: bench.name.clone(),
                method: Interp::Reference,
                camera: cam,
                ms: ms(took),
                error: ErrorStats::default(),
            });
            for method in Interp::ALL.into_iter().filter(|&m| m != Interp::Reference) {
                let r = Renderer::new(Arc::clone(&bench.back), &cam, method)?;
                let (took, image) = best_of(sweep.runs, || Ok(r.render_image()?))?;
                rows.push(Row {
                    scene: bench.name.clone(),
                    method,
                    camera: cam,
                    ms: ms(took),
                    error: eq1_stats(&image.to_rgb8(), &reference_rgb),
                });
            }
        }
    }
    Ok(rows)
}

/// interp.csv: [`HEADER`] and one line per row.
pub fn csv(rows: &[Row]) -> String {
    let mut out = format!("{HEADER}\n");
    for r in rows {
        let c = &r.camera;
        out.push_str(&format!(
            "{},{},{},{},{},{},{},{:.3},{:.4},{:.4}\n",
            r.scene,
            r.method.name(),
            c.zoom,
            c.yaw_deg,
            c.pitch_deg,
            c.width,
            c.height,
            r.ms,
            r.error.mean_pct,
            r.error.p99_pct
        ));
    }
    out
}

/// The group of a point at `zoom`: its place in the sweep (the methods at one zoom render the
/// same picture, so they compete; different zooms do not).
fn zoom_group(zoom: f64, zooms: &[f64]) -> usize {
    zooms.iter().position(|&z| z == zoom).unwrap_or(zooms.len())
}

/// interp.png: one panel per view, error (mean, with the 99th percentile as a whisker)
/// against the view's time, one colour per method, each point labelled with its zoom; the
/// Pareto front of each zoom.
pub fn chart(rows: &[Row], what: &str, bench: &Bench) -> anyhow::Result<Vec<u8>> {
    let series: Vec<String> = Interp::ALL.iter().map(|m| m.name().to_owned()).collect();
    let panels: Vec<ScatterPanel> = VIEWS
        .iter()
        .map(|&(name, yaw, pitch)| ScatterPanel {
            caption: format!("{name} (yaw {yaw}°, pitch {pitch}°)"),
            x_desc: "view time, ms (log)".to_owned(),
            y_desc: "error vs reference, Eq. 1 % (log; whisker: p99)".to_owned(),
            marks: rows
                .iter()
                .filter(|r| r.camera.yaw_deg == yaw && r.camera.pitch_deg == pitch)
                .map(|r| Mark {
                    x: r.ms,
                    y: r.error.mean_pct,
                    tail: Some(r.error.p99_pct),
                    label: format!("×{}", r.camera.zoom),
                    series: Interp::ALL.iter().position(|&m| m == r.method).unwrap_or(0),
                    group: zoom_group(r.camera.zoom, &bench.sweep.zooms),
                })
                .collect(),
            bound: true,
        })
        .collect();
    let title = format!(
        "Viewing methods on {what}, {0}×{0} views, back light: error against time per zoom",
        bench.sweep.interp_px
    );
    scatter_png(&title, &series, &panels, (2, 2), (1500, 1100))
}
