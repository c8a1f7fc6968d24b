//! The probe (SPEC §3.6): scan conversion, measurements against the sample's known geometry,
//! and `sfpview probe`.

use crate::sample::bundled;
use glam::DVec3;
use sfpview::probe::{self, ProbeMeasurement, scan_convert};
use sfpview::scene::defaults::default_probe_material;
use sfpview::scene::{Probe, defaults, json};
use sfpview::volume::{Channel, ChannelData, ChannelKind, SourceInfo, Volume};
use std::process::Command;

fn probe(a: DVec3, b: Option<DVec3>, radius_um: f64) -> Probe {
    Probe {
        a_um: a,
        b_um: b,
        radius_um,
        material: default_probe_material(),
    }
}

/// A probe across the sample's vessel: perpendicular to its axis, in the horizontal plane
/// through the axis, centred on it, `half_um` either side.
fn across_vessel(half_um: f64) -> (Probe, f64) {
    let t = sfpview::sample::truth();
    let d = DVec3::from(t.vessel_direction());
    let a0 = DVec3::from(t.vessel_axis_um[0]);
    let centre = a0 + d * ((13.0 - a0.x) / d.x);
    let across = DVec3::new(-d.y, d.x, 0.0)
        .try_normalize()
        .expect("the vessel is not vertical");
    let p = probe(
        centre - across * half_um,
        Some(centre + across * half_um),
        0.3,
    );
    (p, t.vessel_radius_um)
}

/// Index of the largest value of a 3-sample running mean over `range`.
fn peak(profile: &[Option<f64>], range: std::ops::Range<usize>) -> usize {
    let smooth = |k: usize| -> f64 {
        (k.saturating_sub(1)..=(k + 1).min(profile.len() - 1))
            .map(|i| profile[i].expect("profile inside the box"))
            .sum::<f64>()
    };
    range
        .max_by(|&a, &b| smooth(a).total_cmp(&smooth(b)))
        .expect("a non-empty range")
}

#[test]
fn probe_across_the_vessel_finds_its_wall_at_the_true_radius() {
    let volume = bundled();
    let (p, radius_um) = across_vessel(4.0);
    let m = probe::measure(volume, &p, None);
    let step = m.profile_step_um;
    let n = m.profile_distance_um.len();
    assert_eq!(n, 101, "8 µm every 0.08 µm, both ends included");
    let vessel = &m.channels[0].profile;
    let mid = n / 2;
    let left = peak(vessel, 0..mid);
    let right = peak(vessel, mid + 1..n);
    let centre_um = 4.0;
    let voxel_um = 0.16;
    for (side, k) in [("near a", left), ("near b", right)] {
        let r = (m.profile_distance_um[k] - centre_um).abs();
        assert!(
            (r - radius_um).abs() <= 1.5 * voxel_um,
            "wall {side} at {r:.3} µm from the axis, truth {radius_um} (step {step})"
        );
    }
    // The lumen between the walls is darker than either wall.
    let lumen = vessel[mid].unwrap();
    assert!(lumen < 0.5 * vessel[left].unwrap().min(vessel[right].unwrap()));
    // Every sample of this probe is inside the box.
    assert!(
        m.channels
            .iter()
            .all(|c| c.profile.iter().all(Option::is_some))
    );
}

#[test]
fn profile_spacing_length_and_index_coordinates_are_exact() {
    let volume = bundled();
    let s = volume.spacing_um();
    // Ends on voxel centres: index coordinates are whole numbers.
    let a = DVec3::new(10.5 * s[0], 20.5 * s[1], 3.5 * s[2]);
    let b = DVec3::new(40.5 * s[0], 60.5 * s[1], 13.5 * s[2]);
    let m = probe::measure(volume, &probe(a, Some(b), 0.5), None);
    assert_eq!(m.a_index, [10.0, 20.0, 3.0]);
    assert_eq!(m.b_index, [40.0, 60.0, 13.0]);
    assert_eq!(m.a_um, a.to_array());
    assert_eq!(m.b_um, b.to_array());
    let length = (b - a).length();
    assert_eq!(m.length_um, length);
    assert_eq!(m.radius_um, 0.5);
    assert_eq!(m.profile_step_um, 0.08);
    let n = m.profile_distance_um.len();
    assert_eq!(n, (length / 0.08).floor() as usize + 1);
    for (k, d) in m.profile_distance_um.iter().enumerate() {
        assert_eq!(*d, k as f64 * 0.08);
    }
    assert!(*m.profile_distance_um.last().unwrap() <= length);
    assert!(length - m.profile_distance_um.last().unwrap() < 0.08);
    assert!(!m.profile_truncated);
    // On voxel centres, the interpolated raw value is the voxel's value.
    for (c, ch) in m.channels.iter().enumerate() {
        let data = &volume.channels[c].data;
        assert_eq!(ch.value_at_a, Some(data.get_f64(volume.index(10, 20, 3))));
        assert_eq!(ch.value_at_b, Some(data.get_f64(volume.index(40, 60, 13))));
        assert_eq!(ch.profile[0], ch.value_at_a);
        assert_eq!(ch.profile.len(), n);
        assert_eq!(ch.kind, "grey");
    }
    assert_eq!(m.channels[1].name.as_deref(), Some("nerve"));
}

