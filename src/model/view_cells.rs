//! Empty-space skipping for the view kernels: one bit per grid cell saying whether a view
//! sample in it can meet anything the grid holds.
//!
//! A *cell* is named by its lower corner voxel and stored at that voxel's linear index (x
//! fastest, as the grid). It holds the voxels a sample that starts from that corner reads,
//! and its shape is the sample's ([`CellShape`]):
//! * a **voxel** for a nearest or template sample: the voxel itself;
//! * a **square** in a plane perpendicular to axis `p` for a bilinear sample of a plane walk
//!   along `p`: the four voxels from `(a₀, b₀)` on the two other axes;
//! * a **cube** for a trilinear sample: the eight voxels from `(x₀, y₀, z₀)`.
//!
//! A cell is **occupied** when one of its voxels is; a voxel is occupied when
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
//! adds nothing, and skipping it changes no image. The voxels' bits are made with the grid;
//! a map of squares or cubes is made from them the first time a kernel asks for it, so a
//! view holds the maps of the shapes it samples and no others. A bilinear sample's square is
//! tighter than the cube around it: on P2's view (`sfpview bench perf`) 26 % of the samples
//! fall in occupied squares, 29 % in occupied cubes, 21 % meet a density.

use crate::memory::{MemoryError, try_zeroed_vec};
use crate::volume::grid;
use rayon::prelude::*;
use std::sync::{Mutex, OnceLock, PoisonError};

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

/// The shape of the cells a kernel's samples read (see the module notes).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum CellShape {
    /// One voxel (nearest, template).
    Voxel,
    /// The four voxels of a square perpendicular to the axis (bilinear on a plane walk).
    Square(usize),
    /// The eight voxels of a cube (trilinear).
    Cube,
}

/// The occupied voxels of a grid and the maps of occupied cells made from them, one bit per
/// cell at its lower corner's linear index.
#[derive(Clone, Debug)]
pub struct ViewCells {
    dims: [usize; 3],
    voxels: Vec<u64>,
    /// The squares perpendicular to x, y and z, made when first asked for.
    squares: [OnceLock<Vec<u64>>; 3],
    cubes: OnceLock<Vec<u64>>,
}

/// One map of occupied cells.
#[derive(Clone, Copy, Debug)]
pub struct CellMap<'a> {
    bits: &'a [u64],
}

impl CellMap<'_> {
    /// Is the cell whose lower corner is voxel `index` (linear) occupied? Cells past the map
    /// count as occupied (an empty map, one that could not be made, skips nothing).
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
}

/// Grids of fewer words than this make their maps on one thread.
const PARALLEL_WORDS: usize = 1 << 16;

impl ViewCells {
    /// The occupied voxels of a grid of `dims` voxels, which `mark` sets a word of 64 voxels
    /// (linear index `64·w …`) at a time (see the module notes). Its map is allocated
    /// fallibly.
    pub fn new(
        dims: [usize; 3],
        mark: impl Fn(usize, &mut u64) + Sync,
    ) -> Result<Self, MemoryError> {
        let voxels = dims.iter().product::<usize>();
        let mut bits = try_zeroed_vec::<u64>(voxels.div_ceil(64), "the occupied-voxel map")?;
        bits.par_iter_mut()
            .enumerate()
            .for_each(|(w, word)| mark(w, word));
        clear_past_the_end(&mut bits, voxels);
        Ok(Self {
            dims,
            voxels: bits,
            squares: Default::default(),
            cubes: OnceLock::new(),
        })
    }

    /// The map of the occupied cells of `shape`, made from the voxels' bits the first time it
    /// is asked for. Where its memory cannot be had the map is empty: every cell occupied.
    /// (Asked for once a ray: inlined, the map once made costs a load and a branch.)
    #[inline]
    pub fn map(&self, shape: CellShape) -> CellMap<'_> {
        let [nx, ny, _] = self.dims;
        let strides = [1, nx, nx * ny];
        let bits = match shape {
            CellShape::Voxel => &self.voxels,
            CellShape::Square(p) => self.squares[p].get_or_init(|| {
                let [a, b] = grid::other_axes(p);
                let (sa, sb) = (strides[a], strides[b]);
                self.union_of(&[0, sa, sb, sa + sb])
            }),
            CellShape::Cube => self.cubes.get_or_init(|| {
                let [_, sy, sz] = strides;
                self.union_of(&[0, 1, sy, sy + 1, sz, sz + 1, sy + sz, sy + sz + 1])
            }),
        };
        CellMap { bits }
    }

    /// The cells occupied when one of the voxels at `offsets` from their corner is: the
    /// voxels' bits at those offsets OR-ed a word at a time (empty without the memory). On
    /// scoped threads of its own, not the rayon pool: it is made inside a render's ray loop,
    /// where a pool task waiting on it could be handed another ray chunk that waits on it
    /// too.
    fn union_of(&self, offsets: &[usize]) -> Vec<u64> {
        let voxel_bits = &self.voxels;
        let window = |bit: usize| -> u64 {
            let (w, s) = (bit / 64, bit % 64);
            let lo = voxel_bits.get(w).copied().unwrap_or(0);
            if s == 0 {
                return lo;
            }
            let hi = voxel_bits.get(w + 1).copied().unwrap_or(0);
            (lo >> s) | (hi << (64 - s))
        };
        let fill = |first: usize, words: &mut [u64]| {
            for (w, word) in words.iter_mut().enumerate() {
                let bit = (first + w) * 64;
                *word = offsets.iter().fold(0, |acc, &o| acc | window(bit + o));
            }
        };
        let Ok(mut bits) = try_zeroed_vec::<u64>(voxel_bits.len(), "an occupied-cell map") else {
            return Vec::new();
        };
        let threads = std::thread::available_parallelism().map_or(1, |n| n.get());
        if bits.len() < PARALLEL_WORDS || threads < 2 {
            fill(0, &mut bits);
        } else {
            // Parts taken from a queue by this thread and the others: a thread the system
            // refuses (an address-space limit) leaves its parts to those that run.
            let part = bits.len().div_ceil(4 * threads);
            let parts = Mutex::new(bits.chunks_mut(part).enumerate().collect::<Vec<_>>());
            let work = || {
                loop {
                    let next = parts.lock().unwrap_or_else(PoisonError::into_inner).pop();
                    let Some((i, words)) = next else { break };
                    fill(i * part, words);
                }
            };
            std::thread::scope(|scope| {
                for _ in 1..threads {
                    // Refused: this thread does its parts.
                    let _ = std::thread::Builder::new().spawn_scoped(scope, work);
                }
                work();
            });
        }
        clear_past_the_end(&mut bits, self.len());
        bits
    }

    /// The number of cells (voxels).
    pub fn len(&self) -> usize {
        self.dims.iter().product()
    }

    /// True for a grid without voxels.
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }
}

