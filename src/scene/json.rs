//! Strict parsing of the scene file (SPEC §7) and the program's documented defaults.
//!
//! The file is read into a `serde_json::Value` (duplicate keys rejected) and walked by hand,
//! so that every error names the full path of its key — `channels[1].window`,
//! `table.mirror`, `labels.materials."3".color` — and every key is optional: an absent key
//! takes the value [`default_scene`] gives it. The defaults are described for users in
//! [`SCENE_DEFAULTS_HELP`] (the long help of `sfpview render`).

use super::window::default_window;
use super::{Absorb, Camera, ChannelStyle, LabelStyle, Light, MaterialStyle, Probe, Scene, Table};
use crate::error::SceneError;
use crate::volume::{ChannelKind, Volume};
use glam::DVec3;
use serde::de::{Deserialize, Deserializer, Error as _, MapAccess, SeqAccess, Visitor};
use serde_json::{Map, Number, Value};
use std::collections::BTreeMap;
use std::fmt;

// ---------------------------------------------------------------------------------------
// Defaults.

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

/// Largest accepted image side, pixels (`camera.width`, `camera.height`).
pub const MAX_IMAGE_SIDE_PX: u32 = 16_384;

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
                   width 512, height 512 (1..16384).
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
fn default_channel_style(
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

// ---------------------------------------------------------------------------------------
// JSON text → Value, with duplicate keys rejected.

/// A `serde_json::Value` whose objects had no duplicate keys (a duplicate is a typo that
/// would otherwise silently override the first value).
struct StrictValue(Value);

impl<'de> Deserialize<'de> for StrictValue {
    fn deserialize<D: Deserializer<'de>>(deserializer: D) -> Result<Self, D::Error> {
        deserializer.deserialize_any(StrictVisitor)
    }
}

struct StrictVisitor;

impl<'de> Visitor<'de> for StrictVisitor {
    type Value = StrictValue;

    fn expecting(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str("a JSON value")
    }

    fn visit_bool<E>(self, v: bool) -> Result<StrictValue, E> {
        Ok(StrictValue(Value::Bool(v)))
    }

    fn visit_i64<E>(self, v: i64) -> Result<StrictValue, E> {
        Ok(StrictValue(Value::Number(v.into())))
    }

    fn visit_u64<E>(self, v: u64) -> Result<StrictValue, E> {
        Ok(StrictValue(Value::Number(v.into())))
    }

    fn visit_f64<E: serde::de::Error>(self, v: f64) -> Result<StrictValue, E> {
        Number::from_f64(v)
            .map(|n| StrictValue(Value::Number(n)))
            .ok_or_else(|| E::custom("number is not finite"))
    }

    fn visit_str<E>(self, v: &str) -> Result<StrictValue, E> {
        Ok(StrictValue(Value::String(v.to_owned())))
    }

    fn visit_string<E>(self, v: String) -> Result<StrictValue, E> {
        Ok(StrictValue(Value::String(v)))
    }

    fn visit_unit<E>(self) -> Result<StrictValue, E> {
        Ok(StrictValue(Value::Null))
    }

    fn visit_none<E>(self) -> Result<StrictValue, E> {
        Ok(StrictValue(Value::Null))
    }

    fn visit_some<D: Deserializer<'de>>(self, d: D) -> Result<StrictValue, D::Error> {
        StrictValue::deserialize(d)
    }

    fn visit_seq<A: SeqAccess<'de>>(self, mut seq: A) -> Result<StrictValue, A::Error> {
        let mut items = Vec::new();
        while let Some(StrictValue(item)) = seq.next_element()? {
            items.push(item);
        }
        Ok(StrictValue(Value::Array(items)))
    }

    fn visit_map<A: MapAccess<'de>>(self, mut map: A) -> Result<StrictValue, A::Error> {
        let mut object = Map::new();
        while let Some(key) = map.next_key::<String>()? {
            if object.contains_key(&key) {
                return Err(A::Error::custom(format!("duplicate key `{key}`")));
            }
            let StrictValue(value) = map.next_value()?;
            object.insert(key, value);
        }
        Ok(StrictValue(Value::Object(object)))
    }
}