#[test]
fn point_probe_and_probe_outside_the_box() {
    let volume = bundled();
    let a = DVec3::new(5.0, 6.0, 2.0);
    for b in [None, Some(a)] {
        let m = probe::measure(volume, &probe(a, b, 0.4), None);
        assert_eq!(m.b_um, m.a_um);
        assert_eq!(m.length_um, 0.0);
        assert_eq!(m.profile_distance_um, vec![0.0]);
        for ch in &m.channels {
            assert!(ch.value_at_a.is_some());
            assert_eq!(ch.value_at_a, ch.value_at_b);
            assert_eq!(ch.profile, vec![ch.value_at_a]);
        }
    }
    // From outside the box into it: null outside, values inside.
    let m = probe::measure(
        volume,
        &probe(
            DVec3::new(-1.0, 5.0, 3.0),
            Some(DVec3::new(1.0, 5.0, 3.0)),
            0.2,
        ),
        None,
    );
    let ch = &m.channels[0];
    assert_eq!(ch.value_at_a, None);
    assert!(ch.value_at_b.is_some());
    for (d, v) in m.profile_distance_um.iter().zip(&ch.profile) {
        // x = −1 + d; the box starts at x = 0.
        assert_eq!(v.is_some(), -1.0 + d >= 0.0, "at distance {d}");
    }
    let json = serde_json::to_value(&m).unwrap();
    assert!(json["channels"][0]["value_at_a"].is_null());
    assert!(json["channels"][0]["profile"][0].is_null());
}

#[test]
fn trilinear_for_grey_and_nearest_for_labels() {
    let ramp: Vec<u16> = (0..4 * 3 * 2).map(|i| i as u16 * 10).collect();
    let labels: Vec<u16> = (0..4 * 3 * 2).map(|i| (i % 4) as u16 + 1).collect();
    let volume = Volume {
        dims: [4, 3, 2],
        voxel_size_um: Some([1.0, 2.0, 4.0]),
        channels: vec![
            Channel {
                name: None,
                kind: ChannelKind::Grey,
                data: ChannelData::U16(ramp),
            },
            Channel {
                name: Some("cells".to_owned()),
                kind: ChannelKind::Label,
                data: ChannelData::U16(labels),
            },
        ],
        source: SourceInfo::generated(),
    };
    // Index coordinates (1.3, 0, 0) → x = 1.8 µm; (0.7, 0, 0) → x = 1.2 µm.
    let a = DVec3::new(1.8, 1.0, 2.0);
    let scene = json::parse(
        r#"{"probe": {"a": [1.8, 1.0, 2.0], "b": [1.2, 1.0, 2.0]}}"#,
        &volume,
    )
    .unwrap();
    assert_eq!(scene.labels.as_ref().map(|l| l.channel), Some(1));
    let m: ProbeMeasurement = probe::measure_scene(&volume, &scene).unwrap();
    assert_eq!(m.a_um, a.to_array());
    let grey = &m.channels[0];
    assert!((grey.value_at_a.unwrap() - 13.0).abs() < 1e-9);
    assert!((grey.value_at_b.unwrap() - 7.0).abs() < 1e-9);
    let label = &m.channels[1];
    assert_eq!(label.kind, "label");
    assert_eq!(label.value_at_a, Some(2.0));
    assert_eq!(label.value_at_b, Some(2.0));
    // Beyond the last centre, inside the box: clamp to the edge voxel.
    let edge = probe::measure(
        &volume,
        &probe(DVec3::new(3.9, 5.9, 7.9), None, 0.1),
        Some(1),
    );
    assert_eq!(edge.channels[0].value_at_a, Some(f64::from(23_u16 * 10)));
    assert_eq!(edge.channels[1].value_at_a, Some(4.0));
    // No probe in the scene: nothing to measure.
    assert!(probe::measure_scene(&volume, &defaults::default_scene(&volume)).is_none());
}

