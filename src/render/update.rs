//! The model update: a new scene (and illumination) on the same volume, rebuilding only what
//! the scene's [`Change`] touches — the rows of the invalidation table in ARCHITECTURE.md
//! ("What invalidates what"), decided here for the model and in
//! [`crate::refine::Session::plan`] for the refiner.

use super::light::{Reuse, unabsorbed};
use super::{GridSource, LightKey, Model, ModelLight, Rebuilt, data_labels, probe_block};
use crate::error::RenderError;
use crate::illumination::{IllumOptions, LightFields};
use crate::model::{Coeffs, DensityGrid, IndexBox};
use crate::scene::material::{self, MaterialList};
use crate::scene::{Change, Scene};
use std::sync::Arc;

/// The light fields of an updated model.
enum Light {
    /// This model's.
    Kept,
    /// This model's retraced through the probe's changed blocks.
    Retraced(LightFields),
    /// To be built, with what still holds of this model's fields.
    Build(Reuse),
}

impl Model {
    /// The model of `scene` with `illum` on the same volume, and what was rebuilt: each part
    /// is rebuilt only when what it depends on changed (ARCHITECTURE.md, "What invalidates
    /// what"): the density grid (a window rewrites its channel, a probe move swaps the
    /// probe's block, another material change rebuilds it), then the light fields (kept,
    /// retraced through the probe's blocks, or built); everything else is shared with this
    /// model.
    pub fn update(
        &self,
        scene: Scene,
        illum: IllumOptions,
    ) -> Result<(Self, Rebuilt), RenderError> {
        self.update_lit(scene, illum, false)
    }

    /// [`Self::update`], except that a light traced from scratch (no field kept, retraced or
    /// handed on) is lit with [`super::coarse_first`]'s coarser options when it gives some
    /// (the new model's [`Self::illum`] says which): what a session shows first while the
    /// light of `illum` is built. The memory budget is checked for `illum`'s model.
    pub fn update_coarse_first(
        &self,
        scene: Scene,
        illum: IllumOptions,
    ) -> Result<(Self, Rebuilt), RenderError> {
        self.update_lit(scene, illum, true)
    }

    /// [`Self::update`], lit coarse first when `coarse` says so.
    fn update_lit(
        &self,
        scene: Scene,
        illum: IllumOptions,
        coarse: bool,
    ) -> Result<(Self, Rebuilt), RenderError> {
        illum.validate()?;
        super::check_windows(&scene)?;
        let change = Change::between(&self.scene, &scene);
        // Label values in the data depend only on the label channel.
        let data_labels = if material::label_channel(&scene, &self.volume)
            == material::label_channel(&self.scene, &self.volume)
        {
            Arc::clone(&self.data_labels)
        } else {
            data_labels(&scene, &self.volume)
        };
        let materials = material::build(&scene, &self.volume, &data_labels)?;
        super::budget::check_model(&self.volume, &materials, illum, self.limits.budget)?;
        self.limits.check_cancelled()?;
        let (new_grid, changed_blocks) = self.grid_for(&scene, &materials, &change)?;
        let key = LightKey::new(&scene, &materials, illum)?;
        let light = self.light_for(
            &key,
            &materials,
            &change,
            new_grid.as_ref(),
            &changed_blocks,
        )?;
        let rebuilt = Rebuilt {
            grid: new_grid.is_some(),
            light: !matches!(light, Light::Kept),
            look: !change.is_none() || new_grid.is_some(),
            changed_blocks,
        };
        let (light, reuse) = match light {
            Light::Kept => (
                Some((Arc::clone(&self.light), Arc::clone(&self.light_key))),
                Reuse::Nothing,
            ),
            Light::Retraced(fields) => (
                Some((
                    Arc::new(ModelLight::built(fields)),
                    Arc::clone(&self.light_key),
                )),
                Reuse::Nothing,
            ),
            Light::Build(reuse) => (None, reuse),
        };
        let coarser = (coarse && light.is_none() && reuse.holds_nothing())
            .then(|| super::coarse_first(illum, self.volume.dims))
            .flatten();
        let (illum, reuse) = match coarser {
            Some(c) => (c, Reuse::Nothing),
            None => (illum, reuse),
        };
        let grid = new_grid.map_or_else(
            || GridSource::Shared(Arc::clone(&self.grid)),
            |g| GridSource::New(Box::new(g)),
        );
        let model = Self::assemble(
            Arc::clone(&self.volume),
            scene,
            illum,
            data_labels,
            materials,
            grid,
            light,
            reuse,
            Arc::clone(&self.counters),
            self.limits.clone(),
        )?;
        Ok((model, rebuilt))
    }

