//! The viewing phase (SPEC §3.3), driven from the screen: any set of pixels.
//!
//! Every mode cuts a view ray into segments whose densities are taken as constant and
//! integrates them exactly; the modes differ only in where they sample. `template`,
//! `nearest`, `bilinear` and `trilinear` run in the `f32` [`kernel`] on the raw values;
//! `reference` (SPEC §5) runs the `f64` [`integrator`]. Labels are nearest-neighbour in
//! every mode.
//!
//! * `template` — "template samples, no interpolation": every ray of a view shares one
//!   template of integer in-plane offsets (`round(m·Δq)` for plane `m`); a ray starts at the
//!   voxel nearest to where it crosses its first voxel-centre plane and follows the template.
//! * `nearest` — the voxel nearest to the ray's own position on each voxel-centre plane.
//! * `bilinear` (the default, the paper's bilinear template viewing) — one sample per
//!   voxel-centre plane perpendicular to the principal axis, bilinear in-plane from 4 voxels,
//!   the light read on the same plane. See [`planes`] for the walk and its segments.
//! * `trilinear` — DDA steps of one finest voxel, trilinear samples ([`trilinear`]).
//! * `reference` — trilinear samples every `0.1·min(s)` µm, no early termination
//!   ([`reference`]). With `--illum back` (SPEC §5's reference) the light of every view
//!   sample is integrated back from that sample point ([`ViewContext::per_point_light`]);
//!   with another `--illum` it is read from that method's light fields, so the image shows
//!   that method's light error alone.

pub mod integrator;
pub mod kernel;
pub mod lanes;
pub mod planes;
pub mod reference;
pub mod table;
pub mod template_cache;
pub mod trilinear;

use crate::illumination::LightFields;
use crate::model::grid::reference_step_um;
use crate::model::{ClearCells, Coeffs, DensityGrid, VolumeBox};
use crate::scene::camera::box_interval;
use crate::scene::{Ray, Table};
use integrator::Scratch;

/// Sampling along view rays (`--interp`).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default)]
pub enum Interp {
    /// Template samples, no interpolation.
    Template,
    /// Nearest neighbour: the template bends when the accumulated difference passes ½.
    Nearest,
    /// Samples on voxel-centre planes perpendicular to the principal axis, bilinear in-plane.
    #[default]
    Bilinear,
    /// Trilinear samples by DDA, one-voxel steps.
    Trilinear,
    /// Trilinear samples every `0.1·min(s)` µm (SPEC §5).
    Reference,
}

impl Interp {
    /// Every mode, cheapest first, in the order `--interp` lists them and the window offers
    /// them.
    pub const ALL: [Self; 5] = [
        Self::Template,
        Self::Nearest,
        Self::Bilinear,
        Self::Trilinear,
        Self::Reference,
    ];

    /// The CLI name.
    pub fn name(self) -> &'static str {
        match self {
            Self::Template => "template",
            Self::Nearest => "nearest",
            Self::Bilinear => "bilinear",
            Self::Trilinear => "trilinear",
            Self::Reference => "reference",
        }
    }
}

/// The bounds adaptive ray termination compares with (see [`integrator`]).
#[derive(Clone, Debug, Default, PartialEq)]
pub struct TerminationBounds {
    /// `(g, B_g)`: what group `g` can still add per unit `T_g`, display units, including the
    /// mirror's second view; groups without self-absorption are absent only when they emit
    /// nothing (an unbounded group has `B_g = ∞`).
    pub emission_bounds: Vec<(usize, f64)>,
    /// What the background and the table can add per unit `T̄`, display units.
    pub background_bound: f64,
}

/// Bounds that never allow adaptive termination: an unbounded background term (what a ray
/// can still add is never below the limit).
pub static NEVER_TERMINATE: TerminationBounds = TerminationBounds {
    emission_bounds: Vec::new(),
    background_bound: f64::INFINITY,
};

/// Everything a view ray needs to read: the prepared model's parts and the scene's constants.
#[derive(Clone, Copy, Debug)]
pub struct ViewContext<'a> {
    /// The densities.
    pub grid: &'a DensityGrid,
    /// The material coefficients.
    pub coeffs: &'a Coeffs,
    /// The light fields; with `per_point_light`, only their light (direction, `L0`) is read.
    pub light: &'a LightFields,
    /// The light of every view sample integrated back from that sample point (SPEC §3.1,
    /// the reference of SPEC §5: `--illum back --interp reference`) instead of read from
    /// `light`'s fields: see [`integrator::add_segment`].
    pub per_point_light: bool,
    /// Where `σ^ex` is exactly 0 (light marches skip it), when known.
    pub clear: Option<&'a ClearCells>,
    /// The volume's box: world and volume frames.
    pub volume_box: VolumeBox,
    /// The table, if any.
    pub table: Option<&'a Table>,
    /// Background colour.
    pub background: [f64; 3],
    /// `exposure`.
    pub exposure: f64,
    /// The sampling mode.
    pub interp: Interp,
    /// Bounds for adaptive termination.
    pub termination: &'a TerminationBounds,
}

/// The result of one view ray.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct RayResult {
    /// `exposure · I`, linear RGB.
    pub rgb: [f64; 3],
    /// Did the ray meet the box or the table?
    pub met: bool,
    /// Density samples taken.
    pub samples: u64,
}

