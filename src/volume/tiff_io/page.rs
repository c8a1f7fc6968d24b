//! One page (IFD) turned into a checked [`PageInfo`]: geometry, sample type, coding, chunk
//! lists bounded by the file, and the metadata the plan reads. Pixel decoding (`decode.rs`,
//! `raw.rs`) only ever sees pages that passed these checks.

use super::ifd::Ifd;
use crate::error::LoadError;
use crate::volume::SampleType;
use std::io::{Read, Seek};

/// Longest ImageDescription we read (OME-XML of very large plates stays far below this).
const MAX_DESCRIPTION_BYTES: u64 = 64 << 20;

/// How a page's pixels are cut into chunks.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum ChunkLayout {
    /// Strips of `rows_per_strip` full rows (the last one may be shorter).
    Strips { rows_per_strip: u32 },
    /// Tiles of `width × height` pixels (edge tiles are padded in the file).
    Tiles { width: u32, height: u32 },
}

/// The compression schemes the reader decodes (through the `tiff` crate).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Compression {
    None,
    Lzw,
    Deflate,
    PackBits,
    Zstd,
}

impl Compression {
    fn from_code(code: u16) -> Result<Self, LoadError> {
        Ok(match code {
            1 => Self::None,
            5 => Self::Lzw,
            8 | 32946 => Self::Deflate,
            32773 => Self::PackBits,
            50000 => Self::Zstd,
            _ => {
                let name = match code {
                    2 => "CCITT RLE",
                    3 => "CCITT Group 3 fax",
                    4 => "CCITT Group 4 fax",
                    6 | 7 => "JPEG",
                    33003 | 33005 | 34712 => "JPEG 2000",
                    34887 => "LERC",
                    34925 => "LZMA",
                    34933 => "PNG",
                    34934 => "JPEG XR",
                    50001 => "WebP",
                    50002 | 52546 => "JPEG XL",
                    _ => "unknown",
                };
                return Err(LoadError::Unsupported(format!(
                    "compression {name} (code {code})"
                )));
            }
        })
    }

    /// The TIFF code (the one the `tiff` crate understands).
    pub fn code(self) -> u16 {
        match self {
            Self::None => 1,
            Self::Lzw => 5,
            Self::Deflate => 8,
            Self::PackBits => 32773,
            Self::Zstd => 50000,
        }
    }

    /// Name for `sfpview info`.
    pub fn name(self) -> &'static str {
        match self {
            Self::None => "none",
            Self::Lzw => "LZW",
            Self::Deflate => "Deflate",
            Self::PackBits => "PackBits",
            Self::Zstd => "Zstd",
        }
    }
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
    /// The stored sample type.
    pub sample_type: SampleType,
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
    pub const STRIP_OFFSETS: u16 = 273;
    pub const SAMPLES_PER_PIXEL: u16 = 277;
    pub const ROWS_PER_STRIP: u16 = 278;
    pub const STRIP_BYTE_COUNTS: u16 = 279;
    pub const X_RESOLUTION: u16 = 282;
    pub const Y_RESOLUTION: u16 = 283;
    pub const PLANAR_CONFIGURATION: u16 = 284;
    pub const RESOLUTION_UNIT: u16 = 296;
    pub const PREDICTOR: u16 = 317;
    pub const TILE_WIDTH: u16 = 322;
    pub const TILE_LENGTH: u16 = 323;
    pub const TILE_OFFSETS: u16 = 324;
    pub const TILE_BYTE_COUNTS: u16 = 325;
    pub const SAMPLE_FORMAT: u16 = 339;
}

/// How the chunks of one plane of a page are sized.
struct ChunkGeometry {
    layout: ChunkLayout,
    /// Chunks per plane (all of them for a contiguous page, one sample's for a planar one).
    per_plane: u64,
    /// Decoded bytes of a full chunk (tiles are stored padded).
    full_bytes: u64,
    /// Decoded bytes of the last chunk of a plane (the last strip is short).
    last_bytes: u64,
}