#[test]
fn scan_conversion_on_the_sample() {
    let volume = bundled();
    let s = volume.spacing_um();
    let w = 0.16;
    let a = DVec3::new(5.0, 5.0, 3.0);
    let b = DVec3::new(9.0, 6.0, 3.5);
    let r = 0.5;
    let block = scan_convert(&probe(a, Some(b), r), volume.dims, s);
    // The segment's bounding box grown by r + w, in voxels whose centres lie inside it.
    for axis in 0..3 {
        let lo_um = a[axis].min(b[axis]) - (r + w);
        let hi_um = a[axis].max(b[axis]) + (r + w);
        let lo = block.lo[axis];
        let hi = block.hi[axis];
        assert!((lo as f64 + 0.5) * s[axis] >= lo_um - 1e-12, "axis {axis}");
        assert!(
            lo == 0 || (lo as f64 - 0.5) * s[axis] < lo_um,
            "axis {axis}"
        );
        assert!((hi as f64 - 0.5) * s[axis] <= hi_um + 1e-12, "axis {axis}");
        assert!((hi as f64 + 0.5) * s[axis] > hi_um, "axis {axis}");
    }
    let size = block.size();
    assert_eq!(block.density.len(), size[0] * size[1] * size[2]);
    // Density 1 on the segment, 0 at the block's corners, in [0, 1] everywhere.
    let on = |p: DVec3| [0, 1, 2].map(|a| (p[a] / s[a]).floor() as usize);
    assert_eq!(block.density_at(on((a + b) * 0.5)), 1.0);
    assert_eq!(block.density_at(block.lo), 0.0);
    assert!(block.density.iter().all(|d| (0.0..=1.0).contains(d)));
    // The volume of the capsule, counted in voxels, is close to π r²·L + 4/3 π r³ plus the
    // half-width ramp.
    let voxel_volume = s[0] * s[1] * s[2];
    let counted: f64 = block.density.iter().map(|&d| f64::from(d)).sum::<f64>() * voxel_volume;
    let r_mid = r + w / 2.0;
    let length = (b - a).length();
    let expected = std::f64::consts::PI * r_mid * r_mid * length
        + 4.0 / 3.0 * std::f64::consts::PI * r_mid.powi(3);
    assert!(
        (counted / expected - 1.0).abs() < 0.05,
        "{counted} vs {expected}"
    );
}

fn sfpview() -> Command {
    Command::new(env!("CARGO_BIN_EXE_sfpview"))
}

fn temp_scene(name: &str, text: &str) -> tempfile::TempPath {
    let mut f = tempfile::Builder::new()
        .prefix(name)
        .suffix(".json")
        .tempfile()
        .expect("a temp file");
    std::io::Write::write_all(&mut f, text.as_bytes()).expect("written");
    f.into_temp_path()
}

#[test]
fn cli_prints_the_measurements_as_json() {
    let (p, _) = across_vessel(4.0);
    let a = p.a_um;
    let b = p.b_um.unwrap();
    let scene = temp_scene(
        "probe",
        &format!(
            r#"{{"probe": {{"a": [{}, {}, {}], "b": [{}, {}, {}], "radius": 0.3}}}}"#,
            a.x, a.y, a.z, b.x, b.y, b.z
        ),
    );
    let out = sfpview()
        .args(["probe", "--sample", "--json", "--scene"])
        .arg(&scene)
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let json: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    let expected = serde_json::to_value(probe::measure(bundled(), &p, None)).unwrap();
    assert_eq!(json, expected);
    assert_eq!(json["channels"][0]["name"], "vessel");
    assert_eq!(json["profile_step_um"], 0.08);

    // The readable form names the ends and the channels.
    let out = sfpview()
        .args(["probe", "--sample", "--scene"])
        .arg(&scene)
        .output()
        .unwrap();
    assert!(out.status.success());
    let text = String::from_utf8(out.stdout).unwrap();
    assert!(text.contains("length: 8.0000 um"), "{text}");
    assert!(text.contains("channel 1 (nerve, grey)"), "{text}");
}

#[test]
fn cli_errors_are_one_line_naming_the_problem() {
    let no_probe = temp_scene("noprobe", r#"{"exposure": 2}"#);
    let bad = temp_scene("bad", r#"{"probe": {"radius": -1}}"#);
    let cases: Vec<(Vec<std::ffi::OsString>, &str)> = vec![
        (vec!["probe".into(), "--sample".into()], "--scene"),
        (
            vec![
                "probe".into(),
                "--sample".into(),
                "--scene".into(),
                no_probe.as_os_str().into(),
            ],
            "no `probe` key",
        ),
        (
            vec![
                "probe".into(),
                "--sample".into(),
                "--scene".into(),
                bad.as_os_str().into(),
            ],
            "probe.radius",
        ),
        (
            vec![
                "probe".into(),
                "--sample".into(),
                "--scene".into(),
                "/nonexistent/s.json".into(),
            ],
            "/nonexistent/s.json",
        ),
    ];
    for (args, needle) in cases {
        let out = sfpview().args(&args).output().unwrap();
        assert!(!out.status.success(), "{args:?} succeeded");
        let stderr = String::from_utf8_lossy(&out.stderr);
        assert!(stderr.starts_with("error: "), "{args:?}: {stderr}");
        assert_eq!(stderr.trim_end().lines().count(), 1, "{args:?}: {stderr}");
        assert!(
            stderr.contains(needle),
            "{args:?}: `{stderr}` misses `{needle}`"
        );
        assert!(out.stdout.is_empty());
    }
}
