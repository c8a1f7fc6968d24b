//! The render pipeline: prepared model (windowed density grid, materials, light fields) →
//! viewing of any set of pixels → an image.
//!
//! * [`Model`] is everything that does not depend on the camera: the volume, the scene, the
//!   material list, the density grid and the light fields, each behind an `Arc` so a GUI
//!   worker can hold a snapshot while the UI edits. [`Model::update`] shows a new scene,
//!   rebuilding only what the [`Change`](crate::scene::Change) touches (see [`Rebuilt`]).
//! * [`Renderer`] is a model plus a view (camera and interpolation): [`Renderer::render_pixels`]
//!   renders any list of pixels, [`Renderer::render_image`] all of them; a pixel's value
//!   depends only on the pixel and the model, never on the batch it was rendered in.

pub mod budget;
mod light;
pub use light::{COARSE_FIRST_MAX_POINTS, COARSE_FIRST_MIN_POINTS, coarse_first};
pub mod pick;
pub mod screen;
pub mod update;

pub use crate::model::{CounterSnapshot, Counters};

use crate::error::{IllumError, RenderError};
use crate::illumination::{IllumMethod, IllumOptions, LightFields, back};
use crate::memory::{MemoryError, try_collect, try_vec_with, try_zeroed_vec};
use crate::model::grid::RawKind;
use crate::model::{ClearCells, Coeffs, DensityGrid, IndexBox, ProbeBlock, VolumeBox};
use crate::scene::material::{self, MaterialList};
use crate::scene::{Camera, Ray, Scene, ViewGeometry};
use crate::viewing::integrator::Scratch;
use crate::viewing::kernel::{FastState, Kernel};
use crate::viewing::{Interp, RayResult, TerminationBounds, ViewContext, termination_bounds};
use crate::volume::Volume;
use glam::DVec3;
use rayon::prelude::*;
use std::sync::{Arc, Mutex, OnceLock, PoisonError};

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

/// What [`Model::update`] rebuilt, so callers (the refiner, the GUI) know what to redraw.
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
    pub changed_blocks: Vec<IndexBox>,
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

impl LightKey {
    /// The key of `scene` with `materials` and `illum`; a zero light direction is an error.
    fn new(
        scene: &Scene,
        materials: &MaterialList,
        illum: IllumOptions,
    ) -> Result<Self, RenderError> {
        Ok(Self {
            options: illum,
            direction: light_direction(scene)?,
            l0: scene.light.intensity,
            light_columns: materials.light.columns.clone(),
        })
    }
}

/// What bounds the builds of a model and of the models [`Model::update`] derives from it:
/// the memory budget they are checked against before allocating, and a token another
/// thread raises to stop a build made stale by a newer edit (checked between the build's
/// stages; a raised token ends the build with [`RenderError::Cancelled`]).
#[derive(Clone, Debug)]
pub struct BuildLimits {
    /// The memory budget.
    pub budget: crate::memory::Budget,
    /// Raised: stop building.
    pub cancel: crate::volume::CancelToken,
}

impl BuildLimits {
    /// The program's budget ([`crate::memory::budget`]), never cancelled.
    pub fn program() -> Self {
        Self {
            budget: crate::memory::budget(),
            cancel: crate::volume::CancelToken::new(),
        }
    }

    /// `Err(Cancelled)` once the token is raised.
    fn check_cancelled(&self) -> Result<(), RenderError> {
        if self.cancel.is_cancelled() {
            Err(RenderError::Cancelled)
        } else {
            Ok(())
        }
    }
}

/// A model's light fields (SPEC §3.4). Those of back sampling are built only when first read
/// ([`Model::light`]): the reference (`--illum back --interp reference`, SPEC §5) integrates
/// the light back from every view sample point and reads no field, so a model seen only
/// through it never builds them. Every other method's are built with the model. Models whose
/// light is the same (an update that keeps it) share one, so whichever reads the fields
/// first builds them for all (on its grid, which has the same `σ^ex`).
#[derive(Debug)]
struct ModelLight {
    /// The fields, once built.
    fields: OnceLock<Arc<LightFields>>,
    /// The light without any field (method `none`: `L0`, `ℓ`, the lattice): what per-point
    /// light reads.
    bare: LightFields,
    /// Where `σ^ex` is exactly 0, for per-point light marches; made when first needed.
    clear: OnceLock<ClearCells>,
    /// For back sampling's fields, built when first read: the options and what the update
    /// that made this model hands on (see [`light::build`]).
    pending: Option<(IllumOptions, light::Reuse)>,
    /// Held while `fields` or `clear` is being made.
    building: Mutex<()>,
}

