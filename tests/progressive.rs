//! Successive adaptive refinement with synthetic tracers: exact convergence for every edit and
//! budget, budgets respected, the work each edit causes counted. See: issue 4.

use sfpview::refine::refiner::{MIN_TIMED_BATCH, PIPELINE_MIN_RAYS, PIPELINE_PARTS, TILE_PX};
use sfpview::refine::{
    Budget, Clock, ManualClock, PixelMask, Rect, Refiner, RefinerOptions, Refresh, Schedule,
    StepProgress, Tracer,
};
use sfpview::render::display_u8;
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::{Arc, Mutex, PoisonError};
use std::time::Duration;

// ---------------------------------------------------------------------------------------
// Synthetic tracers.

/// An analytic picture in world pixels `(gx, gy) = (x − pan_x, y − pan_y)`: smooth gradients,
/// a disc with a sharp edge, a one-pixel-wide white column at `gx = 10` (between raster
/// columns 8 and 12 at d = 4) and rectangular overlays (last wins).
#[derive(Clone, Debug, PartialEq)]
struct Pattern {
    pan: (i64, i64),
    freq: f32,
    gain: f32,
    disc: [f32; 3],
    overlays: Vec<([i64; 4], [f32; 3])>,
}

impl Default for Pattern {
    fn default() -> Self {
        Self {
            pan: (0, 0),
            freq: 0.11,
            gain: 1.0,
            disc: [0.9, 0.4, 0.1],
            overlays: Vec::new(),
        }
    }
}

impl Pattern {
    fn colour(&self, x: u32, y: u32) -> [f32; 3] {
        let gx = i64::from(x) - self.pan.0;
        let gy = i64::from(y) - self.pan.1;
        for &([x0, y0, x1, y1], c) in self.overlays.iter().rev() {
            if gx >= x0 && gx < x1 && gy >= y0 && gy < y1 {
                return c;
            }
        }
        let (fx, fy) = (gx as f32, gy as f32);
        let mut c = [
            0.2 + 0.15 * (fx * self.freq).sin(),
            0.3 + 0.2 * (fy * self.freq * 0.7).cos(),
            0.25 + 0.002 * (fx + fy),
        ];
        if (gx - 20).pow(2) + (gy - 14).pow(2) <= 81 {
            c = self.disc;
        }
        if gx == 10 {
            c = [1.0, 1.0, 1.0];
        }
        c.map(|v| v * self.gain)
    }
}

/// A tracer of a [`Pattern`] that counts its calls and rays and logs every traced pixel; a
/// clocked one also moves a [`ManualClock`] on by a fixed cost per ray, so that the refiner's
/// timed budgets and schedule see the same times on every run.
struct Synth {
    size: (u32, u32),
    pattern: Pattern,
    calls: AtomicU64,
    rays: AtomicU64,
    log: Mutex<Vec<(u32, u32)>>,
    clock: Option<(Arc<ManualClock>, Duration)>,
}

impl Synth {
    fn new(width: u32, height: u32, pattern: Pattern) -> Self {
        Self {
            size: (width, height),
            pattern,
            calls: AtomicU64::new(0),
            rays: AtomicU64::new(0),
            log: Mutex::new(Vec::new()),
            clock: None,
        }
    }

    /// This tracer, moving `clock` on by `per_ray` for every ray it traces.
    fn charging(mut self, clock: &Arc<ManualClock>, per_ray: Duration) -> Self {
        self.clock = Some((Arc::clone(clock), per_ray));
        self
    }

    fn rays(&self) -> u64 {
        self.rays.load(Ordering::Relaxed)
    }

    fn take_log(&self) -> Vec<(u32, u32)> {
        std::mem::take(&mut *self.log.lock().unwrap_or_else(PoisonError::into_inner))
    }

    /// Every pixel traced in one call, without counting: the non-progressive image.
    fn full(&self) -> Vec<[f32; 3]> {
        let (w, h) = self.size;
        (0..h)
            .flat_map(|y| (0..w).map(move |x| (x, y)))
            .map(|(x, y)| self.pattern.colour(x, y))
            .collect()
    }
}

impl Tracer for Synth {
    fn size(&self) -> (u32, u32) {
        self.size
    }

    fn trace(&self, pixels: &[[u32; 2]], out: &mut [[f32; 3]]) {
        assert_eq!(pixels.len(), out.len());
        self.calls.fetch_add(1, Ordering::Relaxed);
        self.rays.fetch_add(pixels.len() as u64, Ordering::Relaxed);
        if let Some((clock, per_ray)) = &self.clock {
            clock.advance(*per_ray * u32::try_from(pixels.len()).expect("a batch fits u32"));
        }
        self.log
            .lock()
            .unwrap_or_else(PoisonError::into_inner)
            .extend(pixels.iter().map(|&[x, y]| (x, y)));
        for (&[x, y], o) in pixels.iter().zip(out.iter_mut()) {
            assert!(
                x < self.size.0 && y < self.size.1,
                "pixel ({x},{y}) outside"
            );
            *o = self.pattern.colour(x, y);
        }
    }
}

/// SplitMix64 (the sample's generator) for the property loops.
struct Rng(sfpview::sample::SplitMix64);

impl Rng {
    fn below(&mut self, n: u64) -> u64 {
        self.0.below(n)
    }

    fn range_i64(&mut self, lo: i64, hi: i64) -> i64 {
        lo + self.below((hi - lo + 1) as u64) as i64
    }
}

// ---------------------------------------------------------------------------------------
// Helpers.

/// A timed schedule from `a₀ = 24`, `Δa = 8`, aiming at `target` per iteration.
fn timed(target: Duration) -> RefinerOptions {
    RefinerOptions {
        schedule: Schedule::Timed {
            a0: 24,
            da: 8,
            target,
        },
        sweep_after_first: false,
        ..RefinerOptions::default()
    }
}

/// A clock that only the tracers move, as a refiner's clock.
fn manual_clock() -> (Arc<ManualClock>, Arc<dyn Clock>) {
    let clock = Arc::new(ManualClock::new());
    let dynamic: Arc<dyn Clock> = Arc::clone(&clock) as Arc<dyn Clock>;
    (clock, dynamic)
}

/// A turn on an injected clock: a refiner converged in 6 ms steps ([`TURN_STEP`], a timed
/// schedule of 40 ms an iteration) on a `w × h` view whose rays cost `old_ray` each, then
/// restarted for a turned view whose rays cost `new_ray`. Returns the refiner, the clock, the
/// first view and the turned one.
fn turned_on_a_clock(
    (w, h): (u32, u32),
    old_ray: Duration,
    new_ray: Duration,
) -> (Refiner, Arc<ManualClock>, Synth, Synth) {
    let (clock, dynamic) = manual_clock();
    let view = Synth::new(w, h, Pattern::default()).charging(&clock, old_ray);
    let pattern = Pattern {
        freq: 0.23,
        ..Pattern::default()
    };
    let turned = Synth::new(w, h, pattern).charging(&clock, new_ray);
    let mut r = Refiner::with_clock(&view, timed(Duration::from_millis(40)), dynamic)
        .expect("a refiner of the view");
    converge(&mut r, &view, TURN_STEP);
    r.restart(&turned);
    (r, clock, view, turned)
}

/// The window's step budget, as [`turned_on_a_clock`] steps.
const TURN_STEP: Budget = Budget::Micros(6_000);

fn fixed(spacing_px: u32, blur_prevention: bool) -> RefinerOptions {
    RefinerOptions {
        spacing_px,
        schedule: Schedule::Fixed { a0: 24, da: 8 },
        blur_prevention,
        sweep_after_first: false,
    }
}

/// Steps until done, checking that no step exceeds a ray budget; returns the progress reports.
fn converge(refiner: &mut Refiner, tracer: &Synth, budget: Budget) -> Vec<StepProgress> {
    let (w, h) = tracer.size;
    let limit = 10 * (u64::from(w) * u64::from(h) + 10);
    let mut steps = Vec::new();
    loop {
        let p = refiner.step(tracer, budget);
        if let Budget::Rays(n) = budget {
            assert!(p.rays <= n.max(1), "step traced {} > budget {n}", p.rays);
        }
        let done = p.done;
        steps.push(p);
        if done {
            return steps;
        }
        assert!(
            (steps.len() as u64) < limit,
            "no convergence after {limit} steps"
        );
    }
}

