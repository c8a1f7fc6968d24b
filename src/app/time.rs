//! The time slider of a file with several time points (an ImageJ hyperstack's `frames=`, an
//! OME-TIFF's `SizeT`): the chosen time point is loaded on the loader thread and shown with
//! the settings kept (windows, colours, view, probe, a voxel size set by hand); the open one
//! stays until it is there, and stays when the load fails.

use super::loader::{Loader, Source, load_path};
use super::{Notice, SfpApp};

impl SfpApp {
    /// Loads time point `time_point` (0-based) of the open file and shows it with the current
    /// settings.
    pub fn show_time_point(&mut self, time_point: usize) {
        let Some(doc) = &self.doc else {
            return;
        };
        let Source::Path(path) = doc.source.clone() else {
            return;
        };
        if self.crop.is_some() {
            self.notice = Some(Notice::error(
                "remove the crop before choosing another time point",
            ));
            return;
        }
        self.carry = Some(doc.state.clone());
        self.time_pending = Some(time_point);
        // A voxel size set by hand stays; the file's is the same at every time point.
        let voxel_size_um = doc.volume.voxel_size_um;
        let budget = self.memory_budget_bytes();
        let wake = self.wake();
        let loader = Loader::start_with(doc.source.clone(), wake, move |progress, cancel| {
            let mut volume = load_path(&path, time_point, budget, progress, cancel)?;
            volume.voxel_size_um = voxel_size_um.or(volume.voxel_size_um);
            Ok(volume)
        });
        self.start_loader(loader);
    }

    /// The time point shown (0-based) and the file's count.
    pub fn time_point(&self) -> Option<(usize, usize)> {
        let source = &self.doc.as_ref()?.volume.source;
        Some((source.time_point, source.time_points.max(1)))
    }
}

/// The time slider, for a file with several time points; a drag loads the time point where
/// it is released.
pub fn time_ui(app: &mut SfpApp, ui: &mut egui::Ui) {
    let Some((shown, count)) = app.time_point() else {
        return;
    };
    if count <= 1 {
        return;
    }
    if app.loader.is_none() && app.opening.is_none() {
        app.time_pending = None;
    }
    let mut one_based = app.time_drag.or(app.time_pending).unwrap_or(shown) + 1;
    let response = ui
        .horizontal(|ui| {
            ui.label("Time point");
            ui.add(egui::Slider::new(&mut one_based, 1..=count).suffix(format!(" of {count}")))
        })
        .inner
        .on_hover_text("The time point shown; it loads when the slider is released");
    let chosen = one_based - 1;
    if response.dragged() {
        app.time_drag = Some(chosen);
    } else if response.changed() || response.drag_stopped() {
        app.time_drag = None;
        if chosen != shown && app.time_pending != Some(chosen) {
            app.show_time_point(chosen);
        }
    }
}
