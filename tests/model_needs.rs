//! Model no more than the scene needs (issue 12 §4), asserted with the renderer's counters:
//! a light field without excitation absorption gets no illumination pass, a window edit
//! re-illuminates only the fields whose σ^ex it changes, and cropped-away material costs
//! nothing. (Invisible materials: `render::invisible_materials_cost_nothing`.)

use crate::util::synthetic::{material, scene, volume};
use glam::DVec3;
use sfpview::illumination::{IllumMethod, IllumOptions};
use sfpview::model::CellShape;
use sfpview::render::{CounterSnapshot, Counters, Model, Renderer};
use sfpview::scene::{Absorb, Camera, Scene};
use sfpview::viewing::Interp;
use sfpview::volume::{ChannelData, Volume};
use std::sync::Arc;

/// Two smooth 10³ channels (1 µm voxels).
fn two_channels() -> Volume {
    volume(
        [10, 10, 10],
        [1.0; 3],
        &[&|i, j, k| ((i + 2 * j + k) % 7) as f32 / 6.0, &|i, j, k| {
            ((3 * i + j + 2 * k) % 5) as f32 / 4.0
        }],
    )
}

/// Two materials with per-material excitation absorption: field 0 (material 0's column) is
/// absorbed only by material 0, field 1 (material 1's) only by material 1. Lit obliquely,
/// seen obliquely.
fn separate_columns() -> Scene {
    let mut s = scene(
        vec![
            material([1.0, 0.4, 0.2], 0.6, 0.0, 0.05),
            material([0.2, 0.6, 1.0], 0.5, 0.0, 0.08),
        ],
        DVec3::new(0.3, 0.2, 1.0),
    );
    s.channels[0].material.absorb_ex = Absorb::PerMaterial(vec![0.3, 0.0]);
    s.channels[1].material.absorb_ex = Absorb::PerMaterial(vec![0.0, 0.2]);
    s.camera.yaw_deg = 30.0;
    s.camera.pitch_deg = -20.0;
    s
}

fn options(method: IllumMethod) -> IllumOptions {
    IllumOptions {
        method,
        ..IllumOptions::default()
    }
}

/// The model of `s` on `v` with its light fields built (back sampling builds them when a
/// view first reads them: here, as any view but the reference would).
fn model(v: &Volume, s: &Scene, method: IllumMethod) -> Model {
    let m = Model::new(
        Arc::new(v.clone()),
        s.clone(),
        options(method),
        Arc::new(Counters::default()),
    )
    .expect("model");
    m.light().expect("fits in memory");
    m
}

fn image(m: Model, s: &Scene) -> Vec<[f32; 3]> {
    Renderer::new(Arc::new(m), &s.camera, Interp::Trilinear)
        .expect("renderer")
        .render_image()
        .expect("fits in memory")
        .rgb
}

/// The light-field work of building `s` on `v` from nothing.
fn work(v: &Volume, s: &Scene, method: IllumMethod) -> CounterSnapshot {
    let m = model(v, s, method);
    let n = m.counters().snapshot();
    CounterSnapshot { view_rays: 0, ..n }
}

#[test]
fn a_field_without_excitation_absorption_gets_no_illumination_pass() {
    let v = two_channels();
    // Material 1 absorbs no excitation light at all: its field's column is (0, 0).
    let mut s = separate_columns();
    s.channels[1].material.absorb_ex = Absorb::PerMaterial(vec![0.0, 0.0]);
    let with_one = {
        // The same scene with material 1's excitation column made equal to material 0's:
        // one absorbed field, traced once.
        let mut t = s.clone();
        t.channels[0].material.absorb_ex = Absorb::PerMaterial(vec![0.3, 0.3]);
        t.channels[1].material.absorb_ex = Absorb::PerMaterial(vec![0.0, 0.0]);
        t
    };
    for method in [IllumMethod::Template, IllumMethod::Layer, IllumMethod::Back] {
        let m = model(&v, &s, method);
        let n = m.counters().snapshot();
        assert_eq!(
            m.light().unwrap().fields.len(),
            2,
            "{method:?}: two light groups"
        );
        assert_eq!(
            n.light_fields_built, 1,
            "{method:?}: only the absorbed field"
        );
        // The unabsorbed field is L0 everywhere, exactly.
        assert!(
            m.light().unwrap().fields[1]
                .values
                .iter()
                .all(|&v| v == u16::MAX),
            "{method:?}: L ≡ L0"
        );
        // As much tracing as a scene with one absorbed field: the other costs no ray.
        let one = work(&v, &with_one, method);
        assert_eq!(
            (n.light_rays, n.samples),
            (one.light_rays, one.samples),
            "{method:?}: the zero column traced rays"
        );
        // And the picture is the one tracing it would give: back sampling of a σ ≡ 0 field
        // is L0 exactly, so the back-lit images are equal bit for bit.
        if method == IllumMethod::Back {
            let mut traced = s.clone();
            // 1e-300 absorbs nothing measurable but is not 0: the field is traced.
            traced.channels[1].material.absorb_ex = Absorb::PerMaterial(vec![0.0, 1e-300]);
            let t = model(&v, &traced, method);
            assert_eq!(t.counters().snapshot().light_fields_built, 2);
            assert_eq!(
                image(m, &s),
                image(t, &traced),
                "constant field = traced field"
            );
        }
    }
}

