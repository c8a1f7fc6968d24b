//! The program's documented defaults for every scene key (SPEC §7: "absent keys take the
//! defaults the program documents"): what [`default_scene`] gives a volume, the sections a
//! file opens with `{}` ([`default_table`], [`default_probe`]), and the text `sfpview render
//! --help` shows users ([`SCENE_DEFAULTS_HELP`]).

use super::window::default_window;
use super::{Absorb, Camera, ChannelStyle, LabelStyle, Light, MaterialStyle, Probe, Scene, Table};
use crate::volume::{ChannelKind, Volume};
use glam::DVec3;
use std::collections::BTreeMap;

/// Default light direction of travel before normalisation: from the upper left front
/// (travelling +x right, +y down, +z away from the viewer).
pub const DEFAULT_LIGHT_DIRECTION: [f64; 3] = [0.3, 0.5, 1.0];

/// Optical depth the default absorption gives a dense region (density 1) that spans
/// [`DENSE_FRACTION`] of the box's characteristic length.
pub const DENSE_OPTICAL_DEPTH: f64 = 2.0;

/// The size of a "dense region" (a nucleus, a vessel) as a fraction of the box's
/// characteristic length (the geometric mean of its extents).
pub const DENSE_FRACTION: f64 = 0.25;

/// Default scatter efficiency η as a multiple of the default absorption α. A uniform region of
/// optical depth τ seen in full light has radiance `η/α · (1 − e^{−τ})`, so with η = 2α a
/// region of τ ≈ 0.7 reaches 1 and only thicker, denser ones saturate; on the bundled sample
/// the brightest 1 % of pixels come to about 0.9 (the vessel wall seen through both of its
/// sides, τ ≈ 0.6), and thin fibres still show clearly.
pub const SCATTER_PER_ABSORB: f64 = 2.0;

/// Default table gap as a fraction of the box depth `nz·sz`.
pub const DEFAULT_TABLE_GAP_FRACTION: f64 = 0.25;

/// Default probe radius as a multiple of the smallest voxel side `w = min(sx, sy, sz)`.
pub const DEFAULT_PROBE_RADIUS_VOXELS: f64 = 2.0;

