//! The illumination phase (SPEC §3.1): light fields by template rays, back sampling, layer
//! interpolation or none.
//!
//! A [`LightField`] stores `L_f` at the points of a [`LightLattice`] (voxel centres, or with
//! `--light-reduce R` every R-th voxel centre), as `L/L0` in 16 bits, and is sampled
//! trilinearly with clamp to edge.
//! [`LightFields`] is the set of one field per distinct excitation column (SPEC §3.4). A
//! method fills the fields; `--illum none` stores nothing and answers `L0` everywhere.

pub mod back;
pub mod lattice;
pub mod layer;
pub mod sigma;
pub mod template;

use crate::error::IllumError;
use crate::memory::{MemoryError, try_collect, try_zeroed_vec};
use crate::model::{Coeffs, Counters, DensityGrid, IndexBox, SigmaMeans};
use crate::volume::grid;
use glam::DVec3;
use lattice::SigmaGrid;
use sigma::{GridSigmaFn, SigmaSource, with_grid_sigma};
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

/// One light field `L_f` at each point of its lattice, x fastest then y then z, stored as
/// `v = round(65535·L/L0)` in 16 bits: `L = L0·v/65535` (a step of `1.5·10⁻⁵ L0`, far below
/// what the error budgets allow; half the memory of `f32`). A field whose `L0` is 0 is all 0.
///
/// Back sampling (the reference's light, SPEC §5) also keeps `L` itself in `f32`
/// ([`Self::exact`]): the ground truth is not quantised. Everything that reads `L` in `f32`
/// or `f64` ([`Self::get`], [`Self::sample`], [`LightFields::sample`]: the reference's path)
/// reads it when present; the fast viewing kernel reads the 16-bit values of every method.
#[derive(Clone, Debug, PartialEq)]
pub struct LightField {
    /// Where the values sit.
    pub lattice: LightLattice,
    /// `L0`, what a stored 65535 stands for.
    pub l0: f32,
    /// `v = round(65535·L/L0)` at each lattice point.
    pub values: Vec<u16>,
    /// `L` at each lattice point in `f32`, kept by back sampling only (`None` otherwise).
    pub exact: Option<Vec<f32>>,
}

/// The stored value of `L/L0 = ratio` with `unit` = [`LightField::unit`]: rounded to the
/// nearest step of 1/65535 (saturating at 65535; 0 when `unit` is 0).
#[inline(always)]
pub fn quantise(ratio: f64, unit: f64) -> u16 {
    (ratio * unit + 0.5) as u16
}

impl LightField {
    /// The largest stored value, `L = L0`.
    pub const FULL: u16 = u16::MAX;

    /// What [`quantise`] multiplies `L/L0` by for a field of `L0 = l0`: 65535, or 0 when
    /// `l0` is not positive (the field is then all 0).
    #[inline]
    pub fn unit(l0: f32) -> f64 {
        if l0 > 0.0 { f64::from(Self::FULL) } else { 0.0 }
    }

    /// A field of `L ≡ 0` on `lattice`.
    pub fn dark(lattice: LightLattice, l0: f32) -> Result<Self, MemoryError> {
        let values = try_zeroed_vec(lattice.len(), "a light field")?;
        Ok(Self::quantised(lattice, l0, values))
    }

    /// The field of the stored values `values` (x fastest), no `f32` copy.
    pub fn quantised(lattice: LightLattice, l0: f32, values: Vec<u16>) -> Self {
        Self {
            lattice,
            l0,
            values,
            exact: None,
        }
    }

    /// The field of `L` = `light` (x fastest), kept in `f32` beside its stored values (what
    /// back sampling makes, see [`Self::exact`]).
    pub fn exact(lattice: LightLattice, l0: f32, light: Vec<f32>) -> Result<Self, MemoryError> {
        let unit = Self::unit(l0);
        let l0_f64 = f64::from(l0);
        let stored = light.iter().map(|&l| {
            if unit > 0.0 {
                quantise(f64::from(l) / l0_f64, unit)
            } else {
                0
            }
        });
        let values = try_collect(light.len(), stored, "a light field")?;
        Ok(Self {
            lattice,
            l0,
            values,
            exact: Some(light),
        })
    }

