//! The codecs: one compressed chunk into its stored bytes, never more than the page's
//! geometry says the chunk holds.
//!
//! Each codec writes into a buffer of exactly the chunk's stored size (rows of packed
//! samples, in the file's byte order, predictor not yet undone): LZW (weezl; TIFF's MSB-first
//! code with its early code-width change, or the old LSB-first variant libtiff still reads),
//! Deflate (flate2), PackBits (here), Zstd (zstd), CCITT Group 3 one-dimensional and Group 4
//! (fax; black is 1, white 0, as libtiff decodes them), JPEG (zune-jpeg) and WebP
//! (image-webp), the last two giving 8-bit pixels.
//!
//! Before anything is allocated for a page, `coding::check_expansion` refuses a chunk whose
//! compressed size cannot hold what its codec would have to expand to, and the image codecs'
//! own headers must declare the chunk's size before they decode.

use super::coding::{Compression, photometric};
use super::page::PageInfo;
use std::convert::Infallible;
use std::io::Cursor;

/// One chunk to decode: its stored pixels across and rows.
#[derive(Clone, Copy, Debug)]
pub struct ChunkDims {
    pub width: usize,
    pub rows: usize,
}

/// Why a chunk could not be decoded.
pub enum CodecError {
    /// The data is not valid for its codec.
    Invalid(String),
    /// The data ends before the chunk is full: `got` of the bytes.
    Short { got: usize },
}

/// Decode `data` (the chunk's bytes, bit order already fixed) into `out`, which is exactly
/// the chunk's stored size.
pub fn decompress(
    page: &PageInfo,
    dims: ChunkDims,
    data: &[u8],
    out: &mut [u8],
) -> Result<(), CodecError> {
    let got = match page.compression {
        Compression::None => {
            let n = out.len().min(data.len());
            out[..n].copy_from_slice(&data[..n]);
            n
        }
        Compression::Lzw => lzw(data, out)?,
        Compression::Deflate => deflate(data, out)?,
        Compression::PackBits => packbits(data, out),
        Compression::Zstd => zstd_frame(data, out)?,
        Compression::Fax3 => fax3(data, dims, out)?,
        Compression::Fax4 => fax4(data, dims, out)?,
        Compression::Jpeg => jpeg(page, data, dims, out)?,
        Compression::WebP => webp(page, data, dims, out)?,
    };
    if got < out.len() {
        return Err(CodecError::Short { got });
    }
    Ok(())
}

fn invalid(what: impl std::fmt::Display) -> CodecError {
    CodecError::Invalid(what.to_string())
}

/// LZW; the old LSB-first variant starts with a clear code written LSB first (first byte 0,
/// low bit of the second set), which is how libtiff tells the two apart.
fn lzw(data: &[u8], out: &mut [u8]) -> Result<usize, CodecError> {
    use weezl::{BitOrder, LzwStatus, decode::Decoder};
    let old_style = data.len() >= 2 && data[0] == 0 && data[1] & 1 == 1;
    let mut decoder = if old_style {
        Decoder::new(BitOrder::Lsb, 8)
    } else {
        Decoder::with_tiff_size_switch(BitOrder::Msb, 8)
    };
    let (mut input, mut filled) = (data, 0);
    while filled < out.len() {
        let r = decoder.decode_bytes(input, &mut out[filled..]);
        filled += r.consumed_out;
        input = &input[r.consumed_in..];
        match r.status {
            Ok(LzwStatus::Ok) => {}
            // The end code, or the data ran out (some writers leave the end code out).
            Ok(LzwStatus::Done | LzwStatus::NoProgress) => break,
            Err(e) => return Err(invalid(format!("invalid LZW data ({e})"))),
        }
    }
    Ok(filled)
}

/// zlib-wrapped Deflate straight into `out`.
fn deflate(data: &[u8], out: &mut [u8]) -> Result<usize, CodecError> {
    let mut z = flate2::Decompress::new(true);
    loop {
        let (before_in, before_out) = (z.total_in(), z.total_out());
        let at_in = usize::try_from(before_in)
            .unwrap_or(data.len())
            .min(data.len());
        let at_out = usize::try_from(before_out)
            .unwrap_or(out.len())
            .min(out.len());
        let status = z
            .decompress(
                &data[at_in..],
                &mut out[at_out..],
                flate2::FlushDecompress::Finish,
            )
            .map_err(|e| invalid(format!("invalid Deflate data ({e})")))?;
        let done = z.total_out() as usize;
        let stalled = z.total_in() == before_in && z.total_out() == before_out;
        if status == flate2::Status::StreamEnd || done >= out.len() || stalled {
            return Ok(done.min(out.len()));
        }
    }
}

