//! The control loop: the threshold `a` of each refinement iteration, and how `a₀` and `Δa` are
//! tuned from measured times.
//!
//! Iteration 0 after an edit uses `a = a₀` (the first response); each later iteration lowers
//! `a` by `Δa`; once `a` would fall below zero the last iteration uses `a = −1`, where every
//! variation `v ≥ 0` exceeds the threshold, so every pixel left is traced.
//!
//! **Tuning rule** ([`Schedule::Timed`]): the active time of an iteration (the time spent inside
//! `step`, not the pauses between calls) is scaled to the whole view — multiplied by
//! `view pixels / pixels of the work region` — and compared with the target:
//! * after the first response, when it took more than 5/4 of the target `a₀` rises by
//!   `max(1, a₀/4)` (fewer rays next time), up to [`A0_TUNED_MAX`], when it took less than
//!   4/5 of it `a₀` falls by as much; `a₀` stays in `1..=254`. The new `a₀` applies from the
//!   next edit on.
//! * after each later iteration, `Δa` falls by `max(1, Δa/4)` when the iteration was slower
//!   than 5/4 of the target and rises by as much when faster than 4/5; `Δa` stays in `1..=128`
//!   and applies from the next iteration on.
//! * whenever tracing every pixel left is expected to take no longer than the target (see
//!   [`Control::finish_if_within`]), the current iteration becomes the last (`a = −1`).
//!   The refiner also makes the iteration after the first response the last under any
//!   schedule unless told not to ([`super::RefinerOptions::sweep_after_first`]): `Δa` then
//!   never applies.
//! * an iteration that ran, even in part, in a step without a time budget (a ray budget:
//!   a test, a bench converging a view before timing an edit, a full render) tunes nothing:
//!   its time is not paced by a frame, and it would leave the next edit a schedule tuned by
//!   whatever the machine's load was then.
//!
//! The threshold only decides the order of work; the converged image never depends on it.

use std::time::Duration;

/// The highest `a₀`: below the variation of pixels without known neighbours (255), so that
/// those are always traced in the first response.
pub const A0_MAX: u8 = 254;

/// The highest `a₀` a slow first response raises it to (a start above it is kept). The
/// first response cannot take less than the raster and the scan of every pixel, so on a
/// large view it stays slow whatever `a₀`, and `a₀` would rise to [`A0_MAX`]: then only the
/// raster is traced and the rest interpolated across every edge. On a 512×512×64×2 stack
/// at 768², sixteen successive 10° turns: with `a₀` free it reached 254 by the eleventh, and
/// a first image within 1.5 % of the exact one took 150–290 ms instead of 20–80; with this
/// bound the turns were as usable as with `a₀` held at 30.
pub const A0_TUNED_MAX: u8 = 64;

/// The largest `Δa`.
pub const DA_MAX: u8 = 128;

/// How the thresholds are chosen.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Schedule {
    /// Fixed `a₀` and `Δa`: the same sequence of work on every run (tests, benches).
    Fixed { a0: u8, da: u8 },
    /// Start from `a0`, `da` and tune both so each iteration takes about `target` of active
    /// time (see the module docs for the rule).
    Timed { a0: u8, da: u8, target: Duration },
}

impl Default for Schedule {
    fn default() -> Self {
        Self::Timed {
            a0: 24,
            da: 8,
            target: Duration::from_millis(40),
        }
    }
}

/// The running state of the control loop.
#[derive(Clone, Debug)]
pub struct Control {
    schedule: Schedule,
    a0: u8,
    da: u8,
    iteration: u32,
    threshold: i16,
    elapsed: Duration,
    /// True when the current iteration tunes nothing: part of it ran without a time budget,
    /// or it was made the last at once ([`Control::finish_now`]).
    unpaced: bool,
}

impl Control {
    /// A control loop at the start of the first iteration.
    pub fn new(schedule: Schedule) -> Self {
        let (a0, da) = match schedule {
            Schedule::Fixed { a0, da } | Schedule::Timed { a0, da, .. } => {
                (a0.clamp(1, A0_MAX), da.clamp(1, DA_MAX))
            }
        };
        Self {
            schedule,
            a0,
            da,
            iteration: 0,
            threshold: i16::from(a0),
            elapsed: Duration::ZERO,
            unpaced: false,
        }
    }

