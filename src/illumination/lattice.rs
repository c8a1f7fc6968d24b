//! The shared geometry of the illumination methods on the [`LightLattice`]: a stored σ^ex
//! grid, σ on the lattice as template rays read it (the voxels' own, or averaged over the
//! lattice's voxel blocks), and the *light frame* (principal axis, flips, slopes) in which
//! template rays and layer interpolation both march.
//!
//! Index coordinates follow SPEC §1 (`crate::volume::grid`): voxel centres sit on integers,
//! the box spans `[−½, n − ½]` per axis. A lattice of reduction `R` has its point `I` (per
//! axis) at index coordinate `q = R·I + (R−1)/2`, the centre of the voxel block
//! `[R·I, R·I + R)`; `R = 1` puts the points on the voxel centres.

use super::LightLattice;
use super::sigma::SigmaSource;
use crate::error::IllumError;
use crate::model::IndexBox;
use glam::DVec3;
use std::sync::Arc;

/// σ^ex (1/µm) at each voxel centre, x fastest then y then z (the volume's order).
#[derive(Clone, Copy, Debug)]
pub struct SigmaGrid<'a> {
    /// Voxels per axis `(nx, ny, nz)`.
    pub dims: [usize; 3],
    /// Voxel size `(sx, sy, sz)` in µm.
    pub spacing_um: [f64; 3],
    /// `σ^ex` in 1/µm, `nx·ny·nz` values.
    pub sigma_per_um: &'a [f32],
}

impl<'a> SigmaGrid<'a> {
    /// A checked grid: `sigma_per_um` holds exactly `nx·ny·nz` values and the spacing is
    /// finite and positive.
    pub fn new(
        dims: [usize; 3],
        spacing_um: [f64; 3],
        sigma_per_um: &'a [f32],
    ) -> Result<Self, IllumError> {
        let n = voxel_count(dims)?;
        if sigma_per_um.len() != n {
            return Err(IllumError::SigmaLength {
                len: sigma_per_um.len(),
                dims,
                need: n,
            });
        }
        check_spacing(spacing_um)?;
        Ok(Self {
            dims,
            spacing_um,
            sigma_per_um,
        })
    }

    /// σ at voxel `(x, y, z)`; 0 for an index outside the slice (a grid whose slice is too
    /// short is read as empty there rather than panicking).
    #[inline]
    pub fn at(&self, x: usize, y: usize, z: usize) -> f32 {
        let idx = x + self.dims[0] * (y + self.dims[1] * z);
        self.sigma_per_um.get(idx).copied().unwrap_or(0.0)
    }
}

/// A stored σ grid is a σ source of one field.
impl SigmaSource for SigmaGrid<'_> {
    fn dims(&self) -> [usize; 3] {
        self.dims
    }

    fn fields(&self) -> usize {
        1
    }

    #[inline(always)]
    fn sigma(&self, idx: usize, _xyz: impl FnOnce() -> [usize; 3], out: &mut [f64]) {
        if let Some(s) = out.first_mut() {
            *s = f64::from(self.sigma_per_um.get(idx).copied().unwrap_or(0.0));
        }
    }
}

/// `nx·ny·nz`, or an error when an axis is empty or the product overflows.
fn voxel_count(dims: [usize; 3]) -> Result<usize, IllumError> {
    if dims.contains(&0) {
        return Err(IllumError::EmptyVolume { dims });
    }
    dims.iter()
        .try_fold(1usize, |acc, &n| acc.checked_mul(n))
        .ok_or(IllumError::VolumeTooLarge { dims })
}

/// Every voxel size finite and positive.
fn check_spacing(spacing_um: [f64; 3]) -> Result<(), IllumError> {
    if spacing_um.iter().all(|s| s.is_finite() && *s > 0.0) {
        Ok(())
    } else {
        Err(IllumError::Spacing { spacing_um })
    }
}

