//! The tool (or `--overlay` mesh) drawn into the software presentation's
//! image: what `overlay.vert`/`overlay.frag` do on the device, on the
//! host — the same projection (`cast_vulkan::present::overlay_params`),
//! each fragment at its pixel's centre depth-tested against the cast's
//! window depth less the same bias, then against the mesh's own nearer
//! fragments, shaded by the same rule. Written here because the viewer's
//! one other rasteriser is the device's: a window without Vulkan has none.

use grid::glam::{DMat4, DVec3, DVec4};
use grid::Camera;

/// Draws `triangles` in `color` into `rgb` (R, G, B bytes per pixel of
/// `camera`'s image), where they are nearer than `depth` (the cast's
/// window depth per pixel, 1 for a miss). Triangles reaching behind the
/// eye's near plane are left out (the device clips them instead).
pub fn draw(
    rgb: &mut [u8],
    depth: &[f32],
    camera: &Camera,
    triangles: &[[DVec3; 3]],
    color: [f32; 3],
) {
    let (w, h) = (camera.width as usize, camera.height as usize);
    if triangles.is_empty() || rgb.len() < 3 * w * h || depth.len() < w * h {
        return;
    }
    let params = cast_vulkan::present::overlay_params(camera, color);
    let m = DMat4::from_cols_array(&params.clip_from_world.map(f64::from));
    let bias = f64::from(params.misc[1]);
    let eye = camera.eye;
    let mut zbuf = vec![f64::INFINITY; w * h];
    for t in triangles {
        let clip: [DVec4; 3] = t.map(|p| m * p.extend(1.0));
        if clip.iter().any(|c| c.w <= 0.0 || c.z < -c.w) {
            continue;
        }
        // Window coordinates (y down, as Vulkan's) and depth.
        let win = clip.map(|c| {
            let n = c.truncate() / c.w;
            DVec3::new(
                (n.x + 1.0) * 0.5 * w as f64,
                (1.0 - n.y) * 0.5 * h as f64,
                (n.z + 1.0) * 0.5,
            )
        });
        let area = edge(win[0], win[1], win[2]);
        if area == 0.0 || !area.is_finite() {
            continue;
        }
        let normal = (t[1] - t[0]).cross(t[2] - t[0]).normalize_or_zero();
        let lo = win.iter().fold(DVec3::INFINITY, |a, &b| a.min(b));
        let hi = win.iter().fold(DVec3::NEG_INFINITY, |a, &b| a.max(b));
        let i0 = (lo.x - 0.5).ceil().max(0.0) as usize;
        let j0 = (lo.y - 0.5).ceil().max(0.0) as usize;
        let i1 = ((hi.x - 0.5).floor().min(w as f64 - 1.0)).max(-1.0) as isize;
        let j1 = ((hi.y - 0.5).floor().min(h as f64 - 1.0)).max(-1.0) as isize;
        for j in j0 as isize..=j1 {
            for i in i0 as isize..=i1 {
                let p = DVec3::new(i as f64 + 0.5, j as f64 + 0.5, 0.0);
                let b = [
                    edge(win[1], win[2], p) / area,
                    edge(win[2], win[0], p) / area,
                    edge(win[0], win[1], p) / area,
                ];
                if b.iter().any(|&x| x < 0.0) {
                    continue;
                }
                // Window depth is affine in window coordinates.
                let z = b[0] * win[0].z + b[1] * win[1].z + b[2] * win[2].z;
                let k = j as usize * w + i as usize;
                if z >= f64::from(depth[k]) - bias || z >= zbuf[k] {
                    continue;
                }
                zbuf[k] = z;
                // The point on the triangle (perspective-correct weights)
                // for the direction to the eye.
                let q = [0, 1, 2].map(|v| b[v] / clip[v].w);
                let s = q[0] + q[1] + q[2];
                let at = (t[0] * q[0] + t[1] * q[1] + t[2] * q[2]) / s;
                let g = normal.dot((eye - at).normalize_or_zero()).abs();
                let shade = 0.35 + 0.65 * g;
                for c in 0..3 {
                    let v = (f64::from(color[c]) * shade).clamp(0.0, 1.0);
                    rgb[3 * k + c] = (v * 255.0).round() as u8;
                }
            }
        }
    }
}

