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

use super::ViewContext;
use super::template_cache::TemplateCache;
use crate::model::DensitySample;
use crate::scene::Ray;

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
/// for every emitting material `j` and multiplies every `T_g` by `e^{−σ_g Δ}`.
#[inline]
pub fn add_segment(ctx: &ViewContext<'_>, scratch: &mut Scratch, q: [f64; 3], delta_um: f64) {
    add_segment_lit(ctx, scratch, delta_um, |light| ctx.light.sample(q, light));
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
