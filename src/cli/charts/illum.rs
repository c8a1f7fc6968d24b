//! `illum.csv` / `illum.png`: the illumination's dials — template rays at every hit density ρ
//! and light-buffer reduction r of the sweep, layer interpolation and back sampling — each
//! timed, its light field compared with the light back-sampled at every voxel centre, and its
//! image (bilinear viewing, the oblique view at zoom 1) with the reference image.

use super::{Bench, illum};
use crate::cli::chart::{Mark, ScatterPanel, scatter_png};
use crate::illumination::{IllumMethod, IllumOptions};
use crate::image_error::{ErrorStats, eq1_stats};
use crate::render::{Model, Renderer};
use crate::viewing::Interp;
use rayon::prelude::*;
use std::sync::Arc;

/// The CSV header.
pub const HEADER: &str =
    "scene,method,rho,reduce,ms,light_rms_rel,light_max_rel,error_pct,error_p99_pct";

/// One row of illum.csv.
#[derive(Clone, Debug, PartialEq)]
pub struct Row {
    /// The volume's name.
    pub scene: String,
    /// Method, ρ and r.
    pub options: IllumOptions,
    /// The illumination's time: the model with this light less the model without, ms.
    pub ms: f64,
    /// Root mean square of `(L − L_back)/L0` over every voxel centre and light field.
    pub light_rms_rel: f64,
    /// Largest `|L − L_back|/L0` there.
    pub light_max_rel: f64,
    /// The bilinear image against the reference image.
    pub error: ErrorStats,
}

/// The illumination variants of the sweep: template at every ρ × r, layer, back.
pub fn variants(rhos: &[u32], reduces: &[u32]) -> Vec<IllumOptions> {
    let mut out = Vec::new();
    for &light_reduce in reduces {
        for &rho in rhos {
            out.push(IllumOptions {
                method: IllumMethod::Template,
                rho,
                light_reduce,
            });
        }
    }
    out.push(illum(IllumMethod::Layer));
    out.push(illum(IllumMethod::Back));
    out
}

/// `L_f` of every light field of `model` at every voxel centre (field-major, x fastest).
fn light_at_voxel_centres(model: &Model) -> anyhow::Result<Vec<Vec<f64>>> {
    let [nx, ny, nz] = model.volume().dims;
    let light = model.light()?;
    let fields = light.groups;
    let per_slice: Vec<Vec<f64>> = (0..nz)
        .into_par_iter()
        .map(|k| {
            let mut out = Vec::with_capacity(nx * ny * fields);
            let mut l = vec![0.0; fields];
            for j in 0..ny {
                for i in 0..nx {
                    light.sample([i as f64, j as f64, k as f64], &mut l);
                    out.extend_from_slice(&l);
                }
            }
            out
        })
        .collect();
    let mut by_field = vec![Vec::with_capacity(nx * ny * nz); fields];
    for slice in &per_slice {
        for voxel in slice.chunks_exact(fields.max(1)) {
            for (f, &v) in by_field.iter_mut().zip(voxel) {
                f.push(v);
            }
        }
    }
    Ok(by_field)
}

/// `(rms, max)` of `(a − b)/l0` over every value of every field.
fn light_error(a: &[Vec<f64>], b: &[Vec<f64>], l0: f64) -> (f64, f64) {
    let (mut sum_sq, mut max, mut n) = (0.0, 0.0_f64, 0usize);
    for (fa, fb) in a.iter().zip(b) {
        for (&x, &y) in fa.iter().zip(fb) {
            let d = (x - y).abs() / l0;
            sum_sq += d * d;
            max = max.max(d);
            n += 1;
        }
    }
    ((sum_sq / n.max(1) as f64).sqrt(), max)
}

