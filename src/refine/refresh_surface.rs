//! The refresh surface: one refresh value per pixel beside the current colours.

use super::Rect;
use crate::memory::{MemoryError, try_filled, try_zeroed_vec};
use crate::render::display_u8;
use rayon::prelude::*;

/// The largest variation: also the variation of a pixel that has no known neighbour (or lies on
/// the raster), which is therefore always traced.
pub const VARIATION_MAX: u8 = u8::MAX;

/// The refresh value ρ of one pixel (the paper's refresh surface): `+v` interpolated, `−v`
/// traced, `∞` to be recomputed. `v` is the variation of the pixel's known neighbours (see
/// [`RefreshSurface::variation`]).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Refresh {
    /// ρ = ∞ and no colour yet (a new view, or uncovered by a translation).
    Empty,
    /// ρ = ∞: a neighbour changed, so the variation must be recomputed; the colour is kept
    /// until then.
    Unknown,
    /// ρ = +v: the colour is interpolated from the neighbours, whose variation is `v`.
    Interpolated(u8),
    /// ρ = −v: the colour is the traced value of the current tracer.
    Traced(u8),
}

impl Refresh {
    /// True when the colour is exact.
    pub fn is_traced(self) -> bool {
        matches!(self, Self::Traced(_))
    }
}

/// The per-pixel state of a progressive image: refresh values, linear colours and their
/// display values, row-major.
#[derive(Clone, Debug)]
pub struct RefreshSurface {
    width: u32,
    height: u32,
    /// Refresh value of each pixel.
    pub refresh: Vec<Refresh>,
    /// Linear RGB colour of each pixel (`exposure · I` where traced).
    pub linear: Vec<[f32; 3]>,
    /// [`display_u8`] of `linear`, kept in step with it.
    pub display: Vec<[u8; 3]>,
}

impl RefreshSurface {
    /// A surface of `width × height` pixels, all [`Refresh::Empty`] and black.
    pub fn new(width: u32, height: u32) -> Self {
        let n = width as usize * height as usize;
        Self {
            width,
            height,
            refresh: vec![Refresh::Empty; n],
            linear: vec![[0.0; 3]; n],
            display: vec![[0; 3]; n],
        }
    }

    /// [`Self::new`], or an error instead of an abort when the memory is not there (what a
    /// refiner of an image of any size is made with; a restart at a new window size uses
    /// [`Self::new`]: the window bounds it).
    pub fn try_new(width: u32, height: u32) -> Result<Self, MemoryError> {
        let n = width as usize * height as usize;
        let what = "the refresh surface";
        Ok(Self {
            width,
            height,
            refresh: try_filled(n, Refresh::Empty, what)?,
            linear: try_zeroed_vec(n, what)?,
            display: try_zeroed_vec(n, what)?,
        })
    }

    /// `(width, height)` in pixels.
    pub fn size(&self) -> (u32, u32) {
        (self.width, self.height)
    }

    /// Number of pixels.
    pub fn len(&self) -> usize {
        self.refresh.len()
    }

    /// True for a 0-pixel surface.
    pub fn is_empty(&self) -> bool {
        self.refresh.is_empty()
    }

    /// Row-major index of `(x, y)`.
    #[inline]
    pub fn index(&self, x: u32, y: u32) -> usize {
        debug_assert!(x < self.width && y < self.height);
        y as usize * self.width as usize + x as usize
    }

    /// The index of `(x + dx, y + dy)` when inside the image.
    #[inline]
    fn offset_index(&self, x: u32, y: u32, dx: i64, dy: i64) -> Option<usize> {
        let nx = i64::from(x) + dx;
        let ny = i64::from(y) + dy;
        (nx >= 0 && ny >= 0 && nx < i64::from(self.width) && ny < i64::from(self.height))
            .then(|| ny as usize * self.width as usize + nx as usize)
    }

    /// Sets the colour of pixel `i` and its display value.
    #[inline]
    pub fn set_colour(&mut self, i: usize, rgb: [f32; 3]) {
        store_colour(&mut self.linear[i], &mut self.display[i], rgb);
    }

