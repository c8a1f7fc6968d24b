//! The picture: the texture fitted into the central panel, what the mouse does on it, and the
//! overlays drawn over it (not part of saved images): the probe's handles, the bounding box,
//! the axes and the scale bar.
//!
//! A click while placing the probe puts the end at the depth the picture shows under the
//! cursor ([`crate::render::Renderer::pick_depth`]: where half of the pixel's light has been
//! emitted along its ray), picked on the renderer of the picture shown.

use super::edits::Edit;
use super::logic::render_size_px;
use super::settings::Overlays;
use super::{ClickTool, Document, Notice, ProbeEnd, SfpApp};
use crate::scene::ViewGeometry;
use egui::{Color32, PointerButton, Pos2, Rect, Sense, Stroke, Vec2};
use glam::DVec3;

/// Degrees of rotation per point of drag.
const DEG_PER_POINT: f64 = 0.4;

/// Zoom factor per point of scroll: `exp(ZOOM_PER_POINT · scroll)`.
const ZOOM_PER_POINT: f64 = 0.002;

/// A press within this many points of an end's handle grabs the end.
pub const HANDLE_GRAB_POINTS: f32 = 10.0;

/// The probe's colour on the overlay.
const PROBE_COLOR: Color32 = Color32::from_rgb(255, 210, 0);

/// Where the picture is on screen and how its pixels map to points.
#[derive(Clone, Copy, Debug)]
pub struct ImageMap {
    /// The fitted image, points.
    pub rect: Rect,
    /// Render pixels per point.
    pub px_per_point: f64,
    /// One render pixel per physical pixel, at whole physical pixels.
    pub one_to_one: bool,
}

impl ImageMap {
    /// The screen point of a continuous render-pixel position.
    pub fn to_screen(&self, (x_px, y_px): (f64, f64)) -> Pos2 {
        self.rect.min
            + Vec2::new(
                (x_px / self.px_per_point) as f32,
                (y_px / self.px_per_point) as f32,
            )
    }

    /// The continuous render-pixel position of a screen point.
    pub fn to_pixel(&self, p: Pos2) -> (f64, f64) {
        let d = p - self.rect.min;
        (
            f64::from(d.x) * self.px_per_point,
            f64::from(d.y) * self.px_per_point,
        )
    }
}

/// Where `camera`'s image of `width × height` render pixels sits in `panel` on a screen of
/// `ppp` physical pixels per point: centred, its aspect kept; one render pixel per physical
/// pixel (at whole pixels) when it fits, as the render that follows the panel does (within
/// the half pixel of its rounding), else scaled down to fit. Never magnified: a fixed-size
/// picture smaller than the panel is shown at its own pixels, not blurred up.
pub fn image_map(panel: Rect, width: u32, height: u32, ppp: f32) -> ImageMap {
    let ppp = if ppp.is_finite() && ppp > 0.0 {
        ppp
    } else {
        1.0
    };
    let (tw, th) = (width.max(1) as f32, height.max(1) as f32);
    let fits = tw <= panel.width() * ppp + 0.5 && th <= panel.height() * ppp + 0.5;
    if fits {
        let size = Vec2::new(tw, th) / ppp;
        let min = ((panel.center() - size * 0.5) * ppp).round() / ppp;
        return ImageMap {
            rect: Rect::from_min_size(min, size),
            px_per_point: f64::from(ppp),
            one_to_one: true,
        };
    }
    let scale = (panel.width() / tw).min(panel.height() / th).max(1e-6);
    let rect = Rect::from_center_size(panel.center(), Vec2::new(tw, th) * scale);
    ImageMap {
        rect,
        px_per_point: 1.0 / f64::from(scale),
        one_to_one: false,
    }
}

/// The parts of `panel` around `picture` (inside it): the strips left and right of it, above
/// and below it; empty ones left out.
fn margins(panel: Rect, picture: Rect) -> impl Iterator<Item = Rect> {
    let p = picture.intersect(panel);
    [
        Rect::from_min_max(panel.min, Pos2::new(p.min.x, panel.max.y)),
        Rect::from_min_max(Pos2::new(p.max.x, panel.min.y), panel.max),
        Rect::from_min_max(Pos2::new(p.min.x, panel.min.y), Pos2::new(p.max.x, p.min.y)),
        Rect::from_min_max(Pos2::new(p.min.x, p.max.y), Pos2::new(p.max.x, panel.max.y)),
    ]
    .into_iter()
    .filter(|r| r.width() > 0.0 && r.height() > 0.0)
}

