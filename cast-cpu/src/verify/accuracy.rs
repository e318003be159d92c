//! The accuracy measure: wrong pixels of a hit buffer against a reference,
//! with grazing pixels found and reported separately.
//!
//! # Tolerance (derived)
//! A caster in precision `S` computes `t` from coordinates of magnitude at
//! most `M = |eye|∞ + t + E` (`E`: the scene's extent; an orthographic
//! camera adds the spread of its ray origins): the ray direction
//! (normalisation, ~6 roundings), the offset to the vertices (1), the shear
//! (2), the edge functions (3), the scaled distance (3) and the division
//! (1) — 16 roundings, each of relative size `ε/2`. We allow twice that,
//! `|Δt| ≤ γ_S(32)·M`, with `S` the coarser precision of the two buffers.
//! The distance to the face's plane divided by the ray's `cos θ` against
//! the face's normal amplifies the error by `1/cos θ`: a pixel's tolerance
//! grows by that factor ([`Allowance::oblique`], at most [`OBLIQUE_MAX`]),
//! `tan θ` read off the reference's own nudged rays (below: a nudge of `δ`
//! moves the distance to a plane met at `θ` by `t·δ·tan θ`). Rays nearly
//! parallel to a face are the grazing pixels, excluded.
//!
//! # Grazing pixels
//! A pixel is grazing when the reference answer changes for a ray nudged by
//! [`NUDGE`] radians in any of four directions: hit becomes miss or back, or
//! `t` jumps by more than `64·NUDGE·t` (a nudge moves the hit on a plane
//! met at angle θ by about `t·NUDGE·tan θ`, so a larger change is another
//! surface, or a face met within 0.9° of parallel). Such a ray passes within
//! a hair of an edge or along a face, where any finite precision may
//! legitimately differ. An orthographic camera's rays are all parallel:
//! they are moved sideways by `NUDGE·(|eye|∞ + E)` instead, along the
//! diagonals of right and up as well (a ray along the edge of two faces
//! parallel to the view stays in one of them under a nudge along one axis).

use crate::frame;
use crate::verify::reference::Reference;
use grid::{Camera, Hit, HitBuffer, PixelRay, Precision};
use std::sync::Mutex;

/// The nudge angle of the grazing test: 10⁻⁵ rad, about 100 times the
/// angular error of an f32 unit direction and 1 % of a pixel at
/// 1024×768 and 45°.
pub const NUDGE: f64 = 1e-5;

/// The most a face's incidence widens a pixel's depth tolerance: `1/cos θ`
/// up to θ ≈ 86.4° (a nudged ray's distance changing by up to 64 times
/// its move is still one face; beyond that the pixel is grazing).
pub const OBLIQUE_MAX: f64 = 16.0;

/// What a reference frame allows each pixel: whether it is grazing (either
/// answer may be right), and by how much the incidence of the face its
/// ray meets widens the depth tolerance.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Allowance {
    /// The grazing pixels.
    pub grazing: Vec<bool>,
    /// Per pixel, `1/cos θ` of the face the reference ray meets, from 1
    /// (head-on, a miss, a grazing pixel) to [`OBLIQUE_MAX`].
    pub oblique: Vec<f32>,
}

impl Allowance {
    /// `n` pixels, none grazing, every face met head-on.
    pub fn none(n: usize) -> Self {
        Self {
            grazing: vec![false; n],
            oblique: vec![1.0; n],
        }
    }
}

/// The depth tolerance.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Tolerance {
    /// Relative factor `γ_S(32)`.
    pub rel: f64,
    /// `|eye|∞ + E`.
    pub base: f64,
}

impl Tolerance {
    /// The tolerance for comparing buffers cast in `precision` (the coarser
    /// of the two) with `camera` on a scene of extent `extent`.
    pub fn new(precision: Precision, camera: &Camera, extent: f64) -> Self {
        let rel = match precision {
            Precision::F32 => <f32 as grid::Real>::gamma_bound(32) as f64,
            Precision::F64 => <f64 as grid::Real>::gamma_bound(32),
        };
        // An orthographic camera's origins lie up to half its view's
        // diagonal from the eye.
        let spread = match camera.ortho {
            Some(_) => {
                let f = camera.frame();
                f.th * (1.0 + f.aspect)
            }
            None => 0.0,
        };
        Self {
            rel,
            base: camera.eye.abs().max_element() + spread + extent,
        }
    }

    /// Whether two distances agree.
    pub fn same(&self, a: f64, b: f64) -> bool {
        self.same_at(a, b, 1.0)
    }

    /// Whether two distances to a face met with `oblique` = `1/cos θ`
    /// agree.
    pub fn same_at(&self, a: f64, b: f64, oblique: f64) -> bool {
        (a - b).abs() <= self.rel * (self.base + a.abs().max(b.abs())) * oblique
    }
}

