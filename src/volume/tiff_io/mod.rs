//! The TIFF reader: multi-page stacks, ImageJ hyperstacks, OME-TIFF, plain TIFF, BigTIFF, and
//! folders of single-plane TIFFs, loaded as one [`Volume`] (first time point, SPEC §1).
//!
//! Loading runs in three steps, each in its own files (each file uses only the ones listed
//! before it):
//! 1. **Walk**: `bytes.rs` (the byte source and the header), `ifd.rs` (one IFD's raw entries
//!    and their values), `page.rs` (the entries turned into a checked [`page::PageInfo`]),
//!    `scan.rs` (the IFD chain). Our own parser checks every offset against the file length,
//!    detects IFD loops and refuses absurd counts before reading what they declare.
//! 2. **Plan**: `plan.rs`, with `units.rs`, `imagej.rs` and `ome.rs` for the descriptions.
//!    From the first page's description (OME-XML, `ImageJ=`, or neither) decide the grid, the
//!    channels, the voxel size, and which sample of which page fills which (channel, z) plane.
//! 3. **Execute**: `execute.rs`, decoding with `raw.rs` and `decode.rs`. The whole decoded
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

/// Fallback memory budget when the machine's memory cannot be read: 4 GiB.
const FALLBACK_BUDGET_BYTES: u64 = 4 << 30;

/// The default memory budget for a decoded volume: half of the memory the kernel reports as
/// available (`MemAvailable` in `/proc/meminfo`), or 4 GiB where that cannot be read.
pub fn default_memory_budget() -> u64 {
    std::fs::read_to_string("/proc/meminfo")
        .ok()
        .and_then(|s| mem_available_bytes(&s))
        .map_or(FALLBACK_BUDGET_BYTES, |b| b / 2)
}

/// `MemAvailable` of a `/proc/meminfo` text, in bytes.
fn mem_available_bytes(meminfo: &str) -> Option<u64> {
    let line = meminfo.lines().find(|l| l.starts_with("MemAvailable:"))?;
    let kib: u64 = line.split_whitespace().nth(1)?.parse().ok()?;
    kib.checked_mul(1024).filter(|&b| b > 0)
}

impl Default for LoadOptions<'_> {
    /// The default budget ([`default_memory_budget`]), no progress callback, no cancellation.
    fn default() -> Self {
        Self {
            memory_budget_bytes: default_memory_budget(),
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

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn meminfo_parsing() {
        let s = "MemTotal:       24000000 kB\nMemFree:  100 kB\nMemAvailable:   16000000 kB\n";
        assert_eq!(mem_available_bytes(s), Some(16_000_000 * 1024));
        assert_eq!(mem_available_bytes("MemTotal: 5 kB\n"), None);
        assert!(default_memory_budget() > 0);
    }
}
