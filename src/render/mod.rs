//! The render pipeline: prepared model (windowed density grid, materials, light fields) →
//! viewing of any set of pixels → an image.
//!
//! * [`Model`] is everything that does not depend on the camera: the volume, the scene, the
//!   material list, the density grid and the light fields, each behind an `Arc` so a GUI
//!   worker can hold a snapshot while the UI edits. [`Model::edit`] applies a new scene and
//!   rebuilds only what depends on what changed (see [`Rebuilt`]).
//! * [`Renderer`] is a model plus a view (camera and interpolation): [`Renderer::render_pixels`]
//!   renders any list of pixels, [`Renderer::render_image`] all of them; a pixel's value
//!   depends only on the pixel and the model, never on the batch it was rendered in.

pub mod coeffs;
pub mod counters;
pub mod grid;
pub mod tracer;

pub use counters::{CounterSnapshot, Counters};
pub use grid::{DensityGrid, ProbeBlock, VoxelBox};

use crate::error::RenderError;
use crate::illumination::{IllumOptions, LightFields, TemplateState};
use crate::scene::material::{self, MaterialList};
use crate::scene::{Camera, Scene, ViewGeometry};
use crate::viewing::integrator::Scratch;
use crate::viewing::{Interp, TerminationBounds, ViewContext, termination_bounds};
use crate::volume::Volume;
use coeffs::Coeffs;
use glam::DVec3;
use rayon::prelude::*;
use std::sync::Arc;

/// SPEC §3.3: the displayed 8-bit value of one linear component `x = exposure·I`:
/// `round(255 · clamp(x, 0, 1))`, half away from zero (NaN → 0). Everybody uses this one.
#[inline]
pub fn display_u8(x: f32) -> u8 {
    // Equal to `(255.0 * x.clamp(0.0, 1.0)).round() as u8` without the libm call: for
    // `v` in 0..=255 the truncation `t` and the fraction `v − t` are exact. NaN clamps to
    // NaN, and `NaN as u8` is 0 with a comparison that fails: 0.
    let v = 255.0 * x.clamp(0.0, 1.0);
    let t = v as u8;
    t + u8::from(v - f32::from(t) >= 0.5)
}

/// A rendered image: linear `exposure · I` RGB per pixel, row-major from the top.
#[derive(Clone, Debug, PartialEq)]
pub struct Image {
    /// Width in pixels.
    pub width: u32,
    /// Height in pixels.
    pub height: u32,
    /// `width · height` linear RGB values.
    pub rgb: Vec<[f32; 3]>,
}

impl Image {
    /// The 8-bit display image (SPEC §3.3), packed RGB.
    pub fn to_rgb8(&self) -> Vec<u8> {
        self.rgb.iter().flat_map(|p| p.map(display_u8)).collect()
    }
}

/// What [`Model::edit`] rebuilt, so callers (the refiner, the GUI) know what to redraw.
#[derive(Clone, Debug, Default, PartialEq, Eq)]
pub struct Rebuilt {
    /// The density grid changed (a window, a visibility, the probe).
    pub grid: bool,
    /// The light fields were recomputed.
    pub light: bool,
    /// The colours, viewing absorptions, exposure, background or table changed: every pixel
    /// may change although nothing above did.
    pub look: bool,
    /// Voxel boxes whose densities changed locally (the probe's old and new blocks); empty
    /// when the change was not local.
    pub changed_blocks: Vec<VoxelBox>,
}

/// The part of the scene the light fields depend on (besides the densities): the excitation
/// columns hold 0 for invisible materials, so hiding a material that absorbs excitation light
/// changes them, and hiding one that does not leaves them (and the fields) as they are.
#[derive(Clone, Debug, PartialEq)]
struct LightKey {
    options: IllumOptions,
    direction: DVec3,
    l0: f64,
    light_columns: Vec<Vec<f64>>,
}

/// A freshly built grid, or the previous model's, shared.
enum GridSource {
    New(Box<DensityGrid>),
    Shared(Arc<DensityGrid>),
}

/// The prepared, camera-independent model of a scene on a volume.
#[derive(Clone, Debug)]
pub struct Model {
    volume: Arc<Volume>,
    scene: Arc<Scene>,
    illum: IllumOptions,
    data_labels: Arc<Vec<i64>>,
    materials: Arc<MaterialList>,
    coeffs: Arc<Coeffs>,
    grid: Arc<DensityGrid>,
    light: Arc<LightFields>,
    light_key: Arc<LightKey>,
    termination: Arc<TerminationBounds>,
    counters: Arc<Counters>,
}

