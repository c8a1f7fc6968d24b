//! Decoding one validated page with the `tiff` crate.
//!
//! The crate is handed a *virtual* BigTIFF: a 16-byte header and one IFD that we write
//! ourselves, holding only the tags the pixels need (geometry, sample type, compression,
//! predictor, chunk offsets and byte counts — all checked by the walker), laid after the end of
//! the real file; every other byte is read from the file. So the crate decodes exactly the page
//! we mean, never walks the (possibly hostile) IFD chain, never sees tags we did not check, and
//! returns raw stored values (photometric is always BlackIsZero: no colour conversion or
//! inversion).

use super::bytes::Header;
use super::page::{ChunkLayout, PageInfo};
use crate::error::LoadError;
use crate::volume::SampleType;
use std::io::{self, Read, Seek, SeekFrom};

/// A reader presenting `header` at byte 0 until the header has been read once (the decoder
/// reads it first, in order), the real file everywhere else (bytes 8..16 of a classic TIFF
/// are pixel data, so the header must not hide them afterwards), and `extra` at `extra_at`.
struct VirtualTiff<'a, R> {
    file: &'a mut R,
    file_len: u64,
    header: [u8; 16],
    header_done: bool,
    extra_at: u64,
    extra: Vec<u8>,
    pos: u64,
    /// Where `file` is positioned, when known (saves seeks that would drop its buffer).
    file_pos: Option<u64>,
}

impl<R: Read + Seek> Read for VirtualTiff<'_, R> {
    fn read(&mut self, buf: &mut [u8]) -> io::Result<usize> {
        let pos = self.pos;
        let n = if !self.header_done && pos < 16 {
            let n = buf.len().min(16 - pos as usize);
            buf[..n].copy_from_slice(&self.header[pos as usize..pos as usize + n]);
            self.header_done = pos as usize + n == 16;
            n
        } else if pos >= self.extra_at {
            let from = usize::try_from(pos - self.extra_at).unwrap_or(usize::MAX);
            if from >= self.extra.len() {
                0
            } else {
                let n = buf.len().min(self.extra.len() - from);
                buf[..n].copy_from_slice(&self.extra[from..from + n]);
                n
            }
        } else {
            // Real file bytes, never past its end (nor into the virtual IFD).
            let room = (self.file_len.min(self.extra_at) - pos).min(buf.len() as u64) as usize;
            if room == 0 {
                return Ok(0);
            }
            if self.file_pos != Some(pos) {
                self.file.seek(SeekFrom::Start(pos))?;
            }
            let n = self.file.read(&mut buf[..room])?;
            self.file_pos = Some(pos + n as u64);
            n
        };
        self.pos += n as u64;
        Ok(n)
    }
}

impl<R: Read + Seek> Seek for VirtualTiff<'_, R> {
    fn seek(&mut self, to: SeekFrom) -> io::Result<u64> {
        let end = self.extra_at + self.extra.len() as u64;
        let new = match to {
            SeekFrom::Start(p) => Some(p),
            SeekFrom::End(d) => end.checked_add_signed(d),
            SeekFrom::Current(d) => self.pos.checked_add_signed(d),
        };
        self.pos = new.ok_or_else(|| io::Error::new(io::ErrorKind::InvalidInput, "bad seek"))?;
        Ok(self.pos)
    }
}

/// Builds the virtual IFD bytes in the file's byte order.
struct IfdWriter {
    big_endian: bool,
    entries: Vec<(u16, u16, u64, Vec<u8>)>,
}

