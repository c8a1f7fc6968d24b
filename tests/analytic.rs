//! Closed forms of the SFP model (SPEC §3) on small synthetic volumes: slabs, chords, the
//! table's shadow, the mirror, exposure, the background; and where a bright voxel lands.

use crate::util::synthetic::{material, pixel, pixel_of, renderer, scene, volume};
use glam::DVec3;
use sfpview::illumination::IllumMethod;
use sfpview::scene::{Camera, Scene, Table, ViewGeometry};
use sfpview::viewing::Interp;
use sfpview::volume::{ChannelKind, Volume};

/// One closed-form case: a description, the measured and the expected value.
struct Case {
    what: String,
    got: f64,
    expected: f64,
}

/// Assert every case within `rel` of its expected value, naming the failures.
fn check(cases: &[Case], rel: f64) {
    let failures: Vec<String> = cases
        .iter()
        .filter(|c| (c.got - c.expected).abs() > rel * c.expected.abs().max(1e-9))
        .map(|c| format!("{}: got {:.6}, expected {:.6}", c.what, c.got, c.expected))
        .collect();
    assert!(failures.is_empty(), "{}", failures.join("\n"));
}

const TOL: f64 = 0.005;

#[test]
fn slab_lit_along_the_view_is_beer_lambert() {
    // I = c·η·L0·(1 − e^{−(α_ex+α_em)D})/(α_ex+α_em) for a ray through the slab.
    let mut cases = Vec::new();
    for (depth, sz, a_ex, a_em, eta) in [
        (20usize, 1.0, 0.05, 0.1, 1.0),
        (10, 2.0, 0.1, 0.02, 0.5),
        (16, 0.5, 0.3, 0.3, 2.0),
    ] {
        let vol = volume([4, 4, depth], [1.0, 1.0, sz], &[&|_, _, _| 1.0]);
        let sc = scene(vec![material([1.0, 0.5, 0.25], eta, a_ex, a_em)], DVec3::Z);
        for interp in Interp::ALL {
            let img = renderer(&vol, &sc, IllumMethod::Back, interp)
                .render_image()
                .unwrap();
            let d = depth as f64 * sz;
            let a = a_ex + a_em;
            let expected = eta * (1.0 - (-a * d).exp()) / a;
            for (c, colour) in [1.0, 0.5, 0.25].into_iter().enumerate() {
                cases.push(Case {
                    what: format!("{interp:?} D={d} α_ex={a_ex} α_em={a_em} η={eta} channel {c}"),
                    got: f64::from(pixel(&img, 16, 16)[c]),
                    expected: colour * expected,
                });
            }
        }
    }
    check(&cases, TOL);
}

#[test]
fn slab_lit_from_the_side_decays_with_depth_along_x() {
    // Light along +x: L(x) = L0·e^{−α_ex·x}; viewing along z through depth D:
    // I = c·η·L(x)·(1 − e^{−α_em D})/α_em.
    let (a_ex, a_em) = (0.08, 0.05);
    let vol = volume([24, 4, 8], [1.0; 3], &[&|_, _, _| 1.0]);
    let sc = scene(vec![material([1.0; 3], 1.0, a_ex, a_em)], DVec3::X);
    let geometry = ViewGeometry::new(&sc.camera, vol.extent_um());
    let mut cases = Vec::new();
    for interp in [Interp::Reference, Interp::Trilinear, Interp::Bilinear] {
        let img = renderer(&vol, &sc, IllumMethod::Back, interp)
            .render_image()
            .unwrap();
        for px in [5u32, 10, 16, 22, 27] {
            let ray = geometry.ray(px, 16);
            let x_um = ray.origin_in_world.x + 12.0;
            let expected = (-a_ex * x_um).exp() * (1.0 - (-a_em * 8.0f64).exp()) / a_em;
            cases.push(Case {
                what: format!("{interp:?} column {px} (x = {x_um:.2} µm)"),
                got: f64::from(pixel(&img, px, 16)[0]),
                expected,
            });
        }
    }
    check(&cases, TOL);
}

