//! The density grid: every visible material's density, sampled with the one convention of
//! `volume::grid`, read from the raw values as they are needed.
//!
//! * Grey channels: the volume's own raw values (no copy for `u8`, `u16` and `f32`; other
//!   types are converted once, see [`RawKind`]), interpolated and then windowed, SPEC §2:
//!   `ρ = clamp((v − lo)/(hi − lo), 0, 1)`, a NaN raw value counting as `lo`. A window edit
//!   changes two numbers, not the grid.
//! * The label channel: one compact material index per voxel (nearest neighbour).
//! * The probe: a sparse block of geometry densities (SPEC §3.6), 0 outside it.
//!
//! Invisible materials are not stored at all: they cost nothing.

use super::view_cells::{self, ViewCells};
use super::{IndexBox, VolumeBox};
use crate::error::RenderError;
use crate::memory::{MemoryError, try_collect, try_filled, try_zeroed_vec};
use crate::scene::material::{MaterialList, MaterialSource, label_of};
use crate::scene::{Probe, Scene};
use crate::volume::{ChannelData, Volume, grid};
use std::sync::Arc;

/// The sample spacing of back sampling and of the reference (SPEC §5): `0.1·min(sx, sy, sz)`
/// µm.
pub fn reference_step_um(spacing_um: [f64; 3]) -> f64 {
    0.1 * spacing_um[0].min(spacing_um[1]).min(spacing_um[2])
}

/// The probe's geometry channel as a sparse block (SPEC §3.6): `density` holds the voxels of
/// `bounds`, x fastest; every voxel outside it has density 0.
#[derive(Clone, Debug, PartialEq)]
pub struct ProbeBlock {
    /// The voxels the block covers.
    pub bounds: IndexBox,
    /// One density in `[0, 1]` per voxel of `bounds`, x fastest, then y, then z.
    pub density: Vec<f32>,
}

impl ProbeBlock {
    /// SPEC §3.6 scan conversion (done by [`crate::probe::scan_convert`]), as the renderer's
    /// sparse block.
    pub fn scan_convert(probe: &Probe, dims: [usize; 3], spacing_um: [f64; 3]) -> Self {
        let block = crate::probe::scan_convert(probe, dims, spacing_um);
        Self {
            bounds: IndexBox::new(block.lo, block.hi),
            density: block.density,
        }
    }

    /// The density of voxel `(i, j, k)`: the block's value, or 0 outside it.
    #[inline]
    pub fn get(&self, i: usize, j: usize, k: usize) -> f32 {
        let IndexBox { lo, hi } = self.bounds;
        if i < lo[0] || j < lo[1] || k < lo[2] || i >= hi[0] || j >= hi[1] || k >= hi[2] {
            return 0.0;
        }
        let nx = hi[0] - lo[0];
        let ny = hi[1] - lo[1];
        let idx = ((k - lo[2]) * ny + (j - lo[1])) * nx + (i - lo[0]);
        debug_assert!(idx < self.density.len());
        self.density.get(idx).copied().unwrap_or(0.0)
    }
}

/// The densities of all stored (visible) materials at one point.
#[derive(Clone, Debug, Default)]
pub struct DensitySample {
    /// `ρ` of each stored grey slot, clamped to `[0, 1]`.
    pub grey: Vec<f64>,
    /// The label material at the point (density 1), if any.
    pub label: Option<usize>,
    /// The probe's density.
    pub probe: f64,
}

impl DensitySample {
    /// A sample buffer for `grid`.
    pub fn for_grid(grid: &DensityGrid) -> Self {
        Self {
            grey: vec![0.0; grid.grey_materials.len()],
            label: None,
            probe: 0.0,
        }
    }

    /// Calls `f(k, ρ_k)` for every material `k` with non-zero density.
    #[inline]
    pub fn for_each(&self, grid: &DensityGrid, mut f: impl FnMut(usize, f64)) {
        for (s, &rho) in self.grey.iter().enumerate() {
            if rho > 0.0 {
                f(grid.grey_materials[s], rho);
            }
        }
        if let Some(k) = self.label {
            f(k, 1.0);
        }
        if self.probe > 0.0
            && let Some(k) = grid.probe_material
        {
            f(k, self.probe);
        }
    }
}

