//! The menu bar, the side panel and the status bar. Widgets edit copies of the state and
//! emit [`Edit`]s; they never touch the render state.

use super::edits::{Edit, light_angles_deg};
use super::files::{self, FileAction};
use super::help::{self, Command};
use super::loader::Source;
use super::looks::{default_table_for, palette};
use super::{Document, SfpApp, measure_ui, view};
use crate::illumination::{IllumMethod, IllumOptions};
use crate::scene::window::default_window;
use crate::scene::{Absorb, ChannelStyle, Table};
use crate::viewing::Interp;
use egui::Color32;

/// Default width of the side panel, points.
const SIDE_PANEL_WIDTH: f32 = 360.0;

/// A panel's frame without its fill: the window is cleared to the panels' colour (see
/// [`SfpApp::clear_color`](eframe::App::clear_color)), and a software GL pays for every pixel
/// painted, a third of each frame's pixels for the panels' backgrounds.
fn unfilled(ui: &egui::Ui) -> egui::Frame {
    egui::Frame::side_top_panel(ui.style()).fill(Color32::TRANSPARENT)
}

/// The whole window: menu bar, side panel, status bar, picture, help.
pub fn app_ui(app: &mut SfpApp, ui: &mut egui::Ui) {
    egui::Panel::top("menu")
        .frame(unfilled(ui))
        .show(ui, |ui| menu_bar_ui(app, ui));
    egui::Panel::bottom("status")
        .frame(unfilled(ui))
        .show(ui, |ui| status_ui(app, ui));
    egui::Panel::left("controls")
        .frame(unfilled(ui))
        .resizable(true)
        .default_size(SIDE_PANEL_WIDTH)
        .size_range(260.0..=560.0)
        .show(ui, |ui| {
            egui::ScrollArea::vertical().show(ui, |ui| controls_ui(app, ui));
        });
    egui::CentralPanel::no_frame().show(ui, |ui| view::image_ui(app, ui));
    let ctx = ui.ctx().clone();
    help::help_window(app, &ctx);
    super::voxel::ask_window(app, &ctx);
}

/// A menu entry with its shortcut, running `command` when clicked.
fn command_button(app: &mut SfpApp, ui: &mut egui::Ui, text: &str, command: Command) {
    let shortcut = help::shortcut_text(ui.ctx(), command);
    if ui
        .add(egui::Button::new(text).shortcut_text(shortcut))
        .clicked()
    {
        let ctx = ui.ctx().clone();
        help::run(app, &ctx, command);
    }
}

/// File, View and Help menus.
fn menu_bar_ui(app: &mut SfpApp, ui: &mut egui::Ui) {
    egui::MenuBar::new().ui(ui, |ui| {
        ui.menu_button("File", |ui| {
            command_button(app, ui, "Open…", Command::Open);
            if ui.button("Open folder…").clicked() {
                files::ask(app, FileAction::OpenFolder);
            }
            let recent = app.settings.recent.clone();
            ui.add_enabled_ui(!recent.is_empty(), |ui| {
                ui.menu_button("Open recent", |ui| {
                    for path in recent {
                        if ui.button(path.display().to_string()).clicked() {
                            app.path_text = path.display().to_string();
                            app.open(Source::Path(path));
                        }
                    }
                });
            });
            if ui.button("Open the sample").clicked() {
                app.open(Source::Sample);
            }
            ui.separator();
            let open = app.doc.is_some();
            ui.add_enabled_ui(open, |ui| {
                command_button(app, ui, "Open scene…", Command::OpenScene);
                command_button(app, ui, "Save scene…", Command::SaveScene);
                command_button(app, ui, "Save image…", Command::SaveImage);
            });
            ui.separator();
            if ui.button("Quit").clicked() {
                ui.ctx().send_viewport_cmd(egui::ViewportCommand::Close);
            }
        });
        ui.menu_button("View", |ui| {
            command_button(app, ui, "Reset view", Command::ResetView);
            command_button(app, ui, "Full screen", Command::FullScreen);
            ui.separator();
            let o = &mut app.settings.overlays;
            ui.checkbox(&mut o.bounding_box, "Bounding box")
                .on_hover_text("The volume's box, drawn over the picture");
            ui.checkbox(&mut o.axes, "Axes")
                .on_hover_text("x (red), y (green), z (blue) from the box corner at 0");
            ui.checkbox(&mut o.scale_bar, "Scale bar")
                .on_hover_text("A bar of a round length in µm, following the zoom");
            ui.separator();
            let mut follow = app.fixed_size.is_none();
            if ui
                .checkbox(&mut follow, "Render size follows the window")
                .on_hover_text(
                    "Off after opening a scene file: the picture keeps the scene's width × height",
                )
                .changed()
                && follow
            {
                app.fixed_size = None;
            }
        });
        ui.menu_button("Help", |ui| {
            command_button(app, ui, "Keys and mouse", Command::Help);
        });
    });
}

