//! Never abort (issue 13, reader side): the memory budget sees the address-space limit,
//! `--memory-limit` replaces it, compressed chunks that cannot expand to what they must hold
//! are refused before anything is allocated, and `sfpview info` under address-space limits
//! from 200 MiB to 8 GiB either succeeds or prints one `error:` line — never a signal.
// See: issue 13

use super::writer::{self, Comp, Page};
use super::{declaring, put, tmp};
use sfpview::error::LoadError;
use sfpview::volume::{self, LoadOptions};
use std::path::{Path, PathBuf};
use std::process::Command;

/// How `sfpview info PATH` ended under an address-space limit of `as_bytes` (`None`: none).
struct Run {
    code: Option<i32>,
    stdout: String,
    stderr: String,
}

fn info_under(as_bytes: Option<u64>, args: &[&str]) -> Run {
    let exe = env!("CARGO_BIN_EXE_sfpview");
    let mut cmd = match as_bytes {
        Some(b) => {
            let mut c = Command::new("prlimit");
            c.arg(format!("--as={b}")).arg(exe);
            c
        }
        None => Command::new(exe),
    };
    let out = cmd
        .arg("info")
        .args(args)
        .output()
        .expect("run sfpview (prlimit from util-linux is needed for the limited runs)");
    Run {
        code: out.status.code(),
        stdout: String::from_utf8_lossy(&out.stdout).into_owned(),
        stderr: String::from_utf8_lossy(&out.stderr).into_owned(),
    }
}

/// Success, or exit ≠ 0 with exactly one `error:` line and nothing on stdout; never a signal
/// or a panic.
fn assert_clean(run: &Run, what: &str) {
    let Some(code) = run.code else {
        panic!("{what}: killed by a signal; stderr {:?}", run.stderr);
    };
    assert!(!run.stderr.contains("panicked"), "{what}: {}", run.stderr);
    if code == 0 {
        assert!(!run.stdout.is_empty(), "{what}: exit 0 but no output");
        return;
    }
    let lines: Vec<&str> = run.stderr.lines().collect();
    assert!(
        lines.len() == 1 && lines[0].starts_with("error: ") && run.stdout.is_empty(),
        "{what}: exit {code}, stderr {:?}",
        run.stderr
    );
}

/// A ~64 KB file declaring one 100 000 × 100 000 uint8 page in a single Deflate strip.
fn deflate_bomb(dir: &Path) -> PathBuf {
    let mut page = Page::new(256, 256, 1, 1, 1, vec![0; 256 * 256]);
    page.comp = Comp::Deflate;
    // Incompressible filler, so the strip is about 64 KB.
    let mut x = 0x9E37_79B9u32;
    for b in &mut page.data {
        x ^= x << 13;
        x ^= x >> 17;
        x ^= x << 5;
        *b = x as u8;
    }
    let big = 100_000u32.to_le_bytes().to_vec();
    page.extra.push((256, 4, 1, big.clone()));
    page.extra.push((257, 4, 1, big.clone()));
    page.extra.push((278, 4, 1, big));
    put(
        dir,
        "bomb.tif",
        &writer::write(&writer::File {
            pages: vec![page],
            ..Default::default()
        }),
    )
}

#[test]
fn a_deflate_bomb_under_an_8_gib_limit_is_one_error_line() {
    let d = tmp();
    let p = deflate_bomb(d.path());
    let len = std::fs::metadata(&p).unwrap().len();
    assert!((60_000..80_000).contains(&len), "{len} bytes");
    for limit in [8u64 << 30, 200 << 20] {
        let run = info_under(Some(limit), &[p.to_str().unwrap()]);
        assert_clean(&run, "bomb");
        assert_ne!(run.code, Some(0));
        assert!(run.stderr.contains("needs 10.0 GB"), "{}", run.stderr);
    }
    // With all the memory it wants, the strip still cannot inflate to 10 GB.
    let run = info_under(None, &["--memory-limit", "100G", p.to_str().unwrap()]);
    assert_clean(&run, "bomb, 100G");
    assert!(
        run.stderr.contains("Deflate data cannot expand"),
        "{}",
        run.stderr
    );
}

