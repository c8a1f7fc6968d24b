//! Per-material coefficients laid out for the inner loops: for material `k`, its excitation
//! absorption towards each light field, its emission absorption towards each emission group,
//! and what it emits.

use super::clear::ClearCells;
use super::grid::{DensityGrid, DensitySample};
use crate::scene::material::MaterialList;
use crate::volume::grid::index_coords;
use glam::DVec3;

/// What an emitting material `j` adds per unit length: `color_j · η_j · ρ_j · L_f · T_g`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Emitter {
    /// `color_j · η_j`.
    pub rgb: [f64; 3],
    /// The light field `f` of material `j`.
    pub field: usize,
    /// The emission group `g` of material `j`.
    pub group: usize,
}

/// The coefficient tables of a material list.
#[derive(Clone, Debug, PartialEq)]
pub struct Coeffs {
    /// Number of light fields `F`.
    pub fields: usize,
    /// Number of emission groups `G`.
    pub groups: usize,
    /// `ex[k·F + f] = α^ex[k][j]` for the materials `j` of field `f` (0 for invisible `k`).
    pub ex: Vec<f64>,
    /// `em[k·G + g] = α^em[k][j]` for the materials `j` of group `g` (0 for invisible `k`).
    pub em: Vec<f64>,
    /// The emitter of each material, `None` when it emits nothing.
    pub emit: Vec<Option<Emitter>>,
    /// The light field of each visible material (for `L̄ = mean_j L_j`), when it has one.
    pub visible_fields: Vec<usize>,
    /// The emission groups that carry emission (their `T_g` can still add light).
    pub emitting_groups: Vec<usize>,
    /// The group of `T̄`, when needed.
    pub mean_group: Option<usize>,
}

impl Coeffs {
    /// Lay out the coefficients of `materials`.
    pub fn new(materials: &MaterialList) -> Self {
        let n = materials.materials.len();
        let fields = materials.light.len();
        let groups = materials.emission.len();
        let mut ex = vec![0.0; n * fields];
        let mut em = vec![0.0; n * groups];
        for k in 0..n {
            for (f, col) in materials.light.columns.iter().enumerate() {
                ex[k * fields + f] = col[k];
            }
            for (g, col) in materials.emission.columns.iter().enumerate() {
                em[k * groups + g] = col[k];
            }
        }
        let emit: Vec<Option<Emitter>> = materials
            .materials
            .iter()
            .enumerate()
            .map(|(j, m)| {
                let field = materials.light.of_material[j]?;
                let group = materials.emission.of_material[j]?;
                m.emits().then(|| Emitter {
                    rgb: m.color.map(|c| c * m.scatter),
                    field,
                    group,
                })
            })
            .collect();
        let visible_fields = materials
            .materials
            .iter()
            .enumerate()
            .filter(|(_, m)| m.visible)
            .filter_map(|(j, _)| materials.light.of_material[j])
            .collect();
        let mut emitting_groups: Vec<usize> = emit.iter().flatten().map(|e| e.group).collect();
        emitting_groups.sort_unstable();
        emitting_groups.dedup();
        Self {
            fields,
            groups,
            ex,
            em,
            emit,
            visible_fields,
            emitting_groups,
            mean_group: materials.mean_group,
        }
    }

    /// SPEC §3.1: `σ^ex_f = Σ_k α^ex[k][f]·ρ_k` for every light field `f`, into `sigma_ex`.
    #[inline]
    pub fn sigma_ex(&self, grid: &DensityGrid, sample: &DensitySample, sigma_ex: &mut [f64]) {
        sigma_ex.iter_mut().for_each(|s| *s = 0.0);
        let f_n = self.fields;
        sample.for_each(grid, |k, rho| {
            let row = &self.ex[k * f_n..(k + 1) * f_n];
            for (s, &a) in sigma_ex.iter_mut().zip(row) {
                *s += a * rho;
            }
        });
    }

    /// SPEC §3.3: `σ^em_g = Σ_k α^em[k][g]·ρ_k` for every emission group `g`, into `sigma_em`.
    #[inline]
    pub fn sigma_em(&self, grid: &DensityGrid, sample: &DensitySample, sigma_em: &mut [f64]) {
        sigma_em.iter_mut().for_each(|s| *s = 0.0);
        let g_n = self.groups;
        sample.for_each(grid, |k, rho| {
            let row = &self.em[k * g_n..(k + 1) * g_n];
            for (s, &a) in sigma_em.iter_mut().zip(row) {
                *s += a * rho;
            }
        });
    }
}

