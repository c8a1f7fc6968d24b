//! The one per-ray integrator of SPEC §3.3, shared by every interpolation mode.
//!
//! A mode cuts the ray into segments and samples the densities once per segment (at its
//! midpoint, or wherever the mode samples); the densities are taken as constant over the
//! segment, so the segment's emission and transmission are integrated exactly:
//!
//! `I += color_j · η_j ρ_j L_j · T_g · (1 − e^{−σ^em_g Δ})/σ^em_g` (→ `Δ` as `σ → 0`),
//! `T_g ← T_g · e^{−σ^em_g Δ}`,
//!
//! with `g` the emission group of material `j` (materials with equal emission columns share
//! one `T_g`) and `T̄` one more group whose column is the mean over visible materials.
//!
//! **Adaptive ray termination.** A ray stops once what it can still add is provably below
//! [`TERMINATION_LIMIT`] (a quarter of an 8-bit step) in display units. The bound: an
//! emitting material of group `g` self-absorbs with `β_g = min_j α^em[j][g] > 0`, so the rest
//! of the ray (also after a mirror reflection) can add at most `T_g · L0 · max_j(color_j η_j) /
//! β_g`; the background/table can add at most `T̄ · (max albedo · L0 + max background)`. The
//! sum, times `(1 + mirror)` and `exposure`, is compared with the limit. A group without
//! self-absorption never allows termination. `reference` never terminates early.
//!
//! **Per-point light.** With [`ViewContext::per_point_light`] (the reference, SPEC §5) the
//! light of a segment is not read from light fields: SPEC §3.1 is integrated back from the
//! segment's own sample point ([`light_at_point`]), once per segment that emits.

use super::ViewContext;
use super::template_cache::TemplateCache;
use crate::model::DensitySample;
use crate::model::coeffs::optical_depth_to_dark;
use crate::model::grid::reference_step_um;
use crate::scene::Ray;
use crate::volume::grid::pos_from_index;
use glam::DVec3;

/// What a ray may still add, in display units (`exposure · I`), when it stops early:
/// 1/1024, a quarter of an 8-bit step (1/255).
pub const TERMINATION_LIMIT: f64 = 1.0 / 1024.0;

/// Per-thread buffers for tracing rays (no allocation per ray).
#[derive(Clone, Debug)]
pub struct Scratch {
    /// The densities at the current sample.
    pub sample: DensitySample,
    /// `σ^em_g` at the current sample.
    pub sigma_em: Vec<f64>,
    /// `L_f` at the current sample.
    pub light: Vec<f64>,
    /// `σ^ex_f` (light marches towards the table).
    pub sigma_ex: Vec<f64>,
    /// `τ_f` (light marches towards the table).
    pub tau: Vec<f64>,
    /// The densities at the current sample of a light march from a view sample point
    /// (per-point light; the view's own sample stays in `sample`).
    pub light_sample: DensitySample,
    /// Density samples the per-point light marches of the current ray took.
    pub light_samples: u64,
    /// The ray's running state.
    pub state: RayState,
    /// The view's template of `template` viewing (per thread, per direction).
    pub template: TemplateCache,
}

impl Scratch {
    /// Buffers sized for `ctx`.
    pub fn new(ctx: &ViewContext<'_>) -> Self {
        Self {
            sample: DensitySample::for_grid(ctx.grid),
            sigma_em: vec![0.0; ctx.coeffs.groups],
            light: vec![0.0; ctx.coeffs.fields],
            sigma_ex: vec![0.0; ctx.coeffs.fields],
            tau: vec![0.0; ctx.coeffs.fields],
            light_sample: DensitySample::for_grid(ctx.grid),
            light_samples: 0,
            state: RayState {
                transmission: vec![1.0; ctx.coeffs.groups],
                radiance: [0.0; 3],
                spent: false,
            },
            template: TemplateCache::default(),
        }
    }
}

