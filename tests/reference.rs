//! The reference (SPEC §5: `--illum back --interp reference`) where absorption is strong
//! (issue 12 item 1): the light of every view sample integrated back from that point, held
//! to a closed form pixel by pixel and to an independent per-point implementation, and shown
//! to differ from light interpolated between light-field points.

use crate::util::synthetic::{material, pixel, renderer, scene, volume};
use glam::DVec3;
use sfpview::illumination::IllumMethod;
use sfpview::image_error::eq1_percent;
use sfpview::model::Coeffs;
use sfpview::render::{Image, Renderer};
use sfpview::scene::camera::box_interval;
use sfpview::scene::{Camera, Scene, ViewGeometry};
use sfpview::viewing::integrator::Scratch;
use sfpview::viewing::{Interp, ViewContext, termination_bounds};
use sfpview::volume::Volume;

/// Excitation absorption of the strongly absorbing cases: α_ex·s = 3 on 1 µm voxels.
const ALPHA_EX: f64 = 3.0;

/// A slab lit obliquely in the x–z plane, `ℓ = (0.6, 0, 0.8)`, seen along +y: the light at
/// volume point `(x, y, z)` has crossed `s = min(x/ℓx, z/ℓz)` µm of the uniform medium
/// (density 1 up to the box faces, SPEC §1), `L = L0·e^{−α_ex·s}`, the same all along the
/// view ray, so `I = c·η·L·(1 − e^{−α_em·Y})/α_em` (SPEC §3.3) for a ray at `(x, z)` through
/// depth `Y`. Every pixel of the image is compared (0 where the ray misses the box).
#[test]
fn an_absorbing_slab_lit_obliquely_matches_its_closed_form_pixel_by_pixel() {
    let dims = [12, 6, 12];
    let (eta, a_em) = (1.0, 0.1);
    let ell = DVec3::new(0.6, 0.0, 0.8);
    let vol = volume(dims, [1.0; 3], &[&|_, _, _| 1.0]);
    let mut sc = scene(vec![material([1.0, 0.5, 0.25], eta, ALPHA_EX, a_em)], ell);
    sc.camera.pitch_deg = -90.0;
    let geometry = ViewGeometry::new(&sc.camera, vol.extent_um());
    assert!((geometry.d - DVec3::Y).length() < 1e-12, "seen along +y");
    let half = DVec3::from(vol.extent_um()) * 0.5;
    let expected = |px: u32, py: u32| -> Option<f64> {
        let ray = geometry.ray(px, py);
        let p = ray.origin_in_world + half;
        let inside = |v: f64, n: usize| v > 1e-6 && v < n as f64 - 1e-6;
        if !(inside(p.x, dims[0]) && inside(p.z, dims[2])) {
            return (p.x < -1e-6 || p.z < -1e-6 || p.x > 12.0 + 1e-6 || p.z > 12.0 + 1e-6)
                .then_some(0.0);
        }
        let s = (p.x / ell.x).min(p.z / ell.z);
        let depth = dims[1] as f64;
        Some(eta * (-ALPHA_EX * s).exp() * (1.0 - (-a_em * depth).exp()) / a_em)
    };
    let peak = (1.0 - (-a_em * 6.0f64).exp()) / a_em;
    let worst = |img: &Image| {
        let mut worst: f64 = 0.0;
        let mut compared = 0;
        for py in 0..img.height {
            for px in 0..img.width {
                let Some(want) = expected(px, py) else {
                    continue;
                };
                compared += 1;
                for (c, colour) in [1.0, 0.5, 0.25].into_iter().enumerate() {
                    let got = f64::from(pixel(img, px, py)[c]);
                    worst = worst.max((got - colour * want).abs() / peak);
                }
            }
        }
        assert!(compared > 400, "{compared} pixels compared");
        worst
    };
    let reference = renderer(&vol, &sc, IllumMethod::Back, Interp::Reference)
        .render_image()
        .unwrap();
    let err = worst(&reference);
    assert!(
        err < 1e-5,
        "reference: worst pixel off by {err:e} of the peak"
    );
    // Light interpolated between the light-field points (back sampling's fields read by the
    // reference's own view samples) is far off: the test can tell the two apart.
    let interpolated =
        render_reading_fields(&renderer(&vol, &sc, IllumMethod::Back, Interp::Reference));
    let err_fields = worst(&interpolated);
    assert!(
        err_fields > 0.05,
        "interpolated light: worst pixel off by only {err_fields:e} of the peak"
    );
}

