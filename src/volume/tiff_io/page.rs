//! One page (IFD) turned into a checked [`PageInfo`]: geometry, sample type, coding, chunk
//! lists bounded by the file, and the metadata the plan reads. Pixel decoding (`decode.rs`,
//! `raw.rs`) only ever sees pages that passed these checks.

use super::coding::{self as codec, Compression, SampleFormat, photometric};
use super::ifd::Ifd;
use crate::error::LoadError;
use crate::volume::SampleType;
use std::io::{Read, Seek};

/// Longest ImageDescription we read (OME-XML of very large plates stays far below this).
const MAX_DESCRIPTION_BYTES: u64 = 64 << 20;

/// More SubIFDs than this under one page is refused.
const MAX_SUB_IFDS: u64 = 1 << 16;

/// Longest JPEGTables we read (real tables take well under 1 KB).
const MAX_JPEG_TABLES_BYTES: u64 = 1 << 20;

/// How a page's pixels are cut into chunks.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum ChunkLayout {
    /// Strips of `rows_per_strip` full rows (the last one may be shorter).
    Strips { rows_per_strip: u32 },
    /// Tiles of `width × height` pixels (edge tiles are padded in the file).
    Tiles { width: u32, height: u32 },
}

/// One validated page (IFD) of a TIFF file.
#[derive(Clone, Debug)]
pub struct PageInfo {
    /// Index of the IFD in the chain (0-based).
    pub index: usize,
    pub width: u32,
    pub height: u32,
    /// Samples per pixel (3 for RGB).
    pub samples: u16,
    /// The sample type in memory: the smallest that holds the stored samples (a 12-bit page
    /// is `U16`, a 1-bit one `U8`, a float16 one `F32`).
    pub sample_type: SampleType,
    /// Bits of one stored sample (1..=64; 8 × the type's bytes unless packed or float16).
    pub bits: u16,
    pub format: SampleFormat,
    /// PhotometricInterpretation (1, BlackIsZero, when absent); values are read as stored
    /// whatever it says: MinIsWhite is not inverted, palette indices stay indices.
    pub photometric: u16,
    /// FillOrder 2: the bits of each byte are stored least significant first.
    pub lsb_first: bool,
    /// ColorMap of a palette page: 2^bits red values, then green, then blue (0..=65535).
    pub colormap: Option<Vec<u16>>,
    /// JPEGTables: quantisation and Huffman tables shared by the page's JPEG chunks.
    pub jpeg_tables: Option<Vec<u8>>,
    pub compression: Compression,
    /// TIFF predictor code: 1 none, 2 horizontal, 3 floating point.
    pub predictor: u16,
    /// Planar configuration 2 (each sample in its own chunks).
    pub planar_separate: bool,
    pub chunks: ChunkLayout,
    /// Byte offset of each chunk in the file.
    pub chunk_offsets: Vec<u64>,
    /// Stored byte count of each chunk.
    pub chunk_bytes: Vec<u64>,
    /// NewSubfileType bit 0: a reduced-resolution copy (thumbnail, pyramid level).
    pub reduced: bool,
    /// SubIFDs: offsets of child IFDs (pyramid levels, or more planes).
    pub sub_ifds: Vec<u64>,
    /// ImageDescription, when asked for and present.
    pub description: Option<String>,
    /// XResolution, pixels per resolution unit.
    pub x_resolution: Option<f64>,
    /// YResolution, pixels per resolution unit.
    pub y_resolution: Option<f64>,
    /// ResolutionUnit: 1 none, 2 inch (the default), 3 centimetre.
    pub resolution_unit: u16,
}

impl PageInfo {
    /// Decoded bytes of the whole page (all samples).
    pub fn decoded_bytes(&self) -> u64 {
        u64::from(self.width)
            * u64::from(self.height)
            * u64::from(self.samples)
            * self.sample_type.bytes() as u64
    }

    /// Width, height, samples and sample type agree (the pages can share a stack).
    pub fn same_geometry(&self, other: &Self) -> bool {
        self.width == other.width
            && self.height == other.height
            && self.samples == other.samples
            && self.sample_type == other.sample_type
    }

    /// Samples stored together in one chunk per pixel: all of them, or one for a planar page.
    pub fn chunk_samples(&self) -> usize {
        if self.planar_separate {
            1
        } else {
            usize::from(self.samples)
        }
    }

