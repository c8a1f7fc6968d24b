//! The plane walk shared by `template`, `nearest` and `bilinear` viewing (the paper's
//! template-based viewing, their Fig. 7, driven from the screen).
//!
//! In index coordinates a view ray is `q(t) = q₀ + t·q̇` with `q̇_a = d_a/s_a`. Its principal
//! axis is `p = argmax_a |q̇_a|` (the axis it crosses voxel layers fastest on, so anisotropic
//! voxels are honoured). The ray is sampled where it crosses the planes through the voxel
//! centres perpendicular to `p` (`q_p = k`, integer), `Δ = 1/|q̇_p| = s_p/|d_p|` µm apart, and
//! the sample of plane `k` stands for the segment `[t_k − Δ/2, t_k + Δ/2] ∩ [t_in, t_out]`:
//! the half voxels at the box faces and rays entering through a side face are clipped, never
//! dropped. From one plane to the next the in-plane coordinates grow by the constant
//! `q̇_{a,b}·Δ`, so a ray is walked incrementally.
//!
//! The modes differ only in how they read a plane: [`PlaneFrame::bilinear`] (4 voxels),
//! [`PlaneFrame::voxel`] (one voxel; `nearest` rounds the ray's own in-plane position, `template`
//! follows the view's shared [`Template`] of integer offsets from the ray's first voxel).

use super::ViewContext;
use super::integrator::{Scratch, add_segment_lit};
use crate::model::{DensityGrid, DensitySample, VolumeBox};
use crate::scene::Ray;
use crate::volume::grid;

/// One view ray's walk over the voxel-centre planes perpendicular to its principal axis.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct PlaneWalk {
    /// The principal axis `p`.
    pub axis: usize,
    /// The two in-plane axes `(a, b)`, ascending.
    pub in_plane: [usize; 2],
    /// The first plane's index `k₀` along `p`.
    pub k_first: usize,
    /// `+1` or `−1`: the plane index step along the ray.
    pub k_step: isize,
    /// Number of planes the walk visits.
    pub count: usize,
    /// Ray parameter `t` (µm) at the first plane.
    pub t_first_um: f64,
    /// `Δ = s_p/|d_p|` µm between planes.
    pub delta_um: f64,
    /// `[t_in, t_out]`, µm.
    pub span_um: (f64, f64),
    /// The in-plane index coordinates `(q_a, q_b)` at the first plane.
    pub uv_first: [f64; 2],
    /// Their growth per plane, `q̇_{a,b}·Δ`.
    pub duv: [f64; 2],
}

/// The principal axis `argmax_a |d_a|/s_a` of a direction (the first on ties).
pub fn principal_axis(dir: [f64; 3], spacing_um: [f64; 3]) -> usize {
    let rate = |a: usize| dir[a].abs() / spacing_um[a];
    let mut p = 0;
    for a in 1..3 {
        if rate(a) > rate(p) {
            p = a;
        }
    }
    p
}