/// The status bar: refinement state, timing, volume, the last notice.
fn status_ui(app: &SfpApp, ui: &mut egui::Ui) {
    let st = app.worker.status();
    // One line (long text is cut): a taller bar would shrink the picture and re-render it.
    ui.horizontal(|ui| {
        if let Some(doc) = &app.doc {
            let state = match (st.done, st.coarse_light) {
                (true, _) => "exact",
                (false, true) => "refining (coarse light first)",
                (false, false) => "refining",
            };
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
            let frame = app
                .frame_times
                .max_ms()
                .map_or_else(String::new, |f| format!(" · frames ≤ {f:.0} ms"));
            ui.label(format!(
                "first response {} · exact after {}{frame}",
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
            let camera = doc.state.scene.camera;
            ui.label(format!(
                "{nx} × {ny} × {nz} voxels · {channels} · {voxel} · view {} × {} px",
                camera.width, camera.height
            ));
        } else {
            ui.label("No volume open");
        }
        if let Some(n) = &app.notice {
            ui.separator();
            let text = egui::RichText::new(&n.text);
            let text = if n.error {
                text.color(ui.visuals().error_fg_color)
            } else {
                text
            };
            ui.add(egui::Label::new(text).truncate());
        }
    });
}

/// A notice, red when it is an error.
fn notice_label(ui: &mut egui::Ui, n: &super::Notice) {
    if n.error {
        ui.colored_label(ui.visuals().error_fg_color, &n.text);
    } else {
        ui.label(&n.text);
    }
}

/// The side panel.
fn controls_ui(app: &mut SfpApp, ui: &mut egui::Ui) {
    file_ui(app, ui);
    memory_ui(app, ui);
    if app.doc.is_none() {
        return;
    }
    let enabled = app.opening.is_none();
    ui.add_enabled_ui(enabled, |ui| {
        let Some(doc) = &app.doc else {
            return;
        };
        let mut edits = Vec::new();
        ui.separator();
        channels_ui(doc, ui, &mut edits);
        app.edits.extend(std::mem::take(&mut edits));
        if app.labels.is_some() {
            ui.separator();
            super::labels_ui::labels_ui(app, ui);
        }
        let Some(doc) = &app.doc else {
            return;
        };
        ui.separator();
        render_ui(doc, ui, &mut edits);
        ui.separator();
        light_ui(doc, ui, &mut edits);
        ui.separator();
        if let Some(doc) = &app.doc {
            table_ui(doc, || default_table_for(app), ui, &mut edits);
        }
        app.edits.extend(edits);
        ui.separator();
        super::crop::crop_ui(app, ui);
        ui.separator();
        measure_ui::probe_ui(app, ui);
    });
}

/// The window's memory limit (the budget `--memory-limit` sets): loads and render models
/// over it are refused with the reason, and the open volume stays.
fn memory_ui(app: &mut SfpApp, ui: &mut egui::Ui) {
    ui.horizontal(|ui| {
        let mut limited = app.memory_limit.is_some();
        let toggled = ui
            .checkbox(&mut limited, "Memory limit")
            .on_hover_text(
                "Hold loads and render models to this many MiB, as --memory-limit does; off: \
                 the smaller of the available memory and the process's limits",
            )
            .changed();
        let field = ui.add_enabled(
            limited,
            egui::DragValue::new(&mut app.memory_form_mib)
                .range(1.0..=1.0e7)
                .speed(16.0)
                .suffix(" MiB"),
        );
        let field = field.on_hover_text("The memory limit; applied when you let go");
        let committed = field.drag_stopped() || (field.changed() && !field.dragged());
        if toggled || committed {
            let bytes = (app.memory_form_mib * f64::from(1u32 << 20)).round() as u64;
            app.set_memory_limit(limited.then_some(bytes.max(1)));
        }
    });
}

/// Path field, Open, sample, progress and the last notice.
fn file_ui(app: &mut SfpApp, ui: &mut egui::Ui) {
    ui.heading("Stack");
    let mut open = None;
    ui.horizontal(|ui| {
        let field = egui::TextEdit::singleline(&mut app.path_text)
            .hint_text("TIFF file or folder")
            .desired_width(SIDE_PANEL_WIDTH - 150.0);
        let response = ui
            .add(field)
            .on_hover_text("Type a path and press Enter, or use File > Open…");
        let entered = response.lost_focus() && ui.input(|i| i.key_pressed(egui::Key::Enter));
        if ui
            .button("Open")
            .on_hover_text("Open the stack at this path")
            .clicked()
            || entered
        {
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
                    .desired_width(SIDE_PANEL_WIDTH - 100.0),
            );
            cancel = ui
                .button("Cancel")
                .on_hover_text("Stop loading; the open volume stays")
                .clicked();
        });
        if cancel {
            loader.cancel();
        }
    }
    if let Some(opening) = &app.opening {
        ui.label(format!(
            "Preparing the render of {}…",
            opening.doc.source.display_name()
        ));
    }
    if let Some(n) = &app.notice {
        notice_label(ui, n);
    }
    if app.doc.is_some() {
        super::time::time_ui(app, ui);
    }
    if app.doc.is_some() && app.opening.is_none() && app.loader.is_none() {
        super::voxel::voxel_ui(app, ui);
    }
}

/// One group per grey channel, then the label choice.
fn channels_ui(doc: &Document, ui: &mut egui::Ui, edits: &mut Vec<Edit>) {
    ui.heading("Channels");
    let label = doc.state.scene.labels.as_ref().map(|l| l.channel);
    let grey = crate::scene::defaults::grey_channel_indices(&doc.volume, label);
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
        let text = format!("Show {} as labels", doc.channel_name(c));
        if ui
            .checkbox(&mut on, text)
            .on_hover_text("Each integer value a material of its own, label 0 empty")
            .changed()
        {
            edits.push(Edit::LabelChannel(on.then_some(c)));
        }
    }
}

