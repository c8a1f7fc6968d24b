//! Deterministic confocal-like test stacks of any size, after the peer benchmark's generator
//! (`../shared/peers/vtk_bench.py` `synth_volume`): channel `c` holds, by `c mod 3`, smooth
//! random tubes (neurites), soft-edged textured ellipsoids (nuclei), or diffraction-limited
//! puncta over a dim diffuse haze. Each channel is blurred by a slightly z-elongated PSF and
//! drawn as `100 + 3400·s` expected counts with shot (Poisson) and read (Gaussian, σ = 8)
//! noise, clipped to 12 bits, stored as uint16.
//!
//! The object counts scale with the lateral area as in the peer's generator (`X·Y / 256²`),
//! so a 512×512×64 stack holds what `make_stack.py 512 512 64 2` draws — not the same voxels
//! (another random generator), the same kind of scene. Random numbers come from
//! [`SplitMix64`] seeded per object and per slice, so the voxels do not depend on the thread
//! count.

use crate::sample::{SplitMix64, poisson};
use crate::volume::{Channel, ChannelData, ChannelKind, SourceInfo, Volume};
use rayon::prelude::*;

/// The seed of every stack (the peer generator's default seed).
const SEED: u64 = 1234;

/// A `nx × ny × nz` stack of `channels` uint16 channels with 1 µm voxels (the peer's
/// spacing), deterministic.
pub fn stack(dims: [usize; 3], channels: usize) -> Volume {
    let channels = (0..channels)
        .map(|c| {
            let signal = match c % 3 {
                0 => tubes(dims, c as u64),
                1 => blobs(dims, c as u64, 5.0, 16.0, 40),
                _ => puncta(dims, c as u64),
            };
            let signal = gaussian_blur(signal, dims, [0.5, 0.5, 1.0]);
            Channel {
                name: None,
                kind: ChannelKind::Grey,
                data: ChannelData::U16(detect(&signal, dims, c as u64)),
            }
        })
        .collect();
    Volume {
        dims,
        voxel_size_um: Some([1.0; 3]),
        channels,
        source: SourceInfo::generated(),
    }
}

/// Objects per 256 × 256 of lateral area, scaled to this stack (at least `min`).
fn count(dims: [usize; 3], per_256_sq: usize, min: usize) -> usize {
    let scale = (dims[0] * dims[1]) as f64 / (256.0 * 256.0);
    ((per_256_sq as f64 * scale) as usize).max(min)
}

/// A standard normal variate (Box–Muller).
fn normal(rng: &mut SplitMix64) -> f64 {
    let u = rng.uniform().max(f64::MIN_POSITIVE);
    let v = rng.uniform();
    libm::sqrt(-2.0 * libm::log(u)) * libm::cos(std::f64::consts::TAU * v)
}

/// Uniform in `[lo, hi)`.
fn uniform(rng: &mut SplitMix64, lo: f64, hi: f64) -> f64 {
    lo + (hi - lo) * rng.uniform()
}

/// Linear index of voxel `(i, j, k)`.
fn index(dims: [usize; 3], i: usize, j: usize, k: usize) -> usize {
    (k * dims[1] + j) * dims[0] + i
}

/// Scale `v` so its maximum is 1.
fn normalise(mut v: Vec<f32>) -> Vec<f32> {
    let max = v.par_iter().copied().reduce(|| 0.0, f32::max).max(1e-9);
    v.par_iter_mut().for_each(|x| *x /= max);
    v
}

/// Random smooth curves, mostly in-plane, deposited point by point and blurred to tubes of
/// σ ≈ 1.2 voxels.
fn tubes(dims: [usize; 3], channel: u64) -> Vec<f32> {
    let mut vol = vec![0f32; dims.iter().product()];
    let lim = dims.map(|n| n as f64 - 1.0);
    for t in 0..count(dims, 24, 4) {
        let mut rng = SplitMix64(SEED ^ (channel << 40) ^ (t as u64) << 8);
        let mut p = lim.map(|l| uniform(&mut rng, 0.0, l + 1.0));
        let mut d = [normal(&mut rng), normal(&mut rng), 0.3 * normal(&mut rng)];
        let length = uniform(&mut rng, 0.6, 1.6) * dims[0].max(dims[1]) as f64;
        let weight = uniform(&mut rng, 0.5, 1.0) as f32;
        let step = 0.5;
        for _ in 0..(length / step) as usize {
            let jitter = [1.0, 1.0, 0.3];
            for a in 0..3 {
                d[a] += 0.06 * normal(&mut rng) * jitter[a];
            }
            let n = libm::sqrt(d[0] * d[0] + d[1] * d[1] + d[2] * d[2]).max(1e-12);
            d = d.map(|x| x / n);
            for a in 0..3 {
                p[a] += step * d[a];
                // Reflect at the borders so the tube stays inside.
                if p[a] < 0.0 || p[a] > lim[a] {
                    d[a] = -d[a];
                    p[a] = p[a].clamp(0.0, lim[a]);
                }
            }
            let [i, j, k] = p.map(|x| x.round() as usize);
            vol[index(dims, i, j, k)] += weight;
        }
    }
    normalise(gaussian_blur(vol, dims, [1.2, 1.2, 1.2 * 1.6]))
}

