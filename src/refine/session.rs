//! A progressive view of a model on the real renderer: the model, the renderer and the
//! refiner together, and the one function that maps a new scene to what must be recomputed
//! (issue 4's four interactions): [`Session::plan`] reads the scene's [`Change`] (the
//! invalidation table is ARCHITECTURE.md's "What invalidates what"), updates the model
//! ([`Model::update`]) and picks the refiner's [`Redraw`]s. The GUI worker and
//! `sfpview bench refine` both drive it.

use super::clock::{Clock, SystemClock};
use super::{Budget, PixelMask, Redraw, Refiner, RefinerOptions, StepProgress, Tracer};
use crate::error::RenderError;
use crate::illumination::IllumOptions;
use crate::memory::MemoryError;
use crate::render::{Image, Model, Rebuilt, Renderer};
use crate::scene::camera::split_pan_px;
use crate::scene::{Camera, Change, Scene};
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

/// A prepared change of scene: the new model and renderer (the expensive part, done without
/// touching the session) and the refiner's redraws that answer it, in order.
#[derive(Clone, Debug)]
pub struct Plan {
    /// The new model.
    pub model: Arc<Model>,
    /// The new renderer (the new model through the new view).
    pub renderer: Renderer,
    /// What the model rebuilt.
    pub rebuilt: Rebuilt,
    /// The refiner's redraws, in this order (none: nothing changed).
    pub redraws: Vec<Redraw>,
}

/// The model, the renderer and the refiner of one progressive view.
#[derive(Clone, Debug)]
pub struct Session {
    model: Arc<Model>,
    renderer: Renderer,
    refiner: Refiner,
}

impl Session {
    /// A session showing `model` through `camera` with `interp`, on the real clock; nothing
    /// traced yet.
    pub fn new(
        model: Arc<Model>,
        camera: &Camera,
        interp: Interp,
        options: RefinerOptions,
    ) -> Result<Self, RenderError> {
        Self::with_clock(model, camera, interp, options, Arc::new(SystemClock::new()))
    }

    /// [`Self::new`] with a refiner that reads the time from `clock` (see
    /// [`Refiner::with_clock`]); a refiner made from scratch later reads the same clock.
    pub fn with_clock(
        model: Arc<Model>,
        camera: &Camera,
        interp: Interp,
        options: RefinerOptions,
        clock: Arc<dyn Clock>,
    ) -> Result<Self, RenderError> {
        let renderer = Renderer::new(Arc::clone(&model), camera, interp)?;
        let refiner = Refiner::with_clock(&renderer, options, clock)?;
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

    /// Prepares showing `scene` (camera included) with `illum` and `interp`: updates the
    /// model (rebuilding only what the scene's [`Change`] touches), makes the new renderer
    /// and decides the refiner's redraws. The session is not touched; [`Self::commit`]
    /// applies the plan.
    pub fn plan(
        &self,
        scene: Scene,
        illum: IllumOptions,
        interp: Interp,
    ) -> Result<Plan, RenderError> {
        let camera = scene.camera;
        let change = Change::between(self.model.scene(), &scene);
        let same_illum = illum == self.model.illum();
        let (model, rebuilt) = if change.is_none() && same_illum {
            (Arc::clone(&self.model), Rebuilt::default())
        } else {
            let (m, r) = self.model.update(scene, illum)?;
            (Arc::new(m), r)
        };
        let renderer = Renderer::new(Arc::clone(&model), &camera, interp)?;
        let mut redraws = Vec::new();
        // The view: against the camera and interpolation on screen.
        let old_view = self.renderer.view();
        let old_camera = old_view.geometry.camera;
        if old_view.interp != interp || Change::of_camera(&old_camera, &camera).view {
            redraws.push(Redraw::Restart);
        } else {
            match whole_pixel_shift(&old_camera, &camera) {
                Some((0, 0)) => {}
                Some((dx_px, dy_px)) => redraws.push(Redraw::Translate { dx_px, dy_px }),
                None => redraws.push(Redraw::Restart),
            }
        }
        // The model: what the densities, the light and the look changed.
        let model_change = change.without_camera();
        if (!model_change.is_none() || !same_illum) && redraws.first() != Some(&Redraw::Restart) {
            if model_change.is_probe_move() && same_illum {
                // A localised change: only the pixels whose rays meet what changed.
                let changed = renderer.pixels_changed_since(&self.model, &rebuilt.changed_blocks);
                let (w, h) = renderer.size();
                redraws.push(Redraw::Invalidate(PixelMask::from_bools(w, h, &changed)));
            } else {
                redraws.push(Redraw::Recolour);
            }
        }
        Ok(Plan {
            model,
            renderer,
            rebuilt,
            redraws,
        })
    }

    /// Shows `plan`'s model and view, answering with its redraws.
    pub fn commit(&mut self, plan: Plan) {
        for redraw in &plan.redraws {
            self.refiner.redraw(redraw, &plan.renderer);
        }
        self.model = plan.model;
        self.renderer = plan.renderer;
    }

    /// Shows `plan`'s model and view rendered from scratch, for comparison: a fresh refiner
    /// with the same options and clock, nothing on screen (black) and nothing traced; an error
    /// (the session unchanged) when the new refiner's surface does not fit in memory.
    pub fn commit_from_scratch(&mut self, plan: Plan) -> Result<(), MemoryError> {
        self.refiner = Refiner::with_clock(
            &plan.renderer,
            self.refiner.options(),
            Arc::clone(self.refiner.clock()),
        )?;
        self.model = plan.model;
        self.renderer = plan.renderer;
        Ok(())
    }

    /// [`Self::plan`] then [`Self::commit`]; returns the redraws committed.
    pub fn show(
        &mut self,
        scene: Scene,
        illum: IllumOptions,
        interp: Interp,
    ) -> Result<Vec<Redraw>, RenderError> {
        let plan = self.plan(scene, illum, interp)?;
        let redraws = plan.redraws.clone();
        self.commit(plan);
        Ok(redraws)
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
