//! Per-channel statistics over the raw stored values (SPEC §6 `channel_stats`), and the test
//! whether an integer channel looks like a label image.
//!
//! Integer channels are summed exactly (in `i128`); floating-point channels in `f64` with
//! Neumaier's compensated summation, so the mean stays accurate to far below the 1e-4 relative
//! tolerance of the corpus however many voxels there are. NaN values are skipped; infinities
//! count (they make the mean infinite, as they should).

use super::{ChannelData, Volume};
use rayon::prelude::*;
use std::collections::HashSet;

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
#[derive(Clone, Copy)]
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

/// Integer chunk: exact sum.
fn int_partial<T: Copy + Into<i64>>(v: &[T]) -> Partial {
    let mut p = Partial::EMPTY;
    let (mut lo, mut hi, mut sum) = (i64::MAX, i64::MIN, 0i128);
    for &x in v {
        let x: i64 = x.into();
        lo = lo.min(x);
        hi = hi.max(x);
        sum += i128::from(x);
    }
    if !v.is_empty() {
        p.min = lo as f64;
        p.max = hi as f64;
        p.isum = sum;
        p.count = v.len() as u64;
    }
    p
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
    fn ints<T: Copy + Into<i64> + Sync>(v: &[T]) -> Partial {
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

/// Statistics of every channel of a volume, in channel order.
pub fn volume_stats(volume: &Volume) -> Vec<ChannelStats> {
    volume
        .channels
        .iter()
        .map(|c| channel_stats(&c.data))
        .collect()
}

/// The integer channels of `volume` whose values look like labels ([`looks_like_labels`]):
/// what the window offers as label channels.
pub fn label_candidates(volume: &Volume) -> Vec<usize> {
    volume
        .channels
        .iter()
        .enumerate()
        .filter(|(_, c)| {
            c.data.sample_type().is_integer() && looks_like_labels(&c.data, volume.dims[0])
        })
        .map(|(i, _)| i)
        .collect()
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
pub fn looks_like_labels(data: &ChannelData, row_len: usize) -> bool {
    fn check<T: Copy + Eq + std::hash::Hash + Default>(v: &[T], row_len: usize) -> bool {
        let zero = T::default();
        let mut distinct: HashSet<T> = HashSet::new();
        let (mut foreground_pairs, mut equal_pairs) = (0u64, 0u64);
        for row in v.chunks(row_len.max(1)) {
            for (i, &x) in row.iter().enumerate() {
                if distinct.len() <= MAX_LABELS {
                    distinct.insert(x);
                } else {
                    return false;
                }
                if x != zero
                    && let Some(&next) = row.get(i + 1)
                {
                    foreground_pairs += 1;
                    equal_pairs += u64::from(next == x);
                }
            }
        }
        distinct.len() <= MAX_LABELS
            && foreground_pairs > 0
            && equal_pairs as f64 >= 0.8 * foreground_pairs as f64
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
        assert!(!looks_like_labels(&ChannelData::F32(vec![1.0; 100]), 10));
    }
}