/// The screen positions of the probe's ends on `map` (b absent for a point probe).
pub fn probe_handles(doc: &Document, map: &ImageMap) -> Option<(Pos2, Option<Pos2>)> {
    let probe = doc.state.scene.probe.as_ref()?;
    let geometry = ViewGeometry::new(&doc.state.scene.camera, doc.volume.extent_um());
    let centre_um = DVec3::from(doc.volume.extent_um()) * 0.5;
    let screen = |p_um: DVec3| map.to_screen(geometry.project(p_um - centre_um));
    Some((screen(probe.a_um), probe.b_um.map(screen)))
}

/// The end whose handle is within [`HANDLE_GRAB_POINTS`] of `pos` (the nearer one).
pub fn handle_at(doc: &Document, map: &ImageMap, pos: Pos2) -> Option<ProbeEnd> {
    let (a, b) = probe_handles(doc, map)?;
    let mut best = None;
    for (end, p) in [(ProbeEnd::A, Some(a)), (ProbeEnd::B, b)] {
        let Some(p) = p else { continue };
        let d = p.distance(pos);
        if d <= HANDLE_GRAB_POINTS && best.is_none_or(|(_, bd)| d < bd) {
            best = Some((end, d));
        }
    }
    best.map(|(end, _)| end)
}

/// The image: shows the texture, follows the panel size and turns the mouse into edits.
pub fn image_ui(app: &mut SfpApp, ui: &mut egui::Ui) {
    let available = ui.available_size();
    let (rect, response) = ui.allocate_exact_size(available, Sense::click_and_drag());
    let Some(doc) = &app.doc else {
        ui.painter().rect_filled(rect, 0.0, Color32::BLACK);
        ui.put(
            rect,
            egui::Label::new(if app.is_loading() {
                "Loading…"
            } else {
                "Open a TIFF file or folder (File > Open…), or drop one here"
            }),
        );
        return;
    };
    // The render follows the panel in physical pixels, unless a scene file fixed its size.
    let camera = doc.state.scene.camera;
    if app.fixed_size.is_none() {
        let ppp = ui.ctx().pixels_per_point();
        let (w, h) = render_size_px([rect.width() * ppp, rect.height() * ppp]);
        if (w, h) != (camera.width, camera.height) {
            app.edits.push(Edit::Resize {
                width_px: w,
                height_px: h,
            });
        }
    }
    let map = image_map(
        rect,
        camera.width,
        camera.height,
        ui.ctx().pixels_per_point(),
    );
    app.picture = Some(map);
    app.texture.set_one_to_one(map.one_to_one);
    if let Some(texture) = app.texture.handle() {
        // Black only around the picture: a software GL pays for every pixel painted.
        for margin in margins(rect, map.rect) {
            ui.painter().rect_filled(margin, 0.0, Color32::BLACK);
        }
        let uv = Rect::from_min_max(Pos2::ZERO, Pos2::new(1.0, 1.0));
        ui.painter()
            .image(texture.id(), map.rect, uv, Color32::WHITE);
    } else {
        ui.painter().rect_filled(rect, 0.0, Color32::BLACK);
    }
    let painter = ui.painter_at(rect);
    overlays(doc, &map, app.settings.overlays, &painter);
    probe_overlay(doc, &map, &painter);
    mouse(app, ui, &response, &map);
    hint(app, ui, rect);
}

