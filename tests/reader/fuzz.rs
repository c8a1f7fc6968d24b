//! Deterministic mutation fuzzing of the reader: byte flips, truncations and corrupted IFD
//! fields over generated files and the shared corpus. Every mutant must load or fail with an
//! error — never panic (not even inside the `tiff` crate, which the reader would report as
//! "the TIFF decoder failed"). Failing inputs are saved under `target/fuzz-failures/` so they
//! can be added to `tests/data/bad/<kind>/`.

use super::writer::{self, Comp, Page};
use super::{Enc, encode, hand_page, tmp, u16_pages};
use sfpview::volume::{self, LoadOptions};
use std::path::{Path, PathBuf};
use tiff::encoder::{Compression, DeflateLevel, Predictor, colortype};

/// xorshift64*: a small deterministic generator.
struct Rng(u64);

impl Rng {
    fn next(&mut self) -> u64 {
        self.0 ^= self.0 >> 12;
        self.0 ^= self.0 << 25;
        self.0 ^= self.0 >> 27;
        self.0.wrapping_mul(0x2545_F491_4F6C_DD1D)
    }

    fn below(&mut self, n: usize) -> usize {
        (self.next() % n.max(1) as u64) as usize
    }
}

/// Byte positions of IFD entry value fields and counts in a classic little- or big-endian TIFF
/// (for targeted offset corruption). Stops at the first thing that does not parse.
fn ifd_fields(b: &[u8]) -> Vec<usize> {
    let mut out = Vec::new();
    if b.len() < 8 || !(b.starts_with(b"II*\0") || b.starts_with(b"MM\0*")) {
        return out;
    }
    let be = b[0] == b'M';
    let u16_at = |i: usize| {
        let a = [b[i], b[i + 1]];
        if be {
            u16::from_be_bytes(a)
        } else {
            u16::from_le_bytes(a)
        }
    };
    let u32_at = |i: usize| {
        let a = [b[i], b[i + 1], b[i + 2], b[i + 3]];
        if be {
            u32::from_be_bytes(a)
        } else {
            u32::from_le_bytes(a)
        }
    };
    let mut at = u32_at(4) as usize;
    for _ in 0..64 {
        if at == 0 || at + 2 > b.len() {
            break;
        }
        out.push(at);
        let n = u16_at(at) as usize;
        if at + 2 + 12 * n + 4 > b.len() {
            break;
        }
        for e in 0..n {
            out.push(at + 2 + 12 * e + 4); // count
            out.push(at + 2 + 12 * e + 8); // value / offset
        }
        let next_at = at + 2 + 12 * n;
        out.push(next_at);
        at = u32_at(next_at) as usize;
    }
    out
}

/// One mutant of `seed`.
fn mutate(seed: &[u8], rng: &mut Rng) -> (Vec<u8>, &'static str) {
    let mut b = seed.to_vec();
    let fields = ifd_fields(seed);
    match rng.below(5) {
        0 => {
            for _ in 0..1 + rng.below(8) {
                let i = rng.below(b.len());
                b[i] ^= 1 << rng.below(8);
            }
            (b, "byte_flip")
        }
        1 => {
            b.truncate(rng.below(b.len()));
            (b, "truncation")
        }
        2 | 3 if !fields.is_empty() => {
            let at = fields[rng.below(fields.len())];
            let len = b.len() as u64;
            let v: u32 = match rng.below(6) {
                0 => 0,
                1 => u32::MAX,
                2 => (len + rng.below(64) as u64) as u32,
                3 => rng.below(b.len()) as u32,
                4 => 1 << rng.below(32),
                _ => rng.next() as u32,
            };
            let bytes = if b[0] == b'M' {
                v.to_be_bytes()
            } else {
                v.to_le_bytes()
            };
            let n = 4.min(b.len().saturating_sub(at));
            b[at..at + n].copy_from_slice(&bytes[..n]);
            (b, "offset_corruption")
        }
        _ => {
            // A random 16-bit word in the first 4 KB (tag numbers, types, counts).
            let i = rng.below(b.len().min(4096).saturating_sub(1));
            let v = rng.next() as u16;
            b[i..i + 2].copy_from_slice(&v.to_le_bytes());
            (b, "word_overwrite")
        }
    }
}