/// Disagreements of a buffer with a reference.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Accuracy {
    /// Pixels compared.
    pub pixels: usize,
    /// Hit in one, miss in the other.
    pub hit_miss: usize,
    /// Both hit, `t` beyond the tolerance.
    pub depth: usize,
    /// Grazing pixels (0 when no grazing mask was given).
    pub grazing: usize,
    /// Wrong pixels (hit/miss or depth) that are not grazing.
    pub wrong: usize,
    /// Wrong pixels that are grazing.
    pub wrong_grazing: usize,
    /// The first [`LISTED_WRONG`] wrong pixels outside the grazing set, in
    /// raster order, as pixel indices (`y * width + x`); [`u32::MAX`] past
    /// the last (see [`Accuracy::listed_wrong`]).
    pub first_wrong: [u32; LISTED_WRONG],
}

/// How many wrong pixels an [`Accuracy`] lists by position.
pub const LISTED_WRONG: usize = 16;

impl Default for Accuracy {
    fn default() -> Self {
        Self {
            pixels: 0,
            hit_miss: 0,
            depth: 0,
            grazing: 0,
            wrong: 0,
            wrong_grazing: 0,
            first_wrong: [u32::MAX; LISTED_WRONG],
        }
    }
}

impl Accuracy {
    /// Wrong pixels outside the grazing set, as a percentage.
    pub fn wrong_percent(&self) -> f64 {
        100.0 * self.wrong as f64 / self.pixels.max(1) as f64
    }

    /// The listed wrong pixels (at most [`LISTED_WRONG`]), as indices.
    pub fn listed_wrong(&self) -> impl Iterator<Item = u32> + '_ {
        self.first_wrong
            .iter()
            .copied()
            .take_while(|&i| i != u32::MAX)
    }

    /// The listed wrong pixels as `[x, y]` in an image `width` wide.
    pub fn listed_wrong_xy(&self, width: u32) -> Vec<[u32; 2]> {
        self.listed_wrong()
            .map(|i| [i % width, i / width])
            .collect()
    }
}

/// Compares `test` with `reference` pixel by pixel.
pub fn compare(
    test: &HitBuffer,
    reference: &HitBuffer,
    tol: &Tolerance,
    allowance: Option<&Allowance>,
) -> Accuracy {
    assert_eq!(
        (test.width, test.height),
        (reference.width, reference.height),
        "image sizes differ"
    );
    let mut a = Accuracy {
        pixels: test.len(),
        ..Accuracy::default()
    };
    for i in 0..test.len() {
        let g = allowance.is_some_and(|m| m.grazing[i]);
        let oblique = allowance.map_or(1.0, |m| m.oblique[i] as f64);
        a.grazing += usize::from(g);
        let (ht, hr) = (
            test.triangle[i] != u32::MAX,
            reference.triangle[i] != u32::MAX,
        );
        let wrong = if ht != hr {
            a.hit_miss += 1;
            true
        } else if ht && !tol.same_at(test.t[i] as f64, reference.t[i] as f64, oblique) {
            a.depth += 1;
            true
        } else {
            false
        };
        if wrong {
            if g {
                a.wrong_grazing += 1;
            } else {
                if a.wrong < LISTED_WRONG {
                    a.first_wrong[a.wrong] = i as u32;
                }
                a.wrong += 1;
            }
        }
    }
    a
}

/// The reference answer of a pixel's ray, whether it is grazing (the
/// answer changes under a nudge of [`NUDGE`] radians along ±right and ±up,
/// see the module documentation), and `1/cos θ` of the face it meets
/// ([`Allowance::oblique`]: from the largest change of distance of the
/// nudges over their move, `tan θ`). An orthographic camera's parallel
/// rays are nudged sideways instead, by `NUDGE` times the tolerance's
/// scale, along the diagonals too.
pub fn trace_grazing(
    reference: &Reference,
    camera: &Camera,
    tol: &Tolerance,
    ray: &PixelRay,
) -> (Option<Hit>, bool, f64) {
    let f = camera.frame();
    let centre = reference.trace_ray(ray);
    let shift = NUDGE * tol.base;
    // Parallel rays along an edge of two faces parallel to the view axis
    // (a top view of a box's corner) stay in a face under a nudge along r
    // or v alone: the diagonals too.
    let offsets = [
        f.r,
        -f.r,
        f.v,
        -f.v,
        (f.r + f.v).normalize(),
        (f.r - f.v).normalize(),
        (f.v - f.r).normalize(),
        -(f.r + f.v).normalize(),
    ];
    let offsets = &offsets[..if f.ortho { 8 } else { 4 }];
    let mut tan = 0.0f64;
    let grazing = offsets.iter().any(|off| {
        let (nudged, moved) = if f.ortho {
            (
                reference.trace(ray.o + *off * shift, ray.d, ray.t0, ray.t1),
                shift,
            )
        } else {
            let dn = (ray.d + *off * NUDGE).normalize();
            let (n0, n1) = f.clip(camera, dn);
            (
                reference.trace(ray.o, dn, n0, n1),
                NUDGE * centre.map_or(0.0, |h| h.t),
            )
        };
        match (centre, nudged) {
            (None, None) => false,
            (Some(a), Some(b)) => {
                let dt = (a.t - b.t).abs();
                if moved > 0.0 {
                    tan = tan.max(dt / moved);
                }
                !tol.same(a.t, b.t) && dt > 64.0 * moved
            }
            _ => true,
        }
    });
    let oblique = if grazing {
        1.0
    } else {
        tan.hypot(1.0).min(OBLIQUE_MAX)
    };
    (centre, grazing, oblique)
}

