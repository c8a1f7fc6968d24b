//! Step 2 of a load, the plan: from the first page's description (OME-XML, `ImageJ=`, or
//! neither) decide the grid, the channels, the voxel size, and which sample of which page fills
//! which (channel, z) plane.

use super::bytes::{self, ByteSource, Header};
use super::coding::{Compression, photometric};
use super::page::PageInfo;
use super::scan::{self, Walker};
use super::{imagej, ome, units};
use crate::error::LoadError;
use crate::volume::{FileFormat, SampleType, StoredSamples};
use std::fs::File;
use std::io::BufReader;
use std::path::{Path, PathBuf};

/// One opened TIFF file of a load.
#[derive(Clone, Debug)]
pub struct FileRef {
    pub path: PathBuf,
    pub header: Header,
}

/// One page to decode and where its samples go.
#[derive(Clone, Debug)]
pub struct PlannedPage {
    /// Index into the load's files.
    pub file: usize,
    pub page: PageInfo,
    /// For each sample of the page, the (channel, z) plane it fills (`None`: not loaded).
    pub targets: Vec<Option<(usize, usize)>>,
}

/// What to load and how to describe it.
#[derive(Clone, Debug)]
pub struct Plan {
    pub dims: [usize; 3],
    pub channels: usize,
    pub sample_type: SampleType,
    pub pages: Vec<PlannedPage>,
    pub names: Vec<Option<String>>,
    pub voxel_size_um: Option<[f64; 3]>,
    pub unit: Option<String>,
    pub format: FileFormat,
    pub time_points: usize,
    /// How the first page stores its samples.
    pub stored: StoredSamples,
}

/// What `page` says of its stored samples beyond their type.
fn stored_samples(page: &PageInfo) -> StoredSamples {
    let bits = (usize::from(page.bits) != 8 * page.sample_type.bytes()).then_some(page.bits);
    let palette = page.colormap.as_ref().map(|map| {
        let n = map.len() / 3;
        (0..n)
            .map(|i| [map[i], map[n + i], map[2 * n + i]].map(|v| f64::from(v) / 65535.0))
            .collect()
    });
    StoredSamples {
        bits,
        min_is_white: page.photometric == photometric::MIN_IS_WHITE,
        palette,
    }
}

/// Open a file, walk the IFDs it needs and plan the load.
pub fn plan_file(path: &Path, budget_bytes: u64) -> Result<(FileRef, Plan), LoadError> {
    let file = File::open(path)?;
    let len = file.metadata()?.len();
    let mut src = ByteSource::new(BufReader::with_capacity(64 << 10, file), len);
    let header = bytes::read_header(&mut src)?;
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
        header,
    };
    Ok((file, plan))
}

/// The voxel size a plain TIFF states (SPEC §1): only resolution tags with ResolutionUnit
/// centimetre count, giving `sx = 10⁴/XResolution`, `sy = 10⁴/YResolution` µm. A plain TIFF has
/// no z step; z is taken equal to x (cubic voxels in the plane's unit).
pub fn plain_voxel_size_um(page: &PageInfo) -> Option<[f64; 3]> {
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
            let sub_ifds = p.sub_ifds.clone();
            kept.push(p);
            // SubIFDs of the page's geometry are slices too, after it (as tifffile reads
            // them); others (pyramid levels, thumbnails) and broken ones are passed over.
            for offset in sub_ifds {
                if let Ok(Some(sub)) = walker.page_at(offset)
                    && !sub.reduced
                    && kept[0].same_geometry(&sub)
                {
                    total = total.saturating_add(sub.decoded_bytes());
                    if total > budget_bytes {
                        return Err(LoadError::TooLarge {
                            needed_bytes: total,
                            budget_bytes,
                        });
                    }
                    kept.push(sub);
                }
            }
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
    let stored = stored_samples(f);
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
        stored,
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
    let stored = stored_samples(&pages[0]);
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
        stored,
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
        if o != at || first.compression != Compression::None {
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
    let stored = stored_samples(&first);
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
        stored,
    })
}
