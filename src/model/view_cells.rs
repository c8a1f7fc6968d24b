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

/// Can a kernel's interpolation of values read like `v` (a NaN already read as `lo`) give a
/// density above 0 through the window `(lo, scale)` of [`super::grid::GreyView`]?
#[inline(always)]
pub fn occupies(v: f32, lo: f32, scale: f32) -> bool {
    if scale == 0.0 {
        return false;
    }
    if scale < 0.0 || !scale.is_finite() {
        return true;
    }
    let low = v < lo - MARGIN * v.abs().max(lo.abs()) || (v == 0.0 && lo >= 0.0);
    !low
}

/// The least integer `v` in `0..=max` that [`occupies`] (the test is monotone in `v ≥ 0`),
/// found by bisection; `None` when none does.
pub fn integer_threshold(max: u32, lo: f32, scale: f32) -> Option<u32> {
    let (mut a, mut b) = (0u32, max + 1);
    while a < b {
        let mid = a + (b - a) / 2;
        if occupies(mid as f32, lo, scale) {
            b = mid;
        } else {
            a = mid + 1;
        }
    }
    (a <= max).then_some(a)
}

/// Marks in `word` (voxels `start..start + 64`) those of `values` where `occupied` holds.
#[inline]
pub fn mark_each<T: Copy>(
    values: &[T],
    start: usize,
    word: &mut u64,
    occupied: impl Fn(T) -> bool,
) {
    let end = (start + 64).min(values.len());
    if start >= end {
        return;
    }
    for (b, &v) in values[start..end].iter().enumerate() {
        if occupied(v) {
            *word |= 1 << b;
        }
    }
}

/// Marks in `word` (voxels `start..start + 64`) the values `≥ t`.
#[inline]
pub fn mark_at_least<T: Copy + PartialOrd>(values: &[T], t: T, start: usize, word: &mut u64) {
    let full = values
        .get(start..start + 64)
        .and_then(|part| <&[T; 64]>::try_from(part).ok());
    let Some(full) = full else {
        // A short last word.
        return mark_each(values, start, word, |v| v >= t);
    };
    // The flags as bytes (vector compares), then eight bytes of 0/1 packed into eight bits by
    // one multiplication: byte b's 0 or 1 lands at bit 56 + b.
    let mut flags = [0u8; 64];
    for (f, &v) in flags.iter_mut().zip(full) {
        *f = u8::from(v >= t);
    }
    for (g, group) in flags.chunks_exact(8).enumerate() {
        let mut eight = [0u8; 8];
        eight.copy_from_slice(group);
        let packed = u64::from_le_bytes(eight).wrapping_mul(0x0102_0408_1020_4080) >> 56;
        *word |= packed << (8 * g);
    }
}

impl ViewCells {
    /// The occupied cells of a grid of `dims` voxels whose occupied voxels `mark` sets, a
    /// word of 64 voxels (linear index `64·w …`) at a time (see the module notes). Its maps
    /// are allocated fallibly.
    pub fn new(
        dims: [usize; 3],
        mark: impl Fn(usize, &mut u64) + Sync,
    ) -> Result<Self, MemoryError> {
        let [nx, ny, nz] = dims;
        let voxels = nx * ny * nz;
        let words = voxels.div_ceil(64);
        let mut voxel_bits = try_zeroed_vec::<u64>(words, "the occupied-voxel map")?;
        voxel_bits
            .par_iter_mut()
            .enumerate()
            .for_each(|(w, word)| mark(w, word));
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
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_value_at_or_above_the_low_end_occupies_and_below_it_does_not() {
        assert!(occupies(100.0, 100.0, 0.01));
        assert!(occupies(101.0, 100.0, 0.01));
        assert!(!occupies(99.0, 100.0, 0.01));
        assert!(!occupies(0.0, 100.0, 0.01));
        // Zero with a zero low end: every interpolation of zeros is 0, windowed to 0.
        assert!(!occupies(0.0, 0.0, 0.01));
        assert!(occupies(1.0, 0.0, 0.01));
        // Far below: −∞ reads as −1e30.
        assert!(!occupies(-1e30, 0.5, 1.0));
        assert!(occupies(1e30, 0.5, 1.0));
    }

    #[test]
    fn inverted_and_empty_windows() {
        assert!(occupies(0.0, 100.0, -0.01));
        assert!(!occupies(60000.0, 100.0, 0.0));
    }

    #[test]
    fn the_integer_threshold_agrees_with_the_test_at_every_value() {
        for lo in [
            0.0f32, 0.5, 1.0, 99.9, 100.0, 100.00001, 65534.5, 65535.0, 70000.0, -3.0,
        ] {
            for scale in [0.01f32, 0.0, -0.01] {
                let t = integer_threshold(65535, lo, scale);
                for x in 0..=65535u32 {
                    assert_eq!(
                        t.is_some_and(|t| x >= t),
                        occupies(x as f32, lo, scale),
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
            let (mut word, mut each) = (0, 0);
            mark_at_least(&values, 1, w * 64, &mut word);
            mark_each(&values, w * 64, &mut each, |v| v >= 1);
            let expected = (0..64)
                .filter(|&b| values.get(w * 64 + b).is_some_and(|&v| v >= 1))
                .fold(0u64, |m, b| m | 1 << b);
            assert_eq!(word, expected, "word {w}");
            assert_eq!(each, expected, "word {w}");
        }
    }

    #[test]
    fn a_cell_is_occupied_when_one_of_its_eight_voxels_is() {
        // One occupied voxel at (2, 1, 1) of a 4 × 3 × 3 grid: the cells with lower corners
        // (1..=2, 0..=1, 0..=1) hold it.
        let dims = [4, 3, 3];
        let at = |i: usize, j: usize, k: usize| i + 4 * (j + 3 * k);
        let cells = ViewCells::new(dims, |w, word| {
            let v = at(2, 1, 1);
            if v / 64 == w {
                *word |= 1 << (v % 64);
            }
        })
        .expect("small");
        for k in 0..3 {
            for j in 0..3 {
                for i in 0..4 {
                    let holds = (1..=2).contains(&i) && j <= 1 && k <= 1;
                    if holds {
                        assert!(cells.occupied(at(i, j, k)), "({i}, {j}, {k})");
                    }
                }
            }
        }
        // Cells that do not reach it and are not on a face's wrap-around stay clear.
        assert!(!cells.occupied(at(0, 0, 0)));
        assert!(!cells.occupied(at(0, 2, 2)));
        assert!(!cells.occupied(at(3, 2, 2)));
        assert_eq!(cells.len(), 36);
        assert!(cells.count() >= 8);
    }
}