    /// The variation `v` of the known neighbours of `(x, y)` at `offsets`: the largest
    /// per-component spread `max − min` of their display values, an integer `0..=255`.
    /// `None` when no neighbour lies inside the image.
    pub fn variation(&self, x: u32, y: u32, offsets: &[(i64, i64)]) -> Option<u8> {
        let mut lo = [u8::MAX; 3];
        let mut hi = [u8::MIN; 3];
        let mut any = false;
        for &(dx, dy) in offsets {
            if let Some(j) = self.offset_index(x, y, dx, dy) {
                any = true;
                for c in 0..3 {
                    lo[c] = lo[c].min(self.display[j][c]);
                    hi[c] = hi[c].max(self.display[j][c]);
                }
            }
        }
        any.then(|| (0..3).map(|c| hi[c] - lo[c]).max().unwrap_or(0))
    }

    /// The mean linear colour of the known neighbours of `(x, y)` at `offsets`, summed in the
    /// order given; `None` when none lies inside the image.
    pub fn interpolate(&self, x: u32, y: u32, offsets: &[(i64, i64)]) -> Option<[f32; 3]> {
        let mut sum = [0.0f32; 3];
        let mut n = 0u8;
        for &(dx, dy) in offsets {
            if let Some(j) = self.offset_index(x, y, dx, dy) {
                n += 1;
                for (s, v) in sum.iter_mut().zip(self.linear[j]) {
                    *s += v;
                }
            }
        }
        (n > 0).then(|| sum.map(|s| s / f32::from(n)))
    }

    /// Moves the picture by `(dx, dy)` pixels; the uncovered pixels become [`Refresh::Empty`]
    /// and black. Returns how many pixels were uncovered.
    pub fn translate(&mut self, dx_px: i64, dy_px: i64) -> usize {
        let (w, h) = (i64::from(self.width), i64::from(self.height));
        // A shift by the whole size or more uncovers everything.
        let dx_px = dx_px.clamp(-w, w);
        let dy_px = dy_px.clamp(-h, h);
        let mut covered = 0usize;
        // In place: rows are visited so that each source row is read before it is
        // overwritten (bottom-up when moving down), and `copy_within` handles the overlap
        // of a row with itself.
        let rows: Box<dyn Iterator<Item = i64>> = if dy_px > 0 {
            Box::new((0..h).rev())
        } else {
            Box::new(0..h)
        };
        let x0 = dx_px.max(0);
        let x1 = (w + dx_px).min(w);
        for y in rows {
            let row = (y * w) as usize..((y + 1) * w) as usize;
            let sy = y - dy_px;
            if sy < 0 || sy >= h || x0 >= x1 {
                self.clear(row);
                continue;
            }
            let dst = (y * w + x0) as usize..(y * w + x1) as usize;
            let src = (sy * w + x0 - dx_px) as usize;
            self.refresh.copy_within(src..src + dst.len(), dst.start);
            self.linear.copy_within(src..src + dst.len(), dst.start);
            self.display.copy_within(src..src + dst.len(), dst.start);
            covered += dst.len();
            self.clear(row.start..dst.start);
            self.clear(dst.end..row.end);
        }
        self.len() - covered
    }

    /// Makes the pixels in `range` [`Refresh::Empty`] and black.
    fn clear(&mut self, range: std::ops::Range<usize>) {
        self.refresh[range.clone()].fill(Refresh::Empty);
        self.linear[range.clone()].fill([0.0; 3]);
        self.display[range].fill([0; 3]);
    }

