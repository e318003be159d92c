//! The camera of docs/CONVENTIONS.md (OpenGL-compatible): a pinhole, or an
//! orthographic view whose rays are parallel.

use glam::DVec3;
use std::fmt;

/// Camera: eye, target, up, vertical field of view (or the orthographic
/// view's height), image size and clip planes. Rays follow
/// docs/CONVENTIONS.md exactly.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Camera {
    /// Eye point (ray origin).
    pub eye: DVec3,
    /// Point looked at.
    pub target: DVec3,
    /// Up hint.
    pub up: DVec3,
    /// Vertical field of view in degrees.
    pub fovy_deg: f64,
    /// Image width in pixels.
    pub width: u32,
    /// Image height in pixels.
    pub height: u32,
    /// Near clip plane (view depth).
    pub near: f64,
    /// Far clip plane (view depth).
    pub far: f64,
    /// `Some(h)`: an orthographic view `h` scene units high (`fovy_deg` is
    /// then unused): pixel (i, j)'s ray starts at `eye + px·r + py·v` and
    /// runs along `f`; its `t` is measured from that origin and `z = t`.
    pub ortho: Option<f64>,
}

impl Default for Camera {
    /// The default benchmark camera of docs/CONVENTIONS.md.
    fn default() -> Self {
        Self {
            eye: DVec3::new(2.2, 1.8, 2.6),
            target: DVec3::ZERO,
            up: DVec3::Y,
            fovy_deg: 45.0,
            width: 1024,
            height: 768,
            near: 0.1,
            far: 100.0,
            ortho: None,
        }
    }
}

/// The most pixels an image may have: 8192 × 8192, whose hit buffer (28
/// bytes a pixel) is 1.9 GB. Checked before anything is allocated, for a
/// size given on the command line, in a scene file or read from a file.
pub const MAX_PIXELS: u64 = 1 << 26;

/// Why a camera cannot be used.
#[derive(Clone, Debug, PartialEq)]
pub struct CameraError(pub String);

impl fmt::Display for CameraError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "invalid camera: {}", self.0)
    }
}
impl std::error::Error for CameraError {}

/// The camera's orthonormal frame and the per-pixel ray generator.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct CameraFrame {
    /// Forward unit vector `f`.
    pub f: DVec3,
    /// Right unit vector `r`.
    pub r: DVec3,
    /// Up unit vector `v`.
    pub v: DVec3,
    /// `tan(fovy/2)`; half the view's height for an orthographic camera.
    pub th: f64,
    /// `W/H`.
    pub aspect: f64,
    /// The eye.
    pub eye: DVec3,
    /// Whether the view is orthographic (parallel rays from per-pixel
    /// origins).
    pub ortho: bool,
}

/// One pixel's ray: origin, unit direction and the clip interval of `t`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct PixelRay {
    /// Origin: the eye, or the pixel's point of the orthographic view plane.
    pub o: DVec3,
    /// Unit direction.
    pub d: DVec3,
    /// `t` at the near clip plane.
    pub t0: f64,
    /// `t` at the far clip plane.
    pub t1: f64,
}

impl Camera {
    /// Checks the camera: positive size, `0 < near < far`, a field of view in
    /// (0°, 180°), finite vectors, `eye ≠ target`, `up` not parallel to the
    /// view direction.
    pub fn validate(&self) -> Result<(), CameraError> {
        let err = |m: &str| Err(CameraError(m.into()));
        if self.width == 0 || self.height == 0 {
            return err("image size must be positive");
        }
        if self.width as u64 * self.height as u64 > MAX_PIXELS {
            return Err(CameraError(format!(
                "an image of {} x {} pixels is larger than the {MAX_PIXELS} pixels (8192 x 8192) allowed",
                self.width, self.height
            )));
        }
        if !(self.eye.is_finite() && self.target.is_finite() && self.up.is_finite()) {
            return err("eye, target and up must be finite");
        }
        if !(self.near > 0.0 && self.far > self.near && self.far.is_finite()) {
            return err("need 0 < near < far < inf");
        }
        match self.ortho {
            Some(h) if !(h > 0.0 && h.is_finite()) => {
                return err("the orthographic view's height must be positive and finite");
            }
            Some(_) => {}
            None if !(self.fovy_deg > 0.0 && self.fovy_deg < 180.0) => {
                return err("fovy must be in (0, 180) degrees");
            }
            None => {}
        }
        let f = self.target - self.eye;
        if f.length_squared() == 0.0 {
            return err("eye equals target");
        }
        if f.normalize().cross(self.up).length_squared() < 1e-24 || self.up == DVec3::ZERO {
            return err("up is parallel to the view direction");
        }
        Ok(())
    }

