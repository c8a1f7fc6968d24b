//! Layer blur: layer interpolation (Ebert & Parent) computes each layer of light bilinearly from
//! the one before, so a sharp shadow edge spreads as it travels; template rays and back
//! sampling carry it unblurred. A thin opaque plate half covers the volume near the light; the
//! light buffer its shadow falls on — what the volume below it and the table are lit by — is
//! read at three distances from the plate.

use crate::util::measure::edge_width;
use crate::util::synthetic::{material, scene, volume};
use glam::DVec3;
use sfpview::illumination::{IllumMethod, IllumOptions};
use sfpview::render::{Counters, Model, Renderer};
use sfpview::scene::{Camera, Table, ViewGeometry};
use sfpview::viewing::Interp;
use std::sync::Arc;

/// Volume size in voxels (1 µm).
const DIMS: [usize; 3] = [48, 8, 44];

/// The plate: x < 24, z ∈ [2, 4), every y.
fn plate(i: usize, _j: usize, k: usize) -> f32 {
    f32::from(u8::from(i < 24 && (2..4).contains(&k)))
}

/// The 20–80 % width (voxels) of the plate's shadow edge in the light buffer at depth `z`
/// (voxel index), along x through the middle row, sampled every tenth of a voxel.
fn width_at(model: &Model, z: f64) -> f64 {
    let light = model.light().expect("fits in memory");
    let mut l = vec![0.0; light.groups];
    let profile: Vec<(f64, f64)> = (0..=DIMS[0] * 10 - 10)
        .map(|t| {
            let x = t as f64 / 10.0;
            light.sample([x, 3.5, z], &mut l);
            (x, l[0])
        })
        .collect();
    edge_width(&profile)
}

#[test]
fn layer_blurs_a_plate_shadow_with_distance_template_and_back_do_not() {
    let v = Arc::new(volume(DIMS, [1.0; 3], &[&plate]));
    // Opaque (α·s = 10), invisible in the view; lit slanting along x so the edge moves.
    let mut s = scene(
        vec![material([1.0; 3], 0.0, 10.0, 0.0)],
        DVec3::new(0.35, 0.0, 1.0),
    );
    s.table = Some(Table {
        gap_um: 4.0,
        extent: 1.5,
        albedo: [0.8; 3],
        mirror: 0.0,
    });
    let depths = [8.0, 24.0, 40.0];
    let mut failures = Vec::new();
    for method in [IllumMethod::Layer, IllumMethod::Template, IllumMethod::Back] {
        let model = Arc::new(
            Model::new(
                Arc::clone(&v),
                s.clone(),
                IllumOptions {
                    method,
                    ..IllumOptions::default()
                },
                Arc::new(Counters::default()),
            )
            .expect("model"),
        );
        let w: Vec<f64> = depths.iter().map(|&z| width_at(&model, z)).collect();
        let table = table_width_um(&model);
        println!(
            "{method:?}: shadow edge 20–80 % at z {depths:?}: {w:?} voxels; on the table {table:.2} µm"
        );
        // Measured: layer 1.9, 3.7, 4.9 voxels; template 0.6 at every depth; back 1.0, 0.6,
        // 0.6; on the table (back-sampled from the table in every mode) 0.3 µm.
        let sharp = w.iter().all(|&x| x <= SHARP_VOXELS) && table <= SHARP_VOXELS;
        match method {
            IllumMethod::Layer => {
                let widens = w.windows(2).all(|p| p[1] > p[0] + 0.5) && w[2] > SHARP_VOXELS;
                if !widens {
                    failures.push(format!("layer does not blur with distance: {w:?}"));
                }
            }
            _ if !sharp => failures.push(format!("{method:?}: {w:?} voxels, table {table} µm")),
            _ => {}
        }
    }
    assert!(failures.is_empty(), "{}", failures.join("\n"));
}

/// How wide (voxels, 1 µm) a shadow edge may be to count as sharp: two voxels.
const SHARP_VOXELS: f64 = 2.0;

/// The 20–80 % width (µm) of the plate's shadow edge on the table, seen along +z through the
/// (invisible) volume, along the middle row of the view, where the edge falls (x ∈ [30, 48]
/// µm: the plate's edge at x = 24 moved by 0.35 µm per µm of depth).
fn table_width_um(model: &Arc<Model>) -> f64 {
    let camera = Camera {
        zoom: 4.0,
        width: 160,
        height: 32,
        ..Camera::default()
    };
    let image = Renderer::new(Arc::clone(model), &camera, Interp::Bilinear)
        .expect("renderer")
        .render_image()
        .expect("fits in memory");
    let g = ViewGeometry::new(&camera, model.volume().extent_um());
    let half_x = model.volume().extent_um()[0] / 2.0;
    let profile: Vec<(f64, f64)> = (0..camera.width)
        .map(|px| {
            let x = g.ray(px, 16).origin_in_world.x + half_x;
            (
                x,
                f64::from(image.rgb[(16 * camera.width + px) as usize][0]),
            )
        })
        .filter(|(x, _)| (30.0..=48.0).contains(x))
        .collect();
    edge_width(&profile)
}