fn assert_exact(refiner: &Refiner, tracer: &Synth, what: &str) {
    assert!(refiner.is_done(), "{what}: not done");
    assert_eq!(refiner.untraced(), 0, "{what}");
    let full = tracer.full();
    let got = refiner.linear();
    assert_eq!(got.len(), full.len(), "{what}: size");
    for (i, (g, f)) in got.iter().zip(&full).enumerate() {
        assert_eq!(
            g.map(f32::to_bits),
            f.map(f32::to_bits),
            "{what}: pixel {i} differs from the full render"
        );
    }
    let display: Vec<[u8; 3]> = full.iter().map(|&c| c.map(display_u8)).collect();
    assert_eq!(refiner.display(), &display[..], "{what}: display");
}

fn budgets() -> [Budget; 4] {
    [
        Budget::Rays(1),
        Budget::Rays(7),
        Budget::Rays(1000),
        Budget::Rays(u64::MAX),
    ]
}

// ---------------------------------------------------------------------------------------
// From scratch.

#[test]
fn from_scratch_converges_exactly_for_every_budget_tracing_each_pixel_once() {
    for spacing in [1, 4, 8] {
        for blur in [true, false] {
            let mut orders = Vec::new();
            for budget in budgets() {
                let tracer = Synth::new(45, 31, Pattern::default());
                let mut r = Refiner::with_options(&tracer, fixed(spacing, blur)).unwrap();
                let steps = converge(&mut r, &tracer, budget);
                let what = format!("d={spacing} blur={blur} {budget:?}");
                assert_exact(&r, &tracer, &what);
                assert_eq!(tracer.rays(), 45 * 31, "{what}: rays");
                assert_eq!(r.rays_total(), 45 * 31, "{what}");
                assert_eq!(steps.iter().map(|p| p.rays).sum::<u64>(), 45 * 31, "{what}");
                orders.push(tracer.take_log());
            }
            // The sequence of traced pixels does not depend on the budget.
            assert!(
                orders.windows(2).all(|w| w[0] == w[1]),
                "d={spacing}: order depends on the budget"
            );
        }
    }
}

/// `(rays, pass, iteration, threshold)` of each step: the path a refinement took.
fn path(steps: &[StepProgress]) -> Vec<(u64, u32, u32, i16)> {
    steps
        .iter()
        .map(|p| (p.rays, p.pass, p.iteration, p.threshold))
        .collect()
}

#[test]
fn timed_budgets_and_the_timed_schedule_converge_exactly_on_an_injected_clock() {
    // Every ray costs 1 µs of the injected clock, so each step's deadline and every decision
    // of the timed schedule are the same on every run.
    let per_ray = Duration::from_micros(1);
    for us in [0, 50, 20_000] {
        let budget = Budget::Micros(us);
        let mut paths = Vec::new();
        for _ in 0..2 {
            let (clock, dynamic) = manual_clock();
            let tracer = Synth::new(64, 48, Pattern::default()).charging(&clock, per_ray);
            let mut r =
                Refiner::with_clock(&tracer, timed(Duration::from_micros(200)), dynamic).unwrap();
            let mut steps = Vec::new();
            while steps.last().is_none_or(|p: &StepProgress| !p.done) {
                let before = clock.now();
                let p = r.step(&tracer, budget);
                // A step stops within one minimal batch of its deadline.
                assert!(
                    p.rays <= us + MIN_TIMED_BATCH as u64,
                    "{budget:?}: {} rays in one step",
                    p.rays
                );
                assert_eq!(
                    clock.now().saturating_sub(before),
                    per_ray * p.rays as u32,
                    "{budget:?}"
                );
                assert!(steps.len() < 64 * 48, "{budget:?}: no convergence");
                steps.push(p);
            }
            assert_exact(&r, &tracer, &format!("{budget:?}"));
            assert_eq!(tracer.rays(), 64 * 48);
            paths.push(path(&steps));
        }
        assert_eq!(paths[0], paths[1], "{budget:?}: the same path on every run");
        if us == 50 {
            assert!(
                paths[0].len() >= 64 * 48 / (50 + MIN_TIMED_BATCH),
                "{budget:?}: the budget splits the work: {} steps",
                paths[0].len()
            );
        }
    }
}

#[test]
fn the_timed_schedule_raises_a0_for_a_slow_tracer_and_lowers_it_for_a_fast_one() {
    // Target 200 µs per iteration. At 100 µs a ray the first response (the 48 rays of the
    // raster and more) takes over 5/4 of it: a₀ rises by a₀/4, from 24 to 30, and each later
    // iteration is slow too, so Δa falls. At no cost at all every iteration is fast: a₀ falls
    // to 18. The steps have a time budget (10 s: all of it fits one step), as only such
    // steps tune the schedule.
    for (per_ray, a0) in [(Duration::from_micros(100), 30), (Duration::ZERO, 18)] {
        let (clock, dynamic) = manual_clock();
        let tracer = Synth::new(64, 48, Pattern::default()).charging(&clock, per_ray);
        let mut r =
            Refiner::with_clock(&tracer, timed(Duration::from_micros(200)), dynamic).unwrap();
        converge(&mut r, &tracer, Budget::Micros(10_000_000));
        assert_exact(&r, &tracer, &format!("{per_ray:?} a ray"));
        let (tuned_a0, tuned_da) = r.a0_da();
        assert_eq!(tuned_a0, a0, "{per_ray:?} a ray");
        if per_ray.is_zero() {
            assert!(tuned_da > 8, "fast iterations raise Δa: {tuned_da}");
        } else {
            assert!(tuned_da < 8, "slow iterations lower Δa: {tuned_da}");
            // The next edit starts from the tuned a₀.
            r.restart(&tracer);
            assert_eq!(r.step(&tracer, Budget::Rays(1)).threshold, 30);
        }
    }
}

#[test]
fn a_view_converged_in_one_unbounded_step_does_not_steer_the_next_views_refinement() {
    // `Session::converge` (benches, tests) converges a view in one step without a time budget,
    // on a quiet or a loaded machine: here its rays cost 1 µs or 100 µs of the injected clock.
    // The next view, refined in 100 µs steps at 1 µs a ray, must then be refined exactly as by
    // a fresh refiner — the same pixels traced in the same order, the same schedule after —
    // whatever the old view cost: a step without a time budget tunes no a₀ or Δa, and the
    // cost of the rays left is estimated from the new view's rays, not the old view's. (With
    // a 1 ms target and Δa from 1 the fresh refiner ends an iteration at a ≥ 0 with at most
    // 1000 pixels left, and then finishes at once, a = −1.)
    let options = RefinerOptions {
        schedule: Schedule::Timed {
            a0: 24,
            da: 1,
            target: Duration::from_millis(1),
        },
        sweep_after_first: false,
        ..RefinerOptions::default()
    };
    let budget = Budget::Micros(100);
    let per_ray = Duration::from_micros(1);
    let turned = Pattern {
        pan: (7, -3),
        freq: 0.17,
        ..Pattern::default()
    };
    let (clock, dynamic) = manual_clock();
    let after = Synth::new(64, 48, turned.clone()).charging(&clock, per_ray);
    let mut fresh = Refiner::with_clock(&after, options, dynamic).unwrap();
    converge(&mut fresh, &after, budget);
    assert_exact(&fresh, &after, "fresh");
    let fresh_order = after.take_log();
    assert_eq!(fresh_order.len(), 64 * 48);
    for old_cost in [Duration::from_micros(1), Duration::from_micros(100)] {
        let (clock, dynamic) = manual_clock();
        let before = Synth::new(64, 48, Pattern::default()).charging(&clock, old_cost);
        let after = Synth::new(64, 48, turned.clone()).charging(&clock, per_ray);
        let mut r = Refiner::with_clock(&before, options, dynamic).unwrap();
        converge(&mut r, &before, Budget::Rays(u64::MAX));
        assert_eq!(
            r.a0_da(),
            (24, 1),
            "{old_cost:?} a ray: tuned without a time budget"
        );
        r.restart(&after);
        converge(&mut r, &after, budget);
        let what = format!("after a view at {old_cost:?} a ray");
        assert_exact(&r, &after, &what);
        assert!(
            after.take_log() == fresh_order,
            "{what}: traced in another order than from scratch"
        );
        assert_eq!(r.a0_da(), fresh.a0_da(), "{what}");
    }
}

#[test]
fn rays_zero_traces_the_minimal_batch_of_one() {
    let tracer = Synth::new(9, 5, Pattern::default());
    let mut r = Refiner::with_options(&tracer, fixed(4, true)).unwrap();
    let p = r.step(&tracer, Budget::Rays(0));
    assert_eq!(p.rays, 1);
    converge(&mut r, &tracer, Budget::Rays(0));
    assert_exact(&r, &tracer, "Rays(0)");
}