    /// Shows every [`Refresh::Empty`] pixel of `within` the bilinear interpolation of the
    /// complete lattice of spacing `spacing` and offsets `offsets` around it (the corners
    /// that have a colour, weights renormalised); its refresh value stays `Empty`. Nothing
    /// reads an `Empty` pixel's colour (a pixel's neighbours lie in earlier passes, and its
    /// old colour decides nothing), so what is traced later and the final image are as
    /// without it: only the picture shown meanwhile is the new view's, not the old one.
    /// Returns how many pixels it filled.
    pub fn preview(&mut self, spacing: u32, offsets: (u32, u32), within: Rect) -> usize {
        let (w, h) = (self.width, self.height);
        if spacing == 0 || w == 0 || h == 0 {
            return 0;
        }
        // Along one axis: the lattice lines at or before and after `c`, and the weight of
        // the second (0 at the border, where it would lie outside).
        let span = |c: u32, offset: u32, n: u32| -> (u32, u32, f32) {
            let first = offset % spacing;
            if c < first {
                return (first.min(n - 1), first.min(n - 1), 0.0);
            }
            let lo = c - (c - first) % spacing;
            let hi = lo + spacing;
            if hi >= n {
                (lo, lo, 0.0)
            } else {
                (lo, hi, (c - lo) as f32 / spacing as f32)
            }
        };
        let x_end = within.x.saturating_add(within.width).min(w);
        let y_end = within.y.saturating_add(within.height).min(h);
        if within.x >= x_end || within.y >= y_end {
            return 0;
        }
        // The lattice lines the corners lie on (`slots[c]`: the place of line `c` among
        // `lines`) along one axis, for the coordinates `from..to`.
        let lattice = |from: u32, to: u32, offset: u32, n: u32| {
            let mut slots = vec![usize::MAX; n as usize];
            let mut lines = Vec::new();
            let spans: Vec<(usize, usize, f32)> = (from..to)
                .map(|c| {
                    let (lo, hi, f) = span(c, offset, n);
                    let [lo, hi] = [lo, hi].map(|l| {
                        let l = l as usize;
                        if slots[l] == usize::MAX {
                            slots[l] = lines.len();
                            lines.push(l);
                        }
                        slots[l]
                    });
                    (lo, hi, f)
                })
                .collect();
            (spans, lines)
        };
        // Spans computed once a line (a division each), not at every pixel.
        let (columns, column_lines) = lattice(within.x, x_end, offsets.0, w);
        let (rows, row_lines) = lattice(within.y, y_end, offsets.1, h);
        // The colours at the lattice points, copied (`[r, g, b, 1]`, zeros where no colour).
        // Nothing this call writes is read (it writes only `Empty` pixels, which no corner
        // takes), so the rows can then be filled in parallel from the copy.
        let wu = w as usize;
        let stride = column_lines.len();
        let (refresh, linear) = (&self.refresh, &self.linear);
        let corners: Vec<[f32; 4]> = row_lines
            .iter()
            .flat_map(|&r| {
                column_lines.iter().map(move |&c| {
                    let i = r * wu + c;
                    point(linear[i], refresh[i])
                })
            })
            .collect();
        let Self {
            refresh,
            linear,
            display,
            ..
        } = self;
        linear
            .par_chunks_mut(wu)
            .zip(display.par_chunks_mut(wu))
            .zip(refresh.par_chunks(wu))
            .skip(within.y as usize)
            .take((y_end - within.y) as usize)
            .zip(&rows)
            .map(|(((linear, display), refresh), &(y0, y1, fy))| {
                let lower = &corners[y0 * stride..][..stride];
                let upper = &corners[y1 * stride..][..stride];
                let mut filled = 0;
                for (k, &(x0, x1, fx)) in columns.iter().enumerate() {
                    let x = within.x as usize + k;
                    if refresh[x] != Refresh::Empty {
                        continue;
                    }
                    let around = [
                        (lower[x0], (1.0 - fx) * (1.0 - fy)),
                        (lower[x1], fx * (1.0 - fy)),
                        (upper[x0], (1.0 - fx) * fy),
                        (upper[x1], fx * fy),
                    ];
                    if let Some(rgb) = weighted_mean(around) {
                        store_colour(&mut linear[x], &mut display[x], rgb);
                        filled += 1;
                    }
                }
                filled
            })
            .sum()
    }