/// The sample types the fast viewing kernels read grey values in: every stored type is
/// read as one of these ([`DensityGrid`] converts the others once, exactly where it can).
pub trait Raw: Copy + Send + Sync + PartialOrd + 'static {
    /// The value as `f32`; a NaN becomes `nan` (SPEC §2: a NaN raw value counts as `lo`;
    /// integers are never NaN), and ±∞ becomes ±[`BEYOND_WINDOW`].
    fn value(self, nan: f32) -> f32;

    /// The samples of `data` when it holds this type.
    fn of_channel(data: &ChannelData) -> Option<&[Self]>;

    /// The samples of `values` when they hold this type.
    fn of_owned(values: &OwnedValues) -> Option<&[Self]>;

    /// For an integer type, the least value that can give a density above 0 through the
    /// window `(lo, scale)` ([`view_cells::integer_threshold`]); `None` to test each value.
    fn occupancy_threshold(lo: f32, scale: f32) -> Option<Self>;

    /// For an integer type, how many values it has (a table indexed by [`Self::level`] has
    /// this many entries); 0 for a float type, whose values index no table.
    const LEVELS: usize;

    /// For an integer type, the value as an index (`value` is then exactly this index as
    /// `f32`); 0 for a float type.
    fn level(self) -> usize;
}

impl Raw for u8 {
    const LEVELS: usize = 256;

    #[inline(always)]
    fn level(self) -> usize {
        usize::from(self)
    }

    fn occupancy_threshold(lo: f32, scale: f32) -> Option<Self> {
        view_cells::integer_threshold(255, lo, scale).and_then(|t| Self::try_from(t).ok())
    }

    #[inline(always)]
    fn value(self, _nan: f32) -> f32 {
        f32::from(self)
    }

    fn of_channel(data: &ChannelData) -> Option<&[Self]> {
        match data {
            ChannelData::U8(v) => Some(v),
            _ => None,
        }
    }

    fn of_owned(values: &OwnedValues) -> Option<&[Self]> {
        match values {
            OwnedValues::U8(v) => Some(v),
            _ => None,
        }
    }
}

impl Raw for u16 {
    const LEVELS: usize = 65536;

    #[inline(always)]
    fn level(self) -> usize {
        usize::from(self)
    }

    fn occupancy_threshold(lo: f32, scale: f32) -> Option<Self> {
        view_cells::integer_threshold(65535, lo, scale).and_then(|t| Self::try_from(t).ok())
    }

    #[inline(always)]
    fn value(self, _nan: f32) -> f32 {
        f32::from(self)
    }

    fn of_channel(data: &ChannelData) -> Option<&[Self]> {
        match data {
            ChannelData::U16(v) => Some(v),
            _ => None,
        }
    }

    fn of_owned(values: &OwnedValues) -> Option<&[Self]> {
        match values {
            OwnedValues::U16(v) => Some(v),
            _ => None,
        }
    }
}

impl Raw for f32 {
    const LEVELS: usize = 0;

    fn level(self) -> usize {
        0
    }

    fn occupancy_threshold(_: f32, _: f32) -> Option<Self> {
        None
    }

    #[inline(always)]
    fn value(self, nan: f32) -> f32 {
        if self.is_nan() {
            nan
        } else {
            self.clamp(-BEYOND_WINDOW, BEYOND_WINDOW)
        }
    }

    fn of_channel(data: &ChannelData) -> Option<&[Self]> {
        match data {
            ChannelData::F32(v) => Some(v),
            _ => None,
        }
    }

    fn of_owned(values: &OwnedValues) -> Option<&[Self]> {
        match values {
            OwnedValues::F32(v) => Some(v),
            _ => None,
        }
    }
}

/// The largest magnitude a raw `f32` value is read with: ±∞ (and anything beyond) reads as
/// ±`BEYOND_WINDOW`, beyond both ends of every finite window as the value is, so that
/// interpolation never meets `∞·0` or `∞ − ∞` (a NaN density) and the difference of two
/// values read stays finite.
pub const BEYOND_WINDOW: f32 = 1e30;

/// The type a grid's grey values are read in (one for all slots).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum RawKind {
    /// `u8` (stored `u8`, or `i8` shifted by 128).
    U8,
    /// `u16` (stored `u16`, or `i16` shifted by 32768).
    U16,
    /// `f32` (stored `f32`; `u32`, `i32`, `f64` converted; or a mix of types).
    F32,
}