/// The frame in which light marches: the **principal axis** `p` (the one the light crosses
/// lattice layers fastest along, `argmax_a |ℓ_a| / S_a` with `S` the lattice spacing; for
/// cubic voxels the axis of the principal face, whose normal makes the smallest angle with
/// ℓ) and the two other axes `u`, `v` in increasing order. Each role's axis is flipped when
/// the light travels towards lower indices, so that in *canonical* coordinates `(U, V, t)`
/// the light enters at layer `t = 0` and drifts towards higher `U`, `V`: per layer it moves
/// `slope = (|d_u|, |d_v|) / |d_p| ∈ [0, 1]²` lattice units, `d = ℓ / S`.
#[derive(Clone, Debug, PartialEq)]
pub struct LightFrame {
    /// The real axis of each role `[u, v, p]`.
    pub axes: [usize; 3],
    /// Whether each role's axis is flipped (canonical `c` ↔ real `n − 1 − c`).
    pub flip: [bool; 3],
    /// Lattice points per role `[n_u, n_v, n_p]`.
    pub dims_c: [usize; 3],
    /// Lattice points per real axis.
    pub dims: [usize; 3],
    /// Lattice units the light moves along `u` and `v` per layer, each in `[0, 1]`.
    pub slope: [f64; 2],
    /// Path length in µm from one layer to the next along ℓ: `1 / |d_p|`.
    pub step_um: f64,
    /// The canonical coordinate of the box face the light enters through, per role. `−½`,
    /// except on a flipped axis of a reduced lattice whose last block sticks out of the box.
    pub face: [f64; 3],
    /// The unit light direction ℓ.
    pub light_dir: DVec3,
    /// Signed linear-index strides per role and the offset of canonical `(0, 0, 0)`.
    strides: [i64; 3],
    offset: i64,
}

impl LightFrame {
    /// The frame for a lattice of `dims` points of spacing `spacing_um`, light direction
    /// `light_dir` (normalised here), built over a volume of `volume_dims` voxels with
    /// reduction `reduce` (which places the entry faces).
    pub fn new(
        volume_dims: [usize; 3],
        spacing_um: [f64; 3],
        light_dir: DVec3,
        reduce: u32,
    ) -> Result<Self, IllumError> {
        voxel_count(volume_dims)?;
        check_spacing(spacing_um)?;
        if reduce == 0 {
            return Err(IllumError::ReduceZero);
        }
        let ell =
            light_dir
                .try_normalize()
                .filter(|d| d.is_finite())
                .ok_or(IllumError::Direction {
                    direction: light_dir,
                })?;
        let r = reduce as usize;
        let dims = LightLattice::new(volume_dims, reduce).dims;
        let lattice_spacing = spacing_um.map(|s| s * reduce as f64);
        let ell_a = [ell.x, ell.y, ell.z];
        let d = [0, 1, 2].map(|a| ell_a[a] / lattice_spacing[a]);
        // Principal axis: the largest |d_a| (ties to the lowest axis, deterministically).
        let mut p = 0;
        for a in 1..3 {
            if d[a].abs() > d[p].abs() {
                p = a;
            }
        }
        let (u, v) = match p {
            0 => (1, 2),
            1 => (0, 2),
            _ => (0, 1),
        };
        let axes = [u, v, p];
        let flip = axes.map(|a| d[a] < 0.0);
        let dims_c = axes.map(|a| dims[a]);
        let slope = [d[u].abs() / d[p].abs(), d[v].abs() / d[p].abs()].map(|s| s.min(1.0));
        let step_um = 1.0 / d[p].abs();
        // A flipped axis enters through the real box's upper face, which lies `e/R` lattice
        // units inside the lattice's last block when `R·m − n = e > 0`.
        let face = [0, 1, 2].map(|role| {
            let a = axes[role];
            let excess = r * dims[a] - volume_dims[a];
            if flip[role] {
                -0.5 + excess as f64 / r as f64
            } else {
                -0.5
            }
        });
        let real_stride = [1i64, dims[0] as i64, (dims[0] * dims[1]) as i64];
        let mut strides = [0i64; 3];
        let mut offset = 0i64;
        for role in 0..3 {
            let a = axes[role];
            if flip[role] {
                strides[role] = -real_stride[a];
                offset += (dims[a] as i64 - 1) * real_stride[a];
            } else {
                strides[role] = real_stride[a];
            }
        }
        Ok(Self {
            axes,
            flip,
            dims_c,
            dims,
            slope,
            step_um,
            face,
            light_dir: ell,
            strides,
            offset,
        })
    }

