//! The edits the UI emits, and the one function ([`apply`]) that maps an edit to the new
//! scene, illumination and interpolation the worker is to show. What each change costs (a
//! restart, a recolour, a local update or a translation) is decided from the old and new
//! state by [`crate::refine::Session::plan`]; widgets never touch render state directly.

use crate::illumination::IllumOptions;
use crate::scene::defaults::{
    default_camera, default_channel_styles, default_label_material_in, default_label_style,
    default_probe, grey_channel_indices,
};
use crate::scene::{Camera, ChannelStyle, MaterialStyle, Probe, Scene, Table, ViewGeometry};
use crate::viewing::Interp;
use crate::volume::Volume;
use glam::DVec3;
use std::collections::BTreeMap;

/// Largest render size per side, pixels: a scene's `camera.width` / `height` limit. The render
/// follows the central panel in physical pixels (HiDPI screens included) up to this.
pub const MAX_RENDER_SIDE_PX: u32 = 16384;

/// What the worker is asked to show: the scene (camera included) and the rendering methods.
#[derive(Clone, Debug, PartialEq)]
pub struct ViewState {
    /// The scene, camera included.
    pub scene: Scene,
    /// The illumination method and its options.
    pub illum: IllumOptions,
    /// The viewing interpolation.
    pub interp: Interp,
}

/// One user edit.
#[derive(Clone, Debug, PartialEq)]
pub enum Edit {
    /// Turn the view: add to yaw and pitch.
    Rotate {
        /// Degrees added to the yaw.
        dyaw_deg: f64,
        /// Degrees added to the pitch.
        dpitch_deg: f64,
    },
    /// Move the picture by whole pixels (the translate acceleration).
    Pan {
        /// Pixels right.
        dx_px: i64,
        /// Pixels down.
        dy_px: i64,
    },
    /// Multiply the zoom by a factor (> 0).
    Zoom {
        /// The factor.
        factor: f64,
    },
    /// Back to yaw = pitch = 0, the stack's default zoom (`defaults::default_zoom`), no pan
    /// (the image size is kept).
    ResetView,
    /// The render size follows the central panel.
    Resize {
        /// Width, pixels (clamped to `1..=MAX_RENDER_SIDE_PX`).
        width_px: u32,
        /// Height, pixels (clamped to `1..=MAX_RENDER_SIDE_PX`).
        height_px: u32,
    },
    /// A grey-value channel's new style (`index` into `Scene::channels`).
    Channel {
        /// Index into `Scene::channels`.
        index: usize,
        /// Its new window and material.
        style: ChannelStyle,
    },
    /// Show this file channel as labels (materials), or none.
    LabelChannel(Option<usize>),
    /// The exposure (≥ 0).
    Exposure(f64),
    /// The background colour, RGB 0..1.
    Background([f64; 3]),
    /// The viewing interpolation.
    Interp(Interp),
    /// The illumination method and options.
    Illum(IllumOptions),
    /// The light direction as two angles (see [`light_direction`]).
    LightAngles {
        /// Angle between the light's direction of travel and `+z`, degrees.
        tilt_deg: f64,
        /// Angle around `z` from `+x` towards `+y`, degrees.
        azimuth_deg: f64,
    },
    /// The table, or none.
    Table(Option<Table>),
    /// The probe, or none.
    Probe(Option<Probe>),
    /// Place an end of the probe at a point (a click on the picture at the depth it shows):
    /// end `a` starts a new probe (a point; radius and material kept), end `b` makes it a
    /// segment (a probe without one gets `a` there instead).
    PlaceProbeEnd {
        /// Which end.
        end: ProbeEnd,
        /// Where, µm, volume frame.
        pos_um: DVec3,
    },
    /// Move an end of the probe parallel to the screen by image pixels, at its depth (a drag
    /// of the end's handle); end `b` of a point probe starts at `a`.
    MoveProbeEnd {
        /// Which end.
        end: ProbeEnd,
        /// Pixels right.
        dx_px: f64,
        /// Pixels down.
        dy_px: f64,
    },
    /// Move an end of the probe along the view direction by image pixels' worth of µm
    /// (shift-drag or the wheel over the handle); positive is away from the viewer.
    MoveProbeEndInDepth {
        /// Which end.
        end: ProbeEnd,
        /// Pixels of depth (one pixel is the view's pixel size in µm).
        d_px: f64,
    },
    /// A whole new scene (an opened scene file), camera and render size included.
    Scene(Box<Scene>),
    /// The material of label `value` (the label channel's table).
    LabelMaterial {
        /// The label.
        value: i64,
        /// Its new look.
        style: MaterialStyle,
    },
    /// Show or hide labels: `(value, visible)` for each.
    LabelsVisible(Vec<(i64, bool)>),
}

