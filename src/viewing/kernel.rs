//! The fast path of `template`, `nearest`, `bilinear` and `trilinear` viewing: SPEC §3.3 in
//! `f32`, reading the raw grey values of the volume directly ([`DensityGrid::grey_views`]),
//! one monomorphised loop per raw type.
//!
//! It integrates exactly what [`super::integrator`] integrates — each segment's densities
//! constant, `I += color_j·η_j·ρ_j·L_j·T_g·(1 − e^{−σ_g Δ})/σ_g`, `T_g ← T_g·e^{−σ_g Δ}` —
//! with the same segments and samples as the modes' `f64` walks (the planes of
//! [`super::planes::PlaneWalk`], the uniform DDA steps of [`super::trilinear`]), so it stays
//! within `f32` rounding of them; `reference` keeps the `f64` path.
//!
//! **Shared coefficients.** When every material shares one light field and one emission
//! group (a scalar `absorb_ex` and `absorb_em`, the common case: SPEC §3.4) the per-sample
//! work is a handful of scalars; otherwise the same loop runs over the groups and fields.
//! Every walk attenuates with [`lanes::exp`], which the specialised walk computes eight
//! samples at a time ([`lanes::exp_lanes`], the same bits).

use super::lanes::{self, LANES, Lanes, exp, weight};
use super::planes::PlaneWalk;
use super::template_cache::TemplateCache;
use super::{Interp, RayResult, ViewContext, table};
use crate::model::grid::{GreyView, Raw};
use crate::model::{CellMap, CellShape, DensityGrid, ProbeBlock, ViewCells};
use crate::prefetch::prefetch;
use crate::scene::Ray;
use crate::scene::camera::box_interval;
use crate::volume::grid;

/// What a ray may still add, in display units, when it stops early (see
/// [`super::integrator::TERMINATION_LIMIT`]).
const LIMIT: f32 = super::integrator::TERMINATION_LIMIT as f32;

/// How many planes ahead the walk prefetches the voxels it will read.
const PREFETCH_PLANES: usize = 4;

/// One emitting material as the kernel reads it.
#[derive(Clone, Copy, Debug)]
struct Emit {
    /// `color·η`.
    rgb: [f32; 3],
    /// Its light field.
    field: usize,
    /// Its emission group.
    group: usize,
}

/// The coefficients of one material, `f32`.
#[derive(Clone, Debug, Default)]
struct Coef {
    /// `α^em[k][g]` per group `g`.
    em: Vec<f32>,
    /// What it emits, if anything.
    emit: Option<Emit>,
}

/// The kernel of one view context, for raw type `T`.
pub struct Kernel<'a, T: Raw> {
    ctx: &'a ViewContext<'a>,
    grid: &'a DensityGrid,
    grey: Vec<GreyView<'a, T>>,
    /// Per grey slot, its material's coefficients.
    grey_coef: Vec<Coef>,
    /// Per material, its coefficients (labels and the probe index it).
    coef: Vec<Coef>,
    labels: Option<&'a [u16]>,
    probe: Option<(&'a ProbeBlock, usize)>,
    /// The light fields' stored values (empty for `--illum none`): `L = v·scale`.
    light: Vec<&'a [u16]>,
    /// Per light field, `L0/65535` (see [`crate::illumination::LightField`]).
    light_scale: Vec<f32>,
    /// The light lattice's reduction (1: on the voxels).
    light_reduce: usize,
    light_dims: [usize; 3],
    l0: f32,
    /// `(g, B_g)` of adaptive termination.
    bounds: Vec<(usize, f32)>,
    background_bound: f32,
    mean_group: Option<usize>,
    /// One light field and one emission group (with `T̄` none or the same): the scalar path.
    shared: Option<Shared>,
    /// Linear strides of x, y, z.
    strides: [usize; 3],
    /// The cells where a sample can meet a grey density or a label (see [`ViewCells`]).
    cells: Option<&'a ViewCells>,
    /// Prefetch the voxels a ray reads a few samples on (see [`Self::with_prefetch`]).
    prefetch: bool,
    /// Trace the common scene with its specialised walk (see [`Self::march_plain`]).
    specialised: bool,
}

/// The scalar path's constants: per grey slot `(α^em, color·η)`.
#[derive(Clone, Debug)]
struct Shared {
    grey: Vec<(f32, [f32; 3])>,
}

/// What the specialised walk reads for `G` grey channels (see [`Kernel::plain`]).
struct Plain<'k, 'a, T, const G: usize> {
    grey: &'k [GreyView<'a, T>; G],
    /// Per grey channel `(α^em, color·η)`.
    coef: &'k [(f32, [f32; 3]); G],
    /// The one light field, on the voxels.
    field: &'k [u16],
    scale: f32,
}

/// Occupied samples of a specialised walk taken together (see [`Kernel::plain_group`]): the
/// first `len` of `m`, with their cells and segment lengths.
#[derive(Clone, Copy, Debug)]
struct Group {
    m: [usize; LANES],
    len: usize,
    cells: [Cell; LANES],
    delta: [f32; LANES],
}

/// A ray's running sums.
#[derive(Clone, Debug)]
pub struct FastState {
    /// `T_g` per emission group.
    t: Vec<f32>,
    /// Radiance so far (no exposure).
    rad: [f32; 3],
    /// Stopped by adaptive termination.
    spent: bool,
    /// The grey densities at the current sample.
    rho: Vec<f32>,
    /// `σ^em_g` at the current sample.
    sigma: Vec<f32>,
    /// `L_f` at the current sample.
    light: Vec<f32>,
    template: TemplateCache,
}

impl FastState {
    /// Buffers for `ctx`.
    pub fn new(ctx: &ViewContext<'_>) -> Self {
        Self {
            t: vec![1.0; ctx.coeffs.groups],
            rad: [0.0; 3],
            spent: false,
            rho: vec![0.0; ctx.grid.grey_materials.len()],
            sigma: vec![0.0; ctx.coeffs.groups],
            light: vec![0.0; ctx.coeffs.fields.max(1)],
            template: TemplateCache::default(),
        }
    }

    fn reset(&mut self) {
        self.t.iter_mut().for_each(|t| *t = 1.0);
        self.rad = [0.0; 3];
        self.spent = false;
    }
}

/// The corners of a sample: linear voxel indices and weights (4 in a plane, 8 in space).
#[derive(Clone, Copy, Debug)]
struct Corners<const N: usize> {
    idx: [usize; N],
    w: [f32; N],
}

