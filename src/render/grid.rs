//! The prepared density grid: every visible material's density, windowed once, sampled with
//! the one convention of `volume::grid`.
//!
//! * Grey channels: `(v − lo)/(hi − lo)` stored **unclamped** as `f32` (NaN → 0, i.e. `lo`),
//!   interleaved per voxel so all grey materials at a voxel sit together. Interpolating these
//!   and then clamping to `[0, 1]` equals SPEC §2's "interpolate raw, then window" exactly,
//!   since the window is affine.
//! * The label channel: one compact material index per voxel (nearest neighbour).
//! * The probe: a sparse block of geometry densities (SPEC §3.6), 0 outside it.
//!
//! Invisible materials are not stored at all: they cost nothing.

use crate::scene::material::{MaterialList, MaterialSource, label_of};
use crate::scene::{Probe, Scene};
use crate::volume::{Volume, grid};
use std::sync::Arc;

/// A box of voxel indices `lo ≤ (i, j, k) < hi`.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct VoxelBox {
    /// First voxel index per axis.
    pub lo: [usize; 3],
    /// One past the last voxel index per axis.
    pub hi: [usize; 3],
}

impl VoxelBox {
    /// True when the box holds no voxel.
    pub fn is_empty(&self) -> bool {
        (0..3).any(|a| self.hi[a] <= self.lo[a])
    }
}

/// The probe's geometry channel as a sparse block (SPEC §3.6): `density` holds the voxels of
/// `bounds`, x fastest; every voxel outside it has density 0.
#[derive(Clone, Debug, PartialEq)]
pub struct ProbeBlock {
    /// The voxels the block covers.
    pub bounds: VoxelBox,
    /// One density in `[0, 1]` per voxel of `bounds`, x fastest, then y, then z.
    pub density: Vec<f32>,
}

impl ProbeBlock {
    /// SPEC §3.6 scan conversion (done by [`crate::probe::scan_convert`]), as the renderer's
    /// sparse block.
    pub fn scan_convert(probe: &Probe, dims: [usize; 3], spacing_um: [f64; 3]) -> Self {
        let block = crate::probe::scan_convert(probe, dims, spacing_um);
        Self {
            bounds: VoxelBox {
                lo: block.lo,
                hi: block.hi,
            },
            density: block.density,
        }
    }

    /// The density of voxel `(i, j, k)`: the block's value, or 0 outside it.
    #[inline]
    pub fn get(&self, i: usize, j: usize, k: usize) -> f32 {
        let VoxelBox { lo, hi } = self.bounds;
        if i < lo[0] || j < lo[1] || k < lo[2] || i >= hi[0] || j >= hi[1] || k >= hi[2] {
            return 0.0;
        }
        let nx = hi[0] - lo[0];
        let ny = hi[1] - lo[1];
        let idx = ((k - lo[2]) * ny + (j - lo[1])) * nx + (i - lo[0]);
        debug_assert!(idx < self.density.len());
        self.density.get(idx).copied().unwrap_or(0.0)
    }
}

/// The densities of all stored (visible) materials at one point.
#[derive(Clone, Debug, Default)]
pub struct DensitySample {
    /// `ρ` of each stored grey slot, clamped to `[0, 1]`.
    pub grey: Vec<f64>,
    /// The label material at the point (density 1), if any.
    pub label: Option<usize>,
    /// The probe's density.
    pub probe: f64,
}

impl DensitySample {
    /// A sample buffer for `grid`.
    pub fn for_grid(grid: &DensityGrid) -> Self {
        Self {
            grey: vec![0.0; grid.grey_materials.len()],
            label: None,
            probe: 0.0,
        }
    }

    /// Calls `f(k, ρ_k)` for every material `k` with non-zero density.
    #[inline]
    pub fn for_each(&self, grid: &DensityGrid, mut f: impl FnMut(usize, f64)) {
        for (s, &rho) in self.grey.iter().enumerate() {
            if rho > 0.0 {
                f(grid.grey_materials[s], rho);
            }
        }
        if let Some(k) = self.label {
            f(k, 1.0);
        }
        if self.probe > 0.0
            && let Some(k) = grid.probe_material
        {
            f(k, self.probe);
        }
    }
}

