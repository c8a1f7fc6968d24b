//! Selective re-illumination (the paper's): after the densities changed inside a few blocks,
//! retrace only the template rays through them, reusing their entry/exit indices, reading σ
//! from the new densities directly; the result equals a full illumination bit for bit.

use super::{LayerSampling, RayState, Template, TemplateIlluminator, mean_quantised};
use crate::illumination::lattice::{LatticeRead, LatticeSigma, LightFrame, OnVoxels, SigmaGrid};
use crate::illumination::sigma::SigmaSource;
use crate::illumination::{LightField, LightLattice, quantise};
use crate::memory::MemoryError;
use crate::model::{Counters, IndexBox};
use rayon::prelude::*;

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

/// A marked point a retraced ray lit: `(point, field, value(exp(−τ)))`.
type Lit<V> = (usize, usize, V);

impl TemplateIlluminator {
    /// [`Self::reilluminate_fields`] of the one field of the σ grid `sigma`.
    pub fn reilluminate(
        &self,
        sigma: &SigmaGrid<'_>,
        l0: f32,
        blocks: &[IndexBox],
        field: &mut LightField,
        counters: &Counters,
    ) -> Result<ChangedLight, MemoryError> {
        self.reilluminate_fields(sigma, l0, blocks, std::slice::from_mut(field), counters)
    }

    /// Selective re-illumination: retrace only the rays whose paths meet the changed blocks
    /// (project the blocks onto the base plane = the refresh surface), reusing their
    /// entry/exit indices, reading σ from `sigma` (the new densities) where they pass.
    /// Afterwards `fields` (one per field of `sigma`) equal [`Self::illuminate_fields`] of
    /// `sigma` bit for bit. Returns what changed (the same points for every field).
    ///
    /// `blocks` are voxel index boxes of the volume (clamped to it) outside which σ is what
    /// `fields` were computed with. Fields of another shape, number or `L0` are recomputed in
    /// full (and everything is reported changed): that alone allocates whole fields, and can
    /// fail for want of memory.
    pub fn reilluminate_fields<S: SigmaSource>(
        &self,
        sigma: &S,
        l0: f32,
        blocks: &[IndexBox],
        fields: &mut [LightField],
        counters: &Counters,
    ) -> Result<ChangedLight, MemoryError> {
        let tcount = self.templates.len();
        let n = self.frame.len();
        if fields.len() != sigma.fields()
            || fields.iter().any(|f| {
                f.lattice != self.lattice() || f.values.len() != n || f.l0.to_bits() != l0.to_bits()
            })
        {
            return self.illuminate_whole(sigma, l0, fields, counters);
        }
        // 1. The changed blocks on the lattice, and the points of the rays that meet them.
        let boxes = self.canonical_blocks(blocks);
        if boxes.is_empty() {
            return Ok(ChangedLight::none(self.lattice(), tcount));
        }
        let (mask, refresh) = self.mark_changed_points(&boxes);
        // 2. Every template's rays through a marked point (what a marked point's mean is made
        // of); on a reduced lattice, σ where those rays read it.
        let (traced, canon_bounds) = self.rays_through(&mask);
        // 3. The marked points recomputed exactly as `illuminate_fields` computes them.
        let (rays_total, samples) = if self.reduce <= 1 {
            self.retrace_marked(&traced, &OnVoxels(sigma), l0, &mask, fields)
        } else {
            let window = self.frame.real_box(&canon_bounds);
            let sig = LatticeSigma::new(sigma, &self.frame, self.reduce, window);
            self.retrace_marked(&traced, &sig, l0, &mask, fields)
        };
        if rays_total > 0 {
            Counters::add(&counters.light_fields_built, fields.len() as u64);
        }
        Counters::add(&counters.light_rays, rays_total);
        Counters::add(&counters.samples, samples);
        Ok(ChangedLight {
            lattice: self.lattice(),
            bounds: mask.bounds(&self.frame),
            points: mask.count(),
            rays_retraced: rays_total,
            refresh,
            mask,
        })
    }

