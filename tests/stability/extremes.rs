//! Extremes, each against a closed form or an exact equality: a single slice, a 1×1×N column,
//! 10:1 anisotropic voxels, zoom 0.05 and 50, fully opaque and fully transparent materials,
//! exposure 0, a zero-range window, NaN and ±Inf in float data.

use crate::util::measure::{all_finite, rays_meeting_box};
use crate::util::synthetic::{material, scene, volume};
use glam::DVec3;
use sfpview::illumination::{IllumMethod, IllumOptions};
use sfpview::render::{Counters, Image, Model, Renderer};
use sfpview::scene::camera::box_interval;
use sfpview::scene::{Camera, Scene, Table, ViewGeometry};
use sfpview::viewing::Interp;
use sfpview::volume::{Channel, ChannelData, ChannelKind, SourceInfo, Volume};
use std::sync::Arc;

/// The illumination methods that fill light fields.
const LIT: [IllumMethod; 3] = [IllumMethod::Template, IllumMethod::Layer, IllumMethod::Back];

/// `scene` on `volume` lit by `method`, seen with `interp`.
fn render(v: &Volume, s: &Scene, method: IllumMethod, interp: Interp) -> Image {
    let model = Model::new(
        Arc::new(v.clone()),
        s.clone(),
        IllumOptions {
            method,
            ..IllumOptions::default()
        },
        Arc::new(Counters::default()),
    )
    .unwrap_or_else(|e| panic!("{method:?}: {e}"));
    Renderer::new(Arc::new(model), &s.camera, interp)
        .expect("renderer")
        .render_image()
        .expect("fits in memory")
}

/// A uniform volume of density 1.
fn uniform(dims: [usize; 3], spacing_um: [f64; 3]) -> Volume {
    volume(dims, spacing_um, &[&|_, _, _| 1.0])
}

/// One grey-white material lit and seen along +z.
fn along_z(scatter: f64, ex: f64, em: f64, side_px: u32) -> Scene {
    let mut s = scene(vec![material([1.0; 3], scatter, ex, em)], DVec3::Z);
    s.camera = Camera {
        width: side_px,
        height: side_px,
        ..Camera::default()
    };
    s
}

/// Beer–Lambert for a slab of depth `d_um` lit and seen along its normal (SPEC §3, ρ = 1):
/// `I = η·L0·(1 − e^{−(α_ex + α_em)·d})/(α_ex + α_em)` (→ `η·L0·d` without absorption).
fn slab(scatter: f64, ex: f64, em: f64, d_um: f64) -> f64 {
    let k = ex + em;
    if k == 0.0 {
        scatter * d_um
    } else {
        scatter * (1.0 - (-k * d_um).exp()) / k
    }
}

/// The red value of every pixel whose ray meets the box.
fn met_values(image: &Image, s: &Scene, v: &Volume) -> Vec<f64> {
    rays_meeting_box(&s.camera, v.extent_um())
        .iter()
        .zip(&image.rgb)
        .filter(|((_, meets), _)| *meets)
        .map(|(_, p)| f64::from(p[0]))
        .collect()
}

/// Every pixel meeting the box within `rel` of `expected`, in every mode and light.
fn every_pixel_is(v: &Volume, s: &Scene, expected: f64, rel: f64, what: &str) {
    let mut failures = Vec::new();
    for method in LIT {
        for interp in Interp::ALL {
            let image = render(v, s, method, interp);
            let values = met_values(&image, s, v);
            assert!(!values.is_empty(), "{what}: the view meets the box");
            let worst = values
                .iter()
                .map(|x| (x - expected).abs() / expected)
                .fold(0.0, f64::max);
            if !all_finite(&image) || worst > rel {
                failures.push(format!(
                    "{what}, {method:?} light, {}: worst relative error {worst:.5} (expected {expected:.6})",
                    interp.name()
                ));
            }
        }
    }
    assert!(failures.is_empty(), "{}", failures.join("\n"));
}

#[test]
fn a_single_slice_is_beer_lambert() {
    let v = uniform([12, 12, 1], [1.0; 3]);
    let s = along_z(0.6, 0.1, 0.1, 32);
    every_pixel_is(&v, &s, slab(0.6, 0.1, 0.1, 1.0), 5e-3, "one slice");
}

#[test]
fn a_one_by_one_column_is_beer_lambert_along_its_axis() {
    let v = uniform([1, 1, 24], [1.0; 3]);
    let s = along_z(0.05, 0.05, 0.05, 33);
    let expected = slab(0.05, 0.05, 0.05, 24.0);
    for method in LIT {
        for interp in Interp::ALL {
            let image = render(&v, &s, method, interp);
            let centre = f64::from(image.rgb[16 * 33 + 16][0]);
            assert!(
                all_finite(&image) && (centre - expected).abs() < 5e-3 * expected,
                "{method:?}, {}: centre {centre} vs {expected}",
                interp.name()
            );
        }
    }
}

