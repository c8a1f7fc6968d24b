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
//! **σ as the rays go**: no σ grid is stored. On the voxel lattice (`R = 1`) a ray reads σ^ex
//! of every light field at each point it visits from a [`SigmaSource`] — for the renderer the
//! density grid's raw values ([`crate::illumination::sigma::GridSigma`]) — all fields in one
//! march; on a reduced lattice the block means (R³ fewer values) are computed first. With
//! `ρ = 1` every point is written once, its value quantised straight into the field
//! ([`LightField`]); with `ρ > 1` the templates are summed in `f32`, then the mean quantised.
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
//! rays through a marked point are retraced, and only marked points are rewritten
//! ([`selective`]).

pub mod paths;
pub mod selective;

use crate::error::IllumError;
use crate::illumination::lattice::{
    LatticeRead, LatticeSigma, LightFrame, OnVoxels, SigmaGrid, block_means,
};
use crate::illumination::sigma::SigmaSource;
use crate::illumination::{IllumOptions, LightField, LightLattice, quantise};
use crate::memory::{MemoryError, try_collect, try_vec_with};
use crate::model::{Coeffs, Counters, IndexBox, SigmaMeans};
use glam::DVec3;
pub use paths::{EntryExit, TemplatePath, hit_offsets};
use rayon::prelude::*;
pub use selective::{ChangedLight, RefreshRegion};
use std::sync::Arc;
use std::sync::atomic::{AtomicU16, AtomicU32, Ordering};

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

    /// The light field of the σ grid `sigma` with `L0 = l0`: [`Self::illuminate_fields`] of
    /// its one field.
    pub fn illuminate(
        &self,
        sigma: &SigmaGrid<'_>,
        l0: f32,
        counters: &Counters,
    ) -> Result<LightField, MemoryError> {
        match self.illuminate_fields(sigma, l0, counters)?.pop() {
            Some(field) => Ok(field),
            None => LightField::dark(self.lattice(), l0),
        }
    }

    /// The light field of every field of `sigma` with `L0 = l0` (SPEC §3.1:
    /// `L(x) = L0·exp(−∫_0^∞ σ^ex(x − s·ℓ) ds)`, σ^ex = what `sigma` gives at the voxel
    /// centres (block means on a reduced lattice), ℓ = the direction given to
    /// [`TemplateIlluminator::new`], ds = the frame's `step_um`): every template's rays march
    /// their layers, reading σ of all fields once per point they visit; each point gets
    /// `exp(−τ)` with τ the trapezoid sum of σ along the ray from its entry point, the field
    /// stores the mean over templates (quantised, see [`LightField`]). With one template each
    /// point is written once, straight into the field; more templates are summed in `f32`
    /// first. Counts the light fields, the rays traced and the σ samples taken. The fields'
    /// buffers are allocated fallibly: a lattice the memory does not hold is an error.
    pub fn illuminate_fields<S: SigmaSource>(
        &self,
        sigma: &S,
        l0: f32,
        counters: &Counters,
    ) -> Result<Vec<LightField>, MemoryError> {
        self.illuminate_means(sigma, l0, counters, |make| Arc::new(make()))
    }

    /// [`Self::illuminate_fields`] on a reduced lattice reading the block means `means`
    /// keeps for `coeffs`' absorption on this grid (made of `sigma` when it has none for
    /// them): the same fields, bit for bit, without reading every voxel again when only the
    /// light changed. On the voxels (`R = 1`) σ is read where the rays pass, as there.
    pub fn illuminate_fields_kept<S: SigmaSource>(
        &self,
        sigma: &S,
        means: &SigmaMeans,
        coeffs: &Coeffs,
        l0: f32,
        counters: &Counters,
    ) -> Result<Vec<LightField>, MemoryError> {
        self.illuminate_means(sigma, l0, counters, |make| {
            means.get_or_make(self.reduce, coeffs, make)
        })
    }

    /// [`Self::illuminate_fields`] with the block means of a reduced lattice over the whole
    /// lattice taken from `means`, which is handed what makes them from `sigma`.
    fn illuminate_means<S: SigmaSource>(
        &self,
        sigma: &S,
        l0: f32,
        counters: &Counters,
        means: impl FnOnce(&dyn Fn() -> Vec<f32>) -> Arc<Vec<f32>>,
    ) -> Result<Vec<LightField>, MemoryError> {
        if self.reduce <= 1 {
            return self.illuminate_on(&OnVoxels(sigma), l0, counters);
        }
        let whole = IndexBox::new([0; 3], self.frame.dims);
        let values = means(&|| block_means(sigma, self.reduce, whole));
        let sig = LatticeSigma::from_means(
            values,
            sigma.fields(),
            sigma.dims(),
            &self.frame,
            self.reduce,
            whole,
        );
        self.illuminate_on(&sig, l0, counters)
    }

    /// [`Self::illuminate_fields`] reading σ on the lattice from `sig`.
    fn illuminate_on<L: LatticeRead>(
        &self,
        sig: &L,
        l0: f32,
        counters: &Counters,
    ) -> Result<Vec<LightField>, MemoryError> {
        let f_n = sig.fields();
        if f_n == 0 {
            return Ok(Vec::new());
        }
        let n = self.frame.len();
        let unit = LightField::unit(l0);
        let lattice = self.lattice();
        let field = |values| LightField::quantised(lattice, l0, values);
        let (fields, rays, samples) = if let [tm] = self.templates.as_slice() {
            // One template: every point written once, quantised in place.
            let out = (0..f_n)
                .map(|_| try_vec_with(n, "a light field", |_| AtomicU16::new(0)))
                .collect::<Result<_, _>>()?;
            let sink = Quantised { out, unit };
            let (rays, samples) = self.trace_template(tm, sig, &sink);
            let fields = sink
                .out
                .into_iter()
                .map(|v| field(v.into_iter().map(AtomicU16::into_inner).collect()))
                .collect();
            (fields, rays, samples)
        } else {
            // The sum over templates in f32, then the mean quantised.
            let acc = (0..f_n)
                .map(|_| try_vec_with(n, "the light's sum over templates", |_| AtomicU32::new(0)))
                .collect::<Result<_, _>>()?;
            let sink = Summed { acc };
            let mut rays = 0u64;
            let mut samples = 0u64;
            for tm in &self.templates {
                let (r, s) = self.trace_template(tm, sig, &sink);
                rays += r;
                samples += s;
            }
            let templates = self.templates.len() as f32;
            let fields = sink
                .acc
                .into_iter()
                .map(|a| {
                    let mean = a
                        .into_iter()
                        .map(|x| mean_quantised(f32::from_bits(x.into_inner()), templates, unit));
                    try_collect(n, mean, "a light field").map(field)
                })
                .collect::<Result<_, _>>()?;
            (fields, rays, samples)
        };
        Counters::add(&counters.light_fields_built, f_n as u64);
        Counters::add(&counters.light_rays, rays);
        Counters::add(&counters.samples, samples);
        Ok(fields)
    }

    /// Trace every ray of template `tm` that meets the volume, base-plane rows in parallel,
    /// handing each lit point's `L/L0` to `sink`. Returns the rays traced and the σ samples
    /// taken.
    ///
    /// When the frame's `u` axis is the volume's x axis (the light is not mostly along x) a
    /// row's rays advance together, layer by layer ([`Self::sweep_row`]): in each layer they
    /// visit a contiguous run of voxels, where one ray at a time would visit a voxel per
    /// layer a whole slice apart (a power-of-two stride that keeps every cache level busy with
    /// the same few sets). Otherwise each ray runs along x by itself. Both do the same
    /// arithmetic per ray ([`Step`]), so they give the same bits.
    fn trace_template<L: LatticeRead>(
        &self,
        tm: &Template,
        sig: &L,
        sink: &impl Sink,
    ) -> (u64, u64) {
        let [w, h] = tm.path.base_dims;
        let n_u = self.frame.dims_c[0];
        let f_n = sig.fields();
        let sweep = self.frame.axes[0] == 0 && self.sampling == LayerSampling::TemplatePoint;
        (0..h)
            .into_par_iter()
            .map_init(
                || (RayState::new(f_n), RowState::new(w, n_u, f_n)),
                |(st, row_state), row| {
                    if sweep {
                        return self.sweep_row(tm, row, sig, row_state, sink);
                    }
                    let mut rays = 0u64;
                    let mut samples = 0u64;
                    for ray in row * w..(row + 1) * w {
                        if !tm.indices.hits(ray) {
                            continue;
                        }
                        rays += 1;
                        samples +=
                            self.trace(tm, ray, sig, st, &mut |idx, f, l| sink.point(idx, f, l));
                    }
                    (rays, samples)
                },
            )
            .reduce(|| (0, 0), |a, b| (a.0 + b.0, a.1 + b.1))
    }

    /// Trace the rays of base-plane row `row` of `tm` together, layer by layer: at layer `t`
    /// they are at `v = j + T_v(t)` and cover `u = 0 … n_u − 1` (ray `i = u − T_u(t)`), the
    /// layer's whole lattice row — the rays inside the volume at `t` are exactly those. Per
    /// layer: σ of the lattice row ([`LatticeRead::sigma_row`]), each ray's step (what
    /// [`Step`] does for one ray, without branches: a spent field's later points get
    /// `exp(−∞) = 0`, which is what they hold anyway), then `exp` and the row's `L/L0` to
    /// `sink`. The `u` axis is x, so the row is contiguous in memory. Returns the rays
    /// traced and the σ samples taken (points of rays with light left).
    fn sweep_row<L: LatticeRead>(
        &self,
        tm: &Template,
        row: usize,
        sig: &L,
        rs: &mut RowState,
        sink: &impl Sink,
    ) -> (u64, u64) {
        let f = &self.frame;
        let path = &tm.path;
        let [w, _] = path.base_dims;
        let f_n = sig.fields();
        let [n_u, n_v, n_p] = f.dims_c;
        let j = path.base_lo[1] + row as i64;
        let first_ray = row * w;
        // The rays of the row: where they enter, and which meet the volume at all.
        let mut rays = 0u64;
        for c in 0..w {
            let ray = first_ray + c;
            let (t_in, _) = tm.indices.span(ray);
            let hits = tm.indices.hits(ray);
            rays += u64::from(hits);
            rs.t_in[c] = f64::from(t_in);
            let e = self.entry_of(tm, ray, t_in);
            rs.first[c] = e.first;
            rs.t_entry[c] = e.t_entry;
            for k in 0..f_n {
                rs.dead[k * w + c] = if hits { 0.0 } else { 1.0 };
            }
        }
        if rays == 0 {
            return (0, 0);
        }
        let inv_slope = path.slope.map(|s| if s > 0.0 { 1.0 / s } else { 0.0 });
        let max_gain = 0.5 * inv_slope[0].max(inv_slope[1]);
        let ds = f.step_um;
        let stride_u = f.linear_stride(0);
        debug_assert_eq!(stride_u.abs(), 1);
        let mut samples = 0u64;
        for t in 0..n_p {
            let v = j + path.steps[1][t];
            if v < 0 || v >= n_v as i64 {
                continue;
            }
            let v = v as usize;
            let tf = t as f64;
            // The row's rays, from the one at u = 0.
            let c0 = (-path.steps[0][t] - path.base_lo[0]) as usize;
            let cs = c0..c0 + n_u;
            sig.sigma_row(f, v, t, &mut rs.sigma);
            // The back line's exit layer, `v`'s part (`max` is exact in any order).
            let mut t_vox_v = f.face[2];
            if path.slope[1] > 0.0 {
                let back = v as f64 - tf * path.slope[1];
                t_vox_v = t_vox_v.max((f.face[1] - back) * inv_slope[1]);
            }
            // The back line's exit layer at every point of the row.
            let t_vox = &mut rs.t_vox[..n_u];
            if path.slope[0] > 0.0 {
                for (x, &uf) in t_vox.iter_mut().zip(&rs.u_f64[..n_u]) {
                    let back = uf - tf * path.slope[0];
                    *x = t_vox_v.max((f.face[0] - back) * inv_slope[0]);
                }
            } else {
                t_vox.fill(t_vox_v);
            }
            rs.lit[..n_u].fill(0.0);
            for k in 0..f_n {
                let cell = k * w + c0..k * w + c0 + n_u;
                let row = RowStep {
                    tf,
                    ds,
                    max_gain,
                    sigma: &rs.sigma[k * n_u..(k + 1) * n_u],
                    t_vox: &rs.t_vox[..n_u],
                    t_in: &rs.t_in[cs.clone()],
                    first: &rs.first[cs.clone()],
                    t_entry: &rs.t_entry[cs.clone()],
                    tau: &mut rs.tau[cell.clone()],
                    prev: &mut rs.prev[cell.clone()],
                    sigma_first: &mut rs.sigma_first[cell.clone()],
                    dead: &mut rs.dead[cell],
                    arg: &mut rs.arg[k * n_u..(k + 1) * n_u],
                    lit: &mut rs.lit[..n_u],
                };
                row.take();
            }
            samples += rs.lit[..n_u].iter().sum::<f64>() as u64;
            // The row's light, in memory order from its lowest index.
            let lo = f.linear([0, v, t]).min(f.linear([n_u - 1, v, t]));
            for k in 0..f_n {
                let arg = &mut rs.arg[k * n_u..(k + 1) * n_u];
                if stride_u < 0 {
                    arg.reverse();
                }
                for a in arg.iter_mut() {
                    *a = exp_neg(*a);
                }
                sink.row(lo, k, arg);
            }
        }
        (rays, samples)
    }

    /// Where ray `ray` of `tm` (entering at layer `t_in`) starts: its line's true entry point
    /// (principal face or side face) as the layer `t_entry`, the fraction `first` of a layer
    /// between it and the first point, and the most the entry-face correction can lower τ.
    #[inline]
    fn entry_of(&self, tm: &Template, ray: usize, t_in: u32) -> Entry {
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
        let inv_slope = path.slope.map(|s| if s > 0.0 { 1.0 / s } else { 0.0 });
        Entry {
            start,
            first,
            t_entry: f64::from(t_in) - first,
            // The entry-face correction can lower τ by at most this much (see `Step`).
            max_gain: 0.5 * inv_slope[0].max(inv_slope[1]),
        }
    }

    /// The layer `t_vox` at which the back line of canonical point `(u, v)` of layer `tf`
    /// (parallel to the ray, through the point) leaves the box.
    #[inline(always)]
    fn t_vox(&self, path: &TemplatePath, inv_slope: [f64; 2], uv: [usize; 2], tf: f64) -> f64 {
        let f = &self.frame;
        let mut t_vox = f.face[2];
        for (k, c) in uv.into_iter().enumerate() {
            let back = c as f64 - tf * path.slope[k];
            if path.slope[k] > 0.0 {
                t_vox = t_vox.max((f.face[k] - back) * inv_slope[k]);
            }
        }
        t_vox
    }

    /// March ray `ray` of template `tm` (see [`Self::march`]) with the layer sampling of this
    /// illuminator.
    #[inline]
    pub(super) fn trace<L: LatticeRead>(
        &self,
        tm: &Template,
        ray: usize,
        sig: &L,
        st: &mut RayState,
        emit: &mut impl FnMut(usize, usize, f64),
    ) -> u64 {
        match self.sampling {
            LayerSampling::TemplatePoint => self.march::<L, false>(tm, ray, sig, st, emit),
            LayerSampling::Bilinear => self.march::<L, true>(tm, ray, sig, st, emit),
        }
    }

    /// March ray `ray` of template `tm` through its layers (SPEC §3.1 along the template):
    /// from the true entry point of its line ([`Self::entry_of`]), one [`Step`] per layer
    /// for every field at once (σ of all fields read once per point), until the ray leaves
    /// the volume or every field's light is spent. `BILINEAR`: σ bilinear in each layer at the
    /// ray's true position. Returns the σ samples taken (points visited).
    #[inline]
    fn march<L: LatticeRead, const BILINEAR: bool>(
        &self,
        tm: &Template,
        ray: usize,
        sig: &L,
        st: &mut RayState,
        emit: &mut impl FnMut(usize, usize, f64),
    ) -> u64 {
        let (t_in, t_out) = tm.indices.span(ray);
        if t_in >= t_out {
            return 0;
        }
        let f = &self.frame;
        let path = &tm.path;
        let [i, j] = path.ray_coords(ray);
        let entry = self.entry_of(tm, ray, t_in);
        let inv_slope = path.slope.map(|s| if s > 0.0 { 1.0 / s } else { 0.0 });
        let RayState {
            sigma,
            corners,
            tau,
            prev,
            sigma_first,
            live,
        } = st;
        live.iter_mut().for_each(|l| *l = true);
        let (t_in, t_out) = (t_in as usize, t_out as usize);
        let steps_u = &path.steps[0][t_in..t_out];
        let steps_v = &path.steps[1][t_in..t_out];
        let mut samples = 0u64;
        for (n, (&su, &sv)) in steps_u.iter().zip(steps_v).enumerate() {
            let t = t_in + n;
            let tf = t as f64;
            let u = (i + su) as usize;
            let v = (j + sv) as usize;
            if BILINEAR {
                let uv = [
                    entry.start[0] + tf * path.slope[0],
                    entry.start[1] + tf * path.slope[1],
                ];
                self.bilinear_in_layer(sig, t, uv, corners, sigma);
            } else {
                sig.sigma_at(f, [u, v, t], sigma);
            }
            samples += 1;
            let idx = f.linear([u, v, t]);
            let mut step = Step {
                at_entry: n == 0,
                entry: &entry,
                ds: f.step_um,
                t_vox: self.t_vox(path, inv_slope, [u, v], tf),
                sigma,
                tau,
                prev,
                sigma_first,
                live,
            };
            if !step.take(|k, l| emit(idx, k, l)) {
                break;
            }
        }
        samples
    }

    /// σ of every field bilinear in canonical layer `t` at canonical position `uv`, clamped
    /// to the edge points, into `out` (`corners`: scratch for the four corner points).
    #[inline]
    fn bilinear_in_layer<L: LatticeRead>(
        &self,
        sig: &L,
        t: usize,
        uv: [f64; 2],
        corners: &mut [Vec<f64>; 4],
        out: &mut [f64],
    ) {
        let f = &self.frame;
        let axis = |k: usize| {
            let n = f.dims_c[k];
            let x = uv[k].clamp(0.0, (n - 1) as f64);
            let x0 = x.floor();
            let i0 = x0 as usize;
            let i1 = if i0 + 1 < n { i0 + 1 } else { i0 };
            (i0, i1, x - x0)
        };
        let (u0, u1, fu) = axis(0);
        let (v0, v1, fv) = axis(1);
        let [c00, c10, c01, c11] = corners;
        sig.sigma_at(f, [u0, v0, t], c00);
        sig.sigma_at(f, [u1, v0, t], c10);
        sig.sigma_at(f, [u0, v1, t], c01);
        sig.sigma_at(f, [u1, v1, t], c11);
        for (k, o) in out.iter_mut().enumerate() {
            let (s00, s10, s01, s11) = (c00[k], c10[k], c01[k], c11[k]);
            let a = s00 + (s10 - s00) * fu;
            let b = s01 + (s11 - s01) * fu;
            *o = a + (b - a) * fv;
        }
    }
}