/// Grey values converted once from a stored type the kernels do not read.
#[derive(Clone, Debug, PartialEq)]
pub enum OwnedValues {
    /// `i8 + 128`.
    U8(Vec<u8>),
    /// `i16 + 32768`.
    U16(Vec<u16>),
    /// Any other type as `f32`.
    F32(Vec<f32>),
}

/// Where a grey slot's raw values are.
#[derive(Clone, Debug)]
enum Values {
    /// The volume's own channel (no copy).
    Volume(usize),
    /// A converted copy, shared between the grids of successive edits.
    Owned(Arc<OwnedValues>),
}

/// One stored (visible) grey material: its channel, window and raw values.
#[derive(Clone, Debug)]
pub struct GreySlot {
    /// The material index.
    pub material: usize,
    /// The file channel.
    pub channel: usize,
    /// The window `[lo, hi]`, raw units.
    pub window: [f64; 2],
    /// Added to the stored value to get the value read (the shift of `i8`/`i16` data).
    shift: f64,
    values: Values,
}

impl GreySlot {
    /// `lo′ = lo + shift`: the window's low end as the values are read (shifted), `f64`.
    pub fn read_lo(&self) -> f64 {
        self.window[0] + self.shift
    }

    /// SPEC §2 as the kernels apply it to a value read `x` (shifted, interpolated):
    /// `ρ = clamp((x − lo′)·scale, 0, 1)` with `lo′ = lo + shift` and `scale = 1/(hi − lo)`
    /// (0 for an empty window: density 0 everywhere). Returns `(lo′, scale)`.
    pub fn window_f32(&self) -> (f32, f32) {
        let [lo, hi] = self.window;
        let width = hi - lo;
        let scale = if width != 0.0 && width.is_finite() {
            1.0 / width
        } else {
            0.0
        };
        ((lo + self.shift) as f32, scale as f32)
    }
}

/// A grey slot as a kernel reads it: the values and the window.
#[derive(Clone, Copy, Debug)]
pub struct GreyView<'a, T> {
    /// The raw values (shifted), x fastest.
    pub values: &'a [T],
    /// `lo′` (see [`GreySlot::window_f32`]); also what a NaN reads as.
    pub lo: f32,
    /// `1/(hi − lo)`.
    pub scale: f32,
}

impl<T: Raw> GreyView<'_, T> {
    /// SPEC §2: the density of the read value `x`.
    #[inline(always)]
    pub fn density(&self, x: f32) -> f32 {
        ((x - self.lo) * self.scale).clamp(0.0, 1.0)
    }

    /// The value read at voxel `i` (a NaN reads as `lo`).
    #[inline(always)]
    pub fn at(&self, i: usize) -> f32 {
        self.values[i].value(self.lo)
    }
}

/// The densities of every visible material on the volume grid, read from the raw values.
#[derive(Clone, Debug)]
pub struct DensityGrid {
    /// `[nx, ny, nz]`.
    pub dims: [usize; 3],
    /// `(sx, sy, sz)` µm.
    pub spacing_um: [f64; 3],
    /// The volume the raw values come from.
    volume: Arc<Volume>,
    /// The stored grey materials (visible grey channels), in material order.
    grey: Vec<GreySlot>,
    /// The type every grey slot is read in.
    kind: RawKind,
    /// The material index of each grey slot (as `grey`, for the coefficient tables).
    pub grey_materials: Vec<usize>,
    /// Per voxel: 0 = no (visible) label, else the label material index + 1. Shared between
    /// the grids of successive edits.
    labels: Option<Arc<Vec<u16>>>,
    /// The probe material's index when it is visible and there is a probe.
    pub probe_material: Option<usize>,
    /// The probe's geometry block.
    pub probe: Option<ProbeBlock>,
    /// The cells a view sample can meet something in (grey density or label; the probe
    /// apart): `None` while stale after [`Self::rewindow`], until
    /// [`Self::rebuild_view_cells`]. The kernels skip the others.
    view_cells: Option<Arc<ViewCells>>,
    /// The σ^ex block means a coarse light was last lit from on this grid (empty in a clone,
    /// which is made to be changed).
    pub sigma_means: super::SigmaMeans,
}

