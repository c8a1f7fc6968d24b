//! A raw walker over TIFF image file directories (IFDs).
//!
//! It reads the header and the IFD chain without decoding a pixel, checks every offset it
//! follows against the file length, refuses loops and absurd counts before reading the values
//! they declare, and turns each IFD into a validated [`PageInfo`]. Pixel decoding (done by the
//! `tiff` crate, see `decode.rs`) only ever sees pages that passed these checks.

use crate::error::LoadError;
use crate::volume::SampleType;
use std::collections::HashSet;
use std::io::{Read, Seek, SeekFrom};

/// More entries than this in one IFD is not a real image (classic TIFF cannot even say more).
const MAX_IFD_ENTRIES: u64 = 65_535;

/// Longest ImageDescription we read (OME-XML of very large plates stays far below this).
const MAX_DESCRIPTION_BYTES: u64 = 64 << 20;

/// More pages than this in one file is refused (each page needs its own IFD in the file).
pub const MAX_PAGES: usize = 1 << 24;

/// Size of the blocks the metadata reader caches (IFDs are small and often packed together).
const BLOCK_BYTES: usize = 64 << 10;

/// A seekable byte source of known length with a one-block cache for small reads.
pub struct ByteSource<R> {
    inner: R,
    len: u64,
    block_start: u64,
    block: Vec<u8>,
}

impl<R: Read + Seek> ByteSource<R> {
    /// Wrap `inner`, whose total length is `len` bytes.
    pub fn new(inner: R, len: u64) -> Self {
        Self {
            inner,
            len,
            block_start: 0,
            block: Vec::new(),
        }
    }

    /// Total length in bytes.
    pub fn len(&self) -> u64 {
        self.len
    }

    /// Read `buf.len()` bytes at `offset`; `what` names the data for the error message.
    pub fn read_at(&mut self, offset: u64, buf: &mut [u8], what: &str) -> Result<(), LoadError> {
        let n = buf.len() as u64;
        let end = offset.checked_add(n).filter(|&e| e <= self.len);
        let Some(end) = end else {
            return Err(LoadError::Truncated(format!(
                "{what} at byte {offset} ({n} bytes) lies past the end of the file ({} bytes)",
                self.len
            )));
        };
        // Served from the cached block?
        let block_end = self.block_start + self.block.len() as u64;
        if offset >= self.block_start && end <= block_end {
            let from = (offset - self.block_start) as usize;
            buf.copy_from_slice(&self.block[from..from + buf.len()]);
            return Ok(());
        }
        if buf.len() >= BLOCK_BYTES / 2 {
            // Large reads go straight to the file.
            self.inner.seek(SeekFrom::Start(offset))?;
            self.inner.read_exact(buf)?;
            return Ok(());
        }
        // Load the block that starts at `offset` (small reads tend to go forward).
        let block_len = (self.len - offset).min(BLOCK_BYTES as u64) as usize;
        self.block.resize(block_len, 0);
        self.inner.seek(SeekFrom::Start(offset))?;
        self.inner.read_exact(&mut self.block)?;
        self.block_start = offset;
        buf.copy_from_slice(&self.block[..buf.len()]);
        Ok(())
    }
}

/// What the 8- or 16-byte TIFF header says.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Header {
    /// `MM` byte order.
    pub big_endian: bool,
    /// BigTIFF (version 43, 64-bit offsets).
    pub bigtiff: bool,
    /// Offset of the first IFD.
    pub first_ifd: u64,
}

impl Header {
    fn u16(self, b: &[u8]) -> u16 {
        let a = [b[0], b[1]];
        if self.big_endian {
            u16::from_be_bytes(a)
        } else {
            u16::from_le_bytes(a)
        }
    }

    fn u32(self, b: &[u8]) -> u32 {
        let a = [b[0], b[1], b[2], b[3]];
        if self.big_endian {
            u32::from_be_bytes(a)
        } else {
            u32::from_le_bytes(a)
        }
    }

    fn u64(self, b: &[u8]) -> u64 {
        let a = [b[0], b[1], b[2], b[3], b[4], b[5], b[6], b[7]];
        if self.big_endian {
            u64::from_be_bytes(a)
        } else {
            u64::from_le_bytes(a)
        }
    }

    /// An offset field: 4 bytes in classic TIFF, 8 in BigTIFF.
    fn offset(self, b: &[u8]) -> u64 {
        if self.bigtiff {
            self.u64(b)
        } else {
            u64::from(self.u32(b))
        }
    }
}