impl IfdWriter {
    fn put(&mut self, tag: u16, field_type: u16, values: &[u64]) {
        let size = match field_type {
            3 => 2,
            16 => 8,
            _ => 4,
        };
        let mut bytes = Vec::with_capacity(values.len() * size);
        for &v in values {
            match (size, self.big_endian) {
                (2, false) => bytes.extend_from_slice(&(v as u16).to_le_bytes()),
                (2, true) => bytes.extend_from_slice(&(v as u16).to_be_bytes()),
                (4, false) => bytes.extend_from_slice(&(v as u32).to_le_bytes()),
                (4, true) => bytes.extend_from_slice(&(v as u32).to_be_bytes()),
                (_, false) => bytes.extend_from_slice(&v.to_le_bytes()),
                (_, true) => bytes.extend_from_slice(&v.to_be_bytes()),
            }
        }
        self.entries
            .push((tag, field_type, values.len() as u64, bytes));
    }

    fn u16b(&self, v: u16) -> [u8; 2] {
        if self.big_endian {
            v.to_be_bytes()
        } else {
            v.to_le_bytes()
        }
    }

    fn u64b(&self, v: u64) -> [u8; 8] {
        if self.big_endian {
            v.to_be_bytes()
        } else {
            v.to_le_bytes()
        }
    }

    /// Lay out the IFD at absolute offset `at`: count, 20-byte entries, next = 0, then the
    /// values too long for their entry.
    fn finish(mut self, at: u64) -> Vec<u8> {
        self.entries.sort_by_key(|e| e.0);
        let n = self.entries.len() as u64;
        let table_len = 8 + n * 20 + 8;
        let mut out = Vec::new();
        let mut values = Vec::new();
        out.extend_from_slice(&self.u64b(n));
        for (tag, ty, count, bytes) in &self.entries {
            out.extend_from_slice(&self.u16b(*tag));
            out.extend_from_slice(&self.u16b(*ty));
            out.extend_from_slice(&self.u64b(*count));
            if bytes.len() <= 8 {
                let mut field = [0u8; 8];
                field[..bytes.len()].copy_from_slice(bytes);
                out.extend_from_slice(&field);
            } else {
                let off = at + table_len + values.len() as u64;
                out.extend_from_slice(&self.u64b(off));
                values.extend_from_slice(bytes);
            }
        }
        out.extend_from_slice(&[0u8; 8]);
        out.extend_from_slice(&values);
        out
    }
}

/// TIFF SampleFormat and BitsPerSample of a sample type.
fn format_bits(t: SampleType) -> (u64, u64) {
    let format = match t {
        SampleType::U8 | SampleType::U16 | SampleType::U32 => 1,
        SampleType::I8 | SampleType::I16 | SampleType::I32 => 2,
        SampleType::F32 | SampleType::F64 => 3,
    };
    (format, 8 * t.bytes() as u64)
}

/// Map a `tiff` crate error to a load error that says what is wrong.
pub fn tiff_error(page: usize, e: tiff::TiffError) -> LoadError {
    match e {
        tiff::TiffError::IoError(io) if io.kind() == io::ErrorKind::UnexpectedEof => {
            LoadError::Truncated(format!("page {page}: pixel data ends early"))
        }
        tiff::TiffError::IoError(io) => LoadError::Malformed(format!("page {page}: {io}")),
        tiff::TiffError::UnsupportedError(u) => LoadError::Unsupported(format!("page {page}: {u}")),
        other => LoadError::Malformed(format!("page {page}: {other}")),
    }
}