    /// The field of the ratios `L/L0` (x fastest), quantised.
    pub fn from_ratios(
        lattice: LightLattice,
        l0: f32,
        ratios: impl IntoIterator<Item = f64>,
    ) -> Result<Self, MemoryError> {
        let unit = Self::unit(l0);
        let stored = ratios.into_iter().map(|r| quantise(r, unit));
        let values = try_collect(lattice.len(), stored, "a light field")?;
        Ok(Self::quantised(lattice, l0, values))
    }

    /// A copy, or an error instead of an abort when the memory is not there.
    pub fn try_clone(&self) -> Result<Self, MemoryError> {
        let what = "a copy of a light field";
        let exact = match &self.exact {
            Some(e) => Some(try_collect(e.len(), e.iter().copied(), what)?),
            None => None,
        };
        Ok(Self {
            lattice: self.lattice,
            l0: self.l0,
            values: try_collect(self.values.len(), self.values.iter().copied(), what)?,
            exact,
        })
    }

    /// `L0/65535`: `L` of a stored value `v` is `v` times this.
    #[inline]
    pub fn scale(&self) -> f32 {
        self.l0 / f32::from(Self::FULL)
    }

    /// `L0/65535` in `f64`.
    #[inline]
    pub fn scale_f64(&self) -> f64 {
        f64::from(self.l0) / f64::from(Self::FULL)
    }

    /// `L` at linear index `idx` (x fastest): the `f32` value when kept, else the stored
    /// one's; 0 past the end.
    #[inline]
    pub fn get(&self, idx: usize) -> f32 {
        match &self.exact {
            Some(exact) => exact.get(idx).copied().unwrap_or(0.0),
            None => self
                .values
                .get(idx)
                .map_or(0.0, |&v| f32::from(v) * self.scale()),
        }
    }

    /// `L` at linear index `idx` in `f64` (as [`Self::get`]); 0 past the end.
    #[inline]
    pub fn get_f64(&self, idx: usize) -> f64 {
        match &self.exact {
            Some(exact) => exact.get(idx).copied().map_or(0.0, f64::from),
            None => self
                .values
                .get(idx)
                .map_or(0.0, |&v| f64::from(v) * self.scale_f64()),
        }
    }

    /// Do the two fields hold the same light at linear indices `range` (stored values, and
    /// the `f32` values where either keeps them, bit for bit)? Ranges past either end
    /// compare as different.
    pub fn same_in(&self, other: &Self, range: std::ops::Range<usize>) -> bool {
        let (Some(a), Some(b)) = (
            self.values.get(range.clone()),
            other.values.get(range.clone()),
        ) else {
            return false;
        };
        if a != b {
            return false;
        }
        match (&self.exact, &other.exact) {
            (None, None) => true,
            (Some(a), Some(b)) => match (a.get(range.clone()), b.get(range)) {
                (Some(a), Some(b)) => {
                    let a: &[u32] = bytemuck::cast_slice(a);
                    let b: &[u32] = bytemuck::cast_slice(b);
                    a == b
                }
                _ => false,
            },
            _ => false,
        }
    }

    /// `L` at lattice point `p`; 0 outside the lattice.
    #[inline]
    pub fn value(&self, p: [usize; 3]) -> f32 {
        let dims = self.lattice.dims;
        if (0..3).any(|a| p[a] >= dims[a]) {
            return 0.0;
        }
        self.get(p[0] + dims[0] * (p[1] + dims[1] * p[2]))
    }