/// Every variant of the sweep on the bench's scene.
pub fn measure(bench: &Bench) -> anyhow::Result<Vec<Row>> {
    let sweep = &bench.sweep;
    let cam = super::interp::camera(
        super::OBLIQUE_DEG.0,
        super::OBLIQUE_DEG.1,
        1.0,
        sweep.view_px,
    );
    let reference = Renderer::new(Arc::clone(&bench.back), &cam, Interp::Reference)?
        .render_image()?
        .to_rgb8();
    let exact = light_at_voxel_centres(&bench.back)?;
    let l0 = bench.scene.light.intensity.abs().max(f64::MIN_POSITIVE);
    let mut rows = Vec::new();
    for options in variants(&sweep.rhos, &sweep.reduces) {
        // Back sampling is the bench's own reference model, timed once when it was built.
        let (ms, model) = if options == illum(IllumMethod::Back) {
            (bench.back_ms, Arc::clone(&bench.back))
        } else {
            let (ms, m) = bench.illumination_ms(options)?;
            (ms, Arc::new(m))
        };
        let (light_rms_rel, light_max_rel) =
            light_error(&light_at_voxel_centres(&model)?, &exact, l0);
        let image = Renderer::new(model, &cam, Interp::Bilinear)?.render_image()?;
        rows.push(Row {
            scene: bench.name.clone(),
            options,
            ms,
            light_rms_rel,
            light_max_rel,
            error: eq1_stats(&image.to_rgb8(), &reference),
        });
    }
    Ok(rows)
}

/// illum.csv: [`HEADER`] and one line per row.
pub fn csv(rows: &[Row]) -> String {
    let mut out = format!("{HEADER}\n");
    for r in rows {
        out.push_str(&format!(
            "{},{},{},{},{:.3},{:.6},{:.6},{:.4},{:.4}\n",
            r.scene,
            r.options.method.name(),
            r.options.rho,
            r.options.light_reduce,
            r.ms,
            r.light_rms_rel,
            r.light_max_rel,
            r.error.mean_pct,
            r.error.p99_pct
        ));
    }
    out
}

/// The series of a row in the chart: template at each r, then layer, then back.
fn series_of(options: &IllumOptions, reduces: &[u32]) -> usize {
    match options.method {
        IllumMethod::Template => reduces
            .iter()
            .position(|&r| r == options.light_reduce)
            .unwrap_or(0),
        IllumMethod::Layer => reduces.len(),
        _ => reduces.len() + 1,
    }
}

/// illum.png: image error (mean, p99 whisker) and light-field error (rms, max whisker)
/// against the illumination's time, template rays coloured by r and labelled by ρ.
pub fn chart(rows: &[Row], what: &str, bench: &Bench) -> anyhow::Result<Vec<u8>> {
    let reduces = &bench.sweep.reduces;
    let mut series: Vec<String> = reduces
        .iter()
        .map(|r| format!("template, r = {r}"))
        .collect();
    series.push("layer".to_owned());
    series.push("back".to_owned());
    let label = |r: &Row| match r.options.method {
        IllumMethod::Template => format!("ρ{}", r.options.rho),
        m => m.name().to_owned(),
    };
    let image = ScatterPanel {
        caption: "image: bilinear view against the reference".to_owned(),
        x_desc: "illumination time, ms (log)".to_owned(),
        y_desc: "error, Eq. 1 % (log; whisker: p99)".to_owned(),
        marks: rows
            .iter()
            .map(|r| Mark {
                x: r.ms,
                y: r.error.mean_pct,
                tail: Some(r.error.p99_pct),
                label: label(r),
                series: series_of(&r.options, reduces),
                group: 0,
            })
            .collect(),
        bound: true,
    };
    let light = ScatterPanel {
        caption: "light field against back sampling at every voxel centre".to_owned(),
        x_desc: "illumination time, ms (log)".to_owned(),
        y_desc: "|L − L_back| / L0, % (log; rms, whisker: max)".to_owned(),
        marks: rows
            .iter()
            .map(|r| Mark {
                x: r.ms,
                y: 100.0 * r.light_rms_rel,
                tail: Some(100.0 * r.light_max_rel),
                label: label(r),
                series: series_of(&r.options, reduces),
                group: 0,
            })
            .collect(),
        bound: false,
    };
    let title = format!(
        "Illumination on {what}: error against time (hit density ρ, light-buffer reduction r)"
    );
    scatter_png(&title, &series, &[image, light], (1, 2), (1600, 700))
}
