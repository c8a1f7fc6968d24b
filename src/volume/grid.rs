//! The one sampling convention of SPEC §1, stated once (STYLE habit 7).
//!
//! Voxel `(i, j, k)` has its centre at `((i+½)·sx, (j+½)·sy, (k+½)·sz)` µm in volume
//! coordinates (box corner at 0). A point's *index coordinates* are `q = p/s − ½`, so voxel
//! centres sit on integers. Inside the box `[0, n·s]`, interpolation clamps to the edge voxels
//! (a uniform volume is uniform up to the box faces); outside the box every density is 0.

/// Index coordinates `q = p/s − ½` of a point `p` µm (volume frame).
#[inline]
pub fn index_coords(pos_um: [f64; 3], spacing_um: [f64; 3]) -> [f64; 3] {
    [
        pos_um[0] / spacing_um[0] - 0.5,
        pos_um[1] / spacing_um[1] - 0.5,
        pos_um[2] / spacing_um[2] - 0.5,
    ]
}

/// The point (µm, volume frame) of index coordinates `q`.
#[inline]
pub fn pos_from_index(q: [f64; 3], spacing_um: [f64; 3]) -> [f64; 3] {
    [
        (q[0] + 0.5) * spacing_um[0],
        (q[1] + 0.5) * spacing_um[1],
        (q[2] + 0.5) * spacing_um[2],
    ]
}

/// Is index-coordinate point `q` inside the box `[−½, n − ½]` per axis (faces included)?
#[inline]
pub fn inside_box(q: [f64; 3], dims: [usize; 3]) -> bool {
    (0..3).all(|a| q[a] >= -0.5 && q[a] <= dims[a] as f64 - 0.5)
}

/// The two axes other than `p`, ascending: the in-plane axes of planes perpendicular to `p`.
#[inline]
pub fn other_axes(p: usize) -> [usize; 2] {
    match p {
        0 => [1, 2],
        1 => [0, 2],
        _ => [0, 1],
    }
}

/// One axis of a clamped linear interpolation: the two lattice indices and the weight of the
/// upper one. `q` is clamped to `[0, n − 1]` first (clamp to the edge voxels).
#[inline]
pub fn lerp_axis(q: f64, n: usize) -> (usize, usize, f64) {
    debug_assert!(n > 0);
    let max = (n - 1) as f64;
    let q = q.clamp(0.0, max);
    // `q ≥ 0` (or NaN, which casts to 0): truncation is `floor`, without a libm call (a
    // tenth of the reference's time went to `floor`).
    let i0 = q as usize;
    let i1 = (i0 + 1).min(n - 1);
    (i0, i1, q - i0 as f64)
}

/// The nearest voxel index along one axis (labels, SPEC §1), clamped to `[0, n − 1]`.
#[inline]
pub fn nearest_axis(q: f64, n: usize) -> usize {
    debug_assert!(n > 0);
    (q.round().max(0.0) as usize).min(n - 1)
}

/// Trilinear interpolation of a scalar lattice given by `value(i, j, k)`, with the clamp-to-
/// edge rule. The caller decides what "outside the box" means (usually: do not call this).
#[inline]
pub fn trilinear(q: [f64; 3], dims: [usize; 3], value: impl Fn(usize, usize, usize) -> f64) -> f64 {
    let (x0, x1, fx) = lerp_axis(q[0], dims[0]);
    let (y0, y1, fy) = lerp_axis(q[1], dims[1]);
    let (z0, z1, fz) = lerp_axis(q[2], dims[2]);
    let lerp = |a: f64, b: f64, t: f64| a + (b - a) * t;
    let c00 = lerp(value(x0, y0, z0), value(x1, y0, z0), fx);
    let c10 = lerp(value(x0, y1, z0), value(x1, y1, z0), fx);
    let c01 = lerp(value(x0, y0, z1), value(x1, y0, z1), fx);
    let c11 = lerp(value(x0, y1, z1), value(x1, y1, z1), fx);
    lerp(lerp(c00, c10, fy), lerp(c01, c11, fy), fz)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn centres_are_integers_and_faces_are_half() {
        let s = [0.5, 2.0, 1.0];
        assert_eq!(index_coords([0.25, 1.0, 0.5], s), [0.0, 0.0, 0.0]);
        assert_eq!(index_coords([0.0, 0.0, 0.0], s), [-0.5, -0.5, -0.5]);
        assert!(inside_box([-0.5, 3.5, 0.0], [2, 4, 1]));
        assert!(!inside_box([-0.51, 0.0, 0.0], [2, 4, 1]));
    }

    #[test]
    fn trilinear_clamps_to_edge_and_is_exact_on_linear_fields() {
        let dims = [3, 4, 5];
        let f = |i: usize, j: usize, k: usize| i as f64 + 10.0 * j as f64 + 100.0 * k as f64;
        let v = trilinear([1.25, 2.5, 3.75], dims, f);
        assert!((v - (1.25 + 25.0 + 375.0)).abs() < 1e-9);
        // Beyond the last centre the edge value holds.
        assert_eq!(trilinear([-0.5, 0.0, 0.0], dims, f), 0.0);
        assert_eq!(trilinear([2.5, 0.0, 0.0], dims, f), 2.0);
        assert_eq!(nearest_axis(2.6, 3), 2);
        assert_eq!(nearest_axis(-0.4, 3), 0);
    }
}