    /// `L` at every lattice point, x fastest (for tests and tools; the renderer reads the
    /// stored values).
    pub fn to_f32(&self) -> Vec<f32> {
        if let Some(exact) = &self.exact {
            return exact.clone();
        }
        let scale = self.scale();
        self.values.iter().map(|&v| f32::from(v) * scale).collect()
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
        let [nx, ny, _] = dims;
        if let Some(exact) = &self.exact {
            return grid::trilinear(c, dims, |x, y, z| {
                f64::from(exact.get((z * ny + y) * nx + x).copied().unwrap_or(0.0))
            }) as f32;
        }
        let v = grid::trilinear(c, dims, |x, y, z| {
            f64::from(self.values.get((z * ny + y) * nx + x).copied().unwrap_or(0))
        });
        (v * self.scale_f64()) as f32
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
/// 11 vs 35 ms for a 67 MB field of `f32`). At most [`spare::MAX_SPARE`] buffers, all of the size of
/// the last one asked for, are kept, and only once a copy has been asked for: a session
/// that never moves a probe holds no spare. A fresh build of light fields frees them first:
/// beside the fields on screen and the new ones they would only raise the peak memory.
mod spare {
    use crate::memory::{MemoryError, try_collect};
    use std::sync::atomic::{AtomicBool, Ordering};
    use std::sync::{Mutex, PoisonError};

    /// Set by the first [`copy_of`]: from then on dropped buffers are kept.
    static WANTED: AtomicBool = AtomicBool::new(false);

    /// Buffers smaller than this (in values) are freed as usual: faulting them is cheap.
    const MIN_VALUES: usize = 1 << 20;
    /// Buffers kept at most: enough for the light fields of a scene with two.
    pub(super) const MAX_SPARE: usize = 2;

    static SPARE: Mutex<Vec<Vec<u16>>> = Mutex::new(Vec::new());

    /// Keep `v` for a later copy, if it is large.
    pub(super) fn give_back(v: Vec<u16>) {
        if worth_keeping(&v, WANTED.load(Ordering::Relaxed)) {
            keep(&mut SPARE.lock().unwrap_or_else(PoisonError::into_inner), v);
        }
    }

    /// Frees every spare (a fresh build of light fields is under way).
    pub(super) fn release() {
        let freed = std::mem::take(&mut *SPARE.lock().unwrap_or_else(PoisonError::into_inner));
        drop(freed);
    }

    /// Is the dropped buffer `v` kept, when a copy has (`wanted`) or has not been asked for?
    fn worth_keeping(v: &[u16], wanted: bool) -> bool {
        wanted && v.len() >= MIN_VALUES
    }

    /// A copy of `src`, in a spare buffer of its size when there is one. Spares of another
    /// size (a lattice of another shape: a new volume or reduction) are dropped.
    pub(super) fn copy_of(src: &[u16]) -> Result<Vec<u16>, MemoryError> {
        WANTED.store(true, Ordering::Relaxed);
        let reused = (src.len() >= MIN_VALUES)
            .then(|| {
                take_fitting(
                    &mut SPARE.lock().unwrap_or_else(PoisonError::into_inner),
                    src.len(),
                )
            })
            .flatten();
        match reused {
            Some(mut v) => {
                v.clear();
                v.extend_from_slice(src);
                Ok(v)
            }
            None => try_collect(src.len(), src.iter().copied(), "a copy of a light field"),
        }
    }

    /// Add `v` to `spare`, the oldest going when there are [`MAX_SPARE`].
    fn keep(spare: &mut Vec<Vec<u16>>, v: Vec<u16>) {
        if spare.len() >= MAX_SPARE {
            spare.remove(0);
        }
        spare.push(v);
    }

    /// A buffer of `spare` that holds `len` values without wasting as much again, after
    /// dropping those that do not fit.
    fn take_fitting(spare: &mut Vec<Vec<u16>>, len: usize) -> Option<Vec<u16>> {
        spare.retain(|v| v.capacity() >= len && v.capacity() - len < MIN_VALUES);
        spare.pop()
    }

    #[cfg(test)]
    mod tests {
        use super::{MAX_SPARE, MIN_VALUES, copy_of, keep, take_fitting, worth_keeping};

        #[test]
        fn only_large_buffers_are_kept_and_only_once_a_copy_was_asked_for() {
            let large = vec![0u16; MIN_VALUES];
            assert!(worth_keeping(&large, true));
            assert!(!worth_keeping(&large, false), "no probe moved yet: freed");
            assert!(
                !worth_keeping(&large[..MIN_VALUES - 1], true),
                "small: freed"
            );
        }

        #[test]
        fn spares_are_bounded_and_only_fitting_ones_are_reused() {
            let mut spare = Vec::new();
            for _ in 0..3 {
                keep(&mut spare, vec![7; MIN_VALUES + 5]);
                keep(&mut spare, vec![1; 4 * MIN_VALUES]);
            }
            assert_eq!(spare.len(), MAX_SPARE);
            let reused = take_fitting(&mut spare, MIN_VALUES + 5).expect("a fitting spare");
            assert!(reused.capacity() >= MIN_VALUES + 5);
            assert!(
                spare.is_empty(),
                "the 4M-value spare does not fit and is dropped"
            );
            assert!(take_fitting(&mut spare, 10).is_none());
            let src: Vec<u16> = (0..MIN_VALUES + 5).map(|i| i as u16).collect();
            assert_eq!(copy_of(&src).unwrap(), src);
            assert_eq!(copy_of(&src[..10]).unwrap(), src[..10]);
        }
    }
}

/// What template-ray illumination keeps for selective re-illumination: the illuminator
/// (templates, entry/exit indices). No σ is kept: a retrace after a probe move reads σ from
/// the new grid where its rays pass.
#[derive(Debug)]
pub struct TemplateState {
    illuminator: Arc<TemplateIlluminator>,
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

/// Template rays over a σ source: every field at once, a reduced lattice's block means
/// kept with the grid (`means`, for `coeffs`' absorption).
struct TemplateRays<'a> {
    illuminator: &'a TemplateIlluminator,
    means: &'a SigmaMeans,
    coeffs: &'a Coeffs,
    l0: f32,
    counters: &'a Counters,
}

impl GridSigmaFn for TemplateRays<'_> {
    type Output = Result<Vec<LightField>, MemoryError>;

    fn call<S: SigmaSource>(self, sigma: &S) -> Self::Output {
        self.illuminator.illuminate_fields_kept(
            sigma,
            self.means,
            self.coeffs,
            self.l0,
            self.counters,
        )
    }
}

/// Selective re-illumination over a σ source.
struct Retrace<'a> {
    illuminator: &'a TemplateIlluminator,
    l0: f32,
    blocks: &'a [IndexBox],
    fields: &'a mut [LightField],
    counters: &'a Counters,
}

