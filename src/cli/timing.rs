//! Timing helpers of the benches: the best of several runs, durations in ms.

use anyhow::Context as _;
use std::time::{Duration, Instant};

/// Longest a measurement is repeated for: after the run that passes it, no more runs.
const MAX_TIMED: Duration = Duration::from_secs(5);

/// Time `f`: the best of `runs` runs (fewer once the runs so far took [`MAX_TIMED`]), with the
/// last run's result.
pub fn best_of<T>(
    runs: u32,
    mut f: impl FnMut() -> anyhow::Result<T>,
) -> anyhow::Result<(Duration, T)> {
    let mut best = Duration::MAX;
    let mut spent = Duration::ZERO;
    let mut last = None;
    for _ in 0..runs.max(1) {
        let start = Instant::now();
        let out = f()?;
        let took = start.elapsed();
        best = best.min(took);
        spent += took;
        last = Some(out);
        if spent > MAX_TIMED {
            break;
        }
    }
    let out = last.context("no run")?;
    Ok((best, out))
}

/// A duration in milliseconds.
pub fn ms(d: Duration) -> f64 {
    d.as_secs_f64() * 1e3
}
