//! The formats of issue 10, each written here in its layouts (both byte orders, strips and
//! tiles, planar 1 and 2, predictors where the format has them) and read back with the values
//! written: packed bit depths, float16, bilevel masks, palettes, JPEG, WebP, CCITT Group 4,
//! old-style LZW, tiles listed under StripOffsets.
// See: issue 10

use super::writer::{self, Comp, Page};
use super::{load, put, tmp};
use sfpview::volume::{ChannelData, SampleType, Volume};

/// A page of `spp` samples of `bits` bits, each value `value(c, x, y)`, in `bytes`-byte
/// containers (little-endian, as the writer takes them).
fn packed_page(
    w: u32,
    h: u32,
    spp: u16,
    bits: u16,
    value: &dyn Fn(usize, usize, usize) -> u64,
) -> Page {
    let bytes = match bits {
        0..=8 => 1,
        9..=16 => 2,
        _ => 4,
    };
    let mut data = Vec::new();
    for y in 0..h as usize {
        for x in 0..w as usize {
            for c in 0..spp as usize {
                data.extend(&value(c, x, y).to_le_bytes()[..bytes]);
            }
        }
    }
    let mut p = Page::new(w, h, spp, bytes, 1, data);
    p.bits = Some(bits);
    p
}

/// Channel `c` of `v` at pixel (x, y) of slice 0.
fn at(v: &Volume, c: usize, x: usize, y: usize) -> f64 {
    v.channels[c].data.get_f64(y * v.dims[0] + x)
}

/// One layout of a written page.
#[derive(Clone, Copy, Debug)]
struct Layout {
    big_endian: bool,
    tiles: Option<(u32, u32)>,
    planar: bool,
    predictor: u16,
    comp: Comp,
    rows_per_strip: u32,
}

const LAYOUTS: [Layout; 5] = [
    Layout {
        big_endian: false,
        tiles: None,
        planar: false,
        predictor: 1,
        comp: Comp::None,
        rows_per_strip: 13,
    },
    Layout {
        big_endian: true,
        tiles: Some((16, 16)),
        planar: false,
        predictor: 1,
        comp: Comp::Deflate,
        rows_per_strip: 13,
    },
    Layout {
        big_endian: true,
        tiles: None,
        planar: true,
        predictor: 2,
        comp: Comp::Lzw,
        rows_per_strip: 4,
    },
    Layout {
        big_endian: false,
        tiles: Some((16, 8)),
        planar: true,
        predictor: 2,
        comp: Comp::PackBits,
        rows_per_strip: 13,
    },
    Layout {
        big_endian: false,
        tiles: None,
        planar: false,
        predictor: 2,
        comp: Comp::Zstd,
        rows_per_strip: 5,
    },
];

/// Write `page` in `layout` and load it.
fn write_and_load(mut page: Page, layout: Layout, name: &str) -> Volume {
    page.comp = layout.comp;
    page.tiles = layout.tiles;
    page.planar_separate = layout.planar;
    page.predictor = layout.predictor;
    page.rows_per_strip = layout.rows_per_strip;
    let d = tmp();
    let p = put(
        d.path(),
        name,
        &writer::write(&writer::File {
            big_endian: layout.big_endian,
            bigtiff: false,
            pages: vec![page],
        }),
    );
    load(&p).unwrap_or_else(|e| panic!("{name} {layout:?}: {e}"))
}

#[test]
fn packed_bit_depths_unpack_into_the_smallest_type() {
    let (w, h) = (21u32, 13u32);
    for bits in [1u16, 2, 3, 4, 5, 7, 10, 12, 14, 24] {
        let max = (1u64 << bits) - 1;
        // Non-decreasing along each row (the predictor's differences stay in range), yet
        // reaching the top bits.
        let value = move |c: usize, x: usize, y: usize| {
            ((x as u64 * max) / 20)
                .saturating_sub((y + c) as u64 % 3)
                .min(max)
        };
        for spp in [1u16, 3] {
            for layout in LAYOUTS {
                let page = packed_page(w, h, spp, bits, &value);
                let v = write_and_load(page, layout, "packed.tif");
                let want = match bits {
                    0..=8 => SampleType::U8,
                    9..=16 => SampleType::U16,
                    _ => SampleType::U32,
                };
                assert_eq!(v.sample_type(), want, "{bits} bits");
                assert_eq!(v.source.stored.bits, Some(bits));
                assert_eq!(v.channels.len(), usize::from(spp));
                for c in 0..usize::from(spp) {
                    for y in 0..h as usize {
                        for x in 0..w as usize {
                            assert_eq!(
                                at(&v, c, x, y),
                                value(c, x, y) as f64,
                                "{bits} bits, {spp} samples, {layout:?}: channel {c} at ({x}, {y})"
                            );
                        }
                    }
                }
            }
        }
    }
}

