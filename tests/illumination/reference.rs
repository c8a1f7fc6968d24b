//! The exact reference for illumination tests and benches: back sampling on the σ grid.
//! (Shared by `tests/illumination.rs` and `benches/illumination.rs`.)

use glam::DVec3;
use rayon::prelude::*;
use sfpview::illumination::lattice::SigmaGrid;
use sfpview::illumination::{LightField, LightLattice};
use sfpview::volume::grid;

/// Back sampling (SPEC §3.1, §5) at every point of a lattice of reduction `reduce`.
pub fn back_sample_sigma(
    sigma: &SigmaGrid<'_>,
    light_dir: DVec3,
    l0: f32,
    reduce: u32,
) -> LightField {
    let lattice = LightLattice::new(sigma.dims, reduce);
    let dims = lattice.dims;
    let n: usize = dims.iter().product();
    let values = (0..n)
        .into_par_iter()
        .map(|idx| {
            let p = [
                idx % dims[0],
                (idx / dims[0]) % dims[1],
                idx / (dims[0] * dims[1]),
            ];
            back_sample_at(sigma, light_dir, l0, lattice.index_coords_of(p))
        })
        .collect();
    LightField::exact(lattice, l0, values).expect("fits in memory")
}

/// Back sampling at one voxel centre `p`.
pub fn back_sample_point(sigma: &SigmaGrid<'_>, light_dir: DVec3, l0: f32, p: [usize; 3]) -> f32 {
    back_sample_at(sigma, light_dir, l0, p.map(|x| x as f64))
}

/// Back sampling at index coordinates `q`: march towards the light (−ℓ) in steps of at most
/// `0.1·min(s)` µm to the box face, σ^ex trilinear (clamped to the edge voxels), τ by the
/// trapezoid rule, `L = L0·exp(−τ)`. Exact up to O(h²).
pub fn back_sample_at(sigma: &SigmaGrid<'_>, light_dir: DVec3, l0: f32, q: [f64; 3]) -> f32 {
    let ell = light_dir.try_normalize().unwrap_or(DVec3::Z);
    let ell = [ell.x, ell.y, ell.z];
    let s = sigma.spacing_um;
    let h_max = 0.1 * s[0].min(s[1]).min(s[2]);
    let box_um = [0, 1, 2].map(|a| sigma.dims[a] as f64 * s[a]);
    let p = grid::pos_from_index(q, s);
    // Distance along −ℓ to the box face.
    let mut s_max = f64::INFINITY;
    for a in 0..3 {
        if ell[a] > 0.0 {
            s_max = s_max.min(p[a] / ell[a]);
        } else if ell[a] < 0.0 {
            s_max = s_max.min((box_um[a] - p[a]) / -ell[a]);
        }
    }
    let s_max = s_max.max(0.0);
    let steps = (s_max / h_max).ceil().max(1.0) as usize;
    let h = s_max / steps as f64;
    let sigma_at = |dist: f64| {
        let x = [0, 1, 2].map(|a| p[a] - dist * ell[a]);
        let qx = grid::index_coords(x, s);
        grid::trilinear(qx, sigma.dims, |i, j, k| f64::from(sigma.at(i, j, k)))
    };
    let mut tau = 0.5 * (sigma_at(0.0) + sigma_at(s_max));
    for k in 1..steps {
        tau += sigma_at(k as f64 * h);
    }
    (f64::from(l0) * (-tau * h).exp()) as f32
}