    /// The principal axis (0 = x, 1 = y, 2 = z).
    pub fn principal_axis(&self) -> usize {
        self.axes[2]
    }

    /// Lattice points in all.
    pub fn len(&self) -> usize {
        self.dims.iter().product()
    }

    /// Whether the lattice has no point (never, for a frame built by [`LightFrame::new`]).
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// The linear lattice index (x fastest) of canonical point `(U, V, t)`.
    #[inline]
    pub fn linear(&self, c: [usize; 3]) -> usize {
        debug_assert!((0..3).all(|r| c[r] < self.dims_c[r]));
        (self.offset
            + c[0] as i64 * self.strides[0]
            + c[1] as i64 * self.strides[1]
            + c[2] as i64 * self.strides[2]) as usize
    }

    /// The signed step of the linear index per unit of canonical role `role` (0 = `U`,
    /// 1 = `V`, 2 = `t`).
    #[inline]
    pub fn linear_stride(&self, role: usize) -> isize {
        self.strides[role] as isize
    }

    /// Real lattice coordinates of canonical point `c`.
    #[inline]
    pub fn real(&self, c: [usize; 3]) -> [usize; 3] {
        let mut out = [0; 3];
        for (role, &ci) in c.iter().enumerate() {
            let a = self.axes[role];
            out[a] = if self.flip[role] {
                self.dims[a] - 1 - ci
            } else {
                ci
            };
        }
        out
    }

    /// Canonical coordinates of real lattice point `p`.
    #[inline]
    pub fn canonical(&self, p: [usize; 3]) -> [usize; 3] {
        let mut out = [0; 3];
        for (role, c) in out.iter_mut().enumerate() {
            let a = self.axes[role];
            *c = if self.flip[role] {
                self.dims[a] - 1 - p[a]
            } else {
                p[a]
            };
        }
        out
    }

    /// Real lattice coordinates of linear index `idx`.
    #[inline]
    pub fn unlinear(&self, idx: usize) -> [usize; 3] {
        let x = idx % self.dims[0];
        let y = (idx / self.dims[0]) % self.dims[1];
        let z = idx / (self.dims[0] * self.dims[1]);
        [x, y, z]
    }

    /// The canonical box `[lo, hi)` of a real lattice box.
    pub fn canonical_box(&self, b: &IndexBox) -> IndexBox {
        let mut lo = [0; 3];
        let mut hi = [0; 3];
        for role in 0..3 {
            let a = self.axes[role];
            if self.flip[role] {
                lo[role] = self.dims[a] - b.hi[a].min(self.dims[a]);
                hi[role] = self.dims[a] - b.lo[a].min(self.dims[a]);
            } else {
                lo[role] = b.lo[a];
                hi[role] = b.hi[a];
            }
        }
        IndexBox { lo, hi }
    }

    /// The real box of a canonical box.
    pub fn real_box(&self, c: &IndexBox) -> IndexBox {
        let mut lo = [0; 3];
        let mut hi = [0; 3];
        for role in 0..3 {
            let a = self.axes[role];
            if self.flip[role] {
                lo[a] = self.dims[a] - c.hi[role].min(self.dims[a]);
                hi[a] = self.dims[a] - c.lo[role].min(self.dims[a]);
            } else {
                lo[a] = c.lo[role];
                hi[a] = c.hi[role];
            }
        }
        IndexBox { lo, hi }
    }
}

/// σ^ex of every light field on the light lattice, as template rays read it at a canonical
/// point `(U, V, t)` of a frame.
pub(crate) trait LatticeRead: Sync {
    /// Number of light fields.
    fn fields(&self) -> usize;