/// Read and check the header. A file too short for one, or without the `II*\0`/`MM\0*`
/// signature, is not a TIFF.
pub fn read_header<R: Read + Seek>(src: &mut ByteSource<R>) -> Result<Header, LoadError> {
    if src.len() == 0 {
        return Err(LoadError::Empty);
    }
    if src.len() < 8 {
        return Err(LoadError::NotTiff);
    }
    let mut b = [0u8; 8];
    src.read_at(0, &mut b, "header")?;
    let big_endian = match &b[..2] {
        b"II" => false,
        b"MM" => true,
        _ => return Err(LoadError::NotTiff),
    };
    let mut h = Header {
        big_endian,
        bigtiff: false,
        first_ifd: 0,
    };
    match h.u16(&b[2..4]) {
        42 => h.first_ifd = u64::from(h.u32(&b[4..8])),
        43 => {
            if h.u16(&b[4..6]) != 8 || h.u16(&b[6..8]) != 0 {
                return Err(LoadError::Malformed(
                    "BigTIFF header with an offset size other than 8".to_owned(),
                ));
            }
            let mut o = [0u8; 8];
            src.read_at(8, &mut o, "BigTIFF header")?;
            h.bigtiff = true;
            h.first_ifd = h.u64(&o);
        }
        _ => return Err(LoadError::NotTiff),
    }
    Ok(h)
}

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

/// One raw IFD entry.
#[derive(Clone, Copy, Debug)]
struct Entry {
    tag: u16,
    field_type: u16,
    count: u64,
    /// The value field as stored (4 or 8 bytes; holds the value itself when it fits).
    field: [u8; 8],
}

/// Bytes per value of a TIFF field type; `None` for types we do not know.
fn type_size(field_type: u16) -> Option<u64> {
    Some(match field_type {
        1 | 2 | 6 | 7 => 1,
        3 | 8 => 2,
        4 | 9 | 11 | 13 => 4,
        5 | 10 | 12 | 16 | 17 | 18 => 8,
        _ => return None,
    })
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

/// Walks the IFD chain page by page.
pub struct Walker<'a, R> {
    src: &'a mut ByteSource<R>,
    header: Header,
    next: u64,
    seen: HashSet<u64>,
    pages: usize,
    budget_bytes: u64,
}

impl<'a, R: Read + Seek> Walker<'a, R> {
    /// Start at the header's first IFD; a page larger than `budget_bytes` decoded is refused.
    pub fn new(src: &'a mut ByteSource<R>, header: Header, budget_bytes: u64) -> Self {
        Self {
            src,
            header,
            next: header.first_ifd,
            seen: HashSet::new(),
            pages: 0,
            budget_bytes,
        }
    }

    /// Read the next page, or `None` at the end of the chain. `want_description` reads the
    /// ImageDescription too (only the first page's is needed).
    pub fn next_page(&mut self, want_description: bool) -> Result<Option<PageInfo>, LoadError> {
        if self.next == 0 {
            return Ok(None);
        }
        let index = self.pages;
        if index >= MAX_PAGES {
            return Err(LoadError::Unsupported(format!(
                "more than {MAX_PAGES} pages in one file"
            )));
        }
        let offset = self.next;
        if !self.seen.insert(offset) {
            return Err(LoadError::IfdLoop {
                page: index.saturating_sub(1),
            });
        }
        let (entries, next) = self.read_ifd(offset, index)?;
        let page = self.interpret(index, &entries, want_description)?;
        self.next = next;
        self.pages += 1;
        Ok(Some(page))
    }

    /// Read the raw entries and the next-IFD offset of the IFD at `offset`.
    fn read_ifd(&mut self, offset: u64, index: usize) -> Result<(Vec<Entry>, u64), LoadError> {
        let h = self.header;
        let min_offset = if h.bigtiff { 16 } else { 8 };
        if offset < min_offset {
            return Err(LoadError::Malformed(format!(
                "IFD {index} at byte {offset} overlaps the header"
            )));
        }
        let what = format!("IFD {index}");
        let (count_len, entry_len, field_len) = if h.bigtiff { (8, 20, 8) } else { (2, 12, 4) };
        let mut cb = [0u8; 8];
        self.src.read_at(offset, &mut cb[..count_len], &what)?;
        let n = if h.bigtiff {
            h.u64(&cb)
        } else {
            u64::from(h.u16(&cb))
        };
        if n == 0 {
            return Err(LoadError::Malformed(format!("{what} has no entries")));
        }
        if n > MAX_IFD_ENTRIES {
            return Err(LoadError::Malformed(format!(
                "{what} declares {n} entries (at most {MAX_IFD_ENTRIES} are plausible)"
            )));
        }
        let body_len = n as usize * entry_len + field_len;
        let mut body = vec![0u8; body_len];
        self.src
            .read_at(offset + count_len as u64, &mut body, &what)?;
        let mut entries = Vec::with_capacity(n as usize);
        for e in body[..n as usize * entry_len].chunks_exact(entry_len) {
            let mut field = [0u8; 8];
            let (count, f) = if h.bigtiff {
                (h.u64(&e[4..12]), &e[12..20])
            } else {
                (u64::from(h.u32(&e[4..8])), &e[8..12])
            };
            field[..f.len()].copy_from_slice(f);
            entries.push(Entry {
                tag: h.u16(&e[0..2]),
                field_type: h.u16(&e[2..4]),
                count,
                field,
            });
        }
        let next = h.offset(&body[n as usize * entry_len..]);
        Ok((entries, next))
    }