/// One end of the probe.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum ProbeEnd {
    /// End `a`.
    A,
    /// End `b`.
    B,
}

/// The light's direction of travel `ℓ` from two angles: `ℓ = (sin t·cos a, sin t·sin a, cos t)`
/// with `t` = `tilt_deg` (from `+z`) and `a` = `azimuth_deg` (around `z`, from `+x`).
pub fn light_direction(tilt_deg: f64, azimuth_deg: f64) -> DVec3 {
    let (st, ct) = tilt_deg.to_radians().sin_cos();
    let (sa, ca) = azimuth_deg.to_radians().sin_cos();
    DVec3::new(st * ca, st * sa, ct)
}

/// The inverse of [`light_direction`]: `(tilt_deg, azimuth_deg)` of a direction (normalised
/// here; a zero vector gives `(0, 0)`).
pub fn light_angles_deg(direction: DVec3) -> (f64, f64) {
    let Some(l) = direction.try_normalize() else {
        return (0.0, 0.0);
    };
    let tilt = l.z.clamp(-1.0, 1.0).acos().to_degrees();
    let azimuth = if l.x == 0.0 && l.y == 0.0 {
        0.0
    } else {
        l.y.atan2(l.x).to_degrees()
    };
    (tilt, azimuth)
}

/// The view state of a freshly opened volume: its default scene at `camera`'s size, the
/// default illumination and `interp`.
pub fn initial_state(default: Scene, camera: &Camera, interp: Interp) -> ViewState {
    let mut scene = default;
    scene.camera.width = camera.width;
    scene.camera.height = camera.height;
    ViewState {
        scene,
        illum: IllumOptions::default(),
        interp,
    }
}

/// Applies `edit` to `state` (the one place an edit becomes a new scene). Returns `true` when
/// the state changed. Values out of range are clamped to the nearest valid one.
pub fn apply(state: &mut ViewState, edit: &Edit, volume: &Volume) -> bool {
    let before = state.clone();
    let camera = &mut state.scene.camera;
    match edit {
        Edit::Rotate {
            dyaw_deg,
            dpitch_deg,
        } => {
            if dyaw_deg.is_finite() && dpitch_deg.is_finite() {
                camera.yaw_deg = wrap_deg(camera.yaw_deg + dyaw_deg);
                camera.pitch_deg = wrap_deg(camera.pitch_deg + dpitch_deg);
            }
        }
        Edit::Pan { dx_px, dy_px } => {
            camera.pan_x_px += *dx_px as f64;
            camera.pan_y_px += *dy_px as f64;
        }
        Edit::Zoom { factor } => {
            if factor.is_finite() && *factor > 0.0 {
                camera.zoom = (camera.zoom * factor).clamp(0.05, 200.0);
            }
        }
        Edit::ResetView => {
            *camera = Camera {
                width: camera.width,
                height: camera.height,
                ..default_camera(volume)
            };
        }
        Edit::Resize {
            width_px,
            height_px,
        } => {
            camera.width = (*width_px).clamp(1, MAX_RENDER_SIDE_PX);
            camera.height = (*height_px).clamp(1, MAX_RENDER_SIDE_PX);
        }
        Edit::Channel { index, style } => {
            if let Some(slot) = state.scene.channels.get_mut(*index) {
                *slot = sanitised_channel(style);
            }
        }
        Edit::LabelChannel(channel) => set_label_channel(&mut state.scene, *channel, volume),
        Edit::Exposure(e) => {
            if e.is_finite() {
                state.scene.exposure = e.max(0.0);
            }
        }
        Edit::Background(rgb) => state.scene.background = rgb.map(unit),
        Edit::Interp(interp) => state.interp = *interp,
        Edit::Illum(illum) => {
            state.illum = IllumOptions {
                method: illum.method,
                rho: illum.rho.max(1),
                light_reduce: illum.light_reduce.max(1),
            };
        }
        Edit::LightAngles {
            tilt_deg,
            azimuth_deg,
        } => {
            if tilt_deg.is_finite() && azimuth_deg.is_finite() {
                state.scene.light.direction = light_direction(*tilt_deg, *azimuth_deg);
            }
        }
        Edit::Table(table) => {
            state.scene.table = table.map(|t| Table {
                gap_um: finite_at_least(t.gap_um, 0.0),
                extent: finite_at_least(t.extent, 0.0),
                albedo: t.albedo.map(unit),
                mirror: unit(t.mirror),
            });
        }
        Edit::Probe(probe) => state.scene.probe = probe.as_ref().map(sanitised_probe),
        Edit::PlaceProbeEnd { end, pos_um } => {
            place_probe_end(&mut state.scene, *end, *pos_um, volume)
        }
        Edit::MoveProbeEnd { end, dx_px, dy_px } => {
            let geometry = ViewGeometry::new(camera, volume.extent_um());
            let shift = (geometry.u * *dx_px + geometry.v * *dy_px) * geometry.pixel_um;
            move_probe_end(&mut state.scene, *end, shift);
        }
        Edit::MoveProbeEndInDepth { end, d_px } => {
            let geometry = ViewGeometry::new(camera, volume.extent_um());
            move_probe_end(
                &mut state.scene,
                *end,
                geometry.d * *d_px * geometry.pixel_um,
            );
        }
        Edit::Scene(scene) => state.scene = (**scene).clone(),
        Edit::LabelMaterial { value, style } => {
            if let Some(labels) = state.scene.labels.as_mut()
                && *value != 0
            {
                let mut s = style.clone();
                s.color = s.color.map(unit);
                s.scatter = finite_at_least(s.scatter, 0.0);
                labels.materials.insert(*value, s);
            }
        }
        Edit::LabelsVisible(values) => {
            if let Some(labels) = state.scene.labels.as_mut() {
                let channel = labels.channel;
                for &(value, visible) in values.iter().filter(|(v, _)| *v != 0) {
                    labels
                        .materials
                        .entry(value)
                        .or_insert_with(|| default_label_material_in(volume, channel, value))
                        .visible = visible;
                }
            }
        }
    }
    *state != before
}

