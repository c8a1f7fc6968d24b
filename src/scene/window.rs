//! The default display window of a grey-value channel, from robust statistics of its
//! histogram (issue 3 item 1: "each channel's window from robust percentiles of its
//! histogram"): the low end above the background (its noise measured from the background
//! peak, or the triangle threshold when the background is clipped at the lowest value), the
//! high end at the 99.9 % quantile.
//!
//! 8- and 16-bit integers take one pass into one bin per possible value. Other types take
//! two: one finds the finite range, a second fills a histogram of at most [`MAX_BINS`] bins
//! (exact one-value bins for integer data whose range fits). Both run in parallel over
//! chunks, with no sort, so 100 M voxels take a fraction of a second. NaN and infinite
//! values are skipped.

use crate::volume::ChannelData;
use rayon::prelude::*;

/// Most histogram bins; integer data with a smaller range gets one bin per value.
pub const MAX_BINS: usize = 65_536;

/// The upper end of the default window: this quantile of the finite raw values.
pub const HI_QUANTILE: f64 = 0.999;

/// The lower end of the default window sits this many noise standard deviations above the
/// background level (the histogram's mode).
pub const LO_NOISE_SIGMAS: f64 = 3.0;

/// Voxels per parallel work item.
const CHUNK: usize = 1 << 18;

/// A histogram of a channel's finite raw values.
#[derive(Clone, Debug, PartialEq)]
pub struct Histogram {
    /// Counts per bin; bin `b` holds values in `[min + b·bin_width, min + (b+1)·bin_width)`
    /// (the last bin also holds `max`).
    pub counts: Vec<u64>,
    /// Smallest finite value.
    pub min: f64,
    /// Largest finite value.
    pub max: f64,
    /// Width of a bin in raw units (1 for exact integer bins).
    pub bin_width: f64,
    /// `true` when every bin holds exactly one integer value (`min + b`).
    pub exact: bool,
    /// Number of finite values counted.
    pub total: u64,
}

impl Histogram {
    /// The value a bin stands for: its integer for exact bins, else its centre.
    pub fn bin_value(&self, bin: usize) -> f64 {
        if self.exact {
            self.min + bin as f64
        } else {
            (self.min + (bin as f64 + 0.5) * self.bin_width).min(self.max)
        }
    }

    /// The smallest bin value `v` such that at least a fraction `q` of the values are `≤ v`.
    pub fn quantile(&self, q: f64) -> f64 {
        let target = (q.clamp(0.0, 1.0) * self.total as f64).ceil().max(1.0) as u64;
        let mut cumulative = 0_u64;
        for (bin, &count) in self.counts.iter().enumerate() {
            cumulative += count;
            if cumulative >= target {
                return self.bin_value(bin);
            }
        }
        self.max
    }

    /// The bin that [`Self::quantile`]`(q)` returns the value of.
    fn quantile_bin(&self, q: f64) -> usize {
        let target = (q.clamp(0.0, 1.0) * self.total as f64).ceil().max(1.0) as u64;
        let mut cumulative = 0_u64;
        for (bin, &count) in self.counts.iter().enumerate() {
            cumulative += count;
            if cumulative >= target {
                return bin;
            }
        }
        self.counts.len() - 1
    }

    /// The fullest bin (the first of equals): the background level of a confocal stack.
    fn mode_bin(&self) -> usize {
        let mut mode = 0;
        for (bin, &count) in self.counts.iter().enumerate() {
            if count > self.counts[mode] {
                mode = bin;
            }
        }
        mode
    }

