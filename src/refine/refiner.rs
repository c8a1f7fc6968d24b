//! The refiner: budgeted passes over the refresh surface, and the four edits.

use super::clock::{Clock, SystemClock};
use super::control::{Control, Schedule};
use super::passes::{PassGeometry, PassKind};
use super::refresh_surface::{Refresh, RefreshSurface, VARIATION_MAX};
use super::{Budget, PixelMask, Rect, Redraw, StepProgress, Tracer, differs_noticeably};
use crate::memory::MemoryError;
use std::sync::Arc;
use std::time::Duration;

/// The largest batch handed to [`Tracer::trace`] at once.
pub const MAX_BATCH: usize = 1 << 14;

/// The smallest batch under a [`Budget::Micros`] budget (when that many rays are due in the
/// pass), so that a parallel tracer has enough work per call.
pub const MIN_TIMED_BATCH: usize = 32;

/// A flush is traced in this many parts, each stored while the next is traced...
pub const PIPELINE_PARTS: usize = 4;

/// ...of at least this many rays (a smaller batch is one part: tracing it is quick).
pub const PIPELINE_MIN_RAYS: usize = 256;

/// A batch of this many rays moves the measured ray cost halfway to its own: a batch weighs
/// by its rays, so the few thousand rays that follow a new view's raster are sized by the
/// raster's cost (16 384 rays: 89 % of the estimate), not by the last view's cheap sweep.
/// At a fixed weight of 1/4 a batch, P3's first edge pass after a turn got 4 584 rays sized
/// from the sweep's cost and took 43 ms of a 6 ms step.
pub const COST_HALF_RAYS: f64 = 2048.0;

/// Under [`Budget::Micros`] the clock is read every this many visited pixels.
pub const DEADLINE_CHECK_VISITS: u32 = 1024;

/// Options of a [`Refiner`].
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct RefinerOptions {
    /// Raster spacing `d` of pass 0 (rounded down to a power of two, at most
    /// [`super::passes::MAX_SPACING_PX`]).
    pub spacing_px: u32,
    /// The threshold schedule.
    pub schedule: Schedule,
    /// Blur prevention: a re-traced or re-interpolated pixel within 1.5 % (Eq. 1) of its old
    /// colour does not broadcast. Without it every change broadcasts.
    pub blur_prevention: bool,
    /// After the first response to an edit (iteration 0, at `a = a₀`, which then stops
    /// before the passes of the last [`SWEPT_HALVINGS`] halvings,
    /// `Refiner::iteration_passes`), every pixel left is traced in one last iteration
    /// (`a = −1`) by tiles, instead of in iterations of a falling `a` first. Those would
    /// trace the pixels of highest variation first, but scattered over the view, where a ray
    /// costs about twice what it costs among its neighbours: on a 512×512×64×2 stack at 768²
    /// the 170 000 rays a 10° turn traced before its last iteration took 530 ms in the
    /// refiner's batches and 305 ms in one call in Morton order, and a turn converged in
    /// 0.7–0.9× the time with this on, first usable image as soon. Without it the iterations
    /// follow the paper (`a` falls by `Δa`).
    pub sweep_after_first: bool,
}

impl Default for RefinerOptions {
    fn default() -> Self {
        Self {
            spacing_px: 8,
            schedule: Schedule::default(),
            blur_prevention: true,
            sweep_after_first: true,
        }
    }
}

/// The side of the square tiles a pass is scanned in ([`Refiner::scan`]), pixels.
pub const TILE_PX: u32 = 32;

/// A complete lattice of the surface that a preview interpolates (see
/// [`RefreshSurface::preview`]).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum Lattice {
    /// The square lattice of this spacing (the raster, or the pixels of an edge pass and
    /// before).
    Square(u32),
    /// The square lattice of this spacing with the centres of its squares (after a centres
    /// pass).
    Quincunx(u32),
}

impl Lattice {
    /// How far from a pixel the points of the last pass that its preview reads can lie.
    fn reach_px(self) -> u32 {
        match self {
            Self::Square(spacing) => spacing,
            Self::Quincunx(spacing) => spacing / 2,
        }
    }
}

/// The halvings of the lattice (two passes each: half-spacings 2 and 1) that a first response
/// leaves to the sweep that follows it (see [`Refiner::iteration_passes`]): their pixels,
/// scattered over the view, cost about twice as much traced in the first response as by the
/// sweep's tiles. 10° turns of a 512×512×64×2 stack at 768², `bench perf` alternated four
/// times: converged in 306–350 ms leaving two halvings against 338–465 leaving one, the
/// first usable image alike (54–64 against 50–70 ms); on the bundled sample at 512²,
/// 60–102 against 88–118 ms. Leaving three (the first response the raster alone) took the
/// first usable image to 94–137 ms.
pub const SWEPT_HALVINGS: u32 = 2;

/// Where the scan stands: the next pixel to visit is the first of pass `pass` at or after
/// row `y`, column `x` (row-major) within tile `tile` of the work region ([`Refiner::scan`]).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
struct Cursor {
    pass: u32,
    y: u64,
    x: u64,
    tile: u64,
}