    /// The camera frame (`f`, `r`, `v`, `tan(fovy/2)` or half the
    /// orthographic height).
    pub fn frame(&self) -> CameraFrame {
        let f = (self.target - self.eye).normalize();
        let r = f.cross(self.up).normalize();
        let v = r.cross(f);
        CameraFrame {
            f,
            r,
            v,
            th: match self.ortho {
                Some(h) => h / 2.0,
                None => (self.fovy_deg.to_radians() / 2.0).tan(),
            },
            aspect: self.width as f64 / self.height as f64,
            eye: self.eye,
            ortho: self.ortho.is_some(),
        }
    }

    /// The unit ray direction through pixel (`i` = column, `j` = row).
    pub fn ray_dir(&self, i: u32, j: u32) -> DVec3 {
        self.frame().ray_dir(self.width, self.height, i, j)
    }

    /// The ray of pixel (`i`, `j`): origin, direction and clip interval.
    pub fn ray(&self, i: u32, j: u32) -> PixelRay {
        self.frame().ray(self, i, j)
    }

    /// A camera that fits box `b` in view: looking at its centre from the
    /// direction `back` (from the centre towards the eye), `up` up, the
    /// nearest eye on that line from which every corner of the box is
    /// inside the frustum with a margin of 5 %, near and far planes around
    /// the box; the default camera's size and field of view.
    pub fn framing(b: &crate::Aabb, back: DVec3, up: DVec3) -> Camera {
        let c = Camera::default();
        let centre = b.center();
        let back = back.normalize();
        let f = -back;
        let r = f.cross(up).normalize();
        let v = r.cross(f);
        let th = (c.fovy_deg.to_radians() / 2.0).tan();
        let aspect = c.width as f64 / c.height as f64;
        // A corner o (from the centre) at depth dist − o·back must have
        // |o·r| ≤ th·aspect·depth and |o·v| ≤ th·depth.
        let mut dist: f64 = 0.0;
        let mut reach: f64 = 0.0;
        for k in 0..8 {
            let corner = DVec3::new(
                if k & 1 == 0 { b.min.x } else { b.max.x },
                if k & 2 == 0 { b.min.y } else { b.max.y },
                if k & 4 == 0 { b.min.z } else { b.max.z },
            );
            let o = corner - centre;
            let along = o.dot(back);
            dist = dist
                .max(o.dot(r).abs() / (th * aspect) + along)
                .max(o.dot(v).abs() / th + along);
            reach = reach.max(o.length());
        }
        let dist = (dist * 1.05).max(reach * 1e-3).max(1e-9);
        Camera {
            eye: centre + back * dist,
            target: centre,
            up,
            near: (dist - reach * 1.1).max(dist * 1e-3),
            far: dist + reach * 1.1,
            ..c
        }
    }

    /// The default camera for a scene of box `b` that is not one of the
    /// unit-scale generators (a user's part): [`Camera::framing`] from the
    /// default camera's direction, Y up.
    pub fn fitting(b: &crate::Aabb) -> Camera {
        let d = Camera::default();
        Camera::framing(b, d.eye - d.target, d.up)
    }

    /// A point the out-of-core parts are ordered from (a BSP's front to
    /// back): the eye, or for parallel rays a point far behind the view
    /// plane, so that every ray meets the parts in the order seen from it.
    pub fn order_point(&self) -> DVec3 {
        match self.ortho {
            None => self.eye,
            Some(_) => self.eye - self.frame().f * 1e30,
        }
    }

    /// OpenGL window depth of view depth `z` (1 for a miss): perspective,
    /// or linear in `z` for an orthographic camera.
    pub fn depth(&self, z: f64) -> f64 {
        if !z.is_finite() {
            return 1.0;
        }
        let (n, f) = (self.near, self.far);
        match self.ortho {
            Some(_) => (z - n) / (f - n),
            None => ((f + n) / (f - n) - 2.0 * f * n / ((f - n) * z) + 1.0) / 2.0,
        }
    }
}

impl CameraFrame {
    /// The unit ray direction through pixel (`i`, `j`) of a `w`×`h` image.
    #[inline]
    pub fn ray_dir(&self, w: u32, h: u32, i: u32, j: u32) -> DVec3 {
        self.dir(self.px(w, i), self.py(h, j))
    }

    /// The ray of pixel (`i`, `j`) of `camera` (whose frame this is):
    /// [`Camera::ray`] with the frame computed once for many pixels.
    #[inline]
    pub fn ray(&self, camera: &Camera, i: u32, j: u32) -> PixelRay {
        let (px, py) = (self.px(camera.width, i), self.py(camera.height, j));
        let d = self.dir(px, py);
        let (t0, t1) = self.clip(camera, d);
        PixelRay {
            o: self.origin(px, py),
            d,
            t0,
            t1,
        }
    }

