//! The σ^ex block means a reduced light lattice was last lit from, kept with the density grid
//! they were read from.
//!
//! A light edit on a large stack is lit coarse first (`render::light::coarse_first`), and
//! the coarse lattice's template rays read σ^ex as block means over every voxel
//! (`illumination::lattice::LatticeSigma`): for P3 (134 M voxels, three channels) nearly all
//! of the time its coarse light took, though σ^ex depends only on the densities and the
//! absorption, not on the light's direction. Kept here, the next light edit on the same grid
//! with the same absorption reads them again instead: P3's light edit was planned (its
//! coarse light lit) in 4–9 ms instead of 196 ms.

use super::Coeffs;
use std::sync::{Arc, Mutex, PoisonError};

/// Means are kept for lattices of at least this reduction `R` (each mean over up to `R³` =
/// 512 voxels): they then take at most 1/512 of the stack's voxels — P3's coarse light
/// (R = 8) 3 MB beside its 805 MB — and reading every voxel to make them is what a light
/// edit waits for. A finer lattice's would cost more memory than they save time: P2's
/// coarse light (R = 4) would keep 2 MB beside 67 MB (its peak memory has 3 MB to spare)
/// for 23 ms of a 35 ms answer.
pub const KEEP_MIN_REDUCE: u32 = 8;

/// The block means last made on a grid, with what they were made of. A clone of the grid is
/// made to be changed (rewindowed, a probe moved), so a clone of this starts empty.
#[derive(Debug, Default)]
pub struct SigmaMeans(Mutex<Option<Entry>>);

#[derive(Debug)]
struct Entry {
    reduce: u32,
    fields: usize,
    ex: Vec<f64>,
    values: Arc<Vec<f32>>,
}

impl Clone for SigmaMeans {
    fn clone(&self) -> Self {
        Self::default()
    }
}

impl SigmaMeans {
    /// The block means of reduction `reduce` for `coeffs`' absorption: those kept when they
    /// were made for the same, else `make`'s, which are then kept instead when `reduce` is at
    /// least [`KEEP_MIN_REDUCE`] (one set at a time: a coarse light has one lattice).
    pub fn get_or_make(
        &self,
        reduce: u32,
        coeffs: &Coeffs,
        make: impl FnOnce() -> Vec<f32>,
    ) -> Arc<Vec<f32>> {
        if let Some(values) = self.get(reduce, coeffs) {
            return values;
        }
        // Made without the lock held: making them runs on rayon's pool.
        let values = Arc::new(make());
        if reduce < KEEP_MIN_REDUCE {
            return values;
        }
        *self.0.lock().unwrap_or_else(PoisonError::into_inner) = Some(Entry {
            reduce,
            fields: coeffs.fields,
            ex: coeffs.ex.clone(),
            values: Arc::clone(&values),
        });
        values
    }

    /// The reduction of the means kept, if any.
    pub fn kept_reduce(&self) -> Option<u32> {
        let slot = self.0.lock().unwrap_or_else(PoisonError::into_inner);
        slot.as_ref().map(|e| e.reduce)
    }

    /// The means kept for `reduce` and `coeffs`' absorption, if any.
    fn get(&self, reduce: u32, coeffs: &Coeffs) -> Option<Arc<Vec<f32>>> {
        let slot = self.0.lock().unwrap_or_else(PoisonError::into_inner);
        slot.as_ref()
            .filter(|e| e.reduce == reduce && e.fields == coeffs.fields && e.ex == coeffs.ex)
            .map(|e| Arc::clone(&e.values))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn coeffs(ex: Vec<f64>) -> Coeffs {
        Coeffs {
            fields: 1,
            groups: 1,
            em: vec![0.0; ex.len()],
            emit: vec![None; ex.len()],
            ex,
            visible_fields: Vec::new(),
            emitting_groups: Vec::new(),
            mean_group: None,
        }
    }

    #[test]
    fn means_are_made_once_for_the_same_reduction_and_absorption() {
        let cache = SigmaMeans::default();
        let mut made = 0;
        let mut get = |reduce, c: &Coeffs| {
            cache.get_or_make(reduce, c, || {
                made += 1;
                vec![made as f32]
            })
        };
        let a = coeffs(vec![0.5]);
        assert_eq!(*get(16, &a), vec![1.0]);
        assert_eq!(*get(16, &a), vec![1.0], "kept");
        assert_eq!(*get(8, &a), vec![2.0], "another reduction");
        assert_eq!(
            *get(8, &coeffs(vec![0.25])),
            vec![3.0],
            "another absorption"
        );
        assert_eq!(*get(8, &coeffs(vec![0.25])), vec![3.0]);
        assert_eq!(made, 3);
        assert!(
            cache.clone().get(8, &coeffs(vec![0.25])).is_none(),
            "a clone starts empty"
        );
        // A finer lattice's are not kept: made again each time, and what was kept stays.
        let a = coeffs(vec![0.5]);
        let fine = KEEP_MIN_REDUCE - 1;
        assert_eq!(*cache.get_or_make(fine, &a, || vec![7.0]), vec![7.0]);
        assert!(cache.get(fine, &a).is_none());
        assert_eq!(cache.kept_reduce(), Some(8));
    }
}
