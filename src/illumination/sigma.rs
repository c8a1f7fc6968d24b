//! σ^ex at the voxel centres, as the illumination methods read it (SPEC §3.1:
//! `σ^ex_f = Σ_k α^ex_{k,f} ρ_k`, the densities at the centre itself).
//!
//! A [`SigmaSource`] gives σ^ex of every light field at a voxel. [`GridSigma`] computes it on
//! the fly from the density grid's raw values (one monomorphised reader per raw type, like the
//! viewing kernel), so no σ grid is stored: template rays read the densities of the voxels
//! they visit, once per visit for all fields. [`super::lattice::SigmaGrid`] is a stored σ grid of one field
//! (the tests' closed-form volumes, and layer interpolation's grid).

use crate::model::grid::{GreyView, Raw, RawKind};
use crate::model::{Coeffs, DensityGrid, ProbeBlock};

/// Where the illumination reads σ^ex: every field's value at a voxel centre.
pub trait SigmaSource: Sync {
    /// Voxels per axis `(nx, ny, nz)`.
    fn dims(&self) -> [usize; 3];

    /// Number of light fields (the length of what [`Self::sigma`] writes).
    fn fields(&self) -> usize;

    /// `σ^ex_f` (1/µm) of every field `f` at the voxel of linear index `idx` (x fastest), whose
    /// coordinates `xyz()` gives when needed, into `out`. 0 for an index the source does not
    /// hold (a source of the wrong shape is read as empty there, not a panic).
    fn sigma(&self, idx: usize, xyz: impl FnOnce() -> [usize; 3], out: &mut [f64]);

    /// [`Self::sigma`] of the `len` voxels of an x-row from linear index `start`, whose first
    /// voxel is at `xyz0`, field-major into `out` (`out[f·len + n]`), bit for bit.
    fn sigma_run(&self, start: usize, len: usize, xyz0: [usize; 3], out: &mut [f64]) {
        let mut s = vec![0.0; self.fields()];
        for n in 0..len {
            let [x, y, z] = xyz0;
            self.sigma(start + n, || [x + n, y, z], &mut s);
            for (k, &v) in s.iter().enumerate() {
                if let Some(o) = out.get_mut(k * len + n) {
                    *o = v;
                }
            }
        }
    }
}

/// One grey slot as σ reads it: SPEC §2 in `f64`, as [`DensityGrid::sample_voxel`] applies it.
#[derive(Clone, Debug)]
struct GreySigma<'a, T> {
    values: &'a [T],
    /// What a NaN raw value reads as (`lo′` in `f32`).
    nan: f32,
    /// `lo′ = lo + shift`.
    lo: f64,
    /// `hi − lo`; 0 for a window that gives density 0 everywhere.
    width: f64,
    /// `α^ex[k][f]` of the slot's material `k`, per field.
    alpha: Vec<f64>,
    /// For an integer raw type, the density of every raw value (index [`Raw::level`]),
    /// computed as [`Self::rho`] computes it: a lookup instead of a division per voxel.
    /// Empty for a float type.
    rho_of: Vec<f64>,
}

impl<T: Raw> GreySigma<'_, T> {
    /// The density of the raw value `x` (as `f64`): `clamp((x − lo′) / (hi − lo), 0, 1)`.
    #[inline(always)]
    fn rho_of_value(&self, x: f64) -> f64 {
        if self.width == 0.0 {
            0.0
        } else {
            ((x - self.lo) / self.width).clamp(0.0, 1.0)
        }
    }

    /// The density of `raw`: from the table for an integer type, else computed.
    #[inline(always)]
    fn rho(&self, raw: T) -> f64 {
        match self.rho_of.get(raw.level()) {
            Some(&rho) if T::LEVELS > 0 => rho,
            _ => self.rho_of_value(f64::from(raw.value(self.nan))),
        }
    }

    /// The table of [`Self::rho_of`] for an integer type that has no more values than the
    /// slot has voxels (else the table would cost more than it saves).
    fn with_table(mut self) -> Self {
        if T::LEVELS > 0 && T::LEVELS <= self.values.len() {
            // An integer's `value` is its level as `f32`, exactly.
            self.rho_of = (0..T::LEVELS)
                .map(|level| self.rho_of_value(level as f64))
                .collect();
        }
        self
    }
}