#[test]
fn memory_limit_replaces_the_measured_budget() {
    let d = tmp();
    let pages = (0..4)
        .map(|z| super::hand_page(64, 64, 1, 2, 1, z))
        .collect();
    let p = put(
        d.path(),
        "stack.tif",
        &writer::write(&writer::File {
            pages,
            ..Default::default()
        }),
    );
    let path = p.to_str().unwrap();
    // 64 × 64 × 4 × 2 bytes = 32 KiB, refused as soon as the pages walked pass 16 KiB.
    let run = info_under(None, &["--memory-limit", "16K", path]);
    assert_clean(&run, "16K");
    assert!(
        run.stderr.contains("this stack needs 24.6 kB") && run.stderr.contains("allows 16.4 kB"),
        "{}",
        run.stderr
    );
    let run = info_under(None, &["--memory-limit", "1M", "--json", path]);
    assert_eq!(run.code, Some(0), "{}", run.stderr);
    let run = info_under(None, &["--memory-limit", "lots", path]);
    assert_ne!(run.code, Some(0));
    assert!(run.stderr.starts_with("error: "), "{}", run.stderr);
}

#[test]
fn the_measured_budget_sees_the_address_space_limit() {
    let d = tmp();
    // 300 MB declared, uncompressed and truncated: refused by the budget under 200 MiB of
    // address space (the machine has more memory), by the truncation without a limit.
    let p = put(d.path(), "big.tif", &declaring(20_000, 15_000, Comp::None));
    let run = info_under(Some(200 << 20), &[p.to_str().unwrap()]);
    assert_clean(&run, "200 MiB");
    assert!(run.stderr.contains("needs 300.0 MB"), "{}", run.stderr);
    let run = info_under(None, &[p.to_str().unwrap()]);
    assert_clean(&run, "no limit");
    assert!(!run.stderr.contains("needs"), "{}", run.stderr);
}

/// Load with an unlimited budget, so only the codec checks can refuse.
fn load_unbudgeted(p: &Path) -> Result<volume::Volume, LoadError> {
    let opts = LoadOptions {
        memory_budget_bytes: u64::MAX,
        ..LoadOptions::default()
    };
    volume::load(p, &opts)
}

#[test]
fn chunks_that_cannot_expand_to_their_size_are_refused_before_allocating() {
    let d = tmp();
    for (comp, name) in [
        (Comp::Deflate, "Deflate"),
        (Comp::PackBits, "PackBits"),
        (Comp::Lzw, "LZW"),
        (Comp::Zstd, "Zstd"),
        (Comp::Jpeg, "JPEG"),
    ] {
        // A 4×4 page's chunk relabelled as 1 000 000 × 100 000 pixels (100 GB).
        let mut page = super::hand_page(4, 4, 1, 1, 1, 0);
        page.comp = comp;
        for (tag, v) in [(256u16, 1_000_000u32), (257, 100_000), (278, 100_000)] {
            page.extra.push((tag, 4, 1, v.to_le_bytes().to_vec()));
        }
        let p = put(
            d.path(),
            "x.tif",
            &writer::write(&writer::File {
                pages: vec![page],
                ..Default::default()
            }),
        );
        match load_unbudgeted(&p) {
            Err(LoadError::Malformed(m)) => {
                assert!(m.contains(&format!("{name} data cannot")), "{name}: {m}");
            }
            other => panic!("{name}: {other:?}"),
        }
    }
    // Group 4: at least one bit per row.
    let mut page = Page::new(16, 8, 1, 1, 1, vec![0; 128]);
    (page.bits, page.comp) = (Some(1), Comp::Fax4);
    page.extra
        .push((257, 4, 1, 10_000_000u32.to_le_bytes().to_vec()));
    page.extra
        .push((278, 4, 1, 10_000_000u32.to_le_bytes().to_vec()));
    let p = put(
        d.path(),
        "g4.tif",
        &writer::write(&writer::File {
            pages: vec![page],
            ..Default::default()
        }),
    );
    let e = load_unbudgeted(&p).unwrap_err().to_string();
    assert!(e.contains("cannot code 10000000 rows"), "{e}");
}

