//! Template-ray illumination (the paper's method, their Figs. 1, 5, 6) and selective
//! re-illumination.
//!
//! Parallel light rays, one lattice spacing apart, start on a **base plane** parallel to the
//! principal face and all follow the same **template** of lattice steps, one layer per step
//! along the principal axis (see [`LightFrame`] and [`paths`]). Each lattice point is lit by
//! exactly one ray per template. With hit density `ρ = N`, N templates start at distinct
//! sub-voxel offsets ([`paths::hit_offsets`]) and a point's light is their mean. With
//! light-buffer reduction `R` the lattice is R times coarser per axis and σ^ex is averaged
//! over each lattice point's voxel block. Entry and exit layers of every ray are computed
//! once, by strip filling ([`EntryExit::by_strips`]), and reused by every (re-)illumination.
//!
//! **σ sampling within a layer** ([`LayerSampling`]): the default reads σ at the template's
//! lattice point, as the paper does. The option `Bilinear` interpolates σ bilinearly at the
//! ray's true sub-voxel position in each layer. Measured (`tests/illumination.rs`,
//! `ripples_fall_with_rho`; `benches/illumination.rs`): on the strongly absorbing cube of
//! the paper's Fig. 3 it lowers the ripples by about 20 % at ρ = 1 and 10 % at ρ ≥ 4, on
//! smooth data it changes nothing measurable, and it costs 2–3× the light phase
//! (`illumination/template_bilinear/64` vs `illumination/template/64`) — raising ρ buys more
//! for the same time, so it is not the default.
//!
//! **Entry faces**: a ray's optical depth starts at the true entry point of its line, and
//! each point gets a correction for the part of its own back line (parallel to the ray, up to
//! half a lattice unit beside it) that differs from the ray's near a side face; a uniform
//! medium is then lit exactly (Beer–Lambert) up to every face.
//!
//! **Spent light**: a ray stops once its optical depth, less the largest entry-face
//! correction, passes [`TAU_SPENT`] = ln 10⁶ (`L < L0·10⁻⁶`); the rest of its points get 0.
//! Re-illumination retraces whole rays (from their entry) with the same code and sums the
//! templates in the same order, so it stays bit-identical to a full illumination.
//!
//! **Selective re-illumination**: the changed blocks, on the lattice, are projected onto each
//! template's base plane layer by layer (the refresh surface: per ray, the first layer at which
//! it meets a block). The points of those rays from that layer on are the ones that may
//! change. With ρ > 1 a point's value is the mean over all templates, so every template's
//! rays through a marked point are retraced, and only marked points are rewritten.

pub mod paths;

use crate::error::IllumError;
use crate::illumination::lattice::{LatticeSigma, LightFrame, SigmaGrid, SigmaPatch};
use crate::illumination::{IllumOptions, LightField, LightLattice};
use crate::model::{Counters, IndexBox};
use glam::DVec3;
pub use paths::{EntryExit, TemplatePath, hit_offsets};
use rayon::prelude::*;
use std::sync::atomic::{AtomicU32, Ordering};

/// Optical depth after which a ray's light counts as spent: `ln 10⁶`, i.e. `L < L0·10⁻⁶`
/// (far below 8-bit resolution). Points further along the ray get `L = 0`.
pub const TAU_SPENT: f64 = 13.815_510_557_964_274;

/// How a template ray reads σ^ex in each layer.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default)]
pub enum LayerSampling {
    /// σ at the template's lattice point (the paper's plain template ray); the default.
    #[default]
    TemplatePoint,
    /// σ bilinear in the layer at the ray's true sub-voxel position (clamped to the edge):
    /// somewhat smaller ripples at absorbing boundaries for 2–3× the time.
    Bilinear,
}

/// One template: its path over the base plane and the entry/exit layers of its rays.
#[derive(Clone, Debug, PartialEq)]
pub struct Template {
    /// The staircase and the base plane.
    pub path: TemplatePath,
    /// Entry and exit layers of every base-plane ray (strip-filled).
    pub indices: EntryExit,
}

