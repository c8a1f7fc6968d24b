//! The TIFF reader (`volume::load`) and `sfpview info`: files written by the tests themselves
//! (the `tiff` encoder, or the hand writer in `reader/writer.rs` for what it cannot write),
//! hostile files, the shared corpus and the real stacks, and a deterministic mutation fuzz.
// See: issue 2
#![expect(
    clippy::unwrap_used,
    reason = "test helpers (writers, encoders, temp files) fail the test on any I/O error"
)]

#[path = "reader/writer.rs"]
mod writer;

#[path = "reader/fuzz.rs"]
mod fuzz;

#[path = "reader/shared.rs"]
mod shared;

#[path = "reader/cli.rs"]
mod cli;

#[path = "reader/formats.rs"]
mod formats;

#[path = "reader/limits.rs"]
mod limits;

use sfpview::error::LoadError;
use sfpview::volume::{
    self, CancelToken, ChannelData, FileFormat, LoadOptions, Progress, SampleType, Volume,
};
use std::path::{Path, PathBuf};
use std::sync::Mutex;
use tiff::encoder::{Compression, DeflateLevel, Predictor, TiffEncoder, TiffKind, colortype};
use tiff::tags::{ResolutionUnit, Tag};
use writer::{Comp, Page};

/// Load with the default options.
pub fn load(path: &Path) -> Result<Volume, LoadError> {
    volume::load(path, &LoadOptions::default())
}

/// A fresh temporary folder.
pub fn tmp() -> tempfile::TempDir {
    tempfile::tempdir().unwrap()
}

/// Write `bytes` to `dir/name`.
pub fn put(dir: &Path, name: &str, bytes: &[u8]) -> PathBuf {
    let p = dir.join(name);
    std::fs::write(&p, bytes).unwrap();
    p
}

/// A test value for channel `c`, slice `z`, pixel `i`, distinct enough to catch misplacement.
pub fn pattern(c: usize, z: usize, i: usize) -> u64 {
    (i as u64 * 7 + z as u64 * 131 + c as u64 * 1009 + (i as u64 * i as u64) % 13) % 251
}

/// Options of an encoder-written file.
#[derive(Clone)]
pub struct Enc<'a> {
    pub description: Option<&'a str>,
    /// Pixels per unit (x, y) and the unit.
    pub resolution: Option<(u32, u32, ResolutionUnit)>,
    pub compression: Compression,
    pub predictor: Predictor,
}

impl Default for Enc<'_> {
    fn default() -> Self {
        Self {
            description: None,
            resolution: None,
            compression: Compression::Uncompressed,
            predictor: Predictor::None,
        }
    }
}

/// Write pages of colour type `C` with the `tiff` encoder (classic or BigTIFF by `K`).
pub fn encode<C: colortype::ColorType, K: TiffKind>(
    path: &Path,
    w: u32,
    h: u32,
    pages: &[Vec<C::Inner>],
    opt: &Enc<'_>,
) where
    [C::Inner]: tiff::encoder::TiffValue,
{
    let file = std::fs::File::create(path).unwrap();
    let mut enc = TiffEncoder::<_, K>::new_generic(std::io::BufWriter::new(file))
        .unwrap()
        .with_compression(opt.compression)
        .with_predictor(opt.predictor);
    for (i, data) in pages.iter().enumerate() {
        let mut img = enc.new_image::<C>(w, h).unwrap();
        if let (0, Some(d)) = (i, opt.description) {
            if d.is_ascii() {
                img.encoder().write_tag(Tag::ImageDescription, d).unwrap();
            } else {
                // The encoder writes only ASCII; UTF-8 (µm) goes in as BYTE, as some writers do.
                img.encoder()
                    .write_tag(Tag::ImageDescription, d.as_bytes())
                    .unwrap();
            }
        }
        if let Some((x, y, unit)) = opt.resolution {
            img.resolution_unit(unit);
            img.x_resolution(tiff::encoder::Rational { n: x, d: 1 });
            img.y_resolution(tiff::encoder::Rational { n: y, d: 1 });
        }
        img.write_data(data).unwrap();
    }
}

/// u16 pages of `pattern` for (c, z) in page order `order(page) -> (c, z)`.
fn u16_pages(w: u32, h: u32, n: usize, order: impl Fn(usize) -> (usize, usize)) -> Vec<Vec<u16>> {
    (0..n)
        .map(|p| {
            let (c, z) = order(p);
            (0..(w * h) as usize)
                .map(|i| pattern(c, z, i) as u16 * 100)
                .collect()
        })
        .collect()
}

/// Check that channel `c` of `v` holds `pattern(c, z, i) * scale` everywhere.
fn assert_pattern(v: &Volume, scale: f64) {
    let [nx, ny, nz] = v.dims;
    for (c, ch) in v.channels.iter().enumerate() {
        for z in 0..nz {
            for i in 0..nx * ny {
                let got = ch.data.get_f64(z * nx * ny + i);
                let want = pattern(c, z, i) as f64 * scale;
                assert_eq!(got, want, "channel {c}, slice {z}, pixel {i}");
            }
        }
    }
}

// ---------------------------------------------------------------------------------------
// Sample types through the `tiff` encoder.

macro_rules! dtype_test {
    ($name:ident, $color:ty, $t:ty, $stype:expr) => {
        #[test]
        fn $name() {
            let d = tmp();
            let p = d.path().join("x.tif");
            let (w, h) = (5u32, 4u32);
            let pages: Vec<Vec<$t>> = (0..3)
                .map(|z| (0..20).map(|i| pattern(0, z, i) as $t).collect())
                .collect();
            encode::<$color, tiff::encoder::TiffKindStandard>(&p, w, h, &pages, &Enc::default());
            let v = load(&p).unwrap();
            assert_eq!(v.dims, [5, 4, 3]);
            assert_eq!(v.sample_type(), $stype);
            assert_eq!(v.voxel_size_um, None);
            assert_eq!(v.source.format, FileFormat::Plain);
            let want: Vec<$t> = pages.concat();
            for (k, w) in want.iter().enumerate() {
                assert_eq!(v.channels[0].data.get_f64(k), f64::from(*w), "sample {k}");
            }
        }
    };
}

