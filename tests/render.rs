//! The renderer's framework: light fields counted, trilinear against reference, any set of
//! pixels, edits that rebuild only what they must, the screen mask, `sfpview render`.

use crate::util::synthetic::{material, renderer, scene, volume};
use clap::Parser as _;
use glam::DVec3;
use sfpview::illumination::{IllumMethod, IllumOptions};
use sfpview::image_error::eq1_percent;
use sfpview::model::IndexBox;
use sfpview::render::{Counters, Model, Renderer};
use sfpview::scene::{Absorb, Probe, Table};
use sfpview::viewing::Interp;
use sfpview::volume::Volume;
use std::sync::Arc;

fn model(vol: &Volume, sc: &sfpview::scene::Scene, method: IllumMethod) -> Model {
    let options = IllumOptions {
        method,
        ..IllumOptions::default()
    };
    Model::new(
        Arc::new(vol.clone()),
        sc.clone(),
        options,
        Arc::new(Counters::default()),
    )
    .expect("test model")
}

/// A small blobby two-channel volume: a few Gaussian blobs per channel.
fn blobby(n: usize) -> Volume {
    let blob = |c: [f64; 3], r: f64| {
        move |i: usize, j: usize, k: usize| {
            let d2 =
                (i as f64 - c[0]).powi(2) + (j as f64 - c[1]).powi(2) + (k as f64 - c[2]).powi(2);
            (-d2 / (2.0 * r * r)).exp()
        }
    };
    let n_f = n as f64;
    let a = blob([0.3 * n_f, 0.4 * n_f, 0.5 * n_f], 0.12 * n_f);
    let b = blob([0.7 * n_f, 0.6 * n_f, 0.4 * n_f], 0.08 * n_f);
    let c = blob([0.5 * n_f, 0.3 * n_f, 0.7 * n_f], 0.1 * n_f);
    volume(
        [n, n, n / 2 + 2],
        [1.0, 1.0, 1.6],
        &[
            &|i, j, k| (a(i, j, k) + 0.8 * b(i, j, k)) as f32,
            &|i, j, k| (c(i, j, k) * 1.2) as f32,
        ],
    )
}

fn blobby_scene() -> sfpview::scene::Scene {
    let mut sc = scene(
        vec![
            material([1.0, 0.4, 0.1], 0.6, 0.3, 0.2),
            material([0.1, 0.6, 1.0], 0.5, 0.2, 0.25),
        ],
        DVec3::new(0.4, 0.5, 1.0),
    );
    sc.camera.yaw_deg = 25.0;
    sc.camera.pitch_deg = -15.0;
    sc.camera.width = 40;
    sc.camera.height = 40;
    sc.background = [0.05, 0.05, 0.1];
    sc.table = Some(Table {
        gap_um: 1.0,
        extent: 1.5,
        albedo: [0.6; 3],
        mirror: 0.2,
    });
    sc
}

#[test]
fn light_fields_are_counted_per_distinct_excitation_column() {
    let vol = volume(
        [6, 6, 6],
        [1.0; 3],
        &[&|_, _, _| 0.5, &|i, _, _| i as f32 / 6.0],
    );
    // Scalar absorption: both materials share one field.
    let sc = scene(
        vec![
            material([1.0; 3], 1.0, 0.1, 0.1),
            material([1.0; 3], 1.0, 0.2, 0.1),
        ],
        DVec3::Z,
    );
    let m = model(&vol, &sc, IllumMethod::Back);
    // Back sampling's fields are built when first read (the reference reads none).
    assert_eq!(m.counters().snapshot().light_fields_built, 0);
    assert_eq!(m.light().unwrap().fields.len(), 1);
    let n = m.counters().snapshot();
    assert_eq!(n.light_fields_built, 1, "scalar absorption: fields");
    assert_eq!(n.light_rays, 216, "one back ray per light-field point");
    // Distinct columns: α^ex[·][0] ≠ α^ex[·][1].
    let mut sc2 = sc.clone();
    sc2.channels[0].material.absorb_ex = Absorb::PerMaterial(vec![0.1, 0.3]);
    sc2.channels[1].material.absorb_ex = Absorb::PerMaterial(vec![0.2, 0.05]);
    let m2 = model(&vol, &sc2, IllumMethod::Back);
    assert_eq!(m2.light().unwrap().fields.len(), 2);
    assert_eq!(
        m2.counters().snapshot().light_fields_built,
        2,
        "distinct columns: fields"
    );
    // Equal lists are one column again.
    let mut sc3 = sc.clone();
    sc3.channels[0].material.absorb_ex = Absorb::PerMaterial(vec![0.1, 0.3]);
    sc3.channels[1].material.absorb_ex = Absorb::PerMaterial(vec![0.1, 0.3]);
    let m3 = model(&vol, &sc3, IllumMethod::Back);
    assert_eq!(m3.light().unwrap().fields.len(), 2);
    assert_eq!(
        m3.counters().snapshot().light_fields_built,
        2,
        "columns (0.1, 0.1) and (0.3, 0.3) differ"
    );
    // --illum none: no field, no light ray.
    let m4 = model(&vol, &sc, IllumMethod::None);
    let n4 = m4.counters().snapshot();
    assert_eq!(
        (n4.light_fields_built, n4.light_rays, n4.samples),
        (0, 0, 0),
        "--illum none"
    );
    assert!(m4.light().unwrap().fields.is_empty());
}

