//! The orthographic camera of SPEC §4.

use glam::DVec3;

/// Camera parameters as the scene file and the CLI give them (SPEC §4).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Camera {
    pub yaw_deg: f64,
    pub pitch_deg: f64,
    /// Magnification, > 0; 1 fits the box diagonal into the shorter image side.
    pub zoom: f64,
    /// Pan in pixels; positive `pan_x` moves the picture right.
    pub pan_x_px: f64,
    /// Pan in pixels; positive `pan_y` moves the picture down.
    pub pan_y_px: f64,
    pub width: u32,
    pub height: u32,
}

impl Default for Camera {
    fn default() -> Self {
        Self {
            yaw_deg: 0.0,
            pitch_deg: 0.0,
            zoom: 1.0,
            pan_x_px: 0.0,
            pan_y_px: 0.0,
            width: 512,
            height: 512,
        }
    }
}

/// A view ray in world coordinates (origin at the box centre): `x(t) = origin + t·dir`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Ray {
    pub origin_in_world: DVec3,
    /// Unit direction, away from the viewer.
    pub dir: DVec3,
}

/// The camera resolved against a box: the frame `u, v, d` and the pixel size.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ViewGeometry {
    /// Image right, `R·(1,0,0)`.
    pub u: DVec3,
    /// Image down, `R·(0,1,0)`.
    pub v: DVec3,
    /// View direction, `R·(0,0,1)`.
    pub d: DVec3,
    /// Pixel size `p = D / (min(w, h)·zoom)` µm.
    pub pixel_um: f64,
    pub camera: Camera,
}

impl ViewGeometry {
    /// SPEC §4: `R = Ry(yaw)·Rx(pitch)`, `p = D / (min(width, height)·zoom)` with `D` the box
    /// diagonal `|extent_um|`.
    pub fn new(camera: &Camera, extent_um: [f64; 3]) -> Self {
        let (sy, cy) = camera.yaw_deg.to_radians().sin_cos();
        let (sp, cp) = camera.pitch_deg.to_radians().sin_cos();
        // Ry(θ) = [[c,0,s],[0,1,0],[−s,0,c]], Rx(φ) = [[1,0,0],[0,c,−s],[0,s,c]]; R = Ry·Rx.
        // Columns of R are the images of the unit axes.
        let u = DVec3::new(cy, 0.0, -sy);
        let v = DVec3::new(sy * sp, cp, cy * sp);
        let d = DVec3::new(sy * cp, -sp, cy * cp);
        let diagonal_um = DVec3::from(extent_um).length();
        let min_side = f64::from(camera.width.min(camera.height).max(1));
        let pixel_um = diagonal_um / (min_side * camera.zoom);
        Self {
            u,
            v,
            d,
            pixel_um,
            camera: *camera,
        }
    }

    /// Image-plane coordinates `(a, b)` µm of the centre of pixel `(px, py)` (SPEC §4):
    /// `a = (px + ½ − width/2 − pan_x)·p`, `b = (py + ½ − height/2 − pan_y)·p`.
    ///
    /// The pan enters as its whole and fractional parts ([`split_pan_px`]): the whole part
    /// is subtracted exactly, then the fraction, so a pixel's ray depends only on
    /// `px − round(pan_x)` and the fraction. A pan by whole pixels therefore gives bit for bit
    /// the rays of the shifted pixels, whatever the fractional base pan.
    #[inline]
    pub fn pixel_plane_um(&self, px: u32, py: u32) -> (f64, f64) {
        let c = &self.camera;
        let (whole_x, frac_x) = split_pan_px(c.pan_x_px);
        let (whole_y, frac_y) = split_pan_px(c.pan_y_px);
        let a =
            ((f64::from(px) + 0.5 - f64::from(c.width) / 2.0 - whole_x) - frac_x) * self.pixel_um;
        let b =
            ((f64::from(py) + 0.5 - f64::from(c.height) / 2.0 - whole_y) - frac_y) * self.pixel_um;
        (a, b)
    }