/// What `sfpview render --help` says about scene files and the defaults (SPEC §7).
pub const SCENE_DEFAULTS_HELP: &str = "\
Scene file (--scene FILE.json, SPEC §7): every key is optional; unknown keys and out-of-range
values are errors naming the key. Command-line options override the file. Absent keys take
these defaults:

  channels[i]      one entry per grey-value channel in file order (the label channel
                   skipped); an entry may give only some of its keys.
    window         [lo, hi] raw units, from the channel's histogram: lo = the background
                   level (the histogram's mode) + 3 noise sigmas, hi = the 99.9 % quantile
                   (NaN skipped). Density = clamp((v - lo)/(hi - lo), 0, 1).
    color          colour-blind safe: one channel white; two magenta [1,0,1] and green
                   [0,1,0]; more: the Okabe-Ito palette (orange, sky blue, bluish green,
                   yellow, blue, vermillion, reddish purple).
    absorb_ex/em   alpha = 2 / (0.25 * Lc) 1/um per unit density, Lc = the geometric mean of
                   the box's extents (um), so a dense region a quarter of the box across has
                   optical depth 2. A number, or a list with one entry per material.
    scatter        2 * alpha (1/um): well exposed at exposure 1.
    visible        true.
  labels           the volume's label channel, if it has one (\"labels\": null treats every
                   channel as grey). labels.channel: a 0-based channel index of integer data.
    materials      {\"VALUE\": {color, scatter, absorb_ex, absorb_em, visible}}: values not
                   listed get a distinct colour each (golden-angle hues) and the grey
                   channels' scatter and absorption.
  light            direction [0.3, 0.5, 1.0] normalised (from the upper left front: travelling
                   +x right, +y down, +z away from the viewer), intensity 1.
  camera           yaw 0, pitch 0 (degrees), zoom 1, pan_x 0, pan_y 0 (pixels),
                   width 512, height 512 (1..=16384).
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

/// The default absorption α (1/µm per unit density) for a box of `extent_um`:
/// `α = τ / (f · L_c)` with `τ` = [`DENSE_OPTICAL_DEPTH`], `f` = [`DENSE_FRACTION`] and `L_c`
/// the geometric mean of the extents. A dense region (density 1) a quarter of the box
/// across then has optical depth 2: it casts a clear shadow without hiding what lies behind
/// thinner structures. Scaling by the box keeps the look independent of the units (µm or
/// pixels) and of the magnification. An empty box gets 0.1.
pub fn default_absorb_per_um(extent_um: [f64; 3]) -> f64 {
    characteristic_length_um(extent_um)
        .map_or(0.1, |l_c| DENSE_OPTICAL_DEPTH / (DENSE_FRACTION * l_c))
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

/// Default material of grey channel `grey_index` of `grey_count` in a box of `extent_um`:
/// [`default_channel_color`], absorption [`default_absorb_per_um`] for excitation and
/// emission (a scalar, so all materials share one light field), scatter
/// [`SCATTER_PER_ABSORB`] times that, visible.
pub fn default_grey_material(
    grey_index: usize,
    grey_count: usize,
    extent_um: [f64; 3],
) -> MaterialStyle {
    let absorb = default_absorb_per_um(extent_um);
    MaterialStyle {
        color: default_channel_color(grey_index, grey_count),
        scatter: SCATTER_PER_ABSORB * absorb,
        absorb_ex: Absorb::Scalar(absorb),
        absorb_em: Absorb::Scalar(absorb),
        visible: true,
    }
}

/// A distinct colour for label `value`: hue `frac(value · φ⁻¹)` (golden-ratio steps, so
/// neighbouring labels differ strongly), saturation 0.65, value 1.
pub fn default_label_color(value: i64) -> [f64; 3] {
    const GOLDEN: f64 = 0.618_033_988_749_894_9;
    let hue = (value as f64 * GOLDEN).rem_euclid(1.0);
    hsv_to_rgb(hue, 0.65, 1.0)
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

/// The default material of label `value` in a box of `extent_um`: a distinct colour
/// ([`default_label_color`]) with the grey channels' default scatter and absorption.
pub fn default_label_material(value: i64, extent_um: [f64; 3]) -> MaterialStyle {
    let absorb = default_absorb_per_um(extent_um);
    MaterialStyle {
        color: default_label_color(value),
        scatter: SCATTER_PER_ABSORB * absorb,
        absorb_ex: Absorb::Scalar(absorb),
        absorb_em: Absorb::Scalar(absorb),
        visible: true,
    }
}

/// [`default_label_material`] of `volume`: in the file's colour for `value` where it gives
/// one (a palette page's), else the default colour.
pub fn default_label_material_of(volume: &Volume, value: i64) -> MaterialStyle {
    let mut m = default_label_material(value, volume.extent_um());
    if let Some(color) = volume.source.stored.label_color(value) {
        m.color = color;
    }
    m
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

/// The channel the volume proposes as its label channel: the first of kind `Label` whose
/// data is integer.
pub fn default_label_channel(volume: &Volume) -> Option<usize> {
    volume
        .channels
        .iter()
        .position(|c| c.kind == ChannelKind::Label && c.data.sample_type().is_integer())
}

/// The grey-value channels' file indices, in file order: every channel but the label one.
/// `Scene::channels[i]` describes channel `grey_channel_indices(..)[i]`.
pub fn grey_channel_indices(volume: &Volume, label_channel: Option<usize>) -> Vec<usize> {
    (0..volume.channels.len())
        .filter(|&c| Some(c) != label_channel)
        .collect()
}

/// The default style of file channel `channel`, the `grey_index`-th of `grey_count` grey
/// channels: its histogram window and [`default_grey_material`].
pub fn default_channel_style(
    volume: &Volume,
    channel: usize,
    grey_index: usize,
    grey_count: usize,
) -> ChannelStyle {
    let window = volume
        .channels
        .get(channel)
        .map_or([0.0, 1.0], |c| default_window(&c.data));
    ChannelStyle {
        window,
        material: default_grey_material(grey_index, grey_count, volume.extent_um()),
    }
}

/// The scene the program shows for `volume` when no scene file is given (documented in
/// [`SCENE_DEFAULTS_HELP`]).
pub fn default_scene(volume: &Volume) -> Scene {
    let label_channel = default_label_channel(volume);
    let grey = grey_channel_indices(volume, label_channel);
    let channels = grey
        .iter()
        .enumerate()
        .map(|(i, &c)| default_channel_style(volume, c, i, grey.len()))
        .collect();
    Scene {
        channels,
        labels: label_channel.map(|channel| LabelStyle {
            channel,
            materials: BTreeMap::new(),
        }),
        light: default_light(),
        camera: Camera::default(),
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
    fn absorption_scales_with_the_box() {
        let a = default_absorb_per_um([10.0, 10.0, 10.0]);
        assert!((a - 0.8).abs() < 1e-12);
        assert!((default_absorb_per_um([20.0, 20.0, 20.0]) - a / 2.0).abs() < 1e-12);
        assert_eq!(default_absorb_per_um([0.0, 5.0, 5.0]), 0.1);
    }
}