impl Cursor {
    fn start_of(pass: u32) -> Self {
        Self {
            pass,
            y: 0,
            x: 0,
            tile: 0,
        }
    }

    fn with_tile(self, tile: u64) -> Self {
        Self { tile, ..self }
    }
}

/// Why a scan stopped.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum ScanEnd {
    BatchFull,
    PassEnd,
    Deadline,
}

/// Successive adaptive refinement of one view (see the module docs of [`super`]).
#[derive(Clone, Debug)]
pub struct Refiner {
    options: RefinerOptions,
    surface: RefreshSurface,
    geometry: PassGeometry,
    control: Control,
    cursor: Cursor,
    /// Bounding box of the pixels not yet traced; the passes scan only this.
    work: Rect,
    untraced: usize,
    rays_total: u64,
    dirty: Rect,
    /// Measured cost of a ray, for sizing batches under a time budget.
    ns_per_ray: Option<f64>,
    /// The mean ray cost of the current edit (else the last one), for the early finish.
    edit_cost: EditCost,
    /// The pixels queued for the next [`Tracer::trace`] call, in visiting order.
    batch: Vec<[u32; 2]>,
    traced: Vec<[f32; 3]>,
    /// Where timed budgets, the timed schedule and the ray cost read the time.
    clock: Arc<dyn Clock>,
    /// Pixels may have no colour of this view yet (a restart, a translation): the lattices
    /// completed in the first iteration are shown interpolated into them.
    previewing: bool,
    /// The pass being previewed, how many of its tiles are ([`Self::preview_tiles`]) and
    /// how many pixels that filled.
    preview_mark: (u32, u64, usize),
}

impl Refiner {
    /// A refiner for `tracer`'s view with default options; nothing traced yet.
    pub fn new<T: Tracer + ?Sized>(tracer: &T) -> Result<Self, MemoryError> {
        Self::with_options(tracer, RefinerOptions::default())
    }

    /// A refiner for `tracer`'s view on the real clock; nothing traced yet. Its surface is
    /// allocated fallibly (an image the memory does not hold is an error).
    pub fn with_options<T: Tracer + ?Sized>(
        tracer: &T,
        options: RefinerOptions,
    ) -> Result<Self, MemoryError> {
        Self::with_clock(tracer, options, Arc::new(SystemClock::new()))
    }

    /// A refiner for `tracer`'s view that reads the time from `clock` (a test's
    /// [`super::clock::ManualClock`]: a timed step is then the same on every run); nothing
    /// traced yet; an error when its surface does not fit in memory.
    pub fn with_clock<T: Tracer + ?Sized>(
        tracer: &T,
        options: RefinerOptions,
        clock: Arc<dyn Clock>,
    ) -> Result<Self, MemoryError> {
        let (width, height) = tracer.size();
        let mut refiner = Self {
            options,
            surface: RefreshSurface::try_new(width, height)?,
            geometry: PassGeometry::new(options.spacing_px, 0, 0),
            control: Control::new(options.schedule),
            cursor: Cursor::start_of(0),
            work: Rect::default(),
            untraced: 0,
            rays_total: 0,
            dirty: Rect::default(),
            ns_per_ray: None,
            edit_cost: EditCost::default(),
            batch: Vec::new(),
            traced: Vec::new(),
            clock,
            previewing: true,
            preview_mark: (0, 0, 0),
        };
        refiner.begin_redraw();
        Ok(refiner)
    }

    // -----------------------------------------------------------------------------------
    // State.

    /// `(width, height)` of the view.
    pub fn size(&self) -> (u32, u32) {
        self.surface.size()
    }

    /// The options in use.
    pub fn options(&self) -> RefinerOptions {
        self.options
    }

    /// The current image, linear RGB, row-major.
    pub fn linear(&self) -> &[[f32; 3]] {
        &self.surface.linear
    }

    /// The current image as display values ([`crate::render::display_u8`] per component), row-major.
    pub fn display(&self) -> &[[u8; 3]] {
        &self.surface.display
    }

    /// The display values of `rect` (clipped to the view) as packed RGBA, alpha 255 — what a
    /// texture's partial update takes.
    pub fn rgba8(&self, rect: Rect) -> Vec<u8> {
        let (w, h) = self.size();
        let r = rect.clipped(w, h);
        let mut out = Vec::with_capacity(4 * r.area());
        for y in r.y..r.y + r.height {
            let row = self.surface.index(r.x, y);
            for rgb in &self.surface.display[row..row + r.width as usize] {
                out.extend_from_slice(&[rgb[0], rgb[1], rgb[2], 255]);
            }
        }
        out
    }

    /// Does every pixel show a colour of the current view (traced or interpolated from its
    /// neighbours, or, where a first response left the finest passes to the sweep, the
    /// lattice of spacing 4 interpolated; not a coarser preview nor the last view's)? False
    /// from a restart or a translation until the first iteration after it has ended.
    pub fn has_whole_picture(&self) -> bool {
        !self.previewing
    }