/// Soft-edged ellipsoids (radii in `[rmin, rmax)`, z 0.6×), each of a random brightness.
fn blobs(dims: [usize; 3], channel: u64, rmin: f64, rmax: f64, per_256_sq: usize) -> Vec<f32> {
    let n = count(dims, per_256_sq, 4);
    let mut rng = SplitMix64(SEED ^ (channel << 40) ^ 0xB10B);
    let shapes: Vec<([f64; 3], [f64; 3], f32)> = (0..n)
        .map(|_| {
            let c = dims.map(|d| uniform(&mut rng, 0.0, d as f64));
            let r = [
                uniform(&mut rng, rmin, rmax),
                uniform(&mut rng, rmin, rmax),
                0.6 * uniform(&mut rng, rmin, rmax),
            ];
            (c, r, uniform(&mut rng, 0.4, 1.0) as f32)
        })
        .collect();
    let [nx, ny, _] = dims;
    let mut vol = vec![0f32; dims.iter().product()];
    vol.par_chunks_mut(nx * ny)
        .enumerate()
        .for_each(|(k, plane)| {
            for (c, r, w) in &shapes {
                let dz = (k as f64 - c[2]) / r[2];
                if dz.abs() > 2.0 {
                    continue;
                }
                let span = |a: usize, n: usize| {
                    let lo = (c[a] - 2.0 * r[a]).floor().max(0.0) as usize;
                    let hi = ((c[a] + 2.0 * r[a]).ceil() + 1.0).min(n as f64) as usize;
                    lo..hi
                };
                for j in span(1, ny) {
                    let dy = (j as f64 - c[1]) / r[1];
                    for i in span(0, nx) {
                        let dx = (i as f64 - c[0]) / r[0];
                        let q = libm::sqrt(dx * dx + dy * dy + dz * dz);
                        let soft = 1.0 / (1.0 + libm::exp((q - 1.0) * 8.0));
                        plane[j * nx + i] += w * soft as f32;
                    }
                }
            }
        });
    normalise(vol)
}

/// Diffraction-limited puncta (0.8) over a few large dim blobs (0.25).
fn puncta(dims: [usize; 3], channel: u64) -> Vec<f32> {
    let mut vol = vec![0f32; dims.iter().product()];
    let mut rng = SplitMix64(SEED ^ (channel << 40) ^ 0x5907);
    for _ in 0..count(dims, 600, 50) {
        let [i, j, k] = dims.map(|n| rng.below(n as u64) as usize);
        vol[index(dims, i, j, k)] += uniform(&mut rng, 0.3, 1.0) as f32;
    }
    let spots = normalise(gaussian_blur(vol, dims, [1.1, 1.1, 1.8]));
    let haze = blobs(dims, channel ^ 0xFF, 20.0, 45.0, 6);
    spots
        .into_par_iter()
        .zip(haze)
        .map(|(s, h)| 0.8 * s + 0.25 * h)
        .collect()
}

/// A normalised Gaussian kernel of standard deviation `sigma` voxels, truncated at 4σ.
fn kernel(sigma: f64) -> Vec<f32> {
    let radius = (4.0 * sigma + 0.5) as isize;
    let w: Vec<f64> = (-radius..=radius)
        .map(|x| libm::exp(-0.5 * (x as f64 / sigma).powi(2)))
        .collect();
    let sum: f64 = w.iter().sum();
    w.iter().map(|x| (x / sum) as f32).collect()
}