#[test]
fn a_zstd_frame_declaring_more_than_its_chunk_is_refused() {
    let d = tmp();
    // A frame of 4×4×2 bytes in a page of 4×2 pixels: the frame header says 32 bytes, the
    // strip holds 16.
    let mut page = super::hand_page(4, 4, 1, 2, 1, 0);
    page.comp = Comp::Zstd;
    page.extra.push((257, 4, 1, 2u32.to_le_bytes().to_vec()));
    page.extra.push((278, 4, 1, 2u32.to_le_bytes().to_vec()));
    let p = put(
        d.path(),
        "z.tif",
        &writer::write(&writer::File {
            pages: vec![page],
            ..Default::default()
        }),
    );
    let e = load_unbudgeted(&p).unwrap_err().to_string();
    assert!(e.contains("the Zstd frame declares 32 bytes"), "{e}");
}

/// Every file of `dir` (recursively) with a TIFF extension.
fn tiffs_in(dir: &Path, out: &mut Vec<PathBuf>) {
    let Ok(rd) = std::fs::read_dir(dir) else {
        return;
    };
    for e in rd.flatten() {
        let p = e.path();
        if p.is_dir() {
            tiffs_in(&p, out);
        } else if p
            .extension()
            .is_some_and(|x| x.eq_ignore_ascii_case("tif") || x.eq_ignore_ascii_case("tiff"))
        {
            out.push(p);
        }
    }
}

#[test]
fn info_on_every_corpus_file_under_address_space_limits_never_dies() {
    let d = tmp();
    let mut files = vec![deflate_bomb(d.path())];
    files.push(put(
        d.path(),
        "tb.tif",
        &declaring(1_000_000, 1_000_000, Comp::None),
    ));
    if let Some(shared) = crate::util::require_shared("the shared corpus") {
        tiffs_in(&shared.join("corpus"), &mut files);
    }
    for limit in [200u64 << 20, 1 << 30, 8 << 30] {
        for f in &files {
            let run = info_under(Some(limit), &[f.to_str().unwrap()]);
            assert_clean(&run, &format!("{} under {limit} bytes", f.display()));
        }
    }
}

/// How `sfpview render PATH -o OUT` ended under an address-space limit of `as_bytes`, and
/// whether `OUT` exists afterwards.
fn render_under(as_bytes: u64, path: &Path, out: &Path, options: &[&str]) -> (Run, bool) {
    let out_run = Command::new("prlimit")
        .arg(format!("--as={as_bytes}"))
        .arg(env!("CARGO_BIN_EXE_sfpview"))
        .arg("render")
        .arg(path)
        .args(options)
        .args(["--width", "48", "--height", "48", "-o"])
        .arg(out)
        .output()
        .expect("run sfpview under prlimit (util-linux)");
    let run = Run {
        code: out_run.status.code(),
        stdout: String::from_utf8_lossy(&out_run.stdout).into_owned(),
        stderr: String::from_utf8_lossy(&out_run.stderr).into_owned(),
    };
    (run, out.exists())
}