impl ChunkGeometry {
    /// Decoded bytes of chunk `i` (counted over all planes).
    fn bytes(&self, i: u64) -> u64 {
        if i % self.per_plane == self.per_plane - 1 {
            self.last_bytes
        } else {
            self.full_bytes
        }
    }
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
    let sample_type = sample_type(ifd, samples)?;
    let (compression, predictor, planar_separate) = coding(ifd, sample_type, samples)?;
    let reduced = ifd.opt_uint(tag::NEW_SUBFILE_TYPE)?.unwrap_or(0) & 1 == 1;

    // Refuse a page that alone exceeds the memory budget before reading its chunk lists.
    let page_bytes = width
        .saturating_mul(height)
        .saturating_mul(samples)
        .saturating_mul(sample_type.bytes() as u64);
    if page_bytes > budget_bytes {
        return Err(LoadError::TooLarge {
            needed_bytes: page_bytes,
            budget_bytes,
        });
    }

    let samples_per_chunk = if planar_separate { 1 } else { samples };
    let pixel_bytes = sample_type.bytes() as u64 * samples_per_chunk;
    let geometry = chunk_geometry(ifd, width, height, pixel_bytes)?;
    let planes = if planar_separate { samples } else { 1 };
    let (chunk_offsets, chunk_bytes) = chunk_lists(ifd, &geometry, planes, compression)?;
    let (description, x_resolution, y_resolution, resolution_unit) =
        metadata(ifd, want_description)?;

