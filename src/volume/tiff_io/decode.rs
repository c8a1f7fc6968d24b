//! Decoding one validated page chunk by chunk: read the chunk's bytes, fix their bit order,
//! decompress them (`codec.rs`) and turn the stored samples into the volume's
//! (`samples.rs`), straight into place. Uncompressed strips without a predictor take the
//! faster path of `raw.rs`.
//!
//! Values are read as stored: MinIsWhite pages are not inverted, palette pages give their
//! indices; only JPEG's YCbCr becomes RGB, as tifffile gives it.

use super::bytes::Header;
use super::codec::{self, ChunkDims, CodecError};
use super::page::{ChunkLayout, PageInfo};
use super::samples::RowFormat;
use crate::error::LoadError;
use std::fs::File;
use std::io;

/// A decoding thread's reusable buffers.
#[derive(Default)]
pub struct Buffers {
    compressed: Vec<u8>,
    stored: Vec<u8>,
    tmp: Vec<u8>,
}

/// Where the decoded chunks of a page go in its output buffer.
struct PlaneLayout {
    width: usize,
    height: usize,
    /// Bytes of one pixel of one plane in the volume (all samples of a contiguous page, one
    /// of a planar one).
    pixel_bytes: usize,
    row_bytes: usize,
    plane_bytes: usize,
    /// Chunks per plane.
    per_plane: usize,
}

/// One chunk: where it lies in its plane and how much of it is kept.
struct ChunkPlace {
    plane: usize,
    x0: usize,
    y0: usize,
    /// The stored chunk's pixels across and rows.
    stored: ChunkDims,
    /// Pixels across and rows inside the page (tiles are cropped at the edges).
    cols: usize,
    rows: usize,
}

impl PlaneLayout {
    fn of(page: &PageInfo, format: &RowFormat) -> Self {
        let (width, height) = (page.width as usize, page.height as usize);
        let planes = usize::from(page.samples) / page.chunk_samples();
        let pixel_bytes = format.out_bytes() * page.chunk_samples();
        let row_bytes = width * pixel_bytes;
        Self {
            width,
            height,
            pixel_bytes,
            row_bytes,
            plane_bytes: row_bytes * height,
            per_plane: page.chunk_offsets.len() / planes.max(1),
        }
    }

    /// Chunk `i` of a page cut as `chunks`.
    fn place(&self, chunks: ChunkLayout, i: usize) -> ChunkPlace {
        let (plane, k) = (i / self.per_plane, i % self.per_plane);
        match chunks {
            ChunkLayout::Strips { rows_per_strip } => {
                let rps = rows_per_strip as usize;
                let y0 = k * rps;
                let rows = rps.min(self.height.saturating_sub(y0));
                ChunkPlace {
                    plane,
                    x0: 0,
                    y0,
                    stored: ChunkDims {
                        width: self.width,
                        rows,
                    },
                    cols: self.width,
                    rows,
                }
            }
            ChunkLayout::Tiles { width, height } => {
                let (tw, th) = (width as usize, height as usize);
                let across = self.width.div_ceil(tw);
                let (x0, y0) = ((k % across) * tw, (k / across) * th);
                ChunkPlace {
                    plane,
                    x0,
                    y0,
                    stored: ChunkDims {
                        width: tw,
                        rows: th,
                    },
                    cols: tw.min(self.width.saturating_sub(x0)),
                    rows: th.min(self.height.saturating_sub(y0)),
                }
            }
        }
    }
}

