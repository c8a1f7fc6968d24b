//! The illumination phase (SPEC §3.1): light fields by template rays, back sampling, layer
//! interpolation or none.
//!
//! A [`LightField`] stores `L_f` at the points of a [`LightLattice`] (voxel centres, or with
//! `--light-reduce R` every R-th voxel centre) and is sampled trilinearly with clamp to edge.
//! [`LightFields`] is the set of one field per distinct excitation column (SPEC §3.4). A
//! method fills the fields; `--illum none` stores nothing and answers `L0` everywhere.

pub mod back;
pub mod lattice;
pub mod layer;
pub mod template;

use crate::error::RenderError;
use crate::render::coeffs::Coeffs;
use crate::render::counters::Counters;
use crate::render::grid::DensityGrid;
use crate::volume::grid;
use glam::DVec3;

/// How light fields are computed (`--illum`).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default)]
pub enum IllumMethod {
    /// Template rays from the base plane on the principal face (the paper's method).
    #[default]
    Template,
    /// Each layer bilinearly from the previous one (Ebert & Parent); kept to show its blur.
    Layer,
    /// Back sampling towards the light from every light-field point: exact, O(n⁴).
    Back,
    /// `L ≡ L0`.
    None,
}

/// The illumination settings of a render (`--illum`, `--rho`, `--light-reduce`).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct IllumOptions {
    /// The method.
    pub method: IllumMethod,
    /// Hit density: template rays at this many sub-voxel offsets (template only), ≥ 1.
    pub rho: u32,
    /// Light-buffer reduction: a lattice this many times coarser per axis, ≥ 1.
    pub light_reduce: u32,
}

impl Default for IllumOptions {
    fn default() -> Self {
        Self {
            method: IllumMethod::default(),
            rho: 1,
            light_reduce: 1,
        }
    }
}

impl IllumOptions {
    /// Check the options; methods not built yet are a clear error, never a fallback.
    pub fn validate(&self) -> Result<(), RenderError> {
        if self.rho == 0 {
            return Err(RenderError::InvalidOptions(
                "--rho must be at least 1".into(),
            ));
        }
        if self.light_reduce == 0 {
            return Err(RenderError::InvalidOptions(
                "--light-reduce must be at least 1".into(),
            ));
        }
        match self.method {
            IllumMethod::Back | IllumMethod::None => Ok(()),
            IllumMethod::Template => Err(RenderError::InvalidOptions(
                "--illum template is not implemented yet; use --illum back or --illum none".into(),
            )),
            IllumMethod::Layer => Err(RenderError::InvalidOptions(
                "--illum layer is not implemented yet; use --illum back or --illum none".into(),
            )),
        }
    }
}

/// The points a light field is stored at: lattice point `i` (per axis) sits at voxel index
/// coordinate `i·R + (R − 1)/2`, so `R = 1` gives the voxel centres.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct LightLattice {
    /// Points per axis, `ceil(n / R)`.
    pub dims: [usize; 3],
    /// The reduction factor `R` ≥ 1.
    pub reduce: usize,
}

impl LightLattice {
    /// The lattice of reduction `reduce` on a volume of `volume_dims` voxels.
    pub fn new(volume_dims: [usize; 3], reduce: usize) -> Self {
        let r = reduce.max(1);
        Self {
            dims: volume_dims.map(|n| n.div_ceil(r).max(1)),
            reduce: r,
        }
    }

    /// Number of lattice points.
    pub fn len(&self) -> usize {
        self.dims.iter().product()
    }

    /// True when the lattice has no point (never: every axis has at least one).
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// Voxel index coordinates of lattice point `(i, j, k)`.
    #[inline]
    pub fn voxel_coords(&self, i: usize, j: usize, k: usize) -> [f64; 3] {
        let r = self.reduce as f64;
        let off = (r - 1.0) / 2.0;
        [i as f64 * r + off, j as f64 * r + off, k as f64 * r + off]
    }

    /// Lattice coordinates of voxel index coordinates `q`.
    #[inline]
    pub fn lattice_coords(&self, q: [f64; 3]) -> [f64; 3] {
        let r = self.reduce as f64;
        let off = (r - 1.0) / 2.0;
        q.map(|x| (x - off) / r)
    }
}

/// One light field `L_f` on a lattice, x fastest.
#[derive(Clone, Debug, PartialEq)]
pub struct LightField {
    /// `L_f` at each lattice point.
    pub values: Vec<f32>,
}

