//! The renderer as the refiner's [`Tracer`]: the refiner asks for any set of pixels and gets
//! exactly what [`Renderer::render_pixels`] gives for them, so a converged progressive image
//! is bit-identical to [`Renderer::render_image`].

use super::Renderer;
use crate::refine::Tracer;

impl Tracer for Renderer {
    fn size(&self) -> (u32, u32) {
        Renderer::size(self)
    }

    fn trace(&self, pixels: &[[u32; 2]], out: &mut [[f32; 3]]) {
        self.render_pixels_into(pixels, out);
    }
}

use super::{DensityGrid, Model, VoxelBox};
use crate::illumination::LightFields;
use glam::DVec3;
use rayon::prelude::*;

impl Renderer {
    /// The pixels (row-major, `width · height`) whose value can differ between `old` seen
    /// through this view and this renderer's model, when the densities changed only inside
    /// `changed_blocks` (the probe's old and new blocks from [`super::Rebuilt`] after a probe
    /// move). Exact whatever method computed the light:
    /// * the rays that meet a changed voxel, directly or in the mirror: within the blocks,
    ///   the voxels whose probe density differs are boxed row by row and projected with
    ///   [`Self::pixels_meeting`] (trilinear support included);
    /// * the rays that meet a changed light value: the old and new light fields are compared
    ///   point by point, each run of changed points is grown by one lattice cell (trilinear
    ///   light sampling), and those regions projected the same way;
    /// * the table points whose light march (along `−ℓ`, SPEC §3.5) crosses a changed voxel:
    ///   each changed box is projected along `ℓ` onto the table plane and then to the screen.
    ///
    /// When the light fields cannot be compared (another lattice or number of fields) every
    /// pixel is returned.
    pub fn pixels_changed_since(&self, old: &Model, changed_blocks: &[VoxelBox]) -> Vec<bool> {
        let (w, h) = self.size();
        let new = &*self.model;
        let dims = new.volume.dims;
        let Some(light_regions) = changed_light_regions(&old.light, &new.light) else {
            return vec![true; w as usize * h as usize];
        };
        let changed_rows = changed_probe_rows(&old.grid, &new.grid, changed_blocks);
        let changed_blocks = changed_rows.as_slice();
        let mut mask = self.pixels_meeting(changed_blocks);
        let s = new.volume.spacing_um();
        let half = new.half_extent_um();
        for (q_lo, q_hi) in light_regions {
            // Voxel index coordinates → world µm (centres at (i + ½)·s), clipped to the box
            // (outside it every density is 0 and the light is never sampled).
            let lo = DVec3::from(std::array::from_fn::<f64, 3, _>(|a| {
                ((q_lo[a] + 0.5) * s[a]).max(0.0)
            })) - half;
            let hi = DVec3::from(std::array::from_fn::<f64, 3, _>(|a| {
                ((q_hi[a] + 0.5) * s[a]).min(dims[a] as f64 * s[a])
            })) - half;
            self.mark_box(lo, hi, &mut mask);
        }
        self.add_table_shadows(changed_blocks, &mut mask);
        mask
    }

    /// Marks the pixels whose rays meet the world box `[lo, hi]`, directly or (with a
    /// mirror) reflected about the table plane: the projected corners' bounding rectangle.
    fn mark_box(&self, lo: DVec3, hi: DVec3, mask: &mut [bool]) {
        if (0..3).any(|a| hi[a] < lo[a]) {
            return;
        }
        let (w, h) = self.size();
        let m = &*self.model;
        let mut images = vec![(lo, hi)];
        if let Some(t) = m.scene.table.as_ref().filter(|t| t.mirror > 0.0) {
            let zp = m.half_extent_um().z + t.gap_um;
            images.push((
                DVec3::new(lo.x, lo.y, 2.0 * zp - hi.z),
                DVec3::new(hi.x, hi.y, 2.0 * zp - lo.z),
            ));
        }
        for (lo, hi) in images {
            let corners = (0..8).map(|c| {
                DVec3::new(
                    if c & 1 == 0 { lo.x } else { hi.x },
                    if c & 2 == 0 { lo.y } else { hi.y },
                    if c & 4 == 0 { lo.z } else { hi.z },
                )
            });
            fill_rect(mask, w, h, self.bounds_on_screen(corners));
        }
    }