/// A ray's running sums, one per light field (reused from ray to ray).
#[derive(Clone, Debug)]
pub(super) struct RayState {
    /// σ of every field at the current point.
    sigma: Vec<f64>,
    /// σ at the four corners of a bilinear sample.
    corners: [Vec<f64>; 4],
    /// Optical depth so far.
    tau: Vec<f64>,
    /// σ at the previous point.
    prev: Vec<f64>,
    /// σ at the ray's first point.
    sigma_first: Vec<f64>,
    /// The field's light is not spent yet.
    live: Vec<bool>,
}

impl RayState {
    /// Buffers for `fields` light fields.
    pub(super) fn new(fields: usize) -> Self {
        Self {
            sigma: vec![0.0; fields],
            corners: std::array::from_fn(|_| vec![0.0; fields]),
            tau: vec![0.0; fields],
            prev: vec![0.0; fields],
            sigma_first: vec![0.0; fields],
            live: vec![true; fields],
        }
    }
}

/// Where a ray starts (see [`TemplateIlluminator::entry_of`]).
#[derive(Clone, Copy, Debug, Default)]
pub(super) struct Entry {
    /// The ray's line on the base plane, `(i + φ_u, j + φ_v)`.
    start: [f64; 2],
    /// The fraction of a layer between the entry point and the first point.
    first: f64,
    /// The layer of the entry point.
    t_entry: f64,
    /// The most the entry-face correction can lower τ.
    max_gain: f64,
}

