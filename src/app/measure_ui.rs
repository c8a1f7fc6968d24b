//! The probe's section of the side panel: placing it, its ends and radius, the measurement
//! (both ends in µm and voxels, the length, every channel's value at each end, label channels
//! by their label), the profile plot, and Copy / Export… as CSV.

use super::edits::Edit;
use super::files::{self, FileAction};
use super::{ClickTool, Document, ProbeEnd, SfpApp};
use crate::probe::measure::ProbeMeasurement;
use crate::scene::defaults::grey_channel_indices;
use egui::Color32;
use egui_plot::{HoverPosition, Legend, Line, Plot, PlotPoints};
use glam::DVec3;

/// Height of the profile plot, points.
const PROFILE_HEIGHT: f32 = 170.0;

/// A channel's colour on the plot: its material's, grey for labels.
fn channel_color(doc: &Document, channel: usize) -> Color32 {
    let label = doc.state.scene.labels.as_ref().map(|l| l.channel);
    grey_channel_indices(&doc.volume, label)
        .iter()
        .position(|&g| g == channel)
        .and_then(|i| doc.state.scene.channels.get(i))
        .map_or(Color32::LIGHT_GRAY, |s| {
            let [r, g, b] = s.material.color.map(|x| (x.clamp(0.0, 1.0) * 255.0) as u8);
            Color32::from_rgb(r, g, b)
        })
}

/// The probe section.
pub fn probe_ui(app: &mut SfpApp, ui: &mut egui::Ui) {
    let Some(doc) = &app.doc else {
        return;
    };
    ui.heading("Probe");
    let mut edits = Vec::new();
    let mut tool = app.tool;
    let has_probe = doc.state.scene.probe.is_some();
    ui.horizontal(|ui| {
        let placing = matches!(tool, ClickTool::PlaceProbe(_));
        if ui
            .selectable_label(placing, "Place…")
            .on_hover_text(format!(
                "Click on the picture to place end a, then end b, at the depth it shows ({})",
                super::help::shortcut_text(ui.ctx(), super::help::Command::ToggleProbe)
            ))
            .clicked()
        {
            tool = if placing {
                ClickTool::Navigate
            } else {
                ClickTool::PlaceProbe(ProbeEnd::A)
            };
        }
        if ui
            .add_enabled(has_probe, egui::Button::new("Remove"))
            .on_hover_text("Remove the probe from the scene")
            .clicked()
        {
            edits.push(Edit::Probe(None));
            tool = ClickTool::Navigate;
        }
    });
    match tool {
        ClickTool::PlaceProbe(ProbeEnd::A) => {
            ui.label("Click on the specimen to place end a");
        }
        ClickTool::PlaceProbe(ProbeEnd::B) => {
            ui.label("Click to place end b (Esc: keep a point)");
        }
        ClickTool::Navigate if !has_probe => {
            ui.weak("No probe: press Place… and click on the picture");
        }
        ClickTool::Navigate => {}
    }
    app.tool = tool;
    ends_ui(doc, ui, &mut edits);
    let measurement = app.measurement.as_ref().map(|m| &m.measurement);
    let mut copy = false;
    let mut export = false;
    if let Some(m) = measurement {
        measurement_ui(doc, m, ui);
        ui.horizontal(|ui| {
            copy = ui
                .button("Copy")
                .on_hover_text("Copy the measurement and profile to the clipboard as CSV")
                .clicked();
            export = ui
                .button("Export…")
                .on_hover_text("Write the measurement and profile to a CSV file")
                .clicked();
        });
    }
    app.edits.extend(edits);
    if copy && let Some(text) = super::csv::csv_text(app) {
        ui.ctx().copy_text(text);
        app.notice = Some(super::Notice::info(
            "Copied the probe's measurement and profile (CSV)",
        ));
    }
    if export {
        files::ask(app, FileAction::ExportCsv);
    }
}

