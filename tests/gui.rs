#![cfg(feature = "gui")]
//! The GUI, headless (egui_kittest, no GPU): the app on the bundled sample, its widgets found
//! by their AccessKit labels. A refining app keeps asking for repaints, so these tests use
//! `run_steps`, never `run`, and poll the background threads with a bounded number of steps.

use egui_kittest::Harness;
use egui_kittest::kittest::Queryable as _;
use glam::DVec3;
use sfpview::app::{Edit, SfpApp};
use sfpview::scene::json::default_probe;
use std::path::PathBuf;
use std::time::Duration;

/// The window size of the tests: small, so the render is small.
const WINDOW: [f32; 2] = [760.0, 520.0];

fn harness(path: Option<PathBuf>) -> Harness<'static, SfpApp> {
    Harness::builder()
        .with_size(WINDOW)
        .build_eframe(move |cc| SfpApp::new(&cc.egui_ctx, path).expect("app starts"))
}

/// Steps the UI until `done` holds (the loader and the worker run on their own threads);
/// `false` when it did not within a generous bound.
fn step_until(h: &mut Harness<'_, SfpApp>, mut done: impl FnMut(&SfpApp) -> bool) -> bool {
    for _ in 0..4000 {
        h.run_steps(1);
        if done(h.state()) {
            return true;
        }
        std::thread::sleep(Duration::from_millis(5));
    }
    false
}

/// A harness with the sample loaded and its first pixels on screen.
fn sample_harness() -> Harness<'static, SfpApp> {
    let mut h = harness(None);
    assert!(
        step_until(&mut h, |app| app.texture_updates() > 0),
        "the sample's image never reached the texture"
    );
    h
}

/// The centre of the image area (right of the side panel, above the status bar).
fn image_centre(h: &Harness<'_, SfpApp>) -> egui::Pos2 {
    let _ = h;
    egui::Pos2::new(WINDOW[0] - 160.0, WINDOW[1] / 2.0)
}

/// Presses the primary button at `from`, moves to `to` in a few steps, releases.
fn drag(h: &mut Harness<'_, SfpApp>, from: egui::Pos2, to: egui::Pos2, modifiers: egui::Modifiers) {
    drag_with(h, egui::PointerButton::Primary, from, to, modifiers);
}

/// Presses `button` at `from`, moves to `to` in a few steps, releases.
fn drag_with(
    h: &mut Harness<'_, SfpApp>,
    button: egui::PointerButton,
    from: egui::Pos2,
    to: egui::Pos2,
    modifiers: egui::Modifiers,
) {
    h.event(egui::Event::PointerMoved(from));
    h.run_steps(1);
    h.event_modifiers(
        egui::Event::PointerButton {
            pos: from,
            button,
            pressed: true,
            modifiers,
        },
        modifiers,
    );
    h.run_steps(1);
    for i in 1..=4 {
        let p = from + (to - from) * (i as f32 / 4.0);
        h.event_modifiers(egui::Event::PointerMoved(p), modifiers);
        h.run_steps(1);
    }
    h.event_modifiers(
        egui::Event::PointerButton {
            pos: to,
            button,
            pressed: false,
            modifiers,
        },
        modifiers,
    );
    h.run_steps(2);
}

#[test]
fn starts_on_the_sample_and_shows_the_image() {
    let mut h = sample_harness();
    let volume = h.state().volume().expect("a volume is open");
    assert_eq!(volume.dims, sfpview::sample::DIMS);
    // The texture takes the render size, which follows the central panel.
    let same_size = |app: &SfpApp| {
        let camera = app.view_state().expect("state").scene.camera;
        app.texture_size() == Some([camera.width as usize, camera.height as usize])
    };
    assert!(
        step_until(&mut h, same_size),
        "the texture never took the panel's size"
    );
    let camera = h.state().view_state().expect("state").scene.camera;
    assert!(camera.width > 100 && camera.width < WINDOW[0] as u32);
    assert!(camera.height > 100 && camera.height < WINDOW[1] as u32);
    // The status bar and the channel names from the file are shown.
    assert!(h.query_by_label("vessel").is_some());
    assert!(h.query_by_label("nerve").is_some());
    assert!(h.query_by_label_contains("167 × 153 × 33 voxels").is_some());
    // More steps land more refinement passes.
    let before = h.state().texture_updates();
    assert!(step_until(&mut h, |app| app.texture_updates() > before + 2));
}

