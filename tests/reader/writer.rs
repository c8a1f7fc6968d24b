//! A small TIFF writer for tests: the variants the `tiff` encoder cannot write (big-endian,
//! tiles, planar-separate, the floating-point predictor, Zstd, hand-made PackBits, packed bit
//! depths, float16, palettes, old-style LZW, JPEG with shared tables, WebP, CCITT Group 4,
//! tiles listed under StripOffsets) and deliberately broken files (extra or overridden tags).

use std::io::Write as _;

/// Chunk compression of a written page.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Comp {
    None,
    PackBits,
    Deflate,
    Zstd,
    /// TIFF LZW (MSB first, early code-width change).
    Lzw,
    /// The old LSB-first LZW libtiff still reads.
    LzwOld,
    /// JPEG at quality 100 (8-bit grey or RGB, YCbCr-coded), tables in JPEGTables.
    Jpeg,
    /// Lossless WebP (8-bit RGB or RGBA).
    WebP,
    /// CCITT Group 4 of a bilevel page (1 is black).
    Fax4,
}

impl Comp {
    fn code(self) -> u16 {
        match self {
            Self::None => 1,
            Self::PackBits => 32773,
            Self::Deflate => 8,
            Self::Zstd => 50000,
            Self::Lzw | Self::LzwOld => 5,
            Self::Jpeg => 7,
            Self::WebP => 50001,
            Self::Fax4 => 4,
        }
    }

    /// Codecs that take whole chunks of pixels.
    fn is_image(self) -> bool {
        matches!(self, Self::Jpeg | Self::WebP | Self::Fax4)
    }
}

/// A raw tag: (tag, field type, count, value bytes in file order).
pub type RawTag = (u16, u16, u64, Vec<u8>);

/// One page to write. `data` holds the samples as little-endian bytes, interleaved
/// (pixel by pixel, samples together), rows top to bottom.
#[derive(Clone, Debug)]
pub struct Page {
    pub width: u32,
    pub height: u32,
    pub samples: u16,
    /// Bytes per sample.
    pub bytes: usize,
    /// SampleFormat: 1 unsigned, 2 signed, 3 float.
    pub format: u16,
    pub data: Vec<u8>,
    pub comp: Comp,
    /// 1 none, 2 horizontal, 3 floating point.
    pub predictor: u16,
    pub planar_separate: bool,
    pub tiles: Option<(u32, u32)>,
    pub rows_per_strip: u32,
    pub description: Option<String>,
    /// (XResolution, YResolution, ResolutionUnit).
    pub resolution: Option<(f64, f64, u16)>,
    /// Tags added or replacing ours: (tag, type, count, value bytes in file order).
    pub extra: Vec<RawTag>,
    /// Store the chunks last to first, each followed by this many junk bytes that its byte
    /// count includes (as some writers leave): no two chunks are back to back in the file.
    pub scrambled: Option<usize>,
    /// Packed samples of this many bits (the values sit in `bytes`-byte containers in `data`).
    pub bits: Option<u16>,
    /// PhotometricInterpretation (default: RGB for 3 samples, else BlackIsZero).
    pub photometric: Option<u16>,
    /// A ColorMap (3 · 2^bits values).
    pub colormap: Option<Vec<u16>>,
    /// Tile offsets and byte counts written under StripOffsets/StripByteCounts.
    pub tiles_under_strips: bool,
}

impl Page {
    /// A page of `samples`-sample pixels with the given little-endian data.
    pub fn new(
        width: u32,
        height: u32,
        samples: u16,
        bytes: usize,
        format: u16,
        data: Vec<u8>,
    ) -> Self {
        assert_eq!(
            data.len(),
            width as usize * height as usize * samples as usize * bytes
        );
        Self {
            width,
            height,
            samples,
            bytes,
            format,
            data,
            comp: Comp::None,
            predictor: 1,
            planar_separate: false,
            tiles: None,
            rows_per_strip: height,
            description: None,
            resolution: None,
            extra: Vec::new(),
            scrambled: None,
            bits: None,
            photometric: None,
            colormap: None,
            tiles_under_strips: false,
        }
    }

    /// A single-sample u16 page from values.
    pub fn u16(width: u32, height: u32, values: &[u16]) -> Self {
        Self::new(
            width,
            height,
            1,
            2,
            1,
            values.iter().flat_map(|v| v.to_le_bytes()).collect(),
        )
    }
}