// ---------------------------------------------------------------------------------------
// Value → typed values, each error naming its key path.

fn invalid(key: &str, message: impl Into<String>) -> SceneError {
    SceneError::Invalid {
        key: key.to_owned(),
        message: message.into(),
    }
}

/// `parent.key`, or `key` at the top level.
fn child_path(parent: &str, key: &str) -> String {
    if parent.is_empty() {
        key.to_owned()
    } else {
        format!("{parent}.{key}")
    }
}

fn kind_name(value: &Value) -> &'static str {
    match value {
        Value::Null => "null",
        Value::Bool(_) => "a boolean",
        Value::Number(_) => "a number",
        Value::String(_) => "a string",
        Value::Array(_) => "a list",
        Value::Object(_) => "an object",
    }
}

/// A JSON object at `path`, with its allowed keys checked.
struct Obj<'a> {
    path: String,
    map: &'a Map<String, Value>,
}

impl<'a> Obj<'a> {
    /// `value` as an object whose keys are all in `allowed`.
    fn new(path: &str, value: &'a Value, allowed: &[&str]) -> Result<Self, SceneError> {
        let Value::Object(map) = value else {
            return Err(invalid(
                path_or_root(path),
                format!("expected an object, found {}", kind_name(value)),
            ));
        };
        if let Some(key) = map.keys().find(|k| !allowed.contains(&k.as_str())) {
            return Err(SceneError::UnknownKey {
                key: child_path(path, key),
            });
        }
        Ok(Self {
            path: path.to_owned(),
            map,
        })
    }

    /// The value of `key` with its full path, when present.
    fn get(&self, key: &str) -> Option<(String, &'a Value)> {
        self.map.get(key).map(|v| (child_path(&self.path, key), v))
    }

    /// When `key` is present, parse it with `parse` (which names the key in its errors) into
    /// `target`; an absent key leaves `target`'s default.
    fn set<T>(
        &self,
        key: &str,
        target: &mut T,
        parse: impl FnOnce(&str, &Value) -> Result<T, SceneError>,
    ) -> Result<(), SceneError> {
        if let Some((path, v)) = self.get(key) {
            *target = parse(&path, v)?;
        }
        Ok(())
    }
}

fn path_or_root(path: &str) -> &str {
    if path.is_empty() { "(scene)" } else { path }
}

fn number(key: &str, value: &Value) -> Result<f64, SceneError> {
    value.as_f64().filter(|v| v.is_finite()).ok_or_else(|| {
        invalid(
            key,
            format!("expected a number, found {}", kind_name(value)),
        )
    })
}

fn non_negative(key: &str, value: &Value) -> Result<f64, SceneError> {
    let v = number(key, value)?;
    if v >= 0.0 {
        Ok(v)
    } else {
        Err(invalid(key, format!("must be ≥ 0, got {v}")))
    }
}

fn positive(key: &str, value: &Value) -> Result<f64, SceneError> {
    let v = number(key, value)?;
    if v > 0.0 {
        Ok(v)
    } else {
        Err(invalid(key, format!("must be > 0, got {v}")))
    }
}

fn unit_interval(key: &str, value: &Value) -> Result<f64, SceneError> {
    let v = number(key, value)?;
    if (0.0..=1.0).contains(&v) {
        Ok(v)
    } else {
        Err(invalid(key, format!("must be in [0, 1], got {v}")))
    }
}

fn boolean(key: &str, value: &Value) -> Result<bool, SceneError> {
    value.as_bool().ok_or_else(|| {
        invalid(
            key,
            format!("expected true or false, found {}", kind_name(value)),
        )
    })
}

