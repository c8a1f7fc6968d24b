#![cfg(feature = "gui")]
//! The GUI, headless (egui_kittest, no GPU): the app on the bundled sample, its widgets found
//! by their AccessKit labels. A refining app keeps asking for repaints, so these tests use
//! `run_steps`, never `run`. Between steps they wait on the app's background events (the
//! loader's and the render thread's), never sleep; the render thread refines by a ray budget
//! with a fixed schedule, so the work done does not depend on the machine's load.
//!
//! The last test runs the real binary under a display (Xvfb in CI): its `--screenshot` is the
//! image `sfpview render` writes for the same scene.

use egui_kittest::Harness;
use egui_kittest::kittest::Queryable as _;
use glam::DVec3;
use sfpview::app::worker::WorkerOptions;
use sfpview::app::{AppOptions, ClickTool, Edit, FileAction, FilePicker, ProbeEnd, SfpApp};
use sfpview::refine::{Budget, RefinerOptions, Schedule};
use sfpview::scene::ViewGeometry;
use sfpview::scene::defaults::default_probe;
use std::collections::VecDeque;
use std::path::{Path, PathBuf};
use std::process::Command;
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

/// The window size of the tests: small, so the render is small.
const WINDOW: [f32; 2] = [900.0, 560.0];

/// Answers the file dialogs with the paths queued by the test.
#[derive(Default)]
struct Answers(Mutex<VecDeque<PathBuf>>);

impl Answers {
    fn push(&self, path: &Path) {
        self.0
            .lock()
            .expect("answers")
            .push_back(path.to_path_buf());
    }
}

impl FilePicker for Answers {
    fn pick(&self, _: FileAction, _: &str, _: Option<&Path>) -> Option<PathBuf> {
        self.0.lock().expect("answers").pop_front()
    }
}

/// A ray budget and a fixed schedule: the same work on every run.
fn worker_options() -> WorkerOptions {
    WorkerOptions {
        budget: Budget::Rays(20_000),
        refiner: RefinerOptions {
            schedule: Schedule::Fixed { a0: 24, da: 8 },
            ..RefinerOptions::default()
        },
    }
}

fn harness_with(path: Option<PathBuf>, answers: &Arc<Answers>) -> Harness<'static, SfpApp> {
    let options = AppOptions {
        path,
        worker: worker_options(),
        picker: Arc::clone(answers) as Arc<dyn FilePicker>,
        ..AppOptions::default()
    };
    Harness::builder()
        .with_size(WINDOW)
        .build_eframe(move |cc| SfpApp::new(&cc.egui_ctx, options).expect("app starts"))
}

fn harness(path: Option<PathBuf>) -> Harness<'static, SfpApp> {
    harness_with(path, &Arc::new(Answers::default()))
}

/// Steps the UI until `done` holds, waiting on the background threads between steps; fails
/// naming `what` when it does not within two minutes.
fn step_until(h: &mut Harness<'_, SfpApp>, what: &str, mut done: impl FnMut(&SfpApp) -> bool) {
    let deadline = Instant::now() + Duration::from_secs(120);
    loop {
        let seen = h.state().background_events();
        h.run_steps(1);
        if done(h.state()) {
            return;
        }
        assert!(
            Instant::now() < deadline,
            "{what} did not happen: notice {:?}, status {:?}",
            h.state().notice(),
            h.state().worker_status()
        );
        h.state()
            .wait_for_background(seen, Duration::from_millis(200));
    }
}

/// The picture is exact and shows the state the UI holds.
fn exact(app: &SfpApp) -> bool {
    let st = app.worker_status();
    st.done && st.shown.as_deref() == app.view_state() && !app.is_loading()
}

/// A harness with the sample loaded and its picture exact.
fn sample_harness() -> Harness<'static, SfpApp> {
    sample_harness_with(&Arc::new(Answers::default()))
}

fn sample_harness_with(answers: &Arc<Answers>) -> Harness<'static, SfpApp> {
    let mut h = harness_with(None, answers);
    step_until(&mut h, "the sample's exact picture", |app| {
        exact(app) && app.texture_updates() > 0
    });
    // The condition was seen after the frame was drawn: one more frame shows it.
    h.run_steps(1);
    h
}

/// Where a point of the volume (µm, box corner at 0) is on screen now.
fn screen_of(app: &SfpApp, p_um: DVec3) -> egui::Pos2 {
    let state = app.view_state().expect("state");
    let extent = app.volume().expect("volume").extent_um();
    let g = ViewGeometry::new(&state.scene.camera, extent);
    let map = app.picture().expect("the picture was drawn");
    map.to_screen(g.project(p_um - DVec3::from(extent) * 0.5))
}

