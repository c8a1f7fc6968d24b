//! Empty-space skipping for the view kernels: one bit per grid cell saying whether a view
//! sample in it can meet anything the grid holds.
//!
//! A *cell* is named by its lower corner voxel and stored at that voxel's linear index (x
//! fastest, as the grid): the cell of voxel `(i, j, k)` spans the voxels `(i..=i+1,
//! j..=j+1, k..=k+1)`. Every sample of the fast kernels ([`crate::viewing`]) reads only
//! voxels of the cell named by the linear index it starts from: a bilinear sample of plane
//! `k` the four voxels from `(a₀, b₀)` in that plane, a trilinear one the eight from
//! `(x₀, y₀, z₀)`, a nearest or template one the voxel itself. A cell is **occupied** when one
//! of those voxels is; a voxel is occupied when
//! * a stored grey slot can give it a density above 0 as the kernels compute it (in `f32`,
//!   weights ≥ 0 that sum to 1 within a few ε): its value read `v` is not below the window's
//!   low end `lo` by a margin, `v < lo − 10⁻⁶·max(|v|, |lo|)` (or `v = 0 ≤ lo`) — then any
//!   interpolation of such values is below `lo` (or is 0 ≤ `lo`) and windows to 0; a slot
//!   with an inverted window is occupied everywhere, one with an empty window nowhere;
//! * or it holds a visible label.
//!
//! The probe is not counted: it moves without the grid being rebuilt, and the kernels read
//! its block apart. At the faces of the box the cells reach one voxel past the clamped corner
//! (the next row, column or slab), which can only mark more cells occupied.
//!
//! So where a cell is not occupied every grey density is 0 and there is no label: the sample
//! adds nothing, and skipping it changes no image. Two bits a voxel while it is made, one
//! kept.

use super::DensityGrid;
use super::grid::{GreyView, Raw, RawKind};
use crate::memory::{MemoryError, try_zeroed_vec};
use rayon::prelude::*;

/// The occupied cells of a grid, one bit per cell at its lower corner's linear index.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct ViewCells {
    bits: Vec<u64>,
    voxels: usize,
}

/// The relative margin below a window's low end that makes a value surely windowed to 0.
const MARGIN: f32 = 1e-6;

/// Can a kernel's interpolation of values read `v` give a density above 0 in `view`?
#[inline(always)]
fn occupies<T: Raw>(view: &GreyView<'_, T>, raw: T) -> bool {
    let lo = view.lo;
    if view.scale == 0.0 {
        return false;
    }
    if view.scale < 0.0 || !view.scale.is_finite() {
        return true;
    }
    let v = raw.value(lo);
    let low = v < lo - MARGIN * v.abs().max(lo.abs()) || (v == 0.0 && lo >= 0.0);
    !low
}

/// Marks in `word` (voxels `start..start + 64`) the voxels where `view` occupies.
#[inline]
fn mark_slot<T: Raw>(view: &GreyView<'_, T>, start: usize, word: &mut u64) {
    let end = (start + 64).min(view.values.len());
    if start >= end {
        return;
    }
    for (b, &raw) in view.values[start..end].iter().enumerate() {
        if occupies(view, raw) {
            *word |= 1 << b;
        }
    }
}

impl ViewCells {
    /// The occupied cells of `grid` (see the module notes). Its maps are allocated fallibly.
    pub fn new(grid: &DensityGrid) -> Result<Self, MemoryError> {
        let [nx, ny, nz] = grid.dims;
        let voxels = nx * ny * nz;
        let words = voxels.div_ceil(64);
        let mut voxel_bits = try_zeroed_vec::<u64>(words, "the occupied-voxel map")?;
        match grid.raw_kind() {
            RawKind::U8 => mark_voxels::<u8>(grid, &mut voxel_bits),
            RawKind::U16 => mark_voxels::<u16>(grid, &mut voxel_bits),
            RawKind::F32 => mark_voxels::<f32>(grid, &mut voxel_bits),
        }
        if let Some(labels) = grid.label_values() {
            voxel_bits.par_iter_mut().enumerate().for_each(|(w, word)| {
                let start = w * 64;
                let end = (start + 64).min(labels.len());
                for (b, &m) in labels[start.min(end)..end].iter().enumerate() {
                    if m != 0 {
                        *word |= 1 << b;
                    }
                }
            });
        }
        // A cell is occupied when one of its eight voxels is: the voxel bits at the offsets
        // 0, 1, sy, sy + 1, sz, … from its corner, OR-ed a word at a time.
        let (sy, sz) = (nx, nx * ny);
        let offsets = [0, 1, sy, sy + 1, sz, sz + 1, sy + sz, sy + sz + 1];
        let window = |bit: usize| -> u64 {
            let (w, s) = (bit / 64, bit % 64);
            let lo = voxel_bits.get(w).copied().unwrap_or(0);
            if s == 0 {
                return lo;
            }
            let hi = voxel_bits.get(w + 1).copied().unwrap_or(0);
            (lo >> s) | (hi << (64 - s))
        };
        let mut bits = try_zeroed_vec::<u64>(words, "the occupied-cell map")?;
        bits.par_iter_mut().enumerate().for_each(|(w, word)| {
            *word = offsets.iter().fold(0, |acc, &o| acc | window(w * 64 + o));
        });
        // Bits past the last voxel stay clear.
        if voxels % 64 != 0
            && let Some(last) = bits.last_mut()
        {
            *last &= (1u64 << (voxels % 64)) - 1;
        }
        Ok(Self { bits, voxels })
    }

