//! Per-channel statistics over the raw stored values (SPEC §6 `channel_stats`), and the test
//! whether an integer channel looks like a label image.
//!
//! Integer channels are summed exactly (in `i128`); floating-point channels in `f64` with
//! Neumaier's compensated summation, so the mean stays accurate to far below the 1e-4 relative
//! tolerance of the corpus however many voxels there are. NaN values are skipped; infinities
//! count (they make the mean infinite, as they should).

use super::{ChannelData, SampleType, Volume};
use rayon::prelude::*;

/// Statistics of one channel over its raw stored values.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ChannelStats {
    /// Smallest value, NaN skipped; `None` when every value is NaN (or there are none).
    pub min: Option<f64>,
    /// Largest value, NaN skipped.
    pub max: Option<f64>,
    /// Mean of the non-NaN values.
    pub mean: Option<f64>,
    /// Number of values counted (NaN excluded).
    pub count: u64,
}

/// Samples per parallel work item.
const CHUNK: usize = 1 << 16;

/// A partial result over one chunk.
#[derive(Clone, Copy, Debug)]
struct Partial {
    min: f64,
    max: f64,
    /// Exact integer sum (integer channels).
    isum: i128,
    /// Compensated float sum: `sum + comp` (float channels).
    sum: f64,
    comp: f64,
    count: u64,
}

impl Partial {
    const EMPTY: Self = Self {
        min: f64::INFINITY,
        max: f64::NEG_INFINITY,
        isum: 0,
        sum: 0.0,
        comp: 0.0,
        count: 0,
    };

    /// Neumaier's step: add `x` to `sum`, keeping the lost low-order part in `comp`.
    #[inline]
    fn add_float(&mut self, x: f64) {
        let t = self.sum + x;
        if self.sum.abs() >= x.abs() {
            self.comp += (self.sum - t) + x;
        } else {
            self.comp += (x - t) + self.sum;
        }
        self.sum = t;
    }

    fn merge(mut self, o: Self) -> Self {
        self.min = self.min.min(o.min);
        self.max = self.max.max(o.max);
        self.isum += o.isum;
        self.add_float(o.sum);
        self.comp += o.comp;
        self.count += o.count;
        self
    }
}

/// Integer chunk: exact sum. The chunk's sum fits an `i64` (at most [`CHUNK`] values of 32
/// bits), so it adds in `i64` and compares in the stored type.
fn int_partial<T: Copy + Ord + Into<i64>>(v: &[T]) -> Partial {
    let mut p = Partial::EMPTY;
    let (Some(&first), true) = (v.first(), v.len() <= CHUNK) else {
        return v.chunks(CHUNK).map(int_partial).fold(p, Partial::merge);
    };
    // Three simple passes over a chunk that stays in cache: each vectorises on its own.
    let lo = v.iter().copied().fold(first, Ord::min);
    let hi = v.iter().copied().fold(first, Ord::max);
    let sum = int_sum(v);
    p.min = lo.into() as f64;
    p.max = hi.into() as f64;
    p.isum = i128::from(sum);
    p.count = v.len() as u64;
    p
}

/// The exact sum of a chunk (at most [`CHUNK`] values). Values of 8 and 16 bits add in `i32`
/// over blocks of 2¹⁵ (at most 2¹⁵ · 65 535 < 2³¹ in magnitude), which vectorises four or
/// eight lanes wide; added in `i64` one by one, the widening took two values a step
/// (P3's load spent 60 % of its statistics there).
fn int_sum<T: Copy + Into<i64>>(v: &[T]) -> i64 {
    if size_of::<T>() <= 2 {
        v.chunks(1 << 15)
            .map(|block| {
                let s: i32 = block.iter().map(|&x| x.into() as i32).sum();
                i64::from(s)
            })
            .sum()
    } else {
        v.iter().map(|&x| x.into()).sum()
    }
}

/// Float chunk: NaN skipped, compensated sum.
fn float_partial<T: Copy + Into<f64>>(v: &[T]) -> Partial {
    let mut p = Partial::EMPTY;
    for &x in v {
        let x: f64 = x.into();
        if x.is_nan() {
            continue;
        }
        p.min = p.min.min(x);
        p.max = p.max.max(x);
        p.add_float(x);
        p.count += 1;
    }
    p
}