    /// The refresh surface (refresh values beside the colours).
    pub fn surface(&self) -> &RefreshSurface {
        &self.surface
    }

    /// The raster lattice: spacing and offsets.
    pub fn geometry(&self) -> PassGeometry {
        self.geometry
    }

    /// Rays traced since the refiner was made.
    pub fn rays_total(&self) -> u64 {
        self.rays_total
    }

    /// Pixels not yet traced with the current tracer.
    pub fn untraced(&self) -> usize {
        self.untraced
    }

    /// True when every pixel is traced: the image is exact.
    pub fn is_done(&self) -> bool {
        self.untraced == 0
    }

    /// `(a₀, Δa)` of the control loop as tuned so far.
    pub fn a0_da(&self) -> (u8, u8) {
        self.control.a0_da()
    }

    /// The clock the refiner reads.
    pub fn clock(&self) -> &Arc<dyn Clock> {
        &self.clock
    }

    // -----------------------------------------------------------------------------------
    // Edits.

    /// The whole view changed (angle, zoom, interpolation, size): every pixel is unknown and the
    /// raster starts again at offsets (0, 0). The old colours stay on screen until overwritten.
    pub fn restart<T: Tracer + ?Sized>(&mut self, tracer: &T) {
        let (width, height) = tracer.size();
        if (width, height) == self.size() {
            self.surface.refresh.fill(Refresh::Empty);
        } else {
            self.surface = RefreshSurface::new(width, height);
            self.dirty = Rect::full(width, height);
        }
        self.geometry = PassGeometry::new(self.options.spacing_px, 0, 0);
        self.begin_redraw();
        self.previewing = true;
    }

    /// An unknown part of the picture changed (a colour, a visibility, a viewing absorption,
    /// the exposure): every pixel is traced again, the old colours kept meanwhile. With blur prevention a re-traced pixel within 1.5 % of its old
    /// colour does not broadcast, so its neighbours keep theirs.
    pub fn recolour<T: Tracer + ?Sized>(&mut self, tracer: &T) {
        if tracer.size() != self.size() {
            self.restart(tracer);
            return;
        }
        for r in &mut self.surface.refresh {
            if let Refresh::Traced(v) = *r {
                *r = Refresh::Interpolated(v);
            }
        }
        self.begin_redraw();
    }

    /// [`Self::recolour`] for a picture already close to the new one everywhere (the light
    /// asked for replacing its coarse stand-in): the first iteration is the last (`a = −1`),
    /// so every pixel is traced in the last iteration's tiles ([`Self::scan`]), none
    /// sought out first by its variation, and the schedule is not tuned by it.
    pub fn retrace<T: Tracer + ?Sized>(&mut self, tracer: &T) {
        self.recolour(tracer);
        self.control.finish_now();
    }

    /// A localised part changed: the pixels in `mask` (those whose rays can meet a changed
    /// voxel or a changed light value) are refined again, keeping their colours meanwhile;
    /// the others stay as they are.
    pub fn invalidate<T: Tracer + ?Sized>(&mut self, tracer: &T, mask: &PixelMask) {
        if tracer.size() != self.size() {
            self.restart(tracer);
            return;
        }
        let (w, h) = self.size();
        for y in 0..h {
            for x in 0..w {
                if mask.contains(x, y) {
                    let i = self.surface.index(x, y);
                    if let Refresh::Traced(v) = self.surface.refresh[i] {
                        self.surface.refresh[i] = Refresh::Interpolated(v);
                    }
                }
            }
        }
        self.begin_redraw();
    }

    /// The view moved by `(dx, dy)` whole pixels (a positive `dx` moves the picture right):
    /// the image and the refresh surface shift, the raster offsets follow so the same pixels
    /// stay on the raster, and only the uncovered part is new.
    pub fn translate<T: Tracer + ?Sized>(&mut self, dx_px: i64, dy_px: i64, tracer: &T) {
        if tracer.size() != self.size() {
            self.restart(tracer);
            return;
        }
        if dx_px == 0 && dy_px == 0 {
            return;
        }
        self.surface.translate(dx_px, dy_px);
        self.geometry = self.geometry.translated(dx_px, dy_px);
        // Near the borders a pixel's set of neighbours inside the image changed: pixels not yet
        // traced there recompute their variation.
        let (w, h) = self.size();
        let margin = self.geometry.spacing_px() / 2;
        let (left, right) = (margin.min(w), w.saturating_sub(margin).max(margin.min(w)));
        for y in 0..h {
            let row = self.surface.index(0, y);
            let band = &mut self.surface.refresh[row..row + w as usize];
            let whole_row = y < margin || y >= h.saturating_sub(margin);
            let (a, b) = if whole_row { (0, 0) } else { (left, right) };
            // Only the border columns, or the whole row near the top and bottom.
            let (head, tail) = band.split_at_mut(b as usize);
            for r in head[..a as usize].iter_mut().chain(tail) {
                if matches!(*r, Refresh::Interpolated(_)) {
                    *r = Refresh::Unknown;
                }
            }
        }
        self.dirty = Rect::full(w, h);
        self.begin_redraw();
        self.previewing = true;
    }