/// The windowed densities of every visible material on the volume grid.
#[derive(Clone, Debug)]
pub struct DensityGrid {
    /// `[nx, ny, nz]`.
    pub dims: [usize; 3],
    /// `(sx, sy, sz)` µm.
    pub spacing_um: [f64; 3],
    /// The material index of each stored grey slot (visible grey materials only).
    pub grey_materials: Vec<usize>,
    /// The file channel and window `[lo, hi]` of each grey slot.
    grey_sources: Vec<(usize, [f64; 2])>,
    /// Unclamped windowed values, `grey_materials.len()` per voxel, x fastest. Shared
    /// between the grids of successive edits (a probe move or a colour change clones the
    /// grid but not these values); a rewindow copies them first if they are shared.
    grey: Arc<Vec<f32>>,
    /// Per voxel: 0 = no (visible) label, else the label material index + 1. Shared, as `grey`.
    labels: Option<Arc<Vec<u16>>>,
    /// The probe material's index when it is visible and there is a probe.
    pub probe_material: Option<usize>,
    /// The probe's geometry block.
    pub probe: Option<ProbeBlock>,
}

/// Label material indices are stored as `u16`; more label materials than this are refused.
pub const MAX_LABEL_MATERIALS: usize = u16::MAX as usize - 1;

impl DensityGrid {
    /// Build the grid of the visible materials of `materials` from `volume` with the windows
    /// of `scene`, and the probe block `probe` (scan-converted by the caller).
    pub fn build(
        volume: &Volume,
        scene: &Scene,
        materials: &MaterialList,
        probe: Option<ProbeBlock>,
    ) -> Result<Self, crate::error::RenderError> {
        let dims = volume.dims;
        let spacing_um = volume.spacing_um();
        let mut grey_materials = Vec::new();
        let mut grey_sources = Vec::new();
        let mut label_index = std::collections::BTreeMap::new();
        let mut probe_material = None;
        let mut grey_ordinal = 0;
        for (k, m) in materials.materials.iter().enumerate() {
            match m.source {
                MaterialSource::Grey { channel } => {
                    if m.visible {
                        let window = scene
                            .channels
                            .get(grey_ordinal)
                            .map_or_else(|| data_range(volume, channel), |c| c.window);
                        grey_materials.push(k);
                        grey_sources.push((channel, window));
                    }
                    grey_ordinal += 1;
                }
                MaterialSource::Label { value } => {
                    if m.visible {
                        label_index.insert(value, k);
                    }
                }
                MaterialSource::Probe => {
                    if m.visible {
                        probe_material = Some(k);
                    }
                }
            }
        }
        if materials.materials.len() > MAX_LABEL_MATERIALS {
            return Err(crate::error::RenderError::InvalidOptions(format!(
                "too many materials ({}); at most {MAX_LABEL_MATERIALS} are supported",
                materials.materials.len()
            )));
        }
        let mut grid = Self {
            dims,
            spacing_um,
            grey_materials,
            grey_sources,
            grey: Arc::new(Vec::new()),
            labels: None,
            probe_material,
            probe: probe_material.and(probe),
        };
        let voxels = volume.voxel_count();
        grid.grey = Arc::new(vec![0.0; voxels * grid.grey_materials.len()]);
        for slot in 0..grid.grey_materials.len() {
            grid.write_slot(volume, slot);
        }
        // Labels: nearest neighbour, so one material index per voxel suffices.
        if let Some(c) = materials.label_channel
            && !label_index.is_empty()
            && let Some(ch) = volume.channels.get(c)
        {
            let mut labels = vec![0u16; voxels];
            ch.data.for_each_f64(|i, v| {
                if let Some(&k) = label_index.get(&label_of(v)) {
                    labels[i] = (k + 1) as u16;
                }
            });
            grid.labels = Some(Arc::new(labels));
        }
        Ok(grid)
    }

