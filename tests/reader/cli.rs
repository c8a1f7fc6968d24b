//! `sfpview info PATH [--json]` through the binary (SPEC §6).

use super::writer::{self, Page};
use super::{hand_page, put, tmp};
use std::process::Command;

fn info(args: &[&str]) -> (i32, String, String) {
    let out = Command::new(env!("CARGO_BIN_EXE_sfpview"))
        .arg("info")
        .args(args)
        .output()
        .unwrap();
    (
        out.status.code().unwrap_or(-1),
        String::from_utf8(out.stdout).unwrap(),
        String::from_utf8(out.stderr).unwrap(),
    )
}

#[test]
fn info_json_is_specs_object_in_order() {
    let d = tmp();
    let mut page = hand_page(5, 4, 1, 2, 1, 0);
    page.description = Some("ImageJ=1.54f\nimages=2\nslices=2\nunit=um\nspacing=0.5\n".to_owned());
    page.resolution = Some((4.0, 4.0, 1));
    let pages = vec![page, hand_page(5, 4, 1, 2, 1, 1)];
    let p = put(
        d.path(),
        "ij.tif",
        &writer::write(&writer::File {
            pages,
            ..Default::default()
        }),
    );
    let (code, out, err) = info(&[p.to_str().unwrap(), "--json"]);
    assert_eq!(code, 0, "{err}");
    // Keys in SPEC order; integers print as integers.
    let keys = [
        "\"width\":5",
        "\"height\":4",
        "\"depth\":2",
        "\"channels\":1",
        "\"dtype\":\"uint16\"",
        "\"voxel_size\":[0.25,0.25,0.5]",
        "\"channel_stats\":[{\"min\":",
    ];
    let mut at = 0;
    for k in keys {
        let i = out[at..]
            .find(k)
            .unwrap_or_else(|| panic!("{k} not in order in {out}"));
        at += i + k.len();
    }
    let v: serde_json::Value = serde_json::from_str(&out).unwrap();
    let st = &v["channel_stats"][0];
    let values: Vec<f64> = (0..40)
        .map(|i| super::hand_value(1, 0, i / 20, i % 20))
        .collect();
    let mean = values.iter().sum::<f64>() / 40.0;
    assert_eq!(
        st["min"].as_f64().unwrap(),
        values.iter().copied().fold(f64::INFINITY, f64::min)
    );
    assert_eq!(
        st["max"].as_f64().unwrap(),
        values.iter().copied().fold(0.0, f64::max)
    );
    assert!((st["mean"].as_f64().unwrap() - mean).abs() < 1e-9);
    assert!(st["min"].is_u64());
}

#[test]
fn info_json_null_voxel_size_and_all_nan_channel() {
    let d = tmp();
    let data: Vec<u8> = (0..8)
        .flat_map(|i| {
            let pair = [f32::NAN, i as f32];
            pair.into_iter().flat_map(f32::to_le_bytes)
        })
        .collect();
    let page = Page::new(4, 2, 2, 4, 3, data);
    let p = put(
        d.path(),
        "nan.tif",
        &writer::write(&writer::File {
            pages: vec![page],
            ..Default::default()
        }),
    );
    let (code, out, err) = info(&[p.to_str().unwrap(), "--json"]);
    assert_eq!(code, 0, "{err}");
    let v: serde_json::Value = serde_json::from_str(&out).unwrap();
    assert!(v["voxel_size"].is_null());
    assert_eq!(v["dtype"], "float32");
    assert!(v["channel_stats"][0]["min"].is_null() && v["channel_stats"][0]["mean"].is_null());
    assert_eq!(v["channel_stats"][1]["max"].as_f64(), Some(7.0));
    assert_eq!(v["channel_stats"][1]["mean"].as_f64(), Some(3.5));
}

#[test]
fn info_summary_is_readable() {
    let d = tmp();
    let mut page = hand_page(5, 4, 1, 2, 1, 0);
    page.description =
        Some("ImageJ=1.54f\nimages=3\nslices=1\nframes=3\nunit=\\u00B5m\n".to_owned());
    page.resolution = Some((2.0, 2.0, 1));
    let pages = vec![
        page,
        hand_page(5, 4, 1, 2, 1, 1),
        hand_page(5, 4, 1, 2, 1, 2),
    ];
    let p = put(
        d.path(),
        "t.tif",
        &writer::write(&writer::File {
            pages,
            ..Default::default()
        }),
    );
    let (code, out, err) = info(&[p.to_str().unwrap()]);
    assert_eq!(code, 0, "{err}");
    for want in [
        "ImageJ hyperstack",
        "5 × 4 × 1 voxels",
        "uint16",
        "0.5 × 0.5 × 1 µm",
        "2.5 × 2 × 1 µm",
        "time points  3 (only the first is loaded)",
        "compression  none",
        "min 0",
    ] {
        assert!(out.contains(want), "{want:?} not in:\n{out}");
    }
}

#[test]
fn info_errors_are_one_line_naming_the_file() {
    let d = tmp();
    let p = put(d.path(), "text.tif", b"This is not a TIFF file at all.");
    let (code, out, err) = info(&[p.to_str().unwrap(), "--json"]);
    assert_ne!(code, 0);
    assert!(out.is_empty());
    let lines: Vec<&str> = err.lines().collect();
    assert_eq!(lines.len(), 1, "{err}");
    assert!(lines[0].starts_with("error: "), "{err}");
    assert!(
        lines[0].contains("text.tif") && lines[0].contains("not a TIFF"),
        "{err}"
    );
    let (code, _, err) = info(&[d.path().join("missing.tif").to_str().unwrap()]);
    assert_ne!(code, 0);
    assert!(
        err.starts_with("error: ") && err.contains("missing.tif"),
        "{err}"
    );
    // The OS's reason once, not repeated by the context chain.
    let reason = err.trim_end().rsplit(": ").next().unwrap_or_default();
    assert_eq!(err.matches(reason).count(), 1, "{err}");
}
