//! The walk over a file's IFD chain: page by page, without decoding a pixel, refusing loops
//! and absurd page counts; each IFD is read by `ifd.rs` and checked by `page.rs`.

use super::bytes::{ByteSource, Header};
use super::ifd::{self, Ifd};
use super::page::{self, PageInfo};
use crate::error::LoadError;
use std::collections::HashSet;
use std::io::{Read, Seek};

/// More pages than this in one file is refused (each page needs its own IFD in the file).
pub const MAX_PAGES: usize = 1 << 24;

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
        let (page, next) = self.read_page(offset, index, want_description)?;
        self.next = next;
        self.pages += 1;
        Ok(Some(page))
    }

    /// Read the IFD at `offset` outside the chain (a SubIFD), without its own chain; `None`
    /// when it was read before (a loop).
    pub fn page_at(&mut self, offset: u64) -> Result<Option<PageInfo>, LoadError> {
        let index = self.pages;
        if index >= MAX_PAGES || !self.seen.insert(offset) {
            return Ok(None);
        }
        let (page, _) = self.read_page(offset, index, false)?;
        self.pages += 1;
        Ok(Some(page))
    }

    /// Read and check IFD number `index` at `offset`; also gives the next IFD's offset.
    fn read_page(
        &mut self,
        offset: u64,
        index: usize,
        want_description: bool,
    ) -> Result<(PageInfo, u64), LoadError> {
        let (entries, next) = ifd::read_entries(self.src, self.header, offset, index)?;
        let mut ifd = Ifd {
            src: self.src,
            header: self.header,
            entries,
            page: index,
        };
        let page = page::interpret(&mut ifd, self.budget_bytes, want_description)?;
        Ok((page, next))
    }
}
