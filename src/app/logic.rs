//! Per-frame logic (no painting): shortcuts, dropped files, dialogs, the loader, the worker's
//! pixels and outcomes, saves waiting for the exact picture, and the edits the widgets
//! emitted.
//!
//! A loaded volume becomes the open document only once the worker has built its model: if
//! that fails, the open volume and its settings stay and the notice says why. A later edit
//! that cannot be rendered (the worker keeps the last good model) puts the settings back to
//! those of the picture shown.

use super::edits::{self, Edit, MAX_RENDER_SIDE_PX};
use super::loader::{Loaded, Outcome, Source};
use super::worker::Request;
use super::{ClickTool, Document, MeasurementCache, Notice, Opening, SfpApp, files, help};
use crate::cli::render::{OutputFormat, write_image};
use crate::scene::Camera;
use crate::viewing::Interp;
use std::sync::Arc;

/// Runs once per frame before the UI.
pub fn logic(app: &mut SfpApp, ctx: &egui::Context) {
    help::handle_keys(app, ctx);
    // Files dropped on the window open like the path field.
    let dropped = ctx.input(|i| i.raw.dropped_files.first().map(|f| f.path().to_path_buf()));
    if let Some(path) = dropped {
        app.path_text = path.display().to_string();
        app.open(Source::Path(path));
    }
    if let Some((action, answer)) = app.files.poll()
        && let Some(path) = answer
    {
        files::complete(app, action, path);
    }
    poll_loader(app);
    poll_worker(app, ctx);
    update_measurement(app);
    super::labels_ui::update(app);
    let title = match &app.doc {
        Some(doc) => format!("{} — sfpview", doc.source.display_name()),
        None => "sfpview".to_owned(),
    };
    if title != app.title {
        ctx.send_viewport_cmd(egui::ViewportCommand::Title(title.clone()));
        app.title = title;
    }
}

/// Takes a finished load: the new document goes to the worker (it becomes the open one once
/// its model is built), or the error is shown (the open volume stays).
fn poll_loader(app: &mut SfpApp) {
    let Some(loader) = &app.loader else {
        return;
    };
    match loader.poll() {
        Outcome::Running(_) => {}
        Outcome::Failed(message) => {
            app.loader = None;
            app.carry = None;
            app.pending_crop = None;
            fail_startup(app, &message);
            app.notice = Some(Notice::error(message));
        }
        Outcome::Loaded(loaded) => {
            app.loader = None;
            open_loaded(app, *loaded);
        }
    }
}

/// The state a freshly loaded volume is shown with: the command line's scene file, else the
/// default scene at the current render size (with the last run's view for the first stack).
fn open_loaded(app: &mut SfpApp, loaded: Loaded) {
    let camera = app.doc.as_ref().map_or_else(
        || Camera {
            width: 512,
            height: 512,
            ..Camera::default()
        },
        |d| d.state.scene.camera,
    );
    let mut state = edits::initial_state(
        crate::scene::defaults::default_scene(&loaded.volume),
        &camera,
        Interp::default(),
    );
    let mut stated_voxel_size_um = loaded.volume.voxel_size_um;
    let carrying = app.carry.is_some();
    if let Some(carried) = app.carry.take() {
        // The open stack at another voxel size: its settings, at the current render size.
        stated_voxel_size_um = app.doc.as_ref().and_then(|d| d.stated_voxel_size_um);
        state = carried;
        state.scene.camera.width = camera.width;
        state.scene.camera.height = camera.height;
    } else if let Some(path) = app.startup.scene.take() {
        let parsed = std::fs::read_to_string(&path)
            .map_err(|e| format!("{}: cannot read the scene file: {e}", path.display()))
            .and_then(|text| {
                crate::scene::json::parse(&text, &loaded.volume)
                    .map_err(|e| format!("{}: {e}", path.display()).replace('\n', " "))
            });
        match parsed {
            Ok(scene) => {
                app.fixed_size = Some((scene.camera.width, scene.camera.height));
                state.scene = scene;
            }
            Err(message) => {
                fail_startup(app, &message);
                app.notice = Some(Notice::error(message));
                return;
            }
        }
    } else if app.doc.is_none()
        && let Some(last) = &app.settings.last_view
    {
        let c = &mut state.scene.camera;
        if last.yaw_deg.is_finite() && last.pitch_deg.is_finite() {
            (c.yaw_deg, c.pitch_deg) = (last.yaw_deg, last.pitch_deg);
        }
        if last.zoom.is_finite() && last.zoom > 0.0 {
            c.zoom = last.zoom;
        }
        if let Some(interp) = app.settings.last_interp() {
            state.interp = interp;
        }
    }
    if let Source::Path(path) = &loaded.source {
        app.settings.add_recent(path);
    }
    let doc = Document {
        stats: loaded.stats,
        source: loaded.source,
        volume: loaded.volume,
        label_candidates: loaded.label_candidates,
        histograms: loaded.histograms,
        stated_voxel_size_um,
        state,
    };
    app.seq += 1;
    app.worker.send(Request {
        seq: app.seq,
        volume: Some(Arc::clone(&doc.volume)),
        state: Box::new(doc.state.clone()),
    });
    app.opening = Some(Opening {
        doc,
        seq: app.seq,
        carried: carrying,
    });
}