/// One point of a ray, every field (SPEC §3.1 along the template): optical depth
/// `τ += ½(σ_{t−1} + σ_t)·ds` (`σ_t·f·ds` at the first point, `f` = [`Entry::first`]), and
/// the point's light `exp(−τ')` with τ' corrected for the point's own back line; a field's
/// light is spent once `τ` less the largest correction passes [`TAU_SPENT`].
struct Step<'a> {
    /// The ray's first point.
    at_entry: bool,
    entry: &'a Entry,
    /// µm per layer along ℓ.
    ds: f64,
    /// The layer at which the point's back line leaves the box.
    t_vox: f64,
    /// σ of every field at the point.
    sigma: &'a [f64],
    tau: &'a mut [f64],
    prev: &'a mut [f64],
    sigma_first: &'a mut [f64],
    live: &'a mut [bool],
}

impl Step<'_> {
    /// Take the step: `emit(field, exp(−τ'))` for every field still lit. Returns whether any
    /// field is still lit after it.
    #[inline(always)]
    fn take(&mut self, mut emit: impl FnMut(usize, f64)) -> bool {
        let Entry {
            first,
            t_entry,
            max_gain,
            ..
        } = *self.entry;
        let ds = self.ds;
        let mut any_live = false;
        for (k, &s) in self.sigma.iter().enumerate() {
            if !self.live[k] {
                continue;
            }
            if self.at_entry {
                self.sigma_first[k] = s;
                self.tau[k] = s * first * ds;
            } else {
                self.tau[k] += 0.5 * (self.prev[k] + s) * ds;
            }
            self.prev[k] = s;
            // Entry-face correction: the point's own back line (parallel to the ray, up to
            // half a lattice unit beside it) leaves the box `t − t_vox` layers back, the ray
            // line `t − t_entry`; near a side face the two differ and the difference lies at
            // the entry, where σ ≈ the ray's first sample. Exact for a uniform medium.
            let tau_point =
                (self.tau[k] + self.sigma_first[k] * ds * (t_entry - self.t_vox)).max(0.0);
            emit(k, exp_neg(tau_point));
            if self.tau[k] - self.sigma_first[k] * ds * max_gain > TAU_SPENT {
                self.live[k] = false;
            } else {
                any_live = true;
            }
        }
        any_live
    }
}

