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
use crate::memory::{MemoryError, try_zeroed_vec};
use crate::volume::grid;
use rayon::prelude::*;

/// The clear cells of a grid, one bit per cell, x fastest.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct ClearCells {
    dims: [usize; 3],
    bits: Vec<u64>,
}

impl ClearCells {
    /// The clear cells of `grid` for the excitation coefficients of `coeffs`. The maps are
    /// allocated fallibly (an error, not an abort, when the memory is not there).
    pub fn new(grid: &DensityGrid, coeffs: &Coeffs) -> Result<Self, MemoryError> {
        let f_n = coeffs.fields;
        let absorbs = |k: usize| {
            coeffs
                .ex
                .get(k * f_n..(k + 1) * f_n)
                .is_some_and(|row| row.iter().any(|&a| a != 0.0))
        };
        let empty = grid.empty_voxels(absorbs)?;
        let dims = grid.dims;
        let [nx, ny, nz] = dims;
        let at = |i: usize, j: usize, k: usize| empty[(k * ny + j) * nx + i];
        let clear_cell = |[i, j, k]: [usize; 3]| {
            let (i1, j1, k1) = (
                (i + 1).min(nx - 1),
                (j + 1).min(ny - 1),
                (k + 1).min(nz - 1),
            );
            [i, i1].iter().all(|&x| {
                [j, j1]
                    .iter()
                    .all(|&y| [k, k1].iter().all(|&z| at(x, y, z)))
            })
        };
        // Each word's 64 cells (x fastest), words in parallel.
        let n = empty.len();
        let mut bits = try_zeroed_vec::<u64>(n.div_ceil(64), "the clear-cell map")?;
        bits.par_iter_mut().enumerate().for_each(|(w, word)| {
            let first = w * 64;
            let mut cell = [first % nx, (first / nx) % ny, first / (nx * ny)];
            for bit in 0..(n - first).min(64) {
                if clear_cell(cell) {
                    *word |= 1 << bit;
                }
                cell[0] += 1;
                if cell[0] == nx {
                    cell[0] = 0;
                    cell[1] += 1;
                    if cell[1] == ny {
                        cell[1] = 0;
                        cell[2] += 1;
                    }
                }
            }
        });
        Ok(Self { dims, bits })
    }

    /// Is the cell of a sample at index coordinates `q` (inside the box) clear?
    #[inline]
    pub fn is_clear(&self, q: [f64; 3]) -> bool {
        let [nx, ny, nz] = self.dims;
        let (i, _, _) = grid::lerp_axis(q[0], nx);
        let (j, _, _) = grid::lerp_axis(q[1], ny);
        let (k, _, _) = grid::lerp_axis(q[2], nz);
        let c = (k * ny + j) * nx + i;
        self.bits
            .get(c / 64)
            .is_some_and(|w| w >> (c % 64) & 1 == 1)
    }