/// The allowance of a frame ([`trace_grazing`] of every pixel): its
/// grazing pixels, whose reference answer changes under a nudge of
/// [`NUDGE`] radians along ±right and ±up, and each pixel's incidence.
pub fn allowance(
    reference: &Reference,
    camera: &Camera,
    tol: &Tolerance,
    threads: usize,
) -> Allowance {
    let n = camera.width as usize * camera.height as usize;
    let out = Mutex::new(Allowance::none(n));
    frame::frame(
        camera,
        threads,
        || (),
        |_, i, j, ray| {
            let (centre, grazing, oblique) = trace_grazing(reference, camera, tol, ray);
            if grazing || oblique > 1.0 {
                let k = (j * camera.width + i) as usize;
                let mut a = out.lock().unwrap_or_else(|e| e.into_inner());
                a.grazing[k] = grazing;
                a.oblique[k] = oblique as f32;
            }
            centre
        },
    );
    out.into_inner().unwrap_or_else(|e| e.into_inner())
}

#[cfg(test)]
mod tests {
    use super::*;
    use grid::glam::DVec3;

    /// The centre ray of a view along −z meets a stock turned by `α` about
    /// y at incidence `α`: its allowance is `1/cos α` (the nudges read
    /// `tan α` off the face), up to the cap, and a depth off by three
    /// times the tolerance passes there and fails head-on.
    #[test]
    fn a_face_met_obliquely_widens_its_pixels_tolerance() {
        for (deg, want) in [(0.0f64, 1.0f64), (40.0, 1.305), (60.0, 2.0), (75.0, 3.864)] {
            let a = deg.to_radians();
            let stock = grid::Mesh::cuboid(DVec3::new(-5.0, -1.0, -1.0), DVec3::ONE.with_x(5.0))
                .transformed(|p| {
                    DVec3::new(
                        p.x * a.cos() + p.z * a.sin(),
                        p.y,
                        -p.x * a.sin() + p.z * a.cos(),
                    )
                });
            let scene = grid::Scene::new("turned", stock, "stock").unwrap();
            let camera = Camera {
                eye: DVec3::new(0.0, 0.0, 8.0),
                target: DVec3::ZERO,
                width: 9,
                height: 9,
                ..Camera::default()
            };
            let reference = Reference::for_scene(&scene, &camera);
            let tol = Tolerance::new(Precision::F32, &camera, 10.0);
            let (hit, grazing, oblique) =
                trace_grazing(&reference, &camera, &tol, &camera.ray(4, 4));
            let hit = hit.expect("the centre ray meets the stock");
            assert!(!grazing, "{deg}°");
            assert!(
                (oblique - want).abs() < 0.01 * want,
                "{deg}°: {oblique} against {want}"
            );
            let off = hit.t + 3.0 * tol.rel * (tol.base + hit.t);
            assert_eq!(tol.same_at(hit.t, off, oblique), want > 3.1, "{deg}°");
            assert!(!tol.same(hit.t, off), "{deg}°");
            let frame = allowance(&reference, &camera, &tol, 2);
            assert_eq!(
                frame.oblique[4 * 9 + 4] as f64,
                oblique as f32 as f64,
                "{deg}°"
            );
        }
        assert_eq!(Allowance::none(3).oblique, [1.0; 3]);
    }

    /// The listed wrong pixels are the first wrong ones outside the grazing
    /// set, in raster order, at most `LISTED_WRONG` of them.
    #[test]
    fn wrong_pixels_are_listed_in_raster_order_outside_the_grazing_set() {
        let (w, h) = (12u32, 6u32);
        let reference = HitBuffer::new(w, h);
        let mut test = reference.clone();
        let mut grazing = Allowance::none((w * h) as usize);
        // Every third pixel hits in the test only; pixel 3 is grazing.
        for i in (0..(w * h) as usize).step_by(3) {
            test.triangle[i] = 1;
            test.t[i] = 1.0;
        }
        grazing.grazing[3] = true;
        let tol = Tolerance {
            rel: 1e-6,
            base: 1.0,
        };
        let a = compare(&test, &reference, &tol, Some(&grazing));
        assert_eq!(a.wrong, 23);
        assert_eq!(a.wrong_grazing, 1);
        let listed: Vec<u32> = a.listed_wrong().collect();
        let expected: Vec<u32> = (0..w * h)
            .step_by(3)
            .filter(|&i| i != 3)
            .take(LISTED_WRONG)
            .collect();
        assert_eq!(listed.len(), LISTED_WRONG);
        assert_eq!(listed, expected);
        assert_eq!(a.listed_wrong_xy(w)[..2], [[0, 0], [6, 0]]);
        assert_eq!(
            compare(&reference, &reference, &tol, None)
                .listed_wrong()
                .count(),
            0
        );
    }
}
