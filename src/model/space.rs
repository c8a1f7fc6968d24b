//! The volume's box and its two frames (SPEC §1, §4), stated once.
//!
//! * The **volume frame** (µm) has its origin at the box corner: voxel `i` has its centre at
//!   `(i + ½)·s` (the sampling convention of [`crate::volume::grid`]). Light fields, σ grids
//!   and the probe live here.
//! * The **world frame** (µm) has its origin at the box centre; the camera looks at it
//!   (SPEC §4): `pos_in_world = pos_in_volume − half_extent`.
//!
//! Every conversion between the two goes through [`VolumeBox::world_from_volume`] and
//! [`VolumeBox::volume_from_world`].

use super::IndexBox;
use crate::scene::Ray;
use crate::scene::camera::box_interval;
use crate::volume::grid;
use glam::DVec3;

/// The box of a volume of `dims` voxels of `spacing_um` µm, with its two frames.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct VolumeBox {
    /// Voxels per axis `(nx, ny, nz)`.
    pub dims: [usize; 3],
    /// Voxel size `(sx, sy, sz)`, µm.
    pub spacing_um: [f64; 3],
    /// Half the box extent `½·(nx·sx, ny·sy, nz·sz)`, µm: the world frame's box is
    /// `[−half, half]`.
    pub half_extent_um: DVec3,
}

impl VolumeBox {
    /// The box of `dims` voxels of `spacing_um`.
    pub fn new(dims: [usize; 3], spacing_um: [f64; 3]) -> Self {
        let extent_um: [f64; 3] = std::array::from_fn(|a| dims[a] as f64 * spacing_um[a]);
        Self {
            dims,
            spacing_um,
            half_extent_um: DVec3::from(extent_um) * 0.5,
        }
    }

    /// The box extent `(nx·sx, ny·sy, nz·sz)`, µm.
    pub fn extent_um(&self) -> [f64; 3] {
        std::array::from_fn(|a| self.dims[a] as f64 * self.spacing_um[a])
    }

    /// The world position of a volume position: `p − half_extent`.
    #[inline]
    pub fn world_from_volume(&self, pos_in_volume: DVec3) -> DVec3 {
        pos_in_volume - self.half_extent_um
    }

    /// The volume position of a world position: `p + half_extent`.
    #[inline]
    pub fn volume_from_world(&self, pos_in_world: DVec3) -> DVec3 {
        pos_in_world + self.half_extent_um
    }

    /// The index coordinates (SPEC §1: voxel centres on integers) of a world position.
    #[inline]
    pub fn index_coords_of_world(&self, pos_in_world: DVec3) -> [f64; 3] {
        grid::index_coords(
            self.volume_from_world(pos_in_world).to_array(),
            self.spacing_um,
        )
    }

    /// The distances `(s_in, s_out)` from the volume position `pos_in_volume` along `dir`
    /// to where the line enters the box (`s_in ≥ 0`) and leaves it, or `None` when it does
    /// not meet the box ahead.
    pub fn span_from(&self, pos_in_volume: DVec3, dir: DVec3) -> Option<(f64, f64)> {
        let ray = Ray {
            origin_in_world: self.world_from_volume(pos_in_volume),
            dir,
        };
        let (t_in, t_out) = box_interval(&ray, self.half_extent_um)?;
        let t_in = t_in.max(0.0);
        (t_out > t_in).then_some((t_in, t_out))
    }

    /// The world box `(lo, hi)` whose trilinear samples can see a voxel of `voxels`: the
    /// voxels' cells widened by one voxel on every side, clipped to the volume box.
    pub fn world_box_seeing(&self, voxels: &IndexBox) -> (DVec3, DVec3) {
        let s = self.spacing_um;
        let lo = DVec3::from(std::array::from_fn::<f64, 3, _>(|a| {
            (voxels.lo[a].saturating_sub(1) as f64 * s[a]).max(0.0)
        }));
        let hi = DVec3::from(std::array::from_fn::<f64, 3, _>(|a| {
            ((voxels.hi[a] + 1).min(self.dims[a]) as f64 * s[a]).max(0.0)
        }));
        (self.world_from_volume(lo), self.world_from_volume(hi))
    }

    /// The world box `(lo, hi)` of the index-coordinate box `[q_lo, q_hi]`, clipped to the
    /// volume box (empty, `hi < lo` on some axis, when it lies outside).
    pub fn world_box_of_index_coords(&self, q_lo: [f64; 3], q_hi: [f64; 3]) -> (DVec3, DVec3) {
        let s = self.spacing_um;
        let lo = DVec3::from(std::array::from_fn::<f64, 3, _>(|a| {
            ((q_lo[a] + 0.5) * s[a]).max(0.0)
        }));
        let hi = DVec3::from(std::array::from_fn::<f64, 3, _>(|a| {
            ((q_hi[a] + 0.5) * s[a]).min(self.dims[a] as f64 * s[a])
        }));
        (self.world_from_volume(lo), self.world_from_volume(hi))
    }
}
