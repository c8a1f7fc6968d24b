//! Which pixels see what changed: the voxel boxes and light regions of a probe move
//! projected to the screen, with one projection and one pixel rounding rule (a pixel is marked
//! when its centre lies in the bounding rectangle of the projected points, with one pixel to
//! spare on every side).

use super::{Model, Renderer};
use crate::illumination::{IllumMethod, LightFields};
use crate::model::{DensityGrid, IndexBox};
use glam::DVec3;
use rayon::prelude::*;

impl Renderer {
    /// A conservative screen mask (row-major, `width · height`) of the pixels whose rays can
    /// meet a voxel of `blocks` — directly or in the mirror's reflection: each box widened by
    /// one voxel (trilinear support, [`VolumeBox::world_box_seeing`]), its corners projected
    /// (SPEC §4), and the pixels whose centres lie in their bounding rectangle marked, with one
    /// pixel to spare on every side.
    ///
    /// [`VolumeBox::world_box_seeing`]: crate::model::VolumeBox::world_box_seeing
    pub fn pixels_meeting(&self, blocks: &[IndexBox]) -> Vec<bool> {
        let (w, h) = self.size();
        let mut mask = vec![false; w as usize * h as usize];
        let volume_box = self.model.volume_box();
        for b in blocks.iter().filter(|b| !b.is_empty()) {
            let (lo, hi) = volume_box.world_box_seeing(b);
            self.mark_world_box(lo, hi, &mut mask);
        }
        mask
    }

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
    /// When the light fields cannot be compared (another lattice, number of fields or `L0`)
    /// every pixel is returned. When this view integrates the light per point (the reference,
    /// [`Model::light_per_point`]), no field is read: the light changed where a march towards
    /// the light crosses a changed voxel, i.e. within each changed voxel box (with trilinear
    /// support) swept along `ℓ` through the volume ([`Self::add_light_sweeps`]).
    pub fn pixels_changed_since(&self, old: &Model, changed_blocks: &[IndexBox]) -> Vec<bool> {
        let (w, h) = self.size();
        let new = &*self.model;
        let light_regions = if new.light_per_point(self.view.interp) {
            Some(Vec::new())
        } else {
            // Fields that could not be made (no memory): nothing is known, all is redrawn
            // (and the render that reads them says why).
            match (old.light(), new.light()) {
                (Ok(old), Ok(new)) => changed_light_regions(old, new),
                _ => None,
            }
        };
        let Some(light_regions) = light_regions else {
            return vec![true; w as usize * h as usize];
        };
        let changed_rows = changed_probe_rows(&old.grid, &new.grid, changed_blocks);
        let changed_blocks = changed_rows.as_slice();
        let mut mask = self.pixels_meeting(changed_blocks);
        let volume_box = new.volume_box();
        for (q_lo, q_hi) in light_regions {
            // Clipped to the box: outside it every density is 0 and the light is never
            // sampled.
            let (lo, hi) = volume_box.world_box_of_index_coords(q_lo, q_hi);
            self.mark_world_box(lo, hi, &mut mask);
        }
        if new.light_per_point(self.view.interp) {
            self.add_light_sweeps(changed_blocks, &mut mask);
        }
        self.add_table_shadows(changed_blocks, &mut mask);
        mask
    }

    /// Marks the pixels whose rays can meet a point whose light, integrated back from that
    /// point (SPEC §3.1), crosses a voxel of `blocks`: the points `y + s·ℓ` (`s ≥ 0`) with
    /// `y` where trilinear samples see the block. Each block's box is swept along `ℓ` by the
    /// box diagonal (every such point inside the volume is within it), bounded, clipped to the
    /// volume box and projected.
    fn add_light_sweeps(&self, blocks: &[IndexBox], mask: &mut [bool]) {
        let m = &*self.model;
        let volume_box = m.volume_box();
        let half = volume_box.half_extent_um;
        let sweep = m.light.bare.direction * (2.0 * half.length());
        for b in blocks.iter().filter(|b| !b.is_empty()) {
            let (lo, hi) = volume_box.world_box_seeing(b);
            let lo = lo.min(lo + sweep).max(-half);
            let hi = hi.max(hi + sweep).min(half);
            self.mark_world_box(lo, hi, mask);
        }
    }