    /// (Re)write grey slot `slot` from its channel and window, in parallel chunks of voxels.
    /// When the values are shared with another grid (an earlier edit's), they are written
    /// into a new buffer instead, the other slots copied chunk by chunk on the way.
    fn write_slot(&mut self, volume: &Volume, slot: usize) {
        use rayon::prelude::*;
        /// Voxels per parallel chunk.
        const CHUNK_VOXELS: usize = 1 << 15;
        let ns = self.grey_materials.len();
        let (channel, [lo, hi]) = self.grey_sources[slot];
        let Some(ch) = volume.channels.get(channel) else {
            return;
        };
        let width = hi - lo;
        let scale = if width != 0.0 { 1.0 / width } else { 0.0 };
        let write = |first: usize, out: &mut [f32]| {
            ch.data
                .for_each_f64_in(first..first + out.len() / ns, |i, v| {
                    // SPEC §2: a NaN raw value counts as lo. ±∞ (and anything windowed
                    // beyond ±BEYOND_WINDOW) is stored as ±BEYOND_WINDOW: beyond both window
                    // ends as the value is, and interpolation never meets ∞·0 or ∞ − ∞.
                    let w = if v.is_nan() {
                        0.0
                    } else {
                        ((v - lo) * scale).clamp(-BEYOND_WINDOW, BEYOND_WINDOW)
                    };
                    out[(i - first) * ns + slot] = w as f32;
                });
        };
        let chunk = CHUNK_VOXELS * ns;
        if let Some(grey) = Arc::get_mut(&mut self.grey) {
            grey.par_chunks_mut(chunk)
                .enumerate()
                .for_each(|(c, out)| write(c * CHUNK_VOXELS, out));
        } else {
            let mut grey = vec![0.0; self.grey.len()];
            grey.par_chunks_mut(chunk)
                .zip(self.grey.par_chunks(chunk))
                .enumerate()
                .for_each(|(c, (out, old))| {
                    out.copy_from_slice(old);
                    write(c * CHUNK_VOXELS, out);
                });
            self.grey = Arc::new(grey);
        }
    }

    /// Change the window of file channel `channel` to `window`, rewriting only its values.
    /// Returns false when the channel is not stored (invisible or not grey).
    pub fn rewindow(&mut self, volume: &Volume, channel: usize, window: [f64; 2]) -> bool {
        let Some(slot) = self.grey_sources.iter().position(|s| s.0 == channel) else {
            return false;
        };
        self.grey_sources[slot].1 = window;
        self.write_slot(volume, slot);
        true
    }

    /// The file channel and window of each stored grey slot.
    pub fn grey_sources(&self) -> &[(usize, [f64; 2])] {
        &self.grey_sources
    }

    /// The unclamped windowed grey values, `grey_materials.len()` per voxel, x fastest (for
    /// samplers that read voxels directly, e.g. on voxel-centre planes).
    #[inline]
    pub fn grey_values(&self) -> &[f32] {
        &self.grey
    }

    /// Per voxel, x fastest: 0 = no visible label, else the label material index + 1; `None`
    /// when no label material is stored.
    #[inline]
    pub fn label_values(&self) -> Option<&[u16]> {
        self.labels.as_deref().map(Vec::as_slice)
    }

    /// Sample every stored material at index coordinates `q` (SPEC §1–§2): grey channels and
    /// the probe trilinearly with clamp-to-edge, labels nearest-neighbour; outside the box
    /// every density is 0.
    #[inline]
    pub fn sample_trilinear(&self, q: [f64; 3], out: &mut DensitySample) {
        if !grid::inside_box(q, self.dims) {
            out.grey.iter_mut().for_each(|g| *g = 0.0);
            out.label = None;
            out.probe = 0.0;
            return;
        }
        let [nx, ny, nz] = self.dims;
        let (x0, x1, fx) = grid::lerp_axis(q[0], nx);
        let (y0, y1, fy) = grid::lerp_axis(q[1], ny);
        let (z0, z1, fz) = grid::lerp_axis(q[2], nz);
        let ns = self.grey_materials.len();
        if ns > 0 {
            let idx = |i: usize, j: usize, k: usize| ((k * ny + j) * nx + i) * ns;
            let corners = [
                (idx(x0, y0, z0), (1.0 - fx) * (1.0 - fy) * (1.0 - fz)),
                (idx(x1, y0, z0), fx * (1.0 - fy) * (1.0 - fz)),
                (idx(x0, y1, z0), (1.0 - fx) * fy * (1.0 - fz)),
                (idx(x1, y1, z0), fx * fy * (1.0 - fz)),
                (idx(x0, y0, z1), (1.0 - fx) * (1.0 - fy) * fz),
                (idx(x1, y0, z1), fx * (1.0 - fy) * fz),
                (idx(x0, y1, z1), (1.0 - fx) * fy * fz),
                (idx(x1, y1, z1), fx * fy * fz),
            ];
            for (s, g) in out.grey.iter_mut().enumerate() {
                let mut v = 0.0;
                for &(base, w) in &corners {
                    v += w * f64::from(self.grey[base + s]);
                }
                *g = v.clamp(0.0, 1.0);
            }
        }
        out.label = self.label_at(q);
        out.probe = match &self.probe {
            Some(block) => {
                let v = grid::trilinear(q, self.dims, |i, j, k| f64::from(block.get(i, j, k)));
                v.clamp(0.0, 1.0)
            }
            None => 0.0,
        };
    }