    /// Is the cell whose lower corner is voxel `index` (linear) occupied? Cells past the grid
    /// count as occupied.
    #[inline(always)]
    pub fn occupied(&self, index: usize) -> bool {
        match self.bits.get(index / 64) {
            Some(&w) => (w >> (index % 64)) & 1 != 0,
            None => true,
        }
    }

    /// The number of occupied cells.
    pub fn count(&self) -> usize {
        self.bits.iter().map(|w| w.count_ones() as usize).sum()
    }

    /// The number of cells (voxels).
    pub fn len(&self) -> usize {
        self.voxels
    }

    /// True for a grid without voxels.
    pub fn is_empty(&self) -> bool {
        self.voxels == 0
    }

    /// The bytes this map holds.
    pub fn bytes(&self) -> usize {
        self.bits.len() * 8
    }
}

/// Sets the bits of the voxels where a grey slot of `grid` (read as `T`) occupies.
fn mark_voxels<T: Raw + Threshold + PartialOrd>(grid: &DensityGrid, voxel_bits: &mut [u64]) {
    let Some(views) = grid.grey_views::<T>() else {
        debug_assert!(false, "the grid is not read as its own kind");
        // Unknown values: every voxel occupied, so nothing is skipped.
        voxel_bits.iter_mut().for_each(|w| *w = u64::MAX);
        return;
    };
    let thresholds: Vec<Option<T>> = views.iter().map(T::threshold).collect();
    voxel_bits.par_iter_mut().enumerate().for_each(|(w, word)| {
        for (view, threshold) in views.iter().zip(&thresholds) {
            match threshold {
                Some(t) => mark_at_least(view.values, *t, w * 64, word),
                None => mark_slot(view, w * 64, word),
            }
        }
    });
}

/// Marks in `word` (voxels `start..start + 64`) the values `≥ t`.
#[inline]
fn mark_at_least<T: Copy + PartialOrd>(values: &[T], t: T, start: usize, word: &mut u64) {
    let end = (start + 64).min(values.len());
    if start >= end {
        return;
    }
    let part = &values[start..end];
    let mask = if let Ok(full) = <&[T; 64]>::try_from(part) {
        // The flags as bytes (vector compares), then eight bytes of 0/1 packed into eight
        // bits by one multiplication: byte b's 0 or 1 lands at bit 56 + b.
        let mut flags = [0u8; 64];
        for (f, &v) in flags.iter_mut().zip(full) {
            *f = u8::from(v >= t);
        }
        let mut mask = 0u64;
        for (g, group) in flags.chunks_exact(8).enumerate() {
            let mut eight = [0u8; 8];
            eight.copy_from_slice(group);
            let packed = u64::from_le_bytes(eight).wrapping_mul(0x0102_0408_1020_4080) >> 56;
            mask |= packed << (8 * g);
        }
        mask
    } else {
        part.iter()
            .enumerate()
            .fold(0u64, |m, (b, &v)| m | (u64::from(v >= t) << b))
    };
    *word |= mask;
}