    /// Bytes of one stored row of `width` pixels in a chunk (packed samples fill whole bytes
    /// at the end of each row).
    pub fn stored_row_bytes(&self, width: usize) -> usize {
        (width * self.chunk_samples() * usize::from(self.bits)).div_ceil(8)
    }

    /// "W×H, S samples, type" for messages.
    pub fn describe(&self) -> String {
        let samples = if self.samples == 1 {
            String::new()
        } else {
            format!(" with {} samples per pixel", self.samples)
        };
        format!(
            "{}×{} {}{samples}",
            self.width,
            self.height,
            self.sample_type.name()
        )
    }
}

/// Tag numbers the walker reads.
mod tag {
    pub const NEW_SUBFILE_TYPE: u16 = 254;
    pub const IMAGE_WIDTH: u16 = 256;
    pub const IMAGE_LENGTH: u16 = 257;
    pub const BITS_PER_SAMPLE: u16 = 258;
    pub const COMPRESSION: u16 = 259;
    pub const IMAGE_DESCRIPTION: u16 = 270;
    pub const PHOTOMETRIC: u16 = 262;
    pub const FILL_ORDER: u16 = 266;
    pub const STRIP_OFFSETS: u16 = 273;
    pub const SAMPLES_PER_PIXEL: u16 = 277;
    pub const ROWS_PER_STRIP: u16 = 278;
    pub const STRIP_BYTE_COUNTS: u16 = 279;
    pub const X_RESOLUTION: u16 = 282;
    pub const Y_RESOLUTION: u16 = 283;
    pub const PLANAR_CONFIGURATION: u16 = 284;
    pub const T4_OPTIONS: u16 = 292;
    pub const T6_OPTIONS: u16 = 293;
    pub const RESOLUTION_UNIT: u16 = 296;
    pub const PREDICTOR: u16 = 317;
    pub const TILE_WIDTH: u16 = 322;
    pub const TILE_LENGTH: u16 = 323;
    pub const TILE_OFFSETS: u16 = 324;
    pub const TILE_BYTE_COUNTS: u16 = 325;
    pub const SUB_IFDS: u16 = 330;
    pub const JPEG_TABLES: u16 = 347;
    pub const SAMPLE_FORMAT: u16 = 339;
    pub const COLOR_MAP: u16 = 320;
}

/// How the chunks of one plane of a page are sized.
struct ChunkGeometry {
    layout: ChunkLayout,
    /// Chunks per plane (all of them for a contiguous page, one sample's for a planar one).
    per_plane: u64,
    /// Pixels across and rows of a full chunk (tiles are stored padded).
    full: (u64, u64),
    /// Rows of the last chunk of a plane (the last strip is short).
    last_rows: u64,
}

impl ChunkGeometry {
    /// Pixels across and rows of chunk `i` (counted over all planes) as stored.
    fn dims(&self, i: u64) -> (u64, u64) {
        if i % self.per_plane == self.per_plane - 1 {
            (self.full.0, self.last_rows)
        } else {
            self.full
        }
    }
}

/// The stored sample: what it is read as, its bits and its format.
struct Samples {
    sample_type: SampleType,
    bits: u16,
    format: SampleFormat,
}

/// How the page is coded.
struct Coding {
    compression: Compression,
    predictor: u16,
    planar_separate: bool,
    photometric: u16,
    lsb_first: bool,
    t4_options: u32,
}

