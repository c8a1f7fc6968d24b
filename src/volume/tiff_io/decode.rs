//! Decoding one validated page with the `tiff` crate.
//!
//! The crate is handed a *virtual* BigTIFF: a 16-byte header and one IFD that we write
//! ourselves, holding only the tags the pixels need (geometry, sample type, compression,
//! predictor, chunk offsets and byte counts — all checked by the walker), laid after the end of
//! the real file; every other byte is read from the file. So the crate decodes exactly the page
//! we mean, never walks the (possibly hostile) IFD chain, never sees tags we did not check, and
//! returns raw stored values (photometric is always BlackIsZero: no colour conversion or
//! inversion).

use super::scan::{ChunkLayout, Compression, Header, PageInfo};
use crate::error::LoadError;
use crate::volume::SampleType;
use std::fs::File;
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
    // The virtual IFD, 8-aligned past the end of the file.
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
    let extra_len = extra.len();
    let reader = VirtualTiff {
        file,
        file_len,
        header: hdr,
        header_done: false,
        extra_at,
        extra,
        pos: 0,
        file_pos: None,
    };

    // Limits: we allocate the output ourselves and the walker bounded every chunk by the file.
    let mut limits = tiff::decoder::Limits::default();
    limits.decoding_buffer_size = out.len().max(1);
    limits.ifd_value_size = extra_len.max(1 << 20);
    limits.intermediate_buffer_size = usize::try_from(file_len).unwrap_or(usize::MAX).max(1);
    let p = page.index;
    let mut decoder = tiff::decoder::Decoder::new(reader)
        .map_err(|e| tiff_error(p, e))?
        .with_limits(limits);

    // Chunk by chunk into place: strips straight into their rows, tiles through `scratch`
    // (edge tiles are cropped here, not by the crate).
    let (w, h) = (page.width as usize, page.height as usize);
    let pixel_bytes = page.sample_type.bytes()
        * if page.planar_separate {
            1
        } else {
            usize::from(page.samples)
        };
    let row_bytes = w * pixel_bytes;
    let plane_bytes = row_bytes * h;
    let planes = if page.planar_separate {
        usize::from(page.samples)
    } else {
        1
    };
    let per_plane = page.chunk_offsets.len() / planes;
    let mut scratch = Vec::new();
    for i in 0..page.chunk_offsets.len() {
        let (plane, k) = (i / per_plane, i % per_plane);
        let index = u32::try_from(i).map_err(|_| tiff_error(p, tiff::TiffError::IntSizeError))?;
        let len = decoder
            .image_chunk_buffer_layout(index)
            .map_err(|e| tiff_error(p, e))?
            .len;
        let base = plane * plane_bytes;
        match page.chunks {
            ChunkLayout::Strips { rows_per_strip } => {
                let y0 = k * rows_per_strip as usize;
                let rows = (rows_per_strip as usize).min(h.saturating_sub(y0));
                let start = base + y0 * row_bytes;
                let dst = out
                    .get_mut(start..start + rows * row_bytes)
                    .filter(|d| d.len() == len);
                let Some(dst) = dst else {
                    return Err(LoadError::Malformed(format!(
                        "page {p}: strip {i} does not fit the page"
                    )));
                };
                decoder
                    .read_chunk_bytes(index, dst)
                    .map_err(|e| tiff_error(p, e))?;
            }
            ChunkLayout::Tiles { width, height } => {
                let across = w.div_ceil(width as usize);
                let (x0, y0) = (
                    (k % across) * width as usize,
                    (k / across) * height as usize,
                );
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
                    .read_chunk_bytes(index, &mut scratch)
                    .map_err(|e| tiff_error(p, e))?;
                for r in 0..rows {
                    let src = &scratch[r * stride..r * stride + cols * pixel_bytes];
                    let at = base + (y0 + r) * row_bytes + x0 * pixel_bytes;
                    out[at..at + src.len()].copy_from_slice(src);
                }
            }
        }
    }
    Ok(())
}