/// The geometry of template-ray illumination for one volume shape + light direction + options:
/// principal axis/face, base plane, template(s), entry/exit indices of every ray. Built once; reused
/// for every (re-)illumination while the light and the shape stay.
#[derive(Clone, Debug)]
pub struct TemplateIlluminator {
    volume_dims: [usize; 3],
    spacing_um: [f64; 3],
    rho: u32,
    reduce: u32,
    sampling: LayerSampling,
    frame: LightFrame,
    templates: Vec<Template>,
}

/// The base-plane region one template retraced in a re-illumination: the rays that meet a
/// changed block (the paper's refresh surface), in the light frame's canonical base-plane
/// coordinates `(i, j)`.
#[derive(Clone, Debug, PartialEq, Eq, Default)]
pub struct RefreshRegion {
    /// Rays meeting a changed block.
    pub rays: u64,
    /// Their bounding rectangle `[lo, hi)` in base-plane coordinates (empty when `rays = 0`).
    pub lo: [i64; 2],
    /// One past the last `(i, j)`.
    pub hi: [i64; 2],
}

/// The light-field points a re-illumination may have changed: a bitmask over the lattice
/// (every point on a ray that meets a changed block, from the layer where it first meets one
/// onwards) and its bounding box, and the base-plane region each template retraced.
#[derive(Clone, Debug, PartialEq)]
pub struct ChangedLight {
    /// The lattice of the field.
    pub lattice: LightLattice,
    /// Bounding box of the marked lattice points (lattice indices); `None` when none.
    pub bounds: Option<IndexBox>,
    /// Marked lattice points.
    pub points: usize,
    /// Rays retraced, over all templates.
    pub rays_retraced: u64,
    /// Per template, the base-plane rays that meet a changed block.
    pub refresh: Vec<RefreshRegion>,
    mask: BitMask,
}

impl ChangedLight {
    /// Nothing changed.
    fn none(lattice: LightLattice, templates: usize) -> Self {
        Self {
            lattice,
            bounds: None,
            points: 0,
            rays_retraced: 0,
            refresh: vec![RefreshRegion::default(); templates],
            mask: BitMask::new(0),
        }
    }

    /// Every point may have changed (a full illumination).
    fn all(lattice: LightLattice, rays: u64, templates: usize) -> Self {
        let n = lattice.len();
        let mut mask = BitMask::new(n);
        mask.fill();
        Self {
            lattice,
            bounds: (n > 0).then_some(IndexBox::new([0; 3], lattice.dims)),
            points: n,
            rays_retraced: rays,
            refresh: vec![RefreshRegion::default(); templates],
            mask,
        }
    }

    /// Did no light value change?
    pub fn is_empty(&self) -> bool {
        self.points == 0
    }

    /// May lattice point `p` have changed?
    pub fn contains(&self, p: [usize; 3]) -> bool {
        let dims = self.lattice.dims;
        if (0..3).any(|a| p[a] >= dims[a]) {
            return false;
        }
        self.mask.get(p[0] + dims[0] * (p[1] + dims[1] * p[2]))
    }

    /// The marked lattice points, x fastest.
    pub fn points_iter(&self) -> impl Iterator<Item = [usize; 3]> + '_ {
        let [nx, ny, _] = self.lattice.dims;
        self.mask
            .ones()
            .map(move |idx| [idx % nx, (idx / nx) % ny, idx / (nx * ny)])
    }

    /// The voxel box (of a volume of `volume_dims` voxels) outside which
    /// [`LightField::sample`] returns the same value as before: the marked points' bounds
    /// widened by one lattice spacing (trilinear interpolation reaches that far).
    pub fn voxel_bounds(&self, volume_dims: [usize; 3]) -> Option<IndexBox> {
        let b = self.bounds?;
        let r = self.lattice.reduce.max(1) as usize;
        Some(IndexBox {
            lo: b.lo.map(|l| l.saturating_sub(1) * r),
            hi: [0, 1, 2].map(|a| ((b.hi[a] + 1) * r).min(volume_dims[a])),
        })
    }
}