/// A whole file.
#[derive(Clone, Debug, Default)]
pub struct File {
    pub big_endian: bool,
    pub bigtiff: bool,
    pub pages: Vec<Page>,
}

struct Out {
    be: bool,
    big: bool,
    buf: Vec<u8>,
}

impl Out {
    fn u16(&self, v: u16) -> Vec<u8> {
        if self.be {
            v.to_be_bytes().to_vec()
        } else {
            v.to_le_bytes().to_vec()
        }
    }
    fn u32(&self, v: u32) -> Vec<u8> {
        if self.be {
            v.to_be_bytes().to_vec()
        } else {
            v.to_le_bytes().to_vec()
        }
    }
    fn u64(&self, v: u64) -> Vec<u8> {
        if self.be {
            v.to_be_bytes().to_vec()
        } else {
            v.to_le_bytes().to_vec()
        }
    }
    fn off(&self, v: u64) -> Vec<u8> {
        if self.big {
            self.u64(v)
        } else {
            self.u32(v as u32)
        }
    }
    fn pad(&mut self) {
        while !self.buf.len().is_multiple_of(2) {
            self.buf.push(0);
        }
    }
}

/// Swap a little-endian sample to the file's byte order.
fn to_file_order(le: &[u8], be: bool) -> Vec<u8> {
    let mut v = le.to_vec();
    if be {
        v.reverse();
    }
    v
}

/// PackBits: runs of 3+ equal bytes as repeats, the rest as literals.
pub fn packbits(data: &[u8]) -> Vec<u8> {
    let mut out = Vec::new();
    let mut i = 0;
    while i < data.len() {
        let mut run = 1;
        while i + run < data.len() && data[i + run] == data[i] && run < 128 {
            run += 1;
        }
        if run >= 3 {
            out.push((1i16 - run as i16) as i8 as u8);
            out.push(data[i]);
            i += run;
            continue;
        }
        let start = i;
        while i < data.len() && i - start < 128 {
            if i + 2 < data.len() && data[i] == data[i + 1] && data[i] == data[i + 2] {
                break;
            }
            i += 1;
        }
        out.push((i - start - 1) as u8);
        out.extend_from_slice(&data[start..i]);
    }
    out
}

/// Encode one chunk's rows (`rows` of `n` pixels × `spp` samples, little-endian samples of
/// `b` bytes) with the predictor, into the file's byte order.
fn encode_rows(page: &Page, rows: &[Vec<u8>], spp: usize, be: bool) -> Vec<u8> {
    let b = page.bytes;
    let mut out = Vec::new();
    for row in rows {
        let vals: Vec<u64> = row
            .chunks_exact(b)
            .map(|s| {
                let mut a = [0u8; 8];
                a[..b].copy_from_slice(s);
                u64::from_le_bytes(a)
            })
            .collect();
        if let Some(bits) = page.bits {
            // Differences in the container's arithmetic, then the low `bits` bits of each,
            // MSB first, the row padded to a byte.
            let mask = (1u64 << (8 * b).min(63)) - 1;
            let (mut acc, mut have) = (0u64, 0u32);
            for (i, v) in vals.iter().enumerate() {
                let d = if page.predictor == 2 && i >= spp {
                    v.wrapping_sub(vals[i - spp]) & mask
                } else {
                    *v
                };
                acc = (acc << bits) | (d & ((1u64 << bits) - 1));
                have += u32::from(bits);
                while have >= 8 {
                    out.push((acc >> (have - 8)) as u8);
                    have -= 8;
                }
                acc &= (1u64 << have) - 1;
            }
            if have > 0 {
                out.push((acc << (8 - have)) as u8);
            }
            continue;
        }
        match page.predictor {
            2 => {
                let mask = if b == 8 {
                    u64::MAX
                } else {
                    (1u64 << (8 * b)) - 1
                };
                for (i, v) in vals.iter().enumerate() {
                    let d = if i >= spp {
                        v.wrapping_sub(vals[i - spp]) & mask
                    } else {
                        *v
                    };
                    out.extend(to_file_order(&d.to_le_bytes()[..b], be));
                }
            }
            3 => {
                // Byte planes of the big-endian samples, then byte differences.
                let n = vals.len();
                let mut planes = vec![0u8; n * b];
                for (i, v) in vals.iter().enumerate() {
                    let le = v.to_le_bytes();
                    for k in 0..b {
                        planes[k * n + i] = le[b - 1 - k];
                    }
                }
                for i in (spp..planes.len()).rev() {
                    planes[i] = planes[i].wrapping_sub(planes[i - spp]);
                }
                out.extend(planes);
            }
            _ => {
                for s in row.chunks_exact(b) {
                    out.extend(to_file_order(s, be));
                }
            }
        }
    }
    out
}

