//! The voxel size: asked for when the file states none, and overridable at any time. A new
//! voxel size makes a new volume (the same samples, on the loader thread) shown with the
//! settings kept: the channels' looks, the view, and the probe and table on the same voxels.

use super::edits::ViewState;
use super::loader::Loader;
use super::{Notice, SfpApp};
use crate::volume::Volume;
use glam::DVec3;
use std::sync::Arc;

/// The voxel size form: what the user typed, and whether the question is open.
#[derive(Clone, Debug, PartialEq)]
pub struct VoxelForm {
    /// `(sx, sy, sz)` µm as typed.
    pub size_um: [f64; 3],
    /// The "this file states no voxel size" window is open.
    pub asking: bool,
}

impl Default for VoxelForm {
    fn default() -> Self {
        Self {
            size_um: [1.0; 3],
            asking: false,
        }
    }
}

/// True when `size` is a usable voxel size (every side finite and > 0).
pub fn valid(size_um: [f64; 3]) -> bool {
    size_um.iter().all(|s| s.is_finite() && *s > 0.0)
}

impl SfpApp {
    /// Shows the open stack with voxel size `size_um` (µm): the volume is rebuilt with it on
    /// the loader thread and shown with the current settings, the probe and the table gap
    /// scaled to stay on the same voxels.
    pub fn set_voxel_size(&mut self, size_um: [f64; 3]) {
        let Some(doc) = &self.doc else {
            return;
        };
        if self.crop.is_some() {
            self.notice = Some(Notice::error(
                "remove the crop before changing the voxel size",
            ));
            return;
        }
        if !valid(size_um) {
            self.notice = Some(Notice::error(
                "the voxel size needs three positive numbers (µm)",
            ));
            return;
        }
        let old_spacing = doc.volume.spacing_um();
        let volume = Arc::clone(&doc.volume);
        self.carry = Some(rescaled(&doc.state, old_spacing, size_um));
        self.voxel_form.asking = false;
        let wake = self.wake();
        let loader = Loader::start_with(doc.source.clone(), wake, move |_, _| {
            Ok(Volume {
                voxel_size_um: Some(size_um),
                ..(*volume).clone()
            })
        });
        self.start_loader(loader);
    }
}

/// `state` for the same volume at voxel size `new_um` instead of `old_um`: every position in
/// µm scaled per axis (so it stays on the same voxels), the rest kept.
pub fn rescaled(state: &ViewState, old_um: [f64; 3], new_um: [f64; 3]) -> ViewState {
    let ratio = DVec3::from(new_um) / DVec3::from(old_um);
    let mut s = state.clone();
    if let Some(p) = s.scene.probe.as_mut() {
        p.a_um *= ratio;
        p.b_um = p.b_um.map(|b| b * ratio);
        p.radius_um *= ratio.min_element();
    }
    if let Some(t) = s.scene.table.as_mut() {
        t.gap_um *= ratio.z;
    }
    s
}

/// The window asking for a voxel size when the file states none.
pub fn ask_window(app: &mut SfpApp, ctx: &egui::Context) {
    if !app.voxel_form.asking || app.doc.is_none() {
        return;
    }
    let mut set = false;
    let mut keep = false;
    egui::Window::new("Voxel size")
        .collapsible(false)
        .resizable(false)
        .anchor(egui::Align2::CENTER_CENTER, egui::Vec2::ZERO)
        .show(ctx, |ui| {
            ui.label("This file states no voxel size. Enter it to measure in µm,");
            ui.label("or keep pixels (every voxel 1 × 1 × 1).");
            size_fields_ui(&mut app.voxel_form.size_um, ui);
            ui.horizontal(|ui| {
                set = ui
                    .button("Set voxel size")
                    .on_hover_text("Show the stack with this voxel size")
                    .clicked();
                keep = ui
                    .button("Keep pixels")
                    .on_hover_text("Measure in pixels; the voxel size can be set later")
                    .clicked();
            });
        });
    if set {
        let size = app.voxel_form.size_um;
        app.set_voxel_size(size);
    } else if keep {
        app.voxel_form.asking = false;
    }
}

/// Three fields for a voxel size in µm.
pub fn size_fields_ui(size_um: &mut [f64; 3], ui: &mut egui::Ui) {
    ui.horizontal(|ui| {
        for (axis, name) in ["x", "y", "z"].iter().enumerate() {
            ui.add(
                egui::DragValue::new(&mut size_um[axis])
                    .speed(0.001)
                    .range(1e-6..=1e6)
                    .max_decimals(4)
                    .prefix(format!("{name} "))
                    .suffix(" µm"),
            )
            .on_hover_text(format!("The voxel's size along {name}, µm"));
        }
    });
}

/// The voxel size row of the stack section: the current size, where it comes from, fields to
/// change it.
pub fn voxel_ui(app: &mut SfpApp, ui: &mut egui::Ui) {
    let Some(doc) = &app.doc else {
        return;
    };
    let origin = match (doc.volume.voxel_size_um, doc.stated_voxel_size_um) {
        (None, _) => "not stated: pixels",
        (Some(v), Some(s)) if v == s => "from the file",
        (Some(_), _) => "set by hand",
    };
    let current = doc.volume.voxel_size_um;
    ui.horizontal(|ui| {
        ui.label("Voxel size")
            .on_hover_text("The size of one voxel; positions and lengths are in µm");
        ui.weak(origin);
    });
    let form = &mut app.voxel_form;
    size_fields_ui(&mut form.size_um, ui);
    let changed = current != Some(form.size_um);
    let mut apply = false;
    ui.horizontal(|ui| {
        apply = ui
            .add_enabled(changed && valid(form.size_um), egui::Button::new("Apply"))
            .on_hover_text("Show the stack with this voxel size (the settings are kept)")
            .clicked();
        if let Some(stated) = doc.stated_voxel_size_um
            && current != Some(stated)
            && ui
                .button("From the file")
                .on_hover_text("Back to the voxel size the file states")
                .clicked()
        {
            form.size_um = stated;
            apply = true;
        }
    });
    if apply {
        let size = app.voxel_form.size_um;
        app.set_voxel_size(size);
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::illumination::IllumOptions;
    use crate::scene::defaults::{default_probe, default_scene, default_table};
    use crate::viewing::Interp;

    #[test]
    fn a_new_voxel_size_keeps_the_probe_on_its_voxels() {
        let v = crate::sample::bundled();
        let mut scene = default_scene(&v);
        let mut probe = default_probe(&v);
        probe.b_um = Some(DVec3::new(1.6, 3.2, 2.0));
        scene.probe = Some(probe.clone());
        scene.table = Some(default_table(v.extent_um()));
        let state = ViewState {
            scene,
            illum: IllumOptions::default(),
            interp: Interp::Bilinear,
        };
        let old = v.spacing_um();
        let new = [0.32, 0.08, 1.0];
        let s = rescaled(&state, old, new);
        let b = s.scene.probe.as_ref().and_then(|p| p.b_um).expect("b");
        // Voxel index coordinates p/s − ½ are unchanged.
        let b0 = probe.b_um.expect("b");
        for i in 0..3 {
            assert!((b[i] / new[i] - b0[i] / old[i]).abs() < 1e-12);
        }
        assert!((s.scene.table.expect("table").gap_um - 1.65 * 5.0).abs() < 1e-9);
        assert_eq!(s.scene.channels, state.scene.channels);
        assert!(valid(new) && !valid([1.0, 0.0, 1.0]) && !valid([1.0, f64::NAN, 1.0]));
    }
}
