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
use crate::render::{BuildLimits, Counters, Image, Model, Rebuilt, Renderer};
use crate::scene::camera::split_pan_px;
use crate::scene::{Camera, Change, Scene};
use crate::viewing::Interp;
use crate::volume::Volume;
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
    /// The illumination asked for, when the model's light is a coarser stand-in for it
    /// ([`Model::update_coarse_first`]): the session builds it once the stand-in has shown.
    pub finer_light: Option<IllumOptions>,
}

impl Plan {
    /// The renderer of what the plan converges to: its own, or, when its light is a coarse
    /// stand-in, that of the model lit with the light asked for (built here).
    pub fn final_renderer(&self) -> Result<Renderer, RenderError> {
        match self.finer_light {
            None => Ok(self.renderer.clone()),
            Some(illum) => finer_renderer(&self.model, &self.renderer, illum),
        }
    }
}

/// `renderer`'s view of `model` lit with `illum` (the model's scene otherwise).
fn finer_renderer(
    model: &Model,
    renderer: &Renderer,
    illum: IllumOptions,
) -> Result<Renderer, RenderError> {
    let (finer, _) = model.update(model.scene().clone(), illum)?;
    let view = renderer.view();
    Renderer::new(Arc::new(finer), &view.geometry.camera, view.interp)
}

/// Steps a coarse stand-in light is shown for before the light asked for is built (in the
/// window's 6 ms steps about one mouse event apart: a drag's next edit comes first, and the
/// build is not started only to be cancelled).
pub const FINER_LIGHT_AFTER_STEPS: u32 = 3;

/// The light a session's coarse stand-in light stands in for.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
struct FinerLight {
    /// The illumination asked for.
    illum: IllumOptions,
    /// Steps refined with the stand-in so far.
    steps: u32,
}

/// The model, the renderer and the refiner of one progressive view.
///
/// **Coarse light first** (issue 9): when an edit or an opened volume needs a large light
/// traced from scratch, the session first shows the model lit on a coarser lattice
/// ([`crate::render::coarse_first`]: about a third of the time on P2), refines it for
/// [`FINER_LIGHT_AFTER_STEPS`] steps and until its picture is whole (every pixel has a
/// colour of the view: [`Refiner::has_whole_picture`]), then builds the light asked for in
/// the next step and traces every pixel again ([`Refiner::retrace`]). The stand-in's whole
/// picture is close to the answer everywhere (0.2 % on a 512×512×64 stack at 768²), so an
/// opened volume answers with the stand-in's first iteration, before the full light is built.
/// It is done only when that light's image is exact, so a converged image is still the plain
/// render of what was asked.
#[derive(Clone, Debug)]
pub struct Session {
    model: Arc<Model>,
    renderer: Renderer,
    refiner: Refiner,
    finer_light: Option<FinerLight>,
    /// Why the light asked for could not be built (one line; the stand-in stays), until
    /// taken.
    failure: Option<String>,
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
            finer_light: None,
            failure: None,
        })
    }

    /// A session on a new model of `scene` with `illum` on `volume` within `limits`, its
    /// light first a coarse stand-in when [`crate::render::coarse_first`] gives one (see
    /// [`Session`]): how the window opens a volume.
    pub fn open(
        volume: Arc<Volume>,
        scene: Scene,
        illum: IllumOptions,
        interp: Interp,
        options: RefinerOptions,
        limits: BuildLimits,
    ) -> Result<Self, RenderError> {
        let camera = scene.camera;
        let model =
            Model::new_coarse_first(volume, scene, illum, Arc::new(Counters::default()), limits)?;
        let finer_light = (model.illum() != illum).then_some(illum);
        let mut session = Self::new(Arc::new(model), &camera, interp, options)?;
        session.set_finer_light(finer_light, true);
        Ok(session)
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

    /// Refines within `budget` (see [`Refiner::step`]). With a coarse stand-in light shown
    /// for [`FINER_LIGHT_AFTER_STEPS`] steps and its picture whole (or already exact), the
    /// light asked for is built first and every pixel traced again; a build that a newer
    /// edit cancels leaves the stand-in, to be built in a later step; one that fails leaves
    /// it for good, with the reason for [`Self::take_failure`]. Done only when the image of
    /// the light asked for is exact.
    pub fn step(&mut self, budget: Budget) -> StepProgress {
        if let Some(finer) = self.finer_light
            && ((finer.steps >= FINER_LIGHT_AFTER_STEPS && self.refiner.has_whole_picture())
                || self.refiner.is_done())
        {
            match finer_renderer(&self.model, &self.renderer, finer.illum) {
                Ok(renderer) => {
                    self.refiner.retrace(&renderer);
                    self.model = Arc::clone(renderer.model());
                    self.renderer = renderer;
                    self.finer_light = None;
                }
                Err(RenderError::Cancelled) => {}
                Err(e) => {
                    self.failure = Some(e.to_string().replace('\n', " "));
                    self.finer_light = None;
                }
            }
        }
        let mut progress = self.refiner.step(&self.renderer, budget);
        if let Some(finer) = self.finer_light.as_mut() {
            finer.steps += 1;
            progress.done = false;
        }
        progress
    }

    /// Every pixel traced with the light asked for: the image is exact.
    pub fn is_done(&self) -> bool {
        self.finer_light.is_none() && self.refiner.is_done()
    }

    /// Is the light shown a coarse stand-in for the one asked for?
    pub fn shows_coarse_light(&self) -> bool {
        self.finer_light.is_some()
    }

    /// Why the light asked for could not be built, once (the coarse stand-in stays shown).
    pub fn take_failure(&mut self) -> Option<String> {
        self.failure.take()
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
        // A coarse stand-in for `illum` stays one: the update asks for its options (kept
        // when the light's key holds, lit coarse again when it does not).
        let standing_in = self.finer_light.is_some_and(|f| f.illum == illum);
        let asked = if standing_in {
            self.model.illum()
        } else {
            illum
        };
        let (model, rebuilt) = if change.is_none() && asked == self.model.illum() {
            (Arc::clone(&self.model), Rebuilt::default())
        } else if standing_in {
            let (m, r) = self.model.update(scene, asked)?;
            (Arc::new(m), r)
        } else {
            let (m, r) = self.model.update_coarse_first(scene, illum)?;
            (Arc::new(m), r)
        };
        let finer_light = (model.illum() != illum).then_some(illum);
        let same_illum = model.illum() == self.model.illum();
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
            finer_light,
        })
    }

    /// Shows `plan`'s model and view, answering with its redraws.
    pub fn commit(&mut self, plan: Plan) {
        for redraw in &plan.redraws {
            self.refiner.redraw(redraw, &plan.renderer);
        }
        self.model = plan.model;
        self.renderer = plan.renderer;
        self.set_finer_light(plan.finer_light, plan.rebuilt.light);
    }

    /// The light the model stands in for: a stand-in kept goes on counting its steps, a new
    /// one (`relit`) starts again.
    fn set_finer_light(&mut self, illum: Option<IllumOptions>, relit: bool) {
        let steps = match self.finer_light {
            Some(f) if Some(f.illum) == illum && !relit => f.steps,
            _ => 0,
        };
        self.finer_light = illum.map(|illum| FinerLight { illum, steps });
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
        self.set_finer_light(plan.finer_light, true);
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