impl ModelLight {
    /// The light of `key` on `grid` (a method but back sampling builds its fields now).
    fn new(
        grid: &DensityGrid,
        coeffs: &Coeffs,
        key: &LightKey,
        counters: &Counters,
        reuse: light::Reuse,
    ) -> Result<Self, RenderError> {
        let bare_options = IllumOptions {
            method: IllumMethod::None,
            rho: 1,
            light_reduce: key.options.light_reduce,
        };
        let bare =
            LightFields::build(grid, coeffs, key.direction, key.l0, &bare_options, counters)?;
        if key.options.method == IllumMethod::Back {
            return Ok(Self {
                fields: OnceLock::new(),
                bare,
                clear: OnceLock::new(),
                pending: Some((key.options, reuse)),
                building: Mutex::new(()),
            });
        }
        let built = light::build(
            grid,
            coeffs,
            key.direction,
            key.l0,
            &key.options,
            counters,
            reuse,
        )?;
        Ok(Self {
            fields: OnceLock::from(Arc::new(built)),
            bare,
            clear: OnceLock::new(),
            pending: None,
            building: Mutex::new(()),
        })
    }

    /// `fields`, already built (selective re-illumination's).
    fn built(fields: LightFields) -> Self {
        // Every part but the fields themselves (cloning those to drop them would hold a
        // second copy of every field for a moment).
        let bare = LightFields {
            method: IllumMethod::None,
            lattice: fields.lattice,
            fields: Vec::new(),
            l0: fields.l0,
            groups: fields.groups,
            direction: fields.direction,
            template: None,
        };
        Self {
            fields: OnceLock::from(Arc::new(fields)),
            bare,
            clear: OnceLock::new(),
            pending: None,
            building: Mutex::new(()),
        }
    }

    /// The clear cells of `grid` for `coeffs` (see [`ClearCells`]), made now when not yet;
    /// an error when their bits do not fit in memory.
    fn clear(&self, grid: &DensityGrid, coeffs: &Coeffs) -> Result<&ClearCells, RenderError> {
        let _one = self.building.lock().unwrap_or_else(PoisonError::into_inner);
        if let Some(clear) = self.clear.get() {
            return Ok(clear);
        }
        let made = ClearCells::new(grid, coeffs)?;
        Ok(self.clear.get_or_init(|| made))
    }

    /// The fields, back sampling's built now on `grid` when they were not yet (one build at
    /// a time: the others wait for it); an error when their buffers do not fit in memory
    /// (the options were validated when `self` was made).
    fn fields(
        &self,
        grid: &DensityGrid,
        coeffs: &Coeffs,
        counters: &Counters,
    ) -> Result<&Arc<LightFields>, RenderError> {
        if let Some(fields) = self.fields.get() {
            return Ok(fields);
        }
        let _one = self.building.lock().unwrap_or_else(PoisonError::into_inner);
        if let Some(fields) = self.fields.get() {
            return Ok(fields);
        }
        let bare = &self.bare;
        let built = match &self.pending {
            Some((options, reuse)) => light::build(
                grid,
                coeffs,
                bare.direction,
                bare.l0,
                options,
                counters,
                reuse.clone(),
            )?,
            None => LightFields {
                method: IllumMethod::Back,
                fields: back::build(
                    grid,
                    coeffs,
                    bare.direction,
                    bare.l0,
                    &bare.lattice,
                    counters,
                )
                .map_err(IllumError::from)?,
                ..bare.clone()
            },
        };
        Ok(self.fields.get_or_init(|| Arc::new(built)))
    }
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
    light: Arc<ModelLight>,
    light_key: Arc<LightKey>,
    termination: Arc<TerminationBounds>,
    counters: Arc<Counters>,
    limits: BuildLimits,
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
    /// Prepare `scene` on `volume` with illumination `illum`, counting work in `counters`;
    /// a model over the program's memory budget ([`crate::memory::budget`]) is refused.
    pub fn new(
        volume: Arc<Volume>,
        scene: Scene,
        illum: IllumOptions,
        counters: Arc<Counters>,
    ) -> Result<Self, RenderError> {
        Self::new_within(volume, scene, illum, counters, BuildLimits::program())
    }

