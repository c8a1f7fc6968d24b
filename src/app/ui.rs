//! The panels. Widgets edit copies of the state and emit [`Edit`]s; they never touch the
//! render state.

use super::edits::{Edit, light_angles_deg};
use super::loader::Source;
use super::logic::render_size_px;
use super::{Document, SfpApp};
use crate::illumination::{IllumMethod, IllumOptions};
use crate::probe::measure::ProbeMeasurement;
use crate::scene::json::{default_probe, default_table};
use crate::scene::{Absorb, ChannelStyle, ViewGeometry};
use crate::viewing::Interp;
use egui::{Color32, PointerButton, Pos2, Rect, Sense, Stroke, Vec2};
use glam::DVec3;

/// Degrees of rotation per point of drag.
const DEG_PER_POINT: f64 = 0.4;

/// Zoom factor per point of scroll: `exp(ZOOM_PER_POINT · scroll)`.
const ZOOM_PER_POINT: f64 = 0.002;

/// Default width of the side panel, points.
const SIDE_PANEL_WIDTH: f32 = 340.0;

/// Height of the probe profile plot, points.
const PROFILE_HEIGHT: f32 = 110.0;

/// The whole window: side panel, status bar, image.
pub fn app_ui(app: &mut SfpApp, ui: &mut egui::Ui) {
    egui::Panel::bottom("status").show(ui, |ui| status_ui(app, ui));
    egui::Panel::left("controls")
        .resizable(true)
        .default_size(SIDE_PANEL_WIDTH)
        .size_range(240.0..=520.0)
        .show(ui, |ui| {
            egui::ScrollArea::vertical().show(ui, |ui| controls_ui(app, ui));
        });
    egui::CentralPanel::no_frame().show(ui, |ui| image_ui(app, ui));
}

/// The unit of positions: "µm", or "pixels" when the file states no voxel size.
fn unit(doc: &Document) -> &'static str {
    if doc.volume.voxel_size_um.is_some() {
        "µm"
    } else {
        "pixels"
    }
}

/// A channel's display name: the file's, or "Channel N" (1-based).
fn channel_name(doc: &Document, channel: usize) -> String {
    doc.volume
        .channels
        .get(channel)
        .and_then(|c| c.name.clone())
        .filter(|n| !n.trim().is_empty())
        .unwrap_or_else(|| format!("Channel {}", channel + 1))
}

/// The status bar: refinement state, timing, volume.
fn status_ui(app: &SfpApp, ui: &mut egui::Ui) {
    let st = app.worker.status();
    ui.horizontal_wrapped(|ui| {
        if let Some(doc) = &app.doc {
            let state = if st.done { "exact" } else { "refining" };
            ui.label(format!(
                "{state} · pass {} · {} rays · {:.0} % traced",
                st.pass,
                st.rays,
                100.0 * st.traced_fraction
            ));
            ui.separator();
            let ms = |d: Option<std::time::Duration>| {
                d.map_or_else(
                    || "…".to_owned(),
                    |d| format!("{:.0} ms", d.as_secs_f64() * 1e3),
                )
            };
            ui.label(format!(
                "first response {} · exact after {}",
                ms(st.first_response),
                ms(st.converged)
            ));
            ui.separator();
            let [nx, ny, nz] = doc.volume.dims;
            let voxel = match doc.volume.voxel_size_um {
                Some([sx, sy, sz]) => format!("voxel {sx:.3} × {sy:.3} × {sz:.3} µm"),
                None => "voxel size unknown (pixels)".to_owned(),
            };
            let channels = match doc.volume.channels.len() {
                1 => "1 channel".to_owned(),
                n => format!("{n} channels"),
            };
            ui.label(format!("{nx} × {ny} × {nz} voxels · {channels} · {voxel}"));
        } else {
            ui.label("No volume open");
        }
        if let Some(error) = &st.error {
            ui.separator();
            ui.colored_label(
                ui.visuals().error_fg_color,
                format!("Render error: {error}"),
            );
        }
    });
}

/// The side panel.
fn controls_ui(app: &mut SfpApp, ui: &mut egui::Ui) {
    file_ui(app, ui);
    let Some(doc) = &app.doc else {
        return;
    };
    let mut edits = Vec::new();
    ui.separator();
    channels_ui(doc, ui, &mut edits);
    ui.separator();
    render_ui(doc, ui, &mut edits);
    ui.separator();
    light_ui(doc, ui, &mut edits);
    ui.separator();
    table_ui(doc, ui, &mut edits);
    ui.separator();
    probe_ui(
        doc,
        app.measurement.as_ref().map(|m| &m.measurement),
        ui,
        &mut edits,
    );
    app.edits.extend(edits);
}