/// Do `a` and `b` differ in nothing but the probe's geometry (so only its blocks of the
/// grid changed)?
fn probe_only_change(a: &Scene, b: &Scene) -> bool {
    let strip = |s: &Scene| Scene {
        probe: s.probe.as_ref().map(|p| crate::scene::Probe {
            a_um: DVec3::ZERO,
            b_um: None,
            radius_um: 0.0,
            ..p.clone()
        }),
        ..s.clone()
    };
    strip(a) == strip(b)
}

/// Every grey channel's window has finite ends with `lo < hi` (SPEC §2 divides by
/// `hi − lo`); the scene file and the GUI keep to this, a scene built in code may not.
fn check_windows(scene: &Scene) -> Result<(), RenderError> {
    for (i, style) in scene.channels.iter().enumerate() {
        let [lo, hi] = style.window;
        if !(lo.is_finite() && hi.is_finite() && lo < hi) {
            return Err(RenderError::Scene(crate::error::SceneError::Invalid {
                key: format!("channels[{i}].window"),
                message: format!("needs finite ends with lo < hi, got [{lo}, {hi}]"),
            }));
        }
    }
    Ok(())
}

/// The light direction of `scene`, normalised; a zero or non-finite vector is an error.
fn light_direction(scene: &Scene) -> Result<DVec3, RenderError> {
    scene.light.direction.try_normalize().ok_or_else(|| {
        RenderError::Scene(crate::error::SceneError::Invalid {
            key: "light.direction".to_owned(),
            message: "must be a non-zero vector".to_owned(),
        })
    })
}

impl Model {
    /// Prepare `scene` on `volume` with illumination `illum`, counting work in `counters`.
    pub fn new(
        volume: Arc<Volume>,
        scene: Scene,
        illum: IllumOptions,
        counters: Arc<Counters>,
    ) -> Result<Self, RenderError> {
        illum.validate()?;
        check_windows(&scene)?;
        if volume.voxel_count() == 0 {
            return Err(RenderError::InvalidOptions(
                "the volume has no voxels".into(),
            ));
        }
        let label_ch = material::label_channel(&scene, &volume);
        let data_labels = Arc::new(
            label_ch.map_or_else(Vec::new, |c| material::label_values_in_data(&volume, c)),
        );
        let materials = material::build(&scene, &volume, &data_labels)?;
        let probe = probe_block(&scene, &volume);
        let grid = DensityGrid::build(&volume, &scene, &materials, probe)?;
        Self::assemble(
            volume,
            scene,
            illum,
            data_labels,
            materials,
            GridSource::New(Box::new(grid)),
            None,
            None,
            counters,
        )
    }

    /// Put the parts together, computing the light fields unless `light` is given (with the
    /// σ^ex grids of `sigma_of`, when given: see [`LightFields::build_reusing`]).
    #[expect(clippy::too_many_arguments)] // The model's parts, each needed.
    fn assemble(
        volume: Arc<Volume>,
        scene: Scene,
        illum: IllumOptions,
        data_labels: Arc<Vec<i64>>,
        materials: MaterialList,
        grid: GridSource,
        light: Option<(Arc<LightFields>, Arc<LightKey>)>,
        sigma_of: Option<Arc<TemplateState>>,
        counters: Arc<Counters>,
    ) -> Result<Self, RenderError> {
        let direction = light_direction(&scene)?;
        let coeffs = Coeffs::new(&materials);
        let termination = termination_bounds(
            &coeffs,
            scene.light.intensity,
            scene.table.as_ref(),
            scene.background,
            scene.exposure,
        );
        let grid = match grid {
            GridSource::New(g) => Arc::new(*g),
            GridSource::Shared(g) => g,
        };
        let (light, light_key) = match light {
            Some(l) => l,
            None => {
                let key = LightKey {
                    options: illum,
                    direction,
                    l0: scene.light.intensity,
                    light_columns: materials.light.columns.clone(),
                };
                let fields = LightFields::build_reusing(
                    &grid,
                    &coeffs,
                    direction,
                    scene.light.intensity,
                    &illum,
                    &counters,
                    sigma_of.as_deref(),
                )?;
                (Arc::new(fields), Arc::new(key))
            }
        };
        Ok(Self {
            volume,
            scene: Arc::new(scene),
            illum,
            data_labels,
            materials: Arc::new(materials),
            coeffs: Arc::new(coeffs),
            grid,
            light,
            light_key,
            termination: Arc::new(termination),
            counters,
        })
    }