#[test]
fn a_window_edit_relights_only_the_fields_whose_sigma_it_changes() {
    let v = two_channels();
    let s = separate_columns();
    for method in [IllumMethod::Template, IllumMethod::Layer, IllumMethod::Back] {
        let base = model(&v, &s, method);
        let before = base.counters().snapshot();
        assert_eq!(before.light_fields_built, 2, "{method:?}");
        // Material 1's window: only field 1 has material 1 in its σ^ex.
        let mut edited = s.clone();
        edited.channels[1].window = [0.1, 0.7];
        let (m, rebuilt) = base
            .update(edited.clone(), options(method))
            .expect("update");
        m.light().unwrap();
        let d = base.counters().snapshot() - before;
        assert!(rebuilt.light && rebuilt.grid, "{method:?}: {rebuilt:?}");
        assert_eq!(d.light_fields_built, 1, "{method:?}: one field relit");
        assert_eq!(
            m.light().unwrap().fields[0].values,
            base.light().unwrap().fields[0].values,
            "{method:?}: field 0 kept"
        );
        // The pass is one field's: half the rays of relighting both with layer
        // interpolation (one pass per field); template rays and back sampling trace one ray
        // for all fields together, so there it is as many rays as one pass.
        let fresh = model(&v, &edited, method);
        let full = fresh.counters().snapshot();
        let passes = if method == IllumMethod::Layer { 2 } else { 1 };
        assert_eq!(passes * d.light_rays, full.light_rays, "{method:?}: rays");
        // The result is the fresh model's.
        assert_eq!(
            m.light().unwrap().fields[1].values,
            fresh.light().unwrap().fields[1].values,
            "{method:?}: field 1 as built anew"
        );
        assert_eq!(image(m, &edited), image(fresh, &edited), "{method:?}");

        // A window on a material no field's σ^ex contains: no pass at all.
        let mut dark = s.clone();
        dark.channels[0].material.absorb_ex = Absorb::PerMaterial(vec![0.0, 0.0]);
        dark.channels[1].material.absorb_ex = Absorb::PerMaterial(vec![0.2, 0.2]);
        let base = model(&v, &dark, method);
        let before = base.counters().snapshot();
        let mut edited = dark.clone();
        edited.channels[0].window = [0.2, 0.9];
        let (m, rebuilt) = base.update(edited, options(method)).expect("update");
        m.light().unwrap();
        let d = base.counters().snapshot() - before;
        assert!(rebuilt.grid, "{method:?}");
        assert_eq!(
            (d.light_fields_built, d.light_rays),
            (0, 0),
            "{method:?}: a window outside every σ^ex relit"
        );
    }
}

#[test]
fn cropped_away_material_costs_nothing() {
    // The window's crop box is a volume of the box's voxels (`app::crop::crop_volume`): its
    // model does the work of a volume that size, and none for the voxels cropped away.
    let full = volume(
        [24, 20, 16],
        [1.0; 3],
        &[&|i, j, k| ((i * j + k) % 9) as f32 / 8.0],
    );
    let (lo, hi) = ([4, 6, 2], [14, 12, 10]);
    let cropped = sfpview::app::crop::crop_volume(&full, lo, hi);
    assert_eq!(cropped.dims, [10, 6, 8]);
    let alone = volume(
        [10, 6, 8],
        [1.0; 3],
        &[&|i, j, k| (((i + 4) * (j + 6) + k + 2) % 9) as f32 / 8.0],
    );
    let s = scene(
        vec![material([1.0; 3], 0.5, 0.2, 0.1)],
        DVec3::new(0.2, 0.4, 1.0),
    );
    for method in [IllumMethod::Template, IllumMethod::Layer, IllumMethod::Back] {
        let a = work(&cropped, &s, method);
        let b = work(&alone, &s, method);
        let f = work(&full, &s, method);
        assert_eq!(a, b, "{method:?}: the crop = a volume of its voxels");
        assert!(
            a.samples * 5 < f.samples,
            "{method:?}: crop {} samples vs full {}",
            a.samples,
            f.samples
        );
    }
}