dtype_test!(reads_uint8, colortype::Gray8, u8, SampleType::U8);
dtype_test!(reads_int8, colortype::GrayI8, i8, SampleType::I8);
dtype_test!(reads_uint16, colortype::Gray16, u16, SampleType::U16);
dtype_test!(reads_int16, colortype::GrayI16, i16, SampleType::I16);
dtype_test!(reads_uint32, colortype::Gray32, u32, SampleType::U32);
dtype_test!(reads_int32, colortype::GrayI32, i32, SampleType::I32);
dtype_test!(reads_float32, colortype::Gray32Float, f32, SampleType::F32);
dtype_test!(reads_float64, colortype::Gray64Float, f64, SampleType::F64);

#[test]
fn negative_values_keep_their_sign() {
    let d = tmp();
    let p = d.path().join("neg.tif");
    let page: Vec<i16> = vec![-300, -1, 0, 1, 32767, -32768];
    encode::<colortype::GrayI16, tiff::encoder::TiffKindStandard>(
        &p,
        3,
        2,
        std::slice::from_ref(&page),
        &Enc::default(),
    );
    let v = load(&p).unwrap();
    assert_eq!(v.channels[0].data, ChannelData::I16(page));
}

// ---------------------------------------------------------------------------------------
// Compression and predictors through the encoder; BigTIFF; RGB.

#[test]
fn encoder_compressions_with_and_without_predictor() {
    let d = tmp();
    let cases = [
        ("lzw", Compression::Lzw, Predictor::None, "LZW"),
        ("lzw-pred", Compression::Lzw, Predictor::Horizontal, "LZW"),
        (
            "deflate",
            Compression::Deflate(DeflateLevel::Balanced),
            Predictor::None,
            "Deflate",
        ),
        (
            "deflate-pred",
            Compression::Deflate(DeflateLevel::Fast),
            Predictor::Horizontal,
            "Deflate",
        ),
        (
            "packbits",
            Compression::Packbits,
            Predictor::None,
            "PackBits",
        ),
    ];
    for (name, compression, predictor, label) in cases {
        let p = d.path().join(format!("{name}.tif"));
        let pages = u16_pages(37, 19, 4, |z| (0, z));
        let opt = Enc {
            compression,
            predictor,
            ..Enc::default()
        };
        encode::<colortype::Gray16, tiff::encoder::TiffKindStandard>(&p, 37, 19, &pages, &opt);
        let v = load(&p).unwrap_or_else(|e| panic!("{name}: {e}"));
        assert_eq!(v.dims, [37, 19, 4], "{name}");
        assert_eq!(v.source.compression, label, "{name}");
        assert_pattern(&v, 100.0);
    }
}

#[test]
fn bigtiff_from_the_encoder() {
    let d = tmp();
    let p = d.path().join("big.tif");
    let pages = u16_pages(8, 6, 3, |z| (0, z));
    encode::<colortype::Gray16, tiff::encoder::TiffKindBig>(&p, 8, 6, &pages, &Enc::default());
    let v = load(&p).unwrap();
    assert!(v.source.bigtiff);
    assert_eq!(v.dims, [8, 6, 3]);
    assert_pattern(&v, 100.0);
}

#[test]
fn rgb_contiguous_pages_are_three_channels() {
    let d = tmp();
    let p = d.path().join("rgb.tif");
    let (w, h) = (6u32, 5u32);
    let pages: Vec<Vec<u8>> = (0..2)
        .map(|z| {
            (0..(w * h) as usize)
                .flat_map(|i| (0..3).map(move |c| pattern(c, z, i) as u8))
                .collect()
        })
        .collect();
    encode::<colortype::RGB8, tiff::encoder::TiffKindStandard>(&p, w, h, &pages, &Enc::default());
    let v = load(&p).unwrap();
    assert_eq!(v.dims, [6, 5, 2]);
    assert_eq!(v.channels.len(), 3);
    assert_pattern(&v, 1.0);
}

// ---------------------------------------------------------------------------------------
// ImageJ hyperstacks.

#[test]
fn imagej_hyperstack_order_and_first_time_point() {
    let d = tmp();
    let p = d.path().join("ij.tif");
    let (c_n, z_n, t_n) = (2, 3, 2);
    let desc = "ImageJ=1.54f\nimages=12\nchannels=2\nslices=3\nframes=2\nhyperstack=true\nunit=micron\nspacing=0.75\n";
    // Page c + C·(z + Z·t); frame 1 gets a different pattern (must not be loaded).
    let pages = u16_pages(9, 7, c_n * z_n * t_n, |p| {
        let (c, z, t) = (p % c_n, (p / c_n) % z_n, p / (c_n * z_n));
        (c, z + 50 * t)
    });
    let opt = Enc {
        description: Some(desc),
        resolution: Some((4, 5, ResolutionUnit::None)),
        ..Enc::default()
    };
    encode::<colortype::Gray16, tiff::encoder::TiffKindStandard>(&p, 9, 7, &pages, &opt);
    let v = load(&p).unwrap();
    assert_eq!(v.source.format, FileFormat::ImageJ);
    assert_eq!(v.dims, [9, 7, 3]);
    assert_eq!(v.channels.len(), 2);
    assert_eq!(v.source.time_points, 2);
    assert_eq!(v.voxel_size_um, Some([0.25, 0.2, 0.75]));
    assert_pattern(&v, 100.0);
}

