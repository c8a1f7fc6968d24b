//! The numbered material list of SPEC §3 and the light-field grouping of §3.4.
//!
//! Numbering (SPEC §3): the grey-value channels in file order (the label channel skipped),
//! then one material per label value (ascending: the values the scene lists plus the non-zero
//! values present in the data), then the probe's geometry material when there is a probe.
//! Absorption scalars are expanded to `N`-vectors here, so the rest of the program only sees
//! full matrices `α^ex[k][j]`, `α^em[k][j]`.

use super::{Absorb, MaterialStyle, Scene, defaults};
use crate::error::SceneError;
use crate::volume::{ChannelKind, Volume};
use rayon::prelude::*;
use std::collections::{BTreeMap, BTreeSet};

/// Where a material's density comes from.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum MaterialSource {
    /// A grey-value channel (file channel index); density = the windowed value (SPEC §2).
    Grey { channel: usize },
    /// One value of the label channel; density 1 where the voxel carries it.
    Label { value: i64 },
    /// The probe's geometry channel (SPEC §3.6).
    Probe,
}

/// One material with its SPEC §3 parameters, absorption fully expanded.
#[derive(Clone, Debug, PartialEq)]
pub struct Material {
    /// Where its density comes from.
    pub source: MaterialSource,
    /// Emission colour, RGB 0..1.
    pub color: [f64; 3],
    /// Scatter efficiency `η`, 1/µm.
    pub scatter: f64,
    /// `α^ex[k][j]` for this `k`, one entry per material `j`.
    pub absorb_ex: Vec<f64>,
    /// `α^em[k][j]` for this `k`, one entry per material `j`.
    pub absorb_em: Vec<f64>,
    /// `false`: removed entirely (no emission, no absorption, not in the means).
    pub visible: bool,
}

impl Material {
    /// Does this material emit anything visible (visible, `η > 0`, a non-black colour)?
    pub fn emits(&self) -> bool {
        self.visible && self.scatter > 0.0 && self.color.iter().any(|&c| c > 0.0)
    }
}

/// A grouping of materials by equal absorption columns (SPEC §3.4).
///
/// `columns[g][k]` is `α[k][j]` for every `j` of group `g` (0 for invisible `k`, which are
/// removed); `of_material[j]` is the group of material `j`, `None` when `j` needs none.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Grouping {
    /// One absorption column per group, indexed by material `k`.
    pub columns: Vec<Vec<f64>>,
    /// The group of each material, or `None` when it needs none.
    pub of_material: Vec<Option<usize>>,
}

impl Grouping {
    /// Number of groups (light fields, or emission transmissions).
    pub fn len(&self) -> usize {
        self.columns.len()
    }

    /// True when no group is needed.
    pub fn is_empty(&self) -> bool {
        self.columns.is_empty()
    }

    /// Add column `col` (deduplicated, exact equality) and return its group.
    fn insert(&mut self, col: Vec<f64>) -> usize {
        if let Some(g) = self.columns.iter().position(|c| *c == col) {
            return g;
        }
        self.columns.push(col);
        self.columns.len() - 1
    }
}

/// The numbered materials of a scene on a volume, with the light-field and emission groups.
#[derive(Clone, Debug, PartialEq)]
pub struct MaterialList {
    /// Materials in SPEC §3 order.
    pub materials: Vec<Material>,
    /// The file channel holding labels, if any.
    pub label_channel: Option<usize>,
    /// Light fields: one per distinct excitation column `α^ex[·][j]` among the visible
    /// materials that need light (they emit, or the lit table needs `L̄`).
    pub light: Grouping,
    /// Emission transmissions: one per distinct emission column `α^em[·][j]` among the
    /// emitting materials, plus the mean column of `T̄` when needed.
    pub emission: Grouping,
    /// The emission group whose column is `mean_j α^em[·][j]` (for `T̄`), when the background
    /// or the table needs `T̄`.
    pub mean_group: Option<usize>,
    /// Visible materials (the `j` the means run over).
    pub visible_count: usize,
}

/// The file channel that carries labels: the scene's `labels.channel`, else the first channel
/// the reader marked as a label channel.
pub fn label_channel(scene: &Scene, volume: &Volume) -> Option<usize> {
    match &scene.labels {
        Some(l) => Some(l.channel),
        None => volume
            .channels
            .iter()
            .position(|c| c.kind == ChannelKind::Label),
    }
}

