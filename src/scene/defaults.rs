//! The program's documented defaults for every scene key (SPEC §7: "absent keys take the
//! defaults the program documents"): what [`default_scene`] gives a volume, the sections a
//! file opens with `{}` ([`default_table`], [`default_probe`]), and the text `sfpview render
//! --help` shows users ([`SCENE_DEFAULTS_HELP`]). Windows come from each channel's histogram
//! (`window`), scatter and absorption from its density (`optics`).

use super::material::label_counts;
use super::optics::{Optics, density_stats, grey_optics, label_optics};
use super::window::default_window;
use super::{Absorb, Camera, ChannelStyle, LabelStyle, Light, MaterialStyle, Probe, Scene, Table};
use crate::volume::{ChannelKind, Volume, stats::label_candidates};
use glam::DVec3;
use std::collections::BTreeMap;

/// Default light direction of travel before normalisation: from the upper left front
/// (travelling +x right, +y down, +z away from the viewer).
pub const DEFAULT_LIGHT_DIRECTION: [f64; 3] = [0.3, 0.5, 1.0];

/// Optical depth the fallback absorption ([`default_absorb_per_um`]) gives a dense region
/// (density 1) that spans [`DENSE_FRACTION`] of the box's characteristic length.
pub const FALLBACK_OPTICAL_DEPTH: f64 = 2.0;

/// The size of a "dense region" for the fallback absorption, as a fraction of the box's
/// characteristic length (the geometric mean of its extents).
pub const DENSE_FRACTION: f64 = 0.25;

/// The fallback scatter efficiency η as a multiple of the fallback absorption α.
pub const FALLBACK_SCATTER_PER_ABSORB: f64 = 2.0;

/// Default table gap as a fraction of the box depth `nz·sz`.
pub const DEFAULT_TABLE_GAP_FRACTION: f64 = 0.25;

/// Default probe radius as a multiple of the smallest voxel side `w = min(sx, sy, sz)`.
pub const DEFAULT_PROBE_RADIUS_VOXELS: f64 = 2.0;

/// The share of the shorter image side the box's `x`–`y` face spans at the default zoom.
pub const DEFAULT_FILL: f64 = 0.95;

/// An integer channel the label test accepts is shown as labels by default only with at
/// least this many distinct labels: one label is a mask, shown as a grey channel loses
/// nothing.
pub const MIN_DEFAULT_LABELS: usize = 2;

