//! `scaling.csv` / `scaling.png`: how cost grows — illumination (template rays), a full view
//! (bilinear) and the refiner's first response — against the volume's side `n` (a synthetic
//! specimen of n³ voxels in a box of fixed size) and the view's side, with the fitted exponent
//! of each (least squares on the logarithms).

use super::{Sweep, illumination_ms};
use crate::cli::chart::{Line, LinePanel, lines_png};
use crate::cli::timing::{best_of, ms};
use crate::illumination::IllumOptions;
use crate::refine::{Budget, RefinerOptions, Session};
use crate::render::Renderer;
use crate::scene::{Camera, Scene};
use crate::viewing::Interp;
use crate::volume::{Channel, ChannelData, ChannelKind, SourceInfo, Volume};
use rayon::prelude::*;
use std::sync::Arc;

/// The CSV header.
pub const HEADER: &str = "stage,n,width,height,ms";

/// The stages measured.
pub const STAGES: [&str; 3] = ["illumination", "full view", "first response"];

/// One row of scaling.csv.
#[derive(Clone, Debug, PartialEq)]
pub struct Row {
    /// One of [`STAGES`].
    pub stage: &'static str,
    /// Voxels per side of the volume.
    pub n: usize,
    /// View width, pixels.
    pub width: u32,
    /// View height, pixels.
    pub height: u32,
    /// Best of the runs, ms.
    pub ms: f64,
}

/// The side of the specimen's box, µm (the same at every `n`, so every volume shows the same
/// specimen at a finer or coarser sampling).
const BOX_UM: f64 = 32.0;

/// The synthetic specimen at `n³` voxels: six Gaussian blobs and a thin tube, one float
/// channel in 0..=1 (the same function sampled at every `n`).
pub fn specimen(n: usize) -> Volume {
    const BLOBS: [([f64; 3], f64); 6] = [
        ([0.3, 0.35, 0.4], 0.08),
        ([0.7, 0.6, 0.45], 0.1),
        ([0.5, 0.25, 0.7], 0.06),
        ([0.25, 0.7, 0.6], 0.07),
        ([0.65, 0.3, 0.25], 0.05),
        ([0.5, 0.55, 0.55], 0.12),
    ];
    let slice: Vec<Vec<f32>> = (0..n)
        .into_par_iter()
        .map(|k| {
            let mut out = Vec::with_capacity(n * n);
            for j in 0..n {
                for i in 0..n {
                    let p = [i, j, k].map(|c| (c as f64 + 0.5) / n as f64);
                    let mut v: f64 = BLOBS
                        .iter()
                        .map(|(c, r)| {
                            let d2: f64 = (0..3).map(|a| (p[a] - c[a]).powi(2)).sum();
                            0.6 * (-d2 / (2.0 * r * r)).exp()
                        })
                        .sum();
                    // A tube along x through (y, z) = (0.5, 0.5), 2 % of the box thick.
                    let r2 = (p[1] - 0.5).powi(2) + (p[2] - 0.5).powi(2);
                    v += (-r2 / (2.0 * 0.01 * 0.01)).exp();
                    out.push(v.min(1.0) as f32);
                }
            }
            out
        })
        .collect();
    Volume {
        dims: [n; 3],
        voxel_size_um: Some([BOX_UM / n as f64; 3]),
        channels: vec![Channel {
            name: Some("specimen".to_owned()),
            kind: ChannelKind::Grey,
            data: ChannelData::F32(slice.concat()),
        }],
        source: SourceInfo::generated(),
    }
}

/// The specimen's scene: the default scene with the window `[0, 1]`, seen obliquely.
fn specimen_scene(volume: &Volume, side: u32) -> Scene {
    let mut scene = crate::scene::defaults::default_scene(volume);
    for c in &mut scene.channels {
        c.window = [0.0, 1.0];
    }
    scene.camera = camera(side);
    scene
}

/// The oblique camera at `side`² pixels.
fn camera(side: u32) -> Camera {
    super::interp::camera(super::OBLIQUE_DEG.0, super::OBLIQUE_DEG.1, 1.0, side)
}

