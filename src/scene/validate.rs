//! The one validation pass: the file's typed sections ([`super::file`]) on a volume → the
//! resolved [`Scene`], every absent key taking its default ([`super::defaults`]).
//!
//! Every rule on a key's value lives here: the ranges ([`Range`]), `lo < hi`, a non-zero
//! light direction, label channels and label keys. Each error names the key's full path —
//! `channels[1].window`, `table.mirror`, `labels.materials."3".color`. The command line's
//! options go through the same rules: the camera options through [`camera`] (the error
//! names the option instead of the key), the others through [`Range::check`].

use super::defaults::{
    default_camera, default_grey_material, default_grey_optics, default_label_channel,
    default_label_material, default_label_materials, default_labels, default_light, default_probe,
    default_table, grey_channel_indices,
};
use super::file::{
    AbsorbFile, Albedo, CameraFile, ChannelFile, Flag, Given, LabelsFile, LightFile, List,
    MaterialKeys, Nullable, Num, Nums, Object, ProbeFile, SceneFile, TableFile,
};
use super::material::label_counts;
use super::window::default_window;
use super::{Absorb, Camera, ChannelStyle, LabelStyle, Light, MaterialStyle, Probe, Scene, Table};
use crate::error::SceneError;
use crate::volume::Volume;
use glam::DVec3;
use std::collections::BTreeMap;

/// Largest accepted image side, pixels (`camera.width`, `camera.height`, `--width`, …).
pub const MAX_IMAGE_SIDE_PX: u32 = 16_384;

/// What a number must be. Scene keys and command-line options share these rules, and the
/// messages: "must be > 0, got 0".
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Range {
    /// Any finite number: angles, pans, positions, window ends.
    Finite,
    /// `≥ 0`: scatter, absorption, intensity, exposure, the table gap.
    NonNegative,
    /// `> 0`: zoom, the table extent, the probe radius.
    Positive,
    /// In `[0, 1]`: albedo, mirror.
    UnitInterval,
    /// A whole number of pixels in `1..=MAX_IMAGE_SIDE_PX`.
    ImageSide,
}

impl Range {
    /// `v` when it is in the range, else what is wrong with it. Non-finite values (which a
    /// JSON file cannot hold, but a command line can: `nan`, `inf`) are refused by every
    /// range.
    pub fn check(self, v: f64) -> Result<f64, String> {
        if !v.is_finite() {
            return Err(format!("must be a finite number, got {v}"));
        }
        let side = f64::from(MAX_IMAGE_SIDE_PX);
        let (ok, rule) = match self {
            Self::Finite => (true, String::new()),
            Self::NonNegative => (v >= 0.0, "must be ≥ 0".to_owned()),
            Self::Positive => (v > 0.0, "must be > 0".to_owned()),
            Self::UnitInterval => ((0.0..=1.0).contains(&v), "must be in [0, 1]".to_owned()),
            Self::ImageSide => (
                v.fract() == 0.0 && (1.0..=side).contains(&v),
                format!("must be a whole number of pixels in 1..={MAX_IMAGE_SIDE_PX}"),
            ),
        };
        if ok {
            Ok(v)
        } else {
            Err(format!("{rule}, got {v}"))
        }
    }
}

/// A camera key refused by [`camera`]: the key (`yaw`, `pan_x`, `width`, …, the field names
/// of [`CameraFile`]) and what is wrong with its value.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct CameraKeyError {
    pub key: &'static str,
    pub message: String,
}

/// `base` with the camera keys `given` sets, each checked (SPEC §4, §7): yaw, pitch and the
/// pans finite, zoom > 0, width and height whole pixels in `1..=MAX_IMAGE_SIDE_PX`. The
/// scene file's `camera` and the command line's camera options both come through here.
pub fn camera(base: Camera, given: &CameraFile) -> Result<Camera, CameraKeyError> {
    let check = |key: &'static str, given: &Given<Num>, range: Range, default: f64| {
        given.0.map_or(Ok(default), |Num(v)| {
            range
                .check(v)
                .map_err(|message| CameraKeyError { key, message })
        })
    };
    let side = |key, given, default: u32| {
        // `ImageSide` has checked a whole number in 1..=16384: the cast is exact.
        check(key, given, Range::ImageSide, f64::from(default)).map(|v| v as u32)
    };
    Ok(Camera {
        yaw_deg: check("yaw", &given.yaw, Range::Finite, base.yaw_deg)?,
        pitch_deg: check("pitch", &given.pitch, Range::Finite, base.pitch_deg)?,
        zoom: check("zoom", &given.zoom, Range::Positive, base.zoom)?,
        pan_x_px: check("pan_x", &given.pan_x, Range::Finite, base.pan_x_px)?,
        pan_y_px: check("pan_y", &given.pan_y, Range::Finite, base.pan_y_px)?,
        width: side("width", &given.width, base.width)?,
        height: side("height", &given.height, base.height)?,
    })
}

