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

use crate::error::IllumError;
use crate::model::{Coeffs, Counters, DensityGrid, DensitySample, IndexBox};
use crate::volume::grid;
use glam::DVec3;
use lattice::{SigmaGrid, SigmaPatch};
use std::sync::Arc;
use template::TemplateIlluminator;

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

impl IllumMethod {
    /// Every method, in the order `--illum` lists them.
    pub const ALL: [Self; 4] = [Self::Template, Self::Layer, Self::Back, Self::None];

    /// The CLI name.
    pub fn name(self) -> &'static str {
        match self {
            Self::Template => "template",
            Self::Layer => "layer",
            Self::Back => "back",
            Self::None => "none",
        }
    }

    /// Does hit density ρ apply? Template rays only.
    pub fn takes_rho(self) -> bool {
        self == Self::Template
    }

    /// Does light-buffer reduction `R` change the light? For the methods that store a lattice
    /// of any reduction: template rays and back sampling (layer needs the full lattice, none
    /// stores nothing).
    pub fn takes_light_reduce(self) -> bool {
        matches!(self, Self::Template | Self::Back)
    }

    /// Must the lattice be the voxel grid (`R = 1`)? Layer interpolation.
    pub fn needs_full_lattice(self) -> bool {
        self == Self::Layer
    }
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
    /// The largest hit density ρ.
    pub const MAX_RHO: u32 = 4096;

    /// These options with `method`, the others kept where `method` allows them: `ρ = 1`
    /// unless it takes ρ, `R = 1` when it needs the full lattice (what the window does when
    /// the method changes). Valid options stay valid.
    pub fn with_method(self, method: IllumMethod) -> Self {
        Self {
            method,
            rho: if method.takes_rho() { self.rho } else { 1 },
            light_reduce: if method.needs_full_lattice() {
                1
            } else {
                self.light_reduce
            },
        }
    }

    /// Check the options: a combination that means nothing is an error naming the option.
    pub fn validate(&self) -> Result<(), IllumError> {
        if self.rho == 0 {
            return Err(IllumError::RhoZero);
        }
        if self.light_reduce == 0 {
            return Err(IllumError::ReduceZero);
        }
        if self.method.needs_full_lattice() && self.light_reduce != 1 {
            return Err(IllumError::LayerReduced);
        }
        if !self.method.takes_rho() && self.rho != 1 {
            return Err(IllumError::RhoWithoutTemplate);
        }
        if self.rho > Self::MAX_RHO {
            return Err(IllumError::RhoTooLarge {
                rho: self.rho,
                max: Self::MAX_RHO,
            });
        }
        Ok(())
    }
}

/// The points a light field is stored at. With light-buffer reduction `R ≥ 1`, lattice point
/// `I` (per axis) sits at voxel index coordinate `q = R·I + (R − 1)/2`, the centre of the
/// voxel block `[R·I, R·I + R)` (voxel centres are integers, SPEC §1; `R = 1`: the voxel
/// centres); `ceil(n_a / R)` points per axis.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct LightLattice {
    /// Points per axis, `ceil(n_a / R)`.
    pub dims: [usize; 3],
    /// The reduction factor `R ≥ 1`.
    pub reduce: u32,
}

impl LightLattice {
    /// The lattice of reduction `reduce` on a volume of `volume_dims` voxels (a reduction of
    /// 0 counts as 1).
    pub fn new(volume_dims: [usize; 3], reduce: u32) -> Self {
        let r = reduce.max(1);
        Self {
            dims: volume_dims.map(|n| n.div_ceil(r as usize)),
            reduce: r,
        }
    }

    /// Number of lattice points.
    pub fn len(&self) -> usize {
        self.dims.iter().product()
    }

    /// True when the lattice has no point (only on an empty volume).
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// Voxel index coordinates of lattice point `p`: `q = R·I + (R−1)/2`.
    #[inline]
    pub fn index_coords_of(&self, p: [usize; 3]) -> [f64; 3] {
        let r = f64::from(self.reduce.max(1));
        let half = (r - 1.0) / 2.0;
        p.map(|i| r * i as f64 + half)
    }