    /// Start again from iteration 0 with `a = a₀` (after an edit).
    pub fn restart(&mut self) {
        self.iteration = 0;
        self.threshold = i16::from(self.a0);
        self.elapsed = Duration::ZERO;
        self.unpaced = false;
    }

    /// The threshold `a` of the current iteration: a pixel whose variation `v > a` is traced.
    pub fn threshold(&self) -> i16 {
        self.threshold
    }

    /// The current iteration, 0 for the first response after an edit.
    pub fn iteration(&self) -> u32 {
        self.iteration
    }

    /// `(a₀, Δa)` as tuned so far.
    pub fn a0_da(&self) -> (u8, u8) {
        (self.a0, self.da)
    }

    /// Adds active time spent in the current iteration, in a step with a time budget
    /// (`paced`) or without one (then the iteration tunes nothing).
    pub fn add_time(&mut self, dt: Duration, paced: bool) {
        self.elapsed += dt;
        self.unpaced |= !paced;
    }

    /// Ends the current iteration: tunes `a₀` or `Δa` from its time (scaled by
    /// `view_px / work_px`) unless part of it ran without a time budget, and lowers the
    /// threshold.
    pub fn end_iteration(&mut self, view_px: usize, work_px: usize) {
        if let Schedule::Timed { target, .. } = self.schedule
            && !self.unpaced
        {
            let scale = view_px.max(1) as f64 / work_px.max(1) as f64;
            let spent = self.elapsed.as_secs_f64() * scale;
            let target = target.as_secs_f64();
            let slow = spent > target * 1.25;
            let fast = spent < target * 0.8;
            if self.iteration == 0 {
                let step = (self.a0 / 4).max(1);
                if slow {
                    self.a0 = self.a0.max(self.a0.saturating_add(step).min(A0_TUNED_MAX));
                } else if fast {
                    self.a0 = self.a0.saturating_sub(step).max(1);
                }
            } else {
                let step = (self.da / 4).max(1);
                if slow {
                    self.da = self.da.saturating_sub(step).max(1);
                } else if fast {
                    self.da = self.da.saturating_add(step).min(DA_MAX);
                }
            }
        }
        let next = self.threshold - i16::from(self.da);
        self.threshold = if next < 0 { -1 } else { next };
        self.iteration += 1;
        self.elapsed = Duration::ZERO;
        self.unpaced = false;
    }
}

impl Control {
    /// Makes the current iteration the last one (`a = −1`: every pixel left is traced) under
    /// any schedule, tuning nothing by its time: the caller knows that no pixel needs to be
    /// found first (an image already close to the answer is being made exact).
    pub fn finish_now(&mut self) {
        self.threshold = -1;
        self.unpaced = true;
    }

    /// Under [`Schedule::Timed`], makes the current iteration the last one (`a = −1`: every
    /// pixel left is traced) when `estimate`, the expected time to trace every pixel left,
    /// is within the target: a threshold would only split that work into more, smaller
    /// iterations. A fixed schedule is never changed.
    pub fn finish_if_within(&mut self, estimate: Duration) {
        if let Schedule::Timed { target, .. } = self.schedule
            && estimate <= target
        {
            self.threshold = -1;
        }
    }

