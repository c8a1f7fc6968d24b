//! The bundled sample (issue 2 item 7): a two-channel confocal-like specimen after the
//! paper's cat-retina scene, built deterministically in code.
//!
//! * channel 0 `vessel`: a blood vessel — a tube with a bright wall and a darker lumen —
//!   crossing the volume along x;
//! * channel 1 `nerve`: five thin curving nerve fibres, three crossing over or under the
//!   vessel, one running beside it, one short branch in a corner.
//!
//! 167 × 153 × 33 voxels of 0.16 × 0.16 × 0.2 µm, uint16. Each channel is the ideal object
//! (in photons) blurred by an anisotropic Gaussian PSF (z three times wider), plus a haze of
//! background photons, drawn with Poisson (shot) noise and scaled by a detector gain above an
//! electronic offset. The random numbers come from a hand-written SplitMix64 generator seeded
//! per slice, and the transcendental functions from `libm` (pure Rust), so the data is the
//! same bit for bit on every machine and with any number of threads.
//!
//! [`truth`] gives the geometry the volume was made from, so tests can check measurements.

use crate::volume::{Channel, ChannelData, ChannelKind, SourceInfo, Volume};
use rayon::prelude::*;

/// Voxels per axis.
pub const DIMS: [usize; 3] = [167, 153, 33];

/// Voxel size `(sx, sy, sz)`, µm.
pub const VOXEL_SIZE_UM: [f64; 3] = [0.16, 0.16, 0.2];

/// Electronic offset of the detector, raw units (the background level without light).
pub const OFFSET: f64 = 100.0;

/// Raw units per detected photon.
pub const GAIN: f64 = 4.0;

/// Background (haze) photons per voxel in each channel.
pub const BACKGROUND_PHOTONS: f64 = 3.0;

/// Lateral PSF standard deviation, µm (FWHM ≈ 0.24 µm).
pub const PSF_SIGMA_XY_UM: f64 = 0.1;

/// Axial PSF standard deviation, µm (FWHM ≈ 0.7 µm).
pub const PSF_SIGMA_Z_UM: f64 = 0.3;

/// Radius of the vessel wall's centre, µm.
const VESSEL_RADIUS_UM: f64 = 2.0;

/// Full width at half maximum of the wall's radial profile, µm.
const VESSEL_WALL_FWHM_UM: f64 = 0.52;

/// A point the vessel axis passes through, µm.
const VESSEL_CENTRE_UM: [f64; 3] = [13.36, 11.0, 3.4];

/// Unnormalised direction of the vessel axis.
const VESSEL_DIRECTION: [f64; 3] = [1.0, 0.28, -0.02];

/// Peak photons of the wall and of the lumen (plasma autofluorescence), before the PSF.
const WALL_PHOTONS: f64 = 350.0;
const LUMEN_PHOTONS: f64 = 40.0;

/// Standard deviation of a fibre's Gaussian cross-section, µm.
const FIBRE_SIGMA_UM: f64 = 0.15;

/// Peak photons on a fibre's centre-line, before the PSF.
const FIBRE_PHOTONS: f64 = 600.0;

/// Seed of the noise.
const SEED: u64 = 0x5F9_1997_0C0F_FEE5;

/// The known geometry of the bundled sample (volume coordinates, µm, box corner at 0).
#[derive(Clone, Debug, PartialEq)]
pub struct SampleTruth {
    /// `[nx, ny, nz]`.
    pub dims: [usize; 3],
    /// `(sx, sy, sz)` µm.
    pub voxel_size_um: [f64; 3],
    /// Two points of the vessel's (straight) axis: where it crosses the faces `x = 0` and
    /// `x = nx·sx`.
    pub vessel_axis_um: [[f64; 3]; 2],
    /// Radius of the wall's centre (the bright ring), µm.
    pub vessel_radius_um: f64,
    /// Full width at half maximum of the wall's radial profile, µm (before the PSF).
    pub vessel_wall_fwhm_um: f64,
    /// Each nerve fibre's centre-line as a polyline, µm.
    pub fibres_um: Vec<Vec<[f64; 3]>>,
    /// Standard deviation of a fibre's Gaussian cross-section, µm (before the PSF).
    pub fibre_sigma_um: f64,
    /// PSF standard deviations `(σx, σy, σz)`, µm.
    pub psf_sigma_um: [f64; 3],
    /// Background level of the raw data: offset + gain · background photons.
    pub background_level: f64,
}

