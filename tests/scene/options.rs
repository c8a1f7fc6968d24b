//! Every command-line option of `render`, `probe` and `bench` through the rule of its scene
//! key (issue 13 item 5), through the binary: a bad value exits non-zero with one `error:`
//! line naming the option, before any work, and leaves no file behind.

use super::grey2;
use sfpview::cli::render::{OutputFormat, check_image_memory, image_bytes};
use sfpview::scene::json;
use sfpview::scene::{Camera, validate::MAX_IMAGE_SIDE_PX};
use std::path::Path;
use std::process::Command;

/// Files and folders in `dir`.
fn entries(dir: &Path) -> Vec<String> {
    std::fs::read_dir(dir)
        .expect("read dir")
        .map(|e| e.expect("entry").file_name().to_string_lossy().into_owned())
        .collect()
}

/// Run `sfpview args…`; the status and stderr.
fn sfpview(args: &[&str]) -> (bool, String) {
    let out = Command::new(env!("CARGO_BIN_EXE_sfpview"))
        .args(args)
        .output()
        .expect("run sfpview");
    (
        out.status.success(),
        String::from_utf8_lossy(&out.stderr).into_owned(),
    )
}

/// `args` must fail with one `error:` line naming `names`, and leave `dir` empty.
fn assert_refused(args: &[&str], names: &str, dir: &Path) -> String {
    let (ok, stderr) = sfpview(args);
    assert!(!ok, "{args:?}: accepted");
    assert!(
        stderr.starts_with("error: ") && stderr.trim_end().lines().count() == 1,
        "{args:?}: not one error line: {stderr}"
    );
    assert!(
        stderr.contains(names),
        "{args:?}: `{names}` not named: {stderr}"
    );
    assert!(entries(dir).is_empty(), "{args:?}: left {:?}", entries(dir));
    stderr.trim_end().to_owned()
}

/// Bad values of every `render` option: out of the key's range, NaN, infinities, and the
/// illumination options' rules.
#[test]
fn render_refuses_every_bad_option_value_by_name() {
    let dir = tempfile::tempdir().unwrap();
    let dir = dir.path();
    let png = dir.join("out.png");
    let png = png.to_str().unwrap();
    let too_wide = (MAX_IMAGE_SIDE_PX + 1).to_string();
    let cases: &[(&[&str], &str)] = &[
        (&["--width", "0"], "--width"),
        (&["--width", &too_wide], "--width"),
        (&["--height", "0"], "--height"),
        (&["--height", &too_wide], "--height"),
        (&["--yaw", "nan"], "--yaw"),
        (&["--yaw", "inf"], "--yaw"),
        (&["--pitch", "-inf"], "--pitch"),
        (&["--pitch", "NaN"], "--pitch"),
        (&["--zoom", "0"], "--zoom"),
        (&["--zoom", "-2"], "--zoom"),
        (&["--zoom", "nan"], "--zoom"),
        (&["--zoom", "inf"], "--zoom"),
        (&["--pan-x", "inf"], "--pan-x"),
        (&["--pan-x", "nan"], "--pan-x"),
        (&["--pan-y", "-inf"], "--pan-y"),
        (&["--rho", "0"], "--rho"),
        (&["--rho", "2", "--illum", "back"], "--rho"),
        (&["--light-reduce", "0"], "--light-reduce"),
        (
            &["--light-reduce", "2", "--illum", "layer"],
            "--light-reduce",
        ),
    ];
    for (args, option) in cases {
        let mut argv = vec!["render", "--sample", "-o", png];
        argv.extend_from_slice(args);
        assert_refused(&argv, option, dir);
    }
}