/// Label material indices are stored as `u16`; more label materials than this are refused.
pub const MAX_LABEL_MATERIALS: usize = u16::MAX as usize - 1;

impl DensityGrid {
    /// Build the grid of the visible materials of `materials` from `volume` with the windows
    /// of `scene`, and the probe block `probe` (scan-converted by the caller). Grey values
    /// are read from the volume itself (no copy) when it stores `u8`, `u16` or `f32`.
    pub fn build(
        volume: &Arc<Volume>,
        scene: &Scene,
        materials: &MaterialList,
        probe: Option<ProbeBlock>,
    ) -> Result<Self, RenderError> {
        if materials.materials.len() > MAX_LABEL_MATERIALS {
            return Err(RenderError::TooManyMaterials {
                count: materials.materials.len(),
                max: MAX_LABEL_MATERIALS,
            });
        }
        let mut grey = Vec::new();
        let mut label_index = std::collections::BTreeMap::new();
        let mut probe_material = None;
        let mut grey_ordinal = 0;
        for (k, m) in materials.materials.iter().enumerate() {
            match m.source {
                MaterialSource::Grey { channel } => {
                    if m.visible {
                        let window = scene
                            .channels
                            .get(grey_ordinal)
                            .map_or_else(|| data_range(volume, channel), |c| c.window);
                        grey.push(GreySlot {
                            material: k,
                            channel,
                            window,
                            shift: 0.0,
                            values: Values::Volume(channel),
                        });
                    }
                    grey_ordinal += 1;
                }
                MaterialSource::Label { value } => {
                    if m.visible {
                        label_index.insert(value, k);
                    }
                }
                MaterialSource::Probe => {
                    if m.visible {
                        probe_material = Some(k);
                    }
                }
            }
        }
        let kind = read_as(volume, &mut grey)?;
        let mut grid = Self {
            dims: volume.dims,
            spacing_um: volume.spacing_um(),
            volume: Arc::clone(volume),
            grey_materials: grey.iter().map(|g| g.material).collect(),
            grey,
            kind,
            labels: None,
            probe_material,
            probe: probe_material.and(probe),
            view_cells: None,
            sigma_means: super::SigmaMeans::default(),
        };
        // Labels: nearest neighbour, so one material index per voxel suffices.
        if let Some(c) = materials.label_channel
            && !label_index.is_empty()
            && let Some(ch) = volume.channels.get(c)
        {
            let mut labels = try_zeroed_vec::<u16>(volume.voxel_count(), "the label grid")?;
            ch.data.for_each_f64(|i, v| {
                if let Some(&k) = label_index.get(&label_of(v)) {
                    labels[i] = (k + 1) as u16;
                }
            });
            grid.labels = Some(Arc::new(labels));
        }
        grid.rebuild_view_cells()?;
        Ok(grid)
    }

    /// Makes the map of occupied cells ([`ViewCells`]) anew for the grid's windows and
    /// labels (fallibly).
    pub fn rebuild_view_cells(&mut self) -> Result<(), MemoryError> {
        self.view_cells = None;
        let cells = match self.kind {
            RawKind::U8 => self.make_view_cells::<u8>(),
            RawKind::U16 => self.make_view_cells::<u16>(),
            RawKind::F32 => self.make_view_cells::<f32>(),
        }?;
        self.view_cells = Some(Arc::new(cells));
        Ok(())
    }

    /// The occupied cells of the grid read as `T`: a voxel is occupied where a grey slot can
    /// give a density above 0 ([`view_cells::occupies`]; for an integer type one threshold a
    /// slot) or a visible label is.
    fn make_view_cells<T: Raw>(&self) -> Result<ViewCells, MemoryError> {
        let Some(views) = self.grey_views::<T>() else {
            debug_assert!(false, "the grid is not read as its own kind");
            // Unknown values: every voxel occupied, so nothing is skipped.
            return ViewCells::new(self.dims, |_, word| *word = u64::MAX);
        };
        let thresholds: Vec<Option<T>> = views
            .iter()
            .map(|v| T::occupancy_threshold(v.lo, v.scale))
            .collect();
        let labels = self.label_values();
        ViewCells::new(self.dims, |w, word| {
            for (view, threshold) in views.iter().zip(&thresholds) {
                match threshold {
                    Some(t) => view_cells::mark_at_least(view.values, *t, w * 64, word),
                    None => view_cells::mark_each(view.values, w * 64, word, |raw: T| {
                        view_cells::occupies(raw.value(view.lo), view.lo, view.scale)
                    }),
                }
            }
            if let Some(labels) = labels {
                view_cells::mark_each(labels, w * 64, word, |m| m != 0);
            }
        })
    }

