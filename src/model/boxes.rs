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
    pub fn is_empty(&self) -> bool {
        (0..3).any(|a| self.lo[a] >= self.hi[a])
    }

    /// Is index `p` inside?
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
    pub fn union(&self, other: &Self) -> Self {
        if self.is_empty() {
            return *other;
        }
        if other.is_empty() {
            return *self;
        }
        Self {
            lo: [0, 1, 2].map(|a| self.lo[a].min(other.lo[a])),
            hi: [0, 1, 2].map(|a| self.hi[a].max(other.hi[a])),
        }
    }

    /// The part inside `dims` (the box `[0, dims)`).
    pub fn clamped(&self, dims: [usize; 3]) -> Self {
        Self {
            lo: [0, 1, 2].map(|a| self.lo[a].min(dims[a])),
            hi: [0, 1, 2].map(|a| self.hi[a].min(dims[a])),
        }
    }
}