    /// The unit direction of the ray of weights (`px`, `py`): `f` for an
    /// orthographic camera.
    #[inline]
    pub fn dir(&self, px: f64, py: f64) -> DVec3 {
        if self.ortho {
            self.f
        } else {
            (self.f + self.r * px + self.v * py).normalize()
        }
    }

    /// The origin of the ray of weights (`px`, `py`): the eye, or
    /// `eye + px·r + py·v` for an orthographic camera.
    #[inline]
    pub fn origin(&self, px: f64, py: f64) -> DVec3 {
        if self.ortho {
            self.eye + self.r * px + self.v * py
        } else {
            self.eye
        }
    }

    /// The cosine of direction `d` to the view axis, which turns `t` into
    /// view depth `z`: exactly 1 for an orthographic camera.
    #[inline]
    pub fn cos_f(&self, d: DVec3) -> f64 {
        if self.ortho {
            1.0
        } else {
            d.dot(self.f)
        }
    }

    /// The clip interval `[t_near, t_far]` of direction `d`.
    #[inline]
    pub fn clip(&self, camera: &Camera, d: DVec3) -> (f64, f64) {
        let c = self.cos_f(d);
        (camera.near / c, camera.far / c)
    }

    /// [`CameraFrame::ray_dir`] of `L` rays at once, from their weights
    /// ([`CameraFrame::px`], [`CameraFrame::py`]), as x, y and z arrays:
    /// the same operations in loops over lanes that a compiler vectorises
    /// (the square root and division dominate a ray's setup), so the
    /// answers are bitwise `ray_dir`'s.
    #[inline(always)]
    pub fn dir_lanes<const L: usize>(&self, px: &[f64; L], py: &[f64; L]) -> [[f64; L]; 3] {
        let (f, r, u) = (self.f, self.r, self.v);
        let mut out = [[0.0; L]; 3];
        if self.ortho {
            return [[f.x; L], [f.y; L], [f.z; L]];
        }
        for l in 0..L {
            // (f + r·px + v·py).normalize(), glam's order of operations.
            let vx = f.x + r.x * px[l] + u.x * py[l];
            let vy = f.y + r.y * px[l] + u.y * py[l];
            let vz = f.z + r.z * px[l] + u.z * py[l];
            let rl = 1.0 / (vx * vx + vy * vy + vz * vz).sqrt();
            out[0][l] = vx * rl;
            out[1][l] = vy * rl;
            out[2][l] = vz * rl;
        }
        out
    }

    /// The right-vector weight of column `i` of a `w`-pixel-wide image in
    /// [`CameraFrame::ray_dir`] (a packet caster computes it once per
    /// column).
    #[inline]
    pub fn px(&self, w: u32, i: u32) -> f64 {
        (2.0 * (i as f64 + 0.5) / w as f64 - 1.0) * self.th * self.aspect
    }