    /// SPEC §4: pixel `(px, py)` is the ray through `a·u + b·v` with direction `d`.
    #[inline]
    pub fn ray(&self, px: u32, py: u32) -> Ray {
        let (a, b) = self.pixel_plane_um(px, py);
        Ray {
            origin_in_world: self.u * a + self.v * b,
            dir: self.d,
        }
    }

    /// The ray through the continuous image position `(x_px, y_px)` (pixel centres at `+½`;
    /// the inverse of [`Self::project`]): through `a·u + b·v` with
    /// `a = (x − width/2 − pan_x)·p`, `b = (y − height/2 − pan_y)·p`, direction `d`. At a
    /// pixel centre it is [`Self::ray`] of that pixel up to rounding.
    pub fn ray_at(&self, x_px: f64, y_px: f64) -> Ray {
        let c = &self.camera;
        let a = (x_px - f64::from(c.width) / 2.0 - c.pan_x_px) * self.pixel_um;
        let b = (y_px - f64::from(c.height) / 2.0 - c.pan_y_px) * self.pixel_um;
        Ray {
            origin_in_world: self.u * a + self.v * b,
            dir: self.d,
        }
    }

    /// The continuous pixel position `(x, y)` (pixel centres at `+½`) a world point projects to.
    pub fn project(&self, pos_in_world: DVec3) -> (f64, f64) {
        let c = &self.camera;
        let a = pos_in_world.dot(self.u) / self.pixel_um;
        let b = pos_in_world.dot(self.v) / self.pixel_um;
        let (whole_x, frac_x) = split_pan_px(c.pan_x_px);
        let (whole_y, frac_y) = split_pan_px(c.pan_y_px);
        (
            a + f64::from(c.width) / 2.0 + whole_x + frac_x,
            b + f64::from(c.height) / 2.0 + whole_y + frac_y,
        )
    }
}

/// The resolution of the fractional part of a pan: `2⁻¹⁶` px.
pub const PAN_FRACTION_STEP_PX: f64 = 1.0 / 65536.0;

/// A pan split into its whole pixels and its fraction: `(w, f)` with `w` an integer and
/// `f ∈ [0, 1)` the rest `pan − w` rounded to a multiple of [`PAN_FRACTION_STEP_PX`].
///
/// Rounding the fraction (by at most 2⁻¹⁷ px, far below anything visible) makes it the same
/// for `pan` and `pan + k` for any whole `k`, although the f64 sum `pan + k` is itself
/// rounded: so a pan by whole pixels changes only the whole part, and every kept pixel's ray
/// stays bit-identical (see [`ViewGeometry::pixel_plane_um`]). A non-finite pan gives
/// non-finite parts.
#[inline]
pub fn split_pan_px(pan_px: f64) -> (f64, f64) {
    let whole = pan_px.floor();
    let frac = ((pan_px - whole) / PAN_FRACTION_STEP_PX).round() * PAN_FRACTION_STEP_PX;
    // A rest that rounds up to a whole pixel belongs to the whole part.
    if frac >= 1.0 {
        (whole + 1.0, frac - 1.0)
    } else {
        (whole, frac)
    }
}