/// Path field, Open, sample, progress and the last error.
fn file_ui(app: &mut SfpApp, ui: &mut egui::Ui) {
    ui.heading("File");
    let mut open = None;
    ui.horizontal(|ui| {
        let field = egui::TextEdit::singleline(&mut app.path_text)
            .hint_text("TIFF file or folder")
            .desired_width(SIDE_PANEL_WIDTH - 130.0);
        let response = ui.add(field);
        let entered = response.lost_focus() && ui.input(|i| i.key_pressed(egui::Key::Enter));
        if ui.button("Open").clicked() || entered {
            let path = app.path_text.trim();
            if !path.is_empty() {
                open = Some(Source::Path(path.into()));
            }
        }
        if ui
            .button("Sample")
            .on_hover_text("Open the bundled sample")
            .clicked()
        {
            open = Some(Source::Sample);
        }
    });
    if let Some(source) = open {
        app.open(source);
    }
    if let Some(loader) = &app.loader {
        let mut cancel = false;
        ui.horizontal(|ui| {
            let p = loader.progress();
            let fraction = if p.planes_total > 0 {
                p.planes_done as f32 / p.planes_total as f32
            } else {
                0.0
            };
            let text = if p.planes_total > 0 {
                format!("{} of {} planes", p.planes_done, p.planes_total)
            } else {
                format!("Loading {}", loader.source.display_name())
            };
            ui.add(
                egui::ProgressBar::new(fraction)
                    .text(text)
                    .desired_width(SIDE_PANEL_WIDTH - 90.0),
            );
            cancel = ui.button("Cancel").clicked();
        });
        if cancel {
            loader.cancel();
        }
    }
    if let Some(error) = &app.load_error {
        ui.colored_label(ui.visuals().error_fg_color, error);
    }
}

/// One group per grey channel, then the label choice.
fn channels_ui(doc: &Document, ui: &mut egui::Ui, edits: &mut Vec<Edit>) {
    ui.heading("Channels");
    let label = doc.state.scene.labels.as_ref().map(|l| l.channel);
    let grey = crate::scene::json::grey_channel_indices(&doc.volume, label);
    for (index, (&channel, style)) in grey.iter().zip(&doc.state.scene.channels).enumerate() {
        let mut s = style.clone();
        ui.push_id(("channel", index), |ui| {
            channel_ui(doc, channel, &mut s, ui);
        });
        if s != *style {
            edits.push(Edit::Channel { index, style: s });
        }
    }
    for &c in &doc.label_candidates {
        let mut on = label == Some(c);
        let text = format!("Show {} as labels", channel_name(doc, c));
        if ui
            .checkbox(&mut on, text)
            .on_hover_text("Each integer value a material of its own, label 0 empty")
            .changed()
        {
            edits.push(Edit::LabelChannel(on.then_some(c)));
        }
    }
}

/// Visibility, colour, window, absorption and brightness of one grey channel.
fn channel_ui(doc: &Document, channel: usize, s: &mut ChannelStyle, ui: &mut egui::Ui) {
    let per_length = if doc.volume.voxel_size_um.is_some() {
        " /µm"
    } else {
        " /pixel"
    };
    let m = &mut s.material;
    ui.horizontal(|ui| {
        let mut rgb = m.color.map(|c| c as f32);
        if ui.color_edit_button_rgb(&mut rgb).changed() {
            m.color = rgb.map(f64::from);
        }
        ui.checkbox(&mut m.visible, channel_name(doc, channel))
            .on_hover_text("Show or hide this channel");
    });
    let (min, max) = doc.stats.get(channel).map_or((0.0, 1.0), |st| {
        (st.min.unwrap_or(0.0), st.max.unwrap_or(1.0))
    });
    let speed = ((max - min) / 500.0).max(1e-6);
    egui::Grid::new("channel grid")
        .num_columns(2)
        .show(ui, |ui| {
            ui.label("Window");
            ui.horizontal(|ui| {
                let [mut lo, mut hi] = s.window;
                ui.add(egui::DragValue::new(&mut lo).speed(speed).range(min..=max))
                    .on_hover_text(format!("Low end; data range {min} to {max}"));
                ui.add(egui::DragValue::new(&mut hi).speed(speed).range(min..=max))
                    .on_hover_text(format!("High end; data range {min} to {max}"));
                if [lo, hi] != s.window {
                    // Keep hi above lo.
                    let hi = if hi > lo { hi } else { lo + speed };
                    s.window = [lo, hi];
                }
            });
            ui.end_row();
            let m = &mut s.material;
            ui.label("Absorption");
            let mut absorb = absorb_of(&m.absorb_ex);
            if ui
                .add(
                    egui::DragValue::new(&mut absorb)
                        .speed(0.001)
                        .range(0.0..=10.0)
                        .max_decimals(4)
                        .suffix(per_length),
                )
                .on_hover_text("Lower is more transparent (excitation and emission)")
                .changed()
            {
                m.absorb_ex = Absorb::Scalar(absorb);
                m.absorb_em = Absorb::Scalar(absorb);
            }
            ui.end_row();
            ui.label("Brightness");
            ui.add(
                egui::DragValue::new(&mut m.scatter)
                    .speed(0.001)
                    .range(0.0..=100.0)
                    .max_decimals(4)
                    .suffix(per_length),
            )
            .on_hover_text("Scatter (fluorescence) efficiency");
            ui.end_row();
        });
}