    /// This grid without its map of occupied cells: read the same, nothing skipped (for
    /// comparisons and benchmarks).
    pub fn without_view_cells(&self) -> Self {
        Self {
            view_cells: None,
            ..self.clone()
        }
    }

    /// The map of occupied cells, when it is up to date (see [`Self::rebuild_view_cells`]).
    #[inline]
    pub fn view_cells(&self) -> Option<&ViewCells> {
        self.view_cells.as_deref()
    }

    /// Change the window of file channel `channel` to `window` (the raw values stay as they
    /// are: windows are applied as the values are read). Returns false when the channel is
    /// not stored (invisible or not grey).
    pub fn rewindow(&mut self, channel: usize, window: [f64; 2]) -> bool {
        let Some(slot) = self.grey.iter_mut().find(|s| s.channel == channel) else {
            return false;
        };
        slot.window = window;
        self.view_cells = None;
        self.sigma_means = super::SigmaMeans::default();
        true
    }

    /// The volume's box (the grid's shape and voxel size) and its two frames.
    pub fn volume_box(&self) -> VolumeBox {
        VolumeBox::new(self.dims, self.spacing_um)
    }

    /// The file channel and window of each stored grey slot.
    pub fn grey_sources(&self) -> Vec<(usize, [f64; 2])> {
        self.grey.iter().map(|g| (g.channel, g.window)).collect()
    }

    /// The stored grey slots.
    pub fn grey_slots(&self) -> &[GreySlot] {
        &self.grey
    }

    /// The type the grey values are read in.
    pub fn raw_kind(&self) -> RawKind {
        self.kind
    }

