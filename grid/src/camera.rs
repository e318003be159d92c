//! The pinhole camera of docs/CONVENTIONS.md (OpenGL-compatible).

use glam::DVec3;
use std::fmt;

/// Pinhole camera: eye, target, up, vertical field of view, image size and
/// clip planes. Rays follow docs/CONVENTIONS.md exactly.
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
        }
    }
}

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
    /// `tan(fovy/2)`.
    pub th: f64,
    /// `W/H`.
    pub aspect: f64,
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
        if !(self.eye.is_finite() && self.target.is_finite() && self.up.is_finite()) {
            return err("eye, target and up must be finite");
        }
        if !(self.near > 0.0 && self.far > self.near && self.far.is_finite()) {
            return err("need 0 < near < far < inf");
        }
        if !(self.fovy_deg > 0.0 && self.fovy_deg < 180.0) {
            return err("fovy must be in (0, 180) degrees");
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

    /// The camera frame (`f`, `r`, `v`, `tan(fovy/2)`).
    pub fn frame(&self) -> CameraFrame {
        let f = (self.target - self.eye).normalize();
        let r = f.cross(self.up).normalize();
        let v = r.cross(f);
        CameraFrame {
            f,
            r,
            v,
            th: (self.fovy_deg.to_radians() / 2.0).tan(),
            aspect: self.width as f64 / self.height as f64,
        }
    }

    /// The unit ray direction through pixel (`i` = column, `j` = row).
    pub fn ray_dir(&self, i: u32, j: u32) -> DVec3 {
        self.frame().ray_dir(self.width, self.height, i, j)
    }

    /// OpenGL window depth of view depth `z` (1 for a miss).
    pub fn depth(&self, z: f64) -> f64 {
        if !z.is_finite() {
            return 1.0;
        }
        let (n, f) = (self.near, self.far);
        ((f + n) / (f - n) - 2.0 * f * n / ((f - n) * z) + 1.0) / 2.0
    }
}

impl CameraFrame {
    /// The unit ray direction through pixel (`i`, `j`) of a `w`×`h` image.
    #[inline]
    pub fn ray_dir(&self, w: u32, h: u32, i: u32, j: u32) -> DVec3 {
        (self.f + self.r * self.px(w, i) + self.v * self.py(h, j)).normalize()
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