    /// Redraws for `tracer` as `redraw` says (the entry point for all four interactions).
    pub fn redraw<T: Tracer + ?Sized>(&mut self, redraw: &Redraw, tracer: &T) {
        match *redraw {
            Redraw::Restart => self.restart(tracer),
            Redraw::Recolour => self.recolour(tracer),
            Redraw::Invalidate(ref mask) => self.invalidate(tracer, mask),
            Redraw::Translate { dx_px, dy_px } => self.translate(dx_px, dy_px, tracer),
        }
    }

    /// After a redraw: count the untraced pixels, bound them, and start the passes again with
    /// `a = a₀`. This drops any work in progress.
    fn begin_redraw(&mut self) {
        let (w, h) = self.size();
        self.untraced = self
            .surface
            .refresh
            .iter()
            .filter(|r| !r.is_traced())
            .count();
        self.work = self.untraced_bounds(Rect::full(w, h)).0;
        self.edit_cost.next_edit();
        self.control.restart();
        self.finish_when_cheap();
        self.cursor = Cursor::start_of(0);
        self.preview_mark = (0, 0, 0);
    }

    /// The expected time to trace every pixel left, at the mean ray cost of the current
    /// edit ([`EditCost`]); `None` before the first ray.
    fn estimated_rest(&self) -> Option<Duration> {
        self.edit_cost.time_of(self.untraced)
    }

    /// Under a timed schedule, when tracing every pixel left is expected to fit in one
    /// iteration's target time ([`Self::estimated_rest`]), the current iteration becomes the
    /// last one (`a = −1`): the answer is exact at once, in as few tracer calls as the budget
    /// allows.
    fn finish_when_cheap(&mut self) {
        if let Some(rest) = self.estimated_rest() {
            self.control.finish_if_within(rest);
        }
    }

    /// Bounding box of the untraced pixels inside `within`, and the largest variation among
    /// them (an unknown one counts as [`VARIATION_MAX`]).
    fn untraced_bounds(&self, within: Rect) -> (Rect, u8) {
        let (mut x0, mut y0, mut x1, mut y1) = (u32::MAX, u32::MAX, 0, 0);
        let mut max_variation = 0;
        for y in within.y..within.y + within.height {
            for x in within.x..within.x + within.width {
                let v = match self.surface.refresh[self.surface.index(x, y)] {
                    Refresh::Traced(_) => continue,
                    Refresh::Interpolated(v) => v,
                    Refresh::Empty | Refresh::Unknown => VARIATION_MAX,
                };
                max_variation = max_variation.max(v);
                (x0, y0, x1, y1) = (x0.min(x), y0.min(y), x1.max(x + 1), y1.max(y + 1));
            }
        }
        let bounds = if x0 < x1 {
            Rect {
                x: x0,
                y: y0,
                width: x1 - x0,
                height: y1 - y0,
            }
        } else {
            Rect::default()
        };
        (bounds, max_variation)
    }

    // -----------------------------------------------------------------------------------
    // Refinement.

    /// Refines within `budget` and returns what was done. A later call resumes exactly where
    /// this one stopped. If `tracer`'s size differs from the view's, the refiner restarts
    /// first.
    pub fn step<T: Tracer + ?Sized>(&mut self, tracer: &T, budget: Budget) -> StepProgress {
        if tracer.size() != self.size() {
            self.restart(tracer);
        }
        let start = self.clock.now();
        let deadline = match budget {
            Budget::Micros(us) => Some(start + Duration::from_micros(us)),
            Budget::Rays(_) => None,
        };
        // Only a step with a time budget tunes the timed schedule (see [`super::control`]).
        let paced = deadline.is_some();
        let mut rays = 0u64;
        let mut iteration_clock = start;
        while self.untraced > 0 {
            let max_rays = match budget {
                Budget::Rays(n) => {
                    let left = n.max(1) - rays;
                    if left == 0 {
                        break;
                    }
                    usize::try_from(left).unwrap_or(MAX_BATCH).min(MAX_BATCH)
                }
                Budget::Micros(us) => self.timed_batch(us, start),
            };
            let end = self.scan(max_rays, deadline);
            if end == ScanEnd::PassEnd
                && self.control.threshold() < 0
                && self.cursor.pass + 1 < self.geometry.pass_count()
            {
                // At a = −1 every pixel left is traced whatever its neighbours, so the passes
                // of the iteration share batches: fewer, fuller tracer calls (the raster, then
                // the rest by tiles). The variations stored with the traced pixels are
                // measured at flush time in visiting order, whatever the batches.
                self.cursor = Cursor::start_of(self.cursor.pass + 1);
                continue;
            }
            rays += self.flush(tracer);
            if end != ScanEnd::PassEnd {
                self.preview_scanned();
            }
            match end {
                ScanEnd::PassEnd => {
                    let raster = self.cursor.pass == 0;
                    self.preview_after(self.cursor.pass);
                    self.next_pass(&mut iteration_clock, paced);
                    // A timed step ends with a new view's raster, whose preview shows the
                    // whole view: the picture answers as soon as it can. (Going on into the
                    // next pass, P1's first step after a turn took 10 ms of its 6: the batch
                    // sized by the last view's cheaper rays.) Unless the step traced none of
                    // it: a raster of one full batch (P3's, 1024²) ends the step before its
                    // end is seen.
                    if raster && paced && rays > 0 {
                        break;
                    }
                }
                ScanEnd::BatchFull => {}
                ScanEnd::Deadline => break,
            }
            if deadline.is_some_and(|d| self.clock.now() >= d) {
                break;
            }
        }
        let now = self.clock.now();
        self.control
            .add_time(now.saturating_sub(iteration_clock), paced);
        StepProgress {
            rays,
            pass: self.cursor.pass,
            iteration: self.control.iteration(),
            threshold: self.control.threshold(),
            done: self.untraced == 0,
            dirty: std::mem::take(&mut self.dirty),
            untraced: self.untraced,
        }
    }

