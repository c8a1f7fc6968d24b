//! The shared geometry of the illumination methods on the [`LightLattice`]: the σ^ex grid
//! they read (and its patches), σ averaged over the lattice's voxel blocks, and the *light
//! frame* (principal axis, flips, slopes) in which template rays and layer interpolation both
//! march.
//!
//! Index coordinates follow SPEC §1 (`crate::volume::grid`): voxel centres sit on integers,
//! the box spans `[−½, n − ½]` per axis. A lattice of reduction `R` has its point `I` (per
//! axis) at index coordinate `q = R·I + (R−1)/2`, the centre of the voxel block
//! `[R·I, R·I + R)`; `R = 1` puts the points on the voxel centres.

use super::LightLattice;
use crate::error::IllumError;
use crate::model::IndexBox;
use glam::DVec3;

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

/// σ^ex over a box of voxels, x fastest then y then z: the values that replace a
/// [`SigmaGrid`]'s inside `bounds` (selective re-illumination reads the σ it kept from the
/// first build, patched where the densities have changed since, instead of a whole new grid).
#[derive(Clone, Debug)]
pub struct SigmaPatch {
    /// The voxel box, inside the grid.
    pub bounds: IndexBox,
    /// `bounds.count()` values.
    pub values: Vec<f32>,
}

impl SigmaPatch {
    /// Write the patch into `values`, a whole grid of `dims` voxels, x fastest.
    pub fn write_into(&self, dims: [usize; 3], values: &mut [f32]) {
        let b = self.bounds.clamped(dims);
        if self.values.len() != self.bounds.count() || b.is_empty() {
            return;
        }
        for z in b.lo[2]..b.hi[2] {
            for y in b.lo[1]..b.hi[1] {
                for x in b.lo[0]..b.hi[0] {
                    if let (Some(v), Some(out)) = (
                        self.at([x, y, z]),
                        values.get_mut(x + dims[0] * (y + dims[1] * z)),
                    ) {
                        *out = v;
                    }
                }
            }
        }
    }

    /// A copy of the whole grid `values` (of `dims` voxels) with `patches` written over it.
    pub fn patched_copy(values: &[f32], dims: [usize; 3], patches: &[Self]) -> Vec<f32> {
        let mut out = values.to_vec();
        for patch in patches {
            patch.write_into(dims, &mut out);
        }
        out
    }

    /// The patched value at voxel `p`, when `p` is inside the patch.
    #[inline]
    fn at(&self, p: [usize; 3]) -> Option<f32> {
        if !self.bounds.contains(p) {
            return None;
        }
        let d = [0, 1, 2].map(|a| self.bounds.hi[a] - self.bounds.lo[a]);
        let [x, y, z] = [0, 1, 2].map(|a| p[a] - self.bounds.lo[a]);
        self.values.get(x + d[0] * (y + d[1] * z)).copied()
    }
}

/// σ at voxel `p` of `sigma` with `patches` applied (the last patch holding `p` wins).
#[inline]
fn patched_at(sigma: &SigmaGrid<'_>, patches: &[&SigmaPatch], p: [usize; 3]) -> f32 {
    patches
        .iter()
        .rev()
        .find_map(|patch| patch.at(p))
        .unwrap_or_else(|| sigma.at(p[0], p[1], p[2]))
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

/// σ^ex on the light lattice, over a box of it: for `R = 1` the voxels' own values
/// (borrowed), for `R > 1` the mean over each lattice point's voxel block `[R·I, R·I + R)`
/// (the part inside the volume), computed only inside `window`.
pub(crate) struct LatticeSigma<'a> {
    lo: [usize; 3],
    dims: [usize; 3],
    values: std::borrow::Cow<'a, [f32]>,
}

impl<'a> LatticeSigma<'a> {
    /// The lattice σ over `window` (real lattice coordinates) of `sigma`, reduction `reduce`.
    pub(crate) fn new(sigma: &SigmaGrid<'a>, reduce: u32, window: IndexBox) -> Self {
        Self::patched(sigma, &[], reduce, window)
    }