/// One axis of a clamped linear interpolation in `f32` (as [`grid::lerp_axis`]): the lower
/// index, the step to the upper one (0 at a one-voxel axis) and the upper weight.
#[inline(always)]
fn lerp_axis(q: f32, n: usize, stride: usize) -> (usize, usize, f32) {
    if n < 2 {
        return (0, 0, 0.0);
    }
    let qc = q.clamp(0.0, (n - 1) as f32);
    // Through `i32` (a grid axis holds fewer voxels): the conversions each way are then one
    // instruction, and the index the same.
    let i0 = (qc as i32).min(n as i32 - 2);
    (i0 as usize * stride, stride, qc - i0 as f32)
}

/// The nearest index along one axis, clamped (as [`grid::nearest_axis`]).
#[inline(always)]
fn nearest(q: f32, n: usize) -> usize {
    (q.round().max(0.0) as usize).min(n - 1)
}

/// Index coordinates `(x, y, z)` of plane coordinate `k` along axis `p` and in-plane
/// coordinates `(u, v)` along the other two axes in ascending order.
#[inline(always)]
fn in_index_order(p: usize, k: f32, u: f32, v: f32) -> [f32; 3] {
    match p {
        0 => [k, u, v],
        1 => [u, k, v],
        _ => [u, v, k],
    }
}

/// Can a sample in the cell whose lower corner is voxel `index` (linear) meet a grey density
/// or a label, by `map`? (Always, without a map.)
#[inline(always)]
fn occupied(map: Option<CellMap<'_>>, index: usize) -> bool {
    map.is_none_or(|c| c.occupied(index))
}

/// A plane walk in the kernel's terms, shared by the general and the specialised walks: the
/// in-plane axes' sizes and strides, the plane axis' stride, `(u, v)` in `f32` (what
/// `nearest` and `template` round) and in fixed point (where `bilinear` reads its cells: an
/// integer multiply-add a sample, a clamp only near the box's faces, and nearer the `f64`
/// position than `f32` is).
struct PlaneSteps<'w> {
    walk: &'w PlaneWalk,
    /// Sizes of the in-plane axes `a`, `b`.
    n: [usize; 2],
    /// Linear strides of `a`, `b` and the plane axis `p`.
    s: [usize; 3],
    uv0: [f32; 2],
    duv: [f32; 2],
    delta_full: f32,
    /// `(u, v)` at the first plane and their growth per plane in fixed point (see
    /// [`FIXED_ONE`]), what the bilinear cells are read from.
    q0: [i64; 2],
    dq: [i64; 2],
    /// Per in-plane axis `(n − 1)` in fixed point (0 for a one-voxel axis): a coordinate
    /// below it and not negative needs no clamp.
    inner: [u64; 2],
}

/// A bilinear cell as a plane walk reads it: per in-plane axis the lower index times its
/// stride, the step to the upper one and the upper weight in fixed point; and the linear index
/// of its lower corner.
type Cell = ([(usize, usize, i64); 2], usize);

/// One voxel in the fixed point of a bilinear walk's in-plane coordinates: 32 bits of
/// fraction. A sample's position is `q₀ + m·q̇` exactly, so a walk stepped one plane at a
/// time and one computed at any plane read the same cells and weights; rounding `q̇` to
/// `2⁻³²` moves a sample by under `m·2⁻³³` voxel.
const FIXED_BITS: u32 = 32;

/// `2^FIXED_BITS`.
const FIXED_ONE: f64 = (1u64 << FIXED_BITS) as f64;

/// A coordinate in fixed point (saturating far outside any grid).
fn to_fixed(q: f64) -> i64 {
    (q * FIXED_ONE).round() as i64
}

/// [`lerp_fixed`], the same values with fewer instructions for a coordinate inside
/// `[0, inner)` (`inner` = `(n − 1)` in fixed point: no clamp, the lower index its integer
/// part, the weight its fraction), the common case inside the box.
#[inline(always)]
fn lerp_fixed_inner(q: i64, n: usize, stride: usize, inner: u64) -> (usize, usize, i64) {
    // One unsigned comparison for both ends (a negative `q` wraps above `inner`).
    if (q as u64) < inner {
        let fraction = q & ((1i64 << FIXED_BITS) - 1);
        return ((q >> FIXED_BITS) as usize * stride, stride, fraction);
    }
    lerp_fixed(q, n, stride)
}

/// One axis of a bilinear cell from a fixed-point coordinate `q` (as [`lerp_axis`]: clamped
/// to `[0, n − 1]`, the lower index at most `n − 2`): the lower index times `stride`, the step
/// to the upper one (0 at a one-voxel axis) and the upper weight in fixed point (see
/// [`fixed_weight`]).
#[inline(always)]
fn lerp_fixed(q: i64, n: usize, stride: usize) -> (usize, usize, i64) {
    if n < 2 {
        return (0, 0, 0);
    }
    // `max` then `min`, as `clamp` but without its check of the bounds' order.
    let qc = q.max(0).min(((n - 1) as i64) << FIXED_BITS);
    let i0 = (qc >> FIXED_BITS).min(n as i64 - 2);
    (i0 as usize * stride, stride, qc - (i0 << FIXED_BITS))
}

/// A weight in fixed point (at most one voxel) as `f32`: converted only where a sample
/// reads its cell, not for the empty ones.
#[inline(always)]
fn fixed_weight(f: i64) -> f32 {
    f as f32 * (1.0 / FIXED_ONE as f32)
}

impl<'w> PlaneSteps<'w> {
    fn new(walk: &'w PlaneWalk, dims: [usize; 3], strides: [usize; 3]) -> Self {
        let [a, b] = walk.in_plane;
        let p = walk.axis;
        Self {
            walk,
            n: [dims[a], dims[b]],
            s: [strides[a], strides[b], strides[p]],
            uv0: walk.uv_first.map(|x| x as f32),
            duv: walk.duv.map(|x| x as f32),
            delta_full: walk.delta_um as f32,
            q0: walk.uv_first.map(to_fixed),
            dq: walk.duv.map(to_fixed),
            inner: [dims[a], dims[b]].map(|n| (n.max(1) as u64 - 1) << FIXED_BITS),
        }
    }

    /// The length of sample `m`'s segment (none when not above 0).
    #[inline(always)]
    fn delta(&self, m: usize) -> f32 {
        if m == 0 || m + 1 == self.walk.count {
            self.walk.segment_um(m) as f32
        } else {
            self.delta_full
        }
    }