#[test]
fn first_response_skips_the_thin_line_and_the_final_image_has_it() {
    let (w, h) = (40, 32);
    let tracer = Synth::new(w, h, Pattern::default());
    let mut r = Refiner::with_options(&tracer, fixed(4, true)).unwrap();
    // Refine until the first response (iteration 0) is complete.
    let mut first_response_rays = 0;
    loop {
        let p = r.step(&tracer, Budget::Rays(1));
        if p.iteration >= 1 {
            break;
        }
        first_response_rays += p.rays;
    }
    assert!(
        first_response_rays < u64::from(w * h) / 2,
        "first response traced too much"
    );
    let white = |r: &Refiner, y: u32| r.display()[(y * w + 10) as usize] == [255, 255, 255];
    let missing = (0..h).filter(|&y| !white(&r, y)).count();
    assert!(
        missing > h as usize / 2,
        "the line should lie between raster points: {missing}"
    );
    converge(&mut r, &tracer, Budget::Rays(64));
    assert!(
        (0..h).all(|y| white(&r, y)),
        "the one-pixel line is in the final image"
    );
    assert_exact(&r, &tracer, "thin line");
}

#[test]
fn dirty_rectangles_cover_every_changed_pixel_and_untraced_falls_to_zero() {
    let (w, h) = (33, 21);
    let tracer = Synth::new(w, h, Pattern::default());
    let mut r = Refiner::with_options(&tracer, fixed(8, true)).unwrap();
    let mut before = r.display().to_vec();
    let mut untraced = r.untraced();
    assert_eq!(untraced, (w * h) as usize);
    loop {
        let p = r.step(&tracer, Budget::Rays(5));
        for y in 0..h {
            for x in 0..w {
                let i = (y * w + x) as usize;
                if r.display()[i] != before[i] {
                    assert!(
                        p.dirty.contains(x, y),
                        "({x},{y}) changed outside {:?}",
                        p.dirty
                    );
                }
            }
        }
        assert!(p.untraced <= untraced && p.untraced == r.untraced());
        assert_eq!(p.untraced as u64, u64::from(w * h) - r.rays_total());
        untraced = p.untraced;
        before = r.display().to_vec();
        if p.done {
            break;
        }
    }
    assert_eq!(untraced, 0);
    // The RGBA upload of a rectangle matches the display values.
    let rect = Rect {
        x: 3,
        y: 2,
        width: 4,
        height: 3,
    };
    let rgba = r.rgba8(rect);
    assert_eq!(rgba.len(), 4 * 12);
    let i = (3 * w + 4) as usize;
    assert_eq!(
        &rgba[4 * 5..4 * 5 + 4],
        &[r.display()[i][0], r.display()[i][1], r.display()[i][2], 255]
    );
}

#[test]
fn interpolated_pixels_always_match_their_neighbours_when_every_change_broadcasts() {
    // Without blur prevention every change broadcasts, so between steps each interpolated
    // pixel's colour and variation are those of its current neighbours.
    let (w, h) = (35, 26);
    let tracer = Synth::new(w, h, Pattern::default());
    let mut r = Refiner::with_options(&tracer, fixed(8, false)).unwrap();
    let mut checked = 0;
    loop {
        let p = r.step(&tracer, Budget::Rays(6));
        let s = r.surface();
        let g = r.geometry();
        for y in 0..h {
            for x in 0..w {
                let i = s.index(x, y);
                if let Refresh::Interpolated(v) = s.refresh[i] {
                    let offsets = g.neighbour_offsets(g.pass_of(x, y));
                    assert_eq!(s.variation(x, y, &offsets), Some(v), "({x},{y})");
                    assert_eq!(
                        s.interpolate(x, y, &offsets),
                        Some(s.linear[i]),
                        "({x},{y})"
                    );
                    checked += 1;
                }
            }
        }
        if p.done {
            break;
        }
    }
    assert!(
        checked > 1000,
        "too few interpolated pixels seen: {checked}"
    );
}

#[test]
fn degenerate_views_converge() {
    for (w, h) in [(0, 5), (5, 0), (1, 1), (1, 17), (17, 1), (2, 3)] {
        let tracer = Synth::new(w, h, Pattern::default());
        let mut r = Refiner::with_options(&tracer, fixed(8, true)).unwrap();
        converge(&mut r, &tracer, Budget::Rays(3));
        assert_exact(&r, &tracer, &format!("{w}x{h}"));
        assert_eq!(tracer.rays(), u64::from(w * h));
    }
}

// ---------------------------------------------------------------------------------------
// The four edits.

#[test]
fn restart_after_partial_work_converges_to_the_new_image() {
    let a = Synth::new(37, 29, Pattern::default());
    let b_pattern = Pattern {
        freq: 0.3,
        disc: [0.1, 0.8, 0.3],
        ..Pattern::default()
    };
    for budget in budgets() {
        let b = Synth::new(37, 29, b_pattern.clone());
        let mut r = Refiner::with_options(&a, fixed(4, true)).unwrap();
        for _ in 0..3 {
            r.step(&a, Budget::Rays(50));
        }
        r.restart(&b);
        assert_eq!(r.untraced(), 37 * 29);
        converge(&mut r, &b, budget);
        assert_exact(&r, &b, &format!("restart {budget:?}"));
        assert_eq!(
            b.rays(),
            37 * 29,
            "every pixel traced once after the restart"
        );
    }
    // A view of another size restarts too, also through `step`.
    let c = Synth::new(12, 40, Pattern::default());
    let mut r = Refiner::with_options(&a, fixed(4, true)).unwrap();
    converge(&mut r, &a, Budget::Rays(100));
    converge(&mut r, &c, Budget::Rays(100));
    assert_eq!(r.size(), (12, 40));
    assert_exact(&r, &c, "resized");
}

#[test]
fn after_a_restart_or_a_translation_the_raster_replaces_the_old_picture_at_once() {
    let white = Pattern {
        overlays: vec![([-1000, -1000, 1000, 1000], [1.0; 3])],
        ..Pattern::default()
    };
    let new = Pattern {
        freq: 0.3,
        ..Pattern::default()
    };
    // The pixels still showing the old all-white picture.
    let whites = |r: &Refiner| r.display().iter().filter(|&&p| p == [255; 3]).count();
    for translate in [false, true] {
        let a = Synth::new(37, 29, white.clone());
        let b = Synth::new(37, 29, new.clone());
        let mut r = Refiner::with_options(&a, fixed(4, true)).unwrap();
        converge(&mut r, &a, Budget::Rays(u64::MAX));
        let fresh = if translate {
            r.translate(-20, 0, &b);
            20 * 29
        } else {
            r.restart(&b);
            37 * 29
        };
        assert_eq!(r.untraced(), fresh);
        // The raster's pixels (at most ⌈37/4⌉ · ⌈29/4⌉ = 80), then one more ray: the raster
        // pass has ended, the next has barely started.
        r.step(&b, Budget::Rays(80));
        r.step(&b, Budget::Rays(1));
        // Every new pixel shows the new view (only its own white column x = 10 may be
        // white, where traced), not the old picture.
        let left = whites(&r) - if translate { 37 * 29 - fresh } else { 0 };
        assert!(left < 29, "{left} new pixels still show the old picture");
        converge(&mut r, &b, Budget::Rays(64));
        if translate {
            // The kept part is the old view moved: compare the new part only.
            assert!(
                (17..37).all(|x| (0..29)
                    .all(|y| r.linear()[(y * 37 + x) as usize] == b.pattern.colour(x, y))),
                "translated"
            );
        } else {
            assert_exact(&r, &b, "restart");
        }
    }
}

#[test]
fn recolour_with_an_identical_tracer_traces_every_pixel_exactly_once_more() {
    for blur in [true, false] {
        let (w, h) = (41, 27);
        let tracer = Synth::new(w, h, Pattern::default());
        let mut r = Refiner::with_options(&tracer, fixed(8, blur)).unwrap();
        converge(&mut r, &tracer, Budget::Rays(100));
        tracer.take_log();
        r.recolour(&tracer);
        assert_eq!(r.untraced(), (w * h) as usize);
        converge(&mut r, &tracer, Budget::Rays(9));
        assert_exact(&r, &tracer, "recolour");
        let mut log = tracer.take_log();
        log.sort_unstable();
        let every: Vec<(u32, u32)> = (0..w).flat_map(|x| (0..h).map(move |y| (x, y))).collect();
        assert_eq!(log, every, "blur={blur}: each pixel exactly once");
    }
}