/// Turn the entries of `ifd` into a checked page; a page larger than `budget_bytes` decoded
/// is refused before its chunk lists are read. `want_description` reads the ImageDescription
/// too.
pub fn interpret<R: Read + Seek>(
    ifd: &mut Ifd<'_, R>,
    budget_bytes: u64,
    want_description: bool,
) -> Result<PageInfo, LoadError> {
    let (width, height, samples) = geometry(ifd)?;
    let st = sample_type(ifd, samples)?;
    let coding = coding(ifd, &st, samples)?;
    let reduced = ifd.opt_uint(tag::NEW_SUBFILE_TYPE)?.unwrap_or(0) & 1 == 1;

    // Refuse a page that alone exceeds the memory budget before reading its chunk lists.
    let page_bytes = width
        .saturating_mul(height)
        .saturating_mul(samples)
        .saturating_mul(st.sample_type.bytes() as u64);
    if page_bytes > budget_bytes {
        return Err(LoadError::TooLarge {
            needed_bytes: page_bytes,
            budget_bytes,
        });
    }

    let geometry = chunk_geometry(ifd, width, height)?;
    let planes = if coding.planar_separate { samples } else { 1 };
    let chunk_samples = if coding.planar_separate { 1 } else { samples };
    let row_bytes = |w: u64| (w * chunk_samples * u64::from(st.bits)).div_ceil(8);
    let (chunk_offsets, chunk_bytes) =
        chunk_lists(ifd, &geometry, planes, coding.compression, &row_bytes)?;
    let colormap = colormap(ifd, &st, coding.photometric)?;
    let jpeg_tables = match ifd.find(tag::JPEG_TABLES) {
        Some(e) if coding.compression == Compression::Jpeg => {
            Some(ifd.value_bytes(&e, MAX_JPEG_TABLES_BYTES)?)
        }
        _ => None,
    };
    let (description, x_resolution, y_resolution, resolution_unit) =
        metadata(ifd, want_description)?;
    let sub_ifds = match ifd.find(tag::SUB_IFDS) {
        Some(e) => ifd.uints(&e, MAX_SUB_IFDS)?,
        None => Vec::new(),
    };

    Ok(PageInfo {
        index: ifd.page,
        width: width as u32,
        height: height as u32,
        samples: samples as u16,
        sample_type: st.sample_type,
        bits: st.bits,
        format: st.format,
        photometric: coding.photometric,
        lsb_first: coding.lsb_first,
        colormap,
        jpeg_tables,
        compression: coding.compression,
        predictor: coding.predictor,
        planar_separate: coding.planar_separate,
        chunks: geometry.layout,
        chunk_offsets,
        chunk_bytes,
        reduced,
        sub_ifds,
        description,
        x_resolution,
        y_resolution,
        resolution_unit,
    })
}

/// Width, height and samples per pixel.
fn geometry<R: Read + Seek>(ifd: &mut Ifd<'_, R>) -> Result<(u64, u64, u64), LoadError> {
    let p = ifd.page;
    let width = ifd.required_uint(tag::IMAGE_WIDTH, "ImageWidth")?;
    let height = ifd.required_uint(tag::IMAGE_LENGTH, "ImageLength")?;
    if width == 0 || height == 0 || width > u64::from(u32::MAX) || height > u64::from(u32::MAX) {
        return Err(LoadError::Malformed(format!(
            "page {p} is {width}×{height} pixels"
        )));
    }
    let samples = ifd.opt_uint(tag::SAMPLES_PER_PIXEL)?.unwrap_or(1);
    if samples == 0 || samples > 64 {
        return Err(LoadError::Unsupported(format!(
            "page {p} has {samples} samples per pixel"
        )));
    }
    Ok((width, height, samples))
}

/// The sample type from BitsPerSample and SampleFormat (one per sample or one for all):
/// unsigned integers of 1 to 32 bits go into the smallest unsigned type that holds them,
/// signed ones of 8, 16 or 32 bits, floats of 16 (read as `F32`), 32 or 64 bits.
fn sample_type<R: Read + Seek>(ifd: &mut Ifd<'_, R>, samples: u64) -> Result<Samples, LoadError> {
    let p = ifd.page;
    let bits = match ifd.find(tag::BITS_PER_SAMPLE) {
        Some(e) => ifd.uints(&e, samples)?,
        None => vec![1],
    };
    let formats = match ifd.find(tag::SAMPLE_FORMAT) {
        Some(e) => ifd.uints(&e, samples)?,
        None => vec![1],
    };
    let (Some(&b0), Some(&f0)) = (bits.first(), formats.first()) else {
        return Err(LoadError::Malformed(format!(
            "page {p}: empty BitsPerSample or SampleFormat"
        )));
    };
    if bits.iter().any(|&b| b != b0) || formats.iter().any(|&f| f != f0) {
        return Err(LoadError::Unsupported(format!(
            "page {p} mixes sample types (BitsPerSample {bits:?}, SampleFormat {formats:?})"
        )));
    }
    let (sample_type, format) = match (f0, b0) {
        (1, 1..=8) => (SampleType::U8, SampleFormat::Uint),
        (1, 9..=16) => (SampleType::U16, SampleFormat::Uint),
        (1, 17..=32) => (SampleType::U32, SampleFormat::Uint),
        (2, 8) => (SampleType::I8, SampleFormat::Int),
        (2, 16) => (SampleType::I16, SampleFormat::Int),
        (2, 32) => (SampleType::I32, SampleFormat::Int),
        (3, 16 | 32) => (SampleType::F32, SampleFormat::Float),
        (3, 64) => (SampleType::F64, SampleFormat::Float),
        _ => {
            let kind = match f0 {
                1 => "unsigned integer",
                2 => "signed integer",
                3 => "floating-point",
                4 => "untyped (void)",
                5 => "complex integer",
                6 => "complex floating-point",
                _ => "unknown-format",
            };
            return Err(LoadError::Unsupported(format!(
                "sample format: {b0}-bit {kind} samples (page {p})"
            )));
        }
    };
    Ok(Samples {
        sample_type,
        bits: b0 as u16,
        format,
    })
}