/// The distinct non-zero label values in channel `channel` (non-integers round to nearest,
/// NaN counts as 0), ascending.
pub fn label_values_in_data(volume: &Volume, channel: usize) -> Vec<i64> {
    let Some(ch) = volume.channels.get(channel) else {
        return Vec::new();
    };
    let mut set = BTreeSet::new();
    ch.data.for_each_f64(|_, v| {
        let m = label_of(v);
        if m != 0 {
            set.insert(m);
        }
    });
    set.into_iter().collect()
}

/// The voxels of every non-zero label of channel `channel` (SPEC §1: values round to the
/// nearest integer, NaN is empty), in parallel over chunks; runs of one label (a label image
/// is piecewise constant) are counted before they touch the map.
pub fn label_counts(volume: &Volume, channel: usize) -> BTreeMap<i64, u64> {
    const CHUNK: usize = 1 << 18;
    let Some(data) = volume.channels.get(channel).map(|c| &c.data) else {
        return BTreeMap::new();
    };
    let starts: Vec<usize> = (0..data.len()).step_by(CHUNK).collect();
    starts
        .into_par_iter()
        .map(|start| {
            let mut counts = BTreeMap::new();
            let (mut run_label, mut run) = (0_i64, 0_u64);
            data.for_each_f64_in(start..(start + CHUNK).min(data.len()), |_, v| {
                let m = label_of(v);
                if m != run_label {
                    if run_label != 0 {
                        *counts.entry(run_label).or_insert(0) += run;
                    }
                    (run_label, run) = (m, 0);
                }
                run += 1;
            });
            if run_label != 0 {
                *counts.entry(run_label).or_insert(0) += run;
            }
            counts
        })
        .reduce(BTreeMap::new, |mut a, b| {
            for (label, n) in b {
                *a.entry(label).or_insert(0) += n;
            }
            a
        })
}

/// SPEC §1: a label value rounds to the nearest integer; NaN is empty (0). Saturates.
#[inline]
pub fn label_of(v: f64) -> i64 {
    if v.is_nan() { 0 } else { v.round() as i64 }
}

/// Expand an `Absorb` to an `N`-vector; a list of the wrong length is an error naming `key`.
fn expand(a: &Absorb, n: usize, key: impl Fn() -> String) -> Result<Vec<f64>, SceneError> {
    let v = match a {
        Absorb::Scalar(x) => vec![*x; n],
        Absorb::PerMaterial(v) if v.len() == n => v.clone(),
        Absorb::PerMaterial(v) => {
            return Err(SceneError::Invalid {
                key: key(),
                message: format!("expected {n} entries (one per material), found {}", v.len()),
            });
        }
    };
    if let Some(bad) = v.iter().find(|x| !(x.is_finite() && **x >= 0.0)) {
        return Err(SceneError::Invalid {
            key: key(),
            message: format!("absorption must be a finite number ≥ 0, found {bad}"),
        });
    }
    Ok(v)
}