    /// Lattice coordinates (point `I` on integers) of voxel index coordinates `q`:
    /// `c = (q − (R−1)/2) / R`.
    #[inline]
    pub fn lattice_coords(&self, q: [f64; 3]) -> [f64; 3] {
        let r = f64::from(self.reduce.max(1));
        let half = (r - 1.0) / 2.0;
        q.map(|qa| (qa - half) / r)
    }
}

/// One light field `L_f`: its value (absolute, `L0` included) at each point of its lattice,
/// x fastest then y then z.
#[derive(Clone, Debug, PartialEq)]
pub struct LightField {
    /// Where the values sit.
    pub lattice: LightLattice,
    /// `L_f` at each lattice point.
    pub values: Vec<f32>,
}

impl LightField {
    /// `L` at lattice point `p`; 0 outside the lattice.
    #[inline]
    pub fn value(&self, p: [usize; 3]) -> f32 {
        let dims = self.lattice.dims;
        if (0..3).any(|a| p[a] >= dims[a]) {
            return 0.0;
        }
        let idx = p[0] + dims[0] * (p[1] + dims[1] * p[2]);
        self.values.get(idx).copied().unwrap_or(0.0)
    }

    /// Trilinear interpolation at voxel index coordinates `q`, clamped to the lattice (clamp
    /// to edge). An empty lattice gives 0; a NaN coordinate is treated like the lattice's
    /// first point.
    pub fn sample(&self, q: [f64; 3]) -> f32 {
        let dims = self.lattice.dims;
        if dims.contains(&0) {
            return 0.0;
        }
        let c = self
            .lattice
            .lattice_coords(q)
            .map(|x| if x.is_nan() { 0.0 } else { x });
        grid::trilinear(c, dims, |x, y, z| f64::from(self.value([x, y, z]))) as f32
    }
}

impl Drop for LightField {
    fn drop(&mut self) {
        spare::give_back(std::mem::take(&mut self.values));
    }
}

/// Spare light-field buffers. A probe move copies the light fields and retraces a few rays
/// into the copy while the old fields are still shown; when the old model goes, its fields'
/// buffers wait here for the next move's copy. Writing into memory that is already mapped
/// takes a third of the time of a fresh allocation, whose every 4 KiB page faults (measured:
/// 11 vs 35 ms for a 67 MB field). At most [`spare::MAX_SPARE`] buffers, all of the size of
/// the last one asked for, are kept.
mod spare {
    use std::sync::{Mutex, PoisonError};

    /// Buffers smaller than this (in values) are freed as usual: faulting them is cheap.
    const MIN_VALUES: usize = 1 << 20;
    /// Buffers kept at most: enough for the light fields of a scene with two.
    pub(super) const MAX_SPARE: usize = 2;

    static SPARE: Mutex<Vec<Vec<f32>>> = Mutex::new(Vec::new());

    /// Keep `v` for a later copy, if it is large.
    pub(super) fn give_back(v: Vec<f32>) {
        if v.capacity() >= MIN_VALUES {
            keep(&mut SPARE.lock().unwrap_or_else(PoisonError::into_inner), v);
        }
    }

    /// A copy of `src`, in a spare buffer of its size when there is one. Spares of another
    /// size (a lattice of another shape: a new volume or reduction) are dropped.
    pub(super) fn copy_of(src: &[f32]) -> Vec<f32> {
        if src.len() < MIN_VALUES {
            return src.to_vec();
        }
        let reused = take_fitting(
            &mut SPARE.lock().unwrap_or_else(PoisonError::into_inner),
            src.len(),
        );
        match reused {
            Some(mut v) => {
                v.clear();
                v.extend_from_slice(src);
                v
            }
            None => src.to_vec(),
        }
    }

    /// Add `v` to `spare`, the oldest going when there are [`MAX_SPARE`].
    fn keep(spare: &mut Vec<Vec<f32>>, v: Vec<f32>) {
        if spare.len() >= MAX_SPARE {
            spare.remove(0);
        }
        spare.push(v);
    }

    /// A buffer of `spare` that holds `len` values without wasting as much again, after
    /// dropping those that do not fit.
    fn take_fitting(spare: &mut Vec<Vec<f32>>, len: usize) -> Option<Vec<f32>> {
        spare.retain(|v| v.capacity() >= len && v.capacity() - len < MIN_VALUES);
        spare.pop()
    }