/// A colour button with the colour-blind-safe palette beside it.
fn color_ui(color: &mut [f64; 3], ui: &mut egui::Ui) {
    let mut rgb = color.map(|c| c as f32);
    if ui
        .color_edit_button_rgb(&mut rgb)
        .on_hover_text("The channel's emission colour")
        .changed()
    {
        *color = rgb.map(f64::from);
    }
    ui.menu_button("Palette", |ui| {
        ui.label("Colour-blind safe");
        for (name, c) in palette() {
            let [r, g, b] = c.map(|x| (x * 255.0).round() as u8);
            ui.horizontal(|ui| {
                let (swatch, _) =
                    ui.allocate_exact_size(egui::vec2(14.0, 14.0), egui::Sense::hover());
                ui.painter()
                    .rect_filled(swatch, 2.0, Color32::from_rgb(r, g, b));
                if ui.button(name).clicked() {
                    *color = c;
                }
            });
        }
    })
    .response
    .on_hover_text("Colour-blind-safe colours (Okabe–Ito, magenta/green)");
}

/// Visibility, colour, window (with its histogram), absorption and brightness of one grey
/// channel.
fn channel_ui(doc: &Document, channel: usize, s: &mut ChannelStyle, ui: &mut egui::Ui) {
    let per_length = if doc.volume.voxel_size_um.is_some() {
        " /µm"
    } else {
        " /pixel"
    };
    ui.horizontal(|ui| {
        color_ui(&mut s.material.color, ui);
        ui.checkbox(&mut s.material.visible, doc.channel_name(channel))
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
                    .on_hover_text(format!("Low end (density 0); data range {min} to {max}"));
                ui.add(egui::DragValue::new(&mut hi).speed(speed).range(min..=max))
                    .on_hover_text(format!("High end (density 1); data range {min} to {max}"));
                if [lo, hi] != s.window {
                    // Keep hi above lo.
                    let hi = if hi > lo { hi } else { lo + speed };
                    s.window = [lo, hi];
                }
                if ui
                    .button("Auto")
                    .on_hover_text("Background + 3 noise sigmas to the 99.9 % quantile")
                    .clicked()
                    && let Some(c) = doc.volume.channels.get(channel)
                {
                    s.window = default_window(&c.data);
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
    if let Some(Some(hist)) = doc.histograms.get(channel) {
        let [r, g, b] = s.material.color.map(|x| (x.clamp(0.0, 1.0) * 255.0) as u8);
        if let Some(window) =
            super::histogram::window_ui(ui, hist, s.window, Color32::from_rgb(r, g, b))
        {
            s.window = window;
        }
    }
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
                .on_hover_text("Scales everything shown, background and table included")
                .changed()
            {
                edits.push(Edit::Exposure(exposure));
            }
            ui.end_row();
            ui.label("Background");
            let mut rgb = state.scene.background.map(|c| c as f32);
            if ui
                .color_edit_button_rgb(&mut rgb)
                .on_hover_text("The colour behind the volume")
                .changed()
            {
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
                })
                .response
                .on_hover_text("Sampling along view rays (bilinear: fast and accurate)");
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
                })
                .response
                .on_hover_text("How the shadows are computed (template: the paper's rays)");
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

/// The table behind the volume; `default` is the table the checkbox turns on, made only then
/// (it sorts the exact picture's brightness: about 2 ms at 768², once a frame before).
fn table_ui(
    doc: &Document,
    default: impl FnOnce() -> Table,
    ui: &mut egui::Ui,
    edits: &mut Vec<Edit>,
) {
    let unit = doc.unit();
    let table = doc.state.scene.table;
    let mut on = table.is_some();
    let shortcut = help::shortcut_text(ui.ctx(), Command::ToggleTable);
    if ui
        .checkbox(&mut on, "Table")
        .on_hover_text(format!(
            "A plane behind the volume that catches its shadow ({shortcut})"
        ))
        .changed()
    {
        edits.push(Edit::Table(on.then(default)));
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
        )
        .on_hover_text("Distance from the volume's back face");
        ui.end_row();
        ui.label("Albedo");
        let mut rgb = t.albedo.map(|c| c as f32);
        if ui
            .color_edit_button_rgb(&mut rgb)
            .on_hover_text("How much light the table reflects, per colour")
            .changed()
        {
            t.albedo = rgb.map(f64::from);
        }
        ui.end_row();
        ui.label("Mirror");
        ui.add(
            egui::DragValue::new(&mut t.mirror)
                .speed(0.01)
                .range(0.0..=1.0),
        )
        .on_hover_text("Mirror reflectance: a second view of the specimen from below");
        ui.end_row();
    });
    if Some(t) != table {
        edits.push(Edit::Table(Some(t)));
    }
}
