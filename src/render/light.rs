//! Which light fields a model builds (issue 12 §4, "model no more than the scene needs"):
//! a field whose excitation column is 0 for every material has `σ^ex ≡ 0`, so its light is
//! `L0` everywhere — filled, never traced; a field whose `σ^ex` an update left as it was
//! (a window edit on materials that do not absorb its excitation light) keeps its values.
//! Only the other fields go through an illumination pass.

use crate::error::RenderError;
use crate::illumination::{IllumMethod, IllumOptions, LightField, LightFields, LightLattice};
use crate::memory::{MemoryError, try_filled};
use crate::model::{Coeffs, Counters, DensityGrid};
use glam::DVec3;
use std::sync::Arc;

/// A light lattice of at most this many points is lit at once: its light is quick to build
/// (the bundled sample's 0.8 M voxels in about 10 ms on this project's 2-core machine).
pub const COARSE_FIRST_MIN_POINTS: usize = 1 << 22;

/// A light lit coarse first has at most this many points (P2's 16.8 M voxels: 262 k points,
/// 4 times coarser, lit in about 40 ms where the full lattice takes about 120 ms).
pub const COARSE_FIRST_MAX_POINTS: usize = 1 << 19;

/// The illumination a light of `illum` on a volume of `dims` voxels is lit with first, so an
/// edit answers before the full light is built (issue 9: "light a coarse field first"):
/// template rays with `ρ = 1` on a lattice 2, 4, 8 or 16 times coarser per axis than
/// `illum`'s — the least of those with at most [`COARSE_FIRST_MAX_POINTS`] points. `None`
/// when `illum` is not template rays or its lattice has at most [`COARSE_FIRST_MIN_POINTS`]
/// points.
pub fn coarse_first(illum: IllumOptions, dims: [usize; 3]) -> Option<IllumOptions> {
    if illum.method != IllumMethod::Template {
        return None;
    }
    let points = |reduce: u32| LightLattice::new(dims, reduce).len();
    if points(illum.light_reduce) <= COARSE_FIRST_MIN_POINTS {
        return None;
    }
    let mut factor = 2u32;
    while factor < 16 && points(illum.light_reduce.saturating_mul(factor)) > COARSE_FIRST_MAX_POINTS
    {
        factor *= 2;
    }
    Some(IllumOptions {
        method: IllumMethod::Template,
        rho: 1,
        light_reduce: illum.light_reduce.saturating_mul(factor),
    })
}

/// What an update can hand on to the new model's light fields.
#[derive(Clone, Debug)]
pub(super) enum Reuse {
    /// Nothing: every field with excitation absorption is traced.
    Nothing,
    /// Earlier fields on the same lattice and columns, and which of them still hold (their
    /// `σ^ex` is unchanged).
    Fields(Arc<LightFields>, Vec<bool>),
}

impl Reuse {
    /// Does it hand on no field at all (every field is traced)?
    pub(super) fn holds_nothing(&self) -> bool {
        match self {
            Self::Nothing => true,
            Self::Fields(_, holds) => !holds.contains(&true),
        }
    }
}

/// Does light field `f` of `coeffs` have no excitation absorption at all (`σ^ex_f ≡ 0`)?
pub(super) fn unabsorbed(coeffs: &Coeffs, f: usize) -> bool {
    let n = coeffs.fields;
    coeffs.ex.chunks_exact(n.max(1)).all(|row| row[f] == 0.0)
}

/// The light fields of `coeffs` on `grid`, tracing only the fields that need it (see the
/// module): when every field needs it, exactly [`LightFields::build`].
pub(super) fn build(
    grid: &DensityGrid,
    coeffs: &Coeffs,
    direction: DVec3,
    l0: f64,
    illum: &IllumOptions,
    counters: &Counters,
    reuse: Reuse,
) -> Result<LightFields, RenderError> {
    let n = coeffs.fields;
    let kept = |f: usize| match &reuse {
        Reuse::Fields(old, holds) => holds.get(f).copied().unwrap_or(false) && f < old.fields.len(),
        Reuse::Nothing => false,
    };
    let traced: Vec<usize> = (0..n)
        .filter(|&f| !unabsorbed(coeffs, f) && !kept(f))
        .collect();
    if illum.method == IllumMethod::None || traced.len() == n {
        return Ok(LightFields::build(
            grid, coeffs, direction, l0, illum, counters,
        )?);
    }
    // The traced fields alone: their columns of the coefficient table.
    let ex = coeffs
        .ex
        .chunks_exact(n)
        .flat_map(|row| traced.iter().map(|&f| row[f]))
        .collect();
    let sub = Coeffs {
        fields: traced.len(),
        ex,
        ..coeffs.clone()
    };
    let mut built = LightFields::build(grid, &sub, direction, l0, illum, counters)?.fields;
    let lattice = crate::illumination::LightLattice::new(grid.dims, illum.light_reduce);
    let points = lattice.dims.iter().product::<usize>();
    let mut traced_fields = traced.iter().zip(built.drain(..)).rev().collect::<Vec<_>>();
    let fields = (0..n)
        .map(|f| {
            if let Some(&(&t, _)) = traced_fields.last()
                && t == f
            {
                let (_, field) = traced_fields.pop().expect("the field just seen");
                return Ok(field);
            }
            let what = "a light field";
            Ok(match &reuse {
                Reuse::Fields(old, _) if kept(f) => old.fields[f].try_clone()?,
                // L ≡ L0; back sampling keeps its f32 light for the reference too.
                _ if illum.method == IllumMethod::Back => {
                    let light = try_filled(points, l0 as f32, what)?;
                    LightField::exact(lattice, l0 as f32, light)?
                }
                _ => LightField::quantised(
                    lattice,
                    l0 as f32,
                    try_filled(points, LightField::FULL, what)?,
                ),
            })
        })
        .collect::<Result<_, MemoryError>>()?;
    Ok(LightFields {
        method: illum.method,
        lattice,
        fields,
        l0,
        groups: n,
        direction,
        // Selective re-illumination needs every field's σ: it falls back to a full build.
        template: None,
    })
}