#[test]
fn float16_reads_as_f32_with_every_predictor() {
    let (w, h) = (19u32, 11u32);
    let value = |c: usize, x: usize, y: usize| {
        half::f16::from_f32((x as f32 - 7.25) * 0.5 + y as f32 * 3.0 - c as f32 * 100.0)
    };
    for predictor in [1u16, 2, 3] {
        for layout in LAYOUTS {
            let layout = Layout {
                predictor,
                ..layout
            };
            let spp = 2u16;
            let mut data = Vec::new();
            for y in 0..h as usize {
                for x in 0..w as usize {
                    for c in 0..usize::from(spp) {
                        data.extend(value(c, x, y).to_bits().to_le_bytes());
                    }
                }
            }
            let page = Page::new(w, h, spp, 2, 3, data);
            let v = write_and_load(page, layout, "f16.tif");
            assert_eq!(v.sample_type(), SampleType::F32);
            assert_eq!(v.source.stored.bits, Some(16));
            for c in 0..2 {
                for y in 0..h as usize {
                    for x in 0..w as usize {
                        assert_eq!(
                            at(&v, c, x, y),
                            f64::from(value(c, x, y).to_f32()),
                            "predictor {predictor}, {layout:?}: channel {c} at ({x}, {y})"
                        );
                    }
                }
            }
        }
    }
}

/// A bilevel page: 1 inside a disc, 0 outside.
fn disc(x: usize, y: usize) -> u64 {
    let (dx, dy) = (x as i64 - 12, y as i64 - 9);
    u64::from(dx * dx + dy * dy < 40)
}

#[test]
fn bilevel_pages_are_zero_one_and_offered_as_labels() {
    let (w, h) = (29u32, 19u32);
    // A predictor means nothing to 0/1 values.
    let mut layouts = LAYOUTS
        .map(|l| Layout {
            planar: false,
            predictor: 1,
            ..l
        })
        .to_vec();
    // CCITT Group 4 in strips and tiles.
    for tiles in [None, Some((16, 16))] {
        layouts.push(Layout {
            big_endian: false,
            tiles,
            planar: false,
            predictor: 1,
            comp: Comp::Fax4,
            rows_per_strip: 7,
        });
    }
    for layout in layouts {
        for photometric in [0u16, 1] {
            let mut page = packed_page(w, h, 1, 1, &|_, x, y| disc(x, y));
            page.photometric = Some(photometric);
            let v = write_and_load(page, layout, "mask.tif");
            assert_eq!(v.sample_type(), SampleType::U8);
            assert_eq!(v.source.stored.bits, Some(1));
            assert!(v.source.stored.offers_labels());
            assert_eq!(v.source.stored.min_is_white, photometric == 0);
            for y in 0..h as usize {
                for x in 0..w as usize {
                    assert_eq!(
                        at(&v, 0, x, y),
                        disc(x, y) as f64,
                        "{layout:?}, photometric {photometric}: ({x}, {y})"
                    );
                }
            }
        }
    }
}

#[test]
fn palette_indices_are_labels_in_the_palette_colours() {
    let (w, h) = (17u32, 9u32);
    for bits in [2u16, 4, 8] {
        let n = 1usize << bits;
        let map: Vec<u16> = (0..3 * n).map(|i| (i * 2741 % 65536) as u16).collect();
        let value = move |_: usize, x: usize, y: usize| ((x + 3 * y) % n) as u64;
        for layout in [LAYOUTS[0], LAYOUTS[1], LAYOUTS[3]] {
            let mut page = packed_page(w, h, 1, bits, &value);
            page.photometric = Some(3);
            page.colormap = Some(map.clone());
            let layout = Layout {
                planar: false,
                predictor: 1,
                ..layout
            };
            let v = write_and_load(page, layout, "palette.tif");
            assert_eq!(v.sample_type(), SampleType::U8);
            assert!(v.source.stored.offers_labels());
            for y in 0..h as usize {
                for x in 0..w as usize {
                    assert_eq!(at(&v, 0, x, y), value(0, x, y) as f64);
                }
            }
            for i in 0..n {
                let want = [map[i], map[n + i], map[2 * n + i]].map(|c| f64::from(c) / 65535.0);
                assert_eq!(
                    v.source.stored.label_color(i as i64),
                    Some(want),
                    "index {i}"
                );
                let material = sfpview::scene::defaults::default_label_material(&v, i as i64, 1);
                assert_eq!(material.color, want, "label {i}'s default colour");
            }
            assert_eq!(v.source.stored.label_color(n as i64), None);
        }
    }
}

