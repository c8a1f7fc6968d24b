//! The volume model: C channels on one voxel grid, with the stored sample type kept.
//!
//! Layout: each channel is stored planar in its own typed vector, x fastest, then y, then z
//! (the order TIFF pages and rows arrive in). The renderer does not sample these vectors
//! directly: it builds its own interleaved, windowed `f32` grid (see `crate::render`), so that
//! all materials at one voxel sit in one cache line.

pub mod grid;
pub mod stats;
pub mod tiff_io;

use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};

/// The sample type a channel was stored with in its file (SPEC §6 `dtype`).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum SampleType {
    U8,
    U16,
    U32,
    I8,
    I16,
    I32,
    F32,
    F64,
}

impl SampleType {
    /// The name `sfpview info --json` prints (`"uint16"`, `"float32"`, …).
    pub fn name(self) -> &'static str {
        match self {
            Self::U8 => "uint8",
            Self::U16 => "uint16",
            Self::U32 => "uint32",
            Self::I8 => "int8",
            Self::I16 => "int16",
            Self::I32 => "int32",
            Self::F32 => "float32",
            Self::F64 => "float64",
        }
    }

    /// Bytes per stored sample.
    pub fn bytes(self) -> usize {
        match self {
            Self::U8 | Self::I8 => 1,
            Self::U16 | Self::I16 => 2,
            Self::U32 | Self::I32 | Self::F32 => 4,
            Self::F64 => 8,
        }
    }

    /// Integer types may hold labels; floats never do.
    pub fn is_integer(self) -> bool {
        !matches!(self, Self::F32 | Self::F64)
    }
}

/// One channel's raw samples, planar, x fastest then y then z.
#[derive(Clone, Debug, PartialEq)]
pub enum ChannelData {
    U8(Vec<u8>),
    U16(Vec<u16>),
    U32(Vec<u32>),
    I8(Vec<i8>),
    I16(Vec<i16>),
    I32(Vec<i32>),
    F32(Vec<f32>),
    F64(Vec<f64>),
}

/// `$each!(v)` with `v` bound to the samples of `$data` (a [`ChannelData`]) as a slice of
/// their stored type: one arm per type, each compiled for its own.
macro_rules! with_samples {
    ($data:expr, $each:ident) => {
        match $data {
            ChannelData::U8(v) => $each!(v),
            ChannelData::U16(v) => $each!(v),
            ChannelData::U32(v) => $each!(v),
            ChannelData::I8(v) => $each!(v),
            ChannelData::I16(v) => $each!(v),
            ChannelData::I32(v) => $each!(v),
            ChannelData::F32(v) => $each!(v),
            ChannelData::F64(v) => $each!(v),
        }
    };
}

impl ChannelData {
    /// The stored sample type.
    pub fn sample_type(&self) -> SampleType {
        match self {
            Self::U8(_) => SampleType::U8,
            Self::U16(_) => SampleType::U16,
            Self::U32(_) => SampleType::U32,
            Self::I8(_) => SampleType::I8,
            Self::I16(_) => SampleType::I16,
            Self::I32(_) => SampleType::I32,
            Self::F32(_) => SampleType::F32,
            Self::F64(_) => SampleType::F64,
        }
    }

    /// Number of samples.
    pub fn len(&self) -> usize {
        match self {
            Self::U8(v) => v.len(),
            Self::U16(v) => v.len(),
            Self::U32(v) => v.len(),
            Self::I8(v) => v.len(),
            Self::I16(v) => v.len(),
            Self::I32(v) => v.len(),
            Self::F32(v) => v.len(),
            Self::F64(v) => v.len(),
        }
    }

    /// True when there are no samples.
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// Sample `index` as `f64` (exact for every stored type but u64-sized ones, which we have none of).
    #[inline]
    pub fn get_f64(&self, index: usize) -> f64 {
        match self {
            Self::U8(v) => f64::from(v[index]),
            Self::U16(v) => f64::from(v[index]),
            Self::U32(v) => f64::from(v[index]),
            Self::I8(v) => f64::from(v[index]),
            Self::I16(v) => f64::from(v[index]),
            Self::I32(v) => f64::from(v[index]),
            Self::F32(v) => f64::from(v[index]),
            Self::F64(v) => v[index],
        }
    }

    /// Calls `f(index, value)` for every sample, converted to `f64`, without a per-sample match.
    pub fn for_each_f64(&self, f: impl FnMut(usize, f64)) {
        self.for_each_f64_in(0..self.len(), f);
    }

