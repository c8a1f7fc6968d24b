//! Template paths and the entry/exit indices of their rays (the paper's Figs. 5–6).
//!
//! In the light frame's canonical coordinates (see [`LightFrame`]) a template is the staircase
//! of lattice steps `T(t) = (T_u(t), T_v(t))`, `T_a(t) = round(φ_a + t·slope_a)`, one layer per
//! step along the principal axis; `φ` is the template's sub-voxel offset on the base plane.
//! Ray `(i, j)` of the base plane visits the lattice point `(i + T_u(t), j + T_v(t), t)` at
//! layer `t`. Since every `T_a` grows by 0 or 1 per layer, each layer's points are hit by
//! exactly one ray: each lattice point is illuminated once per template.
//!
//! A ray is inside the volume from its **entry** layer to its **exit** layer (exclusive):
//! `entry = max(a_u(i), a_v(j))`, `exit = min(b_u(i), b_v(j), n_p)`, with `a_u(i)` the first
//! layer at which `i + T_u(t) ≥ 0` and `b_u(i)` the first at which `i + T_u(t) ≥ n_u`.
//! [`EntryExit::by_ray`] intersects every ray with the box; [`EntryExit::by_strips`]
//! intersects only the rays through the box's edges and fills the rest of the base plane in
//! horizontal, then vertical strips of equal index.

use crate::illumination::lattice::LightFrame;

/// The plastic number g (g³ = g + 1), whose powers give the R2 low-discrepancy sequence.
const PLASTIC: f64 = 1.324_717_957_244_746;

/// The sub-voxel offsets of `rho` templates on the base plane, each in `[−½, ½)²`: the R2
/// sequence (Roberts 2018) `φ_m = frac(½ + m·(1/g, 1/g²)) − ½`, low-discrepancy for every
/// `rho`, and `φ_0 = (0, 0)` — so `rho = 1` is the paper's plain template through the voxel
/// centres.
pub fn hit_offsets(rho: u32) -> Vec<[f64; 2]> {
    let alpha = [1.0 / PLASTIC, 1.0 / (PLASTIC * PLASTIC)];
    (0..rho)
        .map(|m| alpha.map(|a| (0.5 + f64::from(m) * a).fract() - 0.5))
        .collect()
}

/// The geometry of one template in the light frame: its steps and its base plane.
#[derive(Clone, Debug, PartialEq)]
pub struct TemplatePath {
    /// Sub-voxel offset `φ = (φ_u, φ_v)` of the rays on the base plane, lattice units.
    pub offset: [f64; 2],
    /// Lattice units moved along `u` and `v` per layer (the frame's slopes).
    pub slope: [f64; 2],
    /// `T_u(t)` and `T_v(t)` for `t = 0 … n_p − 1`.
    pub steps: [Vec<i64>; 2],
    /// Lattice points per role `[n_u, n_v, n_p]`.
    pub dims_c: [usize; 3],
    /// The base plane's first ray `(i₀, j₀) = (−T_u(n_p − 1), −T_v(n_p − 1))`: rays further
    /// left or up never meet the volume.
    pub base_lo: [i64; 2],
    /// Rays per base-plane row and rows: `W = n_u − i₀`, `H = n_v − j₀`.
    pub base_dims: [usize; 2],
}

impl TemplatePath {
    /// The template of offset `offset` in `frame`.
    pub fn new(frame: &LightFrame, offset: [f64; 2]) -> Self {
        let n_p = frame.dims_c[2];
        let steps = [0, 1].map(|k| {
            let mut out: Vec<i64> = Vec::with_capacity(n_p);
            let mut prev = 0i64;
            for t in 0..n_p {
                let raw = (offset[k] + t as f64 * frame.slope[k] + 0.5).floor() as i64;
                // Steps of 0 or 1 per layer, starting at 0, whatever the rounding did.
                let step = if t == 0 { 0 } else { raw.clamp(prev, prev + 1) };
                out.push(step);
                prev = step;
            }
            out
        });
        let last = |k: usize| steps[k].last().copied().unwrap_or(0);
        let base_lo = [-last(0), -last(1)];
        let base_dims = [
            frame.dims_c[0] + last(0) as usize,
            frame.dims_c[1] + last(1) as usize,
        ];
        Self {
            offset,
            slope: frame.slope,
            steps,
            dims_c: frame.dims_c,
            base_lo,
            base_dims,
        }
    }