/// The value a single absorption field shows: the scalar, or the mean of a list.
fn absorb_of(a: &Absorb) -> f64 {
    match a {
        Absorb::Scalar(x) => *x,
        Absorb::PerMaterial(v) if v.is_empty() => 0.0,
        Absorb::PerMaterial(v) => v.iter().sum::<f64>() / v.len() as f64,
    }
}

/// Exposure, background, interpolation, illumination.
fn render_ui(doc: &Document, ui: &mut egui::Ui, edits: &mut Vec<Edit>) {
    ui.heading("Rendering");
    let state = &doc.state;
    egui::Grid::new("render grid")
        .num_columns(2)
        .show(ui, |ui| {
            ui.label("Exposure");
            let mut exposure = state.scene.exposure;
            if ui
                .add(
                    egui::DragValue::new(&mut exposure)
                        .speed(0.01)
                        .range(0.0..=100.0),
                )
                .changed()
            {
                edits.push(Edit::Exposure(exposure));
            }
            ui.end_row();
            ui.label("Background");
            let mut rgb = state.scene.background.map(|c| c as f32);
            if ui.color_edit_button_rgb(&mut rgb).changed() {
                edits.push(Edit::Background(rgb.map(f64::from)));
            }
            ui.end_row();
            ui.label("Interpolation");
            egui::ComboBox::from_id_salt("interp")
                .selected_text(state.interp.name())
                .show_ui(ui, |ui| {
                    for interp in Interp::ALL {
                        let response = ui.add(egui::Button::selectable(
                            state.interp == interp,
                            interp.name(),
                        ));
                        if response.clicked() {
                            edits.push(Edit::Interp(interp));
                        }
                    }
                });
            ui.end_row();
            let illum = state.illum;
            ui.label("Illumination");
            egui::ComboBox::from_id_salt("illum")
                .selected_text(illum.method.name())
                .show_ui(ui, |ui| {
                    for method in IllumMethod::ALL {
                        if ui
                            .selectable_label(illum.method == method, method.name())
                            .clicked()
                        {
                            // Keep the options valid for the method.
                            edits.push(Edit::Illum(illum.with_method(method)));
                        }
                    }
                });
            ui.end_row();
            ui.label("Hit density");
            let mut rho = illum.rho;
            if ui
                .add_enabled(
                    illum.method.takes_rho(),
                    egui::DragValue::new(&mut rho).range(1..=8),
                )
                .on_hover_text("Template rays per voxel side (rho)")
                .changed()
            {
                edits.push(Edit::Illum(IllumOptions { rho, ..illum }));
            }
            ui.end_row();
            ui.label("Light reduction");
            let mut reduce = illum.light_reduce;
            if ui
                .add_enabled(
                    illum.method.takes_light_reduce(),
                    egui::DragValue::new(&mut reduce).range(1..=8),
                )
                .on_hover_text("Light buffer this many times coarser per axis")
                .changed()
            {
                edits.push(Edit::Illum(IllumOptions {
                    light_reduce: reduce,
                    ..illum
                }));
            }
            ui.end_row();
        });
}

