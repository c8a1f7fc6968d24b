//! The pass structure of the refresh surface (the paper's Fig. 9).
//!
//! Pixels are placed on an infinite lattice anchored at the raster offsets `(o_x, o_y)`; with
//! `r = ((x − o_x) mod d, (y − o_y) mod d)` for the raster spacing `d = 2^L`:
//! * pass 0 is the raster itself (`r = (0, 0)`);
//! * for each half-spacing `h = d/2, d/4, …, 1` come two passes: the **centres** of the squares
//!   of side `2h` (both components of `r/h` odd; neighbours at `(±h, ±h)`), then the **edge
//!   midpoints** (exactly one component of `r/h` odd; neighbours at `(±h, 0)` and `(0, ±h)`).
//!
//! So a pixel's (up to) four neighbours always lie in earlier passes, and pixels of the same
//! pass never depend on one another: a pass can be traced in batches of any size.

/// The largest raster spacing accepted (a power of two).
pub const MAX_SPACING_PX: u32 = 64;

/// What a pass visits.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum PassKind {
    /// The raster of spacing `d`: always traced.
    Raster,
    /// Centres of squares of side `2h`: neighbours at the four diagonal corners.
    Centre { half_px: u32 },
    /// Edge midpoints of squares of side `2h`: neighbours left, right, above and below.
    Edge { half_px: u32 },
}

/// The lattice of one refresh surface: spacing and offsets.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct PassGeometry {
    spacing_px: u32,
    levels: u32,
    offset_x_px: u32,
    offset_y_px: u32,
}

impl PassGeometry {
    /// A lattice of spacing `spacing_px` (rounded down to a power of two in `1..=MAX_SPACING_PX`)
    /// with offsets `(offset_x_px, offset_y_px)` taken modulo the spacing.
    pub fn new(spacing_px: u32, offset_x_px: i64, offset_y_px: i64) -> Self {
        let clamped = spacing_px.clamp(1, MAX_SPACING_PX);
        let spacing_px = 1 << (31 - clamped.leading_zeros());
        let d = i64::from(spacing_px);
        Self {
            spacing_px,
            levels: spacing_px.trailing_zeros(),
            offset_x_px: offset_x_px.rem_euclid(d) as u32,
            offset_y_px: offset_y_px.rem_euclid(d) as u32,
        }
    }

    /// The raster spacing `d` in pixels (a power of two).
    pub fn spacing_px(&self) -> u32 {
        self.spacing_px
    }

    /// The raster offsets `(o_x, o_y)`, each in `0..d`.
    pub fn offsets_px(&self) -> (u32, u32) {
        (self.offset_x_px, self.offset_y_px)
    }

    /// The same lattice moved with the picture by `(dx, dy)` pixels, so that the same image
    /// content stays on the raster.
    pub fn translated(&self, dx_px: i64, dy_px: i64) -> Self {
        let d = i64::from(self.spacing_px);
        Self::new(
            self.spacing_px,
            i64::from(self.offset_x_px) + dx_px.rem_euclid(d),
            i64::from(self.offset_y_px) + dy_px.rem_euclid(d),
        )
    }

    /// Number of passes: the raster plus two per halving, `1 + 2·log2 d`.
    pub fn pass_count(&self) -> u32 {
        1 + 2 * self.levels
    }

    /// What pass `pass` (in `0..pass_count()`) visits.
    pub fn kind(&self, pass: u32) -> PassKind {
        if pass == 0 {
            return PassKind::Raster;
        }
        let level = (pass - 1) / 2;
        let half_px = self.spacing_px >> (level + 1);
        if (pass - 1).is_multiple_of(2) {
            PassKind::Centre { half_px }
        } else {
            PassKind::Edge { half_px }
        }
    }

    /// The pass that visits pixel `(x, y)`.
    #[inline]
    pub fn pass_of(&self, x: u32, y: u32) -> u32 {
        let (rx, ry) = self.residues(x, y);
        let bits = rx | ry;
        if bits == 0 {
            return 0;
        }
        let k = bits.trailing_zeros();
        let level = self.levels - 1 - k;
        let half = 1 << k;
        let centre = rx & half != 0 && ry & half != 0;
        1 + 2 * level + u32::from(!centre)
    }