impl TemplateIlluminator {
    /// The illuminator of a volume of `dims` voxels of `spacing_um` µm lit along `light_dir`
    /// (travel direction, normalised here), with hit density `rho ≥ 1` templates and
    /// light-buffer reduction `reduce ≥ 1`. Builds the frame, the templates and every ray's
    /// entry/exit layers.
    pub fn new(
        dims: [usize; 3],
        spacing_um: [f64; 3],
        light_dir: DVec3,
        rho: u32,
        reduce: u32,
    ) -> Result<Self, IllumError> {
        if rho == 0 {
            return Err(IllumError::RhoZero);
        }
        if rho > IllumOptions::MAX_RHO {
            return Err(IllumError::RhoTooLarge {
                rho,
                max: IllumOptions::MAX_RHO,
            });
        }
        let frame = LightFrame::new(dims, spacing_um, light_dir, reduce)?;
        if frame.dims_c[2] > u32::MAX as usize {
            return Err(IllumError::TooDeep);
        }
        let templates = hit_offsets(rho)
            .into_iter()
            .map(|off| {
                let path = TemplatePath::new(&frame, off);
                let indices = EntryExit::by_strips(&path);
                Template { path, indices }
            })
            .collect();
        Ok(Self {
            volume_dims: dims,
            spacing_um,
            rho,
            reduce,
            sampling: LayerSampling::default(),
            frame,
            templates,
        })
    }

    /// The same illuminator with σ read by `sampling` in each layer.
    pub fn with_sampling(mut self, sampling: LayerSampling) -> Self {
        self.sampling = sampling;
        self
    }

    /// The light frame (principal axis, flips, slopes).
    pub fn frame(&self) -> &LightFrame {
        &self.frame
    }

    /// The templates, one per unit of hit density.
    pub fn templates(&self) -> &[Template] {
        &self.templates
    }

    /// The lattice of the fields this illuminator writes.
    pub fn lattice(&self) -> LightLattice {
        LightLattice {
            dims: self.frame.dims,
            reduce: self.reduce,
        }
    }

    /// Hit density ρ.
    pub fn rho(&self) -> u32 {
        self.rho
    }

    /// The volume shape and voxel size it was built for.
    pub fn volume(&self) -> ([usize; 3], [f64; 3]) {
        (self.volume_dims, self.spacing_um)
    }

    /// Check that `sigma` has the shape this illuminator was built for (a grid of another
    /// shape is read as 0 where it has no value).
    pub fn check(&self, sigma: &SigmaGrid<'_>) -> Result<(), IllumError> {
        if sigma.dims != self.volume_dims {
            return Err(IllumError::SigmaShape {
                sigma: sigma.dims,
                built: self.volume_dims,
            });
        }
        SigmaGrid::new(sigma.dims, sigma.spacing_um, sigma.sigma_per_um).map(|_| ())
    }

    /// The light field of `sigma` with `L0 = l0` (SPEC §3.1:
    /// `L(x) = L0·exp(−∫_0^∞ σ^ex(x − s·ℓ) ds)`, σ^ex = `sigma.sigma_per_um`, ℓ = the
    /// direction given to [`TemplateIlluminator::new`], ds = the frame's `step_um`):
    /// every template's rays march their layers, each point gets
    /// `L0·exp(−τ)` with τ the trapezoid sum of σ along the ray from its entry point, and the
    /// field is the mean over templates. Counts one light field, the rays traced and the σ
    /// samples taken.
    pub fn illuminate(&self, sigma: &SigmaGrid<'_>, l0: f32, counters: &Counters) -> LightField {
        let dims = self.frame.dims;
        let n = self.frame.len();
        let window = IndexBox::new([0; 3], dims);
        let sig = LatticeSigma::new(sigma, self.reduce, window);
        let acc: Vec<AtomicU32> = (0..n).map(|_| AtomicU32::new(0)).collect();
        let mut rays = 0u64;
        let mut samples = 0u64;
        for tm in &self.templates {
            let [w, h] = tm.path.base_dims;
            // Each point is written by exactly one ray of a template, so plain loads and
            // stores suffice; templates run one after the other (rayon's join orders them).
            let (r, s) = (0..h)
                .into_par_iter()
                .map(|row| {
                    let mut rays = 0u64;
                    let mut samples = 0u64;
                    for ray in row * w..(row + 1) * w {
                        if !tm.indices.hits(ray) {
                            continue;
                        }
                        rays += 1;
                        samples += self.trace(tm, ray, &sig, l0, |idx, l| {
                            if let Some(a) = acc.get(idx) {
                                let old = f32::from_bits(a.load(Ordering::Relaxed));
                                a.store((old + l).to_bits(), Ordering::Relaxed);
                            }
                        });
                    }
                    (rays, samples)
                })
                .reduce(|| (0, 0), |a, b| (a.0 + b.0, a.1 + b.1));
            rays += r;
            samples += s;
        }
        let templates = self.templates.len() as f32;
        let values = acc
            .into_iter()
            .map(|a| f32::from_bits(a.into_inner()) / templates)
            .collect();
        Counters::add(&counters.light_fields_built, 1);
        Counters::add(&counters.light_rays, rays);
        Counters::add(&counters.samples, samples);
        LightField {
            lattice: self.lattice(),
            values,
        }
    }