    /// [`Self::preview`] from the lattice of spacing `spacing` with the centres of its squares
    /// (a quincunx: the raster and a centres pass, a square lattice turned 45° of spacing
    /// `spacing/√2`): every [`Refresh::Empty`] pixel of `within` shows the linear
    /// interpolation in the triangle around it of a square's two corners and its centre
    /// (the points that have a colour, weights renormalised). Along the squares' sides it
    /// equals the square preview; inside them it also reads the centres, where the square
    /// preview reads the corners alone. Only the squares whose centre was traced are filled:
    /// one interpolated from its corners (the refiner's mean of the four) adds nothing they
    /// do not say, and its pixels keep the square preview shown before. Returns how many
    /// pixels it filled.
    pub fn preview_quincunx(&mut self, spacing: u32, offsets: (u32, u32), within: Rect) -> usize {
        let (w, h) = (self.width, self.height);
        if spacing < 2 || w == 0 || h == 0 {
            return 0;
        }
        let x_end = within.x.saturating_add(within.width).min(w);
        let y_end = within.y.saturating_add(within.height).min(h);
        if within.x >= x_end || within.y >= y_end {
            return 0;
        }
        let d = i64::from(spacing);
        let half = (spacing / 2) as usize;
        // The lattice line at or before `c` (it may lie before the image).
        let base = |c: u32, offset: u32| {
            let first = i64::from(offset % spacing);
            first + (i64::from(c) - first).div_euclid(d) * d
        };
        // The points a pixel reads lie less than a spacing before it and at most one after,
        // on the rows of its square's sides and centre: those copied, `[r, g, b, 1]` where a
        // pixel has a colour and zeros where it has none or lies outside the image, so that
        // every pixel reads its three points and weighs them without a branch.
        let x_lo = i64::from(within.x) - d;
        let cols = (i64::from(x_end) + d - x_lo) as usize;
        let y_lo = i64::from(within.y) - d;
        let mut slot = vec![0usize; (i64::from(y_end) + d - y_lo) as usize];
        let mut copied = vec![[0.0f32; 4]; cols];
        let mut traced = vec![false; cols];
        for y in within.y..y_end {
            let b = base(y, offsets.1);
            for r in [b, b + d / 2, b + d] {
                let place = &mut slot[(r - y_lo) as usize];
                if *place != 0 || !(0..i64::from(h)).contains(&r) {
                    continue;
                }
                *place = copied.len() / cols;
                let row = r as usize * w as usize;
                for c in x_lo..x_lo + cols as i64 {
                    let i = row + c.max(0) as usize;
                    let (rgb, state) = if (0..i64::from(w)).contains(&c) {
                        (self.linear[i], self.refresh[i])
                    } else {
                        ([0.0; 3], Refresh::Empty)
                    };
                    copied.push(point(rgb, state));
                    traced.push(state.is_traced());
                }
            }
        }
        // Per column of `within`: its square's lower corner among the copied columns, and `u`
        // in spacings (computed once a column, not at every pixel: a division each).
        let columns: Vec<(usize, f32)> = (within.x..x_end)
            .map(|x| {
                let x0 = base(x, offsets.0);
                (
                    (x0 - x_lo) as usize,
                    (i64::from(x) - x0) as f32 / spacing as f32,
                )
            })
            .collect();
        let wu = w as usize;
        let Self {
            refresh,
            linear,
            display,
            ..
        } = self;
        linear
            .par_chunks_mut(wu)
            .zip(display.par_chunks_mut(wu))
            .zip(refresh.par_chunks(wu))
            .enumerate()
            .skip(within.y as usize)
            .take((y_end - within.y) as usize)
            .map(|(y, ((linear, display), refresh))| {
                let y0 = base(y as u32, offsets.1);
                let v = (y as i64 - y0) as f32 / spacing as f32;
                // The copied rows of the square's lower side, centre and upper side.
                let at = [y0, y0 + d / 2, y0 + d].map(|r| slot[(r - y_lo) as usize] * cols);
                let rows = at.map(|i| &copied[i..][..cols]);
                let centres = &traced[at[1]..][..cols];
                let mut filled = 0;
                for (k, &(c, u)) in columns.iter().enumerate() {
                    let xi = within.x as usize + k;
                    // A square whose centre was interpolated from its corners keeps their
                    // preview: its centre adds nothing they do not say.
                    if refresh[xi] != Refresh::Empty || !centres[c + half] {
                        continue;
                    }
                    let around = quincunx_weights(u, v)
                        .into_iter()
                        .map(|((cx, cy), wt)| (rows[cy][c + cx * half], wt));
                    if let Some(rgb) = weighted_mean(around) {
                        store_colour(&mut linear[xi], &mut display[xi], rgb);
                        filled += 1;
                    }
                }
                filled
            })
            .sum()
    }
}

