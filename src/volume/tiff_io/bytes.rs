//! The bytes of a TIFF file: a bounds-checked byte source and the header.

use crate::error::LoadError;
use std::io::{Read, Seek, SeekFrom};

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
    /// A SHORT in the file's byte order.
    pub fn u16(self, b: &[u8]) -> u16 {
        let a = [b[0], b[1]];
        if self.big_endian {
            u16::from_be_bytes(a)
        } else {
            u16::from_le_bytes(a)
        }
    }

    /// A LONG in the file's byte order.
    pub fn u32(self, b: &[u8]) -> u32 {
        let a = [b[0], b[1], b[2], b[3]];
        if self.big_endian {
            u32::from_be_bytes(a)
        } else {
            u32::from_le_bytes(a)
        }
    }

    /// A LONG8 in the file's byte order.
    pub fn u64(self, b: &[u8]) -> u64 {
        let a = [b[0], b[1], b[2], b[3], b[4], b[5], b[6], b[7]];
        if self.big_endian {
            u64::from_be_bytes(a)
        } else {
            u64::from_le_bytes(a)
        }
    }

    /// An offset field: 4 bytes in classic TIFF, 8 in BigTIFF.
    pub fn offset(self, b: &[u8]) -> u64 {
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
