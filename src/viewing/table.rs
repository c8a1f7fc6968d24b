//! The table and its mirror (SPEC §3.5): a diffuse, one-sided plane behind the volume at
//! `z = nz·sz/2 + gap` (world), a rectangle `extent·(nx·sx) × extent·(ny·sy)` centred on the
//! z axis, seen only by rays with `d_z > 0`.

use super::ViewContext;
use super::integrator::Scratch;
use crate::model::coeffs::optical_depth;
use crate::scene::{Ray, Table};
use glam::DVec3;

/// Where `ray` meets the table: the ray parameter and the world point, or `None` when the
/// ray looks away from it (`d_z ≤ 0`) or passes beside the rectangle.
pub fn hit(table: &Table, ray: &Ray, half_extent_um: DVec3) -> Option<(f64, DVec3)> {
    if ray.dir.z <= 1e-12 {
        return None;
    }
    let z_um = half_extent_um.z + table.gap_um;
    let t = (z_um - ray.origin_in_world.z) / ray.dir.z;
    let p = ray.origin_in_world + ray.dir * t;
    let inside = p.x.abs() <= table.extent * half_extent_um.x
        && p.y.abs() <= table.extent * half_extent_um.y;
    inside.then_some((t, p))
}

/// `L̄ = mean_j L_j` over the visible materials at table point `p_world` (SPEC §3.5), by
/// back-sampling towards the light through the volume with samples every `step_um`
/// (exact up to the quadrature: no light-field interpolation). 0 when `ℓ_z ≤ 0` (lit from
/// behind); `L0` for `--illum none`. Returns `(L̄, samples taken)`.
pub fn mean_light(
    ctx: &ViewContext<'_>,
    p_world: DVec3,
    step_um: f64,
    scratch: &mut Scratch,
) -> (f64, u64) {
    let light = ctx.light;
    if light.direction.z <= 0.0 {
        return (0.0, 0);
    }
    if light.fields.is_empty() || ctx.coeffs.visible_fields.is_empty() {
        return (light.l0, 0);
    }
    let p_um = ctx.volume_box.volume_from_world(p_world);
    let towards = -light.direction;
    scratch.tau.iter_mut().for_each(|t| *t = 0.0);
    let mut samples = 0;
    if let Some((s_in, s_out)) = ctx.volume_box.span_from(p_um, towards) {
        samples = optical_depth(
            ctx.grid,
            ctx.coeffs,
            p_um + towards * s_in,
            towards,
            s_out - s_in,
            step_um,
            &mut scratch.sample,
            &mut scratch.sigma_ex,
            &mut scratch.tau,
        );
    }
    let fields = &ctx.coeffs.visible_fields;
    let sum: f64 = fields
        .iter()
        .map(|&f| light.l0 * (-scratch.tau[f]).exp())
        .sum();
    (sum / fields.len() as f64, samples)
}

/// The mirror image of `ray` at its table point `p_world`: the same direction with `d_z`
/// negated, starting at the table.
pub fn reflect(ray: &Ray, p_world: DVec3) -> Ray {
    Ray {
        origin_in_world: p_world,
        dir: DVec3::new(ray.dir.x, ray.dir.y, -ray.dir.z),
    }
}
