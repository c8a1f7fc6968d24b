//! The table and its mirror (SPEC §3.5): a diffuse, one-sided plane behind the volume at
//! `z = nz·sz/2 + gap` (world), a rectangle `extent·(nx·sx) × extent·(ny·sy)` centred on the
//! z axis, seen only by rays with `d_z > 0`.

use super::ViewContext;
use super::integrator::Scratch;
use crate::model::coeffs::optical_depth_to_dark;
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
/// (exact up to the quadrature: no light-field interpolation; the march ends once the light
/// is exactly 0, [`optical_depth_to_dark`]). 0 when `ℓ_z ≤ 0` (lit from behind); `L0` for
/// `--illum none`. Returns `(L̄, samples taken)`.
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
    if ctx.uniform_light() || ctx.coeffs.visible_fields.is_empty() {
        return (light.l0, 0);
    }
    let p_um = ctx.volume_box.volume_from_world(p_world);
    let towards = -light.direction;
    scratch.tau.iter_mut().for_each(|t| *t = 0.0);
    let mut samples = 0;
    if let Some((s_in, s_out)) = ctx.volume_box.span_from(p_um, towards) {
        samples = optical_depth_to_dark(
            ctx.grid,
            ctx.coeffs,
            ctx.clear,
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

/// `L̄ = mean_j L_j` at table point `p_world` read from the light fields, as the paper takes
/// the table's light from its light buffer: the light reaching the table along `ℓ` is the
/// light that left the volume where the line through `p_world` towards the light meets the
/// box. The fields hold the light at the voxel centres; from the last place on that line
/// where they interpolate (the box of the voxel centres) to the box face the light crosses
/// at most half a voxel per axis, of the densities of the edge voxels (clamped), so it is
/// attenuated by one σ^ex sample over that stretch. A line that misses the box brings `L0`,
/// one that grazes the box beside the voxel centres is back-sampled ([`mean_light`]). 0 when
/// `ℓ_z ≤ 0`; `L0` for `--illum none`. What every mode but the reference uses: a lookup per
/// field instead of a march through the volume. Returns `(L̄, samples taken)`.
pub fn mean_light_from_fields(
    ctx: &ViewContext<'_>,
    p_world: DVec3,
    scratch: &mut Scratch,
) -> (f64, u64) {
    debug_assert!(
        !ctx.per_point_light,
        "per-point light has no fields to read"
    );
    let light = ctx.light;
    if light.direction.z <= 0.0 {
        return (0.0, 0);
    }
    let fields = &ctx.coeffs.visible_fields;
    if ctx.uniform_light() || fields.is_empty() {
        return (light.l0, 0);
    }
    let vb = &ctx.volume_box;
    let p_um = vb.volume_from_world(p_world);
    let towards = -light.direction;
    let Some((s_box, _)) = vb.span_from(p_um, towards) else {
        return (light.l0, 0);
    };
    // The box of the voxel centres (the whole box along an axis of one voxel).
    let s = vb.spacing_um;
    let hull: [(f64, f64); 3] = std::array::from_fn(|a| {
        if vb.dims[a] > 1 {
            (0.5 * s[a], (vb.dims[a] as f64 - 0.5) * s[a])
        } else {
            (0.0, s[a])
        }
    });
    let Some(s_hull) = entry_distance(p_um, towards, hull) else {
        return mean_light(ctx, p_world, ctx.table_light_step_um(), scratch);
    };
    let grid = ctx.grid;
    let at = |d: f64| crate::volume::grid::index_coords((p_um + towards * d).to_array(), s);
    // σ^ex over the stretch between the face and the centres' box, at its middle.
    grid.sample_trilinear(at(0.5 * (s_box + s_hull)), &mut scratch.sample);
    ctx.coeffs
        .sigma_ex(grid, &scratch.sample, &mut scratch.sigma_ex);
    light.sample(at(s_hull), &mut scratch.tau);
    let stretch = s_hull - s_box;
    let sum: f64 = fields
        .iter()
        .map(|&f| scratch.tau[f] * (-scratch.sigma_ex[f] * stretch).exp())
        .sum();
    (sum / fields.len() as f64, 1)
}

/// The distance `s ≥ 0` along `dir` from `p` to where the line enters the box `lo..hi` per
/// axis (0 when `p` is inside), or `None` when it misses it.
fn entry_distance(p: DVec3, dir: DVec3, bounds: [(f64, f64); 3]) -> Option<f64> {
    let (mut t0, mut t1) = (0.0f64, f64::INFINITY);
    for (a, (lo, hi)) in bounds.into_iter().enumerate() {
        let (o, d) = (p[a], dir[a]);
        if d.abs() < 1e-15 {
            if o < lo || o > hi {
                return None;
            }
            continue;
        }
        let (ta, tb) = ((lo - o) / d, (hi - o) / d);
        t0 = t0.max(ta.min(tb));
        t1 = t1.min(ta.max(tb));
    }
    (t0 <= t1).then_some(t0)
}

/// The mirror image of `ray` at its table point `p_world`: the same direction with `d_z`
/// negated, starting at the table.
pub fn reflect(ray: &Ray, p_world: DVec3) -> Ray {
    Ray {
        origin_in_world: p_world,
        dir: DVec3::new(ray.dir.x, ray.dir.y, -ray.dir.z),
    }
}