/// The time until the refiner's first response (the first iteration complete) on `model`
/// through `cam`, from a fresh session, in steps of one GUI frame, ms.
fn first_response_ms(
    model: &Arc<crate::render::Model>,
    cam: &Camera,
    runs: u32,
) -> anyhow::Result<f64> {
    let (took, ()) = best_of(runs, || {
        let mut session = Session::new(
            Arc::clone(model),
            cam,
            Interp::Bilinear,
            RefinerOptions::default(),
        )?;
        loop {
            let p = session.step(Budget::Micros(super::refine::STEP_US));
            if p.iteration > 0 || p.done {
                return Ok(());
            }
        }
    })?;
    Ok(ms(took))
}

/// The full view's time (bilinear), ms.
fn full_view_ms(model: &Arc<crate::render::Model>, cam: &Camera, runs: u32) -> anyhow::Result<f64> {
    let r = Renderer::new(Arc::clone(model), cam, Interp::Bilinear)?;
    let (took, _) = best_of(runs, || Ok(r.render_image()?))?;
    Ok(ms(took))
}

/// The view stages of `model` through a `side`² view.
fn view_rows(
    model: &Arc<crate::render::Model>,
    n: usize,
    side: u32,
    runs: u32,
) -> anyhow::Result<[Row; 2]> {
    let cam = camera(side);
    let row = |stage, ms| Row {
        stage,
        n,
        width: side,
        height: side,
        ms,
    };
    Ok([
        row(STAGES[1], full_view_ms(model, &cam, runs)?),
        row(STAGES[2], first_response_ms(model, &cam, runs)?),
    ])
}

/// The volume sweep (every `n` at the volume sweep's view) and the view sweep (every view side
/// at its `n`), each point measured once.
pub fn measure(sweep: &Sweep, runs: u32) -> anyhow::Result<Vec<Row>> {
    let mut rows = Vec::new();
    let mut view_sweep_model = None;
    for &n in &sweep.scaling_n {
        let volume = Arc::new(specimen(n));
        let scene = specimen_scene(&volume, sweep.scaling_view_px);
        let (illum_ms, model) = illumination_ms(&volume, &scene, IllumOptions::default(), runs)?;
        let model = Arc::new(model);
        rows.push(Row {
            stage: STAGES[0],
            n,
            width: sweep.scaling_view_px,
            height: sweep.scaling_view_px,
            ms: illum_ms,
        });
        rows.extend(view_rows(&model, n, sweep.scaling_view_px, runs)?);
        if n == sweep.scaling_view_n {
            view_sweep_model = Some(model);
        }
    }
    let model = match view_sweep_model {
        Some(m) => m,
        None => {
            let volume = Arc::new(specimen(sweep.scaling_view_n));
            let scene = specimen_scene(&volume, sweep.scaling_view_px);
            Arc::new(super::model(&volume, &scene, IllumOptions::default())?)
        }
    };
    for &side in &sweep.scaling_views {
        if side != sweep.scaling_view_px || !sweep.scaling_n.contains(&sweep.scaling_view_n) {
            rows.extend(view_rows(&model, sweep.scaling_view_n, side, runs)?);
        }
    }
    Ok(rows)
}

/// scaling.csv: [`HEADER`] and one line per row.
pub fn csv(rows: &[Row]) -> String {
    let mut out = format!("{HEADER}\n");
    for r in rows {
        out.push_str(&format!(
            "{},{},{},{},{:.3}\n",
            r.stage, r.n, r.width, r.height, r.ms
        ));
    }
    out
}

/// The least-squares slope of `ln y` against `ln x` (`None` with fewer than two distinct x).
pub fn log_log_slope(points: &[(f64, f64)]) -> Option<f64> {
    let logs: Vec<(f64, f64)> = points
        .iter()
        .filter(|(x, y)| *x > 0.0 && *y > 0.0)
        .map(|(x, y)| (x.ln(), y.ln()))
        .collect();
    let n = logs.len() as f64;
    let mx = logs.iter().map(|p| p.0).sum::<f64>() / n;
    let my = logs.iter().map(|p| p.1).sum::<f64>() / n;
    let sxx: f64 = logs.iter().map(|p| (p.0 - mx).powi(2)).sum();
    let sxy: f64 = logs.iter().map(|p| (p.0 - mx) * (p.1 - my)).sum();
    (logs.len() >= 2 && sxx > 0.0).then(|| sxy / sxx)
}