fn compress(comp: Comp, raw: &[u8]) -> Vec<u8> {
    match comp {
        Comp::None => raw.to_vec(),
        Comp::PackBits => packbits(raw),
        Comp::Deflate => {
            let mut e = flate2::write::ZlibEncoder::new(Vec::new(), flate2::Compression::default());
            e.write_all(raw).unwrap();
            e.finish().unwrap()
        }
        // The bulk API writes the frame's content size, as most writers do.
        Comp::Zstd => zstd::bulk::compress(raw, 3).unwrap(),
        Comp::Lzw => weezl::encode::Encoder::with_tiff_size_switch(weezl::BitOrder::Msb, 8)
            .encode(raw)
            .unwrap(),
        Comp::LzwOld => weezl::encode::Encoder::new(weezl::BitOrder::Lsb, 8)
            .encode(raw)
            .unwrap(),
        Comp::Jpeg | Comp::WebP | Comp::Fax4 => unreachable!("image codecs take pixels"),
    }
}

/// The JPEG segments that go into JPEGTables (quantisation and Huffman tables).
const JPEG_TABLE_MARKERS: [u8; 2] = [0xDB, 0xC4];

/// Split a JPEG stream into JPEGTables (SOI, its DQT and DHT segments, EOI) and the chunk
/// without them, as TIFF writers store JPEG.
pub fn split_jpeg_tables(jpeg: &[u8]) -> (Vec<u8>, Vec<u8>) {
    let mut tables = vec![0xFF, 0xD8];
    let mut chunk = vec![0xFF, 0xD8];
    let mut i = 2;
    while i + 4 <= jpeg.len() && jpeg[i] == 0xFF {
        let marker = jpeg[i + 1];
        let len = u16::from_be_bytes([jpeg[i + 2], jpeg[i + 3]]) as usize;
        if marker == 0xDA {
            chunk.extend_from_slice(&jpeg[i..]);
            break;
        }
        let seg = &jpeg[i..i + 2 + len];
        if JPEG_TABLE_MARKERS.contains(&marker) {
            tables.extend_from_slice(seg);
        } else {
            chunk.extend_from_slice(seg);
        }
        i += 2 + len;
    }
    tables.extend_from_slice(&[0xFF, 0xD9]);
    (tables, chunk)
}

/// An image codec's chunk of `rows` (each `w` pixels of `ns` 8-bit samples, or 0/1 bytes
/// for Group 4); JPEG also gives its tables.
fn image_chunk(comp: Comp, rows: &[Vec<u8>], w: usize, ns: usize) -> (Vec<u8>, Option<Vec<u8>>) {
    let h = rows.len();
    let pixels: Vec<u8> = rows.concat();
    match comp {
        Comp::Jpeg => {
            let mut out = Vec::new();
            let color = if ns == 3 {
                image::ExtendedColorType::Rgb8
            } else {
                image::ExtendedColorType::L8
            };
            image::codecs::jpeg::JpegEncoder::new_with_quality(&mut out, 100)
                .encode(&pixels, w as u32, h as u32, color)
                .unwrap();
            let (tables, chunk) = split_jpeg_tables(&out);
            (chunk, Some(tables))
        }
        Comp::WebP => {
            let mut out = Vec::new();
            let color = if ns == 4 {
                image_webp::ColorType::Rgba8
            } else {
                image_webp::ColorType::Rgb8
            };
            image_webp::WebPEncoder::new(&mut out)
                .encode(&pixels, w as u32, h as u32, color)
                .unwrap();
            (out, None)
        }
        Comp::Fax4 => {
            let mut enc = fax::encoder::Encoder::new(fax::VecWriter::new());
            for row in rows {
                let pels = row[..w].iter().map(|&v| {
                    if v == 1 {
                        fax::Color::Black
                    } else {
                        fax::Color::White
                    }
                });
                enc.encode_line(pels, w as u16).unwrap();
            }
            (enc.finish().unwrap().finish(), None)
        }
        _ => unreachable!("not an image codec"),
    }
}