/// The running sums of a base-plane row's rays (see [`TemplateIlluminator::sweep_row`]):
/// per ray (field-major, `F` rows of `W`) and per point of a lattice row (`F` rows of `n_u`).
/// Flags are `f64` 0/1 so that a row's step is one loop of one type (it vectorises).
#[derive(Clone, Debug)]
struct RowState {
    /// Per ray: its entry layer, [`Entry::first`], [`Entry::t_entry`].
    t_in: Vec<f64>,
    first: Vec<f64>,
    t_entry: Vec<f64>,
    /// Per ray and field.
    tau: Vec<f64>,
    prev: Vec<f64>,
    sigma_first: Vec<f64>,
    /// 1 once the field's light is spent (or when the ray misses the volume).
    dead: Vec<f64>,
    /// Per point of the lattice row and field: σ, then the optical depth whose `exp(−·)` is
    /// the point's light.
    sigma: Vec<f64>,
    arg: Vec<f64>,
    /// Per point: 1 when a field of its ray had light left.
    lit: Vec<f64>,
    /// Per point: `u`, and the layer at which its back line leaves the box.
    u_f64: Vec<f64>,
    t_vox: Vec<f64>,
}

impl RowState {
    /// Buffers for rows of `rays` rays over lattice rows of `points` points, `fields` light
    /// fields.
    fn new(rays: usize, points: usize, fields: usize) -> Self {
        Self {
            t_in: vec![0.0; rays],
            first: vec![0.0; rays],
            t_entry: vec![0.0; rays],
            tau: vec![0.0; rays * fields],
            prev: vec![0.0; rays * fields],
            sigma_first: vec![0.0; rays * fields],
            dead: vec![1.0; rays * fields],
            sigma: vec![0.0; points * fields],
            arg: vec![0.0; points * fields],
            lit: vec![0.0; points],
            u_f64: (0..points).map(|u| u as f64).collect(),
            t_vox: vec![0.0; points],
        }
    }
}