    /// Selective re-illumination: retrace only the rays whose paths meet the changed blocks (project the
    /// blocks onto the base plane = the refresh surface), reusing their entry/exit indices. Afterwards
    /// `field` equals `illuminate` of the new σ bit for bit. Returns what changed (see below).
    ///
    /// `blocks` are voxel index boxes of the volume (clamped to it) where σ may differ from the σ
    /// `field` was computed with. A `field` of another shape is recomputed in full (and
    /// everything is reported changed).
    pub fn reilluminate(
        &self,
        sigma: &SigmaGrid<'_>,
        l0: f32,
        blocks: &[IndexBox],
        field: &mut LightField,
        counters: &Counters,
    ) -> ChangedLight {
        self.reilluminate_patched(sigma, &[], l0, blocks, field, counters)
    }

    /// [`TemplateIlluminator::reilluminate`] for the σ grid `sigma` with `patches` written
    /// over it (see [`SigmaPatch`]): the σ the rays read is assembled only where they read it,
    /// so no whole new σ grid is made.
    pub fn reilluminate_patched(
        &self,
        sigma: &SigmaGrid<'_>,
        patches: &[SigmaPatch],
        l0: f32,
        blocks: &[IndexBox],
        field: &mut LightField,
        counters: &Counters,
    ) -> ChangedLight {
        let tcount = self.templates.len();
        if field.lattice != self.lattice() || field.values.len() != self.frame.len() {
            return self.illuminate_whole(sigma, patches, l0, field, counters);
        }
        // 1. The changed blocks on the lattice, and the points of the rays that meet them.
        let boxes = self.canonical_blocks(blocks);
        if boxes.is_empty() {
            return ChangedLight::none(self.lattice(), tcount);
        }
        let (mask, refresh) = self.mark_changed_points(&boxes);
        // 2. Every template's rays through a marked point (what a marked point's mean is made
        // of), and σ on the lattice where those rays read it.
        let (traced, canon_bounds) = self.rays_through(&mask);
        let sig = LatticeSigma::patched(
            sigma,
            patches,
            self.reduce,
            self.frame.real_box(&canon_bounds),
        );
        // 3. The marked points recomputed exactly as `illuminate` computes them.
        let (rays_total, samples) = self.retrace_marked(&traced, &sig, l0, &mask, field);
        if rays_total > 0 {
            Counters::add(&counters.light_fields_built, 1);
        }
        Counters::add(&counters.light_rays, rays_total);
        Counters::add(&counters.samples, samples);
        ChangedLight {
            lattice: self.lattice(),
            bounds: mask.bounds(&self.frame),
            points: mask.count(),
            rays_retraced: rays_total,
            refresh,
            mask,
        }
    }