#[test]
fn recolour_with_a_new_tracer_converges_exactly_for_every_budget() {
    let (w, h) = (43, 22);
    let old = Synth::new(w, h, Pattern::default());
    let pattern = Pattern {
        gain: 0.7,
        disc: [0.0, 1.0, 0.5],
        ..Pattern::default()
    };
    for blur in [true, false] {
        for budget in budgets() {
            let new = Synth::new(w, h, pattern.clone());
            let mut r = Refiner::with_options(&old, fixed(4, blur)).unwrap();
            converge(&mut r, &old, Budget::Rays(64));
            r.recolour(&new);
            converge(&mut r, &new, budget);
            assert_exact(&r, &new, &format!("recolour blur={blur} {budget:?}"));
            assert_eq!(new.rays(), u64::from(w * h));
        }
    }
}

#[test]
fn blur_prevention_changes_the_order_of_work_never_the_final_image() {
    let (w, h) = (48, 40);
    let old = Synth::new(w, h, Pattern::default());
    // Most of the picture changes by less than 1.5 %, the disc by much more.
    let new_pattern = Pattern {
        gain: 1.01,
        disc: [0.2, 0.2, 0.9],
        ..Pattern::default()
    };
    let mut orders = Vec::new();
    let mut first_errors = Vec::new();
    for blur in [true, false] {
        let new = Synth::new(w, h, new_pattern.clone());
        let mut r = Refiner::with_options(&old, fixed(8, blur)).unwrap();
        converge(&mut r, &old, Budget::Rays(u64::MAX));
        r.recolour(&new);
        // The first response: iteration 0 after the edit.
        while r.step(&new, Budget::Rays(1)).iteration == 0 {}
        let final_display: Vec<u8> = new.full().iter().flat_map(|&c| c.map(display_u8)).collect();
        let shown: Vec<u8> = r.display().iter().flatten().copied().collect();
        first_errors.push(sfpview::image_error::eq1_percent(&shown, &final_display));
        converge(&mut r, &new, Budget::Rays(13));
        assert_exact(&r, &new, &format!("blur={blur}"));
        assert_eq!(new.rays(), u64::from(w * h), "blur={blur}: each pixel once");
        orders.push(new.take_log());
    }
    assert_ne!(
        orders[0], orders[1],
        "blur prevention should change the order of work"
    );
    assert!(
        first_errors[0] < first_errors[1],
        "blur prevention should show a lower error at the first response: {first_errors:?}"
    );
}

#[test]
fn invalidate_traces_only_inside_the_mask() {
    let (w, h) = (50, 36);
    let a_pattern = Pattern {
        overlays: vec![([5, 5, 9, 12], [1.0, 0.0, 1.0])],
        ..Pattern::default()
    };
    let a = Synth::new(w, h, a_pattern.clone());
    // The "probe" moves from (5..9, 5..12) to (30..35, 20..26).
    let b = Synth::new(
        w,
        h,
        Pattern {
            overlays: vec![([30, 20, 35, 26], [1.0, 0.0, 1.0])],
            ..a_pattern
        },
    );
    let rects = [
        Rect {
            x: 5,
            y: 5,
            width: 4,
            height: 7,
        },
        Rect {
            x: 30,
            y: 20,
            width: 5,
            height: 6,
        },
    ];
    let mask = PixelMask::from_rects(w, h, &rects);
    for budget in budgets() {
        let mut r = Refiner::with_options(&a, fixed(4, true)).unwrap();
        converge(&mut r, &a, Budget::Rays(u64::MAX));
        r.invalidate(&b, &mask);
        assert_eq!(r.untraced(), mask.count());
        converge(&mut r, &b, budget);
        assert_exact(&r, &b, &format!("invalidate {budget:?}"));
        let log = b.take_log();
        assert_eq!(
            log.len(),
            mask.count(),
            "{budget:?}: each masked pixel once"
        );
        assert!(
            log.iter().all(|&(x, y)| mask.contains(x, y)),
            "{budget:?}: outside the mask"
        );
        b.rays.store(0, Ordering::Relaxed);
    }
    // During refinement: the unmasked pixels keep their state, all converges to B.
    let a2 = Synth::new(w, h, a.pattern.clone());
    let mut r = Refiner::with_options(&a2, fixed(8, true)).unwrap();
    for _ in 0..4 {
        r.step(&a2, Budget::Rays(40));
    }
    r.invalidate(&b, &mask);
    converge(&mut r, &b, Budget::Rays(7));
    assert_exact(&r, &b, "invalidate mid-refinement");
}

fn uncovered(w: u32, h: u32, dx: i64, dy: i64) -> u64 {
    let kept_w = (i64::from(w) - dx.abs()).max(0) as u64;
    let kept_h = (i64::from(h) - dy.abs()).max(0) as u64;
    u64::from(w) * u64::from(h) - kept_w * kept_h
}

#[test]
fn translate_traces_exactly_the_uncovered_pixels() {
    let (w, h) = (46, 30);
    for (dx, dy) in [
        (5, 0),
        (-3, 0),
        (0, 7),
        (-6, -2),
        (15, 11),
        (3, -29),
        (46, 0),
        (-100, 4),
    ] {
        for budget in [Budget::Rays(1), Budget::Rays(1000)] {
            let a = Synth::new(w, h, Pattern::default());
            let mut r = Refiner::with_options(&a, fixed(8, true)).unwrap();
            converge(&mut r, &a, Budget::Rays(u64::MAX));
            let b = Synth::new(
                w,
                h,
                Pattern {
                    pan: (dx, dy),
                    ..Pattern::default()
                },
            );
            r.translate(dx, dy, &b);
            let offsets = r.geometry().offsets_px();
            assert_eq!(offsets, (dx.rem_euclid(8) as u32, dy.rem_euclid(8) as u32));
            converge(&mut r, &b, budget);
            let what = format!("translate ({dx},{dy}) {budget:?}");
            assert_exact(&r, &b, &what);
            let expected = uncovered(w, h, dx, dy);
            assert_eq!(b.rays(), expected, "{what}: uncovered pixels");
            let inside = |x: u32, y: u32| {
                let (sx, sy) = (i64::from(x) - dx, i64::from(y) - dy);
                sx >= 0 && sy >= 0 && sx < i64::from(w) && sy < i64::from(h)
            };
            assert!(b.take_log().iter().all(|&(x, y)| !inside(x, y)), "{what}");
        }
    }
}

#[test]
fn translate_during_refinement_converges_exactly() {
    let (w, h) = (39, 25);
    let a = Synth::new(w, h, Pattern::default());
    let mut r = Refiner::with_options(&a, fixed(4, true)).unwrap();
    for _ in 0..5 {
        r.step(&a, Budget::Rays(30));
    }
    let b = Synth::new(
        w,
        h,
        Pattern {
            pan: (-7, 3),
            ..Pattern::default()
        },
    );
    r.translate(-7, 3, &b);
    converge(&mut r, &b, Budget::Rays(11));
    assert_exact(&r, &b, "translate mid-refinement");
    // No pixel that stayed traced through the shift is traced again.
    assert!(b.rays() < u64::from(w * h));
}

// ---------------------------------------------------------------------------------------
// Property loop: random sizes, spacings, options and edit sequences.