    /// σ^ex of every field at canonical lattice point `c` of `frame`, into `out`; 0 where the
    /// reader holds no value.
    fn sigma_at(&self, frame: &LightFrame, c: [usize; 3], out: &mut [f64]);

    /// σ^ex of every field at the canonical lattice row `(·, v, t)` of `frame`, field-major
    /// into `out` (`out[f·n_u + u]`): what [`Self::sigma_at`] gives at each point.
    fn sigma_row(&self, frame: &LightFrame, v: usize, t: usize, out: &mut [f64]) {
        let n_u = frame.dims_c[0];
        let mut s = vec![0.0; self.fields()];
        for u in 0..n_u {
            self.sigma_at(frame, [u, v, t], &mut s);
            for (k, &x) in s.iter().enumerate() {
                if let Some(o) = out.get_mut(k * n_u + u) {
                    *o = x;
                }
            }
        }
    }
}

/// The lattice of the voxels themselves (`R = 1`): σ read from the source at each visit.
pub(crate) struct OnVoxels<'a, S>(pub(crate) &'a S);

impl<S: SigmaSource> LatticeRead for OnVoxels<'_, S> {
    fn fields(&self) -> usize {
        self.0.fields()
    }

    #[inline(always)]
    fn sigma_at(&self, frame: &LightFrame, c: [usize; 3], out: &mut [f64]) {
        self.0.sigma(frame.linear(c), || frame.real(c), out);
    }

    /// The row as one run of voxels along x when the frame's `u` axis is x.
    fn sigma_row(&self, frame: &LightFrame, v: usize, t: usize, out: &mut [f64]) {
        let n_u = frame.dims_c[0];
        if frame.axes[0] != 0 {
            for u in 0..n_u {
                let c = [u, v, t];
                let mut s = [0.0; 1];
                if self.0.fields() == 1 {
                    self.0.sigma(frame.linear(c), || frame.real(c), &mut s);
                    if let Some(o) = out.get_mut(u) {
                        *o = s[0];
                    }
                } else {
                    let mut s = vec![0.0; self.0.fields()];
                    self.0.sigma(frame.linear(c), || frame.real(c), &mut s);
                    for (k, &x) in s.iter().enumerate() {
                        if let Some(o) = out.get_mut(k * n_u + u) {
                            *o = x;
                        }
                    }
                }
            }
            return;
        }
        let [_, y, z] = frame.real([0, v, t]);
        let start = frame.linear([0, v, t]).min(frame.linear([n_u - 1, v, t]));
        self.0.sigma_run(start, n_u, [0, y, z], out);
        if frame.flip[0] {
            for k in 0..self.0.fields() {
                if let Some(row) = out.get_mut(k * n_u..(k + 1) * n_u) {
                    row.reverse();
                }
            }
        }
    }
}

/// σ^ex of every field on a reduced lattice (`R > 1`) over a box of it: the mean over each
/// lattice point's voxel block `[R·I, R·I + R)` (the part inside the volume), all fields of a
/// point together, computed only inside `window` (R³ fewer values than the voxels).
pub(crate) struct LatticeSigma {
    fields: usize,
    values: Arc<Vec<f32>>,
    /// Signed strides and offset from canonical `(U, V, t)` of the frame it was made for to
    /// the window's point index.
    offset: i64,
    strides: [i64; 3],
}

impl LatticeSigma {
    /// The block means of `sigma` (reduction `reduce`) over `window` (real lattice
    /// coordinates, clamped to the lattice), to be read in the canonical coordinates of
    /// `frame`.
    pub(crate) fn new<S: SigmaSource>(
        sigma: &S,
        frame: &LightFrame,
        reduce: u32,
        window: IndexBox,
    ) -> Self {
        let values = Arc::new(block_means(sigma, reduce, window));
        Self::from_means(values, sigma.fields(), sigma.dims(), frame, reduce, window)
    }