/// The running sums of one ray.
#[derive(Clone, Debug)]
pub struct RayState {
    /// `T_g` of each emission group.
    pub transmission: Vec<f64>,
    /// `Σ_j color_j ∫ E_j T_j` so far (not yet scaled by exposure).
    pub radiance: [f64; 3],
    /// Set once adaptive termination stopped the ray.
    pub spent: bool,
}

impl RayState {
    /// Start a new ray.
    pub fn reset(&mut self) {
        self.transmission.iter_mut().for_each(|t| *t = 1.0);
        self.radiance = [0.0; 3];
        self.spent = false;
    }

    /// `T̄` (1 when the scene does not need it).
    pub fn mean_transmission(&self, ctx: &ViewContext<'_>) -> f64 {
        ctx.coeffs.mean_group.map_or(1.0, |g| self.transmission[g])
    }

    /// Is what the ray can still add below [`TERMINATION_LIMIT`]? (See the module docs.)
    pub fn can_stop(&self, ctx: &ViewContext<'_>) -> bool {
        let mut rest = 0.0;
        for &(g, bound) in &ctx.termination.emission_bounds {
            rest += self.transmission[g] * bound;
        }
        rest += self.mean_transmission(ctx) * ctx.termination.background_bound;
        rest < TERMINATION_LIMIT
    }
}

/// SPEC §3.3 over one segment of length `delta_um` whose densities are in `scratch.sample`
/// (sampled at index coordinates `q`): adds `color_j·η_j·ρ_j·L_j·T_g·(1 − e^{−σ_g Δ})/σ_g`
/// for every emitting material `j` and multiplies every `T_g` by `e^{−σ_g Δ}`. The light is
/// the light fields' at `q`, or with [`ViewContext::per_point_light`] integrated back from
/// the point `q` itself ([`light_at_point`]); either only when something emits there.
#[inline]
pub fn add_segment(ctx: &ViewContext<'_>, scratch: &mut Scratch, q: [f64; 3], delta_um: f64) {
    let Scratch {
        sample,
        sigma_em,
        light,
        sigma_ex,
        tau,
        light_sample,
        light_samples,
        state,
        ..
    } = scratch;
    if ctx.per_point_light {
        let from = DVec3::from(pos_from_index(q, ctx.grid.spacing_um));
        let mut march = LightMarch {
            sample: light_sample,
            sigma: sigma_ex,
            tau,
        };
        integrate_segment(ctx, sample, sigma_em, light, state, delta_um, |light| {
            *light_samples += light_at_point(ctx, from, &mut march, light);
        });
    } else {
        integrate_segment(ctx, sample, sigma_em, light, state, delta_um, |light| {
            ctx.light.sample(q, light);
        });
    }
}

/// [`add_segment`] with the light read by `sample_light` (which writes `L_f` of every field;
/// called at most once, only when something emits): modes that sample on lattice planes read
/// the light where they read the densities.
#[inline]
pub fn add_segment_lit(
    ctx: &ViewContext<'_>,
    scratch: &mut Scratch,
    delta_um: f64,
    sample_light: impl FnOnce(&mut [f64]),
) {
    let Scratch {
        sample,
        sigma_em,
        light,
        state,
        ..
    } = scratch;
    integrate_segment(ctx, sample, sigma_em, light, state, delta_um, sample_light);
}

