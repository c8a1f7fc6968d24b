//! Layer interpolation (Ebert & Parent): each layer perpendicular to the principal axis is lit
//! from the previous one by bilinear interpolation. O(n³), but every layer blurs the light a
//! little more, so shadows widen with depth (the paper's Fig. 2) — kept to show it.

use crate::illumination::lattice::{LightFrame, SigmaGrid};
use crate::illumination::{LightField, LightLattice, quantise};
use crate::memory::{MemoryError, try_zeroed_vec};
use crate::model::Counters;
use glam::DVec3;
use rayon::prelude::*;

/// Layers of at least this many points are computed in parallel (rows over threads).
const PARALLEL_LAYER_POINTS: usize = 1 << 16;

/// Layer interpolation (Ebert & Parent): each layer perpendicular to the principal axis bilinearly from
/// the previous one. O(n³); shadows blur layer after layer — kept to show it.
///
/// SPEC §3.1, `L(x) = L0·exp(−∫_0^∞ σ^ex(x − s·ℓ) ds)`, one layer at a time: with `x'` the
/// point one layer back along −ℓ (in the previous layer, `ds = step_um` µm away),
/// `L(x) = L(x')·exp(−½(σ(x') + σ(x))·ds)`, `L(x')` and `σ(x')` bilinear in that layer. The
/// first layer gets `L0·exp(−σ·ds/2)` (half a layer from the entry face); a point whose back
/// step leaves the box through a side face gets `L0·exp(−σ·f·ds)`, `f` the fraction of the step
/// inside. σ^ex = `sigma.sigma_per_um`, ℓ = `light_dir` (normalised here), L0 = `l0`. The result
/// has `reduce = 1`. A zero or non-finite direction, or an empty grid, gives `L ≡ L0` on the
/// grid. Counts one light field and one σ sample per voxel; it traces no rays.
pub fn layer_illuminate(
    sigma: &SigmaGrid<'_>,
    light_dir: DVec3,
    l0: f32,
    counters: &Counters,
) -> Result<LightField, MemoryError> {
    let frame = match LightFrame::new(sigma.dims, sigma.spacing_um, light_dir, 1) {
        Ok(f) => f,
        Err(_) => {
            let lattice = LightLattice {
                dims: sigma.dims,
                reduce: 1,
            };
            return LightField::from_ratios(lattice, l0, (0..lattice.len()).map(|_| 1.0));
        }
    };
    let [n_u, n_v, n_p] = frame.dims_c;
    let [du, dv] = frame.slope;
    let ds = frame.step_um;
    let unit = LightField::unit(l0);
    // σ of one canonical layer, U fastest.
    let layer_sigma = |t: usize| -> Vec<f64> {
        let mut out = Vec::with_capacity(n_u * n_v);
        for v in 0..n_v {
            for u in 0..n_u {
                let [x, y, z] = frame.real([u, v, t]);
                out.push(f64::from(sigma.at(x, y, z)));
            }
        }
        out
    };
    let mut values = try_zeroed_vec::<u16>(frame.len(), "a light field")?;
    let mut prev_sigma = layer_sigma(0);
    // The light as the ratio L/L0 (what the field stores).
    let mut prev_light: Vec<f64> = prev_sigma.iter().map(|s| (-s * 0.5 * ds).exp()).collect();
    store_layer(&frame, &mut values, &prev_light, 0, unit);
    for t in 1..n_p {
        let cur_sigma = layer_sigma(t);
        let mut cur_light = vec![0.0f64; n_u * n_v];
        let fill_row = |(v, row): (usize, &mut [f64])| {
            for (u, out) in row.iter_mut().enumerate() {
                let s = cur_sigma[v * n_u + u];
                // One layer back along −ℓ.
                let bu = u as f64 - du;
                let bv = v as f64 - dv;
                // Fraction of the step inside the box (the side faces sit at −½).
                let mut frac: f64 = 1.0;
                if du > 0.0 && bu < -0.5 {
                    frac = frac.min((u as f64 + 0.5) / du);
                }
                if dv > 0.0 && bv < -0.5 {
                    frac = frac.min((v as f64 + 0.5) / dv);
                }
                *out = if frac < 1.0 {
                    (-s * frac * ds).exp()
                } else {
                    let lp = bilinear(&prev_light, n_u, n_v, bu, bv);
                    let sp = bilinear(&prev_sigma, n_u, n_v, bu, bv);
                    lp * (-0.5 * (sp + s) * ds).exp()
                };
            }
        };
        // Each layer waits for the previous one: split it over threads only when it is big
        // enough to pay for the barrier.
        if n_u * n_v >= PARALLEL_LAYER_POINTS {
            cur_light.par_chunks_mut(n_u).enumerate().for_each(fill_row);
        } else {
            cur_light.chunks_mut(n_u).enumerate().for_each(fill_row);
        }
        store_layer(&frame, &mut values, &cur_light, t, unit);
        prev_sigma = cur_sigma;
        prev_light = cur_light;
    }
    Counters::add(&counters.light_fields_built, 1);
    Counters::add(&counters.samples, frame.len() as u64);
    let lattice = LightLattice {
        dims: frame.dims,
        reduce: 1,
    };
    Ok(LightField::quantised(lattice, l0, values))
}

/// Write canonical layer `t` (ratios `L/L0`) into the field, quantised with `unit`
/// ([`LightField::unit`]).
fn store_layer(frame: &LightFrame, values: &mut [u16], layer: &[f64], t: usize, unit: f64) {
    let n_u = frame.dims_c[0];
    for (k, &l) in layer.iter().enumerate() {
        let idx = frame.linear([k % n_u, k / n_u, t]);
        if let Some(x) = values.get_mut(idx) {
            *x = quantise(l, unit);
        }
    }
}

/// Bilinear interpolation of a layer (U fastest) at `(u, v)`, clamped to the edge points.
fn bilinear(layer: &[f64], n_u: usize, n_v: usize, u: f64, v: f64) -> f64 {
    let axis = |x: f64, n: usize| {
        let x = x.clamp(0.0, (n - 1) as f64);
        let x0 = x.floor();
        let i0 = x0 as usize;
        (i0, (i0 + 1).min(n - 1), x - x0)
    };
    let (u0, u1, fu) = axis(u, n_u);
    let (v0, v1, fv) = axis(v, n_v);
    let at = |u: usize, v: usize| layer.get(v * n_u + u).copied().unwrap_or(0.0);
    let a = at(u0, v0) + (at(u1, v0) - at(u0, v0)) * fu;
    let b = at(u0, v1) + (at(u1, v1) - at(u0, v1)) * fu;
    a + (b - a) * fv
}