/// The same slab seen through its lit face along +z: `L(z) = L0·e^{−α_ex·z/ℓz}` in the
/// columns whose light enters through that face (`x > Z·ℓx/ℓz`), `T(z) = e^{−α_em z}`, so
/// `I = c·η·(1 − e^{−kZ})/k` with `k = α_ex/ℓz + α_em`. The reference's midpoint light over
/// segments of `Δ = 0.1` µm averages `e^{−k_ex z}` low by at most `(k_ex·Δ)²/24` relative.
#[test]
fn an_absorbing_slab_seen_through_its_lit_face_matches_its_closed_form() {
    let dims = [24, 4, 8];
    let (eta, a_em) = (2.0, 0.2);
    let ell = DVec3::new(0.6, 0.0, 0.8);
    let vol = volume(dims, [1.0; 3], &[&|_, _, _| 1.0]);
    let sc = scene(vec![material([1.0; 3], eta, ALPHA_EX, a_em)], ell);
    let geometry = ViewGeometry::new(&sc.camera, vol.extent_um());
    let half = DVec3::from(vol.extent_um()) * 0.5;
    let k_ex = ALPHA_EX / ell.z;
    let k = k_ex + a_em;
    let depth = dims[2] as f64;
    let want = eta * (1.0 - (-k * depth).exp()) / k;
    let bias = (k_ex * 0.1).powi(2) / 24.0;
    let img = renderer(&vol, &sc, IllumMethod::Back, Interp::Reference)
        .render_image()
        .unwrap();
    let mut compared = 0;
    for py in 0..img.height {
        for px in 0..img.width {
            let p = geometry.ray(px, py).origin_in_world + half;
            let lit_from_the_face = p.x > depth * ell.x / ell.z + 0.5 && p.x < 23.5;
            if !(lit_from_the_face && p.y > 0.5 && p.y < 3.5) {
                continue;
            }
            compared += 1;
            let got = f64::from(pixel(&img, px, py)[0]);
            let rel = (got - want) / want;
            assert!(
                rel <= 1e-5 && rel >= -1.2 * bias,
                "pixel ({px}, {py}): got {got}, closed form {want}, relative {rel:e} (bias ≤ {bias:e})"
            );
        }
    }
    assert!(compared > 40, "{compared} pixels compared");
}

/// The strongly absorbing cube lit obliquely (issue 12): the reference within 0.3 % (Eq. 1)
/// of the per-point implementation below, and light interpolated between light-field points
/// more than 1 % off it.
#[test]
fn the_reference_on_an_absorbing_cube_is_the_per_point_integral() {
    let n = 10;
    let inside = |i: usize| (2..8).contains(&i);
    let vol = volume(
        [n; 3],
        [1.0; 3],
        &[&|i, j, k| {
            if inside(i) && inside(j) && inside(k) {
                1.0
            } else {
                0.0
            }
        }],
    );
    let mut sc = scene(
        vec![material([1.0, 0.8, 0.6], 0.6, ALPHA_EX, 0.3)],
        DVec3::new(0.5, 0.3, 1.0),
    );
    sc.camera = Camera {
        width: 48,
        height: 48,
        yaw_deg: 30.0,
        pitch_deg: -20.0,
        zoom: 1.3,
        ..Camera::default()
    };
    sc.exposure = 4.0;
    let independent = per_point_image(&vol, &sc).to_rgb8();
    let reference_view = renderer(&vol, &sc, IllumMethod::Back, Interp::Reference);
    let reference = reference_view.render_image().unwrap();
    // The reference reads no light field (nor does picking a depth on it): none was built.
    let pick = reference_view
        .pick_depth(24.0, 24.0)
        .expect("the cube is hit");
    assert!(
        pick.depth_um > 0.0 && pick.depth_um < pick.span_um,
        "{pick:?}"
    );
    let model = reference_view.model();
    assert!(
        model.light_built().is_none(),
        "light fields built for the reference"
    );
    assert_eq!(model.counters().snapshot().light_fields_built, 0);
    let shown = reference.to_rgb8();
    assert!(
        shown.iter().filter(|&&v| v > 20).count() > 300,
        "the cube is visible"
    );
    let err = eq1_percent(&shown, &independent);
    let interpolated =
        render_reading_fields(&renderer(&vol, &sc, IllumMethod::Back, Interp::Reference)).to_rgb8();
    let err_fields = eq1_percent(&interpolated, &independent);
    println!("cube: reference {err:.4} %, interpolated light {err_fields:.4} % (Eq. 1)");
    assert!(err < 0.3, "reference vs per-point: {err:.4} % (Eq. 1)");
    assert!(
        err_fields > 1.0,
        "interpolated light vs per-point: only {err_fields:.4} % (Eq. 1)"
    );
}

/// `renderer`'s image with the reference's view samples reading the model's light fields
/// (trilinear between the light-field points) instead of integrating the light per point:
/// what `reference` did before issue 12.
fn render_reading_fields(renderer: &Renderer) -> Image {
    let model = renderer.model();
    let scene = model.scene();
    let coeffs = Coeffs::new(model.materials());
    let termination = termination_bounds(
        &coeffs,
        scene.light.intensity,
        scene.table.as_ref(),
        scene.background,
        scene.exposure,
    );
    let ctx = ViewContext {
        grid: model.grid(),
        coeffs: &coeffs,
        light: model.light().expect("fits in memory"),
        per_point_light: false,
        clear: None,
        volume_box: model.volume_box(),
        table: scene.table.as_ref(),
        background: scene.background,
        exposure: scene.exposure,
        interp: Interp::Reference,
        termination: &termination,
    };
    let geometry = &renderer.view().geometry;
    let (w, h) = renderer.size();
    let mut scratch = Scratch::new(&ctx);
    let rgb = (0..h)
        .flat_map(|py| (0..w).map(move |px| (px, py)))
        .map(|(px, py)| {
            ctx.trace(&geometry.ray(px, py), &mut scratch)
                .rgb
                .map(|x| x as f32)
        })
        .collect();
    Image {
        width: w,
        height: h,
        rgb,
    }
}