    /// The value bytes of `e`, when its type is known and its size at most `max_bytes`.
    fn value_bytes(
        &mut self,
        e: &Entry,
        max_bytes: u64,
        page: usize,
    ) -> Result<Vec<u8>, LoadError> {
        let size = type_size(e.field_type).ok_or_else(|| {
            LoadError::Malformed(format!(
                "page {page}: tag {} has unknown field type {}",
                e.tag, e.field_type
            ))
        })?;
        let total = e.count.checked_mul(size).filter(|&t| t <= max_bytes);
        let Some(total) = total else {
            return Err(LoadError::Malformed(format!(
                "page {page}: tag {} declares {} values, an absurd count",
                e.tag, e.count
            )));
        };
        let field_len = if self.header.bigtiff { 8 } else { 4 };
        if total <= field_len {
            return Ok(e.field[..total as usize].to_vec());
        }
        let offset = self.header.offset(&e.field);
        if offset
            .checked_add(total)
            .is_none_or(|end| end > self.src.len())
        {
            return Err(LoadError::Truncated(format!(
                "page {page}: the value of tag {} (bytes {offset}..{}) lies past the end of the file ({} bytes)",
                e.tag,
                offset.saturating_add(total),
                self.src.len()
            )));
        }
        let mut buf = vec![0u8; total as usize];
        self.src.read_at(
            offset,
            &mut buf,
            &format!("page {page}: tag {} value", e.tag),
        )?;
        Ok(buf)
    }

    /// Unsigned integer values of `e` (BYTE, SHORT, LONG, LONG8, IFD types), at most `max_count`.
    fn uints(&mut self, e: &Entry, max_count: u64, page: usize) -> Result<Vec<u64>, LoadError> {
        if e.count > max_count {
            return Err(LoadError::Malformed(format!(
                "page {page}: tag {} declares {} values, {max_count} expected at most",
                e.tag, e.count
            )));
        }
        let h = self.header;
        let size = type_size(e.field_type).unwrap_or(0);
        let bytes = self.value_bytes(e, max_count.saturating_mul(8), page)?;
        let values = match e.field_type {
            1 | 7 => bytes.iter().map(|&b| u64::from(b)).collect(),
            3 => bytes.chunks_exact(2).map(|b| u64::from(h.u16(b))).collect(),
            4 | 13 => bytes.chunks_exact(4).map(|b| u64::from(h.u32(b))).collect(),
            16 | 18 => bytes.chunks_exact(8).map(|b| h.u64(b)).collect(),
            // Signed types are accepted when the values are not negative.
            8 | 9 | 17 => {
                let mut v = Vec::with_capacity(e.count as usize);
                for b in bytes.chunks_exact(size as usize) {
                    let x = match size {
                        2 => i64::from(h.u16(b) as i16),
                        4 => i64::from(h.u32(b) as i32),
                        _ => h.u64(b) as i64,
                    };
                    v.push(u64::try_from(x).map_err(|_| {
                        LoadError::Malformed(format!("page {page}: tag {} is negative", e.tag))
                    })?);
                }
                v
            }
            _ => {
                return Err(LoadError::Malformed(format!(
                    "page {page}: tag {} has field type {}, an integer type was expected",
                    e.tag, e.field_type
                )));
            }
        };
        Ok(values)
    }

    /// The single unsigned value of `e`.
    fn uint(&mut self, e: &Entry, page: usize) -> Result<u64, LoadError> {
        let v = self.uints(e, 1, page)?;
        v.first()
            .copied()
            .ok_or_else(|| LoadError::Malformed(format!("page {page}: tag {} has no value", e.tag)))
    }

