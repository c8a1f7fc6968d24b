//! `reference` viewing (SPEC §5): trilinear samples every `0.1·min(sx, sy, sz)` µm along the
//! ray, no early termination.

use super::ViewContext;
use super::integrator::{Scratch, march_uniform};
use crate::model::grid::reference_step_um;
use crate::scene::Ray;

/// March `ray` over `[t_in, t_out]` at the reference spacing. Returns the samples taken.
pub fn march(ctx: &ViewContext<'_>, ray: &Ray, span: (f64, f64), scratch: &mut Scratch) -> u64 {
    let step = reference_step_um(ctx.grid.spacing_um);
    march_uniform(ctx, ray, span, step, false, scratch)
}