/// Compression, predictor, planar configuration (`true`: each sample in its own chunks),
/// photometric interpretation, fill order and the Group 3 options, each checked against the
/// samples it must decode.
fn coding<R: Read + Seek>(
    ifd: &mut Ifd<'_, R>,
    st: &Samples,
    samples: u64,
) -> Result<Coding, LoadError> {
    let p = ifd.page;
    let compression = match ifd.opt_uint(tag::COMPRESSION)? {
        Some(c) => Compression::from_code(u16::try_from(c).unwrap_or(u16::MAX))?,
        None => Compression::None,
    };
    // Image codecs decode whole pixels: a predictor tag means nothing to them.
    let predictor = match ifd.opt_uint(tag::PREDICTOR)?.unwrap_or(1) {
        _ if compression.is_image_codec() => 1,
        p => p,
    };
    match predictor {
        1 | 2 => {}
        3 if st.format == SampleFormat::Float => {}
        _ => {
            return Err(LoadError::Unsupported(format!(
                "predictor {predictor} with {} samples (page {p})",
                st.sample_type.name()
            )));
        }
    }
    let planar_separate = match ifd.opt_uint(tag::PLANAR_CONFIGURATION)?.unwrap_or(1) {
        1 => false,
        2 => samples > 1,
        c => {
            return Err(LoadError::Malformed(format!(
                "page {p} has planar configuration {c}"
            )));
        }
    };
    let photometric = ifd.opt_uint(tag::PHOTOMETRIC)?.unwrap_or(1);
    let photometric = u16::try_from(photometric).unwrap_or(u16::MAX);
    let lsb_first = ifd.opt_uint(tag::FILL_ORDER)?.unwrap_or(1) == 2;
    let t4_options = ifd.opt_uint(tag::T4_OPTIONS)?.unwrap_or(0);
    let t6_options = ifd.opt_uint(tag::T6_OPTIONS)?.unwrap_or(0);
    let coding = Coding {
        compression,
        predictor: predictor as u16,
        planar_separate,
        photometric,
        lsb_first,
        t4_options: u32::try_from(t4_options).unwrap_or(u32::MAX),
    };
    codec::check_samples(&coding_view(&coding, st, samples), t6_options).map_err(|what| {
        LoadError::Unsupported(format!("{} with {what} (page {p})", compression.name()))
    })?;
    Ok(coding)
}

/// What `codec::check_samples` needs to know of a page.
fn coding_view(coding: &Coding, st: &Samples, samples: u64) -> codec::SampleView {
    codec::SampleView {
        compression: coding.compression,
        bits: st.bits,
        format: st.format,
        chunk_samples: if coding.planar_separate {
            1
        } else {
            samples as u16
        },
        t4_options: coding.t4_options,
    }
}

