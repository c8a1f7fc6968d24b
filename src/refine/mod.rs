//! Successive adaptive refinement on a refresh surface (PAPER.md "Successive adaptive
//! refinement", their Fig. 9), generic over a [`Tracer`].
//!
//! ## How it works
//! * The view is visited in passes ([`passes`]): pass 0 traces a raster of spacing `d` at
//!   offsets `(o_x, o_y)`; each later pass visits the pixels halfway between known ones — the
//!   centres of the squares, then their edge midpoints — until `d` has halved down to 1.
//! * For each visited pixel the variation `v` of its (up to) four known neighbours — the
//!   largest per-component spread of their display values, `0..=255` — is compared with the
//!   threshold `a`: `v > a` → trace, else interpolate (the mean of the neighbours' linear
//!   colours). This is the adaptive subdivision: a square whose corners agree is filled without
//!   a single ray, and subdivided further only where they differ.
//! * The [`Refresh`] value of each pixel records `+v` (interpolated), `−v` (traced) or `∞`
//!   (recompute). When a pixel's colour changes it **broadcasts**: the interpolated pixels that
//!   depend on it become `∞`, so their variation is recomputed later in the same iteration.
//! * Each iteration lowers `a` ([`control`]); the last one has `a = −1` and traces every pixel
//!   left. (The paper also lowers `d` with `a`; here every iteration runs the passes from the
//!   raster down to single pixels, so a lower `a` subdivides further exactly where the picture
//!   varies.) Traced pixels are never traced again until an edit demotes them, so from scratch
//!   every pixel is traced exactly once and the converged image is bit-identical to
//!   [`Tracer::trace`] of every pixel.
//! * Pixels of one pass never depend on each other, so each pass is traced in batches of any
//!   size: decisions, and so the sequence of traced pixels, do not depend on the budgets.
//!   At `a = −1` no decision depends on the neighbours at all, so the passes of that last
//!   iteration share batches (the variation kept with a traced pixel is measured when its
//!   batch is stored, in visiting order, so it is the same as with a batch per pass).
//! * Under a timed schedule, when tracing every pixel left is expected to fit one iteration's
//!   target (at the mean ray cost of the edit's rays so far, or of the last edit's before
//!   the first ray) the current iteration becomes the last: a
//!   small edit such as a probe move is answered exactly in one tracer call instead of a
//!   call per pass and iteration.
//!
//! ## Driving it
//! A GUI worker holds the tracer (an `Arc` snapshot of the model), calls [`Refiner::step`]
//! with a [`Budget`] of a few milliseconds, uploads [`StepProgress::dirty`] of
//! [`Refiner::display`] and applies edits between steps: [`Refiner::restart`] (the whole view
//! changed), [`Refiner::recolour`] (every pixel changed a little: blur prevention),
//! [`Refiner::invalidate`] (a localised change) and [`Refiner::translate`] (a pan by whole
//! pixels), or any of them as a [`Redraw`] ([`Refiner::redraw`]). A redraw changes the state
//! at once, so no stale work survives it.
//!
//! On the real renderer, [`Session`] holds the model, the renderer and the refiner and maps a
//! new scene (camera included) to the model update and these redraws ([`Session::plan`],
//! [`Session::commit`]), reading the scene's [`Change`](crate::scene::Change) (the table is
//! ARCHITECTURE.md's "What invalidates what").

pub mod clock;
pub mod control;
pub mod measure;
pub mod passes;
pub mod refiner;
pub mod refresh_surface;
pub mod session;

pub use clock::{Clock, ManualClock, SystemClock};
pub use control::Schedule;
pub use passes::PassGeometry;
pub use refiner::{Refiner, RefinerOptions};
pub use refresh_surface::{Refresh, RefreshSurface};
pub use session::{FINER_LIGHT_AFTER_STEPS, Plan, Session};

/// Something that can trace any set of pixels of a `width × height` view. Each pixel's value
/// depends only on the pixel (deterministic, independent of batching). Values are linear RGB
/// `exposure · I`.
pub trait Tracer: Sync {
    /// `(width, height)` of the view in pixels.
    fn size(&self) -> (u32, u32);

    /// Writes the colour of `pixels[k]` (`[x, y]`) to `out[k]`; both slices have the same
    /// length.
    fn trace(&self, pixels: &[[u32; 2]], out: &mut [[f32; 3]]);
}

/// The Eq. 1 difference (SPEC §5) of one pixel below which a re-traced pixel does not
/// broadcast: 1.5 % of 255, as mean `|ΔRGB|/3`.
pub const BLUR_TOLERANCE_PERCENT: f64 = 1.5;

