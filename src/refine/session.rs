//! A progressive view of a model on the real renderer: the model, the renderer and the
//! refiner together, and the one function that maps a user edit to what must be recomputed
//! (issue 4's four interactions). The GUI worker and `sfpview bench refine` both drive it.
//!
//! | edit | model ([`Model::edit`]) | refiner |
//! |---|---|---|
//! | yaw, pitch, zoom, image size, interpolation | – | [`Refiner::restart`] |
//! | pan by whole pixels (same fraction) | – | [`Refiner::translate`]: only the uncovered part is traced |
//! | pan by a fraction of a pixel | – | restart |
//! | colour, viewing absorption, exposure, background, table | kept grid and light | [`Refiner::recolour`] (blur prevention): no light ray |
//! | visibility | grid rebuilt; light kept unless the material absorbs excitation light | recolour |
//! | window, excitation absorption, light, illumination | rebuilt | recolour |
//! | probe geometry only | probe block, light | [`Refiner::invalidate`] of the pixels whose rays meet a changed voxel or light value ([`Renderer::pixels_changed_since`]) |
//!
//! A pan together with a model change translates first and then applies the model's edit.

use super::{Budget, Edit, PixelMask, Refiner, RefinerOptions, StepProgress, Tracer};
use crate::error::RenderError;
use crate::illumination::IllumOptions;
use crate::render::{Image, Model, Rebuilt, Renderer};
use crate::scene::camera::split_pan_px;
use crate::scene::{Camera, Scene};
use crate::viewing::Interp;
use std::sync::Arc;

/// The renderer as the refiner's [`Tracer`]: the refiner asks for any set of pixels and gets
/// exactly what [`Renderer::render_pixels`] gives for them, so a converged progressive image
/// is bit-identical to [`Renderer::render_image`].
impl Tracer for Renderer {
    fn size(&self) -> (u32, u32) {
        Renderer::size(self)
    }

    fn trace(&self, pixels: &[[u32; 2]], out: &mut [[f32; 3]]) {
        // The refiner hands as many output slots as pixels (the trait's contract).
        let traced = self.render_pixels(pixels, out);
        debug_assert!(traced.is_ok(), "{traced:?}");
    }
}

/// One refiner edit of a [`Plan`] (the owned form of [`Edit`]).
#[derive(Clone, Debug, PartialEq, Eq)]
pub enum PlannedEdit {
    /// The whole view changed.
    Restart,
    /// Every pixel may have changed a little.
    Recolour,
    /// Only the pixels in the mask may have changed.
    Invalidate(PixelMask),
    /// The picture moved by whole pixels.
    Translate {
        /// Pixels right.
        dx_px: i64,
        /// Pixels down.
        dy_px: i64,
    },
}

impl PlannedEdit {
    /// The refiner's [`Edit`].
    pub fn as_edit(&self) -> Edit<'_> {
        match self {
            Self::Restart => Edit::Restart,
            Self::Recolour => Edit::Recolour,
            Self::Invalidate(mask) => Edit::Invalidate(mask),
            Self::Translate { dx_px, dy_px } => Edit::Translate {
                dx_px: *dx_px,
                dy_px: *dy_px,
            },
        }
    }
}

/// A prepared edit: the new model and renderer (the expensive part, done without touching
/// the session) and the refiner edits that answer it, in order.
#[derive(Clone, Debug)]
pub struct Plan {
    /// The new model.
    pub model: Arc<Model>,
    /// The new renderer (the new model through the new view).
    pub renderer: Renderer,
    /// What the model rebuilt.
    pub rebuilt: Rebuilt,
    /// The refiner edits, applied in this order (none: nothing changed).
    pub edits: Vec<PlannedEdit>,
}

/// The model, the renderer and the refiner of one progressive view.
#[derive(Clone, Debug)]
pub struct Session {
    model: Arc<Model>,
    renderer: Renderer,
    refiner: Refiner,
}

impl Session {
    /// A session showing `model` through `camera` with `interp`; nothing traced yet.
    pub fn new(
        model: Arc<Model>,
        camera: &Camera,
        interp: Interp,
        options: RefinerOptions,
    ) -> Result<Self, RenderError> {
        let renderer = Renderer::new(Arc::clone(&model), camera, interp)?;
        let refiner = Refiner::with_options(&renderer, options);
        Ok(Self {
            model,
            renderer,
            refiner,
        })
    }

    /// The model.
    pub fn model(&self) -> &Arc<Model> {
        &self.model
    }

    /// The renderer (the current tracer).
    pub fn renderer(&self) -> &Renderer {
        &self.renderer
    }

    /// The refiner: the current image and its refresh surface.
    pub fn refiner(&self) -> &Refiner {
        &self.refiner
    }

    /// Refines within `budget` (see [`Refiner::step`]).
    pub fn step(&mut self, budget: Budget) -> StepProgress {
        self.refiner.step(&self.renderer, budget)
    }

    /// Steps until every pixel is traced.
    pub fn converge(&mut self) {
        while !self.step(Budget::Rays(u64::MAX)).done {}
    }