    #[cfg(test)]
    mod tests {
        use super::{MAX_SPARE, MIN_VALUES, copy_of, keep, take_fitting};

        #[test]
        fn spares_are_bounded_and_only_fitting_ones_are_reused() {
            let mut spare = Vec::new();
            for _ in 0..3 {
                keep(&mut spare, vec![7.0; MIN_VALUES + 5]);
                keep(&mut spare, vec![1.0; 4 * MIN_VALUES]);
            }
            assert_eq!(spare.len(), MAX_SPARE);
            let reused = take_fitting(&mut spare, MIN_VALUES + 5).expect("a fitting spare");
            assert!(reused.capacity() >= MIN_VALUES + 5);
            assert!(
                spare.is_empty(),
                "the 4M-value spare does not fit and is dropped"
            );
            assert!(take_fitting(&mut spare, 10).is_none());
            let src: Vec<f32> = (0..MIN_VALUES + 5).map(|i| i as f32).collect();
            assert_eq!(copy_of(&src), src);
            assert_eq!(copy_of(&src[..10]), src[..10]);
        }
    }
}

/// What template-ray illumination keeps for selective re-illumination: the illuminator
/// (templates, entry/exit indices) and the σ^ex grid of each field of the grid the fields were
/// first built on. Probe moves since share both; they only patch σ where it changed, while
/// retracing (see [`LightFields::reilluminate`]), so a move copies no σ grid.
#[derive(Debug)]
pub struct TemplateState {
    illuminator: Arc<TemplateIlluminator>,
    /// `σ^ex_f` at every voxel centre of the first grid, one grid per light field.
    sigma: Arc<Vec<Vec<f32>>>,
    /// The probe's voxel box in that grid: besides the boxes a move reports, the one place
    /// where a later grid's σ can differ from `sigma`.
    base_probe: Option<IndexBox>,
}

