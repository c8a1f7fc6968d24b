//! Views and lights where the geometry degenerates: exactly along an axis (a principal axis
//! with no slope), along face and body diagonals (two or three axes tie for principal),
//! grazing (pitch ±89.99°), and light along each axis and grazing. No NaN, no missing ray,
//! no seam, every mode within its budget against `reference`.

use crate::util::measure::{all_finite, max_pixel_error_pct, rays_meeting_box};
use crate::util::synthetic::{material, scene, volume};
use glam::DVec3;
use sfpview::illumination::{IllumMethod, IllumOptions};
use sfpview::image_error::eq1_stats;
use sfpview::render::{Counters, Model, Renderer};
use sfpview::scene::{Camera, Scene};
use sfpview::viewing::Interp;
use sfpview::volume::Volume;
use std::sync::Arc;

/// 20³ voxels of 1 µm: a Gaussian blob on a uniform floor of density 0.2, so every ray that
/// meets the box shows something and the picture is smooth (a seam would stand out).
fn smooth_volume() -> Volume {
    let n = 20usize;
    let c = n as f64 / 2.0;
    volume(
        [n; 3],
        [1.0; 3],
        &[&move |i, j, k| {
            let d2 = [i, j, k]
                .iter()
                .map(|&x| (x as f64 + 0.5 - c).powi(2))
                .sum::<f64>();
            (0.2 + 0.8 * (-d2 / (2.0 * 16.0)).exp()) as f32
        }],
    )
}

/// The views: (what, yaw, pitch).
const VIEWS: [(&str, f64, f64); 12] = [
    ("along +z", 0.0, 0.0),
    ("along -z", 180.0, 0.0),
    ("along +x", 90.0, 0.0),
    ("along -x", -90.0, 0.0),
    ("along -y", 0.0, 90.0),
    ("along +y", 0.0, -90.0),
    ("x-z diagonal", 45.0, 0.0),
    ("y-z diagonal", 0.0, 45.0),
    ("x-y diagonal", 90.0, 45.0),
    ("body diagonal", 45.0, 35.264_389_682_754_654),
    ("grazing +", 20.0, 89.99),
    ("grazing -", 20.0, -89.99),
];

/// The lights: (what, direction of travel).
fn lights() -> [(&'static str, DVec3); 6] {
    [
        ("+x", DVec3::X),
        ("+y", DVec3::Y),
        ("+z", DVec3::Z),
        ("-z", -DVec3::Z),
        ("grazing", DVec3::new(1.0, 0.0, 1e-4)),
        ("body diagonal", DVec3::ONE),
    ]
}

/// `(mean, largest pixel)` error budgets against `reference`, Eq. 1 %: the means of
/// `tests/interp.rs`; the largest pixel at about twice what was measured on every case
/// (template 4.8 %, nearest 3.9 %, bilinear and trilinear 1.05 %), so that a seam — a line of
/// pixels missing a plane of samples or a step of the template — shows.
fn budget(interp: Interp) -> (f64, f64) {
    match interp {
        Interp::Template => (8.0, 10.0),
        Interp::Nearest => (6.0, 8.0),
        Interp::Bilinear => (1.5, 2.0),
        _ => (1.0, 2.0),
    }
}

/// One case: every mode on `illum`'s model against `reference` on the back-lit one.
fn check(v: &Arc<Volume>, s: &Scene, illum: IllumMethod, what: &str, failures: &mut Vec<String>) {
    let model = |method| {
        Arc::new(
            Model::new(
                Arc::clone(v),
                s.clone(),
                IllumOptions {
                    method,
                    ..IllumOptions::default()
                },
                Arc::new(Counters::default()),
            )
            .expect("model"),
        )
    };
    let back = model(IllumMethod::Back);
    let lit = if illum == IllumMethod::Back {
        Arc::clone(&back)
    } else {
        model(illum)
    };
    let reference = Renderer::new(back, &s.camera, Interp::Reference)
        .expect("renderer")
        .render_image()
        .expect("fits in memory")
        .to_rgb8();
    let expected = rays_meeting_box(&s.camera, v.extent_um());
    let meeting = expected.iter().filter(|(_, m)| *m).count() as u64;
    for interp in [
        Interp::Template,
        Interp::Nearest,
        Interp::Bilinear,
        Interp::Trilinear,
    ] {
        let counters = lit.counters();
        let before = counters.snapshot();
        let image = Renderer::new(Arc::clone(&lit), &s.camera, interp)
            .expect("renderer")
            .render_image()
            .expect("fits in memory");
        let rays = counters.snapshot().view_rays - before.view_rays;
        let rgb8 = image.to_rgb8();
        let e = eq1_stats(&rgb8, &reference);
        let max = max_pixel_error_pct(&rgb8, &reference);
        let dark = expected
            .iter()
            .zip(&image.rgb)
            .filter(|((_, meets), p)| *meets && p.iter().all(|&c| c <= 0.0))
            .count();
        let (mean_budget, max_budget) = budget(interp);
        if !all_finite(&image)
            || rays != meeting
            || dark > 0
            || e.mean_pct >= mean_budget
            || max >= max_budget
        {
            failures.push(format!(
                "{what}, {illum:?}, {}: finite {}, rays {rays} of {meeting}, dark {dark}, \
                 mean {:.3} % (budget {mean_budget}), largest pixel {max:.3} % (budget {max_budget})",
                interp.name(),
                all_finite(&image),
                e.mean_pct
            ));
        }
    }
}

#[test]
fn degenerate_views_and_lights_trace_every_ray_without_seams() {
    let v = Arc::new(smooth_volume());
    let base = {
        let mut s = scene(
            vec![material([1.0, 0.8, 0.6], 0.15, 0.08, 0.05)],
            DVec3::new(0.3, 0.5, 1.0),
        );
        s.camera = Camera {
            width: 40,
            height: 40,
            zoom: 1.3,
            ..Camera::default()
        };
        s
    };
    let mut failures = Vec::new();
    for (what, yaw_deg, pitch_deg) in VIEWS {
        let mut s = base.clone();
        s.camera.yaw_deg = yaw_deg;
        s.camera.pitch_deg = pitch_deg;
        check(&v, &s, IllumMethod::Template, what, &mut failures);
    }
    for (what, light) in lights() {
        for (view, yaw_deg, pitch_deg) in [VIEWS[0], ("oblique", 30.0, -25.0)] {
            let mut s = base.clone();
            s.light.direction = light.try_normalize().expect("a unit light");
            s.camera.yaw_deg = yaw_deg;
            s.camera.pitch_deg = pitch_deg;
            for illum in [IllumMethod::Template, IllumMethod::Layer] {
                check(
                    &v,
                    &s,
                    illum,
                    &format!("light {what}, {view}"),
                    &mut failures,
                );
            }
        }
    }
    assert!(failures.is_empty(), "{}", failures.join("\n"));
}