/// True when two display colours differ by at least [`BLUR_TOLERANCE_PERCENT`] under Eq. 1
/// (SPEC §5): `(|ΔR| + |ΔG| + |ΔB|) / 3 / 255 · 100 ≥ 1.5`, evaluated in integers as
/// `200·Σ|Δ| ≥ 1.5·200·3·255 = 2295`.
pub fn differs_noticeably(old: [u8; 3], new: [u8; 3]) -> bool {
    let sum: u32 = old
        .iter()
        .zip(new)
        .map(|(&a, b)| u32::from(a.abs_diff(b)))
        .sum();
    200 * sum >= 2295
}

/// How much work one [`Refiner::step`] may do.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Budget {
    /// At most this many rays (at least 1: `Rays(0)` traces one ray, the minimal batch).
    Rays(u64),
    /// Return once this many microseconds have passed. The clock is read between batches and
    /// every [`refiner::DEADLINE_CHECK_VISITS`] visited pixels, so a step may overrun by one
    /// batch; a batch holds at least [`refiner::MIN_TIMED_BATCH`] rays when that many are due.
    Micros(u64),
}

/// A rectangle of pixels; empty when `width` or `height` is 0.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct Rect {
    /// Left column.
    pub x: u32,
    /// Top row.
    pub y: u32,
    /// Width in pixels.
    pub width: u32,
    /// Height in pixels.
    pub height: u32,
}

impl Rect {
    /// The whole `width × height` image.
    pub fn full(width: u32, height: u32) -> Self {
        Self {
            x: 0,
            y: 0,
            width,
            height,
        }
    }

    /// True when the rectangle holds no pixel.
    pub fn is_empty(&self) -> bool {
        self.width == 0 || self.height == 0
    }

    /// Number of pixels.
    pub fn area(&self) -> usize {
        self.width as usize * self.height as usize
    }

    /// True when `(x, y)` lies inside.
    pub fn contains(&self, x: u32, y: u32) -> bool {
        x >= self.x
            && y >= self.y
            && u64::from(x) < u64::from(self.x) + u64::from(self.width)
            && u64::from(y) < u64::from(self.y) + u64::from(self.height)
    }

    /// The smallest rectangle holding both.
    pub fn union(self, other: Self) -> Self {
        if self.is_empty() {
            return other;
        }
        if other.is_empty() {
            return self;
        }
        let x0 = self.x.min(other.x);
        let y0 = self.y.min(other.y);
        let x1 = (self.x + self.width).max(other.x + other.width);
        let y1 = (self.y + self.height).max(other.y + other.height);
        Self {
            x: x0,
            y: y0,
            width: x1 - x0,
            height: y1 - y0,
        }
    }

    /// The rectangle grown to hold pixel `(x, y)`.
    pub fn with_pixel(self, x: u32, y: u32) -> Self {
        self.union(Self {
            x,
            y,
            width: 1,
            height: 1,
        })
    }

    /// The part inside a `width × height` image.
    pub fn clipped(self, width: u32, height: u32) -> Self {
        let x0 = self.x.min(width);
        let y0 = self.y.min(height);
        let x1 = self.x.saturating_add(self.width).min(width);
        let y1 = self.y.saturating_add(self.height).min(height);
        Self {
            x: x0,
            y: y0,
            width: x1 - x0,
            height: y1 - y0,
        }
    }
}

/// A set of pixels of a `width × height` view (one bit each), e.g. the pixels whose rays can
/// meet changed voxel blocks.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct PixelMask {
    width: u32,
    height: u32,
    bits: Vec<u64>,
}

impl PixelMask {
    /// An empty mask of `width × height` pixels.
    pub fn new(width: u32, height: u32) -> Self {
        let n = width as usize * height as usize;
        Self {
            width,
            height,
            bits: vec![0; n.div_ceil(64)],
        }
    }

    /// The mask of the union of `rects` (clipped to the view).
    pub fn from_rects(width: u32, height: u32, rects: &[Rect]) -> Self {
        let mut mask = Self::new(width, height);
        for r in rects {
            mask.insert_rect(*r);
        }
        mask
    }

    /// The mask of the pixels flagged in `flags` (row-major, `width · height`; missing
    /// entries count as unset).
    pub fn from_bools(width: u32, height: u32, flags: &[bool]) -> Self {
        let mut mask = Self::new(width, height);
        let n = width as usize * height as usize;
        for (i, _) in flags.iter().take(n).enumerate().filter(|(_, f)| **f) {
            mask.bits[i / 64] |= 1 << (i % 64);
        }
        mask
    }

