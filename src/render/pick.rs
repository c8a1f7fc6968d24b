//! The depth a pixel shows: where along its view ray the picture's emission comes from, so a
//! click on the picture can place a point in 3D (the GUI's probe ends).
//!
//! **The rule.** Along the ray of the continuous image position `(x, y)` (SPEC §4, pixel
//! `(px, py)` covering `[px, px + 1) × [py, py + 1)`), the emission that reaches the viewer is
//! accumulated from the entry into the box:
//!
//! `A(t) = Σ_c Σ_j color_jc · ∫_{t_in}^{t} E_j(x(s)) · T_j(s) ds`   (SPEC §3.2–§3.3),
//!
//! the same integrand as the picture's, summed over R, G and B, without the background and
//! the table, and without the probe's own material (the probe is what is being placed; it
//! neither emits nor absorbs here). The picked depth is the `t` where `A(t)` reaches half of
//! `A(t_out)`: the median depth of what the pixel shows. A pixel whose emission would display
//! as black (`exposure · max_c A_c(t_out) < ½ / 255`, SPEC §3.3) shows nothing there: no pick.
//!
//! The ray is sampled trilinearly every `0.1·min(sx, sy, sz)` µm (the reference spacing of
//! SPEC §5) with the model's light fields, and `A` is taken as linear within a step.

use super::Renderer;
use crate::model::grid::reference_step_um;
use crate::scene::Ray;
use crate::scene::camera::box_interval;
use crate::viewing::integrator::{Scratch, add_segment};
use glam::DVec3;

/// Most samples along one picking ray (a longer ray takes longer steps).
const MAX_PICK_SAMPLES: f64 = 200_000.0;

/// Where a pixel's emission comes from (see the module docs).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct DepthPick {
    /// The picked point, µm, volume frame (box corner at 0).
    pub pos_um: DVec3,
    /// Its distance along the ray from the ray's entry into the box, µm.
    pub depth_um: f64,
    /// The ray's length inside the box, µm.
    pub span_um: f64,
    /// `exposure · A(t_out)`, summed over R, G and B: how bright the pixel's volume part is.
    pub emission: f64,
}

impl Renderer {
    /// The ray through the continuous image position `(x_px, y_px)`
    /// ([`crate::scene::ViewGeometry::ray_at`]).
    pub fn ray_at(&self, x_px: f64, y_px: f64) -> Ray {
        self.view.geometry.ray_at(x_px, y_px)
    }