/// A sparse stack: a few blobs over dim noise, one-voxel lines, a bright corner voxel.
fn sparse(i: usize, j: usize, k: usize, seed: usize) -> f32 {
    let noise = ((i * 31 + j * 17 + k * 7 + seed * 13) % 11) as f32 / 10.0;
    let (x, y, z) = (
        i as f32 - 14.0,
        j as f32 - 10.0,
        k as f32 - 8.0 - seed as f32,
    );
    let blob = if x * x + y * y + z * z < 30.0 {
        8.0
    } else {
        0.0
    };
    let line = if i == 3 + seed && j == 20 { 5.0 } else { 0.0 };
    let corner = if (i, j, k) == (0, 0, 0) { 9.0 } else { 0.0 };
    noise + blob + line + corner
}

/// The synthetic f32 channels of `v` as u16: `1000·max(x, 0)`, non-finite values 0.
fn to_u16_times_1000(v: &mut Volume) {
    for ch in &mut v.channels {
        let ChannelData::F32(values) = &ch.data else {
            unreachable!("synthetic channels are f32")
        };
        let ints = values
            .iter()
            .map(|&x| {
                if x.is_finite() {
                    (x.max(0.0) * 1000.0) as u16
                } else {
                    0
                }
            })
            .collect();
        ch.data = ChannelData::U16(ints);
    }
}

/// `s`'s camera turned to the five views the comparisons render: along the axes, oblique,
/// and grazing (a pitch just short of 90°).
fn five_views(s: &Scene) -> impl Iterator<Item = Camera> + '_ {
    [
        (0.0, 0.0),
        (90.0, 0.0),
        (0.0, 90.0),
        (37.0, -23.0),
        (10.0, 89.99),
    ]
    .into_iter()
    .map(|(yaw, pitch)| Camera {
        yaw_deg: yaw,
        pitch_deg: pitch,
        ..s.camera
    })
}

/// Every fast mode on every view of `scene` (several views, axis and oblique) renders the
/// same pixels with and without empty-space skipping.
fn assert_skipping_changes_nothing(v: &Volume, s: &Scene, what: &str) {
    let m = model(v, s, IllumMethod::Template);
    let cells = m
        .grid()
        .view_cells()
        .expect("a fresh model has its cell map");
    for shape in [
        CellShape::Voxel,
        CellShape::Square(0),
        CellShape::Square(1),
        CellShape::Square(2),
        CellShape::Cube,
    ] {
        let map = cells.map(shape);
        assert!(
            map.count() < cells.len(),
            "{what}: some {shape:?} cells are empty"
        );
    }
    let plain = Arc::new(m.without_empty_space_skipping());
    let m = Arc::new(m);
    for camera in five_views(s) {
        let (yaw, pitch) = (camera.yaw_deg, camera.pitch_deg);
        for interp in [
            Interp::Template,
            Interp::Nearest,
            Interp::Bilinear,
            Interp::Trilinear,
        ] {
            let render = |m: &Arc<Model>| {
                Renderer::new(Arc::clone(m), &camera, interp)
                    .expect("renderer")
                    .render_image()
                    .expect("fits in memory")
                    .rgb
            };
            let (skipped, every) = (render(&m), render(&plain));
            assert!(
                every.iter().any(|p| p.iter().any(|&c| c > 0.0)),
                "{what}: something is seen at yaw {yaw}, pitch {pitch}"
            );
            let differ: Vec<usize> = (0..every.len())
                .filter(|&i| skipped[i] != every[i])
                .collect();
            assert!(
                differ.is_empty(),
                "{what}: {interp:?} at yaw {yaw}, pitch {pitch} differs with skipping at {} pixels, first {:?}: {:?} against {:?}",
                differ.len(),
                differ.first(),
                differ.first().map(|&i| skipped[i]),
                differ.first().map(|&i| every[i])
            );
        }
    }
}