/// Raw types whose [`occupies`] is a least value: an integer `v` occupies exactly when
/// `v ≥ t` (the test is monotone in `v ≥ 0`), found once by bisection.
trait Threshold: Sized {
    /// `Some(t)` when the slot's test is `v ≥ t` (`t` past the largest value: never),
    /// `None` to test each value.
    fn threshold(view: &GreyView<'_, Self>) -> Option<Self>;
}

/// The least `v` in `0..=max` with `occupies(v)` (`max + 1` when none; callers clamp).
fn least_occupying(max: u32, occupies_at: impl Fn(u32) -> bool) -> u32 {
    let (mut lo, mut hi) = (0u32, max + 1);
    while lo < hi {
        let mid = lo + (hi - lo) / 2;
        if occupies_at(mid) {
            hi = mid;
        } else {
            lo = mid + 1;
        }
    }
    lo
}

impl Threshold for u8 {
    fn threshold(view: &GreyView<'_, u8>) -> Option<u8> {
        let t = least_occupying(255, |v| occupies(view, v as u8));
        // None occupy: a threshold no value reaches is not representable; test each.
        u8::try_from(t).ok()
    }
}

impl Threshold for u16 {
    fn threshold(view: &GreyView<'_, u16>) -> Option<u16> {
        let t = least_occupying(65535, |v| occupies(view, v as u16));
        u16::try_from(t).ok()
    }
}

impl Threshold for f32 {
    fn threshold(_: &GreyView<'_, f32>) -> Option<f32> {
        None
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn view(values: &[u16], lo: f32) -> GreyView<'_, u16> {
        GreyView {
            values,
            lo,
            scale: 0.01,
        }
    }

    #[test]
    fn a_value_at_or_above_the_low_end_occupies_and_below_it_does_not() {
        let v = view(&[], 100.0);
        assert!(occupies(&v, 100u16));
        assert!(occupies(&v, 101u16));
        assert!(!occupies(&v, 99u16));
        assert!(!occupies(&v, 0u16));
        // Zero with a zero low end: every interpolation of zeros is 0, windowed to 0.
        assert!(!occupies(&view(&[], 0.0), 0u16));
        assert!(occupies(&view(&[], 0.0), 1u16));
    }

    #[test]
    fn inverted_and_empty_windows() {
        let inverted = GreyView {
            values: &[][..],
            lo: 100.0,
            scale: -0.01,
        };
        assert!(occupies(&inverted, 0u16));
        let empty = GreyView {
            values: &[][..],
            lo: 100.0,
            scale: 0.0,
        };
        assert!(!occupies(&empty, 60000u16));
    }

    #[test]
    fn nan_reads_as_the_low_end_and_occupies() {
        let v = GreyView {
            values: &[][..],
            lo: 0.5,
            scale: 1.0,
        };
        assert!(occupies(&v, f32::NAN));
        assert!(!occupies(&v, f32::NEG_INFINITY));
        assert!(occupies(&v, f32::INFINITY));
    }

    #[test]
    fn the_integer_threshold_agrees_with_the_test_at_every_value() {
        for lo in [
            0.0f32, 0.5, 1.0, 99.9, 100.0, 100.00001, 65534.5, 65535.0, 70000.0, -3.0,
        ] {
            for scale in [0.01f32, 0.0, -0.01] {
                let v = GreyView {
                    values: &[][..],
                    lo,
                    scale,
                };
                let t = u16::threshold(&v);
                for x in 0..=u16::MAX {
                    let by_threshold =
                        t.is_some_and(|t| x >= t) || (t.is_none() && occupies(&v, x));
                    assert_eq!(
                        by_threshold,
                        occupies(&v, x),
                        "lo {lo}, scale {scale}, v {x}"
                    );
                }
            }
        }
    }

    #[test]
    fn mark_at_least_sets_the_bit_of_each_value_in_order() {
        // Every pattern of a byte's flags, at every byte of a full word, and a short tail.
        let values: Vec<u16> = (0..64 * 256 + 5)
            .map(|i| ((i / 64) >> (i % 8)) as u16 & 1)
            .collect();
        for w in 0..=256 {
            let mut word = 0;
            mark_at_least(&values, 1, w * 64, &mut word);
            let expected = (0..64)
                .filter(|&b| values.get(w * 64 + b).is_some_and(|&v| v >= 1))
                .fold(0u64, |m, b| m | 1 << b);
            assert_eq!(word, expected, "word {w}");
        }
    }

    #[test]
    fn mark_slot_sets_the_bits_of_a_word() {
        let values: Vec<u16> = (0..70).map(|i| if i % 3 == 0 { 200 } else { 0 }).collect();
        let v = view(&values, 100.0);
        let mut word = 0;
        mark_slot(&v, 0, &mut word);
        for b in 0..64 {
            assert_eq!((word >> b) & 1 == 1, b % 3 == 0, "bit {b}");
        }
        let mut tail = 0;
        mark_slot(&v, 64, &mut tail);
        assert_eq!(tail, 0b10_0100);
    }
}
