//! The kernel's attenuation `e^x` and segment weight, in `f32` one value at a time and
//! [`LANES`] at a time (`wide`'s SIMD vectors): the same operations in the same order, so a
//! sample is the same bits whichever form computes it (the specialised walk takes its
//! occupied samples a group at a time, every other walk one at a time).

use wide::{f32x8, u32x8};

/// Samples a vector holds.
pub const LANES: usize = 8;

/// A vector of [`LANES`] `f32`.
pub type Lanes = f32x8;

/// 1.5·2²³: adding it to a float of magnitude below 2²² rounds it to an integer (to nearest,
/// ties to even), which the sum's low mantissa bits then hold.
const ROUND: f32 = 12_582_912.0;
/// `ln 2` in two parts (Cephes): `n·LN2_HI` is exact for the `n` that occur.
const LN2_HI: f32 = 0.693_359_4;
const LN2_LO: f32 = -2.121_944_4e-4;
/// Cephes' `expf` polynomial on `[−ln 2/2, ln 2/2]`, highest degree first.
const P: [f32; 6] = [
    1.987_569_1e-4,
    1.398_199_9e-3,
    8.333_452e-3,
    4.166_579_6e-2,
    0.166_666_65,
    0.5,
];
/// The arguments are clamped to `[X_MIN, X_MAX]`: `e^X_MIN` ≈ 1.2·10⁻³⁸ (the least normal
/// `2ⁿ` the scaling makes; a ray attenuated so far shows nothing more).
const X_MIN: f32 = -87.3;
const X_MAX: f32 = 88.0;
/// The bits of `ROUND` less the exponent bias: `k.to_bits() − EXP_BITS` is `n + 127`.
const EXP_BITS: u32 = 0x4b40_0000 - 127;

/// `e^x` within about an ulp of libm's `expf` for `x` in `[X_MIN, X_MAX]` (clamped outside):
/// `2ⁿ·p(r)`, `n` the nearest integer to `x/ln 2`, `r = x − n·ln 2`.
#[inline(always)]
pub fn exp(x: f32) -> f32 {
    let x = x.clamp(X_MIN, X_MAX);
    let k = x * std::f32::consts::LOG2_E + ROUND;
    let n = k - ROUND;
    let r = (x - n * LN2_HI) - n * LN2_LO;
    let mut p = P[0];
    for c in &P[1..] {
        p = p * r + c;
    }
    let e = (p * r) * r + r + 1.0;
    e * f32::from_bits(k.to_bits().wrapping_sub(EXP_BITS) << 23)
}

/// [`exp`] of every lane (the same bits; a NaN, which no attenuation is, reads as `X_MIN`
/// here and stays NaN there).
#[inline(always)]
pub fn exp_lanes(x: Lanes) -> Lanes {
    let x = x.max(Lanes::splat(X_MIN)).min(Lanes::splat(X_MAX));
    let k = x * std::f32::consts::LOG2_E + ROUND;
    let n = k - ROUND;
    let r = (x - n * LN2_HI) - n * LN2_LO;
    let mut p = Lanes::splat(P[0]);
    for &c in &P[1..] {
        p = p * r + c;
    }
    let e = (p * r) * r + r + 1.0;
    e * Lanes::from_bits((k.to_bits() - u32x8::splat(EXP_BITS)) << 23)
}

/// `(1 − e^{−σΔ})/σ` given `e = e^{−σΔ}`: exact for small `σΔ` by its series, `Δ` at σ = 0.
#[inline(always)]
pub fn weight(sigma: f32, delta: f32, e: f32) -> f32 {
    let x = sigma * delta;
    if x < 1e-3 {
        delta * (1.0 - x * (0.5 - x * (1.0 / 6.0)))
    } else {
        (1.0 - e) / sigma
    }
}

/// [`weight`] of every lane (both sides computed, one taken).
#[inline(always)]
pub fn weight_lanes(sigma: Lanes, delta: Lanes, e: Lanes) -> Lanes {
    let x = sigma * delta;
    let series = delta * (1.0 - x * (0.5 - x * (1.0 / 6.0)));
    let exact = (1.0 - e) / sigma;
    x.simd_lt(Lanes::splat(1e-3)).select(series, exact)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Arguments across the range: a dense sweep, the ends, the halfway points of the
    /// rounding to `n`, tiny and zero arguments.
    fn arguments() -> Vec<f32> {
        let mut x: Vec<f32> = (0..=200_000).map(|k| -90.0 + k as f32 * 9.0e-4).collect();
        x.extend((0..=2_000).map(|k| -(k as f32) * 1e-6));
        for n in -126..=127 {
            let half = (n as f32 + 0.5) * std::f32::consts::LN_2;
            x.extend([half, f32::from_bits(half.to_bits() + 1), half.next_down()]);
        }
        x.extend([0.0, -0.0, X_MIN, X_MAX, -1e-30, 1e-30, -1e3, 1e3]);
        x
    }

    #[test]
    fn exp_is_within_two_ulps_of_the_exact_value() {
        for x in arguments() {
            let c = x.clamp(X_MIN, X_MAX);
            let want = f64::from(c).exp();
            let got = f64::from(exp(x));
            assert!(
                (got - want).abs() <= 2.0 * f64::from(f32::EPSILON) * want,
                "e^{x}: {got:e} against {want:e}"
            );
        }
        assert_eq!(exp(0.0), 1.0);
        assert_eq!(exp(-0.0), 1.0);
    }

    #[test]
    fn the_lanes_are_the_same_bits_as_one_value_at_a_time() {
        let x = arguments();
        for chunk in x.chunks_exact(LANES) {
            let lanes: [f32; LANES] = chunk.try_into().expect("a chunk of LANES");
            let got = exp_lanes(Lanes::from_array(lanes)).to_array();
            for (x, g) in lanes.iter().zip(got) {
                assert_eq!(g.to_bits(), exp(*x).to_bits(), "e^{x}");
            }
        }
        let sigma = [0.0, 1e-9, 1e-4, 2e-3, 0.5, 3.0, 40.0, 1e3];
        let delta = [1.0, 0.3, 2.0, 0.5, 1.0, 0.01, 1.7, 0.25];
        let e: [f32; LANES] = std::array::from_fn(|l| exp(-sigma[l] * delta[l]));
        let got = weight_lanes(
            Lanes::from_array(sigma),
            Lanes::from_array(delta),
            Lanes::from_array(e),
        )
        .to_array();
        for l in 0..LANES {
            let want = weight(sigma[l], delta[l], e[l]);
            assert_eq!(got[l].to_bits(), want.to_bits(), "σ = {}", sigma[l]);
        }
    }
}