/// The scene of `file` on `volume` (SPEC §7): each given key checked, each absent key its
/// default, a channel's window computed from its histogram only when the file does not
/// give it.
///
/// `labels` decides which channel is the label channel: when the file names one, that
/// channel is labels for material purposes whatever the reader proposed; `"labels": null`
/// makes every channel grey. `channels[i]` then describes the i-th of the other channels
/// ([`grey_channel_indices`]).
pub fn scene(file: SceneFile, volume: &Volume) -> Result<Scene, SceneError> {
    // Labels first: they decide which channels are grey.
    let labels = labels(volume, file.labels.0)?;
    let grey = grey_channel_indices(volume, labels.as_ref().map(|l| l.channel));
    let channels = channels(volume, &grey, file.channels.0)?;
    let light = match file.light.0 {
        Some(Object(light_file)) => light(&light_file)?,
        None => default_light(),
    };
    let camera = match file.camera.0 {
        Some(Object(camera_file)) => camera(default_camera(volume), &camera_file)
            .map_err(|e| invalid(&format!("camera.{}", e.key), e.message))?,
        None => default_camera(volume),
    };
    let table = match file.table.0 {
        Some(Nullable::Value(Object(table_file))) => Some(table(volume, &table_file)?),
        Some(Nullable::Null) | None => None,
    };
    let probe = match file.probe.0 {
        Some(Nullable::Value(Object(probe_file))) => Some(probe(volume, &probe_file)?),
        Some(Nullable::Null) | None => None,
    };
    Ok(Scene {
        channels,
        labels,
        light,
        camera,
        exposure: number("exposure", &file.exposure, Range::NonNegative, 1.0)?,
        background: color("background", &file.background, [0.0; 3])?,
        table,
        probe,
    })
}

// ---------------------------------------------------------------------------------------
// The sections.

/// `labels`: absent → the volume's own label channel ([`default_labels`]); `null` → none;
/// an object → checked. Every label of the channel gets a material: the listed ones the
/// file's keys over the label's default, the others their default.
fn labels(
    volume: &Volume,
    given: Option<Nullable<Object<LabelsFile>>>,
) -> Result<Option<LabelStyle>, SceneError> {
    let labels_file = match given {
        None => return Ok(default_labels(volume)),
        Some(Nullable::Null) => return Ok(None),
        Some(Nullable::Value(Object(labels_file))) => labels_file,
    };
    let channel = match labels_file.channel.0 {
        Some(Num(c)) => label_channel(volume, c)?,
        None => default_label_channel(volume).ok_or_else(|| {
            invalid(
                "labels.channel",
                "required: the volume has no channel taken as labels by default",
            )
        })?,
    };
    let counts = label_counts(volume, channel);
    let mut materials = default_label_materials(volume, &counts);
    let mut listed = BTreeMap::new();
    let entries = labels_file.materials.0.map(|m| m.0).unwrap_or_default();
    for (label, Object(material_file)) in &entries {
        let key = format!("labels.materials.{}", quoted(label));
        let value: i64 = label
            .trim()
            .parse()
            .map_err(|_| invalid(&key, "label keys must be integers"))?;
        if value == 0 {
            return Err(invalid(&key, "label 0 is empty and has no material"));
        }
        if listed.contains_key(&value) {
            return Err(invalid(&key, format!("label {value} is given twice")));
        }
        let voxels = counts.get(&value).copied().unwrap_or(0);
        let base = default_label_material(volume, value, voxels);
        listed.insert(value, material(&key, material_file.material(), base)?);
    }
    materials.extend(listed);
    Ok(Some(LabelStyle { channel, materials }))
}

/// `labels.channel`: a 0-based channel index of the file, holding integer data.
fn label_channel(volume: &Volume, c: f64) -> Result<usize, SceneError> {
    let key = "labels.channel";
    let count = volume.channels.len();
    if c.fract() != 0.0 || c < 0.0 || c >= count as f64 {
        return Err(invalid(
            key,
            format!("must be a channel index in 0..{count}, got {c}"),
        ));
    }
    // A whole number in 0..count: the cast is exact.
    let c = c as usize;
    let sample_type = volume.channels[c].data.sample_type();
    if !sample_type.is_integer() {
        return Err(invalid(
            key,
            format!(
                "channel {c} holds {} data; a label channel needs integer data",
                sample_type.name()
            ),
        ));
    }
    Ok(c)
}