/// One field's step of a lattice row's rays at layer `tf`: [`Step`] for each ray, as selects.
struct RowStep<'a> {
    tf: f64,
    ds: f64,
    max_gain: f64,
    /// Per point of the row.
    sigma: &'a [f64],
    t_vox: &'a [f64],
    /// Per ray of the row (ray `u` at point `u`).
    t_in: &'a [f64],
    first: &'a [f64],
    t_entry: &'a [f64],
    tau: &'a mut [f64],
    prev: &'a mut [f64],
    sigma_first: &'a mut [f64],
    dead: &'a mut [f64],
    /// Out: per point, the optical depth of its light (`+∞` once spent), and whether its ray
    /// had light left.
    arg: &'a mut [f64],
    lit: &'a mut [f64],
}

impl RowStep<'_> {
    /// The step (the arithmetic of [`Step::take`], bit for bit).
    #[inline(always)]
    fn take(self) {
        row_step(
            [self.tf, self.ds, self.max_gain],
            [self.sigma, self.t_vox, self.t_in, self.first, self.t_entry],
            self.tau,
            self.prev,
            self.sigma_first,
            self.dead,
            self.arg,
            self.lit,
        );
    }
}

/// [`RowStep::take`] with every slice its own argument, so the compiler knows they do not
/// overlap (and vectorises the loop).
#[expect(clippy::too_many_arguments)] // The row's arrays, each needed.
#[inline(always)]
fn row_step(
    [tf, ds, max_gain]: [f64; 3],
    [sigma, t_vox, t_in, first, t_entry]: [&[f64]; 5],
    tau: &mut [f64],
    prev: &mut [f64],
    sigma_first: &mut [f64],
    dead: &mut [f64],
    arg: &mut [f64],
    lit: &mut [f64],
) {
    let n = sigma.len();
    let (t_vox, t_in, first, t_entry) = (&t_vox[..n], &t_in[..n], &first[..n], &t_entry[..n]);
    let (tau, prev, sigma_first) = (&mut tau[..n], &mut prev[..n], &mut sigma_first[..n]);
    let (dead, arg, lit) = (&mut dead[..n], &mut arg[..n], &mut lit[..n]);
    for u in 0..n {
        let s = sigma[u];
        let at_entry = t_in[u] == tf;
        let (sf0, tau0, prev0) = (sigma_first[u], tau[u], prev[u]);
        let sf = if at_entry { s } else { sf0 };
        let entered = s * first[u] * ds;
        let went_on = tau0 + 0.5 * (prev0 + s) * ds;
        let tau_u = if at_entry { entered } else { went_on };
        prev[u] = s;
        tau[u] = tau_u;
        sigma_first[u] = sf;
        let tau_point = (tau_u + sf * ds * (t_entry[u] - t_vox[u])).max(0.0);
        let was_dead = dead[u] != 0.0;
        arg[u] = if was_dead { f64::INFINITY } else { tau_point };
        lit[u] = if was_dead { lit[u] } else { 1.0 };
        let spent = tau_u - sf * ds * max_gain > TAU_SPENT;
        dead[u] = if was_dead | spent { 1.0 } else { 0.0 };
    }
}