    /// Skips the iterations that would do nothing: while `a ≥ max_variation` (no pixel left
    /// has a larger variation) `a` falls by `Δa` as if those iterations had run, untuned.
    pub fn skip_idle(&mut self, max_variation: u8) {
        while self.threshold >= 0 && self.threshold >= i16::from(max_variation) {
            let next = self.threshold - i16::from(self.da);
            self.threshold = if next < 0 { -1 } else { next };
            self.iteration += 1;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn fixed_schedule_lowers_a_by_da_down_to_minus_one() {
        let mut c = Control::new(Schedule::Fixed { a0: 20, da: 8 });
        let mut seen = vec![c.threshold()];
        for _ in 0..4 {
            c.end_iteration(100, 100);
            seen.push(c.threshold());
        }
        assert_eq!(seen, vec![20, 12, 4, -1, -1]);
        c.restart();
        assert_eq!((c.threshold(), c.iteration()), (20, 0));
        // Nothing left above 5: the iterations at 20 and 12 are skipped, 4 < 5 runs.
        c.skip_idle(5);
        assert_eq!((c.threshold(), c.iteration()), (4, 2));
        c.skip_idle(0);
        assert_eq!((c.threshold(), c.iteration()), (-1, 3));
    }

    #[test]
    fn a_timed_schedule_finishes_at_once_when_the_rest_fits_the_target() {
        let target = Duration::from_millis(10);
        let mut c = Control::new(Schedule::Timed {
            a0: 16,
            da: 8,
            target,
        });
        c.finish_if_within(Duration::from_millis(11));
        assert_eq!(c.threshold(), 16);
        c.finish_if_within(target);
        assert_eq!((c.threshold(), c.iteration()), (-1, 0));
        let mut f = Control::new(Schedule::Fixed { a0: 16, da: 8 });
        f.finish_if_within(Duration::ZERO);
        assert_eq!(f.threshold(), 16, "a fixed schedule is never shortened");
    }

    #[test]
    fn timed_schedule_raises_a0_when_slow_and_da_when_fast() {
        let target = Duration::from_millis(10);
        let mut c = Control::new(Schedule::Timed {
            a0: 16,
            da: 8,
            target,
        });
        // First response 4× too slow on a quarter of the view: 16× too slow.
        c.add_time(Duration::from_millis(10), true);
        c.end_iteration(400, 100);
        assert_eq!(c.a0_da(), (20, 8));
        // A later iteration far too fast: Δa grows.
        c.add_time(Duration::from_micros(10), true);
        c.end_iteration(400, 400);
        assert_eq!(c.a0_da(), (20, 10));
        // Within the band: nothing changes.
        c.add_time(Duration::from_millis(10), true);
        c.end_iteration(400, 400);
        assert_eq!(c.a0_da(), (20, 10));
        c.restart();
        assert_eq!(c.threshold(), 20);
        // A fast first response lowers a₀, never below 1.
        let mut c = Control::new(Schedule::Timed {
            a0: 1,
            da: 1,
            target,
        });
        c.end_iteration(1, 1);
        assert_eq!(c.a0_da(), (1, 1));
    }

    #[test]
    fn a_slow_first_response_raises_a0_no_higher_than_the_bound() {
        let target = Duration::from_millis(10);
        let slow = |c: &mut Control| {
            c.add_time(Duration::from_secs(1), true);
            c.end_iteration(100, 100);
            c.restart();
        };
        let mut c = Control::new(Schedule::Timed {
            a0: 24,
            da: 8,
            target,
        });
        let mut seen = vec![c.a0_da().0];
        for _ in 0..8 {
            slow(&mut c);
            seen.push(c.a0_da().0);
        }
        assert_eq!(seen, vec![24, 30, 37, 46, 57, 64, 64, 64, 64]);
        // A start above the bound is kept, not lowered by a slow response.
        let mut high = Control::new(Schedule::Timed {
            a0: 100,
            da: 8,
            target,
        });
        slow(&mut high);
        assert_eq!(high.a0_da().0, 100);
    }

    #[test]
    fn an_iteration_run_partly_without_a_time_budget_tunes_nothing() {
        let target = Duration::from_millis(10);
        let mut c = Control::new(Schedule::Timed {
            a0: 16,
            da: 8,
            target,
        });
        // A slow first response, half of it in a step with a ray budget: a₀ stays.
        c.add_time(Duration::from_millis(20), true);
        c.add_time(Duration::from_millis(20), false);
        c.end_iteration(100, 100);
        assert_eq!(c.a0_da(), (16, 8));
        // The next iteration, wholly paced and far too fast, tunes Δa again.
        c.add_time(Duration::from_micros(10), true);
        c.end_iteration(100, 100);
        assert_eq!(c.a0_da(), (16, 10));
        // After an edit the first response is paced again: slow, a₀ rises.
        c.add_time(Duration::from_millis(5), false);
        c.restart();
        c.add_time(Duration::from_millis(20), true);
        c.end_iteration(100, 100);
        assert_eq!(c.a0_da(), (20, 10));
    }
}