    /// The samples `start..start + out.len()` through a window: `out[i] = clamp((v − lo)·scale,
    /// 0, 1)` in `f64`, a NaN (raw or from the window) as 0 (SPEC §2: NaN reads as `lo`). A
    /// range past the channel leaves `out` as it is.
    pub fn window_into(&self, start: usize, lo: f64, scale: f64, out: &mut [f64]) {
        macro_rules! each {
            ($v:expr) => {
                if let Some(part) = $v.get(start..start + out.len()) {
                    for (o, &x) in out.iter_mut().zip(part) {
                        // `clamp` keeps NaN, which the select then reads as 0.
                        let r = ((f64::from(x) - lo) * scale).clamp(0.0, 1.0);
                        *o = if r.is_nan() { 0.0 } else { r };
                    }
                }
            };
        }
        with_samples!(self, each)
    }

    /// [`Self::for_each_f64`] over the samples `range` only (indices stay absolute): for
    /// callers that split a channel into chunks to work on in parallel.
    pub fn for_each_f64_in(&self, range: std::ops::Range<usize>, mut f: impl FnMut(usize, f64)) {
        let start = range.start;
        macro_rules! each {
            ($v:expr) => {
                if let Some(part) = $v.get(range) {
                    for (i, &x) in part.iter().enumerate() {
                        f(start + i, f64::from(x));
                    }
                }
            };
        }
        with_samples!(self, each)
    }
}

/// Whether a channel's values are densities or material names (SPEC §1).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum ChannelKind {
    /// The value is a density, sampled with the chosen interpolation.
    Grey,
    /// The value names a material, sampled nearest-neighbour; 0 is empty.
    Label,
}

/// One channel of a volume.
#[derive(Clone, Debug)]
pub struct Channel {
    /// The channel's name, when the file gives one (OME-XML `Channel Name`).
    pub name: Option<String>,
    /// Grey-value or label; the reader proposes, the user decides.
    pub kind: ChannelKind,
    /// The raw samples.
    pub data: ChannelData,
}

/// The file format a volume was recognised as.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum FileFormat {
    ImageJ,
    Ome,
    Plain,
    /// A folder of single-plane TIFFs.
    Folder,
    /// Built in code (the bundled sample, tests).
    Generated,
}

impl FileFormat {
    /// Human-readable name for `sfpview info`.
    pub fn name(self) -> &'static str {
        match self {
            Self::ImageJ => "ImageJ hyperstack",
            Self::Ome => "OME-TIFF",
            Self::Plain => "plain TIFF",
            Self::Folder => "folder of single-plane TIFFs",
            Self::Generated => "generated",
        }
    }
}

/// Where a volume came from and what the reader noticed on the way.
#[derive(Clone, Debug)]
pub struct SourceInfo {
    /// The format recognised.
    pub format: FileFormat,
    /// Compression scheme(s) met, e.g. `"none"`, `"LZW"`, `"Deflate"`.
    pub compression: String,
    /// Total time points in the file; the first is loaded unless the load options ask for
    /// another (SPEC §1; the window's time slider).
    pub time_points: usize,
    /// The time point loaded, 0-based (below `time_points`).
    pub time_point: usize,
    /// BigTIFF container.
    pub bigtiff: bool,
    /// Big-endian (`MM`) byte order.
    pub big_endian: bool,
    /// Unit string as written in the file, when one was given (for display).
    pub unit: Option<String>,
    /// How the file stored the samples, where that says more than the sample type.
    pub stored: StoredSamples,
    /// One scan per channel made while reading (statistics and the label test's neighbour
    /// counts, see [`stats::Scan`]); empty when the volume was not read that way.
    pub scans: Vec<stats::Scan>,
}

/// How a file stored its samples, where that says more than the volume's sample type. The
/// values are always the stored ones (SPEC §6: statistics over the raw stored values).
#[derive(Clone, Debug, Default, PartialEq)]
pub struct StoredSamples {
    /// Bits per stored sample when they differ from the sample type's: 12 for a 12-bit
    /// camera's `uint16` channel, 1 for a bilevel mask's `uint8`, 16 for float16 in `float32`.
    pub bits: Option<u16>,
    /// PhotometricInterpretation MinIsWhite: the file means 0 as white (kept as stored).
    pub min_is_white: bool,
    /// A palette (colour-map) page: value `i` is an index whose colour is `palette[i]`
    /// (RGB, each 0..=1).
    pub palette: Option<Vec<[f64; 3]>>,
}