/// The parameter interval `[t_in, t_out]` where `ray` is inside the box `[−h, h]` (world,
/// `h` = half extent), or `None` when it misses. Slab method; a zero direction component is
/// its own case (inside the slab for every `t` or for none).
pub fn box_interval(ray: &Ray, half_extent_um: DVec3) -> Option<(f64, f64)> {
    let mut t_in = f64::NEG_INFINITY;
    let mut t_out = f64::INFINITY;
    for axis in 0..3 {
        let o = ray.origin_in_world[axis];
        let d = ray.dir[axis];
        let h = half_extent_um[axis];
        if d.abs() < 1e-300 {
            // Parallel to this slab: inside for all t or none.
            if o < -h || o > h {
                return None;
            }
        } else {
            let t0 = (-h - o) / d;
            let t1 = (h - o) / d;
            let (lo, hi) = if t0 < t1 { (t0, t1) } else { (t1, t0) };
            t_in = t_in.max(lo);
            t_out = t_out.min(hi);
        }
    }
    (t_in < t_out).then_some((t_in, t_out))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn identity_view_looks_along_z() {
        let g = ViewGeometry::new(&Camera::default(), [10.0, 10.0, 10.0]);
        assert!((g.d - DVec3::Z).length() < 1e-12);
        assert!((g.u - DVec3::X).length() < 1e-12);
        assert!((g.v - DVec3::Y).length() < 1e-12);
    }

    #[test]
    fn frame_is_right_handed_and_orthonormal() {
        for (yaw, pitch) in [(30.0, 20.0), (-75.0, 50.0), (180.0, -89.0)] {
            let cam = Camera {
                yaw_deg: yaw,
                pitch_deg: pitch,
                ..Camera::default()
            };
            let g = ViewGeometry::new(&cam, [1.0, 2.0, 3.0]);
            assert!(
                (g.u.cross(g.v) - g.d).length() < 1e-12,
                "yaw {yaw} pitch {pitch}"
            );
            assert!((g.u.length() - 1.0).abs() < 1e-12);
            assert!(g.u.dot(g.v).abs() < 1e-12);
        }
    }

    #[test]
    fn project_inverts_ray() {
        let cam = Camera {
            yaw_deg: 33.0,
            pitch_deg: -12.0,
            zoom: 2.5,
            pan_x_px: 7.0,
            pan_y_px: -3.0,
            width: 200,
            height: 100,
        };
        let g = ViewGeometry::new(&cam, [20.0, 30.0, 5.0]);
        let r = g.ray(17, 83);
        let (x, y) = g.project(r.origin_in_world + r.dir * 4.0);
        assert!((x - 17.5).abs() < 1e-9 && (y - 83.5).abs() < 1e-9);
    }

    #[test]
    fn whole_pixel_pans_shift_rays_bit_for_bit_whatever_the_base_pan() {
        for base in [0.0, 0.3, -0.7, 0.5, 12.25, -3.1, 1e-9] {
            let cam = Camera {
                yaw_deg: 21.0,
                pitch_deg: -8.0,
                zoom: 1.3,
                pan_x_px: base,
                pan_y_px: -base,
                width: 64,
                height: 48,
            };
            let g0 = ViewGeometry::new(&cam, [20.0, 30.0, 5.0]);
            for (dx, dy) in [(5i32, 0i32), (-17, 3), (21, -30)] {
                let moved = Camera {
                    pan_x_px: base + f64::from(dx),
                    pan_y_px: -base + f64::from(dy),
                    ..cam
                };
                let g1 = ViewGeometry::new(&moved, [20.0, 30.0, 5.0]);
                for (px, py) in [(30u32, 31u32), (40, 40), (60, 35)] {
                    let r0 = g0.ray(px, py);
                    let r1 = g1.ray((px as i32 + dx) as u32, (py as i32 + dy) as u32);
                    assert_eq!(
                        r0, r1,
                        "base pan {base}, move ({dx}, {dy}), pixel ({px}, {py})"
                    );
                }
            }
        }
    }

    #[test]
    fn split_pan_keeps_the_fraction_within_its_step() {
        for pan in [0.3, -0.3, 2.5, -2.5, 1234.56789, 0.0, -1e-17, 7.0 - 1e-15] {
            let (w, f) = split_pan_px(pan);
            assert!(
                (w + f - pan).abs() <= PAN_FRACTION_STEP_PX / 2.0 + 1e-12,
                "pan {pan}"
            );
            assert!((0.0..1.0).contains(&f) && w.fract() == 0.0, "pan {pan}");
            assert_eq!(split_pan_px(pan + 7.0), (w + 7.0, f), "pan {pan} + 7");
        }
    }

    #[test]
    fn box_interval_of_axis_ray_is_the_box_depth() {
        let r = Ray {
            origin_in_world: DVec3::new(0.1, 0.2, -100.0),
            dir: DVec3::Z,
        };
        let (a, b) = box_interval(&r, DVec3::new(1.0, 1.0, 2.0)).unwrap();
        assert!((b - a - 4.0).abs() < 1e-12);
        let miss = Ray {
            origin_in_world: DVec3::new(1.5, 0.0, 0.0),
            dir: DVec3::Z,
        };
        assert!(box_interval(&miss, DVec3::ONE).is_none());
    }
}