    /// The bounding rectangle `(x0, y0, x1, y1)` of the projections of `points`.
    fn bounds_on_screen(&self, points: impl Iterator<Item = DVec3>) -> (f64, f64, f64, f64) {
        let (mut x0, mut y0) = (f64::INFINITY, f64::INFINITY);
        let (mut x1, mut y1) = (f64::NEG_INFINITY, f64::NEG_INFINITY);
        for p in points {
            let (x, y) = self.view.geometry.project(p);
            x0 = x0.min(x);
            x1 = x1.max(x);
            y0 = y0.min(y);
            y1 = y1.max(y);
        }
        (x0, y0, x1, y1)
    }

    /// Marks the pixels that see a table point whose light crosses one of `blocks` (each
    /// widened by one voxel for trilinear support): the blocks' shadows along `ℓ` on the table.
    fn add_table_shadows(&self, blocks: &[VoxelBox], mask: &mut [bool]) {
        let m = &*self.model;
        let Some(table) = m.scene.table.as_ref() else {
            return;
        };
        let ell = m.light.direction;
        // The table receives light only when lit from the front, and only rays with d_z > 0
        // reach it (SPEC §3.5).
        // Without light fields (`--illum none`) the table receives L0 everywhere.
        if ell.z <= 0.0 || self.view.geometry.d.z <= 1e-12 || m.light.fields.is_empty() {
            return;
        }
        let (w, h) = self.size();
        let half = m.half_extent_um();
        let table_z = half.z + table.gap_um;
        for b in blocks.iter().filter(|b| !b.is_empty()) {
            let (lo, hi) = widened_world_box(b, m);
            let shadow = (0..8).map(|c| {
                let corner = DVec3::new(
                    if c & 1 == 0 { lo.x } else { hi.x },
                    if c & 2 == 0 { lo.y } else { hi.y },
                    if c & 4 == 0 { lo.z } else { hi.z },
                );
                // Along ℓ from the corner to the table plane (the volume lies in front of it).
                let t = ((table_z - corner.z) / ell.z).max(0.0);
                corner + ell * t
            });
            let (x0, y0, x1, y1) = self.bounds_on_screen(shadow);
            fill_rect(mask, w, h, (x0, y0, x1, y1));
        }
    }
}

/// Block `b` in world µm, widened by one voxel and clipped to the volume box (the region
/// whose trilinear samples can see a voxel of `b`).
fn widened_world_box(b: &VoxelBox, m: &Model) -> (DVec3, DVec3) {
    let s = m.volume.spacing_um();
    let dims = m.volume.dims;
    let half = m.half_extent_um();
    let lo = DVec3::from(std::array::from_fn::<f64, 3, _>(|a| {
        (b.lo[a].saturating_sub(1) as f64 * s[a]).max(0.0)
    })) - half;
    let hi = DVec3::from(std::array::from_fn::<f64, 3, _>(|a| {
        ((b.hi[a] + 1).min(dims[a]) as f64 * s[a]).max(0.0)
    })) - half;
    (lo, hi)
}

/// Marks the pixels whose centres (at `+½`) lie in the continuous rectangle
/// `(x0, y0, x1, y1)`, with one pixel to spare on every side against rounding, clipped to
/// the `w × h` image.
fn fill_rect(mask: &mut [bool], w: u32, h: u32, (x0, y0, x1, y1): (f64, f64, f64, f64)) {
    if !(x0.is_finite() && y0.is_finite() && x1.is_finite() && y1.is_finite()) {
        return;
    }
    // Pixel px is in when x0 ≤ px + ½ ≤ x1.
    let px0 = ((x0 - 0.5).floor()).max(0.0);
    let py0 = ((y0 - 0.5).floor()).max(0.0);
    let px1 = ((x1 - 0.5).ceil() + 1.0).min(f64::from(w));
    let py1 = ((y1 - 0.5).ceil() + 1.0).min(f64::from(h));
    if px1 <= px0 || py1 <= py0 {
        return;
    }
    for py in py0 as usize..py1 as usize {
        let row = py * w as usize;
        for m in &mut mask[row + px0 as usize..row + px1 as usize] {
            *m = true;
        }
    }
}