/// Seed files: generated variants, plus the corpus when present.
fn seeds(dir: &Path) -> Vec<Vec<u8>> {
    let mut out = Vec::new();
    let enc = |name: &str, opt: &Enc<'_>| {
        let p = dir.join(name);
        encode::<colortype::Gray16, tiff::encoder::TiffKindStandard>(
            &p,
            12,
            9,
            &u16_pages(12, 9, 3, |z| (z % 2, z / 2)),
            opt,
        );
        std::fs::read(p).unwrap()
    };
    out.push(enc("plain.tif", &Enc::default()));
    out.push(enc(
        "lzw.tif",
        &Enc {
            compression: Compression::Lzw,
            predictor: Predictor::Horizontal,
            ..Enc::default()
        },
    ));
    out.push(enc(
        "deflate.tif",
        &Enc {
            compression: Compression::Deflate(DeflateLevel::Fast),
            ..Enc::default()
        },
    ));
    out.push(enc(
        "packbits.tif",
        &Enc {
            compression: Compression::Packbits,
            ..Enc::default()
        },
    ));
    out.push(enc(
        "ij.tif",
        &Enc {
            description: Some(
                "ImageJ=1.54f\nimages=3\nchannels=1\nslices=3\nunit=micron\nspacing=2\n",
            ),
            ..Enc::default()
        },
    ));
    let xml = r#"<?xml version="1.0"?><OME><Image><Pixels DimensionOrder="XYZCT" Type="uint16" SizeX="12" SizeY="9" SizeZ="3" SizeC="1" SizeT="1" PhysicalSizeX="0.2"><TiffData IFD="0" PlaneCount="3"/></Pixels></Image></OME>"#;
    out.push(enc(
        "ome.tif",
        &Enc {
            description: Some(xml),
            ..Enc::default()
        },
    ));
    let hand = |be: bool, big: bool, f: &dyn Fn(&mut Page)| {
        let pages = (0..2)
            .map(|z| {
                let mut p = hand_page(20, 17, 3, 2, 1, z);
                f(&mut p);
                p
            })
            .collect();
        writer::write(&writer::File {
            big_endian: be,
            bigtiff: big,
            pages,
        })
    };
    out.push(hand(true, false, &|p| {
        p.tiles = Some((16, 16));
        p.planar_separate = true;
        p.comp = Comp::Deflate;
    }));
    out.push(hand(false, true, &|p| {
        p.comp = Comp::Zstd;
        p.predictor = 2;
        p.rows_per_strip = 5;
    }));
    out.push(hand(true, false, &|p| {
        p.comp = Comp::PackBits;
        p.rows_per_strip = 3;
    }));
    let mut fp = hand_page(20, 9, 1, 4, 3, 0);
    fp.predictor = 3;
    fp.comp = Comp::Deflate;
    out.push(writer::write(&writer::File {
        pages: vec![fp],
        ..Default::default()
    }));
    // Issue 10's formats: packed, float16, bilevel (Group 4), palette, JPEG, WebP, old LZW,
    // tiles under StripOffsets.
    let one = |page: Page, be: bool| {
        writer::write(&writer::File {
            big_endian: be,
            bigtiff: false,
            pages: vec![page],
        })
    };
    let bytes_page = |w: u32, h: u32, spp: u16, bytes: usize, f: &dyn Fn(usize) -> u64| {
        let n = (w * h) as usize * usize::from(spp);
        let data = (0..n)
            .flat_map(|i| f(i).to_le_bytes()[..bytes].to_vec())
            .collect();
        Page::new(w, h, spp, bytes, 1, data)
    };
    let mut p = bytes_page(20, 11, 1, 2, &|i| (i as u64 * 37) % 4096);
    (p.bits, p.tiles, p.comp, p.predictor) = (Some(12), Some((16, 16)), Comp::Deflate, 2);
    out.push(one(p, true));
    let mut p = bytes_page(18, 9, 1, 2, &|i| {
        u64::from(half::f16::from_f32(i as f32 * 0.25).to_bits())
    });
    (p.format, p.comp, p.predictor, p.rows_per_strip) = (3, Comp::Lzw, 3, 4);
    out.push(one(p, false));
    let mut p = bytes_page(33, 17, 1, 1, &|i| u64::from((i % 33) * (i / 33) % 7 == 0));
    (p.bits, p.comp, p.photometric) = (Some(1), Comp::Fax4, Some(0));
    out.push(one(p, false));
    let mut p = bytes_page(15, 10, 1, 1, &|i| (i % 16) as u64);
    (p.bits, p.photometric, p.comp) = (Some(4), Some(3), Comp::PackBits);
    p.colormap = Some((0..48).map(|i| i * 1000).collect());
    out.push(one(p, true));
    let mut p = bytes_page(32, 24, 3, 1, &|i| (i % 200) as u64);
    (p.tiles, p.comp, p.photometric) = (Some((16, 16)), Comp::Jpeg, Some(6));
    out.push(one(p, false));
    let mut p = bytes_page(20, 18, 4, 1, &|i| (i * 3 % 256) as u64);
    (p.tiles, p.comp) = (Some((16, 16)), Comp::WebP);
    out.push(one(p, false));
    let mut p = bytes_page(21, 9, 1, 2, &|i| (i * 91 % 60000) as u64);
    (p.comp, p.predictor, p.rows_per_strip) = (Comp::LzwOld, 2, 4);
    out.push(one(p, true));
    let mut p = bytes_page(20, 12, 1, 2, &|i| i as u64);
    (p.tiles, p.tiles_under_strips) = (Some((16, 8)), true);
    out.push(one(p, true));
    if let Some(shared) = crate::util::require_shared("the corpus seeds of the mutation test") {
        for sub in ["corpus/valid", "corpus/bad"] {
            if let Ok(rd) = std::fs::read_dir(shared.join(sub)) {
                let mut files: Vec<PathBuf> = rd.flatten().map(|e| e.path()).collect();
                files.sort();
                for f in files {
                    if f.extension().is_some_and(|e| e == "tif") {
                        let b = std::fs::read(&f).unwrap();
                        if !b.is_empty() && b.len() < 2 << 20 {
                            out.push(b);
                        }
                    }
                }
            }
        }
    }
    out
}