    /// The triangle threshold (Zack, Rogers & Latt 1977) between bins `peak < end`: the value
    /// of the bin lying farthest below the straight line from `(peak, counts[peak])` to
    /// `(end, counts[end])`, both axes scaled to `[0, 1]` (bins by `end − peak`, counts by the
    /// peak's), so the answer does not depend on the bin width. Made for a histogram whose
    /// background is a peak at one end with a long falling tail: the threshold sits where the
    /// tail flattens out. `None` when no bin lies below the line.
    pub fn triangle(&self, peak: usize, end: usize) -> Option<f64> {
        let peak_count = self.counts.get(peak).copied().filter(|&c| c > 0)? as f64;
        if end <= peak || end >= self.counts.len() {
            return None;
        }
        let span = (end - peak) as f64;
        let drop = self.counts[end] as f64 / peak_count - 1.0;
        let norm = drop.hypot(1.0);
        let mut best: Option<(usize, f64)> = None;
        for bin in peak + 1..end {
            let x = (bin - peak) as f64 / span;
            let y = self.counts[bin] as f64 / peak_count;
            let below = (1.0 + drop * x - y) / norm;
            if below > best.map_or(0.0, |b| b.1) {
                best = Some((bin, below));
            }
        }
        best.map(|(bin, _)| self.bin_value(bin))
    }

    /// The smallest bin value whose cumulative count reaches `target`.
    fn value_at_count(&self, target: f64) -> f64 {
        let mut cumulative = 0_u64;
        for (bin, &count) in self.counts.iter().enumerate() {
            cumulative += count;
            if cumulative as f64 >= target {
                return self.bin_value(bin);
            }
        }
        self.max
    }

    /// The background level (the histogram's mode) and an estimate of its noise standard
    /// deviation σ, the larger of two estimates:
    /// * dark side: half the background lies below the mode and 15.87 % of it below
    ///   `mode − σ` (Gaussian noise), so `σ = mode − Q(0.3173 · F(mode))`, `F(mode)` the count
    ///   below the mode's centre. Objects are brighter than the background, so this side is
    ///   pure noise; it also copes with quantised data (a detector gain > 1 leaves every n-th
    ///   value empty).
    /// * bright side: the half width at half maximum, `σ = HWHM / √(2 ln 2)`, for a
    ///   background clipped at the lowest value (no dark side).
    pub fn background_and_noise(&self) -> (f64, f64) {
        let mode = self.mode_bin();
        let mode_value = self.bin_value(mode);

        let below: u64 = self.counts[..mode].iter().sum();
        let below_centre = below as f64 + 0.5 * self.counts[mode] as f64;
        let target = 0.3173 * below_centre;
        let sigma_dark = if target >= 1.0 {
            (mode_value - self.value_at_count(target)).max(0.0)
        } else {
            0.0
        };

        let half = self.counts[mode] / 2;
        let crossing = self
            .counts
            .iter()
            .enumerate()
            .skip(mode + 1)
            .find(|&(_, &count)| count <= half)
            .map_or(self.counts.len() - 1, |(bin, _)| bin);
        let hwhm = (self.bin_value(crossing) - mode_value).max(0.0);
        let sigma_bright = hwhm / (2.0 * std::f64::consts::LN_2).sqrt();

        (mode_value, sigma_dark.max(sigma_bright))
    }
}

/// Finite `(min, max)` of a slice, or `None` when it holds no finite value.
fn finite_range<T: Copy + Into<f64> + Send + Sync>(values: &[T]) -> Option<(f64, f64)> {
    values
        .par_chunks(CHUNK)
        .map(|chunk| {
            let mut range: Option<(f64, f64)> = None;
            for &v in chunk {
                let v: f64 = v.into();
                if v.is_finite() {
                    range = Some(range.map_or((v, v), |(lo, hi)| (lo.min(v), hi.max(v))));
                }
            }
            range
        })
        .reduce(
            || None,
            |a, b| match (a, b) {
                (Some((a0, a1)), Some((b0, b1))) => Some((a0.min(b0), a1.max(b1))),
                (x, None) | (None, x) => x,
            },
        )
}

/// Histogram of the finite values of a slice with `n_bins` bins of `bin_width` from `min`.
fn fill<T: Copy + Into<f64> + Send + Sync>(
    values: &[T],
    min: f64,
    bin_width: f64,
    n_bins: usize,
) -> Vec<u64> {
    let last = n_bins - 1;
    count_bins(values, n_bins, |v| {
        let v: f64 = v.into();
        // `as usize` saturates: values at or below `min` land in bin 0.
        v.is_finite()
            .then(|| (((v - min) / bin_width) as usize).min(last))
    })
}