impl PlaneWalk {
    /// The walk of `ray` (world frame) over `span = (t_in, t_out)` through the voxels of
    /// `volume_box`; `None` when the span is empty or the direction does not move.
    pub fn new(volume_box: &VolumeBox, ray: &Ray, (t_in, t_out): (f64, f64)) -> Option<Self> {
        if t_out <= t_in || !(t_in.is_finite() && t_out.is_finite()) {
            return None;
        }
        // q(t) = q₀ + t·q̇ in index coordinates.
        let VolumeBox {
            dims, spacing_um, ..
        } = *volume_box;
        let d = ray.dir.to_array();
        let q0 = volume_box.index_coords_of_world(ray.origin_in_world);
        let qdot: [f64; 3] = std::array::from_fn(|a| d[a] / spacing_um[a]);
        let p = principal_axis(d, spacing_um);
        if qdot[p] == 0.0 || !qdot[p].is_finite() {
            return None;
        }
        let in_plane = match p {
            0 => [1, 2],
            1 => [0, 2],
            _ => [0, 1],
        };
        let delta_um = 1.0 / qdot[p].abs();
        let n_p = dims[p] as isize;
        // The planes whose segments [k − ½, k + ½] hold q_p(t_in) and q_p(t_out).
        let q_in = q0[p] + t_in * qdot[p];
        let q_out = q0[p] + t_out * qdot[p];
        let (k_step, k_in, k_out) = if qdot[p] > 0.0 {
            (1, (q_in + 0.5).floor(), (q_out + 0.5).floor())
        } else {
            (-1, (q_in - 0.5).ceil(), (q_out - 0.5).ceil())
        };
        let clamp = |k: f64| (k.max(0.0) as isize).min(n_p - 1);
        let (k_in, k_out) = (clamp(k_in), clamp(k_out));
        let planes = (k_out - k_in) * k_step;
        if planes < 0 {
            return None;
        }
        let t_first_um = (k_in as f64 - q0[p]) / qdot[p];
        let [a, b] = in_plane;
        Some(Self {
            axis: p,
            in_plane,
            k_first: k_in as usize,
            k_step,
            count: planes as usize + 1,
            t_first_um,
            delta_um,
            span_um: (t_in, t_out),
            uv_first: [q0[a] + t_first_um * qdot[a], q0[b] + t_first_um * qdot[b]],
            duv: [qdot[a] * delta_um, qdot[b] * delta_um],
        })
    }

    /// The length (µm) of plane `m`'s segment `[t_m − Δ/2, t_m + Δ/2] ∩ [t_in, t_out]`
    /// (≤ 0 when the plane's segment misses the span).
    #[inline]
    pub fn segment_um(&self, m: usize) -> f64 {
        let t = self.t_first_um + m as f64 * self.delta_um;
        let half = 0.5 * self.delta_um;
        (t + half).min(self.span_um.1) - (t - half).max(self.span_um.0)
    }
}

/// The voxel grid seen from one principal axis: strides so a plane and an in-plane position
/// give voxel indices without a 3D index computation per sample.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct PlaneFrame {
    /// The principal axis `p`.
    pub axis: usize,
    /// The in-plane axes `(a, b)`.
    pub in_plane: [usize; 2],
    /// Voxels along `(a, b)`.
    pub n_ab: [usize; 2],
    /// Linear-index strides of `p`, `a` and `b` (x fastest).
    pub strides: [usize; 3],
}

/// The 4 voxels (linear index, weight) of a bilinear in-plane sample, and the nearest one.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Corners {
    /// `(voxel index, weight)` of the four in-plane neighbours (weights sum to 1).
    pub voxels: [(usize, f64); 4],
    /// The 3D indices `(p, a0, a1, b0, b1)` needed by the sparse probe block.
    pub ijk: [usize; 5],
    /// Weights of `a1` and `b1`.
    pub frac: [f64; 2],
}

impl PlaneFrame {
    /// The frame of principal axis `axis` on a grid of `dims` voxels.
    pub fn new(dims: [usize; 3], axis: usize, in_plane: [usize; 2]) -> Self {
        let linear = [1, dims[0], dims[0] * dims[1]];
        Self {
            axis,
            in_plane,
            n_ab: [dims[in_plane[0]], dims[in_plane[1]]],
            strides: [linear[axis], linear[in_plane[0]], linear[in_plane[1]]],
        }
    }

    /// `(i, j, k)` of the voxel at plane `k` and in-plane indices `(ia, ib)`.
    #[inline]
    fn ijk(&self, k: usize, ia: usize, ib: usize) -> [usize; 3] {
        let mut out = [0; 3];
        out[self.axis] = k;
        out[self.in_plane[0]] = ia;
        out[self.in_plane[1]] = ib;
        out
    }

    /// Index coordinates of in-plane position `(u, v)` on plane `k`.
    #[inline]
    pub fn index_coords(&self, k: usize, u: f64, v: f64) -> [f64; 3] {
        let mut q = [0.0; 3];
        q[self.axis] = k as f64;
        q[self.in_plane[0]] = u;
        q[self.in_plane[1]] = v;
        q
    }

