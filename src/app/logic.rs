//! Per-frame logic (no painting): dropped files, the loader, the worker's pixels and the
//! edits the widgets emitted.

use super::edits::{self, Edit, MAX_RENDER_SIDE_PX};
use super::loader::{Outcome, Source};
use super::worker::Request;
use super::{Document, MeasurementCache, SfpApp};
use crate::scene::Camera;
use crate::viewing::Interp;

/// Runs once per frame before the UI.
pub fn logic(app: &mut SfpApp, ctx: &egui::Context) {
    // Files dropped on the window open like the path field.
    let dropped = ctx.input(|i| i.raw.dropped_files.first().map(|f| f.path().to_path_buf()));
    if let Some(path) = dropped {
        app.path_text = path.display().to_string();
        app.open(Source::Path(path));
    }
    poll_loader(app);
    // The worker's pixels into the texture.
    if let Some(frame) = app.worker.take_frame() {
        app.texture.update(ctx, &frame);
    }
    update_measurement(app);
    let title = match &app.doc {
        Some(doc) => format!("{} — sfpview", doc.source.display_name()),
        None => "sfpview".to_owned(),
    };
    if title != app.title {
        ctx.send_viewport_cmd(egui::ViewportCommand::Title(title.clone()));
        app.title = title;
    }
}

/// Takes a finished load: a new document and session, or the error (the open volume stays).
fn poll_loader(app: &mut SfpApp) {
    let Some(loader) = &app.loader else {
        return;
    };
    match loader.poll() {
        Outcome::Running(_) => {}
        Outcome::Failed(message) => {
            app.load_error = Some(message);
            app.loader = None;
        }
        Outcome::Loaded(loaded) => {
            app.loader = None;
            app.load_error = None;
            // The new volume keeps the current render size.
            let camera = app.doc.as_ref().map_or_else(
                || Camera {
                    width: 512,
                    height: 512,
                    ..Camera::default()
                },
                |d| d.state.scene.camera,
            );
            let state = edits::initial_state(
                crate::scene::json::default_scene(&loaded.volume),
                &camera,
                Interp::default(),
            );
            let doc = Document {
                stats: loaded.stats,
                source: loaded.source,
                volume: loaded.volume,
                label_candidates: loaded.label_candidates,
                state,
            };
            app.worker.send(Request::Open {
                volume: std::sync::Arc::clone(&doc.volume),
                state: Box::new(doc.state.clone()),
            });
            app.doc = Some(doc);
            app.measurement = None;
            app.pan_remainder_px = [0.0; 2];
        }
    }
}

/// Recomputes the probe's measurements when the probe (or the label channel) changed.
fn update_measurement(app: &mut SfpApp) {
    let Some(doc) = &app.doc else {
        app.measurement = None;
        return;
    };
    let scene = &doc.state.scene;
    let Some(probe) = &scene.probe else {
        app.measurement = None;
        return;
    };
    let label_channel = scene.labels.as_ref().map(|l| l.channel);
    let fresh = app
        .measurement
        .as_ref()
        .is_some_and(|m| m.probe == *probe && m.label_channel == label_channel);
    if !fresh {
        app.measurement = Some(MeasurementCache {
            probe: probe.clone(),
            label_channel,
            measurement: crate::probe::measure::measure(&doc.volume, probe, label_channel),
        });
    }
}

/// Applies the edits the widgets emitted this frame; sends the new state to the worker when
/// it changed.
pub fn apply_edits(app: &mut SfpApp) {
    let edits: Vec<Edit> = std::mem::take(&mut app.edits);
    let Some(doc) = app.doc.as_mut() else {
        return;
    };
    let mut changed = false;
    for edit in &edits {
        changed |= edits::apply(&mut doc.state, edit, &doc.volume);
    }
    if changed {
        app.worker.send(Request::Show(Box::new(doc.state.clone())));
    }
}

/// The render size for a panel of `size_px` physical pixels: each side at most
/// [`MAX_RENDER_SIDE_PX`], the aspect kept, at least 1.
pub fn render_size_px(size_px: [f32; 2]) -> (u32, u32) {
    let [w, h] = size_px.map(|x| if x.is_finite() { x.max(1.0) } else { 1.0 });
    let scale = (MAX_RENDER_SIDE_PX as f32 / w.max(h)).min(1.0);
    let side = |x: f32| ((x * scale).round() as u32).clamp(1, MAX_RENDER_SIDE_PX);
    (side(w), side(h))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn render_size_is_capped_keeping_the_aspect() {
        assert_eq!(render_size_px([800.0, 600.0]), (800, 600));
        assert_eq!(render_size_px([2048.0, 1024.0]), (1024, 512));
        assert_eq!(render_size_px([0.0, f32::NAN]), (1, 1));
    }
}