#[test]
fn skipping_empty_space_changes_no_pixel() {
    // Float channels with the window's low end above the noise, values at and just below it,
    // NaN, ±∞ and negative values.
    let mut v = volume(
        [28, 24, 18],
        [0.5, 0.5, 1.0],
        &[
            &|i, j, k| sparse(i, j, k, 0),
            &|i, j, k| match (i + j + k) % 97 {
                0 => f32::NAN,
                1 => f32::NEG_INFINITY,
                2 => -3.0,
                3 => 2.0,
                4 => 2.0 - 1e-6,
                _ => sparse(i, j, k, 2),
            },
        ],
    );
    let mut s = scene(
        vec![
            material([1.0, 0.5, 0.2], 0.8, 0.2, 0.2),
            material([0.2, 0.6, 1.0], 0.6, 0.1, 0.1),
        ],
        DVec3::new(0.4, -0.3, 1.0),
    );
    s.channels[0].window = [1.5, 9.0];
    s.channels[1].window = [2.0, 9.0];
    s.camera.width = 40;
    s.camera.height = 36;
    assert_skipping_changes_nothing(&v, &s, "f32");
    // The same as u16 (read in place, the integer threshold), and with a probe through
    // empty space and the blob (read apart from the cell map).
    to_u16_times_1000(&mut v);
    s.channels[0].window = [1500.0, 9000.0];
    s.channels[1].window = [1999.0, 9000.0];
    assert_skipping_changes_nothing(&v, &s, "u16");
    s.probe = Some(sfpview::scene::defaults::default_probe(&v));
    assert_skipping_changes_nothing(&v, &s, "u16 with a probe");
}

#[test]
fn skipping_empty_space_changes_no_pixel_of_labels() {
    // An integer channel of three labelled blobs, opened as labels by the defaults.
    let mut v = volume(
        [24, 20, 16],
        [1.0; 3],
        &[&|i, j, k| {
            let d = |c: [f32; 3]| {
                let (x, y, z) = (i as f32 - c[0], j as f32 - c[1], k as f32 - c[2]);
                x * x + y * y + z * z
            };
            if d([6.0, 6.0, 5.0]) < 16.0 {
                1.0
            } else if d([16.0, 12.0, 9.0]) < 20.0 {
                2.0
            } else if d([8.0, 15.0, 11.0]) < 9.0 {
                7.0
            } else {
                0.0
            }
        }],
    );
    for ch in &mut v.channels {
        let ChannelData::F32(values) = &ch.data else {
            unreachable!("synthetic channels are f32")
        };
        ch.data = ChannelData::U16(values.iter().map(|&x| x as u16).collect());
    }
    let mut s = sfpview::scene::defaults::default_scene(&v);
    assert!(s.labels.is_some(), "the channel opens as labels");
    s.camera.width = 40;
    s.camera.height = 36;
    assert_skipping_changes_nothing(&v, &s, "labels");
}

#[test]
fn the_specialised_walk_of_more_than_64_planes_changes_no_pixel_and_no_count() {
    // Walks of up to 150 planes (the specialised walk reads its cells' occupancy 64 samples
    // at a time): gappy noise, so occupied and empty samples alternate across the ends of
    // the 64-sample chunks, and a second channel that absorbs strongly where x > 100, so
    // that rays stop in a later chunk.
    let c0 = |i: usize, j: usize, k: usize| {
        if (i * 7 + j * 3 + k) % 5 < 2 {
            2.0 + (i % 13) as f32
        } else {
            0.0
        }
    };
    let c1 = |i: usize, j: usize, k: usize| {
        if i > 100 && (j + k).is_multiple_of(3) {
            9.0
        } else {
            0.0
        }
    };
    let v = volume([150, 9, 7], [0.5, 0.5, 0.5], &[&c0, &c1]);
    let mut s = scene(
        vec![
            material([1.0, 0.5, 0.2], 0.7, 0.3, 0.4),
            material([0.2, 0.6, 1.0], 0.7, 3.0, 0.4),
        ],
        DVec3::new(0.4, -0.3, 1.0),
    );
    for ch in &mut s.channels {
        ch.window = [1.0, 9.0];
    }
    // Zoomed so that the box's 4.5 × 3.5 µm end fills most of the view along x.
    s.camera.width = 24;
    s.camera.height = 20;
    s.camera.zoom = 14.0;
    let m = Arc::new(model(&v, &s, IllumMethod::Template));
    assert_eq!(m.light().expect("light").fields.len(), 1, "one light field");
    assert_eq!(m.materials().emission.len(), 1, "one emission group");
    let samples = || m.counters().snapshot().samples;
    for (yaw, pitch) in [(90.0, 0.0), (-90.0, 0.0), (80.0, 7.0), (-97.0, -4.0)] {
        let camera = Camera {
            yaw_deg: yaw,
            pitch_deg: pitch,
            ..s.camera
        };
        let renderer = Renderer::new(Arc::clone(&m), &camera, Interp::Bilinear).expect("renderer");
        let before = samples();
        let special = renderer.render_image().expect("fits").rgb;
        let between = samples();
        let general = renderer
            .with_general_walks()
            .render_image()
            .expect("fits")
            .rgb;
        let (special_n, general_n) = (between - before, samples() - between);
        assert_eq!(
            special, general,
            "pixels differ at yaw {yaw}, pitch {pitch}"
        );
        assert_eq!(
            special_n, general_n,
            "samples differ at yaw {yaw}, pitch {pitch}"
        );
        // About 200 rays cross the box along x: walks of more than 64 planes.
        assert!(
            special_n > 64 * 100,
            "yaw {yaw}, pitch {pitch}: {special_n} samples"
        );
    }
}

