//! Where the excitation light passes unattenuated, exactly: the cells of the voxel grid in
//! which every trilinear sample gives `σ^ex_f = 0` for every light field `f`. A light march
//! skips its samples there without reading the densities: a skipped sample would add
//! `0·Δ` to every `τ_f`, so the optical depth is the same to the bit.
//!
//! A *cell* is named by the lower corner `(x0, y0, z0)` that [`grid::lerp_axis`] gives a
//! sample (clamped to the edge voxels, so the cells of the last index on an axis reach the
//! box face); it is clear when its eight corner voxels (`x1 = min(x0 + 1, n − 1)`, …) are all
//! empty for the materials that absorb excitation light ([`DensityGrid::empty_voxels`]).

use super::{Coeffs, DensityGrid};
use crate::volume::grid;
use rayon::prelude::*;

/// The clear cells of a grid, one bit per cell, x fastest.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct ClearCells {
    dims: [usize; 3],
    bits: Vec<u64>,
}

impl ClearCells {
    /// The clear cells of `grid` for the excitation coefficients of `coeffs`.
    pub fn new(grid: &DensityGrid, coeffs: &Coeffs) -> Self {
        let f_n = coeffs.fields;
        let absorbs = |k: usize| {
            coeffs
                .ex
                .get(k * f_n..(k + 1) * f_n)
                .is_some_and(|row| row.iter().any(|&a| a != 0.0))
        };
        let empty = grid.empty_voxels(absorbs);
        let dims = grid.dims;
        let [nx, ny, nz] = dims;
        let at = |i: usize, j: usize, k: usize| empty[(k * ny + j) * nx + i];
        // Per z-slice of cells, their bits (x fastest), then packed.
        let clear: Vec<bool> = (0..nz)
            .into_par_iter()
            .flat_map_iter(|k| {
                let k1 = (k + 1).min(nz - 1);
                let at = &at;
                (0..ny).flat_map(move |j| {
                    let j1 = (j + 1).min(ny - 1);
                    (0..nx).map(move |i| {
                        let i1 = (i + 1).min(nx - 1);
                        [i, i1].iter().all(|&x| {
                            [j, j1].iter().all(|&y| [k, k1].iter().all(|&z| at(x, y, z)))
                        })
                    })
                })
            })
            .collect();
        let mut bits = vec![0u64; clear.len().div_ceil(64)];
        for (c, _) in clear.iter().enumerate().filter(|(_, c)| **c) {
            bits[c / 64] |= 1 << (c % 64);
        }
        Self { dims, bits }
    }

    /// Is the cell of a sample at index coordinates `q` (inside the box) clear?
    #[inline]
    pub fn is_clear(&self, q: [f64; 3]) -> bool {
        let [nx, ny, nz] = self.dims;
        let (i, _, _) = grid::lerp_axis(q[0], nx);
        let (j, _, _) = grid::lerp_axis(q[1], ny);
        let (k, _, _) = grid::lerp_axis(q[2], nz);
        let c = (k * ny + j) * nx + i;
        self.bits.get(c / 64).is_some_and(|w| w >> (c % 64) & 1 == 1)
    }

    /// The number of clear cells.
    pub fn count(&self) -> usize {
        self.bits.iter().map(|w| w.count_ones() as usize).sum()
    }
}