    /// The batch size that fits the time left of a `us` µs budget at the measured ray cost.
    fn timed_batch(&self, us: u64, start: Duration) -> usize {
        let spent = self.clock.now().saturating_sub(start);
        let left_ns = (us as f64 * 1e3 - spent.as_nanos() as f64).max(0.0);
        let fits = self
            .ns_per_ray
            .map_or(MIN_TIMED_BATCH as f64, |ns| left_ns / ns.max(1.0));
        (fits as usize).clamp(MIN_TIMED_BATCH, MAX_BATCH)
    }

    /// Moves the cursor to the next pass; after the last pass the iteration ends, the control
    /// loop lowers `a` (tuned by the iteration's time if it ran only in `paced` steps, those
    /// with a time budget), and the next iteration starts at pass 1 (the raster is traced by
    /// then).
    fn next_pass(&mut self, iteration_clock: &mut Duration, paced: bool) {
        let next = self.cursor.pass + 1;
        if next < self.iteration_passes() {
            self.cursor = Cursor::start_of(next);
            return;
        }
        // Every pixel has a colour of this view once an iteration has ended (one that left
        // the finest passes to the sweep has shown the lattice of spacing 4 in them).
        self.previewing = false;
        let now = self.clock.now();
        self.control
            .add_time(now.saturating_sub(*iteration_clock), paced);
        *iteration_clock = now;
        let (w, h) = self.size();
        let sweep_next = self.is_first_response_before_sweep();
        self.control
            .end_iteration(Rect::full(w, h).area(), self.work.area());
        let (work, max_variation) = self.untraced_bounds(self.work);
        self.work = work;
        self.control.skip_idle(max_variation);
        if sweep_next {
            self.control.finish_now();
        }
        self.finish_when_cheap();
        self.cursor = Cursor::start_of(1.min(self.geometry.pass_count() - 1));
    }

    /// How many passes the current iteration visits: all of them, but a first response that
    /// a sweep follows ([`RefinerOptions::sweep_after_first`]) stops before the passes of
    /// the last [`SWEPT_HALVINGS`] halvings (at least the raster is visited). The sweep
    /// traces those pixels anyway, in neighbouring order; meanwhile they keep what they show
    /// (after a restart or a translation, with the raster of spacing 8, the lattice of
    /// spacing 4 interpolated).
    fn iteration_passes(&self) -> u32 {
        let all = self.geometry.pass_count();
        if self.is_first_response_before_sweep() {
            all.saturating_sub(2 * SWEPT_HALVINGS).max(1)
        } else {
            all
        }
    }

    /// Is the current iteration a first response (iteration 0, `a ≥ 0`) that the sweep of
    /// [`RefinerOptions::sweep_after_first`] follows? (A first response at `a = −1` is the
    /// sweep itself.)
    fn is_first_response_before_sweep(&self) -> bool {
        self.options.sweep_after_first
            && self.control.iteration() == 0
            && self.control.threshold() >= 0
    }

    /// After pass `pass` has completed a lattice (the raster, or an edge pass before the
    /// last), the pixels of this view that have no colour yet show that lattice interpolated
    /// ([`RefreshSurface::preview`]: what is traced, and the final image, stay the same), so
    /// a new view replaces the old one at once instead of pass by pass. The tiles
    /// [`Self::preview_scanned`] showed while the pass was scanned are not done again.
    fn preview_after(&mut self, pass: u32) {
        let Some(lattice) = self.preview_lattice(pass) else {
            return;
        };
        let filled = self.preview_tiles(pass, lattice, u64::MAX);
        // A square preview fills every pixel of no colour left: none filled, none left. (A
        // quincunx fills only the squares of traced centres, maybe none.)
        if filled == 0 && matches!(lattice, Lattice::Square(_)) {
            self.previewing = false;
        }
    }