#[test]
fn chord_through_a_rotated_box_with_no_illumination() {
    // --illum none, α_em = 0: I = c·η·L0·chord.
    let vol = volume([10, 6, 8], [1.0, 1.5, 0.75], &[&|_, _, _| 1.0]);
    let mut sc = scene(vec![material([1.0; 3], 0.1, 0.5, 0.0)], DVec3::Z);
    sc.camera.yaw_deg = 35.0;
    sc.camera.pitch_deg = -20.0;
    let geometry = ViewGeometry::new(&sc.camera, vol.extent_um());
    let half = DVec3::from(vol.extent_um()) * 0.5;
    let mut cases = Vec::new();
    for interp in Interp::ALL {
        let img = renderer(&vol, &sc, IllumMethod::None, interp)
            .render_image()
            .unwrap();
        for (px, py) in [(16, 16), (10, 12), (20, 22), (13, 19)] {
            let ray = geometry.ray(px, py);
            let (t0, t1) = sfpview::scene::camera::box_interval(&ray, half).unwrap();
            cases.push(Case {
                what: format!("{interp:?} pixel ({px}, {py}), chord {:.3} µm", t1 - t0),
                got: f64::from(pixel(&img, px, py)[1]),
                expected: 0.1 * (t1 - t0),
            });
        }
    }
    check(&cases, TOL);
}

#[test]
fn illum_none_is_l0_everywhere() {
    // Strong excitation absorption has no effect with --illum none: I = c·η·L0·(1 − e^{−α_em D})/α_em.
    let vol = volume([4, 4, 12], [1.0; 3], &[&|_, _, _| 1.0]);
    let mut sc = scene(vec![material([1.0; 3], 1.0, 2.0, 0.1)], DVec3::Z);
    sc.light.intensity = 0.7;
    let img = renderer(&vol, &sc, IllumMethod::None, Interp::Reference)
        .render_image()
        .unwrap();
    let expected = 0.7 * (1.0 - (-0.1f64 * 12.0).exp()) / 0.1;
    check(
        &[Case {
            what: "none, α_ex = 2, L0 = 0.7".into(),
            got: f64::from(pixel(&img, 16, 16)[0]),
            expected,
        }],
        TOL,
    );
}

#[test]
fn background_is_attenuated_by_the_mean_transmission() {
    // Two non-emitting materials with α_em 0.1 and 0.3: σ̄^em = 0.4 per unit depth.
    let vol = volume([4, 4, 5], [1.0; 3], &[&|_, _, _| 1.0, &|_, _, _| 1.0]);
    let mut sc = scene(
        vec![
            material([1.0; 3], 0.0, 0.0, 0.1),
            material([1.0; 3], 0.0, 0.0, 0.3),
        ],
        DVec3::Z,
    );
    sc.background = [0.2, 0.4, 0.6];
    let img = renderer(&vol, &sc, IllumMethod::None, Interp::Reference)
        .render_image()
        .unwrap();
    let t_bar = (-0.4f64 * 5.0).exp();
    let mut cases = Vec::new();
    for (c, bg) in sc.background.iter().enumerate() {
        cases.push(Case {
            what: format!("through the box, channel {c}"),
            got: f64::from(pixel(&img, 16, 16)[c]),
            expected: bg * t_bar,
        });
        cases.push(Case {
            what: format!("beside the box, channel {c}"),
            got: f64::from(pixel(&img, 0, 0)[c]),
            expected: *bg,
        });
    }
    check(&cases, TOL);
}

#[test]
fn exposure_scales_everything() {
    let vol = volume([6, 6, 6], [1.0; 3], &[&|i, j, _| (i + j) as f32 / 10.0]);
    let mut sc = scene(
        vec![material([1.0, 0.7, 0.2], 1.0, 0.1, 0.1)],
        DVec3::new(0.3, 0.2, 1.0),
    );
    sc.background = [0.1, 0.2, 0.3];
    sc.table = Some(Table {
        gap_um: 1.0,
        extent: 1.5,
        albedo: [0.5; 3],
        mirror: 0.3,
    });
    sc.camera.yaw_deg = 20.0;
    let base = renderer(&vol, &sc, IllumMethod::Back, Interp::Trilinear)
        .render_image()
        .unwrap();
    sc.exposure = 2.5;
    let bright = renderer(&vol, &sc, IllumMethod::Back, Interp::Trilinear)
        .render_image()
        .unwrap();
    for (i, (a, b)) in base.rgb.iter().zip(&bright.rgb).enumerate() {
        for c in 0..3 {
            let want = 2.5 * f64::from(a[c]);
            assert!(
                (f64::from(b[c]) - want).abs() <= 1e-5 * want.max(1e-6),
                "pixel {i} channel {c}: exposure 2.5 gave {}, 2.5× exposure 1 is {want}",
                b[c]
            );
        }
    }
}