/// PackBits: a header byte n, then n+1 literal bytes (n ≥ 0), or one byte repeated 1−n
/// times (n < 0; −128 is skipped).
fn packbits(data: &[u8], out: &mut [u8]) -> usize {
    let (mut i, mut o) = (0, 0);
    while i < data.len() && o < out.len() {
        let n = data[i] as i8;
        i += 1;
        if n >= 0 {
            let len = (n as usize + 1).min(data.len() - i).min(out.len() - o);
            out[o..o + len].copy_from_slice(&data[i..i + len]);
            i += n as usize + 1;
            o += len;
        } else if n != -128 {
            let Some(&b) = data.get(i) else { break };
            i += 1;
            let len = (1 - n as isize) as usize;
            let len = len.min(out.len() - o);
            out[o..o + len].fill(b);
            o += len;
        }
    }
    o
}

/// One or more Zstd frames; a frame declaring more than the chunk holds is refused before it
/// is decoded.
fn zstd_frame(data: &[u8], out: &mut [u8]) -> Result<usize, CodecError> {
    if let Ok(Some(declared)) = zstd::zstd_safe::get_frame_content_size(data)
        && declared > out.len() as u64
    {
        return Err(invalid(format!(
            "the Zstd frame declares {declared} bytes, the chunk holds {}",
            out.len()
        )));
    }
    zstd::bulk::Decompressor::new()
        .and_then(|mut d| d.decompress_to_buffer(data, out))
        .map_err(|e| invalid(format!("invalid Zstd data ({e})")))
}

/// Set the bits of the black runs of one fax row (`transitions`: where the colour changes,
/// starting with white) in `row`, packed MSB first.
fn fax_row(transitions: &[u16], width: u16, row: &mut [u8]) {
    row.fill(0);
    for (x, color) in fax::decoder::pels(transitions, width).enumerate() {
        if color == fax::Color::Black {
            row[x / 8] |= 0x80 >> (x % 8);
        }
    }
}

/// Fax pages are at most 65535 pixels wide (the fax crate's limit).
fn fax_width(dims: ChunkDims) -> Result<u16, CodecError> {
    u16::try_from(dims.width).map_err(|_| invalid(format!("a fax page {} pixels wide", dims.width)))
}

/// CCITT Group 3, one-dimensional (modified Huffman rows after EOL codes); rows after the
/// end of the data (six EOL codes) are white, as libtiff reads them.
fn fax3(data: &[u8], dims: ChunkDims, out: &mut [u8]) -> Result<usize, CodecError> {
    let width = fax_width(dims)?;
    let row_bytes = dims.width.div_ceil(8);
    let bytes = data.iter().map(|&b| Ok::<u8, Infallible>(b));
    let mut decoder = fax::decoder::Group3Decoder::new(bytes)
        .map_err(|_| invalid("invalid CCITT Group 3 data (no EOL code)"))?;
    let mut rows = 0;
    let mut ended = false;
    for row in out.chunks_exact_mut(row_bytes).take(dims.rows) {
        if ended {
            row.fill(0);
            rows += 1;
            continue;
        }
        // A last row the data ends in, without the EOL after it, still counts when its runs
        // fill it.
        let status = decoder.advance();
        let complete = decoder.transitions().last().is_some_and(|&x| x >= width);
        if status.is_err() && !complete {
            break;
        }
        fax_row(decoder.transitions(), width, row);
        rows += 1;
        ended = !matches!(status, Ok(fax::decoder::DecodeStatus::Incomplete));
    }
    Ok(rows * row_bytes)
}

/// CCITT Group 4; rows an encoder left out before the end code are white, as libtiff and the
/// fax crate read them.
fn fax4(data: &[u8], dims: ChunkDims, out: &mut [u8]) -> Result<usize, CodecError> {
    let width = fax_width(dims)?;
    let row_bytes = dims.width.div_ceil(8);
    let bytes = data.iter().map(|&b| Ok::<u8, Infallible>(b));
    let Ok(mut decoder) = fax::decoder::Group4Decoder::new(bytes, width);
    let mut ended = false;
    for row in out.chunks_exact_mut(row_bytes).take(dims.rows) {
        if ended {
            row.fill(0);
            continue;
        }
        match decoder.advance() {
            Ok(fax::decoder::DecodeStatus::Incomplete) => {
                fax_row(decoder.transition(), width, row);
            }
            Ok(fax::decoder::DecodeStatus::End) => {
                ended = true;
                row.fill(0);
            }
            Err(_) => return Err(invalid("invalid CCITT Group 4 data")),
        }
    }
    Ok(dims.rows.min(out.len() / row_bytes.max(1)) * row_bytes)
}