/// The ends and the radius as numbers to drag.
fn ends_ui(doc: &Document, ui: &mut egui::Ui, edits: &mut Vec<Edit>) {
    let Some(probe) = &doc.state.scene.probe else {
        return;
    };
    let unit = doc.unit();
    let mut p = probe.clone();
    let s = doc.volume.spacing_um();
    let w = s[0].min(s[1]).min(s[2]).max(1e-9);
    let speed = 0.1 * w;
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
                .range(0.01 * w..=f64::MAX)
                .suffix(format!(" {unit}")),
        )
        .on_hover_text("The probe's radius as drawn in the volume");
        ui.end_row();
    });
    p.b_um = (b != p.a_um || p.b_um.is_some()).then_some(b);
    if p != *probe {
        edits.push(Edit::Probe(Some(p)));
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

/// The value of a channel at an end as text: a label by its number, a grey value, or
/// "outside".
fn value_text(kind: &str, v: Option<f64>) -> String {
    match (kind, v) {
        (_, None) => "outside".to_owned(),
        ("label", Some(0.0)) => "no label".to_owned(),
        ("label", Some(x)) => format!("label {x}"),
        (_, Some(x)) => format!("{x:.1}"),
    }
}

/// The probe's measurements (SPEC §3.6) and the profile plot.
fn measurement_ui(doc: &Document, m: &ProbeMeasurement, ui: &mut egui::Ui) {
    let unit = doc.unit();
    let fmt3 = |v: [f64; 3]| format!("{:.2}, {:.2}, {:.2}", v[0], v[1], v[2]);
    ui.label(egui::RichText::new("Measurement").strong());
    egui::Grid::new("measurement grid")
        .num_columns(3)
        .striped(true)
        .show(ui, |ui| {
            ui.label("");
            ui.label("a");
            ui.label("b");
            ui.end_row();
            ui.label(format!("Position ({unit})"));
            ui.label(fmt3(m.a_um));
            ui.label(fmt3(m.b_um));
            ui.end_row();
            ui.label("Voxel index")
                .on_hover_text("p / s − ½: voxel centres on whole numbers");
            ui.label(fmt3(m.a_index));
            ui.label(fmt3(m.b_index));
            ui.end_row();
            for c in &m.channels {
                ui.label(doc.channel_name(c.channel));
                ui.label(value_text(c.kind, c.value_at_a));
                ui.label(value_text(c.kind, c.value_at_b));
                ui.end_row();
            }
        });
    ui.label(format!("Length {:.2} {unit}", m.length_um));
    if m.profile_distance_um.len() >= 2 {
        profile_plot_ui(doc, m, ui);
    }
}

/// Every channel's raw-value profile from a to b, in the channel's colour, with axes in
/// units and the value under the pointer.
fn profile_plot_ui(doc: &Document, m: &ProbeMeasurement, ui: &mut egui::Ui) {
    let unit = doc.unit().to_owned();
    let hover_unit = unit.clone();
    Plot::new("probe profile")
        .height(PROFILE_HEIGHT)
        .x_axis_label(format!("Distance from a ({unit})"))
        .y_axis_label("Raw value")
        .legend(Legend::default())
        .allow_scroll(false)
        .label_formatter(move |pos| match pos {
            HoverPosition::NearDataPoint {
                plot_name,
                position,
                ..
            } => Some(format!(
                "{plot_name}\n{:.2} {hover_unit}: {:.1}",
                position.x, position.y
            )),
            HoverPosition::Elsewhere { position } => {
                Some(format!("{:.2} {hover_unit}: {:.1}", position.x, position.y))
            }
        })
        .show(ui, |plot| {
            for c in &m.channels {
                let name = doc.channel_name(c.channel);
                let color = channel_color(doc, c.channel);
                // Runs of samples inside the box become lines.
                let mut run: Vec<[f64; 2]> = Vec::new();
                let mut flush = |run: &mut Vec<[f64; 2]>| {
                    if !run.is_empty() {
                        let points = PlotPoints::from(std::mem::take(run));
                        plot.line(Line::new(name.clone(), points).color(color).width(1.5));
                    }
                };
                for (d, v) in m.profile_distance_um.iter().zip(&c.profile) {
                    match v {
                        Some(v) => run.push([*d, *v]),
                        None => flush(&mut run),
                    }
                }
                flush(&mut run);
            }
        });
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn labels_are_named_by_their_number() {
        assert_eq!(value_text("label", Some(7.0)), "label 7");
        assert_eq!(value_text("label", Some(0.0)), "no label");
        assert_eq!(value_text("grey", Some(1234.56)), "1234.6");
        assert_eq!(value_text("grey", None), "outside");
    }
}