    /// [`Self::new`] within `limits` (the window's memory limit and cancel token), which the
    /// models [`Self::update`] derives keep.
    pub fn new_within(
        volume: Arc<Volume>,
        scene: Scene,
        illum: IllumOptions,
        counters: Arc<Counters>,
        limits: BuildLimits,
    ) -> Result<Self, RenderError> {
        Self::new_lit(volume, scene, illum, counters, limits, false)
    }

    /// [`Self::new_within`], its light lit with [`coarse_first`]'s coarser options when it
    /// gives some (the model's [`Self::illum`] says which): what a session shows first while
    /// the light of `illum` is built. The memory budget is checked for `illum`'s model.
    pub fn new_coarse_first(
        volume: Arc<Volume>,
        scene: Scene,
        illum: IllumOptions,
        counters: Arc<Counters>,
        limits: BuildLimits,
    ) -> Result<Self, RenderError> {
        Self::new_lit(volume, scene, illum, counters, limits, true)
    }

    /// [`Self::new_within`], lit coarse first when `coarse` says so.
    fn new_lit(
        volume: Arc<Volume>,
        scene: Scene,
        illum: IllumOptions,
        counters: Arc<Counters>,
        limits: BuildLimits,
        coarse: bool,
    ) -> Result<Self, RenderError> {
        illum.validate()?;
        check_windows(&scene)?;
        if volume.voxel_count() == 0 {
            return Err(RenderError::EmptyVolume);
        }
        let data_labels = data_labels(&scene, &volume);
        let materials = material::build(&scene, &volume, &data_labels)?;
        budget::check_model(&volume, &materials, illum, limits.budget)?;
        limits.check_cancelled()?;
        let probe = probe_block(&scene, &volume);
        let grid = DensityGrid::build(&volume, &scene, &materials, probe)?;
        let lit = coarse
            .then(|| coarse_first(illum, volume.dims))
            .flatten()
            .unwrap_or(illum);
        Self::assemble(
            volume,
            scene,
            lit,
            data_labels,
            materials,
            GridSource::New(Box::new(grid)),
            None,
            light::Reuse::Nothing,
            counters,
            limits,
        )
    }

    /// Put the parts together, computing the light fields unless `light` is given (reusing
    /// what `reuse` hands on: see [`light::build`]; back sampling's when first read, see
    /// [`ModelLight`]).
    #[expect(clippy::too_many_arguments)] // The model's parts, each needed.
    fn assemble(
        volume: Arc<Volume>,
        scene: Scene,
        illum: IllumOptions,
        data_labels: Arc<Vec<i64>>,
        materials: MaterialList,
        grid: GridSource,
        light: Option<(Arc<ModelLight>, Arc<LightKey>)>,
        reuse: light::Reuse,
        counters: Arc<Counters>,
        limits: BuildLimits,
    ) -> Result<Self, RenderError> {
        limits.check_cancelled()?;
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
                let key = LightKey::new(&scene, &materials, illum)?;
                let light = ModelLight::new(&grid, &coeffs, &key, &counters, reuse)?;
                (Arc::new(light), Arc::new(key))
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
            limits,
        })
    }

    /// What bounds this model's builds (and those of the models derived from it).
    pub fn limits(&self) -> &BuildLimits {
        &self.limits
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

    /// This model with its views read without empty-space skipping (the grid's map of
    /// occupied cells left out, [`crate::model::ViewCells`]): the same images at the cost of
    /// every sample, for comparisons and benchmarks.
    pub fn without_empty_space_skipping(&self) -> Self {
        Self {
            grid: Arc::new(self.grid.without_view_cells()),
            ..self.clone()
        }
    }

    /// The light fields (back sampling's are built here when first asked for: an error
    /// when they do not fit in memory).
    pub fn light(&self) -> Result<&Arc<LightFields>, RenderError> {
        self.light.fields(&self.grid, &self.coeffs, &self.counters)
    }

    /// The light fields if they are built: `None` only for back sampling's before anything
    /// read them (see [`Self::light`]).
    pub fn light_built(&self) -> Option<&Arc<LightFields>> {
        self.light.fields.get()
    }

    /// Does viewing with `interp` integrate the light back from every view sample point
    /// instead of reading light fields? The reference of SPEC §5: `reference` viewing of
    /// back sampling's light.
    pub fn light_per_point(&self, interp: Interp) -> bool {
        interp == Interp::Reference && self.illum.method == IllumMethod::Back
    }

    /// The work counters (shared by every model derived by [`Self::update`]).
    pub fn counters(&self) -> &Arc<Counters> {
        &self.counters
    }

    /// The volume's box and its two frames (world and volume).
    pub fn volume_box(&self) -> VolumeBox {
        self.grid.volume_box()
    }

    /// Half the box extent, µm.
    pub fn half_extent_um(&self) -> DVec3 {
        self.volume_box().half_extent_um
    }
}

