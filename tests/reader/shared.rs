//! `../shared`: the corpus (`valid/expected.json`, `bad/manifest.json`) and the real stacks of
//! `data/README.md`. Skipped, saying so, when `../shared` is absent (failed under `SFPVIEW_REQUIRE_SHARED=1`).

use super::load;
use serde_json::Value;
use sfpview::volume::Volume;
use sfpview::volume::stats::{self, ChannelStats};
use std::path::PathBuf;

/// `../shared/{sub}`; absent, the test passes with nothing checked unless
/// `SFPVIEW_REQUIRE_SHARED=1` (see `util::require_shared`).
fn shared(sub: &str) -> Option<PathBuf> {
    crate::util::require_shared_file(sub)
}

fn rel_ok(a: f64, e: f64, tol: f64) -> bool {
    (a - e).abs() <= tol * e.abs().max(1e-300)
}

/// Compare a loaded volume with an expected-JSON object; returns the differences.
fn compare(v: &Volume, st: &[ChannelStats], exp: &Value) -> Vec<String> {
    let mut errs = Vec::new();
    let dims = [
        ("width", v.dims[0]),
        ("height", v.dims[1]),
        ("depth", v.dims[2]),
        ("channels", v.channels.len()),
    ];
    for (k, got) in dims {
        if let Some(want) = exp.get(k).and_then(Value::as_u64)
            && want != got as u64
        {
            errs.push(format!("{k} {got} != {want}"));
        }
    }
    if let Some(want) = exp.get("dtype").and_then(Value::as_str)
        && want != v.sample_type().name()
    {
        errs.push(format!("dtype {} != {want}", v.sample_type().name()));
    }
    if let Some(want) = exp.get("voxel_size") {
        match (want.as_array(), v.voxel_size_um) {
            (None, None) => {}
            (Some(w), Some(g)) if w.len() == 3 => {
                for a in 0..3 {
                    let e = w[a].as_f64().unwrap_or(f64::NAN);
                    if !rel_ok(g[a], e, 1e-3) {
                        errs.push(format!("voxel_size {g:?} != {want}"));
                        break;
                    }
                }
            }
            (w, g) => errs.push(format!("voxel_size {g:?} != {w:?}")),
        }
    }
    if let Some(want) = exp.get("channel_stats").and_then(Value::as_array) {
        if want.len() != st.len() {
            errs.push(format!("{} channel stats, want {}", st.len(), want.len()));
        }
        for (i, (s, w)) in st.iter().zip(want).enumerate() {
            for (k, got, tol) in [
                ("min", s.min, 1e-6),
                ("max", s.max, 1e-6),
                ("mean", s.mean, 1e-4),
            ] {
                let e = w.get(k).and_then(Value::as_f64).unwrap_or(f64::NAN);
                if !got.is_some_and(|g| rel_ok(g, e, tol)) {
                    errs.push(format!("channel {i} {k} {got:?} != {e}"));
                }
            }
        }
    }
    errs
}

#[test]
fn corpus_valid_files_match_expected() {
    let Some(dir) = shared("corpus/valid") else {
        return;
    };
    let expected: Value =
        serde_json::from_str(&std::fs::read_to_string(dir.join("expected.json")).unwrap()).unwrap();
    let files = expected["files"].as_object().unwrap();
    assert!(!files.is_empty());
    for (name, exp) in files {
        let v = load(&dir.join(name)).unwrap_or_else(|e| panic!("{name}: {e}"));
        let st = stats::volume_stats(&v);
        let errs = compare(&v, &st, exp);
        assert!(errs.is_empty(), "{name}: {errs:?}");
    }
}