impl SampleTruth {
    /// Unit direction of the vessel axis.
    pub fn vessel_direction(&self) -> [f64; 3] {
        normalize(sub(self.vessel_axis_um[1], self.vessel_axis_um[0]))
    }

    /// Distance (µm) from `p_um` to the vessel's axis line.
    pub fn distance_to_vessel_axis_um(&self, p_um: [f64; 3]) -> f64 {
        let d = self.vessel_direction();
        let r = sub(p_um, self.vessel_axis_um[0]);
        let along = dot(r, d);
        norm(sub(r, scale(d, along)))
    }

    /// The nearest fibre to `p_um`: its index and the distance (µm) to its centre-line.
    pub fn nearest_fibre_um(&self, p_um: [f64; 3]) -> Option<(usize, f64)> {
        self.fibres_um
            .iter()
            .enumerate()
            .map(|(i, line)| (i, distance_to_polyline_um(p_um, line)))
            .min_by(|a, b| a.1.total_cmp(&b.1))
    }
}

// ---------------------------------------------------------------------------------------
// Small vector helpers (f64 triples; `glam` would do, plain arrays keep the maths visible).

fn sub(a: [f64; 3], b: [f64; 3]) -> [f64; 3] {
    [a[0] - b[0], a[1] - b[1], a[2] - b[2]]
}

fn add(a: [f64; 3], b: [f64; 3]) -> [f64; 3] {
    [a[0] + b[0], a[1] + b[1], a[2] + b[2]]
}

fn scale(a: [f64; 3], s: f64) -> [f64; 3] {
    [a[0] * s, a[1] * s, a[2] * s]
}

fn dot(a: [f64; 3], b: [f64; 3]) -> f64 {
    a[0] * b[0] + a[1] * b[1] + a[2] * b[2]
}

fn norm(a: [f64; 3]) -> f64 {
    libm::sqrt(dot(a, a))
}

fn normalize(a: [f64; 3]) -> [f64; 3] {
    let n = norm(a);
    if n > 0.0 { scale(a, 1.0 / n) } else { a }
}

/// Distance from `p` to the segment `a → b` (µm).
fn distance_to_segment_um(p: [f64; 3], a: [f64; 3], b: [f64; 3]) -> f64 {
    let ab = sub(b, a);
    let len2 = dot(ab, ab);
    let t = if len2 > 0.0 {
        (dot(sub(p, a), ab) / len2).clamp(0.0, 1.0)
    } else {
        0.0
    };
    norm(sub(p, add(a, scale(ab, t))))
}

/// Distance from `p` to a polyline (µm); infinite for an empty one.
pub fn distance_to_polyline_um(p: [f64; 3], line: &[[f64; 3]]) -> f64 {
    match line {
        [] => f64::INFINITY,
        [only] => norm(sub(p, *only)),
        _ => line
            .windows(2)
            .map(|w| distance_to_segment_um(p, w[0], w[1]))
            .fold(f64::INFINITY, f64::min),
    }
}

// ---------------------------------------------------------------------------------------
// Geometry.

/// The `y` of the vessel axis at `x` (µm).
fn vessel_axis_y_um(x_um: f64) -> f64 {
    let d = VESSEL_DIRECTION;
    VESSEL_CENTRE_UM[1] + (x_um - VESSEL_CENTRE_UM[0]) * d[1] / d[0]
}