/// Turns drags, clicks and the wheel into edits.
fn mouse(app: &mut SfpApp, ui: &egui::Ui, response: &egui::Response, map: &ImageMap) {
    let Some(doc) = &app.doc else {
        return;
    };
    let shift = ui.input(|i| i.modifiers.shift);
    let delta = response.drag_delta();
    let px_per_point = map.px_per_point;
    if response.drag_started_by(PointerButton::Primary) {
        let origin = ui.input(|i| i.pointer.press_origin());
        app.dragging_end = origin
            .and_then(|p| handle_at(doc, map, p))
            .map(|end| (end, shift));
    }
    if response.dragged_by(PointerButton::Primary) && delta != Vec2::ZERO {
        let (dx, dy) = (
            f64::from(delta.x) * px_per_point,
            f64::from(delta.y) * px_per_point,
        );
        let edit = match app.dragging_end {
            Some((end, in_depth)) if in_depth || shift => {
                Edit::MoveProbeEndInDepth { end, d_px: dy }
            }
            Some((end, _)) => Edit::MoveProbeEnd {
                end,
                dx_px: dx,
                dy_px: dy,
            },
            None => Edit::Rotate {
                dyaw_deg: f64::from(delta.x) * DEG_PER_POINT,
                dpitch_deg: -f64::from(delta.y) * DEG_PER_POINT,
            },
        };
        app.edits.push(edit);
    }
    if response.drag_stopped() {
        app.dragging_end = None;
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
            let over = response.hover_pos().and_then(|p| handle_at(doc, map, p));
            app.edits.push(match over {
                // Wheel up brings the end towards the viewer.
                Some(end) => Edit::MoveProbeEndInDepth {
                    end,
                    d_px: -f64::from(scroll) * px_per_point * 0.25,
                },
                None => Edit::Zoom {
                    factor: (f64::from(scroll) * ZOOM_PER_POINT).exp(),
                },
            });
        }
    }
    match app.tool {
        ClickTool::PlaceProbe(end) => {
            if response.clicked_by(PointerButton::Primary)
                && let Some(pos) = response.interact_pointer_pos()
            {
                place(app, end, map, pos);
            }
        }
        ClickTool::Navigate => {
            if response.double_clicked() {
                app.edits.push(Edit::ResetView);
            } else if app.labels.is_some()
                && response.clicked_by(PointerButton::Primary)
                && let Some(pos) = response.interact_pointer_pos()
            {
                pick_label(app, map, pos);
            }
        }
    }
}

/// Places probe end `end` at the depth the picture shows at screen point `pos`.
fn place(app: &mut SfpApp, end: ProbeEnd, map: &ImageMap, pos: Pos2) {
    match picked_point(app, map, pos) {
        Some(pos_um) => {
            app.edits.push(Edit::PlaceProbeEnd { end, pos_um });
            app.tool = match end {
                ProbeEnd::A => ClickTool::PlaceProbe(ProbeEnd::B),
                ProbeEnd::B => ClickTool::Navigate,
            };
            app.notice = None;
        }
        None => {
            app.notice = Some(Notice::info(
                "Nothing under the cursor: the picture shows no volume there; click on the specimen",
            ));
        }
    }
}

/// Selects the label the picture shows at screen point `pos` (the label at the picked depth).
fn pick_label(app: &mut SfpApp, map: &ImageMap, pos: Pos2) {
    let Some(pos_um) = picked_point(app, map, pos) else {
        app.notice = Some(Notice::info("Nothing under the cursor: no label picked"));
        return;
    };
    let label = app
        .doc
        .as_ref()
        .and_then(|doc| super::labels_ui::label_at(doc, pos_um));
    app.selected_label = label;
    app.notice = Some(Notice::info(match label {
        Some(v) => format!("Picked label {v}"),
        None => "No label where the picture shows the click".to_owned(),
    }));
}

/// The point the picture shows at screen point `pos` ([`crate::render::Renderer::pick_depth`]
/// on the renderer of the picture shown).
fn picked_point(app: &SfpApp, map: &ImageMap, pos: Pos2) -> Option<DVec3> {
    let renderer = app.worker.renderer()?;
    // The texture drawn over `map.rect` is the renderer's picture: map onto its pixels.
    let (w, h) = renderer.size();
    let d = pos - map.rect.min;
    let x = f64::from(d.x / map.rect.width().max(1e-6)) * f64::from(w);
    let y = f64::from(d.y / map.rect.height().max(1e-6)) * f64::from(h);
    renderer.pick_depth(x, y).map(|p| p.pos_um)
}