    /// The label material at index coordinates `q` (nearest voxel), if any.
    #[inline]
    pub fn label_at(&self, q: [f64; 3]) -> Option<usize> {
        let labels = self.labels.as_ref()?;
        let i = grid::nearest_axis(q[0], self.dims[0]);
        let j = grid::nearest_axis(q[1], self.dims[1]);
        let k = grid::nearest_axis(q[2], self.dims[2]);
        let m = labels[(k * self.dims[1] + j) * self.dims[0] + i];
        (m != 0).then(|| usize::from(m) - 1)
    }

    /// The densities at the centre of voxel `(i, j, k)`: what [`Self::sample_trilinear`] gives
    /// at integer index coordinates, read directly (the illumination's σ grids need every
    /// voxel centre).
    #[inline]
    pub fn sample_voxel(&self, i: usize, j: usize, k: usize, out: &mut DensitySample) {
        let [nx, ny, _] = self.dims;
        let v = (k * ny + j) * nx + i;
        let ns = self.grey_materials.len();
        for (s, g) in out.grey.iter_mut().enumerate() {
            *g = f64::from(self.grey[v * ns + s]).clamp(0.0, 1.0);
        }
        out.label = self
            .labels
            .as_ref()
            .and_then(|l| l.get(v).copied())
            .and_then(|m| (m != 0).then(|| usize::from(m) - 1));
        out.probe = self
            .probe
            .as_ref()
            .map_or(0.0, |b| f64::from(b.get(i, j, k)).clamp(0.0, 1.0));
    }
}

/// The largest windowed value stored (in window widths from `lo`): a raw value this far
/// beyond a window end is far beyond it for every interpolation weight, and finite in f32.
const BEYOND_WINDOW: f64 = 1e30;

/// The raw value range of a channel (the window of a grey channel the scene does not list).
fn data_range(volume: &Volume, channel: usize) -> [f64; 2] {
    let mut lo = f64::INFINITY;
    let mut hi = f64::NEG_INFINITY;
    if let Some(ch) = volume.channels.get(channel) {
        ch.data.for_each_f64(|_, v| {
            if !v.is_nan() {
                lo = lo.min(v);
                hi = hi.max(v);
            }
        });
    }
    if lo.is_finite() && hi > lo {
        [lo, hi]
    } else {
        [0.0, 1.0]
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use glam::DVec3;

    #[test]
    fn sample_voxel_equals_trilinear_at_the_centre() {
        let volume = crate::sample::bundled();
        let scene = crate::scene::json::default_scene(&volume);
        let materials = crate::scene::material::build(&scene, &volume, &[]).unwrap();
        let grid = DensityGrid::build(&volume, &scene, &materials, None).unwrap();
        let mut a = DensitySample::for_grid(&grid);
        let mut b = DensitySample::for_grid(&grid);
        for (i, j, k) in [(0, 0, 0), (17, 40, 5), (166, 152, 32), (80, 70, 16)] {
            grid.sample_voxel(i, j, k, &mut a);
            grid.sample_trilinear([i as f64, j as f64, k as f64], &mut b);
            assert_eq!(a.grey, b.grey);
            assert_eq!(a.label, b.label);
            assert_eq!(a.probe, b.probe);
        }
    }

    #[test]
    fn probe_point_block_peaks_at_its_centre() {
        let probe = Probe {
            a_um: DVec3::new(2.5, 2.5, 2.5),
            b_um: None,
            radius_um: 1.0,
            material: crate::scene::json::default_probe_material(),
        };
        let block = ProbeBlock::scan_convert(&probe, [6, 6, 6], [1.0; 3]);
        assert_eq!(block.get(2, 2, 2), 1.0);
        // δ = 1 from the centre: (1 + 1 − 1)/1 = 1; δ = √2·1: 2 − 1.414 = 0.586.
        assert_eq!(block.get(3, 2, 2), 1.0);
        assert!((block.get(3, 3, 2) - (2.0 - 2f32.sqrt())).abs() < 1e-6);
        assert_eq!(block.get(5, 5, 5), 0.0);
        assert_eq!(
            block.bounds,
            VoxelBox {
                lo: [0; 3],
                hi: [5; 3]
            }
        );
    }
}