    /// The neighbour offsets of the pixels of pass `pass` (empty for the raster).
    pub fn neighbour_offsets(&self, pass: u32) -> [(i64, i64); 4] {
        match self.kind(pass) {
            PassKind::Raster => [(0, 0); 4],
            PassKind::Centre { half_px } => {
                let h = i64::from(half_px);
                [(-h, -h), (h, -h), (-h, h), (h, h)]
            }
            PassKind::Edge { half_px } => {
                let h = i64::from(half_px);
                [(0, -h), (-h, 0), (h, 0), (0, h)]
            }
        }
    }

    /// Calls `f` with every pixel inside a `width × height` image that has `(x, y)` among its
    /// neighbours, i.e. every pixel whose interpolation depends on `(x, y)`. They all lie in
    /// later passes than `(x, y)`.
    pub fn for_each_dependent(
        &self,
        x: u32,
        y: u32,
        width: u32,
        height: u32,
        mut f: impl FnMut(u32, u32),
    ) {
        // Dependents lie in later passes only: skip the levels that end before this pass.
        let own = self.pass_of(x, y);
        let first_level = own.saturating_sub(1) / 2;
        for level in first_level..self.levels {
            let h = i64::from(self.spacing_px >> (level + 1));
            let centre_pass = 1 + 2 * level;
            let diagonal = [(-h, -h), (h, -h), (-h, h), (h, h)];
            let axial = [(0, -h), (-h, 0), (h, 0), (0, h)];
            for (pass, offsets) in [(centre_pass, diagonal), (centre_pass + 1, axial)] {
                if pass <= own {
                    continue;
                }
                for (ox, oy) in offsets {
                    let qx = i64::from(x) + ox;
                    let qy = i64::from(y) + oy;
                    if qx < 0 || qy < 0 || qx >= i64::from(width) || qy >= i64::from(height) {
                        continue;
                    }
                    let (qx, qy) = (qx as u32, qy as u32);
                    if self.pass_of(qx, qy) == pass {
                        f(qx, qy);
                    }
                }
            }
        }
    }

    /// The rows of pass `pass`: `y ≡ o_y + phase (mod step)`.
    pub fn row_phase_step(&self, pass: u32) -> (u32, u32) {
        match self.kind(pass) {
            PassKind::Raster => (0, self.spacing_px),
            PassKind::Centre { half_px } => (half_px, 2 * half_px),
            PassKind::Edge { half_px } => (0, half_px),
        }
    }

    /// The pixels of pass `pass` in row `y`, if any: `x ≡ o_x + phase (mod step)`.
    pub fn column_phase_step(&self, pass: u32, y: u32) -> Option<(u32, u32)> {
        let (_, ry) = self.residues(0, y);
        match self.kind(pass) {
            PassKind::Raster => (ry == 0).then_some((0, self.spacing_px)),
            PassKind::Centre { half_px } => {
                (ry % (2 * half_px) == half_px).then_some((half_px, 2 * half_px))
            }
            PassKind::Edge { half_px } => match ry % (2 * half_px) {
                0 => Some((half_px, 2 * half_px)),
                r if r == half_px => Some((0, 2 * half_px)),
                _ => None,
            },
        }
    }

    /// The first `v ≥ start` with `v ≡ origin + phase (mod step)`.
    pub fn first_at_or_after(start: u64, origin: u32, phase: u32, step: u32) -> u64 {
        let start = i64::try_from(start).unwrap_or(i64::MAX / 2);
        let anchor = i64::from(origin) + i64::from(phase);
        let step = i64::from(step.max(1));
        let delta = (anchor - start).rem_euclid(step);
        (start + delta) as u64
    }

