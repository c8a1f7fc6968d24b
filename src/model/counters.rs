//! Work counters, so tests and benches can see what the renderer did (issue 3: "model no
//! more than the scene needs").

use std::sync::atomic::{AtomicU64, Ordering};

/// Counts of the renderer's units of work. Shared by all threads; relaxed atomics.
#[derive(Debug, Default)]
pub struct Counters {
    /// Light fields computed (a re-illumination of one field counts once).
    pub light_fields_built: AtomicU64,
    /// Light rays traced (template rays, or back-sampling rays, one per light-field point).
    pub light_rays: AtomicU64,
    /// View rays traced (one per rendered pixel that meets the box or the table).
    pub view_rays: AtomicU64,
    /// Density samples taken along light and view rays.
    pub samples: AtomicU64,
}

/// A plain copy of the counters at one moment.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct CounterSnapshot {
    pub light_fields_built: u64,
    pub light_rays: u64,
    pub view_rays: u64,
    pub samples: u64,
}

impl Counters {
    /// Read all counters.
    pub fn snapshot(&self) -> CounterSnapshot {
        CounterSnapshot {
            light_fields_built: self.light_fields_built.load(Ordering::Relaxed),
            light_rays: self.light_rays.load(Ordering::Relaxed),
            view_rays: self.view_rays.load(Ordering::Relaxed),
            samples: self.samples.load(Ordering::Relaxed),
        }
    }

    /// Add `n` to a counter.
    #[inline]
    pub fn add(counter: &AtomicU64, n: u64) {
        counter.fetch_add(n, Ordering::Relaxed);
    }
}

impl std::ops::Sub for CounterSnapshot {
    type Output = Self;

    fn sub(self, rhs: Self) -> Self {
        Self {
            light_fields_built: self.light_fields_built - rhs.light_fields_built,
            light_rays: self.light_rays - rhs.light_rays,
            view_rays: self.view_rays - rhs.view_rays,
            samples: self.samples - rhs.samples,
        }
    }
}