#[test]
fn random_edit_sequences_converge_to_the_last_tracers_image() {
    let mut rng = Rng(sfpview::sample::SplitMix64(0x5F9_2024));
    for case in 0..60 {
        // Each ray costs 1 µs of an injected clock: the timed cases take the same path on
        // every run, so a failure can be replayed.
        let (clock, dynamic) = manual_clock();
        let per_ray = Duration::from_micros(1);
        let synth =
            |w, h, pattern: &Pattern| Synth::new(w, h, pattern.clone()).charging(&clock, per_ray);
        let w = match case % 6 {
            0 => 1,
            1 => 1 + rng.below(30) as u32,
            _ => 1 + rng.below(40) as u32,
        };
        let h = match case % 6 {
            1 => 1,
            2 => 1 + rng.below(3) as u32,
            _ => 1 + rng.below(35) as u32,
        };
        let options = RefinerOptions {
            spacing_px: [1, 2, 4, 8, 16][rng.below(5) as usize],
            schedule: if rng.below(2) == 0 {
                Schedule::Fixed {
                    a0: 1 + rng.below(60) as u8,
                    da: 1 + rng.below(20) as u8,
                }
            } else {
                Schedule::Timed {
                    a0: 24,
                    da: 8,
                    target: Duration::from_micros(1 + rng.below(500)),
                }
            },
            blur_prevention: rng.below(2) == 0,
            sweep_after_first: rng.below(2) == 0,
        };
        let mut pattern = Pattern::default();
        let mut tracer = synth(w, h, &pattern);
        let mut r = Refiner::with_clock(&tracer, options, Arc::clone(&dynamic)).unwrap();
        let mut history = Vec::new();
        for _ in 0..rng.below(12) {
            let op = rng.below(6);
            history.push(op);
            match op {
                0 | 1 => {
                    let budget = if rng.below(3) == 0 {
                        Budget::Micros(rng.below(300))
                    } else {
                        Budget::Rays(rng.below(60))
                    };
                    r.step(&tracer, budget);
                }
                2 => {
                    pattern.freq = 0.05 + rng.below(100) as f32 / 200.0;
                    tracer = synth(w, h, &pattern);
                    r.restart(&tracer);
                }
                3 => {
                    pattern.gain = 0.5 + rng.below(100) as f32 / 100.0;
                    tracer = synth(w, h, &pattern);
                    r.recolour(&tracer);
                }
                4 => {
                    // An overlay in world coordinates; the mask is where it lands on screen.
                    let x0 = rng.range_i64(-3, i64::from(w));
                    let y0 = rng.range_i64(-3, i64::from(h));
                    let (ww, hh) = (rng.range_i64(0, 9), rng.range_i64(0, 9));
                    let world = [x0, y0, x0 + ww, y0 + hh];
                    pattern.overlays.push((world, [0.9, 0.9, 0.1]));
                    let mut mask = PixelMask::new(w, h);
                    for y in 0..h {
                        for x in 0..w {
                            let gx = i64::from(x) - pattern.pan.0;
                            let gy = i64::from(y) - pattern.pan.1;
                            if gx >= world[0] && gx < world[2] && gy >= world[1] && gy < world[3] {
                                mask.insert(x, y);
                            }
                        }
                    }
                    tracer = synth(w, h, &pattern);
                    r.invalidate(&tracer, &mask);
                }
                _ => {
                    let dx = rng.range_i64(-12, 12);
                    let dy = rng.range_i64(-12, 12);
                    pattern.pan = (pattern.pan.0 + dx, pattern.pan.1 + dy);
                    tracer = synth(w, h, &pattern);
                    r.translate(dx, dy, &tracer);
                }
            }
        }
        let budget = [Budget::Rays(1), Budget::Rays(7), Budget::Rays(1000)][case % 3];
        converge(&mut r, &tracer, budget);
        assert_exact(
            &r,
            &tracer,
            &format!("case {case}: {w}x{h} {options:?} edits {history:?}"),
        );
    }
}

// ---------------------------------------------------------------------------------------
// The measurement behind `sfpview bench refine`.

#[test]
fn measured_interactions_converge_exactly_and_the_accelerated_ones_trace_less() {
    use sfpview::refine::Redraw;
    use sfpview::refine::measure::{CSV_HEADER, Mode, run_interaction};
    let (w, h) = (60, 45);
    let before = Synth::new(w, h, Pattern::default());
    let moved = Synth::new(
        w,
        h,
        Pattern {
            pan: (20, 0),
            ..Pattern::default()
        },
    );
    let probe = Synth::new(
        w,
        h,
        Pattern {
            overlays: vec![([40, 30, 44, 34], [1.0, 1.0, 0.0])],
            ..Pattern::default()
        },
    );
    let mask = PixelMask::from_rects(
        w,
        h,
        &[Rect {
            x: 40,
            y: 30,
            width: 4,
            height: 4,
        }],
    );
    let cases: [(&str, &Synth, Redraw, u64); 2] = [
        (
            "translation",
            &moved,
            Redraw::Translate {
                dx_px: 20,
                dy_px: 0,
            },
            uncovered(w, h, 20, 0),
        ),
        ("probe", &probe, Redraw::Invalidate(mask), 16),
    ];
    for (name, after, redraw, accelerated_rays) in cases {
        let mut csv = String::from(CSV_HEADER);
        csv.push('\n');
        for mode in [Mode::Scratch, Mode::Accelerated] {
            let run = run_interaction(
                &before,
                after,
                &redraw,
                mode,
                fixed(8, true),
                Budget::Rays(50),
            )
            .unwrap();
            assert!(run.exact, "{name} {mode:?}");
            let last = run.rows.last().unwrap();
            assert_eq!(last.error_pct, 0.0, "{name} {mode:?}");
            let expected = match mode {
                Mode::Scratch => u64::from(w * h),
                Mode::Accelerated => accelerated_rays,
            };
            assert_eq!(last.rays, expected, "{name} {mode:?}");
            assert!(
                run.rows
                    .windows(2)
                    .all(|p| p[0].rays <= p[1].rays && p[0].step < p[1].step)
            );
            csv.push_str(&run.csv_rows(name));
        }
        let lines: Vec<&str> = csv.lines().collect();
        assert!(
            lines[1].starts_with(&format!("{name},scratch,0,")),
            "{}",
            lines[1]
        );
        assert!(lines.iter().all(|l| l.split(',').count() == 6));
    }
}

// ---------------------------------------------------------------------------------------
// Fewer tracer calls, same work (the accelerated paths' speed).

fn calls(tracer: &Synth) -> u64 {
    tracer.calls.load(Ordering::Relaxed)
}

#[test]
fn stored_variations_do_not_depend_on_the_budget() {
    // With one ray per call every pixel is assigned on its own; with no limit the last
    // iteration's passes share batches. The refresh surfaces (the variations kept with the
    // traced pixels, which order the work after the next edit) must agree.
    for blur in [true, false] {
        let new = Synth::new(
            47,
            33,
            Pattern {
                gain: 1.2,
                ..Pattern::default()
            },
        );
        let mut surfaces = Vec::new();
        for budget in [Budget::Rays(1), Budget::Rays(u64::MAX)] {
            let old = Synth::new(47, 33, Pattern::default());
            let mut r = Refiner::with_options(&old, fixed(8, blur)).unwrap();
            converge(&mut r, &old, budget);
            let scratch = r.surface().refresh.clone();
            r.recolour(&new);
            converge(&mut r, &new, budget);
            assert_exact(&r, &new, &format!("blur={blur} {budget:?}"));
            surfaces.push((scratch, r.surface().refresh.clone()));
        }
        assert!(
            surfaces[0] == surfaces[1],
            "blur={blur}: refresh values depend on the budget"
        );
    }
}

#[test]
fn the_last_iteration_traces_every_pass_in_one_call() {
    let tracer = Synth::new(45, 31, Pattern::default());
    let options = RefinerOptions {
        spacing_px: 8,
        // a = 1, then −1.
        schedule: Schedule::Fixed { a0: 1, da: 2 },
        blur_prevention: true,
        sweep_after_first: false,
    };
    let mut r = Refiner::with_options(&tracer, options).unwrap();
    while r.step(&tracer, Budget::Rays(1)).iteration == 0 {}
    assert_eq!(r.step(&tracer, Budget::Rays(0)).threshold, -1);
    let (before_calls, before_rays) = (calls(&tracer), tracer.rays());
    assert!(!r.is_done(), "the pattern should leave pixels for a = −1");
    let p = r.step(&tracer, Budget::Rays(u64::MAX));
    assert!(p.done);
    // One flush for every pass left: traced in parts when it is large (each part stored
    // while the next is traced).
    let parts = if p.rays as usize > PIPELINE_MIN_RAYS {
        (p.rays as usize).div_ceil(
            (p.rays as usize)
                .div_ceil(PIPELINE_PARTS)
                .max(PIPELINE_MIN_RAYS),
        )
    } else {
        1
    };
    assert_eq!(
        calls(&tracer) - before_calls,
        parts as u64,
        "one flush for every pass left ({} rays)",
        p.rays
    );
    assert_eq!(tracer.rays() - before_rays, p.rays);
    assert_exact(&r, &tracer, "a = −1");
    assert_eq!(tracer.rays(), 45 * 31, "each pixel once");
}