/// Build the material list of SPEC §3 for `scene` on `volume`; `data_labels` are the label
/// values present in the data (`label_values_in_data`, cached by the caller).
pub fn build(
    scene: &Scene,
    volume: &Volume,
    data_labels: &[i64],
) -> Result<MaterialList, SceneError> {
    let label_ch = label_channel(scene, volume);
    if let Some(c) = label_ch
        && c >= volume.channels.len()
    {
        return Err(SceneError::Invalid {
            key: "labels.channel".to_owned(),
            message: format!(
                "channel {c} does not exist (the file has {})",
                volume.channels.len()
            ),
        });
    }

    // 1. Sources and styles in SPEC §3 order, with the key prefix for error messages.
    let mut entries: Vec<(MaterialSource, MaterialStyle, String)> = Vec::new();
    let grey_count = volume.channels.len() - usize::from(label_ch.is_some());
    // A scene built in code may describe fewer channels than there are: the others get the
    // defaults (computed only then: a pass over each channel).
    let fallback = if scene.channels.len() < grey_count {
        defaults::default_channel_styles(volume, label_ch)
    } else {
        Vec::new()
    };
    let mut grey_index = 0;
    for c in 0..volume.channels.len() {
        if Some(c) == label_ch {
            continue;
        }
        let style = scene
            .channels
            .get(grey_index)
            .or_else(|| fallback.get(grey_index))
            .map_or_else(
                || {
                    defaults::default_grey_material(
                        grey_index,
                        grey_count,
                        defaults::fallback_optics(volume.extent_um()),
                    )
                },
                |s| s.material.clone(),
            );
        entries.push((
            MaterialSource::Grey { channel: c },
            style,
            format!("channels[{grey_index}]"),
        ));
        grey_index += 1;
    }
    if let Some(channel) = label_ch {
        let listed: BTreeMap<i64, MaterialStyle> = scene
            .labels
            .as_ref()
            .map(|l| l.materials.clone())
            .unwrap_or_default();
        let mut values: BTreeSet<i64> = listed.keys().copied().collect();
        values.extend(data_labels.iter().copied().filter(|&v| v != 0));
        // The defaults of labels the scene does not list (a scene built in code: the scene
        // file's and the default scene list every label) need their voxel counts.
        let counts = if values.iter().any(|v| !listed.contains_key(v)) {
            label_counts(volume, channel)
        } else {
            BTreeMap::new()
        };
        for value in values {
            let style = listed.get(&value).cloned().unwrap_or_else(|| {
                let voxels = counts.get(&value).copied().unwrap_or(0);
                defaults::default_label_material(volume, value, voxels)
            });
            entries.push((
                MaterialSource::Label { value },
                style,
                format!("labels.materials.\"{value}\""),
            ));
        }
    }
    if let Some(p) = &scene.probe {
        entries.push((
            MaterialSource::Probe,
            p.material.clone(),
            "probe".to_owned(),
        ));
    }

    // 2. Expand absorption to N-vectors.
    let n = entries.len();
    let mut materials = Vec::with_capacity(n);
    for (source, style, key) in entries {
        let absorb_ex = expand(&style.absorb_ex, n, || format!("{key}.absorb_ex"))?;
        let absorb_em = expand(&style.absorb_em, n, || format!("{key}.absorb_em"))?;
        materials.push(Material {
            source,
            color: style.color,
            scatter: style.scatter,
            absorb_ex,
            absorb_em,
            visible: style.visible,
        });
    }

    // 3. Group light fields and emission transmissions (SPEC §3.4).
    let table_lit = scene.table.is_some() && scene.light.direction.z > 0.0;
    let needs_mean_t = scene.table.is_some() || scene.background.iter().any(|&b| b != 0.0);
    Ok(group(materials, label_ch, table_lit, needs_mean_t))
}