/// Map an I/O error of page `page` to a load error that says what is wrong.
pub fn io_error(page: usize, e: io::Error) -> LoadError {
    if e.kind() == io::ErrorKind::UnexpectedEof {
        LoadError::Truncated(format!("page {page}: pixel data ends early"))
    } else {
        LoadError::Malformed(format!("page {page}: {e}"))
    }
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

/// Decode `page` of `file` (byte order from `header`) into `out`: the page's samples as the
/// volume stores them, native endian — interleaved for contiguous pages, one plane per
/// sample after another for planar-separate pages. `out` must be exactly
/// `page.decoded_bytes()` long.
pub fn decode_page(
    file: &File,
    header: Header,
    page: &PageInfo,
    out: &mut [u8],
    bufs: &mut Buffers,
) -> Result<(), LoadError> {
    check_out_len(page, out)?;
    let format = RowFormat::of(page, header);
    let layout = PlaneLayout::of(page, &format);
    let p = page.index;
    let name = match page.chunks {
        ChunkLayout::Strips { .. } => "strip",
        ChunkLayout::Tiles { .. } => "tile",
    };
    for (i, (&offset, &count)) in page.chunk_offsets.iter().zip(&page.chunk_bytes).enumerate() {
        let place = layout.place(page.chunks, i);
        if place.cols == 0 || place.rows == 0 || place.plane * layout.plane_bytes >= out.len() {
            return Err(LoadError::Malformed(format!(
                "page {p}: {name} {i} does not fit the page"
            )));
        }
        let stored_len = page.stored_row_bytes(place.stored.width) * place.stored.rows;
        // Uncompressed chunks may carry slack after their rows: read only the rows.
        let read_len = if page.compression == super::coding::Compression::None {
            stored_len as u64
        } else {
            count
        };
        let read_len = usize::try_from(read_len)
            .map_err(|_| LoadError::Malformed(format!("page {p}: {name} {i} is {count} bytes")))?;
        crate::memory::try_resize(&mut bufs.compressed, read_len, "a chunk buffer")?;
        read_exact_at(file, &mut bufs.compressed, offset).map_err(|e| io_error(p, e))?;
        if page.lsb_first && !page.compression.is_image_codec() {
            for b in &mut bufs.compressed {
                *b = b.reverse_bits();
            }
        }
        let what = |e: CodecError| match e {
            CodecError::Invalid(why) => {
                LoadError::Malformed(format!("page {p}: {name} {i}: {why}"))
            }
            CodecError::Short { got } => LoadError::Truncated(format!(
                "page {p}: {name} {i} decodes to {got} of its {stored_len} bytes"
            )),
        };
        let direct = matches!(page.chunks, ChunkLayout::Strips { .. }) && format.in_place();
        if direct {
            // A strip's rows lie back to back in the plane: decode straight into them.
            let start = place.plane * layout.plane_bytes + place.y0 * layout.row_bytes;
            let Some(dst) = out.get_mut(start..start + stored_len) else {
                return Err(LoadError::Malformed(format!(
                    "page {p}: {name} {i} does not fit the page"
                )));
            };
            codec::decompress(page, place.stored, &bufs.compressed, dst).map_err(what)?;
            for row in dst.chunks_exact_mut(layout.row_bytes) {
                format.fix_in_place(row, &mut bufs.tmp);
            }
            continue;
        }
        crate::memory::try_resize(&mut bufs.stored, stored_len, "a chunk buffer")?;
        codec::decompress(page, place.stored, &bufs.compressed, &mut bufs.stored).map_err(what)?;
        let stored_row = page.stored_row_bytes(place.stored.width);
        let base = place.plane * layout.plane_bytes;
        for r in 0..place.rows {
            let src = &mut bufs.stored[r * stored_row..(r + 1) * stored_row];
            let at = base + (place.y0 + r) * layout.row_bytes + place.x0 * layout.pixel_bytes;
            let dst = &mut out[at..at + place.cols * layout.pixel_bytes];
            format.convert(src, dst, &mut bufs.tmp);
        }
    }
    Ok(())
}

/// One positioned read of `buf.len()` bytes at `offset`.
#[cfg(unix)]
pub fn read_exact_at(file: &File, buf: &mut [u8], offset: u64) -> io::Result<()> {
    std::os::unix::fs::FileExt::read_exact_at(file, buf, offset)
}

/// One positioned read of `buf.len()` bytes at `offset`.
#[cfg(not(unix))]
pub fn read_exact_at(mut file: &File, buf: &mut [u8], offset: u64) -> io::Result<()> {
    use std::io::{Read as _, Seek as _};
    file.seek(io::SeekFrom::Start(offset))?;
    file.read_exact(buf)
}
