//! The TIFF reader: multi-page stacks, ImageJ hyperstacks, OME-TIFF, plain TIFF, BigTIFF, and
//! folders of single-plane TIFFs, loaded as one [`Volume`] (first time point, SPEC §1).
//!
//! Loading runs in three steps:
//! 1. **Walk** (`scan.rs`): read the header and the IFDs we need with our own parser, which
//!    checks every offset against the file length, detects IFD loops and refuses absurd counts
//!    before reading what they declare.
//! 2. **Plan**: from the first page's description (OME-XML, `ImageJ=`, or neither) decide the
//!    grid, the channels, the voxel size, and which sample of which page fills which
//!    (channel, z) plane. The whole decoded volume is checked against the memory budget here,
//!    before anything large is allocated.
//! 3. **Decode** (`decode.rs`): pages in parallel (rayon), each straight into its plane of
//!    the channel buffers (multi-sample pages through a scratch buffer) — uncompressed strips
//!    by positioned reads of our own, everything else by the `tiff` crate — reporting progress
//!    after each page and checking for cancellation between pages. The channel buffers are
//!    advised to take huge pages first ([`crate::hugepages`]).

pub(crate) mod decode;
pub(crate) mod scan;
pub(crate) mod units;

use super::{
    Channel, ChannelData, ChannelKind, FileFormat, LoadOptions, Progress, SampleType, SourceInfo,
    Volume, imagej, ome,
};
use crate::error::LoadError;
use rayon::prelude::*;
use scan::{ByteSource, Header, PageInfo, Walker};
use std::fs::File;
use std::io::BufReader;
use std::path::{Path, PathBuf};
use std::sync::Mutex;

/// Buffer size of the per-thread file readers (for the `tiff` crate's decoders). Small on
/// purpose: reads at least this long (the decompressors' own buffers) bypass it.
const READ_BUFFER_BYTES: usize = 8 << 10;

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
        return super::folder::load(path, options);
    }
    let (file, plan) = plan_file(path, options.memory_budget_bytes)?;
    execute(plan, &[file], options)
}

/// One opened TIFF file of a load.
#[derive(Clone, Debug)]
pub(crate) struct FileRef {
    pub path: PathBuf,
    pub len: u64,
    pub header: Header,
}

/// One page to decode and where its samples go.
#[derive(Clone, Debug)]
pub(crate) struct PlannedPage {
    /// Index into the load's files.
    pub file: usize,
    pub page: PageInfo,
    /// For each sample of the page, the (channel, z) plane it fills (`None`: not loaded).
    pub targets: Vec<Option<(usize, usize)>>,
}

/// What to load and how to describe it.
#[derive(Clone, Debug)]
pub(crate) struct Plan {
    pub dims: [usize; 3],
    pub channels: usize,
    pub sample_type: SampleType,
    pub pages: Vec<PlannedPage>,
    pub names: Vec<Option<String>>,
    pub voxel_size_um: Option<[f64; 3]>,
    pub unit: Option<String>,
    pub format: FileFormat,
    pub time_points: usize,
}

/// Open a file, walk the IFDs it needs and plan the load.
pub(crate) fn plan_file(path: &Path, budget_bytes: u64) -> Result<(FileRef, Plan), LoadError> {
    let file = File::open(path)?;
    let len = file.metadata()?.len();
    let mut src = ByteSource::new(BufReader::with_capacity(64 << 10, file), len);
    let header = scan::read_header(&mut src)?;
    let mut walker = Walker::new(&mut src, header, budget_bytes);
    let first = walker
        .next_page(true)?
        .ok_or_else(|| LoadError::Malformed("the file holds no image (no IFD)".to_owned()))?;
    let description = first.description.clone().unwrap_or_default();
    let file_name = path.file_name().and_then(|n| n.to_str());
    let plan = if ome::is_ome(&description) {
        let meta = ome::parse(&description, file_name)?;
        plan_ome(&mut walker, first, meta)?
    } else if imagej::is_imagej(&description) {
        plan_imagej(&mut walker, first, &imagej::parse(&description), len)?
    } else {
        plan_plain(&mut walker, first, budget_bytes)?
    };
    let file = FileRef {
        path: path.to_owned(),
        len,
        header,
    };
    Ok((file, plan))
}