/// The vessel axis at `x` (µm).
fn vessel_axis_at_um(x_um: f64) -> [f64; 3] {
    let d = VESSEL_DIRECTION;
    let t = (x_um - VESSEL_CENTRE_UM[0]) / d[0];
    add(VESSEL_CENTRE_UM, scale(d, t))
}

/// A fibre centre-line sampled from `curve(t)`, `t ∈ [0, 1]`, in `n` segments.
fn sample_curve(n: usize, curve: impl Fn(f64) -> [f64; 3]) -> Vec<[f64; 3]> {
    (0..=n).map(|i| curve(i as f64 / n as f64)).collect()
}

/// The fibres' centre-lines (µm). Fibres that cross the vessel do so above or below it and
/// bend towards mid-depth away from it.
fn fibres_um() -> Vec<Vec<[f64; 3]>> {
    use std::f64::consts::PI;
    let extent_y = DIMS[1] as f64 * VOXEL_SIZE_UM[1];
    let extent_x = DIMS[0] as f64 * VOXEL_SIZE_UM[0];
    // Depth offset growing with the in-plane distance from the vessel, so a crossing fibre
    // lies close over (or under) it and sinks (rises) away from it.
    let bend = |x: f64, y: f64, k: f64| {
        let dy = (y - vessel_axis_y_um(x)) / 12.0;
        k * dy * dy
    };
    vec![
        // 0: over the vessel, left.
        sample_curve(140, |t| {
            let x = 6.0 + 1.2 * libm::sin(2.0 * PI * 0.8 * t + 0.3);
            let y = -0.5 + (extent_y + 1.0) * t;
            [x, y, 0.55 + bend(x, y, 1.8)]
        }),
        // 1: over the vessel, right, running the other way.
        sample_curve(140, |t| {
            let x = 17.0 + 2.0 * libm::sin(2.0 * PI * 0.5 * t + 1.0);
            let y = extent_y + 0.5 - (extent_y + 1.0) * t;
            [x, y, 0.6 + bend(x, y, 2.2)]
        }),
        // 2: under the vessel.
        sample_curve(140, |t| {
            let x = 11.0 + 1.5 * libm::sin(2.0 * PI * 0.7 * t);
            let y = -0.5 + (extent_y + 1.0) * t;
            [x, y, 6.2 - bend(x, y, 1.5)]
        }),
        // 3: beside the vessel, along it.
        sample_curve(150, |t| {
            let x = -0.5 + (extent_x + 1.0) * t;
            let y = vessel_axis_y_um(x) + 4.8 + 0.6 * libm::sin(2.0 * PI * 1.2 * t);
            [x, y, 3.0 + 0.8 * libm::sin(2.0 * PI * 0.6 * t + 0.5)]
        }),
        // 4: a short branch in the corner of low x, high y.
        sample_curve(60, |t| {
            let x = 1.0 + 8.0 * t;
            let y = 22.0 - 4.5 * t + 0.8 * libm::sin(PI * t);
            [x, y, 2.0 + 2.5 * t]
        }),
    ]
}

/// The known geometry of [`bundled`].
pub fn truth() -> SampleTruth {
    let extent_x = DIMS[0] as f64 * VOXEL_SIZE_UM[0];
    SampleTruth {
        dims: DIMS,
        voxel_size_um: VOXEL_SIZE_UM,
        vessel_axis_um: [vessel_axis_at_um(0.0), vessel_axis_at_um(extent_x)],
        vessel_radius_um: VESSEL_RADIUS_UM,
        vessel_wall_fwhm_um: VESSEL_WALL_FWHM_UM,
        fibres_um: fibres_um(),
        fibre_sigma_um: FIBRE_SIGMA_UM,
        psf_sigma_um: [PSF_SIGMA_XY_UM, PSF_SIGMA_XY_UM, PSF_SIGMA_Z_UM],
        background_level: OFFSET + GAIN * BACKGROUND_PHOTONS,
    }
}

