//! Ripples (the paper's Fig. 3): a strongly absorbing cube lit obliquely and rendered. Template
//! rays step through the lattice, so the layer where a ray enters the cube is rounded and the
//! light just inside a lit face repeats the staircase; more rays per point (ρ) average it out,
//! and back sampling has none.

use crate::util::measure::{grey, ripple};
use crate::util::synthetic::{material, scene, volume};
use glam::DVec3;
use sfpview::illumination::{IllumMethod, IllumOptions};
use sfpview::render::{Counters, Model, Renderer};
use sfpview::scene::{Camera, Scene, ViewGeometry};
use sfpview::viewing::Interp;
use sfpview::volume::Volume;
use std::sync::Arc;

/// Voxels per side; the cube fills `[8, 24)³` (1 µm voxels).
const N: usize = 32;

/// The cube: density 1 inside, `absorb_ex` 3 /µm (α·s = 3), light along (0.45, 0.3, 1), seen
/// along +x: the lit face x = 8 fills the middle of the picture.
fn cube() -> (Volume, Scene) {
    let inside = |i: usize, j: usize, k: usize| [i, j, k].iter().all(|c| (8..24).contains(c));
    let v = volume(
        [N; 3],
        [1.0; 3],
        &[&|i, j, k| f32::from(u8::from(inside(i, j, k)))],
    );
    let mut s = scene(
        vec![material([1.0; 3], 4.0, 3.0, 0.5)],
        DVec3::new(0.45, 0.3, 1.0),
    );
    s.camera = Camera {
        yaw_deg: 90.0,
        zoom: 2.0,
        width: 64,
        height: 64,
        ..Camera::default()
    };
    (v, s)
}

/// The grey levels of the pixels whose rays cross the lit face x = 8 inside `y, z ∈ [11, 21]`
/// µm, clear of the edges where light also comes through the faces y = 8 and z = 8.
fn face_pixels(image: &sfpview::render::Image, s: &Scene, v: &Volume) -> Vec<f64> {
    let g = ViewGeometry::new(&s.camera, v.extent_um());
    let half = DVec3::from(v.extent_um()) * 0.5;
    let mut out = Vec::new();
    for py in 0..s.camera.height {
        for px in 0..s.camera.width {
            let p = g.ray(px, py).origin_in_world + half;
            if (11.0..=21.0).contains(&p.y) && (11.0..=21.0).contains(&p.z) {
                out.push(grey(image, (py * s.camera.width + px) as usize));
            }
        }
    }
    out
}

/// The ripple amplitude of the lit face with `options`, viewed bilinearly.
fn face_ripple(v: &Volume, s: &Scene, options: IllumOptions) -> f64 {
    let model = Model::new(
        Arc::new(v.clone()),
        s.clone(),
        options,
        Arc::new(Counters::default()),
    )
    .expect("model");
    let image = Renderer::new(Arc::new(model), &s.camera, Interp::Bilinear)
        .expect("renderer")
        .render_image()
        .expect("fits in memory");
    let face = face_pixels(&image, s, v);
    assert!(face.len() > 300, "the face covers {} pixels", face.len());
    ripple(&face)
}

#[test]
fn ripples_on_a_strongly_absorbing_cube_fall_with_rho_and_are_absent_with_back() {
    let (v, s) = cube();
    let template = |rho| IllumOptions {
        method: IllumMethod::Template,
        rho,
        light_reduce: 1,
    };
    let by_rho: Vec<(u32, f64)> = [1, 4, 16]
        .into_iter()
        .map(|rho| (rho, face_ripple(&v, &s, template(rho))))
        .collect();
    let back = face_ripple(
        &v,
        &s,
        IllumOptions {
            method: IllumMethod::Back,
            ..IllumOptions::default()
        },
    );
    println!("ripple amplitude (std/mean of the lit face): {by_rho:?}, back {back:.5}");
    // Measured: ρ 1 → 0.74, 4 → 0.16, 16 → 0.12; back 0.002.
    assert!(by_rho[0].1 > RIPPLE_AT_RHO_1, "ρ = 1: {by_rho:?}");
    for w in by_rho.windows(2) {
        assert!(
            w[1].1 < w[0].1,
            "ripples do not fall from ρ {} to {}: {by_rho:?}",
            w[0].0,
            w[1].0
        );
    }
    assert!(back < RIPPLE_ABSENT, "back: {back}");
}

/// The ripple amplitude template rays at ρ = 1 exceed on this cube: the light of a lit face
/// varies by a third of its mean.
const RIPPLE_AT_RHO_1: f64 = 0.3;

/// Below this a face is uniform (back sampling: no ripple).
const RIPPLE_ABSENT: f64 = 0.01;
