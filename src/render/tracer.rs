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

use super::{Model, VoxelBox};
use crate::illumination::LightFields;
use glam::DVec3;

impl Renderer {
    /// The pixels (row-major, `width · height`) whose value can differ between `old` seen
    /// through this view and this renderer's model, when the densities changed only inside
    /// `changed_blocks` (e.g. the probe's old and new blocks from [`super::Rebuilt`]). Exact
    /// whatever method computed the light:
    /// * the rays that meet a changed voxel, directly or in the mirror ([`Self::pixels_meeting`]);
    /// * the rays that meet a changed light value: the old and new light fields are compared
    ///   point by point, each slice's changed points are boxed and grown by one lattice cell
    ///   (trilinear light sampling), and those voxel regions projected the same way;
    /// * the table points whose light march (along `−ℓ`, SPEC §3.5) crosses a changed voxel:
    ///   each changed block is projected along `ℓ` onto the table plane and then to the screen.
    ///
    /// When the light fields cannot be compared (another lattice or number of fields) every
    /// pixel is returned.
    pub fn pixels_changed_since(&self, old: &Model, changed_blocks: &[VoxelBox]) -> Vec<bool> {
        let (w, h) = self.size();
        let new = &*self.model;
        let dims = new.volume.dims;
        let Some(light_boxes) = changed_light_boxes(&old.light, &new.light, dims) else {
            return vec![true; w as usize * h as usize];
        };
        let mut boxes: Vec<VoxelBox> = changed_blocks.to_vec();
        boxes.extend(light_boxes);
        let mut mask = self.pixels_meeting(&boxes);
        self.add_table_shadows(changed_blocks, &mut mask);
        mask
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
        if ell.z <= 0.0 || self.view.geometry.d.z <= 1e-12 {
            return;
        }
        let (w, h) = self.size();
        let half = m.half_extent_um();
        let table_z = half.z + table.gap_um;
        for b in blocks.iter().filter(|b| !b.is_empty()) {
            let (lo, hi) = widened_world_box(b, m);
            let (mut x0, mut y0) = (f64::INFINITY, f64::INFINITY);
            let (mut x1, mut y1) = (f64::NEG_INFINITY, f64::NEG_INFINITY);
            for c in 0..8 {
                let corner = DVec3::new(
                    if c & 1 == 0 { lo.x } else { hi.x },
                    if c & 2 == 0 { lo.y } else { hi.y },
                    if c & 4 == 0 { lo.z } else { hi.z },
                );
                // Along ℓ from the corner to the table plane (the volume lies in front of it).
                let t = ((table_z - corner.z) / ell.z).max(0.0);
                let (x, y) = self.view.geometry.project(corner + ell * t);
                x0 = x0.min(x);
                x1 = x1.max(x);
                y0 = y0.min(y);
                y1 = y1.max(y);
            }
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

/// Marks the pixels of the continuous rectangle `(x0, y0, x1, y1)` (pixel centres at `+½`)
/// widened by one pixel, clipped to the `w × h` image.
fn fill_rect(mask: &mut [bool], w: u32, h: u32, (x0, y0, x1, y1): (f64, f64, f64, f64)) {
    if !(x0.is_finite() && y0.is_finite() && x1.is_finite() && y1.is_finite()) {
        return;
    }
    let px0 = (x0.floor() - 1.0).max(0.0);
    let py0 = (y0.floor() - 1.0).max(0.0);
    let px1 = (x1.ceil() + 1.0).min(f64::from(w));
    let py1 = (y1.ceil() + 1.0).min(f64::from(h));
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

/// The voxel regions whose trilinear light samples can differ between `old` and `new`: per
/// lattice slice `k` with a changed point (any field, bit for bit), the box of its changed
/// points grown by one lattice cell on every side (slices `k − 1 ..= k + 1`), in voxels.
/// `None` when the two cannot be compared point by point.
fn changed_light_boxes(
    old: &LightFields,
    new: &LightFields,
    volume_dims: [usize; 3],
) -> Option<Vec<VoxelBox>> {
    if old.lattice != new.lattice
        || old.fields.len() != new.fields.len()
        || old
            .fields
            .iter()
            .zip(&new.fields)
            .any(|(a, b)| a.values.len() != b.values.len())
    {
        return None;
    }
    let lattice = new.lattice;
    let [nx, ny, nz] = lattice.dims;
    if old.fields.iter().any(|f| f.values.len() != nx * ny * nz) {
        return None;
    }
    let r = lattice.reduce;
    // Lattice point P sits at voxel coordinate P·R + (R − 1)/2; it weighs in every sample
    // strictly within one lattice cell of it.
    let to_voxels = |first: usize, last: usize, n_vox: usize| -> (usize, usize) {
        let lo = (first * r + (r - 1) / 2).saturating_sub(r);
        let hi = ((last + 1) * r + r / 2 + 1).min(n_vox);
        (lo.min(n_vox), hi)
    };
    let mut boxes = Vec::new();
    for k in 0..nz {
        let (mut i0, mut j0, mut i1, mut j1) = (usize::MAX, usize::MAX, 0, 0);
        for j in 0..ny {
            let row = (k * ny + j) * nx;
            for i in 0..nx {
                let p = row + i;
                let changed = old
                    .fields
                    .iter()
                    .zip(&new.fields)
                    .any(|(a, b)| a.values[p].to_bits() != b.values[p].to_bits());
                if changed {
                    (i0, j0, i1, j1) = (i0.min(i), j0.min(j), i1.max(i), j1.max(j));
                }
            }
        }
        if i0 > i1 {
            continue;
        }
        let (x_lo, x_hi) = to_voxels(i0, i1, volume_dims[0]);
        let (y_lo, y_hi) = to_voxels(j0, j1, volume_dims[1]);
        let (z_lo, z_hi) = to_voxels(k, k, volume_dims[2]);
        boxes.push(VoxelBox {
            lo: [x_lo, y_lo, z_lo],
            hi: [x_hi, y_hi, z_hi],
        });
    }
    Some(boxes)
}