    /// `((x − o_x) mod d, (y − o_y) mod d)`: `d` is a power of two, so the remainder of the
    /// wrapping difference is its low bits.
    #[inline]
    fn residues(&self, x: u32, y: u32) -> (u32, u32) {
        let mask = self.spacing_px - 1;
        (
            x.wrapping_sub(self.offset_x_px) & mask,
            y.wrapping_sub(self.offset_y_px) & mask,
        )
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn pixels_of_pass(g: &PassGeometry, pass: u32, w: u32, h: u32) -> Vec<(u32, u32)> {
        let (oxp, oyp) = g.offsets_px();
        let (row_phase, row_step) = g.row_phase_step(pass);
        let mut out = Vec::new();
        let mut y = PassGeometry::first_at_or_after(0, oyp, row_phase, row_step);
        while y < u64::from(h) {
            let yy = y as u32;
            if let Some((phase, step)) = g.column_phase_step(pass, yy) {
                let mut x = PassGeometry::first_at_or_after(0, oxp, phase, step);
                while x < u64::from(w) {
                    out.push((x as u32, yy));
                    x += u64::from(step);
                }
            }
            y += u64::from(row_step);
        }
        out
    }

    #[test]
    fn every_pixel_is_in_exactly_one_pass_and_the_scan_agrees_with_pass_of() {
        for spacing in [1, 2, 4, 8, 16] {
            for (ox, oy) in [(0, 0), (3, 1), (-5, 7), (15, 2)] {
                let g = PassGeometry::new(spacing, ox, oy);
                let (w, h) = (37, 23);
                let mut seen = vec![0u32; (w * h) as usize];
                for pass in 0..g.pass_count() {
                    for (x, y) in pixels_of_pass(&g, pass, w, h) {
                        assert_eq!(g.pass_of(x, y), pass, "d={spacing} ({x},{y})");
                        seen[(y * w + x) as usize] += 1;
                    }
                }
                assert!(seen.iter().all(|&n| n == 1), "d={spacing} off=({ox},{oy})");
            }
        }
    }

    #[test]
    fn neighbours_lie_in_earlier_passes_and_dependents_are_their_inverse() {
        let g = PassGeometry::new(8, 3, 5);
        let (w, h) = (29, 19);
        let mut forward = Vec::new();
        for y in 0..h {
            for x in 0..w {
                let pass = g.pass_of(x, y);
                if pass == 0 {
                    continue;
                }
                for (dx, dy) in g.neighbour_offsets(pass) {
                    let (nx, ny) = (i64::from(x) + dx, i64::from(y) + dy);
                    if nx < 0 || ny < 0 || nx >= i64::from(w) || ny >= i64::from(h) {
                        continue;
                    }
                    let (nx, ny) = (nx as u32, ny as u32);
                    assert!(g.pass_of(nx, ny) < pass, "({x},{y}) needs ({nx},{ny})");
                    forward.push(((nx, ny), (x, y)));
                }
            }
        }
        let mut inverse = Vec::new();
        for y in 0..h {
            for x in 0..w {
                g.for_each_dependent(x, y, w, h, |qx, qy| inverse.push(((x, y), (qx, qy))));
            }
        }
        forward.sort_unstable();
        inverse.sort_unstable();
        assert_eq!(forward, inverse);
    }

    #[test]
    fn spacing_is_a_power_of_two_and_translation_moves_the_offsets() {
        assert_eq!(PassGeometry::new(6, 0, 0).spacing_px(), 4);
        assert_eq!(PassGeometry::new(0, 0, 0).spacing_px(), 1);
        assert_eq!(PassGeometry::new(1000, 0, 0).spacing_px(), MAX_SPACING_PX);
        assert_eq!(PassGeometry::new(8, 0, 0).pass_count(), 7);
        let g = PassGeometry::new(8, 1, 2).translated(-3, 9);
        assert_eq!(g.offsets_px(), (6, 3));
        // The pixel that was on the raster is still on it after moving with the picture.
        let g0 = PassGeometry::new(4, 1, 1);
        let g1 = g0.translated(5, -2);
        for (x, y) in [(1u32, 1u32), (3, 2), (6, 9)] {
            assert_eq!(g0.pass_of(x, y + 2), g1.pass_of(x + 5, y));
        }
    }
}