    /// The depth the picture shows at image position `(x_px, y_px)`: the point where the
    /// accumulated emission along its ray reaches half its total (see the module docs).
    /// `None` when the ray misses the box or the volume shows nothing there.
    pub fn pick_depth(&self, x_px: f64, y_px: f64) -> Option<DepthPick> {
        if !(x_px.is_finite() && y_px.is_finite()) {
            return None;
        }
        // A view whose light does not fit in memory shows nothing to pick (its render says
        // why).
        let ctx = self.context().ok()?;
        let ray = self.ray_at(x_px, y_px);
        let (t_in, t_out) = box_interval(&ray, ctx.volume_box.half_extent_um)?;
        let length = t_out - t_in;
        let step = reference_step_um(ctx.grid.spacing_um).max(length / MAX_PICK_SAMPLES);
        let n = (length / step).ceil().max(1.0) as usize;
        let delta = length / n as f64;
        let mut scratch = Scratch::new(&ctx);
        scratch.state.reset();
        // A(t) after each step (the sum over R, G, B).
        let mut accumulated = Vec::with_capacity(n);
        for i in 0..n {
            let t = t_in + (i as f64 + 0.5) * delta;
            let q = ctx
                .volume_box
                .index_coords_of_world(ray.origin_in_world + ray.dir * t);
            ctx.grid.sample_trilinear(q, &mut scratch.sample);
            // The probe is what is being placed: it does not count.
            scratch.sample.probe = 0.0;
            add_segment(&ctx, &mut scratch, q, delta);
            accumulated.push(scratch.state.radiance.iter().sum::<f64>());
        }
        let total = accumulated.last().copied().unwrap_or(0.0);
        let brightest = scratch.state.radiance.iter().copied().fold(0.0, f64::max);
        // Shown as black: nothing there (SPEC §3.3 rounds below ½ of an 8-bit step to 0).
        let shown = ctx.exposure * brightest;
        if shown.is_nan() || shown < 0.5 / 255.0 || !total.is_finite() {
            return None;
        }
        // The step where A crosses half the total, and the fraction within it.
        let half = 0.5 * total;
        let k = accumulated.partition_point(|&a| a < half);
        let before = if k == 0 { 0.0 } else { accumulated[k - 1] };
        let after = accumulated[k.min(n - 1)];
        let within = if after > before {
            ((half - before) / (after - before)).clamp(0.0, 1.0)
        } else {
            0.5
        };
        let depth_um = (k as f64 + within) * delta;
        let pos_in_world = ray.origin_in_world + ray.dir * (t_in + depth_um);
        Some(DepthPick {
            pos_um: ctx.volume_box.volume_from_world(pos_in_world),
            depth_um,
            span_um: length,
            emission: ctx.exposure * total,
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::illumination::{IllumMethod, IllumOptions};
    use crate::render::{Counters, Model};
    use crate::scene::{Absorb, Camera};
    use crate::viewing::Interp;
    use crate::volume::{Channel, ChannelData, ChannelKind, SourceInfo, Volume};
    use std::sync::Arc;

    /// A uniform cube of `n³` voxels of 1 µm, value 1, window [0, 1], absorbing `absorb`
    /// /µm for its emission, lit without shadows (`--illum none`), seen along +z.
    fn cube(n: usize, absorb: f64) -> Renderer {
        let volume = Volume {
            dims: [n, n, n],
            voxel_size_um: Some([1.0, 1.0, 1.0]),
            channels: vec![Channel {
                name: None,
                kind: ChannelKind::Grey,
                data: ChannelData::F32(vec![1.0; n * n * n]),
            }],
            source: SourceInfo::generated(),
        };
        let mut scene = crate::scene::defaults::default_scene(&volume);
        scene.channels[0].window = [0.0, 1.0];
        let m = &mut scene.channels[0].material;
        m.color = [1.0, 1.0, 1.0];
        m.scatter = 0.05;
        m.absorb_ex = Absorb::Scalar(0.0);
        m.absorb_em = Absorb::Scalar(absorb);
        scene.exposure = 1.0;
        let illum = IllumOptions {
            method: IllumMethod::None,
            ..IllumOptions::default()
        };
        let camera = Camera {
            width: 64,
            height: 64,
            ..Camera::default()
        };
        let model = Model::new(
            Arc::new(volume),
            scene,
            illum,
            Arc::new(Counters::default()),
        )
        .unwrap();
        Renderer::new(Arc::new(model), &camera, Interp::Trilinear).unwrap()
    }

    #[test]
    fn without_absorption_the_pick_is_the_middle_of_the_box() {
        let r = cube(20, 0.0);
        let pick = r.pick_depth(32.0, 32.0).expect("the cube is bright");
        assert!((pick.span_um - 20.0).abs() < 1e-9, "{pick:?}");
        assert!((pick.depth_um - 10.0).abs() < 1e-6, "{pick:?}");
        // At yaw = pitch = 0 the ray runs along +z: the point is at z = 10 µm.
        assert!((pick.pos_um.z - 10.0).abs() < 1e-6, "{pick:?}");
    }

    #[test]
    fn with_absorption_the_pick_is_at_ln2_over_alpha_in_a_deep_box() {
        // A(t) ∝ 1 − e^{−αt} over a box of depth D: half at t = −ln(½(1 + e^{−αD}))/α.
        let alpha = 0.5;
        let depth = 20.0_f64;
        let r = cube(20, alpha);
        let pick = r.pick_depth(32.0, 32.0).expect("bright");
        let expected = -(0.5 * (1.0 + (-alpha * depth).exp())).ln() / alpha;
        assert!(
            (pick.depth_um - expected).abs() < 1e-3,
            "depth {} expected {expected}",
            pick.depth_um
        );
    }

    #[test]
    fn a_ray_that_misses_the_box_picks_nothing() {
        let r = cube(8, 0.1);
        // The box diagonal fits the image: the corners of the image miss the box.
        assert!(r.pick_depth(0.5, 0.5).is_none());
        assert!(r.pick_depth(f64::NAN, 3.0).is_none());
    }

    #[test]
    fn the_picked_point_lies_on_the_pixel_ray() {
        let mut r = cube(16, 0.2);
        let camera = Camera {
            yaw_deg: 30.0,
            pitch_deg: -20.0,
            zoom: 1.5,
            pan_x_px: 3.25,
            width: 64,
            height: 48,
            ..Camera::default()
        };
        r = r.with_view(&camera, Interp::Trilinear).unwrap();
        let pick = r.pick_depth(30.5, 20.5).expect("bright");
        let (x, y) = r
            .view()
            .geometry
            .project(pick.pos_um - r.model().half_extent_um());
        assert!(
            (x - 30.5).abs() < 1e-9 && (y - 20.5).abs() < 1e-9,
            "{x} {y}"
        );
        // Its ray at the pixel centre is the renderer's own ray of that pixel.
        let own = r.view().geometry.ray(30, 20);
        let at = r.ray_at(30.5, 20.5);
        assert!((own.origin_in_world - at.origin_in_world).length() < 1e-9);
    }
}