/// A thin slab over a table, lit obliquely from the front: `(volume, scene)`.
fn slab_over_table(light: DVec3) -> (Volume, Scene) {
    let vol = volume([8, 8, 2], [1.0; 3], &[&|_, _, _| 1.0]);
    let mut sc = scene(vec![material([1.0; 3], 0.0, 0.4, 0.2)], light);
    sc.table = Some(Table {
        gap_um: 2.0,
        extent: 3.0,
        albedo: [0.8, 0.6, 0.4],
        mirror: 0.0,
    });
    sc.camera.zoom = 0.45;
    sc.camera.width = 64;
    sc.camera.height = 64;
    (vol, sc)
}

#[test]
fn table_shows_the_shadow_of_a_slab() {
    // Light (0.5, 0, 1)/|·|: a table point at x_t (z = 1 + 2) sees the light through the
    // slab (z ∈ [−1, 1]) over x ∈ [x_t − 2, x_t − 1]: fully shadowed for x_t ∈ [−2, 5].
    let light = DVec3::new(0.5, 0.0, 1.0).try_normalize().unwrap();
    let (vol, sc) = slab_over_table(light);
    let path = 2.0 / light.z;
    let shadow = (-0.4 * path).exp();
    let t_bar = (-0.2f64 * 2.0).exp();
    let mut cases = Vec::new();
    for interp in Interp::ALL {
        let img = renderer(&vol, &sc, IllumMethod::Back, interp)
            .render_image()
            .unwrap();
        for (what, x, expected) in [
            ("under the slab", 0.5, shadow * t_bar),
            ("shadow beside the slab", 4.6, shadow),
            ("lit table", 8.5, 1.0),
        ] {
            let (px, py) = pixel_of(&sc, &vol, DVec3::new(x, 0.3, 3.0));
            for (c, albedo) in [0.8, 0.6, 0.4].into_iter().enumerate() {
                cases.push(Case {
                    what: format!("{interp:?} {what} (x = {x}), channel {c}"),
                    got: f64::from(pixel(&img, px, py)[c]),
                    expected: albedo * expected,
                });
            }
        }
    }
    check(&cases, TOL);
}

#[test]
fn table_lit_from_behind_receives_nothing() {
    let (vol, mut sc) = slab_over_table(DVec3::new(0.0, 0.3, -1.0));
    sc.background = [0.5; 3];
    let img = renderer(&vol, &sc, IllumMethod::Back, Interp::Reference)
        .render_image()
        .unwrap();
    let (px, py) = pixel_of(&sc, &vol, DVec3::new(8.5, 0.3, 3.0));
    assert_eq!(
        pixel(&img, px, py),
        [0.0; 3],
        "table lit from behind shows black"
    );
    // Beside the table: the background.
    assert_eq!(pixel(&img, 0, 0), [0.5; 3]);
}

#[test]
fn mirror_adds_the_second_view() {
    // --illum none, view along z: direct I1 = c·η·L0·(1 − e^{−σD})/σ; the table adds
    // albedo·L0·e^{−σD}; the mirror adds m·(I1·e^{−σD} + background·e^{−2σD}).
    let (sigma, d, eta, m, albedo, bg) = (0.15, 6.0, 0.8, 0.6, 0.5, 0.3);
    let vol = volume([6, 6, 6], [1.0; 3], &[&|_, _, _| 1.0]);
    let mut sc = scene(vec![material([1.0; 3], eta, 0.0, sigma)], DVec3::Z);
    sc.background = [bg; 3];
    sc.table = Some(Table {
        gap_um: 1.0,
        extent: 2.0,
        albedo: [albedo; 3],
        mirror: m,
    });
    let i1 = eta * (1.0 - (-sigma * d).exp()) / sigma;
    let t = (-sigma * d).exp();
    let expected = i1 + albedo * t + m * (i1 * t + bg * t * t);
    let mut cases = Vec::new();
    for interp in Interp::ALL {
        let img = renderer(&vol, &sc, IllumMethod::None, interp)
            .render_image()
            .unwrap();
        cases.push(Case {
            what: format!("{interp:?} mirror {m}"),
            got: f64::from(pixel(&img, 16, 16)[0]),
            expected,
        });
    }
    check(&cases, TOL);
}