    /// Apply a new scene and illumination, rebuilding only what depends on what changed:
    /// a camera change touches nothing here (it belongs to the [`View`]); a colour, viewing
    /// absorption, exposure, background or table change keeps the grid and the light fields;
    /// a window rewrites that channel's grid values and relights; an excitation absorption,
    /// the light or the illumination options relight; a visibility rebuilds the grid and
    /// relights only when the material absorbs excitation light (else the excitation columns,
    /// and so the light fields, are unchanged: SPEC §3 removes an invisible material); a probe move
    /// replaces the probe block and relights, reporting the old and new blocks.
    pub fn edit(&self, scene: Scene, illum: IllumOptions) -> Result<(Self, Rebuilt), RenderError> {
        illum.validate()?;
        check_windows(&scene)?;
        let volume = Arc::clone(&self.volume);
        let old = &*self.scene;
        let mut rebuilt = Rebuilt::default();
        // Label values in the data depend only on the label channel.
        let data_labels =
            if material::label_channel(&scene, &volume) == material::label_channel(old, &volume) {
                Arc::clone(&self.data_labels)
            } else {
                let c = material::label_channel(&scene, &volume);
                Arc::new(c.map_or_else(Vec::new, |c| material::label_values_in_data(&volume, c)))
            };
        let materials = material::build(&scene, &volume, &data_labels)?;

        // The grid: reuse, rewindow channels, swap the probe block, or rebuild.
        let same_layout = materials.label_channel == self.materials.label_channel
            && materials.materials.len() == self.materials.materials.len()
            && materials
                .materials
                .iter()
                .zip(&self.materials.materials)
                .all(|(a, b)| a.source == b.source && a.visible == b.visible);
        let probe_changed = scene.probe.as_ref().map(|p| (p.a_um, p.b_um, p.radius_um))
            != old.probe.as_ref().map(|p| (p.a_um, p.b_um, p.radius_um));
        let mut new_grid: Option<DensityGrid> = None;
        if same_layout {
            for (channel, window) in grey_windows(&scene, &materials) {
                let current = self
                    .grid
                    .grey_sources()
                    .iter()
                    .find(|s| s.0 == channel)
                    .map(|s| s.1);
                if current.is_some_and(|w| w != window) {
                    new_grid
                        .get_or_insert_with(|| (*self.grid).clone())
                        .rewindow(&volume, channel, window);
                }
            }
            if probe_changed {
                let grid = new_grid.get_or_insert_with(|| (*self.grid).clone());
                let new_block = grid.probe_material.and(probe_block(&scene, &volume));
                rebuilt
                    .changed_blocks
                    .extend(grid.probe.as_ref().map(|b| b.bounds));
                rebuilt
                    .changed_blocks
                    .extend(new_block.as_ref().map(|b| b.bounds));
                rebuilt.changed_blocks.retain(|b| !b.is_empty());
                grid.probe = new_block;
            }
        } else {
            new_grid = Some(DensityGrid::build(
                &volume,
                &scene,
                &materials,
                probe_block(&scene, &volume),
            )?);
        }
        rebuilt.grid = new_grid.is_some();

        // The light fields: kept unless the densities or what they depend on changed.
        let direction = light_direction(&scene)?;
        let key = LightKey {
            options: illum,
            direction,
            l0: scene.light.intensity,
            light_columns: materials.light.columns.clone(),
        };
        // Only visibilities changed: every material still shown has the densities it had.
        let visibility_only = !same_layout
            && materials.label_channel == self.materials.label_channel
            && materials.materials.len() == self.materials.materials.len()
            && materials
                .materials
                .iter()
                .zip(&self.materials.materials)
                .all(|(a, b)| a.source == b.source)
            && scene
                .channels
                .iter()
                .map(|c| c.window)
                .eq(old.channels.iter().map(|c| c.window))
            && !probe_changed;
        let keep_light = (!rebuilt.grid || visibility_only) && key == *self.light_key;
        rebuilt.light = !keep_light;
        rebuilt.look = *old != scene || rebuilt.grid;
        let mut light = keep_light.then(|| (Arc::clone(&self.light), Arc::clone(&self.light_key)));
        // Selective re-illumination: only the probe's blocks changed, and nothing else the
        // light depends on — retrace just the light rays through them (exact).
        let only_probe_moved = rebuilt.grid
            && key == *self.light_key
            && !rebuilt.changed_blocks.is_empty()
            && probe_only_change(old, &scene);
        if only_probe_moved && let Some(grid) = new_grid.as_ref() {
            let coeffs = Coeffs::new(&materials);
            if let Some(fields) =
                self.light
                    .reilluminate(grid, &coeffs, &rebuilt.changed_blocks, &self.counters)
            {
                light = Some((Arc::new(fields), Arc::clone(&self.light_key)));
            }
        }
        // A light edit on the same grid and excitation columns: the kept σ^ex serves again
        // (the fields' template state was made on this grid, up to the probe's blocks).
        let sigma_of =
            (light.is_none() && !rebuilt.grid && key.light_columns == self.light_key.light_columns)
                .then(|| self.light.template.clone())
                .flatten();
        let model = Self::assemble(
            volume,
            scene,
            illum,
            data_labels,
            materials,
            new_grid.map_or_else(
                || GridSource::Shared(Arc::clone(&self.grid)),
                |g| GridSource::New(Box::new(g)),
            ),
            light,
            sigma_of,
            Arc::clone(&self.counters),
        )?;
        Ok((model, rebuilt))
    }