/// The label values in the data of `scene`'s label channel (none without one).
fn data_labels(scene: &Scene, volume: &Volume) -> Arc<Vec<i64>> {
    let channel = material::label_channel(scene, volume);
    Arc::new(channel.map_or_else(Vec::new, |c| material::label_values_in_data(volume, c)))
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
    /// The common scene's walks specialised for its number of channels (on unless
    /// [`Renderer::with_general_walks`]: the same pixels either way).
    pub specialised: bool,
}

/// A model seen through a view: renders any set of pixels.
#[derive(Clone, Debug)]
pub struct Renderer {
    model: Arc<Model>,
    view: View,
}

/// The Morton (Z-order) key of a pixel: the bits of `x` and `y` interleaved (below 2³² for
/// the image sides a camera may have, at most 16384, so it packs with a `u32` index).
fn morton([x, y]: [u32; 2]) -> u64 {
    /// Spreads the 32 bits of `v` to the even bits of a `u64`.
    fn spread(v: u32) -> u64 {
        let mut v = u64::from(v);
        v = (v | (v << 16)) & 0x0000_FFFF_0000_FFFF;
        v = (v | (v << 8)) & 0x00FF_00FF_00FF_00FF;
        v = (v | (v << 4)) & 0x0F0F_0F0F_0F0F_0F0F;
        v = (v | (v << 2)) & 0x3333_3333_3333_3333;
        (v | (v << 1)) & 0x5555_5555_5555_5555
    }
    spread(x) | (spread(y) << 1)
}

/// The bits of a Morton key `code` taken apart: the even ones `x`, the odd ones `y`
/// ([`morton`]'s inverse, for keys of 32-bit halves).
fn morton_xy(code: u64) -> [u32; 2] {
    /// Packs the even bits of `v` into the low 32.
    fn compact(v: u64) -> u32 {
        let mut v = v & 0x5555_5555_5555_5555;
        v = (v | (v >> 1)) & 0x3333_3333_3333_3333;
        v = (v | (v >> 2)) & 0x0F0F_0F0F_0F0F_0F0F;
        v = (v | (v >> 4)) & 0x00FF_00FF_00FF_00FF;
        v = (v | (v >> 8)) & 0x0000_FFFF_0000_FFFF;
        ((v | (v >> 16)) & 0xFFFF_FFFF) as u32
    }
    [compact(code), compact(code >> 1)]
}

/// The side of the squares [`morton_pixels`] lists a square at a time (a power of two).
const MORTON_SQUARE: u32 = 64;

/// Every pixel of a `width × height` image in Morton order, the order [`morton`] keys sort
/// them in, listed without sorting: a pixel's key is its square's key above its offset's in
/// the square, so the squares of [`MORTON_SQUARE`]² in Morton order, each by one table of its
/// offsets in Morton order, give it (pixels outside the image left out).
fn morton_pixels(width: u32, height: u32) -> Result<Vec<[u32; 2]>, MemoryError> {
    let side = MORTON_SQUARE;
    let offsets: Vec<[u32; 2]> = (0..u64::from(side * side)).map(morton_xy).collect();
    let squares = u64::from(width.max(height).div_ceil(side).next_power_of_two());
    let inside = |&[x, y]: &[u32; 2]| x < width && y < height;
    let corners = (0..squares * squares)
        .map(|key| morton_xy(key).map(|c| c * side))
        .filter(inside);
    let pixels = corners
        .flat_map(|[sx, sy]| offsets.iter().map(move |&[dx, dy]| [sx + dx, sy + dy]))
        .filter(inside);
    try_collect(
        width as usize * height as usize,
        pixels,
        "the image's pixel list",
    )
}

/// Batches of fewer pixels are sorted into Morton order on the calling thread.
const PARALLEL_SORT_PX: usize = 1 << 14;