    /// The linear index of voxel `(ia, ib)` on plane `k`.
    #[inline]
    pub fn voxel_index(&self, k: usize, ia: usize, ib: usize) -> usize {
        k * self.strides[0] + ia * self.strides[1] + ib * self.strides[2]
    }

    /// The bilinear neighbours of `(u, v)` on plane `k`, clamped to the edge voxels (SPEC §1).
    #[inline]
    pub fn corners(&self, k: usize, u: f64, v: f64) -> Corners {
        let (a0, a1, fa) = grid::lerp_axis(u, self.n_ab[0]);
        let (b0, b1, fb) = grid::lerp_axis(v, self.n_ab[1]);
        let base = k * self.strides[0];
        let (sa, sb) = (self.strides[1], self.strides[2]);
        Corners {
            voxels: [
                (base + a0 * sa + b0 * sb, (1.0 - fa) * (1.0 - fb)),
                (base + a1 * sa + b0 * sb, fa * (1.0 - fb)),
                (base + a0 * sa + b1 * sb, (1.0 - fa) * fb),
                (base + a1 * sa + b1 * sb, fa * fb),
            ],
            ijk: [k, a0, a1, b0, b1],
            frac: [fa, fb],
        }
    }

    /// SPEC §1–§2 on a voxel-centre plane: grey densities and the probe bilinearly in-plane
    /// from `c`, the label of the nearest voxel to `(u, v)`, into `out`.
    #[inline]
    pub fn bilinear(&self, g: &DensityGrid, c: &Corners, u: f64, v: f64, out: &mut DensitySample) {
        let ns = out.grey.len();
        let grey = g.grey_values();
        for (s, rho) in out.grey.iter_mut().enumerate() {
            let mut x = 0.0;
            for &(i, w) in &c.voxels {
                x += w * f64::from(grey[i * ns + s]);
            }
            *rho = x.clamp(0.0, 1.0);
        }
        out.label = g.label_values().and_then(|labels| {
            let ia = grid::nearest_axis(u, self.n_ab[0]);
            let ib = grid::nearest_axis(v, self.n_ab[1]);
            let m = labels[self.voxel_index(c.ijk[0], ia, ib)];
            (m != 0).then(|| usize::from(m) - 1)
        });
        out.probe = match &g.probe {
            Some(block) => {
                let [k, a0, a1, b0, b1] = c.ijk;
                let [fa, fb] = c.frac;
                let at = |ia, ib| {
                    let [i, j, kk] = self.ijk(k, ia, ib);
                    f64::from(block.get(i, j, kk))
                };
                let lo = at(a0, b0) + fa * (at(a1, b0) - at(a0, b0));
                let hi = at(a0, b1) + fa * (at(a1, b1) - at(a0, b1));
                (lo + fb * (hi - lo)).clamp(0.0, 1.0)
            }
            None => 0.0,
        };
    }

    /// SPEC §1–§2 at one voxel `(ia, ib)` of plane `k`, no interpolation, into `out`.
    #[inline]
    pub fn voxel(&self, g: &DensityGrid, k: usize, ia: usize, ib: usize, out: &mut DensitySample) {
        let idx = self.voxel_index(k, ia, ib);
        let ns = out.grey.len();
        let grey = g.grey_values();
        for (s, rho) in out.grey.iter_mut().enumerate() {
            *rho = f64::from(grey[idx * ns + s]).clamp(0.0, 1.0);
        }
        out.label = g.label_values().and_then(|labels| {
            let m = labels[idx];
            (m != 0).then(|| usize::from(m) - 1)
        });
        out.probe = match &g.probe {
            Some(block) => {
                let [i, j, kk] = self.ijk(k, ia, ib);
                f64::from(block.get(i, j, kk)).clamp(0.0, 1.0)
            }
            None => 0.0,
        };
    }
}