    /// The block means `values` that [`block_means`] made of a σ source of `fields` fields on
    /// `vdims` voxels for `reduce` and `window`, to be read in the canonical coordinates of
    /// `frame` (the means do not depend on it: a light of another direction reads the same).
    pub(crate) fn from_means(
        values: Arc<Vec<f32>>,
        fields: usize,
        vdims: [usize; 3],
        frame: &LightFrame,
        reduce: u32,
        window: IndexBox,
    ) -> Self {
        let window = window.clamped(LightLattice::new(vdims, reduce).dims);
        let dims = [0, 1, 2].map(|a| window.hi[a].saturating_sub(window.lo[a]));
        // Canonical (U, V, t) → window index: real = m − 1 − c on a flipped axis.
        let window_stride = [1i64, dims[0] as i64, (dims[0] * dims[1]) as i64];
        let mut offset = 0i64;
        let mut strides = [0i64; 3];
        for (role, stride) in strides.iter_mut().enumerate() {
            let a = frame.axes[role];
            let lo = window.lo[a] as i64;
            if frame.flip[role] {
                offset += window_stride[a] * (frame.dims[a] as i64 - 1 - lo);
                *stride = -window_stride[a];
            } else {
                offset -= window_stride[a] * lo;
                *stride = window_stride[a];
            }
        }
        Self {
            fields,
            values,
            offset,
            strides,
        }
    }
}

/// The block means of `sigma` (reduction `reduce`, `R > 1`) over `window` (real lattice
/// coordinates, clamped to the lattice), in the window's real order, all fields of a point
/// together. Lattice z-layers in parallel; each point's block summed in z, y, x order, so
/// every window holding a point gives it the same bits.
pub(crate) fn block_means<S: SigmaSource>(sigma: &S, reduce: u32, window: IndexBox) -> Vec<f32> {
    use rayon::prelude::*;
    let f_n = sigma.fields();
    let vdims = sigma.dims();
    let r = reduce.max(1) as usize;
    let lattice = LightLattice::new(vdims, reduce).dims;
    let window = window.clamped(lattice);
    let dims = [0, 1, 2].map(|a| window.hi[a].saturating_sub(window.lo[a]));
    let layer = dims[0] * dims[1] * f_n;
    let mut values = vec![0f32; layer * dims[2]];
    if layer > 0 {
        values
            .par_chunks_mut(layer)
            .enumerate()
            .for_each(|(kz, out)| {
                let mut sums = vec![0f64; dims[0] * f_n];
                let x0 = window.lo[0] * r;
                let x1 = (window.hi[0] * r).min(vdims[0]);
                let len = x1.saturating_sub(x0);
                // One voxel row's σ, field-major (`sigma_run`: bit for bit `sigma`).
                let mut run = vec![0f64; len * f_n];
                let z_lattice = window.lo[2] + kz;
                let zs = z_lattice * r..((z_lattice + 1) * r).min(vdims[2]);
                for jy in 0..dims[1] {
                    let y_lattice = window.lo[1] + jy;
                    let ys = y_lattice * r..((y_lattice + 1) * r).min(vdims[1]);
                    sums.iter_mut().for_each(|x| *x = 0.0);
                    // Every voxel of the row of blocks, z then y then x: each block's
                    // voxels are added in that order.
                    for z in zs.clone() {
                        for y in ys.clone() {
                            let row = (z * vdims[1] + y) * vdims[0];
                            sigma.sigma_run(row + x0, len, [x0, y, z], &mut run);
                            for (f, field) in run.chunks_exact(len.max(1)).enumerate() {
                                // Each block's voxels of the row in x order, the sum held
                                // in a register (the same additions in the same order).
                                for (ix, block) in field.chunks(r).enumerate() {
                                    let sum = &mut sums[ix * f_n + f];
                                    *sum = block.iter().fold(*sum, |acc, &v| acc + v);
                                }
                            }
                        }
                    }
                    let zn = zs.len();
                    let yn = ys.len();
                    for ix in 0..dims[0] {
                        let x_lattice = window.lo[0] + ix;
                        let xn = ((x_lattice + 1) * r).min(vdims[0]) - x_lattice * r;
                        let count = (zn * yn * xn) as f64;
                        let at = (jy * dims[0] + ix) * f_n;
                        for f in 0..f_n {
                            out[at + f] = (sums[ix * f_n + f] / count) as f32;
                        }
                    }
                }
            });
    }
    values
}