#[test]
fn invisible_materials_cost_nothing() {
    let vol2 = volume(
        [6, 6, 6],
        [1.0; 3],
        &[&|i, j, _| (i * j) as f32 / 25.0, &|_, _, k| k as f32 / 5.0],
    );
    let vol1 = volume([6, 6, 6], [1.0; 3], &[&|i, j, _| (i * j) as f32 / 25.0]);
    let mut sc2 = scene(
        vec![
            material([1.0, 0.5, 0.0], 1.0, 0.2, 0.1),
            material([0.0, 1.0, 1.0], 1.0, 0.2, 0.3),
        ],
        DVec3::new(0.2, 0.1, 1.0),
    );
    sc2.channels[1].material.visible = false;
    sc2.camera.yaw_deg = 30.0;
    let mut sc1 = sc2.clone();
    sc1.channels.truncate(1);
    let m2 = model(&vol2, &sc2, IllumMethod::Back);
    let m1 = model(&vol1, &sc1, IllumMethod::Back);
    assert_eq!(
        m2.grid().grey_materials,
        vec![0],
        "only the visible channel is stored"
    );
    assert_eq!(m2.materials().light.len(), 1);
    let r2 = Renderer::new(Arc::new(m2), &sc2.camera, Interp::Trilinear).unwrap();
    let r1 = Renderer::new(Arc::new(m1), &sc1.camera, Interp::Trilinear).unwrap();
    assert_eq!(
        r2.render_image().unwrap(),
        r1.render_image().unwrap(),
        "hidden channel = absent channel"
    );
    assert_eq!(
        r2.model().counters().snapshot(),
        r1.model().counters().snapshot(),
        "hidden channel does no work"
    );
}

#[test]
fn trilinear_is_within_one_percent_of_reference() {
    let vol = blobby(24);
    let sc = blobby_scene();
    let reference = renderer(&vol, &sc, IllumMethod::Back, Interp::Reference)
        .render_image()
        .unwrap();
    let tri = renderer(&vol, &sc, IllumMethod::Back, Interp::Trilinear)
        .render_image()
        .unwrap();
    let err = eq1_percent(&reference.to_rgb8(), &tri.to_rgb8());
    let lit = reference.to_rgb8().iter().filter(|&&v| v > 10).count();
    assert!(
        lit > 300,
        "the scene shows something ({lit} bright components)"
    );
    assert!(err < 1.0, "trilinear vs reference: Eq. 1 = {err:.3} %");
}

/// Deterministic pseudo-random numbers (xorshift).
fn xorshift(state: &mut u64) -> u64 {
    *state ^= *state << 13;
    *state ^= *state >> 7;
    *state ^= *state << 17;
    *state
}

#[test]
fn any_subset_of_pixels_equals_the_full_render_bit_for_bit() {
    let vol = blobby(16);
    let sc = blobby_scene();
    for interp in [Interp::Trilinear, Interp::Reference] {
        let r = renderer(&vol, &sc, IllumMethod::Back, interp);
        let full = r.render_image().unwrap();
        let mut seed = 0x9E37_79B9_7F4A_7C15;
        let pixels: Vec<[u32; 2]> = (0..300)
            .map(|_| {
                let v = xorshift(&mut seed);
                [(v % 40) as u32, ((v >> 20) % 40) as u32]
            })
            .collect();
        let mut out = vec![[0f32; 3]; pixels.len()];
        r.render_pixels(&pixels, &mut out).unwrap();
        for (p, got) in pixels.iter().zip(&out) {
            let want = full.rgb[(p[1] * 40 + p[0]) as usize];
            assert_eq!(
                got.map(f32::to_bits),
                want.map(f32::to_bits),
                "{interp:?} pixel {p:?}"
            );
        }
        let mut short = vec![[0f32; 3]; 3];
        assert!(
            r.render_pixels(&pixels, &mut short).is_err(),
            "length mismatch is an error"
        );
    }
}