/// Pixels per parallel work item: large enough to amortise the scratch buffers.
const CHUNK_PX: usize = 64;

impl Renderer {
    /// A renderer of `model` through `camera` with `interp`.
    pub fn new(model: Arc<Model>, camera: &Camera, interp: Interp) -> Result<Self, RenderError> {
        if camera.width == 0 || camera.height == 0 {
            return Err(RenderError::EmptyImage);
        }
        if !(camera.zoom.is_finite() && camera.zoom > 0.0) {
            return Err(RenderError::Zoom { zoom: camera.zoom });
        }
        let geometry = ViewGeometry::new(camera, model.volume.extent_um());
        let renderer = Self {
            model,
            view: View {
                geometry,
                interp,
                terminate: true,
                specialised: true,
            },
        };
        // What the view reads is made now (back sampling's fields, the reference's clear
        // cells), so a lack of memory for it is this call's error, not a failed trace.
        renderer.context()?;
        Ok(renderer)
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

    /// The same renderer tracing every scene with the general walks (what the tests compare
    /// the specialised ones with).
    pub fn with_general_walks(mut self) -> Self {
        self.view.specialised = false;
        self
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

    /// What the view's rays read. A view that reads light fields has them built here, on
    /// the calling thread, before any ray is traced (an error when they do not fit).
    fn context(&self) -> Result<ViewContext<'_>, RenderError> {
        let m = &*self.model;
        let per_point_light = m.light_per_point(self.view.interp);
        Ok(ViewContext {
            grid: &m.grid,
            coeffs: &m.coeffs,
            light: if per_point_light {
                &m.light.bare
            } else {
                m.light()?
            },
            per_point_light,
            clear: if per_point_light {
                Some(m.light.clear(&m.grid, &m.coeffs)?)
            } else {
                None
            },
            volume_box: m.volume_box(),
            table: m.scene.table.as_ref(),
            background: m.scene.background,
            exposure: m.scene.exposure,
            interp: self.view.interp,
            termination: if self.view.terminate {
                &m.termination
            } else {
                &crate::viewing::NEVER_TERMINATE
            },
        })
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
            return Err(RenderError::PixelSlots {
                pixels: pixels.len(),
                slots: out.len(),
            });
        }
        self.render_pixels_into(pixels, out, false)
    }

    /// [`Self::render_pixels`] without the length check: renders `pixels[k]` into `out[k]`
    /// for every `k` both slices have; `in_order` when `pixels` are in Morton order already.
    fn render_pixels_into(
        &self,
        pixels: &[[u32; 2]],
        out: &mut [[f32; 3]],
        in_order: bool,
    ) -> Result<(), RenderError> {
        let ctx = self.context()?;
        // Prefetching ahead pays off only for sparse batches (see `Kernel::with_prefetch`):
        // off when the pixels are at least half of the view.
        let (w, h) = self.size();
        let sparse = pixels.len().saturating_mul(2) < w as usize * h as usize;
        // The fast kernels for every mode but the reference, one per raw type.
        macro_rules! fast {
            ($t:ty) => {
                match Kernel::<$t>::new(&ctx).map(|k| {
                    k.with_prefetch(sparse)
                        .with_specialised(self.view.specialised)
                }) {
                    Some(kernel) => {
                        let trace = |ray: &Ray, scratch: &mut Scratch, fast: &mut FastState| {
                            kernel.trace(ray, fast, scratch)
                        };
                        return self.trace_all(&ctx, pixels, out, in_order, trace);
                    }
                    None => debug_assert!(false, "the grid is not read as {}", stringify!($t)),
                }
            };
        }
        if ctx.interp != Interp::Reference {
            match ctx.grid.raw_kind() {
                RawKind::U8 => fast!(u8),
                RawKind::U16 => fast!(u16),
                RawKind::F32 => fast!(f32),
            }
        }
        self.trace_all(&ctx, pixels, out, in_order, |ray, scratch, _| {
            ctx.trace(ray, scratch)
        })
    }