/// The centre of the picture.
fn picture_centre(app: &SfpApp) -> egui::Pos2 {
    app.picture().expect("the picture was drawn").rect.center()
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

fn drag(h: &mut Harness<'_, SfpApp>, from: egui::Pos2, to: egui::Pos2, modifiers: egui::Modifiers) {
    drag_with(h, egui::PointerButton::Primary, from, to, modifiers);
}

/// A click of the primary button at `pos`.
fn click_at(h: &mut Harness<'_, SfpApp>, pos: egui::Pos2) {
    h.event(egui::Event::PointerMoved(pos));
    h.run_steps(1);
    for pressed in [true, false] {
        h.event(egui::Event::PointerButton {
            pos,
            button: egui::PointerButton::Primary,
            pressed,
            modifiers: egui::Modifiers::NONE,
        });
        h.run_steps(1);
    }
    h.run_steps(1);
}

/// Clicks the widget labelled `label`, scrolled into view first (the side panel scrolls).
fn press(h: &mut Harness<'_, SfpApp>, label: &str) {
    h.get_by_label(label).scroll_to_me();
    h.run_steps(4);
    h.get_by_label(label).click();
    h.run_steps(1);
}

/// A key press (and release).
fn key(h: &mut Harness<'_, SfpApp>, key: egui::Key, modifiers: egui::Modifiers) {
    h.key_press_modifiers(modifiers, key);
    h.run_steps(2);
}

fn probe_of(app: &SfpApp) -> Option<sfpview::scene::Probe> {
    app.view_state().and_then(|s| s.scene.probe.clone())
}

#[test]
fn starts_on_the_sample_and_shows_the_image() {
    let h = sample_harness();
    let volume = h.state().volume().expect("a volume is open");
    assert_eq!(volume.dims, sfpview::sample::DIMS);
    // The texture takes the render size, which follows the central panel.
    let camera = h.state().view_state().expect("state").scene.camera;
    assert_eq!(
        h.state().texture_size(),
        Some([camera.width as usize, camera.height as usize])
    );
    let map = h.state().picture().expect("picture");
    assert!(
        (map.rect.width() - camera.width as f32).abs() <= 1.0,
        "{map:?} {camera:?}"
    );
    assert!(camera.width > 300 && camera.width < WINDOW[0] as u32);
    assert!(camera.height > 300 && camera.height < WINDOW[1] as u32);
    // The status bar and the channel names from the file are shown.
    assert!(h.query_by_label("vessel").is_some());
    assert!(h.query_by_label("nerve").is_some());
    assert!(h.query_by_label_contains("167 × 153 × 33 voxels").is_some());
    assert!(h.query_by_label_contains("exact · pass").is_some());
}

#[test]
fn channel_visibility_checkbox_changes_the_rendered_scene() {
    let mut h = sample_harness();
    let applied = h.state().worker_status().edits_applied;
    h.get_by_label("vessel").click();
    step_until(&mut h, "the vessel channel hidden in the picture", |app| {
        let st = app.worker_status();
        st.edits_applied > applied
            && st.shown.is_some_and(|s| {
                !s.scene.channels[0].material.visible && s.scene.channels[1].material.visible
            })
    });
}

#[test]
fn a_bad_file_shows_an_error_and_keeps_the_volume() {
    let dir = tempfile::tempdir().expect("temp dir");
    let bad = dir.path().join("broken.tif");
    std::fs::write(&bad, b"this is not a TIFF file at all").expect("write");
    let mut h = sample_harness();
    let before = h.state().view_state().cloned();
    h.get_by_role(egui::accesskit::Role::TextInput).focus();
    h.run_steps(1);
    h.get_by_role(egui::accesskit::Role::TextInput)
        .type_text(&bad.display().to_string());
    h.run_steps(1);
    h.get_by_label("Open").click();
    step_until(&mut h, "an error for the bad file", |app| {
        !app.is_loading() && app.load_error().is_some()
    });
    let error = h.state().load_error().expect("error").to_owned();
    assert!(
        error.contains("broken.tif"),
        "error names the file: {error}"
    );
    assert!(!error.contains('\n'));
    h.run_steps(1);
    assert!(h.query_all_by_label_contains("broken.tif").count() >= 1);
    assert_eq!(
        h.state().volume().expect("volume kept").dims,
        sfpview::sample::DIMS
    );
    assert_eq!(h.state().view_state().cloned(), before, "settings kept");
}

#[test]
fn the_probe_panel_shows_the_measurement() {
    let mut h = sample_harness();
    let volume = h.state().volume().expect("volume").clone();
    let mut probe = default_probe(&volume);
    probe.a_um = DVec3::new(5.0, 6.0, 2.0);
    probe.b_um = Some(DVec3::new(8.0, 10.0, 2.0));
    h.state_mut().push_edit(Edit::Probe(Some(probe)));
    h.run_steps(3);
    // |(3, 4, 0)| = 5 µm; a = (5, 6, 2) µm is voxel index (30.75, 37, 9.5).
    assert!(h.query_by_label("Length 5.00 µm").is_some(), "no length");
    assert!(
        h.query_by_label("5.00, 6.00, 2.00").is_some(),
        "no position"
    );
    assert!(
        h.query_by_label("30.75, 37.00, 9.50").is_some(),
        "no voxel index"
    );
    assert!(h.query_by_label("Copy").is_some() && h.query_by_label("Export…").is_some());
}

/// The screen point over the sample's vessel axis, halfway along it.
fn over_the_vessel(app: &SfpApp) -> egui::Pos2 {
    let t = sfpview::sample::truth();
    let [p, q] = t.vessel_axis_um.map(DVec3::from);
    screen_of(app, (p + q) * 0.5)
}

#[test]
fn a_click_places_the_probe_at_the_depth_the_picture_shows_on_the_vessel() {
    let mut h = sample_harness();
    press(&mut h, "Place…");
    assert_eq!(h.state().tool(), ClickTool::PlaceProbe(ProbeEnd::A));
    let click = over_the_vessel(h.state());
    click_at(&mut h, click);
    let probe = probe_of(h.state()).expect("end a placed");
    assert_eq!(probe.b_um, None);
    assert_eq!(h.state().tool(), ClickTool::PlaceProbe(ProbeEnd::B));
    // The point lies on the ray of the clicked point…
    let on_screen = screen_of(h.state(), probe.a_um);
    assert!(
        on_screen.distance(click) < 0.01,
        "{on_screen:?} vs {click:?}"
    );
    // …and, seen along +z (yaw = pitch = 0) through the axis, at the vessel's near wall:
    // the wall towards the viewer emits more than half of what reaches it (the far wall is
    // seen through the tube). The box centre or the entry face would be ≥ 1.3 µm off.
    let t = sfpview::sample::truth();
    let a = probe.a_um.to_array();
    let radial = t.distance_to_vessel_axis_um(a);
    let wall = t.vessel_wall_fwhm_um + 2.0 * t.psf_sigma_um[2];
    assert!(
        (radial - t.vessel_radius_um).abs() <= wall,
        "end a at {a:?}: {radial} µm from the axis, the wall is at {} ± {wall}",
        t.vessel_radius_um
    );
    let axis_z = (t.vessel_axis_um[0][2] + t.vessel_axis_um[1][2]) / 2.0;
    assert!(a[2] < axis_z, "the near wall (z {} < {axis_z})", a[2]);
    // A second click places b, and the tool is done.
    let click_b = click + egui::vec2(60.0, 16.0);
    click_at(&mut h, click_b);
    let probe = probe_of(h.state()).expect("probe");
    let b = probe.b_um.expect("end b placed");
    assert!(screen_of(h.state(), b).distance(click_b) < 0.01);
    assert_eq!(h.state().tool(), ClickTool::Navigate);
    // The worker shows the probe, casting its shadow, through the local update.
    step_until(&mut h, "the probe in the exact picture", |app| {
        exact(app)
            && app
                .worker_status()
                .shown
                .is_some_and(|s| s.scene.probe.as_ref() == Some(&probe))
    });
}

#[test]
fn a_click_on_nothing_says_so_and_places_nothing() {
    let mut h = sample_harness();
    key(&mut h, egui::Key::P, egui::Modifiers::NONE);
    assert_eq!(h.state().tool(), ClickTool::PlaceProbe(ProbeEnd::A));
    // The picture's corner is outside the volume's box.
    let corner = h.state().picture().expect("picture").rect.left_top() + egui::vec2(3.0, 3.0);
    click_at(&mut h, corner);
    assert!(probe_of(h.state()).is_none());
    let notice = h.state().notice().expect("a notice").text.clone();
    assert!(notice.contains("Nothing under the cursor"), "{notice}");
    assert_eq!(h.state().tool(), ClickTool::PlaceProbe(ProbeEnd::A));
    key(&mut h, egui::Key::Escape, egui::Modifiers::NONE);
    assert_eq!(h.state().tool(), ClickTool::Navigate);
}

#[test]
fn dragging_an_end_moves_it_parallel_to_the_screen_and_shift_drag_in_depth() {
    let mut h = sample_harness();
    // A turned view, so the screen plane is not a volume plane.
    h.state_mut().push_edit(Edit::Rotate {
        dyaw_deg: 30.0,
        dpitch_deg: -20.0,
    });
    let volume = h.state().volume().expect("volume").clone();
    let mut probe = default_probe(&volume);
    probe.b_um = Some(probe.a_um + DVec3::new(4.0, 1.0, 0.5));
    h.state_mut().push_edit(Edit::Probe(Some(probe.clone())));
    h.run_steps(2);
    let camera = h.state().view_state().expect("state").scene.camera;
    let g = ViewGeometry::new(&camera, volume.extent_um());
    let px_per_point = h.state().picture().expect("picture").px_per_point;
    // Drag end a by (40, −20) points: it moves by that many pixels along u and v.
    let from = screen_of(h.state(), probe.a_um);
    drag(
        &mut h,
        from,
        from + egui::vec2(40.0, -20.0),
        egui::Modifiers::NONE,
    );
    let moved = probe_of(h.state()).expect("probe");
    let shift = moved.a_um - probe.a_um;
    assert!(shift.dot(g.d).abs() < 1e-9, "stays at its depth: {shift:?}");
    let expected = (g.u * 40.0 - g.v * 20.0) * px_per_point * g.pixel_um;
    assert!(
        (shift - expected).length() < 1e-6,
        "{shift:?} vs {expected:?}"
    );
    assert_eq!(moved.b_um, probe.b_um, "b stays");
    assert_eq!(
        h.state().view_state().expect("state").scene.camera,
        camera,
        "an end drag does not rotate"
    );
    // Shift-drag of end b moves it along the view direction only.
    let b = moved.b_um.expect("b");
    let from = screen_of(h.state(), b);
    drag(
        &mut h,
        from,
        from + egui::vec2(0.0, 30.0),
        egui::Modifiers::SHIFT,
    );
    let deeper = probe_of(h.state()).expect("probe").b_um.expect("b");
    let along = deeper - b;
    assert!((along - g.d * along.dot(g.d)).length() < 1e-9, "{along:?}");
    assert!(
        (along.dot(g.d) - 30.0 * px_per_point * g.pixel_um).abs() < 1e-6,
        "down is away from the viewer: {along:?}"
    );
    assert!(
        screen_of(h.state(), deeper).distance(from) < 0.01,
        "same place on screen"
    );
    // Elsewhere a drag rotates.
    let c = picture_centre(h.state()) + egui::vec2(0.0, 120.0);
    drag(&mut h, c, c + egui::vec2(60.0, 0.0), egui::Modifiers::NONE);
    let yaw = h.state().view_state().expect("state").scene.camera.yaw_deg;
    assert!(yaw > camera.yaw_deg + 5.0, "yaw after a drag right: {yaw}");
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
    step_until(&mut h, "the dropped file opened", |app| {
        !app.is_loading() && app.load_error().is_some_and(|e| e.contains("dropped.tif"))
    });
    assert_eq!(
        h.state().volume().expect("volume kept").dims,
        sfpview::sample::DIMS
    );
}

#[test]
fn a_label_image_opens_as_labels_and_can_be_shown_grey() {
    let Some(path) = crate::util::require_shared_file("data/platynereis_tp7_nuclei_gt_labels.tif")
    else {
        return;
    };
    let mut h = harness(Some(path));
    // The label test accepts it (36 labels): it opens as labels, a material per label.
    step_until(&mut h, "the label image shown as labels", |app| {
        app.worker_status().shown.is_some_and(|s| {
            s.scene
                .labels
                .as_ref()
                .is_some_and(|l| l.channel == 0 && l.materials.len() == 36)
                && s.scene.channels.is_empty()
        })
    });
    // No voxel size in the file: the UI says "pixels".
    h.run_steps(1);
    assert!(h.query_by_label_contains("(pixels)").is_some());
    let applied = h.state().worker_status().edits_applied;
    h.get_by_label("Show Channel 1 as labels").click();
    step_until(&mut h, "channel 1 shown as a grey channel", |app| {
        let st = app.worker_status();
        st.edits_applied > applied
            && st
                .shown
                .is_some_and(|s| s.scene.labels.is_none() && s.scene.channels.len() == 1)
    });
}

#[test]
fn right_drag_pans_by_whole_pixels() {
    let mut h = sample_harness();
    let c = picture_centre(h.state());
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

/// Clicks `bar` → `item` in the menu bar (an item's label ends with its shortcut).
fn menu(h: &mut Harness<'_, SfpApp>, bar: &str, item: &str) {
    h.get_by_label(bar).click();
    h.run_steps(2);
    h.get_by_label_contains(item).click();
    h.run_steps(2);
}

#[test]
fn the_profile_and_csv_equal_those_of_sfpview_probe_for_the_saved_scene() {
    let dir = tempfile::tempdir().expect("temp dir");
    let answers = Arc::new(Answers::default());
    let mut h = sample_harness_with(&answers);
    let volume = h.state().volume().expect("volume").clone();
    let t = sfpview::sample::truth();
    let mut probe = default_probe(&volume);
    // Across the vessel at its middle, in y.
    let [p, q] = t.vessel_axis_um.map(DVec3::from);
    let mid = (p + q) * 0.5;
    probe.a_um = mid - DVec3::new(0.0, 3.0, 0.0);
    probe.b_um = Some(mid + DVec3::new(0.0, 3.0, 0.0));
    h.state_mut().push_edit(Edit::Probe(Some(probe)));
    h.run_steps(2);
    let scene_path = dir.path().join("probe.json");
    answers.push(&scene_path);
    menu(&mut h, "File", "Save scene…");
    step_until(&mut h, "the scene saved", |_| scene_path.is_file());
    let csv_path = dir.path().join("probe.csv");
    answers.push(&csv_path);
    press(&mut h, "Export…");
    step_until(&mut h, "the CSV exported", |_| csv_path.is_file());
    let out = Command::new(env!("CARGO_BIN_EXE_sfpview"))
        .args(["probe", "--sample", "--json", "--scene"])
        .arg(&scene_path)
        .output()
        .expect("sfpview probe runs");
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let json: serde_json::Value = serde_json::from_slice(&out.stdout).expect("JSON");
    let csv = std::fs::read_to_string(&csv_path).expect("CSV");
    let rows: Vec<Vec<&str>> = csv.lines().map(|l| l.split(',').collect()).collect();
    assert_eq!(rows[0][8..], ["vessel", "nerve"]);
    let num = |s: &str| s.parse::<f64>().expect("a number");
    let at = |v: &serde_json::Value| v.as_f64().expect("a number");
    // The ends and the length.
    assert_eq!(rows[1][0], "a");
    for i in 0..3 {
        assert_eq!(num(rows[1][2 + i]), at(&json["a_um"][i]));
        assert_eq!(num(rows[2][2 + i]), at(&json["b_um"][i]));
        assert_eq!(num(rows[1][5 + i]), at(&json["a_index"][i]));
    }
    assert_eq!(num(rows[2][1]), at(&json["length_um"]));
    // The values at the ends and the whole profile, every channel, to the last bit.
    for c in 0..2 {
        assert_eq!(num(rows[1][8 + c]), at(&json["channels"][c]["value_at_a"]));
        assert_eq!(num(rows[2][8 + c]), at(&json["channels"][c]["value_at_b"]));
    }
    let profile = &rows[3..];
    let distances = json["profile_distance_um"].as_array().expect("distances");
    assert_eq!(profile.len(), distances.len());
    assert!(profile.len() > 50, "{} samples", profile.len());
    for (k, row) in profile.iter().enumerate() {
        assert_eq!(row[0], "profile");
        assert_eq!(num(row[1]), at(&distances[k]));
        for c in 0..2 {
            assert_eq!(
                num(row[8 + c]),
                at(&json["channels"][c]["profile"][k]),
                "sample {k}"
            );
        }
    }
}

#[test]
fn a_saved_scene_reopens_to_the_same_state() {
    let dir = tempfile::tempdir().expect("temp dir");
    let answers = Arc::new(Answers::default());
    let mut h = sample_harness_with(&answers);
    let volume = h.state().volume().expect("volume").clone();
    h.state_mut().push_edit(Edit::Rotate {
        dyaw_deg: 33.0,
        dpitch_deg: -21.5,
    });
    h.state_mut().push_edit(Edit::Exposure(1.4));
    h.state_mut()
        .push_edit(Edit::Table(Some(sfpview::scene::defaults::default_table(
            volume.extent_um(),
        ))));
    let mut probe = default_probe(&volume);
    probe.b_um = Some(probe.a_um + DVec3::new(2.0, -1.0, 0.3));
    h.state_mut().push_edit(Edit::Probe(Some(probe)));
    h.run_steps(2);
    let path = dir.path().join("view.json");
    answers.push(&path);
    key(
        &mut h,
        egui::Key::S,
        egui::Modifiers::COMMAND | egui::Modifiers::SHIFT,
    );
    step_until(&mut h, "the scene saved", |_| path.is_file());
    h.run_steps(2);
    let saved = h.state().view_state().expect("state").scene.clone();
    let text = std::fs::read_to_string(&path).expect("scene");
    assert_eq!(
        sfpview::scene::json::parse(&text, &volume).expect("parses"),
        saved
    );
    // Change the view, then open the scene again.
    h.state_mut().push_edit(Edit::ResetView);
    h.state_mut().push_edit(Edit::Probe(None));
    h.run_steps(2);
    assert_ne!(h.state().view_state().expect("state").scene, saved);
    answers.push(&path);
    menu(&mut h, "File", "Open scene…");
    step_until(&mut h, "the scene opened", |app| {
        app.view_state().is_some_and(|s| s.scene == saved)
    });
    assert_eq!(
        h.state().fixed_size(),
        Some((saved.camera.width, saved.camera.height))
    );
    // A scene with a bad key is refused, naming it; the view stays.
    let bad = dir.path().join("bad.json");
    std::fs::write(&bad, r#"{"camera": {"zoom": -1}}"#).expect("write");
    answers.push(&bad);
    menu(&mut h, "File", "Open scene…");
    step_until(&mut h, "the bad scene refused", |app| {
        app.load_error().is_some()
    });
    let error = h.state().load_error().expect("error").to_owned();
    assert!(
        error.contains("camera.zoom") && error.contains("bad.json"),
        "{error}"
    );
    assert_eq!(h.state().view_state().expect("state").scene, saved);
}

#[test]
fn save_image_writes_the_exact_view_as_sfpview_render_does() {
    let dir = tempfile::tempdir().expect("temp dir");
    let answers = Arc::new(Answers::default());
    let mut h = sample_harness_with(&answers);
    h.state_mut().push_edit(Edit::Rotate {
        dyaw_deg: 20.0,
        dpitch_deg: 10.0,
    });
    h.run_steps(2);
    let png = dir.path().join("view.png");
    answers.push(&png);
    menu(&mut h, "File", "Save image…");
    step_until(&mut h, "the image saved", |_| png.is_file());
    let state = h.state().view_state().expect("state").clone();
    let volume = h.state().volume().expect("volume").clone();
    let model = sfpview::render::Model::new(
        volume,
        state.scene.clone(),
        state.illum,
        Arc::new(sfpview::render::Counters::default()),
    )
    .expect("model");
    let plain = sfpview::render::Renderer::new(Arc::new(model), &state.scene.camera, state.interp)
        .expect("renderer")
        .render_image()
        .unwrap();
    let written = image::open(&png).expect("a PNG").to_rgb8();
    assert_eq!(
        (written.width(), written.height()),
        (plain.width, plain.height)
    );
    assert_eq!(written.into_raw(), plain.to_rgb8(), "the exact pixels");
    // A bad extension is refused at once.
    answers.push(&dir.path().join("view.jpg"));
    key(&mut h, egui::Key::S, egui::Modifiers::COMMAND);
    step_until(&mut h, "the bad extension refused", |app| {
        app.load_error().is_some()
    });
    assert!(h.state().load_error().expect("error").contains(".jpg"));
}

#[test]
fn an_edit_that_cannot_be_rendered_keeps_the_last_good_view() {
    let mut h = sample_harness();
    let good = h.state().view_state().expect("state").clone();
    // Back sampling takes no hit density: the worker refuses the model.
    h.state_mut()
        .push_edit(Edit::Illum(sfpview::illumination::IllumOptions {
            method: sfpview::illumination::IllumMethod::Back,
            rho: 2,
            light_reduce: 1,
        }));
    step_until(&mut h, "the failure reported", |app| {
        app.load_error().is_some()
    });
    let error = h.state().load_error().expect("error").to_owned();
    assert!(
        error.contains("cannot render this view") && error.contains("rho"),
        "{error}"
    );
    assert_eq!(
        h.state().view_state(),
        Some(&good),
        "the settings of the picture shown"
    );
    assert_eq!(h.state().worker_status().shown.as_deref(), Some(&good));
    // The next edit renders again.
    h.state_mut().push_edit(Edit::Exposure(1.2));
    step_until(&mut h, "the next edit shown", |app| {
        exact(app) && app.view_state().is_some_and(|s| s.scene.exposure == 1.2)
    });
}

/// The brightest channel of each pixel of the exact picture.
fn exact_brightness(app: &SfpApp) -> Vec<f32> {
    let exact = app.exact_image().expect("an exact picture");
    exact
        .image
        .rgb
        .iter()
        .map(|p| p[0].max(p[1]).max(p[2]))
        .collect()
}

/// The value with a fraction `q` of `values` below it.
fn quantile(values: &[f32], q: f64) -> f32 {
    let mut v = values.to_vec();
    v.sort_by(f32::total_cmp);
    v[((v.len() - 1) as f64 * q).round() as usize]
}

#[test]
fn the_table_starts_darker_than_the_specimen_yet_visible() {
    let mut h = sample_harness();
    let before = exact_brightness(h.state());
    key(&mut h, egui::Key::T, egui::Modifiers::NONE);
    step_until(&mut h, "the table in the exact picture", |app| {
        exact(app) && app.view_state().is_some_and(|s| s.scene.table.is_some())
    });
    let after = exact_brightness(h.state());
    // The specimen: what the picture showed without the table; the table: what shows now
    // where the picture was black.
    let lit = 1.0 / 255.0;
    let specimen: Vec<f32> = before.iter().copied().filter(|&b| b > lit).collect();
    let table: Vec<f32> = before
        .iter()
        .zip(&after)
        .filter(|&(&b, &a)| b <= lit && a > lit)
        .map(|(_, &a)| a)
        .collect();
    assert!(
        table.len() > before.len() / 10,
        "the table covers the background"
    );
    let table_median = quantile(&table, 0.5);
    let specimen_median = quantile(&specimen, 0.5);
    // Visible (above 20 of 255), and darker than most of the specimen, not a white sheet.
    assert!(table_median > 20.0 / 255.0, "table {table_median}");
    assert!(
        table_median < 0.75 * specimen_median,
        "table {table_median} vs specimen median {specimen_median}"
    );
}

#[test]
fn the_table_checkbox_turns_on_the_table_the_shortcut_does() {
    let mut h = sample_harness();
    assert!(exact(h.state()), "the sample's picture is exact");
    key(&mut h, egui::Key::T, egui::Modifiers::NONE);
    let table = |h: &Harness<'_, SfpApp>| h.state().view_state().expect("state").scene.table;
    let by_key = table(&h).expect("a table");
    key(&mut h, egui::Key::T, egui::Modifiers::NONE);
    assert!(table(&h).is_none());
    step_until(&mut h, "the table-less picture exact again", exact);
    press(&mut h, "Table");
    // Its albedo from the exact picture's brightness, as the shortcut's: not the 0.3 of a
    // window with no exact picture yet.
    assert_eq!(table(&h), Some(by_key));
    assert_ne!(by_key.albedo, [0.3; 3]);
}

#[test]
fn shortcuts_reset_the_view_toggle_the_table_and_open_the_help() {
    let mut h = sample_harness();
    h.state_mut().push_edit(Edit::Zoom { factor: 2.0 });
    h.run_steps(2);
    key(&mut h, egui::Key::R, egui::Modifiers::NONE);
    // Back to the stack's default zoom: its x-y face fills 95 % of the picture's shorter side.
    let extent = h.state().volume().expect("volume").extent_um();
    assert_eq!(
        h.state().view_state().expect("state").scene.camera.zoom,
        sfpview::scene::defaults::default_zoom(extent)
    );
    key(&mut h, egui::Key::T, egui::Modifiers::NONE);
    let table = h
        .state()
        .view_state()
        .expect("state")
        .scene
        .table
        .expect("a table");
    // Not a white sheet: the table is about as bright as the specimen looks.
    assert!(table.albedo[0] < 0.8, "{table:?}");
    key(&mut h, egui::Key::T, egui::Modifiers::NONE);
    assert!(h.state().view_state().expect("state").scene.table.is_none());
    key(&mut h, egui::Key::F1, egui::Modifiers::NONE);
    assert!(h.state().help_open());
    h.run_steps(1);
    assert!(
        h.query_by_label("Rotate the view").is_some(),
        "the help lists the mouse"
    );
    assert!(h.query_by_label("Save the scene").is_some(), "and the keys");
}

#[test]
fn dragging_a_window_end_on_the_histogram_and_auto() {
    let mut h = sample_harness();
    let before = h.state().view_state().expect("state").scene.channels[0].window;
    let rect = h
        .get_all_by_label("Drag the window's high end (density 1 above it)")
        .next()
        .expect("a handle")
        .rect();
    let from = rect.center();
    drag(
        &mut h,
        from,
        from + egui::vec2(-30.0, 0.0),
        egui::Modifiers::NONE,
    );
    let after = h.state().view_state().expect("state").scene.channels[0].window;
    assert_eq!(after[0], before[0]);
    assert!(after[1] < before[1] - 1.0, "{before:?} → {after:?}");
    h.get_all_by_label("Auto").next().expect("Auto").click();
    h.run_steps(2);
    assert_eq!(
        h.state().view_state().expect("state").scene.channels[0].window,
        before
    );
}

/// `sfpview` itself, under the display of `DISPLAY` or a new Xvfb (`xvfb-run`): `None` when
/// neither is there (then the test is skipped, unless `SFPVIEW_REQUIRE_DISPLAY=1`).
fn windowed_sfpview() -> Option<Command> {
    let bin = env!("CARGO_BIN_EXE_sfpview");
    if std::env::var_os("DISPLAY").is_some() {
        return Some(Command::new(bin));
    }
    let xvfb_run = Command::new("xvfb-run").arg("--help").output().is_ok();
    if xvfb_run {
        let mut c = Command::new("xvfb-run");
        c.args(["-a", "-s", "-screen 0 1280x1024x24", bin]);
        return Some(c);
    }
    assert!(
        std::env::var("SFPVIEW_REQUIRE_DISPLAY").as_deref() != Ok("1"),
        "no display: install xvfb (xvfb-run)"
    );
    None
}

#[test]
fn the_windows_screenshot_is_the_image_sfpview_render_writes() {
    let Some(mut gui) = windowed_sfpview() else {
        println!("skipped: no display and no xvfb-run");
        return;
    };
    let dir = tempfile::tempdir().expect("temp dir");
    let scene = dir.path().join("scene.json");
    std::fs::write(
        &scene,
        r#"{"camera": {"yaw": 25, "pitch": -20, "zoom": 1.3, "pan_x": 7, "width": 320, "height": 240},
            "table": {}, "probe": {"a": [6, 8, 3], "b": [20, 14, 4], "radius": 0.4}}"#,
    )
    .expect("write");
    let shot = dir.path().join("shot.png");
    let out = gui
        .arg("--scene")
        .arg(&scene)
        .arg("--screenshot")
        .arg(&shot)
        .arg("--exit-when-exact")
        .output()
        .expect("sfpview runs");
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let rendered = dir.path().join("render.png");
    let out = Command::new(env!("CARGO_BIN_EXE_sfpview"))
        .args(["render", "--sample", "--scene"])
        .arg(&scene)
        .arg("-o")
        .arg(&rendered)
        .output()
        .expect("render runs");
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let a = image::open(&shot).expect("screenshot").to_rgb8();
    let b = image::open(&rendered).expect("render").to_rgb8();
    assert_eq!(a.dimensions(), (320, 240));
    assert_eq!(a.into_raw(), b.into_raw(), "the same pixels");
    // A bad scene ends the run with one error line and no image.
    let bad = dir.path().join("bad.json");
    std::fs::write(&bad, r#"{"camera": {"width": 0}}"#).expect("write");
    let shot2 = dir.path().join("shot2.png");
    let Some(mut gui) = windowed_sfpview() else {
        return;
    };
    let out = gui
        .arg("--scene")
        .arg(&bad)
        .arg("--screenshot")
        .arg(&shot2)
        .arg("--exit-when-exact")
        .output()
        .expect("sfpview runs");
    assert!(!out.status.success());
    let stderr = String::from_utf8_lossy(&out.stderr);
    let errors: Vec<&str> = stderr.lines().filter(|l| l.starts_with("error:")).collect();
    assert_eq!(errors.len(), 1, "{stderr}");
    assert!(errors[0].contains("camera.width"), "{stderr}");
    assert!(!shot2.exists());
}

/// A 16 × 12 × 4 uint8 stack with no voxel size (plain TIFF, no centimetre resolution).
fn stack_without_voxel_size(path: &Path) {
    let file = std::fs::File::create(path).expect("create");
    let mut tiff = tiff::encoder::TiffEncoder::new(file).expect("encoder");
    for k in 0..4u32 {
        let plane: Vec<u8> = (0..16 * 12u32)
            .map(|i| ((i % 16) * 8 + (i / 16) * 4 + k * 20) as u8)
            .collect();
        tiff.write_image::<tiff::encoder::colortype::Gray8>(16, 12, &plane)
            .expect("plane");
    }
}

#[test]
fn a_stack_without_voxel_size_asks_for_one_and_keeps_the_settings_when_set() {
    let dir = tempfile::tempdir().expect("temp dir");
    let path = dir.path().join("no-size.tif");
    stack_without_voxel_size(&path);
    let mut h = harness(Some(path));
    step_until(&mut h, "the stack shown", |app| {
        exact(app) && app.volume().is_some()
    });
    assert_eq!(h.state().volume().expect("volume").voxel_size_um, None);
    assert!(h.state().asking_voxel_size());
    h.run_steps(1);
    assert!(h.query_by_label_contains("states no voxel size").is_some());
    h.get_by_label("Keep pixels").click();
    h.run_steps(2);
    assert!(!h.state().asking_voxel_size());
    assert!(h.query_by_label("not stated: pixels").is_some());
    // Set by hand later: the same samples, the settings kept, the probe on its voxels.
    let volume = h.state().volume().expect("volume").clone();
    let mut probe = default_probe(&volume);
    probe.b_um = Some(DVec3::new(3.0, 2.0, 1.0));
    h.state_mut().push_edit(Edit::Exposure(1.7));
    h.state_mut().push_edit(Edit::Probe(Some(probe)));
    h.run_steps(2);
    let before = h.state().view_state().expect("state").clone();
    h.state_mut().set_voxel_size([0.5, 0.5, 2.0]);
    step_until(&mut h, "the stack at its new voxel size", |app| {
        exact(app)
            && app
                .volume()
                .is_some_and(|v| v.voxel_size_um == Some([0.5, 0.5, 2.0]))
    });
    let after = h.state().view_state().expect("state");
    assert_eq!(after.scene.channels, before.scene.channels);
    assert_eq!(after.scene.exposure, 1.7);
    let b = after.scene.probe.as_ref().and_then(|p| p.b_um).expect("b");
    assert!((b - DVec3::new(1.5, 1.0, 2.0)).length() < 1e-12, "{b:?}");
    h.run_steps(1);
    assert!(h.query_by_label("set by hand").is_some());
    assert!(
        h.query_by_label_contains("voxel 0.500 × 0.500 × 2.000 µm")
            .is_some()
    );
}

/// A 16 × 12 × 4 uint16 label image: label 1 left, label 2 right (x < 8 / x ≥ 8) over
/// y 2..10 and z 1..3, empty elsewhere.
fn label_stack(path: &Path) -> (u64, u64) {
    let file = std::fs::File::create(path).expect("create");
    let mut tiff = tiff::encoder::TiffEncoder::new(file).expect("encoder");
    let (mut n1, mut n2) = (0, 0);
    for k in 0..4u32 {
        let plane: Vec<u16> = (0..16 * 12u32)
            .map(|i| {
                let (x, y) = (i % 16, i / 16);
                let inside = (2..10).contains(&y) && (1..3).contains(&k);
                match (inside, x < 8) {
                    (false, _) => 0,
                    (true, true) => 1,
                    (true, false) => 2,
                }
            })
            .collect();
        n1 += plane.iter().filter(|&&v| v == 1).count() as u64;
        n2 += plane.iter().filter(|&&v| v == 2).count() as u64;
        tiff.write_image::<tiff::encoder::colortype::Gray16>(16, 12, &plane)
            .expect("plane");
    }
    (n1, n2)
}

#[test]
fn the_label_table_counts_picks_and_shows_only_the_selected_label() {
    let dir = tempfile::tempdir().expect("temp dir");
    let path = dir.path().join("labels.tif");
    let (n1, n2) = label_stack(&path);
    let mut h = harness(Some(path));
    step_until(&mut h, "the label stack shown", |app| {
        exact(app) && app.volume().is_some()
    });
    h.get_by_label("Keep pixels").click();
    h.run_steps(1);
    // Two labels that pass the label test: the stack opens as labels.
    step_until(&mut h, "the labels shown", |app| {
        exact(app)
            && app.view_state().is_some_and(|s| s.scene.labels.is_some())
            && app.label_table().is_some()
    });
    assert_eq!(
        h.state().label_table().expect("table").rows,
        vec![(1, n1), (2, n2)]
    );
    h.run_steps(1);
    assert!(h.query_by_label("Labels (2)").is_some());
    // Both labels hold 8 × 8 × 2 voxels.
    assert_eq!((n1, n2), (128, 128));
    assert_eq!(h.query_all_by_label("128").count(), 2, "voxel counts shown");
    // A click on the right half of the slab picks label 2.
    let target = screen_of(h.state(), DVec3::new(12.0, 6.0, 2.0));
    click_at(&mut h, target);
    assert_eq!(h.state().selected_label(), Some(2));
    press(&mut h, "Show only selected");
    let labels = h
        .state()
        .view_state()
        .and_then(|s| s.scene.labels.clone())
        .expect("labels");
    assert_eq!(labels.materials.get(&1).map(|m| m.visible), Some(false));
    assert_eq!(labels.materials.get(&2).map(|m| m.visible), Some(true));
    step_until(&mut h, "label 1 hidden in the picture", |app| {
        exact(app)
            && app.worker_status().shown.is_some_and(|s| {
                s.scene
                    .labels
                    .as_ref()
                    .and_then(|l| l.materials.get(&1))
                    .is_some_and(|m| !m.visible)
            })
    });
    // The probe's readout names the labels at its ends.
    let volume = h.state().volume().expect("volume").clone();
    let mut probe = default_probe(&volume);
    probe.a_um = DVec3::new(4.0, 6.0, 2.0);
    probe.b_um = Some(DVec3::new(12.0, 6.0, 2.0));
    h.state_mut().push_edit(Edit::Probe(Some(probe)));
    h.run_steps(3);
    assert!(h.query_by_label("label 1").is_some() && h.query_by_label("label 2").is_some());
}

#[test]
fn a_crop_is_rendered_as_the_volume_and_saved_as_a_scene_of_the_whole_stack() {
    let dir = tempfile::tempdir().expect("temp dir");
    let answers = Arc::new(Answers::default());
    let mut h = sample_harness_with(&answers);
    let full = h.state().volume().expect("volume").clone();
    let mut probe = default_probe(&full);
    probe.b_um = Some(probe.a_um + DVec3::new(3.0, 1.0, 0.0));
    h.state_mut().push_edit(Edit::Probe(Some(probe.clone())));
    h.run_steps(2);
    let (lo, hi) = ([20, 30, 5], [120, 110, 30]);
    let pixel_um = |app: &SfpApp| {
        let state = app.view_state().expect("state");
        ViewGeometry::new(
            &state.scene.camera,
            app.volume().expect("volume").extent_um(),
        )
        .pixel_um
    };
    let pixel_before = pixel_um(h.state());
    h.state_mut().set_crop(lo, hi);
    step_until(&mut h, "the crop shown", |app| {
        exact(app) && app.volume().is_some_and(|v| v.dims == [100, 80, 25])
    });
    assert!(h.state().crop().is_some());
    // The view keeps its scale: the crop is not magnified.
    assert!((pixel_um(h.state()) - pixel_before).abs() < 1e-12);
    let s = full.spacing_um();
    let corner = DVec3::new(20.0 * s[0], 30.0 * s[1], 5.0 * s[2]);
    let cropped = probe_of(h.state()).expect("probe");
    assert!(
        (cropped.a_um - (probe.a_um - corner)).length() < 1e-9,
        "the probe stays put"
    );
    // The probe's measurement is the same on the crop.
    let m = h.state().measurement().expect("measurement");
    let whole = sfpview::probe::measure::measure(&full, &probe, None);
    assert_eq!(m.channels[0].value_at_a, whole.channels[0].value_at_a);
    // Saved, the scene is of the whole stack, with the probe where it was.
    let path = dir.path().join("crop.json");
    answers.push(&path);
    key(
        &mut h,
        egui::Key::S,
        egui::Modifiers::COMMAND | egui::Modifiers::SHIFT,
    );
    step_until(&mut h, "the scene saved", |_| path.is_file());
    let text = std::fs::read_to_string(&path).expect("scene");
    let saved = sfpview::scene::json::parse(&text, &full).expect("a scene of the whole stack");
    let p = saved.probe.expect("probe");
    assert!((p.a_um - probe.a_um).length() < 1e-9);
    assert!(h.state().notice().expect("notice").text.contains("no crop"));
    // Removing the crop shows the whole stack with the same settings.
    h.state_mut().set_crop([0; 3], full.dims);
    step_until(&mut h, "the whole stack again", |app| {
        exact(app) && app.volume().is_some_and(|v| v.dims == full.dims) && app.crop().is_none()
    });
    let back = probe_of(h.state()).expect("probe");
    assert!((back.a_um - probe.a_um).length() < 1e-9);
}

/// A harness on the sample whose window holds loads and models to `memory_limit` bytes.
fn limited_sample_harness(memory_limit: u64) -> Harness<'static, SfpApp> {
    let options = AppOptions {
        worker: worker_options(),
        memory_limit: Some(memory_limit),
        ..AppOptions::default()
    };
    Harness::builder()
        .with_size(WINDOW)
        .build_eframe(move |cc| SfpApp::new(&cc.egui_ctx, options).expect("app starts"))
}

#[test]
fn a_first_model_over_the_memory_limit_says_why_and_the_window_stays_usable() {
    // The sample loads (it is built in code) but its render model needs more than 64 KiB.
    let mut h = limited_sample_harness(64 << 10);
    step_until(&mut h, "the model refused", |app| {
        !app.is_loading() && app.load_error().is_some()
    });
    let error = h.state().load_error().expect("error").to_owned();
    assert!(
        error.contains("cannot show bundled sample")
            && error.contains("the stack with its render model needs")
            && error.contains("the window's memory limit")
            && error.contains("raise the memory limit"),
        "{error}"
    );
    assert!(!error.contains('\n'));
    assert!(h.state().volume().is_none(), "no half-open document");
    h.run_steps(1);
    assert!(h.query_all_by_label_contains("render model").count() >= 1);
    // The window answers: the limit is switched off and the sample opens.
    h.get_by_label("Memory limit").click();
    h.run_steps(1);
    assert_eq!(h.state().memory_limit(), None);
    h.get_by_label("Sample").click();
    step_until(&mut h, "the sample shown", |app| {
        exact(app) && app.volume().is_some()
    });
    assert!(h.state().load_error().is_none());
}

#[test]
fn a_rebuild_over_the_memory_limit_keeps_the_last_good_model() {
    let mut h = sample_harness();
    let good = h.state().view_state().expect("state").clone();
    let exact_before = h.state().worker_status().applied_seq;
    h.state_mut().set_memory_limit(Some(64 << 10));
    h.state_mut().push_edit(Edit::Exposure(1.3));
    step_until(&mut h, "the failure reported", |app| {
        app.load_error().is_some()
    });
    let error = h.state().load_error().expect("error").to_owned();
    assert!(
        error.contains("cannot render this view")
            && error.contains("needs")
            && error.contains("raise the memory limit"),
        "{error}"
    );
    // The picture, its model and the settings are those of the last good view.
    let st = h.state().worker_status();
    assert_eq!(st.applied_seq, exact_before);
    assert_eq!(st.shown.as_deref(), Some(&good));
    assert_eq!(h.state().view_state(), Some(&good));
    assert_eq!(
        h.state().volume().expect("volume kept").dims,
        sfpview::sample::DIMS
    );
    // Under the program's budget again, the next edit renders.
    h.state_mut().set_memory_limit(None);
    h.state_mut().push_edit(Edit::Exposure(1.3));
    step_until(&mut h, "the edit shown", |app| {
        exact(app) && app.view_state().is_some_and(|s| s.scene.exposure == 1.3)
    });
}

/// A 10 × 8 × 3 two-channel uint16 ImageJ hyperstack of 4 time points: channel `c`, slice
/// `z`, frame `t` holds `100·c + 10·z + (i % 7) + 3·t` at pixel `i` (the ranges of the time
/// points overlap, as a time series' do).
fn time_series(path: &Path) {
    let (w, h, c_n, z_n, t_n) = (10u32, 8u32, 2u16, 3u16, 4u16);
    let file = std::fs::File::create(path).expect("create");
    let mut tiff = tiff::encoder::TiffEncoder::new(file).expect("encoder");
    let description = format!(
        "ImageJ=1.54f\nimages={}\nchannels={c_n}\nslices={z_n}\nframes={t_n}\nhyperstack=true\nunit=micron\nspacing=0.5\n",
        c_n * z_n * t_n
    );
    for page in 0..c_n * z_n * t_n {
        let (c, z, t) = (page % c_n, (page / c_n) % z_n, page / (c_n * z_n));
        let plane: Vec<u16> = (0..w * h)
            .map(|i| 100 * c + 10 * z + (i % 7) as u16 + 3 * t)
            .collect();
        let mut image = tiff
            .new_image::<tiff::encoder::colortype::Gray16>(w, h)
            .expect("image");
        if page == 0 {
            image
                .encoder()
                .write_tag(tiff::tags::Tag::ImageDescription, description.as_str())
                .expect("description");
        }
        image.write_data(&plane).expect("plane");
    }
}

#[test]
fn the_time_slider_loads_the_chosen_time_point_with_the_settings_kept() {
    let dir = tempfile::tempdir().expect("temp dir");
    let path = dir.path().join("series.tif");
    time_series(&path);
    let mut h = harness(Some(path));
    step_until(&mut h, "the first time point shown", |app| {
        exact(app) && app.volume().is_some()
    });
    assert_eq!(h.state().time_point(), Some((0, 4)));
    h.run_steps(1);
    assert!(
        h.query_by_label("Time point").is_some(),
        "the slider is there"
    );
    h.state_mut().push_edit(Edit::Exposure(1.6));
    h.run_steps(2);
    let before = h.state().view_state().expect("state").clone();
    h.state_mut().show_time_point(2);
    step_until(&mut h, "time point 3 of 4 shown", |app| {
        exact(app) && app.time_point() == Some((2, 4))
    });
    let v = h.state().volume().expect("volume");
    // Channel 1, slice 2, pixel 3 of frame 2.
    assert_eq!(v.channels[1].data.get_f64(v.index(3, 0, 2)), 129.0);
    assert_eq!(h.state().view_state(), Some(&before), "the settings kept");
    assert_eq!(h.state().worker_status().shown.as_deref(), Some(&before));
}

/// A small 24 × 20 × 8 three-channel uint16 stack (plain RGB TIFF, voxel size unknown), its
/// values shifted by `seed`.
fn small_stack(path: &Path, seed: u16) {
    let file = std::fs::File::create(path).expect("create");
    let mut tiff = tiff::encoder::TiffEncoder::new(file).expect("encoder");
    for k in 0..8u16 {
        let plane: Vec<u16> = (0..24 * 20u16)
            .flat_map(|i| {
                let (x, y) = (i % 24, i / 24);
                let blob = if (x as i32 - 12).pow(2) + (y as i32 - 10).pow(2) < 40 {
                    3000
                } else {
                    0
                };
                [
                    blob + 37 * x + seed,
                    50 * y + 90 * k + seed,
                    (x * y) % 200 * 9,
                ]
            })
            .collect();
        tiff.write_image::<tiff::encoder::colortype::RGB16>(24, 20, &plane)
            .expect("plane");
    }
}

/// A deterministic generator (xorshift64*) for the storm.
struct Rng(u64);

impl Rng {
    fn next(&mut self) -> u64 {
        self.0 ^= self.0 >> 12;
        self.0 ^= self.0 << 25;
        self.0 ^= self.0 >> 27;
        self.0.wrapping_mul(0x2545_F491_4F6C_DD1D)
    }

    fn below(&mut self, n: u64) -> u64 {
        self.next() % n
    }

    fn unit(&mut self) -> f64 {
        (self.next() >> 11) as f64 / (1u64 << 53) as f64
    }
}

/// The worker shows what the UI holds (the newest request applied, or refused and the UI's
/// settings put back to the picture's), and no volume is waiting.
fn settled(app: &SfpApp) -> bool {
    !app.is_loading() && app.worker_status().shown.as_deref() == app.view_state()
}

/// Resident memory of this process, MB (Linux `/proc/self/statm`).
fn rss_mb() -> f64 {
    let statm = std::fs::read_to_string("/proc/self/statm").unwrap_or_default();
    let pages: f64 = statm
        .split_whitespace()
        .nth(1)
        .and_then(|p| p.parse().ok())
        .unwrap_or(0.0);
    pages * 4096.0 / 1e6
}

/// One random edit of the storm on the state `s` of `volume`.
fn storm_edit(
    rng: &mut Rng,
    s: &sfpview::app::ViewState,
    volume: &sfpview::volume::Volume,
) -> Edit {
    use sfpview::illumination::{IllumMethod, IllumOptions};
    use sfpview::viewing::Interp;
    match rng.below(13) {
        0 => Edit::Rotate {
            dyaw_deg: 20.0 * rng.unit() - 10.0,
            dpitch_deg: 10.0 * rng.unit() - 5.0,
        },
        1 => Edit::Pan {
            dx_px: rng.below(9) as i64 - 4,
            dy_px: rng.below(9) as i64 - 4,
        },
        2 => {
            // Zoom within 0.5..4.
            let zoom = s.scene.camera.zoom;
            let want = 0.5 + 3.5 * rng.unit();
            Edit::Zoom {
                factor: (want / zoom).clamp(0.8, 1.25),
            }
        }
        3 => Edit::Exposure(0.5 + 1.5 * rng.unit()),
        4 => Edit::Background([rng.unit() * 0.2, rng.unit() * 0.2, rng.unit() * 0.2]),
        // Every mode but `reference` (the slow accuracy baseline, not an interactive one).
        5 => {
            let fast: Vec<Interp> = Interp::ALL
                .into_iter()
                .filter(|&i| i != Interp::Reference)
                .collect();
            Edit::Interp(fast[rng.below(fast.len() as u64) as usize])
        }
        6 => Edit::Illum(IllumOptions {
            method: IllumMethod::ALL[rng.below(4) as usize],
            // Back sampling with rho ≠ 1 is refused: bad edits are part of the storm.
            rho: 1 + rng.below(2) as u32,
            light_reduce: 1 + rng.below(2) as u32,
        }),
        7 => Edit::LightAngles {
            tilt_deg: 80.0 * rng.unit(),
            azimuth_deg: 360.0 * rng.unit(),
        },
        8 => Edit::Table(
            (rng.below(2) == 0)
                .then(|| sfpview::scene::defaults::default_table(volume.extent_um())),
        ),
        9 => Edit::Probe((rng.below(3) > 0).then(|| default_probe(volume))),
        10 if s.scene.probe.is_some() => Edit::MoveProbeEnd {
            end: ProbeEnd::A,
            dx_px: 6.0 * rng.unit() - 3.0,
            dy_px: 6.0 * rng.unit() - 3.0,
        },
        _ => {
            let index = rng.below(s.scene.channels.len() as u64) as usize;
            let mut style = s.scene.channels[index].clone();
            if rng.below(2) == 0 {
                let [lo, hi] = style.window;
                style.window = [lo, lo + (hi - lo).max(1.0) * (0.5 + rng.unit())];
            } else {
                style.material.color = [rng.unit(), rng.unit(), rng.unit()];
            }
            Edit::Channel { index, style }
        }
    }
}

/// The soak of issue 13 in this process: see [`a_storm_of_edits_and_loads_converges_to_the_plain_render`].
#[test]
#[ignore = "run in a process of its own by a_storm_of_edits_and_loads_converges_to_the_plain_render"]
fn soak_storm_child() {
    let dir = tempfile::tempdir().expect("temp dir");
    let good: Vec<PathBuf> = (0..2)
        .map(|i| {
            let p = dir.path().join(format!("good{i}.tif"));
            small_stack(&p, 7 * i);
            p
        })
        .collect();
    let bad = dir.path().join("bad.tif");
    std::fs::write(&bad, b"II*\0 not really a TIFF").expect("write");
    let options = AppOptions {
        path: Some(good[0].clone()),
        worker: worker_options(),
        ..AppOptions::default()
    };
    let mut h = Harness::builder()
        .with_size([480.0, 360.0])
        .build_eframe(move |cc| SfpApp::new(&cc.egui_ctx, options).expect("app starts"));
    step_until(&mut h, "the first stack shown", |app| {
        exact(app) && app.volume().is_some()
    });
    let seed: u64 = std::env::var("SFPVIEW_SOAK_SEED")
        .ok()
        .and_then(|s| s.parse().ok())
        .unwrap_or(0x5eed_2026);
    let mut rng = Rng(seed | 1);
    let edits: usize = 3000;
    let mut warm_rss = 0.0;
    let (mut loads, mut bad_loads) = (0, 0);
    let mut converged = 0;
    for n in 0..edits {
        if n == edits / 4 {
            warm_rss = rss_mb();
        }
        if rng.below(300) == 0 {
            // A load of a good or a bad file (the open volume stays on a bad one); edits
            // are dropped while a volume waits for its model, so wait for the outcome.
            let pick = rng.below(3) as usize;
            let path = if pick == 2 { &bad } else { &good[pick] };
            bad_loads += usize::from(pick == 2);
            loads += 1;
            h.state_mut()
                .open(sfpview::app::loader::Source::Path(path.clone()));
            step_until(&mut h, "the load's outcome", |app| !app.is_loading());
        }
        if let (Some(s), Some(v)) = (h.state().view_state().cloned(), h.state().volume().cloned()) {
            let edit = storm_edit(&mut rng, &s, &v);
            h.state_mut().push_edit(edit);
        }
        // One frame every few edits (the edits of a frame are applied together, as the
        // widgets' are), then the worker takes the request (applied or refused); now and
        // then the picture refines to exact before the next edits.
        if rng.below(3) == 0 {
            h.run_steps(1);
            step_until(&mut h, "the request taken", settled);
            if rng.below(60) == 0 {
                step_until(&mut h, "the picture exact", exact);
                converged += 1;
            }
        }
    }
    step_until(&mut h, "the final scene exact", exact);
    let end_rss = rss_mb();
    let app = h.state();
    let state = app.view_state().expect("state").clone();
    let volume = app.volume().expect("volume").clone();
    let exact_image = app.exact_image().expect("exact image");
    assert_eq!(*exact_image.state, state);
    let model = sfpview::render::Model::new(
        Arc::clone(&volume),
        state.scene.clone(),
        state.illum,
        Arc::new(sfpview::render::Counters::default()),
    )
    .expect("the final scene renders");
    let plain = sfpview::render::Renderer::new(Arc::new(model), &state.scene.camera, state.interp)
        .expect("renderer")
        .render_image()
        .unwrap();
    assert_eq!(exact_image.image, plain, "converged to the plain render");
    let st = app.worker_status();
    println!(
        "soak: {edits} edits, {loads} loads ({bad_loads} bad), {} requests applied, {converged} waits for the exact picture, {} builds cancelled; rss {warm_rss:.0} MB after a quarter, {end_rss:.0} MB at the end",
        st.edits_applied, st.builds_cancelled
    );
    assert!(
        loads > 0 && bad_loads > 0,
        "the storm loads good and bad files"
    );
    assert!(
        end_rss < warm_rss + 128.0,
        "memory grew from {warm_rss:.0} MB to {end_rss:.0} MB"
    );
}

#[test]
fn a_storm_of_edits_and_loads_converges_to_the_plain_render() {
    // Its own process, so the memory it measures is the storm's alone.
    let exe = std::env::current_exe().expect("test binary");
    let out = Command::new(exe)
        .args([
            "--exact",
            "gui::soak_storm_child",
            "--ignored",
            "--nocapture",
        ])
        .output()
        .expect("the soak runs");
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert!(
        out.status.success() && stdout.contains("1 passed"),
        "soak failed:\n{stdout}\n{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let line = stdout
        .lines()
        .find(|l| l.starts_with("soak:"))
        .expect("figures");
    println!("{line}");
}