    /// A RATIONAL (or FLOAT/DOUBLE/integer) scalar; `None` when it is not a positive finite number.
    fn positive_real(&mut self, e: &Entry, page: usize) -> Result<Option<f64>, LoadError> {
        if e.count == 0 {
            return Ok(None);
        }
        let h = self.header;
        let first = Entry { count: 1, ..*e };
        let v = match e.field_type {
            5 => {
                let b = self.value_bytes(&first, 8, page)?;
                let (num, den) = (h.u32(&b[0..4]), h.u32(&b[4..8]));
                (den != 0).then(|| f64::from(num) / f64::from(den))
            }
            10 => {
                let b = self.value_bytes(&first, 8, page)?;
                let (num, den) = (h.u32(&b[0..4]) as i32, h.u32(&b[4..8]) as i32);
                (den != 0).then(|| f64::from(num) / f64::from(den))
            }
            11 => {
                let b = self.value_bytes(&first, 4, page)?;
                Some(f64::from(f32::from_bits(h.u32(&b))))
            }
            12 => {
                let b = self.value_bytes(&first, 8, page)?;
                Some(f64::from_bits(h.u64(&b)))
            }
            _ => Some(self.uint(&first, page)? as f64),
        };
        Ok(v.filter(|x| x.is_finite() && *x > 0.0))
    }