fn numbers<const N: usize>(key: &str, value: &Value) -> Result<[f64; N], SceneError> {
    let expected = || invalid(key, format!("expected a list of {N} numbers"));
    let Value::Array(items) = value else {
        return Err(invalid(
            key,
            format!("expected a list of {N} numbers, found {}", kind_name(value)),
        ));
    };
    if items.len() != N {
        return Err(invalid(
            key,
            format!(
                "expected a list of {N} numbers, found {} entries",
                items.len()
            ),
        ));
    }
    let mut out = [0.0; N];
    for (o, item) in out.iter_mut().zip(items) {
        *o = item
            .as_f64()
            .filter(|v| v.is_finite())
            .ok_or_else(expected)?;
    }
    Ok(out)
}

fn color(key: &str, value: &Value) -> Result<[f64; 3], SceneError> {
    let rgb = numbers::<3>(key, value)?;
    if let Some((i, v)) = rgb
        .iter()
        .enumerate()
        .find(|(_, v)| !(0.0..=1.0).contains(*v))
    {
        return Err(invalid(
            key,
            format!("colour components must be in [0, 1], entry {i} is {v}"),
        ));
    }
    Ok(rgb)
}

fn absorb(key: &str, value: &Value) -> Result<Absorb, SceneError> {
    match value {
        Value::Array(items) => {
            if items.is_empty() {
                return Err(invalid(
                    key,
                    "expected a number or a list of one number per material, found an empty list",
                ));
            }
            let mut list = Vec::with_capacity(items.len());
            for (i, item) in items.iter().enumerate() {
                match item.as_f64() {
                    Some(v) if v.is_finite() && v >= 0.0 => list.push(v),
                    Some(v) => return Err(invalid(key, format!("entry {i} must be ≥ 0, got {v}"))),
                    None => {
                        return Err(invalid(
                            key,
                            format!("entry {i}: expected a number, found {}", kind_name(item)),
                        ));
                    }
                }
            }
            Ok(Absorb::PerMaterial(list))
        }
        Value::Number(_) => Ok(Absorb::Scalar(non_negative(key, value)?)),
        _ => Err(invalid(
            key,
            format!(
                "expected a number or a list of numbers, found {}",
                kind_name(value)
            ),
        )),
    }
}

/// An image side in pixels: an integer in `1..=MAX_IMAGE_SIDE_PX`.
fn image_side(key: &str, value: &Value) -> Result<u32, SceneError> {
    let v = number(key, value)?;
    if v.fract() != 0.0 || !(1.0..=f64::from(MAX_IMAGE_SIDE_PX)).contains(&v) {
        return Err(invalid(
            key,
            format!("must be a whole number of pixels in 1..={MAX_IMAGE_SIDE_PX}, got {v}"),
        ));
    }
    Ok(v as u32)
}

// ---------------------------------------------------------------------------------------
// The scene's sections.

const MATERIAL_KEYS: [&str; 5] = ["color", "scatter", "absorb_ex", "absorb_em", "visible"];

/// Override `base` with the material keys present in `obj`.
fn material(obj: &Obj<'_>, mut base: MaterialStyle) -> Result<MaterialStyle, SceneError> {
    obj.set("color", &mut base.color, color)?;
    obj.set("scatter", &mut base.scatter, non_negative)?;
    obj.set("absorb_ex", &mut base.absorb_ex, absorb)?;
    obj.set("absorb_em", &mut base.absorb_em, absorb)?;
    obj.set("visible", &mut base.visible, boolean)?;
    Ok(base)
}