/// Clears the bits past the last of `voxels` in the last word.
fn clear_past_the_end(bits: &mut [u64], voxels: usize) {
    if !voxels.is_multiple_of(64)
        && let Some(last) = bits.last_mut()
    {
        *last &= (1u64 << (voxels % 64)) - 1;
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

    /// The maps of a 4 × 3 × 3 grid with one occupied voxel, at (2, 1, 1).
    fn one_voxel() -> ViewCells {
        ViewCells::new([4, 3, 3], |w, word| {
            let v = at(2, 1, 1);
            if v / 64 == w {
                *word |= 1 << (v % 64);
            }
        })
        .expect("small")
    }

    fn at(i: usize, j: usize, k: usize) -> usize {
        i + 4 * (j + 3 * k)
    }

    /// Every cell of the 4 × 3 × 3 grid.
    fn every_cell() -> impl Iterator<Item = (usize, usize, usize)> {
        (0..3).flat_map(|k| (0..3).flat_map(move |j| (0..4).map(move |i| (i, j, k))))
    }

    #[test]
    fn a_cube_is_occupied_when_one_of_its_eight_voxels_is() {
        let cells = one_voxel();
        let cubes = cells.map(CellShape::Cube);
        // The cubes with lower corners (1..=2, 0..=1, 0..=1) hold it.
        for (i, j, k) in every_cell() {
            if (1..=2).contains(&i) && j <= 1 && k <= 1 {
                assert!(cubes.occupied(at(i, j, k)), "({i}, {j}, {k})");
            }
        }
        // Cubes that do not reach it and are not on a face's wrap-around stay clear.
        assert!(!cubes.occupied(at(0, 0, 0)));
        assert!(!cubes.occupied(at(0, 2, 2)));
        assert!(!cubes.occupied(at(3, 2, 2)));
        assert_eq!(cells.len(), 36);
        assert!(cubes.count() >= 8);
    }

    #[test]
    fn a_square_is_occupied_when_one_of_its_four_voxels_in_its_plane_is() {
        let cells = one_voxel();
        for p in 0..3 {
            let squares = cells.map(CellShape::Square(p));
            for (i, j, k) in every_cell() {
                let c = [i, j, k];
                // In the voxel's plane, the squares from one step below it on the two other
                // axes; outside it, none (the wrap-around at a face aside: x = 3 reaches the
                // next row).
                let reaches = (0..3).all(|a| {
                    if a == p {
                        c[a] == [2, 1, 1][a]
                    } else {
                        c[a] + 1 >= [2, 1, 1][a] && c[a] <= [2, 1, 1][a]
                    }
                });
                if reaches {
                    assert!(squares.occupied(at(i, j, k)), "axis {p}: ({i}, {j}, {k})");
                } else if i < 3 {
                    assert!(!squares.occupied(at(i, j, k)), "axis {p}: ({i}, {j}, {k})");
                }
            }
        }
        // The voxel map is the voxel.
        let voxels = cells.map(CellShape::Voxel);
        for (i, j, k) in every_cell() {
            assert_eq!(voxels.occupied(at(i, j, k)), (i, j, k) == (2, 1, 1));
        }
    }

    #[test]
    fn a_map_made_on_threads_is_the_one_made_on_one() {
        // More words than PARALLEL_WORDS: scattered voxels, the maps against a direct test.
        let dims = [67, 129, 500];
        let voxels = dims.iter().product::<usize>();
        assert!(voxels / 64 > PARALLEL_WORDS);
        let occupied = |v: usize| v.wrapping_mul(2_654_435_761).is_multiple_of(97);
        let cells = ViewCells::new(dims, |w, word| {
            for b in 0..64 {
                if w * 64 + b < voxels && occupied(w * 64 + b) {
                    *word |= 1 << b;
                }
            }
        })
        .expect("small");
        let (sy, sz) = (dims[0], dims[0] * dims[1]);
        let square = cells.map(CellShape::Square(1));
        let cube = cells.map(CellShape::Cube);
        for v in (0..voxels).step_by(7) {
            let any =
                |offsets: &[usize]| offsets.iter().any(|&o| v + o < voxels && occupied(v + o));
            assert_eq!(square.occupied(v), any(&[0, 1, sz, sz + 1]), "square {v}");
            let corners = [0, 1, sy, sy + 1, sz, sz + 1, sy + sz, sy + sz + 1];
            assert_eq!(cube.occupied(v), any(&corners), "cube {v}");
        }
    }
}