/// σ^ex of every light field computed from the density grid's raw values of type `T` as the
/// rays read them: bit for bit what [`DensityGrid::sample_voxel`] and [`Coeffs::sigma_ex`]
/// give, rounded to `f32` as a stored σ grid held it.
#[derive(Clone, Debug)]
pub struct GridSigma<'a, T> {
    dims: [usize; 3],
    fields: usize,
    grey: Vec<GreySigma<'a, T>>,
    /// The label material per voxel (0: none, else index + 1) and `α^ex` of every material,
    /// `F` per material.
    labels: Option<(&'a [u16], Vec<f64>)>,
    /// The probe's block and its material's `α^ex` per field.
    probe: Option<(&'a ProbeBlock, Vec<f64>)>,
}

impl<'a, T: Raw> GridSigma<'a, T> {
    /// The σ of `coeffs` on `grid`, whose raw type must be `T` ([`with_grid_sigma`] picks
    /// it); grey values of another type count as density 0, as in
    /// [`DensityGrid::sample_voxel`].
    pub fn new(grid: &'a DensityGrid, coeffs: &Coeffs) -> Self {
        let f_n = coeffs.fields;
        let row = |k: usize| -> Vec<f64> {
            (0..f_n)
                .map(|f| coeffs.ex.get(k * f_n + f).copied().unwrap_or(0.0))
                .collect()
        };
        let views: Vec<GreyView<'a, T>> = grid.grey_views::<T>().unwrap_or_else(|| {
            debug_assert!(
                false,
                "the grid's grey values are not stored as its raw type"
            );
            Vec::new()
        });
        let grey = views
            .iter()
            .zip(grid.grey_slots())
            .map(|(view, slot)| {
                let [lo, hi] = slot.window;
                let width = hi - lo;
                GreySigma {
                    values: view.values,
                    nan: view.lo,
                    lo: slot.read_lo(),
                    width: if width != 0.0 && width.is_finite() {
                        width
                    } else {
                        0.0
                    },
                    alpha: row(slot.material),
                    rho_of: Vec::new(),
                }
                .with_table()
            })
            .collect();
        let materials = coeffs.ex.len() / f_n.max(1);
        let labels = grid
            .label_values()
            .map(|l| (l, (0..materials).flat_map(row).collect()));
        let probe = grid.probe.as_ref().zip(grid.probe_material.map(row));
        Self {
            dims: grid.dims,
            fields: f_n,
            grey,
            labels,
            probe,
        }
    }
}

impl<T: Raw> SigmaSource for GridSigma<'_, T> {
    fn dims(&self) -> [usize; 3] {
        self.dims
    }

    fn fields(&self) -> usize {
        self.fields
    }

    #[inline(always)]
    fn sigma(&self, idx: usize, xyz: impl FnOnce() -> [usize; 3], out: &mut [f64]) {
        // The materials in the order `DensitySample::for_each` visits them: grey slots, the
        // label, the probe. A density of 0 adds +0, which leaves the sum as it is.
        out.iter_mut().for_each(|s| *s = 0.0);
        for g in &self.grey {
            let Some(&raw) = g.values.get(idx) else {
                continue;
            };
            let rho = g.rho(raw);
            for (s, &a) in out.iter_mut().zip(&g.alpha) {
                *s += a * rho;
            }
        }
        if let Some((labels, alpha)) = &self.labels
            && let Some(&m) = labels.get(idx)
            && m != 0
        {
            let k = usize::from(m) - 1;
            let row = alpha
                .get(k * self.fields..(k + 1) * self.fields)
                .unwrap_or(&[]);
            for (s, &a) in out.iter_mut().zip(row) {
                *s += a;
            }
        }
        if let Some((block, alpha)) = &self.probe {
            let [i, j, k] = xyz();
            let rho = f64::from(block.get(i, j, k)).clamp(0.0, 1.0);
            if rho > 0.0 {
                for (s, &a) in out.iter_mut().zip(alpha) {
                    *s += a * rho;
                }
            }
        }
        // A stored σ grid held `f32`.
        out.iter_mut().for_each(|s| *s = f64::from(*s as f32));
    }

    /// The row slot by slot (the same sums per voxel, in the same order, as [`Self::sigma`]).
    fn sigma_run(&self, start: usize, len: usize, xyz0: [usize; 3], out: &mut [f64]) {
        let f_n = self.fields;
        let Some(out) = out.get_mut(..len * f_n) else {
            return;
        };
        out.iter_mut().for_each(|s| *s = 0.0);
        for g in &self.grey {
            // A window of width 0 adds density 0 everywhere, which changes no sum.
            if g.width == 0.0 {
                continue;
            }
            let Some(values) = g.values.get(start..start + len) else {
                continue;
            };
            for (row, &a) in out.chunks_exact_mut(len).zip(&g.alpha) {
                for (s, &raw) in row.iter_mut().zip(values) {
                    *s += a * g.rho(raw);
                }
            }
        }
        if let Some((labels, alpha)) = &self.labels
            && let Some(labels) = labels.get(start..start + len)
        {
            for (n, &m) in labels.iter().enumerate() {
                if m == 0 {
                    continue;
                }
                let k = usize::from(m) - 1;
                let row = alpha.get(k * f_n..(k + 1) * f_n).unwrap_or(&[]);
                for (f, &a) in row.iter().enumerate() {
                    out[f * len + n] += a;
                }
            }
        }
        if let Some((block, alpha)) = &self.probe {
            let [x0, y, z] = xyz0;
            let b = block.bounds;
            if (b.lo[1]..b.hi[1]).contains(&y) && (b.lo[2]..b.hi[2]).contains(&z) {
                for x in b.lo[0].max(x0)..b.hi[0].min(x0 + len) {
                    let rho = f64::from(block.get(x, y, z)).clamp(0.0, 1.0);
                    if rho > 0.0 {
                        for (f, &a) in alpha.iter().enumerate() {
                            out[f * len + (x - x0)] += a * rho;
                        }
                    }
                }
            }
        }
        out.iter_mut().for_each(|s| *s = f64::from(*s as f32));
    }
}