/// `channels`: at most one entry per grey channel, each possibly partial.
fn channels(
    volume: &Volume,
    grey: &[usize],
    given: Option<List<Object<ChannelFile>>>,
) -> Result<Vec<ChannelStyle>, SceneError> {
    let given = given.map_or_else(Vec::new, |List(entries)| entries);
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
    // The windows first: the default optics read each channel through its window.
    let mut windows = Vec::with_capacity(grey.len());
    for (i, &c) in grey.iter().enumerate() {
        let window = match given.get(i).and_then(|Object(entry)| entry.window.0) {
            Some(Nums([lo, hi])) if lo >= hi => {
                return Err(invalid(
                    &format!("channels[{i}].window"),
                    format!("needs lo < hi, got [{lo}, {hi}]"),
                ));
            }
            Some(Nums(window)) => window,
            None => default_window(&volume.channels[c].data),
        };
        windows.push(window);
    }
    // A channel the scene hides hides nothing: the others' optics do not make way for it.
    let shown: Vec<bool> = (0..grey.len())
        .map(|i| {
            given
                .get(i)
                .and_then(|Object(entry)| entry.visible.0)
                .is_none_or(|Flag(v)| v)
        })
        .collect();
    let optics = default_grey_optics(volume, grey, &windows, &shown);
    let mut out = Vec::with_capacity(grey.len());
    for (i, (window, optics)) in windows.into_iter().zip(optics).enumerate() {
        let base = default_grey_material(i, grey.len(), optics);
        let material = match given.get(i) {
            Some(Object(entry)) => material(&format!("channels[{i}]"), entry.material(), base)?,
            None => base,
        };
        out.push(ChannelStyle { window, material });
    }
    Ok(out)
}

/// `light`: the direction normalised (a zero vector is an error), the intensity ≥ 0.
fn light(given: &LightFile) -> Result<Light, SceneError> {
    let default = default_light();
    let direction = match given.direction.0 {
        Some(Nums(d)) => {
            unit_vector(d).ok_or_else(|| invalid("light.direction", "must be a non-zero vector"))?
        }
        None => default.direction,
    };
    Ok(Light {
        direction,
        intensity: number(
            "light.intensity",
            &given.intensity,
            Range::NonNegative,
            default.intensity,
        )?,
    })
}

/// `v / |v|`, or `None` for the zero vector. Scaled by its largest component first, so
/// that the length of a vector of huge components does not overflow.
fn unit_vector(v: [f64; 3]) -> Option<DVec3> {
    let v = DVec3::from(v);
    let largest = v.abs().max_element();
    (largest > 0.0).then(|| v / largest)?.try_normalize()
}

fn table(volume: &Volume, given: &TableFile) -> Result<Table, SceneError> {
    let default = default_table(volume.extent_um());
    let albedo = match given.albedo.0 {
        Some(Albedo::Grey(v)) => {
            [Range::UnitInterval
                .check(v)
                .map_err(|m| invalid("table.albedo", m))?; 3]
        }
        Some(Albedo::Rgb(rgb)) => rgb_color("table.albedo", rgb)?,
        None => default.albedo,
    };
    Ok(Table {
        gap_um: number("table.gap", &given.gap, Range::NonNegative, default.gap_um)?,
        extent: number(
            "table.extent",
            &given.extent,
            Range::Positive,
            default.extent,
        )?,
        albedo,
        mirror: number(
            "table.mirror",
            &given.mirror,
            Range::UnitInterval,
            default.mirror,
        )?,
    })
}

fn probe(volume: &Volume, given: &ProbeFile) -> Result<Probe, SceneError> {
    let default = default_probe(volume);
    let b_um = match given.b.0 {
        Some(Nullable::Value(Nums(b))) => Some(DVec3::from(b)),
        Some(Nullable::Null) => None,
        None => default.b_um,
    };
    Ok(Probe {
        a_um: given.a.0.map_or(default.a_um, |Nums(a)| DVec3::from(a)),
        b_um,
        radius_um: number(
            "probe.radius",
            &given.radius,
            Range::Positive,
            default.radius_um,
        )?,
        material: material("probe", given.material(), default.material)?,
    })
}

/// `base` with the material keys given at `path` (a channel, a label value, the probe).
fn material(
    path: &str,
    given: MaterialKeys<'_>,
    base: MaterialStyle,
) -> Result<MaterialStyle, SceneError> {
    let key = |name: &str| format!("{path}.{name}");
    Ok(MaterialStyle {
        color: color(&key("color"), given.color, base.color)?,
        scatter: number(
            &key("scatter"),
            given.scatter,
            Range::NonNegative,
            base.scatter,
        )?,
        absorb_ex: absorb(&key("absorb_ex"), given.absorb_ex, base.absorb_ex)?,
        absorb_em: absorb(&key("absorb_em"), given.absorb_em, base.absorb_em)?,
        visible: given.visible.0.map_or(base.visible, |Flag(v)| v),
    })
}