/// Whether [`read_raw_page`] can read `page`: uncompressed strips without a predictor, whose
/// bytes are the samples themselves (byte-swapped when the file's order is not ours).
pub fn is_raw(page: &PageInfo) -> bool {
    page.compression == Compression::None
        && page.predictor == 1
        && matches!(page.chunks, ChunkLayout::Strips { .. })
}

/// Read an uncompressed page (see [`is_raw`]) straight from `file` into `out`, in the layout
/// [`decode_page`] gives, without the `tiff` crate: each run of strips that lie back to back in
/// the file *and* in the page is one positioned read into its destination, so the bytes are
/// copied once, from the page cache into the volume.
pub fn read_raw_page(
    file: &File,
    header: Header,
    page: &PageInfo,
    out: &mut [u8],
) -> Result<(), LoadError> {
    let p = page.index;
    let ChunkLayout::Strips { rows_per_strip } = page.chunks else {
        return Err(LoadError::Malformed(format!("page {p}: not a strip page")));
    };
    check_out_len(page, out)?;
    let (planes, pixel_bytes) = if page.planar_separate {
        (usize::from(page.samples), page.sample_type.bytes())
    } else {
        (1, page.sample_type.bytes() * usize::from(page.samples))
    };
    let (h, rps) = (page.height as usize, rows_per_strip.max(1) as usize);
    let row_bytes = page.width as usize * pixel_bytes;
    let plane_bytes = row_bytes * h;
    let per_plane = h.div_ceil(rps);
    if page.chunk_offsets.len() != per_plane * planes
        || page.chunk_bytes.len() != per_plane * planes
    {
        return Err(LoadError::Malformed(format!(
            "page {p}: {} strips for {planes} plane(s) of {per_plane}",
            page.chunk_offsets.len()
        )));
    }

    // Destination ranges, strip by strip, merged while both file and page run on.
    let mut run: Option<(u64, usize, usize)> = None; // (file offset, out start, length)
    for (i, (&offset, &stored)) in page.chunk_offsets.iter().zip(&page.chunk_bytes).enumerate() {
        let (plane, k) = (i / per_plane, i % per_plane);
        let rows = rps.min(h - k * rps);
        let (start, len) = (plane * plane_bytes + k * rps * row_bytes, rows * row_bytes);
        if stored < len as u64 {
            return Err(LoadError::Truncated(format!(
                "page {p}: strip {i} holds {stored} bytes of the {len} its rows need"
            )));
        }
        run = match run {
            Some((o, s, l)) if o + l as u64 == offset && s + l == start => Some((o, s, l + len)),
            previous => {
                if let Some(r) = previous {
                    read_run(file, p, r, out)?;
                }
                Some((offset, start, len))
            }
        };
    }
    if let Some(r) = run {
        read_run(file, p, r, out)?;
    }

    let b = page.sample_type.bytes();
    if b > 1 && header.big_endian != cfg!(target_endian = "big") {
        for sample in out.chunks_exact_mut(b) {
            sample.reverse();
        }
    }
    Ok(())
}

/// One positioned read of `len` bytes at `offset` into `out[start..]`.
fn read_run(
    file: &File,
    page: usize,
    (offset, start, len): (u64, usize, usize),
    out: &mut [u8],
) -> Result<(), LoadError> {
    let dst = &mut out[start..start + len];
    read_exact_at(file, dst, offset).map_err(|e| tiff_error(page, tiff::TiffError::IoError(e)))
}

/// `out` must hold exactly the decoded page.
fn check_out_len(page: &PageInfo, out: &[u8]) -> Result<(), LoadError> {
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

#[cfg(unix)]
fn read_exact_at(file: &File, buf: &mut [u8], offset: u64) -> io::Result<()> {
    std::os::unix::fs::FileExt::read_exact_at(file, buf, offset)
}

#[cfg(not(unix))]
fn read_exact_at(mut file: &File, buf: &mut [u8], offset: u64) -> io::Result<()> {
    file.seek(SeekFrom::Start(offset))?;
    file.read_exact(buf)
}