    /// While a lattice pass of the first iteration is scanned, shows the tiles whose
    /// neighbours it has all finished (every corner of their pixels is then final) with that
    /// lattice interpolated into their pixels of no colour, as [`Self::preview_after`] shows
    /// the rest once the pass ends: the same pixels, each shown once, but the picture
    /// sharpens tile row by tile row instead of all at once at the pass's end (P3's turn:
    /// 1.9 % from the exact image through the whole edge pass of spacing 4, then 1.05 % once
    /// it ended).
    fn preview_scanned(&mut self) {
        let pass = self.cursor.pass;
        let Some(lattice) = self.preview_lattice(pass) else {
            return;
        };
        // The points of this pass that a tile's pixels read lie within `reach` (at most a
        // spacing) of it: in the tiles `⌈reach/TILE_PX⌉` around it, of which the scan
        // finishes last the one that far below and right of it.
        let tiles_x = u64::from(self.work.width).div_ceil(u64::from(TILE_PX));
        let around = u64::from(lattice.reach_px().div_ceil(TILE_PX));
        let upto = self.cursor.tile.saturating_sub(around * (tiles_x + 1));
        self.preview_tiles(pass, lattice, upto);
    }

    /// The lattice the picture is previewed with after `pass`, if it is (while previewing,
    /// after any pass but the last): the raster's; the raster's with the centres of its
    /// squares after a centres pass; the square lattice of half the spacing after an edge
    /// pass.
    fn preview_lattice(&self, pass: u32) -> Option<Lattice> {
        if !self.previewing || pass + 1 >= self.geometry.pass_count() {
            return None;
        }
        Some(match self.geometry.kind(pass) {
            PassKind::Raster => Lattice::Square(self.geometry.spacing_px()),
            PassKind::Centre { half_px } => Lattice::Quincunx(2 * half_px),
            PassKind::Edge { half_px } => Lattice::Square(half_px),
        })
    }

    /// Previews the work region's tiles of `pass` from the last one previewed up to `upto`
    /// (exclusive, clamped to the region) with `lattice`. Returns how many pixels the
    /// previews of this pass have filled so far.
    fn preview_tiles(&mut self, pass: u32, lattice: Lattice, upto: u64) -> usize {
        let (from, mut filled) = match self.preview_mark {
            (p, tiles, filled) if p == pass => (tiles, filled),
            _ => (0, 0),
        };
        let work = self.work;
        let side = u64::from(TILE_PX);
        let tiles_x = u64::from(work.width).div_ceil(side);
        let to = upto.min(tiles_x * u64::from(work.height).div_ceil(side));
        if to > from {
            // One rectangle for each row of tiles the range lies in.
            for row in from / tiles_x..=(to - 1) / tiles_x {
                let first = if row == from / tiles_x {
                    from % tiles_x
                } else {
                    0
                };
                let end = if row == (to - 1) / tiles_x {
                    (to - 1) % tiles_x + 1
                } else {
                    tiles_x
                };
                let x0 = u64::from(work.x) + first * side;
                let y0 = u64::from(work.y) + row * side;
                let x1 = (u64::from(work.x) + end * side).min(u64::from(work.x + work.width));
                let y1 = (y0 + side).min(u64::from(work.y + work.height));
                let rect = Rect {
                    x: x0 as u32,
                    y: y0 as u32,
                    width: (x1 - x0) as u32,
                    height: (y1 - y0) as u32,
                };
                let offsets = self.geometry.offsets_px();
                let n = match lattice {
                    Lattice::Square(spacing) => self.surface.preview(spacing, offsets, rect),
                    Lattice::Quincunx(spacing) => {
                        self.surface.preview_quincunx(spacing, offsets, rect)
                    }
                };
                if n > 0 {
                    self.dirty = self.dirty.union(rect);
                }
                filled += n;
            }
        }
        self.preview_mark = (pass, to.max(from), filled);
        filled
    }