#[test]
fn the_specialised_walks_change_no_pixel() {
    // One to four channels, f32 (NaN, ±∞, negative values) and u16, sharing one light field
    // and one emission group (absorption by material; alike for emission, so T̄ of the
    // background shares that group too): the common scene the bilinear walk is specialised
    // for; with termination and with a background.
    let channel = |seed: usize| {
        move |i: usize, j: usize, k: usize| match (i + 3 * j + k + seed) % 89 {
            0 => f32::NAN,
            1 => f32::INFINITY,
            2 => -2.0,
            _ => sparse(i, j, k, seed),
        }
    };
    let (c0, c1, c2, c3) = (channel(0), channel(1), channel(2), channel(3));
    let all: [&dyn Fn(usize, usize, usize) -> f32; 4] = [&c0, &c1, &c2, &c3];
    let colours = [
        [1.0, 0.5, 0.2],
        [0.2, 0.6, 1.0],
        [0.3, 1.0, 0.3],
        [1.0, 1.0, 0.2],
    ];
    for n in 1..=4 {
        let mut v = volume([26, 22, 17], [0.5, 0.5, 1.0], &all[..n]);
        let mut s = scene(
            (0..n)
                .map(|c| material(colours[c], 0.7, 0.15 + 0.05 * c as f64, 0.1))
                .collect(),
            DVec3::new(0.4, -0.3, 1.0),
        );
        s.background = [0.1, 0.05, 0.0];
        for ch in &mut s.channels {
            ch.window = [1.0, 9.0];
        }
        s.camera.width = 34;
        s.camera.height = 30;
        for ints in [false, true] {
            if ints {
                to_u16_times_1000(&mut v);
                for ch in &mut s.channels {
                    ch.window = [1000.0, 9000.0];
                }
            }
            let what = format!("{n} channel(s), {}", if ints { "u16" } else { "f32" });
            let m = Arc::new(model(&v, &s, IllumMethod::Template));
            assert_eq!(
                m.light().expect("light").fields.len(),
                1,
                "{what}: one light field"
            );
            assert_eq!(
                m.materials().emission.len(),
                1,
                "{what}: one emission group"
            );
            assert!(
                m.materials().mean_group.is_none_or(|g| g == 0),
                "{what}: T̄ of it"
            );
            for camera in five_views(&s) {
                let (yaw, pitch) = (camera.yaw_deg, camera.pitch_deg);
                let renderer =
                    Renderer::new(Arc::clone(&m), &camera, Interp::Bilinear).expect("renderer");
                let special = renderer.render_image().expect("fits").rgb;
                let general = renderer
                    .with_general_walks()
                    .render_image()
                    .expect("fits")
                    .rgb;
                assert!(
                    general.iter().any(|p| p.iter().any(|&c| c > 0.2)),
                    "{what}: something is seen at yaw {yaw}, pitch {pitch}"
                );
                let differ = (0..general.len())
                    .filter(|&i| special[i] != general[i])
                    .count();
                assert_eq!(
                    differ, 0,
                    "{what}: pixels differ at yaw {yaw}, pitch {pitch}"
                );
            }
        }
    }
}