/// Twice the signed area of `a`, `b`, `c` in window x, y.
fn edge(a: DVec3, b: DVec3, c: DVec3) -> f64 {
    (b.x - a.x) * (c.y - a.y) - (b.y - a.y) * (c.x - a.x)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A square in front of a far cast surface is drawn over exactly the
    /// pixels it covers; behind a near one it is hidden; two squares
    /// overlap by their own depth.
    #[test]
    fn a_square_covers_its_pixels_and_is_hidden_behind_the_cast() {
        let camera = Camera {
            width: 80,
            height: 60,
            eye: DVec3::new(0.0, 0.0, 10.0),
            target: DVec3::ZERO,
            ..Camera::default()
        };
        let square = |z: f64, r: f64| -> Vec<[DVec3; 3]> {
            let c = [(-r, -r), (r, -r), (r, r), (-r, r)].map(|(x, y)| DVec3::new(x, y, z));
            vec![[c[0], c[1], c[2]], [c[0], c[2], c[3]]]
        };
        let n = 80 * 60;
        let far = vec![1.0f32; n];
        let mut rgb = vec![0u8; 3 * n];
        draw(&mut rgb, &far, &camera, &square(0.0, 1.0), [1.0, 0.0, 0.0]);
        let lit: Vec<usize> = (0..n).filter(|&k| rgb[3 * k] > 0).collect();
        // The square's pixels: the centres its projection covers.
        let want: Vec<usize> = (0..n)
            .filter(|&k| {
                let ray = camera.ray((k % 80) as u32, (k / 80) as u32);
                let p = ray.o + ray.d * (ray.o.z / -ray.d.z);
                p.x.abs() <= 1.0 && p.y.abs() <= 1.0
            })
            .collect();
        let differ = lit.iter().filter(|k| !want.contains(k)).count()
            + want.iter().filter(|k| !lit.contains(k)).count();
        assert!(
            !want.is_empty() && differ <= 2,
            "{} lit, {} want",
            lit.len(),
            want.len()
        );
        // Facing the eye (within 6° at the corners): bright, red only.
        assert!(lit
            .iter()
            .all(|&k| rgb[3 * k] >= 252 && rgb[3 * k + 1] == 0));
        // A cast surface nearer than the square hides it.
        let near = vec![camera.depth(5.0) as f32; n];
        let mut hidden = vec![0u8; 3 * n];
        draw(
            &mut hidden,
            &near,
            &camera,
            &square(0.0, 1.0),
            [1.0, 0.0, 0.0],
        );
        assert!(hidden.iter().all(|&c| c == 0));
        // A smaller square tilted by 60° (shaded darker) in front of the
        // first one shows on top of it, whichever comes first in the list.
        let (c, s) = (60f64.to_radians().cos(), 60f64.to_radians().sin());
        let tilted: Vec<[DVec3; 3]> = square(0.0, 0.8)
            .iter()
            .map(|t| t.map(|p| DVec3::new(p.x * c, p.y, 2.0 + p.x * s)))
            .collect();
        let mut images = Vec::new();
        for tilted_first in [true, false] {
            let big = square(0.0, 1.0);
            let all: Vec<[DVec3; 3]> = if tilted_first {
                tilted.iter().chain(&big).copied().collect()
            } else {
                big.iter().chain(&tilted).copied().collect()
            };
            let mut rgb = vec![0u8; 3 * n];
            draw(&mut rgb, &far, &camera, &all, [1.0, 0.0, 0.0]);
            let dark = (0..n)
                .filter(|&k| rgb[3 * k] > 0 && rgb[3 * k] < 200)
                .count();
            assert!(dark > 20, "the tilted square shows ({dark} pixels)");
            images.push(rgb);
        }
        assert!(images[0] == images[1]);
    }
}