/// The voxel size a plain TIFF states (SPEC §1): only resolution tags with ResolutionUnit
/// centimetre count, giving `sx = 10⁴/XResolution`, `sy = 10⁴/YResolution` µm. A plain TIFF has
/// no z step; z is taken equal to x (cubic voxels in the plane's unit).
pub(crate) fn plain_voxel_size_um(page: &PageInfo) -> Option<[f64; 3]> {
    if page.resolution_unit != 3 {
        return None;
    }
    let sx = 1e4 / page.x_resolution?;
    let sy = page.y_resolution.map_or(sx, |r| 1e4 / r);
    Some([sx, sy, sx])
}

/// Pages that must share the first page's geometry.
fn check_same(first: &PageInfo, page: &PageInfo) -> Result<(), LoadError> {
    if first.same_geometry(page) {
        Ok(())
    } else {
        Err(LoadError::Inconsistent(format!(
            "page {} is {}, page {} is {}",
            page.index,
            page.describe(),
            first.index,
            first.describe()
        )))
    }
}

/// Targets of a page whose samples are channels `c0·spp + s` at slice `z`.
fn sample_targets(spp: u16, c0: usize, z: usize) -> Vec<Option<(usize, usize)>> {
    (0..usize::from(spp))
        .map(|s| Some((c0 * usize::from(spp) + s, z)))
        .collect()
}

/// Plain TIFF: every full-resolution page is one z slice; samples are channels.
fn plan_plain<R: std::io::Read + std::io::Seek>(
    walker: &mut Walker<'_, R>,
    first: PageInfo,
    budget_bytes: u64,
) -> Result<Plan, LoadError> {
    let mut kept: Vec<PageInfo> = Vec::new();
    let mut first_reduced = None;
    let mut total: u64 = 0;
    let mut page = Some(first);
    while let Some(p) = page {
        // Reduced-resolution copies (thumbnails, previews) are not slices.
        if p.reduced {
            if first_reduced.is_none() {
                first_reduced = Some(p);
            }
        } else {
            if let Some(f) = kept.first() {
                check_same(f, &p)?;
            }
            total = total.saturating_add(p.decoded_bytes());
            if total > budget_bytes {
                return Err(LoadError::TooLarge {
                    needed_bytes: total,
                    budget_bytes,
                });
            }
            kept.push(p);
        }
        page = walker.next_page(false)?;
    }
    // A file of reduced-resolution pages only: its first page is the image.
    if kept.is_empty() {
        kept.extend(first_reduced);
    }
    let Some(f) = kept.first() else {
        return Err(LoadError::Malformed("the file holds no image".to_owned()));
    };
    let spp = f.samples;
    let sample_type = f.sample_type;
    let voxel_size_um = plain_voxel_size_um(f);
    let dims = [f.width as usize, f.height as usize, kept.len()];
    let unit = voxel_size_um.map(|_| "cm".to_owned());
    let pages = kept
        .into_iter()
        .enumerate()
        .map(|(z, page)| PlannedPage {
            file: 0,
            targets: sample_targets(spp, 0, z),
            page,
        })
        .collect();
    Ok(Plan {
        dims,
        channels: usize::from(spp),
        sample_type,
        pages,
        names: vec![None; usize::from(spp)],
        voxel_size_um,
        unit,
        format: FileFormat::Plain,
        time_points: 1,
    })
}