/// A pixel of colour `rgb` and refresh value `state` as a preview's point: `[r, g, b, 1]`, or
/// zeros when it has no colour (see [`weighted_mean`]).
#[inline]
fn point([r, g, b]: [f32; 3], state: Refresh) -> [f32; 4] {
    match state {
        Refresh::Empty => [0.0; 4],
        _ => [r, g, b, 1.0],
    }
}

/// The mean of the colours of `points` (`[r, g, b, 1]`, zeros where no colour) by their
/// weights, unless none with a colour has weight. A point of no colour adds zeros (`x + 0 =
/// x`: the sums of the points with one), so no point is branched on.
#[inline]
fn weighted_mean(points: impl IntoIterator<Item = ([f32; 4], f32)>) -> Option<[f32; 3]> {
    let mut sum = [0.0f32; 4];
    for (point, wt) in points {
        for (s, v) in sum.iter_mut().zip(point) {
            *s += wt * v;
        }
    }
    let [r, g, b, weight] = sum;
    (weight > 0.0).then(|| [r, g, b].map(|s| s / weight))
}

/// The three points of a square of the quincunx (corners and centre in half spacings from its
/// lower corner: `(0, 0)`, `(2, 0)`, `(1, 1)`, …) whose triangle holds `(u, v)` (in spacings,
/// each in `[0, 1)`), with their barycentric weights.
#[inline]
fn quincunx_weights(u: f32, v: f32) -> [((usize, usize), f32); 3] {
    let centre = (1, 1);
    if v <= u && v <= 1.0 - u {
        // Below the centre: the lower side.
        [((0, 0), 1.0 - u - v), ((2, 0), u - v), (centre, 2.0 * v)]
    } else if u >= v && u >= 1.0 - v {
        // Right of it: the right side.
        [
            ((2, 0), u - v),
            ((2, 2), u + v - 1.0),
            (centre, 2.0 * (1.0 - u)),
        ]
    } else if v >= u && v >= 1.0 - u {
        // Above it: the upper side.
        [
            ((2, 2), u + v - 1.0),
            ((0, 2), v - u),
            (centre, 2.0 * (1.0 - v)),
        ]
    } else {
        // Left of it: the left side.
        [((0, 2), v - u), ((0, 0), 1.0 - u - v), (centre, 2.0 * u)]
    }
}

