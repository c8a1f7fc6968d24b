//! What a model will allocate, estimated before it is built, so a model over the memory
//! budget is refused with one line ("the render model needs …; … is available; …") instead
//! of aborting in an allocation.
//!
//! The estimate is an upper bound of the large buffers [`super::Model::new`] makes beyond the
//! volume: the density grid's own values (a windowed copy of each grey channel at most, the
//! material index of a label channel, u16 a voxel) and per light field its σ^ex grid (f32 a
//! voxel, template and layer illumination) and its values (f32 a lattice point).

use crate::illumination::{IllumMethod, IllumOptions, LightLattice};
use crate::memory::{Budget, MemoryError, check_within};
use crate::scene::material::MaterialList;
use crate::volume::Volume;

/// Bytes the model of `materials` on `volume` with `illum` allocates at most.
pub fn model_bytes(volume: &Volume, materials: &MaterialList, illum: IllumOptions) -> u64 {
    let voxels = volume.voxel_count() as u64;
    let grey: u64 = volume
        .channels
        .iter()
        .enumerate()
        .filter(|(c, _)| Some(*c) != materials.label_channel)
        .map(|(_, ch)| voxels.saturating_mul(ch.data.sample_type().bytes() as u64))
        .sum();
    let labels = if materials.label_channel.is_some() {
        voxels.saturating_mul(2)
    } else {
        0
    };
    let lattice = LightLattice::new(volume.dims, illum.light_reduce).len() as u64;
    let per_field = match illum.method {
        IllumMethod::None => 0,
        IllumMethod::Back => lattice.saturating_mul(4),
        IllumMethod::Layer => voxels.saturating_mul(8),
        IllumMethod::Template => voxels
            .saturating_mul(4)
            .saturating_add(lattice.saturating_mul(4)),
    };
    let fields = materials.light.columns.len() as u64;
    grey.saturating_add(labels)
        .saturating_add(fields.saturating_mul(per_field))
}

/// Refuses the model when [`model_bytes`] exceeds `budget`.
pub fn check_model(
    volume: &Volume,
    materials: &MaterialList,
    illum: IllumOptions,
    budget: Budget,
) -> Result<(), MemoryError> {
    check_within(
        budget,
        model_bytes(volume, materials, illum),
        "the render model of this stack",
    )
}