/// Walk pages until `pages` holds `count` of them (all IFDs, reduced ones included).
fn walk_to<R: std::io::Read + std::io::Seek>(
    walker: &mut Walker<'_, R>,
    pages: &mut Vec<PageInfo>,
    count: usize,
) -> Result<(), LoadError> {
    while pages.len() < count {
        match walker.next_page(false)? {
            Some(p) => pages.push(p),
            None => break,
        }
    }
    Ok(())
}

/// ImageJ hyperstack: page `c + C·(z + Z·t)` holds channel `c`, slice `z`, frame `t`.
fn plan_imagej<R: std::io::Read + std::io::Seek>(
    walker: &mut Walker<'_, R>,
    first: PageInfo,
    meta: &imagej::ImageJMeta,
    file_len: u64,
) -> Result<Plan, LoadError> {
    let (c_n, z_n) = (meta.channels, meta.slices);
    let needed = c_n
        .checked_mul(z_n)
        .filter(|&n| n <= scan::MAX_PAGES)
        .ok_or_else(|| {
            LoadError::Malformed(format!(
                "ImageJ description declares {c_n} channels × {z_n} slices"
            ))
        })?;
    let voxel_size_um = meta.voxel_size_um(first.x_resolution, first.y_resolution);
    let unit = voxel_size_um
        .and(meta.unit.as_deref())
        .map(units::display_unit);
    let mut pages = vec![first];
    walk_to(walker, &mut pages, needed)?;
    if pages.len() < needed {
        pages = contiguous_imagej_pages(&pages, needed, file_len).ok_or_else(|| {
            LoadError::Truncated(format!(
                "the ImageJ description declares {needed} planes for the first time point, the file has {} pages",
                pages.len()
            ))
        })?;
    }
    let spp = pages[0].samples;
    for p in &pages[1..] {
        check_same(&pages[0], p)?;
    }
    let f = &pages[0];
    let (dims, sample_type) = ([f.width as usize, f.height as usize, z_n], f.sample_type);
    let channels = c_n * usize::from(spp);
    let planned = pages
        .into_iter()
        .enumerate()
        .map(|(i, page)| PlannedPage {
            file: 0,
            targets: sample_targets(spp, i % c_n, i / c_n),
            page,
        })
        .collect();
    Ok(Plan {
        dims,
        channels,
        sample_type,
        pages: planned,
        names: vec![None; channels],
        voxel_size_um,
        unit,
        format: FileFormat::ImageJ,
        time_points: meta.frames,
    })
}

/// ImageJ writes files over 4 GiB with one IFD and all planes back to back after the first
/// plane's data. Rebuild the page list when the file is laid out like that.
fn contiguous_imagej_pages(
    pages: &[PageInfo],
    needed: usize,
    file_len: u64,
) -> Option<Vec<PageInfo>> {
    let [first] = pages else {
        return None;
    };
    let start = *first.chunk_offsets.first()?;
    let bytes = first.decoded_bytes();
    // One uncompressed plane stored in order without gaps.
    let mut at = start;
    for (&o, &n) in first.chunk_offsets.iter().zip(&first.chunk_bytes) {
        if o != at || first.compression != scan::Compression::None {
            return None;
        }
        at = o.checked_add(n)?;
    }
    if at - start != bytes || first.planar_separate {
        return None;
    }
    let end = start.checked_add(bytes.checked_mul(needed as u64)?)?;
    if end > file_len {
        return None;
    }
    Some(
        (0..needed)
            .map(|i| {
                let shift = bytes * i as u64;
                PageInfo {
                    index: i,
                    chunk_offsets: first.chunk_offsets.iter().map(|o| o + shift).collect(),
                    ..first.clone()
                }
            })
            .collect(),
    )
}