/// One stage's points of one sweep and the exponent fitted to them.
type Fit = (&'static str, Vec<(f64, f64)>, Option<f64>);

/// `(stage, points, exponent)` of the volume sweep (x = n) for every stage.
fn volume_lines(rows: &[Row], sweep: &Sweep) -> Vec<Fit> {
    STAGES
        .iter()
        .map(|&stage| {
            let points: Vec<(f64, f64)> = rows
                .iter()
                .filter(|r| r.stage == stage && r.width == sweep.scaling_view_px)
                .map(|r| (r.n as f64, r.ms))
                .collect();
            let k = log_log_slope(&points);
            (stage, points, k)
        })
        .collect()
}

/// `(stage, points, exponent)` of the view sweep (x = pixels) for the view stages.
fn view_lines(rows: &[Row], sweep: &Sweep) -> Vec<Fit> {
    STAGES[1..]
        .iter()
        .map(|&stage| {
            let mut points: Vec<(f64, f64)> = rows
                .iter()
                .filter(|r| r.stage == stage && r.n == sweep.scaling_view_n)
                .map(|r| (f64::from(r.width) * f64::from(r.height), r.ms))
                .collect();
            points.sort_by(|a, b| a.0.total_cmp(&b.0));
            let k = log_log_slope(&points);
            (stage, points, k)
        })
        .collect()
}

/// The fitted exponents, one line each.
pub fn exponents_text(rows: &[Row], sweep: &Sweep) -> String {
    let fmt = |k: Option<f64>| k.map_or_else(|| "–".to_owned(), |k| format!("{k:.2}"));
    let mut out = String::new();
    for (stage, _, k) in volume_lines(rows, sweep) {
        out.push_str(&format!(
            "scaling: {stage} ∝ n^{} (n³ voxels, {}² view)\n",
            fmt(k),
            sweep.scaling_view_px
        ));
    }
    for (stage, _, k) in view_lines(rows, sweep) {
        out.push_str(&format!(
            "scaling: {stage} ∝ pixels^{} ({}³ voxels)\n",
            fmt(k),
            sweep.scaling_view_n
        ));
    }
    out
}

/// scaling.png: log-log, cost against n (left) and against the pixel count (right), the
/// fitted exponent in each line's name.
pub fn chart(rows: &[Row], sweep: &Sweep) -> anyhow::Result<Vec<u8>> {
    let named = |stage: &str, k: Option<f64>, var: &str| match k {
        Some(k) => format!("{stage} ∝ {var}^{k:.2}"),
        None => stage.to_owned(),
    };
    let volume = LinePanel {
        caption: format!(
            "against the volume: n³ voxels, {}² view",
            sweep.scaling_view_px
        ),
        x_desc: "n, voxels per side (log)".to_owned(),
        y_desc: "time, ms (log)".to_owned(),
        lines: volume_lines(rows, sweep)
            .into_iter()
            .map(|(stage, points, k)| Line {
                name: named(stage, k, "n"),
                points,
            })
            .collect(),
        x_log: true,
        y_error: false,
    };
    let view = LinePanel {
        caption: format!("against the view: {}³ voxels", sweep.scaling_view_n),
        x_desc: "pixels (log)".to_owned(),
        y_desc: "time, ms (log)".to_owned(),
        lines: view_lines(rows, sweep)
            .into_iter()
            .map(|(stage, points, k)| Line {
                name: named(stage, k, "pixels"),
                points,
            })
            .collect(),
        x_log: true,
        y_error: false,
    };
    lines_png(
        "How cost grows (synthetic specimen, template light, bilinear view)",
        &[volume, view],
        (1, 2),
        (1500, 650),
    )
}

#[cfg(test)]
mod tests {
    use super::log_log_slope;

    #[test]
    fn the_slope_of_a_power_law_is_its_exponent() {
        let cube: Vec<(f64, f64)> = [32.0, 64.0, 128.0]
            .map(|n: f64| (n, 0.5 * n.powi(3)))
            .to_vec();
        assert!((log_log_slope(&cube).expect("a slope") - 3.0).abs() < 1e-12);
        assert_eq!(log_log_slope(&[(4.0, 1.0)]), None);
        assert_eq!(log_log_slope(&[(4.0, 1.0), (4.0, 2.0)]), None);
    }
}
