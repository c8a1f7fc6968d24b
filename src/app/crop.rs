//! The crop box: an axis-aligned sub-volume the renderer treats as the volume (so a crop
//! also makes illumination and viewing cheaper). Cropping makes a new volume of the box's
//! voxels on the loader thread; the full stack is kept to crop again or to go back.
//!
//! **Saving.** The scene file (SPEC §7) has no crop key. While a crop is shown, Save scene
//! writes the scene in the full stack's frame — positions shifted by the box corner, the
//! camera's zoom and pan converted so every pixel keeps its ray — and says so: `sfpview
//! render` of the stack then shows the same view of the same place, uncropped. Open scene
//! while cropped converts the other way.

use super::SfpApp;
use super::edits::ViewState;
use super::loader::Loader;
use crate::scene::{Scene, ViewGeometry};
use crate::volume::{Channel, ChannelData, Volume};
use glam::DVec3;
use std::sync::Arc;

/// A crop: voxels `lo[a]..hi[a]` per axis of the full stack.
#[derive(Clone, Debug)]
pub struct Crop {
    /// The first voxel of the box, per axis.
    pub lo: [usize; 3],
    /// One past the last voxel, per axis.
    pub hi: [usize; 3],
    /// The whole stack.
    pub full: Arc<Volume>,
}

/// What the volume being made will show.
#[derive(Clone, Debug)]
pub enum CropChange {
    /// This crop.
    To(Crop),
    /// The whole stack again.
    Whole,
}

/// The box's voxels of `volume` as a volume of their own (voxel size kept).
pub fn crop_volume(volume: &Volume, lo: [usize; 3], hi: [usize; 3]) -> Volume {
    let dims = std::array::from_fn(|a| hi[a] - lo[a]);
    let [nx, ny, nz] = dims;
    let pick = |data: &ChannelData| -> ChannelData {
        macro_rules! take {
            ($v:expr, $variant:ident) => {{
                let mut out = Vec::with_capacity(nx * ny * nz);
                for k in lo[2]..hi[2] {
                    for j in lo[1]..hi[1] {
                        let row = volume.index(lo[0], j, k);
                        out.extend_from_slice(&$v[row..row + nx]);
                    }
                }
                ChannelData::$variant(out)
            }};
        }
        match data {
            ChannelData::U8(v) => take!(v, U8),
            ChannelData::U16(v) => take!(v, U16),
            ChannelData::U32(v) => take!(v, U32),
            ChannelData::I8(v) => take!(v, I8),
            ChannelData::I16(v) => take!(v, I16),
            ChannelData::I32(v) => take!(v, I32),
            ChannelData::F32(v) => take!(v, F32),
            ChannelData::F64(v) => take!(v, F64),
        }
    };
    Volume {
        dims,
        voxel_size_um: volume.voxel_size_um,
        channels: volume
            .channels
            .iter()
            .map(|c| Channel {
                name: c.name.clone(),
                kind: c.kind,
                data: pick(&c.data),
            })
            .collect(),
        source: volume.source.clone(),
    }
}

/// `lo`/`hi` clamped into `dims`, at least one voxel per axis.
pub fn clamped(lo: [usize; 3], hi: [usize; 3], dims: [usize; 3]) -> ([usize; 3], [usize; 3]) {
    let lo: [usize; 3] = std::array::from_fn(|a| lo[a].min(dims[a].saturating_sub(1)));
    let hi = std::array::from_fn(|a| hi[a].clamp(lo[a] + 1, dims[a]));
    (lo, hi)
}