#[test]
fn the_last_iteration_traces_what_is_left_tile_by_tile() {
    // 100 × 70: several tiles each way, the last ones cut by the image's edges.
    let (w, h) = (100, 70);
    let tracer = Synth::new(w, h, Pattern::default());
    let options = RefinerOptions {
        spacing_px: 8,
        // a = 120 (most pixels interpolated), then −1.
        schedule: Schedule::Fixed { a0: 120, da: 128 },
        blur_prevention: true,
        sweep_after_first: false,
    };
    let mut r = Refiner::with_options(&tracer, options).unwrap();
    while r.step(&tracer, Budget::Rays(1)).iteration == 0 {}
    assert_eq!(r.step(&tracer, Budget::Rays(0)).threshold, -1);
    let start = tracer
        .log
        .lock()
        .unwrap_or_else(PoisonError::into_inner)
        .len();
    converge(&mut r, &tracer, Budget::Rays(7));
    assert_exact(&r, &tracer, "a = −1");
    assert_eq!(tracer.rays(), u64::from(w * h), "each pixel once");
    // The pixels left, in the order traced: tile after tile (row-major over the region they
    // span), never back to a tile done.
    let log = tracer.log.lock().unwrap_or_else(PoisonError::into_inner)[start..].to_vec();
    assert!(log.len() > 1000, "{} pixels left", log.len());
    let x0 = log.iter().map(|p| p.0).min().unwrap();
    let y0 = log.iter().map(|p| p.1).min().unwrap();
    let tile = |&(x, y): &(u32, u32)| ((y - y0) / TILE_PX, (x - x0) / TILE_PX);
    let tiles: Vec<_> = log.iter().map(tile).collect();
    assert!(tiles.windows(2).all(|t| t[0] <= t[1]), "tiles out of order");
    assert!(tiles.last().unwrap() > &(1, 1), "several tiles each way");
}

/// `fixed(8, true)` with the sweep after the first response on or off.
fn swept(sweep: bool) -> RefinerOptions {
    RefinerOptions {
        sweep_after_first: sweep,
        ..fixed(8, true)
    }
}

/// The `(iteration, threshold)` the steps went through, in order, each once.
fn thresholds(steps: &[StepProgress]) -> Vec<(u32, i16)> {
    let mut seen: Vec<(u32, i16)> = steps.iter().map(|p| (p.iteration, p.threshold)).collect();
    seen.dedup();
    seen
}

#[test]
fn with_the_sweep_the_iteration_after_the_first_response_is_the_last() {
    // a₀ = 24, Δa = 8: without the sweep the iterations run at 24, 16, 8, 0, then −1; with it
    // the one after the first response traces every pixel left, tile by tile, and the image
    // is the same.
    let (w, h) = (100, 70);
    let mut seen = Vec::new();
    for sweep in [false, true] {
        let tracer = Synth::new(w, h, Pattern::default());
        let mut r = Refiner::with_options(&tracer, swept(sweep)).unwrap();
        let steps = converge(&mut r, &tracer, Budget::Rays(50));
        assert_exact(&r, &tracer, &format!("sweep={sweep}"));
        assert_eq!(tracer.rays(), u64::from(w * h), "each pixel once");
        seen.push(thresholds(&steps));
    }
    assert_eq!(seen[0], [(0, 24), (1, 16), (2, 8), (3, 0), (4, -1)]);
    assert_eq!(seen[1], [(0, 24), (1, -1)]);
    // An edit starts again from a₀, and sweeps again after its first response.
    let tracer = Synth::new(w, h, Pattern::default());
    let mut r = Refiner::with_options(&tracer, swept(true)).unwrap();
    converge(&mut r, &tracer, Budget::Rays(50));
    let turned = Synth::new(
        w,
        h,
        Pattern {
            pan: (5, 2),
            ..Pattern::default()
        },
    );
    r.restart(&turned);
    let steps = converge(&mut r, &turned, Budget::Rays(50));
    assert_exact(&r, &turned, "after the edit");
    assert_eq!(thresholds(&steps), [(0, 24), (1, -1)]);
}

#[test]
fn a_first_response_before_the_sweep_leaves_the_finest_passes_to_it() {
    let (w, h) = (100, 70);
    for sweep in [false, true] {
        let tracer = Synth::new(w, h, Pattern::default());
        let mut r = Refiner::with_options(&tracer, swept(sweep)).unwrap();
        while r.step(&tracer, Budget::Rays(1)).iteration == 0 {}
        // Spacing 8: passes 0..=6, the last four of half-spacings 2 and 1 (two halvings).
        let geometry = r.geometry();
        let first_swept = geometry.pass_count() - 2 * sfpview::refine::refiner::SWEPT_HALVINGS;
        assert_eq!(first_swept, 3);
        let finest = tracer
            .take_log()
            .iter()
            .filter(|&&(x, y)| geometry.pass_of(x, y) >= first_swept)
            .count();
        if sweep {
            assert_eq!(
                finest, 0,
                "the first response traced a pixel of the finest passes"
            );
        } else {
            assert!(finest > 0, "the pattern should have finest pixels to trace");
        }
        converge(&mut r, &tracer, Budget::Rays(50));
        assert_exact(&r, &tracer, &format!("sweep={sweep}"));
        assert_eq!(
            tracer.rays(),
            u64::from(w * h),
            "each pixel once (sweep={sweep})"
        );
    }
}

#[test]
fn the_picture_is_whole_once_an_iteration_has_visited_every_pixel() {
    let tracer = Synth::new(40, 30, Pattern::default());
    let mut r = Refiner::with_options(&tracer, fixed(8, true)).unwrap();
    assert!(
        !r.has_whole_picture(),
        "a new refiner shows nothing of its view"
    );
    loop {
        let p = r.step(&tracer, Budget::Rays(5));
        assert_eq!(r.has_whole_picture(), p.iteration > 0 || p.done, "{p:?}");
        if p.iteration > 0 || p.done {
            break;
        }
    }
    r.recolour(&tracer);
    assert!(r.has_whole_picture(), "a recolour keeps the picture");
    r.translate(3, 0, &tracer);
    assert!(!r.has_whole_picture(), "a translation uncovers pixels");
    converge(&mut r, &tracer, Budget::Rays(u64::MAX));
    assert!(r.has_whole_picture());
    r.restart(&tracer);
    assert!(!r.has_whole_picture(), "a restart shows the old view");
}

#[test]
fn a_retrace_traces_every_pixel_in_one_iteration_and_tunes_nothing() {
    // Each ray costs 1 µs of the injected clock: the whole view takes 3.6 ms, well under
    // the 40 ms target, so an iteration that tuned the schedule would lower a₀.
    let (w, h) = (60, 60);
    let (clock, dynamic) = manual_clock();
    let per_ray = Duration::from_micros(1);
    let old = Synth::new(w, h, Pattern::default()).charging(&clock, per_ray);
    let new = Synth::new(
        w,
        h,
        Pattern {
            gain: 1.2,
            ..Pattern::default()
        },
    )
    .charging(&clock, per_ray);
    let options = RefinerOptions {
        schedule: Schedule::Timed {
            a0: 24,
            da: 8,
            target: Duration::from_millis(40),
        },
        ..fixed(8, true)
    };
    let mut r = Refiner::with_clock(&old, options, dynamic).unwrap();
    converge(&mut r, &old, Budget::Rays(u64::MAX));
    let tuned = r.a0_da();
    r.retrace(&new);
    let first = r.step(&new, Budget::Micros(500));
    assert_eq!((first.iteration, first.threshold), (0, -1), "{first:?}");
    converge(&mut r, &new, Budget::Micros(500));
    assert_exact(&r, &new, "retrace");
    assert_eq!(new.rays(), u64::from(w * h), "each pixel once");
    assert_eq!(r.a0_da(), tuned, "the schedule was tuned");
}

#[test]
fn a_timed_schedule_answers_a_cheap_invalidation_exactly_in_one_call() {
    let (w, h) = (50, 36);
    // Every ray costs 1 µs of the injected clock: the 30 marked pixels take 30 µs.
    let (clock, dynamic) = manual_clock();
    let per_ray = Duration::from_micros(1);
    let a = Synth::new(w, h, Pattern::default()).charging(&clock, per_ray);
    let b = Synth::new(
        w,
        h,
        Pattern {
            overlays: vec![([30, 20, 35, 26], [1.0, 0.0, 1.0])],
            ..Pattern::default()
        },
    )
    .charging(&clock, per_ray);
    let rect = Rect {
        x: 30,
        y: 20,
        width: 5,
        height: 6,
    };
    let mask = PixelMask::from_rects(w, h, &[rect]);
    for (target_us, one_call) in [(30, true), (29, false)] {
        let target = Duration::from_micros(target_us);
        let mut r = Refiner::with_clock(&a, timed(target), Arc::clone(&dynamic)).unwrap();
        converge(&mut r, &a, Budget::Rays(u64::MAX));
        r.invalidate(&b, &mask);
        let calls_before = calls(&b);
        let p = r.step(&b, Budget::Rays(u64::MAX));
        let what = format!("target {target:?}");
        if one_call {
            // Tracing the 30 marked pixels fits the target: a = −1 from the first response.
            // (1 µs less, and the same edit is refined in iterations, below.)
            assert!(p.done && p.threshold == -1, "{what}: {p:?}");
            assert_eq!(calls(&b) - calls_before, 1, "{what}");
        } else {
            converge(&mut r, &b, Budget::Rays(u64::MAX));
            assert!(
                calls(&b) - calls_before > 1,
                "{what}: refined in iterations"
            );
        }
        assert_exact(&r, &b, &what);
        assert_eq!(b.rays(), rect.area() as u64, "{what}: only the mask");
        b.take_log();
        b.rays.store(0, Ordering::Relaxed);
    }
}