/// Statistics of one channel.
pub fn channel_stats(data: &ChannelData) -> ChannelStats {
    fn ints<T: Copy + Ord + Into<i64> + Sync>(v: &[T]) -> Partial {
        v.par_chunks(CHUNK)
            .map(int_partial)
            .reduce(|| Partial::EMPTY, Partial::merge)
    }
    fn floats<T: Copy + Into<f64> + Sync>(v: &[T]) -> Partial {
        v.par_chunks(CHUNK)
            .map(float_partial)
            .reduce(|| Partial::EMPTY, Partial::merge)
    }
    let (p, integer) = match data {
        ChannelData::U8(v) => (ints(v), true),
        ChannelData::U16(v) => (ints(v), true),
        ChannelData::U32(v) => (ints(v), true),
        ChannelData::I8(v) => (ints(v), true),
        ChannelData::I16(v) => (ints(v), true),
        ChannelData::I32(v) => (ints(v), true),
        ChannelData::F32(v) => (floats(v), false),
        ChannelData::F64(v) => (floats(v), false),
    };
    finish(p, integer)
}

/// The statistics of a merged partial result.
fn finish(p: Partial, integer: bool) -> ChannelStats {
    if p.count == 0 {
        return ChannelStats {
            min: None,
            max: None,
            mean: None,
            count: 0,
        };
    }
    let sum = if integer {
        p.isum as f64
    } else {
        p.sum + p.comp
    };
    ChannelStats {
        min: Some(p.min),
        max: Some(p.max),
        mean: Some(sum / p.count as f64),
        count: p.count,
    }
}

/// Statistics of every channel of a volume, in channel order: the reader's scans when it
/// made them (see [`Scan`]), else computed here.
pub fn volume_stats(volume: &Volume) -> Vec<ChannelStats> {
    if let Some(scans) = reader_scans(volume) {
        return scans.iter().map(Scan::stats).collect();
    }
    volume
        .channels
        .iter()
        .map(|c| channel_stats(&c.data))
        .collect()
}

/// The reader's scans of `volume`, one per channel, when it made them.
fn reader_scans(volume: &Volume) -> Option<&[Scan]> {
    let scans = &volume.source.scans;
    (!scans.is_empty() && scans.len() == volume.channels.len()).then_some(scans.as_slice())
}

/// What one pass over part of a channel found: its statistics so far and the row-neighbour
/// counts of the label test. The reader scans each plane right after decoding it, while it
/// is still in cache, so that statistics and label advice need no further pass over the
/// volume. Scans of parts merge into the scan of the whole.
#[derive(Clone, Copy, Debug)]
pub struct Scan {
    partial: Partial,
    integer: bool,
    /// Foreground (non-zero) row-neighbour pairs, and how many of them are equal.
    foreground: u64,
    equal: u64,
}

impl Scan {
    /// Scan `bytes`: native-endian samples of `t` in rows of `row_len`. `None` when the bytes
    /// are not aligned for `t` (then the statistics are computed later, from the volume).
    pub fn of_bytes(t: SampleType, bytes: &[u8], row_len: usize) -> Option<Self> {
        fn ints<T: Copy + Ord + Eq + Default + Into<i64> + bytemuck::Pod>(
            bytes: &[u8],
            row_len: usize,
        ) -> Option<Scan> {
            let v: &[T] = bytemuck::try_cast_slice(bytes).ok()?;
            let (foreground, equal) = neighbour_counts(v, row_len);
            Some(Scan {
                partial: int_partial(v),
                integer: true,
                foreground,
                equal,
            })
        }
        fn floats<T: Copy + Into<f64> + bytemuck::Pod>(bytes: &[u8]) -> Option<Scan> {
            let v: &[T] = bytemuck::try_cast_slice(bytes).ok()?;
            Some(Scan {
                partial: float_partial(v),
                integer: false,
                foreground: 0,
                equal: 0,
            })
        }
        match t {
            SampleType::U8 => ints::<u8>(bytes, row_len),
            SampleType::U16 => ints::<u16>(bytes, row_len),
            SampleType::U32 => ints::<u32>(bytes, row_len),
            SampleType::I8 => ints::<i8>(bytes, row_len),
            SampleType::I16 => ints::<i16>(bytes, row_len),
            SampleType::I32 => ints::<i32>(bytes, row_len),
            SampleType::F32 => floats::<f32>(bytes),
            SampleType::F64 => floats::<f64>(bytes),
        }
    }