/// The light direction as two angles.
fn light_ui(doc: &Document, ui: &mut egui::Ui, edits: &mut Vec<Edit>) {
    ui.heading("Light");
    let (mut tilt_deg, mut azimuth_deg) = light_angles_deg(doc.state.scene.light.direction);
    let mut changed = false;
    egui::Grid::new("light grid").num_columns(2).show(ui, |ui| {
        ui.label("Tilt");
        changed |= ui
            .add(
                egui::DragValue::new(&mut tilt_deg)
                    .speed(0.5)
                    .range(0.0..=180.0)
                    .max_decimals(1)
                    .suffix("°"),
            )
            .on_hover_text("Angle from the viewing axis z (0: light from the front)")
            .changed();
        ui.end_row();
        ui.label("Azimuth");
        changed |= ui
            .add(
                egui::DragValue::new(&mut azimuth_deg)
                    .speed(0.5)
                    .range(-180.0..=180.0)
                    .max_decimals(1)
                    .suffix("°"),
            )
            .on_hover_text("Angle around z, from x towards y")
            .changed();
        ui.end_row();
    });
    if changed {
        edits.push(Edit::LightAngles {
            tilt_deg,
            azimuth_deg,
        });
    }
}

/// The table behind the volume.
fn table_ui(doc: &Document, ui: &mut egui::Ui, edits: &mut Vec<Edit>) {
    let unit = unit(doc);
    let table = doc.state.scene.table;
    let mut on = table.is_some();
    if ui
        .checkbox(&mut on, "Table")
        .on_hover_text("A plane behind the volume that catches its shadow")
        .changed()
    {
        edits.push(Edit::Table(
            on.then(|| default_table(doc.volume.extent_um())),
        ));
    }
    let Some(mut t) = table else {
        return;
    };
    egui::Grid::new("table grid").num_columns(2).show(ui, |ui| {
        ui.label("Gap");
        ui.add(
            egui::DragValue::new(&mut t.gap_um)
                .speed(0.1)
                .range(0.0..=f64::MAX)
                .suffix(format!(" {unit}")),
        );
        ui.end_row();
        ui.label("Albedo");
        let mut rgb = t.albedo.map(|c| c as f32);
        if ui.color_edit_button_rgb(&mut rgb).changed() {
            t.albedo = rgb.map(f64::from);
        }
        ui.end_row();
        ui.label("Mirror");
        ui.add(
            egui::DragValue::new(&mut t.mirror)
                .speed(0.01)
                .range(0.0..=1.0),
        );
        ui.end_row();
    });
    if Some(t) != table {
        edits.push(Edit::Table(Some(t)));
    }
}

/// The probe: on/off, end points, radius, measurements and profiles.
fn probe_ui(
    doc: &Document,
    measurement: Option<&ProbeMeasurement>,
    ui: &mut egui::Ui,
    edits: &mut Vec<Edit>,
) {
    let unit = unit(doc);
    let probe = &doc.state.scene.probe;
    let mut on = probe.is_some();
    if ui
        .checkbox(&mut on, "Probe")
        .on_hover_text("A line segment a → b to measure along; ctrl-drag on the image moves b")
        .changed()
    {
        edits.push(Edit::Probe(on.then(|| default_probe(&doc.volume))));
    }
    let Some(probe) = probe else {
        return;
    };
    let mut p = probe.clone();
    let extent = doc.volume.extent_um();
    let speed = 0.05
        * extent
            .iter()
            .copied()
            .fold(f64::INFINITY, f64::min)
            .max(1e-6)
        / 10.0;
    let mut b = p.b_um.unwrap_or(p.a_um);
    egui::Grid::new("probe grid").num_columns(2).show(ui, |ui| {
        ui.label("End a");
        point_ui(&mut p.a_um, speed, unit, ui);
        ui.end_row();
        ui.label("End b");
        point_ui(&mut b, speed, unit, ui);
        ui.end_row();
        ui.label("Radius");
        ui.add(
            egui::DragValue::new(&mut p.radius_um)
                .speed(speed)
                .range(0.0..=f64::MAX)
                .suffix(format!(" {unit}")),
        );
        ui.end_row();
    });
    p.b_um = (b != p.a_um || p.b_um.is_some()).then_some(b);
    if p != *probe {
        edits.push(Edit::Probe(Some(p)));
    }
    if let Some(m) = measurement {
        measurement_ui(doc, m, ui);
    }
}

/// Three drag values for a point.
fn point_ui(p: &mut DVec3, speed: f64, unit: &str, ui: &mut egui::Ui) {
    ui.horizontal(|ui| {
        for (axis, name) in ["x", "y", "z"].iter().enumerate() {
            ui.add(
                egui::DragValue::new(&mut p[axis])
                    .speed(speed)
                    .max_decimals(2)
                    .prefix(format!("{name} ")),
            )
            .on_hover_text(format!("{name} in {unit}, volume frame (box corner at 0)"));
        }
    });
}