    /// The grey slots as type `T` reads them; `None` unless `T` is [`Self::raw_kind`]'s type.
    pub fn grey_views<T: Raw>(&self) -> Option<Vec<GreyView<'_, T>>> {
        self.grey
            .iter()
            .map(|g| {
                let values = match &g.values {
                    Values::Volume(c) => T::of_channel(&self.volume.channels.get(*c)?.data)?,
                    Values::Owned(o) => T::of_owned(o)?,
                };
                let (lo, scale) = g.window_f32();
                Some(GreyView { values, lo, scale })
            })
            .collect()
    }

    /// Per voxel, x fastest: 0 = no visible label, else the label material index + 1; `None`
    /// when no label material is stored.
    #[inline]
    pub fn label_values(&self) -> Option<&[u16]> {
        self.labels.as_deref().map(Vec::as_slice)
    }

    /// Sample every stored material at index coordinates `q` (SPEC §1–§2): grey channels and
    /// the probe trilinearly with clamp-to-edge (raw values interpolated, then windowed),
    /// labels nearest-neighbour; outside the box every density is 0. The exact path (`f64`
    /// weights) of the reference and of back sampling.
    #[inline]
    pub fn sample_trilinear(&self, q: [f64; 3], out: &mut DensitySample) {
        if !grid::inside_box(q, self.dims) {
            out.grey.iter_mut().for_each(|g| *g = 0.0);
            out.label = None;
            out.probe = 0.0;
            return;
        }
        match self.kind {
            RawKind::U8 => self.grey_trilinear::<u8>(q, out),
            RawKind::U16 => self.grey_trilinear::<u16>(q, out),
            RawKind::F32 => self.grey_trilinear::<f32>(q, out),
        }
        out.label = self.label_at(q);
        out.probe = match &self.probe {
            Some(block) => {
                let v = grid::trilinear(q, self.dims, |i, j, k| f64::from(block.get(i, j, k)));
                v.clamp(0.0, 1.0)
            }
            None => 0.0,
        };
    }

    /// The grey densities of [`Self::sample_trilinear`], read as `T`.
    #[inline]
    fn grey_trilinear<T: Raw>(&self, q: [f64; 3], out: &mut DensitySample) {
        let [nx, ny, nz] = self.dims;
        let (x0, x1, fx) = grid::lerp_axis(q[0], nx);
        let (y0, y1, fy) = grid::lerp_axis(q[1], ny);
        let (z0, z1, fz) = grid::lerp_axis(q[2], nz);
        let idx = |i: usize, j: usize, k: usize| (k * ny + j) * nx + i;
        let corners = [
            (idx(x0, y0, z0), (1.0 - fx) * (1.0 - fy) * (1.0 - fz)),
            (idx(x1, y0, z0), fx * (1.0 - fy) * (1.0 - fz)),
            (idx(x0, y1, z0), (1.0 - fx) * fy * (1.0 - fz)),
            (idx(x1, y1, z0), fx * fy * (1.0 - fz)),
            (idx(x0, y0, z1), (1.0 - fx) * (1.0 - fy) * fz),
            (idx(x1, y0, z1), fx * (1.0 - fy) * fz),
            (idx(x0, y1, z1), (1.0 - fx) * fy * fz),
            (idx(x1, y1, z1), fx * fy * fz),
        ];
        for (s, g) in out.grey.iter_mut().enumerate() {
            *g = self.slot_density::<T>(s, |values, lo| {
                corners
                    .iter()
                    .map(|&(i, w)| w * f64::from(values[i].value(lo)))
                    .sum()
            });
        }
    }

    /// Slot `s`'s density of the value `read(values, lo′)` makes of its raw values (f64).
    #[inline]
    fn slot_density<T: Raw>(&self, s: usize, read: impl FnOnce(&[T], f32) -> f64) -> f64 {
        let slot = &self.grey[s];
        let values = match &slot.values {
            Values::Volume(c) => self
                .volume
                .channels
                .get(*c)
                .and_then(|ch| T::of_channel(&ch.data)),
            Values::Owned(o) => T::of_owned(o),
        };
        let Some(values) = values else {
            debug_assert!(false, "grey slot {s} is not stored as the grid's type");
            return 0.0;
        };
        let [lo, hi] = slot.window;
        let lo_read = slot.read_lo();
        let x = read(values, lo_read as f32);
        let width = hi - lo;
        if width == 0.0 || !width.is_finite() {
            return 0.0;
        }
        ((x - lo_read) / width).clamp(0.0, 1.0)
    }

    /// Per voxel (x fastest): is it *empty* for the materials `k` with `counts(k)` — every
    /// trilinear sample ([`Self::sample_trilinear`]) whose eight corner voxels are all empty
    /// gives each of them density 0 (not `> 0`)? A voxel is empty when
    /// * every counted grey slot with a window of positive width reads there a value `v`
    ///   with `v < lo′ − m`, `m = 10⁻¹²·max(max |v|, |lo′|)` over the slot's values, or
    ///   `v ≤ 0 ≤ lo′` (a slot with an empty window has density 0 everywhere; one with an
    ///   inverted window, `hi < lo`, is never empty). The interpolated value `x = Σ w_i v_i`
    ///   (weights ≥ 0, summing to 1 within 3ε) then lies within `20ε·max |v|` of the
    ///   corners' largest value, so `x < lo′` — or `x ≤ 0 ≤ lo′` when every corner is ≤ 0 —
    ///   and `clamp((x − lo′)/(hi − lo), 0, 1)` is not `> 0`;
    /// * its label (the nearest voxel of a sample is one of its corners) is not counted;
    /// * the probe block is 0 there, when the probe's material is counted.
    pub fn empty_voxels(
        &self,
        counts: impl Fn(usize) -> bool + Sync,
    ) -> Result<Vec<bool>, MemoryError> {
        let n = self.dims.iter().product::<usize>();
        let mut empty = try_filled(n, true, "the empty-voxel map")?;
        for s in 0..self.grey.len() {
            if !counts(self.grey[s].material) {
                continue;
            }
            match self.kind {
                RawKind::U8 => self.mark_full::<u8>(s, &mut empty),
                RawKind::U16 => self.mark_full::<u16>(s, &mut empty),
                RawKind::F32 => self.mark_full::<f32>(s, &mut empty),
            }
        }
        if let Some(labels) = &self.labels {
            for (e, &m) in empty.iter_mut().zip(labels.iter()) {
                if m != 0 && counts(usize::from(m) - 1) {
                    *e = false;
                }
            }
        }
        if let (Some(block), Some(k)) = (&self.probe, self.probe_material)
            && counts(k)
        {
            let IndexBox { lo, hi } = block.bounds;
            let [nx, ny, _] = self.dims;
            for kz in lo[2]..hi[2] {
                for j in lo[1]..hi[1] {
                    for i in lo[0]..hi[0] {
                        if block.get(i, j, kz) != 0.0 {
                            empty[(kz * ny + j) * nx + i] = false;
                        }
                    }
                }
            }
        }
        Ok(empty)
    }

    /// Clears `empty` where grey slot `s` can give a density > 0 (see [`Self::empty_voxels`]).
    fn mark_full<T: Raw>(&self, s: usize, empty: &mut [bool]) {
        let slot = &self.grey[s];
        let [lo, hi] = slot.window;
        let width = hi - lo;
        if width == 0.0 || !width.is_finite() {
            return;
        }
        let lo_read = lo + slot.shift;
        let nan_reads = lo_read as f32;
        let values = match &slot.values {
            Values::Volume(c) => self
                .volume
                .channels
                .get(*c)
                .and_then(|ch| T::of_channel(&ch.data)),
            Values::Owned(o) => T::of_owned(o),
        };
        let Some(values) = values.filter(|_| width > 0.0) else {
            empty.iter_mut().for_each(|e| *e = false);
            return;
        };
        let read = |v: T| f64::from(v.value(nan_reads));
        let largest = values.iter().map(|&v| read(v).abs()).fold(0.0, f64::max);
        let margin = 1e-12 * largest.max(lo_read.abs());
        let below = lo_read - margin;
        for (e, &v) in empty.iter_mut().zip(values) {
            let x = read(v);
            let low = x < below || (x <= 0.0 && lo_read >= 0.0);
            if !low {
                *e = false;
            }
        }
    }

    /// The label material at index coordinates `q` (nearest voxel), if any.
    #[inline]
    pub fn label_at(&self, q: [f64; 3]) -> Option<usize> {
        let labels = self.labels.as_ref()?;
        let i = grid::nearest_axis(q[0], self.dims[0]);
        let j = grid::nearest_axis(q[1], self.dims[1]);
        let k = grid::nearest_axis(q[2], self.dims[2]);
        let m = labels[(k * self.dims[1] + j) * self.dims[0] + i];
        (m != 0).then(|| usize::from(m) - 1)
    }

    /// The densities at the centre of voxel `(i, j, k)`: what [`Self::sample_trilinear`] gives
    /// at integer index coordinates, read directly (what the illumination's σ^ex at the voxel
    /// centres is, see `illumination::sigma`).
    #[inline]
    pub fn sample_voxel(&self, i: usize, j: usize, k: usize, out: &mut DensitySample) {
        let [nx, ny, _] = self.dims;
        let v = (k * ny + j) * nx + i;
        for s in 0..out.grey.len() {
            out.grey[s] = match self.kind {
                RawKind::U8 => self.slot_density::<u8>(s, |x, lo| f64::from(x[v].value(lo))),
                RawKind::U16 => self.slot_density::<u16>(s, |x, lo| f64::from(x[v].value(lo))),
                RawKind::F32 => self.slot_density::<f32>(s, |x, lo| f64::from(x[v].value(lo))),
            };
        }
        out.label = self
            .labels
            .as_ref()
            .and_then(|l| l.get(v).copied())
            .and_then(|m| (m != 0).then(|| usize::from(m) - 1));
        out.probe = self
            .probe
            .as_ref()
            .map_or(0.0, |b| f64::from(b.get(i, j, k)).clamp(0.0, 1.0));
    }
}