/// Calls `f` with the [`GridSigma`] of `coeffs` on `grid`, monomorphised for the grid's raw
/// type.
pub fn with_grid_sigma<R>(
    grid: &DensityGrid,
    coeffs: &Coeffs,
    f: impl GridSigmaFn<Output = R>,
) -> R {
    match grid.raw_kind() {
        RawKind::U8 => f.call(&GridSigma::<u8>::new(grid, coeffs)),
        RawKind::U16 => f.call(&GridSigma::<u16>::new(grid, coeffs)),
        RawKind::F32 => f.call(&GridSigma::<f32>::new(grid, coeffs)),
    }
}

/// What [`with_grid_sigma`] runs: a function generic over the σ source (a closure cannot be).
pub trait GridSigmaFn {
    /// Its result.
    type Output;

    /// Run on `sigma`.
    fn call<S: SigmaSource>(self, sigma: &S) -> Self::Output;
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::model::DensitySample;
    use std::sync::Arc;

    #[test]
    fn grid_sigma_equals_sample_voxel_and_sigma_ex() {
        let volume = crate::sample::bundled();
        let mut scene = crate::scene::defaults::default_scene(&volume);
        let a = scene.channels[0].material.absorb_ex.get(0);
        scene.channels[0].material.absorb_ex =
            crate::scene::Absorb::PerMaterial(vec![a, 3.0 * a, a]);
        scene.probe = Some(crate::scene::defaults::default_probe(&volume));
        let materials = crate::scene::material::build(&scene, &volume, &[]).unwrap();
        let coeffs = Coeffs::new(&materials);
        assert_eq!(coeffs.fields, 2);
        let dims = volume.dims;
        let volume = Arc::new(volume);
        let probe = crate::model::ProbeBlock::scan_convert(
            scene.probe.as_ref().unwrap(),
            dims,
            volume.spacing_um(),
        );
        let grid = DensityGrid::build(&volume, &scene, &materials, Some(probe)).unwrap();
        assert!(grid.probe.is_some());
        assert_eq!(grid.raw_kind(), RawKind::U16);
        let src = GridSigma::<u16>::new(&grid, &coeffs);
        let mut sample = DensitySample::for_grid(&grid);
        let mut want = vec![0.0; 2];
        let mut got = vec![0.0; 2];
        let mut nonzero = 0;
        let [nx, ny, nz] = dims;
        for k in 0..nz {
            for j in 0..ny {
                for i in 0..nx {
                    grid.sample_voxel(i, j, k, &mut sample);
                    coeffs.sigma_ex(&grid, &sample, &mut want);
                    src.sigma((k * ny + j) * nx + i, || [i, j, k], &mut got);
                    for f in 0..2 {
                        assert_eq!(got[f], f64::from(want[f] as f32), "({i}, {j}, {k}) f {f}");
                    }
                    nonzero += usize::from(got[1] > 0.0);
                }
            }
        }
        assert!(nonzero > 1000);
        // The u16 slots read their densities from a table; a row at once gives each
        // voxel's bits.
        assert!(src.grey.iter().all(|g| g.rho_of.len() == 65536));
        let mut run = vec![0.0; 2 * nx];
        for k in 0..nz {
            for j in 0..ny {
                let start = (k * ny + j) * nx;
                src.sigma_run(start, nx, [0, j, k], &mut run);
                for i in 0..nx {
                    src.sigma(start + i, || [i, j, k], &mut got);
                    for f in 0..2 {
                        assert_eq!(run[f * nx + i], got[f], "({i}, {j}, {k}) f {f}");
                    }
                }
            }
        }
    }

    #[test]
    fn the_density_table_gives_the_computed_density_of_every_value() {
        let values = vec![0u16; 70_000];
        for (lo, width) in [(100.0, 2900.0), (-3.5, 1e-3), (65535.0, 1.0), (0.0, 0.0)] {
            let g = GreySigma {
                values: &values,
                nan: 0.0,
                lo,
                width,
                alpha: vec![1.0],
                rho_of: Vec::new(),
            }
            .with_table();
            assert_eq!(g.rho_of.len(), 65536);
            for v in 0..=u16::MAX {
                let want = g.rho_of_value(f64::from(v.value(0.0)));
                assert_eq!(g.rho(v).to_bits(), want.to_bits(), "{v} in ({lo}, {width})");
            }
        }
        // Fewer voxels than values: no table, the same densities.
        let few = [7u8, 200];
        let g = GreySigma {
            values: &few,
            nan: 0.0,
            lo: 10.0,
            width: 100.0,
            alpha: vec![1.0],
            rho_of: Vec::new(),
        }
        .with_table();
        assert!(g.rho_of.is_empty());
        assert_eq!((g.rho(7), g.rho(200)), (0.0, 1.0));
    }
}