/// [`Edit::PlaceProbeEnd`]: a new point probe at `pos_um` for end `a` (or when there is no
/// probe), else end `b` at `pos_um`. Non-finite positions are ignored.
fn place_probe_end(scene: &mut Scene, end: ProbeEnd, pos_um: DVec3, volume: &Volume) {
    if !pos_um.is_finite() {
        return;
    }
    match (&mut scene.probe, end) {
        (Some(probe), ProbeEnd::B) => probe.b_um = Some(pos_um),
        (Some(probe), ProbeEnd::A) => {
            probe.a_um = pos_um;
            probe.b_um = None;
        }
        (None, _) => {
            scene.probe = Some(Probe {
                a_um: pos_um,
                ..default_probe(volume)
            });
        }
    }
}

/// Moves end `end` of the scene's probe by `shift_um` (no probe: nothing; end `b` of a point
/// probe starts at `a`). A non-finite shift is ignored.
fn move_probe_end(scene: &mut Scene, end: ProbeEnd, shift_um: DVec3) {
    let Some(probe) = scene.probe.as_mut() else {
        return;
    };
    if !shift_um.is_finite() || shift_um == DVec3::ZERO {
        return;
    }
    match end {
        ProbeEnd::A => probe.a_um += shift_um,
        ProbeEnd::B => probe.b_um = Some(probe.b_um.unwrap_or(probe.a_um) + shift_um),
    }
}

/// An angle wrapped into `(−180, 180]` degrees.
fn wrap_deg(deg: f64) -> f64 {
    let w = (deg + 180.0).rem_euclid(360.0) - 180.0;
    if w == -180.0 { 180.0 } else { w }
}

/// A value clamped into `[0, 1]` (NaN → 0).
fn unit(x: f64) -> f64 {
    if x.is_nan() { 0.0 } else { x.clamp(0.0, 1.0) }
}

/// `x` when finite and at least `lo`, else the nearest of `lo` (NaN → `lo`).
fn finite_at_least(x: f64, lo: f64) -> f64 {
    if x.is_finite() { x.max(lo) } else { lo }
}

/// A channel style the model accepts: a window with `hi > lo`, non-negative finite numbers.
fn sanitised_channel(style: &ChannelStyle) -> ChannelStyle {
    let mut s = style.clone();
    let [lo, hi] = s.window;
    let lo = if lo.is_finite() { lo } else { 0.0 };
    let hi = if hi.is_finite() && hi > lo {
        hi
    } else {
        lo + 1.0
    };
    s.window = [lo, hi];
    s.material.color = s.material.color.map(unit);
    s.material.scatter = finite_at_least(s.material.scatter, 0.0);
    s
}