impl GridSigmaFn for Retrace<'_> {
    type Output = Result<(), MemoryError>;

    fn call<S: SigmaSource>(self, sigma: &S) -> Self::Output {
        self.illuminator
            .reilluminate_fields(sigma, self.l0, self.blocks, self.fields, self.counters)
            .map(|_| ())
    }
}

/// A stored σ^ex grid per field (what layer interpolation reads).
struct SigmaGrids;

impl GridSigmaFn for SigmaGrids {
    type Output = Result<Vec<Vec<f32>>, MemoryError>;

    fn call<S: SigmaSource>(self, sigma: &S) -> Self::Output {
        sigma_grids(sigma)
    }
}

impl LightFields {
    /// Compute the light fields of `coeffs` on `grid` with `options` (SPEC §3.1). Template
    /// rays read σ^ex from the grid's densities as they go (no σ grid).
    pub fn build(
        grid: &DensityGrid,
        coeffs: &Coeffs,
        direction: DVec3,
        l0: f64,
        options: &IllumOptions,
        counters: &Counters,
    ) -> Result<Self, IllumError> {
        options.validate()?;
        // Fresh fields are about to be allocated beside the ones on screen: the spares would
        // only add to the peak (the next probe move finds the fields this build replaces).
        if options.method != IllumMethod::None {
            spare::release();
        }
        let lattice = LightLattice::new(grid.dims, options.light_reduce);
        let mut template_state = None;
        let fields = match options.method {
            IllumMethod::None => Vec::new(),
            IllumMethod::Back => back::build(grid, coeffs, direction, l0, &lattice, counters)?,
            IllumMethod::Layer => with_grid_sigma(grid, coeffs, SigmaGrids)?
                .iter()
                .map(|sigma| {
                    let sg = SigmaGrid::new(grid.dims, grid.spacing_um, sigma)?;
                    Ok(layer::layer_illuminate(
                        &sg, direction, l0 as f32, counters,
                    )?)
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
                let rays = TemplateRays {
                    illuminator: &illuminator,
                    means: &grid.sigma_means,
                    coeffs,
                    l0: l0 as f32,
                    counters,
                };
                let fields = with_grid_sigma(grid, coeffs, rays)?;
                template_state = Some(Arc::new(TemplateState {
                    illuminator: Arc::new(illuminator),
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
    /// through them, reusing their entry/exit indices and reading σ from `grid`. Equal bit
    /// for bit to [`Self::build`] on the new grid. `None` when these fields were not made by
    /// template rays (then the caller rebuilds them); an error when the copies do not fit
    /// in memory.
    pub fn reilluminate(
        &self,
        grid: &DensityGrid,
        coeffs: &Coeffs,
        blocks: &[IndexBox],
        counters: &Counters,
    ) -> Result<Option<Self>, MemoryError> {
        let Some(state) = self.template.as_ref() else {
            return Ok(None);
        };
        if self.method != IllumMethod::Template || coeffs.fields != self.fields.len() {
            return Ok(None);
        }
        if state.illuminator.volume() != (grid.dims, grid.spacing_um) {
            return Ok(None);
        }
        let boxes: Vec<IndexBox> = blocks.iter().filter(|b| !b.is_empty()).copied().collect();
        // Copies of the fields (into spare buffers), retraced through the blocks.
        let mut fields: Vec<LightField> = self
            .fields
            .iter()
            .map(|old| {
                Ok(LightField {
                    lattice: old.lattice,
                    l0: old.l0,
                    values: spare::copy_of(&old.values)?,
                    exact: old.exact.clone(),
                })
            })
            .collect::<Result<_, MemoryError>>()?;
        let retrace = Retrace {
            illuminator: &state.illuminator,
            l0: self.l0 as f32,
            blocks: &boxes,
            fields: &mut fields,
            counters,
        };
        with_grid_sigma(grid, coeffs, retrace)?;
        Ok(Some(Self {
            method: self.method,
            lattice: self.lattice,
            fields,
            l0: self.l0,
            groups: self.groups,
            direction: self.direction,
            template: Some(Arc::clone(state)),
        }))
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
            *l = match &field.exact {
                // Back sampling's light in f32, as it was computed (the reference's path).
                Some(exact) => grid::trilinear(c, self.lattice.dims, |i, j, k| {
                    f64::from(exact[(k * ny + j) * nx + i])
                }),
                None => {
                    let v = grid::trilinear(c, self.lattice.dims, |i, j, k| {
                        f64::from(field.values[(k * ny + j) * nx + i])
                    });
                    v * field.scale_f64()
                }
            };
        }
    }
}

/// `σ^ex_f` at every voxel centre for every light field `f` of `sigma` (SPEC §3.1), one grid
/// per field, z-slices in parallel.
fn sigma_grids<S: SigmaSource>(sigma: &S) -> Result<Vec<Vec<f32>>, MemoryError> {
    use rayon::prelude::*;
    let [nx, ny, nz] = sigma.dims();
    let fields = sigma.fields();
    let slice = nx * ny;
    let mut grids: Vec<Vec<f32>> = (0..fields)
        .map(|_| try_zeroed_vec(slice * nz, "a σ grid"))
        .collect::<Result<_, _>>()?;
    if slice == 0 {
        return Ok(grids);
    }
    // Slice k of every field's grid, filled in parallel straight in place (no temporary).
    let mut slices: Vec<Vec<&mut [f32]>> = (0..nz).map(|_| Vec::with_capacity(fields)).collect();
    for field in &mut grids {
        for (k, chunk) in field.chunks_exact_mut(slice).enumerate() {
            slices[k].push(chunk);
        }
    }
    slices.into_par_iter().enumerate().for_each(|(k, mut out)| {
        let mut s = vec![0.0; fields];
        for j in 0..ny {
            for i in 0..nx {
                let idx = j * nx + i;
                sigma.sigma(k * slice + idx, || [i, j, k], &mut s);
                for (field, &x) in out.iter_mut().zip(&s) {
                    field[idx] = x as f32;
                }
            }
        }
    });
    Ok(grids)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn lattice_sample_interpolates_and_clamps() {
        let lattice = LightLattice {
            dims: [2, 1, 1],
            reduce: 2,
        };
        let lat = LightField::quantised(lattice, 3.0, vec![21845, 65535]);
        // Points at q = 0.5 and 2.5 hold L = 1 and 3.
        assert_eq!(lat.sample([0.5, 0.0, 0.0]), 1.0);
        assert_eq!(lat.sample([1.5, 0.0, 0.0]), 2.0);
        assert_eq!(lat.sample([-3.0, 0.0, 0.0]), 1.0);
        assert_eq!(lat.sample([9.0, 0.0, 0.0]), 3.0);
        assert_eq!(lat.lattice.index_coords_of([1, 0, 0]), [2.5, 0.5, 0.5]);
    }

    #[test]
    fn values_are_quantised_to_the_nearest_step() {
        let lattice = LightLattice::new([4, 1, 1], 1);
        let field = LightField::from_ratios(lattice, 2.0, [1.0, 0.5, 1e-9, 0.0]).unwrap();
        assert_eq!(field.values, vec![65535, 32768, 0, 0]);
        assert_eq!(field.get(0), 2.0);
        assert!((field.get(1) - 1.0).abs() < 2.0 / 65535.0);
        assert_eq!(field.get(9), 0.0);
        // L0 = 0: all 0.
        let dark = LightField::from_ratios(lattice, 0.0, [1.0, 0.5, 0.2, 0.1]).unwrap();
        assert!(dark.values.iter().all(|&v| v == 0));
    }
}
