//! The TIFF reader: multi-page stacks, ImageJ hyperstacks, OME-TIFF, plain TIFF, BigTIFF, and
//! folders of single-plane TIFFs, loaded as one [`Volume`] (first time point, SPEC §1).
//!
//! Loading runs in three steps, each in its own files (each file uses only the ones listed
//! before it):
//! 1. **Walk**: `bytes.rs` (the byte source and the header), `ifd.rs` (one IFD's raw entries
//!    and their values), `coding.rs` (compressions, sample formats, what each codec can
//!    decode and expand to), `page.rs` (the entries turned into a checked [`page::PageInfo`]),
//!    `scan.rs` (the IFD chain). Our own parser checks every offset against the file length,
//!    detects IFD loops and refuses absurd counts before reading what they declare.
//! 2. **Plan**: `plan.rs`, with `units.rs`, `imagej.rs` and `ome.rs` for the descriptions.
//!    From the first page's description (OME-XML, `ImageJ=`, or neither) decide the grid, the
//!    channels, the voxel size, and which sample of which page fills which (channel, z) plane.
//! 3. **Execute**: `execute.rs`, decoding with `raw.rs` and `decode.rs` (which uses
//!    `codec.rs` to decompress and `samples.rs` to unpack). The whole decoded
//!    volume is checked against the memory budget before anything large is allocated; then
//!    pages are decoded in parallel (rayon), each straight into its plane of the channel
//!    buffers (multi-sample pages through a scratch buffer) — uncompressed strips by
//!    positioned reads of our own (`raw.rs`), everything else by the `tiff` crate
//!    (`decode.rs`) — reporting progress after each page and checking for cancellation
//!    between pages. The channel buffers are advised to take huge pages first
//!    ([`crate::hugepages`]).
//!
//! `folder.rs` plans a folder of single-plane files with `plan.rs` and runs it with
//! `execute.rs`; this file only chooses between a file and a folder.

mod bytes;
mod codec;
mod coding;
mod decode;
mod execute;
pub mod folder;
mod ifd;
pub mod imagej;
pub mod ome;
mod page;
mod plan;
mod raw;
mod samples;
mod scan;
pub mod units;

use crate::error::LoadError;
use crate::volume::{LoadOptions, Volume};
use std::path::Path;

impl Default for LoadOptions<'_> {
    /// The program's memory budget ([`crate::memory::budget`]), no progress callback, no
    /// cancellation.
    fn default() -> Self {
        Self {
            memory_budget_bytes: crate::memory::budget().bytes,
            progress: None,
            cancel: None,
        }
    }
}

/// Load a TIFF file or a folder of single-plane TIFFs.
pub fn load(path: &Path, options: &LoadOptions<'_>) -> Result<Volume, LoadError> {
    if path.is_dir() {
        return folder::load(path, options);
    }
    let (file, plan) = plan::plan_file(path, options.memory_budget_bytes)?;
    execute::execute(plan, &[file], options)
}