/// SPEC §3.1–§3.3 written out straight, one grey channel with window `[0, 1]`, white-or-any
/// colour, no table, black background: for every pixel, samples every `h = 0.1·min(s)` µm at
/// segment midpoints along the view ray; at each, the density trilinear with clamp to edge (0
/// outside the box), and where it is positive the light marched back to the box face along
/// `−ℓ` with samples every `h` (midpoint rule); the segment's emission and transmission
/// integrated exactly for constant densities.
fn per_point_image(vol: &Volume, sc: &Scene) -> Image {
    let dims = vol.dims;
    let s = vol.spacing_um();
    let values = match &vol.channels[0].data {
        sfpview::volume::ChannelData::F32(v) => v.clone(),
        _ => panic!("a float channel"),
    };
    let m = &sc.channels[0].material;
    let (eta, colour) = (m.scatter, m.color);
    let (a_ex, a_em) = match (&m.absorb_ex, &m.absorb_em) {
        (sfpview::scene::Absorb::Scalar(x), sfpview::scene::Absorb::Scalar(e)) => (*x, *e),
        _ => panic!("scalar absorptions"),
    };
    let ell = sc
        .light
        .direction
        .try_normalize()
        .expect("a light direction");
    let size = DVec3::from(vol.extent_um());
    let h = 0.1 * s[0].min(s[1]).min(s[2]);
    // Density at a volume point (µm, box corner at 0).
    let density = |p: DVec3| -> f64 {
        let q = [0, 1, 2].map(|a| p[a] / s[a] - 0.5);
        if (0..3).any(|a| q[a] < -0.5 || q[a] > dims[a] as f64 - 0.5) {
            return 0.0;
        }
        let axis = |a: usize| {
            let c = q[a].clamp(0.0, (dims[a] - 1) as f64);
            let lo = c.floor() as usize;
            (lo, (lo + 1).min(dims[a] - 1), c - lo as f64)
        };
        let ((x0, x1, fx), (y0, y1, fy), (z0, z1, fz)) = (axis(0), axis(1), axis(2));
        let v = |i: usize, j: usize, k: usize| f64::from(values[(k * dims[1] + j) * dims[0] + i]);
        let mut sum = 0.0;
        for (k, wz) in [(z0, 1.0 - fz), (z1, fz)] {
            for (j, wy) in [(y0, 1.0 - fy), (y1, fy)] {
                for (i, wx) in [(x0, 1.0 - fx), (x1, fx)] {
                    sum += wx * wy * wz * v(i, j, k);
                }
            }
        }
        sum.clamp(0.0, 1.0)
    };
    // Distance from p along dir to where it leaves the box [0, size].
    let to_face = |p: DVec3, dir: DVec3| -> f64 {
        (0..3)
            .filter(|&a| dir[a].abs() > 1e-15)
            .map(|a| {
                let face = if dir[a] > 0.0 { size[a] } else { 0.0 };
                (face - p[a]) / dir[a]
            })
            .fold(f64::INFINITY, f64::min)
            .max(0.0)
    };
    let light = |p: DVec3| -> f64 {
        let length = to_face(p, -ell);
        let n = (length / h).ceil().max(1.0);
        let delta = length / n;
        let tau: f64 = (0..n as usize)
            .map(|i| a_ex * density(p - ell * ((i as f64 + 0.5) * delta)) * delta)
            .sum();
        sc.light.intensity * (-tau).exp()
    };
    let geometry = ViewGeometry::new(&sc.camera, vol.extent_um());
    let (w, hgt) = (sc.camera.width, sc.camera.height);
    let mut rgb = Vec::new();
    for py in 0..hgt {
        for px in 0..w {
            let ray = geometry.ray(px, py);
            let mut radiance = 0.0;
            if let Some((t0, t1)) = box_interval(&ray, size * 0.5) {
                let n = ((t1 - t0) / h).ceil().max(1.0);
                let delta = (t1 - t0) / n;
                let mut transmission = 1.0;
                for i in 0..n as usize {
                    let t = t0 + (i as f64 + 0.5) * delta;
                    let p = ray.origin_in_world + ray.dir * t + size * 0.5;
                    let rho = density(p);
                    if rho > 0.0 {
                        let sigma = a_em * rho;
                        let weight = (1.0 - (-sigma * delta).exp()) / sigma;
                        radiance += eta * rho * light(p) * transmission * weight;
                        transmission *= (-sigma * delta).exp();
                    }
                }
            }
            rgb.push(colour.map(|c| (sc.exposure * c * radiance) as f32));
        }
    }
    Image {
        width: w,
        height: hgt,
        rgb,
    }
}
