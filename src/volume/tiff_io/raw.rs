//! Uncompressed strips without a predictor, read straight from the file into the volume
//! without the `tiff` crate (their bytes are the samples, byte-swapped when the file's order
//! is not ours).

use super::bytes::Header;
use super::coding::{Compression, SampleFormat};
use super::decode::{check_out_len, io_error, read_exact_at};
use super::page::{ChunkLayout, PageInfo};
use crate::error::LoadError;
use std::fs::File;

/// Whether [`read_raw_page`] can read `page`: uncompressed strips without a predictor, whose
/// bytes are the samples themselves (byte-swapped when the file's order is not ours).
pub fn is_raw(page: &PageInfo) -> bool {
    page.compression == Compression::None
        && page.predictor == 1
        && !page.lsb_first
        && usize::from(page.bits) == 8 * page.sample_type.bytes()
        && !(page.format == SampleFormat::Float && page.bits == 16)
        && matches!(page.chunks, ChunkLayout::Strips { .. })
}

/// Read an uncompressed page (see [`is_raw`]) straight from `file` into `out`, in the layout
/// [`super::decode::decode_page`] gives, without the `tiff` crate: each run of strips that lie back to back in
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
    read_exact_at(file, dst, offset).map_err(|e| io_error(page, e))
}
