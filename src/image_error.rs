//! The image difference of SPEC §5 (the paper's Eq. 1).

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

#[cfg(test)]
mod tests {
    use super::*;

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