/// Strips or tiles, and the stored size of each chunk of one plane. A page with tile
/// dimensions whose offsets sit under StripOffsets (as some writers leave them, and libtiff
/// reads) is tiled.
fn chunk_geometry<R: Read + Seek>(
    ifd: &mut Ifd<'_, R>,
    width: u64,
    height: u64,
) -> Result<ChunkGeometry, LoadError> {
    let p = ifd.page;
    let tile_dims = ifd.find(tag::TILE_WIDTH).is_some() && ifd.find(tag::TILE_LENGTH).is_some();
    if ifd.find(tag::TILE_OFFSETS).is_some()
        || (tile_dims
            && ifd.find(tag::STRIP_OFFSETS).is_some()
            && tile_offsets_under_strips(ifd, width, height)?)
    {
        let tw = ifd.required_uint(tag::TILE_WIDTH, "TileWidth")?;
        let th = ifd.required_uint(tag::TILE_LENGTH, "TileLength")?;
        if tw == 0 || th == 0 || tw > width.max(16) * 16 || th > height.max(16) * 16 {
            return Err(LoadError::Malformed(format!(
                "page {p} has {tw}×{th} tiles for a {width}×{height} image"
            )));
        }
        return Ok(ChunkGeometry {
            layout: ChunkLayout::Tiles {
                width: tw as u32,
                height: th as u32,
            },
            per_plane: width.div_ceil(tw) * height.div_ceil(th),
            full: (tw, th),
            last_rows: th,
        });
    }
    let rps = ifd.opt_uint(tag::ROWS_PER_STRIP)?.unwrap_or(height);
    if rps == 0 {
        return Err(LoadError::Malformed(format!("page {p} has RowsPerStrip 0")));
    }
    let rps = rps.min(height);
    let n = height.div_ceil(rps);
    Ok(ChunkGeometry {
        layout: ChunkLayout::Strips {
            rows_per_strip: rps as u32,
        },
        per_plane: n,
        full: (width, rps),
        last_rows: height - (n - 1) * rps,
    })
}

/// Does StripOffsets list one offset per tile (and not one per strip)?
fn tile_offsets_under_strips<R: Read + Seek>(
    ifd: &mut Ifd<'_, R>,
    width: u64,
    height: u64,
) -> Result<bool, LoadError> {
    let (Some(tw), Some(th), Some(offsets)) = (
        ifd.opt_uint(tag::TILE_WIDTH)?,
        ifd.opt_uint(tag::TILE_LENGTH)?,
        ifd.find(tag::STRIP_OFFSETS),
    ) else {
        return Ok(false);
    };
    if tw == 0 || th == 0 {
        return Ok(false);
    }
    let samples = ifd.opt_uint(tag::SAMPLES_PER_PIXEL)?.unwrap_or(1);
    let planar = ifd.opt_uint(tag::PLANAR_CONFIGURATION)?.unwrap_or(1) == 2;
    let planes = if planar { samples } else { 1 };
    let tiles = width.div_ceil(tw) * height.div_ceil(th) * planes;
    let rps = ifd
        .opt_uint(tag::ROWS_PER_STRIP)?
        .unwrap_or(height)
        .clamp(1, height);
    let strips = height.div_ceil(rps) * planes;
    Ok(offsets.count == tiles && offsets.count != strips)
}