    /// A field of another shape than this illuminator's: `field` recomputed in full on `sigma`
    /// with `patches` written over it, every point reported changed.
    fn illuminate_whole(
        &self,
        sigma: &SigmaGrid<'_>,
        patches: &[SigmaPatch],
        l0: f32,
        field: &mut LightField,
        counters: &Counters,
    ) -> ChangedLight {
        let whole = SigmaPatch::patched_copy(sigma.sigma_per_um, sigma.dims, patches);
        let whole = SigmaGrid {
            sigma_per_um: &whole,
            ..*sigma
        };
        *field = self.illuminate(&whole, l0, counters);
        let rays = self
            .templates
            .iter()
            .map(|t| {
                (0..t.path.ray_count())
                    .filter(|&r| t.indices.hits(r))
                    .count() as u64
            })
            .sum();
        ChangedLight::all(self.lattice(), rays, self.templates.len())
    }

    /// How many points bilinear σ sampling reads beyond a ray's own in `u` and `v`.
    fn sampling_reach(&self) -> usize {
        usize::from(self.sampling == LayerSampling::Bilinear)
    }

    /// `b` grown by [`Self::sampling_reach`] in `u` and `v`, within the lattice.
    fn grown_in_plane(&self, mut b: IndexBox) -> IndexBox {
        let grow = self.sampling_reach();
        for role in 0..2 {
            b.lo[role] = b.lo[role].saturating_sub(grow);
            b.hi[role] = (b.hi[role] + grow).min(self.frame.dims_c[role]);
        }
        b
    }

    /// The voxel boxes `blocks` (clamped to the volume) as canonical lattice boxes, grown by
    /// what the layer sampling reads; empty ones dropped.
    fn canonical_blocks(&self, blocks: &[IndexBox]) -> Vec<IndexBox> {
        let r = self.reduce.max(1) as usize;
        blocks
            .iter()
            .map(|b| b.clamped(self.volume_dims))
            .filter(|b| !b.is_empty())
            .map(|b| {
                let lat = IndexBox::new(b.lo.map(|l| l / r), b.hi.map(|h| h.div_ceil(r)));
                self.grown_in_plane(self.frame.canonical_box(&lat))
            })
            .collect()
    }

    /// The points that may change when σ changes inside the canonical `boxes`: per template,
    /// every point of a ray from the first layer at which it meets a box (the refresh
    /// surface, [`Self::refresh_surface`]) on; with each template's region of such rays.
    fn mark_changed_points(&self, boxes: &[IndexBox]) -> (BitMask, Vec<RefreshRegion>) {
        let mut mask = BitMask::new(self.frame.len());
        let mut refresh = Vec::with_capacity(self.templates.len());
        for tm in &self.templates {
            let start = self.refresh_surface(tm, boxes);
            let mut region = RefreshRegion::default();
            for (ray, &t0) in start.iter().enumerate() {
                if t0 == u32::MAX {
                    continue;
                }
                let [i, j] = tm.path.ray_coords(ray);
                region.lo = if region.rays == 0 {
                    [i, j]
                } else {
                    [region.lo[0].min(i), region.lo[1].min(j)]
                };
                region.hi = if region.rays == 0 {
                    [i + 1, j + 1]
                } else {
                    [region.hi[0].max(i + 1), region.hi[1].max(j + 1)]
                };
                region.rays += 1;
                let (_, exit) = tm.indices.span(ray);
                for t in t0..exit {
                    mask.set(self.point_of(tm, [i, j], t as usize));
                }
            }
            refresh.push(region);
        }
        (mask, refresh)
    }

    /// Per template, the rays (that meet the volume) through a point of `mask`, and the
    /// canonical bounding box of their points grown by what the layer sampling reads.
    fn rays_through(&self, mask: &BitMask) -> (Vec<Vec<usize>>, IndexBox) {
        let mut traced: Vec<Vec<usize>> = Vec::with_capacity(self.templates.len());
        let mut canon_bounds = IndexBox::new([usize::MAX; 3], [0; 3]);
        for tm in &self.templates {
            let mut need = vec![false; tm.path.ray_count()];
            for idx in mask.ones() {
                let [u, v, t] = self.frame.canonical(self.frame.unlinear(idx));
                let i = u as i64 - tm.path.steps[0][t];
                let j = v as i64 - tm.path.steps[1][t];
                let c = (i - tm.path.base_lo[0]) as usize;
                let row = (j - tm.path.base_lo[1]) as usize;
                if let Some(x) = need.get_mut(row * tm.path.base_dims[0] + c) {
                    *x = true;
                }
            }
            let rays: Vec<usize> = need
                .iter()
                .enumerate()
                .filter(|&(ray, &x)| x && tm.indices.hits(ray))
                .map(|(ray, _)| ray)
                .collect();
            for &ray in &rays {
                canon_bounds = canon_bounds.union(&Self::ray_bounds(tm, ray));
            }
            traced.push(rays);
        }
        (traced, self.grown_in_plane(canon_bounds))
    }