/// The type the slots of `grey` are read in, converting (into owned copies, with their
/// shift) those the volume does not store in it: all `u8` or all `u16` or all `f32` are read
/// as they are; `i8` and `i16` are shifted into `u8` and `u16` (exact); any other type, or a
/// mix, is read as `f32`. The copies are allocated fallibly.
fn read_as(volume: &Volume, grey: &mut [GreySlot]) -> Result<RawKind, MemoryError> {
    use crate::volume::SampleType as S;
    let types: Vec<S> = grey
        .iter()
        .filter_map(|g| volume.channels.get(g.channel))
        .map(|c| c.data.sample_type())
        .collect();
    let kind_of = |t: S| match t {
        S::U8 | S::I8 => RawKind::U8,
        S::U16 | S::I16 => RawKind::U16,
        S::U32 | S::I32 | S::F32 | S::F64 => RawKind::F32,
    };
    let kind = match types.first() {
        Some(&t) if types.iter().all(|&u| kind_of(u) == kind_of(t)) => kind_of(t),
        Some(_) => RawKind::F32,
        None => RawKind::U16,
    };
    for slot in grey.iter_mut() {
        let Some(ch) = volume.channels.get(slot.channel) else {
            continue;
        };
        let (values, shift) = match (kind, &ch.data) {
            (RawKind::U8, ChannelData::U8(_))
            | (RawKind::U16, ChannelData::U16(_))
            | (RawKind::F32, ChannelData::F32(_)) => continue,
            (RawKind::U8, ChannelData::I8(v)) => {
                let shifted = v.iter().map(|&x| (i16::from(x) + 128) as u8);
                (OwnedValues::U8(try_collect(v.len(), shifted, COPY)?), 128.0)
            }
            (RawKind::U16, ChannelData::I16(v)) => {
                let shifted = v.iter().map(|&x| (i32::from(x) + 32768) as u16);
                (
                    OwnedValues::U16(try_collect(v.len(), shifted, COPY)?),
                    32768.0,
                )
            }
            (_, data) => {
                let mut out = try_zeroed_vec::<f32>(data.len(), COPY)?;
                data.for_each_f64(|i, x| out[i] = x as f32);
                (OwnedValues::F32(out), 0.0)
            }
        };
        slot.values = Values::Owned(Arc::new(values));
        slot.shift = shift;
    }
    Ok(kind)
}