impl ViewContext<'_> {
    /// March `ray` over `span` with the `f64` integrator: the reference's samples, or for
    /// any other mode its trilinear DDA (the fast kernel is what renders those).
    fn march(&self, ray: &Ray, span: (f64, f64), scratch: &mut Scratch) -> u64 {
        match self.interp {
            Interp::Reference => reference::march(self, ray, span, scratch),
            Interp::Template | Interp::Nearest | Interp::Bilinear | Interp::Trilinear => {
                trilinear::march(self, ray, span, scratch)
            }
        }
    }

    /// The step of light marches towards the table: the reference spacing for `reference`,
    /// else one voxel along `ℓ`.
    pub(crate) fn table_light_step_um(&self) -> f64 {
        match self.interp {
            Interp::Reference => reference_step_um(self.grid.spacing_um),
            _ => trilinear::one_voxel_step_um(self.grid.spacing_um, self.light.direction),
        }
    }

    /// SPEC §3.3 + §3.5 for one view ray with the `f64` integrator (the reference's path;
    /// the renderer traces every other mode with [`kernel::Kernel::trace`]): the volume, then
    /// the table (with its mirror's second view) or the background attenuated by `T̄`;
    /// everything times `exposure`.
    pub fn trace(&self, ray: &Ray, scratch: &mut Scratch) -> RayResult {
        scratch.state.reset();
        scratch.light_samples = 0;
        let mut result = RayResult::default();
        // 1. Through the volume.
        if let Some(span) = box_interval(ray, self.volume_box.half_extent_um) {
            result.met = true;
            result.samples += self.march(ray, span, scratch);
        }
        let direct = scratch.state.radiance;
        let t_bar = scratch.state.mean_transmission(self);
        let mut rgb = direct;
        // 2. The table, or the background.
        match self
            .table
            .and_then(|t| table::hit(t, ray, self.volume_box.half_extent_um).map(|h| (t, h)))
        {
            Some((tbl, (_, p))) => {
                result.met = true;
                let (l_bar, n) = table::mean_light(self, p, self.table_light_step_um(), scratch);
                result.samples += n;
                for (c, albedo) in rgb.iter_mut().zip(tbl.albedo) {
                    *c += albedo * l_bar * t_bar;
                }
                if tbl.mirror > 0.0 {
                    // The second view: the reflected ray, with the accumulated transmissions,
                    // through the volume again and on to the background.
                    let reflected = table::reflect(ray, p);
                    if let Some((a, b)) = box_interval(&reflected, self.volume_box.half_extent_um) {
                        let span = (a.max(0.0), b);
                        if span.1 > span.0 {
                            result.samples += self.march(&reflected, span, scratch);
                        }
                    }
                    let t_bar2 = scratch.state.mean_transmission(self);
                    let seen = scratch.state.radiance;
                    for (c, out) in rgb.iter_mut().enumerate() {
                        *out += tbl.mirror * (seen[c] - direct[c] + self.background[c] * t_bar2);
                    }
                }
            }
            None => {
                for (c, bg) in rgb.iter_mut().zip(self.background) {
                    *c += bg * t_bar;
                }
            }
        }
        result.samples += scratch.light_samples;
        result.rgb = rgb.map(|x| x * self.exposure);
        result
    }

    /// Is `L ≡ L0` everywhere? With `--illum none` (no light fields), unless the light is
    /// integrated per point.
    pub fn uniform_light(&self) -> bool {
        !self.per_point_light && self.light.fields.is_empty()
    }
}

/// The termination bounds of a scene (see [`integrator`]): `B_g = (1 + mirror) · exposure ·
/// L0 · max_j(max_c color_jc·η_j) / min_j α^em[j][g]` over the emitters `j` of group `g`,
/// and `T̄`'s bound `exposure · (max albedo · L0 + (1 + mirror) · max background)`.
pub fn termination_bounds(
    coeffs: &Coeffs,
    l0: f64,
    table: Option<&Table>,
    background: [f64; 3],
    exposure: f64,
) -> TerminationBounds {
    let mirror = table.map_or(0.0, |t| t.mirror);
    let scale = (1.0 + mirror) * exposure.abs() * l0.abs();
    let mut emission_bounds = Vec::new();
    for &g in &coeffs.emitting_groups {
        let mut max_emit: f64 = 0.0;
        let mut min_self: f64 = f64::INFINITY;
        for (j, e) in coeffs.emit.iter().enumerate() {
            if let Some(e) = e
                && e.group == g
            {
                max_emit = max_emit.max(e.rgb.iter().copied().fold(0.0, f64::max));
                min_self = min_self.min(coeffs.em[j * coeffs.groups + g]);
            }
        }
        let bound = if min_self > 0.0 {
            scale * max_emit / min_self
        } else {
            f64::INFINITY
        };
        emission_bounds.push((g, bound));
    }
    let max_bg = background.iter().copied().fold(0.0, f64::max);
    let max_albedo = table.map_or(0.0, |t| t.albedo.iter().copied().fold(0.0, f64::max));
    TerminationBounds {
        emission_bounds,
        background_bound: exposure.abs() * (max_albedo * l0.abs() + (1.0 + mirror) * max_bg),
    }
}