/// How to use the mouse, small, in the corner; what a click does now.
fn hint(app: &SfpApp, ui: &egui::Ui, rect: Rect) {
    let text = match app.tool {
        ClickTool::PlaceProbe(ProbeEnd::A) => {
            "Click on the specimen to place end a of the probe · Esc stops".to_owned()
        }
        ClickTool::PlaceProbe(ProbeEnd::B) => {
            "Click to place end b · Esc keeps the point probe".to_owned()
        }
        ClickTool::Navigate => "Drag to rotate · right-drag to pan · wheel to zoom · drag a probe end to move it, shift-drag in depth · double-click resets · F1 help".to_owned(),
    };
    ui.painter().text(
        rect.left_bottom() + Vec2::new(6.0, -4.0),
        egui::Align2::LEFT_BOTTOM,
        text,
        egui::FontId::proportional(11.0),
        Color32::from_gray(170),
    );
}

/// The probe's segment and its handles: a hollow circle at a, a filled one at b, lettered.
fn probe_overlay(doc: &Document, map: &ImageMap, painter: &egui::Painter) {
    let Some((a, b)) = probe_handles(doc, map) else {
        return;
    };
    let stroke = Stroke::new(1.5, PROBE_COLOR);
    let font = egui::FontId::proportional(12.0);
    if let Some(b) = b {
        painter.line_segment([a, b], Stroke::new(1.0, PROBE_COLOR.gamma_multiply(0.6)));
        painter.circle_filled(b, 4.5, PROBE_COLOR);
        painter.text(
            b + Vec2::new(7.0, -7.0),
            egui::Align2::LEFT_BOTTOM,
            "b",
            font.clone(),
            PROBE_COLOR,
        );
    }
    painter.circle_stroke(a, 5.5, stroke);
    painter.text(
        a + Vec2::new(7.0, -7.0),
        egui::Align2::LEFT_BOTTOM,
        "a",
        font,
        PROBE_COLOR,
    );
}

/// The bounding box, the axes and the scale bar, as `overlays` says.
fn overlays(doc: &Document, map: &ImageMap, overlays: Overlays, painter: &egui::Painter) {
    let extent = DVec3::from(doc.volume.extent_um());
    let geometry = ViewGeometry::new(&doc.state.scene.camera, doc.volume.extent_um());
    let screen = |p_um: DVec3| map.to_screen(geometry.project(p_um - extent * 0.5));
    if overlays.bounding_box {
        let stroke = Stroke::new(1.0, Color32::from_white_alpha(90));
        for (from, to) in box_edges(extent) {
            painter.line_segment([screen(from), screen(to)], stroke);
        }
    }
    if overlays.axes {
        let length = extent.min_element().max(1e-9) * 0.5;
        let axes = [
            (DVec3::X, "x", Color32::from_rgb(230, 80, 80)),
            (DVec3::Y, "y", Color32::from_rgb(90, 200, 90)),
            (DVec3::Z, "z", Color32::from_rgb(90, 140, 255)),
        ];
        let origin = screen(DVec3::ZERO);
        for (axis, name, color) in axes {
            let tip = screen(axis * length);
            painter.arrow(origin, tip - origin, Stroke::new(2.0, color));
            painter.text(
                tip,
                egui::Align2::CENTER_CENTER,
                name,
                egui::FontId::proportional(13.0),
                color,
            );
        }
    }
    if overlays.scale_bar {
        let unit = if doc.volume.voxel_size_um.is_some() {
            "µm"
        } else {
            "pixels"
        };
        let um_per_point = geometry.pixel_um * map.px_per_point;
        let length_um = nice_length(um_per_point * 120.0);
        let points = (length_um / um_per_point) as f32;
        let right = map.rect.right_bottom() + Vec2::new(-16.0, -26.0);
        let left = right - Vec2::new(points, 0.0);
        painter.line_segment([left, right], Stroke::new(3.0, Color32::WHITE));
        painter.text(
            Pos2::new((left.x + right.x) / 2.0, right.y - 4.0),
            egui::Align2::CENTER_BOTTOM,
            format!("{} {unit}", format_length(length_um)),
            egui::FontId::proportional(13.0),
            Color32::WHITE,
        );
    }
}

