//! One image file directory (IFD): its raw entries, and their values read with every count
//! and offset checked against the file before anything is allocated.

use super::bytes::{ByteSource, Header};
use crate::error::LoadError;
use std::io::{Read, Seek};

/// More entries than this in one IFD is not a real image (classic TIFF cannot even say more).
const MAX_IFD_ENTRIES: u64 = 65_535;

/// One raw IFD entry.
#[derive(Clone, Copy, Debug)]
pub struct Entry {
    pub tag: u16,
    pub field_type: u16,
    pub count: u64,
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

/// Read the raw entries and the next-IFD offset of IFD number `index` at `offset`.
pub fn read_entries<R: Read + Seek>(
    src: &mut ByteSource<R>,
    h: Header,
    offset: u64,
    index: usize,
) -> Result<(Vec<Entry>, u64), LoadError> {
    let min_offset = if h.bigtiff { 16 } else { 8 };
    if offset < min_offset {
        return Err(LoadError::Malformed(format!(
            "IFD {index} at byte {offset} overlaps the header"
        )));
    }
    let what = format!("IFD {index}");
    let (count_len, entry_len, field_len) = if h.bigtiff { (8, 20, 8) } else { (2, 12, 4) };
    let mut cb = [0u8; 8];
    src.read_at(offset, &mut cb[..count_len], &what)?;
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
    src.read_at(offset + count_len as u64, &mut body, &what)?;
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

/// The entries of page `page`, with the file to read their values from.
pub struct Ifd<'a, R> {
    pub src: &'a mut ByteSource<R>,
    pub header: Header,
    pub entries: Vec<Entry>,
    /// The page's index, for messages.
    pub page: usize,
}

impl<R: Read + Seek> Ifd<'_, R> {
    /// The entry of `tag`, when present.
    pub fn find(&self, tag: u16) -> Option<Entry> {
        self.entries.iter().find(|e| e.tag == tag).copied()
    }

    /// The entry of `tag`, which the page must have (`name` names it in the error).
    pub fn required(&self, tag: u16, name: &str) -> Result<Entry, LoadError> {
        self.find(tag)
            .ok_or_else(|| LoadError::Malformed(format!("page {} has no {name} tag", self.page)))
    }

    /// The value bytes of `e`, when its type is known and its size at most `max_bytes`.
    pub fn value_bytes(&mut self, e: &Entry, max_bytes: u64) -> Result<Vec<u8>, LoadError> {
        let page = self.page;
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
    pub fn uints(&mut self, e: &Entry, max_count: u64) -> Result<Vec<u64>, LoadError> {
        let page = self.page;
        if e.count > max_count {
            return Err(LoadError::Malformed(format!(
                "page {page}: tag {} declares {} values, {max_count} expected at most",
                e.tag, e.count
            )));
        }
        let h = self.header;
        let size = type_size(e.field_type).unwrap_or(0);
        let bytes = self.value_bytes(e, max_count.saturating_mul(8))?;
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
    pub fn uint(&mut self, e: &Entry) -> Result<u64, LoadError> {
        let v = self.uints(e, 1)?;
        v.first().copied().ok_or_else(|| {
            LoadError::Malformed(format!("page {}: tag {} has no value", self.page, e.tag))
        })
    }

    /// The single unsigned value of `tag`, when the page has it.
    pub fn opt_uint(&mut self, tag: u16) -> Result<Option<u64>, LoadError> {
        self.find(tag).map(|e| self.uint(&e)).transpose()
    }

    /// The single unsigned value of the required `tag` (`name` names it in the error).
    pub fn required_uint(&mut self, tag: u16, name: &str) -> Result<u64, LoadError> {
        let e = self.required(tag, name)?;
        self.uint(&e)
    }

    /// A RATIONAL (or FLOAT/DOUBLE/integer) scalar; `None` when it is not a positive finite number.
    pub fn positive_real(&mut self, e: &Entry) -> Result<Option<f64>, LoadError> {
        if e.count == 0 {
            return Ok(None);
        }
        let h = self.header;
        let first = Entry { count: 1, ..*e };
        let v = match e.field_type {
            5 => {
                let b = self.value_bytes(&first, 8)?;
                let (num, den) = (h.u32(&b[0..4]), h.u32(&b[4..8]));
                (den != 0).then(|| f64::from(num) / f64::from(den))
            }
            10 => {
                let b = self.value_bytes(&first, 8)?;
                let (num, den) = (h.u32(&b[0..4]) as i32, h.u32(&b[4..8]) as i32);
                (den != 0).then(|| f64::from(num) / f64::from(den))
            }
            11 => {
                let b = self.value_bytes(&first, 4)?;
                Some(f64::from(f32::from_bits(h.u32(&b))))
            }
            12 => {
                let b = self.value_bytes(&first, 8)?;
                Some(f64::from_bits(h.u64(&b)))
            }
            _ => Some(self.uint(&first)? as f64),
        };
        Ok(v.filter(|x| x.is_finite() && *x > 0.0))
    }
}