// ---------------------------------------------------------------------------------------
// Rasterisation.

/// Voxel centre of `(i, j, k)`, µm.
fn centre_um(i: usize, j: usize, k: usize) -> [f64; 3] {
    [
        (i as f64 + 0.5) * VOXEL_SIZE_UM[0],
        (j as f64 + 0.5) * VOXEL_SIZE_UM[1],
        (k as f64 + 0.5) * VOXEL_SIZE_UM[2],
    ]
}

/// The ideal vessel (photons per voxel): a Gaussian ring of the wall's FWHM at the radius,
/// plus a dim lumen that falls off linearly across 0.3 µm at the radius.
fn vessel_photons(truth: &SampleTruth) -> Vec<f32> {
    let [nx, ny, _] = DIMS;
    let sigma = VESSEL_WALL_FWHM_UM / (2.0 * libm::sqrt(2.0 * std::f64::consts::LN_2));
    let mut out = vec![0.0_f32; DIMS[0] * DIMS[1] * DIMS[2]];
    out.par_chunks_mut(nx * ny)
        .enumerate()
        .for_each(|(k, slice)| {
            for j in 0..ny {
                for i in 0..nx {
                    let d = truth.distance_to_vessel_axis_um(centre_um(i, j, k));
                    let u = (d - VESSEL_RADIUS_UM) / sigma;
                    let wall = WALL_PHOTONS * libm::exp(-0.5 * u * u);
                    let lumen =
                        LUMEN_PHOTONS * ((VESSEL_RADIUS_UM - d) / 0.3 + 0.5).clamp(0.0, 1.0);
                    slice[j * nx + i] = (wall + lumen) as f32;
                }
            }
        });
    out
}

/// The ideal fibres (photons per voxel): a Gaussian cross-section around each centre-line,
/// the brightest fibre winning where two meet. Each segment visits only the voxels within
/// 4σ of it.
fn fibre_photons(truth: &SampleTruth) -> Vec<f32> {
    let [nx, ny, nz] = DIMS;
    let s = VOXEL_SIZE_UM;
    let reach_um = 4.0 * FIBRE_SIGMA_UM;
    let mut out = vec![0.0_f32; nx * ny * nz];
    for line in &truth.fibres_um {
        for w in line.windows(2) {
            let (a, b) = (w[0], w[1]);
            // Voxel range whose centres lie within the segment's box grown by `reach_um`.
            let range = |axis: usize, n: usize| {
                let lo = a[axis].min(b[axis]) - reach_um;
                let hi = a[axis].max(b[axis]) + reach_um;
                let first = (lo / s[axis] - 0.5).ceil().max(0.0) as usize;
                let last = ((hi / s[axis] - 0.5).floor() + 1.0).clamp(0.0, n as f64) as usize;
                first..last
            };
            for k in range(2, nz) {
                for j in range(1, ny) {
                    for i in range(0, nx) {
                        let d = distance_to_segment_um(centre_um(i, j, k), a, b);
                        if d <= reach_um {
                            let u = d / FIBRE_SIGMA_UM;
                            let v = (FIBRE_PHOTONS * libm::exp(-0.5 * u * u)) as f32;
                            let cell = &mut out[(k * ny + j) * nx + i];
                            *cell = cell.max(v);
                        }
                    }
                }
            }
        }
    }
    out
}

/// Normalised Gaussian kernel of standard deviation `sigma_px`, radius `⌈3σ⌉`.
fn gaussian_kernel(sigma_px: f64) -> Vec<f32> {
    let radius = (3.0 * sigma_px).ceil().max(1.0) as i64;
    let weights: Vec<f64> = (-radius..=radius)
        .map(|t| {
            let u = t as f64 / sigma_px;
            libm::exp(-0.5 * u * u)
        })
        .collect();
    let sum: f64 = weights.iter().sum();
    weights.iter().map(|w| (w / sum) as f32).collect()
}