#[test]
fn display_rounds_half_away_from_zero_and_clamps() {
    use sfpview::render::display_u8;
    assert_eq!(display_u8(0.5 / 255.0), 1);
    assert_eq!(display_u8(0.49 / 255.0), 0);
    assert_eq!(display_u8(-1.0), 0);
    assert_eq!(display_u8(7.0), 255);
    assert_eq!(display_u8(f32::NAN), 0);
    assert_eq!(display_u8(128.5 / 255.0), 129);
}

#[test]
fn edits_rebuild_only_what_depends_on_them() {
    let vol = blobby(12);
    let mut sc = blobby_scene();
    sc.probe = Some(Probe {
        a_um: DVec3::new(3.0, 3.0, 4.0),
        b_um: Some(DVec3::new(6.0, 5.0, 6.0)),
        radius_um: 0.8,
        material: material([1.0; 3], 1.0, 0.1, 0.1),
    });
    let options = IllumOptions {
        method: IllumMethod::Back,
        ..IllumOptions::default()
    };
    let base = Arc::new(model(&vol, &sc, IllumMethod::Back));
    // Back sampling's fields are built when first read (the reference reads none).
    assert!(base.light_built().is_none());
    assert_eq!(base.light().unwrap().fields.len(), 1);
    let fields0 = base.counters().snapshot().light_fields_built;
    assert_eq!(fields0, 1);
    let fresh = |s: &sfpview::scene::Scene| {
        Renderer::new(
            Arc::new(model(&vol, s, IllumMethod::Back)),
            &s.camera,
            Interp::Trilinear,
        )
        .unwrap()
        .render_image()
        .unwrap()
    };
    let check_equal = |edited: &Model, s: &sfpview::scene::Scene, what: &str| {
        let r = Renderer::new(Arc::new(edited.clone()), &s.camera, Interp::Trilinear).unwrap();
        assert_eq!(
            r.render_image().unwrap(),
            fresh(s),
            "{what}: edited model = fresh model"
        );
    };

    // A colour, a viewing absorption, the exposure: keep the grid and the light fields.
    let mut look = sc.clone();
    look.channels[0].material.color = [0.2, 0.9, 0.3];
    look.channels[1].material.absorb_em = Absorb::Scalar(0.4);
    look.exposure = 1.7;
    let (m, rebuilt) = base.update(look.clone(), options).unwrap();
    assert!(
        !rebuilt.light && !rebuilt.grid && rebuilt.look,
        "colour edit: {rebuilt:?}"
    );
    assert!(
        Arc::ptr_eq(m.light().unwrap(), base.light().unwrap())
            && Arc::ptr_eq(m.grid(), base.grid())
    );
    assert_eq!(
        base.counters().snapshot().light_fields_built,
        fields0,
        "no relight"
    );
    check_equal(&m, &look, "colour");

    // A window: that channel's grid values and the light fields.
    let mut window = sc.clone();
    window.channels[1].window = [0.1, 0.8];
    let (m, rebuilt) = base.update(window.clone(), options).unwrap();
    assert!(
        rebuilt.grid && rebuilt.light && rebuilt.changed_blocks.is_empty(),
        "{rebuilt:?}"
    );
    check_equal(&m, &window, "window");

    // An excitation absorption or the light: relight, same grid.
    let mut ex = sc.clone();
    ex.channels[0].material.absorb_ex = Absorb::Scalar(0.6);
    ex.light.direction = DVec3::new(-0.3, 0.2, 1.0).try_normalize().unwrap();
    let (m, rebuilt) = base.update(ex.clone(), options).unwrap();
    assert!(rebuilt.light && !rebuilt.grid, "{rebuilt:?}");
    assert!(Arc::ptr_eq(m.grid(), base.grid()));
    check_equal(&m, &ex, "excitation and light");

    // The probe moves: the probe block is replaced; old and new blocks are reported.
    let mut moved = sc.clone();
    if let Some(p) = moved.probe.as_mut() {
        p.a_um = DVec3::new(8.0, 8.0, 3.0);
        p.b_um = None;
    }
    let (m, rebuilt) = base.update(moved.clone(), options).unwrap();
    assert!(rebuilt.grid && rebuilt.light, "{rebuilt:?}");
    assert_eq!(rebuilt.changed_blocks.len(), 2, "old and new probe blocks");
    check_equal(&m, &moved, "probe move");

    // A camera change touches nothing but the view.
    let r = Renderer::new(Arc::clone(&base), &sc.camera, Interp::Trilinear).unwrap();
    let before = base.counters().snapshot();
    let mut cam = sc.camera;
    cam.yaw_deg = -60.0;
    let r2 = r.with_view(&cam, Interp::Reference).unwrap();
    assert!(Arc::ptr_eq(r2.model(), &base));
    assert_eq!(
        base.counters().snapshot(),
        before,
        "a view change does no model work"
    );
}