    /// Rays on the base plane, `W·H`.
    pub fn ray_count(&self) -> usize {
        self.base_dims[0] * self.base_dims[1]
    }

    /// The base-plane ray `(i, j)` of ray index `ray` (row-major, `i` fastest).
    #[inline]
    pub fn ray_coords(&self, ray: usize) -> [i64; 2] {
        let w = self.base_dims[0].max(1);
        [
            self.base_lo[0] + (ray % w) as i64,
            self.base_lo[1] + (ray / w) as i64,
        ]
    }

    /// Per-ray intersection with the planes `start + T_k(t) = bound` of role `k`: the first
    /// layer `t ∈ [0, n_p]` at which `start + T_k(t) ≥ bound` (`n_p` when never). The plane
    /// crossing of the ray's line gives the layer, `t = ⌈(bound − start − ½ − φ_k) / slope_k⌉`;
    /// the template then confirms it (a step either way absorbs rounding).
    #[inline]
    pub fn first_layer_reaching(&self, k: usize, start: i64, bound: i64) -> u32 {
        let steps = &self.steps[k];
        let n_p = steps.len();
        let need = bound - start;
        let slope = self.slope[k];
        let mut t = if slope > 0.0 {
            let x = ((need as f64 - 0.5 - self.offset[k]) / slope).ceil();
            if x.is_nan() {
                0
            } else {
                x.clamp(0.0, n_p as f64) as usize
            }
        } else if steps.first().is_some_and(|&s| s >= need) {
            0
        } else {
            n_p
        };
        while t > 0 && steps[t - 1] >= need {
            t -= 1;
        }
        while t < n_p && steps[t] < need {
            t += 1;
        }
        t as u32
    }
}

/// Entry and exit layers of every base-plane ray (row-major, `i` fastest): the ray is inside
/// the volume for `entry ≤ t < exit`; `entry ≥ exit` means it misses.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct EntryExit {
    /// First layer inside the volume.
    pub entry: Vec<u32>,
    /// One past the last layer inside the volume.
    pub exit: Vec<u32>,
}

impl EntryExit {
    /// Per-ray intersection: every ray intersected with the four side planes (and the two
    /// principal faces, layers 0 and `n_p`). Time `t_i` per ray.
    pub fn by_ray(path: &TemplatePath) -> Self {
        let [w, h] = path.base_dims;
        let [n_u, n_v, n_p] = path.dims_c.map(|n| n as i64);
        let mut entry = Vec::with_capacity(w * h);
        let mut exit = Vec::with_capacity(w * h);
        for r in 0..h {
            let j = path.base_lo[1] + r as i64;
            for c in 0..w {
                let i = path.base_lo[0] + c as i64;
                let a = path
                    .first_layer_reaching(0, i, 0)
                    .max(path.first_layer_reaching(1, j, 0));
                let b = path
                    .first_layer_reaching(0, i, n_u)
                    .min(path.first_layer_reaching(1, j, n_v))
                    .min(n_p as u32);
                entry.push(a);
                exit.push(b);
            }
        }
        Self { entry, exit }
    }