#[test]
fn channel_visibility_checkbox_changes_the_rendered_scene() {
    let mut h = sample_harness();
    let applied = h.state().worker_status().edits_applied;
    assert!(
        h.state().view_state().expect("state").scene.channels[0]
            .material
            .visible
    );
    h.get_by_label("vessel").click();
    // The worker plans, commits and renders the new scene.
    assert!(
        step_until(&mut h, |app| {
            let st = app.worker_status();
            st.edits_applied > applied
                && st.scene.is_some_and(|s| {
                    !s.channels[0].material.visible && s.channels[1].material.visible
                })
        }),
        "the worker never showed the scene with the vessel channel hidden"
    );
    assert!(
        !h.state().view_state().expect("state").scene.channels[0]
            .material
            .visible
    );
}

#[test]
fn a_bad_file_shows_an_error_and_keeps_the_volume() {
    let dir = tempfile::tempdir().expect("temp dir");
    let bad = dir.path().join("broken.tif");
    std::fs::write(&bad, b"this is not a TIFF file at all").expect("write");
    let mut h = sample_harness();
    let dims = h.state().volume().expect("volume").dims;
    h.get_by_role(egui::accesskit::Role::TextInput).focus();
    h.run_steps(1);
    h.get_by_role(egui::accesskit::Role::TextInput)
        .type_text(&bad.display().to_string());
    h.run_steps(1);
    h.get_by_label("Open").click();
    assert!(
        step_until(&mut h, |app| !app.is_loading()
            && app.load_error().is_some()),
        "no error after opening a bad file: loading {}, error {:?}, path field {:?}",
        h.state().is_loading(),
        h.state().load_error(),
        h.get_by_role(egui::accesskit::Role::TextInput).value()
    );
    let error = h.state().load_error().expect("error").to_owned();
    assert!(
        error.contains("broken.tif"),
        "error names the file: {error}"
    );
    assert!(!error.contains('\n'));
    h.run_steps(1);
    assert!(h.query_by_label_contains("broken.tif").is_some());
    assert_eq!(h.state().volume().expect("volume kept").dims, dims);
    assert!(h.state().load_error().is_some());
}

#[test]
fn the_probe_panel_shows_the_length_of_the_probe() {
    let mut h = sample_harness();
    let volume = h.state().volume().expect("volume").clone();
    let mut probe = default_probe(&volume);
    probe.a_um = DVec3::new(5.0, 6.0, 2.0);
    probe.b_um = Some(DVec3::new(8.0, 10.0, 2.0));
    h.state_mut().push_edit(Edit::Probe(Some(probe)));
    h.run_steps(3);
    // |(3, 4, 0)| = 5 µm.
    assert!(
        h.query_by_label("Length 5.00 µm").is_some(),
        "no probe length shown"
    );
    assert!(h.query_by_label("vessel value").is_some());
    let st = h.state();
    assert!(st.view_state().expect("state").scene.probe.is_some());
}