    /// The volume.
    pub fn volume(&self) -> &Arc<Volume> {
        &self.volume
    }

    /// The scene the model was prepared for.
    pub fn scene(&self) -> &Scene {
        &self.scene
    }

    /// The illumination options.
    pub fn illum(&self) -> IllumOptions {
        self.illum
    }

    /// The numbered materials and their groups.
    pub fn materials(&self) -> &MaterialList {
        &self.materials
    }

    /// The density grid.
    pub fn grid(&self) -> &Arc<DensityGrid> {
        &self.grid
    }

    /// The light fields.
    pub fn light(&self) -> &Arc<LightFields> {
        &self.light
    }

    /// The work counters (shared by every model derived by `edit`).
    pub fn counters(&self) -> &Arc<Counters> {
        &self.counters
    }

    /// Half the box extent, µm.
    pub fn half_extent_um(&self) -> DVec3 {
        DVec3::from(self.volume.extent_um()) * 0.5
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

/// The scene's probe scan-converted on the volume grid, if there is a probe.
fn probe_block(scene: &Scene, volume: &Volume) -> Option<ProbeBlock> {
    scene
        .probe
        .as_ref()
        .map(|p| ProbeBlock::scan_convert(p, volume.dims, volume.spacing_um()))
}

/// The view: the camera resolved against the box, and the interpolation mode.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct View {
    /// The camera frame and pixel size (SPEC §4).
    pub geometry: ViewGeometry,
    /// Sampling along view rays.
    pub interp: Interp,
    /// Adaptive ray termination (on unless [`Renderer::without_termination`]): a ray stops
    /// once what it can still add is below a quarter of an 8-bit step.
    pub terminate: bool,
}

/// A model seen through a view: renders any set of pixels.
#[derive(Clone, Debug)]
pub struct Renderer {
    model: Arc<Model>,
    view: View,
}

/// Pixels per parallel work item: large enough to amortise the scratch buffers.
const CHUNK_PX: usize = 64;

impl Renderer {
    /// A renderer of `model` through `camera` with `interp`.
    pub fn new(model: Arc<Model>, camera: &Camera, interp: Interp) -> Result<Self, RenderError> {
        interp.validate()?;
        if camera.width == 0 || camera.height == 0 {
            return Err(RenderError::InvalidOptions(
                "the image must be at least 1×1 pixels".into(),
            ));
        }
        if !(camera.zoom.is_finite() && camera.zoom > 0.0) {
            return Err(RenderError::InvalidOptions(format!(
                "zoom must be a positive number, found {}",
                camera.zoom
            )));
        }
        let geometry = ViewGeometry::new(camera, model.volume.extent_um());
        Ok(Self {
            model,
            view: View {
                geometry,
                interp,
                terminate: true,
            },
        })
    }

