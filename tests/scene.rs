//! The scene file (SPEC §7): strict parsing, every error naming its key, the defaults.

use crate::sample::bundled;
use glam::DVec3;
use sfpview::error::SceneError;
use sfpview::scene::defaults::{self, SCENE_DEFAULTS_HELP};
use sfpview::scene::json::{self};
use sfpview::scene::{Absorb, Scene};
use sfpview::volume::{Channel, ChannelData, ChannelKind, SourceInfo, Volume};

// Seeded mutations of valid scene files.
mod fuzz;

// Every command-line option through its scene key's rule, through the binary.
mod options;

/// A small volume: `nx × ny × nz` voxels of 0.5 × 0.5 × 1 µm, one channel per entry.
fn volume(channels: Vec<(ChannelKind, ChannelData)>) -> Volume {
    Volume {
        dims: [8, 6, 4],
        voxel_size_um: Some([0.5, 0.5, 1.0]),
        channels: channels
            .into_iter()
            .map(|(kind, data)| Channel {
                name: None,
                kind,
                data,
            })
            .collect(),
        source: SourceInfo::generated(),
    }
}

fn ramp_u16(scale: u16) -> ChannelData {
    ChannelData::U16(
        (0..8 * 6 * 4)
            .map(|i| 100 + (i % 37) as u16 * scale)
            .collect(),
    )
}

/// Two uint16 grey channels.
fn grey2() -> Volume {
    volume(vec![
        (ChannelKind::Grey, ramp_u16(10)),
        (ChannelKind::Grey, ramp_u16(20)),
    ])
}

/// A grey channel and a label channel (as the reader would propose it).
fn grey_and_labels() -> Volume {
    let labels = ChannelData::U16((0..8 * 6 * 4).map(|i| (i % 5) as u16).collect());
    volume(vec![
        (ChannelKind::Grey, ramp_u16(10)),
        (ChannelKind::Label, labels),
    ])
}

fn float1() -> Volume {
    volume(vec![(
        ChannelKind::Grey,
        ChannelData::F32((0..8 * 6 * 4).map(|i| i as f32 * 0.5).collect()),
    )])
}

#[derive(Clone, Copy, Debug)]
enum Expect {
    Unknown,
    Invalid,
}

