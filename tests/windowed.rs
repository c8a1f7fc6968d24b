//! Density windowing held to closed forms (issue 12 §5): the other closed forms use densities
//! 0 or 1 in a window [0, 1], and `reference` shares the grid code, so a windowing error
//! would pass them all. Here raw values sit inside a window that is not [0, 1] (density
//! 0.25), beyond `hi` (density 1), are NaN (density 0, SPEC §2), and ramp along the view from
//! below `lo` to above `hi` (SPEC §2: interpolate the raw values, then window).
//!
//! Every case is a volume uniform across x and y (columns of the same raw values), lit and
//! seen along +z, without emission absorption. Along a column of windowed density `ρ(z)`,
//! SPEC §3 then gives `I = ∫ η·ρ(z)·L0·e^{−α_ex·τ(z)} dz` with `τ(z) = ∫_0^z ρ`, that is
//! `I = η·L0·(1 − e^{−α_ex·τ_D})/α_ex` (`τ_D` the whole column's), whatever `ρ(z)` is.

use crate::util::measure::rays_meeting_box;
use crate::util::synthetic::{material, scene, volume};
use glam::DVec3;
use sfpview::illumination::{IllumMethod, IllumOptions};
use sfpview::render::{Counters, Image, Model, Renderer};
use sfpview::scene::{Scene, ViewGeometry};
use sfpview::viewing::Interp;
use sfpview::volume::Volume;
use std::sync::Arc;

/// The window `[lo, hi]`, raw units.
const WINDOW: [f64; 2] = [1000.0, 3000.0];

/// Scatter η and excitation absorption α_ex (/µm) of the material.
const ETA: f64 = 0.3;
const ALPHA_EX: f64 = 0.08;

/// Voxels per column (1 µm each) and across.
const NZ: usize = 16;
const NXY: usize = 10;

/// The raw value of density `rho` in [`WINDOW`] (beyond [0, 1] for values beyond it).
fn raw(rho: f64) -> f32 {
    (WINDOW[0] + rho * (WINDOW[1] - WINDOW[0])) as f32
}

/// The closed form of a column whose windowed densities integrate to `tau_um`.
fn column(tau_um: f64) -> f64 {
    ETA * (1.0 - (-ALPHA_EX * tau_um).exp()) / ALPHA_EX
}

/// The scene: one grey material with [`WINDOW`], lit and seen along +z.
fn windowed_scene() -> Scene {
    let mut s = scene(vec![material([1.0; 3], ETA, ALPHA_EX, 0.0)], DVec3::Z);
    s.channels[0].window = WINDOW;
    s.camera.width = 24;
    s.camera.height = 24;
    s
}

/// `s` on `v`, lit by `method` and seen with `interp`.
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
    .expect("model");
    Renderer::new(Arc::new(model), &s.camera, interp)
        .expect("renderer")
        .render_image()
        .expect("fits in memory")
}

/// The red values of the pixels whose rays meet the box at volume x within `xs` (µm).
fn pixels_at(image: &Image, s: &Scene, v: &Volume, xs: std::ops::Range<f64>) -> Vec<f64> {
    let g = ViewGeometry::new(&s.camera, v.extent_um());
    let half_x = v.extent_um()[0] / 2.0;
    rays_meeting_box(&s.camera, v.extent_um())
        .iter()
        .enumerate()
        .filter(|(i, (_, meets))| {
            let (px, py) = (*i as u32 % s.camera.width, *i as u32 / s.camera.width);
            *meets && xs.contains(&(g.ray(px, py).origin_in_world.x + half_x))
        })
        .map(|(i, _)| f64::from(image.rgb[i][0]))
        .collect()
}

/// Every light method and viewing mode: the pixels at x in `xs` within `rel` of `expected`
/// (absolutely within `1e-6` when `expected` is 0).
fn check(v: &Volume, xs: std::ops::Range<f64>, expected: f64, rel: f64, what: &str) {
    check_modes(v, xs, expected, rel, what, &Interp::ALL);
}