/// Where template rays put the light `L/L0` of the points they light (each point once per
/// template).
trait Sink: Sync {
    /// `ratio` at lattice point `idx` of field `field`.
    fn point(&self, idx: usize, field: usize, ratio: f64);

    /// `ratios` at the lattice points `lo, lo + 1, …` of field `field`.
    fn row(&self, lo: usize, field: usize, ratios: &[f64]) {
        for (n, &r) in ratios.iter().enumerate() {
            self.point(lo + n, field, r);
        }
    }
}

/// One template: each point's value quantised straight into its field.
struct Quantised {
    out: Vec<Vec<AtomicU16>>,
    unit: f64,
}

impl Sink for Quantised {
    #[inline(always)]
    fn point(&self, idx: usize, field: usize, ratio: f64) {
        if let Some(a) = self.out.get(field).and_then(|v| v.get(idx)) {
            a.store(quantise(ratio, self.unit), Ordering::Relaxed);
        }
    }

    fn row(&self, lo: usize, field: usize, ratios: &[f64]) {
        let Some(out) = self
            .out
            .get(field)
            .and_then(|v| v.get(lo..lo + ratios.len()))
        else {
            return;
        };
        let mut q = [0u16; 64];
        for (out, ratios) in out.chunks(q.len()).zip(ratios.chunks(q.len())) {
            for (q, &r) in q.iter_mut().zip(ratios) {
                *q = quantise(r, self.unit);
            }
            for (a, &q) in out.iter().zip(&q) {
                a.store(q, Ordering::Relaxed);
            }
        }
    }
}

