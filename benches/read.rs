//! Reading benchmark: `volume::load` on a 512×512×64×2 uint16 ImageJ hyperstack (smooth blobs
//! plus noise, so Deflate has real work), uncompressed and Deflate, in MB/s of decoded data.
//!
//! The files are written to `$SFPVIEW_BENCH_DIR` when set (and kept there, so that
//! `benches/tifffile_read.py` can time tifffile on the very same files), else to a temp dir.
//!
//! ```text
//! SFPVIEW_BENCH_DIR=/tmp/sfpbench cargo bench --bench read
//! /work/venv-tifffile/bin/python benches/tifffile_read.py /tmp/sfpbench
//! ```

use criterion::{Criterion, Throughput, criterion_group, criterion_main};
use sfpview::volume::{self, LoadOptions};
use std::path::{Path, PathBuf};
use std::time::Duration;
use tiff::encoder::{Compression, DeflateLevel, TiffEncoder, colortype};
use tiff::tags::Tag;

const NX: usize = 512;
const NY: usize = 512;
const NZ: usize = 64;
const NC: usize = 2;

/// Plane `z` of channel `c`: a few Gaussian blobs over a background, with noise.
fn plane(c: usize, z: usize, rng: &mut u64) -> Vec<u16> {
    let blobs: Vec<(f64, f64, f64, f64)> = (0..12)
        .map(|b| {
            let f = (b * 37 + c * 101) as f64;
            (
                (f * 13.7) % NX as f64,
                (f * 29.3) % NY as f64,
                (f * 7.1) % NZ as f64,
                18.0 + (f % 23.0),
            )
        })
        .collect();
    let mut out = Vec::with_capacity(NX * NY);
    for y in 0..NY {
        for x in 0..NX {
            let mut v = 100.0;
            for &(bx, by, bz, r) in &blobs {
                let d2 = (x as f64 - bx).powi(2)
                    + (y as f64 - by).powi(2)
                    + ((z as f64 - bz) * 4.0).powi(2);
                v += 3000.0 * (-d2 / (2.0 * r * r)).exp();
            }
            // xorshift noise, ±32.
            *rng ^= *rng << 13;
            *rng ^= *rng >> 7;
            *rng ^= *rng << 17;
            v += (*rng % 64) as f64 - 32.0;
            out.push(v.clamp(0.0, 65535.0) as u16);
        }
    }
    out
}

/// Write the stack (ImageJ hyperstack, pages C fastest then Z) with `compression`.
fn write_stack(path: &Path, compression: Compression) {
    let mut rng = 0x9E37_79B9_7F4A_7C15u64;
    let file = std::fs::File::create(path).expect("create bench file");
    let mut enc = TiffEncoder::new(std::io::BufWriter::new(file))
        .expect("encoder")
        .with_compression(compression);
    let desc = format!(
        "ImageJ=1.54f\nimages={}\nchannels={NC}\nslices={NZ}\nhyperstack=true\nmode=composite\nunit=micron\nspacing=0.5\n",
        NC * NZ
    );
    for z in 0..NZ {
        for c in 0..NC {
            let data = plane(c, z, &mut rng);
            let mut img = enc
                .new_image::<colortype::Gray16>(NX as u32, NY as u32)
                .expect("image");
            if z == 0 && c == 0 {
                img.encoder()
                    .write_tag(Tag::ImageDescription, desc.as_str())
                    .expect("description");
            }
            img.rows_per_strip(64).expect("rows per strip");
            img.write_data(&data).expect("write");
        }
    }
}

fn bench_dir() -> (PathBuf, Option<tempfile::TempDir>) {
    match std::env::var_os("SFPVIEW_BENCH_DIR") {
        Some(d) => {
            let d = PathBuf::from(d);
            std::fs::create_dir_all(&d).expect("bench dir");
            (d, None)
        }
        None => {
            let t = tempfile::tempdir().expect("temp dir");
            (t.path().to_owned(), Some(t))
        }
    }
}

fn read(c: &mut Criterion) {
    let (dir, _keep) = bench_dir();
    let files = [
        ("uncompressed", Compression::Uncompressed),
        ("deflate", Compression::Deflate(DeflateLevel::Balanced)),
    ];
    let mut group = c.benchmark_group("read");
    group
        .sample_size(10)
        .measurement_time(Duration::from_secs(2))
        .throughput(Throughput::BytesDecimal((NX * NY * NZ * NC * 2) as u64));
    for (name, compression) in files {
        let path = dir.join(format!("stack_512x512x64x2_u16_{name}.tif"));
        if !path.exists() {
            write_stack(&path, compression);
        }
        let opts = LoadOptions::default();
        group.bench_function(format!("imagej_u16_512x512x64x2/{name}"), |b| {
            b.iter(|| volume::load(&path, &opts).expect("load"));
        });
    }
    group.finish();
}

criterion_group!(benches, read);
criterion_main!(benches);