    /// The scan of both parts.
    pub fn merge(self, o: Self) -> Self {
        Self {
            partial: self.partial.merge(o.partial),
            integer: self.integer,
            foreground: self.foreground + o.foreground,
            equal: self.equal + o.equal,
        }
    }

    /// The statistics of the scanned values.
    pub fn stats(&self) -> ChannelStats {
        finish(self.partial, self.integer)
    }

    /// The label test's neighbour half (see [`looks_like_labels`]).
    fn piecewise_constant(&self) -> bool {
        self.integer && self.foreground > 0 && self.equal as f64 >= 0.8 * self.foreground as f64
    }
}

/// The channels of `volume` to offer as labels: integer channels the file marks as labels
/// (palette indices, bilevel masks) or that look like labels ([`looks_like_labels`]; the
/// reader's scans answer its neighbour test when it made them).
pub fn label_candidates(volume: &Volume) -> Vec<usize> {
    let scans = reader_scans(volume);
    let row_len = volume.dims[0];
    (0..volume.channels.len())
        .filter(|&c| {
            let data = &volume.channels[c].data;
            if !data.sample_type().is_integer() {
                return false;
            }
            if volume.source.stored.offers_labels() {
                return true;
            }
            match scans {
                Some(s) => s[c].piecewise_constant() && few_distinct_in(data),
                None => looks_like_labels(data, row_len),
            }
        })
        .collect()
}

/// [`few_distinct`] of an integer channel.
fn few_distinct_in(data: &ChannelData) -> bool {
    match data {
        ChannelData::U8(v) => few_distinct(v),
        ChannelData::U16(v) => few_distinct(v),
        ChannelData::U32(v) => few_distinct(v),
        ChannelData::I8(v) => few_distinct(v),
        ChannelData::I16(v) => few_distinct(v),
        ChannelData::I32(v) => few_distinct(v),
        ChannelData::F32(_) | ChannelData::F64(_) => false,
    }
}

/// Row-neighbour pairs of `v` (rows of `row_len`) whose left value is non-zero, and how many
/// of them are equal.
fn neighbour_counts<T: Copy + Eq + Default>(v: &[T], row_len: usize) -> (u64, u64) {
    let zero = T::default();
    // Counted in `u16` over blocks of 2¹⁵ pairs: eight lanes to a 128-bit vector, where `u32`
    // counters held four.
    const BLOCK: usize = 1 << 15;
    let (mut foreground, mut equal) = (0u64, 0u64);
    for row in v.chunks(row_len.max(1)) {
        let pairs = row.len() - 1;
        for (left, right) in row[..pairs].chunks(BLOCK).zip(row[1..].chunks(BLOCK)) {
            let (mut f, mut e) = (0u16, 0u16);
            for (&x, &next) in left.iter().zip(right) {
                let labelled = x != zero;
                f += u16::from(labelled);
                e += u16::from(labelled & (next == x));
            }
            foreground += u64::from(f);
            equal += u64::from(e);
        }
    }
    (foreground, equal)
}

/// More distinct values than this and an integer channel is not offered as labels.
pub const MAX_LABELS: usize = 4096;

/// Does an integer channel look like a label image (a segmentation), so that the UI can offer
/// to show it as materials? The reader always proposes `Grey`; this only advises.
///
/// A label image has few distinct values (at most [`MAX_LABELS`], at least one non-zero) and
/// is piecewise constant: where a voxel is labelled (non-zero), its right-hand neighbour almost
/// always carries the same label. Grey-value images fail that test even when they are dark,
/// because noise makes neighbouring foreground values differ. `row_len` is the image width.
///
/// The neighbour test runs first, over all rows in parallel (a count that vectorises); only a
/// channel that passes it has its distinct values counted (a bitmap for 8- and 16-bit
/// values, a small hash set otherwise), stopping at the first value past [`MAX_LABELS`].
pub fn looks_like_labels(data: &ChannelData, row_len: usize) -> bool {
    fn check<T: Copy + Eq + Default + Send + Sync + Into<i64>>(v: &[T], row_len: usize) -> bool {
        piecewise_constant(v, row_len) && few_distinct(v)
    }
    match data {
        ChannelData::U8(v) => check(v, row_len),
        ChannelData::U16(v) => check(v, row_len),
        ChannelData::U32(v) => check(v, row_len),
        ChannelData::I8(v) => check(v, row_len),
        ChannelData::I16(v) => check(v, row_len),
        ChannelData::I32(v) => check(v, row_len),
        ChannelData::F32(_) | ChannelData::F64(_) => false,
    }
}