    /// The same model through another camera or interpolation (touches nothing but the view).
    pub fn with_view(&self, camera: &Camera, interp: Interp) -> Result<Self, RenderError> {
        Self::new(Arc::clone(&self.model), camera, interp)
    }

    /// The same renderer with adaptive ray termination off: every ray runs to the end of the
    /// volume (what `bench charts` compares termination with; `reference` never terminates).
    pub fn without_termination(mut self) -> Self {
        self.view.terminate = false;
        self
    }

    /// The same view on another model (after [`Model::edit`]).
    pub fn with_model(&self, model: Arc<Model>) -> Self {
        Self {
            model,
            view: self.view,
        }
    }

    /// The model.
    pub fn model(&self) -> &Arc<Model> {
        &self.model
    }

    /// The view.
    pub fn view(&self) -> &View {
        &self.view
    }

    /// The image size `(width, height)`.
    pub fn size(&self) -> (u32, u32) {
        let c = &self.view.geometry.camera;
        (c.width, c.height)
    }

    fn context(&self) -> ViewContext<'_> {
        let m = &*self.model;
        ViewContext {
            grid: &m.grid,
            coeffs: &m.coeffs,
            light: &m.light,
            half_extent_um: m.half_extent_um(),
            table: m.scene.table.as_ref(),
            background: m.scene.background,
            exposure: m.scene.exposure,
            interp: self.view.interp,
            termination: if self.view.terminate {
                &m.termination
            } else {
                &crate::viewing::NEVER_TERMINATE
            },
        }
    }

    /// Render the pixels `pixels` (`[px, py]`, any order, any subset) into `out` (one linear
    /// `exposure · I` RGB per pixel, same order), in parallel. Each value depends only on
    /// its pixel and the model. Pixels outside the image are rendered as the rays SPEC §4
    /// defines for them. `out` must be as long as `pixels`.
    pub fn render_pixels(
        &self,
        pixels: &[[u32; 2]],
        out: &mut [[f32; 3]],
    ) -> Result<(), RenderError> {
        if pixels.len() != out.len() {
            return Err(RenderError::InvalidOptions(format!(
                "render_pixels: {} pixels but {} output slots",
                pixels.len(),
                out.len()
            )));
        }
        self.render_pixels_into(pixels, out);
        Ok(())
    }

    /// [`Self::render_pixels`] without the length check: renders `pixels[k]` into `out[k]`
    /// for every `k` both slices have.
    fn render_pixels_into(&self, pixels: &[[u32; 2]], out: &mut [[f32; 3]]) {
        let ctx = self.context();
        let geometry = &self.view.geometry;
        let counters = &self.model.counters;
        // Small batches (the refiner's) still spread over every thread.
        let chunk = CHUNK_PX
            .min(pixels.len().div_ceil(4 * rayon::current_num_threads()))
            .max(1);
        pixels
            .par_chunks(chunk)
            .zip(out.par_chunks_mut(chunk))
            .for_each_init(
                || Scratch::new(&ctx),
                |scratch, (px, dst)| {
                    let (mut rays, mut samples) = (0u64, 0u64);
                    for (p, o) in px.iter().zip(dst.iter_mut()) {
                        let ray = geometry.ray(p[0], p[1]);
                        let r = ctx.trace(&ray, scratch);
                        rays += u64::from(r.met);
                        samples += r.samples;
                        *o = r.rgb.map(|x| x as f32);
                    }
                    Counters::add(&counters.view_rays, rays);
                    Counters::add(&counters.samples, samples);
                },
            );
    }

    /// Render every pixel of the view.
    pub fn render_image(&self) -> Image {
        let (w, h) = self.size();
        let pixels: Vec<[u32; 2]> = (0..h).flat_map(|y| (0..w).map(move |x| [x, y])).collect();
        let mut rgb = vec![[0f32; 3]; pixels.len()];
        self.render_pixels_into(&pixels, &mut rgb);
        Image {
            width: w,
            height: h,
            rgb,
        }
    }