#[test]
fn corpus_bad_files_behave_per_manifest() {
    let Some(dir) = shared("corpus/bad") else {
        return;
    };
    // Python's json writes NaN, which is not JSON; the NaN mode is not checked here.
    let text = std::fs::read_to_string(dir.join("manifest.json"))
        .unwrap()
        .replace("NaN", "null");
    let manifest: Value = serde_json::from_str(&text).unwrap();
    for (name, m) in manifest["files"].as_object().unwrap() {
        let result = load(&dir.join(name));
        match m["category"].as_str().unwrap() {
            "reject" => assert!(result.is_err(), "{name} should be rejected"),
            "either" => {
                if let Ok(v) = result {
                    let errs = compare(&v, &stats::volume_stats(&v), &m["open_expect"]);
                    assert!(errs.is_empty(), "{name}: {errs:?}");
                }
            }
            "valid-but-nasty" => {
                let v = result.unwrap_or_else(|e| panic!("{name}: {e}"));
                let mut exp = m["open_expect"].clone();
                exp["channel_stats"] = m["modes"]["nan-skipped"].clone();
                let errs = compare(&v, &stats::volume_stats(&v), &exp);
                assert!(errs.is_empty(), "{name}: {errs:?}");
            }
            other => panic!("unknown category {other}"),
        }
    }
}

/// The real stacks of `../shared/data/README.md`: dims, voxel sizes and statistics.
#[test]
fn real_stacks_match_their_readme() {
    let Some(dir) = shared("data") else {
        return;
    };
    type Row = (
        &'static str,
        [usize; 4],
        &'static str,
        Option<[f64; 3]>,
        &'static [(f64, f64, f64)],
    );
    let rows: [Row; 4] = [
        (
            "xyzc_16bit__dna_conf_wf.tif",
            [133, 130, 45, 2],
            "uint16",
            Some([0.511878, 0.511878, 0.499413]),
            &[(0.0, 61711.0, 448.143), (608.0, 7480.0, 965.154)],
        ),
        (
            "xyz_calibrated_16bit__golgi_bfa.tif",
            [147, 137, 25, 1],
            "uint16",
            Some([0.351435, 0.351435, 0.3876]),
            &[(0.0, 14421.0, 57.248)],
        ),
        (
            "xyzc_16bit__spots.tif",
            [89, 88, 17, 2],
            "uint16",
            Some([0.0941345, 0.0941345, 0.4]),
            &[(208.0, 54004.0, 1174.104), (208.0, 54004.0, 1191.447)],
        ),
        (
            "platynereis_tp7_nuclei_gt_labels.tif",
            [256, 256, 103, 1],
            "int32",
            None,
            &[],
        ),
    ];
    for (name, dims, dtype, voxel, want) in rows {
        let v = load(&dir.join(name)).unwrap_or_else(|e| panic!("{name}: {e}"));
        assert_eq!(
            [v.dims[0], v.dims[1], v.dims[2], v.channels.len()],
            dims,
            "{name}"
        );
        assert_eq!(v.sample_type().name(), dtype, "{name}");
        match (voxel, v.voxel_size_um) {
            (None, None) => {}
            (Some(w), Some(g)) => {
                for a in 0..3 {
                    assert!(rel_ok(g[a], w[a], 1e-5), "{name}: voxel {g:?} != {w:?}");
                }
            }
            (w, g) => panic!("{name}: voxel {g:?} != {w:?}"),
        }
        let st = stats::volume_stats(&v);
        for (c, &(min, max, mean)) in want.iter().enumerate() {
            assert_eq!(
                (st[c].min, st[c].max),
                (Some(min), Some(max)),
                "{name} channel {c}"
            );
            // The README rounds means to 3 decimals.
            assert!(
                (st[c].mean.unwrap() - mean).abs() <= 5e-4,
                "{name} channel {c}: mean {:?}",
                st[c].mean
            );
        }
        if name.starts_with("platynereis") {
            // 36 labels, ids 1..37 with 34 missing; min 0 max 37; offered as labels.
            assert_eq!((st[0].min, st[0].max), (Some(0.0), Some(37.0)));
            let sfpview::volume::ChannelData::I32(data) = &v.channels[0].data else {
                panic!("not int32");
            };
            let mut ids: Vec<i32> = data.iter().copied().filter(|&x| x != 0).collect();
            ids.sort_unstable();
            ids.dedup();
            assert_eq!(ids.len(), 36);
            assert!(!ids.contains(&34));
            assert!(stats::looks_like_labels(&v.channels[0].data, 256));
            assert_eq!(v.source.compression, "Deflate");
        } else {
            assert!(
                !stats::looks_like_labels(&v.channels[0].data, v.dims[0]),
                "{name}"
            );
        }
    }
}