#[test]
fn translate_recomputes_the_interpolated_pixels_near_the_border_only() {
    let (w, h) = (41, 29);
    let tracer = Synth::new(w, h, Pattern::default());
    let mut r = Refiner::with_options(&tracer, fixed(8, true)).unwrap();
    // The first response: many pixels interpolated.
    while r.step(&tracer, Budget::Rays(5)).iteration == 0 {}
    let (dx, dy) = (3i64, -2i64);
    let before = r.surface().refresh.clone();
    let moved = Synth::new(
        w,
        h,
        Pattern {
            pan: (dx, dy),
            ..Pattern::default()
        },
    );
    r.translate(dx, dy, &moved);
    let margin = r.geometry().spacing_px() / 2;
    let mut recomputed = 0;
    for y in 0..h {
        for x in 0..w {
            let (sx, sy) = (i64::from(x) - dx, i64::from(y) - dy);
            if !(0..i64::from(w)).contains(&sx) || !(0..i64::from(h)).contains(&sy) {
                assert_eq!(r.surface().refresh[(y * w + x) as usize], Refresh::Empty);
                continue;
            }
            let old = before[(sy as u32 * w + sx as u32) as usize];
            let near = x < margin || y < margin || x >= w - margin || y >= h - margin;
            let want = match old {
                Refresh::Interpolated(_) if near => Refresh::Unknown,
                other => other,
            };
            recomputed += usize::from(want != old);
            assert_eq!(r.surface().refresh[(y * w + x) as usize], want, "({x},{y})");
        }
    }
    assert!(recomputed > 0, "some border pixels should be recomputed");
    converge(&mut r, &moved, Budget::Rays(17));
    assert_exact(&r, &moved, "translated");
}

/// A refiner on a `w × h` view (the raster of spacing 8, a fixed schedule) converged, then
/// restarted for a view of finer detail and stepped one ray at a time until `pass` begins:
/// the refiner, the new view's tracer and the last step's progress.
fn restarted_at_pass((w, h): (u32, u32), pass: u32) -> (Refiner, Synth, StepProgress) {
    let old = Synth::new(w, h, Pattern::default());
    let new = Synth::new(
        w,
        h,
        Pattern {
            freq: 0.3,
            ..Pattern::default()
        },
    );
    let mut r = Refiner::with_options(&old, fixed(8, true)).expect("a refiner of the view");
    converge(&mut r, &old, Budget::Rays(u64::MAX));
    r.restart(&new);
    let mut p = r.step(&new, Budget::Rays(1));
    while p.pass < pass {
        p = r.step(&new, Budget::Rays(1));
    }
    (r, new, p)
}

/// Steps `r` one ray at a time while its steps end in `pass` (`p` the last one's progress),
/// and returns the colour each pixel of no colour took during them, when it changed, and the
/// progress of the step that left the pass.
fn shown_during_pass(
    r: &mut Refiner,
    new: &Synth,
    mut p: StepProgress,
    pass: u32,
) -> (Vec<Option<[u8; 3]>>, StepProgress) {
    let before = r.display().to_vec();
    let mut during: Vec<Option<[u8; 3]>> = vec![None; before.len()];
    while p.pass == pass {
        for (i, (now, was)) in r.display().iter().zip(&before).enumerate() {
            if r.surface().refresh[i] == Refresh::Empty && now != was {
                during[i] = Some(*now);
            }
        }
        p = r.step(new, Budget::Rays(1));
    }
    (during, p)
}

/// The pixels of `r`'s surface with no colour of their own (what a preview fills): `(x, y)`
/// and the linear index, in row order.
fn pixels_of_no_colour(r: &Refiner) -> Vec<(u32, u32, usize)> {
    let (w, h) = r.size();
    let refresh = &r.surface().refresh;
    (0..h)
        .flat_map(|y| (0..w).map(move |x| (x, y, y as usize * w as usize + x as usize)))
        .filter(|&(_, _, i)| refresh[i] == Refresh::Empty)
        .collect()
}

/// The square lattice of `spacing` at offsets (0, 0) interpolated at `(x, y)` from the
/// corners with a colour (weights renormalised), as a preview shows it.
fn square_preview_at(r: &Refiner, spacing: u32, (x, y): (u32, u32)) -> [f32; 3] {
    let (w, h) = r.size();
    let (wu, refresh, linear) = (w as usize, &r.surface().refresh, r.linear());
    let span = |c: u32, n: u32| {
        let lo = c - c % spacing;
        if lo + spacing >= n {
            (lo, lo, 0.0)
        } else {
            (lo, lo + spacing, (c - lo) as f32 / spacing as f32)
        }
    };
    let ((x0, x1, fx), (y0, y1, fy)) = (span(x, w), span(y, h));
    let (mut sum, mut weight) = ([0.0f32; 3], 0.0f32);
    for (cx, cy, wt) in [
        (x0, y0, (1.0 - fx) * (1.0 - fy)),
        (x1, y0, fx * (1.0 - fy)),
        (x0, y1, (1.0 - fx) * fy),
        (x1, y1, fx * fy),
    ] {
        let c = cy as usize * wu + cx as usize;
        if wt > 0.0 && refresh[c] != Refresh::Empty {
            weight += wt;
            for (s, v) in sum.iter_mut().zip(linear[c]) {
                *s += wt * v;
            }
        }
    }
    sum.map(|s| s / weight)
}

#[test]
fn an_edge_pass_shows_its_finished_tiles_before_it_ends_and_as_its_end_does() {
    // 5 × 4 tiles. After a restart, step one ray at a time through the first edge pass
    // (pass 2 at spacing 8: the lattice of spacing 4) and watch the pixels of no colour.
    let (w, h) = (5 * TILE_PX, 4 * TILE_PX);
    let (mut r, new, p) = restarted_at_pass((w, h), 2);
    let (during, p) = shown_during_pass(&mut r, &new, p, 2);
    assert!(p.pass > 2 && p.iteration == 0, "{p:?}");
    // Shown before the pass ended: at least the three rows of tiles above the last one.
    let early = during.iter().flatten().count();
    assert!(
        early >= (w * 3 * TILE_PX) as usize / 2,
        "{early} pixels shown before the pass ended"
    );
    // Each shows the lattice of spacing 4 interpolated from all its corners (those with a
    // colour, weights renormalised), and showed it when it first changed: a preview comes
    // once, complete, not from a tile's corners before its neighbours were scanned.
    let mut checked = 0;
    for (x, y, i) in pixels_of_no_colour(&r) {
        let want = square_preview_at(&r, 4, (x, y)).map(display_u8);
        assert_eq!(r.display()[i], want, "pixel ({x}, {y})");
        if let Some(shown) = during[i] {
            assert_eq!(shown, want, "pixel ({x}, {y}) as first shown");
        }
        checked += 1;
    }
    assert!(checked > early / 2, "{checked} pixels of no colour checked");
    converge(&mut r, &new, Budget::Rays(64));
    assert_exact(&r, &new, "after the previews");
}

