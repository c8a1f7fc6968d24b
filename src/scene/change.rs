//! What differs between two scenes: the one answer that the model update
//! ([`crate::render::Model::update`]) and the refiner's plan ([`crate::refine::Session::plan`])
//! both read to decide what to recompute. Each field of [`Change`] is a row of the
//! invalidation table in ARCHITECTURE.md ("What invalidates what").

use super::{Camera, ChannelStyle, MaterialStyle, Probe, Scene};

/// What differs between two scenes, by the parts the stages recompute separately.
///
/// [`Change::between`] sorts every field of [`Scene`] (and of [`Camera`], [`ChannelStyle`] and
/// [`Probe`]) into one of these rows by destructuring them, so a new scene field does not
/// compile until it is sorted here; the stages read only the rows.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct Change {
    /// The camera's yaw, pitch, zoom or image size: every view ray differs.
    pub view: bool,
    /// The camera's pan: the picture moves.
    pub pan: bool,
    /// The exposure, background or table: how the pixels look, not the densities or the light.
    pub look: bool,
    /// A material (of a channel, a label or the probe: colour, scatter, absorptions,
    /// visibility), the label channel or its materials, or whether there is a probe. The
    /// material list says which densities and light fields that changes.
    pub materials: bool,
    /// A grey channel's window, or the number of channels.
    pub windows: bool,
    /// The light's direction or intensity.
    pub light: bool,
    /// The probe's ends or radius, or whether there is a probe.
    pub probe_geometry: bool,
}

impl Change {
    /// What differs from `old` to `new`. No row is set exactly when `old == new`.
    pub fn between(old: &Scene, new: &Scene) -> Self {
        let Scene {
            channels,
            labels,
            light,
            camera,
            exposure,
            background,
            table,
            probe,
        } = new;
        Self {
            look: *exposure != old.exposure || *background != old.background || *table != old.table,
            materials: old
                .channels
                .iter()
                .map(material)
                .ne(channels.iter().map(material))
                || *labels != old.labels
                || old.probe.as_ref().map(probe_material) != probe.as_ref().map(probe_material),
            windows: old
                .channels
                .iter()
                .map(window)
                .ne(channels.iter().map(window)),
            light: *light != old.light,
            probe_geometry: old.probe.as_ref().map(probe_geometry)
                != probe.as_ref().map(probe_geometry),
            ..Self::of_camera(&old.camera, camera)
        }
    }

    /// What differs from camera `old` to camera `new` (only [`Self::view`] and [`Self::pan`]).
    pub fn of_camera(old: &Camera, new: &Camera) -> Self {
        let Camera {
            yaw_deg,
            pitch_deg,
            zoom,
            pan_x_px,
            pan_y_px,
            width,
            height,
        } = *new;
        Self {
            view: yaw_deg != old.yaw_deg
                || pitch_deg != old.pitch_deg
                || zoom != old.zoom
                || width != old.width
                || height != old.height,
            pan: pan_x_px != old.pan_x_px || pan_y_px != old.pan_y_px,
            ..Self::default()
        }
    }

    /// True when nothing differs.
    pub fn is_none(&self) -> bool {
        *self == Self::default()
    }

    /// The change apart from the camera: what the model (densities, light, look) sees.
    pub fn without_camera(self) -> Self {
        Self {
            view: false,
            pan: false,
            ..self
        }
    }

    /// True when the probe's geometry is all that differs (a probe move: only its voxel
    /// blocks and the light through them can change).
    pub fn is_probe_move(&self) -> bool {
        *self
            == Self {
                probe_geometry: true,
                ..Self::default()
            }
    }
}

/// A channel's window.
fn window(c: &ChannelStyle) -> [f64; 2] {
    let ChannelStyle {
        window,
        material: _,
    } = c;
    *window
}

/// A channel's material.
fn material(c: &ChannelStyle) -> &MaterialStyle {
    let ChannelStyle {
        window: _,
        material,
    } = c;
    material
}

/// The probe's material.
fn probe_material(p: &Probe) -> &MaterialStyle {
    let Probe {
        a_um: _,
        b_um: _,
        radius_um: _,
        material,
    } = p;
    material
}

/// The probe's geometry: its ends and radius.
fn probe_geometry(p: &Probe) -> (glam::DVec3, Option<glam::DVec3>, f64) {
    let Probe {
        a_um,
        b_um,
        radius_um,
        material: _,
    } = p;
    (*a_um, *b_um, *radius_um)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn each_part_of_the_scene_sets_its_row_and_equal_scenes_set_none() {
        let volume = crate::sample::bundled();
        let old = crate::scene::defaults::default_scene(&volume);
        assert!(Change::between(&old, &old).is_none());
        let probe = Probe {
            a_um: glam::DVec3::new(10.0, 10.0, 5.0),
            b_um: None,
            radius_um: 2.0,
            material: old.channels[0].material.clone(),
        };
        let with_probe = Scene {
            probe: Some(probe.clone()),
            ..old.clone()
        };
        let mut moved = with_probe.clone();
        if let Some(p) = moved.probe.as_mut() {
            p.a_um.x += 1.0;
        }
        let mut recoloured = old.clone();
        recoloured.channels[0].material.color = [0.1, 0.2, 0.3];
        let mut windowed = old.clone();
        windowed.channels[0].window[1] += 1.0;
        let mut panned = old.clone();
        panned.camera.pan_x_px += 3.0;
        let mut turned = old.clone();
        turned.camera.yaw_deg += 10.0;
        let mut lit = old.clone();
        lit.light.intensity *= 2.0;
        let mut exposed = old.clone();
        exposed.exposure *= 2.0;
        let row = |c: Change| {
            [
                c.view,
                c.pan,
                c.look,
                c.materials,
                c.windows,
                c.light,
                c.probe_geometry,
            ]
        };
        let cases = [
            (&turned, [true, false, false, false, false, false, false]),
            (&panned, [false, true, false, false, false, false, false]),
            (&exposed, [false, false, true, false, false, false, false]),
            (
                &recoloured,
                [false, false, false, true, false, false, false],
            ),
            (&windowed, [false, false, false, false, true, false, false]),
            (&lit, [false, false, false, false, false, true, false]),
        ];
        for (new, want) in cases {
            assert_eq!(row(Change::between(&old, new)), want, "{new:?}");
            assert_ne!(old, *new);
        }
        // A probe appearing is a material and a geometry change; moving it only geometry.
        assert_eq!(
            row(Change::between(&old, &with_probe)),
            [false, false, false, true, false, false, true]
        );
        assert!(Change::between(&with_probe, &moved).is_probe_move());
        assert!(!Change::between(&old, &with_probe).is_probe_move());
        let mut moved_and_turned = moved.clone();
        moved_and_turned.camera.yaw_deg += 5.0;
        let change = Change::between(&with_probe, &moved_and_turned);
        assert!(!change.is_probe_move() && change.without_camera().is_probe_move());
    }
}