/// Separable Gaussian blur with per-axis σ (voxels), mirrored at the borders.
fn gaussian_blur(mut v: Vec<f32>, dims: [usize; 3], sigma: [f64; 3]) -> Vec<f32> {
    let [nx, ny, nz] = dims;
    // Along x and y, plane by plane.
    let kx = kernel(sigma[0]);
    let ky = kernel(sigma[1]);
    v.par_chunks_mut(nx * ny).for_each(|plane| {
        let mut line = Vec::new();
        for j in 0..ny {
            line.clear();
            line.extend_from_slice(&plane[j * nx..(j + 1) * nx]);
            convolve(&line, &kx, |i, x| plane[j * nx + i] = x);
        }
        for i in 0..nx {
            line.clear();
            line.extend((0..ny).map(|j| plane[j * nx + i]));
            convolve(&line, &ky, |j, x| plane[j * nx + i] = x);
        }
    });
    // Along z, one row of columns at a time.
    let kz = kernel(sigma[2]);
    let plane = nx * ny;
    let columns: Vec<Vec<f32>> = (0..ny)
        .into_par_iter()
        .map(|j| {
            let mut out = vec![0f32; nx * nz];
            let mut line = Vec::with_capacity(nz);
            for i in 0..nx {
                line.clear();
                line.extend((0..nz).map(|k| v[k * plane + j * nx + i]));
                convolve(&line, &kz, |k, x| out[k * nx + i] = x);
            }
            out
        })
        .collect();
    for (j, col) in columns.iter().enumerate() {
        for k in 0..nz {
            v[k * plane + j * nx..k * plane + (j + 1) * nx]
                .copy_from_slice(&col[k * nx..(k + 1) * nx]);
        }
    }
    v
}

/// `out(i, (line ∗ kernel)[i])` for every `i`, mirroring at the ends (scipy's `reflect`).
fn convolve(line: &[f32], kernel: &[f32], mut out: impl FnMut(usize, f32)) {
    let n = line.len() as isize;
    let r = (kernel.len() / 2) as isize;
    let at = |mut x: isize| {
        // Reflect until inside (a kernel wider than the line reflects more than once).
        loop {
            if x < 0 {
                x = -x - 1;
            } else if x >= n {
                x = 2 * n - x - 1;
            } else {
                return line[x as usize];
            }
        }
    };
    for i in 0..n {
        let mut s = 0.0;
        for (t, &w) in kernel.iter().enumerate() {
            s += w * at(i + t as isize - r);
        }
        out(i as usize, s);
    }
}

/// Counts `Poisson(100 + 3400·s/max s) + N(0, 8)`, clipped to `0..=4095`.
fn detect(signal: &[f32], dims: [usize; 3], channel: u64) -> Vec<u16> {
    let plane = dims[0] * dims[1];
    let max = signal
        .par_iter()
        .copied()
        .reduce(|| 0.0, f32::max)
        .max(1e-9);
    let mut out = vec![0u16; signal.len()];
    out.par_chunks_mut(plane)
        .zip(signal.par_chunks(plane))
        .enumerate()
        .for_each(|(k, (dst, src))| {
            let mut rng = SplitMix64(SEED ^ (channel << 40) ^ (k as u64) << 1 ^ 1);
            for (d, &s) in dst.iter_mut().zip(src) {
                let expected = 100.0 + 3400.0 * f64::from(s / max);
                let counts = poisson(&mut rng, expected) + 8.0 * normal(&mut rng);
                *d = counts.clamp(0.0, 4095.0) as u16;
            }
        });
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn stacks_are_deterministic_and_confocal_like() {
        let a = stack([96, 80, 16], 3);
        let b = stack([96, 80, 16], 3);
        assert_eq!(a.dims, b.dims);
        for (x, y) in a.channels.iter().zip(&b.channels) {
            assert_eq!(x.data, y.data);
        }
        for (c, ch) in a.channels.iter().enumerate() {
            let ChannelData::U16(v) = &ch.data else {
                panic!("uint16");
            };
            let max = v.iter().copied().max().unwrap_or(0);
            let low = {
                let mut s = v.clone();
                s.sort_unstable();
                s[s.len() / 10]
            };
            // Thin tubes leave a dark background near 100 counts; every channel has bright
            // objects up to 12 bits.
            if c == 0 {
                assert!((60..=200).contains(&low), "10 % quantile {low}");
            }
            assert!(max > 2500 && max <= 4095, "max {max}");
        }
    }

    #[test]
    fn blur_keeps_the_sum_away_from_the_borders() {
        let dims = [21, 21, 21];
        let mut v = vec![0f32; 21 * 21 * 21];
        v[index(dims, 10, 10, 10)] = 1.0;
        let b = gaussian_blur(v, dims, [1.0, 1.5, 2.0]);
        let sum: f32 = b.iter().sum();
        assert!((sum - 1.0).abs() < 1e-4, "sum {sum}");
        assert!(b[index(dims, 10, 10, 10)] > b[index(dims, 11, 10, 10)]);
        assert!(b[index(dims, 10, 10, 12)] > b[index(dims, 12, 10, 10)]);
    }
}
