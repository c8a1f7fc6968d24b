//! Step 3 of a load, the execution: check the plan against the memory budget, allocate the
//! channel buffers and decode every planned page into its planes, in parallel.

use super::decode;
use super::page::PageInfo;
use super::plan::{FileRef, Plan, PlannedPage};
use super::raw;
use crate::error::LoadError;
use crate::volume::stats::Scan;
use crate::volume::{
    Channel, ChannelData, ChannelKind, LoadOptions, Progress, SampleType, SourceInfo, Volume,
};
use rayon::prelude::*;
use std::fs::File;
use std::sync::Mutex;

/// Zeroed storage for `n` samples of `t` (made fallibly, so a failure is an error), lazily
/// mapped by the allocator and advised to be backed by huge pages (see [`crate::hugepages`])
/// before the decoder first writes to it.
fn alloc_channel(t: SampleType, n: usize) -> Result<ChannelData, LoadError> {
    use crate::memory::try_zeroed_vec as zeroed;
    let what = "a channel of the stack";
    let mut data = match t {
        SampleType::U8 => ChannelData::U8(zeroed(n, what)?),
        SampleType::U16 => ChannelData::U16(zeroed(n, what)?),
        SampleType::U32 => ChannelData::U32(zeroed(n, what)?),
        SampleType::I8 => ChannelData::I8(zeroed(n, what)?),
        SampleType::I16 => ChannelData::I16(zeroed(n, what)?),
        SampleType::I32 => ChannelData::I32(zeroed(n, what)?),
        SampleType::F32 => ChannelData::F32(zeroed(n, what)?),
        SampleType::F64 => ChannelData::F64(zeroed(n, what)?),
    };
    crate::hugepages::advise(bytes_mut(&mut data));
    Ok(data)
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
    /// The (channel, z) plane of each output.
    targets: Vec<Option<(usize, usize)>>,
}

/// Check the budget, allocate the channels and decode every planned page into them.
pub fn execute(
    plan: Plan,
    files: &[FileRef],
    options: &LoadOptions<'_>,
) -> Result<Volume, LoadError> {
    check_size(&plan, options.memory_budget_bytes)?;
    let [nx, ny, nz] = plan.dims;
    let plane_len = nx * ny;
    let plane_bytes = plane_len * plan.sample_type.bytes();
    let mut data: Vec<ChannelData> = (0..plan.channels)
        .map(|_| alloc_channel(plan.sample_type, plane_len * nz))
        .collect::<Result<_, _>>()?;
    let (tasks, compressions) = assign_planes(plan.pages, &mut data, plane_bytes, nz)?;
    let scan_slots = Mutex::new(vec![None; plan.channels * nz]);
    let scanning = Scanning {
        sample_type: plan.sample_type,
        row_len: nx,
        nz,
        slots: &scan_slots,
    };
    decode_all(tasks, files, options, plane_bytes, &scanning)?;
    let scans = merge_scans(
        scan_slots
            .into_inner()
            .unwrap_or_else(std::sync::PoisonError::into_inner),
        nz,
    );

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
            stored: plan.stored,
            scans,
        },
    })
}

/// The decoded volume fits the budget and is not empty.
fn check_size(plan: &Plan, budget_bytes: u64) -> Result<(), LoadError> {
    let needed = plan_bytes(plan);
    if needed > budget_bytes {
        return Err(LoadError::TooLarge {
            needed_bytes: needed,
            budget_bytes,
        });
    }
    let [nx, ny, nz] = plan.dims;
    if nx == 0 || ny == 0 || nz == 0 || plan.channels == 0 {
        return Err(LoadError::Malformed(format!(
            "empty volume ({nx}×{ny}×{nz}, {} channels)",
            plan.channels
        )));
    }
    Ok(())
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

/// Hand each planned page the (channel, z) planes of `data` its samples fill: every plane
/// exactly once. Also gives the compression schemes met, in order.
fn assign_planes<'a>(
    pages: Vec<PlannedPage>,
    data: &'a mut [ChannelData],
    plane_bytes: usize,
    nz: usize,
) -> Result<(Vec<Task<'a>>, Vec<&'static str>), LoadError> {
    // One slot per (channel, z) plane; each page takes the slots its samples fill.
    let mut slots: Vec<Option<&mut [u8]>> = Vec::with_capacity(data.len() * nz);
    for d in data {
        slots.extend(bytes_mut(d).chunks_exact_mut(plane_bytes).map(Some));
    }
    let mut compressions: Vec<&'static str> = Vec::new();
    let mut tasks = Vec::with_capacity(pages.len());
    for planned in pages {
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
            targets: planned.targets,
        });
    }
    if let Some(missing) = slots.iter().position(Option::is_some) {
        return Err(LoadError::Malformed(format!(
            "no page holds channel {}, slice {}",
            missing / nz,
            missing % nz
        )));
    }
    Ok((tasks, compressions))
}