/// The camera options' messages are their scene keys' messages: one rule, one wording.
#[test]
fn camera_options_and_keys_share_their_rules() {
    let dir = tempfile::tempdir().unwrap();
    let png = dir.path().join("out.png");
    let volume = grey2();
    for (option, key, value) in [
        ("--width", "width", "16385"),
        ("--height", "height", "0"),
        ("--zoom", "zoom", "0"),
        ("--zoom", "zoom", "-0.5"),
    ] {
        let args = [
            "render",
            "--sample",
            "-o",
            png.to_str().unwrap(),
            option,
            value,
        ];
        let line = assert_refused(&args, option, dir.path());
        let from_option = line
            .split_once(&format!("{option}: "))
            .map(|(_, m)| m.to_owned())
            .unwrap_or_default();
        let err = json::parse(&format!(r#"{{"camera": {{"{key}": {value}}}}}"#), &volume)
            .unwrap_err()
            .to_string();
        let from_key = err
            .split_once(&format!("`camera.{key}`: "))
            .map(|(_, m)| m.to_owned())
            .unwrap_or_default();
        assert!(!from_key.is_empty(), "{err}");
        assert_eq!(from_option, from_key, "{option} {value}");
    }
}

/// `bench charts` and `bench refine`: a stack that cannot be read, sizes by the image-side
/// rule, counts at least 1 — checked before the output folder is made.
#[test]
fn bench_refuses_every_bad_option_value_by_name() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("charts");
    let out = out.to_str().unwrap();
    let too_wide = (MAX_IMAGE_SIDE_PX + 1).to_string();
    let missing = dir.path().join("no-such-stack.tif");
    let argv = [
        "bench",
        "charts",
        missing.to_str().unwrap(),
        "--out-dir",
        out,
    ];
    assert_refused(&argv, "no-such-stack.tif", dir.path());
    let refine: &[(&[&str], &str)] = &[
        (&["--width", "0"], "--width"),
        (&["--height", &too_wide], "--height"),
        (&["--step-ms", "0"], "--step-ms"),
        (&["--repeat", "0"], "--repeat"),
    ];
    for (args, option) in refine {
        let mut argv = vec!["bench", "refine", "--sample", "--out-dir", out];
        argv.extend_from_slice(args);
        assert_refused(&argv, option, dir.path());
    }
}

/// A 16 × 12 × 4 uint16 stack (four pages), written to `path`.
fn tiny_stack(path: &Path) {
    use tiff::encoder::{TiffEncoder, colortype::Gray16};
    let file = std::fs::File::create(path).expect("create the stack");
    let mut encoder = TiffEncoder::new(std::io::BufWriter::new(file)).expect("TIFF encoder");
    for z in 0..4_u16 {
        let page: Vec<u16> = (0..16 * 12).map(|i| 100 + (i * 7 + z * 31) % 900).collect();
        encoder
            .write_image::<Gray16>(16, 12, &page)
            .expect("write a page");
    }
}

/// A bad scene file for `render`, `probe` and `bench refine`: one line naming the file and the
/// key, or the position of a syntax error.
#[test]
fn scene_files_through_every_command_name_the_key() {
    let scenes = tempfile::tempdir().unwrap();
    let stack = scenes.path().join("stack.tif");
    tiny_stack(&stack);
    let stack = stack.to_str().unwrap();
    let out = tempfile::tempdir().unwrap();
    let png = out.path().join("out.png");
    let charts = out.path().join("charts");
    for (text, names) in [
        (r#"{"probe": {"radius": 0}}"#, "`probe.radius`"),
        (r#"{"camera": {"zoom": "near"}}"#, "`camera.zoom`"),
        (
            r#"{"light": {"direction": [0, 0, 0]}}"#,
            "`light.direction`",
        ),
        (r#"{"tabel": {}}"#, "`tabel`"),
        ("{\n  \"exposure\": 1,\n}", "line 3 column 1"),
    ] {
        let path = scenes.path().join("scene.json");
        std::fs::write(&path, text).unwrap();
        let scene = path.to_str().unwrap();
        for command in [
            vec![
                "render",
                stack,
                "--scene",
                scene,
                "-o",
                png.to_str().unwrap(),
            ],
            vec!["probe", stack, "--scene", scene],
            vec![
                "bench",
                "refine",
                stack,
                "--scene",
                scene,
                "--out-dir",
                charts.to_str().unwrap(),
            ],
        ] {
            let line = assert_refused(&command, names, out.path());
            assert!(line.contains("scene.json"), "{command:?}: {line}");
        }
    }
}

/// The image buffers are estimated before they are allocated, and an image over the memory
/// budget is refused with the sizes.
#[test]
fn images_over_the_memory_budget_are_refused_before_allocating() {
    let side = |s: u32| Camera {
        width: s,
        height: s,
        ..Camera::default()
    };
    let largest = side(MAX_IMAGE_SIDE_PX);
    let px = u64::from(MAX_IMAGE_SIDE_PX).pow(2);
    // Per pixel: rendering holds 48 B (29 B progressively), writing a PNG 21 B, a TIFF 48 B.
    assert_eq!(image_bytes(&largest, OutputFormat::Png, false), 48 * px);
    assert_eq!(image_bytes(&largest, OutputFormat::Png, true), 29 * px);
    assert_eq!(image_bytes(&largest, OutputFormat::Tiff, true), 48 * px);
    let budget = 4_000_000_000;
    let err = check_image_memory(&largest, OutputFormat::Png, false, budget).unwrap_err();
    let msg = format!("{err:#}");
    assert!(
        msg.contains("16384×16384") && msg.contains("12.88 GB") && msg.contains("4.00 GB"),
        "{msg}"
    );
    assert!(check_image_memory(&side(8192), OutputFormat::Png, false, budget).is_ok());
}