#[test]
fn render_of_every_corpus_file_and_a_large_stack_under_address_space_limits_never_dies() {
    let d = tmp();
    // A 512×512×64×2 uint16 stack (67 MB), as issue 13 names it.
    let big = d.path().join("P2.tif");
    let volume = sfpview::synth::stack([512, 512, 64], 2);
    sfpview::cli::bench_perf::write_imagej(&volume, &big).expect("write the stack");
    drop(volume);
    let mut files = vec![big.clone(), deflate_bomb(d.path())];
    if let Some(shared) = crate::util::require_shared("the shared corpus") {
        tiffs_in(&shared.join("corpus"), &mut files);
    }
    let mut outcomes = Vec::new();
    for limit in [200u64 << 20, 400 << 20, 1 << 30, 8 << 30] {
        for f in &files {
            let out = d.path().join("out.png");
            let _ = std::fs::remove_file(&out);
            let (run, written) = render_under(limit, f, &out, &[]);
            let what = format!("render {} under {limit} bytes", f.display());
            let Some(code) = run.code else {
                panic!("{what}: killed by a signal; stderr {:?}", run.stderr);
            };
            assert!(!run.stderr.contains("panicked"), "{what}: {}", run.stderr);
            if code == 0 {
                assert!(written, "{what}: exit 0 but no image");
            } else {
                let lines: Vec<&str> = run.stderr.lines().collect();
                assert!(
                    lines.len() == 1 && lines[0].starts_with("error: "),
                    "{what}: exit {code}, stderr {:?}",
                    run.stderr
                );
                assert!(!written, "{what}: failed but left {}", out.display());
            }
            if f == &big {
                outcomes.push((limit, code));
            }
        }
    }
    // The large stack renders under the largest limit (today under every one of them: its
    // model is the volume plus 16-bit light).
    assert_eq!(
        outcomes.last().map(|o| o.1),
        Some(0),
        "P2 under 8 GiB: {outcomes:?}"
    );
    // Under a budget that holds the volume (67 MB) but not its model (back sampling holds
    // up to 10 bytes of light a voxel while it builds: 168 MB) it is refused before the
    // model is built, with what it needs, and nothing is written.
    let out = d.path().join("refused.png");
    let run = Command::new(env!("CARGO_BIN_EXE_sfpview"))
        .arg("render")
        .arg(&big)
        .args([
            "--memory-limit",
            "80M",
            "--illum",
            "back",
            "--width",
            "48",
            "--height",
            "48",
            "-o",
        ])
        .arg(&out)
        .output()
        .expect("run sfpview");
    let stderr = String::from_utf8_lossy(&run.stderr);
    assert_ne!(run.status.code(), Some(0), "{stderr}");
    assert!(run.status.code().is_some(), "killed by a signal: {stderr}");
    let lines: Vec<&str> = stderr.lines().collect();
    assert!(
        lines.len() == 1 && lines[0].starts_with("error: ") && lines[0].contains("needs"),
        "{stderr}"
    );
    assert!(!out.exists());
}

/// What the estimates miss is an error too. With `--memory-limit` far above what the address
/// space allows, every check passes and the allocations themselves fail: each failure must be
/// one `error:` line (the buffer the system refused, never a signal or a panic), and nothing
/// is written.
#[test]
fn allocations_a_too_generous_budget_lets_through_fail_with_an_error_not_an_abort() {
    let d = tmp();
    let big = d.path().join("P2.tif");
    let volume = sfpview::synth::stack([512, 512, 64], 2);
    sfpview::cli::bench_perf::write_imagej(&volume, &big).expect("write the stack");
    drop(volume);
    let mut refused = Vec::new();
    for limit in [260u64 << 20, 300 << 20, 340 << 20, 450 << 20, 600 << 20] {
        // (Back sampling's O(n⁴) build would take minutes where it fits.)
        for illum in ["template", "layer"] {
            let out = d.path().join("out.png");
            let _ = std::fs::remove_file(&out);
            let options = ["--memory-limit", "64G", "--illum", illum];
            let (run, written) = render_under(limit, &big, &out, &options);
            let what = format!("render --illum {illum} under {limit} bytes");
            let Some(code) = run.code else {
                panic!("{what}: killed by a signal; stderr {:?}", run.stderr);
            };
            assert!(!run.stderr.contains("panicked"), "{what}: {}", run.stderr);
            if code == 0 {
                assert!(written, "{what}: exit 0 but no image");
                continue;
            }
            let lines: Vec<&str> = run.stderr.lines().collect();
            assert!(
                lines.len() == 1 && lines[0].starts_with("error: "),
                "{what}: exit {code}, stderr {:?}",
                run.stderr
            );
            assert!(!written, "{what}: failed but left {}", out.display());
            refused.push(lines[0].to_owned());
        }
    }
    // Some of these ran out while building the model (the volume alone is 67 MB; template
    // rays' light is 67 MB more, layer interpolation's σ grids 134 MB): refused by the
    // system, the buffer named, with the budget that let it through.
    let model_buffer = |l: &str| ["light field", "σ grid"].iter().any(|b| l.contains(b));
    assert!(
        refused.iter().any(|l| model_buffer(l)
            && l.contains("the system refused it")
            && l.contains("--memory-limit")),
        "{refused:?}"
    );
}