/// One separable pass of a convolution along `axis` with clamp-to-edge boundaries.
fn convolve_axis(src: &[f32], axis: usize, kernel: &[f32]) -> Vec<f32> {
    let [nx, ny, nz] = DIMS;
    let n = DIMS[axis] as i64;
    let radius = (kernel.len() / 2) as i64;
    let stride = [1, nx, nx * ny][axis];
    let mut dst = vec![0.0_f32; src.len()];
    dst.par_chunks_mut(nx * ny)
        .enumerate()
        .for_each(|(k, slice)| {
            for j in 0..ny {
                for i in 0..nx {
                    let pos = [i, j, k][axis] as i64;
                    let base = (k * ny + j) * nx + i - pos as usize * stride;
                    let mut acc = 0.0_f32;
                    for (t, &w) in kernel.iter().enumerate() {
                        let q = (pos + t as i64 - radius).clamp(0, n - 1) as usize;
                        acc += w * src[base + q * stride];
                    }
                    slice[j * nx + i] = acc;
                }
            }
        });
    debug_assert_eq!(dst.len(), nx * ny * nz);
    dst
}

/// The ideal object blurred by the anisotropic PSF.
fn blur(photons: &[f32]) -> Vec<f32> {
    let kx = gaussian_kernel(PSF_SIGMA_XY_UM / VOXEL_SIZE_UM[0]);
    let ky = gaussian_kernel(PSF_SIGMA_XY_UM / VOXEL_SIZE_UM[1]);
    let kz = gaussian_kernel(PSF_SIGMA_Z_UM / VOXEL_SIZE_UM[2]);
    let x = convolve_axis(photons, 0, &kx);
    let y = convolve_axis(&x, 1, &ky);
    convolve_axis(&y, 2, &kz)
}

// ---------------------------------------------------------------------------------------
// Noise.

/// SplitMix64 (Steele, Lea & Flood 2014): tiny, fast, and the same on every machine. The
/// sample's noise comes from it; tests and benchmarks use it for seeded cases too.
#[derive(Clone, Debug)]
pub struct SplitMix64(pub u64);

impl SplitMix64 {
    /// The next 64 random bits.
    pub fn next_u64(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^ (z >> 31)
    }

    /// Uniform in `[0, 1)` with 53 random bits.
    pub fn uniform(&mut self) -> f64 {
        (self.next_u64() >> 11) as f64 * (1.0 / (1_u64 << 53) as f64)
    }

    /// Uniform in `0..n` (`0` when `n` is 0), by the remainder: fine for the small `n` of
    /// seeded cases.
    pub fn below(&mut self, n: u64) -> u64 {
        self.next_u64() % n.max(1)
    }
}

/// A Poisson variate of mean `lambda`: multiplication of uniforms (Knuth) below 10, else
/// Hörmann's transformed rejection with squeeze (PTRS, 1993).
pub fn poisson(rng: &mut SplitMix64, lambda: f64) -> f64 {
    if lambda <= 0.0 {
        return 0.0;
    }
    if lambda < 10.0 {
        let limit = libm::exp(-lambda);
        let mut k = 0.0;
        let mut p = rng.uniform();
        while p > limit {
            k += 1.0;
            p *= rng.uniform();
        }
        return k;
    }
    let slam = libm::sqrt(lambda);
    let loglam = libm::log(lambda);
    let b = 0.931 + 2.53 * slam;
    let a = -0.059 + 0.02483 * b;
    let inv_alpha = 1.1239 + 1.1328 / (b - 3.4);
    let vr = 0.9277 - 3.6224 / (b - 2.0);
    loop {
        let u = rng.uniform() - 0.5;
        let v = rng.uniform();
        let us = 0.5 - u.abs();
        let k = libm::floor((2.0 * a / us + b) * u + lambda + 0.43);
        if us >= 0.07 && v <= vr {
            return k;
        }
        if k < 0.0 || (us < 0.013 && v > us) {
            continue;
        }
        let lhs = libm::log(v) + libm::log(inv_alpha) - libm::log(a / (us * us) + b);
        let rhs = -lambda + k * loglam - libm::lgamma(k + 1.0);
        if lhs <= rhs {
            return k;
        }
    }
}