/// Decode `page` of the file behind `file` (`file_len` bytes, byte order and kind from
/// `header`) into `out`: the page's samples in the crate's layout — interleaved for
/// contiguous pages, one plane per sample after another for planar-separate pages — native
/// endian. `out` must be exactly `page.decoded_bytes()` long.
pub fn decode_page<R: Read + Seek>(
    file: &mut R,
    file_len: u64,
    header: Header,
    page: &PageInfo,
    out: &mut [u8],
) -> Result<(), LoadError> {
    check_out_len(page, out)?;
    let reader = virtual_tiff(file, file_len, header, page);

    // Limits: we allocate the output ourselves and the walker bounded every chunk by the file.
    let mut limits = tiff::decoder::Limits::default();
    limits.decoding_buffer_size = out.len().max(1);
    limits.ifd_value_size = reader.extra.len().max(1 << 20);
    limits.intermediate_buffer_size = usize::try_from(file_len).unwrap_or(usize::MAX).max(1);
    let p = page.index;
    let mut decoder = tiff::decoder::Decoder::new(reader)
        .map_err(|e| tiff_error(p, e))?
        .with_limits(limits);

    // Chunk by chunk into place: strips straight into their rows, tiles through `scratch`
    // (edge tiles are cropped here, not by the crate).
    let layout = PlaneLayout::of(page);
    let mut scratch = Vec::new();
    for i in 0..page.chunk_offsets.len() {
        let index = u32::try_from(i).map_err(|_| tiff_error(p, tiff::TiffError::IntSizeError))?;
        match page.chunks {
            ChunkLayout::Strips { rows_per_strip } => {
                read_strip(&mut decoder, &layout, p, index, rows_per_strip, out)?;
            }
            ChunkLayout::Tiles { width, height } => {
                let tile = (width as usize, height as usize);
                read_tile(&mut decoder, &layout, p, index, tile, &mut scratch, out)?;
            }
        }
    }
    Ok(())
}

/// The page wrapped as the `tiff` crate's input: the real file behind a virtual BigTIFF
/// header and one virtual IFD, 8-aligned past the end of the file.
fn virtual_tiff<'a, R>(
    file: &'a mut R,
    file_len: u64,
    header: Header,
    page: &PageInfo,
) -> VirtualTiff<'a, R> {
    let extra_at = file_len.max(16).next_multiple_of(8);
    let (format, bits) = format_bits(page.sample_type);
    let samples = u64::from(page.samples);
    let mut w = IfdWriter {
        big_endian: header.big_endian,
        entries: Vec::new(),
    };
    w.put(256, 4, &[u64::from(page.width)]);
    w.put(257, 4, &[u64::from(page.height)]);
    w.put(258, 3, &vec![bits; page.samples as usize]);
    w.put(259, 3, &[u64::from(page.compression.code())]);
    w.put(262, 3, &[1]); // BlackIsZero: raw values, no colour handling.
    w.put(277, 3, &[samples]);
    w.put(284, 3, &[if page.planar_separate { 2 } else { 1 }]);
    w.put(317, 3, &[u64::from(page.predictor)]);
    w.put(339, 3, &vec![format; page.samples as usize]);
    match page.chunks {
        ChunkLayout::Strips { rows_per_strip } => {
            w.put(273, 16, &page.chunk_offsets);
            w.put(278, 4, &[u64::from(rows_per_strip)]);
            w.put(279, 16, &page.chunk_bytes);
        }
        ChunkLayout::Tiles { width, height } => {
            w.put(322, 4, &[u64::from(width)]);
            w.put(323, 4, &[u64::from(height)]);
            w.put(324, 16, &page.chunk_offsets);
            w.put(325, 16, &page.chunk_bytes);
        }
    }
    let extra = w.finish(extra_at);
    let mut hdr = [0u8; 16];
    if header.big_endian {
        hdr[..8].copy_from_slice(&[b'M', b'M', 0, 43, 0, 8, 0, 0]);
        hdr[8..].copy_from_slice(&extra_at.to_be_bytes());
    } else {
        hdr[..8].copy_from_slice(&[b'I', b'I', 43, 0, 8, 0, 0, 0]);
        hdr[8..].copy_from_slice(&extra_at.to_le_bytes());
    }
    VirtualTiff {
        file,
        file_len,
        header: hdr,
        header_done: false,
        extra_at,
        extra,
        pos: 0,
        file_pos: None,
    }
}

/// Where the decoded chunks of a page go in its output buffer.
struct PlaneLayout {
    width: usize,
    height: usize,
    /// Bytes of one pixel of one plane (all samples of a contiguous page, one of a planar one).
    pixel_bytes: usize,
    row_bytes: usize,
    plane_bytes: usize,
    /// Chunks per plane.
    per_plane: usize,
}