/// What `sfpview render --help` says about scene files and the defaults (SPEC §7).
pub const SCENE_DEFAULTS_HELP: &str = "\
Scene file (--scene FILE.json, SPEC §7): every key is optional; unknown keys and out-of-range
values are errors naming the key. Command-line options override the file. Absent keys take
these defaults:

  channels[i]      one entry per grey-value channel in file order (the label channel
                   skipped); an entry may give only some of its keys.
    window         [lo, hi] raw units, from the channel's histogram: lo = the background
                   level (the histogram's mode) + 3 noise sigmas, or, when the mode is the
                   lowest value (a background clipped at 0), the triangle threshold from the
                   mode to hi; hi = the 99.9 % quantile (NaN skipped).
                   Density = clamp((v - lo)/(hi - lo), 0, 1).
    color          colour-blind safe: one channel white; two magenta [1,0,1] and green
                   [0,1,0]; more: the Okabe-Ito palette (orange, sky blue, bluish green,
                   yellow, blue, vermillion, reddish purple).
    absorb_ex/em   alpha = min(1 / C, 0.2 / F) (1/um per unit density), the same number for
                   both, from the channel's density through its window: C = the largest of
                   its columns (density summed along z, um) over the x-y grid, so no column
                   is deeper than optical depth 1 (translucent: a structure's texture
                   shows, and its shadow); F = the largest, over the
                   other channels, of its column in front of their signal (averaged over
                   their density, um; channels the scene hides do not count), so no channel
                   puts more than optical depth 0.2 in front of another's signal (a
                   widefield channel around a confocal one is nearly transparent).
                   tau = alpha * C. A channel without density:
                   2 / (0.25 * Lc), Lc = the geometric mean of the box's extents (um). A
                   number, or a list with one entry per material.
    scatter        2 * alpha / (1 - exp(-2 * tau)) (1/um): the densest column, lit from the
                   front, reaches radiance 1 (at exposure 1 no column clips in front light).
    visible        true.
  labels           the volume's label channel: the first channel the file marks as labels,
                   else the first integer channel that looks like a label image
                   (piecewise constant, at most 4096 values) with at least 2 labels
                   (\"labels\": null treats every channel as grey). labels.channel: a 0-based
                   channel index of integer data.
    materials      {\"VALUE\": {color, scatter, absorb_ex, absorb_em, visible}}; every label
                   not listed gets its own: a distinct saturated colour (golden-angle hues,
                   saturation 0.85; a palette file's colour), absorption alpha = 2 / d with d
                   = (6 V / pi)^(1/3) the diameter of the sphere of its volume V (um^3), so
                   every label is as opaque across; scatter 2 * alpha (an opaque label lit along
                   the view shows its colour at radiance 1 - exp(-4) = 0.98 through its
                   diameter, at most 1 through any thickness).
  light            direction [0.3, 0.5, 1.0] normalised (from the upper left front: travelling
                   +x right, +y down, +z away from the viewer), intensity 1.
  camera           yaw 0, pitch 0 (degrees), zoom = 0.95 * D / max(X, Y) (D the box diagonal,
                   X, Y its extents: the box's x-y face spans 95 % of the shorter image side),
                   pan_x 0, pan_y 0 (pixels), width 512, height 512 (1..=16384).
  exposure         1.
  background       [0, 0, 0] (black).
  table            none. When given: gap = 0.25 * box depth (um), extent 1.5,
                   albedo [0.8, 0.8, 0.8] (or one number), mirror 0.
  probe            none. When given: a = the box centre (um), b absent (a point),
                   radius = 2 * min voxel side (um), color [1, 1, 1], scatter 1,
                   absorb_ex 0.1, absorb_em 0.1, visible true.

Positions are in um in volume coordinates (box corner at 0); a volume without a voxel size
uses pixels (1 x 1 x 1).";

/// The box's characteristic length `L_c = (X·Y·Z)^{1/3}` µm, the geometric mean of its
/// extents; `None` for an empty or non-finite box.
fn characteristic_length_um(extent_um: [f64; 3]) -> Option<f64> {
    let l_c = (extent_um[0] * extent_um[1] * extent_um[2]).cbrt();
    (l_c.is_finite() && l_c > 0.0).then_some(l_c)
}

/// The fallback absorption α (1/µm per unit density) for a box of `extent_um`, for a channel
/// without density to measure: `α = τ / (f · L_c)` with `τ` = [`FALLBACK_OPTICAL_DEPTH`],
/// `f` = [`DENSE_FRACTION`] and `L_c` the geometric mean of the extents, so a dense region
/// (density 1) a quarter of the box across has optical depth 2. An empty box gets 0.1.
pub fn default_absorb_per_um(extent_um: [f64; 3]) -> f64 {
    characteristic_length_um(extent_um)
        .map_or(0.1, |l_c| FALLBACK_OPTICAL_DEPTH / (DENSE_FRACTION * l_c))
}

/// The fallback optics of a box of `extent_um`: [`default_absorb_per_um`] and
/// [`FALLBACK_SCATTER_PER_ABSORB`] times that.
pub fn fallback_optics(extent_um: [f64; 3]) -> Optics {
    let absorb = default_absorb_per_um(extent_um);
    Optics {
        scatter: FALLBACK_SCATTER_PER_ABSORB * absorb,
        absorb,
    }
}

/// The default zoom for a box of `extent_um`: the box's `x`–`y` face (what the default view
/// along `z` shows) spans [`DEFAULT_FILL`] of the shorter image side. SPEC §4's pixel size
/// `p = D / (min(w, h) · zoom)` then makes `max(X, Y) = DEFAULT_FILL · min(w, h) · p`.
pub fn default_zoom(extent_um: [f64; 3]) -> f64 {
    let face_um = extent_um[0].max(extent_um[1]);
    let diagonal_um = DVec3::from(extent_um).length();
    let zoom = DEFAULT_FILL * diagonal_um / face_um;
    if zoom.is_finite() && zoom > 0.0 {
        zoom
    } else {
        1.0
    }
}

/// The default camera of `volume`: [`Camera::default`] (yaw = pitch = 0, no pan, 512 × 512)
/// at [`default_zoom`].
pub fn default_camera(volume: &Volume) -> Camera {
    Camera {
        zoom: default_zoom(volume.extent_um()),
        ..Camera::default()
    }
}

/// The colour-blind-safe Okabe–Ito palette (without black), for three or more channels.
const OKABE_ITO: [[f64; 3]; 7] = [
    [0.902, 0.624, 0.0],   // orange
    [0.337, 0.706, 0.914], // sky blue
    [0.0, 0.620, 0.451],   // bluish green
    [0.941, 0.894, 0.259], // yellow
    [0.0, 0.447, 0.698],   // blue
    [0.835, 0.369, 0.0],   // vermillion
    [0.800, 0.475, 0.655], // reddish purple
];

/// Default colour of grey channel `grey_index` of `grey_count`: one channel white, two
/// magenta and green (the colour-blind-safe pair), more the Okabe–Ito palette in turn.
pub fn default_channel_color(grey_index: usize, grey_count: usize) -> [f64; 3] {
    match grey_count {
        0 | 1 => [1.0, 1.0, 1.0],
        2 => {
            if grey_index == 0 {
                [1.0, 0.0, 1.0]
            } else {
                [0.0, 1.0, 0.0]
            }
        }
        _ => OKABE_ITO[grey_index % OKABE_ITO.len()],
    }
}

/// Default material of grey channel `grey_index` of `grey_count` with the optics `optics`
/// (from [`default_grey_optics`]): [`default_channel_color`], the optics' absorption for
/// excitation and emission (a scalar, so all materials share one light field) and scatter,
/// visible.
pub fn default_grey_material(
    grey_index: usize,
    grey_count: usize,
    optics: Optics,
) -> MaterialStyle {
    MaterialStyle {
        color: default_channel_color(grey_index, grey_count),
        scatter: optics.scatter,
        absorb_ex: Absorb::Scalar(optics.absorb),
        absorb_em: Absorb::Scalar(optics.absorb),
        visible: true,
    }
}

/// The default optics of the grey channels `grey` (file indices) of `volume` read through
/// `windows` (one per channel), of which those `shown` are visible: [`grey_optics`] of their
/// [`density_stats`], the box's [`fallback_optics`] for a channel without density.
pub fn default_grey_optics(
    volume: &Volume,
    grey: &[usize],
    windows: &[[f64; 2]],
    shown: &[bool],
) -> Vec<Optics> {
    let stats = density_stats(volume, grey, windows);
    grey_optics(&stats, shown, fallback_optics(volume.extent_um()))
}

/// A distinct saturated colour for label `value`: hue `frac(value · φ⁻¹)` (golden-ratio
/// steps, so neighbouring labels differ strongly), saturation 0.85, value 1.
pub fn default_label_color(value: i64) -> [f64; 3] {
    const GOLDEN: f64 = 0.618_033_988_749_894_9;
    let hue = (value as f64 * GOLDEN).rem_euclid(1.0);
    hsv_to_rgb(hue, 0.85, 1.0)
}

/// HSV (each 0..1) to RGB (0..1).
fn hsv_to_rgb(hue: f64, saturation: f64, value: f64) -> [f64; 3] {
    let h6 = hue * 6.0;
    let sector = h6.floor();
    let f = h6 - sector;
    let p = value * (1.0 - saturation);
    let q = value * (1.0 - saturation * f);
    let t = value * (1.0 - saturation * (1.0 - f));
    match sector as i64 {
        0 => [value, t, p],
        1 => [q, value, p],
        2 => [p, value, t],
        3 => [p, q, value],
        4 => [t, p, value],
        _ => [value, p, q],
    }
}

/// The default material of label `value` of `voxels` voxels in `volume`: the file's colour
/// for `value` where it gives one (a palette page's), else [`default_label_color`]; the
/// absorption and scatter of [`label_optics`] (the same optical depth across every label).
pub fn default_label_material(volume: &Volume, value: i64, voxels: u64) -> MaterialStyle {
    let s = volume.spacing_um();
    let optics = label_optics(voxels, s[0] * s[1] * s[2]);
    MaterialStyle {
        color: volume
            .source
            .stored
            .label_color(value)
            .unwrap_or_else(|| default_label_color(value)),
        scatter: optics.scatter,
        absorb_ex: Absorb::Scalar(optics.absorb),
        absorb_em: Absorb::Scalar(optics.absorb),
        visible: true,
    }
}

/// [`default_label_material`] of every label in `counts` (label → voxels).
pub fn default_label_materials(
    volume: &Volume,
    counts: &BTreeMap<i64, u64>,
) -> BTreeMap<i64, MaterialStyle> {
    counts
        .iter()
        .map(|(&value, &voxels)| (value, default_label_material(volume, value, voxels)))
        .collect()
}

/// [`default_label_material`] of label `value` of label channel `channel`, its voxels counted
/// (one pass over the channel: for a label a scene does not list yet).
pub fn default_label_material_in(volume: &Volume, channel: usize, value: i64) -> MaterialStyle {
    let voxels = label_counts(volume, channel)
        .get(&value)
        .copied()
        .unwrap_or(0);
    default_label_material(volume, value, voxels)
}

/// The label channel `channel` with the default material of every label it holds.
pub fn default_label_style(volume: &Volume, channel: usize) -> LabelStyle {
    LabelStyle {
        channel,
        materials: default_label_materials(volume, &label_counts(volume, channel)),
    }
}

/// The probe's default material (SPEC §3.6): white, scatter 1, `absorb_ex = absorb_em = 0.1`.
pub fn default_probe_material() -> MaterialStyle {
    MaterialStyle {
        color: [1.0, 1.0, 1.0],
        scatter: 1.0,
        absorb_ex: Absorb::Scalar(0.1),
        absorb_em: Absorb::Scalar(0.1),
        visible: true,
    }
}

/// The probe a scene gets from `"probe": {}`: a point at the box centre of radius
/// [`DEFAULT_PROBE_RADIUS_VOXELS`] smallest voxel sides, with [`default_probe_material`].
pub fn default_probe(volume: &Volume) -> Probe {
    let s = volume.spacing_um();
    Probe {
        a_um: DVec3::from(volume.extent_um()) * 0.5,
        b_um: None,
        radius_um: DEFAULT_PROBE_RADIUS_VOXELS * s[0].min(s[1]).min(s[2]),
        material: default_probe_material(),
    }
}

/// The table a scene gets from `"table": {}`: gap a quarter of the box depth, extent 1.5,
/// albedo 0.8 grey, no mirror.
pub fn default_table(extent_um: [f64; 3]) -> Table {
    Table {
        gap_um: DEFAULT_TABLE_GAP_FRACTION * extent_um[2],
        extent: 1.5,
        albedo: [0.8; 3],
        mirror: 0.0,
    }
}

/// The default light: [`DEFAULT_LIGHT_DIRECTION`] normalised, intensity 1.
pub fn default_light() -> Light {
    Light {
        direction: DVec3::from(DEFAULT_LIGHT_DIRECTION)
            .try_normalize()
            .unwrap_or(DVec3::Z),
        intensity: 1.0,
    }
}

/// The volume's label channel and its labels' default materials: the first channel the file
/// marks as labels (of integer data), else the first integer channel that looks like a label
/// image ([`label_candidates`]) and holds at least [`MIN_DEFAULT_LABELS`] labels.
pub fn default_labels(volume: &Volume) -> Option<LabelStyle> {
    let marked = volume
        .channels
        .iter()
        .position(|c| c.kind == ChannelKind::Label && c.data.sample_type().is_integer());
    if let Some(channel) = marked {
        return Some(default_label_style(volume, channel));
    }
    label_candidates(volume).into_iter().find_map(|channel| {
        let counts = label_counts(volume, channel);
        (counts.len() >= MIN_DEFAULT_LABELS).then(|| LabelStyle {
            channel,
            materials: default_label_materials(volume, &counts),
        })
    })
}

/// The channel [`default_labels`] takes as the label channel.
pub fn default_label_channel(volume: &Volume) -> Option<usize> {
    default_labels(volume).map(|l| l.channel)
}

/// The grey-value channels' file indices, in file order: every channel but the label one.
/// `Scene::channels[i]` describes channel `grey_channel_indices(..)[i]`.
pub fn grey_channel_indices(volume: &Volume, label_channel: Option<usize>) -> Vec<usize> {
    (0..volume.channels.len())
        .filter(|&c| Some(c) != label_channel)
        .collect()
}

/// The default styles of the grey channels when `label_channel` is the label channel, in
/// file order: each channel's histogram window ([`default_window`]) and
/// [`default_grey_material`] with the optics of those windows.
pub fn default_channel_styles(volume: &Volume, label_channel: Option<usize>) -> Vec<ChannelStyle> {
    let grey = grey_channel_indices(volume, label_channel);
    let windows: Vec<[f64; 2]> = grey
        .iter()
        .map(|&c| default_window(&volume.channels[c].data))
        .collect();
    let optics = default_grey_optics(volume, &grey, &windows, &vec![true; grey.len()]);
    windows
        .into_iter()
        .zip(optics)
        .enumerate()
        .map(|(i, (window, optics))| ChannelStyle {
            window,
            material: default_grey_material(i, grey.len(), optics),
        })
        .collect()
}

/// The scene the program shows for `volume` when no scene file is given (documented in
/// [`SCENE_DEFAULTS_HELP`]).
pub fn default_scene(volume: &Volume) -> Scene {
    let labels = default_labels(volume);
    Scene {
        channels: default_channel_styles(volume, labels.as_ref().map(|l| l.channel)),
        labels,
        light: default_light(),
        camera: default_camera(volume),
        exposure: 1.0,
        background: [0.0; 3],
        table: None,
        probe: None,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn label_colours_are_distinct_and_in_range() {
        let colours: Vec<[f64; 3]> = (1..=40).map(default_label_color).collect();
        for (i, a) in colours.iter().enumerate() {
            assert!(a.iter().all(|c| (0.0..=1.0).contains(c)), "{a:?}");
            for b in &colours[i + 1..] {
                let d: f64 = a.iter().zip(b).map(|(x, y)| (x - y).abs()).sum();
                assert!(d > 1e-3, "labels share a colour: {a:?}");
            }
        }
        assert!(
            default_label_color(-3)
                .iter()
                .all(|c| (0.0..=1.0).contains(c))
        );
    }

    #[test]
    fn label_colours_are_saturated() {
        for value in 1..=40 {
            let c = default_label_color(value);
            let max = c[0].max(c[1]).max(c[2]);
            let min = c[0].min(c[1]).min(c[2]);
            assert!((max - 1.0).abs() < 1e-12 && ((max - min) / max - 0.85).abs() < 1e-12);
        }
    }

    #[test]
    fn the_default_zoom_fits_the_face_into_the_shorter_side() {
        use crate::scene::ViewGeometry;
        for extent in [[40.0, 20.0, 10.0], [5.0, 30.0, 60.0]] {
            let camera = Camera {
                zoom: default_zoom(extent),
                width: 300,
                height: 200,
                ..Camera::default()
            };
            let pixel_um = ViewGeometry::new(&camera, extent).pixel_um;
            let face_px = extent[0].max(extent[1]) / pixel_um;
            assert!((face_px - DEFAULT_FILL * 200.0).abs() < 1e-9, "{face_px}");
        }
    }

    #[test]
    fn absorption_scales_with_the_box() {
        let a = default_absorb_per_um([10.0, 10.0, 10.0]);
        assert!((a - 0.8).abs() < 1e-12);
        assert!((default_absorb_per_um([20.0, 20.0, 20.0]) - a / 2.0).abs() < 1e-12);
        assert_eq!(default_absorb_per_um([0.0, 5.0, 5.0]), 0.1);
    }
}