/// Where the scans of decoded planes go (statistics and label counts made while each plane
/// is still in cache; see [`Scan`]).
struct Scanning<'a> {
    sample_type: SampleType,
    row_len: usize,
    nz: usize,
    /// One per (channel, z) plane, at `c · nz + z`.
    slots: &'a Mutex<Vec<Option<Scan>>>,
}

impl Scanning<'_> {
    /// Scan the planes `task` filled.
    fn scan(&self, task: &Task<'_>) {
        for (target, out) in task.targets.iter().zip(&task.outputs) {
            let (Some((c, z)), Some(out)) = (target, out) else {
                continue;
            };
            let scan = Scan::of_bytes(self.sample_type, out, self.row_len);
            let mut slots = self
                .slots
                .lock()
                .unwrap_or_else(std::sync::PoisonError::into_inner);
            if let Some(slot) = slots.get_mut(c * self.nz + z) {
                *slot = scan;
            }
        }
    }
}

/// One scan per channel, its planes merged in z order; none when a plane has no scan.
fn merge_scans(slots: Vec<Option<Scan>>, nz: usize) -> Vec<Scan> {
    let mut out = Vec::new();
    for planes in slots.chunks(nz.max(1)) {
        let Some(merged) = planes
            .iter()
            .copied()
            .collect::<Option<Vec<Scan>>>()
            .and_then(|p| p.into_iter().reduce(Scan::merge))
        else {
            return Vec::new();
        };
        out.push(merged);
    }
    out
}

/// Decode the tasks in parallel, each thread with its own file readers, and scan each plane
/// right after; progress is reported in order under a lock, cancellation checked before each
/// page.
fn decode_all(
    tasks: Vec<Task<'_>>,
    files: &[FileRef],
    options: &LoadOptions<'_>,
    plane_bytes: usize,
    scanning: &Scanning<'_>,
) -> Result<(), LoadError> {
    let planes_total: usize = tasks
        .iter()
        .map(|t| t.outputs.iter().flatten().count())
        .sum();
    let done = Mutex::new(0usize);
    tasks.into_par_iter().try_for_each_init(
        || {
            (
                Vec::<Option<File>>::new(),
                (decode::Buffers::default(), Vec::<u8>::new()),
            )
        },
        |(readers, bufs), mut task| -> Result<(), LoadError> {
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
                slot => slot.insert(File::open(&file.path)?),
            };
            decode_task(reader, file, &mut task, bufs, plane_bytes)?;
            scanning.scan(&task);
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
    )
}

/// Decode one page into its output planes.
fn decode_task(
    file: &File,
    file_ref: &FileRef,
    task: &mut Task<'_>,
    bufs: &mut (decode::Buffers, Vec<u8>),
    plane_bytes: usize,
) -> Result<(), LoadError> {
    let page = &task.page;
    let (buffers, scratch) = bufs;
    let mut run = |out: &mut [u8]| {
        if raw::is_raw(page) {
            return raw::read_raw_page(file, file_ref.header, page, out);
        }
        // The codecs are third-party crates: a panic in one must not take the program down.
        std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| {
            decode::decode_page(file, file_ref.header, page, out, buffers)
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
        return run(out);
    }
    let spp = usize::from(page.samples);
    crate::memory::try_resize(scratch, plane_bytes * spp, "a page buffer")?;
    run(scratch)?;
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