impl PlaneLayout {
    fn of(page: &PageInfo) -> Self {
        let (width, height) = (page.width as usize, page.height as usize);
        let planes = if page.planar_separate {
            usize::from(page.samples)
        } else {
            1
        };
        let pixel_bytes = page.sample_type.bytes() * usize::from(page.samples) / planes;
        let row_bytes = width * pixel_bytes;
        Self {
            width,
            height,
            pixel_bytes,
            row_bytes,
            plane_bytes: row_bytes * height,
            per_plane: page.chunk_offsets.len() / planes,
        }
    }
}

/// Strip `index` straight into its rows of `out`.
fn read_strip<R: Read + Seek>(
    decoder: &mut tiff::decoder::Decoder<R>,
    layout: &PlaneLayout,
    p: usize,
    index: u32,
    rows_per_strip: u32,
    out: &mut [u8],
) -> Result<(), LoadError> {
    let i = index as usize;
    let (plane, k) = (i / layout.per_plane, i % layout.per_plane);
    let len = decoder
        .image_chunk_buffer_layout(index)
        .map_err(|e| tiff_error(p, e))?
        .len;
    let y0 = k * rows_per_strip as usize;
    let rows = (rows_per_strip as usize).min(layout.height.saturating_sub(y0));
    let start = plane * layout.plane_bytes + y0 * layout.row_bytes;
    let dst = out
        .get_mut(start..start + rows * layout.row_bytes)
        .filter(|d| d.len() == len);
    let Some(dst) = dst else {
        return Err(LoadError::Malformed(format!(
            "page {p}: strip {i} does not fit the page"
        )));
    };
    decoder
        .read_chunk_bytes(index, dst)
        .map_err(|e| tiff_error(p, e))
}

/// Tile `index` through `scratch`, cropped at the page's edges, into `out`.
fn read_tile<R: Read + Seek>(
    decoder: &mut tiff::decoder::Decoder<R>,
    layout: &PlaneLayout,
    p: usize,
    index: u32,
    (width, height): (usize, usize),
    scratch: &mut Vec<u8>,
    out: &mut [u8],
) -> Result<(), LoadError> {
    let i = index as usize;
    let (plane, k) = (i / layout.per_plane, i % layout.per_plane);
    let len = decoder
        .image_chunk_buffer_layout(index)
        .map_err(|e| tiff_error(p, e))?
        .len;
    let (w, h, pixel_bytes) = (layout.width, layout.height, layout.pixel_bytes);
    let across = w.div_ceil(width);
    let (x0, y0) = ((k % across) * width, (k / across) * height);
    let (cw, ch) = decoder.chunk_data_dimensions(index);
    let (cw, ch) = (cw as usize, ch as usize);
    let stride = cw * pixel_bytes;
    let (cols, rows) = (cw.min(w.saturating_sub(x0)), ch.min(h.saturating_sub(y0)));
    if len < stride * ch || cols == 0 || rows == 0 {
        return Err(LoadError::Malformed(format!(
            "page {p}: tile {i} does not fit the page"
        )));
    }
    scratch.resize(len, 0);
    decoder
        .read_chunk_bytes(index, scratch)
        .map_err(|e| tiff_error(p, e))?;
    let base = plane * layout.plane_bytes;
    for r in 0..rows {
        let src = &scratch[r * stride..r * stride + cols * pixel_bytes];
        let at = base + (y0 + r) * layout.row_bytes + x0 * pixel_bytes;
        out[at..at + src.len()].copy_from_slice(src);
    }
    Ok(())
}

/// `out` must hold exactly the decoded page.
pub fn check_out_len(page: &PageInfo, out: &[u8]) -> Result<(), LoadError> {
    if out.len() as u64 == page.decoded_bytes() {
        return Ok(());
    }
    Err(LoadError::Malformed(format!(
        "page {}: decode buffer of {} bytes for a {}-byte page",
        page.index,
        out.len(),
        page.decoded_bytes()
    )))
}