    Ok(PageInfo {
        index: ifd.page,
        width: width as u32,
        height: height as u32,
        samples: samples as u16,
        sample_type,
        compression,
        predictor,
        planar_separate,
        chunks: geometry.layout,
        chunk_offsets,
        chunk_bytes,
        reduced,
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

/// The sample type from BitsPerSample and SampleFormat (one per sample or one for all).
fn sample_type<R: Read + Seek>(
    ifd: &mut Ifd<'_, R>,
    samples: u64,
) -> Result<SampleType, LoadError> {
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
    Ok(match (f0, b0) {
        (1, 8) => SampleType::U8,
        (1, 16) => SampleType::U16,
        (1, 32) => SampleType::U32,
        (2, 8) => SampleType::I8,
        (2, 16) => SampleType::I16,
        (2, 32) => SampleType::I32,
        (3, 32) => SampleType::F32,
        (3, 64) => SampleType::F64,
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
    })
}

/// Compression, predictor and planar configuration (`true`: each sample in its own chunks).
fn coding<R: Read + Seek>(
    ifd: &mut Ifd<'_, R>,
    sample_type: SampleType,
    samples: u64,
) -> Result<(Compression, u16, bool), LoadError> {
    let p = ifd.page;
    let compression = match ifd.opt_uint(tag::COMPRESSION)? {
        Some(c) => Compression::from_code(u16::try_from(c).unwrap_or(u16::MAX))?,
        None => Compression::None,
    };
    let predictor = ifd.opt_uint(tag::PREDICTOR)?.unwrap_or(1);
    match predictor {
        1 | 2 => {}
        3 if matches!(sample_type, SampleType::F32 | SampleType::F64) => {}
        _ => {
            return Err(LoadError::Unsupported(format!(
                "predictor {predictor} with {} samples (page {p})",
                sample_type.name()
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
    Ok((compression, predictor as u16, planar_separate))
}

/// Strips or tiles, and the decoded size of each chunk of one plane.
fn chunk_geometry<R: Read + Seek>(
    ifd: &mut Ifd<'_, R>,
    width: u64,
    height: u64,
    pixel_bytes: u64,
) -> Result<ChunkGeometry, LoadError> {
    let p = ifd.page;
    if ifd.find(tag::TILE_OFFSETS).is_some() {
        let tw = ifd.required_uint(tag::TILE_WIDTH, "TileWidth")?;
        let th = ifd.required_uint(tag::TILE_LENGTH, "TileLength")?;
        if tw == 0 || th == 0 || tw > width.max(16) * 16 || th > height.max(16) * 16 {
            return Err(LoadError::Malformed(format!(
                "page {p} has {tw}×{th} tiles for a {width}×{height} image"
            )));
        }
        let size = tw * th * pixel_bytes;
        return Ok(ChunkGeometry {
            layout: ChunkLayout::Tiles {
                width: tw as u32,
                height: th as u32,
            },
            per_plane: width.div_ceil(tw) * height.div_ceil(th),
            full_bytes: size,
            last_bytes: size,
        });
    }
    let rps = ifd.opt_uint(tag::ROWS_PER_STRIP)?.unwrap_or(height);
    if rps == 0 {
        return Err(LoadError::Malformed(format!("page {p} has RowsPerStrip 0")));
    }
    let rps = rps.min(height);
    let n = height.div_ceil(rps);
    let row = width * pixel_bytes;
    Ok(ChunkGeometry {
        layout: ChunkLayout::Strips {
            rows_per_strip: rps as u32,
        },
        per_plane: n,
        full_bytes: rps * row,
        last_bytes: (height - (n - 1) * rps) * row,
    })
}

/// The chunk offsets and byte counts, their count fixed by the geometry, every chunk inside
/// the file.
fn chunk_lists<R: Read + Seek>(
    ifd: &mut Ifd<'_, R>,
    geometry: &ChunkGeometry,
    planes: u64,
    compression: Compression,
) -> Result<(Vec<u64>, Vec<u64>), LoadError> {
    let p = ifd.page;
    let n_chunks = geometry.per_plane * planes;
    let (off_tag, cnt_tag, name) = match geometry.layout {
        ChunkLayout::Tiles { .. } => (tag::TILE_OFFSETS, tag::TILE_BYTE_COUNTS, "tile"),
        ChunkLayout::Strips { .. } => (tag::STRIP_OFFSETS, tag::STRIP_BYTE_COUNTS, "strip"),
    };
    let off_entry = ifd.required(off_tag, &format!("{name} offsets"))?;
    if off_entry.count != n_chunks {
        return Err(LoadError::Malformed(format!(
            "page {p} lists {} {name} offsets, its geometry needs {n_chunks}",
            off_entry.count
        )));
    }
    let chunk_offsets = ifd.uints(&off_entry, n_chunks)?;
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
        None if compression == Compression::None => {
            (0..n_chunks).map(|i| geometry.bytes(i)).collect()
        }
        None => {
            return Err(LoadError::Malformed(format!(
                "page {p} has no {name} byte counts"
            )));
        }
    };
    check_chunks_in_file(
        ifd,
        geometry,
        compression,
        name,
        &chunk_offsets,
        &chunk_bytes,
    )?;
    Ok((chunk_offsets, chunk_bytes))
}

/// Every chunk lies inside the file (an uncompressed one holds at least its decoded bytes).
fn check_chunks_in_file<R: Read + Seek>(
    ifd: &Ifd<'_, R>,
    geometry: &ChunkGeometry,
    compression: Compression,
    name: &str,
    chunk_offsets: &[u64],
    chunk_bytes: &[u64],
) -> Result<(), LoadError> {
    let p = ifd.page;
    let file_len = ifd.src.len();
    for (i, (&off, &count)) in chunk_offsets.iter().zip(chunk_bytes).enumerate() {
        let expected = geometry.bytes(i as u64);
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
            count
        };
        if off.checked_add(needed).is_none_or(|end| end > file_len) {
            return Err(LoadError::Truncated(format!(
                "page {p}: {name} {i} (bytes {off}..{}) ends past the end of the file ({file_len} bytes)",
                off.saturating_add(needed)
            )));
        }
    }
    Ok(())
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
