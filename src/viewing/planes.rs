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
//! The modes differ only in how they read a plane (see [`super::kernel`]): `bilinear` from
//! the 4 voxels around the ray's in-plane position, `nearest` the voxel nearest to it,
//! `template` the view's shared template of integer offsets from the ray's first voxel.

use crate::model::VolumeBox;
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
        let in_plane = grid::other_axes(p);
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
        // Segments of a walk sum to t_out − t_in for oblique rays entering through side faces
        // (and one along an axis): every ray passes through a point inside the box, so every
        // direction is checked (none misses the box).
        let dims = [7, 5, 9];
        let s = [1.0, 0.7, 1.3];
        let half = [3.5, 1.75, 5.85];
        let inside = DVec3::new(0.4, -0.3, 0.9);
        let mut principal = Vec::new();
        for d in [
            [0.3, 0.2, 1.0],
            [-0.8, 0.1, 0.4],
            [0.0, 0.0, -1.0],
            [1.0, 0.0, 1.0],
            [0.2, -0.9, 0.3],
        ] {
            let unit = DVec3::from(d).try_normalize().expect("a direction");
            let ray = ray_at((inside - 50.0 * unit).into(), d);
            let span = crate::scene::camera::box_interval(&ray, DVec3::from(half))
                .expect("the ray passes through the box");
            assert!(span.1 - span.0 > 1.0, "direction {d:?}: span {span:?}");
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
            principal.push(p);
        }
        // The directions' principal axes (anisotropic voxels): z, x, z, x (sz = 1.3), y.
        assert_eq!(principal, [2, 0, 2, 0, 1]);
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
