//! The histogram drawn under each channel's window: the channel's raw values (log counts)
//! with the window's low and high ends as handles to drag.

use crate::scene::window::histogram;
use crate::volume::ChannelData;
use egui::{Color32, CursorIcon, Pos2, Rect, Sense, Stroke, Vec2};

/// Bins of the drawn histogram.
pub const DISPLAY_BINS: usize = 128;

/// Height of the histogram, points.
const HEIGHT: f32 = 44.0;

/// Half width of a handle's grab area, points.
const GRAB: f32 = 5.0;

/// A channel's histogram in [`DISPLAY_BINS`] equal bins over its finite range.
#[derive(Clone, Debug, PartialEq)]
pub struct DisplayHistogram {
    /// Smallest finite value.
    pub min: f64,
    /// Largest finite value.
    pub max: f64,
    /// Counts per bin; bin `b` covers `[min + b·w, min + (b+1)·w)`, `w = (max − min)/bins`.
    pub counts: Vec<u64>,
}

/// The histogram of `data` to draw (`None` without finite values).
pub fn display_histogram(data: &ChannelData) -> Option<DisplayHistogram> {
    let h = histogram(data)?;
    let span = (h.max - h.min).max(f64::MIN_POSITIVE);
    let mut counts = vec![0u64; DISPLAY_BINS];
    for (bin, &count) in h.counts.iter().enumerate() {
        let v = h.bin_value(bin);
        let b = (((v - h.min) / span) * DISPLAY_BINS as f64).floor() as usize;
        counts[b.min(DISPLAY_BINS - 1)] += count;
    }
    Some(DisplayHistogram {
        min: h.min,
        max: h.max,
        counts,
    })
}

/// Draws `hist` with `window`'s ends as draggable handles; returns the new window when a
/// handle was dragged (`lo < hi` kept).
pub fn window_ui(
    ui: &mut egui::Ui,
    hist: &DisplayHistogram,
    window: [f64; 2],
    color: Color32,
) -> Option<[f64; 2]> {
    let width = ui.available_width().max(60.0);
    let (rect, _) = ui.allocate_exact_size(Vec2::new(width, HEIGHT), Sense::hover());
    let painter = ui.painter_at(rect);
    painter.rect_filled(rect, 2.0, ui.visuals().extreme_bg_color);
    let span = (hist.max - hist.min).max(f64::MIN_POSITIVE);
    let x_of =
        |v: f64| rect.left() + (((v - hist.min) / span).clamp(0.0, 1.0) as f32) * rect.width();
    // The window's range, shaded in the channel's colour.
    let (x_lo, x_hi) = (x_of(window[0]), x_of(window[1]));
    painter.rect_filled(
        Rect::from_x_y_ranges(x_lo..=x_hi.max(x_lo + 1.0), rect.y_range()),
        0.0,
        color.gamma_multiply(0.18),
    );
    // Bars, log counts: one mesh of plain quads. Side by side, they need no anti-aliased
    // edges, and a software GL sets up a fifth of the triangles of a rectangle shape each
    // (two for its fill, eight for its feathered outline).
    let peak = hist.counts.iter().copied().max().unwrap_or(1).max(1) as f64;
    let bar_w = rect.width() / hist.counts.len() as f32;
    let mut bars = egui::Mesh::default();
    for (b, &count) in hist.counts.iter().enumerate() {
        if count == 0 {
            continue;
        }
        let h = ((count as f64).ln_1p() / peak.ln_1p()) as f32 * (rect.height() - 2.0);
        let x = rect.left() + b as f32 * bar_w;
        bars.add_colored_rect(
            Rect::from_min_max(
                Pos2::new(x, rect.bottom() - h),
                Pos2::new(x + bar_w, rect.bottom()),
            ),
            Color32::from_gray(150),
        );
    }
    painter.add(egui::Shape::mesh(bars));
    // The handles.
    let mut new = window;
    let raw_per_point = span / f64::from(rect.width().max(1.0));
    for (end, x) in [(0, x_lo), (1, x_hi)] {
        let grab = Rect::from_x_y_ranges(x - GRAB..=x + GRAB, rect.y_range());
        let id = ui.scope_id().with(("window handle", end));
        let response = ui
            .interact(grab, id, Sense::drag())
            .on_hover_cursor(CursorIcon::ResizeHorizontal)
            .on_hover_text(if end == 0 {
                "Drag the window's low end (density 0 below it)"
            } else {
                "Drag the window's high end (density 1 above it)"
            });
        let active = response.dragged() || response.hovered();
        painter.line_segment(
            [Pos2::new(x, rect.top()), Pos2::new(x, rect.bottom())],
            Stroke::new(if active { 3.0 } else { 2.0 }, color),
        );
        if response.dragged() {
            new[end] += f64::from(response.drag_delta().x) * raw_per_point;
        }
    }
    if new == window {
        return None;
    }
    // Keep lo below hi by at least a bin's worth.
    let gap = (span / DISPLAY_BINS as f64).max(1e-9);
    if new[0] != window[0] {
        new[0] = new[0].min(new[1] - gap);
    } else {
        new[1] = new[1].max(new[0] + gap);
    }
    Some(new)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_display_histogram_keeps_every_value() {
        let data = ChannelData::U16((0..10_000).map(|i| (i % 1000) as u16 + 50).collect());
        let h = display_histogram(&data).expect("values");
        assert_eq!((h.min, h.max), (50.0, 1049.0));
        assert_eq!(h.counts.len(), DISPLAY_BINS);
        assert_eq!(h.counts.iter().sum::<u64>(), 10_000);
        // Uniform data: every bin holds about 1/128 of the values.
        let expected = 10_000.0 / DISPLAY_BINS as f64;
        assert!(
            h.counts
                .iter()
                .all(|&c| (c as f64 - expected).abs() <= 0.2 * expected),
            "{:?}",
            h.counts
        );
        assert!(display_histogram(&ChannelData::F32(vec![f32::NAN; 4])).is_none());
    }
}