/// `scene`, made for a box of extent `from_extent` whose corner sits at `shift_um` in the
/// frame of a box of extent `to_extent`, moved to that frame: positions shifted by
/// `shift_um`, the zoom scaled to keep the pixel size, the pan changed so every pixel keeps
/// its ray (SPEC §4: the world origin is the box centre).
pub fn moved_scene(
    scene: &Scene,
    shift_um: DVec3,
    from_extent: [f64; 3],
    to_extent: [f64; 3],
) -> Scene {
    let mut s = scene.clone();
    if let Some(p) = s.probe.as_mut() {
        p.a_um += shift_um;
        p.b_um = p.b_um.map(|b| b + shift_um);
    }
    let from = DVec3::from(from_extent);
    let to = DVec3::from(to_extent);
    let g = ViewGeometry::new(&scene.camera, from_extent);
    // The old box centre in the new world frame (origin at the new box centre).
    let delta = shift_um + from * 0.5 - to * 0.5;
    let c = &mut s.camera;
    c.zoom *= to.length() / from.length().max(f64::MIN_POSITIVE);
    c.pan_x_px -= delta.dot(g.u) / g.pixel_um;
    c.pan_y_px -= delta.dot(g.v) / g.pixel_um;
    s
}

impl SfpApp {
    /// Shows the box `lo..hi` (voxels of the full stack) as the volume; the settings are kept
    /// and the view keeps its rays.
    pub fn set_crop(&mut self, lo: [usize; 3], hi: [usize; 3]) {
        let Some(doc) = &self.doc else {
            return;
        };
        let (full, old_lo) = match &self.crop {
            Some(c) => (Arc::clone(&c.full), c.lo),
            None => (Arc::clone(&doc.volume), [0; 3]),
        };
        let (lo, hi) = clamped(lo, hi, full.dims);
        let s = full.spacing_um();
        let corner =
            |l: [usize; 3]| DVec3::from(std::array::from_fn::<f64, 3, _>(|a| l[a] as f64 * s[a]));
        let extent = |l: [usize; 3], h: [usize; 3]| -> [f64; 3] {
            std::array::from_fn(|a| (h[a] - l[a]) as f64 * s[a])
        };
        let whole = lo == [0; 3] && hi == full.dims;
        let state = ViewState {
            scene: moved_scene(
                &doc.state.scene,
                corner(old_lo) - corner(lo),
                doc.volume.extent_um(),
                extent(lo, hi),
            ),
            ..doc.state.clone()
        };
        self.carry = Some(state);
        self.pending_crop = Some(if whole {
            CropChange::Whole
        } else {
            CropChange::To(Crop {
                lo,
                hi,
                full: Arc::clone(&full),
            })
        });
        let wake = self.wake();
        let loader = Loader::start_with(doc.source.clone(), wake, move |_, _| {
            Ok(if whole {
                (*full).clone()
            } else {
                crop_volume(&full, lo, hi)
            })
        });
        self.start_loader(loader);
    }

    /// The crop shown, if any.
    pub fn crop(&self) -> Option<&Crop> {
        self.crop.as_ref()
    }
}