#[test]
fn screen_mask_covers_every_pixel_a_changed_block_can_reach() {
    // A bright voxel added to a dim volume: every pixel that changes lies in the mask.
    let voxel = [4usize, 7, 3];
    let dim = |i: usize, j: usize, k: usize| ((i + 2 * j + 3 * k) % 5) as f32 * 0.05;
    let vol0 = volume([10, 10, 8], [1.0, 1.0, 1.5], &[&dim]);
    let vol1 = volume(
        [10, 10, 8],
        [1.0, 1.0, 1.5],
        &[&|i, j, k| {
            if [i, j, k] == voxel {
                1.0
            } else {
                dim(i, j, k)
            }
        }],
    );
    let mut sc = scene(vec![material([1.0; 3], 1.0, 0.0, 0.2)], DVec3::Z);
    sc.camera.yaw_deg = 40.0;
    sc.camera.pitch_deg = 30.0;
    sc.camera.zoom = 1.5;
    sc.table = Some(Table {
        gap_um: 2.0,
        extent: 2.0,
        albedo: [0.0; 3],
        mirror: 0.8,
    });
    let r0 = renderer(&vol0, &sc, IllumMethod::None, Interp::Trilinear);
    let r1 = renderer(&vol1, &sc, IllumMethod::None, Interp::Trilinear);
    let (a, b) = (r0.render_image().unwrap(), r1.render_image().unwrap());
    let block = IndexBox {
        lo: voxel,
        hi: [voxel[0] + 1, voxel[1] + 1, voxel[2] + 1],
    };
    let mask = r0.pixels_meeting(&[block]);
    let changed: Vec<usize> = (0..a.rgb.len()).filter(|&i| a.rgb[i] != b.rgb[i]).collect();
    assert!(!changed.is_empty(), "the voxel shows");
    for i in &changed {
        assert!(mask[*i], "changed pixel {i} outside the mask");
    }
    let marked = mask.iter().filter(|&&m| m).count();
    assert!(
        marked < mask.len() / 2,
        "the mask is local ({marked} of {})",
        mask.len()
    );
}

#[test]
fn methods_not_built_yet_are_clear_errors() {
    let vol = volume([4, 4, 4], [1.0; 3], &[&|_, _, _| 1.0]);
    let sc = scene(vec![material([1.0; 3], 1.0, 0.1, 0.1)], DVec3::Z);
    // Option combinations that mean nothing are errors naming the option.
    for (method, rho, light_reduce, needle) in [
        (IllumMethod::Template, 0, 1, "--rho"),
        (IllumMethod::Template, 1, 0, "--light-reduce"),
        (IllumMethod::Layer, 1, 2, "--light-reduce"),
        (IllumMethod::Back, 4, 1, "--rho"),
    ] {
        let options = IllumOptions {
            method,
            rho,
            light_reduce,
        };
        let err = Model::new(Arc::new(vol.clone()), sc.clone(), options, Arc::default())
            .unwrap_err()
            .to_string();
        assert!(
            err.contains(needle),
            "{method:?} rho {rho} R {light_reduce}: {err}"
        );
    }
}

// ---------------------------------------------------------------------------------------
// `sfpview render`.

fn render_args(argv: &[&str]) -> sfpview::cli::render::RenderArgs {
    let mut full = vec!["sfpview", "render", "--sample"];
    full.extend_from_slice(argv);
    match sfpview::cli::Cli::try_parse_from(full)
        .expect("render arguments")
        .command
    {
        Some(sfpview::cli::Command::Render(args)) => *args,
        other => panic!("not a render command: {other:?}"),
    }
}

fn files_in(dir: &std::path::Path) -> Vec<String> {
    let mut v: Vec<String> = std::fs::read_dir(dir)
        .expect("read dir")
        .map(|e| {
            e.expect("dir entry")
                .file_name()
                .to_string_lossy()
                .into_owned()
        })
        .collect();
    v.sort();
    v
}