#[test]
fn a_centres_pass_shows_the_raster_with_its_traced_centres_before_it_ends_and_as_its_end_does() {
    // 5 × 4 tiles, the raster of spacing 8. After a restart, step one ray at a time through
    // the first centres pass (pass 1: the centres of the raster's squares) and watch the
    // pixels of no colour.
    let (w, h) = (5 * TILE_PX, 4 * TILE_PX);
    let (mut r, new, p) = restarted_at_pass((w, h), 1);
    let raster_preview = r.linear().to_vec();
    let (during, p) = shown_during_pass(&mut r, &new, p, 1);
    assert!(p.pass == 2 && p.iteration == 0, "{p:?}");
    let early = during.iter().flatten().count();
    assert!(early > 0, "nothing shown before the pass ended");
    // Each pixel of no colour in a square whose centre was traced shows the linear
    // interpolation of the triangle (two of the square's corners and its centre) it lies
    // in, from the points with a colour (weights renormalised), and showed it when it first
    // changed; in a square whose centre was interpolated it keeps the raster's preview.
    let (wu, refresh, linear) = (w as usize, &r.surface().refresh, r.linear());
    let mut checked = (0, 0);
    for (x, y, i) in pixels_of_no_colour(&r) {
        let (x0, y0) = (f64::from(x - x % 8), f64::from(y - y % 8));
        let centre = (x0 + 4.0, y0 + 4.0);
        let index = |(px, py): (f64, f64)| {
            (px < f64::from(w) && py < f64::from(h)).then(|| py as usize * wu + px as usize)
        };
        if !index(centre).is_some_and(|c| refresh[c].is_traced()) {
            assert_eq!(linear[i], raster_preview[i], "pixel ({x}, {y}) kept");
            checked.1 += 1;
            continue;
        }
        let corners = [
            (x0, y0),
            (x0 + 8.0, y0),
            (x0 + 8.0, y0 + 8.0),
            (x0, y0 + 8.0),
        ];
        // Barycentric weights of the pixel in each triangle (corner, next corner, centre):
        // the one where none is negative holds it.
        let (px, py) = (f64::from(x), f64::from(y));
        let triangle = (0..4)
            .map(|k| {
                let [a, b, c] = [corners[k], corners[(k + 1) % 4], centre];
                let area = (b.0 - a.0) * (c.1 - a.1) - (c.0 - a.0) * (b.1 - a.1);
                let wa = ((b.0 - px) * (c.1 - py) - (c.0 - px) * (b.1 - py)) / area;
                let wb = ((c.0 - px) * (a.1 - py) - (a.0 - px) * (c.1 - py)) / area;
                [(a, wa), (b, wb), (c, 1.0 - wa - wb)]
            })
            .find(|t| t.iter().all(|&(_, wt)| wt >= -1e-9))
            .unwrap();
        let (mut sum, mut weight) = ([0.0f64; 3], 0.0f64);
        for (point, wt) in triangle {
            if let Some(c) = index(point).filter(|&c| wt > 1e-9 && refresh[c] != Refresh::Empty) {
                weight += wt;
                for (s, v) in sum.iter_mut().zip(linear[c]) {
                    *s += wt * f64::from(v);
                }
            }
        }
        for (got, want) in linear[i].iter().zip(sum.map(|s| s / weight)) {
            assert!(
                (f64::from(*got) - want).abs() < 1e-5,
                "pixel ({x}, {y}): {got} against {want}"
            );
        }
        if let Some(shown) = during[i] {
            assert_eq!(shown, r.display()[i], "pixel ({x}, {y}) as first shown");
        }
        checked.0 += 1;
    }
    assert!(
        checked.0 > early / 2 && checked.1 > 0,
        "{checked:?} pixels checked"
    );
    converge(&mut r, &new, Budget::Rays(64));
    assert_exact(&r, &new, "after the previews");
}

#[test]
fn an_edge_pass_previews_its_lattice_after_a_centres_pass_that_traced_no_centre() {
    // A smooth picture (the disc and the line panned far away): no centre of the raster's
    // squares varies enough to be traced, so the centres pass's preview fills nothing; the
    // edge pass after it still shows the lattice of spacing 4 in the pixels of no colour.
    // Steps of 1 µs on a clock that ticks 1 µs a reading end after one deadline check's
    // visits, so the passes are seen in parts, as the window's timed steps see them.
    let (w, h) = (8 * TILE_PX, 6 * TILE_PX);
    let smooth = |freq| Pattern {
        pan: (-1000, -1000),
        freq,
        ..Pattern::default()
    };
    let old = Synth::new(w, h, smooth(0.03));
    let new = Synth::new(w, h, smooth(0.02));
    let clock: Arc<dyn Clock> = Arc::new(ManualClock::ticking(Duration::from_micros(1)));
    let mut r = Refiner::with_clock(&old, fixed(8, true), clock).unwrap();
    converge(&mut r, &old, Budget::Rays(u64::MAX));
    r.restart(&new);
    let mut p = r.step(&new, Budget::Micros(1));
    while p.pass < 3 {
        p = r.step(&new, Budget::Micros(1));
    }
    assert_eq!(p.iteration, 0, "{p:?}");
    let refresh = &r.surface().refresh;
    let traced_centres = (0..h)
        .flat_map(|y| (0..w).map(move |x| (x, y)))
        .filter(|&(x, y)| x % 8 == 4 && y % 8 == 4)
        .filter(|&(x, y)| refresh[(y * w + x) as usize].is_traced())
        .count();
    assert_eq!(
        traced_centres, 0,
        "the picture should be too smooth to trace a centre"
    );
    // Each pixel of no colour shows the lattice of spacing 4 interpolated from its corners.
    let linear = r.linear();
    let mut checked = 0;
    for (x, y, i) in pixels_of_no_colour(&r) {
        for (got, want) in linear[i].iter().zip(square_preview_at(&r, 4, (x, y))) {
            assert!(
                (got - want).abs() < 1e-6,
                "pixel ({x}, {y}): {got} against {want}"
            );
        }
        checked += 1;
    }
    assert!(checked > 0, "no pixel of no colour checked");
    converge(&mut r, &new, Budget::Rays(64));
    assert_exact(&r, &new, "after the previews");
}

#[test]
fn a_timed_step_ends_with_a_new_views_raster() {
    // Rays of 1 µs of the injected clock and steps of 6 ms: the raster's 4 096 rays leave
    // time in the first step after a turn, and that step ends with the raster all the same
    // (its preview is the whole new view). Steps with a ray budget go on.
    let us = Duration::from_micros(1);
    let (mut r, clock, view, turned) = turned_on_a_clock((512, 512), us, us);
    let budget = TURN_STEP;
    let before = clock.now();
    let p = r.step(&turned, budget);
    assert_eq!(
        (p.rays, p.pass),
        (4096, 1),
        "the raster, then the step's end"
    );
    assert!(clock.now().saturating_sub(before) < Duration::from_millis(5));
    converge(&mut r, &turned, budget);
    assert_exact(&r, &turned, "the turned view");
    // By rays: the step goes on past the raster.
    r.restart(&view);
    assert_eq!(r.step(&view, Budget::Rays(5000)).rays, 5000);
}

#[test]
fn a_timed_step_after_a_raster_of_one_full_batch_goes_on() {
    // At 1024² the raster is one full batch (16 384 rays), the size of the first batch after
    // a view whose rays cost 0.25 µs: the first step after a turn ends with it before its end
    // is seen, and the next step goes on into the next pass rather than end at once with no
    // ray traced.
    let (mut r, _, _, turned) = turned_on_a_clock(
        (1024, 1024),
        Duration::from_nanos(250),
        Duration::from_micros(1),
    );
    let budget = TURN_STEP;
    assert_eq!(r.step(&turned, budget).rays, 16_384, "the raster");
    let steps = converge(&mut r, &turned, budget);
    assert!(
        steps[0].rays > 0,
        "the step after the raster traced nothing"
    );
    assert_exact(&r, &turned, "the turned view");
}

#[test]
fn after_a_cheap_view_the_steps_of_a_dear_one_keep_near_their_budget() {
    // The old view's rays cost 1 µs of the injected clock, the new view's 10 µs. The new
    // raster is sized by the old cost (one step, as the first response is); after it, the
    // batches are sized by what the raster's 4 096 rays cost, so no step runs far past its
    // 6 ms (at a fixed weight of 1/4 a batch the second step took 18 ms).
    let (mut r, clock, _, dear) = turned_on_a_clock(
        (512, 512),
        Duration::from_micros(1),
        Duration::from_micros(10),
    );
    let budget = TURN_STEP;
    let mut steps = 0;
    loop {
        let before = clock.now();
        let p = r.step(&dear, budget);
        let took = clock.now().saturating_sub(before);
        if steps > 0 {
            assert!(
                took <= Duration::from_micros(9_600),
                "step {steps}: {took:?} for {} rays",
                p.rays
            );
        }
        steps += 1;
        if p.done {
            break;
        }
    }
    assert_exact(&r, &dear, "the dear view");
}