/// The JPEG stream of a chunk: the page's JPEGTables (less their end marker) followed by the
/// chunk (less its start marker), or the chunk alone.
fn jpeg_stream(tables: Option<&[u8]>, data: &[u8]) -> Vec<u8> {
    match tables {
        Some(t) if t.len() >= 4 && data.len() >= 2 && data[..2] == [0xFF, 0xD8] => {
            let mut s = Vec::with_capacity(t.len() + data.len());
            s.extend_from_slice(&t[..t.len() - 2]);
            s.extend_from_slice(&data[2..]);
            s
        }
        _ => data.to_vec(),
    }
}

/// JPEG, 8-bit. YCbCr pages (and RGB pages whose JPEG data is JFIF, so YCbCr coded) come out
/// as RGB; every other page's components as coded, as tifffile gives them. The JPEG header
/// must declare the chunk's width, at least its rows and at most its full height.
fn jpeg(
    page: &PageInfo,
    data: &[u8],
    dims: ChunkDims,
    out: &mut [u8],
) -> Result<usize, CodecError> {
    use zune_core::bytestream::ZCursor;
    use zune_core::colorspace::ColorSpace;
    use zune_core::options::DecoderOptions;
    let samples = page.chunk_samples();
    let full_rows = match page.chunks {
        super::page::ChunkLayout::Strips { rows_per_strip } => rows_per_strip as usize,
        super::page::ChunkLayout::Tiles { height, .. } => height as usize,
    };
    let stream = jpeg_stream(page.jpeg_tables.as_deref(), data);
    let options = DecoderOptions::default()
        .set_max_width(dims.width)
        .set_max_height(full_rows.max(dims.rows));
    let mut decoder = zune_jpeg::JpegDecoder::new_with_options(ZCursor::new(&stream[..]), options);
    decoder
        .decode_headers()
        .map_err(|e| invalid(format!("invalid JPEG data ({e:?})")))?;
    let (Some((w, h)), Some(info), Some(input)) = (
        decoder.dimensions(),
        decoder.info(),
        decoder.input_colorspace(),
    ) else {
        return Err(invalid("invalid JPEG data (no frame header)"));
    };
    if w != dims.width || h < dims.rows || usize::from(info.components) != samples {
        return Err(invalid(format!(
            "the JPEG data is {w}×{h} with {} components, the chunk {}×{} with {samples}",
            info.components, dims.width, dims.rows
        )));
    }
    let jfif = data.get(6..10) == Some(b"JFIF");
    let to_rgb = samples == 3
        && (page.photometric == photometric::YCBCR
            || (page.photometric == photometric::RGB && jfif));
    let out_space = if to_rgb { ColorSpace::RGB } else { input };
    decoder.set_options(options.jpeg_set_out_colorspace(out_space));
    let size = w * h * samples;
    let mut pixels = vec![0u8; size];
    decoder
        .decode_into(&mut pixels)
        .map_err(|e| invalid(format!("invalid JPEG data ({e:?})")))?;
    let n = out.len().min(pixels.len());
    out[..n].copy_from_slice(&pixels[..n]);
    Ok(n)
}

/// WebP (lossless or lossy): 8-bit RGB or RGBA pixels; the WebP header must declare the
/// chunk's size and as many channels as the page has samples.
fn webp(
    page: &PageInfo,
    data: &[u8],
    dims: ChunkDims,
    out: &mut [u8],
) -> Result<usize, CodecError> {
    let mut decoder = image_webp::WebPDecoder::new(Cursor::new(data))
        .map_err(|e| invalid(format!("invalid WebP data ({e})")))?;
    let (w, h) = decoder.dimensions();
    let channels = if decoder.has_alpha() { 4 } else { 3 };
    if (w as usize, h as usize) != (dims.width, dims.rows) || channels != page.chunk_samples() {
        return Err(invalid(format!(
            "the WebP data is {w}×{h} with {channels} channels, the chunk {}×{} with {}",
            dims.width,
            dims.rows,
            page.chunk_samples()
        )));
    }
    if decoder.output_buffer_size() != Some(out.len()) {
        return Err(invalid("the WebP data does not fill the chunk"));
    }
    decoder.set_memory_limit(out.len().saturating_mul(4).max(1 << 20));
    decoder
        .read_image(out)
        .map_err(|e| invalid(format!("invalid WebP data ({e})")))?;
    Ok(out.len())
}
