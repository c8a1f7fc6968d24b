//! Back sampling (SPEC §5's reference light): from every light-field point march towards
//! the light (along `−ℓ`) to the box face with trilinear `σ^ex` samples every `0.1·min(s)`
//! µm. Exact up to the quadrature; O(n⁴). All fields are marched together (one density
//! sample serves every field).

use super::{LightField, LightLattice};
use crate::memory::{MemoryError, try_collect, try_zeroed_vec};
use crate::model::coeffs::optical_depth;
use crate::model::grid::reference_step_um;
use crate::model::{Coeffs, Counters, DensityGrid, DensitySample};
use crate::volume::grid;
use glam::DVec3;
use rayon::prelude::*;

/// SPEC §3.1 at every lattice point `x`: `L_f(x) = L0·exp(−∫_0^∞ σ^ex_f(x − s·ℓ) ds)`, with
/// `ℓ` = `direction`, `L0` = `l0`, `σ^ex_f` from `coeffs`; one field per light group, each
/// keeping `L` in `f32` beside its 16-bit values (the reference's light is not quantised).
pub fn build(
    grid: &DensityGrid,
    coeffs: &Coeffs,
    direction: DVec3,
    l0: f64,
    lattice: &LightLattice,
    counters: &Counters,
) -> Result<Vec<LightField>, MemoryError> {
    let f_n = coeffs.fields;
    if f_n == 0 {
        return Ok(Vec::new());
    }
    let [nx, ny, _] = lattice.dims;
    let volume_box = grid.volume_box();
    let step_um = reference_step_um(grid.spacing_um);
    let towards_light = -direction;
    let mut interleaved = try_zeroed_vec::<f32>(lattice.len() * f_n, "the reference light")?;
    let samples: u64 = interleaved
        .par_chunks_mut(nx * ny * f_n)
        .enumerate()
        .map_init(
            || {
                (
                    DensitySample::for_grid(grid),
                    vec![0.0; f_n],
                    vec![0.0; f_n],
                )
            },
            |(sample, sigma, tau), (k, slice)| {
                let mut taken = 0;
                for j in 0..ny {
                    for i in 0..nx {
                        let q = lattice.index_coords_of([i, j, k]);
                        let p = DVec3::from(grid::pos_from_index(q, grid.spacing_um));
                        tau.iter_mut().for_each(|t| *t = 0.0);
                        if let Some((_, s_out)) = volume_box.span_from(p, towards_light) {
                            taken += optical_depth(
                                grid,
                                coeffs,
                                p,
                                towards_light,
                                s_out,
                                step_um,
                                sample,
                                sigma,
                                tau,
                            );
                        }
                        let base = (j * nx + i) * f_n;
                        for (f, &t) in tau.iter().enumerate() {
                            slice[base + f] = (l0 * (-t).exp()) as f32;
                        }
                    }
                }
                taken
            },
        )
        .sum();
    Counters::add(&counters.samples, samples);
    Counters::add(&counters.light_rays, lattice.len() as u64);
    Counters::add(&counters.light_fields_built, f_n as u64);
    (0..f_n)
        .map(|f| {
            let one = interleaved.iter().skip(f).step_by(f_n).copied();
            let light = try_collect(lattice.len(), one, "the reference light")?;
            LightField::exact(*lattice, l0 as f32, light)
        })
        .collect()
}