    /// Recompute the points of `mask` in `field` exactly as [`Self::illuminate`] does: 0,
    /// then each template's contribution (its rays `traced`) in template order, then the mean.
    /// Returns the rays traced and the σ samples taken.
    fn retrace_marked(
        &self,
        traced: &[Vec<usize>],
        sig: &LatticeSigma<'_>,
        l0: f32,
        mask: &BitMask,
        field: &mut LightField,
    ) -> (u64, u64) {
        for idx in mask.ones() {
            if let Some(x) = field.values.get_mut(idx) {
                *x = 0.0;
            }
        }
        let mut rays_total = 0u64;
        let mut samples = 0u64;
        for (tm, rays) in self.templates.iter().zip(traced) {
            let parts: Vec<(u64, Vec<(usize, f32)>)> = rays
                .par_iter()
                .map(|&ray| {
                    let mut out = Vec::new();
                    let s = self.trace(tm, ray, sig, l0, |idx, l| {
                        if mask.get(idx) {
                            out.push((idx, l));
                        }
                    });
                    (s, out)
                })
                .collect();
            rays_total += rays.len() as u64;
            for (s, out) in parts {
                samples += s;
                for (idx, l) in out {
                    if let Some(x) = field.values.get_mut(idx) {
                        *x += l;
                    }
                }
            }
        }
        let templates = self.templates.len() as f32;
        for idx in mask.ones() {
            if let Some(x) = field.values.get_mut(idx) {
                *x /= templates;
            }
        }
        (rays_total, samples)
    }

    /// Per base-plane ray of `tm`, the first layer at which it meets one of `boxes` (canonical
    /// lattice boxes), or `u32::MAX`: each box's cross-section at layer `t` is hit by the
    /// rectangle of rays `[lo − T(t), hi − T(t))` — the box projected onto the base plane.
    fn refresh_surface(&self, tm: &Template, boxes: &[IndexBox]) -> Vec<u32> {
        let [w, h] = tm.path.base_dims;
        let mut start = vec![u32::MAX; w * h];
        for b in boxes {
            for t in b.lo[2]..b.hi[2].min(self.frame.dims_c[2]) {
                let range = |k: usize| {
                    let shift = tm.path.steps[k][t] + tm.path.base_lo[k];
                    let lo = (b.lo[k] as i64 - shift).max(0) as usize;
                    let hi = (b.hi[k] as i64 - shift).max(0) as usize;
                    (lo, hi.min(tm.path.base_dims[k]))
                };
                let (c0, c1) = range(0);
                let (r0, r1) = range(1);
                if c0 >= c1 {
                    continue;
                }
                for row in r0..r1 {
                    for s in &mut start[row * w + c0..row * w + c1] {
                        *s = (*s).min(t as u32);
                    }
                }
            }
        }
        start
    }

    /// The linear lattice index of ray `(i, j)`'s point at layer `t` (inside the volume).
    #[inline]
    fn point_of(&self, tm: &Template, ij: [i64; 2], t: usize) -> usize {
        let u = (ij[0] + tm.path.steps[0][t]) as usize;
        let v = (ij[1] + tm.path.steps[1][t]) as usize;
        self.frame.linear([u, v, t])
    }

    /// The canonical bounding box of ray `ray`'s points.
    fn ray_bounds(tm: &Template, ray: usize) -> IndexBox {
        let (a, b) = tm.indices.span(ray);
        if a >= b {
            return IndexBox::new([usize::MAX; 3], [0; 3]);
        }
        let [i, j] = tm.path.ray_coords(ray);
        let (a, b) = (a as usize, b as usize);
        let lo = [
            (i + tm.path.steps[0][a]) as usize,
            (j + tm.path.steps[1][a]) as usize,
            a,
        ];
        let hi = [
            (i + tm.path.steps[0][b - 1]) as usize + 1,
            (j + tm.path.steps[1][b - 1]) as usize + 1,
            b,
        ];
        IndexBox::new(lo, hi)
    }