#[test]
fn cli_writes_png_and_float_tiff() {
    let dir = tempfile::tempdir().unwrap();
    let vol = blobby(12);
    let png = dir.path().join("out.png");
    let tif = dir.path().join("out.TIF");
    let common = [
        "--interp",
        "trilinear",
        "--illum",
        "back",
        "--width",
        "24",
        "--height",
        "20",
        "--yaw",
        "-30",
    ];
    let mut argv: Vec<&str> = common.to_vec();
    let png_s = png.to_str().unwrap().to_owned();
    argv.extend(["-o", &png_s]);
    sfpview::cli::render::render_volume(&render_args(&argv), vol.clone()).unwrap();
    let mut argv: Vec<&str> = common.to_vec();
    let tif_s = tif.to_str().unwrap().to_owned();
    argv.extend(["-o", &tif_s]);
    sfpview::cli::render::render_volume(&render_args(&argv), vol.clone()).unwrap();
    assert_eq!(
        files_in(dir.path()),
        vec!["out.TIF", "out.png"],
        "no temp files left"
    );

    // The same render in-process.
    let args = render_args(&argv);
    let sc = sfpview::cli::render::scene_for(&args, &vol).unwrap();
    assert_eq!(
        (sc.camera.width, sc.camera.height, sc.camera.yaw_deg),
        (24, 20, -30.0)
    );
    let want = renderer(&vol, &sc, IllumMethod::Back, Interp::Trilinear)
        .render_image()
        .unwrap();

    let decoded = image::open(&png).unwrap().to_rgb8();
    assert_eq!(decoded.dimensions(), (24, 20));
    assert_eq!(decoded.into_raw(), want.to_rgb8(), "PNG = display image");

    let mut dec = tiff::decoder::Decoder::new(std::fs::File::open(&tif).unwrap()).unwrap();
    assert_eq!(dec.dimensions().unwrap(), (24, 20));
    assert_eq!(dec.colortype().unwrap(), tiff::ColorType::RGB(32));
    match dec.read_image().unwrap() {
        tiff::decoder::DecodingResult::F32(v) => {
            let flat: Vec<f32> = want.rgb.iter().flatten().copied().collect();
            assert_eq!(v, flat, "TIFF = linear exposure·I");
        }
        other => panic!("TIFF not float: {other:?}"),
    }
}

#[test]
fn cli_refuses_a_bad_extension_and_leaves_no_file_on_error() {
    let dir = tempfile::tempdir().unwrap();
    let vol = blobby(8);
    let bad = dir.path().join("out.jpg");
    let bad_s = bad.to_str().unwrap().to_owned();
    let err = sfpview::cli::render::render_volume(
        &render_args(&["--interp", "trilinear", "--illum", "none", "-o", &bad_s]),
        vol.clone(),
    )
    .unwrap_err();
    assert!(format!("{err:#}").contains(".jpg"), "{err:#}");
    // A failing render (an empty image) leaves nothing behind.
    let png = dir.path().join("out.png");
    let png_s = png.to_str().unwrap().to_owned();
    let err = sfpview::cli::render::render_volume(
        &render_args(&["--width", "0", "--illum", "none", "-o", &png_s]),
        vol,
    )
    .unwrap_err();
    assert!(
        format!("{err:#}").contains("out.png"),
        "error names the output: {err:#}"
    );
    assert!(
        files_in(dir.path()).is_empty(),
        "{:?}",
        files_in(dir.path())
    );
}

#[test]
fn cli_binary_reports_one_error_line() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("x.png");
    let missing = dir.path().join("missing.tif");
    let output = std::process::Command::new(env!("CARGO_BIN_EXE_sfpview"))
        .args(["render"])
        .arg(&missing)
        .arg("-o")
        .arg(&out)
        .output()
        .unwrap();
    assert!(!output.status.success());
    let stderr = String::from_utf8_lossy(&output.stderr);
    assert!(
        stderr.starts_with("error:") && stderr.trim_end().lines().count() == 1,
        "{stderr}"
    );
    assert!(stderr.contains("missing.tif"), "{stderr}");
    assert!(files_in(dir.path()).is_empty());
    let output = std::process::Command::new(env!("CARGO_BIN_EXE_sfpview"))
        .args(["render"])
        .arg(&missing)
        .arg("-o")
        .arg(dir.path().join("x.bmp"))
        .output()
        .unwrap();
    let stderr = String::from_utf8_lossy(&output.stderr);
    assert!(
        !output.status.success() && stderr.contains(".bmp"),
        "{stderr}"
    );
}