    /// The density grid for `scene` with `materials`: `None` when this model's serves as it
    /// is; else the new grid and the voxel boxes whose densities changed locally (the probe's
    /// old and new blocks, when only they changed). The same materials in the same places
    /// keep the grid's values: a window rewrites its channel, a probe move swaps the probe's
    /// block (the other values shared, not copied); any other material change rebuilds it.
    fn grid_for(
        &self,
        scene: &Scene,
        materials: &MaterialList,
        change: &Change,
    ) -> Result<(Option<DensityGrid>, Vec<IndexBox>), RenderError> {
        if !self.same_layout(materials) {
            let probe = probe_block(scene, &self.volume);
            let grid = DensityGrid::build(&self.volume, scene, materials, probe)?;
            return Ok((Some(grid), Vec::new()));
        }
        let mut new_grid: Option<DensityGrid> = None;
        for (channel, window) in grey_windows(scene, materials) {
            let current = self
                .grid
                .grey_sources()
                .iter()
                .find(|s| s.0 == channel)
                .map(|s| s.1);
            if current.is_some_and(|w| w != window) {
                new_grid
                    .get_or_insert_with(|| (*self.grid).clone())
                    .rewindow(channel, window);
            }
        }
        if let Some(grid) = new_grid.as_mut()
            && grid.view_cells().is_none()
        {
            grid.rebuild_view_cells()?;
        }
        let mut changed_blocks = Vec::new();
        if change.probe_geometry {
            let grid = new_grid.get_or_insert_with(|| (*self.grid).clone());
            let new_block = grid.probe_material.and(probe_block(scene, &self.volume));
            changed_blocks.extend(grid.probe.as_ref().map(|b| b.bounds));
            changed_blocks.extend(new_block.as_ref().map(|b| b.bounds));
            changed_blocks.retain(|b| !b.is_empty());
            grid.probe = new_block;
        }
        Ok((new_grid, changed_blocks))
    }

    /// The light fields for `key` (the light, the options and the excitation columns of
    /// `materials`) on `new_grid` (`None`: this model's grid):
    /// * this model's, when the key is the same and so are the densities every material that
    ///   absorbs excitation light has — the grid is this model's, or only visibilities
    ///   changed (an invisible material's excitation column is 0, so hiding one that absorbs
    ///   changes the key);
    /// * retraced through `changed_blocks` only (selective re-illumination, exact, reading σ
    ///   from the new grid), when the key is the same and the probe moved, nothing else;
    /// * else built.
    fn light_for(
        &self,
        key: &LightKey,
        materials: &MaterialList,
        change: &Change,
        new_grid: Option<&DensityGrid>,
        changed_blocks: &[IndexBox],
    ) -> Result<Light, RenderError> {
        let same_key = *key == *self.light_key;
        let Some(grid) = new_grid else {
            return Ok(if same_key {
                Light::Kept
            } else {
                Light::Build(Reuse::Nothing)
            });
        };
        if same_key && self.only_visibilities_changed(materials, change) {
            return Ok(Light::Kept);
        }
        if same_key && !changed_blocks.is_empty() && change.is_probe_move() {
            let coeffs = Coeffs::new(materials);
            if let Some(light) = self.light_built()
                && let Some(fields) =
                    light.reilluminate(grid, &coeffs, changed_blocks, &self.counters)?
            {
                return Ok(Light::Retraced(fields));
            }
        }
        if same_key && change.windows && !change.materials && !change.probe_geometry {
            // A window edit: the fields whose σ^ex no rewindowed material enters hold.
            let coeffs = Coeffs::new(materials);
            let moved = self.rewindowed_materials(grid);
            let holds = (0..coeffs.fields)
                .map(|f| {
                    moved
                        .iter()
                        .all(|&k| coeffs.ex[k * coeffs.fields + f] == 0.0)
                        || unabsorbed(&coeffs, f)
                })
                .collect();
            // Back sampling's fields may not be built yet: then nothing is handed on.
            return Ok(Light::Build(
                self.light_built()
                    .map_or(Reuse::Nothing, |l| Reuse::Fields(Arc::clone(l), holds)),
            ));
        }
        Ok(Light::Build(Reuse::Nothing))
    }

    /// The materials whose grey slot in `grid` has another window than in this model's.
    fn rewindowed_materials(&self, grid: &DensityGrid) -> Vec<usize> {
        let old = self.grid.grey_sources();
        grid.grey_sources()
            .iter()
            .zip(&old)
            .zip(&grid.grey_materials)
            .filter(|((new, old), _)| new != old)
            .map(|(_, &k)| k)
            .collect()
    }

    /// Do `materials` have this model's materials, from the same sources, each stored as
    /// before (visible or not)? Then the grid's layout stands.
    fn same_layout(&self, materials: &MaterialList) -> bool {
        self.same_sources(materials)
            && materials
                .materials
                .iter()
                .zip(&self.materials.materials)
                .all(|(a, b)| a.visible == b.visible)
    }

    /// Do `materials` have this model's materials from the same sources (visible or not)?
    fn same_sources(&self, materials: &MaterialList) -> bool {
        materials.label_channel == self.materials.label_channel
            && materials.materials.len() == self.materials.materials.len()
            && materials
                .materials
                .iter()
                .zip(&self.materials.materials)
                .all(|(a, b)| a.source == b.source)
    }

    /// Only visibilities changed: every material still shown has the densities it had.
    fn only_visibilities_changed(&self, materials: &MaterialList, change: &Change) -> bool {
        !self.same_layout(materials)
            && self.same_sources(materials)
            && !change.windows
            && !change.probe_geometry
    }
}

/// The window of every grey material of `materials` that is stored (visible).
fn grey_windows(scene: &Scene, materials: &MaterialList) -> Vec<(usize, [f64; 2])> {
    let mut out = Vec::new();
    let mut ordinal = 0;
    for m in &materials.materials {
        if let material::MaterialSource::Grey { channel } = m.source {
            if let Some(style) = scene.channels.get(ordinal) {
                out.push((channel, style.window));
            }
            ordinal += 1;
        }
    }
    out
}