    /// Visits the pixels of the current pass from the cursor: interpolates or keeps those at or
    /// below the threshold and collects those above it, until `max_rays` are collected, the
    /// pass ends, or `deadline` passes. At `a = −1` after the raster it visits every pass left
    /// instead ([`ScanEnd::PassEnd`] then leaves the cursor on the last pass).
    ///
    /// The work region is scanned in square tiles of [`TILE_PX`] (row-major), each row-major.
    /// Pixels of one pass never depend on one another, so within a pass this order decides
    /// and stores exactly what a row-major scan of the whole region would (and measured no
    /// faster: the pixels one pass traces lie apart anyway). At `a = −1` every pixel left is
    /// traced, so neighbours need not be visited first: each tile's passes are visited in
    /// turn, and a batch holds neighbouring pixels of every pass, which the tracer takes in
    /// Morton order — neighbouring rays read the same voxels, as in a whole image, where the
    /// rays of one sparse pass across the view each load their own. (`bench perf` of a
    /// 512×512×64×2 stack at 768², alternated runs: a light edit converged in 506–547 ms
    /// against 598–652, a window edit in 508–518 against 600–670.) A traced pixel's variation
    /// is measured when it is stored, from the neighbours stored by then.
    fn scan(&mut self, max_rays: usize, deadline: Option<Duration>) -> ScanEnd {
        let every_pass = self.control.threshold() < 0 && self.cursor.pass > 0;
        let work = self.work;
        let (ox, oy) = self.geometry.offsets_px();
        let last_pass = if every_pass {
            self.geometry.pass_count() - 1
        } else {
            self.cursor.pass
        };
        let first_pass = if every_pass { 1 } else { self.cursor.pass };
        let side = u64::from(TILE_PX);
        let tiles_x = u64::from(work.width).div_ceil(side);
        let tiles = tiles_x * u64::from(work.height).div_ceil(side);
        let x_end = u64::from(work.x) + u64::from(work.width);
        let y_end = u64::from(work.y) + u64::from(work.height);
        let mut c = self.cursor;
        let mut visits = 0u32;
        while c.tile < tiles {
            let x0 = u64::from(work.x) + c.tile % tiles_x * side;
            let y0 = u64::from(work.y) + c.tile / tiles_x * side;
            let (x1, y1) = ((x0 + side).min(x_end), (y0 + side).min(y_end));
            while c.pass <= last_pass {
                let pass = c.pass;
                let (row_phase, row_step) = self.geometry.row_phase_step(pass);
                let mut y = PassGeometry::first_at_or_after(c.y.max(y0), oy, row_phase, row_step);
                while y < y1 {
                    if let Some((phase, step)) = self.geometry.column_phase_step(pass, y as u32) {
                        let start_x = if y == c.y { c.x.max(x0) } else { x0 };
                        let mut x = PassGeometry::first_at_or_after(start_x, ox, phase, step);
                        while x < x1 {
                            if let Some(d) = deadline {
                                visits = visits.wrapping_add(1);
                                if visits.is_multiple_of(DEADLINE_CHECK_VISITS)
                                    && self.clock.now() >= d
                                {
                                    self.cursor = Cursor { pass, y, x, ..c };
                                    return ScanEnd::Deadline;
                                }
                            }
                            self.visit(x as u32, y as u32, pass);
                            x += u64::from(step);
                            if self.batch.len() >= max_rays {
                                self.cursor = Cursor { pass, y, x, ..c };
                                return ScanEnd::BatchFull;
                            }
                        }
                    }
                    y += u64::from(row_step);
                }
                c = Cursor::start_of(pass + 1).with_tile(c.tile);
            }
            c = Cursor::start_of(first_pass).with_tile(c.tile + 1);
        }
        self.cursor = Cursor {
            y: y_end,
            ..Cursor::start_of(last_pass)
        };
        ScanEnd::PassEnd
    }

    /// Decides one pixel of pass `pass`: queue it for tracing, interpolate it, or keep it.
    fn visit(&mut self, x: u32, y: u32, pass: u32) {
        let i = self.surface.index(x, y);
        let a = self.control.threshold();
        let state = self.surface.refresh[i];
        if state.is_traced() {
            return;
        }
        if pass == 0 || a < 0 {
            // The raster is always traced, and so is every pixel left once a = −1.
            self.batch.push([x, y]);
            return;
        }
        if let Refresh::Interpolated(v) = state {
            // Neighbours unchanged since `v` was measured: trace once `a` falls below `v`,
            // otherwise keep the colour (no needless re-interpolation).
            if i16::from(v) > a {
                self.batch.push([x, y]);
            }
            return;
        }
        // ρ = ∞: measure the variation of the neighbours again (their mean only for a pixel
        // that takes it).
        let offsets = self.geometry.neighbour_offsets(pass);
        match self.surface.variation(x, y, &offsets) {
            Some(v) if i16::from(v) <= a => {
                // A variation means a neighbour inside the image, so a mean.
                match self.surface.interpolate(x, y, &offsets) {
                    Some(rgb) => self.assign(x, y, rgb, Refresh::Interpolated(v)),
                    None => self.batch.push([x, y]),
                }
            }
            // Above the threshold, or no neighbour inside the image (nothing to interpolate
            // from): traced.
            Some(_) | None => self.batch.push([x, y]),
        }
    }

    /// The variation stored with a queued pixel once traced: `VARIATION_MAX` on the raster,
    /// else the measured `v` of an interpolated pixel, else `v` of its neighbours now (all in
    /// earlier passes, so already final; [`VARIATION_MAX`] when none lies inside the image).
    fn queued_variation(&self, x: u32, y: u32) -> u8 {
        let pass = self.geometry.pass_of(x, y);
        if pass == 0 {
            return VARIATION_MAX;
        }
        match self.surface.refresh[self.surface.index(x, y)] {
            Refresh::Interpolated(v) | Refresh::Traced(v) => v,
            Refresh::Empty | Refresh::Unknown => {
                let offsets = self.geometry.neighbour_offsets(pass);
                self.surface
                    .variation(x, y, &offsets)
                    .unwrap_or(VARIATION_MAX)
            }
        }
    }