/// The probe's measurements (SPEC §3.6) and a profile plot per channel.
fn measurement_ui(doc: &Document, m: &ProbeMeasurement, ui: &mut egui::Ui) {
    let unit = unit(doc);
    let fmt3 = |v: [f64; 3]| format!("{:.2}, {:.2}, {:.2}", v[0], v[1], v[2]);
    let value = |v: Option<f64>| v.map_or_else(|| "outside".to_owned(), |x| format!("{x:.1}"));
    ui.label(egui::RichText::new("Measurements").strong());
    egui::Grid::new("measurement grid")
        .num_columns(3)
        .striped(true)
        .show(ui, |ui| {
            ui.label("");
            ui.label(format!("a ({unit})"));
            ui.label(format!("b ({unit})"));
            ui.end_row();
            ui.label("Position");
            ui.label(fmt3(m.a_um));
            ui.label(fmt3(m.b_um));
            ui.end_row();
            ui.label("Voxel index");
            ui.label(fmt3(m.a_index));
            ui.label(fmt3(m.b_index));
            ui.end_row();
            for c in &m.channels {
                ui.label(format!("{} value", channel_name(doc, c.channel)));
                ui.label(value(c.value_at_a));
                ui.label(value(c.value_at_b));
                ui.end_row();
            }
        });
    ui.label(format!("Length {:.2} {unit}", m.length_um));
    if m.profile_distance_um.len() >= 2 {
        profile_ui(doc, m, ui);
    }
}

/// Each channel's profile from a to b, scaled to its own range, in the channel's colour.
fn profile_ui(doc: &Document, m: &ProbeMeasurement, ui: &mut egui::Ui) {
    let width = ui.available_width().clamp(100.0, SIDE_PANEL_WIDTH);
    let (rect, _) = ui.allocate_exact_size(Vec2::new(width, PROFILE_HEIGHT), Sense::hover());
    let painter = ui.painter_at(rect);
    painter.rect_filled(rect, 2.0, ui.visuals().extreme_bg_color);
    let label = doc.state.scene.labels.as_ref().map(|l| l.channel);
    let grey = crate::scene::json::grey_channel_indices(&doc.volume, label);
    let length = m
        .profile_distance_um
        .last()
        .copied()
        .unwrap_or(0.0)
        .max(1e-12);
    for c in &m.channels {
        let color = grey
            .iter()
            .position(|&g| g == c.channel)
            .and_then(|i| doc.state.scene.channels.get(i))
            .map_or(Color32::LIGHT_GRAY, |s| {
                let [r, g, b] = s.material.color.map(|x| (x.clamp(0.0, 1.0) * 255.0) as u8);
                Color32::from_rgb(r, g, b)
            });
        let (lo, hi) = c
            .profile
            .iter()
            .flatten()
            .fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), &v| {
                (lo.min(v), hi.max(v))
            });
        if lo > hi {
            continue;
        }
        let span = (hi - lo).max(1e-12);
        // Runs of samples inside the box become polylines.
        let mut run: Vec<Pos2> = Vec::new();
        for (d, v) in m.profile_distance_um.iter().zip(&c.profile) {
            if let Some(v) = v {
                let x = rect.left() + (d / length) as f32 * rect.width();
                let y = rect.bottom() - 4.0 - ((v - lo) / span) as f32 * (rect.height() - 8.0);
                run.push(Pos2::new(x, y));
            } else if !run.is_empty() {
                painter.line(std::mem::take(&mut run), Stroke::new(1.5, color));
            }
        }
        if !run.is_empty() {
            painter.line(run, Stroke::new(1.5, color));
        }
    }
    ui.horizontal(|ui| {
        ui.weak("a");
        ui.add_space((width - 90.0).max(0.0));
        ui.weak(format!("b, {:.1} {}", length, unit(doc)));
    });
    ui.weak("Profiles from a to b, each scaled to its own range");
}