#[test]
fn imagej_unit_spellings() {
    let d = tmp();
    let cases: [(&str, f64); 9] = [
        ("micron", 1.0),
        ("um", 1.0),
        ("µm", 1.0),
        ("\\u00B5m", 1.0),
        ("microns", 1.0),
        ("nm", 1e-3),
        ("mm", 1e3),
        ("cm", 1e4),
        ("pixel", f64::NAN),
    ];
    for (i, (unit, factor)) in cases.iter().enumerate() {
        let p = d.path().join(format!("u{i}.tif"));
        let desc = format!("ImageJ=1.53t\nimages=2\nslices=2\nunit={unit}\nspacing=3\n");
        let opt = Enc {
            description: Some(&desc),
            resolution: Some((2, 2, ResolutionUnit::None)),
            ..Enc::default()
        };
        encode::<colortype::Gray16, tiff::encoder::TiffKindStandard>(
            &p,
            4,
            4,
            &u16_pages(4, 4, 2, |z| (0, z)),
            &opt,
        );
        let v = load(&p).unwrap();
        if factor.is_nan() {
            assert_eq!(v.voxel_size_um, None, "unit {unit}");
            continue;
        }
        let s = v
            .voxel_size_um
            .unwrap_or_else(|| panic!("unit {unit}: no voxel size"));
        let want = [0.5 * factor, 0.5 * factor, 3.0 * factor];
        for a in 0..3 {
            assert!(
                (s[a] - want[a]).abs() <= 1e-9 * want[a],
                "unit {unit}: {s:?} != {want:?}"
            );
        }
    }
}

#[test]
fn imagej_without_spacing_is_one_unit_in_z() {
    let d = tmp();
    let p = d.path().join("nospacing.tif");
    let opt = Enc {
        description: Some("ImageJ=1.53t\nimages=3\nslices=3\nunit=nm\n"),
        resolution: Some((10, 10, ResolutionUnit::None)),
        ..Enc::default()
    };
    encode::<colortype::Gray16, tiff::encoder::TiffKindStandard>(
        &p,
        4,
        4,
        &u16_pages(4, 4, 3, |z| (0, z)),
        &opt,
    );
    let s = load(&p).unwrap().voxel_size_um.unwrap();
    assert!(
        (s[0] - 1e-4).abs() < 1e-12 && (s[2] - 1e-3).abs() < 1e-12,
        "{s:?}"
    );
}

#[test]
fn imagej_declaring_more_planes_than_pages_is_truncated() {
    let d = tmp();
    let p = d.path().join("short.tif");
    let opt = Enc {
        description: Some("ImageJ=1.53t\nimages=10\nslices=10\n"),
        compression: Compression::Deflate(DeflateLevel::Fast),
        ..Enc::default()
    };
    encode::<colortype::Gray16, tiff::encoder::TiffKindStandard>(
        &p,
        4,
        4,
        &u16_pages(4, 4, 3, |z| (0, z)),
        &opt,
    );
    assert!(matches!(load(&p), Err(LoadError::Truncated(_))));
}

#[test]
fn imagej_contiguous_single_ifd_layout() {
    // ImageJ's layout for files over 4 GiB: one IFD, every plane back to back.
    let d = tmp();
    let mut page = Page::u16(
        4,
        3,
        &(0..12).map(|i| pattern(0, 0, i) as u16).collect::<Vec<_>>(),
    );
    page.description = Some("ImageJ=1.54f\nimages=3\nslices=3\n".to_owned());
    let mut bytes = writer::write(&writer::File {
        pages: vec![page],
        ..Default::default()
    });
    // Find the strip (right after the 8-byte header) and append planes 1 and 2 after it…
    // The hand writer puts data first, so planes 1, 2 must follow at byte 8 + 24.
    let mut planes = Vec::new();
    for z in 1..3 {
        planes.extend((0..12).flat_map(|i| (pattern(0, z, i) as u16).to_le_bytes()));
    }
    let ifd_start = 8 + 24;
    // Rebuild: header, plane 0, planes 1–2, then the IFD (offsets shifted by 48).
    let ifd = bytes.split_off(ifd_start);
    let new_ifd_at = (ifd_start + planes.len()) as u32;
    bytes[4..8].copy_from_slice(&new_ifd_at.to_le_bytes());
    let mut ifd = ifd;
    // Shift out-of-line value offsets inside the IFD by the inserted length.
    let n = u16::from_le_bytes([ifd[0], ifd[1]]) as usize;
    for e in 0..n {
        let at = 2 + e * 12;
        let ty = u16::from_le_bytes([ifd[at + 2], ifd[at + 3]]);
        let count = u32::from_le_bytes(ifd[at + 4..at + 8].try_into().unwrap());
        let size = match ty {
            3 => 2,
            4 => 4,
            5 => 8,
            _ => 1,
        } * count as usize;
        if size > 4 {
            let off =
                u32::from_le_bytes(ifd[at + 8..at + 12].try_into().unwrap()) + planes.len() as u32;
            ifd[at + 8..at + 12].copy_from_slice(&off.to_le_bytes());
        }
    }
    bytes.extend(planes);
    bytes.extend(ifd);
    let p = put(d.path(), "ij4g.tif", &bytes);
    let v = load(&p).unwrap();
    assert_eq!(v.dims, [4, 3, 3]);
    assert_pattern(&v, 1.0);
}

// ---------------------------------------------------------------------------------------
// OME-TIFF.

fn ome_xml(order: &str, sizes: (usize, usize, usize), extra_pixels: &str, body: &str) -> String {
    let (z, c, t) = sizes;
    format!(
        r#"<?xml version="1.0" encoding="UTF-8"?><OME xmlns="http://www.openmicroscopy.org/Schemas/OME/2016-06"><Image ID="Image:0"><Pixels ID="Pixels:0" DimensionOrder="{order}" Type="uint16" SizeX="6" SizeY="5" SizeZ="{z}" SizeC="{c}" SizeT="{t}" {extra_pixels}>{body}</Pixels></Image></OME>"#
    )
}