/// The light fields of a scene: one per distinct excitation column, or none at all for
/// `--illum none` (then `L ≡ L0`).
#[derive(Clone, Debug, PartialEq)]
pub struct LightFields {
    /// The method that filled them.
    pub method: IllumMethod,
    /// Where the values sit.
    pub lattice: LightLattice,
    /// One per light group; empty for `IllumMethod::None`.
    pub fields: Vec<LightField>,
    /// `L0`.
    pub l0: f64,
    /// Number of light groups (the length of what `sample` writes).
    pub groups: usize,
    /// Unit light direction `ℓ` (volume frame).
    pub direction: DVec3,
}

impl LightFields {
    /// Compute the light fields of `coeffs` on `grid` with `options` (SPEC §3.1).
    pub fn build(
        grid: &DensityGrid,
        coeffs: &Coeffs,
        direction: DVec3,
        l0: f64,
        options: &IllumOptions,
        counters: &Counters,
    ) -> Result<Self, RenderError> {
        options.validate()?;
        let lattice = LightLattice::new(grid.dims, options.light_reduce as usize);
        let fields = match options.method {
            IllumMethod::None => Vec::new(),
            IllumMethod::Back => back::build(grid, coeffs, direction, l0, &lattice, counters),
            IllumMethod::Template | IllumMethod::Layer => unreachable_method(options.method)?,
        };
        Ok(Self {
            method: options.method,
            lattice,
            fields,
            l0,
            groups: coeffs.fields,
            direction,
        })
    }

    /// `L_f` at voxel index coordinates `q` for every field `f`, into `out` (trilinear on
    /// the lattice, clamp to edge); `L0` for `--illum none`.
    #[inline]
    pub fn sample(&self, q: [f64; 3], out: &mut [f64]) {
        if self.fields.is_empty() {
            out.iter_mut().for_each(|l| *l = self.l0);
            return;
        }
        let c = self.lattice.lattice_coords(q);
        let [nx, ny, _] = self.lattice.dims;
        for (l, field) in out.iter_mut().zip(&self.fields) {
            *l = grid::trilinear(c, self.lattice.dims, |i, j, k| {
                f64::from(field.values[(k * ny + j) * nx + i])
            });
        }
    }
}

/// The error for a method dispatched before its implementation exists.
fn unreachable_method(method: IllumMethod) -> Result<Vec<LightField>, RenderError> {
    Err(RenderError::InvalidOptions(format!(
        "--illum {method:?} is not implemented yet"
    )))
}

/// Optical depth `τ_f = ∫ σ^ex_f` along `x(s) = start + s·dir` for `s ∈ [0, length]` (index
/// coordinates are taken from µm volume positions), midpoint rule with `ceil(length/step)`
/// equal segments, added into `tau`. Returns the number of samples taken.
///
/// SPEC §3.1: `∫_0^∞ σ^ex_j(x − s·ℓ) ds` with `dir = −ℓ`; outside the box `σ = 0`, so the
/// integral ends at the box face (`length`).
#[expect(clippy::too_many_arguments)] // The march's inputs, each needed.
pub fn optical_depth(
    grid: &DensityGrid,
    coeffs: &Coeffs,
    start_um: DVec3,
    dir: DVec3,
    length_um: f64,
    step_um: f64,
    sample: &mut crate::render::grid::DensitySample,
    sigma: &mut [f64],
    tau: &mut [f64],
) -> u64 {
    if length_um <= 0.0 || step_um <= 0.0 {
        return 0;
    }
    let n = (length_um / step_um).ceil().max(1.0);
    let delta = length_um / n;
    let count = n as u64;
    for i in 0..count {
        let s = (i as f64 + 0.5) * delta;
        let p = start_um + dir * s;
        let q = grid::index_coords(p.to_array(), grid.spacing_um);
        grid.sample_trilinear(q, sample);
        coeffs.sigma_ex(grid, sample, sigma);
        for (t, &sg) in tau.iter_mut().zip(sigma.iter()) {
            *t += sg * delta;
        }
    }
    count
}

/// The distance from `p_um` (volume frame, inside or outside the box) along `dir` to where the
/// line leaves the box, and where it enters (`(s_in, s_out)`, `s_in ≥ 0`), or `None`.
pub fn box_span(p_um: DVec3, dir: DVec3, extent_um: [f64; 3]) -> Option<(f64, f64)> {
    let half = DVec3::from(extent_um) * 0.5;
    let ray = crate::scene::Ray {
        origin_in_world: p_um - half,
        dir,
    };
    let (t_in, t_out) = crate::scene::camera::box_interval(&ray, half)?;
    let t_in = t_in.max(0.0);
    (t_out > t_in).then_some((t_in, t_out))
}