    /// The up-vector weight of row `j` of an `h`-pixel-high image in
    /// [`CameraFrame::ray_dir`].
    #[inline]
    pub fn py(&self, h: u32, j: u32) -> f64 {
        (1.0 - 2.0 * (j as f64 + 0.5) / h as f64) * self.th
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A scene file's camera size skipped the check `--size` had (a 40 GB
    /// hit buffer was allocated).
    #[test]
    fn a_camera_larger_than_the_pixel_limit_is_invalid_wherever_it_comes_from() {
        let c = |width, height| Camera {
            width,
            height,
            ..Camera::default()
        };
        assert!(c(8192, 8192).validate().is_ok());
        let e = c(8192, 8193).validate().unwrap_err();
        assert!(e.0.contains("8192 x 8193"), "{e}");
        assert!(c(100_000, 100_000).validate().is_err());
        assert!(c(u32::MAX, u32::MAX).validate().is_err());
    }

    #[test]
    fn lane_directions_are_bitwise_ray_dir() {
        let cam = Camera {
            width: 37,
            height: 29,
            fovy_deg: 71.0,
            eye: DVec3::new(0.3, -2.1, 3.7),
            ..Camera::default()
        };
        let frame = cam.frame();
        for j in 0..cam.height {
            for i0 in (0..cam.width).step_by(8) {
                let px: [f64; 8] = std::array::from_fn(|l| frame.px(cam.width, i0 + l as u32));
                let [x, y, z] = frame.dir_lanes(&px, &[frame.py(cam.height, j); 8]);
                for l in 0..8 {
                    let i = i0 + l as u32;
                    if i < cam.width {
                        assert_eq!(DVec3::new(x[l], y[l], z[l]), cam.ray_dir(i, j));
                    }
                }
            }
        }
    }

    #[test]
    fn centre_ray_looks_at_target_and_corners_are_symmetric() {
        let c = Camera {
            width: 3,
            height: 3,
            ..Camera::default()
        };
        let d = c.ray_dir(1, 1);
        assert!((d - c.frame().f).length() < 1e-15);
        let a = c.ray_dir(0, 0);
        let b = c.ray_dir(2, 2);
        let fr = c.frame();
        assert!((a.dot(fr.r) + b.dot(fr.r)).abs() < 1e-15);
        assert!(a.dot(fr.v) > 0.0, "row 0 is the top");
    }

    #[test]
    fn depth_is_zero_at_near_and_one_at_far() {
        let c = Camera::default();
        assert!(c.depth(c.near).abs() < 1e-12);
        assert!((c.depth(c.far) - 1.0).abs() < 1e-12);
        assert_eq!(c.depth(f64::INFINITY), 1.0);
    }

    #[test]
    fn orthographic_rays_are_parallel_from_the_view_plane() {
        let c = Camera {
            width: 8,
            height: 4,
            ortho: Some(2.0),
            eye: DVec3::new(1.0, 2.0, 10.0),
            target: DVec3::new(1.0, 2.0, 0.0),
            up: DVec3::Y,
            ..Camera::default()
        };
        let f = c.frame();
        assert_eq!((f.f, f.r, f.v, f.th), (-DVec3::Z, DVec3::X, DVec3::Y, 1.0));
        // Pixel (i, j)'s origin: 2·(i + ½)/W − 1 of the half width (2),
        // 1 − 2·(j + ½)/H of the half height (1).
        for (i, j, x, y) in [(0, 0, -1.75, 0.75), (7, 3, 1.75, -0.75), (4, 1, 0.25, 0.25)] {
            let r = c.ray(i, j);
            assert_eq!(r.d, -DVec3::Z);
            assert!(
                (r.o - DVec3::new(1.0 + x, 2.0 + y, 10.0)).length() < 1e-15,
                "{r:?}"
            );
            assert_eq!((r.t0, r.t1), (c.near, c.far), "t is view depth");
        }
        // Window depth is linear in z; the BSP order point lies behind.
        assert_eq!(c.depth(c.near), 0.0);
        assert_eq!(c.depth(c.far), 1.0);
        assert!((c.depth((c.near + c.far) / 2.0) - 0.5).abs() < 1e-15);
        assert!(c.order_point().z > 1e29);
        for bad in [0.0, -1.0, f64::INFINITY, f64::NAN] {
            let e = Camera {
                ortho: Some(bad),
                ..c
            }
            .validate()
            .unwrap_err();
            assert!(e.0.contains("orthographic"), "{e}");
        }
        // The field of view does not matter to an orthographic camera.
        assert!(Camera { fovy_deg: 0.0, ..c }.validate().is_ok());
    }

    #[test]
    fn a_fitting_camera_sees_every_corner_of_the_box() {
        let b = crate::Aabb::new(
            DVec3::new(100.0, -40.0, 3.0),
            DVec3::new(303.0, 265.0, 60.0),
        );
        let c = Camera::fitting(&b);
        assert!(c.validate().is_ok());
        let f = c.frame();
        for k in 0..8 {
            let p = DVec3::new(
                if k & 1 == 0 { b.min.x } else { b.max.x },
                if k & 2 == 0 { b.min.y } else { b.max.y },
                if k & 4 == 0 { b.min.z } else { b.max.z },
            );
            let o = p - c.eye;
            let z = o.dot(f.f);
            assert!(z > c.near && z < c.far, "corner {k}: depth {z}");
            assert!(o.dot(f.r).abs() <= f.th * f.aspect * z, "corner {k}");
            assert!(o.dot(f.v).abs() <= f.th * z, "corner {k}");
        }
        // From the default camera's side.
        let d = Camera::default();
        assert!(
            (c.eye - c.target)
                .normalize()
                .dot((d.eye - d.target).normalize())
                > 1.0 - 1e-12
        );
    }

    #[test]
    fn invalid_cameras_are_rejected() {
        let base = Camera::default();
        for bad in [
            Camera { width: 0, ..base },
            Camera { near: 0.0, ..base },
            Camera { far: 0.05, ..base },
            Camera {
                fovy_deg: 180.0,
                ..base
            },
            Camera {
                target: base.eye,
                ..base
            },
            Camera {
                up: base.target - base.eye,
                ..base
            },
        ] {
            assert!(bad.validate().is_err(), "{bad:?}");
        }
        assert!(base.validate().is_ok());
    }
}
