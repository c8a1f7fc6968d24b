//! `template` viewing: "template samples, no interpolation". Every ray of a view shares one
//! template of integer in-plane offsets (`round(m·Δq)` for plane `m`, from the direction,
//! computed once per view and thread); a ray starts at the voxel nearest to where it crosses
//! its first voxel-centre plane and follows the template, so pixels that map to one template
//! ray look alike when zoomed. See [`super::planes`].

use super::ViewContext;
use super::integrator::Scratch;
use super::planes::{self, PlaneMode};
use crate::scene::Ray;

/// March `ray` over `[t_in, t_out]` along the view's template. Returns the samples.
pub fn march(ctx: &ViewContext<'_>, ray: &Ray, span: (f64, f64), scratch: &mut Scratch) -> u64 {
    planes::march(ctx, ray, span, PlaneMode::Template, scratch)
}