/// OME-TIFF: planes map to IFDs through `TiffData` in `DimensionOrder`.
fn plan_ome<R: std::io::Read + std::io::Seek>(
    walker: &mut Walker<'_, R>,
    first: PageInfo,
    mut meta: ome::OmeMeta,
) -> Result<Plan, LoadError> {
    // The pages' own samples decide how many OME channels one plane holds.
    let spp = first.samples;
    if !meta.size_c.is_multiple_of(usize::from(spp)) {
        return Err(LoadError::Inconsistent(format!(
            "OME-XML SizeC={} but the pages hold {spp} samples per pixel",
            meta.size_c
        )));
    }
    meta.channel_samples = vec![usize::from(spp)];
    let c_planes = meta.plane_channels();
    if (first.width as usize, first.height as usize) != (meta.size_x, meta.size_y) {
        return Err(LoadError::Inconsistent(format!(
            "OME-XML says {}×{} pixels, page 0 is {}",
            meta.size_x,
            meta.size_y,
            first.describe()
        )));
    }
    let hint = meta
        .plane_count()
        .saturating_add(meta.tiff_data.iter().map(|t| t.ifd).max().unwrap_or(0));
    let map = meta.plane_ifds(hint);
    // The IFD of each (c, z) plane of the first time point.
    let mut wanted = Vec::with_capacity(c_planes * meta.size_z);
    for z in 0..meta.size_z {
        for c in 0..c_planes {
            let ifd = map.get(meta.plane_index(z, c, 0)).copied().flatten();
            let ifd = ifd.ok_or_else(|| {
                LoadError::Malformed(format!(
                    "OME-XML TiffData gives no IFD for channel {c}, slice {z}"
                ))
            })?;
            wanted.push((c, z, ifd));
        }
    }
    let max_ifd = wanted.iter().map(|w| w.2).max().unwrap_or(0);
    if max_ifd >= scan::MAX_PAGES {
        return Err(LoadError::Malformed(format!("OME-XML names IFD {max_ifd}")));
    }
    let mut pages = vec![first];
    walk_to(walker, &mut pages, max_ifd + 1)?;
    if pages.len() <= max_ifd {
        return Err(LoadError::Truncated(format!(
            "OME-XML places a plane in IFD {max_ifd}, the file has {} pages",
            pages.len()
        )));
    }
    let mut planned = Vec::with_capacity(wanted.len());
    for (c, z, ifd) in wanted {
        let page = pages[ifd].clone();
        check_same(&pages[0], &page)?;
        planned.push(PlannedPage {
            file: 0,
            targets: sample_targets(spp, c, z),
            page,
        });
    }
    let channels = c_planes * usize::from(spp);
    let names = (0..channels)
        .map(|ch| {
            let name = meta
                .channel_names
                .get(ch / usize::from(spp))
                .cloned()
                .flatten()?;
            Some(if spp == 1 {
                name
            } else {
                format!("{name} [{}]", ch % usize::from(spp))
            })
        })
        .collect();
    let unit = meta.unit.as_deref().map(units::display_unit);
    Ok(Plan {
        dims: [meta.size_x, meta.size_y, meta.size_z],
        channels,
        sample_type: pages[0].sample_type,
        pages: planned,
        names,
        voxel_size_um: meta.voxel_size_um,
        unit,
        format: FileFormat::Ome,
        time_points: meta.size_t,
    })
}

/// Bytes the decoded volume of `plan` takes.
fn plan_bytes(plan: &Plan) -> u64 {
    let [nx, ny, nz] = plan.dims.map(|d| d as u64);
    nx.checked_mul(ny)
        .and_then(|v| v.checked_mul(nz))
        .and_then(|v| v.checked_mul(plan.channels as u64))
        .and_then(|v| v.checked_mul(plan.sample_type.bytes() as u64))
        .unwrap_or(u64::MAX)
}