/// The chunks of a page: each a list of rows of samples (little-endian).
fn chunks(page: &Page) -> Vec<(Vec<Vec<u8>>, usize)> {
    let (w, h, spp, b) = (
        page.width as usize,
        page.height as usize,
        page.samples as usize,
        page.bytes,
    );
    let planes: Vec<(Vec<u8>, usize)> = if page.planar_separate {
        (0..spp)
            .map(|s| {
                let plane = page
                    .data
                    .chunks_exact(spp * b)
                    .flat_map(|px| px[s * b..(s + 1) * b].to_vec())
                    .collect();
                (plane, 1)
            })
            .collect()
    } else {
        vec![(page.data.clone(), spp)]
    };
    let mut out = Vec::new();
    for (plane, ns) in planes {
        let row_bytes = w * ns * b;
        match page.tiles {
            None => {
                let rps = page.rows_per_strip.max(1) as usize;
                for y0 in (0..h).step_by(rps) {
                    let rows = (y0..(y0 + rps).min(h))
                        .map(|y| plane[y * row_bytes..(y + 1) * row_bytes].to_vec())
                        .collect();
                    out.push((rows, ns));
                }
            }
            Some((tw, th)) => {
                let (tw, th) = (tw as usize, th as usize);
                for ty in (0..h).step_by(th) {
                    for tx in (0..w).step_by(tw) {
                        let mut rows = Vec::new();
                        for y in ty..ty + th {
                            let mut r = vec![0u8; tw * ns * b];
                            if y < h {
                                let x1 = (tx + tw).min(w);
                                let src = &plane
                                    [y * row_bytes + tx * ns * b..y * row_bytes + x1 * ns * b];
                                r[..src.len()].copy_from_slice(src);
                            }
                            rows.push(r);
                        }
                        out.push((rows, ns));
                    }
                }
            }
        }
    }
    out
}