/// Rows per parallel work item of the label tests.
const LABEL_ROWS: usize = 256;

/// At least one foreground (non-zero) pair of row neighbours, and at least 80 % of them equal.
fn piecewise_constant<T: Copy + Eq + Default + Sync>(v: &[T], row_len: usize) -> bool {
    let row_len = row_len.max(1);
    let (foreground, equal) = v
        .par_chunks(row_len * LABEL_ROWS)
        .map(|rows| neighbour_counts(rows, row_len))
        .reduce(|| (0, 0), |a, b| (a.0 + b.0, a.1 + b.1));
    foreground > 0 && equal as f64 >= 0.8 * foreground as f64
}

/// At most [`MAX_LABELS`] distinct values.
fn few_distinct<T: Copy + Into<i64>>(v: &[T]) -> bool {
    let width = std::mem::size_of::<T>();
    if width <= 2 {
        // A bitmap over every value of the type (8 KiB for 16 bits).
        let mask = (1u64 << (8 * width)) - 1;
        let mut bits = vec![0u64; (1 << (8 * width)) / 64];
        let mut distinct = 0usize;
        for &x in v {
            // The value's own bits (two's complement for signed types) index the bitmap.
            let raw: i64 = x.into();
            let i = (raw as u64 & mask) as usize;
            let (word, bit) = (i / 64, 1u64 << (i % 64));
            if bits[word] & bit == 0 {
                bits[word] |= bit;
                distinct += 1;
                if distinct > MAX_LABELS {
                    return false;
                }
            }
        }
        return true;
    }
    // A small open-addressed set of 2 · MAX_LABELS slots, Fibonacci hashing.
    let slots = (2 * MAX_LABELS).next_power_of_two();
    let mut table: Vec<Option<i64>> = vec![None; slots];
    let mut distinct = 0usize;
    for &x in v {
        let key: i64 = x.into();
        let mut i = ((key as u64).wrapping_mul(0x9E37_79B9_7F4A_7C15) >> 32) as usize & (slots - 1);
        loop {
            match table[i] {
                Some(k) if k == key => break,
                Some(_) => i = (i + 1) & (slots - 1),
                None => {
                    table[i] = Some(key);
                    distinct += 1;
                    if distinct > MAX_LABELS {
                        return false;
                    }
                    break;
                }
            }
        }
    }
    true
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn integer_stats_are_exact() {
        let s = channel_stats(&ChannelData::I16(vec![-3, 5, 7, 1]));
        assert_eq!(
            (s.min, s.max, s.mean, s.count),
            (Some(-3.0), Some(7.0), Some(2.5), 4)
        );
        let big = ChannelData::U32(vec![u32::MAX; 300_000]);
        assert_eq!(channel_stats(&big).mean, Some(f64::from(u32::MAX)));
    }

    #[test]
    fn narrow_sums_are_exact_at_the_extremes() {
        // Whole chunks of the largest magnitudes, and a chunk's ragged end.
        fn check<T: Copy + Into<i64>>(v: &[T]) {
            let naive: i64 = v.iter().map(|&x| x.into()).sum();
            assert_eq!(int_sum(v), naive);
        }
        check(&vec![u16::MAX; CHUNK]);
        check(&vec![i16::MIN; CHUNK]);
        check(&vec![i16::MAX; CHUNK - 7]);
        check(&vec![u8::MAX; CHUNK]);
        check(&vec![i8::MIN; 40_001]);
        let mixed: Vec<i16> = (0..CHUNK)
            .map(|i| (i * 7919 % 65_536) as u16 as i16)
            .collect();
        check(&mixed);
        check::<u16>(&[]);
        let s = channel_stats(&ChannelData::U16(vec![u16::MAX; 3 * CHUNK + 5]));
        assert_eq!(s.mean, Some(65_535.0));
    }

    #[test]
    fn neighbour_counts_match_a_direct_count_over_long_rows() {
        // Rows longer than a counting block, a ragged last row, runs of labels and zeros.
        let v: Vec<u16> = (0..3 * 70_001 + 123)
            .map(|i: usize| if i % 97 < 40 { 0 } else { (i / 13 % 5) as u16 })
            .collect();
        for row_len in [1, 2, 1024, 70_001] {
            let (mut f, mut e) = (0u64, 0u64);
            for row in v.chunks(row_len) {
                for w in row.windows(2) {
                    f += u64::from(w[0] != 0);
                    e += u64::from(w[0] != 0 && w[1] == w[0]);
                }
            }
            assert_eq!(neighbour_counts(&v, row_len), (f, e), "rows of {row_len}");
        }
        assert_eq!(
            neighbour_counts(&vec![7u8; 40_000], 40_000),
            (39_999, 39_999)
        );
    }

    #[test]
    fn nan_is_skipped_and_all_nan_gives_none() {
        let s = channel_stats(&ChannelData::F32(vec![f32::NAN, 1.0, 3.0, f32::NAN]));
        assert_eq!(
            (s.min, s.max, s.mean, s.count),
            (Some(1.0), Some(3.0), Some(2.0), 2)
        );
        let s = channel_stats(&ChannelData::F64(vec![f64::NAN; 3]));
        assert_eq!((s.min, s.max, s.mean), (None, None, None));
    }

    #[test]
    fn compensated_mean_of_many_small_values_after_a_large_one() {
        // 1e8 followed by a million 0.1s: a naive f32 or even f64 running sum drifts.
        let mut v = vec![0.1f64; 1_000_000];
        v[0] = 1e8;
        let s = channel_stats(&ChannelData::F64(v));
        let exact = (1e8 + 0.1 * 999_999.0) / 1e6;
        assert!((s.mean.unwrap() - exact).abs() / exact < 1e-12);
    }

    #[test]
    fn labels_versus_grey() {
        // Two blocks of labels on a zero background.
        let mut labels = vec![0i32; 64 * 64];
        for y in 10..30 {
            for x in 5..25 {
                labels[y * 64 + x] = 3;
                labels[y * 64 + x + 30] = 7;
            }
        }
        assert!(looks_like_labels(&ChannelData::I32(labels), 64));
        // Noisy grey values (a deterministic hash) with a dark background.
        let grey: Vec<u8> = (0..64 * 64u32)
            .map(|i| {
                if i % 3 == 0 {
                    0
                } else {
                    (i.wrapping_mul(2_654_435_761) >> 25) as u8
                }
            })
            .collect();
        assert!(!looks_like_labels(&ChannelData::U8(grey), 64));
        assert!(!looks_like_labels(&ChannelData::U8(vec![0; 100]), 10));
        // Piecewise constant (runs of 8), but 5000 distinct values; then 4000.
        let many: Vec<u16> = (0..40_000u32).map(|i| (i / 8) as u16 + 1).collect();
        assert!(!looks_like_labels(&ChannelData::U16(many.clone()), 100));
        let few: Vec<u16> = many.iter().map(|&v| v % 4000).collect();
        assert!(looks_like_labels(&ChannelData::U16(few), 100));
        // Signed labels, negatives included; 32-bit ones through the hash set.
        let signed: Vec<i16> = (0..4000).map(|i| ((i / 8) % 50) as i16 - 25).collect();
        assert!(looks_like_labels(&ChannelData::I16(signed), 40));
        let wide: Vec<i32> = (0..80_000).map(|i| (i / 8) * 1_000_003).collect();
        assert!(!looks_like_labels(&ChannelData::I32(wide), 100));
        let wide_few: Vec<i32> = (0..80_000).map(|i| (i / 8 % 3000) * 1_000_003).collect();
        assert!(looks_like_labels(&ChannelData::I32(wide_few), 100));
        assert!(!looks_like_labels(&ChannelData::F32(vec![1.0; 100]), 10));
    }
}