#[test]
fn ten_to_one_voxels_seen_obliquely_match_the_closed_form() {
    // 16 × 16 × 80 µm of density 1 in 1 × 1 × 10 µm voxels, lit along +z (so L = e^{−α_ex z}
    // at depth z everywhere) and seen at yaw 30°: the centre pixel's ray enters through a side
    // face at depth z_in and crosses a chord T at dz per µm.
    let (ex, em, eta) = (0.01, 0.02, 0.02);
    let v = uniform([16, 16, 8], [1.0, 1.0, 10.0]);
    let mut s = along_z(eta, ex, em, 33);
    s.camera.yaw_deg = 30.0;
    let ray = ViewGeometry::new(&s.camera, v.extent_um()).ray(16, 16);
    let half = DVec3::from(v.extent_um()) * 0.5;
    let (t_in, t_out) = box_interval(&ray, half).expect("the centre ray meets the box");
    let z_in = (ray.origin_in_world + ray.dir * t_in + half).z;
    let k = ex * ray.dir.z + em;
    let expected = eta * (-ex * z_in).exp() * (1.0 - (-k * (t_out - t_in)).exp()) / k;
    assert!(
        z_in > 10.0,
        "the ray enters through the side, at depth {z_in}"
    );
    let mut failures = Vec::new();
    for method in LIT {
        for interp in Interp::ALL {
            let image = render(&v, &s, method, interp);
            let centre = f64::from(image.rgb[16 * 33 + 16][0]);
            let rel = (centre - expected) / expected;
            println!(
                "10:1 voxels, {method:?} light, {}: {rel:+.5}",
                interp.name()
            );
            // Template viewing reads the light and densities at the template's lattice
            // points, without interpolation: 10 µm steps in z show.
            let budget = if interp == Interp::Template {
                3e-2
            } else {
                3e-3
            };
            if !all_finite(&image) || rel.abs() > budget {
                failures.push(format!(
                    "{method:?}, {}: {centre} vs {expected}",
                    interp.name()
                ));
            }
        }
    }
    assert!(failures.is_empty(), "{}", failures.join("\n"));
}

#[test]
fn zoom_0_05_and_50_trace_the_same_centre_ray_and_only_rays_that_meet_the_box() {
    // The centre pixel of an odd-sized view is the ray through the box centre at every zoom.
    let v = volume(
        [10, 12, 8],
        [1.0, 1.0, 1.5],
        &[&|i, j, k| ((i * 7 + j * 3 + k * 5) % 11) as f32 / 10.0],
    );
    let mut s = along_z(0.3, 0.05, 0.08, 33);
    s.camera.yaw_deg = 20.0;
    s.camera.pitch_deg = -30.0;
    for method in [IllumMethod::Template, IllumMethod::Back] {
        let model = Arc::new(
            Model::new(
                Arc::new(v.clone()),
                s.clone(),
                IllumOptions {
                    method,
                    ..IllumOptions::default()
                },
                Arc::new(Counters::default()),
            )
            .expect("model"),
        );
        for interp in Interp::ALL {
            let mut centres = Vec::new();
            for zoom in [0.05, 1.0, 50.0] {
                let cam = Camera { zoom, ..s.camera };
                let before = model.counters().snapshot();
                let image = Renderer::new(Arc::clone(&model), &cam, interp)
                    .expect("renderer")
                    .render_image()
                    .unwrap();
                let rays = model.counters().snapshot().view_rays - before.view_rays;
                let meeting = rays_meeting_box(&cam, v.extent_um())
                    .iter()
                    .filter(|(_, m)| *m)
                    .count() as u64;
                assert!(all_finite(&image), "{method:?} {interp:?} zoom {zoom}");
                assert_eq!(rays, meeting, "{method:?} {interp:?} zoom {zoom}: rays");
                centres.push(image.rgb[16 * 33 + 16].map(f32::to_bits));
            }
            assert!(
                centres.iter().all(|c| *c == centres[0]),
                "{method:?} {interp:?}: the centre ray differs between zooms"
            );
            assert!(f32::from_bits(centres[0][0]) > 0.0);
        }
    }
    // At zoom 0.05 the box is about one pixel; at 50 every pixel meets it.
    let count = |zoom| {
        rays_meeting_box(&Camera { zoom, ..s.camera }, v.extent_um())
            .iter()
            .filter(|(_, m)| *m)
            .count()
    };
    assert!(count(0.05) <= 4 && count(50.0) == 33 * 33);
}