    /// Strip filling (the paper's Figs. 5–6): intersect only the rays through the box's edges
    /// — one per base-plane column for the `u` faces and one per row for the `v` faces, `2(W +
    /// H) ≈ 8n` rays — then fill the base plane in strips of equal index: first every row
    /// with its `v`-edge ray's indices (horizontal strips), then, in each column whose
    /// `u`-edge ray enters later (exits sooner), the run of rows where that one decides
    /// (vertical strips). `a_v`, `b_v` fall with the row and `a_u`, `b_u` with the column, so
    /// each such run is one contiguous strip found by a pointer that only moves forward.
    /// Identical to [`EntryExit::by_ray`].
    pub fn by_strips(path: &TemplatePath) -> Self {
        let [w, h] = path.base_dims;
        let [n_u, n_v, n_p] = path.dims_c.map(|n| n as i64);
        let n_p = n_p as u32;
        // Edge rays: entry/exit through the u faces per column, the v faces per row.
        let col = |c: usize| path.base_lo[0] + c as i64;
        let row = |r: usize| path.base_lo[1] + r as i64;
        let a_u: Vec<u32> = (0..w)
            .map(|c| path.first_layer_reaching(0, col(c), 0))
            .collect();
        let b_u: Vec<u32> = (0..w)
            .map(|c| path.first_layer_reaching(0, col(c), n_u).min(n_p))
            .collect();
        let a_v: Vec<u32> = (0..h)
            .map(|r| path.first_layer_reaching(1, row(r), 0))
            .collect();
        let b_v: Vec<u32> = (0..h)
            .map(|r| path.first_layer_reaching(1, row(r), n_v).min(n_p))
            .collect();
        let mut entry = vec![0u32; w * h];
        let mut exit = vec![0u32; w * h];
        // Horizontal strips: a row takes its v-edge ray's indices.
        for r in 0..h {
            entry[r * w..(r + 1) * w].fill(a_v[r]);
            exit[r * w..(r + 1) * w].fill(b_v[r]);
        }
        // Vertical strips, entry: rows with a_v < a_u(c) form a suffix [rs, h).
        let mut rs = 0;
        for (c, &a) in a_u.iter().enumerate() {
            if a == 0 {
                break; // a_u falls with c: every further column enters at the principal face.
            }
            while rs < h && a_v[rs] >= a {
                rs += 1;
            }
            for e in entry.iter_mut().skip(rs * w + c).step_by(w) {
                *e = a;
            }
        }
        // Vertical strips, exit: rows with b_v > b_u(c) form a prefix [0, re).
        let mut re = 0;
        for (c, &b) in b_u.iter().enumerate() {
            while re < h && b_v[re] > b {
                re += 1;
            }
            for x in exit.iter_mut().skip(c).step_by(w).take(re) {
                *x = b;
            }
        }
        Self { entry, exit }
    }

    /// Does ray `ray` meet the volume?
    #[inline]
    pub fn hits(&self, ray: usize) -> bool {
        matches!((self.entry.get(ray), self.exit.get(ray)), (Some(a), Some(b)) if a < b)
    }

    /// `(entry, exit)` of ray `ray` (`(0, 0)` for an index off the base plane).
    #[inline]
    pub fn span(&self, ray: usize) -> (u32, u32) {
        match (self.entry.get(ray), self.exit.get(ray)) {
            (Some(&a), Some(&b)) => (a, b),
            _ => (0, 0),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use glam::DVec3;

    #[test]
    fn offsets_start_at_the_voxel_centre_and_stay_in_range() {
        let offs = hit_offsets(16);
        assert_eq!(offs[0], [0.0, 0.0]);
        for o in &offs {
            assert!(o.iter().all(|x| (-0.5..0.5).contains(x)), "{o:?}");
        }
        for (m, a) in offs.iter().enumerate() {
            for b in &offs[m + 1..] {
                assert_ne!(a, b);
            }
        }
    }

    #[test]
    fn every_layer_point_is_hit_once() {
        let frame = LightFrame::new([7, 5, 9], [1.0; 3], DVec3::new(0.6, -0.4, 0.9), 1).unwrap();
        for off in hit_offsets(3) {
            let path = TemplatePath::new(&frame, off);
            let ee = EntryExit::by_strips(&path);
            let mut hits = vec![0u32; frame.len()];
            for ray in 0..path.ray_count() {
                let [i, j] = path.ray_coords(ray);
                let (a, b) = ee.span(ray);
                for t in a..b {
                    let t = t as usize;
                    let u = (i + path.steps[0][t]) as usize;
                    let v = (j + path.steps[1][t]) as usize;
                    hits[frame.linear([u, v, t])] += 1;
                }
            }
            assert!(hits.iter().all(|&h| h == 1));
        }
    }
}