/// The worker's pixels into the texture; its outcomes: an opened volume shown, a request
/// that failed, an exact picture to save.
fn poll_worker(app: &mut SfpApp, ctx: &egui::Context) {
    if let Some(frame) = app.worker.take_frame() {
        app.texture.update(ctx, &frame);
    }
    let st = app.worker.status();
    let failed = st.failed.clone().filter(|f| f.seq == app.seq);
    if let Some(opening) = &app.opening {
        if st.applied_seq >= opening.seq {
            if let Some(opening) = app.opening.take() {
                match app.pending_crop.take() {
                    Some(super::crop::CropChange::To(crop)) => app.crop = Some(crop),
                    Some(super::crop::CropChange::Whole) => app.crop = None,
                    None if !opening.carried => {
                        app.crop = None;
                        app.crop_form = None;
                    }
                    None => {}
                }
                app.sent = Some(opening.doc.state.clone());
                app.doc = Some(opening.doc);
                app.measurement = None;
                app.pan_remainder_px = [0.0; 2];
                app.tool = ClickTool::Navigate;
                app.dragging_end = None;
                let (voxel, stated) = app.doc.as_ref().map_or((None, None), |d| {
                    (d.volume.voxel_size_um, d.stated_voxel_size_um)
                });
                app.voxel_form.size_um = voxel.unwrap_or([1.0; 3]);
                // A file without a voxel size asks for one (not in a screenshot run).
                app.voxel_form.asking =
                    voxel.is_none() && stated.is_none() && !app.startup.exit_when_exact;
                if app.notice.as_ref().is_some_and(|n| n.error) {
                    app.notice = None;
                }
                if let Some(path) = app.startup.screenshot.take() {
                    let exit = app.startup.exit_when_exact;
                    files::save_image(app, path, exit);
                    if let Some(n) = app.notice.clone().filter(|n| n.error) {
                        fail_startup(app, &n.text);
                    }
                }
            }
        } else if let Some(failure) = failed {
            let name = opening.doc.source.display_name();
            app.opening = None;
            app.pending_crop = None;
            let message = format!(
                "cannot show {name}: {}; {}",
                failure.message,
                advice(&failure.message)
            );
            fail_startup(app, &message);
            app.notice = Some(Notice::error(message));
        }
    } else if let (Some(failure), Some(doc)) = (failed, app.doc.as_mut()) {
        // The newest edit cannot be rendered: back to the settings of the picture shown.
        if let Some(shown) = &st.shown {
            doc.state = (**shown).clone();
            app.sent = Some(doc.state.clone());
        }
        app.seq += 1;
        app.notice = Some(Notice::error(format!(
            "cannot render this view: {}; the last good view and its settings are kept; {}",
            failure.message,
            advice(&failure.message)
        )));
    }
    finish_images(app, ctx);
}

