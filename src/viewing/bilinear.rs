//! `bilinear` viewing, the default (the paper's bilinear template viewing): one sample per
//! voxel-centre plane perpendicular to the principal axis, densities bilinear in-plane from
//! 4 voxels (not 8) at the ray's own sub-voxel position, labels nearest, the light read on
//! the same plane (bilinear from the same 4 voxels when the light lattice is the voxel grid).
//! See [`super::planes`] for the walk and the segments.

use super::ViewContext;
use super::integrator::Scratch;
use super::planes::{self, PlaneMode};
use crate::scene::Ray;

/// March `ray` over `[t_in, t_out]` plane by plane, bilinear in-plane. Returns the samples.
pub fn march(ctx: &ViewContext<'_>, ray: &Ray, span: (f64, f64), scratch: &mut Scratch) -> u64 {
    planes::march(ctx, ray, span, PlaneMode::Bilinear, scratch)
}