/// How a plane sample reads the light fields: at the same voxels as the densities when the
/// light lattice is the voxel grid (reduce 1), else the lattice's own trilinear sample.
#[inline]
fn light_at_voxels(ctx: &ViewContext<'_>, voxels: &[(usize, f64)], q: [f64; 3], out: &mut [f64]) {
    let light = ctx.light;
    if light.fields.is_empty() {
        out.iter_mut().for_each(|l| *l = light.l0);
    } else if light.lattice.reduce == 1 {
        for (l, field) in out.iter_mut().zip(&light.fields) {
            let mut x = 0.0;
            for &(i, w) in voxels {
                x += w * f64::from(field.values[i]);
            }
            *l = x;
        }
    } else {
        light.sample(q, out);
    }
}

/// The sampling of one plane-walk mode.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum PlaneMode {
    /// Bilinear in-plane at the ray's position.
    Bilinear,
    /// The voxel nearest to the ray's position.
    Nearest,
    /// The ray's first nearest voxel plus the view's template offsets.
    Template,
}

/// March `ray` over `span` on the voxel-centre planes with `mode`, feeding the shared
/// integrator; adaptive termination once [`RayState::can_stop`](super::integrator::RayState).
/// Returns the samples taken.
pub fn march(
    ctx: &ViewContext<'_>,
    ray: &Ray,
    span: (f64, f64),
    mode: PlaneMode,
    scratch: &mut Scratch,
) -> u64 {
    if scratch.state.spent {
        return 0;
    }
    let g = ctx.grid;
    let Some(walk) = PlaneWalk::new(&ctx.volume_box, ray, span) else {
        return 0;
    };
    let frame = PlaneFrame::new(g.dims, walk.axis, walk.in_plane);
    match mode {
        PlaneMode::Bilinear => walk_bilinear(ctx, &walk, &frame, scratch),
        PlaneMode::Nearest | PlaneMode::Template => walk_voxels(ctx, &walk, &frame, mode, scratch),
    }
}

/// The plane index of step `m`.
#[inline]
fn plane(walk: &PlaneWalk, m: usize) -> usize {
    // In range by construction: k₀ + m·step stays within [0, n_p − 1] for m < count.
    (walk.k_first as isize + m as isize * walk.k_step) as usize
}

/// `bilinear`: four voxels per plane with the ray's sub-voxel in-plane position.
fn walk_bilinear(
    ctx: &ViewContext<'_>,
    walk: &PlaneWalk,
    frame: &PlaneFrame,
    scratch: &mut Scratch,
) -> u64 {
    let [mut u, mut v] = walk.uv_first;
    let mut samples = 0;
    for m in 0..walk.count {
        let delta = walk.segment_um(m);
        if delta > 0.0 {
            let k = plane(walk, m);
            let c = frame.corners(k, u, v);
            frame.bilinear(ctx.grid, &c, u, v, &mut scratch.sample);
            add_segment_lit(ctx, scratch, delta, |out| {
                light_at_voxels(ctx, &c.voxels, frame.index_coords(k, u, v), out);
            });
            samples += 1;
            if scratch.state.can_stop(ctx) {
                scratch.state.spent = true;
                break;
            }
        }
        u += walk.duv[0];
        v += walk.duv[1];
    }
    samples
}