/// The image: shows the texture, follows the panel size and turns drags into view edits.
fn image_ui(app: &mut SfpApp, ui: &mut egui::Ui) {
    let available = ui.available_size();
    let (rect, response) = ui.allocate_exact_size(available, Sense::click_and_drag());
    ui.painter().rect_filled(rect, 0.0, Color32::BLACK);
    let Some(doc) = &app.doc else {
        ui.put(
            rect,
            egui::Label::new(if app.loader.is_some() {
                "Loading…"
            } else {
                "Open a TIFF file or folder, or drop one here"
            }),
        );
        return;
    };
    // The render follows the panel, in physical pixels.
    let ppp = ui.ctx().pixels_per_point();
    let (w, h) = render_size_px([rect.width() * ppp, rect.height() * ppp]);
    let camera = doc.state.scene.camera;
    if (w, h) != (camera.width, camera.height) {
        app.edits.push(Edit::Resize {
            width_px: w,
            height_px: h,
        });
    }
    // Fit the texture into the panel, centred, keeping its aspect.
    let image_rect = match app.texture.handle() {
        Some(texture) => {
            let [tw, th] = texture.size().map(|s| s.max(1) as f32);
            let scale = (rect.width() / tw).min(rect.height() / th);
            let image_rect = Rect::from_center_size(rect.center(), Vec2::new(tw, th) * scale);
            let uv = Rect::from_min_max(Pos2::ZERO, Pos2::new(1.0, 1.0));
            ui.painter()
                .image(texture.id(), image_rect, uv, Color32::WHITE);
            image_rect
        }
        None => rect,
    };
    // Render pixels per point of the shown image.
    let px_per_point = f64::from(camera.width) / f64::from(image_rect.width().max(1.0));
    probe_overlay(doc, image_rect, px_per_point, ui);
    let delta = response.drag_delta();
    let ctrl = ui.input(|i| i.modifiers.ctrl || i.modifiers.command);
    if response.dragged_by(PointerButton::Primary) && delta != Vec2::ZERO {
        if ctrl {
            app.edits.push(Edit::MoveProbeEnd {
                dx_px: f64::from(delta.x) * px_per_point,
                dy_px: f64::from(delta.y) * px_per_point,
            });
        } else {
            app.edits.push(Edit::Rotate {
                dyaw_deg: f64::from(delta.x) * DEG_PER_POINT,
                dpitch_deg: -f64::from(delta.y) * DEG_PER_POINT,
            });
        }
    }
    if (response.dragged_by(PointerButton::Secondary) || response.dragged_by(PointerButton::Middle))
        && delta != Vec2::ZERO
    {
        // Whole pixels only (the translate acceleration); the rest waits for the next drag.
        let r = &mut app.pan_remainder_px;
        r[0] += delta.x * px_per_point as f32;
        r[1] += delta.y * px_per_point as f32;
        let whole = r.map(f32::trunc);
        *r = [r[0] - whole[0], r[1] - whole[1]];
        if whole != [0.0, 0.0] {
            app.edits.push(Edit::Pan {
                dx_px: whole[0] as i64,
                dy_px: whole[1] as i64,
            });
        }
    }
    if response.hovered() {
        let scroll = ui.input(|i| i.smooth_scroll_delta.y);
        if scroll != 0.0 {
            app.edits.push(Edit::Zoom {
                factor: (f64::from(scroll) * ZOOM_PER_POINT).exp(),
            });
        }
    }
    if response.double_clicked() {
        app.edits.push(Edit::ResetView);
    }
    // How to use the mouse, small, in the corner.
    ui.painter().text(
        rect.left_bottom() + Vec2::new(6.0, -4.0),
        egui::Align2::LEFT_BOTTOM,
        "Drag to rotate · right-drag to pan · scroll to zoom · ctrl-drag moves probe end b · double-click resets",
        egui::FontId::proportional(11.0),
        ui.visuals().weak_text_color(),
    );
}

/// Marks the probe's ends on the image (a hollow, b filled), where they project.
fn probe_overlay(doc: &Document, image_rect: Rect, px_per_point: f64, ui: &egui::Ui) {
    let Some(probe) = &doc.state.scene.probe else {
        return;
    };
    let geometry = ViewGeometry::new(&doc.state.scene.camera, doc.volume.extent_um());
    let centre_um = DVec3::from(doc.volume.extent_um()) * 0.5;
    let to_screen = |p_um: DVec3| {
        let (x_px, y_px) = geometry.project(p_um - centre_um);
        image_rect.min + Vec2::new((x_px / px_per_point) as f32, (y_px / px_per_point) as f32)
    };
    let painter = ui.painter_at(image_rect);
    let stroke = Stroke::new(1.5, Color32::from_rgb(255, 210, 0));
    let a = to_screen(probe.a_um);
    painter.circle_stroke(a, 5.0, stroke);
    if let Some(b_um) = probe.b_um {
        let b = to_screen(b_um);
        painter.circle_filled(b, 4.0, stroke.color);
    }
}