/// Zeroed storage for `n` samples of `t`, lazily mapped by the allocator and advised to be
/// backed by huge pages (see [`crate::hugepages`]) before the decoder first writes to it.
fn alloc_channel(t: SampleType, n: usize) -> ChannelData {
    let mut data = match t {
        SampleType::U8 => ChannelData::U8(vec![0; n]),
        SampleType::U16 => ChannelData::U16(vec![0; n]),
        SampleType::U32 => ChannelData::U32(vec![0; n]),
        SampleType::I8 => ChannelData::I8(vec![0; n]),
        SampleType::I16 => ChannelData::I16(vec![0; n]),
        SampleType::I32 => ChannelData::I32(vec![0; n]),
        SampleType::F32 => ChannelData::F32(vec![0.0; n]),
        SampleType::F64 => ChannelData::F64(vec![0.0; n]),
    };
    crate::hugepages::advise(bytes_mut(&mut data));
    data
}

/// The samples of a channel as native-endian bytes.
fn bytes_mut(data: &mut ChannelData) -> &mut [u8] {
    match data {
        ChannelData::U8(v) => v.as_mut_slice(),
        ChannelData::U16(v) => bytemuck::cast_slice_mut(v.as_mut_slice()),
        ChannelData::U32(v) => bytemuck::cast_slice_mut(v.as_mut_slice()),
        ChannelData::I8(v) => bytemuck::cast_slice_mut(v.as_mut_slice()),
        ChannelData::I16(v) => bytemuck::cast_slice_mut(v.as_mut_slice()),
        ChannelData::I32(v) => bytemuck::cast_slice_mut(v.as_mut_slice()),
        ChannelData::F32(v) => bytemuck::cast_slice_mut(v.as_mut_slice()),
        ChannelData::F64(v) => bytemuck::cast_slice_mut(v.as_mut_slice()),
    }
}

/// A page to decode with the planes its samples fill.
struct Task<'a> {
    file: usize,
    page: PageInfo,
    outputs: Vec<Option<&'a mut [u8]>>,
}