/// `nearest` and `template`: one voxel per plane, no interpolation.
fn walk_voxels(
    ctx: &ViewContext<'_>,
    walk: &PlaneWalk,
    frame: &PlaneFrame,
    mode: PlaneMode,
    scratch: &mut Scratch,
) -> u64 {
    let [na, nb] = frame.n_ab;
    let clamp = |x: isize, n: usize| (x.max(0) as usize).min(n - 1);
    // Template: the ray's first voxel, then the view's shared offsets.
    let start = [
        grid::nearest_axis(walk.uv_first[0], na) as isize,
        grid::nearest_axis(walk.uv_first[1], nb) as isize,
    ];
    let mut template = std::mem::take(&mut scratch.template);
    let offsets = match mode {
        PlaneMode::Template => template.get(walk.duv, walk.count),
        PlaneMode::Nearest | PlaneMode::Bilinear => &[],
    };
    let [mut u, mut v] = walk.uv_first;
    let mut samples = 0;
    for m in 0..walk.count {
        let delta = walk.segment_um(m);
        if delta > 0.0 {
            let k = plane(walk, m);
            let (ia, ib) = match offsets.get(m) {
                Some(off) => (clamp(start[0] + off[0], na), clamp(start[1] + off[1], nb)),
                None => (grid::nearest_axis(u, na), grid::nearest_axis(v, nb)),
            };
            frame.voxel(ctx.grid, k, ia, ib, &mut scratch.sample);
            let idx = frame.voxel_index(k, ia, ib);
            let q = frame.index_coords(k, ia as f64, ib as f64);
            add_segment_lit(ctx, scratch, delta, |out| {
                light_at_voxels(ctx, &[(idx, 1.0)], q, out);
            });
            samples += 1;
            if scratch.state.can_stop(ctx) {
                scratch.state.spent = true;
                break;
            }
        }
        u += walk.duv[0];
        v += walk.duv[1];
    }
    scratch.template = template;
    samples
}

#[cfg(test)]
mod tests {
    use super::*;
    use glam::DVec3;

    fn ray_at(o: [f64; 3], d: [f64; 3]) -> Ray {
        Ray {
            origin_in_world: DVec3::from(o),
            dir: DVec3::from(d).try_normalize().unwrap(),
        }
    }

    #[test]
    fn principal_axis_honours_anisotropic_voxels() {
        // Along (1, 0, 1): with sz = 3 the ray crosses x voxels 3× faster.
        assert_eq!(principal_axis([1.0, 0.0, 1.0], [1.0, 1.0, 3.0]), 0);
        assert_eq!(principal_axis([0.3, 0.2, 1.0], [1.0, 1.0, 1.0]), 2);
        assert_eq!(principal_axis([0.0, -1.0, 0.0], [1.0, 1.0, 1.0]), 1);
    }

    #[test]
    fn segments_tile_the_span_exactly() {
        // Segments of a walk sum to t_out − t_in for oblique rays entering through side faces.
        let dims = [7, 5, 9];
        let s = [1.0, 0.7, 1.3];
        let half = [3.5, 1.75, 5.85];
        for d in [
            [0.3, 0.2, 1.0],
            [-0.8, 0.1, 0.4],
            [0.0, 0.0, -1.0],
            [1.0, 0.0, 1.0],
        ] {
            let ray = ray_at([0.4, -0.3, -50.0], d);
            let Some(span) = crate::scene::camera::box_interval(&ray, DVec3::from(half)) else {
                continue;
            };
            let walk = PlaneWalk::new(&VolumeBox::new(dims, s), &ray, span).unwrap();
            let total: f64 = (0..walk.count).map(|m| walk.segment_um(m).max(0.0)).sum();
            assert!(
                (total - (span.1 - span.0)).abs() < 1e-9,
                "direction {d:?}: {total} vs {}",
                span.1 - span.0
            );
            // Interior segments are whole: Δ = s_p/|d_p|.
            let n = DVec3::from(d).try_normalize().unwrap();
            let p = walk.axis;
            assert!((walk.delta_um - s[p] / n[p].abs()).abs() < 1e-12);
        }
    }

    #[test]
    fn a_ray_along_an_axis_visits_every_plane_with_half_voxels_at_the_faces() {
        let ray = ray_at([0.25, 0.0, 10.0], [0.0, 0.0, -1.0]);
        let half = [2.0, 2.0, 3.0];
        let span = crate::scene::camera::box_interval(&ray, DVec3::from(half)).unwrap();
        let walk = PlaneWalk::new(&VolumeBox::new([4, 4, 6], [1.0; 3]), &ray, span).unwrap();
        assert_eq!(
            (walk.axis, walk.k_first, walk.k_step, walk.count),
            (2, 5, -1, 6)
        );
        assert!((walk.segment_um(0) - 1.0).abs() < 1e-12);
        assert_eq!(walk.duv, [0.0, 0.0]);
        assert!((walk.uv_first[0] - 1.75).abs() < 1e-12);
    }
}