/// [`check`] with the viewing modes `interps`.
fn check_modes(
    v: &Volume,
    xs: std::ops::Range<f64>,
    expected: f64,
    rel: f64,
    what: &str,
    interps: &[Interp],
) {
    let s = windowed_scene();
    let mut failures = Vec::new();
    for method in [IllumMethod::Template, IllumMethod::Layer, IllumMethod::Back] {
        for &interp in interps {
            let image = render(v, &s, method, interp);
            let values = pixels_at(&image, &s, v, xs.clone());
            assert!(values.len() > 10, "{what}: {} pixels", values.len());
            let worst = values
                .iter()
                .map(|x| (x - expected).abs())
                .fold(0.0, f64::max);
            let ok = if expected == 0.0 {
                worst < 1e-6
            } else {
                worst <= rel * expected
            };
            if !ok {
                failures.push(format!(
                    "{what}, {method:?} light, {}: worst |Δ| {worst:.3e} (expected {expected:.6})",
                    interp.name()
                ));
            }
        }
    }
    assert!(failures.is_empty(), "{}", failures.join("\n"));
}

#[test]
fn a_quarter_density_inside_the_window_is_beer_lambert() {
    let v = volume([NXY, NXY, NZ], [1.0; 3], &[&|_, _, _| raw(0.25)]);
    check(&v, 0.0..10.0, column(0.25 * NZ as f64), 2e-3, "ρ 0.25");
}

#[test]
fn values_above_hi_count_as_density_one() {
    // Raw 5000 in [1000, 3000]: density clamps to 1, not 2.
    let v = volume([NXY, NXY, NZ], [1.0; 3], &[&|_, _, _| raw(2.0)]);
    check(&v, 0.0..10.0, column(NZ as f64), 2e-3, "above hi");
}

#[test]
fn nan_voxels_count_as_lo_beside_a_quarter_density() {
    // Columns x < 5 NaN (density 0: nothing emits), x ≥ 5 at density 0.25. The pixels read
    // only by one kind of column (away from the interpolation between x = 4.5 and 5.5 µm).
    let v = volume(
        [NXY, NXY, NZ],
        [1.0; 3],
        &[&|i, _, _| if i < 5 { f32::NAN } else { raw(0.25) }],
    );
    check(&v, 0.0..4.0, 0.0, 0.0, "NaN columns");
    check(&v, 6.0..10.0, column(0.25 * NZ as f64), 2e-3, "beside NaN");
}

#[test]
fn a_ramp_along_the_view_is_interpolated_then_windowed() {
    // Six voxels along z whose raw values go linearly from density −2.6 to 1.4 at the voxel
    // centres: the windowed density is clamp(lerp), with its kinks between voxel centres —
    // not the lerp of the clamped voxel values, whose column integral is 3.5 % larger here.
    // τ_D by fine quadrature of clamp(lerp), constant in the first and last half voxel (SPEC
    // §1 clamp-to-edge). Only `reference` samples finely enough to see the kinks (the other
    // modes take one density per voxel plane, which is the clamped voxel value here).
    let nz = 6;
    let rho_at = |k: f64| -2.6 + 4.0 * (k + 0.5) / nz as f64;
    let v = volume(
        [NXY, NXY, nz],
        [1.0; 3],
        &[&|_, _, k| raw(rho_at(k as f64))],
    );
    let steps = 120_000;
    let dz = nz as f64 / f64::from(steps);
    let along = |density: &dyn Fn(f64) -> f64| -> f64 {
        (0..steps)
            .map(|n| {
                let z = (f64::from(n) + 0.5) * dz;
                density((z - 0.5).clamp(0.0, nz as f64 - 1.0)) * dz
            })
            .sum()
    };
    let tau = along(&|k| rho_at(k).clamp(0.0, 1.0));
    let tau_windowed_first = along(&|k| {
        let (k0, f) = (k.floor(), k - k.floor());
        let c = |k: f64| rho_at(k.min(nz as f64 - 1.0)).clamp(0.0, 1.0);
        c(k0) * (1.0 - f) + c(k0 + 1.0) * f
    });
    let (a, b) = (column(tau), column(tau_windowed_first));
    assert!(
        (a - b).abs() > 0.03 * a,
        "the two orders must differ measurably: {a} vs {b}"
    );
    // Within 0.5 %, a seventh of the two orders' difference: measured 0.47 % with back light
    // (the reference reads the light interpolated between light-field points, whose
    // curvature along this ramp shows; issue 12 §1 makes it per point), under 0.2 % with the
    // others.
    check_modes(&v, 0.0..10.0, a, 5e-3, "ramp", &[Interp::Reference]);
}
