//! Boxes of indices `[lo, hi)`: of voxels (the probe's block, the voxels a probe move changed)
//! or of lattice points (a light field's changed points, a light frame's canonical boxes).

/// A box of indices `lo ≤ (i, j, k) < hi` per axis.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub struct IndexBox {
    /// First index per axis (inclusive).
    pub lo: [usize; 3],
    /// One past the last index per axis (exclusive).
    pub hi: [usize; 3],
}

impl IndexBox {
    /// The box `[lo, hi)`.
    pub fn new(lo: [usize; 3], hi: [usize; 3]) -> Self {
        Self { lo, hi }
    }

    /// Does the box hold no index?
    #[inline]
    pub fn is_empty(&self) -> bool {
        (0..3).any(|a| self.lo[a] >= self.hi[a])
    }

    /// Is index `p` inside?
    #[inline]
    pub fn contains(&self, p: [usize; 3]) -> bool {
        (0..3).all(|a| self.lo[a] <= p[a] && p[a] < self.hi[a])
    }

    /// The indices it holds.
    pub fn count(&self) -> usize {
        if self.is_empty() {
            return 0;
        }
        (0..3).map(|a| self.hi[a] - self.lo[a]).product()
    }

    /// The smallest box holding both (an empty box is ignored).
    #[inline]
    pub fn union(&self, other: &Self) -> Self {
        if self.is_empty() {
            return *other;
        }
        if other.is_empty() {
            return *self;
        }
        let mut out = *self;
        for a in 0..3 {
            out.lo[a] = out.lo[a].min(other.lo[a]);
            out.hi[a] = out.hi[a].max(other.hi[a]);
        }
        out
    }

    /// The part inside `dims` (the box `[0, dims)`).
    #[inline]
    pub fn clamped(&self, dims: [usize; 3]) -> Self {
        let mut out = *self;
        for ((lo, hi), n) in out.lo.iter_mut().zip(&mut out.hi).zip(dims) {
            *lo = (*lo).min(n);
            *hi = (*hi).min(n);
        }
        out
    }
}