/// The crop section: the box in voxels, Apply, Remove.
pub fn crop_ui(app: &mut SfpApp, ui: &mut egui::Ui) {
    let Some(doc) = &app.doc else {
        return;
    };
    let dims = app.crop.as_ref().map_or(doc.volume.dims, |c| c.full.dims);
    ui.heading("Crop");
    let form = app
        .crop_form
        .get_or_insert_with(|| app.crop.as_ref().map_or(([0; 3], dims), |c| (c.lo, c.hi)));
    egui::Grid::new("crop grid").num_columns(2).show(ui, |ui| {
        for (axis, name) in ["x", "y", "z"].iter().enumerate() {
            ui.label(format!("{name} voxels"));
            ui.horizontal(|ui| {
                ui.add(egui::DragValue::new(&mut form.0[axis]).range(0..=dims[axis] - 1))
                    .on_hover_text(format!("The first voxel kept along {name}"));
                ui.label("to");
                ui.add(egui::DragValue::new(&mut form.1[axis]).range(1..=dims[axis]))
                    .on_hover_text(format!("One past the last voxel kept along {name}"));
            });
            ui.end_row();
        }
    });
    let (lo, hi) = clamped(form.0, form.1, dims);
    let mut apply = None;
    ui.horizontal(|ui| {
        if ui
            .button("Apply crop")
            .on_hover_text("Render only this box (cheaper); the full stack is kept")
            .clicked()
        {
            apply = Some((lo, hi));
        }
        if ui
            .add_enabled(app.crop.is_some(), egui::Button::new("Remove crop"))
            .on_hover_text("Back to the whole stack")
            .clicked()
        {
            apply = Some(([0; 3], dims));
        }
    });
    if let Some(c) = &app.crop {
        ui.weak(format!(
            "Showing x {}–{}, y {}–{}, z {}–{} of {} × {} × {}; a saved scene is of the whole stack",
            c.lo[0], c.hi[0], c.lo[1], c.hi[1], c.lo[2], c.hi[2], dims[0], dims[1], dims[2]
        ));
    }
    if let Some((lo, hi)) = apply {
        app.crop_form = Some((lo, hi));
        app.set_crop(lo, hi);
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::render::{Counters, Model, Renderer};
    use crate::scene::defaults::{default_probe, default_scene};

    #[test]
    fn a_cropped_volume_holds_the_box_voxels() {
        let v = crate::sample::bundled();
        let (lo, hi) = ([10, 20, 3], [50, 41, 30]);
        let c = crop_volume(&v, lo, hi);
        assert_eq!(c.dims, [40, 21, 27]);
        for (i, j, k) in [(0, 0, 0), (39, 20, 26), (7, 11, 13)] {
            for ch in 0..2 {
                assert_eq!(
                    c.channels[ch].data.get_f64(c.index(i, j, k)),
                    v.channels[ch]
                        .data
                        .get_f64(v.index(i + lo[0], j + lo[1], k + lo[2]))
                );
            }
        }
        assert_eq!(
            clamped([5, 0, 99], [2, 999, 0], [10, 10, 10]),
            ([5, 0, 9], [6, 10, 10])
        );
    }

    #[test]
    fn a_moved_scene_keeps_every_pixels_ray() {
        let v = crate::sample::bundled();
        let (lo, hi) = ([10, 20, 3], [90, 100, 30]);
        let c = crop_volume(&v, lo, hi);
        let mut scene = default_scene(&c);
        scene.camera.yaw_deg = 25.0;
        scene.camera.pitch_deg = -15.0;
        scene.camera.zoom = 1.7;
        scene.camera.pan_x_px = 3.0;
        scene.camera.width = 64;
        scene.camera.height = 48;
        scene.probe = Some(default_probe(&c));
        let s = v.spacing_um();
        let shift = DVec3::from(std::array::from_fn::<f64, 3, _>(|a| lo[a] as f64 * s[a]));
        let full = moved_scene(&scene, shift, c.extent_um(), v.extent_um());
        let renderer = |volume: &Volume, scene: &Scene| {
            let model = Model::new(
                Arc::new(volume.clone()),
                scene.clone(),
                Default::default(),
                Arc::new(Counters::default()),
            )
            .unwrap();
            Renderer::new(Arc::new(model), &scene.camera, Default::default()).unwrap()
        };
        let (a, b) = (renderer(&c, &scene), renderer(&v, &full));
        for (x, y) in [(0.5, 0.5), (31.5, 20.5), (63.5, 47.5)] {
            let (ra, rb) = (a.ray_at(x, y), b.ray_at(x, y));
            // The same line in the volume frame: the origins differ along d only.
            let oa = ra.origin_in_world + DVec3::from(c.extent_um()) * 0.5;
            let ob = rb.origin_in_world + DVec3::from(v.extent_um()) * 0.5 - shift;
            let diff = ob - oa;
            assert!(
                (diff - ra.dir * diff.dot(ra.dir)).length() < 1e-9,
                "{x} {y}: {diff:?}"
            );
            assert!((ra.dir - rb.dir).length() < 1e-12);
        }
        let p = full.probe.expect("probe");
        assert!((p.a_um - (default_probe(&c).a_um + shift)).length() < 1e-12);
    }
}