    /// The plane index of sample `m`.
    #[inline(always)]
    fn plane(&self, m: usize) -> usize {
        (self.walk.k_first as isize + m as isize * self.walk.k_step) as usize
    }

    /// The in-plane coordinates `(u, v)` of sample `m`.
    #[inline(always)]
    fn uv(&self, m: usize) -> (f32, f32) {
        let [u0, v0] = self.uv0;
        let [du, dv] = self.duv;
        // `m` through `u32` (a walk has fewer planes): one conversion instruction.
        let m = m as u32 as f32;
        (u0 + m * du, v0 + m * dv)
    }

    /// The in-plane coordinates of sample `m` in fixed point.
    #[inline(always)]
    fn q(&self, m: usize) -> [i64; 2] {
        let m = m as i64;
        [self.q0[0] + m * self.dq[0], self.q0[1] + m * self.dq[1]]
    }

    /// The bilinear cell of sample `m` (on its plane): [`lerp_fixed`] along `a` and `b`, and
    /// the linear index of its lower corner.
    #[inline(always)]
    fn bilinear(&self, m: usize) -> Cell {
        let [na, nb] = self.n;
        let [sa, sb, sp] = self.s;
        let [qa, qb] = self.q(m);
        let [ia, ib] = self.inner;
        let (a0, da, fa) = lerp_fixed_inner(qa, na, sa, ia);
        let (b0, db, fb) = lerp_fixed_inner(qb, nb, sb, ib);
        ([(a0, da, fa), (b0, db, fb)], self.plane(m) * sp + a0 + b0)
    }

    /// The in-plane coordinates of sample `m` as the bilinear cells read them, in `f32`.
    #[inline(always)]
    fn uv_of_cell(&self, m: usize) -> (f32, f32) {
        let [qa, qb] = self.q(m);
        let at = |q: i64| (q as f64 / FIXED_ONE) as f32;
        (at(qa), at(qb))
    }
}

/// The four corners of a bilinear cell from its lower corner `i00`, steps and upper weights:
/// products of weights in [0, 1], never negative (see [`ViewCells`]).
#[inline(always)]
fn bilinear_corners(i00: usize, (da, fa): (usize, f32), (db, fb): (usize, f32)) -> Corners<4> {
    let (ga, gb) = (1.0 - fa, 1.0 - fb);
    Corners {
        idx: [i00, i00 + da, i00 + db, i00 + da + db],
        w: [ga * gb, fa * gb, ga * fb, fa * fb],
    }
}

impl<'a, T: Raw> Kernel<'a, T> {
    /// The kernel of `ctx`; `None` when the grid is not read as `T`.
    pub fn new(ctx: &'a ViewContext<'a>) -> Option<Self> {
        let grid = ctx.grid;
        let grey = grid.grey_views::<T>()?;
        let c = ctx.coeffs;
        let groups = c.groups;
        let coef: Vec<Coef> = (0..c.emit.len())
            .map(|k| Coef {
                em: (0..groups).map(|g| c.em[k * groups + g] as f32).collect(),
                emit: c.emit[k].map(|e| Emit {
                    rgb: e.rgb.map(|x| x as f32),
                    field: e.field,
                    group: e.group,
                }),
            })
            .collect();
        let grey_coef: Vec<Coef> = grid
            .grey_materials
            .iter()
            .map(|&k| coef[k].clone())
            .collect();
        let shared =
            (c.fields <= 1 && groups == 1 && c.mean_group.is_none_or(|g| g == 0)).then(|| Shared {
                grey: grey_coef
                    .iter()
                    .map(|k| (k.em[0], k.emit.map_or([0.0; 3], |e| e.rgb)))
                    .collect(),
            });
        let [nx, ny, _] = grid.dims;
        Some(Self {
            ctx,
            grid,
            grey,
            grey_coef,
            coef,
            labels: grid.label_values(),
            probe: grid.probe.as_ref().zip(grid.probe_material),
            light: ctx
                .light
                .fields
                .iter()
                .map(|f| f.values.as_slice())
                .collect(),
            light_scale: ctx.light.fields.iter().map(|f| f.scale()).collect(),
            light_reduce: ctx.light.lattice.reduce as usize,
            light_dims: ctx.light.lattice.dims,
            l0: ctx.light.l0 as f32,
            bounds: ctx
                .termination
                .emission_bounds
                .iter()
                .map(|&(g, b)| (g, b as f32))
                .collect(),
            background_bound: ctx.termination.background_bound as f32,
            mean_group: c.mean_group,
            shared,
            strides: [1, nx, nx * ny],
            cells: grid.view_cells(),
            prefetch: true,
            specialised: true,
        })
    }

    /// The kernel with the common scene's specialised walk on (`true`, the default) or off
    /// (every scene through the general walks: the same pixels).
    pub fn with_specialised(mut self, on: bool) -> Self {
        self.specialised = on;
        self
    }

    /// The kernel with the prefetch of the voxels a few samples ahead on (`true`, the
    /// default) or off. It pays off for rays that are not neighbours (the refiner's sparse
    /// batches: each sample would wait for memory) and costs for a whole image traced in
    /// Morton order, whose neighbouring rays find the lines in the cache and whose strided
    /// walk the hardware prefetcher follows (a full render of P2 took 0.8× the time without
    /// it; a turn refined in the window's steps 1.0–1.04×). The general walks only: the
    /// specialised walk prefetches each group of occupied samples just before it reads them
    /// (see [`Self::next_group`]), which pays off in both.
    pub fn with_prefetch(mut self, on: bool) -> Self {
        self.prefetch = on;
        self
    }

    /// Prefetches the grey values and the light (on the voxel lattice) at `corners`, the
    /// voxels a sample a few steps on reads, unless its cell (at `corners[0]`) is empty in
    /// `map`.
    #[inline(always)]
    fn prefetch_cell(&self, map: Option<CellMap<'_>>, corners: &[usize]) {
        if corners.first().is_some_and(|&i| occupied(map, i)) {
            self.prefetch_voxels(corners);
        }
    }

    /// Prefetches the grey values and the light (on the voxel lattice) at `voxels`.
    #[inline(always)]
    fn prefetch_voxels(&self, voxels: &[usize]) {
        for g in &self.grey {
            for &i in voxels {
                prefetch(g.values, i);
            }
        }
        if self.light_reduce == 1 {
            for field in &self.light {
                for &i in voxels {
                    prefetch(field, i);
                }
            }
        }
    }

