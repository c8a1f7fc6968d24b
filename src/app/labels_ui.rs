//! The label table: one row per label of the label channel (its number, voxel count, volume
//! in µm³, colour, visibility and opacity — the material's absorption), the label picked by a
//! click on the picture selected, and hide all / show all / show only the selected one.

use super::edits::Edit;
use super::{Document, SfpApp};
use crate::scene::Absorb;
use crate::scene::MaterialStyle;
use crate::scene::defaults::default_label_material;
use crate::scene::material::{label_counts, label_of};
use crate::volume::Volume;

/// Height of one row of the table, points.
const ROW_HEIGHT: f32 = 22.0;

/// Most rows shown at once (the table scrolls).
const VISIBLE_ROWS: f32 = 8.0;

/// The labels of one channel and how many voxels each has.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct LabelTable {
    /// The file channel.
    pub channel: usize,
    /// `(label, voxels)`, ascending by label, label 0 (empty) left out.
    pub rows: Vec<(i64, u64)>,
}

/// Counts the voxels of every non-zero label of `channel` (SPEC §1: values round to the
/// nearest integer, NaN is empty).
pub fn count_labels(volume: &Volume, channel: usize) -> LabelTable {
    LabelTable {
        channel,
        rows: label_counts(volume, channel).into_iter().collect(),
    }
}

/// The material label `value` (of `voxels` voxels) is shown with: the scene's, or the
/// default.
pub fn label_material(doc: &Document, value: i64, voxels: u64) -> MaterialStyle {
    doc.state
        .scene
        .labels
        .as_ref()
        .and_then(|l| l.materials.get(&value).cloned())
        .unwrap_or_else(|| default_label_material(&doc.volume, value, voxels))
}

/// Keeps the app's label table in step with the scene's label channel.
pub fn update(app: &mut SfpApp) {
    let channel = app
        .doc
        .as_ref()
        .and_then(|d| d.state.scene.labels.as_ref().map(|l| l.channel));
    let fresh = app.labels.as_ref().map(|t| t.channel) == channel;
    if fresh {
        return;
    }
    app.selected_label = None;
    app.labels = match (channel, &app.doc) {
        (Some(c), Some(doc)) => Some(count_labels(&doc.volume, c)),
        _ => None,
    };
}

/// The label seen at a point of the volume (µm), if any (not 0).
pub fn label_at(doc: &Document, pos_um: glam::DVec3) -> Option<i64> {
    let channel = doc.state.scene.labels.as_ref()?.channel;
    crate::probe::measure::raw_value_at(&doc.volume, channel, pos_um, true)
        .map(label_of)
        .filter(|&v| v != 0)
}

/// The label section: the buttons and the table.
pub fn labels_ui(app: &mut SfpApp, ui: &mut egui::Ui) {
    let (Some(doc), Some(table)) = (&app.doc, &app.labels) else {
        return;
    };
    ui.heading(format!("Labels ({})", table.rows.len()));
    let mut edits = Vec::new();
    let mut selected = app.selected_label;
    let all: Vec<i64> = table.rows.iter().map(|r| r.0).collect();
    ui.horizontal(|ui| {
        if ui
            .button("Hide all")
            .on_hover_text("Hide every label")
            .clicked()
        {
            edits.push(Edit::LabelsVisible(
                all.iter().map(|&v| (v, false)).collect(),
            ));
        }
        if ui
            .button("Show all")
            .on_hover_text("Show every label")
            .clicked()
        {
            edits.push(Edit::LabelsVisible(
                all.iter().map(|&v| (v, true)).collect(),
            ));
        }
        if ui
            .add_enabled(selected.is_some(), egui::Button::new("Show only selected"))
            .on_hover_text("Hide every label but the selected one (click a label on the picture)")
            .clicked()
        {
            edits.push(Edit::LabelsVisible(
                all.iter().map(|&v| (v, Some(v) == selected)).collect(),
            ));
        }
    });
    let [sx, sy, sz] = doc.volume.spacing_um();
    let voxel_um3 = sx * sy * sz;
    let unit3 = if doc.volume.voxel_size_um.is_some() {
        "µm³"
    } else {
        "pixels³"
    };
    ui.horizontal(|ui| {
        for (text, width) in [("Label", 54.0), ("Voxels", 64.0), (unit3, 70.0)] {
            ui.add_sized(
                [width, ROW_HEIGHT],
                egui::Label::new(egui::RichText::new(text).strong()),
            );
        }
        ui.label(egui::RichText::new("Colour, shown, opacity").strong());
    });
    egui::ScrollArea::vertical()
        .id_salt("label table")
        .max_height(ROW_HEIGHT * VISIBLE_ROWS)
        .show_rows(ui, ROW_HEIGHT, table.rows.len(), |ui, range| {
            for &(value, voxels) in &table.rows[range] {
                let style = label_material(doc, value, voxels);
                let mut s = style.clone();
                ui.push_id(("label row", value), |ui| {
                    ui.horizontal(|ui| {
                        if ui
                            .add_sized(
                                [54.0, ROW_HEIGHT],
                                egui::Button::selectable(selected == Some(value), value.to_string()),
                            )
                            .on_hover_text("Select this label")
                            .clicked()
                        {
                            selected = Some(value);
                        }
                        ui.add_sized([64.0, ROW_HEIGHT], egui::Label::new(voxels.to_string()));
                        ui.add_sized(
                            [70.0, ROW_HEIGHT],
                            egui::Label::new(format!("{:.2}", voxels as f64 * voxel_um3)),
                        );
                        let mut rgb = s.color.map(|c| c as f32);
                        if ui
                            .color_edit_button_rgb(&mut rgb)
                            .on_hover_text("The label's colour")
                            .changed()
                        {
                            s.color = rgb.map(f64::from);
                        }
                        ui.checkbox(&mut s.visible, "")
                            .on_hover_text("Show or hide this label");
                        let mut absorb = match &s.absorb_em {
                            Absorb::Scalar(a) => *a,
                            Absorb::PerMaterial(v) => v.iter().copied().fold(0.0, f64::max),
                        };
                        if ui
                            .add(
                                egui::DragValue::new(&mut absorb)
                                    .speed(0.001)
                                    .range(0.0..=10.0)
                                    .max_decimals(3),
                            )
                            .on_hover_text(
                                "Opacity: how much the label absorbs, /µm (excitation and emission)",
                            )
                            .changed()
                        {
                            s.absorb_ex = Absorb::Scalar(absorb);
                            s.absorb_em = Absorb::Scalar(absorb);
                        }
                    });
                });
                if s != style {
                    edits.push(Edit::LabelMaterial { value, style: s });
                }
            }
        });
    if let Some(v) = selected {
        let voxels = table.rows.iter().find(|r| r.0 == v).map_or(0, |r| r.1);
        ui.label(format!(
            "Selected: label {v}, {voxels} voxels, {:.2} {unit3}",
            voxels as f64 * voxel_um3
        ));
    }
    app.selected_label = selected;
    app.edits.extend(edits);
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::volume::{Channel, ChannelData, ChannelKind, SourceInfo};

    #[test]
    fn labels_are_counted_without_the_empty_one() {
        let v = Volume {
            dims: [4, 2, 1],
            voxel_size_um: None,
            channels: vec![Channel {
                name: None,
                kind: ChannelKind::Label,
                data: ChannelData::U16(vec![0, 3, 3, 7, 0, 3, 7, 7]),
            }],
            source: SourceInfo::generated(),
        };
        let t = count_labels(&v, 0);
        assert_eq!(t.rows, vec![(3, 3), (7, 3)]);
    }
}
