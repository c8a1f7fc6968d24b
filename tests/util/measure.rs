//! Measurements on rendered images for the stability tests: finiteness, the rays a view must
//! trace, per-pixel errors, ripple amplitude, edge widths.

use glam::DVec3;
use sfpview::render::Image;
use sfpview::scene::camera::box_interval;
use sfpview::scene::{Camera, Ray, ViewGeometry};

/// Every component of every pixel finite.
pub fn all_finite(image: &Image) -> bool {
    image.rgb.iter().flatten().all(|c| c.is_finite())
}

/// The rays of `camera`'s view of a box of `extent_um`, row-major, with whether each meets
/// the box (SPEC §4, computed here from the camera alone).
pub fn rays_meeting_box(camera: &Camera, extent_um: [f64; 3]) -> Vec<(Ray, bool)> {
    let g = ViewGeometry::new(camera, extent_um);
    let half = DVec3::from(extent_um) * 0.5;
    (0..camera.height)
        .flat_map(|py| (0..camera.width).map(move |px| (px, py)))
        .map(|(px, py)| {
            let ray = g.ray(px, py);
            let meets = box_interval(&ray, half).is_some_and(|(a, b)| b > a);
            (ray, meets)
        })
        .collect()
}

/// The largest per-pixel `(|ΔR| + |ΔG| + |ΔB|)/3` of two display images, % of 255.
pub fn max_pixel_error_pct(a: &[u8], b: &[u8]) -> f64 {
    a.chunks_exact(3)
        .zip(b.chunks_exact(3))
        .map(|(p, q)| {
            p.iter()
                .zip(q)
                .map(|(&x, &y)| f64::from(x.abs_diff(y)))
                .sum::<f64>()
        })
        .fold(0.0, f64::max)
        * 100.0
        / 765.0
}

/// The grey level `(R + G + B)/3` of pixel `i`.
pub fn grey(image: &Image, i: usize) -> f64 {
    image.rgb[i].iter().map(|&c| f64::from(c)).sum::<f64>() / 3.0
}

/// The ripple amplitude of a region that should be uniform: the standard deviation of its
/// grey levels over their mean.
pub fn ripple(values: &[f64]) -> f64 {
    let n = values.len() as f64;
    let mean = values.iter().sum::<f64>() / n;
    let var = values.iter().map(|v| (v - mean).powi(2)).sum::<f64>() / n;
    var.sqrt() / mean
}

/// The 20 %–80 % rise width of a profile `(position, value)` that goes from dark to bright
/// (in position units), linearly interpolated between samples; NaN when it does not rise.
pub fn edge_width(profile: &[(f64, f64)]) -> f64 {
    let lo = profile.iter().map(|p| p.1).fold(f64::INFINITY, f64::min);
    let hi = profile
        .iter()
        .map(|p| p.1)
        .fold(f64::NEG_INFINITY, f64::max);
    let crossing = |level: f64| {
        let target = lo + level * (hi - lo);
        profile
            .windows(2)
            .find(|w| w[0].1 < target && w[1].1 >= target)
            .map_or(f64::NAN, |w| {
                let ((x0, y0), (x1, y1)) = (w[0], w[1]);
                x0 + (x1 - x0) * (target - y0) / (y1 - y0)
            })
    };
    crossing(0.8) - crossing(0.2)
}
