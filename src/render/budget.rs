//! What a model will allocate, estimated before it is built, so a model over the memory
//! budget is refused with one line ("the render model needs …; … is available; …") instead
//! of aborting in an allocation.
//!
//! The estimate is an upper bound of the large buffers [`super::Model::new`] makes beyond the
//! volume: the density grid's own values (none for grey channels stored as `u8`, `u16` or
//! `f32`, which the grid reads in place; a converted copy of the others, and of every channel
//! when their types differ; the material index of a label channel, u16 a voxel), the view
//! kernels' occupied-cell map (two bits a voxel while it is made) and per light field its
//! values (u16 a lattice point), with what its method allocates while it builds
//! (template with ρ > 1: an f32 sum per lattice point; layer: an f32 σ^ex grid per voxel; back
//! sampling: the f32 light the reference reads, and while it is marched the f32 light of
//! every field interleaved). The reference's clear-cell map (a byte per voxel while it is
//! made) is less than back sampling's fields, which it replaces.

use crate::illumination::{IllumMethod, IllumOptions, LightLattice};
use crate::memory::{Budget, Limit, MemoryError, check_within};
use crate::scene::material::MaterialList;
use crate::volume::{SampleType, Volume};

/// Bytes the model of `materials` on `volume` with `illum` allocates at most.
pub fn model_bytes(volume: &Volume, materials: &MaterialList, illum: IllumOptions) -> u64 {
    let voxels = volume.voxel_count() as u64;
    let grey_types: Vec<SampleType> = volume
        .channels
        .iter()
        .enumerate()
        .filter(|(c, _)| Some(*c) != materials.label_channel)
        .map(|(_, ch)| ch.data.sample_type())
        .collect();
    let grey: u64 = grey_types
        .iter()
        .map(|&t| voxels.saturating_mul(grid_copy_bytes(t, &grey_types)))
        .sum();
    let labels = if materials.label_channel.is_some() {
        voxels.saturating_mul(2)
    } else {
        0
    };
    let lattice = LightLattice::new(volume.dims, illum.light_reduce).len() as u64;
    let per_field = match illum.method {
        IllumMethod::None => 0,
        IllumMethod::Back => lattice.saturating_mul(2 + 4 + 4),
        IllumMethod::Layer => voxels
            .saturating_mul(4)
            .saturating_add(lattice.saturating_mul(2)),
        IllumMethod::Template if illum.rho > 1 => lattice.saturating_mul(2 + 4),
        IllumMethod::Template => lattice.saturating_mul(2),
    };
    let fields = materials.light.columns.len() as u64;
    // The occupied-cell map of the view kernels: a bit a voxel, and as much again while it
    // is made.
    let cells = voxels.div_ceil(64).saturating_mul(16);
    grey.saturating_add(labels)
        .saturating_add(cells)
        .saturating_add(fields.saturating_mul(per_field))
}

/// Bytes per voxel of the grid's own copy of a grey channel of type `t` among channels of
/// `types` (see [`crate::model::grid::RawKind`]): none when the grid reads it in place.
fn grid_copy_bytes(t: SampleType, types: &[SampleType]) -> u64 {
    use SampleType as S;
    let kind = |t: S| match t {
        S::U8 | S::I8 => 1,
        S::U16 | S::I16 => 2,
        S::U32 | S::I32 | S::F32 | S::F64 => 4,
    };
    if types.iter().any(|&u| kind(u) != kind(t)) {
        // A mix is read as f32: every channel but an f32 one is converted.
        return if t == S::F32 { 0 } else { 4 };
    }
    match t {
        S::U8 | S::U16 | S::F32 => 0,
        S::I8 => 1,
        S::I16 => 2,
        S::U32 | S::I32 | S::F64 => 4,
    }
}

/// Refuses the model when [`model_bytes`] exceeds `budget`. A measured budget is what is
/// still free, with the volume already loaded; a set one (`--memory-limit`, the window's
/// limit) is what the program may hold in all, so the volume counts against it too.
pub fn check_model(
    volume: &Volume,
    materials: &MaterialList,
    illum: IllumOptions,
    budget: Budget,
) -> Result<(), MemoryError> {
    let model = model_bytes(volume, materials, illum);
    match budget.limit {
        Limit::Override | Limit::Window => check_within(
            budget,
            model.saturating_add(volume_bytes(volume)),
            "the stack with its render model",
        ),
        _ => check_within(budget, model, "the render model of this stack"),
    }
}

/// The bytes of the volume's samples.
fn volume_bytes(volume: &Volume) -> u64 {
    let voxels = volume.voxel_count() as u64;
    volume
        .channels
        .iter()
        .map(|c| voxels.saturating_mul(c.data.sample_type().bytes() as u64))
        .sum()
}

#[cfg(test)]
mod tests {
    use super::*;
    use SampleType as S;

    #[test]
    fn the_grid_copies_only_what_it_cannot_read_in_place() {
        assert_eq!(grid_copy_bytes(S::U16, &[S::U16, S::U16]), 0);
        assert_eq!(grid_copy_bytes(S::U8, &[S::U8]), 0);
        assert_eq!(grid_copy_bytes(S::F32, &[S::F32]), 0);
        assert_eq!(grid_copy_bytes(S::I16, &[S::I16]), 2);
        assert_eq!(grid_copy_bytes(S::F64, &[S::F64]), 4);
        // A mix is read as f32.
        assert_eq!(grid_copy_bytes(S::U8, &[S::U8, S::U16]), 4);
        assert_eq!(grid_copy_bytes(S::F32, &[S::F32, S::U16]), 0);
    }
}
