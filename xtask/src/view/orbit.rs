//! Orbit, pan and zoom: the viewer's camera around a target point.

use grid::glam::DVec3;
use grid::Camera;

/// Radians per pixel of drag.
const TURN: f64 = 0.006;
/// Most pitch, short of the poles (the up vector must not be the view).
const MAX_PITCH: f64 = 1.55;

/// A camera orbiting `target` at `distance`, `yaw` about +y from +z,
/// `pitch` above the horizontal.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Orbit {
    /// The point looked at.
    pub target: DVec3,
    /// Distance from the eye to the target.
    pub distance: f64,
    /// Angle about +y, radians.
    pub yaw: f64,
    /// Angle above the xz plane, radians.
    pub pitch: f64,
}

impl Orbit {
    /// The orbit through `camera`'s eye and target (the up vector is +y).
    pub fn from_camera(camera: &Camera) -> Self {
        let d = camera.eye - camera.target;
        let distance = d.length().max(1e-9);
        Self {
            target: camera.target,
            distance,
            yaw: d.x.atan2(d.z),
            pitch: (d.y / distance)
                .clamp(-1.0, 1.0)
                .asin()
                .clamp(-MAX_PITCH, MAX_PITCH),
        }
    }

    /// The eye position.
    pub fn eye(&self) -> DVec3 {
        let (sy, cy) = self.yaw.sin_cos();
        let (sp, cp) = self.pitch.sin_cos();
        self.target + self.distance * DVec3::new(cp * sy, sp, cp * cy)
    }

    /// Writes eye, target and up into `camera` (size, fovy and clip planes
    /// stay).
    pub fn apply(&self, camera: &mut Camera) {
        camera.eye = self.eye();
        camera.target = self.target;
        camera.up = DVec3::Y;
    }

    /// Turns by a drag of `dx`, `dy` pixels (right and down positive).
    pub fn rotate(&mut self, dx: f64, dy: f64) {
        self.yaw -= dx * TURN;
        self.pitch = (self.pitch + dy * TURN).clamp(-MAX_PITCH, MAX_PITCH);
    }

    /// Moves the target with the picture: a drag of `dx`, `dy` pixels moves
    /// the target plane by as much on screen.
    pub fn pan(&mut self, camera: &Camera, dx: f64, dy: f64) {
        let f = camera.frame();
        let per_pixel = 2.0 * self.distance * f.th / camera.height.max(1) as f64;
        self.target += (-dx * f.r + dy * f.v) * per_pixel;
    }

    /// Zooms by `steps` wheel steps (positive: closer), 10 % per step.
    pub fn zoom(&mut self, steps: f64) {
        self.distance = (self.distance * 0.9f64.powf(steps)).clamp(1e-6, 1e9);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn close(a: DVec3, b: DVec3) -> bool {
        (a - b).length() < 1e-9
    }

    #[test]
    fn the_orbit_of_a_camera_gives_back_its_eye() {
        let c = Camera::default();
        let o = Orbit::from_camera(&c);
        assert!(close(o.eye(), c.eye), "{} vs {}", o.eye(), c.eye);
        let mut d = c;
        o.apply(&mut d);
        assert!(close(d.eye, c.eye) && d.target == c.target);
    }

    #[test]
    fn rotate_keeps_the_distance_and_clamps_at_the_poles() {
        let mut o = Orbit::from_camera(&Camera::default());
        let r = o.distance;
        o.rotate(120.0, -40.0);
        assert!(((o.eye() - o.target).length() - r).abs() < 1e-9);
        o.rotate(0.0, 1e6);
        assert_eq!(o.pitch, MAX_PITCH);
        // A horizontal drag to the right turns the eye to the left of the
        // target as seen from above: yaw decreases.
        let y = o.yaw;
        o.rotate(10.0, 0.0);
        assert!(o.yaw < y);
    }

    #[test]
    fn pan_moves_the_target_in_the_view_plane_and_zoom_scales_the_distance() {
        let c = Camera::default();
        let mut o = Orbit::from_camera(&c);
        let t = o.target;
        o.pan(&c, 100.0, 0.0);
        let moved = o.target - t;
        assert!(moved.dot(c.frame().f).abs() < 1e-9, "in the view plane");
        assert!(
            moved.dot(c.frame().r) < 0.0,
            "drag right: the scene follows the mouse"
        );
        let d = o.distance;
        o.zoom(1.0);
        assert!((o.distance - 0.9 * d).abs() < 1e-12);
        o.zoom(-2.0);
        assert!(o.distance > d);
    }
}