    /// As [`LatticeSigma::new`] of the grid `sigma` with `patches` written over it, without
    /// making that grid: the window is copied from `sigma` row by row, then the lattice points
    /// whose voxels meet a patch are recomputed (bit for bit what the patched grid gives).
    pub(crate) fn patched(
        sigma: &SigmaGrid<'a>,
        patches: &[SigmaPatch],
        reduce: u32,
        window: IndexBox,
    ) -> Self {
        let lattice = LightLattice::new(sigma.dims, reduce).dims;
        let window = window.clamped(lattice);
        let dims = [0, 1, 2].map(|a| window.hi[a].saturating_sub(window.lo[a]));
        let patches: Vec<&SigmaPatch> = patches
            .iter()
            .filter(|p| !p.bounds.is_empty() && p.values.len() == p.bounds.count())
            .collect();
        if reduce <= 1 && patches.is_empty() && window.lo == [0; 3] && dims == sigma.dims {
            return Self {
                lo: [0; 3],
                dims,
                values: std::borrow::Cow::Borrowed(sigma.sigma_per_um),
            };
        }
        let r = reduce.max(1) as usize;
        let mut values = Vec::with_capacity(dims.iter().product());
        if r == 1 && sigma.sigma_per_um.len() == sigma.dims.iter().product::<usize>() {
            let [nx, ny, _] = sigma.dims;
            for z in window.lo[2]..window.hi[2] {
                for y in window.lo[1]..window.hi[1] {
                    let row = (z * ny + y) * nx;
                    values.extend_from_slice(
                        &sigma.sigma_per_um[row + window.lo[0]..row + window.hi[0]],
                    );
                }
            }
        } else {
            for z in window.lo[2]..window.hi[2] {
                for y in window.lo[1]..window.hi[1] {
                    for x in window.lo[0]..window.hi[0] {
                        values.push(block_mean(
                            |q| sigma.at(q[0], q[1], q[2]),
                            sigma.dims,
                            [x, y, z],
                            r,
                        ));
                    }
                }
            }
        }
        // The lattice points whose voxel blocks meet a patch: recomputed from the patched σ.
        for patch in &patches {
            let lat = IndexBox::new(
                patch.bounds.lo.map(|l| l / r),
                patch.bounds.hi.map(|h| h.div_ceil(r)),
            );
            let lo = [0, 1, 2].map(|a| lat.lo[a].max(window.lo[a]));
            let hi = [0, 1, 2].map(|a| lat.hi[a].min(window.hi[a]));
            for z in lo[2]..hi[2] {
                for y in lo[1]..hi[1] {
                    for x in lo[0]..hi[0] {
                        let v = block_mean(
                            |q| patched_at(sigma, &patches, q),
                            sigma.dims,
                            [x, y, z],
                            r,
                        );
                        let i = (x - window.lo[0])
                            + dims[0] * ((y - window.lo[1]) + dims[1] * (z - window.lo[2]));
                        values[i] = v;
                    }
                }
            }
        }
        Self {
            lo: window.lo,
            dims,
            values: std::borrow::Cow::Owned(values),
        }
    }

    /// The signed strides and offset that take canonical coordinates `(U, V, t)` of `frame`
    /// straight to this window's linear index (valid for points inside the window).
    pub(crate) fn canonical_strides(&self, frame: &LightFrame) -> (i64, [i64; 3]) {
        let window_stride = [
            1i64,
            self.dims[0] as i64,
            (self.dims[0] * self.dims[1]) as i64,
        ];
        let mut offset = 0i64;
        let mut strides = [0i64; 3];
        for (role, stride) in strides.iter_mut().enumerate() {
            let a = frame.axes[role];
            let lo = self.lo[a] as i64;
            if frame.flip[role] {
                // real = m − 1 − c  →  stride·(m − 1 − lo) − stride·c
                offset += window_stride[a] * (frame.dims[a] as i64 - 1 - lo);
                *stride = -window_stride[a];
            } else {
                offset -= window_stride[a] * lo;
                *stride = window_stride[a];
            }
        }
        (offset, strides)
    }

    /// σ at a window linear index from [`LatticeSigma::canonical_strides`]; 0 off the window.
    #[inline]
    pub(crate) fn at_linear(&self, idx: i64) -> f32 {
        usize::try_from(idx)
            .ok()
            .and_then(|i| self.values.get(i))
            .copied()
            .unwrap_or(0.0)
    }

    /// σ at real lattice point `p`; 0 outside the window.
    #[inline]
    pub(crate) fn at(&self, p: [usize; 3]) -> f32 {
        let x = p[0].wrapping_sub(self.lo[0]);
        let y = p[1].wrapping_sub(self.lo[1]);
        let z = p[2].wrapping_sub(self.lo[2]);
        if x >= self.dims[0] || y >= self.dims[1] || z >= self.dims[2] {
            return 0.0;
        }
        self.values
            .get(x + self.dims[0] * (y + self.dims[1] * z))
            .copied()
            .unwrap_or(0.0)
    }
}

/// The mean σ (`at(voxel)`) over the voxel block `[R·I, R·I + R)` of lattice point `p`, the
/// part of it inside a grid of `dims` voxels, summed in z, y, x order (so every caller gets the
/// same bits).
fn block_mean(at: impl Fn([usize; 3]) -> f32, dims: [usize; 3], p: [usize; 3], r: usize) -> f32 {
    if r == 1 {
        return at(p);
    }
    let lo = p.map(|i| i * r);
    let hi = [0, 1, 2].map(|a| (lo[a] + r).min(dims[a]));
    let mut sum = 0.0f64;
    let mut count = 0usize;
    for z in lo[2]..hi[2] {
        for y in lo[1]..hi[1] {
            for x in lo[0]..hi[0] {
                sum += f64::from(at([x, y, z]));
                count += 1;
            }
        }
    }
    if count == 0 {
        0.0
    } else {
        (sum / count as f64) as f32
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
        let full = IndexBox::new([0; 3], [2; 3]);
        let ls = LatticeSigma::new(&g, 2, full);
        // Block of lattice point (1,1,1) is the single voxel (2,2,2).
        assert_eq!(ls.at([1, 1, 1]), 26.0);
        // Block (0,0,0): voxels x,y,z ∈ {0,1}: mean of 0,1,3,4,9,10,12,13.
        assert_eq!(ls.at([0, 0, 0]), 6.5);
        assert!(SigmaGrid::new([3, 3, 3], [1.0; 3], &sigma[..5]).is_err());
    }
}