/// The chunk offsets and byte counts, their count fixed by the geometry, every chunk inside
/// the file and able to hold its rows (`row_bytes(w)`: stored bytes of a row `w` pixels wide).
fn chunk_lists<R: Read + Seek>(
    ifd: &mut Ifd<'_, R>,
    geometry: &ChunkGeometry,
    planes: u64,
    compression: Compression,
    row_bytes: &dyn Fn(u64) -> u64,
) -> Result<(Vec<u64>, Vec<u64>), LoadError> {
    let p = ifd.page;
    let n_chunks = geometry.per_plane * planes;
    let tiled = matches!(geometry.layout, ChunkLayout::Tiles { .. });
    let name = if tiled { "tile" } else { "strip" };
    let (off_tag, cnt_tag) = if tiled && ifd.find(tag::TILE_OFFSETS).is_some() {
        (tag::TILE_OFFSETS, tag::TILE_BYTE_COUNTS)
    } else {
        (tag::STRIP_OFFSETS, tag::STRIP_BYTE_COUNTS)
    };
    let off_entry = ifd.required(off_tag, &format!("{name} offsets"))?;
    if off_entry.count != n_chunks {
        return Err(LoadError::Malformed(format!(
            "page {p} lists {} {name} offsets, its geometry needs {n_chunks}",
            off_entry.count
        )));
    }
    let chunk_offsets = ifd.uints(&off_entry, n_chunks)?;
    let stored = |i: u64| {
        let (w, rows) = geometry.dims(i);
        row_bytes(w) * rows
    };
    let chunk_bytes = match ifd.find(cnt_tag) {
        Some(e) => {
            if e.count != n_chunks {
                return Err(LoadError::Malformed(format!(
                    "page {p} lists {} {name} byte counts, its geometry needs {n_chunks}",
                    e.count
                )));
            }
            ifd.uints(&e, n_chunks)?
        }
        // Only uncompressed data can do without byte counts.
        None if compression == Compression::None => (0..n_chunks).map(stored).collect(),
        None => {
            return Err(LoadError::Malformed(format!(
                "page {p} has no {name} byte counts"
            )));
        }
    };
    let file_len = ifd.src.len();
    for (i, (&off, &count)) in chunk_offsets.iter().zip(&chunk_bytes).enumerate() {
        let (_, rows) = geometry.dims(i as u64);
        let expected = stored(i as u64);
        let needed = if compression == Compression::None {
            if count < expected {
                return Err(LoadError::Malformed(format!(
                    "page {p}: uncompressed {name} {i} holds {count} bytes, {expected} needed"
                )));
            }
            expected
        } else {
            if count == 0 {
                return Err(LoadError::Malformed(format!(
                    "page {p}: {name} {i} is empty"
                )));
            }
            codec::check_expansion(compression, count, expected, rows)
                .map_err(|why| LoadError::Malformed(format!("page {p}: {name} {i}: {why}")))?;
            count
        };
        if off.checked_add(needed).is_none_or(|end| end > file_len) {
            return Err(LoadError::Truncated(format!(
                "page {p}: {name} {i} (bytes {off}..{}) ends past the end of the file ({file_len} bytes)",
                off.saturating_add(needed)
            )));
        }
    }
    Ok((chunk_offsets, chunk_bytes))
}

/// The ColorMap of a palette page (3 · 2^bits values); `None` for other pages, or a palette
/// page without one (its indices are read all the same).
fn colormap<R: Read + Seek>(
    ifd: &mut Ifd<'_, R>,
    st: &Samples,
    photometric_code: u16,
) -> Result<Option<Vec<u16>>, LoadError> {
    if photometric_code != photometric::PALETTE || st.bits > 16 {
        return Ok(None);
    }
    let Some(e) = ifd.find(tag::COLOR_MAP) else {
        return Ok(None);
    };
    let n = 3u64 << st.bits;
    if e.count != n {
        return Err(LoadError::Malformed(format!(
            "page {}: ColorMap holds {} values, {n} expected for {}-bit indices",
            ifd.page, e.count, st.bits
        )));
    }
    let values = ifd.uints(&e, n)?;
    Ok(Some(values.into_iter().map(|v| v as u16).collect()))
}

/// ImageDescription (when wanted), XResolution, YResolution and ResolutionUnit.
type Metadata = (Option<String>, Option<f64>, Option<f64>, u16);

/// The metadata the plan reads.
fn metadata<R: Read + Seek>(
    ifd: &mut Ifd<'_, R>,
    want_description: bool,
) -> Result<Metadata, LoadError> {
    let description = match ifd.find(tag::IMAGE_DESCRIPTION) {
        Some(e) if want_description && matches!(e.field_type, 1 | 2 | 7) => {
            let bytes = ifd.value_bytes(&e, MAX_DESCRIPTION_BYTES)?;
            let end = bytes.iter().position(|&b| b == 0).unwrap_or(bytes.len());
            Some(String::from_utf8_lossy(&bytes[..end]).into_owned())
        }
        _ => None,
    };
    let x_resolution = match ifd.find(tag::X_RESOLUTION) {
        Some(e) => ifd.positive_real(&e)?,
        None => None,
    };
    let y_resolution = match ifd.find(tag::Y_RESOLUTION) {
        Some(e) => ifd.positive_real(&e)?,
        None => None,
    };
    let resolution_unit = ifd.opt_uint(tag::RESOLUTION_UNIT)?.unwrap_or(2);
    Ok((
        description,
        x_resolution,
        y_resolution,
        u16::try_from(resolution_unit).unwrap_or(0),
    ))
}