/// Table-driven: each bad scene, the key its error must name, and the error kind.
#[test]
fn every_error_names_its_key() {
    use Expect::{Invalid, Unknown};
    let grey2 = grey2();
    let float1 = float1();
    let cases: &[(&str, &str, Expect, &Volume)] = &[
        (r#"{"foo": 1}"#, "foo", Unknown, &grey2),
        (
            r#"{"channels": [{"window": [5, 1]}]}"#,
            "channels[0].window",
            Invalid,
            &grey2,
        ),
        (
            r#"{"channels": [{}, {"window": [1, 1]}]}"#,
            "channels[1].window",
            Invalid,
            &grey2,
        ),
        (
            r#"{"channels": [{}, {"window": [1]}]}"#,
            "channels[1].window",
            Invalid,
            &grey2,
        ),
        (
            r#"{"channels": [{}, {"window": [0, "x"]}]}"#,
            "channels[1].window",
            Invalid,
            &grey2,
        ),
        (
            r#"{"channels": [{}, {"colour": [1, 0, 0]}]}"#,
            "channels[1].colour",
            Unknown,
            &grey2,
        ),
        (
            r#"{"channels": [{"color": [1, 0, 1.5]}]}"#,
            "channels[0].color",
            Invalid,
            &grey2,
        ),
        (
            r#"{"channels": [{"color": [1, 0]}]}"#,
            "channels[0].color",
            Invalid,
            &grey2,
        ),
        (
            r#"{"channels": [{"color": [-0.1, 0, 0]}]}"#,
            "channels[0].color",
            Invalid,
            &grey2,
        ),
        (
            r#"{"channels": [{"scatter": -1}]}"#,
            "channels[0].scatter",
            Invalid,
            &grey2,
        ),
        (
            r#"{"channels": [{"absorb_ex": -0.1}]}"#,
            "channels[0].absorb_ex",
            Invalid,
            &grey2,
        ),
        (
            r#"{"channels": [{"absorb_em": [0.1, -2]}]}"#,
            "channels[0].absorb_em",
            Invalid,
            &grey2,
        ),
        (
            r#"{"channels": [{"absorb_em": "a lot"}]}"#,
            "channels[0].absorb_em",
            Invalid,
            &grey2,
        ),
        (
            r#"{"channels": [{"absorb_em": []}]}"#,
            "channels[0].absorb_em",
            Invalid,
            &grey2,
        ),
        (
            r#"{"channels": [{"visible": 1}]}"#,
            "channels[0].visible",
            Invalid,
            &grey2,
        ),
        (r#"{"channels": [{}, {}, {}]}"#, "channels", Invalid, &grey2),
        (r#"{"channels": [{}, {}]}"#, "channels", Invalid, &float1),
        (
            r#"{"channels": {"window": [0, 1]}}"#,
            "channels",
            Invalid,
            &grey2,
        ),
        (r#"{"channels": [5]}"#, "channels[0]", Invalid, &grey2),
        (
            r#"{"light": {"direction": [0, 0, 0]}}"#,
            "light.direction",
            Invalid,
            &grey2,
        ),
        (
            r#"{"light": {"direction": [0, 1]}}"#,
            "light.direction",
            Invalid,
            &grey2,
        ),
        (
            r#"{"light": {"intensity": -1}}"#,
            "light.intensity",
            Invalid,
            &grey2,
        ),
        (
            r#"{"light": {"colour": 1}}"#,
            "light.colour",
            Unknown,
            &grey2,
        ),
        (r#"{"light": [0, 0, 1]}"#, "light", Invalid, &grey2),
        (r#"{"camera": {"zoom": 0}}"#, "camera.zoom", Invalid, &grey2),
        (
            r#"{"camera": {"zoom": -2}}"#,
            "camera.zoom",
            Invalid,
            &grey2,
        ),
        (
            r#"{"camera": {"width": 0}}"#,
            "camera.width",
            Invalid,
            &grey2,
        ),
        (
            r#"{"camera": {"height": 100000}}"#,
            "camera.height",
            Invalid,
            &grey2,
        ),
        (
            r#"{"camera": {"width": 12.5}}"#,
            "camera.width",
            Invalid,
            &grey2,
        ),
        (
            r#"{"camera": {"yaw": "left"}}"#,
            "camera.yaw",
            Invalid,
            &grey2,
        ),
        (
            r#"{"camera": {"pan_y": null}}"#,
            "camera.pan_y",
            Invalid,
            &grey2,
        ),
        (r#"{"camera": {"fov": 30}}"#, "camera.fov", Unknown, &grey2),
        (r#"{"exposure": -0.5}"#, "exposure", Invalid, &grey2),
        (r#"{"exposure": null}"#, "exposure", Invalid, &grey2),
        (
            r#"{"background": [0, 0, 2]}"#,
            "background",
            Invalid,
            &grey2,
        ),
        (r#"{"background": "black"}"#, "background", Invalid, &grey2),
        (r#"{"table": {"gap": -1}}"#, "table.gap", Invalid, &grey2),
        (
            r#"{"table": {"extent": 0}}"#,
            "table.extent",
            Invalid,
            &grey2,
        ),
        (
            r#"{"table": {"albedo": [0.8, 1.2, 0.8]}}"#,
            "table.albedo",
            Invalid,
            &grey2,
        ),
        (
            r#"{"table": {"albedo": 2}}"#,
            "table.albedo",
            Invalid,
            &grey2,
        ),
        (
            r#"{"table": {"mirror": 1.5}}"#,
            "table.mirror",
            Invalid,
            &grey2,
        ),
        (
            r#"{"table": {"mirror": -0.1}}"#,
            "table.mirror",
            Invalid,
            &grey2,
        ),
        (
            r#"{"table": {"mirrror": 0.5}}"#,
            "table.mirrror",
            Unknown,
            &grey2,
        ),
        (r#"{"table": true}"#, "table", Invalid, &grey2),
        (
            r#"{"probe": {"radius": 0}}"#,
            "probe.radius",
            Invalid,
            &grey2,
        ),
        (r#"{"probe": {"a": [1, 2]}}"#, "probe.a", Invalid, &grey2),
        (r#"{"probe": {"b": "end"}}"#, "probe.b", Invalid, &grey2),
        (
            r#"{"probe": {"color": [2, 2, 2]}}"#,
            "probe.color",
            Invalid,
            &grey2,
        ),
        (
            r#"{"probe": {"scatter": -1}}"#,
            "probe.scatter",
            Invalid,
            &grey2,
        ),
        (
            r#"{"probe": {"absorb_ex": -1}}"#,
            "probe.absorb_ex",
            Invalid,
            &grey2,
        ),
        (
            r#"{"probe": {"length": 3}}"#,
            "probe.length",
            Unknown,
            &grey2,
        ),
        (
            r#"{"labels": {"channel": 5}}"#,
            "labels.channel",
            Invalid,
            &grey2,
        ),
        (
            r#"{"labels": {"channel": -1}}"#,
            "labels.channel",
            Invalid,
            &grey2,
        ),
        (
            r#"{"labels": {"channel": 0.5}}"#,
            "labels.channel",
            Invalid,
            &grey2,
        ),
        (
            r#"{"labels": {"channel": 0}}"#,
            "labels.channel",
            Invalid,
            &float1,
        ),
        (
            r#"{"labels": {"materials": {}}}"#,
            "labels.channel",
            Invalid,
            &grey2,
        ),
        (
            r#"{"labels": {"chanel": 0}}"#,
            "labels.chanel",
            Unknown,
            &grey2,
        ),
        (
            r#"{"labels": {"channel": 1, "materials": []}}"#,
            "labels.materials",
            Invalid,
            &grey2,
        ),
        (
            r#"{"labels": {"channel": 1, "materials": {"x": {}}}}"#,
            r#"labels.materials."x""#,
            Invalid,
            &grey2,
        ),
        (
            r#"{"labels": {"channel": 1, "materials": {"0": {}}}}"#,
            r#"labels.materials."0""#,
            Invalid,
            &grey2,
        ),
        (
            r#"{"labels": {"channel": 1, "materials": {"3": {"color": [0, 0, -1]}}}}"#,
            r#"labels.materials."3".color"#,
            Invalid,
            &grey2,
        ),
        (
            r#"{"labels": {"channel": 1, "materials": {"3": {"shine": 1}}}}"#,
            r#"labels.materials."3".shine"#,
            Unknown,
            &grey2,
        ),
        (
            r#"{"labels": {"channel": 1, "materials": {"3": {"visible": "no"}}}}"#,
            r#"labels.materials."3".visible"#,
            Invalid,
            &grey2,
        ),
        // With channel 1 the labels, only one grey channel remains.
        (
            r#"{"labels": {"channel": 1}, "channels": [{}, {}]}"#,
            "channels",
            Invalid,
            &grey2,
        ),
        ("[1, 2]", "(scene)", Invalid, &grey2),
    ];
    for (text, key, expect, vol) in cases {
        let err = match json::parse(text, vol) {
            Ok(scene) => panic!("{text}: accepted as {scene:?}"),
            Err(e) => e,
        };
        let message = err.to_string();
        match (expect, &err) {
            (Expect::Unknown, SceneError::UnknownKey { key: k })
            | (Expect::Invalid, SceneError::Invalid { key: k, .. }) => {
                assert_eq!(k, key, "{text}: wrong key in `{message}`");
            }
            _ => panic!("{text}: expected {expect:?} naming `{key}`, got {err:?}"),
        }
        assert!(
            message.contains(key),
            "{text}: message `{message}` misses `{key}`"
        );
    }
}

#[test]
fn malformed_json_and_duplicate_keys_are_json_errors() {
    let v = grey2();
    for text in [
        "",
        "{",
        r#"{"exposure": 1,}"#,
        r#"{"exposure": 1, "exposure": 2}"#,
    ] {
        match json::parse(text, &v) {
            Err(SceneError::Json(msg)) => assert!(!msg.is_empty()),
            other => panic!("{text:?}: expected a JSON error, got {other:?}"),
        }
    }
    let Err(SceneError::Json(msg)) = json::parse(r#"{"table": {"gap": 1, "gap": 2}}"#, &v) else {
        panic!("duplicate key accepted");
    };
    assert!(msg.contains("duplicate key `gap`"), "{msg}");
}

#[test]
fn empty_scene_is_the_default_scene() {
    let v = grey2();
    assert_eq!(json::parse("{}", &v).unwrap(), defaults::default_scene(&v));
    let s = bundled();
    assert_eq!(json::parse(" { } ", s).unwrap(), defaults::default_scene(s));
}

/// `sfpview render --help`, as a user reads it.
fn render_help() -> String {
    let out = std::process::Command::new(env!("CARGO_BIN_EXE_sfpview"))
        .args(["render", "--help"])
        .output()
        .expect("run sfpview render --help");
    assert!(out.status.success());
    String::from_utf8(out.stdout).expect("UTF-8 help")
}

/// The text after the first `phrase` of the help, its lines joined.
fn after<'a>(help: &'a str, phrase: &str) -> &'a str {
    let at = help
        .find(phrase)
        .unwrap_or_else(|| panic!("the help does not say `{phrase}`"));
    &help[at + phrase.len()..]
}

/// The number the help gives right after `phrase` ("zoom 1," → 1).
fn number_after(help: &str, phrase: &str) -> f64 {
    let rest = after(help, phrase).trim_start();
    let end = rest
        .find(|c: char| !(c.is_ascii_digit() || c == '.' || c == '-'))
        .unwrap_or(rest.len());
    let text = rest[..end].trim_end_matches('.');
    text.parse()
        .unwrap_or_else(|_| panic!("`{phrase}` is followed by `{text}`, not a number"))
}

/// The list the help gives right after `phrase` ("direction [0.3, 0.5, 1.0]").
fn list_after(help: &str, phrase: &str) -> Vec<f64> {
    let rest = after(help, phrase).trim_start();
    let end = rest.find(']').map_or(0, |e| e + 1);
    serde_json::from_str(&rest[..end])
        .unwrap_or_else(|_| panic!("`{phrase}` is followed by `{}`, not a list", &rest[..end]))
}

/// Per channel of `volume` through `windows`: its columns `∫ρ dz` (µm) over the x-y grid, and
/// `front[a][b]`, the mean over channel `b`'s density of channel `a`'s column in front of it
/// (the viewer at z = 0, a voxel's own half counted), voxel by voxel.
fn columns_and_fronts(volume: &Volume, windows: &[[f64; 2]]) -> (Vec<Vec<f64>>, Vec<Vec<f64>>) {
    let [nx, ny, nz] = volume.dims;
    let dz = volume.spacing_um()[2];
    let n = windows.len();
    let rho = |c: usize, i: usize, j: usize, k: usize| {
        let [lo, hi] = windows[c];
        let v = volume.channels[c].data.get_f64(volume.index(i, j, k));
        ((v - lo) / (hi - lo)).clamp(0.0, 1.0)
    };
    let mut columns = vec![vec![0.0; nx * ny]; n];
    let mut weighted = vec![vec![0.0; n]; n];
    let mut mass = vec![0.0; n];
    for j in 0..ny {
        for i in 0..nx {
            for k in 0..nz {
                for (b, mass) in mass.iter_mut().enumerate() {
                    *mass += rho(b, i, j, k);
                }
                for (a, (row, column)) in weighted.iter_mut().zip(&mut columns).enumerate() {
                    let before: f64 = (0..k).map(|kk| rho(a, i, j, kk) * dz).sum();
                    let in_front = before + 0.5 * rho(a, i, j, k) * dz;
                    for (b, w) in row.iter_mut().enumerate() {
                        *w += rho(b, i, j, k) * in_front;
                    }
                    column[j * nx + i] += rho(a, i, j, k) * dz;
                }
            }
        }
    }
    let front = weighted
        .iter()
        .map(|row| row.iter().zip(&mass).map(|(w, m)| w / m).collect())
        .collect();
    (columns, front)
}

/// The defaults as `sfpview render --help` documents them, read from the binary's help text,
/// against the scene an empty file gives the sample (and `{"table": {}, "probe": {}}`); the
/// window against its documented rule computed independently, from the raw values sorted and
/// counted and from the noise the sample was made with (Poisson background photons × gain).
#[test]
fn documented_defaults_hold_on_the_sample() {
    let full_help = render_help();
    let help = after(&full_help, "Absent keys take");
    let section = |name: &str| after(help, &format!("\n  {name} "));
    let volume = bundled();
    let scene = json::parse("{}", volume).unwrap();
    let sections = json::parse(r#"{"table": {}, "probe": {}}"#, volume).unwrap();
    let truth = sfpview::sample::truth();
    let extent: Vec<f64> = (0..3)
        .map(|a| truth.dims[a] as f64 * truth.voxel_size_um[a])
        .collect();

    // Light, camera, exposure, background.
    let light = section("light");
    let d = list_after(light, "direction");
    let d = DVec3::new(d[0], d[1], d[2]);
    assert!((scene.light.direction - d / d.length()).length() < 1e-15);
    assert_eq!(scene.light.intensity, number_after(light, "intensity"));
    let camera = section("camera");
    let cam = scene.camera;
    assert_eq!(cam.yaw_deg, number_after(camera, "yaw"));
    assert_eq!(cam.pitch_deg, number_after(camera, "pitch"));
    // "zoom = F * D / max(X, Y)": the box's x-y face spans F of the shorter image side.
    let diagonal = extent.iter().map(|e| e * e).sum::<f64>().sqrt();
    let zoom = number_after(camera, "zoom =") * diagonal / extent[0].max(extent[1]);
    assert!(
        (cam.zoom - zoom).abs() < 1e-12 * zoom,
        "zoom {} vs {zoom}",
        cam.zoom
    );
    assert_eq!(cam.pan_x_px, number_after(camera, "pan_x"));
    assert_eq!(cam.pan_y_px, number_after(camera, "pan_y"));
    assert_eq!(f64::from(cam.width), number_after(camera, "width"));
    assert_eq!(f64::from(cam.height), number_after(camera, "height"));
    assert_eq!(
        number_after(camera, "(1..="),
        f64::from(sfpview::scene::validate::MAX_IMAGE_SIDE_PX)
    );
    assert_eq!(scene.exposure, number_after(section("exposure"), ""));
    assert_eq!(
        scene.background.to_vec(),
        list_after(section("background"), "")
    );
    // No label channel in the sample: none in the scene; no table, no probe.
    assert!(scene.labels.is_none() && scene.table.is_none() && scene.probe.is_none());

    // Materials: "two magenta [1,0,1] and green [0,1,0]"; "alpha = min(T / C, O / F)" with
    // C the largest column (density summed along z), F the largest column in front of
    // another channel's signal; "scatter S * alpha / (1 - exp(-S * tau))".
    let channels = section("channels[i]");
    assert_eq!(scene.channels.len(), 2);
    assert_eq!(
        scene.channels[0].material.color.to_vec(),
        list_after(channels, "two magenta")
    );
    assert_eq!(
        scene.channels[1].material.color.to_vec(),
        list_after(channels, "and green")
    );
    let tau_dense = number_after(channels, "alpha = min(");
    let tau_overlap = number_after(channels, "/ C,");
    assert!(
        after(channels, "C = the")
            .trim_start()
            .starts_with("largest of")
    );
    let scatter_factor = number_after(channels, "\n    scatter");
    let windows: Vec<[f64; 2]> = scene.channels.iter().map(|c| c.window).collect();
    let (columns, front) = columns_and_fronts(volume, &windows);
    for (a, ch) in scene.channels.iter().enumerate() {
        let dense = columns[a].iter().copied().fold(0.0, f64::max);
        let overlap = (0..2)
            .filter(|&b| b != a)
            .map(|b| front[a][b])
            .fold(0.0, f64::max);
        let alpha = (tau_dense / dense).min(tau_overlap / overlap);
        let tau = alpha * dense;
        let scatter = scatter_factor * alpha / (1.0 - (-scatter_factor * tau).exp());
        let m = &ch.material;
        for a in [&m.absorb_ex, &m.absorb_em] {
            let Absorb::Scalar(a) = a else {
                panic!("per-material default absorption {a:?}")
            };
            assert!((a - alpha).abs() < 1e-9 * alpha, "alpha {a} vs {alpha}");
        }
        assert!(
            (m.scatter - scatter).abs() < 1e-9 * scatter,
            "{} vs {scatter}",
            m.scatter
        );
        let visible = after(channels, "\n    visible").trim_start();
        assert!(m.visible && visible.starts_with("true"), "{visible}");
    }

    // Windows: "lo = the background level (the histogram's mode) + K noise sigmas, hi = the
    // Q % quantile", against the raw values sorted and counted.
    let k = number_after(channels, "(the histogram's mode) +");
    let q = number_after(channels, "hi = the") / 100.0;
    let noise_sigma = sfpview::sample::GAIN * sfpview::sample::BACKGROUND_PHOTONS.sqrt();
    for (c, ch) in scene.channels.iter().enumerate() {
        let ChannelData::U16(raw) = &volume.channels[c].data else {
            panic!("the sample is uint16")
        };
        let mut sorted = raw.clone();
        sorted.sort_unstable();
        // The smallest value with at least a fraction q of the values at or below it.
        let rank = (q * sorted.len() as f64).ceil() as usize;
        let quantile = f64::from(sorted[rank - 1]);
        let mut counts = vec![0_u32; 1 << 16];
        for &v in raw {
            counts[usize::from(v)] += 1;
        }
        let mode = (0..counts.len())
            .max_by_key(|&v| (counts[v], usize::MAX - v))
            .unwrap();
        let [lo, hi] = ch.window;
        assert_eq!(hi, quantile, "channel {c}: hi");
        // The histogram's noise estimate against the noise the sample was made with.
        let sigma = (lo - mode as f64) / k;
        assert!(
            (sigma - noise_sigma).abs() < 0.2 * noise_sigma,
            "channel {c}: lo {lo} = mode {mode} + {k} × {sigma:.2}; the noise is {noise_sigma:.2}"
        );
    }

    // Table and probe opened with `{}`: "gap = F * box depth (um), extent E, albedo [..],
    // mirror M"; "a = the box centre (um), b absent, radius = R * min voxel side (um),
    // color [..], scatter S, absorb_ex A, absorb_em A".
    let table_help = section("table");
    let table = sections.table.unwrap();
    let gap = number_after(table_help, "gap =") * extent[2];
    assert!((table.gap_um - gap).abs() < 1e-12);
    assert_eq!(table.extent, number_after(table_help, "extent"));
    assert_eq!(table.albedo.to_vec(), list_after(table_help, "albedo"));
    assert_eq!(table.mirror, number_after(table_help, "mirror"));
    let probe_help = section("probe");
    let probe = sections.probe.unwrap();
    let centre = DVec3::new(extent[0], extent[1], extent[2]) / 2.0;
    assert!((probe.a_um - centre).length() < 1e-12, "{:?}", probe.a_um);
    assert!(probe.b_um.is_none() && probe_help.contains("b absent"));
    let min_side = truth
        .voxel_size_um
        .iter()
        .copied()
        .fold(f64::INFINITY, f64::min);
    let radius = number_after(probe_help, "radius =") * min_side;
    assert!((probe.radius_um - radius).abs() < 1e-12);
    let m = &probe.material;
    assert_eq!(m.color.to_vec(), list_after(probe_help, "color"));
    assert_eq!(m.scatter, number_after(probe_help, "scatter"));
    assert_eq!(
        m.absorb_ex,
        Absorb::Scalar(number_after(probe_help, "absorb_ex"))
    );
    assert_eq!(
        m.absorb_em,
        Absorb::Scalar(number_after(probe_help, "absorb_em"))
    );
}

#[test]
fn channel_entries_may_be_partial() {
    let v = grey2();
    let defaults = defaults::default_scene(&v);
    let scene = json::parse(r#"{"channels": [{"color": [1, 0.5, 0]}]}"#, &v).unwrap();
    assert_eq!(scene.channels.len(), 2);
    assert_eq!(scene.channels[0].material.color, [1.0, 0.5, 0.0]);
    assert_eq!(scene.channels[0].window, defaults.channels[0].window);
    assert_eq!(
        scene.channels[0].material.scatter,
        defaults.channels[0].material.scatter
    );
    assert_eq!(scene.channels[1], defaults.channels[1]);

    let scene = json::parse(
        r#"{"channels": [{}, {"window": [0, 10], "visible": false, "absorb_ex": [0.1, 0.2]}]}"#,
        &v,
    )
    .unwrap();
    assert_eq!(scene.channels[0].window, defaults.channels[0].window);
    assert_eq!(
        scene.channels[0].material.color,
        defaults.channels[0].material.color
    );
    assert_eq!(scene.channels[1].window, [0.0, 10.0]);
    assert!(!scene.channels[1].material.visible);
    assert_eq!(
        scene.channels[1].material.absorb_ex,
        Absorb::PerMaterial(vec![0.1, 0.2])
    );
    assert_eq!(
        scene.channels[1].material.color,
        defaults.channels[1].material.color
    );
    // The absent keys' absorption and scatter read the channels through the windows the
    // scene gives them: channel 1 through [0, 10], not its histogram window.
    let windows = [defaults.channels[0].window, [0.0, 10.0]];
    let optics = defaults::default_grey_optics(&v, &[0, 1], &windows, &[true, false]);
    assert_eq!(
        scene.channels[1].material.absorb_em,
        Absorb::Scalar(optics[1].absorb)
    );
    assert_eq!(scene.channels[1].material.scatter, optics[1].scatter);
    assert_ne!(
        scene.channels[1].material.absorb_em,
        defaults.channels[1].material.absorb_em
    );
    // Channel 1 is hidden: channel 0 no longer makes way for its signal (the two ramps
    // overlap everywhere, so with both shown channel 0 is held to depth 0.2 in front of it).
    assert_eq!(
        scene.channels[0].material.absorb_ex,
        Absorb::Scalar(optics[0].absorb)
    );
    assert_eq!(scene.channels[0].material.scatter, optics[0].scatter);
    let Absorb::Scalar(shown) = defaults.channels[0].material.absorb_ex else {
        panic!("a scalar default");
    };
    assert!(optics[0].absorb > shown, "{} vs {shown}", optics[0].absorb);
}

#[test]
fn spec_example_parses() {
    // SPEC §7 verbatim, on the sample (channel 1 is uint16, so it can be the label channel).
    let text = r#"{
  "channels": [
    {"window": [100, 3000], "color": [1, 0.2, 0.1], "scatter": 0.5,
     "absorb_ex": 0.05, "absorb_em": 0.05, "visible": true}
  ],
  "labels": {"channel": 1, "materials": {"1": {"color": [0,1,0], "scatter": 1, "absorb_ex": 0.1, "absorb_em": 0.1}}},
  "light": {"direction": [0.3, 0.5, 1.0], "intensity": 1.0},
  "camera": {"yaw": 0, "pitch": 0, "zoom": 1, "pan_x": 0, "pan_y": 0, "width": 512, "height": 512},
  "exposure": 1.0,
  "background": [0, 0, 0],
  "table": {"gap": 2.0, "extent": 1.5, "albedo": [0.8, 0.8, 0.8], "mirror": 0.0},
  "probe": {"a": [10, 10, 5], "b": [40, 30, 12], "radius": 0.5, "color": [1, 1, 1],
            "scatter": 1.0, "absorb_ex": 0.1, "absorb_em": 0.1}
}"#;
    let volume = bundled();
    let scene: Scene = json::parse(text, volume).unwrap();
    assert_eq!(scene.channels.len(), 1);
    let c = &scene.channels[0];
    assert_eq!(c.window, [100.0, 3000.0]);
    assert_eq!(c.material.color, [1.0, 0.2, 0.1]);
    assert_eq!(c.material.scatter, 0.5);
    assert_eq!(c.material.absorb_ex, Absorb::Scalar(0.05));
    let labels = scene.labels.as_ref().unwrap();
    assert_eq!(labels.channel, 1);
    let m1 = &labels.materials[&1];
    assert_eq!(m1.color, [0.0, 1.0, 0.0]);
    assert_eq!((m1.scatter, m1.visible), (1.0, true));
    assert_eq!(m1.absorb_em, Absorb::Scalar(0.1));
    let table = scene.table.unwrap();
    assert_eq!((table.gap_um, table.extent, table.mirror), (2.0, 1.5, 0.0));
    assert_eq!(table.albedo, [0.8; 3]);
    let probe = scene.probe.as_ref().unwrap();
    assert_eq!(probe.a_um, DVec3::new(10.0, 10.0, 5.0));
    assert_eq!(probe.b_um, Some(DVec3::new(40.0, 30.0, 12.0)));
    assert_eq!(probe.radius_um, 0.5);
    assert_eq!(probe.material.absorb_ex, Absorb::Scalar(0.1));
    assert_eq!(scene.camera, sfpview::scene::Camera::default());
}

#[test]
fn labels_follow_the_volume_and_the_scene() {
    // The reader proposed channel 1 as labels: the default scene takes it.
    let v = grey_and_labels();
    let scene = defaults::default_scene(&v);
    assert_eq!(scene.labels.as_ref().map(|l| l.channel), Some(1));
    assert_eq!(scene.channels.len(), 1);
    // `"labels": null` makes both channels grey.
    let scene = json::parse(r#"{"labels": null}"#, &v).unwrap();
    assert!(scene.labels.is_none());
    assert_eq!(scene.channels.len(), 2);
    // A scene may mark a grey channel as labels; listed materials override the defaults
    // key by key.
    let g = grey2();
    let scene = json::parse(
        r#"{"labels": {"channel": 0, "materials": {"7": {"color": [0.1, 0.2, 0.3]}, "-2": {"visible": false}}}}"#,
        &g,
    )
    .unwrap();
    let labels = scene.labels.unwrap();
    assert_eq!(labels.channel, 0);
    assert_eq!(scene.channels.len(), 1);
    // Label 7 is not in the data: its default is a one-voxel label's.
    let counts = sfpview::scene::material::label_counts(&g, 0);
    assert!(!counts.contains_key(&7));
    let default7 = defaults::default_label_material(&g, 7, 0);
    assert_eq!(labels.materials[&7].color, [0.1, 0.2, 0.3]);
    assert_eq!(labels.materials[&7].scatter, default7.scatter);
    assert_eq!(labels.materials[&7].absorb_ex, default7.absorb_ex);
    assert!(!labels.materials[&-2].visible);
    assert_eq!(
        labels.materials[&-2].color,
        defaults::default_label_material(&g, -2, 0).color
    );
    // Channel 1 is now the only grey channel and keeps its own histogram window.
    assert_eq!(
        scene.channels[0].window,
        defaults::default_scene(&g).channels[1].window
    );
}

#[test]
fn default_label_materials_are_distinct_and_equally_opaque_across() {
    let v = grey2();
    let [sx, sy, sz] = v.spacing_um();
    // Labels of 1 to 37 000 voxels: each gets optical depth 2 across the diameter of the
    // sphere of its volume, so a small label is as opaque and bright as a large one.
    let mats: Vec<_> = (1..=37)
        .map(|l| defaults::default_label_material(&v, l, 1000 * l as u64))
        .collect();
    for (i, m) in mats.iter().enumerate() {
        let volume_um3 = 1000.0 * (i + 1) as f64 * sx * sy * sz;
        let diameter_um = (6.0 * volume_um3 / std::f64::consts::PI).cbrt();
        let Absorb::Scalar(alpha) = m.absorb_ex else {
            panic!("a scalar absorption: {:?}", m.absorb_ex);
        };
        assert!((alpha * diameter_um - 2.0).abs() < 1e-9, "label {}", i + 1);
        assert_eq!(m.absorb_em, m.absorb_ex);
        // η = 2α: however thick, a label in full light stays below radiance 1 (η/(2α)).
        assert!((m.scatter - 2.0 * alpha).abs() < 1e-12, "label {}", i + 1);
        assert!(m.visible);
        for n in &mats[i + 1..] {
            assert_ne!(
                m.color,
                n.color,
                "labels {} and another share a colour",
                i + 1
            );
        }
    }
}

#[test]
fn optional_sections_take_documented_defaults() {
    let v = grey2();
    let scene = json::parse(
        r#"{"table": {}, "probe": {}, "light": {"direction": [0, 0, 5]}}"#,
        &v,
    )
    .unwrap();
    let table = scene.table.unwrap();
    assert_eq!(table.gap_um, 0.25 * 4.0);
    assert_eq!(
        (table.extent, table.albedo, table.mirror),
        (1.5, [0.8; 3], 0.0)
    );
    let probe = scene.probe.unwrap();
    assert_eq!(probe.a_um, DVec3::new(2.0, 1.5, 2.0));
    assert_eq!(probe.b_um, None);
    assert_eq!(probe.radius_um, 2.0 * 0.5);
    assert_eq!(probe.material.color, [1.0; 3]);
    assert_eq!(probe.material.scatter, 1.0);
    assert_eq!(probe.material.absorb_ex, Absorb::Scalar(0.1));
    assert_eq!(probe.material.absorb_em, Absorb::Scalar(0.1));
    assert_eq!(scene.light.direction, DVec3::Z);
    // `null` table / probe / b mean none; a scalar albedo is a grey one; whole-number
    // floats are accepted as pixel counts.
    let scene = json::parse(
        r#"{"table": null, "probe": {"b": null, "a": [1, 1, 1]}, "camera": {"width": 640.0, "height": 1}}"#,
        &v,
    )
    .unwrap();
    assert!(scene.table.is_none());
    assert_eq!(scene.probe.unwrap().b_um, None);
    assert_eq!((scene.camera.width, scene.camera.height), (640, 1));
    let scene = json::parse(r#"{"table": {"albedo": 0.3}}"#, &v).unwrap();
    assert_eq!(scene.table.unwrap().albedo, [0.3; 3]);
}

#[test]
fn help_text_documents_every_key_and_default() {
    for word in [
        "channels",
        "window",
        "color",
        "scatter",
        "absorb_ex",
        "visible",
        "labels",
        "materials",
        "light",
        "direction",
        "intensity",
        "camera",
        "yaw",
        "pitch",
        "zoom",
        "pan_x",
        "width",
        "exposure",
        "background",
        "table",
        "gap",
        "extent",
        "albedo",
        "mirror",
        "probe",
        "radius",
        "99.9",
        "[0.3, 0.5, 1.0]",
        "512",
        "magenta",
    ] {
        assert!(SCENE_DEFAULTS_HELP.contains(word), "help misses `{word}`");
    }
}

#[test]
fn decimal_numbers_parse_to_the_nearest_double() {
    // serde_json's `float_roundtrip`: "3.28" is exactly the literal 3.28, so index
    // coordinates and profile positions computed from scene positions are exact.
    let v = grey2();
    let scene = json::parse(
        r#"{"channels": [{"window": [0.1, 3.28]}], "probe": {"a": [0.3, 2.8000000000000003, 7.52]}}"#,
        &v,
    )
    .unwrap();
    assert_eq!(scene.channels[0].window, [0.1, 3.28]);
    assert_eq!(
        scene.probe.unwrap().a_um,
        DVec3::new(0.3, 2.800_000_000_000_000_3, 7.52)
    );
}
