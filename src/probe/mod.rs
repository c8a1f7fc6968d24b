//! The 3D probe (SPEC §3.6): scan conversion into the geometry channel, and measurements.
//!
//! The probe is a segment `a → b` (a point when `b` is absent or equal to `a`) of radius `r`
//! µm. [`scan_convert`] writes its geometry-channel density into a sparse block of the
//! volume grid — only the voxels near the segment, so that moving the probe costs the
//! renderer a re-illumination of the light rays through the old and the new block alone.
//! [`measure`] gives what the microscopist reads off the probe: its ends, its length, the
//! raw values at its ends and the raw-value profile along it.

pub mod measure;

pub use measure::{ChannelMeasurement, ProbeMeasurement, measure, measure_scene};

use crate::scene::Probe;
use glam::DVec3;
use rayon::prelude::*;

/// The probe's geometry-channel density on a block `[lo, hi)` of the voxel grid; every voxel
/// outside the block has density 0.
#[derive(Clone, Debug, PartialEq)]
pub struct ProbeBlock {
    /// First voxel index of the block per axis (inclusive).
    pub lo: [usize; 3],
    /// One past the last voxel index per axis (exclusive); `lo == hi` on an axis means an
    /// empty block (the probe misses the volume).
    pub hi: [usize; 3],
    /// Densities in `[0, 1]` of the block's voxels, x fastest, then y, then z.
    pub density: Vec<f32>,
}

impl ProbeBlock {
    /// `[hi − lo]` per axis.
    pub fn size(&self) -> [usize; 3] {
        [
            self.hi[0] - self.lo[0],
            self.hi[1] - self.lo[1],
            self.hi[2] - self.lo[2],
        ]
    }

    /// True when the block holds no voxel.
    pub fn is_empty(&self) -> bool {
        self.density.is_empty()
    }

    /// Does the block contain voxel `(i, j, k)`?
    pub fn contains(&self, ijk: [usize; 3]) -> bool {
        (0..3).all(|a| ijk[a] >= self.lo[a] && ijk[a] < self.hi[a])
    }

    /// The density at voxel `(i, j, k)` of the volume grid: 0 outside the block.
    pub fn density_at(&self, ijk: [usize; 3]) -> f32 {
        if !self.contains(ijk) {
            return 0.0;
        }
        let [sx, sy, _] = self.size();
        let (i, j, k) = (
            ijk[0] - self.lo[0],
            ijk[1] - self.lo[1],
            ijk[2] - self.lo[2],
        );
        self.density[(k * sy + j) * sx + i]
    }

    /// The smallest block (as `[lo, hi)`) containing both `self` and `other`, e.g. the old
    /// and the new position of a moved probe. Empty blocks do not count.
    pub fn union_bounds(&self, other: &Self) -> Option<([usize; 3], [usize; 3])> {
        match (self.is_empty(), other.is_empty()) {
            (true, true) => None,
            (false, true) => Some((self.lo, self.hi)),
            (true, false) => Some((other.lo, other.hi)),
            (false, false) => Some((
                std::array::from_fn(|a| self.lo[a].min(other.lo[a])),
                std::array::from_fn(|a| self.hi[a].max(other.hi[a])),
            )),
        }
    }
}

/// The probe's end `b`, or `a` for a point probe.
pub fn probe_end_um(probe: &Probe) -> DVec3 {
    probe.b_um.unwrap_or(probe.a_um)
}

/// Distance (µm) from `p` to the segment `a → b` (to `a` when the segment is a point).
pub fn distance_to_segment_um(p: DVec3, a: DVec3, b: DVec3) -> f64 {
    let ab = b - a;
    let len2 = ab.length_squared();
    let t = if len2 > 0.0 {
        ((p - a).dot(ab) / len2).clamp(0.0, 1.0)
    } else {
        0.0
    };
    (p - (a + ab * t)).length()
}

/// The index range `[first, last)` of voxels along one axis whose centres `(i+½)·s` lie in
/// `[lo_um, hi_um]`, clamped to `[0, n)`.
fn voxel_range(lo_um: f64, hi_um: f64, s_um: f64, n: usize) -> (usize, usize) {
    let first = (lo_um / s_um - 0.5).ceil();
    let last = (hi_um / s_um - 0.5).floor() + 1.0;
    let clamp = |v: f64| {
        if v.is_nan() {
            0
        } else {
            v.clamp(0.0, n as f64) as usize
        }
    };
    let (first, last) = (clamp(first), clamp(last));
    (first, last.max(first))
}