    /// March ray `ray` of template `tm` through its layers (SPEC §3.1 along the template):
    /// from the true entry point of its line (principal face or side face), optical depth
    /// `τ += ½(σ_{t−1} + σ_t)·ds` per layer (`σ_t·f·ds` for the first, with `f` the fraction of
    /// a layer between the entry point and the first point), `emit(point, L0·exp(−τ))` at each
    /// point until the ray leaves the volume or `τ > TAU_SPENT`. Returns the σ samples taken.
    #[inline]
    fn trace(
        &self,
        tm: &Template,
        ray: usize,
        sig: &LatticeSigma<'_>,
        l0: f32,
        mut emit: impl FnMut(usize, f32),
    ) -> u64 {
        let (t_in, t_out) = tm.indices.span(ray);
        if t_in >= t_out {
            return 0;
        }
        let f = &self.frame;
        let path = &tm.path;
        let [i, j] = path.ray_coords(ray);
        // The true line: (i + φ_u + t·slope_u, j + φ_v + t·slope_v, t), canonical lattice units.
        let start = [i as f64 + path.offset[0], j as f64 + path.offset[1]];
        let mut t_entry = f.face[2];
        for (k, &st) in start.iter().enumerate() {
            if path.slope[k] > 0.0 {
                t_entry = t_entry.max((f.face[k] - st) / path.slope[k]);
            }
        }
        let first = (f64::from(t_in) - t_entry).clamp(0.0, 1.0);
        let t_entry = f64::from(t_in) - first;
        let inv_slope = path.slope.map(|s| if s > 0.0 { 1.0 / s } else { 0.0 });
        // The entry-face correction can lower τ by at most this much (see below).
        let max_gain = 0.5 * inv_slope[0].max(inv_slope[1]);
        let ds = f.step_um;
        let l0 = f64::from(l0);
        let mut tau = 0.0f64;
        let mut prev = 0.0f64;
        let mut sigma_first = 0.0f64;
        let mut samples = 0u64;
        let (sig_offset, sig_strides) = sig.canonical_strides(f);
        for t in t_in as usize..t_out as usize {
            let tf = t as f64;
            let u = (i + path.steps[0][t]) as usize;
            let v = (j + path.steps[1][t]) as usize;
            let layer = sig_offset + t as i64 * sig_strides[2];
            let s = match self.sampling {
                LayerSampling::TemplatePoint => f64::from(
                    sig.at_linear(layer + u as i64 * sig_strides[0] + v as i64 * sig_strides[1]),
                ),
                LayerSampling::Bilinear => self.bilinear_in_layer(
                    sig,
                    layer,
                    sig_strides,
                    [start[0] + tf * path.slope[0], start[1] + tf * path.slope[1]],
                ),
            };
            samples += 1;
            if t == t_in as usize {
                sigma_first = s;
                tau = s * first * ds;
            } else {
                tau += 0.5 * (prev + s) * ds;
            }
            prev = s;
            // Entry-face correction: the point's own back line (parallel to the ray, up to
            // half a lattice unit beside it) leaves the box `t − t_vox` layers back, the ray
            // line `t − t_entry`; near a side face the two differ and the difference lies at
            // the entry, where σ ≈ the ray's first sample. Exact for a uniform medium.
            let mut t_vox = f.face[2];
            for (k, c) in [u, v].into_iter().enumerate() {
                let back = c as f64 - tf * path.slope[k];
                if path.slope[k] > 0.0 {
                    t_vox = t_vox.max((f.face[k] - back) * inv_slope[k]);
                }
            }
            let tau_point = (tau + sigma_first * ds * (t_entry - t_vox)).max(0.0);
            emit(f.linear([u, v, t]), (l0 * (-tau_point).exp()) as f32);
            if tau - sigma_first * ds * max_gain > TAU_SPENT {
                break;
            }
        }
        samples
    }