    /// Turn raw entries into a checked page.
    fn interpret(
        &mut self,
        index: usize,
        entries: &[Entry],
        want_description: bool,
    ) -> Result<PageInfo, LoadError> {
        let p = index;
        let find = |t: u16| entries.iter().find(|e| e.tag == t).copied();
        let required = |t: u16, name: &str| {
            find(t).ok_or_else(|| LoadError::Malformed(format!("page {p} has no {name} tag")))
        };
        let opt_uint = |w: &mut Self, t: u16| -> Result<Option<u64>, LoadError> {
            find(t).map(|e| w.uint(&e, p)).transpose()
        };

        // Geometry.
        let width = self.uint(&required(tag::IMAGE_WIDTH, "ImageWidth")?, p)?;
        let height = self.uint(&required(tag::IMAGE_LENGTH, "ImageLength")?, p)?;
        if width == 0 || height == 0 || width > u64::from(u32::MAX) || height > u64::from(u32::MAX)
        {
            return Err(LoadError::Malformed(format!(
                "page {p} is {width}×{height} pixels"
            )));
        }
        let samples = opt_uint(self, tag::SAMPLES_PER_PIXEL)?.unwrap_or(1);
        if samples == 0 || samples > 64 {
            return Err(LoadError::Unsupported(format!(
                "page {p} has {samples} samples per pixel"
            )));
        }

        // Sample type: BitsPerSample and SampleFormat, one per sample or one for all.
        let bits = match find(tag::BITS_PER_SAMPLE) {
            Some(e) => self.uints(&e, samples, p)?,
            None => vec![1],
        };
        let formats = match find(tag::SAMPLE_FORMAT) {
            Some(e) => self.uints(&e, samples, p)?,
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
        let sample_type = match (f0, b0) {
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
        };

        let compression = match opt_uint(self, tag::COMPRESSION)? {
            Some(c) => Compression::from_code(u16::try_from(c).unwrap_or(u16::MAX))?,
            None => Compression::None,
        };
        let predictor = opt_uint(self, tag::PREDICTOR)?.unwrap_or(1);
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
        let planar_separate = match opt_uint(self, tag::PLANAR_CONFIGURATION)?.unwrap_or(1) {
            1 => false,
            2 => samples > 1,
            c => {
                return Err(LoadError::Malformed(format!(
                    "page {p} has planar configuration {c}"
                )));
            }
        };
        let reduced = opt_uint(self, tag::NEW_SUBFILE_TYPE)?.unwrap_or(0) & 1 == 1;

        // Refuse a page that alone exceeds the memory budget before reading its chunk lists.
        let page_bytes = width
            .saturating_mul(height)
            .saturating_mul(samples)
            .saturating_mul(sample_type.bytes() as u64);
        if page_bytes > self.budget_bytes {
            return Err(LoadError::TooLarge {
                needed_bytes: page_bytes,
                budget_bytes: self.budget_bytes,
            });
        }

        // Chunks: strips or tiles, their count fixed by the geometry.
        let planes = if planar_separate { samples } else { 1 };
        let bytes_per_sample = sample_type.bytes() as u64;
        let pixel_bytes = bytes_per_sample * if planar_separate { 1 } else { samples };
        let tiled = find(tag::TILE_OFFSETS).is_some();
        // Decoded bytes of chunk `i` of a plane (tiles are stored padded; the last strip is short).
        let (chunks, per_plane, full_chunk, last_strip): (ChunkLayout, u64, u64, u64) = if tiled {
            let tw = self.uint(&required(tag::TILE_WIDTH, "TileWidth")?, p)?;
            let th = self.uint(&required(tag::TILE_LENGTH, "TileLength")?, p)?;
            if tw == 0 || th == 0 || tw > width.max(16) * 16 || th > height.max(16) * 16 {
                return Err(LoadError::Malformed(format!(
                    "page {p} has {tw}×{th} tiles for a {width}×{height} image"
                )));
            }
            let size = tw * th * pixel_bytes;
            (
                ChunkLayout::Tiles {
                    width: tw as u32,
                    height: th as u32,
                },
                width.div_ceil(tw) * height.div_ceil(th),
                size,
                size,
            )
        } else {
            let rps = opt_uint(self, tag::ROWS_PER_STRIP)?.unwrap_or(height);
            if rps == 0 {
                return Err(LoadError::Malformed(format!("page {p} has RowsPerStrip 0")));
            }
            let rps = rps.min(height);
            let n = height.div_ceil(rps);
            let row = width * pixel_bytes;
            (
                ChunkLayout::Strips {
                    rows_per_strip: rps as u32,
                },
                n,
                rps * row,
                (height - (n - 1) * rps) * row,
            )
        };
        let chunk_size = |i: u64| {
            if i % per_plane == per_plane - 1 {
                last_strip
            } else {
                full_chunk
            }
        };
        let n_chunks = per_plane * planes;
        let (off_tag, cnt_tag, name) = if tiled {
            (tag::TILE_OFFSETS, tag::TILE_BYTE_COUNTS, "tile")
        } else {
            (tag::STRIP_OFFSETS, tag::STRIP_BYTE_COUNTS, "strip")
        };
        let off_entry = required(off_tag, &format!("{name} offsets"))?;
        if off_entry.count != n_chunks {
            return Err(LoadError::Malformed(format!(
                "page {p} lists {} {name} offsets, its geometry needs {n_chunks}",
                off_entry.count
            )));
        }
        let chunk_offsets = self.uints(&off_entry, n_chunks, p)?;
        let chunk_bytes = match find(cnt_tag) {
            Some(e) => {
                if e.count != n_chunks {
                    return Err(LoadError::Malformed(format!(
                        "page {p} lists {} {name} byte counts, its geometry needs {n_chunks}",
                        e.count
                    )));
                }
                self.uints(&e, n_chunks, p)?
            }
            // Only uncompressed data can do without byte counts.
            None if compression == Compression::None => (0..n_chunks).map(chunk_size).collect(),
            None => {
                return Err(LoadError::Malformed(format!(
                    "page {p} has no {name} byte counts"
                )));
            }
        };

        // Every chunk lies inside the file.
        let file_len = self.src.len();
        for (i, (&off, &count)) in chunk_offsets.iter().zip(&chunk_bytes).enumerate() {
            let expected = chunk_size(i as u64);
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

        // Metadata.
        let description = match find(tag::IMAGE_DESCRIPTION) {
            Some(e) if want_description && matches!(e.field_type, 1 | 2 | 7) => {
                let bytes = self.value_bytes(&e, MAX_DESCRIPTION_BYTES, p)?;
                let end = bytes.iter().position(|&b| b == 0).unwrap_or(bytes.len());
                Some(String::from_utf8_lossy(&bytes[..end]).into_owned())
            }
            _ => None,
        };
        let x_resolution = match find(tag::X_RESOLUTION) {
            Some(e) => self.positive_real(&e, p)?,
            None => None,
        };
        let y_resolution = match find(tag::Y_RESOLUTION) {
            Some(e) => self.positive_real(&e, p)?,
            None => None,
        };
        let resolution_unit = opt_uint(self, tag::RESOLUTION_UNIT)?.unwrap_or(2);

        Ok(PageInfo {
            index,
            width: width as u32,
            height: height as u32,
            samples: samples as u16,
            sample_type,
            compression,
            predictor: predictor as u16,
            planar_separate,
            chunks,
            chunk_offsets,
            chunk_bytes,
            reduced,
            description,
            x_resolution,
            y_resolution,
            resolution_unit: u16::try_from(resolution_unit).unwrap_or(0),
        })
    }
}