/// Group the materials' columns: light fields for the materials that need light, emission
/// transmissions for the emitting ones, and the mean emission column for `T̄`.
fn group(
    materials: Vec<Material>,
    label_channel: Option<usize>,
    table_lit: bool,
    needs_mean_t: bool,
) -> MaterialList {
    let n = materials.len();
    let visible: Vec<bool> = materials.iter().map(|m| m.visible).collect();
    let visible_count = visible.iter().filter(|&&v| v).count();
    // Column j over visible k (invisible k are removed: they absorb nothing).
    let column = |j: usize, ex: bool| -> Vec<f64> {
        (0..n)
            .map(|k| {
                if !visible[k] {
                    0.0
                } else if ex {
                    materials[k].absorb_ex[j]
                } else {
                    materials[k].absorb_em[j]
                }
            })
            .collect()
    };

    let mut light = Grouping {
        columns: Vec::new(),
        of_material: vec![None; n],
    };
    let mut emission = Grouping {
        columns: Vec::new(),
        of_material: vec![None; n],
    };
    for (j, m) in materials.iter().enumerate() {
        if m.visible && (m.emits() || table_lit) {
            light.of_material[j] = Some(light.insert(column(j, true)));
        }
        if m.emits() {
            emission.of_material[j] = Some(emission.insert(column(j, false)));
        }
    }
    let mean_group = (needs_mean_t && visible_count > 0).then(|| {
        // σ̄^em = mean_j σ^em_j = Σ_k (mean_j α^em[k][j]) ρ_k over visible j.
        let mean: Vec<f64> = (0..n)
            .map(|k| {
                if !visible[k] {
                    return 0.0;
                }
                let of_visible = || {
                    (0..n)
                        .filter(|&j| visible[j])
                        .map(|j| materials[k].absorb_em[j])
                };
                let first = of_visible().next().unwrap_or(0.0);
                if of_visible().all(|a| a == first) {
                    // The mean of equal values is that value: summing then dividing could
                    // miss it by an ulp and give `T̄` a group of its own.
                    return first;
                }
                let sum: f64 = of_visible().sum();
                sum / visible_count as f64
            })
            .collect();
        emission.insert(mean)
    });
    MaterialList {
        materials,
        label_channel,
        light,
        emission,
        mean_group,
        visible_count,
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::scene::{Camera, ChannelStyle, Light};
    use crate::volume::{Channel, ChannelData, SourceInfo};
    use glam::DVec3;

    fn volume(channels: usize) -> Volume {
        Volume {
            dims: [2, 2, 1],
            voxel_size_um: None,
            channels: (0..channels)
                .map(|_| Channel {
                    name: None,
                    kind: ChannelKind::Grey,
                    data: ChannelData::U8(vec![0, 1, 2, 3]),
                })
                .collect(),
            source: SourceInfo::generated(),
        }
    }

    fn style(ex: Absorb) -> MaterialStyle {
        MaterialStyle {
            color: [1.0; 3],
            scatter: 1.0,
            absorb_ex: ex,
            absorb_em: Absorb::Scalar(0.1),
            visible: true,
        }
    }

    fn scene(styles: Vec<MaterialStyle>) -> Scene {
        Scene {
            channels: styles
                .into_iter()
                .map(|material| ChannelStyle {
                    window: [0.0, 3.0],
                    material,
                })
                .collect(),
            labels: None,
            light: Light {
                direction: DVec3::Z,
                intensity: 1.0,
            },
            camera: Camera::default(),
            exposure: 1.0,
            background: [0.0; 3],
            table: None,
            probe: None,
        }
    }

    #[test]
    fn scalar_absorption_shares_one_field() {
        let s = scene(vec![style(Absorb::Scalar(0.1)), style(Absorb::Scalar(0.1))]);
        let m = build(&s, &volume(2), &[]).unwrap();
        assert_eq!(m.light.len(), 1);
        assert_eq!(m.emission.len(), 1);
        assert_eq!(m.materials[1].absorb_ex, vec![0.1, 0.1]);
    }

    #[test]
    fn wrong_list_length_names_the_key() {
        let s = scene(vec![
            style(Absorb::Scalar(0.1)),
            style(Absorb::PerMaterial(vec![0.1])),
        ]);
        let err = build(&s, &volume(2), &[]).unwrap_err();
        assert!(
            matches!(&err, SceneError::Invalid { key, .. } if key == "channels[1].absorb_ex"),
            "{err}"
        );
    }

    #[test]
    fn equal_emission_columns_give_the_mean_no_group_of_its_own() {
        // Three materials absorbing emission alike at 0.1: (0.1 + 0.1 + 0.1) / 3 is not 0.1
        // in f64, the mean column must still be the one group's.
        let materials: Vec<Material> = (0..3)
            .map(|c| Material {
                source: MaterialSource::Grey { channel: c },
                color: [1.0; 3],
                scatter: 1.0,
                absorb_ex: vec![0.2; 3],
                absorb_em: vec![0.1; 3],
                visible: true,
            })
            .collect();
        let m = group(materials, None, false, true);
        assert_eq!(m.emission.len(), 1);
        assert_eq!(m.mean_group, Some(0));
    }

    #[test]
    fn invisible_material_drops_out_of_columns_and_means() {
        let mut a = style(Absorb::PerMaterial(vec![0.1, 0.5]));
        a.absorb_em = Absorb::PerMaterial(vec![0.2, 0.9]);
        let mut b = style(Absorb::PerMaterial(vec![0.3, 0.7]));
        b.visible = false;
        let mut s = scene(vec![a, b]);
        s.background = [1.0, 1.0, 1.0];
        let m = build(&s, &volume(2), &[]).unwrap();
        assert_eq!(m.light.of_material, vec![Some(0), None]);
        assert_eq!(m.light.columns, vec![vec![0.1, 0.0]]);
        assert_eq!(m.visible_count, 1);
        // T̄'s column is material 0's own emission column: shared, one group.
        assert_eq!(m.emission.columns, vec![vec![0.2, 0.0]]);
        assert_eq!(m.mean_group, Some(0));
    }

    #[test]
    fn labels_from_data_and_scene_are_numbered_ascending() {
        let mut v = volume(2);
        v.channels[1].kind = ChannelKind::Label;
        v.channels[1].data = ChannelData::U8(vec![0, 7, 3, 7]);
        let s = scene(vec![style(Absorb::Scalar(0.1))]);
        let labels = label_values_in_data(&v, 1);
        assert_eq!(labels, vec![3, 7]);
        let m = build(&s, &v, &labels).unwrap();
        let sources: Vec<_> = m.materials.iter().map(|m| m.source).collect();
        assert_eq!(
            sources,
            vec![
                MaterialSource::Grey { channel: 0 },
                MaterialSource::Label { value: 3 },
                MaterialSource::Label { value: 7 },
            ]
        );
    }
}