/// A pixel's colour `rgb` into its linear value and its display value (kept in step).
#[inline]
fn store_colour(linear: &mut [f32; 3], display: &mut [u8; 3], rgb: [f32; 3]) {
    *linear = rgb;
    *display = rgb.map(display_u8);
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_preview_interpolates_the_lattice_into_empty_pixels_only() {
        // A 5 × 3 image, lattice of spacing 2 at offsets (0, 0): x ∈ {0, 2, 4}, y ∈ {0, 2}.
        let mut s = RefreshSurface::new(5, 3);
        for (x, y, v) in [
            (0, 0, 0.0),
            (2, 0, 0.4),
            (4, 0, 0.8),
            (0, 2, 0.2),
            (2, 2, 0.6),
        ] {
            let i = s.index(x, y);
            s.set_colour(i, [v; 3]);
            s.refresh[i] = Refresh::Traced(0);
        }
        // (4, 2) has no colour yet: the corners with one count.
        let kept = s.index(3, 1);
        s.set_colour(kept, [0.9; 3]);
        s.refresh[kept] = Refresh::Interpolated(3);
        let filled = s.preview(2, (0, 0), Rect::full(5, 3));
        // Every Empty pixel but the lattice's own (4, 2), which has no corner of its own.
        let at = |s: &RefreshSurface, x, y| s.linear[s.index(x, y)][0];
        assert!((at(&s, 1, 0) - 0.2).abs() < 1e-6);
        assert!((at(&s, 1, 1) - 0.3).abs() < 1e-6);
        assert!((at(&s, 2, 1) - 0.5).abs() < 1e-6);
        // (3, 2): between (2, 2) and the colourless (4, 2): (2, 2) alone.
        assert!((at(&s, 3, 2) - 0.6).abs() < 1e-6);
        assert_eq!(
            at(&s, 3, 1),
            0.9,
            "a pixel with a refresh value keeps its colour"
        );
        assert_eq!(s.refresh[s.index(1, 1)], Refresh::Empty);
        assert_eq!(s.display[s.index(1, 1)], [display_u8(0.3); 3]);
        assert_eq!(filled, 15 - 5 - 1 - 1);
    }

    #[test]
    fn a_quincunx_preview_is_linear_in_each_triangle_and_fills_only_squares_of_traced_centres() {
        // 19 × 13, spacing 4 at offsets (3, 5): lattice lines x ∈ {3, 7, 11, 15}, y ∈ {1, 5,
        // 9}; centres at x ≡ 1 and y ≡ 3 (mod 4). Every point a colour linear in (x, y).
        let (w, h) = (19, 13);
        let f = |x: u32, y: u32| {
            let (x, y) = (x as f32, y as f32);
            [0.01 * x + 0.02 * y, 0.5 - 0.01 * y, 0.03 * x]
        };
        let mut s = RefreshSurface::new(w, h);
        for y in 0..h {
            for x in 0..w {
                let corner = x % 4 == 3 && y % 4 == 1;
                let centre = x % 4 == 1 && y % 4 == 3;
                if corner || centre {
                    let i = s.index(x, y);
                    s.set_colour(i, f(x, y));
                    s.refresh[i] = Refresh::Traced(0);
                }
            }
        }
        // The square from (7, 5) to (11, 9) has an interpolated centre; (4, 2) a colour.
        let dull = s.index(9, 7);
        s.refresh[dull] = Refresh::Interpolated(0);
        let kept = s.index(4, 2);
        s.set_colour(kept, [0.9; 3]);
        s.refresh[kept] = Refresh::Interpolated(3);
        let filled = s.preview_quincunx(4, (3, 5), Rect::full(w, h));
        let mut inside = 0;
        for y in 0..h {
            for x in 0..w {
                let i = s.index(x, y);
                let in_dull = (7..11).contains(&x) && (5..9).contains(&y);
                if s.refresh[i] != Refresh::Empty {
                    continue;
                }
                if in_dull {
                    assert_eq!(s.linear[i], [0.0; 3], "({x}, {y}) of the dull square");
                    continue;
                }
                // A square whose corners and centre all lie in the image: exactly linear.
                if (3..15).contains(&x) && (1..9).contains(&y) {
                    for (got, want) in s.linear[i].iter().zip(f(x, y)) {
                        assert!(
                            (got - want).abs() < 1e-6,
                            "({x}, {y}): {got} against {want}"
                        );
                    }
                    assert_eq!(s.display[i], s.linear[i].map(display_u8));
                    inside += 1;
                }
            }
        }
        // 3 × 2 squares of 16 pixels, less their 2 points each, the dull square's and the
        // kept pixel.
        assert_eq!(inside, 6 * 14 - 14 - 1);
        assert_eq!(
            s.linear[kept], [0.9; 3],
            "a pixel with a refresh value keeps its colour"
        );
        assert_eq!(s.refresh[s.index(4, 3)], Refresh::Empty);
        // Every pixel of no colour but the dull square's and those whose triangle holds no
        // point with a colour (before the first lattice row, left of the first centre).
        assert!(
            filled > inside && filled < w as usize * h as usize,
            "{filled}"
        );
    }

    #[test]
    fn refresh_values_are_compact() {
        assert_eq!(std::mem::size_of::<Refresh>(), 2);
    }

    #[test]
    fn variation_is_the_largest_component_spread_of_the_known_neighbours() {
        let mut s = RefreshSurface::new(3, 3);
        s.set_colour(s.index(0, 0), [0.0, 0.5, 1.0]);
        s.set_colour(s.index(2, 0), [0.1, 0.5, 1.0]);
        s.set_colour(s.index(0, 2), [0.0, 0.2, 1.0]);
        s.set_colour(s.index(2, 2), [0.0, 0.5, 0.9]);
        let diag = [(-1, -1), (1, -1), (-1, 1), (1, 1)];
        // Green spreads from round(0.2·255) = 51 to round(0.5·255) = 128.
        assert_eq!(s.variation(1, 1, &diag), Some(128 - 51));
        // At a corner only one neighbour is inside: no spread.
        assert_eq!(s.variation(0, 0, &diag), Some(0));
        let far = [(-5, 0), (5, 0)];
        assert_eq!(s.variation(1, 1, &far), None);
        assert_eq!(s.interpolate(1, 1, &far), None);
        let mean = s.interpolate(1, 1, &diag).unwrap();
        assert!((mean[0] - 0.025).abs() < 1e-6 && (mean[1] - 0.425).abs() < 1e-6);
    }

    #[test]
    fn translate_moves_colours_and_states_and_empties_the_uncovered_part() {
        let mut s = RefreshSurface::new(4, 3);
        for y in 0..3 {
            for x in 0..4 {
                let i = s.index(x, y);
                s.set_colour(i, [x as f32 / 4.0, y as f32 / 4.0, 0.0]);
                s.refresh[i] = Refresh::Traced(x as u8);
            }
        }
        let uncovered = s.translate(1, -1);
        assert_eq!(uncovered, 4 * 3 - 3 * 2);
        assert_eq!(s.linear[s.index(1, 0)], [0.0, 0.25, 0.0]);
        assert_eq!(s.refresh[s.index(3, 1)], Refresh::Traced(2));
        assert_eq!(s.refresh[s.index(0, 0)], Refresh::Empty);
        assert_eq!(s.refresh[s.index(2, 2)], Refresh::Empty);
        assert_eq!(s.translate(10, 0), 12);
    }

    #[test]
    fn translate_in_place_equals_moving_every_pixel() {
        let (w, h) = (7u32, 5u32);
        let mut start = RefreshSurface::new(w, h);
        for i in 0..start.len() {
            start.set_colour(i, [i as f32 / 40.0, 0.5, 0.0]);
            start.refresh[i] = Refresh::Traced(i as u8);
        }
        for dy in -6i64..=6 {
            for dx in -8i64..=8 {
                let mut s = start.clone();
                let uncovered = s.translate(dx, dy);
                let mut n = 0;
                for y in 0..h {
                    for x in 0..w {
                        let i = s.index(x, y);
                        let (sx, sy) = (i64::from(x) - dx, i64::from(y) - dy);
                        let inside =
                            (0..i64::from(w)).contains(&sx) && (0..i64::from(h)).contains(&sy);
                        let (refresh, linear, display) = if inside {
                            let j = start.index(sx as u32, sy as u32);
                            (start.refresh[j], start.linear[j], start.display[j])
                        } else {
                            n += 1;
                            (Refresh::Empty, [0.0; 3], [0; 3])
                        };
                        assert_eq!(s.refresh[i], refresh, "({dx},{dy}) at ({x},{y})");
                        assert_eq!(s.linear[i], linear, "({dx},{dy}) at ({x},{y})");
                        assert_eq!(s.display[i], display, "({dx},{dy}) at ({x},{y})");
                    }
                }
                assert_eq!(uncovered, n, "({dx},{dy})");
            }
        }
    }
}