/// SPEC §3.6 scan conversion: the geometry channel's density at each voxel centre,
/// `ρ = clamp((r + w − δ) / w, 0, 1)`, `w = min(sx, sy, sz)`, with `δ` the distance (µm)
/// from the voxel centre `((i+½)·sx, (j+½)·sy, (k+½)·sz)` to the segment `a → b`.
///
/// Symbols: `r` = `probe.radius_um`, `w` = `w_um`, `δ` = `delta_um`. Only the voxels whose
/// centres lie in the segment's bounding box grown by `r + w` are visited (outside it
/// `δ ≥ r + w`, so `ρ = 0`); that box, clamped to the grid, is the returned block.
pub fn scan_convert(probe: &Probe, dims: [usize; 3], spacing_um: [f64; 3]) -> ProbeBlock {
    let a = probe.a_um;
    let b = probe_end_um(probe);
    let w_um = spacing_um[0].min(spacing_um[1]).min(spacing_um[2]);
    let reach_um = probe.radius_um + w_um;

    // The voxel block whose centres lie in the grown bounding box.
    let mut lo = [0; 3];
    let mut hi = [0; 3];
    for axis in 0..3 {
        let (first, last) = voxel_range(
            a[axis].min(b[axis]) - reach_um,
            a[axis].max(b[axis]) + reach_um,
            spacing_um[axis],
            dims[axis],
        );
        lo[axis] = first;
        hi[axis] = last;
    }
    if (0..3).any(|axis| lo[axis] >= hi[axis]) {
        // The probe misses the volume: an empty block.
        return ProbeBlock {
            lo,
            hi: lo,
            density: Vec::new(),
        };
    }
    let size = [hi[0] - lo[0], hi[1] - lo[1], hi[2] - lo[2]];
    let mut density = vec![0.0_f32; size[0] * size[1] * size[2]];
    density
        .par_chunks_mut(size[0] * size[1])
        .enumerate()
        .for_each(|(dk, slice)| {
            let k = lo[2] + dk;
            for dj in 0..size[1] {
                let j = lo[1] + dj;
                for di in 0..size[0] {
                    let i = lo[0] + di;
                    let centre_um = DVec3::new(
                        (i as f64 + 0.5) * spacing_um[0],
                        (j as f64 + 0.5) * spacing_um[1],
                        (k as f64 + 0.5) * spacing_um[2],
                    );
                    let delta_um = distance_to_segment_um(centre_um, a, b);
                    let rho = ((probe.radius_um + w_um - delta_um) / w_um).clamp(0.0, 1.0);
                    slice[dj * size[0] + di] = rho as f32;
                }
            }
        });
    ProbeBlock { lo, hi, density }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::scene::defaults::default_probe_material;

    fn probe(a: [f64; 3], b: Option<[f64; 3]>, r: f64) -> Probe {
        Probe {
            a_um: DVec3::from(a),
            b_um: b.map(DVec3::from),
            radius_um: r,
            material: default_probe_material(),
        }
    }

    /// Brute force over the whole grid: the block holds every non-zero voxel and equals the
    /// formula inside.
    #[test]
    fn block_matches_brute_force() {
        let dims = [20, 17, 9];
        let s = [0.5, 0.4, 1.0];
        for p in [
            probe([2.0, 3.0, 4.0], Some([7.5, 5.0, 2.0]), 0.7),
            probe([5.0, 3.3, 4.4], None, 1.1),
            probe([-3.0, 3.0, 4.0], Some([2.0, 3.0, 4.0]), 0.5),
            probe([9.9, 6.7, 8.9], Some([9.9, 6.7, 8.9]), 0.2),
        ] {
            let block = scan_convert(&p, dims, s);
            let w = 0.4;
            for k in 0..dims[2] {
                for j in 0..dims[1] {
                    for i in 0..dims[0] {
                        let c = DVec3::new(
                            (i as f64 + 0.5) * s[0],
                            (j as f64 + 0.5) * s[1],
                            (k as f64 + 0.5) * s[2],
                        );
                        let delta = distance_to_segment_um(c, p.a_um, probe_end_um(&p));
                        let rho = ((p.radius_um + w - delta) / w).clamp(0.0, 1.0) as f32;
                        assert_eq!(block.density_at([i, j, k]), rho, "{p:?} at {i},{j},{k}");
                    }
                }
            }
        }
    }

    #[test]
    fn probe_outside_gives_an_empty_block() {
        let block = scan_convert(&probe([-5.0, -5.0, -5.0], None, 1.0), [4, 4, 4], [1.0; 3]);
        assert!(block.is_empty());
        assert_eq!(block.density_at([0, 0, 0]), 0.0);
        let inside = scan_convert(&probe([2.0, 2.0, 2.0], None, 0.5), [4, 4, 4], [1.0; 3]);
        assert_eq!(block.union_bounds(&inside), Some((inside.lo, inside.hi)));
    }
}