#[test]
fn opaque_and_transparent_materials_stay_finite_and_bounded() {
    // Transparent (α = 0): L ≡ L0 and I = η·d exactly, in every mode.
    let v = uniform([8, 8, 6], [1.0, 1.0, 2.0]);
    every_pixel_is(
        &v,
        &along_z(0.05, 0.0, 0.0, 24),
        slab(0.05, 0.0, 0.0, 12.0),
        1e-5,
        "transparent",
    );
    // Opaque (α·s = 1000): the light and the view stop within a thousandth of a voxel. What a
    // light buffer at voxel centres can show is at most the closed form; nothing overflows.
    let v = uniform([8, 8, 8], [1.0; 3]);
    let s = along_z(1000.0, 1000.0, 1000.0, 24);
    let bound = slab(1000.0, 1000.0, 1000.0, 8.0);
    for method in LIT {
        for interp in Interp::ALL {
            let image = render(&v, &s, method, interp);
            let values = met_values(&image, &s, &v);
            assert!(all_finite(&image), "opaque, {method:?} {interp:?}");
            assert!(
                values.iter().all(|&x| (0.0..=bound * 1.001).contains(&x)),
                "opaque, {method:?} {interp:?}: values beyond [0, {bound}]"
            );
        }
    }
}

#[test]
fn exposure_zero_is_black_background_and_table_included() {
    let v = volume(
        [10, 10, 10],
        [1.0; 3],
        &[&|i, j, k| ((i + j + k) % 4) as f32 / 3.0],
    );
    let mut s = along_z(0.5, 0.1, 0.1, 24);
    s.exposure = 0.0;
    s.background = [0.3, 0.5, 0.7];
    s.camera.yaw_deg = 15.0;
    s.table = Some(Table {
        gap_um: 1.0,
        extent: 1.5,
        albedo: [0.8; 3],
        mirror: 0.5,
    });
    for method in LIT {
        for interp in Interp::ALL {
            let image = render(&v, &s, method, interp);
            assert!(
                image.rgb.iter().flatten().all(|&c| c == 0.0),
                "{method:?} {interp:?}: exposure 0 shows something"
            );
        }
    }
}

#[test]
fn a_zero_range_window_is_refused_naming_the_window() {
    let v = uniform([4, 4, 4], [1.0; 3]);
    let mut s = along_z(0.5, 0.1, 0.1, 8);
    for window in [
        [0.5, 0.5],
        [1.0, 0.0],
        [f64::NAN, 1.0],
        [0.0, f64::INFINITY],
    ] {
        s.channels[0].window = window;
        let err = Model::new(
            Arc::new(v.clone()),
            s.clone(),
            IllumOptions::default(),
            Arc::new(Counters::default()),
        )
        .expect_err("a window without range");
        assert!(
            err.to_string().contains("channels[0].window"),
            "{window:?}: {err}"
        );
    }
}

/// A 12³ float volume of 1.0 with `special` at every seventh voxel.
fn with_special(special: f32) -> Volume {
    let data: Vec<f32> = (0..12 * 12 * 12)
        .map(|i| if i % 7 == 3 { special } else { 1.0 })
        .collect();
    Volume {
        dims: [12; 3],
        voxel_size_um: Some([1.0; 3]),
        channels: vec![Channel {
            name: None,
            kind: ChannelKind::Grey,
            data: ChannelData::F32(data),
        }],
        source: SourceInfo::generated(),
    }
}

#[test]
fn nan_counts_as_lo_and_infinities_as_values_beyond_any_window() {
    // SPEC §2: NaN counts as lo (here 0); +∞ and −∞ are raw values beyond both window ends,
    // so they equal any raw value far beyond them (3·10³⁰), interpolation included.
    let mut s = along_z(0.4, 0.1, 0.1, 24);
    s.camera.yaw_deg = 25.0;
    s.camera.pitch_deg = -15.0;
    for (special, same_as) in [
        (f32::NAN, 0.0),
        (f32::INFINITY, 3e30),
        (f32::NEG_INFINITY, -3e30),
    ] {
        for method in LIT {
            for interp in Interp::ALL {
                let a = render(&with_special(special), &s, method, interp);
                let b = render(&with_special(same_as), &s, method, interp);
                assert!(
                    all_finite(&a),
                    "{special} {method:?} {interp:?}: not finite"
                );
                assert!(
                    a.rgb == b.rgb,
                    "{special} {method:?} {}: differs from raw {same_as}",
                    interp.name()
                );
            }
        }
    }
}