/// Serialise `file` to bytes.
pub fn write(file: &File) -> Vec<u8> {
    let mut o = Out {
        be: file.big_endian,
        big: file.bigtiff,
        buf: Vec::new(),
    };
    o.buf.extend_from_slice(if o.be { b"MM" } else { b"II" });
    if o.big {
        let h = [o.u16(43), o.u16(8), o.u16(0)].concat();
        o.buf.extend(h);
        o.buf.extend(o.u64(0));
    } else {
        let h = o.u16(42);
        o.buf.extend(h);
        o.buf.extend(o.u32(0));
    }
    let mut prev_next_at = if o.big { 8 } else { 4 };
    for page in &file.pages {
        // Pixel data first.
        let mut jpeg_tables = None;
        let chunk_width = page.tiles.map_or(page.width as usize, |t| t.0 as usize);
        let encoded: Vec<Vec<u8>> = chunks(page)
            .into_iter()
            .map(|(rows, ns)| {
                if page.comp.is_image() {
                    let (chunk, tables) = image_chunk(page.comp, &rows, chunk_width, ns);
                    jpeg_tables = tables.or(jpeg_tables.take());
                    chunk
                } else {
                    compress(page.comp, &encode_rows(page, &rows, ns, o.be))
                }
            })
            .collect();
        let mut offsets = vec![0; encoded.len()];
        let mut counts = vec![0; encoded.len()];
        let mut order: Vec<usize> = (0..encoded.len()).collect();
        if page.scrambled.is_some() {
            order.reverse();
        }
        for i in order {
            o.pad();
            offsets[i] = o.buf.len() as u64;
            o.buf.extend(&encoded[i]);
            let slack = page.scrambled.unwrap_or(0);
            o.buf.extend((0..slack).map(|k| 0xA5 ^ k as u8));
            counts[i] = (encoded[i].len() + slack) as u64;
        }
        // Tags.
        let long_or_8 = |v: &[u64], o: &Out| -> (u16, Vec<u8>) {
            if o.big {
                (16, v.iter().flat_map(|&x| o.u64(x)).collect())
            } else {
                (4, v.iter().flat_map(|&x| o.u32(x as u32)).collect())
            }
        };
        let short = |v: &[u16], o: &Out| -> Vec<u8> { v.iter().flat_map(|&x| o.u16(x)).collect() };
        let spp = page.samples as usize;
        let mut tags: Vec<RawTag> = vec![
            (256, 4, 1, o.u32(page.width)),
            (257, 4, 1, o.u32(page.height)),
            (
                258,
                3,
                spp as u64,
                short(&vec![page.bits.unwrap_or((8 * page.bytes) as u16); spp], &o),
            ),
            (259, 3, 1, o.u16(page.comp.code())),
            (
                262,
                3,
                1,
                o.u16(page.photometric.unwrap_or(if spp == 3 { 2 } else { 1 })),
            ),
            (277, 3, 1, o.u16(page.samples)),
            (284, 3, 1, o.u16(if page.planar_separate { 2 } else { 1 })),
            (339, 3, spp as u64, short(&vec![page.format; spp], &o)),
        ];
        if page.predictor != 1 {
            tags.push((317, 3, 1, o.u16(page.predictor)));
        }
        let (ty, off_bytes) = long_or_8(&offsets, &o);
        let (_, cnt_bytes) = long_or_8(&counts, &o);
        let n = offsets.len() as u64;
        match page.tiles {
            None => {
                tags.push((273, ty, n, off_bytes));
                tags.push((278, 4, 1, o.u32(page.rows_per_strip)));
                tags.push((279, ty, n, cnt_bytes));
            }
            Some((tw, th)) => {
                tags.push((322, 4, 1, o.u32(tw)));
                tags.push((323, 4, 1, o.u32(th)));
                let (off_tag, cnt_tag) = if page.tiles_under_strips {
                    (273, 279)
                } else {
                    (324, 325)
                };
                tags.push((off_tag, ty, n, off_bytes));
                tags.push((cnt_tag, ty, n, cnt_bytes));
            }
        }
        if let Some(t) = jpeg_tables {
            tags.push((347, 7, t.len() as u64, t));
        }
        if let Some(map) = &page.colormap {
            tags.push((320, 3, map.len() as u64, short(map, &o)));
        }
        if let Some(d) = &page.description {
            let mut b = d.as_bytes().to_vec();
            b.push(0);
            tags.push((270, 2, b.len() as u64, b));
        }
        if let Some((x, y, unit)) = page.resolution {
            let rat = |v: f64, o: &Out| {
                let d = if v.fract() == 0.0 { 1.0 } else { 1000.0 };
                [o.u32((v * d).round() as u32), o.u32(d as u32)].concat()
            };
            tags.push((282, 5, 1, rat(x, &o)));
            tags.push((283, 5, 1, rat(y, &o)));
            tags.push((296, 3, 1, o.u16(unit)));
        }
        for e in &page.extra {
            tags.retain(|t| t.0 != e.0);
            tags.push(e.clone());
        }
        tags.sort_by_key(|t| t.0);

        // The IFD, then the long values.
        o.pad();
        let ifd_at = o.buf.len() as u64;
        let (entry_len, field_len, count_len) = if o.big { (20, 8, 8) } else { (12, 4, 2) };
        let table_len = count_len + tags.len() * entry_len + field_len;
        let mut values_at = ifd_at + table_len as u64;
        let mut table = if o.big {
            o.u64(tags.len() as u64)
        } else {
            o.u16(tags.len() as u16)
        };
        let mut values = Vec::new();
        for (tag, ty, count, bytes) in &tags {
            table.extend(o.u16(*tag));
            table.extend(o.u16(*ty));
            table.extend(if o.big {
                o.u64(*count)
            } else {
                o.u32(*count as u32)
            });
            if bytes.len() <= field_len {
                let mut f = bytes.clone();
                f.resize(field_len, 0);
                table.extend(f);
            } else {
                table.extend(o.off(values_at));
                values.extend_from_slice(bytes);
                if values.len() % 2 == 1 {
                    values.push(0);
                }
                values_at = ifd_at + table_len as u64 + values.len() as u64;
            }
        }
        table.extend(o.off(0));
        o.buf.extend(table);
        o.buf.extend(values);
        // Link from the previous next-pointer.
        let link = o.off(ifd_at);
        o.buf[prev_next_at..prev_next_at + link.len()].copy_from_slice(&link);
        prev_next_at = (ifd_at as usize) + count_len + tags.len() * entry_len;
    }
    o.buf
}