    /// Prefetches the cell sample `m + PREFETCH_PLANES` of a plane walk reads (when the
    /// kernel prefetches and the walk goes that far).
    #[inline(always)]
    fn prefetch_ahead(&self, map: Option<CellMap<'_>>, steps: &PlaneSteps<'_>, m: usize) {
        if self.prefetch && m + PREFETCH_PLANES < steps.walk.count {
            let ahead = m + PREFETCH_PLANES;
            let ([(_, da, _), (_, db, _)], i00) = steps.bilinear(ahead);
            self.prefetch_cell(map, &[i00, i00 + da, i00 + db, i00 + da + db]);
        }
    }

    /// The map of the occupied cells of `shape` (none without a map: nothing skipped).
    fn cell_map(&self, shape: CellShape) -> Option<CellMap<'a>> {
        self.cells.map(|c| c.map(shape))
    }

    /// `T̄` of `st` (1 when the scene does not need it).
    #[inline(always)]
    fn mean_t(&self, st: &FastState) -> f32 {
        self.mean_group.map_or(1.0, |g| st.t[g])
    }

    /// Adaptive termination (see [`super::integrator`]): can what the ray may still add be
    /// neglected?
    #[inline(always)]
    fn can_stop(&self, st: &FastState) -> bool {
        let mut rest = self.mean_t(st) * self.background_bound;
        for &(g, b) in &self.bounds {
            rest += st.t[g] * b;
        }
        rest < LIMIT
    }

    /// The light of every field at the corners `c` (the light lattice is the voxel grid), or at
    /// index coordinates `q` on a reduced lattice, into `out`.
    #[inline(always)]
    fn light_at<const N: usize>(&self, c: &Corners<N>, q: [f32; 3], out: &mut [f32]) {
        if self.light.is_empty() {
            out.iter_mut().for_each(|l| *l = self.l0);
        } else if self.light_reduce == 1 {
            for ((l, field), &scale) in out.iter_mut().zip(&self.light).zip(&self.light_scale) {
                let mut x = 0.0;
                for n in 0..N {
                    x += c.w[n] * f32::from(field[c.idx[n]]);
                }
                *l = x * scale;
            }
        } else {
            let r = self.light_reduce as f32;
            let off = (r - 1.0) * 0.5;
            let [nx, ny, nz] = self.light_dims;
            let lc = q.map(|x| (x - off) / r);
            let (x0, dx, fx) = lerp_axis(lc[0], nx, 1);
            let (y0, dy, fy) = lerp_axis(lc[1], ny, nx);
            let (z0, dz, fz) = lerp_axis(lc[2], nz, nx * ny);
            let base = x0 + y0 + z0;
            for ((l, field), &scale) in out.iter_mut().zip(&self.light).zip(&self.light_scale) {
                let at = |i: usize| f32::from(field[i]);
                let c00 = at(base) + fx * (at(base + dx) - at(base));
                let c10 = at(base + dy) + fx * (at(base + dy + dx) - at(base + dy));
                let c01 = at(base + dz) + fx * (at(base + dz + dx) - at(base + dz));
                let c11 = at(base + dz + dy) + fx * (at(base + dz + dy + dx) - at(base + dz + dy));
                let lo = c00 + fy * (c10 - c00);
                let hi = c01 + fy * (c11 - c01);
                *l = (lo + fz * (hi - lo)) * scale;
            }
        }
    }

    /// The grey densities at corners `c` into `st.rho`; true when any is non-zero.
    #[inline(always)]
    fn grey_at<const N: usize>(&self, c: &Corners<N>, st: &mut FastState) -> bool {
        let mut any = false;
        for (rho, g) in st.rho.iter_mut().zip(&self.grey) {
            let mut x = 0.0;
            for n in 0..N {
                x += c.w[n] * g.at(c.idx[n]);
            }
            *rho = g.density(x);
            any |= *rho > 0.0;
        }
        any
    }

    /// [`Self::grey_at`], or densities 0 without reading them when the sample's cell is
    /// `clear` (see [`ViewCells`]).
    #[inline(always)]
    fn grey_unless_clear<const N: usize>(
        &self,
        c: &Corners<N>,
        clear: bool,
        st: &mut FastState,
    ) -> bool {
        if clear {
            st.rho.iter_mut().for_each(|r| *r = 0.0);
            return false;
        }
        self.grey_at(c, st)
    }

    /// One segment of length `delta` whose densities are `st.rho` (grey), `label` and
    /// `probe`; `light` fills the light fields when something emits. Returns true when the
    /// ray can stop.
    #[inline(always)]
    fn segment(
        &self,
        st: &mut FastState,
        label: Option<usize>,
        probe: f32,
        delta: f32,
        light: impl FnOnce(&mut [f32]),
    ) -> bool {
        if let Some(shared) = &self.shared {
            let mut sigma = 0.0;
            let mut em = [0.0f32; 3];
            for (&rho, &(a, rgb)) in st.rho.iter().zip(&shared.grey) {
                sigma += a * rho;
                for (e, c) in em.iter_mut().zip(rgb) {
                    *e += c * rho;
                }
            }
            let mut extra = |k: usize, rho: f32| {
                let c = &self.coef[k];
                sigma += c.em[0] * rho;
                if let Some(e) = c.emit {
                    for (x, c) in em.iter_mut().zip(e.rgb) {
                        *x += c * rho;
                    }
                }
            };
            if let Some(k) = label {
                extra(k, 1.0);
            }
            if probe > 0.0
                && let Some((_, k)) = self.probe
            {
                extra(k, probe);
            }
            let e = exp(-sigma * delta);
            if em != [0.0; 3] {
                light(&mut st.light);
                let a = st.light[0] * st.t[0] * weight(sigma, delta, e);
                for (r, e) in st.rad.iter_mut().zip(em) {
                    *r += e * a;
                }
            }
            if sigma > 0.0 {
                st.t[0] *= e;
                return self.can_stop(st);
            }
            return false;
        }
        self.segment_general(st, label, probe, delta, light)
    }

    /// [`Self::segment`] for any number of light fields and emission groups.
    fn segment_general(
        &self,
        st: &mut FastState,
        label: Option<usize>,
        probe: f32,
        delta: f32,
        light: impl FnOnce(&mut [f32]),
    ) -> bool {
        let FastState {
            t,
            rad,
            rho,
            sigma,
            light: l,
            ..
        } = st;
        sigma.iter_mut().for_each(|s| *s = 0.0);
        let each = |f: &mut dyn FnMut(&Coef, f32)| {
            for (&r, c) in rho.iter().zip(&self.grey_coef) {
                if r > 0.0 {
                    f(c, r);
                }
            }
            if let Some(k) = label {
                f(&self.coef[k], 1.0);
            }
            if probe > 0.0
                && let Some((_, k)) = self.probe
            {
                f(&self.coef[k], probe);
            }
        };
        let mut emits = false;
        each(&mut |c, r| {
            for (s, &a) in sigma.iter_mut().zip(&c.em) {
                *s += a * r;
            }
            emits |= c.emit.is_some();
        });
        if emits {
            light(l);
            each(&mut |c, r| {
                if let Some(e) = c.emit {
                    let s = sigma[e.group];
                    let w = weight(s, delta, exp(-s * delta));
                    let a = r * l[e.field] * t[e.group] * w;
                    for (x, c) in rad.iter_mut().zip(e.rgb) {
                        *x += c * a;
                    }
                }
            });
        }
        let mut absorbed = false;
        for (tg, &s) in t.iter_mut().zip(sigma.iter()) {
            if s > 0.0 {
                *tg *= exp(-s * delta);
                absorbed = true;
            }
        }
        absorbed && self.can_stop(st)
    }

    /// The probe's density at the corners `ijk` with weights `w` (trilinear or bilinear).
    #[inline]
    fn probe_at<const N: usize>(&self, ijk: &[[usize; 3]; N], w: &[f32; N]) -> f32 {
        let Some((block, _)) = self.probe else {
            return 0.0;
        };
        let mut x = 0.0;
        for n in 0..N {
            let [i, j, k] = ijk[n];
            x += w[n] * block.get(i, j, k);
        }
        x.clamp(0.0, 1.0)
    }

    /// The label material of voxel `idx`, if any.
    #[inline(always)]
    fn label_of(&self, idx: usize) -> Option<usize> {
        let m = self.labels?[idx];
        (m != 0).then(|| usize::from(m) - 1)
    }

    /// March `ray` over `span` on the voxel-centre planes (template, nearest, bilinear).
    fn march_planes(&self, ray: &Ray, span: (f64, f64), st: &mut FastState) -> u64 {
        let g = self.grid;
        let Some(walk) = PlaneWalk::new(&self.ctx.volume_box, ray, span) else {
            return 0;
        };
        if let Some(samples) = self.march_plain(&walk, st) {
            return samples;
        }
        let [a, b] = walk.in_plane;
        let p = walk.axis;
        let steps = PlaneSteps::new(&walk, g.dims, self.strides);
        let [na, nb] = steps.n;
        let [sa, sb, sp] = steps.s;
        let interp = self.ctx.interp;
        let map = self.cell_map(if interp == Interp::Bilinear {
            CellShape::Square(p)
        } else {
            CellShape::Voxel
        });
        let mut template = std::mem::take(&mut st.template);
        let offsets: &[[isize; 2]] = if interp == Interp::Template {
            template.get(walk.duv, walk.count)
        } else {
            &[]
        };
        let start = [
            grid::nearest_axis(walk.uv_first[0], na) as isize,
            grid::nearest_axis(walk.uv_first[1], nb) as isize,
        ];
        let mut samples = 0;
        for m in 0..walk.count {
            let delta = steps.delta(m);
            if delta <= 0.0 {
                continue;
            }
            let k = steps.plane(m);
            let (u, v) = steps.uv(m);
            // The sample's index coordinates, built only where a reduced light lattice reads
            // them (a write by a variable axis then a whole read stalls store forwarding).
            let q = |u: f32, v: f32| in_index_order(p, k as f32, u, v);
            samples += 1;
            self.prefetch_ahead(map, &steps, m);
            let stop = if interp == Interp::Bilinear {
                // Where the cell is read from (the fixed point's position, for its label and
                // a reduced light lattice).
                let (u, v) = steps.uv_of_cell(m);
                let ([(a0, da, fa), (b0, db, fb)], i00) = steps.bilinear(m);
                let (fa, fb) = (fixed_weight(fa), fixed_weight(fb));
                let clear = !occupied(map, i00);
                if clear && self.probe.is_none() {
                    continue;
                }
                let c = bilinear_corners(i00, (da, fa), (db, fb));
                let any = self.grey_unless_clear(&c, clear, st);
                let label = self.labels.filter(|_| !clear).and_then(|_| {
                    self.label_of(k * sp + nearest(u, na) * sa + nearest(v, nb) * sb)
                });
                let probe = if self.probe.is_some() {
                    let ia = a0 / sa.max(1);
                    let ib = b0 / sb.max(1);
                    let ia1 = ia + usize::from(da > 0);
                    let ib1 = ib + usize::from(db > 0);
                    let ijk = |x: usize, y: usize| {
                        let mut o = [0; 3];
                        o[p] = k;
                        o[a] = x;
                        o[b] = y;
                        o
                    };
                    self.probe_at(
                        &[ijk(ia, ib), ijk(ia1, ib), ijk(ia, ib1), ijk(ia1, ib1)],
                        &c.w,
                    )
                } else {
                    0.0
                };
                if !any && label.is_none() && probe == 0.0 {
                    continue;
                }
                self.segment(st, label, probe, delta, |out| {
                    self.light_at(&c, q(u, v), out)
                })
            } else {
                let (ia, ib) = match offsets.get(m) {
                    Some(off) => (
                        (start[0] + off[0]).clamp(0, na as isize - 1) as usize,
                        (start[1] + off[1]).clamp(0, nb as isize - 1) as usize,
                    ),
                    None => (nearest(u, na), nearest(v, nb)),
                };
                let idx = k * sp + ia * sa + ib * sb;
                let clear = !occupied(map, idx);
                if clear && self.probe.is_none() {
                    continue;
                }
                let c = Corners {
                    idx: [idx],
                    w: [1.0],
                };
                let any = self.grey_unless_clear(&c, clear, st);
                let label = self
                    .labels
                    .filter(|_| !clear)
                    .and_then(|_| self.label_of(idx));
                let probe = if self.probe.is_some() {
                    let mut o = [0; 3];
                    o[p] = k;
                    o[a] = ia;
                    o[b] = ib;
                    self.probe_at(&[o], &[1.0])
                } else {
                    0.0
                };
                if !any && label.is_none() && probe == 0.0 {
                    continue;
                }
                self.segment(st, label, probe, delta, |out| {
                    self.light_at(&c, q(ia as f32, ib as f32), out)
                })
            };
            if stop {
                st.spent = true;
                break;
            }
        }
        st.template = template;
        samples
    }

    /// The common scene's bilinear walk, specialised for its number of channels (see
    /// [`Self::march_bilinear_plain`]); `None` for another mode or scene.
    fn march_plain(&self, walk: &PlaneWalk, st: &mut FastState) -> Option<u64> {
        if !self.specialised || self.ctx.interp != Interp::Bilinear {
            return None;
        }
        match self.grey.len() {
            1 => self.march_bilinear_plain::<1>(walk, st),
            2 => self.march_bilinear_plain::<2>(walk, st),
            3 => self.march_bilinear_plain::<3>(walk, st),
            4 => self.march_bilinear_plain::<4>(walk, st),
            _ => None,
        }
    }

    /// The occupancy of the cells samples `start..end` of a walk read (at most 64): bit `j`
    /// set when sample `start + j`'s cell can meet a density. Without branches on the
    /// bits, so the loads overlap and no guess about an empty cell is ever wrong.
    #[inline(always)]
    fn occupancy(
        map: Option<CellMap<'_>>,
        steps: &PlaneSteps<'_>,
        start: usize,
        end: usize,
    ) -> u64 {
        debug_assert!(end - start <= 64);
        let Some(cells) = map else {
            return u64::MAX >> (64 - (end - start));
        };
        let mut mask = 0u64;
        for m in start..end {
            let (_, i00) = steps.bilinear(m);
            mask |= u64::from(cells.occupied(i00)) << (m - start);
        }
        mask
    }

    /// The bilinear walk of [`Self::march_planes`] for the common scene, `G` grey channels
    /// sharing one light field on the voxels and one emission group, no labels and no probe:
    /// the same samples and the same arithmetic in the same order (so the same bits), with the
    /// channels in fixed-size arrays the compiler keeps in registers. `None` (nothing done)
    /// for any other scene. Never inlined: compiled apart from the general walk, its loop
    /// keeps its state in registers.
    ///
    /// It walks in two phases, 64 samples at a time: first the occupancy bit of every
    /// sample's cell (the square of four voxels it reads in its plane, [`CellShape::Square`])
    /// into a mask ([`Self::occupancy`], no branch on a bit), then only the occupied samples,
    /// in order. In one loop the branch on each bit was often mispredicted (P2's background
    /// noise makes 26 % of the samples occupied, scattered along the ray);
    /// in two, a full render of P2's view took 0.86× the time (medians of 10 renders
    /// alternated in one process). The occupied samples are taken [`LANES`] at a time
    /// ([`Self::plain_group`]): their reads and what they add in vectors, only the sums
    /// along the ray one sample after the other: 0.91× the time of one sample at a time with
    /// libm's `expf` (medians 201 against 222 ms of 30 full renders of P2's view alternated
    /// in one process, faster in 23 of the 30 pairs). What it saves is mostly the calls to
    /// `expf` (one sample at a time with [`lanes::exp`] inline is as slow as with them); the
    /// loads' waits stay (`perf annotate`: a fifth of the walk's samples on the first load of a
    /// group's light, a tenth on the occupancy bits'). Every group prefetches its cells (the
    /// lower and upper corners, whose lines hold the other two but at a line's end) before
    /// reading them ([`Self::next_group`]), whatever the batch.
    #[inline(never)]
    fn march_bilinear_plain<const G: usize>(
        &self,
        walk: &PlaneWalk,
        st: &mut FastState,
    ) -> Option<u64> {
        let plain = self.plain::<G>()?;
        let steps = PlaneSteps::new(walk, self.grid.dims, self.strides);
        let map = self.cell_map(CellShape::Square(walk.axis));
        let count = walk.count;
        // The samples of `0..upto` that have a segment (only the end planes may not).
        let counted = |upto: usize| {
            let mut n = upto as u64;
            if upto > 0 && steps.delta(0) <= 0.0 {
                n -= 1;
            }
            if count > 1 && upto == count && steps.delta(count - 1) <= 0.0 {
                n -= 1;
            }
            n
        };
        let mut start = 0;
        while start < count {
            let end = (start + 64).min(count);
            let mut bits = Self::occupancy(map, &steps, start, end);
            loop {
                let group = self.next_group(&steps, &mut bits, start);
                if group.len == 0 {
                    break;
                }
                if let Some(m) = self.plain_group(&plain, &group, st) {
                    st.spent = true;
                    return Some(counted(m + 1));
                }
            }
            start = end;
        }
        Some(counted(count))
    }

    /// The next occupied samples of `bits` (samples `start + j` for bit `j`) with a segment,
    /// up to [`LANES`] of them, taken off `bits`; their cells computed and prefetched, so that
    /// the group's misses overlap when it reads them (0.92–0.97× the time of a full render of
    /// P2 without, medians of 24 alternated in one process, faster in 19 of 24 pairs twice; P1,
    /// in the cache, the same). Prefetching the next group's cells before reading these
    /// changed nothing (medians 181.8 against 181.2 ms).
    #[inline(always)]
    fn next_group(&self, steps: &PlaneSteps<'_>, bits: &mut u64, start: usize) -> Group {
        let mut group = Group {
            m: [0; LANES],
            len: 0,
            cells: [([(0, 0, 0); 2], 0); LANES],
            delta: [0.0; LANES],
        };
        while *bits != 0 && group.len < LANES {
            let m = start + bits.trailing_zeros() as usize;
            *bits &= *bits - 1;
            let delta = steps.delta(m);
            if delta > 0.0 {
                let cell = steps.bilinear(m);
                let ([(_, da, _), (_, db, _)], i00) = cell;
                self.prefetch_voxels(&[i00, i00 + da + db]);
                group.m[group.len] = m;
                group.cells[group.len] = cell;
                group.delta[group.len] = delta;
                group.len += 1;
            }
        }
        group
    }

    /// What the specialised walk reads, when the scene is its own: `G` grey channels sharing
    /// one light field on the voxels and one emission group, no labels and no probe.
    #[inline(always)]
    fn plain<const G: usize>(&self) -> Option<Plain<'_, 'a, T, G>> {
        let shared = self.shared.as_ref()?;
        if self.labels.is_some() || self.probe.is_some() || self.light_reduce != 1 {
            return None;
        }
        let ([field], [scale]) = (self.light.as_slice(), self.light_scale.as_slice()) else {
            return None;
        };
        Some(Plain {
            grey: self.grey.as_slice().try_into().ok()?,
            coef: shared.grey.as_slice().try_into().ok()?,
            field,
            scale: *scale,
        })
    }

    /// The occupied samples `group` (at most [`LANES`], in order) of a specialised walk:
    /// what each reads and what it adds computed for all of them at once in vectors
    /// ([`lanes`]), then added to the ray's sums in order. The same arithmetic as one sample
    /// at a time (the general walks' [`Self::segment`]), so the same bits. Returns the sample
    /// after which the ray can stop, if one.
    #[inline(always)]
    fn plain_group<const G: usize>(
        &self,
        plain: &Plain<'_, 'a, T, G>,
        group: &Group,
        st: &mut FastState,
    ) -> Option<usize> {
        // Lanes past the group repeat its last sample; their values are not used.
        let mut fa = [0.0f32; LANES];
        let mut fb = [0.0f32; LANES];
        let mut lit = [[0.0f32; LANES]; 4];
        let mut grey = [[[0.0f32; LANES]; 4]; G];
        let mut delta = [0.0f32; LANES];
        for l in 0..LANES {
            let k = l.min(group.len - 1);
            let ([(_, da, qa), (_, db, qb)], i00) = group.cells[k];
            fa[l] = fixed_weight(qa);
            fb[l] = fixed_weight(qb);
            for (n, i) in [i00, i00 + da, i00 + db, i00 + da + db]
                .into_iter()
                .enumerate()
            {
                lit[n][l] = f32::from(plain.field[i]);
                for (g, gv) in grey.iter_mut().zip(plain.grey) {
                    g[n][l] = gv.at(i);
                }
            }
            delta[l] = group.delta[k];
        }
        // As `bilinear_corners`: products of weights in [0, 1].
        let (fa, fb) = (Lanes::from_array(fa), Lanes::from_array(fb));
        let (ga, gb) = (1.0 - fa, 1.0 - fb);
        let w = [ga * gb, fa * gb, ga * fb, fa * fb];
        let mut light = Lanes::splat(0.0);
        for (w, l) in w.iter().zip(lit) {
            light += *w * Lanes::from_array(l);
        }
        let zero = Lanes::splat(0.0);
        let mut any = zero.simd_ne(zero);
        let mut sigma = zero;
        let mut em = [zero; 3];
        for ((g, gv), &(alpha, rgb)) in grey.iter().zip(plain.grey).zip(plain.coef) {
            let mut x = zero;
            for (w, v) in w.iter().zip(g) {
                x += *w * Lanes::from_array(*v);
            }
            // `GreyView::density`; `max` and `min` agree with its `clamp` but for the sign
            // of a zero, which adds nothing below.
            let rho = ((x - gv.lo) * gv.scale).max(zero).min(Lanes::splat(1.0));
            any |= rho.simd_gt(zero);
            sigma += alpha * rho;
            for (e, c) in em.iter_mut().zip(rgb) {
                *e += c * rho;
            }
        }
        let delta = Lanes::from_array(delta);
        let e = lanes::exp_lanes(-sigma * delta);
        let a = light * plain.scale;
        let weights = lanes::weight_lanes(sigma, delta, e).to_array();
        let shine =
            (any & (em[0].simd_ne(zero) | em[1].simd_ne(zero) | em[2].simd_ne(zero))).to_bitmask();
        let dims = (any & sigma.simd_gt(zero)).to_bitmask();
        let (e, a) = (e.to_array(), a.to_array());
        let em = em.map(Lanes::to_array);
        for (l, &m) in group.m[..group.len].iter().enumerate() {
            if shine & (1 << l) != 0 {
                let a = a[l] * st.t[0] * weights[l];
                for (r, e) in st.rad.iter_mut().zip(&em) {
                    *r += e[l] * a;
                }
            }
            if dims & (1 << l) != 0 {
                st.t[0] *= e[l];
                if self.can_stop(st) {
                    return Some(m);
                }
            }
        }
        None
    }

    /// March `ray` over `span` in equal DDA steps of one finest voxel, trilinear samples at
    /// each segment's midpoint (as [`super::integrator::march_uniform`]).
    fn march_dda(&self, ray: &Ray, (t_in, t_out): (f64, f64), st: &mut FastState) -> u64 {
        let g = self.grid;
        let step = super::trilinear::view_step_um(g.spacing_um, ray.dir);
        let length = t_out - t_in;
        if length <= 0.0 || step <= 0.0 {
            return 0;
        }
        let n = (length / step).ceil().max(1.0) as u64;
        let delta = length / n as f64;
        let vb = &self.ctx.volume_box;
        let q_at = |t: f64| vb.index_coords_of_world(ray.origin_in_world + ray.dir * t);
        let q0 = q_at(t_in + 0.5 * delta);
        let q1 = q_at(t_in + 1.5 * delta);
        let dq: [f32; 3] = std::array::from_fn(|a| (q1[a] - q0[a]) as f32);
        let q0 = q0.map(|x| x as f32);
        let [nx, ny, nz] = g.dims;
        let [_, sy, sz] = self.strides;
        let delta = delta as f32;
        let map = self.cell_map(CellShape::Cube);
        for i in 0..n {
            let q: [f32; 3] = std::array::from_fn(|a| q0[a] + i as f32 * dq[a]);
            if self.prefetch && i + (PREFETCH_PLANES as u64) < n {
                // The cell this ray reads a few steps on.
                let ahead = (i + PREFETCH_PLANES as u64) as f32;
                let (x0, dx, _) = lerp_axis(q0[0] + ahead * dq[0], nx, 1);
                let (y0, dy, _) = lerp_axis(q0[1] + ahead * dq[1], ny, sy);
                let (z0, dz, _) = lerp_axis(q0[2] + ahead * dq[2], nz, sz);
                let i000 = x0 + y0 + z0;
                let [r0, r1, r2, r3] = [i000, i000 + dy, i000 + dz, i000 + dy + dz];
                self.prefetch_cell(map, &[r0, r0 + dx, r1, r1 + dx, r2, r2 + dx, r3, r3 + dx]);
            }
            let (x0, dx, fx) = lerp_axis(q[0], nx, 1);
            let (y0, dy, fy) = lerp_axis(q[1], ny, sy);
            let (z0, dz, fz) = lerp_axis(q[2], nz, sz);
            let i000 = x0 + y0 + z0;
            let clear = !occupied(map, i000);
            if clear && self.probe.is_none() {
                continue;
            }
            let (gx, gy, gz) = (1.0 - fx, 1.0 - fy, 1.0 - fz);
            let c = Corners {
                idx: [
                    i000,
                    i000 + dx,
                    i000 + dy,
                    i000 + dy + dx,
                    i000 + dz,
                    i000 + dz + dx,
                    i000 + dz + dy,
                    i000 + dz + dy + dx,
                ],
                w: [
                    gx * gy * gz,
                    fx * gy * gz,
                    gx * fy * gz,
                    fx * fy * gz,
                    gx * gy * fz,
                    fx * gy * fz,
                    gx * fy * fz,
                    fx * fy * fz,
                ],
            };
            let any = self.grey_unless_clear(&c, clear, st);
            let label = self.labels.filter(|_| !clear).and_then(|_| {
                self.label_of(nearest(q[0], nx) + nearest(q[1], ny) * sy + nearest(q[2], nz) * sz)
            });
            let probe = if self.probe.is_some() {
                let (i, j, k) = (x0, y0 / sy, z0 / sz);
                let (i1, j1, k1) = (i + dx, j + usize::from(dy > 0), k + usize::from(dz > 0));
                self.probe_at(
                    &[
                        [i, j, k],
                        [i1, j, k],
                        [i, j1, k],
                        [i1, j1, k],
                        [i, j, k1],
                        [i1, j, k1],
                        [i, j1, k1],
                        [i1, j1, k1],
                    ],
                    &c.w,
                )
            } else {
                0.0
            };
            if !any && label.is_none() && probe == 0.0 {
                continue;
            }
            if self.segment(st, label, probe, delta, |out| self.light_at(&c, q, out)) {
                st.spent = true;
                return i + 1;
            }
        }
        n
    }

    /// March `ray` over `span` with the context's mode.
    fn march(&self, ray: &Ray, span: (f64, f64), st: &mut FastState) -> u64 {
        if st.spent {
            return 0;
        }
        // Every mode named, so a new one does not compile until it has its walk here.
        match self.ctx.interp {
            // The renderer traces the reference with the f64 integrator, never here.
            Interp::Trilinear | Interp::Reference => self.march_dda(ray, span, st),
            Interp::Template | Interp::Nearest | Interp::Bilinear => {
                self.march_planes(ray, span, st)
            }
        }
    }

    /// SPEC §3.3 + §3.5 for one view ray (as [`ViewContext::trace`]): the volume, then the
    /// table with its mirror's second view, or the background attenuated by `T̄`.
    pub fn trace(
        &self,
        ray: &Ray,
        st: &mut FastState,
        scratch: &mut super::integrator::Scratch,
    ) -> RayResult {
        let ctx = self.ctx;
        st.reset();
        let mut result = RayResult::default();
        let half = ctx.volume_box.half_extent_um;
        if let Some(span) = box_interval(ray, half) {
            result.met = true;
            result.samples += self.march(ray, span, st);
        }
        let direct = st.rad.map(f64::from);
        let t_bar = f64::from(self.mean_t(st));
        let mut rgb = direct;
        match ctx
            .table
            .and_then(|t| table::hit(t, ray, half).map(|h| (t, h)))
        {
            Some((tbl, (_, p))) => {
                result.met = true;
                let (l_bar, n) = table::mean_light_from_fields(ctx, p, scratch);
                result.samples += n;
                for (c, albedo) in rgb.iter_mut().zip(tbl.albedo) {
                    *c += albedo * l_bar * t_bar;
                }
                if tbl.mirror > 0.0 {
                    let reflected = table::reflect(ray, p);
                    if let Some((a, b)) = box_interval(&reflected, half) {
                        let span = (a.max(0.0), b);
                        if span.1 > span.0 {
                            result.samples += self.march(&reflected, span, st);
                        }
                    }
                    let t_bar2 = f64::from(self.mean_t(st));
                    let seen = st.rad.map(f64::from);
                    for (c, out) in rgb.iter_mut().enumerate() {
                        *out += tbl.mirror * (seen[c] - direct[c] + ctx.background[c] * t_bar2);
                    }
                }
            }
            None => {
                for (c, bg) in rgb.iter_mut().zip(ctx.background) {
                    *c += bg * t_bar;
                }
            }
        }
        result.rgb = rgb.map(|x| x * ctx.exposure);
        result
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Coordinates around every place the clamp and the index change: the faces, each voxel
    /// centre and its neighbours in fixed point, and far outside.
    fn coordinates(n: usize) -> Vec<i64> {
        let one = 1i64 << FIXED_BITS;
        let mut q = vec![i64::MIN / 4, -5 * one, -1, 0, 1, i64::MAX / 4];
        for i in 0..=n as i64 {
            for d in [-one / 2, -3, -1, 0, 1, 3, one / 3] {
                q.push(i * one + d);
            }
        }
        q
    }

    #[test]
    fn the_inner_fast_path_reads_the_clamped_cell() {
        for n in [1usize, 2, 3, 7, 512] {
            let inner = (n.max(1) as u64 - 1) << FIXED_BITS;
            for q in coordinates(n) {
                assert_eq!(
                    lerp_fixed_inner(q, n, 5, inner),
                    lerp_fixed(q, n, 5),
                    "n {n}, q {q}"
                );
            }
        }
    }

    #[test]
    fn the_fixed_point_cell_is_the_float_cell() {
        // The same lower index (away from an index change, where the two roundings may part)
        // and the same weight to f32 rounding of a coordinate below 512.
        for n in [1usize, 2, 3, 7, 512] {
            for q in coordinates(n) {
                let x = q as f64 / FIXED_ONE;
                if (x - x.round()).abs() < 1e-4 && x > 0.5 && x < n as f64 - 1.5 {
                    continue;
                }
                let (i_fixed, step_fixed, f_fixed) = lerp_fixed(q, n, 5);
                let (i_float, step_float, f_float) = lerp_axis(x as f32, n, 5);
                assert_eq!((i_fixed, step_fixed), (i_float, step_float), "n {n}, q {x}");
                assert!(
                    (fixed_weight(f_fixed) - f_float).abs() < 1e-4,
                    "n {n}, q {x}: {} against {f_float}",
                    fixed_weight(f_fixed)
                );
            }
        }
    }
}