    /// Traces `pixels[k]` into `out[k]` with `trace`, in parallel chunks, counting rays and
    /// samples. The pixels are traced in Morton (Z) order, whatever order they come in:
    /// neighbouring rays read neighbouring voxels, so a chunk's rays share the cache lines
    /// they load (tracing in that order took a third of the time of row order on a
    /// 512×512×64 stack). Each value still depends only on its pixel. The order and the
    /// traced values (24 bytes a pixel) are allocated fallibly. Pixels `in_order` (Morton
    /// order already: a whole image, [`morton_pixels`]) are traced as they come.
    fn trace_all(
        &self,
        ctx: &ViewContext<'_>,
        pixels: &[[u32; 2]],
        out: &mut [[f32; 3]],
        in_order: bool,
        trace: impl Fn(&Ray, &mut Scratch, &mut FastState) -> RayResult + Sync,
    ) -> Result<(), RenderError> {
        if in_order {
            self.trace_in_order(ctx, pixels, out, trace);
            return Ok(());
        }
        let n = pixels.len();
        // Each pixel's Morton key above its index, sorted as plain integers: the key is
        // computed once a pixel, not at every comparison.
        let mut order: Vec<u64> = try_vec_with(n, "the render's pixel order", |i| {
            (morton(pixels[i]) << 32) | i as u64
        })?;
        if pixels.len() < PARALLEL_SORT_PX {
            order.sort_unstable();
        } else {
            order.par_sort_unstable();
        }
        let index = |key: u64| (key & u64::from(u32::MAX)) as usize;
        let in_order = order.iter().map(|&key| pixels[index(key)]);
        let sorted = try_collect(n, in_order, "the render's pixel order")?;
        let mut traced = try_zeroed_vec::<[f32; 3]>(n, "the rendered pixels")?;
        self.trace_in_order(ctx, &sorted, &mut traced, trace);
        for (&key, rgb) in order.iter().zip(traced) {
            out[index(key)] = rgb;
        }
        Ok(())
    }

    /// [`Self::trace_all`] in the order given.
    fn trace_in_order(
        &self,
        ctx: &ViewContext<'_>,
        pixels: &[[u32; 2]],
        out: &mut [[f32; 3]],
        trace: impl Fn(&Ray, &mut Scratch, &mut FastState) -> RayResult + Sync,
    ) {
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
                || (Scratch::new(ctx), FastState::new(ctx)),
                |(scratch, fast), (px, dst)| {
                    let (mut rays, mut samples) = (0u64, 0u64);
                    for (p, o) in px.iter().zip(dst.iter_mut()) {
                        let ray = geometry.ray(p[0], p[1]);
                        let r = trace(&ray, scratch, fast);
                        rays += u64::from(r.met);
                        samples += r.samples;
                        *o = r.rgb.map(|x| x as f32);
                    }
                    Counters::add(&counters.view_rays, rays);
                    Counters::add(&counters.samples, samples);
                },
            );
    }

    /// Render every pixel of the view. Its buffers are allocated fallibly: an image the
    /// memory does not hold is an error, not an abort.
    pub fn render_image(&self) -> Result<Image, RenderError> {
        let (w, h) = self.size();
        let n = w as usize * h as usize;
        // Listed in the order the tracer takes them: no sort.
        let pixels = morton_pixels(w, h)?;
        let mut traced = try_zeroed_vec::<[f32; 3]>(n, "the rendered pixels")?;
        self.render_pixels_into(&pixels, &mut traced, true)?;
        let mut rgb = try_zeroed_vec::<[f32; 3]>(n, "the image")?;
        for (&[x, y], c) in pixels.iter().zip(traced) {
            rgb[y as usize * w as usize + x as usize] = c;
        }
        Ok(Image {
            width: w,
            height: h,
            rgb,
        })
    }
}

#[cfg(test)]
mod tests {
    use super::{display_u8, morton, morton_pixels, morton_xy};

    #[test]
    fn a_whole_image_is_listed_in_the_order_its_keys_sort() {
        for (w, h) in [(1, 1), (3, 5), (64, 64), (65, 130), (200, 7), (7, 300)] {
            let mut sorted: Vec<[u32; 2]> =
                (0..h).flat_map(|y| (0..w).map(move |x| [x, y])).collect();
            sorted.sort_by_key(|&p| morton(p));
            assert_eq!(morton_pixels(w, h).expect("small"), sorted, "{w} × {h}");
        }
        for p in [
            [0, 0],
            [1, 0],
            [0, 1],
            [12345, 678],
            [16383, 16383],
            [u32::MAX, 7],
        ] {
            assert_eq!(morton_xy(morton(p)), p);
        }
    }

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