/// Check the budget, allocate the channels and decode every planned page into them.
pub(crate) fn execute(
    plan: Plan,
    files: &[FileRef],
    options: &LoadOptions<'_>,
) -> Result<Volume, LoadError> {
    let needed = plan_bytes(&plan);
    if needed > options.memory_budget_bytes {
        return Err(LoadError::TooLarge {
            needed_bytes: needed,
            budget_bytes: options.memory_budget_bytes,
        });
    }
    let [nx, ny, nz] = plan.dims;
    if nx == 0 || ny == 0 || nz == 0 || plan.channels == 0 {
        return Err(LoadError::Malformed(format!(
            "empty volume ({nx}×{ny}×{nz}, {} channels)",
            plan.channels
        )));
    }
    let plane_len = nx * ny;
    let plane_bytes = plane_len * plan.sample_type.bytes();
    let mut data: Vec<ChannelData> = (0..plan.channels)
        .map(|_| alloc_channel(plan.sample_type, plane_len * nz))
        .collect();

    // One slot per (channel, z) plane; each page takes the slots its samples fill.
    let mut slots: Vec<Option<&mut [u8]>> = Vec::with_capacity(plan.channels * nz);
    for d in &mut data {
        slots.extend(bytes_mut(d).chunks_exact_mut(plane_bytes).map(Some));
    }
    let mut compressions: Vec<&'static str> = Vec::new();
    let mut tasks = Vec::with_capacity(plan.pages.len());
    for planned in plan.pages {
        let mut outputs = Vec::with_capacity(planned.targets.len());
        for target in &planned.targets {
            outputs.push(match *target {
                Some((c, z)) => {
                    let slot = slots.get_mut(c * nz + z).and_then(Option::take);
                    Some(slot.ok_or_else(|| {
                        LoadError::Malformed(format!(
                            "channel {c}, slice {z} is stored twice (again in page {})",
                            planned.page.index
                        ))
                    })?)
                }
                None => None,
            });
        }
        let name = planned.page.compression.name();
        if !compressions.contains(&name) {
            compressions.push(name);
        }
        tasks.push(Task {
            file: planned.file,
            page: planned.page,
            outputs,
        });
    }
    if let Some(missing) = slots.iter().position(Option::is_some) {
        return Err(LoadError::Malformed(format!(
            "no page holds channel {}, slice {}",
            missing / nz,
            missing % nz
        )));
    }
    drop(slots);

    // Decode in parallel; progress is reported in order under a lock.
    let planes_total: usize = tasks
        .iter()
        .map(|t| t.outputs.iter().flatten().count())
        .sum();
    let done = Mutex::new(0usize);
    tasks.into_par_iter().try_for_each_init(
        || (Vec::<Option<BufReader<File>>>::new(), Vec::<u8>::new()),
        |(readers, scratch), mut task| -> Result<(), LoadError> {
            if options.cancel.is_some_and(|c| c.is_cancelled()) {
                return Err(LoadError::Cancelled);
            }
            let file = files
                .get(task.file)
                .ok_or_else(|| LoadError::Malformed("page of an unknown file".to_owned()))?;
            if readers.len() <= task.file {
                readers.resize_with(task.file + 1, || None);
            }
            let reader = match &mut readers[task.file] {
                Some(r) => r,
                slot => slot.insert(BufReader::with_capacity(
                    READ_BUFFER_BYTES,
                    File::open(&file.path)?,
                )),
            };
            decode_task(reader, file, &mut task, scratch, plane_bytes)?;
            let planes = task.outputs.iter().flatten().count();
            if let Some(progress) = options.progress {
                let mut done = done
                    .lock()
                    .unwrap_or_else(std::sync::PoisonError::into_inner);
                *done += planes;
                progress(Progress {
                    planes_done: *done,
                    planes_total,
                });
            }
            Ok(())
        },
    )?;

    let channels = data
        .into_iter()
        .zip(plan.names)
        .map(|(data, name)| Channel {
            name,
            kind: ChannelKind::Grey,
            data,
        })
        .collect();
    let first = files.first();
    Ok(Volume {
        dims: plan.dims,
        voxel_size_um: plan.voxel_size_um,
        channels,
        source: SourceInfo {
            format: plan.format,
            compression: compressions.join(", "),
            time_points: plan.time_points.max(1),
            bigtiff: first.is_some_and(|f| f.header.bigtiff),
            big_endian: first.is_some_and(|f| f.header.big_endian),
            unit: plan.unit,
        },
    })
}

/// Decode one page into its output planes.
fn decode_task(
    reader: &mut BufReader<File>,
    file: &FileRef,
    task: &mut Task<'_>,
    scratch: &mut Vec<u8>,
    plane_bytes: usize,
) -> Result<(), LoadError> {
    let page = &task.page;
    let run = |out: &mut [u8], reader: &mut BufReader<File>| {
        if decode::is_raw(page) {
            return decode::read_raw_page(reader.get_ref(), file.header, page, out);
        }
        // The decoder is a third-party crate: a panic in it must not take the program down.
        std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| {
            decode::decode_page(reader, file.len, file.header, page, out)
        }))
        .unwrap_or_else(|_| {
            Err(LoadError::Malformed(format!(
                "page {}: the TIFF decoder failed on this data",
                page.index
            )))
        })
    };
    // One sample per pixel: decode straight into the plane.
    if let [Some(out)] = task.outputs.as_mut_slice() {
        return run(out, reader);
    }
    let spp = usize::from(page.samples);
    scratch.resize(plane_bytes * spp, 0);
    run(scratch, reader)?;
    let b = page.sample_type.bytes();
    for (s, out) in task.outputs.iter_mut().enumerate() {
        let Some(out) = out else { continue };
        if page.planar_separate {
            out.copy_from_slice(&scratch[s * plane_bytes..(s + 1) * plane_bytes]);
        } else {
            for (dst, px) in out.chunks_exact_mut(b).zip(scratch.chunks_exact(b * spp)) {
                dst.copy_from_slice(&px[s * b..(s + 1) * b]);
            }
        }
    }
    Ok(())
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
