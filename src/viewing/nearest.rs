//! `nearest` viewing: one sample per voxel-centre plane perpendicular to the principal axis,
//! at the voxel nearest to the ray's own in-plane position — the template bends when the
//! accumulated sub-voxel difference passes ½. No interpolation (the light too is read at that
//! voxel when the light lattice is the voxel grid). See [`super::planes`].

use super::ViewContext;
use super::integrator::Scratch;
use super::planes::{self, PlaneMode};
use crate::scene::Ray;

/// March `ray` over `[t_in, t_out]` plane by plane, nearest voxel. Returns the samples.
pub fn march(ctx: &ViewContext<'_>, ray: &Ray, span: (f64, f64), scratch: &mut Scratch) -> u64 {
    planes::march(ctx, ray, span, PlaneMode::Nearest, scratch)
}