/// An optical depth past which the light is exactly 0 in `f64`: `exp(−746) ≈ 1.0·10⁻³²⁴` is
/// below half the smallest subnormal (`4.9·10⁻³²⁴`), so `exp(−τ)` rounds to 0 for every
/// `τ ≥ TAU_DARK`, and `L0·exp(−τ) = 0` for every finite `L0`.
pub const TAU_DARK: f64 = 746.0;

/// Optical depth `τ_f = ∫ σ^ex_f` along `x(s) = start + s·dir` for `s ∈ [0, length]` (index
/// coordinates are taken from µm volume positions), midpoint rule with `ceil(length/step)`
/// equal segments, added into `tau`. Returns the number of samples taken.
///
/// SPEC §3.1: `∫_0^∞ σ^ex_j(x − s·ℓ) ds` with `dir = −ℓ`; outside the box `σ = 0`, so the
/// integral ends at the box face (`length`).
#[expect(clippy::too_many_arguments)]
// The march's inputs, each needed.
// Not inlined, as before it moved here: inlined into back sampling's per-point closure the
// march took 9 % more instructions (callgrind, RAYON_NUM_THREADS=1, back light on 20³).
#[inline(never)]
pub fn optical_depth(
    grid: &DensityGrid,
    coeffs: &Coeffs,
    start_um: DVec3,
    dir: DVec3,
    length_um: f64,
    step_um: f64,
    sample: &mut DensitySample,
    sigma: &mut [f64],
    tau: &mut [f64],
) -> u64 {
    depth_march::<false>(
        grid, coeffs, None, start_um, dir, length_um, step_um, sample, sigma, tau,
    )
}

/// [`optical_depth`] that stops once every `τ_f` has reached [`TAU_DARK`]: the samples it
/// skips only add `σ·Δ ≥ 0`, so every `exp(−τ_f)` is 0 either way and the light
/// `L0·exp(−τ_f)` is the same to the bit (the `τ_f` themselves are smaller). For callers that
/// read `τ` only through `exp(−τ)`. With `clear`, the samples in clear cells are not read
/// (they add exactly 0, see [`ClearCells`]); the samples of the march are counted all the
/// same.
#[expect(clippy::too_many_arguments)]
// The march's inputs, each needed.
#[inline(never)]
pub fn optical_depth_to_dark(
    grid: &DensityGrid,
    coeffs: &Coeffs,
    clear: Option<&ClearCells>,
    start_um: DVec3,
    dir: DVec3,
    length_um: f64,
    step_um: f64,
    sample: &mut DensitySample,
    sigma: &mut [f64],
    tau: &mut [f64],
) -> u64 {
    depth_march::<true>(
        grid, coeffs, clear, start_um, dir, length_um, step_um, sample, sigma, tau,
    )
}

/// The march of [`optical_depth`]; with `STOP_DARK`, it ends after the first sample that
/// leaves every `τ_f ≥ TAU_DARK`; samples in `clear` cells are skipped.
#[expect(clippy::too_many_arguments)]
// The march's inputs, each needed.
#[inline(always)]
fn depth_march<const STOP_DARK: bool>(
    grid: &DensityGrid,
    coeffs: &Coeffs,
    clear: Option<&ClearCells>,
    start_um: DVec3,
    dir: DVec3,
    length_um: f64,
    step_um: f64,
    sample: &mut DensitySample,
    sigma: &mut [f64],
    tau: &mut [f64],
) -> u64 {
    if length_um <= 0.0 || step_um <= 0.0 {
        return 0;
    }
    let n = (length_um / step_um).ceil().max(1.0);
    let delta = length_um / n;
    let count = n as u64;
    for i in 0..count {
        let s = (i as f64 + 0.5) * delta;
        let p = start_um + dir * s;
        let q = index_coords(p.to_array(), grid.spacing_um);
        if clear.is_some_and(|c| c.is_clear(q)) {
            // σ = 0: τ would not change, nor would its darkness.
            continue;
        }
        grid.sample_trilinear(q, sample);
        coeffs.sigma_ex(grid, sample, sigma);
        for (t, &sg) in tau.iter_mut().zip(sigma.iter()) {
            *t += sg * delta;
        }
        if STOP_DARK && tau.iter().all(|&t| t >= TAU_DARK) {
            return i + 1;
        }
    }
    count
}