/// Values counted a chunk at a time into `u32` counts by [`count_offsets`] (fewer than 2³²).
const SMALL_CHUNK: usize = 1 << 22;

/// The counts of `values` per offset `bin(v)` in `0..n` (a power of two; an offset past
/// it wraps, which the small integer types never give), in parallel chunks. A chunk counts
/// into four interleaved tables, so runs of one value (a stack's background) do not wait on
/// their own count's last increment, then adds them up.
fn count_offsets<T: Copy + Send + Sync>(
    values: &[T],
    n: usize,
    bin: impl Fn(T) -> usize + Sync,
) -> Vec<u64> {
    debug_assert!(n.is_power_of_two());
    let mask = n - 1;
    let count_chunk = |total: &mut Vec<u64>, chunk: &[T]| {
        let mut four = vec![0_u32; 4 * n];
        let (t0, rest) = four.split_at_mut(n);
        let (t1, rest) = rest.split_at_mut(n);
        let (t2, t3) = rest.split_at_mut(n);
        let mut quads = chunk.chunks_exact(4);
        for q in &mut quads {
            t0[bin(q[0]) & mask] += 1;
            t1[bin(q[1]) & mask] += 1;
            t2[bin(q[2]) & mask] += 1;
            t3[bin(q[3]) & mask] += 1;
        }
        for &v in quads.remainder() {
            t0[bin(v) & mask] += 1;
        }
        for (i, c) in total.iter_mut().enumerate() {
            *c += u64::from(t0[i]) + u64::from(t1[i]) + u64::from(t2[i]) + u64::from(t3[i]);
        }
    };
    counted_in_chunks(values, SMALL_CHUNK, n, count_chunk)
}

/// `n` counts of `values`, `count` adding each chunk of `chunk` values to a thread's counts,
/// the threads' counts then summed.
fn counted_in_chunks<T: Sync>(
    values: &[T],
    chunk: usize,
    n: usize,
    count: impl Fn(&mut Vec<u64>, &[T]) + Sync,
) -> Vec<u64> {
    values
        .par_chunks(chunk)
        .fold(
            || vec![0_u64; n],
            |mut counts, part| {
                count(&mut counts, part);
                counts
            },
        )
        .reduce(
            || vec![0_u64; n],
            |mut a, b| {
                for (x, y) in a.iter_mut().zip(&b) {
                    *x += y;
                }
                a
            },
        )
}

/// Counts of `n_bins` bins, each value in the bin `bin` gives (none, or one past the last:
/// not counted), in parallel chunks.
fn count_bins<T: Copy + Send + Sync>(
    values: &[T],
    n_bins: usize,
    bin: impl Fn(T) -> Option<usize> + Sync,
) -> Vec<u64> {
    counted_in_chunks(values, CHUNK, n_bins, |counts, chunk| {
        for &v in chunk {
            if let Some(c) = bin(v).and_then(|b| counts.get_mut(b)) {
                *c += 1;
            }
        }
    })
}

fn histogram_of<T: Copy + Into<f64> + Send + Sync>(
    values: &[T],
    integer: bool,
) -> Option<Histogram> {
    let (min, max) = finite_range(values)?;
    let span = max - min;
    let (exact, n_bins, bin_width) = if integer && span < MAX_BINS as f64 {
        (true, span as usize + 1, 1.0)
    } else if span > 0.0 {
        (false, MAX_BINS, span / MAX_BINS as f64)
    } else {
        // A constant float channel: one bin.
        (false, 1, 1.0)
    };
    let counts = fill(values, min, bin_width, n_bins);
    let total = counts.iter().sum();
    Some(Histogram {
        counts,
        min,
        max,
        bin_width,
        exact,
        total,
    })
}