#[test]
fn dragging_the_image_rotates_and_ctrl_drag_moves_the_probe() {
    let mut h = sample_harness();
    let c = image_centre(&h);
    drag(&mut h, c, c + egui::vec2(60.0, 0.0), egui::Modifiers::NONE);
    let camera = h.state().view_state().expect("state").scene.camera;
    assert!(
        camera.yaw_deg > 5.0,
        "yaw after a drag right: {}",
        camera.yaw_deg
    );
    assert!(h.state().view_state().expect("state").scene.probe.is_none());
    // Ctrl-drag creates the probe and moves its end b in the view plane.
    drag(&mut h, c, c + egui::vec2(0.0, 40.0), egui::Modifiers::CTRL);
    let state = h.state().view_state().expect("state");
    let probe = state.scene.probe.as_ref().expect("probe created");
    let b = probe.b_um.expect("b moved");
    assert!(
        (b - probe.a_um).length() > 0.5,
        "b moved {:?}",
        b - probe.a_um
    );
    assert_eq!(
        state.scene.camera.yaw_deg, camera.yaw_deg,
        "ctrl-drag does not rotate"
    );
}

/// A file dropped on the window, as eframe hands it over.
#[derive(Debug)]
struct Dropped(PathBuf);

impl egui::DroppedFile for Dropped {
    fn path(&self) -> &std::path::Path {
        &self.0
    }

    fn bytes(&self) -> Result<Vec<u8>, String> {
        std::fs::read(&self.0).map_err(|e| e.to_string())
    }
}

#[test]
fn a_dropped_file_is_opened() {
    let dir = tempfile::tempdir().expect("temp dir");
    let bad = dir.path().join("dropped.tif");
    std::fs::write(&bad, [0u8; 3]).expect("write");
    let mut h = sample_harness();
    h.input_mut()
        .dropped_files
        .push(std::sync::Arc::new(Dropped(bad)));
    assert!(
        step_until(&mut h, |app| !app.is_loading()
            && app.load_error().is_some_and(|e| e.contains("dropped.tif"))),
        "the dropped file was not opened: {:?}",
        h.state().load_error()
    );
    assert_eq!(
        h.state().volume().expect("volume kept").dims,
        sfpview::sample::DIMS
    );
}

#[test]
fn a_label_image_is_offered_as_labels_and_shown_as_materials() {
    let Some(path) = crate::util::require_shared_file("data/platynereis_tp7_nuclei_gt_labels.tif")
    else {
        return;
    };
    let mut h = harness(Some(path));
    assert!(
        step_until(&mut h, |app| app.volume().is_some()
            && app.texture_updates() > 0),
        "the label image never showed: {:?}",
        h.state().load_error()
    );
    // No voxel size in the file: the UI says "pixels".
    assert!(h.query_by_label_contains("(pixels)").is_some());
    let applied = h.state().worker_status().edits_applied;
    h.get_by_label("Show Channel 1 as labels").click();
    assert!(
        step_until(&mut h, |app| {
            let st = app.worker_status();
            st.edits_applied > applied
                && st.scene.is_some_and(|s| {
                    s.labels.as_ref().map(|l| l.channel) == Some(0) && s.channels.is_empty()
                })
        }),
        "the worker never showed channel 1 as labels: {:?}",
        h.state().worker_status().error
    );
}

#[test]
fn right_drag_pans_by_whole_pixels() {
    let mut h = sample_harness();
    let c = image_centre(&h);
    drag_with(
        &mut h,
        egui::PointerButton::Secondary,
        c,
        c + egui::vec2(-30.0, 12.0),
        egui::Modifiers::NONE,
    );
    let camera = h.state().view_state().expect("state").scene.camera;
    assert!(
        camera.pan_x_px < -10.0 && camera.pan_y_px > 4.0,
        "{camera:?}"
    );
    assert_eq!(
        camera.pan_x_px.fract(),
        0.0,
        "whole pixels: {}",
        camera.pan_x_px
    );
    assert_eq!(
        camera.pan_y_px.fract(),
        0.0,
        "whole pixels: {}",
        camera.pan_y_px
    );
    assert_eq!(
        (camera.yaw_deg, camera.pitch_deg),
        (0.0, 0.0),
        "a pan does not rotate"
    );
}