    /// Traces the queued pixels in one call and stores them; returns how many.
    fn flush<T: Tracer + ?Sized>(&mut self, tracer: &T) -> u64 {
        let n = self.batch.len();
        if n == 0 {
            return 0;
        }
        let batch = std::mem::take(&mut self.batch);
        let mut traced = std::mem::take(&mut self.traced);
        traced.clear();
        traced.resize(n, [0.0; 3]);
        let t0 = self.clock.now();
        // In parts: each part is traced while the one before it is stored (both cores busy:
        // storing is serial). Tracing reads nothing of the surface, and the parts are stored
        // in order, so this stores exactly what tracing all then storing all would.
        let part = n.div_ceil(PIPELINE_PARTS).max(PIPELINE_MIN_RAYS);
        // The part traced but not yet stored.
        let mut pending: Option<std::ops::Range<usize>> = None;
        let mut start = 0;
        while start < n {
            let end = (start + part).min(n);
            let (done, rest) = traced.split_at_mut(start);
            let (pixels, out) = (&batch[start..end], &mut rest[..end - start]);
            match pending.take() {
                None => tracer.trace(pixels, out),
                Some(r) => {
                    let (before, rgb) = (&batch[r.clone()], &done[r]);
                    rayon::join(|| tracer.trace(pixels, out), || self.store(before, rgb));
                }
            }
            pending = Some(start..end);
            start = end;
        }
        if let Some(r) = pending {
            self.store(&batch[r.clone()], &traced[r]);
        }
        let spent = self.clock.now().saturating_sub(t0);
        self.edit_cost.add(spent, n as u64);
        let ns = spent.as_nanos() as f64 / n as f64;
        let w = n as f64 / (n as f64 + COST_HALF_RAYS);
        self.ns_per_ray = Some(self.ns_per_ray.map_or(ns, |old| (1.0 - w) * old + w * ns));
        self.rays_total += n as u64;
        // Keep the buffers for the next batch.
        self.batch = batch;
        self.batch.clear();
        self.traced = traced;
        n as u64
    }

    /// Stores traced pixels in visiting order: a pixel's neighbours are assigned (and have
    /// broadcast) before it.
    fn store(&mut self, pixels: &[[u32; 2]], rgb: &[[f32; 3]]) {
        for (&[x, y], &c) in pixels.iter().zip(rgb) {
            let v = self.queued_variation(x, y);
            self.assign(x, y, c, Refresh::Traced(v));
        }
    }

    /// Gives pixel `(x, y)` a colour and refresh value, and broadcasts the change to the pixels
    /// that depend on it when it is noticeable (blur prevention) or, without blur prevention,
    /// when the colour changed at all. A pixel that had no colour always broadcasts.
    fn assign(&mut self, x: u32, y: u32, rgb: [f32; 3], refresh: Refresh) {
        let i = self.surface.index(x, y);
        let old_refresh = self.surface.refresh[i];
        let old_display = self.surface.display[i];
        let changed = self.surface.linear[i].map(f32::to_bits) != rgb.map(f32::to_bits);
        self.surface.set_colour(i, rgb);
        self.surface.refresh[i] = refresh;
        if refresh.is_traced() && !old_refresh.is_traced() {
            self.untraced = self.untraced.saturating_sub(1);
        }
        if changed {
            self.dirty = self.dirty.with_pixel(x, y);
        }
        let broadcast = match old_refresh {
            Refresh::Empty => true,
            _ if self.options.blur_prevention => {
                differs_noticeably(old_display, self.surface.display[i])
            }
            _ => changed,
        };
        if broadcast {
            let (w, h) = self.size();
            let refresh = &mut self.surface.refresh;
            self.geometry.for_each_dependent(x, y, w, h, |qx, qy| {
                let j = qy as usize * w as usize + qx as usize;
                if let Refresh::Interpolated(_) = refresh[j] {
                    refresh[j] = Refresh::Unknown;
                }
            });
        }
    }
}

/// The mean cost of a ray for the early finish ([`Refiner::estimated_rest`]): over the rays of
/// the current edit, or of the last edit that traced any while the current one has traced
/// none yet. Not over the refiner's life: a view converged on a loaded machine, or with rays
/// of another cost (another zoom, another angle), would otherwise decide when a later view
/// finishes — too late, in more iterations than from scratch, or too early.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
struct EditCost {
    /// Time in flushes (tracing, and storing overlapped with it) and rays traced since the
    /// current edit, ns.
    ns: u128,
    rays: u64,
    /// The same over the last edit that traced rays.
    last: (u128, u64),
}

impl EditCost {
    /// A new edit starts: the current edit's totals become the last ones (if it traced any).
    fn next_edit(&mut self) {
        if self.rays > 0 {
            self.last = (self.ns, self.rays);
        }
        (self.ns, self.rays) = (0, 0);
    }

    /// `rays` more rays took `spent` in the tracer.
    fn add(&mut self, spent: Duration, rays: u64) {
        self.ns += spent.as_nanos();
        self.rays += rays;
    }

    /// The expected time of `rays` rays at the mean cost; `None` before the first ray.
    fn time_of(&self, rays: usize) -> Option<Duration> {
        let (ns, n) = if self.rays > 0 {
            (self.ns, self.rays)
        } else {
            self.last
        };
        (n > 0).then(|| {
            let total = ns * rays as u128 / u128::from(n);
            Duration::from_nanos(u64::try_from(total).unwrap_or(u64::MAX))
        })
    }
}