/// A probe the model accepts: finite ends, radius ≥ 0.
fn sanitised_probe(probe: &Probe) -> Probe {
    let mut p = probe.clone();
    if !p.a_um.is_finite() {
        p.a_um = DVec3::ZERO;
    }
    if p.b_um.is_some_and(|b| !b.is_finite()) {
        p.b_um = None;
    }
    p.radius_um = finite_at_least(p.radius_um, 0.0);
    p
}

/// Shows file channel `channel` as labels (or none): the grey-channel list is rebuilt, each
/// channel keeping its style when it stays grey and getting its default style when it
/// becomes grey again.
fn set_label_channel(scene: &mut Scene, channel: Option<usize>, volume: &Volume) {
    let channel = channel.filter(|&c| c < volume.channels.len());
    let old_label = scene.labels.as_ref().map(|l| l.channel);
    if old_label == channel {
        return;
    }
    let old_grey = grey_channel_indices(volume, old_label);
    let new_grey = grey_channel_indices(volume, channel);
    // Defaults as the volume would get them with this label choice.
    let defaults = grey_channel_indices(volume, channel)
        .into_iter()
        .zip(default_channel_styles(volume, channel));
    let defaults: BTreeMap<usize, ChannelStyle> = defaults.collect();
    let kept: BTreeMap<usize, ChannelStyle> = old_grey
        .into_iter()
        .zip(scene.channels.iter().cloned())
        .collect();
    scene.channels = new_grey
        .iter()
        .filter_map(|c| kept.get(c).or_else(|| defaults.get(c)).cloned())
        .collect();
    scene.labels = channel.map(|channel| default_label_style(volume, channel));
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::volume::{Channel, ChannelData, ChannelKind, SourceInfo};

    fn volume() -> Volume {
        let n = 4 * 4 * 2;
        let grey = Channel {
            name: Some("grey".into()),
            kind: ChannelKind::Grey,
            data: ChannelData::U8((0..n).map(|i| (i * 7 % 200) as u8).collect()),
        };
        let labels = Channel {
            name: Some("cells".into()),
            kind: ChannelKind::Grey,
            data: ChannelData::U8((0..n).map(|i| u8::from(i % 16 < 8)).collect()),
        };
        Volume {
            dims: [4, 4, 2],
            voxel_size_um: Some([1.0, 1.0, 2.0]),
            channels: vec![grey, labels],
            source: SourceInfo::generated(),
        }
    }

    fn state(v: &Volume) -> ViewState {
        initial_state(
            crate::scene::defaults::default_scene(v),
            &Camera::default(),
            Interp::Trilinear,
        )
    }

    #[test]
    fn light_angles_round_trip() {
        for (t, a) in [(0.0, 0.0), (30.0, 45.0), (120.0, -60.0), (89.0, 179.0)] {
            let d = light_direction(t, a);
            assert!((d.length() - 1.0).abs() < 1e-12);
            let (t2, a2) = light_angles_deg(d);
            assert!((t - t2).abs() < 1e-9, "tilt {t}");
            if t != 0.0 {
                assert!((a - a2).abs() < 1e-9, "azimuth {a}");
            }
        }
    }

    #[test]
    fn rotate_pan_zoom_and_reset() {
        let v = volume();
        let mut s = state(&v);
        assert!(apply(
            &mut s,
            &Edit::Rotate {
                dyaw_deg: 190.0,
                dpitch_deg: -20.0
            },
            &v
        ));
        assert!((s.scene.camera.yaw_deg + 170.0).abs() < 1e-12);
        assert!(apply(
            &mut s,
            &Edit::Pan {
                dx_px: 3,
                dy_px: -2
            },
            &v
        ));
        assert_eq!(
            (s.scene.camera.pan_x_px, s.scene.camera.pan_y_px),
            (3.0, -2.0)
        );
        assert!(!apply(&mut s, &Edit::Zoom { factor: -1.0 }, &v));
        let zoom = s.scene.camera.zoom;
        assert!(apply(&mut s, &Edit::Zoom { factor: 2.0 }, &v));
        assert_eq!(s.scene.camera.zoom, 2.0 * zoom);
        assert!(apply(&mut s, &Edit::ResetView, &v));
        // Back to the volume's default view (its default zoom, not zoom 1).
        assert_eq!(s.scene.camera, default_camera(&v));
        assert_ne!(s.scene.camera.zoom, 1.0);
    }

    #[test]
    fn clicks_place_the_ends_and_drags_move_them_in_the_view_plane_and_in_depth() {
        let v = volume();
        let mut s = state(&v);
        s.scene.camera.yaw_deg = 90.0;
        let a = DVec3::new(1.0, 2.0, 1.5);
        assert!(apply(
            &mut s,
            &Edit::PlaceProbeEnd {
                end: ProbeEnd::B,
                pos_um: a
            },
            &v
        ));
        let probe = s.scene.probe.clone().expect("a probe");
        assert_eq!(
            (probe.a_um, probe.b_um),
            (a, None),
            "no probe yet: b places a"
        );
        let b = DVec3::new(3.0, 1.0, 2.5);
        apply(
            &mut s,
            &Edit::PlaceProbeEnd {
                end: ProbeEnd::B,
                pos_um: b,
            },
            &v,
        );
        assert_eq!(s.scene.probe.as_ref().and_then(|p| p.b_um), Some(b));
        // At yaw 90° image right is −z and the view direction +x.
        let g = ViewGeometry::new(&s.scene.camera, v.extent_um());
        let edit = Edit::MoveProbeEnd {
            end: ProbeEnd::A,
            dx_px: 10.0,
            dy_px: 0.0,
        };
        assert!(apply(&mut s, &edit, &v));
        let moved = s.scene.probe.as_ref().expect("probe").a_um;
        assert!((moved - (a + DVec3::new(0.0, 0.0, -10.0 * g.pixel_um))).length() < 1e-9);
        let edit = Edit::MoveProbeEndInDepth {
            end: ProbeEnd::B,
            d_px: -4.0,
        };
        assert!(apply(&mut s, &edit, &v));
        let b2 = s.scene.probe.as_ref().and_then(|p| p.b_um).expect("b");
        assert!((b2 - (b + DVec3::new(-4.0 * g.pixel_um, 0.0, 0.0))).length() < 1e-9);
        // A new end a starts a new point probe.
        apply(
            &mut s,
            &Edit::PlaceProbeEnd {
                end: ProbeEnd::A,
                pos_um: b,
            },
            &v,
        );
        let p = s.scene.probe.as_ref().expect("probe");
        assert_eq!((p.a_um, p.b_um), (b, None));
        assert!(!apply(
            &mut s,
            &Edit::PlaceProbeEnd {
                end: ProbeEnd::A,
                pos_um: DVec3::NAN
            },
            &v
        ));
    }

    #[test]
    fn label_toggle_rebuilds_grey_channels_keeping_styles() {
        let v = volume();
        let mut s = state(&v);
        assert_eq!(s.scene.channels.len(), 2);
        let mut grey0 = s.scene.channels[0].clone();
        grey0.material.color = [0.1, 0.2, 0.3];
        apply(
            &mut s,
            &Edit::Channel {
                index: 0,
                style: grey0.clone(),
            },
            &v,
        );
        assert!(apply(&mut s, &Edit::LabelChannel(Some(1)), &v));
        assert_eq!(s.scene.channels, vec![grey0.clone()]);
        assert_eq!(s.scene.labels.as_ref().map(|l| l.channel), Some(1));
        assert!(apply(&mut s, &Edit::LabelChannel(None), &v));
        assert_eq!(s.scene.channels.len(), 2);
        assert_eq!(s.scene.channels[0], grey0);
        assert!(s.scene.labels.is_none());
    }

    #[test]
    fn bad_values_are_clamped_not_applied() {
        let v = volume();
        let mut s = state(&v);
        let mut style = s.scene.channels[0].clone();
        style.window = [5.0, f64::NAN];
        style.material.scatter = -1.0;
        apply(&mut s, &Edit::Channel { index: 0, style }, &v);
        assert_eq!(s.scene.channels[0].window, [5.0, 6.0]);
        assert_eq!(s.scene.channels[0].material.scatter, 0.0);
        let style = s.scene.channels[0].clone();
        assert!(!apply(&mut s, &Edit::Channel { index: 9, style }, &v));
        apply(&mut s, &Edit::Exposure(f64::INFINITY), &v);
        assert_eq!(s.scene.exposure, 1.0);
    }
}