/// The body of [`add_segment`] on the scratch buffers it needs.
#[inline]
fn integrate_segment(
    ctx: &ViewContext<'_>,
    sample: &DensitySample,
    sigma_em: &mut [f64],
    light: &mut [f64],
    state: &mut RayState,
    delta_um: f64,
    sample_light: impl FnOnce(&mut [f64]),
) {
    ctx.coeffs.sigma_em(ctx.grid, sample, sigma_em);
    // Emission: the light is sampled only where something emits.
    let mut sample_light = Some(sample_light);
    sample.for_each(ctx.grid, |k, rho| {
        let Some(e) = ctx.coeffs.emit[k] else {
            return;
        };
        if let Some(f) = sample_light.take() {
            f(light);
        }
        let sigma = sigma_em[e.group];
        // (1 − e^{−σΔ})/σ, exact for small σΔ via expm1; Δ when σ = 0.
        let weight = if sigma > 0.0 {
            -(-sigma * delta_um).exp_m1() / sigma
        } else {
            delta_um
        };
        let a = rho * light[e.field] * state.transmission[e.group] * weight;
        for c in 0..3 {
            state.radiance[c] += e.rgb[c] * a;
        }
    });
    // Transmission over the segment.
    for (t, &sigma) in state.transmission.iter_mut().zip(sigma_em.iter()) {
        if sigma > 0.0 {
            *t *= (-sigma * delta_um).exp();
        }
    }
}

/// The buffers of one light march: the densities at its sample, `σ^ex_f` there, `τ_f`.
pub struct LightMarch<'a> {
    /// The densities at the march's current sample.
    pub sample: &'a mut DensitySample,
    /// `σ^ex_f` at it.
    pub sigma: &'a mut [f64],
    /// `τ_f` so far.
    pub tau: &'a mut [f64],
}

/// SPEC §3.1 at the point `from_um` (volume frame, µm) for every light field `f`, into
/// `light`: `L_f = L0·exp(−τ_f)`, `τ_f = ∫_0^∞ σ^ex_f(x − s·ℓ) ds` marched towards the light
/// to the box face with trilinear samples every `0.1·min(s)` µm — the quadrature of back
/// sampling's per-point optical depth ([`optical_depth_to_dark`], one march for all fields,
/// stopped once every field is exactly dark). Returns the samples taken.
pub fn light_at_point(
    ctx: &ViewContext<'_>,
    from_um: DVec3,
    march: &mut LightMarch<'_>,
    light: &mut [f64],
) -> u64 {
    let l0 = ctx.light.l0;
    let towards = -ctx.light.direction;
    march.tau.iter_mut().for_each(|t| *t = 0.0);
    let mut taken = 0;
    if let Some((s_in, s_out)) = ctx.volume_box.span_from(from_um, towards) {
        taken = optical_depth_to_dark(
            ctx.grid,
            ctx.coeffs,
            ctx.clear,
            from_um + towards * s_in,
            towards,
            s_out - s_in,
            reference_step_um(ctx.grid.spacing_um),
            march.sample,
            march.sigma,
            march.tau,
        );
    }
    for (l, &t) in light.iter_mut().zip(march.tau.iter()) {
        *l = l0 * (-t).exp();
    }
    taken
}

/// March `ray` from `t_in` to `t_out` in `ceil((t_out − t_in)/step)` equal segments, one
/// trilinear sample at each midpoint, feeding [`add_segment`]; with `terminate`, stop once
/// [`RayState::can_stop`]. Returns the number of samples taken.
pub fn march_uniform(
    ctx: &ViewContext<'_>,
    ray: &Ray,
    (t_in, t_out): (f64, f64),
    step_um: f64,
    terminate: bool,
    scratch: &mut Scratch,
) -> u64 {
    let length = t_out - t_in;
    if scratch.state.spent || length <= 0.0 || step_um <= 0.0 {
        return 0;
    }
    let n = (length / step_um).ceil().max(1.0) as u64;
    let delta = length / n as f64;
    for i in 0..n {
        let t = t_in + (i as f64 + 0.5) * delta;
        let q = ctx
            .volume_box
            .index_coords_of_world(ray.origin_in_world + ray.dir * t);
        ctx.grid.sample_trilinear(q, &mut scratch.sample);
        add_segment(ctx, scratch, q, delta);
        if terminate && scratch.state.can_stop(ctx) {
            scratch.state.spent = true;
            return i + 1;
        }
    }
    n
}
