//! What this machine's memory lets a render read: the bandwidth of a parallel read of a
//! buffer far larger than the caches, and the channel-samples per second per core it would
//! feed if every sample fetched all it reads from memory (no reuse between samples: the
//! bound of a kernel that is memory-bound), for `bench perf`'s `full_render_rate` to be read
//! beside.

use crate::memory::{MemoryError, try_vec_with};
use crate::viewing::Interp;
use rayon::prelude::*;
use std::time::Instant;

/// The bytes read: 256 MiB, 16× the last-level cache of this machine (16 MiB), so nearly
/// every line comes from memory.
pub const BUFFER_BYTES: usize = 256 << 20;

/// Words a parallel task sums (512 KiB): enough for the hardware prefetchers to stream.
const TASK_WORDS: usize = 1 << 16;

/// The median over `runs` (at least 3) of a parallel read of [`BUFFER_BYTES`] on every rayon
/// thread, GB/s (10⁹ bytes). The buffer is written once first (so its pages are mapped) and
/// is freed on return.
pub fn read_gb_per_s(runs: u32) -> Result<f64, MemoryError> {
    let words = BUFFER_BYTES / size_of::<u64>();
    let buffer = try_vec_with(words, "the bandwidth buffer", |i| i as u64)?;
    let mut rates: Vec<f64> = (0..runs.max(3))
        .map(|_| {
            let start = Instant::now();
            let sum = buffer
                .par_chunks(TASK_WORDS)
                .map(|c| c.iter().fold(0u64, |a, &x| a.wrapping_add(x)))
                .reduce(|| 0, u64::wrapping_add);
            let seconds = start.elapsed().as_secs_f64();
            std::hint::black_box(sum);
            BUFFER_BYTES as f64 / seconds.max(1e-9) / 1e9
        })
        .collect();
    rates.sort_by(f64::total_cmp);
    Ok(rates[rates.len() / 2])
}

/// Bytes one channel-sample of `interp` reads when nothing is reused between samples: its
/// corner voxels of `raw_bytes` each, and its share of the light at the same corners (u16,
/// one field shared by `channels`).
pub fn bytes_per_channel_sample(interp: Interp, raw_bytes: usize, channels: usize) -> f64 {
    let corners = match interp {
        Interp::Template | Interp::Nearest => 1,
        Interp::Bilinear => 4,
        Interp::Trilinear | Interp::Reference => 8,
    };
    let light = corners * size_of::<u16>();
    (corners * raw_bytes) as f64 + light as f64 / channels.max(1) as f64
}

/// The channel-samples per second per core (millions) that `gb_per_s` feeds over `threads`
/// at `bytes` a channel-sample.
pub fn fed_rate(gb_per_s: f64, bytes: f64, threads: usize) -> f64 {
    gb_per_s * 1e9 / bytes.max(1e-9) / threads.max(1) as f64 / 1e6
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_bilinear_u16_sample_of_two_channels_reads_twelve_bytes() {
        // 4 corners × 2 bytes, and half of 4 light corners × 2 bytes.
        assert_eq!(bytes_per_channel_sample(Interp::Bilinear, 2, 2), 12.0);
        assert_eq!(bytes_per_channel_sample(Interp::Trilinear, 1, 1), 24.0);
        assert_eq!(bytes_per_channel_sample(Interp::Nearest, 4, 2), 5.0);
        // 12 GB/s over 2 threads at 12 bytes: 500 M channel-samples/s per core.
        assert!((fed_rate(12.0, 12.0, 2) - 500.0).abs() < 1e-9);
    }

    #[test]
    fn the_bandwidth_is_a_positive_finite_rate() {
        let gb = read_gb_per_s(3).expect("256 MiB");
        assert!(gb.is_finite() && gb > 0.0, "{gb}");
    }
}