    /// σ bilinear in the layer whose window index is `layer` at canonical position `uv`,
    /// clamped to the edge points.
    #[inline]
    fn bilinear_in_layer(
        &self,
        sig: &LatticeSigma<'_>,
        layer: i64,
        strides: [i64; 3],
        uv: [f64; 2],
    ) -> f64 {
        let f = &self.frame;
        let axis = |k: usize| {
            let n = f.dims_c[k];
            let x = uv[k].clamp(0.0, (n - 1) as f64);
            let x0 = x.floor();
            let i0 = x0 as usize;
            let step = if i0 + 1 < n { strides[k] } else { 0 };
            (i0 as i64 * strides[k], step, x - x0)
        };
        let (u0, du, fu) = axis(0);
        let (v0, dv, fv) = axis(1);
        let base = layer + u0 + v0;
        let at = |idx: i64| f64::from(sig.at_linear(idx));
        let (s00, s10) = (at(base), at(base + du));
        let (s01, s11) = (at(base + dv), at(base + du + dv));
        let a = s00 + (s10 - s00) * fu;
        let b = s01 + (s11 - s01) * fu;
        a + (b - a) * fv
    }
}

/// A bit per lattice point.
#[derive(Clone, Debug, PartialEq, Eq)]
struct BitMask {
    len: usize,
    words: Vec<u64>,
}

impl BitMask {
    fn new(len: usize) -> Self {
        Self {
            len,
            words: vec![0; len.div_ceil(64)],
        }
    }

    fn fill(&mut self) {
        self.words.fill(u64::MAX);
        let tail = self.len % 64;
        if tail != 0
            && let Some(last) = self.words.last_mut()
        {
            *last = (1u64 << tail) - 1;
        }
    }

    #[inline]
    fn set(&mut self, idx: usize) {
        if let Some(w) = self.words.get_mut(idx / 64) {
            *w |= 1u64 << (idx % 64);
        }
    }

    #[inline]
    fn get(&self, idx: usize) -> bool {
        self.words
            .get(idx / 64)
            .is_some_and(|w| (w >> (idx % 64)) & 1 == 1)
    }

    fn count(&self) -> usize {
        self.words.iter().map(|w| w.count_ones() as usize).sum()
    }

    fn ones(&self) -> impl Iterator<Item = usize> + '_ {
        self.words.iter().enumerate().flat_map(|(k, &w)| {
            let mut w = w;
            std::iter::from_fn(move || {
                if w == 0 {
                    return None;
                }
                let b = w.trailing_zeros() as usize;
                w &= w - 1;
                Some(k * 64 + b)
            })
        })
    }

    fn bounds(&self, frame: &LightFrame) -> Option<IndexBox> {
        let mut b = IndexBox::new([usize::MAX; 3], [0; 3]);
        for idx in self.ones() {
            let p = frame.unlinear(idx);
            b = b.union(&IndexBox::new(p, p.map(|x| x + 1)));
        }
        (!b.is_empty()).then_some(b)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn bitmask_roundtrip() {
        let mut m = BitMask::new(130);
        m.set(0);
        m.set(64);
        m.set(129);
        assert_eq!(m.ones().collect::<Vec<_>>(), vec![0, 64, 129]);
        assert_eq!(m.count(), 3);
        m.fill();
        assert_eq!(m.count(), 130);
    }

    #[test]
    fn rejects_bad_options() {
        let d = DVec3::new(0.0, 0.0, 1.0);
        assert!(TemplateIlluminator::new([4, 4, 4], [1.0; 3], d, 0, 1).is_err());
        assert!(TemplateIlluminator::new([4, 4, 4], [1.0; 3], d, 1, 0).is_err());
        assert!(TemplateIlluminator::new([0, 4, 4], [1.0; 3], d, 1, 1).is_err());
        assert!(TemplateIlluminator::new([4, 4, 4], [0.0, 1.0, 1.0], d, 1, 1).is_err());
        assert!(TemplateIlluminator::new([4, 4, 4], [1.0; 3], DVec3::ZERO, 1, 1).is_err());
    }
}
