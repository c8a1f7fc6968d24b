//! How a page is coded — its compression, sample format and photometric interpretation —
//! and what each codec can decode: the checks the walk makes before anything is allocated
//! (`page.rs`), shared with the codecs themselves (`codec.rs`).

use crate::error::LoadError;

/// The compression schemes the reader decodes (`codec.rs`).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Compression {
    None,
    /// LZW: TIFF's (MSB-first, early code-width change), or the old LSB-first variant libtiff
    /// still reads, told apart by the stream's first bytes.
    Lzw,
    Deflate,
    PackBits,
    Zstd,
    /// CCITT Group 3 (T.4), one-dimensional coding.
    Fax3,
    /// CCITT Group 4 (T.6).
    Fax4,
    /// JPEG ("new-style", compression 7), 8-bit samples.
    Jpeg,
    WebP,
}

impl Compression {
    /// The scheme of a TIFF Compression code; codes the reader cannot decode are refused,
    /// naming them.
    pub fn from_code(code: u16) -> Result<Self, LoadError> {
        Ok(match code {
            1 => Self::None,
            3 => Self::Fax3,
            4 => Self::Fax4,
            5 => Self::Lzw,
            7 => Self::Jpeg,
            8 | 32946 => Self::Deflate,
            32773 => Self::PackBits,
            50000 => Self::Zstd,
            50001 => Self::WebP,
            _ => {
                let name = match code {
                    2 => "CCITT RLE",
                    6 => "old-style JPEG",
                    33003 | 33005 | 34712 => "JPEG 2000",
                    34887 => "LERC",
                    34925 => "LZMA",
                    34933 => "PNG",
                    34934 => "JPEG XR",
                    50002 | 52546 => "JPEG XL",
                    _ => "unknown",
                };
                return Err(LoadError::Unsupported(format!(
                    "compression {name} (code {code})"
                )));
            }
        })
    }

    /// Name for `sfpview info`.
    pub fn name(self) -> &'static str {
        match self {
            Self::None => "none",
            Self::Lzw => "LZW",
            Self::Deflate => "Deflate",
            Self::PackBits => "PackBits",
            Self::Zstd => "Zstd",
            Self::Fax3 => "CCITT Group 3",
            Self::Fax4 => "CCITT Group 4",
            Self::Jpeg => "JPEG",
            Self::WebP => "WebP",
        }
    }

    /// Codecs that produce whole decoded images (their own pixel layout), not a byte stream
    /// of packed samples: no fill order, no predictor.
    pub fn is_image_codec(self) -> bool {
        matches!(self, Self::Jpeg | Self::WebP)
    }
}

/// How a stored sample is to be read (SampleFormat).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum SampleFormat {
    Uint,
    Int,
    Float,
}

/// PhotometricInterpretation values the reader acts on.
pub mod photometric {
    pub const MIN_IS_WHITE: u16 = 0;
    pub const RGB: u16 = 2;
    pub const PALETTE: u16 = 3;
    pub const YCBCR: u16 = 6;
}

/// Deflate's largest expansion: a 258-byte match per 2-bit code, about 1032:1.
const DEFLATE_MAX_RATIO: u64 = 1032;

/// LZW's largest expansion: codes of at least 9 bits, each emitting at most 4096 bytes.
const LZW_MAX_RATIO: u64 = 4096 * 8 / 9 + 1;

/// PackBits' largest expansion: a 2-byte run of 128 bytes.
const PACKBITS_MAX_RATIO: u64 = 64;

/// Zstd's largest expansion: a 128 KiB RLE block from a 4-byte block (3-byte header + byte).
const ZSTD_MAX_RATIO: u64 = (128 << 10) / 4;

/// JPEG's largest expansion: baseline and progressive coding spend at least one bit per 8×8
/// block and component; with 4×4 chroma subsampling 18 blocks (≥ 18 bits) give 32×32 pixels
/// of 3 bytes, about 1365:1.
const JPEG_MAX_RATIO: u64 = 2048;

/// Slack for headers and end markers in the expansion bounds.
const EXPANSION_SLACK_BYTES: u64 = 4096;

/// What [`check_samples`] needs to know of a page.
pub struct SampleView {
    pub compression: Compression,
    pub bits: u16,
    pub format: SampleFormat,
    /// Samples per pixel in one chunk.
    pub chunk_samples: u16,
    pub t4_options: u32,
}

/// `Err(what)` when the page's codec cannot decode its samples ("12-bit samples").
pub fn check_samples(v: &SampleView, t6_options: u64) -> Result<(), String> {
    let eight_bit = v.bits == 8 && v.format == SampleFormat::Uint;
    match v.compression {
        Compression::Jpeg if !eight_bit => Err(format!("{}-bit samples", v.bits)),
        Compression::Jpeg if !matches!(v.chunk_samples, 1 | 3 | 4) => {
            Err(format!("{} samples per pixel", v.chunk_samples))
        }
        Compression::WebP if !eight_bit || !matches!(v.chunk_samples, 3 | 4) => Err(format!(
            "{} samples per pixel of {} bits (WebP holds 8-bit RGB or RGBA)",
            v.chunk_samples, v.bits
        )),
        Compression::Fax3 | Compression::Fax4 if v.bits != 1 || v.chunk_samples != 1 => {
            Err(format!(
                "{} samples of {} bits (fax pages are bilevel)",
                v.chunk_samples, v.bits
            ))
        }
        Compression::Fax3 if v.t4_options & 1 == 1 => {
            Err("two-dimensional coding (T4Options bit 0)".to_owned())
        }
        Compression::Fax3 | Compression::Fax4 if v.t4_options & 2 == 2 || t6_options & 2 == 2 => {
            Err("uncompressed mode".to_owned())
        }
        _ => Ok(()),
    }
}

/// `Err(why)` when `compressed` bytes of `compression` cannot decode to the `stored` bytes a
/// chunk of `rows` rows holds (the codec's largest expansion is smaller).
pub fn check_expansion(
    compression: Compression,
    compressed: u64,
    stored: u64,
    rows: u64,
) -> Result<(), String> {
    let most = match compression {
        Compression::None | Compression::WebP => return Ok(()),
        Compression::Deflate => compressed.saturating_mul(DEFLATE_MAX_RATIO),
        Compression::Lzw => compressed.saturating_mul(LZW_MAX_RATIO),
        Compression::PackBits => compressed.saturating_mul(PACKBITS_MAX_RATIO),
        Compression::Zstd => compressed.saturating_mul(ZSTD_MAX_RATIO),
        Compression::Jpeg => compressed.saturating_mul(JPEG_MAX_RATIO),
        // At least one bit per coded row.
        Compression::Fax3 | Compression::Fax4 => {
            let coded_rows = compressed.saturating_mul(8);
            if rows > coded_rows.saturating_add(1) {
                return Err(format!(
                    "{compressed} bytes of {} data cannot code {rows} rows",
                    compression.name()
                ));
            }
            return Ok(());
        }
    };
    if stored > most.saturating_add(EXPANSION_SLACK_BYTES) {
        return Err(format!(
            "{compressed} bytes of {} data cannot expand to the {stored} bytes the chunk holds",
            compression.name()
        ));
    }
    Ok(())
}