#[test]
fn ome_dimension_orders_map_planes() {
    let d = tmp();
    let (z_n, c_n, t_n) = (3, 2, 2);
    for order in ["XYZCT", "XYCZT", "XYZTC", "XYCTZ", "XYTZC", "XYTCZ"] {
        let p = d.path().join(format!("{order}.ome.tif"));
        let names = r#"<Channel ID="Channel:0:0" Name="DAPI" SamplesPerPixel="1"/><Channel ID="Channel:0:1" Name="GFP" SamplesPerPixel="1"/>"#;
        let xml = ome_xml(
            order,
            (z_n, c_n, t_n),
            r#"PhysicalSizeX="250" PhysicalSizeXUnit="nm" PhysicalSizeY="0.25" PhysicalSizeZ="1.5" PhysicalSizeZUnit="µm""#,
            &format!(r#"{names}<TiffData IFD="0" PlaneCount="12"/>"#),
        );
        // Plane index → (z, c, t) in this order, fastest first.
        let axes: Vec<char> = order[2..].chars().collect();
        let coords = |p: usize| {
            let mut rest = p;
            let (mut z, mut c, mut t) = (0, 0, 0);
            for a in &axes {
                let n = match a {
                    'Z' => z_n,
                    'C' => c_n,
                    _ => t_n,
                };
                let v = rest % n;
                rest /= n;
                match a {
                    'Z' => z = v,
                    'C' => c = v,
                    _ => t = v,
                }
            }
            (z, c, t)
        };
        let pages = u16_pages(6, 5, 12, |p| {
            let (z, c, t) = coords(p);
            (c, z + 40 * t)
        });
        let opt = Enc {
            description: Some(&xml),
            ..Enc::default()
        };
        encode::<colortype::Gray16, tiff::encoder::TiffKindStandard>(&p, 6, 5, &pages, &opt);
        let v = load(&p).unwrap_or_else(|e| panic!("{order}: {e}"));
        assert_eq!(v.source.format, FileFormat::Ome, "{order}");
        assert_eq!(v.dims, [6, 5, 3], "{order}");
        assert_eq!(v.source.time_points, 2, "{order}");
        assert_eq!(v.channels[0].name.as_deref(), Some("DAPI"));
        assert_eq!(v.channels[1].name.as_deref(), Some("GFP"));
        let s = v.voxel_size_um.unwrap();
        assert!(
            (s[0] - 0.25).abs() < 1e-12 && s[1] == 0.25 && s[2] == 1.5,
            "{order}: {s:?}"
        );
        assert_pattern(&v, 100.0);
    }
}

#[test]
fn ome_tiffdata_per_plane_and_default_sizes() {
    // Planes listed one TiffData each, out of file order; no PhysicalSize at all.
    let d = tmp();
    let p = d.path().join("td.ome.tif");
    let body = r#"<TiffData FirstZ="1" IFD="0" PlaneCount="1"/><TiffData FirstZ="0" IFD="1"/>"#;
    let xml = ome_xml("XYZCT", (2, 1, 1), "", body);
    let pages = u16_pages(6, 5, 2, |p| (0, 1 - p));
    encode::<colortype::Gray16, tiff::encoder::TiffKindStandard>(
        &p,
        6,
        5,
        &pages,
        &Enc {
            description: Some(&xml),
            ..Enc::default()
        },
    );
    let v = load(&p).unwrap();
    assert_eq!(v.voxel_size_um, None);
    assert_pattern(&v, 100.0);

    // Only PhysicalSizeX given: the others are 1 µm.
    let p = d.path().join("px.ome.tif");
    let xml = ome_xml("XYZCT", (2, 1, 1), r#"PhysicalSizeX="0.5""#, "");
    encode::<colortype::Gray16, tiff::encoder::TiffKindStandard>(
        &p,
        6,
        5,
        &u16_pages(6, 5, 2, |z| (0, z)),
        &Enc {
            description: Some(&xml),
            ..Enc::default()
        },
    );
    assert_eq!(load(&p).unwrap().voxel_size_um, Some([0.5, 1.0, 1.0]));
}

#[test]
fn ome_with_missing_planes_is_an_error() {
    let d = tmp();
    let p = d.path().join("miss.ome.tif");
    let xml = ome_xml(
        "XYZCT",
        (4, 1, 1),
        "",
        r#"<TiffData IFD="0" PlaneCount="4"/>"#,
    );
    encode::<colortype::Gray16, tiff::encoder::TiffKindStandard>(
        &p,
        6,
        5,
        &u16_pages(6, 5, 2, |z| (0, z)),
        &Enc {
            description: Some(&xml),
            ..Enc::default()
        },
    );
    assert!(
        matches!(load(&p), Err(LoadError::Truncated(_))),
        "{:?}",
        load(&p).err()
    );
    let p = d.path().join("size.ome.tif");
    let xml = ome_xml("XYZCT", (1, 1, 1), "", "");
    encode::<colortype::Gray16, tiff::encoder::TiffKindStandard>(
        &p,
        7,
        5,
        &u16_pages(7, 5, 1, |z| (0, z)),
        &Enc {
            description: Some(&xml),
            ..Enc::default()
        },
    );
    assert!(matches!(load(&p), Err(LoadError::Inconsistent(_))));
}

// ---------------------------------------------------------------------------------------
// Hand-written variants: byte order, tiles, planar configuration, predictors, Zstd, PackBits.

/// A 2-sample or 1-sample page of pattern values for slice `z` in `bytes`-byte samples.
fn hand_page(w: u32, h: u32, spp: u16, bytes: usize, format: u16, z: usize) -> Page {
    let mut data = Vec::new();
    for i in 0..(w * h) as usize {
        for c in 0..spp as usize {
            let v = pattern(c, z, i);
            match (format, bytes) {
                (3, 4) => data.extend((v as f32 * 0.5).to_le_bytes()),
                (3, 8) => data.extend((v as f64 * 0.5).to_le_bytes()),
                (2, _) => data.extend(&(v as i64 - 100).to_le_bytes()[..bytes]),
                _ => data.extend(&v.to_le_bytes()[..bytes]),
            }
        }
    }
    Page::new(w, h, spp, bytes, format, data)
}

/// The value `hand_page` stores.
fn hand_value(format: u16, c: usize, z: usize, i: usize) -> f64 {
    let v = pattern(c, z, i);
    match format {
        3 => v as f64 * 0.5,
        2 => v as f64 - 100.0,
        _ => v as f64,
    }
}

fn check_hand(v: &Volume, format: u16, what: &str) {
    let [nx, ny, nz] = v.dims;
    for (c, ch) in v.channels.iter().enumerate() {
        for z in 0..nz {
            for i in 0..nx * ny {
                assert_eq!(
                    ch.data.get_f64(z * nx * ny + i),
                    hand_value(format, c, z, i),
                    "{what}: channel {c} slice {z} pixel {i}"
                );
            }
        }
    }
}

#[test]
fn hand_written_variants() {
    let d = tmp();
    // (name, big-endian, BigTIFF, samples, bytes, format, compression, predictor, planar, tiles, rows/strip)
    type Case = (
        &'static str,
        bool,
        bool,
        u16,
        usize,
        u16,
        Comp,
        u16,
        bool,
        Option<(u32, u32)>,
        u32,
    );
    let cases: [Case; 14] = [
        (
            "be-u16",
            true,
            false,
            1,
            2,
            1,
            Comp::None,
            1,
            false,
            None,
            3,
        ),
        (
            "be-f32",
            true,
            false,
            1,
            4,
            3,
            Comp::None,
            1,
            false,
            None,
            100,
        ),
        (
            "be-i32-deflate-pred",
            true,
            false,
            1,
            4,
            2,
            Comp::Deflate,
            2,
            false,
            None,
            4,
        ),
        (
            "be-bigtiff-u16",
            true,
            true,
            1,
            2,
            1,
            Comp::None,
            1,
            false,
            None,
            5,
        ),
        (
            "tiles-u16",
            false,
            false,
            1,
            2,
            1,
            Comp::None,
            1,
            false,
            Some((16, 16)),
            0,
        ),
        (
            "tiles-be-deflate",
            true,
            false,
            1,
            2,
            1,
            Comp::Deflate,
            2,
            false,
            Some((16, 32)),
            0,
        ),
        (
            "tiles-rgb-planar",
            false,
            false,
            3,
            1,
            1,
            Comp::PackBits,
            1,
            true,
            Some((16, 16)),
            0,
        ),
        (
            "planar-rgb-strips",
            false,
            false,
            3,
            2,
            1,
            Comp::None,
            1,
            true,
            None,
            7,
        ),
        (
            "contig-2ch-u16",
            false,
            false,
            2,
            2,
            1,
            Comp::Zstd,
            2,
            false,
            None,
            6,
        ),
        (
            "float-pred-f32",
            false,
            false,
            1,
            4,
            3,
            Comp::Deflate,
            3,
            false,
            None,
            5,
        ),
        (
            "float-pred-f64-be",
            true,
            false,
            1,
            8,
            3,
            Comp::Zstd,
            3,
            false,
            None,
            9,
        ),
        (
            "float-pred-f32-2ch-tiles",
            false,
            false,
            2,
            4,
            3,
            Comp::Deflate,
            3,
            false,
            Some((16, 16)),
            0,
        ),
        (
            "packbits-hand-u8",
            false,
            false,
            1,
            1,
            1,
            Comp::PackBits,
            1,
            false,
            None,
            2,
        ),
        (
            "zstd-u32",
            false,
            true,
            1,
            4,
            1,
            Comp::Zstd,
            1,
            false,
            None,
            8,
        ),
    ];
    for (name, be, big, spp, bytes, format, comp, predictor, planar, tiles, rps) in cases {
        let (w, h) = (21u32, 19u32);
        let pages = (0..3)
            .map(|z| {
                let mut p = hand_page(w, h, spp, bytes, format, z);
                p.comp = comp;
                p.predictor = predictor;
                p.planar_separate = planar;
                p.tiles = tiles;
                if rps > 0 {
                    p.rows_per_strip = rps;
                }
                p
            })
            .collect();
        let bytes_out = writer::write(&writer::File {
            big_endian: be,
            bigtiff: big,
            pages,
        });
        let p = put(d.path(), &format!("{name}.tif"), &bytes_out);
        let v = load(&p).unwrap_or_else(|e| panic!("{name}: {e}"));
        assert_eq!(v.dims, [21, 19, 3], "{name}");
        assert_eq!(v.channels.len(), spp as usize, "{name}");
        assert_eq!(v.source.big_endian, be, "{name}");
        assert_eq!(v.source.bigtiff, big, "{name}");
        check_hand(&v, format, name);
    }
}

/// Uncompressed strips are read straight into the volume, each run of strips that lie back to
/// back in one read; strips stored out of order, with gaps, padding or junk after them, and
/// in both byte orders must come out the same.
#[test]
fn uncompressed_strips_out_of_order_with_slack() {
    let d = tmp();
    // (name, big-endian, samples, bytes, format, planar, rows/strip, junk after each strip)
    type Case = (
        &'static str,
        bool,
        u16,
        usize,
        u16,
        bool,
        u32,
        Option<usize>,
    );
    let cases: [Case; 8] = [
        ("u8-odd-rows", false, 1, 1, 1, false, 3, Some(0)),
        ("u8-junk", false, 1, 1, 1, false, 5, Some(7)),
        ("be-u16-junk", true, 1, 2, 1, false, 4, Some(3)),
        ("le-i16-one-strip", false, 1, 2, 2, false, 19, Some(2)),
        ("be-f64", true, 1, 8, 3, false, 6, Some(1)),
        ("rgb-contig-u16", false, 3, 2, 1, false, 5, Some(4)),
        ("be-rgb-planar-u32", true, 3, 4, 1, true, 7, Some(5)),
        ("be-rgb-planar-in-order", true, 3, 4, 1, true, 7, None),
    ];
    for (name, be, spp, bytes, format, planar, rps, scrambled) in cases {
        let pages = (0..3)
            .map(|z| {
                let mut p = hand_page(21, 19, spp, bytes, format, z);
                p.planar_separate = planar;
                p.rows_per_strip = rps;
                p.scrambled = scrambled;
                p
            })
            .collect();
        let file = writer::write(&writer::File {
            big_endian: be,
            bigtiff: false,
            pages,
        });
        let p = put(d.path(), &format!("{name}.tif"), &file);
        let v = load(&p).unwrap_or_else(|e| panic!("{name}: {e}"));
        assert_eq!(v.dims, [21, 19, 3], "{name}");
        assert_eq!(v.channels.len(), usize::from(spp), "{name}");
        check_hand(&v, format, name);
    }

    // A strip whose byte count is short of its rows is refused, not read past.
    let mut page = hand_page(21, 19, 1, 2, 1, 0);
    page.rows_per_strip = 4;
    let counts: Vec<u8> = [168u32, 168, 100, 168, 126]
        .iter()
        .flat_map(|c| c.to_le_bytes())
        .collect();
    page.extra.push((279, 4, 5, counts));
    let file = writer::write(&writer::File {
        pages: vec![page],
        ..Default::default()
    });
    let p = put(d.path(), "short-strip.tif", &file);
    let err = load(&p)
        .expect_err("a short strip must be refused")
        .to_string();
    assert!(err.contains("strip 2"), "{err}");
}

#[test]
fn plain_resolution_counts_only_in_centimetres() {
    let d = tmp();
    let mk = |unit: u16| {
        let mut p = hand_page(4, 4, 1, 2, 1, 0);
        p.resolution = Some((20_000.0, 10_000.0, unit));
        writer::write(&writer::File {
            pages: vec![p],
            ..Default::default()
        })
    };
    let cm = load(&put(d.path(), "cm.tif", &mk(3))).unwrap();
    assert_eq!(cm.voxel_size_um, Some([0.5, 1.0, 0.5]));
    let inch = load(&put(d.path(), "in.tif", &mk(2))).unwrap();
    assert_eq!(inch.voxel_size_um, None);
    let none = load(&put(d.path(), "none.tif", &mk(1))).unwrap();
    assert_eq!(none.voxel_size_um, None);
}

#[test]
fn reduced_resolution_pages_are_skipped() {
    let d = tmp();
    let mut thumb = hand_page(2, 2, 1, 2, 1, 9);
    thumb.extra.push((254, 4, 1, 1u32.to_le_bytes().to_vec()));
    let pages = vec![
        hand_page(8, 8, 1, 2, 1, 0),
        thumb,
        hand_page(8, 8, 1, 2, 1, 1),
    ];
    let p = put(
        d.path(),
        "thumbs.tif",
        &writer::write(&writer::File {
            pages,
            ..Default::default()
        }),
    );
    let v = load(&p).unwrap();
    assert_eq!(v.dims, [8, 8, 2]);
    check_hand(&v, 1, "thumbs");
}

// ---------------------------------------------------------------------------------------
// Folders of single-plane files.

#[test]
fn folder_of_slices_in_natural_order() {
    let d = tmp();
    for z in 0..12 {
        let mut page = hand_page(5, 4, 1, 2, 1, z);
        if z == 0 {
            page.description = Some("ImageJ=1.54f\nunit=micron\nspacing=2.5\n".to_owned());
            page.resolution = Some((4.0, 4.0, 1));
        }
        let bytes = writer::write(&writer::File {
            pages: vec![page],
            ..Default::default()
        });
        put(d.path(), &format!("slice_z{}.tif", z + 1), &bytes);
    }
    put(d.path(), "notes.txt", b"not a tiff");
    put(d.path(), ".hidden.tif", b"junk");
    let v = load(d.path()).unwrap();
    assert_eq!(v.source.format, FileFormat::Folder);
    assert_eq!(v.dims, [5, 4, 12]);
    assert_eq!(v.voxel_size_um, Some([0.25, 0.25, 2.5]));
    check_hand(&v, 1, "folder");

    // A slice of another size is refused.
    let odd = writer::write(&writer::File {
        pages: vec![hand_page(6, 4, 1, 2, 1, 0)],
        ..Default::default()
    });
    put(d.path(), "slice_z13.tif", &odd);
    assert!(matches!(load(d.path()), Err(LoadError::Inconsistent(_))));
    let empty = tmp();
    assert!(load(empty.path()).is_err());
}

// ---------------------------------------------------------------------------------------
// Progress, cancellation, memory budget.

fn stack_file(dir: &Path, pages: usize) -> PathBuf {
    let p = dir.join("stack.tif");
    encode::<colortype::Gray16, tiff::encoder::TiffKindStandard>(
        &p,
        16,
        16,
        &u16_pages(16, 16, pages, |z| (0, z)),
        &Enc::default(),
    );
    p
}

#[test]
fn progress_reports_every_plane_in_order() {
    let d = tmp();
    let p = stack_file(d.path(), 9);
    let seen = Mutex::new(Vec::new());
    let cb = |pr: Progress| seen.lock().unwrap().push(pr);
    let opts = LoadOptions {
        progress: Some(&cb),
        ..LoadOptions::default()
    };
    volume::load(&p, &opts).unwrap();
    let seen = seen.into_inner().unwrap();
    assert_eq!(seen.len(), 9);
    for (i, pr) in seen.iter().enumerate() {
        assert_eq!(
            *pr,
            Progress {
                planes_done: i + 1,
                planes_total: 9
            }
        );
    }
}

#[test]
fn cancel_stops_the_load() {
    let d = tmp();
    let p = stack_file(d.path(), 40);
    let token = CancelToken::new();
    token.cancel();
    let opts = LoadOptions {
        cancel: Some(&token),
        ..LoadOptions::default()
    };
    assert!(matches!(volume::load(&p, &opts), Err(LoadError::Cancelled)));

    // Raised from another thread (here: the progress callback) after the first plane.
    let token = CancelToken::new();
    let t2 = token.clone();
    let done = Mutex::new(0usize);
    let cb = move |_: Progress| {
        *done.lock().unwrap() += 1;
        t2.cancel();
    };
    let opts = LoadOptions {
        progress: Some(&cb),
        cancel: Some(&token),
        ..LoadOptions::default()
    };
    assert!(matches!(volume::load(&p, &opts), Err(LoadError::Cancelled)));
}

#[test]
fn memory_budget_refuses_before_loading() {
    let d = tmp();
    let p = stack_file(d.path(), 4); // 16·16·4·2 = 2048 bytes.
    let opts = LoadOptions {
        memory_budget_bytes: 2047,
        ..LoadOptions::default()
    };
    match volume::load(&p, &opts) {
        Err(LoadError::TooLarge {
            needed_bytes,
            budget_bytes,
        }) => {
            assert_eq!((needed_bytes, budget_bytes), (2048, 2047));
        }
        other => panic!("expected TooLarge, got {other:?}"),
    }
    let opts = LoadOptions {
        memory_budget_bytes: 2048,
        ..LoadOptions::default()
    };
    assert!(volume::load(&p, &opts).is_ok());
}

// ---------------------------------------------------------------------------------------
// Hostile files.

/// A tiny file whose tags declare a page of `w × h` 8-bit pixels.
pub fn declaring(w: u32, h: u32, comp: Comp) -> Vec<u8> {
    let mut page = hand_page(4, 4, 1, 1, 1, 0);
    page.comp = comp;
    page.extra.push((256, 4, 1, w.to_le_bytes().to_vec()));
    page.extra.push((257, 4, 1, h.to_le_bytes().to_vec()));
    page.extra.push((278, 4, 1, h.to_le_bytes().to_vec()));
    writer::write(&writer::File {
        pages: vec![page],
        ..Default::default()
    })
}

#[test]
fn a_terabyte_declared_is_refused_before_allocating() {
    let d = tmp();
    // 1 000 000 × 1 000 000 8-bit pixels = 1 TB in one uncompressed strip of a ~200-byte file.
    let p = put(
        d.path(),
        "tb.tif",
        &declaring(1_000_000, 1_000_000, Comp::None),
    );
    assert!(std::fs::metadata(&p).unwrap().len() < 1000);
    match load(&p) {
        Err(LoadError::TooLarge { needed_bytes, .. }) => {
            assert_eq!(needed_bytes, 1_000_000_000_000)
        }
        other => panic!("expected TooLarge, got {other:?}"),
    }
    // The same as a deflate strip (whose byte count is plausible).
    let p = put(
        d.path(),
        "tbz.tif",
        &declaring(1_000_000, 1_000_000, Comp::Deflate),
    );
    assert!(matches!(load(&p), Err(LoadError::TooLarge { .. })));
    // Within the budget but not backed by the file: the strip runs past the end.
    let p = put(d.path(), "mb.tif", &declaring(1000, 1000, Comp::None));
    assert!(matches!(
        load(&p),
        Err(LoadError::Malformed(_) | LoadError::Truncated(_))
    ));
}

#[test]
fn ifd_loops_are_detected() {
    let d = tmp();
    let pages = (0..3).map(|z| hand_page(4, 4, 1, 2, 1, z)).collect();
    let mut bytes = writer::write(&writer::File {
        pages,
        ..Default::default()
    });
    // Point the last IFD's next pointer back at the first IFD.
    let first_ifd = u32::from_le_bytes(bytes[4..8].try_into().unwrap());
    let mut at = first_ifd as usize;
    let mut last_next;
    loop {
        let n = u16::from_le_bytes([bytes[at], bytes[at + 1]]) as usize;
        last_next = at + 2 + 12 * n;
        let next = u32::from_le_bytes(bytes[last_next..last_next + 4].try_into().unwrap());
        if next == 0 {
            break;
        }
        at = next as usize;
    }
    bytes[last_next..last_next + 4].copy_from_slice(&first_ifd.to_le_bytes());
    let p = put(d.path(), "loop.tif", &bytes);
    assert!(
        matches!(load(&p), Err(LoadError::IfdLoop { page: 2 })),
        "{:?}",
        load(&p).err()
    );
}

#[test]
fn truncation_at_every_length_is_an_error() {
    let d = tmp();
    let pages = (0..2).map(|z| hand_page(6, 5, 1, 2, 1, z)).collect();
    let bytes = writer::write(&writer::File {
        pages,
        ..Default::default()
    });
    for len in 0..bytes.len() {
        let p = put(d.path(), "cut.tif", &bytes[..len]);
        assert!(load(&p).is_err(), "cut at {len} of {} loaded", bytes.len());
    }
    assert!(load(&put(d.path(), "whole.tif", &bytes)).is_ok());
}

#[test]
fn unsupported_sample_formats_and_absurd_counts() {
    let d = tmp();
    let with = |extra: Vec<writer::RawTag>| {
        let mut page = hand_page(4, 4, 1, 2, 1, 0);
        page.extra = extra;
        writer::write(&writer::File {
            pages: vec![page],
            ..Default::default()
        })
    };
    let cases: Vec<(&str, Vec<writer::RawTag>)> = vec![
        ("64-bit", vec![(258, 3, 1, 64u16.to_le_bytes().to_vec())]),
        (
            "24-bit float",
            vec![
                (258, 3, 1, 24u16.to_le_bytes().to_vec()),
                (339, 3, 1, 3u16.to_le_bytes().to_vec()),
            ],
        ),
        (
            "12-bit signed",
            vec![
                (258, 3, 1, 12u16.to_le_bytes().to_vec()),
                (339, 3, 1, 2u16.to_le_bytes().to_vec()),
            ],
        ),
        ("complex", vec![(339, 3, 1, 6u16.to_le_bytes().to_vec())]),
        ("void", vec![(339, 3, 1, 4u16.to_le_bytes().to_vec())]),
        (
            "old-style jpeg",
            vec![(259, 3, 1, 6u16.to_le_bytes().to_vec())],
        ),
        (
            "jpeg of 16-bit samples",
            vec![(259, 3, 1, 7u16.to_le_bytes().to_vec())],
        ),
        (
            "64 samples",
            vec![(277, 3, 1, 65u16.to_le_bytes().to_vec())],
        ),
    ];
    for (what, extra) in cases {
        let p = put(d.path(), "u.tif", &with(extra));
        assert!(
            matches!(load(&p), Err(LoadError::Unsupported(_))),
            "{what}: {:?}",
            load(&p).err()
        );
    }
    // Absurd counts: 2³¹ strip offsets; a description claiming 4 GB; 60 000 IFD entries.
    let absurd: Vec<(&str, Vec<writer::RawTag>)> = vec![
        (
            "offsets",
            vec![(273, 4, 1 << 31, 8u32.to_le_bytes().to_vec())],
        ),
        (
            "description",
            vec![(270, 2, u32::MAX as u64, 8u32.to_le_bytes().to_vec())],
        ),
        (
            "rows per strip 0",
            vec![(278, 4, 1, 0u32.to_le_bytes().to_vec())],
        ),
        ("width 0", vec![(256, 4, 1, 0u32.to_le_bytes().to_vec())]),
    ];
    for (what, extra) in absurd {
        let p = put(d.path(), "a.tif", &with(extra));
        assert!(
            matches!(
                load(&p),
                Err(LoadError::Malformed(_) | LoadError::Truncated(_))
            ),
            "{what}: {:?}",
            load(&p).err()
        );
    }
    let mut bytes = with(Vec::new());
    let ifd = u32::from_le_bytes(bytes[4..8].try_into().unwrap()) as usize;
    bytes[ifd..ifd + 2].copy_from_slice(&60_000u16.to_le_bytes());
    let p = put(d.path(), "n.tif", &bytes);
    assert!(load(&p).is_err());
}

#[test]
fn inconsistent_pages_are_refused() {
    let d = tmp();
    let pages = vec![hand_page(4, 4, 1, 2, 1, 0), hand_page(4, 4, 1, 1, 1, 1)];
    let p = put(
        d.path(),
        "types.tif",
        &writer::write(&writer::File {
            pages,
            ..Default::default()
        }),
    );
    assert!(matches!(load(&p), Err(LoadError::Inconsistent(_))));
    let pages = vec![hand_page(4, 4, 1, 2, 1, 0), hand_page(4, 5, 1, 2, 1, 1)];
    let p = put(
        d.path(),
        "sizes.tif",
        &writer::write(&writer::File {
            pages,
            ..Default::default()
        }),
    );
    let e = load(&p).unwrap_err();
    assert!(e.to_string().contains("4×5"), "{e}");
}

#[test]
fn regression_files_all_give_errors() {
    let bad = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("tests/data/bad");
    let mut checked = 0;
    for kind in std::fs::read_dir(&bad).unwrap().flatten() {
        if !kind.path().is_dir() {
            continue;
        }
        for f in std::fs::read_dir(kind.path()).unwrap().flatten() {
            if f.path().extension().is_some_and(|e| e == "tif") {
                // An ordinary error: not the message of a panic caught inside a codec.
                match load(&f.path()) {
                    Ok(_) => panic!("{} loaded", f.path().display()),
                    Err(e) => assert!(
                        !e.to_string().contains("the TIFF decoder failed"),
                        "{}: a codec panicked ({e})",
                        f.path().display()
                    ),
                }
                checked += 1;
            }
        }
    }
    assert!(checked > 0, "no regression files under {}", bad.display());
}

// ---------------------------------------------------------------------------------------
// Labels advice.

#[test]
fn int_labels_are_recognised() {
    let d = tmp();
    let p = d.path().join("labels.tif");
    let (w, h) = (32u32, 32u32);
    let pages: Vec<Vec<i32>> = (0..4usize)
        .map(|z| {
            (0..(w * h) as usize)
                .map(|i| {
                    let (x, y) = (i % 32, i / 32);
                    if (4..14).contains(&x) && (4..20).contains(&y) {
                        3 + (z % 2) as i32
                    } else if x > 20 && y > 10 {
                        9
                    } else {
                        0
                    }
                })
                .collect()
        })
        .collect();
    encode::<colortype::GrayI32, tiff::encoder::TiffKindStandard>(
        &p,
        w,
        h,
        &pages,
        &Enc::default(),
    );
    let v = load(&p).unwrap();
    assert!(volume::stats::looks_like_labels(&v.channels[0].data, 32));
    let grey = stack_file(d.path(), 3);
    let g = load(&grey).unwrap();
    assert!(!volume::stats::looks_like_labels(&g.channels[0].data, 16));
}

/// The statistics and label counts the reader makes while decoding each plane are those of
/// the whole channel computed afterwards.
// See: issue 9
#[test]
fn scans_made_while_reading_equal_the_statistics_of_the_volume() {
    let d = tmp();
    let mut files = vec![stack_file(d.path(), 3)];
    for (spp, bytes, format, planar) in [
        (3u16, 2usize, 1u16, true),
        (2, 4, 3, false),
        (1, 1, 2, false),
    ] {
        let pages = (0..3)
            .map(|z| {
                let mut p = hand_page(9, 7, spp, bytes, format, z);
                p.planar_separate = planar;
                p.comp = Comp::Deflate;
                p
            })
            .collect();
        files.push(put(
            d.path(),
            &format!("s{spp}-{bytes}-{format}.tif"),
            &writer::write(&writer::File {
                pages,
                ..Default::default()
            }),
        ));
    }
    for f in &files {
        let v = load(f).unwrap();
        assert_eq!(v.source.scans.len(), v.channels.len(), "{}", f.display());
        let from_scans = volume::stats::volume_stats(&v);
        for (c, ch) in v.channels.iter().enumerate() {
            assert_eq!(
                from_scans[c],
                volume::stats::channel_stats(&ch.data),
                "{} channel {c}",
                f.display()
            );
        }
        let direct: Vec<usize> = (0..v.channels.len())
            .filter(|&c| {
                v.channels[c].data.sample_type().is_integer()
                    && volume::stats::looks_like_labels(&v.channels[c].data, v.dims[0])
            })
            .collect();
        assert_eq!(
            volume::stats::label_candidates(&v),
            direct,
            "{}",
            f.display()
        );
    }
}