/// `labels`: absent → the volume's own label channel; `null` → none; an object → parsed.
fn labels(volume: &Volume, value: Option<&Value>) -> Result<Option<LabelStyle>, SceneError> {
    let Some(value) = value else {
        return Ok(default_label_channel(volume).map(|channel| LabelStyle {
            channel,
            materials: BTreeMap::new(),
        }));
    };
    if value.is_null() {
        return Ok(None);
    }
    let obj = Obj::new("labels", value, &["channel", "materials"])?;
    let channel = match obj.get("channel") {
        Some((key, v)) => {
            let c = number(&key, v)?;
            let count = volume.channels.len();
            if c.fract() != 0.0 || c < 0.0 || c >= count as f64 {
                return Err(invalid(
                    &key,
                    format!("must be a channel index in 0..{count}, got {c}"),
                ));
            }
            let c = c as usize;
            let sample_type = volume.channels[c].data.sample_type();
            if !sample_type.is_integer() {
                return Err(invalid(
                    &key,
                    format!(
                        "channel {c} holds {} data; a label channel needs integer data",
                        sample_type.name()
                    ),
                ));
            }
            c
        }
        None => default_label_channel(volume).ok_or_else(|| {
            invalid(
                "labels.channel",
                "required: the volume has no channel marked as labels",
            )
        })?,
    };
    let mut materials = BTreeMap::new();
    if let Some((path, v)) = obj.get("materials") {
        let Value::Object(map) = v else {
            return Err(invalid(
                &path,
                format!("expected an object, found {}", kind_name(v)),
            ));
        };
        for (label, style) in map {
            let key = format!("{path}.\"{label}\"");
            let value: i64 = label
                .trim()
                .parse()
                .map_err(|_| invalid(&key, "label keys must be integers"))?;
            if value == 0 {
                return Err(invalid(&key, "label 0 is empty and has no material"));
            }
            let obj = Obj::new(&key, style, &MATERIAL_KEYS)?;
            let style = material(&obj, default_label_material_of(volume, value))?;
            materials.insert(value, style);
        }
    }
    Ok(Some(LabelStyle { channel, materials }))
}

/// `channels`: at most one entry per grey channel, each possibly partial.
fn channels(
    volume: &Volume,
    grey: &[usize],
    value: Option<&Value>,
) -> Result<Vec<ChannelStyle>, SceneError> {
    let given: &[Value] = match value {
        None => &[],
        Some(Value::Array(items)) => items,
        Some(v) => {
            return Err(invalid(
                "channels",
                format!("expected a list, found {}", kind_name(v)),
            ));
        }
    };
    if given.len() > grey.len() {
        return Err(invalid(
            "channels",
            format!(
                "{} entries, but the volume has {} grey-value channel(s)",
                given.len(),
                grey.len()
            ),
        ));
    }
    let mut out = Vec::with_capacity(grey.len());
    for (i, &c) in grey.iter().enumerate() {
        let Some(entry) = given.get(i) else {
            out.push(default_channel_style(volume, c, i, grey.len()));
            continue;
        };
        let path = format!("channels[{i}]");
        let mut keys = MATERIAL_KEYS.to_vec();
        keys.push("window");
        let obj = Obj::new(&path, entry, &keys)?;
        let window = match obj.get("window") {
            Some((key, v)) => {
                let [lo, hi] = numbers::<2>(&key, v)?;
                if lo >= hi {
                    return Err(invalid(&key, format!("needs lo < hi, got [{lo}, {hi}]")));
                }
                [lo, hi]
            }
            None => default_window(&volume.channels[c].data),
        };
        let base = default_grey_material(i, grey.len(), volume.extent_um());
        out.push(ChannelStyle {
            window,
            material: material(&obj, base)?,
        });
    }
    Ok(out)
}

fn light(value: &Value) -> Result<Light, SceneError> {
    let obj = Obj::new("light", value, &["direction", "intensity"])?;
    let mut light = default_light();
    if let Some((key, v)) = obj.get("direction") {
        light.direction = DVec3::from(numbers::<3>(&key, v)?)
            .try_normalize()
            .ok_or_else(|| invalid(&key, "must be a non-zero vector"))?;
    }
    obj.set("intensity", &mut light.intensity, non_negative)?;
    Ok(light)
}

fn camera(value: &Value) -> Result<Camera, SceneError> {
    let obj = Obj::new(
        "camera",
        value,
        &["yaw", "pitch", "zoom", "pan_x", "pan_y", "width", "height"],
    )?;
    let mut camera = Camera::default();
    obj.set("yaw", &mut camera.yaw_deg, number)?;
    obj.set("pitch", &mut camera.pitch_deg, number)?;
    obj.set("zoom", &mut camera.zoom, positive)?;
    obj.set("pan_x", &mut camera.pan_x_px, number)?;
    obj.set("pan_y", &mut camera.pan_y_px, number)?;
    obj.set("width", &mut camera.width, image_side)?;
    obj.set("height", &mut camera.height, image_side)?;
    Ok(camera)
}