impl LatticeRead for LatticeSigma {
    fn fields(&self) -> usize {
        self.fields
    }

    #[inline(always)]
    fn sigma_at(&self, _frame: &LightFrame, c: [usize; 3], out: &mut [f64]) {
        let idx = self.offset
            + c[0] as i64 * self.strides[0]
            + c[1] as i64 * self.strides[1]
            + c[2] as i64 * self.strides[2];
        let at = usize::try_from(idx).ok().map(|i| i * self.fields);
        let values = at.and_then(|i| self.values.get(i..i + self.fields));
        match values {
            Some(v) => {
                for (o, &x) in out.iter_mut().zip(v) {
                    *o = f64::from(x);
                }
            }
            None => out.iter_mut().for_each(|o| *o = 0.0),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn frame_picks_principal_axis_by_layers_crossed() {
        // Cubic voxels: the largest component.
        let f = LightFrame::new([8, 8, 8], [1.0; 3], DVec3::new(0.3, -0.9, 0.2), 1).unwrap();
        assert_eq!(f.principal_axis(), 1);
        assert_eq!(f.flip, [false, false, true]);
        // Anisotropic: thick z slices make z cross fewer layers per µm.
        let f = LightFrame::new([8, 8, 8], [1.0, 1.0, 5.0], DVec3::new(0.5, 0.0, 1.0), 1).unwrap();
        assert_eq!(f.principal_axis(), 0);
        assert!(f.slope.iter().all(|s| (0.0..=1.0).contains(s)));
        assert!(LightFrame::new([8, 8, 8], [1.0; 3], DVec3::ZERO, 1).is_err());
        assert!(LightFrame::new([8, 8, 8], [1.0; 3], DVec3::new(f64::NAN, 0.0, 1.0), 1).is_err());
    }

    #[test]
    fn canonical_and_linear_agree() {
        let f = LightFrame::new([5, 3, 4], [1.0; 3], DVec3::new(-0.2, 0.3, -1.0), 1).unwrap();
        for idx in 0..f.len() {
            let p = f.unlinear(idx);
            let c = f.canonical(p);
            assert_eq!(f.real(c), p);
            assert_eq!(f.linear(c), idx);
        }
        let b = IndexBox::new([1, 0, 2], [3, 2, 4]);
        assert_eq!(f.real_box(&f.canonical_box(&b)), b);
    }

    #[test]
    fn block_means_cover_partial_blocks() {
        let sigma: Vec<f32> = (0..27).map(|i| i as f32).collect();
        let g = SigmaGrid::new([3, 3, 3], [1.0; 3], &sigma).unwrap();
        let frame = LightFrame::new([3, 3, 3], [1.0; 3], DVec3::new(0.2, -0.3, 1.0), 2).unwrap();
        let at = |ls: &LatticeSigma, p: [usize; 3]| {
            let mut out = [0.0];
            ls.sigma_at(&frame, frame.canonical(p), &mut out);
            out[0]
        };
        let full = LatticeSigma::new(&g, &frame, 2, IndexBox::new([0; 3], [2; 3]));
        // Block of lattice point (1,1,1) is the single voxel (2,2,2).
        assert_eq!(at(&full, [1, 1, 1]), 26.0);
        // Block (0,0,0): voxels x,y,z ∈ {0,1}: mean of 0,1,3,4,9,10,12,13.
        assert_eq!(at(&full, [0, 0, 0]), 6.5);
        // A window gives its points the same values and reads 0 outside.
        let part = LatticeSigma::new(&g, &frame, 2, IndexBox::new([1, 0, 1], [2, 2, 2]));
        for p in [[1, 0, 1], [1, 1, 1]] {
            assert_eq!(at(&part, p), at(&full, p));
        }
        assert_eq!(at(&part, [0, 0, 0]), 0.0);
        assert!(SigmaGrid::new([3, 3, 3], [1.0; 3], &sigma[..5]).is_err());
    }
}