/// What to change when a model cannot be built, from its error message.
fn advice(message: &str) -> &'static str {
    let lower = message.to_ascii_lowercase();
    if lower.contains("memory") || lower.contains("budget") || lower.contains("allocat") {
        "try a larger light reduction, a crop, or fewer visible channels"
    } else if lower.contains("rho") || lower.contains("light-reduce") {
        "choose another illumination method or hit density"
    } else {
        "change the setting back or open another stack"
    }
}

/// Writes the image saves whose picture is now exact.
fn finish_images(app: &mut SfpApp, ctx: &egui::Context) {
    if app.pending_images.is_empty() {
        return;
    }
    let (Some(doc), Some(exact)) = (&app.doc, app.worker.exact()) else {
        return;
    };
    if *exact.state != doc.state {
        return;
    }
    for pending in std::mem::take(&mut app.pending_images) {
        let written = OutputFormat::from_path(&pending.path).and_then(|format| {
            write_image(&exact.image, &pending.path, format)
                .map_err(|e| e.context(pending.path.display().to_string()))
        });
        match written {
            Ok(()) => {
                app.notice = Some(Notice::info(format!(
                    "Saved {} ({} × {} pixels)",
                    pending.path.display(),
                    exact.image.width,
                    exact.image.height
                )));
                if pending.exit {
                    ctx.send_viewport_cmd(egui::ViewportCommand::Close);
                }
            }
            Err(e) => {
                let message = format!("{e:#}").replace('\n', " ");
                if pending.exit {
                    fail_startup(app, &message);
                }
                app.notice = Some(Notice::error(message));
            }
        }
    }
}

/// In a command-line screenshot run (`--exit-when-exact`), an error ends the run: it is kept
/// for `run` to return, and the window closes.
fn fail_startup(app: &mut SfpApp, message: &str) {
    let screenshot_run = app.startup.exit_when_exact
        && (app.startup.screenshot.is_some() || app.pending_images.iter().any(|p| p.exit));
    if screenshot_run {
        *app.exit_error
            .lock()
            .unwrap_or_else(std::sync::PoisonError::into_inner) = Some(message.to_owned());
        app.ctx.send_viewport_cmd(egui::ViewportCommand::Close);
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
/// it changed. While a new volume waits for its model, edits are dropped (the panels are
/// disabled then).
pub fn apply_edits(app: &mut SfpApp) {
    let edits: Vec<Edit> = std::mem::take(&mut app.edits);
    if app.opening.is_some() {
        return;
    }
    let Some(doc) = app.doc.as_mut() else {
        return;
    };
    for edit in &edits {
        edits::apply(&mut doc.state, edit, &doc.volume);
    }
    if app.sent.as_ref() != Some(&doc.state) {
        app.seq += 1;
        app.worker.send(Request {
            seq: app.seq,
            volume: None,
            state: Box::new(doc.state.clone()),
        });
        app.sent = Some(doc.state.clone());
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
    fn render_size_follows_the_physical_pixels_up_to_the_scene_limit() {
        assert_eq!(render_size_px([800.0, 600.0]), (800, 600));
        // A HiDPI panel is rendered at its physical size, not capped and upscaled.
        assert_eq!(render_size_px([2560.0, 1600.0]), (2560, 1600));
        assert_eq!(render_size_px([40000.0, 20000.0]), (16384, 8192));
        assert_eq!(render_size_px([0.0, f32::NAN]), (1, 1));
    }

    #[test]
    fn advice_names_what_to_change() {
        assert!(advice("this stack needs 1.4 GB of memory").contains("light reduction"));
        assert!(advice("--rho applies to --illum template only").contains("illumination"));
    }
}