fn table(volume: &Volume, value: &Value) -> Result<Option<Table>, SceneError> {
    if value.is_null() {
        return Ok(None);
    }
    let obj = Obj::new("table", value, &["gap", "extent", "albedo", "mirror"])?;
    let mut table = default_table(volume.extent_um());
    obj.set("gap", &mut table.gap_um, non_negative)?;
    obj.set("extent", &mut table.extent, positive)?;
    if let Some((key, v)) = obj.get("albedo") {
        table.albedo = if v.is_number() {
            [unit_interval(&key, v)?; 3]
        } else {
            color(&key, v)?
        };
    }
    obj.set("mirror", &mut table.mirror, unit_interval)?;
    Ok(Some(table))
}

fn probe(volume: &Volume, value: &Value) -> Result<Option<Probe>, SceneError> {
    if value.is_null() {
        return Ok(None);
    }
    let mut keys = MATERIAL_KEYS.to_vec();
    keys.extend(["a", "b", "radius"]);
    let obj = Obj::new("probe", value, &keys)?;
    let mut probe = default_probe(volume);
    if let Some((key, v)) = obj.get("a") {
        probe.a_um = DVec3::from(numbers::<3>(&key, v)?);
    }
    if let Some((key, v)) = obj.get("b") {
        probe.b_um = if v.is_null() {
            None
        } else {
            Some(DVec3::from(numbers::<3>(&key, v)?))
        };
    }
    obj.set("radius", &mut probe.radius_um, positive)?;
    probe.material = material(&obj, probe.material)?;
    Ok(Some(probe))
}

const TOP_KEYS: [&str; 8] = [
    "channels",
    "labels",
    "light",
    "camera",
    "exposure",
    "background",
    "table",
    "probe",
];

/// Parse a scene file's text strictly against `volume` (unknown keys and out-of-range values
/// are errors naming the key); absent keys take `default_scene`'s values, and a channel's
/// window is computed from its histogram only when the file does not give it.
///
/// `labels` decides which channel is the label channel (`Scene::labels`): when the file
/// names one, that channel is labels for material purposes whatever the reader proposed;
/// `"labels": null` makes every channel grey. `channels[i]` then describes the i-th of the
/// other channels ([`grey_channel_indices`]).
pub fn parse(text: &str, volume: &Volume) -> Result<Scene, SceneError> {
    let StrictValue(root) =
        serde_json::from_str(text).map_err(|e| SceneError::Json(e.to_string()))?;
    let obj = Obj::new("", &root, &TOP_KEYS)?;

    // Labels first: they decide which channels are grey.
    let labels = labels(volume, obj.get("labels").map(|(_, v)| v))?;
    let grey = grey_channel_indices(volume, labels.as_ref().map(|l| l.channel));
    let channels = channels(volume, &grey, obj.get("channels").map(|(_, v)| v))?;

    let mut scene = Scene {
        channels,
        labels,
        light: default_light(),
        camera: Camera::default(),
        exposure: 1.0,
        background: [0.0; 3],
        table: None,
        probe: None,
    };
    if let Some((_, v)) = obj.get("light") {
        scene.light = light(v)?;
    }
    if let Some((_, v)) = obj.get("camera") {
        scene.camera = camera(v)?;
    }
    obj.set("exposure", &mut scene.exposure, non_negative)?;
    obj.set("background", &mut scene.background, color)?;
    if let Some((_, v)) = obj.get("table") {
        scene.table = table(volume, v)?;
    }
    if let Some((_, v)) = obj.get("probe") {
        scene.probe = probe(volume, v)?;
    }
    Ok(scene)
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

    #[test]
    fn duplicate_keys_are_rejected() {
        let r: Result<StrictValue, _> = serde_json::from_str(r#"{"a": 1, "a": 2}"#);
        let msg = r.err().map(|e| e.to_string()).unwrap_or_default();
        assert!(msg.contains("duplicate key `a`"), "{msg}");
    }
}