/// Detector response: `offset + gain · Poisson(background + signal)`, saturating at the
/// uint16 maximum. Each slice has its own generator, seeded from the channel and the slice
/// index, so the result does not depend on how rayon splits the work.
fn detect(photons: &[f32], channel: u64) -> Vec<u16> {
    let [nx, ny, _] = DIMS;
    let mut out = vec![0_u16; photons.len()];
    out.par_chunks_mut(nx * ny)
        .zip(photons.par_chunks(nx * ny))
        .enumerate()
        .for_each(|(k, (dst, src))| {
            let mut seeder = SplitMix64(SEED ^ (channel << 32) ^ k as u64);
            let mut rng = SplitMix64(seeder.next_u64());
            for (d, &p) in dst.iter_mut().zip(src) {
                let n = poisson(&mut rng, BACKGROUND_PHOTONS + f64::from(p));
                *d = (OFFSET + GAIN * n).round().min(f64::from(u16::MAX)) as u16;
            }
        });
    out
}

/// The bundled two-channel retina-like sample (see the module docs). Deterministic: every
/// call, on every machine, gives the same voxels.
pub fn bundled() -> Volume {
    let truth = truth();
    let (vessel, nerve) = rayon::join(
        || detect(&blur(&vessel_photons(&truth)), 0),
        || detect(&blur(&fibre_photons(&truth)), 1),
    );
    let channel = |name: &str, data: Vec<u16>| Channel {
        name: Some(name.to_owned()),
        kind: ChannelKind::Grey,
        data: ChannelData::U16(data),
    };
    Volume {
        dims: DIMS,
        voxel_size_um: Some(VOXEL_SIZE_UM),
        channels: vec![channel("vessel", vessel), channel("nerve", nerve)],
        source: SourceInfo::generated(),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn poisson_has_the_right_mean_and_variance() {
        for lambda in [0.5, 3.0, 9.5, 10.0, 42.0, 400.0] {
            let mut rng = SplitMix64(7);
            let n = 40_000;
            let draws: Vec<f64> = (0..n).map(|_| poisson(&mut rng, lambda)).collect();
            let mean = draws.iter().sum::<f64>() / n as f64;
            let var = draws.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / n as f64;
            let se = (lambda / n as f64).sqrt();
            assert!((mean - lambda).abs() < 5.0 * se, "λ {lambda}: mean {mean}");
            assert!((var / lambda - 1.0).abs() < 0.05, "λ {lambda}: var {var}");
            assert!(draws.iter().all(|x| *x >= 0.0 && x.fract() == 0.0));
        }
    }

    #[test]
    fn kernel_is_normalised_and_symmetric() {
        let k = gaussian_kernel(1.5);
        assert_eq!(k.len(), 11);
        assert!((k.iter().sum::<f32>() - 1.0).abs() < 1e-6);
        assert_eq!(k[0], k[10]);
    }

    #[test]
    fn segment_distance() {
        let d = distance_to_segment_um([1.0, 1.0, 0.0], [0.0, 0.0, 0.0], [2.0, 0.0, 0.0]);
        assert!((d - 1.0).abs() < 1e-12);
        let d = distance_to_segment_um([3.0, 0.0, 0.0], [0.0, 0.0, 0.0], [2.0, 0.0, 0.0]);
        assert!((d - 1.0).abs() < 1e-12);
        let d = distance_to_segment_um([3.0, 4.0, 0.0], [0.0, 0.0, 0.0], [0.0, 0.0, 0.0]);
        assert!((d - 5.0).abs() < 1e-12);
    }
}