/// Histogram of 8- or 16-bit integers in one pass: one bin per possible value (`value −
/// type_min`), then trimmed to the occupied range.
fn histogram_small_int<T: Copy + Into<i64> + Send + Sync>(
    values: &[T],
    type_min: f64,
    n_values: usize,
) -> Option<Histogram> {
    // Every value is an integer in `type_min .. type_min + n_values`: its bin is its offset,
    // found without the division of [`fill`] (the same counts).
    let offset = -type_min as i64;
    let full = count_offsets(values, n_values, |v| (v.into() + offset) as usize);
    let first = full.iter().position(|&c| c > 0)?;
    let last = full.iter().rposition(|&c| c > 0)?;
    let counts = full[first..=last].to_vec();
    let total = counts.iter().sum();
    Some(Histogram {
        counts,
        min: type_min + first as f64,
        max: type_min + last as f64,
        bin_width: 1.0,
        exact: true,
        total,
    })
}

/// The histogram of a channel's finite raw values, or `None` when it has none.
pub fn histogram(data: &ChannelData) -> Option<Histogram> {
    match data {
        ChannelData::U8(v) => histogram_small_int(v, 0.0, 1 << 8),
        ChannelData::U16(v) => histogram_small_int(v, 0.0, 1 << 16),
        ChannelData::I8(v) => histogram_small_int(v, -128.0, 1 << 8),
        ChannelData::I16(v) => histogram_small_int(v, -32768.0, 1 << 16),
        ChannelData::U32(v) => histogram_of(v, true),
        ChannelData::I32(v) => histogram_of(v, true),
        ChannelData::F32(v) => histogram_of(v, false),
        ChannelData::F64(v) => histogram_of(v, false),
    }
}

