//! Probe measurements (SPEC §3.6) as one library call shared by the GUI, the CLI and tests.
//!
//! JSON field names (`sfpview probe --json` prints a [`ProbeMeasurement`]):
//!
//! | field | meaning |
//! |---|---|
//! | `a_um`, `b_um` | the ends in µm, volume frame (box corner at 0); `b_um = a_um` for a point |
//! | `a_index`, `b_index` | the ends in voxel index coordinates `p/s − ½` (voxel centres on integers) |
//! | `length_um` | `|b − a|` µm |
//! | `radius_um` | the probe's radius µm |
//! | `profile_step_um` | the profile's spacing, `½·min(sx, sy, sz)` µm |
//! | `profile_distance_um` | distance from `a` of each profile sample, µm (`k · step`) |
//! | `profile_truncated` | `true` when the profile was cut at [`MAX_PROFILE_SAMPLES`] |
//! | `channels[c].channel` | the channel's 0-based index in the file |
//! | `channels[c].name` | the channel's name, or `null` |
//! | `channels[c].kind` | `"grey"` (trilinear raw values) or `"label"` (nearest voxel) |
//! | `channels[c].value_at_a`, `value_at_b` | raw value at the ends, `null` outside the box |
//! | `channels[c].profile` | raw values at the profile samples, `null` outside the box |
//!
//! Raw values are the stored values, interpolated before any window (grey channels:
//! trilinear with the clamp-to-edge rule of `volume::grid`; label channels: the nearest
//! voxel's value). A NaN raw value gives `null`.

use super::probe_end_um;
use crate::scene::{Probe, Scene};
use crate::volume::{Volume, grid};
use glam::DVec3;
use serde::Serialize;

/// Most samples in one profile; a longer probe's profile is cut (`profile_truncated`).
pub const MAX_PROFILE_SAMPLES: usize = 1 << 20;

/// One channel's values along the probe.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct ChannelMeasurement {
    /// 0-based channel index in the file.
    pub channel: usize,
    /// The channel's name, when the file gives one.
    pub name: Option<String>,
    /// `"grey"` or `"label"`.
    pub kind: &'static str,
    /// Raw value at `a`; `None` outside the box.
    pub value_at_a: Option<f64>,
    /// Raw value at `b`; `None` outside the box.
    pub value_at_b: Option<f64>,
    /// Raw values from `a` towards `b` every `profile_step_um`; `None` outside the box.
    pub profile: Vec<Option<f64>>,
}

/// The probe's measurements (SPEC §3.6); field names are documented in the module docs.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct ProbeMeasurement {
    /// End `a`, µm, volume frame.
    pub a_um: [f64; 3],
    /// End `b`, µm (equal to `a_um` for a point probe).
    pub b_um: [f64; 3],
    /// End `a` in voxel index coordinates `p/s − ½`.
    pub a_index: [f64; 3],
    /// End `b` in voxel index coordinates.
    pub b_index: [f64; 3],
    /// `|b − a|`, µm.
    pub length_um: f64,
    /// The probe's radius, µm.
    pub radius_um: f64,
    /// Profile spacing `½·min(sx, sy, sz)`, µm.
    pub profile_step_um: f64,
    /// Distance from `a` of each profile sample, µm.
    pub profile_distance_um: Vec<f64>,
    /// `true` when the profile was cut at [`MAX_PROFILE_SAMPLES`] samples.
    pub profile_truncated: bool,
    /// One entry per channel of the file, in file order.
    pub channels: Vec<ChannelMeasurement>,
}

/// The raw value of channel `c` at `pos_um` (volume frame): trilinear with clamp-to-edge for
/// grey channels, the nearest voxel for labels; `None` outside the box or for NaN.
pub fn raw_value_at(volume: &Volume, c: usize, pos_um: DVec3, label: bool) -> Option<f64> {
    let channel = volume.channels.get(c)?;
    let dims = volume.dims;
    if dims.contains(&0) || channel.data.len() != volume.voxel_count() {
        return None;
    }
    let q = grid::index_coords(pos_um.to_array(), volume.spacing_um());
    if !grid::inside_box(q, dims) {
        return None;
    }
    let value = if label {
        let i = grid::nearest_axis(q[0], dims[0]);
        let j = grid::nearest_axis(q[1], dims[1]);
        let k = grid::nearest_axis(q[2], dims[2]);
        channel.data.get_f64(volume.index(i, j, k)).round()
    } else {
        grid::trilinear(q, dims, |i, j, k| {
            channel.data.get_f64(volume.index(i, j, k))
        })
    };
    (!value.is_nan()).then_some(value)
}

/// SPEC §3.6 measurements of `probe` on `volume`. `label_channel` is the scene's label
/// channel (`Scene::labels`), sampled nearest-neighbour; every other channel is grey.
///
/// The profile samples sit at `a + k·step·(b − a)/|b − a|` for `k = 0, 1, …` while
/// `k·step ≤ |b − a|` (with a relative tolerance of 1e-9, so `b` itself is sampled when the
/// length is a whole number of steps); `step = ½·min(sx, sy, sz)`. A point probe has the one
/// sample at `a`.
pub fn measure(volume: &Volume, probe: &Probe, label_channel: Option<usize>) -> ProbeMeasurement {
    let s = volume.spacing_um();
    let a = probe.a_um;
    let b = probe_end_um(probe);
    let length_um = (b - a).length();
    let step_um = 0.5 * s[0].min(s[1]).min(s[2]);
    let dir = if length_um > 0.0 {
        (b - a) / length_um
    } else {
        DVec3::ZERO
    };

    // Sample count: every `step` from `a` up to and including `b` when it falls on one.
    let steps = (length_um / step_um * (1.0 + 1e-9)).floor();
    let wanted = if steps.is_finite() && steps >= 0.0 {
        steps + 1.0
    } else {
        1.0
    };
    let truncated = wanted > MAX_PROFILE_SAMPLES as f64;
    let count = if truncated {
        MAX_PROFILE_SAMPLES
    } else {
        wanted as usize
    };
    let distances: Vec<f64> = (0..count).map(|k| k as f64 * step_um).collect();

    let channels = (0..volume.channels.len())
        .map(|c| {
            let label = Some(c) == label_channel;
            let at = |p: DVec3| raw_value_at(volume, c, p, label);
            ChannelMeasurement {
                channel: c,
                name: volume.channels[c].name.clone(),
                kind: if label { "label" } else { "grey" },
                value_at_a: at(a),
                value_at_b: at(b),
                profile: distances.iter().map(|&t| at(a + dir * t)).collect(),
            }
        })
        .collect();

    ProbeMeasurement {
        a_um: a.to_array(),
        b_um: b.to_array(),
        a_index: grid::index_coords(a.to_array(), s),
        b_index: grid::index_coords(b.to_array(), s),
        length_um,
        radius_um: probe.radius_um,
        profile_step_um: step_um,
        profile_distance_um: distances,
        profile_truncated: truncated,
        channels,
    }
}

/// [`measure`] for the scene's probe and label channel; `None` when the scene has no probe.
pub fn measure_scene(volume: &Volume, scene: &Scene) -> Option<ProbeMeasurement> {
    let label_channel = scene.labels.as_ref().map(|l| l.channel);
    scene
        .probe
        .as_ref()
        .map(|probe| measure(volume, probe, label_channel))
}