    /// A conservative screen mask (row-major, `width · height`) of the pixels whose rays can
    /// meet a voxel of `blocks` — directly or in the mirror's reflection. Each box is widened
    /// by one voxel (trilinear support), its corners projected (SPEC §4), and the bounding
    /// rectangle widened by one pixel.
    pub fn pixels_meeting(&self, blocks: &[VoxelBox]) -> Vec<bool> {
        let (w, h) = self.size();
        let mut mask = vec![false; w as usize * h as usize];
        let m = &*self.model;
        let s = m.volume.spacing_um();
        let dims = m.volume.dims;
        let half = m.half_extent_um();
        let mirror_z = m
            .scene
            .table
            .as_ref()
            .filter(|t| t.mirror > 0.0)
            .map(|t| half.z + t.gap_um);
        for b in blocks.iter().filter(|b| !b.is_empty()) {
            // The box in world µm, widened by one voxel and clipped to the volume box.
            let lo = DVec3::from(std::array::from_fn::<f64, 3, _>(|a| {
                (b.lo[a].saturating_sub(1) as f64 * s[a]).max(0.0)
            })) - half;
            let hi = DVec3::from(std::array::from_fn::<f64, 3, _>(|a| {
                ((b.hi[a] + 1).min(dims[a]) as f64 * s[a]).max(0.0)
            })) - half;
            let mut images = vec![(lo, hi)];
            if let Some(zp) = mirror_z {
                // The reflection of the box about the table plane.
                images.push((
                    DVec3::new(lo.x, lo.y, 2.0 * zp - hi.z),
                    DVec3::new(hi.x, hi.y, 2.0 * zp - lo.z),
                ));
            }
            for (lo, hi) in images {
                let (mut x0, mut y0) = (f64::INFINITY, f64::INFINITY);
                let (mut x1, mut y1) = (f64::NEG_INFINITY, f64::NEG_INFINITY);
                for c in 0..8 {
                    let p = DVec3::new(
                        if c & 1 == 0 { lo.x } else { hi.x },
                        if c & 2 == 0 { lo.y } else { hi.y },
                        if c & 4 == 0 { lo.z } else { hi.z },
                    );
                    let (x, y) = self.view.geometry.project(p);
                    x0 = x0.min(x);
                    x1 = x1.max(x);
                    y0 = y0.min(y);
                    y1 = y1.max(y);
                }
                // Pixel centres at +½: pixel px covers [px, px + 1); widen by one pixel.
                let px0 = (x0.floor() - 1.0).max(0.0);
                let py0 = (y0.floor() - 1.0).max(0.0);
                let px1 = (x1.ceil() + 1.0).min(f64::from(w));
                let py1 = (y1.ceil() + 1.0).min(f64::from(h));
                if px1 <= px0 || py1 <= py0 {
                    continue;
                }
                for py in py0 as usize..py1 as usize {
                    for px in px0 as usize..px1 as usize {
                        mask[py * w as usize + px] = true;
                    }
                }
            }
        }
        mask
    }
}

#[cfg(test)]
mod tests {
    use super::display_u8;

    #[test]
    fn display_equals_f32_round_of_the_clamped_value() {
        let reference = |c: f32| (255.0 * c.clamp(0.0, 1.0)).round() as u8;
        // A dense sweep, and every value next to a rounding boundary.
        let mut values: Vec<f32> = (0..=2_000_000)
            .map(|k| k as f32 / 1_900_000.0 - 0.02)
            .collect();
        for k in 0..=510u32 {
            let edge = k as f32 / 510.0;
            let mut v = edge;
            for _ in 0..4 {
                values.push(v);
                v = f32::from_bits(v.to_bits().saturating_sub(1));
            }
            let mut v = edge;
            for _ in 0..4 {
                values.push(v);
                v = f32::from_bits(v.to_bits() + 1);
            }
        }
        for c in values {
            assert_eq!(display_u8(c), reference(c), "x = {c:e}");
        }
        assert_eq!(
            [f32::INFINITY, f32::NEG_INFINITY, f32::NAN].map(display_u8),
            [255, 0, 0]
        );
    }

    #[test]
    fn display_rounds_half_away_from_zero_and_clamps() {
        assert_eq!([0.5 / 255.0, 1.5 / 255.0, 2.0].map(display_u8), [1, 2, 255]);
        assert_eq!([-1.0, f32::NAN, 0.499 / 255.0].map(display_u8), [0, 0, 0]);
        assert_eq!([1.0, 0.0, 127.5 / 255.0].map(display_u8), [255, 0, 128]);
    }
}