/// What a grid's converted copy of a channel is called in an out-of-memory message.
const COPY: &str = "the grid's copy of a channel";

/// The raw value range of a channel (the window of a grey channel the scene does not list).
fn data_range(volume: &Volume, channel: usize) -> [f64; 2] {
    let mut lo = f64::INFINITY;
    let mut hi = f64::NEG_INFINITY;
    if let Some(ch) = volume.channels.get(channel) {
        ch.data.for_each_f64(|_, v| {
            if !v.is_nan() {
                lo = lo.min(v);
                hi = hi.max(v);
            }
        });
    }
    if lo.is_finite() && hi > lo {
        [lo, hi]
    } else {
        [0.0, 1.0]
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use glam::DVec3;

    #[test]
    fn sample_voxel_equals_trilinear_at_the_centre() {
        let volume = crate::sample::bundled();
        let scene = crate::scene::defaults::default_scene(&volume);
        let materials = crate::scene::material::build(&scene, &volume, &[]).unwrap();
        let volume = Arc::new(volume);
        let grid = DensityGrid::build(&volume, &scene, &materials, None).unwrap();
        let mut a = DensitySample::for_grid(&grid);
        let mut b = DensitySample::for_grid(&grid);
        for (i, j, k) in [(0, 0, 0), (17, 40, 5), (166, 152, 32), (80, 70, 16)] {
            grid.sample_voxel(i, j, k, &mut a);
            grid.sample_trilinear([i as f64, j as f64, k as f64], &mut b);
            assert_eq!(a.grey, b.grey);
            assert_eq!(a.label, b.label);
            assert_eq!(a.probe, b.probe);
        }
    }

    #[test]
    fn probe_point_block_peaks_at_its_centre() {
        let probe = Probe {
            a_um: DVec3::new(2.5, 2.5, 2.5),
            b_um: None,
            radius_um: 1.0,
            material: crate::scene::defaults::default_probe_material(),
        };
        let block = ProbeBlock::scan_convert(&probe, [6, 6, 6], [1.0; 3]);
        assert_eq!(block.get(2, 2, 2), 1.0);
        // δ = 1 from the centre: (1 + 1 − 1)/1 = 1; δ = √2·1: 2 − 1.414 = 0.586.
        assert_eq!(block.get(3, 2, 2), 1.0);
        assert!((block.get(3, 3, 2) - (2.0 - 2f32.sqrt())).abs() < 1e-6);
        assert_eq!(block.get(5, 5, 5), 0.0);
        assert_eq!(
            block.bounds,
            IndexBox {
                lo: [0; 3],
                hi: [5; 3]
            }
        );
    }
}