/// The regions, in voxel index coordinates `(q_lo, q_hi)`, where trilinear light samples can
/// differ between `old` and `new`: for every run of changed lattice points along x (any
/// field, bit for bit) in lattice row `(j, k)`, the open box of points within one lattice
/// cell of it — lattice point `P` sits at `q = P·R + (R − 1)/2` and weighs in every sample
/// strictly within one cell of it (the lattice clamps to its edge, and the edge points'
/// regions reach past the box faces). `None` when the two cannot be compared.
fn changed_light_regions(
    old: &LightFields,
    new: &LightFields,
) -> Option<Vec<([f64; 3], [f64; 3])>> {
    let lattice = new.lattice;
    let [nx, ny, nz] = lattice.dims;
    let n = nx * ny * nz;
    if old.lattice != lattice
        || old.fields.len() != new.fields.len()
        || old
            .fields
            .iter()
            .chain(&new.fields)
            .any(|f| f.values.len() != n)
    {
        return None;
    }
    let r = lattice.reduce as f64;
    let off = (r - 1.0) / 2.0;
    let around = |first: usize, last: usize| {
        (
            (first as f64 - 1.0) * r + off,
            (last as f64 + 1.0) * r + off,
        )
    };
    let changed = |p: usize| {
        old.fields
            .iter()
            .zip(&new.fields)
            .any(|(a, b)| a.values[p].to_bits() != b.values[p].to_bits())
    };
    // Most rows are unchanged: compare them whole (as bits) first, slices in parallel.
    let row_changed = |row: usize| {
        old.fields.iter().zip(&new.fields).any(|(a, b)| {
            let a: &[u32] = bytemuck::cast_slice(&a.values[row..row + nx]);
            let b: &[u32] = bytemuck::cast_slice(&b.values[row..row + nx]);
            a != b
        })
    };
    let regions = (0..nz)
        .into_par_iter()
        .flat_map_iter(|k| {
            let mut regions = Vec::new();
            for j in 0..ny {
                let row = (k * ny + j) * nx;
                if !row_changed(row) {
                    continue;
                }
                let mut i = 0;
                while i < nx {
                    if !changed(row + i) {
                        i += 1;
                        continue;
                    }
                    let first = i;
                    while i + 1 < nx && changed(row + i + 1) {
                        i += 1;
                    }
                    let (x0, x1) = around(first, i);
                    let (y0, y1) = around(j, j);
                    let (z0, z1) = around(k, k);
                    regions.push(([x0, y0, z0], [x1, y1, z1]));
                    i += 1;
                }
            }
            regions
        })
        .collect();
    Some(regions)
}

/// The voxels of `blocks` whose density can differ between the grids `old` and `new`, as
/// one box per row `(j, k)` spanning its changed voxels. Only the probe's density is
/// compared when both grids store the same materials (a probe move changes nothing else);
/// otherwise the blocks are returned whole.
fn changed_probe_rows(old: &DensityGrid, new: &DensityGrid, blocks: &[VoxelBox]) -> Vec<VoxelBox> {
    let same_rest = old.dims == new.dims
        && old.grey_materials == new.grey_materials
        && old.grey_sources() == new.grey_sources()
        && old.probe_material == new.probe_material;
    if !same_rest {
        return blocks.to_vec();
    }
    let probe = |g: &DensityGrid, i: usize, j: usize, k: usize| {
        g.probe.as_ref().map_or(0.0, |b| b.get(i, j, k)).to_bits()
    };
    let mut rows = Vec::new();
    for b in blocks.iter().filter(|b| !b.is_empty()) {
        for k in b.lo[2]..b.hi[2] {
            for j in b.lo[1]..b.hi[1] {
                let changed = |i: &usize| probe(old, *i, j, k) != probe(new, *i, j, k);
                let first = (b.lo[0]..b.hi[0]).find(changed);
                let last = (b.lo[0]..b.hi[0]).rev().find(changed);
                if let (Some(i0), Some(i1)) = (first, last) {
                    rows.push(VoxelBox {
                        lo: [i0, j, k],
                        hi: [i1 + 1, j + 1, k + 1],
                    });
                }
            }
        }
    }
    rows
}