    /// The number of clear cells.
    pub fn count(&self) -> usize {
        self.bits.iter().map(|w| w.count_ones() as usize).sum()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::model::coeffs::{TAU_DARK, optical_depth, optical_depth_to_dark};
    use crate::model::{DensitySample, VolumeBox};
    use crate::scene::Absorb;
    use crate::volume::{Channel, ChannelData, ChannelKind, SourceInfo, Volume};
    use glam::DVec3;
    use std::sync::Arc;

    /// A noisy background just below the window's `lo` with a bright block, and a grid of it.
    fn grid(absorb_ex: f64) -> (DensityGrid, Coeffs) {
        let n = 12;
        let data: Vec<f32> = (0..n * n * n)
            .map(|v| {
                let (i, j, k) = (v % n, (v / n) % n, v / (n * n));
                if (4..7).contains(&i) && (3..9).contains(&j) && (5..8).contains(&k) {
                    150.0 + (v % 7) as f32
                } else {
                    90.0 + (v % 11) as f32
                }
            })
            .collect();
        let volume = Arc::new(Volume {
            dims: [n; 3],
            voxel_size_um: Some([1.0, 0.5, 2.0]),
            channels: vec![Channel {
                name: None,
                kind: ChannelKind::Grey,
                data: ChannelData::F32(data),
            }],
            source: SourceInfo::generated(),
        });
        let mut scene = crate::scene::defaults::default_scene(&volume);
        scene.channels[0].window = [100.0, 160.0];
        scene.channels[0].material.absorb_ex = Absorb::Scalar(absorb_ex);
        let materials = crate::scene::material::build(&scene, &volume, &[]).unwrap();
        let grid = DensityGrid::build(&volume, &scene, &materials, None).unwrap();
        (grid, Coeffs::new(&materials))
    }

    #[test]
    fn clear_cells_give_density_zero_and_the_skipping_march_is_bit_identical() {
        let (grid, coeffs) = grid(0.7);
        let clear = ClearCells::new(&grid, &coeffs).unwrap();
        assert!(clear.count() > 1000, "{} clear cells", clear.count());
        // Every sample in a clear cell has no density at all.
        let mut sample = DensitySample::for_grid(&grid);
        let mut seen = 0;
        for i in 0..20_000u32 {
            let f = |m: u32| f64::from((i * m) % 1000) / 1000.0;
            let q = [f(7) * 12.0 - 0.5, f(13) * 12.0 - 0.5, f(29) * 12.0 - 0.5];
            if clear.is_clear(q) {
                seen += 1;
                grid.sample_trilinear(q, &mut sample);
                assert!(sample.grey.iter().all(|&g| g <= 0.0), "{q:?}");
            }
        }
        assert!(seen > 1000);
        // The march skipping clear cells gives the optical depth of the full march, bit for
        // bit, along lines through the block and beside it.
        let vb = VolumeBox::new(grid.dims, grid.spacing_um);
        for (start, dir) in [
            ([0.3, 0.2, 0.1], [0.4, 0.5, 1.0]),
            ([11.9, 5.0, 23.0], [-1.0, 0.1, -0.3]),
            ([5.5, 3.0, 12.0], [0.0, 1.0, 0.0]),
        ] {
            let start = DVec3::from(start);
            let dir = DVec3::from(dir).try_normalize().unwrap();
            let (_, length) = vb.span_from(start, dir).unwrap();
            let mut tau = [[0.0]; 2];
            let mut sigma = [0.0];
            optical_depth(
                &grid,
                &coeffs,
                start,
                dir,
                length,
                0.05,
                &mut sample,
                &mut sigma,
                &mut tau[0],
            );
            optical_depth_to_dark(
                &grid,
                &coeffs,
                Some(&clear),
                start,
                dir,
                length,
                0.05,
                &mut sample,
                &mut sigma,
                &mut tau[1],
            );
            assert_eq!(tau[0][0].to_bits(), tau[1][0].to_bits(), "{start} {dir}");
        }
    }

    #[test]
    fn a_dark_march_stops_early_with_the_same_light() {
        let (grid, coeffs) = grid(5000.0);
        let mut sample = DensitySample::for_grid(&grid);
        let start = DVec3::new(5.0, 3.0, 23.9);
        let dir = DVec3::new(0.0, 0.0, -1.0);
        let (mut full, mut dark, mut sigma) = ([0.0], [0.0], [0.0]);
        let n_full = optical_depth(
            &grid,
            &coeffs,
            start,
            dir,
            23.9,
            0.05,
            &mut sample,
            &mut sigma,
            &mut full,
        );
        let n_dark = optical_depth_to_dark(
            &grid,
            &coeffs,
            None,
            start,
            dir,
            23.9,
            0.05,
            &mut sample,
            &mut sigma,
            &mut dark,
        );
        assert!(
            full[0] > dark[0] && dark[0] >= TAU_DARK,
            "{full:?} {dark:?}"
        );
        assert!(n_dark < n_full, "{n_dark} of {n_full} samples");
        assert_eq!((-full[0]).exp(), 0.0);
        assert_eq!((-dark[0]).exp(), 0.0);
    }
}