impl StoredSamples {
    /// The file marks the values as labels: palette indices, or a bilevel (0/1) mask.
    pub fn offers_labels(&self) -> bool {
        self.palette.is_some() || self.bits == Some(1)
    }

    /// The file's colour for label `value` (a palette page's), when it gives one.
    pub fn label_color(&self, value: i64) -> Option<[f64; 3]> {
        let palette = self.palette.as_ref()?;
        palette.get(usize::try_from(value).ok()?).copied()
    }
}

impl SourceInfo {
    /// The source description of a volume built in code.
    pub fn generated() -> Self {
        Self {
            format: FileFormat::Generated,
            compression: "none".to_owned(),
            time_points: 1,
            time_point: 0,
            bigtiff: false,
            big_endian: false,
            unit: None,
            stored: StoredSamples::default(),
            scans: Vec::new(),
        }
    }
}

/// A multi-channel volume on one grid (SPEC §1).
#[derive(Clone, Debug)]
pub struct Volume {
    /// `[nx, ny, nz]` voxels.
    pub dims: [usize; 3],
    /// `(sx, sy, sz)` in µm, or `None` when the file states no voxel size.
    pub voxel_size_um: Option<[f64; 3]>,
    /// The channels, in file order; all share `dims` and one sample type.
    pub channels: Vec<Channel>,
    /// Where the volume came from.
    pub source: SourceInfo,
}

impl Volume {
    /// Voxel size used for geometry: the stated one, or `(1, 1, 1)` ("pixels") when unknown.
    pub fn spacing_um(&self) -> [f64; 3] {
        self.voxel_size_um.unwrap_or([1.0, 1.0, 1.0])
    }

    /// Physical extent of the box, `[nx·sx, ny·sy, nz·sz]` µm.
    pub fn extent_um(&self) -> [f64; 3] {
        let s = self.spacing_um();
        [
            self.dims[0] as f64 * s[0],
            self.dims[1] as f64 * s[1],
            self.dims[2] as f64 * s[2],
        ]
    }

    /// Voxel count `nx·ny·nz`.
    pub fn voxel_count(&self) -> usize {
        self.dims[0] * self.dims[1] * self.dims[2]
    }

    /// Linear index of voxel `(i, j, k)` in every channel's data.
    #[inline]
    pub fn index(&self, i: usize, j: usize, k: usize) -> usize {
        debug_assert!(i < self.dims[0] && j < self.dims[1] && k < self.dims[2]);
        (k * self.dims[1] + j) * self.dims[0] + i
    }

    /// The stored sample type (all channels share it).
    pub fn sample_type(&self) -> SampleType {
        self.channels
            .first()
            .map_or(SampleType::U8, |c| c.data.sample_type())
    }
}

/// Loading progress, reported as planes done of total.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Progress {
    pub planes_done: usize,
    pub planes_total: usize,
}

/// A flag another thread may raise to stop a load; the loader checks it between planes.
#[derive(Clone, Debug, Default)]
pub struct CancelToken(Arc<AtomicBool>);

impl CancelToken {
    /// A token that is not cancelled.
    pub fn new() -> Self {
        Self::default()
    }

    /// Ask the load to stop.
    pub fn cancel(&self) {
        self.0.store(true, Ordering::Relaxed);
    }

    /// Has `cancel` been called?
    pub fn is_cancelled(&self) -> bool {
        self.0.load(Ordering::Relaxed)
    }

    /// Lower the flag again (a worker reusing one token for its successive builds).
    pub fn reset(&self) {
        self.0.store(false, Ordering::Relaxed);
    }
}

/// How to load: a memory budget, the time point, progress reporting and cancellation.
pub struct LoadOptions<'a> {
    /// Refuse (before allocating) any volume whose decoded size exceeds this many bytes.
    pub memory_budget_bytes: u64,
    /// The time point to load, 0-based (0: the first, as SPEC §1 loads; beyond the file's
    /// time points: [`crate::error::LoadError::NoTimePoint`]).
    pub time_point: usize,
    /// Called after each plane with planes done of total.
    pub progress: Option<&'a (dyn Fn(Progress) + Sync)>,
    /// Checked between planes; a raised flag ends the load with `LoadError::Cancelled`.
    pub cancel: Option<&'a CancelToken>,
}

/// Load a TIFF file, or a folder of single-plane TIFFs, as one volume (the options' time
/// point, the first by default).
pub fn load(
    path: &std::path::Path,
    options: &LoadOptions<'_>,
) -> Result<Volume, crate::error::LoadError> {
    tiff_io::load(path, options)
}
