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

    /// Image-plane coordinates `(a, b)` µm of the centre of pixel `(px, py)`.
    #[inline]
    pub fn pixel_plane_um(&self, px: u32, py: u32) -> (f64, f64) {
        let c = &self.camera;
        let a = (f64::from(px) + 0.5 - f64::from(c.width) / 2.0 - c.pan_x_px) * self.pixel_um;
        let b = (f64::from(py) + 0.5 - f64::from(c.height) / 2.0 - c.pan_y_px) * self.pixel_um;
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

    /// The continuous pixel position `(x, y)` (pixel centres at `+½`) a world point projects to.
    pub fn project(&self, pos_in_world: DVec3) -> (f64, f64) {
        let c = &self.camera;
        let a = pos_in_world.dot(self.u) / self.pixel_um;
        let b = pos_in_world.dot(self.v) / self.pixel_um;
        (
            a + f64::from(c.width) / 2.0 + c.pan_x_px,
            b + f64::from(c.height) / 2.0 + c.pan_y_px,
        )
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