/// A smooth 8-bit RGB or grey test image (JPEG keeps it within a few levels at quality 100).
fn smooth(c: usize, x: usize, y: usize) -> u64 {
    (40 + 3 * x + 2 * y + 50 * c) as u64 % 256
}

#[test]
fn jpeg_in_strips_and_tiles_with_shared_tables() {
    let (w, h) = (40u32, 24u32);
    for (spp, photometric) in [(3u16, 6u16), (1, 1)] {
        for (tiles, rows_per_strip) in [(None, 8), (None, 24), (Some((16, 16)), 24)] {
            for big_endian in [false, true] {
                let mut page = packed_page(w, h, spp, 8, &smooth);
                page.bits = None;
                page.photometric = Some(photometric);
                let layout = Layout {
                    big_endian,
                    tiles,
                    planar: false,
                    predictor: 1,
                    comp: Comp::Jpeg,
                    rows_per_strip,
                };
                let v = write_and_load(page, layout, "jpeg.tif");
                assert_eq!(v.sample_type(), SampleType::U8);
                assert_eq!(v.channels.len(), usize::from(spp));
                // Quality 100 with subsampled chroma: within a few levels (colours left in
                // YCbCr would be off by tens).
                let (mut worst, mut sum) = (0.0f64, 0.0);
                for c in 0..usize::from(spp) {
                    for y in 0..h as usize {
                        for x in 0..w as usize {
                            let e = (at(&v, c, x, y) - smooth(c, x, y) as f64).abs();
                            worst = worst.max(e);
                            sum += e;
                        }
                    }
                }
                let mean = sum / f64::from(w * h * u32::from(spp));
                assert!(
                    worst <= 8.0 && mean <= 1.5,
                    "{spp} samples, {layout:?}: off by {worst} at worst, {mean} on average"
                );
            }
        }
    }
}

#[test]
fn lossless_webp_tiles_are_exact() {
    let (w, h) = (37u32, 21u32);
    for spp in [3u16, 4] {
        let value = |c: usize, x: usize, y: usize| ((x * 7 + y * 13 + c * 61) % 256) as u64;
        let mut page = packed_page(w, h, spp, 8, &value);
        page.bits = None;
        let layout = Layout {
            big_endian: spp == 4,
            tiles: Some((16, 16)),
            planar: false,
            predictor: 1,
            comp: Comp::WebP,
            rows_per_strip: 21,
        };
        let v = write_and_load(page, layout, "webp.tif");
        for c in 0..usize::from(spp) {
            for y in 0..h as usize {
                for x in 0..w as usize {
                    assert_eq!(at(&v, c, x, y), value(c, x, y) as f64, "{spp} samples");
                }
            }
        }
    }
}

#[test]
fn old_style_lzw_reads_like_tiff_lzw() {
    let (w, h) = (23u32, 17u32);
    let value = |c: usize, x: usize, y: usize| ((x * 311 + y * 17 + c * 1000) % 4000) as u64;
    for big_endian in [false, true] {
        for predictor in [1u16, 2] {
            for planar in [false, true] {
                let mut page = packed_page(w, h, 2, 16, &value);
                page.bits = None;
                let layout = Layout {
                    big_endian,
                    tiles: None,
                    planar,
                    predictor,
                    comp: Comp::LzwOld,
                    rows_per_strip: 6,
                };
                let v = write_and_load(page, layout, "lzw-old.tif");
                let ChannelData::U16(_) = &v.channels[0].data else {
                    panic!("not u16");
                };
                for c in 0..2 {
                    for y in 0..h as usize {
                        for x in 0..w as usize {
                            assert_eq!(at(&v, c, x, y), value(c, x, y) as f64, "{layout:?}");
                        }
                    }
                }
            }
        }
    }
}

#[test]
fn tiles_listed_under_strip_offsets_are_tiles() {
    let (w, h) = (20u32, 12u32);
    let value = |c: usize, x: usize, y: usize| (x + 100 * y + 7 * c) as u64;
    for comp in [Comp::None, Comp::Deflate] {
        let mut page = packed_page(w, h, 1, 16, &value);
        page.bits = None;
        page.tiles_under_strips = true;
        let layout = Layout {
            big_endian: true,
            tiles: Some((16, 8)),
            planar: false,
            predictor: 1,
            comp,
            rows_per_strip: 12,
        };
        let v = write_and_load(page, layout, "cramps.tif");
        for y in 0..h as usize {
            for x in 0..w as usize {
                assert_eq!(at(&v, 0, x, y), value(0, x, y) as f64, "{comp:?}");
            }
        }
    }
}
