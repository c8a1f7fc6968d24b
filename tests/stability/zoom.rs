//! High zoom (the paper's Fig. 8): when a voxel spans many pixels, the modes that do not
//! interpolate show the voxels (`template`, `nearest`) while `bilinear` stays smooth.

use sfpview::cli::charts::scaling::specimen;
use sfpview::illumination::{IllumMethod, IllumOptions};
use sfpview::image_error::{ErrorStats, eq1_stats};
use sfpview::render::{Counters, Model, Renderer};
use sfpview::scene::Camera;
use sfpview::viewing::Interp;
use std::sync::Arc;

/// `template`, `nearest` and `bilinear` against `reference` at `zoom`, on the synthetic
/// specimen (blobs and a thin tube, 24³ voxels) lit by back sampling, seen obliquely.
fn errors_at(model: &Arc<Model>, zoom: f64) -> [ErrorStats; 3] {
    let camera = Camera {
        yaw_deg: 30.0,
        pitch_deg: -25.0,
        zoom,
        width: 48,
        height: 48,
        ..Camera::default()
    };
    let render = |interp| {
        Renderer::new(Arc::clone(model), &camera, interp)
            .expect("renderer")
            .render_image()
            .expect("fits in memory")
            .to_rgb8()
    };
    let reference = render(Interp::Reference);
    [Interp::Template, Interp::Nearest, Interp::Bilinear].map(|m| eq1_stats(&render(m), &reference))
}

#[test]
fn at_zoom_8_and_16_only_bilinear_stays_unnoticeable() {
    let volume = specimen(24);
    let mut scene = sfpview::scene::defaults::default_scene(&volume);
    scene.channels[0].window = [0.0, 1.0];
    let model = Arc::new(
        Model::new(
            Arc::new(volume),
            scene,
            IllumOptions {
                method: IllumMethod::Back,
                ..IllumOptions::default()
            },
            Arc::new(Counters::default()),
        )
        .expect("model"),
    );
    for zoom in [8.0, 16.0] {
        let [template, nearest, bilinear] = errors_at(&model, zoom);
        println!("zoom {zoom}: template {template:?}, nearest {nearest:?}, bilinear {bilinear:?}");
        // Measured (mean, %): zoom 8 template 1.20, nearest 0.40, bilinear 0.12; zoom 16
        // 0.15, 0.041, 0.014 (the zoomed view is mostly smooth, the tail is not: p99 at zoom
        // 8 is 11.8, 2.4 and 0.39 %).
        assert!(
            bilinear.mean_pct < 1.5,
            "zoom {zoom}: bilinear {bilinear:?}"
        );
        assert!(
            template.mean_pct > TEMPLATE_FACTOR * bilinear.mean_pct,
            "zoom {zoom}: template {template:?} vs bilinear {bilinear:?}"
        );
        assert!(
            nearest.mean_pct > NEAREST_FACTOR * bilinear.mean_pct,
            "zoom {zoom}: nearest {nearest:?} vs bilinear {bilinear:?}"
        );
        assert!(
            template.p99_pct > TEMPLATE_FACTOR * bilinear.p99_pct
                && nearest.p99_pct > NEAREST_FACTOR * bilinear.p99_pct,
            "zoom {zoom}: p99 template {}, nearest {}, bilinear {}",
            template.p99_pct,
            nearest.p99_pct,
            bilinear.p99_pct
        );
    }
}

/// How much worse than `bilinear` `template` is at zoom 8 and 16 (mean and p99): at least 5×.
const TEMPLATE_FACTOR: f64 = 5.0;

/// How much worse than `bilinear` `nearest` is there: at least 2×.
const NEAREST_FACTOR: f64 = 2.0;