    /// Fields of another shape than this illuminator's: recomputed in full on `sigma`, every
    /// point reported changed.
    fn illuminate_whole<S: SigmaSource>(
        &self,
        sigma: &S,
        l0: f32,
        fields: &mut [LightField],
        counters: &Counters,
    ) -> Result<ChangedLight, MemoryError> {
        let whole = self.illuminate_fields(sigma, l0, counters)?;
        for (field, new) in fields.iter_mut().zip(whole) {
            *field = new;
        }
        let rays = self
            .templates
            .iter()
            .map(|t| {
                (0..t.path.ray_count())
                    .filter(|&r| t.indices.hits(r))
                    .count() as u64
            })
            .sum();
        Ok(ChangedLight::all(
            self.lattice(),
            rays,
            self.templates.len(),
        ))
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

    /// Recompute the points of `mask` in `fields` exactly as [`Self::illuminate_fields`] does:
    /// with one template each point's value from its ray (0 when the ray's light was spent
    /// before it); with more, each template's contribution (its rays `traced`) summed in
    /// `f32` in template order, then the mean. Returns the rays traced and the σ samples
    /// taken.
    fn retrace_marked<L: LatticeRead>(
        &self,
        traced: &[Vec<usize>],
        sig: &L,
        l0: f32,
        mask: &BitMask,
        fields: &mut [LightField],
    ) -> (u64, u64) {
        let unit = LightField::unit(l0);
        let f_n = fields.len();
        let mut rays_total = 0u64;
        let mut samples = 0u64;
        if let ([tm], [rays]) = (self.templates.as_slice(), traced) {
            for field in fields.iter_mut() {
                for idx in mask.ones() {
                    if let Some(x) = field.values.get_mut(idx) {
                        *x = 0;
                    }
                }
            }
            let (s, lit) = self.retrace_rays(tm, rays, sig, mask, |l| quantise(l, unit));
            samples += s;
            rays_total += rays.len() as u64;
            for (idx, f, v) in lit.into_iter().flatten() {
                if let Some(x) = fields
                    .get_mut(f)
                    .and_then(|field| field.values.get_mut(idx))
                {
                    *x = v;
                }
            }
            return (rays_total, samples);
        }
        // The marked points' sums, `F` per point in the mask's order.
        let rank = mask.ranks();
        let mut acc = vec![0f32; mask.count() * f_n];
        for (tm, rays) in self.templates.iter().zip(traced) {
            let (s, lit) = self.retrace_rays(tm, rays, sig, mask, |l| l as f32);
            samples += s;
            rays_total += rays.len() as u64;
            // One contribution per point and template: the order within a template is free.
            for (idx, f, l) in lit.into_iter().flatten() {
                if let Some(x) = acc.get_mut(mask.rank(&rank, idx) * f_n + f) {
                    *x += l;
                }
            }
        }
        let templates = self.templates.len() as f32;
        for (r, idx) in mask.ones().enumerate() {
            for (f, field) in fields.iter_mut().enumerate() {
                if let (Some(x), Some(&sum)) = (field.values.get_mut(idx), acc.get(r * f_n + f)) {
                    *x = mean_quantised(sum, templates, unit);
                }
            }
        }
        (rays_total, samples)
    }

    /// Trace `rays` of `tm` in parallel; the marked points they light, per thread. Returns
    /// the σ samples taken too.
    fn retrace_rays<L: LatticeRead, V: Send>(
        &self,
        tm: &Template,
        rays: &[usize],
        sig: &L,
        mask: &BitMask,
        value: impl Fn(f64) -> V + Sync,
    ) -> (u64, Vec<Vec<Lit<V>>>) {
        let parts: Vec<(u64, Vec<Lit<V>>)> = rays
            .par_iter()
            .fold(
                || (RayState::new(sig.fields()), 0u64, Vec::new()),
                |(mut st, mut samples, mut out), &ray| {
                    samples += self.trace(tm, ray, sig, &mut st, &mut |idx, f, l| {
                        if mask.get(idx) {
                            out.push((idx, f, value(l)));
                        }
                    });
                    (st, samples, out)
                },
            )
            .map(|(_, samples, out)| (samples, out))
            .collect();
        let samples = parts.iter().map(|p| p.0).sum();
        (samples, parts.into_iter().map(|p| p.1).collect())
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

    /// The number of set bits before each word (for [`Self::rank`]).
    fn ranks(&self) -> Vec<usize> {
        let mut before = 0;
        self.words
            .iter()
            .map(|w| {
                let r = before;
                before += w.count_ones() as usize;
                r
            })
            .collect()
    }

    /// The number of set bits before bit `idx` (its place among the set bits when set), from
    /// [`Self::ranks`].
    #[inline]
    fn rank(&self, ranks: &[usize], idx: usize) -> usize {
        let (k, b) = (idx / 64, idx % 64);
        let below = self
            .words
            .get(k)
            .map_or(0, |w| (w & ((1u64 << b) - 1)).count_ones());
        ranks.get(k).copied().unwrap_or(0) + below as usize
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
        let ranks = m.ranks();
        let placed: Vec<usize> = m.ones().map(|i| m.rank(&ranks, i)).collect();
        assert_eq!(placed, vec![0, 1, 2]);
        m.fill();
        assert_eq!(m.count(), 130);
    }
}