    /// The current image (linear `exposure · I`); exact once [`Refiner::is_done`].
    pub fn image(&self) -> Image {
        let (width, height) = self.refiner.size();
        Image {
            width,
            height,
            rgb: self.refiner.linear().to_vec(),
        }
    }

    /// Prepares showing `scene` (camera included) with `illum` and `interp`: edits the model
    /// (rebuilding only what changed), makes the new renderer and decides the refiner edits.
    /// The session is not touched; [`Self::commit`] applies the plan.
    pub fn plan(
        &self,
        scene: Scene,
        illum: IllumOptions,
        interp: Interp,
    ) -> Result<Plan, RenderError> {
        let old_scene = self.model.scene();
        let camera = scene.camera;
        // The scene apart from the camera: what the model depends on.
        let mut model_scene = scene.clone();
        model_scene.camera = old_scene.camera;
        let model_changed = model_scene != *old_scene || illum != self.model.illum();
        let (model, rebuilt) = if scene == *old_scene && illum == self.model.illum() {
            (Arc::clone(&self.model), Rebuilt::default())
        } else {
            let (m, r) = self.model.edit(scene.clone(), illum)?;
            (Arc::new(m), r)
        };
        let renderer = Renderer::new(Arc::clone(&model), &camera, interp)?;
        let old_view = self.renderer.view();
        let old_camera = old_view.geometry.camera;
        let same_view = old_view.interp == interp
            && old_camera.yaw_deg == camera.yaw_deg
            && old_camera.pitch_deg == camera.pitch_deg
            && old_camera.zoom == camera.zoom
            && old_camera.width == camera.width
            && old_camera.height == camera.height;
        let mut edits = Vec::new();
        if !same_view {
            edits.push(PlannedEdit::Restart);
        } else {
            match whole_pixel_shift(&old_camera, &camera) {
                Some((0, 0)) => {}
                Some((dx_px, dy_px)) => edits.push(PlannedEdit::Translate { dx_px, dy_px }),
                None => edits.push(PlannedEdit::Restart),
            }
        }
        if model_changed && edits.first() != Some(&PlannedEdit::Restart) {
            // Only the probe's geometry changed: a localised change.
            let mut rest = model_scene.clone();
            if let (Some(new), Some(old)) = (rest.probe.as_mut(), old_scene.probe.as_ref()) {
                new.a_um = old.a_um;
                new.b_um = old.b_um;
                new.radius_um = old.radius_um;
            }
            let probe_only = rest == *old_scene && illum == self.model.illum();
            if probe_only {
                let changed = renderer.pixels_changed_since(&self.model, &rebuilt.changed_blocks);
                let (w, h) = renderer.size();
                edits.push(PlannedEdit::Invalidate(PixelMask::from_bools(
                    w, h, &changed,
                )));
            } else {
                edits.push(PlannedEdit::Recolour);
            }
        }
        Ok(Plan {
            model,
            renderer,
            rebuilt,
            edits,
        })
    }

    /// Shows `plan`'s model and view, answering with its refiner edits.
    pub fn commit(&mut self, plan: Plan) {
        for edit in &plan.edits {
            self.refiner.apply(&edit.as_edit(), &plan.renderer);
        }
        self.model = plan.model;
        self.renderer = plan.renderer;
    }

    /// Shows `plan`'s model and view rendered from scratch, for comparison: a fresh refiner
    /// with the same options, nothing on screen (black) and nothing traced.
    pub fn commit_from_scratch(&mut self, plan: Plan) {
        self.refiner = Refiner::with_options(&plan.renderer, self.refiner.options());
        self.model = plan.model;
        self.renderer = plan.renderer;
    }

    /// [`Self::plan`] then [`Self::commit`]; returns the refiner edits applied.
    pub fn apply(
        &mut self,
        scene: Scene,
        illum: IllumOptions,
        interp: Interp,
    ) -> Result<Vec<PlannedEdit>, RenderError> {
        let plan = self.plan(scene, illum, interp)?;
        let edits = plan.edits.clone();
        self.commit(plan);
        Ok(edits)
    }
}

/// The pan from `old` to `new` as whole pixels `(dx, dy)`, when the fractional parts agree
/// ([`split_pan_px`]): then every kept pixel's ray is bit-identical. `None` otherwise.
pub fn whole_pixel_shift(old: &Camera, new: &Camera) -> Option<(i64, i64)> {
    let (wx0, fx0) = split_pan_px(old.pan_x_px);
    let (wy0, fy0) = split_pan_px(old.pan_y_px);
    let (wx1, fx1) = split_pan_px(new.pan_x_px);
    let (wy1, fy1) = split_pan_px(new.pan_y_px);
    if fx0 != fx1 || fy0 != fy1 {
        return None;
    }
    let whole = |d: f64| {
        // Beyond any image size a shift uncovers everything anyway; refuse the absurd.
        (d.is_finite() && d.abs() < 1e15).then_some(d as i64)
    };
    Some((whole(wx1 - wx0)?, whole(wy1 - wy0)?))
}