    /// `(width, height)` in pixels.
    pub fn size(&self) -> (u32, u32) {
        (self.width, self.height)
    }

    /// Adds pixel `(x, y)`; pixels outside the view are ignored.
    pub fn insert(&mut self, x: u32, y: u32) {
        if x < self.width && y < self.height {
            let i = y as usize * self.width as usize + x as usize;
            self.bits[i / 64] |= 1 << (i % 64);
        }
    }

    /// Adds every pixel of `rect` inside the view.
    pub fn insert_rect(&mut self, rect: Rect) {
        let r = rect.clipped(self.width, self.height);
        for y in r.y..r.y + r.height {
            for x in r.x..r.x + r.width {
                self.insert(x, y);
            }
        }
    }

    /// True when `(x, y)` is in the mask.
    pub fn contains(&self, x: u32, y: u32) -> bool {
        if x >= self.width || y >= self.height {
            return false;
        }
        let i = y as usize * self.width as usize + x as usize;
        self.bits[i / 64] & (1 << (i % 64)) != 0
    }

    /// Number of pixels in the mask.
    pub fn count(&self) -> usize {
        self.bits.iter().map(|b| b.count_ones() as usize).sum()
    }
}

/// What the refiner redraws when its tracer changes, applied between steps with
/// [`Refiner::redraw`]: the four interactions. Each names what the new tracer has in common
/// with the old one.
#[derive(Clone, Debug, PartialEq, Eq)]
pub enum Redraw {
    /// Nothing: the whole view changed (angle, zoom, interpolation, size).
    Restart,
    /// The geometry: every pixel may have changed a little (a colour, a visibility, a viewing
    /// absorption, the exposure).
    Recolour,
    /// Every pixel outside the mask.
    Invalidate(PixelMask),
    /// Every pixel, moved by whole pixels (a positive `dx_px` moves the picture right).
    Translate {
        /// Pixels right.
        dx_px: i64,
        /// Pixels down.
        dy_px: i64,
    },
}

/// What one [`Refiner::step`] did.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct StepProgress {
    /// Rays traced in this step.
    pub rays: u64,
    /// The pass the refiner is in (0 = the raster; see [`PassGeometry::kind`]).
    pub pass: u32,
    /// The iteration since the last edit (0 = the first response).
    pub iteration: u32,
    /// The threshold `a` of that iteration (−1: every pixel left is traced).
    pub threshold: i16,
    /// True when every pixel is traced: the image is exact.
    pub done: bool,
    /// The pixels whose colour changed since the last step (edits included).
    pub dirty: Rect,
    /// Pixels not yet traced with the current tracer.
    pub untraced: usize,
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn blur_tolerance_is_eq1_of_one_and_a_half_percent() {
        // Σ|Δ| = 11 → 1.438 %, Σ|Δ| = 12 → 1.569 %.
        assert!(!differs_noticeably([10, 10, 10], [21, 10, 10]));
        assert!(differs_noticeably([10, 10, 10], [22, 10, 10]));
        assert!(differs_noticeably([10, 10, 10], [14, 14, 14]));
        for sum in 0u8..40 {
            let pct = 100.0 * f64::from(sum) / (3.0 * 255.0);
            assert_eq!(
                differs_noticeably([0, 0, 0], [sum, 0, 0]),
                pct >= BLUR_TOLERANCE_PERCENT,
                "Σ|Δ| = {sum}"
            );
        }
    }

    #[test]
    fn rects_union_clip_and_contain() {
        let r = Rect::default().with_pixel(3, 4).with_pixel(1, 6);
        assert_eq!(
            r,
            Rect {
                x: 1,
                y: 4,
                width: 3,
                height: 3
            }
        );
        assert!(r.contains(3, 6) && !r.contains(4, 6) && !r.contains(0, 5));
        assert_eq!(r.clipped(2, 5).area(), 1);
        assert!(Rect::full(0, 5).is_empty());
    }

    #[test]
    fn masks_hold_rects_clipped_to_the_view() {
        let rect = Rect {
            x: 5,
            y: 1,
            width: 10,
            height: 2,
        };
        let m = PixelMask::from_rects(7, 3, &[rect]);
        assert_eq!(m.count(), 4);
        assert!(m.contains(6, 2) && !m.contains(4, 1) && !m.contains(7, 1));
    }
}