/// Several templates: each point's values summed in `f32` (one template after the other, and
/// a point is lit by one ray of a template, so plain loads and stores suffice).
struct Summed {
    acc: Vec<Vec<AtomicU32>>,
}

impl Sink for Summed {
    #[inline(always)]
    fn point(&self, idx: usize, field: usize, ratio: f64) {
        if let Some(a) = self.acc.get(field).and_then(|v| v.get(idx)) {
            let old = f32::from_bits(a.load(Ordering::Relaxed));
            a.store((old + ratio as f32).to_bits(), Ordering::Relaxed);
        }
    }
}

/// `e^{−x}` for `x ≥ 0` (`+∞` and `x > 700` give `e^{−700}`, 0 to the light fields), to 10⁻⁸
/// relative: `2^{−x·log₂e}` split into `2^n` (the exponent bits) and `2^r`, `|r| ≤ ½`, a
/// degree-7 Taylor polynomial of `e^{r·ln 2}` (its remainder `(ln 2 / 2)⁸ / 8!` ≈ 5·10⁻⁹: 1 500 times below the light fields' step of
/// 1/65535, so a stored value changes only where the exact one lies that close to a rounding
/// boundary). Branch-free, so a row of them vectorises; the light's only `exp`, so every path
/// that lights a point gets the same bits.
#[inline(always)]
pub(super) fn exp_neg(x: f64) -> f64 {
    // 1.5·2⁵²: adding it rounds to an integer, held in the low mantissa bits.
    const ROUND: f64 = 6_755_399_441_055_744.0;
    // Beyond this e^{−x} < 10⁻³⁰⁴, 0 to the light fields.
    const X_MAX: f64 = 700.0;
    let y = -x.min(X_MAX) * std::f64::consts::LOG2_E;
    let n = (y + ROUND) - ROUND;
    let z = (y - n) * std::f64::consts::LN_2;
    // e^z, |z| ≤ ln 2 / 2.
    let mut p = 1.0 / 5_040.0;
    for c in [
        1.0 / 720.0,
        1.0 / 120.0,
        1.0 / 24.0,
        1.0 / 6.0,
        0.5,
        1.0,
        1.0,
    ] {
        p = p * z + c;
    }
    // 2^n from its exponent bits (n ≥ −1010 here, so a normal number).
    let k = (y + ROUND).to_bits().wrapping_sub(ROUND.to_bits());
    let two_n = f64::from_bits(k.wrapping_add(1023) << 52);
    p * two_n
}

/// The stored value of the mean `sum / templates` of `templates` ratios.
#[inline(always)]
pub(super) fn mean_quantised(sum: f32, templates: f32, unit: f64) -> u16 {
    quantise(f64::from(sum / templates), unit)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn exp_neg_is_exp_to_its_stated_precision() {
        let mut worst = 0f64;
        for i in 0..=700_000 {
            let x = f64::from(i) * 1e-3;
            let want = (-x).exp();
            worst = worst.max((exp_neg(x) - want).abs() / want);
        }
        assert!(worst < 1e-8, "relative error {worst:e}");
        assert_eq!(exp_neg(0.0), 1.0);
        // Beyond 700 the argument is clamped: a value that quantises to 0.
        assert!(exp_neg(f64::INFINITY) < 1e-300 && exp_neg(800.0) < 1e-300);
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