    /// Marks the pixels whose rays can meet the world box `[lo, hi]`, directly or (with a
    /// mirror) reflected about the table plane: those whose centres lie in the bounding
    /// rectangle of the projected corners ([`Self::mark_projected`]).
    fn mark_world_box(&self, lo: DVec3, hi: DVec3, mask: &mut [bool]) {
        if (0..3).any(|a| hi[a] < lo[a]) {
            return;
        }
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
            self.mark_projected(corners(lo, hi), mask);
        }
    }

    /// Marks the pixels whose centres lie in the bounding rectangle of the projections
    /// (SPEC §4) of `points`, with one pixel to spare on every side against rounding
    /// ([`fill_rect`]). Every projection to the screen goes through here.
    fn mark_projected(&self, points: impl Iterator<Item = DVec3>, mask: &mut [bool]) {
        let (mut x0, mut y0) = (f64::INFINITY, f64::INFINITY);
        let (mut x1, mut y1) = (f64::NEG_INFINITY, f64::NEG_INFINITY);
        for p in points {
            let (x, y) = self.view.geometry.project(p);
            x0 = x0.min(x);
            x1 = x1.max(x);
            y0 = y0.min(y);
            y1 = y1.max(y);
        }
        let (w, h) = self.size();
        fill_rect(mask, w, h, (x0, y0, x1, y1));
    }

    /// Marks the pixels that see a table point whose light crosses one of `blocks` (each
    /// widened by one voxel for trilinear support): the blocks' shadows along `ℓ` on the table.
    fn add_table_shadows(&self, blocks: &[IndexBox], mask: &mut [bool]) {
        let m = &*self.model;
        let Some(table) = m.scene.table.as_ref() else {
            return;
        };
        let ell = m.light.bare.direction;
        // The table receives light only when lit from the front, and only rays with d_z > 0
        // reach it (SPEC §3.5).
        // Without light fields (`--illum none`, or no light group) the table receives L0
        // everywhere.
        let uniform = m.illum.method == IllumMethod::None || m.coeffs.fields == 0;
        if ell.z <= 0.0 || self.view.geometry.d.z <= 1e-12 || uniform {
            return;
        }
        let volume_box = m.volume_box();
        let table_z = volume_box.half_extent_um.z + table.gap_um;
        for b in blocks.iter().filter(|b| !b.is_empty()) {
            let (lo, hi) = volume_box.world_box_seeing(b);
            let shadow = corners(lo, hi).map(|corner| {
                // Along ℓ from the corner to the table plane (the volume lies in front of it).
                let t = ((table_z - corner.z) / ell.z).max(0.0);
                corner + ell * t
            });
            self.mark_projected(shadow, mask);
        }
    }
}

/// The eight corners of the box `[lo, hi]`.
fn corners(lo: DVec3, hi: DVec3) -> impl Iterator<Item = DVec3> {
    (0..8).map(move |c| {
        DVec3::new(
            if c & 1 == 0 { lo.x } else { hi.x },
            if c & 2 == 0 { lo.y } else { hi.y },
            if c & 4 == 0 { lo.z } else { hi.z },
        )
    })
}

/// Marks the pixels whose centres (at `+½`, SPEC §4) lie in the continuous rectangle
/// `(x0, y0, x1, y1)`, with one pixel to spare on every side against rounding, clipped to
/// the `w × h` image. A pixel's value depends only on the ray through its centre, so these
/// are all the pixels whose rays can meet what projects into the rectangle. An infinite
/// bound reaches the image's edge; a NaN one (no projection to trust) marks every pixel.
fn fill_rect(mask: &mut [bool], w: u32, h: u32, (x0, y0, x1, y1): (f64, f64, f64, f64)) {
    if [x0, y0, x1, y1].iter().any(|x| x.is_nan()) {
        mask.fill(true);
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
/// field, stored value for stored value, and bit for bit where back sampling keeps `L` in
/// `f32`) in lattice row `(j, k)`, the open box of points
/// within one lattice cell of it — lattice point `P` sits at `q = P·R + (R − 1)/2` and weighs
/// in every sample strictly within one cell of it (the lattice clamps to its edge, and the
/// edge points' regions reach past the box faces). `None` when the two cannot be compared
/// (another lattice, number of fields or `L0`).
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
            .zip(&new.fields)
            .any(|(a, b)| a.l0.to_bits() != b.l0.to_bits())
        || old
            .fields
            .iter()
            .chain(&new.fields)
            .any(|f| f.values.len() != n || f.exact.as_ref().is_some_and(|e| e.len() != n))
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
            .any(|(a, b)| !a.same_in(b, p..p + 1))
    };
    // Most rows are unchanged: compare them whole first, slices in parallel.
    let row_changed = |row: usize| {
        old.fields
            .iter()
            .zip(&new.fields)
            .any(|(a, b)| !a.same_in(b, row..row + nx))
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
fn changed_probe_rows(old: &DensityGrid, new: &DensityGrid, blocks: &[IndexBox]) -> Vec<IndexBox> {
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
                    rows.push(IndexBox::new([i0, j, k], [i1 + 1, j + 1, k + 1]));
                }
            }
        }
    }
    rows
}
