//! The probe's measurement and profile as one CSV table (Copy and Export… in the probe
//! section).
//!
//! One header row, then one row per point: `a`, `b`, then every profile sample (`profile`),
//! each with its distance from `a`, its position in µm and in voxel index coordinates
//! (`p/s − ½`, SPEC §3.6) and every channel's raw value there (label channels: the label
//! number; empty outside the box). The length is the distance of row `b`. Numbers are written
//! in full (the shortest text that reads back to the same `f64`), so they equal those of
//! `sfpview probe --json` for the same scene. Columns are named `…_um`, or `…_px` when the
//! file states no voxel size.

use super::SfpApp;
use crate::probe::measure::ProbeMeasurement;
use crate::volume::grid;
use std::fmt::Write as _;

/// The CSV of the current measurement (see [`super::csv`]), if there is a probe.
pub fn csv_text(app: &SfpApp) -> Option<String> {
    let doc = app.doc.as_ref()?;
    let m = app.measurement.as_ref()?;
    let names: Vec<String> = (0..doc.volume.channels.len())
        .map(|c| doc.channel_name(c))
        .collect();
    let suffix = if doc.volume.voxel_size_um.is_some() {
        "um"
    } else {
        "px"
    };
    Some(measurement_csv(
        &m.measurement,
        doc.volume.spacing_um(),
        &names,
        suffix,
    ))
}

/// The CSV text of `m`, measured on a volume of voxel size `spacing_um`; `channel_names[c]`
/// heads channel `c`'s column, `unit_suffix` is `"um"` or `"px"`.
pub fn measurement_csv(
    m: &ProbeMeasurement,
    spacing_um: [f64; 3],
    channel_names: &[String],
    unit_suffix: &str,
) -> String {
    let mut out = String::new();
    let u = unit_suffix;
    let _ = write!(
        out,
        "point,distance_{u},x_{u},y_{u},z_{u},x_index,y_index,z_index"
    );
    for c in &m.channels {
        let name = channel_names
            .get(c.channel)
            .cloned()
            .unwrap_or_else(|| format!("channel {}", c.channel));
        out.push(',');
        out.push_str(&field(&name));
    }
    out.push('\n');
    let row =
        |out: &mut String, point: &str, distance: f64, pos: [f64; 3], values: Vec<Option<f64>>| {
            let index = grid::index_coords(pos, spacing_um);
            let _ = write!(
                out,
                "{point},{distance},{},{},{},{},{},{}",
                pos[0], pos[1], pos[2], index[0], index[1], index[2]
            );
            for v in values {
                out.push(',');
                if let Some(v) = v {
                    let _ = write!(out, "{v}");
                }
            }
            out.push('\n');
        };
    let at_a = m.channels.iter().map(|c| c.value_at_a).collect();
    let at_b = m.channels.iter().map(|c| c.value_at_b).collect();
    row(&mut out, "a", 0.0, m.a_um, at_a);
    row(&mut out, "b", m.length_um, m.b_um, at_b);
    let dir = direction(m);
    for (k, &d) in m.profile_distance_um.iter().enumerate() {
        let pos = std::array::from_fn(|i| m.a_um[i] + dir[i] * d);
        let values = m
            .channels
            .iter()
            .map(|c| c.profile.get(k).copied().flatten())
            .collect();
        row(&mut out, "profile", d, pos, values);
    }
    out
}

/// The unit direction from `a` to `b` (zero for a point).
fn direction(m: &ProbeMeasurement) -> [f64; 3] {
    if m.length_um > 0.0 {
        std::array::from_fn(|i| (m.b_um[i] - m.a_um[i]) / m.length_um)
    } else {
        [0.0; 3]
    }
}

/// A CSV field: quoted when it holds a comma, a quote or a line break.
fn field(text: &str) -> String {
    if text.contains([',', '"', '\n', '\r']) {
        format!("\"{}\"", text.replace('"', "\"\""))
    } else {
        text.to_owned()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::probe::measure::measure;
    use crate::scene::defaults::default_probe;
    use glam::DVec3;

    #[test]
    fn the_table_has_both_ends_and_every_profile_sample() {
        let v = crate::sample::bundled();
        let mut probe = default_probe(&v);
        probe.a_um = DVec3::new(5.0, 6.0, 2.0);
        probe.b_um = Some(DVec3::new(8.0, 10.0, 2.0));
        let m = measure(&v, &probe, None);
        let names = vec!["vessel".to_owned(), "ner,ve".to_owned()];
        let text = measurement_csv(&m, v.spacing_um(), &names, "um");
        let lines: Vec<&str> = text.lines().collect();
        assert_eq!(
            lines[0],
            "point,distance_um,x_um,y_um,z_um,x_index,y_index,z_index,vessel,\"ner,ve\""
        );
        assert_eq!(lines.len(), 3 + m.profile_distance_um.len());
        let b: Vec<&str> = lines[2].split(',').collect();
        assert_eq!(b[0], "b");
        assert_eq!(b[1].parse::<f64>().unwrap(), m.length_um);
        assert_eq!(b[1].parse::<f64>().unwrap(), 5.0);
        let b_index: Vec<f64> = b[5..8].iter().map(|x| x.parse().unwrap()).collect();
        for i in 0..3 {
            assert!((b_index[i] - m.b_index[i]).abs() < 1e-9, "{b_index:?}");
        }
        assert_eq!(
            b[8].parse::<f64>().unwrap(),
            m.channels[0].value_at_b.unwrap()
        );
        let last: Vec<&str> = lines.last().unwrap().split(',').collect();
        assert_eq!(last[0], "profile");
        let k = m.profile_distance_um.len() - 1;
        assert_eq!(
            last[9].parse::<f64>().unwrap(),
            m.channels[1].profile[k].unwrap()
        );
    }

    #[test]
    fn values_outside_the_box_are_empty() {
        let v = crate::sample::bundled();
        let mut probe = default_probe(&v);
        probe.a_um = DVec3::new(-5.0, 1.0, 1.0);
        probe.b_um = None;
        let m = measure(&v, &probe, None);
        let text = measurement_csv(&m, v.spacing_um(), &[], "px");
        let a = text.lines().nth(1).unwrap();
        assert!(a.starts_with("a,0,-5,1,1,"), "{a}");
        assert!(a.ends_with(",,"), "two empty channel values: {a}");
        assert!(text.starts_with("point,distance_px,x_px"));
    }
}