#[test]
fn a_bright_voxel_lands_in_its_projected_pixel() {
    let voxel = [5usize, 9, 7];
    let vol = volume(
        [16, 16, 16],
        [1.0; 3],
        &[&|i, j, k| {
            if [i, j, k] == voxel { 1.0 } else { 0.0 }
        }],
    );
    let centre_world = DVec3::new(5.5 - 8.0, 9.5 - 8.0, 7.5 - 8.0);
    for (yaw, pitch, zoom, pan_x, pan_y) in [
        (0.0, 0.0, 1.0, 0.0, 0.0),
        (30.0, 0.0, 1.5, 0.0, 0.0),
        (-50.0, 25.0, 2.0, 3.0, -5.0),
        (120.0, -40.0, 1.2, -7.0, 4.0),
        (10.0, 70.0, 3.0, 0.0, 9.0),
    ] {
        let mut sc = scene(vec![material([1.0; 3], 1.0, 0.0, 0.0)], DVec3::Z);
        sc.camera = Camera {
            yaw_deg: yaw,
            pitch_deg: pitch,
            zoom,
            pan_x_px: pan_x,
            pan_y_px: pan_y,
            width: 48,
            height: 40,
        };
        let img = renderer(&vol, &sc, IllumMethod::None, Interp::Reference)
            .render_image()
            .unwrap();
        let (best, _) = img
            .rgb
            .iter()
            .enumerate()
            .fold(
                (0, f32::MIN),
                |(bi, bv), (i, p)| if p[0] > bv { (i, p[0]) } else { (bi, bv) },
            );
        let got = ((best as u32) % 48, (best as u32) / 48);
        let want = pixel_of(&sc, &vol, centre_world);
        assert_eq!(
            got, want,
            "yaw {yaw} pitch {pitch} zoom {zoom} pan ({pan_x}, {pan_y}): brightest pixel"
        );
    }
}

#[test]
fn a_label_slab_is_beer_lambert_with_density_one() {
    // A label channel: value 2 in the front half (nearest neighbour, density 1), 0 behind; a
    // grey channel of zeros. Lit and viewed along z: the label slab of depth D gives
    // I = c·η·L0·(1 − e^{−(α_ex+α_em)D})/(α_ex+α_em).
    let (a_ex, a_em, eta) = (0.1, 0.15, 0.9);
    let mut vol = volume(
        [4, 4, 16],
        [1.0; 3],
        &[&|_, _, _| 0.0, &|_, _, k| if k < 8 { 2.0 } else { 0.0 }],
    );
    vol.channels[1].kind = ChannelKind::Label;
    let mut sc = scene(vec![material([1.0; 3], 1.0, 0.0, 0.0)], DVec3::Z);
    let mut materials = std::collections::BTreeMap::new();
    materials.insert(2, material([0.0, 1.0, 0.5], eta, a_ex, a_em));
    sc.labels = Some(sfpview::scene::LabelStyle {
        channel: 1,
        materials,
    });
    let a = a_ex + a_em;
    let expected = eta * (1.0 - (-a * 8.0f64).exp()) / a;
    let mut cases = Vec::new();
    for interp in Interp::ALL {
        let img = renderer(&vol, &sc, IllumMethod::Back, interp)
            .render_image()
            .unwrap();
        for (c, colour) in [0.0, 1.0, 0.5].into_iter().enumerate().skip(1) {
            cases.push(Case {
                what: format!("{interp:?} label slab, channel {c}"),
                got: f64::from(pixel(&img, 16, 16)[c]),
                expected: colour * expected,
            });
        }
    }
    check(&cases, TOL);
}