// ---------------------------------------------------------------------------------------
// The values.

/// `key` as a JSON string, quotes and control characters escaped (label keys in key paths:
/// `labels.materials."3"`).
pub fn quoted(key: &str) -> String {
    serde_json::to_string(key).unwrap_or_else(|_| format!("{key:?}"))
}

fn invalid(key: &str, message: impl Into<String>) -> SceneError {
    SceneError::Invalid {
        key: key.to_owned(),
        message: message.into(),
    }
}

/// The number at `key` checked against `range`, or `default` when absent.
fn number(key: &str, given: &Given<Num>, range: Range, default: f64) -> Result<f64, SceneError> {
    given.0.map_or(Ok(default), |Num(v)| {
        range.check(v).map_err(|m| invalid(key, m))
    })
}

/// An RGB colour, each component in `[0, 1]`, or `default` when absent.
fn color(key: &str, given: &Given<Nums<3>>, default: [f64; 3]) -> Result<[f64; 3], SceneError> {
    given.0.map_or(Ok(default), |Nums(rgb)| rgb_color(key, rgb))
}

/// `rgb` when each component is in `[0, 1]`.
fn rgb_color(key: &str, rgb: [f64; 3]) -> Result<[f64; 3], SceneError> {
    match rgb.iter().position(|c| !(0.0..=1.0).contains(c)) {
        Some(i) => Err(invalid(
            key,
            format!(
                "colour components must be in [0, 1], entry {i} is {}",
                rgb[i]
            ),
        )),
        None => Ok(rgb),
    }
}

/// An absorption coefficient (each entry ≥ 0), or `default` when absent. A list's length
/// is checked against the material count when the material list is built
/// ([`super::material::build`]).
fn absorb(key: &str, given: &Given<AbsorbFile>, default: Absorb) -> Result<Absorb, SceneError> {
    match &given.0 {
        None => Ok(default),
        Some(AbsorbFile::Scalar(v)) => Range::NonNegative
            .check(*v)
            .map(Absorb::Scalar)
            .map_err(|m| invalid(key, m)),
        Some(AbsorbFile::List(list)) => {
            for (i, &v) in list.iter().enumerate() {
                Range::NonNegative
                    .check(v)
                    .map_err(|m| invalid(key, format!("entry {i} {m}")))?;
            }
            Ok(Absorb::PerMaterial(list.clone()))
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn ranges_refuse_what_they_say() {
        assert_eq!(Range::Finite.check(-1e300), Ok(-1e300));
        assert_eq!(
            Range::Finite.check(f64::NAN),
            Err("must be a finite number, got NaN".to_owned())
        );
        assert!(Range::NonNegative.check(f64::INFINITY).is_err());
        assert_eq!(Range::NonNegative.check(0.0), Ok(0.0));
        assert_eq!(
            Range::NonNegative.check(-0.5),
            Err("must be ≥ 0, got -0.5".to_owned())
        );
        assert_eq!(
            Range::Positive.check(0.0),
            Err("must be > 0, got 0".to_owned())
        );
        assert_eq!(Range::UnitInterval.check(1.0), Ok(1.0));
        assert!(Range::UnitInterval.check(1.000_001).is_err());
        assert_eq!(Range::ImageSide.check(16_384.0), Ok(16_384.0));
        assert_eq!(
            Range::ImageSide.check(16_385.0),
            Err("must be a whole number of pixels in 1..=16384, got 16385".to_owned())
        );
        assert!(Range::ImageSide.check(0.0).is_err());
        assert!(Range::ImageSide.check(2.5).is_err());
    }

    #[test]
    fn unit_vectors_of_huge_and_tiny_components() {
        let d = unit_vector([1e308, 1e308, 0.0]).unwrap();
        assert!((d - DVec3::new(1.0, 1.0, 0.0) / 2f64.sqrt()).length() < 1e-15);
        let d = unit_vector([0.0, 0.0, 1e-320]).unwrap();
        assert_eq!(d, DVec3::Z);
        assert!(unit_vector([0.0, -0.0, 0.0]).is_none());
    }

    #[test]
    fn camera_keys_checked_over_a_base() {
        let base = Camera {
            width: 100,
            ..Camera::default()
        };
        let given = CameraFile {
            zoom: Some(2.0).into(),
            height: Some(64.0).into(),
            ..CameraFile::default()
        };
        let c = camera(base, &given).unwrap();
        assert_eq!((c.zoom, c.width, c.height), (2.0, 100, 64));
        let given = CameraFile {
            pan_x: Some(f64::INFINITY).into(),
            ..CameraFile::default()
        };
        let e = camera(base, &given).unwrap_err();
        assert_eq!(e.key, "pan_x");
        assert_eq!(e.message, "must be a finite number, got inf");
    }
}