/// The light fields of a scene: one per distinct excitation column, or none at all for
/// `--illum none` (then `L ≡ L0`).
#[derive(Clone, Debug)]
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
    /// Template illumination's state, for selective re-illumination.
    pub template: Option<Arc<TemplateState>>,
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
    ) -> Result<Self, IllumError> {
        Self::build_reusing(grid, coeffs, direction, l0, options, counters, None)
    }

    /// [`Self::build`], taking the σ^ex grids from the template state of earlier fields
    /// `sigma_of` when the caller knows they were computed on this grid's densities with these
    /// excitation columns (only the light direction, intensity or illumination options
    /// changed): σ does not depend on the light, so a light edit retraces the rays without
    /// recomputing σ at every voxel (the probe's blocks are patched, as in
    /// [`Self::reilluminate`]).
    pub fn build_reusing(
        grid: &DensityGrid,
        coeffs: &Coeffs,
        direction: DVec3,
        l0: f64,
        options: &IllumOptions,
        counters: &Counters,
        sigma_of: Option<&TemplateState>,
    ) -> Result<Self, IllumError> {
        options.validate()?;
        let lattice = LightLattice::new(grid.dims, options.light_reduce);
        let mut template_state = None;
        let fields = match options.method {
            IllumMethod::None => Vec::new(),
            IllumMethod::Back => back::build(grid, coeffs, direction, l0, &lattice, counters),
            IllumMethod::Layer => sigma_grids(grid, coeffs)
                .iter()
                .map(|sigma| {
                    let sg = sigma_grid(grid, sigma)?;
                    Ok(layer::layer_illuminate(&sg, direction, l0 as f32, counters))
                })
                .collect::<Result<Vec<_>, IllumError>>()?,
            IllumMethod::Template => {
                let illuminator = TemplateIlluminator::new(
                    grid.dims,
                    grid.spacing_um,
                    direction,
                    options.rho,
                    options.light_reduce,
                )?;
                let sigma = match sigma_of.filter(|s| s.sigma.len() == coeffs.fields) {
                    Some(state) => sigma_patched(grid, coeffs, state),
                    None => Arc::new(sigma_grids(grid, coeffs)),
                };
                let fields = sigma
                    .iter()
                    .map(|s| {
                        let sg = sigma_grid(grid, s)?;
                        Ok(illuminator.illuminate(&sg, l0 as f32, counters))
                    })
                    .collect::<Result<Vec<_>, IllumError>>()?;
                template_state = Some(Arc::new(TemplateState {
                    illuminator: Arc::new(illuminator),
                    sigma,
                    base_probe: grid.probe.as_ref().map(|p| p.bounds),
                }));
                fields
            }
        };
        Ok(Self {
            method: options.method,
            lattice,
            fields,
            l0,
            groups: coeffs.fields,
            direction,
            template: template_state,
        })
    }

    /// Selective re-illumination (the paper's, exact): the densities changed only inside
    /// `blocks` (the probe's old and new blocks) of `grid`; retrace only the template rays
    /// through them, reusing their entry/exit indices. Equal bit for bit to [`Self::build`]
    /// on the new grid. `None` when these fields were not made by template rays (then the
    /// caller rebuilds them).
    pub fn reilluminate(
        &self,
        grid: &DensityGrid,
        coeffs: &Coeffs,
        blocks: &[IndexBox],
        counters: &Counters,
    ) -> Option<Self> {
        let state = self.template.as_ref()?;
        if self.method != IllumMethod::Template || state.sigma.len() != self.fields.len() {
            return None;
        }
        let boxes: Vec<IndexBox> = blocks.iter().filter(|b| !b.is_empty()).copied().collect();
        // 1. σ^ex of `grid` where it may differ from the kept σ: the blocks of this move and
        // the probe's block at the first build (the grids of a chain of probe moves differ
        // from the first one only there).
        let mut dirty = boxes.clone();
        dirty.extend(state.base_probe);
        let patches = sigma_patches(grid, coeffs, &dirty);
        // 2. Retrace the rays through the blocks, field by field, reading the kept σ patched.
        let mut fields = Vec::with_capacity(self.fields.len());
        for ((old, s), patches) in self.fields.iter().zip(state.sigma.iter()).zip(&patches) {
            let sg = sigma_grid(grid, s).ok()?;
            let mut field = LightField {
                lattice: self.lattice,
                values: spare::copy_of(&old.values),
            };
            state.illuminator.reilluminate_patched(
                &sg,
                patches,
                self.l0 as f32,
                &boxes,
                &mut field,
                counters,
            );
            fields.push(field);
        }
        Counters::add(&counters.light_fields_built, fields.len() as u64);
        Some(Self {
            method: self.method,
            lattice: self.lattice,
            fields,
            l0: self.l0,
            groups: self.groups,
            direction: self.direction,
            template: Some(Arc::clone(state)),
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

/// `sigma`, one σ^ex value per voxel of `grid` (from [`sigma_grids`] or [`sigma_patched`]),
/// as the illuminators read it. Its length is ours to keep (an invariant, not an error); the
/// voxel size is the volume's, and one the illuminators cannot use is refused.
fn sigma_grid<'a>(grid: &DensityGrid, sigma: &'a [f32]) -> Result<SigmaGrid<'a>, IllumError> {
    debug_assert_eq!(sigma.len(), grid.dims.iter().product::<usize>());
    SigmaGrid::new(grid.dims, grid.spacing_um, sigma)
}

/// The σ^ex grids of `grid` from those kept in `state` (computed on a grid that differs from
/// `grid` at most in the probe's blocks, then and now): shared when there is no probe, else
/// copied with the two blocks recomputed.
fn sigma_patched(grid: &DensityGrid, coeffs: &Coeffs, state: &TemplateState) -> Arc<Vec<Vec<f32>>> {
    let mut dirty: Vec<IndexBox> = state.base_probe.into_iter().collect();
    dirty.extend(grid.probe.as_ref().map(|p| p.bounds));
    dirty.retain(|b| !b.is_empty());
    if dirty.is_empty() {
        return Arc::clone(&state.sigma);
    }
    let patches = sigma_patches(grid, coeffs, &dirty);
    Arc::new(
        state
            .sigma
            .iter()
            .zip(&patches)
            .map(|(s, patches)| SigmaPatch::patched_copy(s, grid.dims, patches))
            .collect(),
    )
}

/// `σ^ex_f` at every voxel centre for every light field `f` (SPEC §3.1:
/// `σ^ex_f = Σ_k α^ex_{k,f} ρ_k`, the densities at the centre itself, so no interpolation).
fn sigma_grids(grid: &DensityGrid, coeffs: &Coeffs) -> Vec<Vec<f32>> {
    use rayon::prelude::*;
    let [nx, ny, nz] = grid.dims;
    let fields = coeffs.fields;
    let slice = nx * ny;
    let mut sigma: Vec<Vec<f32>> = (0..fields).map(|_| vec![0.0_f32; slice * nz]).collect();
    if slice == 0 {
        return sigma;
    }
    // Slice k of every field's grid, filled in parallel straight in place (no temporary).
    let mut slices: Vec<Vec<&mut [f32]>> = (0..nz).map(|_| Vec::with_capacity(fields)).collect();
    for field in &mut sigma {
        for (k, chunk) in field.chunks_exact_mut(slice).enumerate() {
            slices[k].push(chunk);
        }
    }
    slices.into_par_iter().enumerate().for_each(|(k, mut out)| {
        sigma_in_slice(grid, coeffs, k, 0..ny, 0..nx, |i, j, s| {
            for (field, &x) in out.iter_mut().zip(s) {
                field[j * nx + i] = x as f32;
            }
        });
    });
    sigma
}

/// `σ^ex_f` of every field at the voxels `(i, j, k)` of slice `k`, `j` in `ys`, `i` in `xs`
/// (x fastest), handed to `emit(i, j, σ)`.
fn sigma_in_slice(
    grid: &DensityGrid,
    coeffs: &Coeffs,
    k: usize,
    ys: std::ops::Range<usize>,
    xs: std::ops::Range<usize>,
    mut emit: impl FnMut(usize, usize, &[f64]),
) {
    let mut sample = DensitySample::for_grid(grid);
    let mut s = vec![0.0; coeffs.fields];
    for j in ys {
        for i in xs.clone() {
            grid.sample_voxel(i, j, k, &mut sample);
            coeffs.sigma_ex(grid, &sample, &mut s);
            emit(i, j, &s);
        }
    }
}

/// `σ^ex_f` at the voxel centres of `b` (inside the grid), all fields of a voxel together,
/// x fastest (parallel over z-slices).
fn sigma_of_box(grid: &DensityGrid, coeffs: &Coeffs, b: IndexBox) -> Vec<f32> {
    use rayon::prelude::*;
    let fields = coeffs.fields;
    if b.is_empty() || fields == 0 {
        return Vec::new();
    }
    let [x0, y0, z0] = b.lo;
    let [x1, y1, z1] = b.hi;
    let slice_len = (x1 - x0) * (y1 - y0) * fields;
    (z0..z1)
        .into_par_iter()
        .flat_map_iter(|k| {
            let mut out = Vec::with_capacity(slice_len);
            sigma_in_slice(grid, coeffs, k, y0..y1, x0..x1, |_, _, s| {
                out.extend(s.iter().map(|&x| x as f32));
            });
            out
        })
        .collect()
}

/// Per light field, the σ^ex of `grid` inside each of `boxes`, as patches.
fn sigma_patches(grid: &DensityGrid, coeffs: &Coeffs, boxes: &[IndexBox]) -> Vec<Vec<SigmaPatch>> {
    let fields = coeffs.fields;
    let mut out: Vec<Vec<SigmaPatch>> = vec![Vec::with_capacity(boxes.len()); fields];
    for b in boxes {
        let b = b.clamped(grid.dims);
        if b.is_empty() {
            continue;
        }
        let values = sigma_of_box(grid, coeffs, b);
        for (f, patches) in out.iter_mut().enumerate() {
            patches.push(SigmaPatch {
                bounds: b,
                values: values.iter().skip(f).step_by(fields).copied().collect(),
            });
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn lattice_sample_interpolates_and_clamps() {
        let lat = LightField {
            lattice: LightLattice {
                dims: [2, 1, 1],
                reduce: 2,
            },
            values: vec![1.0, 3.0],
        };
        // Points at q = 0.5 and 2.5.
        assert_eq!(lat.sample([0.5, 0.0, 0.0]), 1.0);
        assert_eq!(lat.sample([1.5, 0.0, 0.0]), 2.0);
        assert_eq!(lat.sample([-3.0, 0.0, 0.0]), 1.0);
        assert_eq!(lat.sample([9.0, 0.0, 0.0]), 3.0);
        assert_eq!(lat.lattice.index_coords_of([1, 0, 0]), [2.5, 0.5, 0.5]);
    }
}
