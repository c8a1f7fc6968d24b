//! The image difference of SPEC §5 (the paper's Eq. 1), and how it is spread over the pixels.

/// Mean over pixels of `(|ΔR| + |ΔG| + |ΔB|)/3` as a percentage of 255. Both images are
/// packed 8-bit RGB of the same length.
pub fn eq1_percent(a: &[u8], b: &[u8]) -> f64 {
    assert_eq!(a.len(), b.len(), "images differ in size");
    if a.is_empty() {
        return 0.0;
    }
    let sum: u64 = a
        .iter()
        .zip(b)
        .map(|(&x, &y)| u64::from(x.abs_diff(y)))
        .sum();
    // Sum over components / (3·pixels) = sum / len.
    100.0 * sum as f64 / (a.len() as f64 * 255.0)
}

/// Eq. 1 of two images and the 99th percentile of its per-pixel terms: a mean hides a local
/// failure (a seam, a missing structure) that the tail shows.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct ErrorStats {
    /// Eq. 1: the mean over pixels of `(|ΔR| + |ΔG| + |ΔB|)/3`, % of 255.
    pub mean_pct: f64,
    /// The 99th percentile (nearest rank) of the per-pixel `(|ΔR| + |ΔG| + |ΔB|)/3`, % of 255:
    /// the error that 1 % of the pixels reach or exceed.
    pub p99_pct: f64,
}

/// [`ErrorStats`] of two packed 8-bit RGB images of the same length (whole pixels). The
/// per-pixel sums `|ΔR| + |ΔG| + |ΔB|` are whole numbers 0..=765, so the percentile is exact
/// from their histogram.
pub fn eq1_stats(a: &[u8], b: &[u8]) -> ErrorStats {
    assert_eq!(a.len(), b.len(), "images differ in size");
    assert_eq!(a.len() % 3, 0, "images are packed RGB");
    let pixels = a.len() / 3;
    if pixels == 0 {
        return ErrorStats::default();
    }
    let mut counts = [0u64; 766];
    for (p, q) in a.chunks_exact(3).zip(b.chunks_exact(3)) {
        let sum: usize = p
            .iter()
            .zip(q)
            .map(|(&x, &y)| usize::from(x.abs_diff(y)))
            .sum();
        counts[sum] += 1;
    }
    // Nearest rank: the smallest sum with at least ⌈0.99·N⌉ pixels at or below it.
    let rank = (0.99 * pixels as f64).ceil().max(1.0) as u64;
    let mut seen = 0;
    let mut p99_sum = 765;
    for (sum, &n) in counts.iter().enumerate() {
        seen += n;
        if seen >= rank {
            p99_sum = sum;
            break;
        }
    }
    let pct_of_sum = |s: f64| 100.0 * s / (3.0 * 255.0);
    ErrorStats {
        mean_pct: eq1_percent(a, b),
        p99_pct: pct_of_sum(p99_sum as f64),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn p99_is_the_tail_the_mean_hides() {
        // 200 pixels, two of them (1 %) off by 255 in every component, one by 30 in red.
        let a = vec![0u8; 600];
        let mut b = a.clone();
        b[..6].fill(255);
        b[9] = 30;
        let s = eq1_stats(&a, &b);
        assert!((s.mean_pct - eq1_percent(&a, &b)).abs() < 1e-12);
        assert!((s.mean_pct - 100.0 * (6.0 * 255.0 + 30.0) / (600.0 * 255.0)).abs() < 1e-12);
        // Rank ⌈0.99·200⌉ = 198: the 198th smallest is the red pixel's 30/3/255.
        assert!((s.p99_pct - 100.0 * 30.0 / 765.0).abs() < 1e-12, "{s:?}");
        // With 3 pixels off by 255 the 198th smallest is one of them: 100 %.
        b[6..9].fill(255);
        assert_eq!(eq1_stats(&a, &b).p99_pct, 100.0);
        assert_eq!(eq1_stats(&a, &a), ErrorStats::default());
    }

    #[test]
    fn eq1_of_full_swing_is_100() {
        assert_eq!(eq1_percent(&[0, 0, 0], &[255, 255, 255]), 100.0);
        assert_eq!(eq1_percent(&[10, 20, 30], &[10, 20, 30]), 0.0);
        assert!(
            (eq1_percent(&[0, 0, 0, 0, 0, 0], &[3, 0, 0, 0, 0, 0]) - 100.0 * 3.0 / 1530.0).abs()
                < 1e-12
        );
    }
}
