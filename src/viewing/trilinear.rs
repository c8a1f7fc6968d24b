//! `trilinear` viewing: DDA with one-voxel steps. The step `Δt = min_a s_a/|d_a|` advances the
//! ray by one voxel along its principal axis (the axis it crosses voxels fastest on, in µm,
//! so anisotropic voxels are honoured); densities are sampled trilinearly at each segment's
//! midpoint; adaptive ray termination.

use super::ViewContext;
use super::integrator::{Scratch, march_uniform};
use crate::scene::Ray;
use glam::DVec3;

/// `min_a s_a/|d_a|` over the axes the direction moves along: the length after which a line
/// along `dir` has crossed one voxel on its principal axis.
pub fn one_voxel_step_um(spacing_um: [f64; 3], dir: DVec3) -> f64 {
    (0..3)
        .filter(|&a| dir[a].abs() > 1e-12)
        .map(|a| spacing_um[a] / dir[a].abs())
        .fold(f64::INFINITY, f64::min)
}

/// The DDA step of `trilinear` viewing: one voxel of the finest axis, `min(s) / max_a |d_a|`
/// µm, i.e. the ray advances by the smallest voxel side along its principal direction. With
/// cubic voxels this is [`one_voxel_step_um`]; with anisotropic ones (a confocal z step 4×
/// the pixel size) it keeps stepping finely through the coarse axis, where one coarse-voxel
/// step would integrate thin structures as constant over a thick slice (Eq. 1 above 1 % on
/// the spots stack seen along z).
pub fn view_step_um(spacing_um: [f64; 3], dir: DVec3) -> f64 {
    let finest = spacing_um[0].min(spacing_um[1]).min(spacing_um[2]);
    let max_component = dir.abs().max_element();
    if max_component > 0.0 {
        finest / max_component
    } else {
        finest
    }
}

/// March `ray` over `[t_in, t_out]` in [`view_step_um`] steps. Returns the samples taken.
pub fn march(ctx: &ViewContext<'_>, ray: &Ray, span: (f64, f64), scratch: &mut Scratch) -> u64 {
    let step = view_step_um(ctx.grid.spacing_um, ray.dir);
    march_uniform(ctx, ray, span, step, true, scratch)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn view_step_is_the_finest_voxel_side_along_the_principal_direction() {
        // Cubic voxels: one voxel along the principal axis.
        let d = DVec3::new(1.0, 0.0, 1.0) / 2f64.sqrt();
        assert!((view_step_um([1.0; 3], d) - one_voxel_step_um([1.0; 3], d)).abs() < 1e-12);
        // Along z with sz = 3 sx: steps of sx, not sz.
        assert_eq!(view_step_um([1.0, 1.0, 3.0], DVec3::Z), 1.0);
    }

    #[test]
    fn step_follows_the_principal_axis_in_micrometres() {
        // Along z with sz = 3: one voxel is 3 µm.
        assert_eq!(one_voxel_step_um([1.0, 1.0, 3.0], DVec3::Z), 3.0);
        // Diagonal in x-z with anisotropic voxels: x crosses a voxel first.
        let d = DVec3::new(1.0, 0.0, 1.0) / 2f64.sqrt();
        let s = one_voxel_step_um([1.0, 1.0, 3.0], d);
        assert!((s - 2f64.sqrt()).abs() < 1e-12);
    }
}