/// The default display window `[lo, hi]` (raw units) of a grey-value channel.
///
/// * `lo` = background + 3σ: the histogram's mode (the background of a confocal stack is its
///   most common value) plus three times the noise estimated from the mode's two sides
///   ([`Histogram::background_and_noise`]), so background noise maps to density 0.
///   When the mode is the lowest value (a background clipped at 0, as offset-subtracted or
///   deconvolved stacks have it: a spike at the minimum and a long falling tail, no noise
///   peak to measure) `lo` is instead the triangle threshold ([`Histogram::triangle`]) from
///   the mode to the 99.9 % quantile, where that tail flattens out;
/// * `hi` = the 99.9 % quantile, so the brightest 0.1 % saturate (as ImageJ's auto contrast
///   does) and single hot pixels do not set the scale.
///
/// Fallbacks keep `lo < hi`: when `hi ≤ lo` (a very sparse specimen) `hi` becomes the
/// maximum; when still `hi ≤ lo` the window is `[min, max]`; a constant channel (or one
/// without any finite value) gets `[v, v + 1]` (all density 0).
pub fn default_window(data: &ChannelData) -> [f64; 2] {
    let Some(hist) = histogram(data) else {
        return [0.0, 1.0];
    };
    let (background, noise) = hist.background_and_noise();
    let hi_bin = hist.quantile_bin(HI_QUANTILE);
    let clipped = hist.mode_bin() == 0;
    let lo = clipped
        .then(|| hist.triangle(0, hi_bin))
        .flatten()
        .unwrap_or(background + LO_NOISE_SIGMAS * noise);
    let mut hi = hist.bin_value(hi_bin);
    if hi <= lo {
        hi = hist.max;
    }
    if hi > lo {
        [lo, hi]
    } else if hist.max > hist.min {
        [hist.min, hist.max]
    } else {
        [hist.min, hist.min + 1.0]
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn small_integers_are_counted_as_one_by_one_would() {
        // Runs of one value (a background), a spread, both ends of each type, and lengths that
        // leave every remainder of the four tables.
        let pattern = |i: usize| -> i64 {
            match i % 11 {
                0..=5 => 3,
                6 => -1,
                7 => 0,
                8 => i64::MAX,
                9 => i64::MIN,
                _ => (i * 37 % 251) as i64,
            }
        };
        for len in [1usize, 2, 3, 4, 5, 1000, 4097] {
            let naive = |values: Vec<i64>| {
                let mut counts = std::collections::BTreeMap::new();
                for v in values {
                    *counts.entry(v).or_insert(0u64) += 1;
                }
                counts
            };
            let of = |h: Histogram| {
                (0..h.counts.len())
                    .filter(|&b| h.counts[b] > 0)
                    .map(|b| ((h.min + b as f64) as i64, h.counts[b]))
                    .collect::<std::collections::BTreeMap<_, _>>()
            };
            let u8s: Vec<u8> = (0..len).map(|i| pattern(i).clamp(0, 255) as u8).collect();
            let u16s: Vec<u16> = (0..len)
                .map(|i| pattern(i).clamp(0, 65535) as u16)
                .collect();
            let i8s: Vec<i8> = (0..len)
                .map(|i| pattern(i).clamp(-128, 127) as i8)
                .collect();
            let i16s: Vec<i16> = (0..len)
                .map(|i| pattern(i).clamp(-32768, 32767) as i16)
                .collect();
            let expect_u8 = naive(u8s.iter().map(|&v| i64::from(v)).collect());
            let expect_u16 = naive(u16s.iter().map(|&v| i64::from(v)).collect());
            let expect_i8 = naive(i8s.iter().map(|&v| i64::from(v)).collect());
            let expect_i16 = naive(i16s.iter().map(|&v| i64::from(v)).collect());
            let h = |d: ChannelData| histogram(&d).expect("values");
            assert_eq!(of(h(ChannelData::U8(u8s))), expect_u8, "u8, {len}");
            assert_eq!(of(h(ChannelData::U16(u16s))), expect_u16, "u16, {len}");
            assert_eq!(of(h(ChannelData::I8(i8s))), expect_i8, "i8, {len}");
            assert_eq!(of(h(ChannelData::I16(i16s))), expect_i16, "i16, {len}");
        }
    }

    #[test]
    fn exact_bins_and_quantiles_for_integers() {
        let data: Vec<u16> = (0..1000).map(|i| (i % 100) as u16 + 50).collect();
        let h = histogram(&ChannelData::U16(data)).unwrap();
        assert!(h.exact);
        assert_eq!(h.counts.len(), 100);
        assert_eq!(h.total, 1000);
        assert_eq!(h.quantile(0.5), 99.0);
        assert_eq!(h.quantile(1.0), 149.0);
        assert_eq!(h.quantile(0.0), 50.0);
    }

    #[test]
    fn small_integers_count_as_the_general_histogram_does() {
        // A spike, a tail and both ends of each type, over several chunks.
        let n = 3 * CHUNK + 17;
        let wave = |i: usize| ((i * 7919) % 2003) as i64;
        let u16s: Vec<u16> = (0..n).map(|i| (wave(i) * 32 % 65536) as u16).collect();
        let i16s: Vec<i16> = (0..n).map(|i| (wave(i) - 1000) as i16).collect();
        let u8s: Vec<u8> = (0..n).map(|i| (wave(i) % 256) as u8).collect();
        let i8s: Vec<i8> = (0..n).map(|i| (wave(i) % 256 - 128) as i8).collect();
        for (data, general) in [
            (ChannelData::U16(u16s.clone()), histogram_of(&u16s, true)),
            (ChannelData::I16(i16s.clone()), histogram_of(&i16s, true)),
            (ChannelData::U8(u8s.clone()), histogram_of(&u8s, true)),
            (ChannelData::I8(i8s.clone()), histogram_of(&i8s, true)),
        ] {
            let (a, b) = (histogram(&data).expect("values"), general.expect("values"));
            assert_eq!(
                (a.min, a.max, a.exact, a.total, a.bin_width),
                (b.min, b.max, b.exact, b.total, b.bin_width)
            );
            assert!(a.counts == b.counts);
        }
    }

    #[test]
    fn nan_is_skipped_and_floats_get_fine_bins() {
        let mut data: Vec<f32> = (0..10_000).map(|i| i as f32 / 10.0).collect();
        data.push(f32::NAN);
        data.push(f32::INFINITY);
        let h = histogram(&ChannelData::F32(data)).unwrap();
        assert_eq!(h.total, 10_000);
        assert_eq!(h.max, 999.9_f32 as f64);
        assert!((h.quantile(0.999) - 999.0).abs() < 0.1);
        assert!(histogram(&ChannelData::F64(vec![f64::NAN; 3])).is_none());
    }

    #[test]
    fn window_sits_above_noisy_background_and_below_the_top() {
        // Background 100 ± a few counts (deterministic pseudo-noise), 5 % bright object.
        let mut data = Vec::new();
        for i in 0..100_000_u32 {
            // A sum of four hashed uniforms 0..7: roughly Gaussian, mean 14, σ ≈ 4.6.
            let h = i.wrapping_mul(2_654_435_761);
            let noise = ((h >> 29) + ((h >> 26) & 7) + ((h >> 23) & 7) + ((h >> 20) & 7)) as u16;
            data.push(if i % 20 == 0 {
                2000 + noise * 5
            } else {
                86 + noise
            });
        }
        let [lo, hi] = default_window(&ChannelData::U16(data));
        assert!((2000.0..=2150.0).contains(&hi), "hi {hi}");
        // Background 100 ± 4.6: lo about 3σ above it.
        assert!((108.0..=125.0).contains(&lo), "lo {lo}");
    }

    #[test]
    fn quantised_background_is_not_taken_as_noise_free() {
        // A detector with gain 8: only every 8th value occurs.
        let data: Vec<u16> = (0..10_000_u32)
            .map(|i| {
                let background = 100 + 8 * [0, 1, 1, 2, 2, 2, 3, 3, 4, 5][(i % 10) as usize];
                if i % 97 == 0 { 3000 } else { background }
            })
            .collect();
        let [lo, _] = default_window(&ChannelData::U16(data));
        assert!(lo > 120.0, "lo {lo}");
    }

    #[test]
    fn a_background_clipped_at_zero_is_cut_where_its_tail_flattens() {
        // Offset-subtracted data: a fifth of the voxels at 0, the rest of the background an
        // exponential tail of mean 30 (deterministic: value = −30·ln u), 3 % objects at
        // 3000–4000.
        let data: Vec<u16> = (0..100_000_u32)
            .map(|i| {
                let u = (f64::from(i.wrapping_mul(2_654_435_761) >> 8) + 0.5) / f64::from(1 << 24);
                if i % 33 == 0 {
                    3000 + (u * 1000.0) as u16
                } else if i % 5 == 0 {
                    0
                } else {
                    (-30.0 * u.ln()) as u16
                }
            })
            .collect();
        let [lo, hi] = default_window(&ChannelData::U16(data.clone()));
        // Above nine in ten of the tail's voxels (its 90th percentile is 30·ln 10 ≈ 69), far
        // below the objects.
        assert!((69.0..1000.0).contains(&lo), "lo {lo}");
        assert!((3000.0..=4000.0).contains(&hi), "hi {hi}");
        // The noise-peak rule would put lo at 3 (the spike's half width is one value).
        let h = histogram(&ChannelData::U16(data)).unwrap();
        let (background, noise) = h.background_and_noise();
        assert!(background + LO_NOISE_SIGMAS * noise < 5.0);
    }

    #[test]
    fn signed_small_integers_keep_their_values() {
        let h = histogram(&ChannelData::I16(vec![-5, -5, 3, 7])).unwrap();
        assert_eq!((h.min, h.max, h.total), (-5.0, 7.0, 4));
        assert_eq!(h.counts.len(), 13);
        assert_eq!(h.quantile(0.5), -5.0);
        assert_eq!(h.quantile(0.75), 3.0);
        let h = histogram(&ChannelData::I8(vec![-128, 127])).unwrap();
        assert_eq!((h.min, h.max), (-128.0, 127.0));
        assert!(histogram(&ChannelData::U16(vec![])).is_none());
    }

    #[test]
    fn degenerate_channels_get_a_valid_window() {
        assert_eq!(default_window(&ChannelData::U8(vec![7; 10])), [7.0, 8.0]);
        let mask: Vec<u8> = (0..1000).map(|i| u8::from(i % 50 == 0)).collect();
        let [lo, hi] = default_window(&ChannelData::U8(mask));
        assert!(lo < hi && hi == 1.0, "[{lo}, {hi}]");
        assert_eq!(default_window(&ChannelData::F32(vec![])), [0.0, 1.0]);
    }
}