#[test]
fn mutants_never_panic() {
    let d = tmp();
    let seeds = seeds(d.path());
    let mut rng = Rng(0x5EED_F00D_1234_5678);
    let fail_dir = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("target/fuzz-failures");
    let opts = LoadOptions {
        memory_budget_bytes: 64 << 20,
        ..LoadOptions::default()
    };
    let path = d.path().join("mutant.tif");
    let (mut ok, mut err) = (0, 0);
    let mut failures = Vec::new();
    // Bounded: a few seconds in --release.
    for round in 0..2500 {
        let seed = &seeds[round % seeds.len()];
        if seed.is_empty() {
            continue;
        }
        let (bytes, kind) = mutate(seed, &mut rng);
        std::fs::write(&path, &bytes).unwrap();
        let result =
            std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| volume::load(&path, &opts)));
        let bad = match &result {
            Err(_) => Some("panic"),
            Ok(Err(e)) if e.to_string().contains("the TIFF decoder failed") => {
                Some("decoder_panic")
            }
            Ok(Err(_)) => {
                err += 1;
                None
            }
            Ok(Ok(_)) => {
                ok += 1;
                None
            }
        };
        if let Some(what) = bad {
            std::fs::create_dir_all(&fail_dir).unwrap();
            let f = fail_dir.join(format!("{what}-{kind}-{round}.tif"));
            std::fs::write(&f, &bytes).unwrap();
            failures.push(f);
        }
    }
    println!("mutants: {ok} loaded, {err} refused");
    assert!(failures.is_empty(), "panics on: {failures:?}");
    assert!(
        err > 100 && ok > 10,
        "the mutations should both break and spare files ({ok} ok, {err} err)"
    );
}