/// The twelve edges of the box `[0, extent]`.
fn box_edges(extent: DVec3) -> Vec<(DVec3, DVec3)> {
    let corner = |c: usize| {
        DVec3::new(
            if c & 1 == 0 { 0.0 } else { extent.x },
            if c & 2 == 0 { 0.0 } else { extent.y },
            if c & 4 == 0 { 0.0 } else { extent.z },
        )
    };
    let mut edges = Vec::with_capacity(12);
    for c in 0..8 {
        for bit in [1, 2, 4] {
            if c & bit == 0 {
                edges.push((corner(c), corner(c | bit)));
            }
        }
    }
    edges
}

/// The largest 1, 2 or 5 × 10^k not above `at_most` (a scale bar's length).
pub fn nice_length(at_most: f64) -> f64 {
    if !(at_most.is_finite() && at_most > 0.0) {
        return 1.0;
    }
    let decade = 10f64.powf(at_most.log10().floor());
    [5.0, 2.0, 1.0]
        .into_iter()
        .map(|m| m * decade)
        .find(|&l| l <= at_most * (1.0 + 1e-12))
        .unwrap_or(decade)
}

/// A scale-bar length as text: no trailing zeros ("0.5", "20").
fn format_length(x: f64) -> String {
    let s = format!("{x:.6}");
    s.trim_end_matches('0').trim_end_matches('.').to_owned()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn scale_bar_lengths_are_round() {
        assert_eq!(nice_length(7.3), 5.0);
        assert_eq!(nice_length(20.0), 20.0);
        assert_eq!(nice_length(0.31), 0.2);
        assert_eq!(nice_length(150.0), 100.0);
        assert_eq!(format_length(0.2), "0.2");
        assert_eq!(format_length(100.0), "100");
    }

    #[test]
    fn the_box_has_twelve_edges_of_its_sides() {
        let e = box_edges(DVec3::new(1.0, 2.0, 3.0));
        assert_eq!(e.len(), 12);
        let total: f64 = e.iter().map(|(a, b)| (*b - *a).length()).sum();
        assert!((total - 4.0 * 6.0).abs() < 1e-12);
    }

    #[test]
    fn the_image_map_round_trips_and_fits() {
        let panel = Rect::from_min_size(Pos2::new(100.0, 20.0), Vec2::new(400.0, 300.0));
        let map = image_map(panel, 800, 300, 1.0);
        assert!((map.rect.width() - 400.0).abs() < 1e-3);
        assert!((map.px_per_point - 2.0).abs() < 1e-9);
        assert!(!map.one_to_one);
        let p = map.to_screen((123.0, 45.0));
        let (x, y) = map.to_pixel(p);
        assert!((x - 123.0).abs() < 1e-3 && (y - 45.0).abs() < 1e-3);
    }

    #[test]
    fn a_picture_that_fits_is_shown_at_its_own_pixels_on_whole_pixels() {
        let panel = Rect::from_min_size(Pos2::new(100.25, 20.0), Vec2::new(400.5, 301.0));
        for ppp in [1.0f32, 1.5, 2.0] {
            // The render that follows the panel (its physical size rounded), and a smaller
            // fixed-size picture: neither is scaled, and each sits on whole physical pixels.
            let follow = ((400.5 * ppp).round() as u32, (301.0 * ppp).round() as u32);
            for (w, h) in [follow, (123, 77)] {
                let map = image_map(panel, w, h, ppp);
                assert!(map.one_to_one, "{w}×{h} at {ppp}");
                assert!((map.px_per_point - f64::from(ppp)).abs() < 1e-12);
                assert!((map.rect.width() * ppp - w as f32).abs() < 1e-3);
                let min = map.rect.min.to_vec2() * ppp;
                assert!((min - min.round()).length() < 1e-3, "{min:?}");
                assert!((map.rect.center() - panel.center()).length() <= 1.0 / ppp);
            }
        }
        // One pixel more than the panel holds: scaled down.
        assert!(!image_map(panel, 402, 100, 1.0).one_to_one);
    }
}
