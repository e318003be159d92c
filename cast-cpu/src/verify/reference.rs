//! Exact references for the accuracy measure: the oracle per ray, and an
//! analytic Menger sponge (a 3D DDA over the level-L lattice of the cube,
//! in f64, with the sponge's digit rule — no triangles at all).

use crate::count::events::visible_crossing;
use crate::count::origin::{counter_at, counter_by_parity};
use crate::frame;
use crate::ray::records::triangle_records;
use crate::ray::tri::{watertight, WatertightRay};
use grid::flat::{TriRecord, TRI_FLAG_STOCK};
use grid::glam::DVec3;
use grid::{Camera, Hit, HitBuffer, PixelRay, Scene, V3};

/// Something that answers a single ray exactly.
pub enum Reference {
    /// Every triangle, global counting (any scene).
    Oracle {
        /// The scene's triangles in f64.
        tris: Vec<TriRecord<f64>>,
        /// The counter at the eye, or `None`: at each ray's origin (an
        /// orthographic camera's), by a parity ray over `tris`.
        eye_counter: Option<i32>,
    },
    /// The analytic level-L Menger sponge (for `menger:L` and
    /// `menger-flush:L`, whose solids are the same).
    Menger {
        /// Level.
        level: u32,
    },
}

impl Reference {
    /// The oracle for `scene` seen by `camera`.
    pub fn oracle(scene: &Scene, camera: &Camera) -> Self {
        Reference::Oracle {
            tris: triangle_records::<f64>(scene),
            eye_counter: camera
                .ortho
                .is_none()
                .then(|| counter_at(scene, camera.eye)),
        }
    }

    /// The best exact reference for a scene seen by `camera`: analytic for
    /// Menger scenes (by name), the oracle otherwise.
    pub fn for_scene(scene: &Scene, camera: &Camera) -> Self {
        let level = ["menger:", "menger-flush:"]
            .iter()
            .find_map(|p| scene.name.strip_prefix(p))
            .and_then(|l| l.parse::<u32>().ok());
        match level {
            Some(level) if scene.structure_count() == 1 + 3 * (8usize.pow(level) - 1) / 7 => {
                Reference::Menger { level }
            }
            _ => Reference::oracle(scene, camera),
        }
    }

    /// The visible hit of a pixel's ray.
    pub fn trace_ray(&self, ray: &PixelRay) -> Option<Hit> {
        self.trace(ray.o, ray.d, ray.t0, ray.t1)
    }

    /// The visible hit of the ray from `o` (the eye, or with an
    /// orthographic camera a point of its view plane) along unit `d` with
    /// view depth clip `[t0, t1]` (as ray parameters).
    pub fn trace(&self, o: DVec3, d: DVec3, t0: f64, t1: f64) -> Option<Hit> {
        match self {
            Reference::Oracle { tris, eye_counter } => {
                let counter = eye_counter.unwrap_or_else(|| {
                    counter_by_parity(o, tris.iter().map(|r| (r.structure, *r)))
                });
                oracle_ray(tris, counter, o, d, t0, t1)
            }
            Reference::Menger { level } => menger_ray(*level, o, d, t0, t1).map(|t| Hit {
                t,
                triangle: 0,
                structure: 0,
                u: 0.0,
                v: 0.0,
            }),
        }
    }

    /// A whole frame (the reference hit buffer). Menger hits carry
    /// triangle and structure 0: only hit/miss and depth are meaningful.
    pub fn frame(&self, camera: &Camera, threads: usize) -> HitBuffer {
        frame::frame(camera, threads, || (), |_, _, _, ray| self.trace_ray(ray))
    }
}

fn oracle_ray(
    tris: &[TriRecord<f64>],
    eye_counter: i32,
    o: DVec3,
    d: DVec3,
    t0: f64,
    t1: f64,
) -> Option<Hit> {
    let wray = WatertightRay::new(V3::from_dvec3(o), V3::from_dvec3(d));
    let mut events: Vec<(f64, bool, u32, f64, f64)> = tris
        .iter()
        .filter_map(|tri| {
            let h = watertight(&wray, tri)?;
            (h.t > 0.0).then_some((
                h.t,
                (tri.flags & TRI_FLAG_STOCK != 0) == h.front,
                tri.id,
                h.u,
                h.v,
            ))
        })
        .collect();
    let (t, _, id, u, v) =
        visible_crossing(&mut events, eye_counter, o.abs().max_element(), (t0, t1))?;
    Some(Hit {
        t,
        triangle: id,
        structure: tris[id as usize].structure,
        u,
        v,
    })
}

/// Whether lattice cell (i, j, k) of the level-`level` sponge is solid: no
/// base-3 digit position where two of its coordinates are both 1.
pub fn menger_solid(level: u32, mut i: u64, mut j: u64, mut k: u64) -> bool {
    for _ in 0..level {
        let ones = u8::from(i % 3 == 1) + u8::from(j % 3 == 1) + u8::from(k % 3 == 1);
        if ones >= 2 {
            return false;
        }
        i /= 3;
        j /= 3;
        k /= 3;
    }
    true
}

/// The exact visible hit on the level-`level` sponge in `[-1, 1]³`: the
/// first entry into solid material along the ray within `[t0, t1]` (a ray
/// that starts inside material at `t0` sees the next re-entry, as the
/// counting casters do).
pub fn menger_ray(level: u32, o: DVec3, d: DVec3, t0: f64, t1: f64) -> Option<f64> {
    let inv = DVec3::ONE / d;
    let a = (DVec3::splat(-1.0) - o) * inv;
    let b = (DVec3::ONE - o) * inv;
    let enter = a.min(b).max_element();
    let leave = a.max(b).min_element();
    let start = enter.max(t0);
    let end = leave.min(t1);
    if start.partial_cmp(&end).is_none_or(|o| o.is_gt()) {
        return None;
    }
    let n = 3u64.pow(level) as i64;
    let h = 2.0 / n as f64;
    let p = o + d * start;
    let mut cell = [0i64; 3];
    let mut step = [0i64; 3];
    let mut t_next = [f64::INFINITY; 3];
    let mut t_delta = [f64::INFINITY; 3];
    for k in 0..3 {
        cell[k] = (((p[k] + 1.0) / h).floor() as i64).clamp(0, n - 1);
        if d[k] > 0.0 {
            step[k] = 1;
            t_next[k] = (-1.0 + (cell[k] + 1) as f64 * h - o[k]) * inv[k];
            t_delta[k] = h * inv[k];
        } else if d[k] < 0.0 {
            step[k] = -1;
            t_next[k] = (-1.0 + cell[k] as f64 * h - o[k]) * inv[k];
            t_delta[k] = -h * inv[k];
        }
    }
    let solid = |c: &[i64; 3]| menger_solid(level, c[0] as u64, c[1] as u64, c[2] as u64);
    // Entering the cube from outside starts outside material; a near plane
    // inside the cube starts in whatever the first cell is.
    let mut in_material = start > enter && solid(&cell);
    let mut t = start;
    loop {
        let s = solid(&cell);
        if s && !in_material {
            return Some(t);
        }
        in_material = s;
        let k = (0..3)
            .min_by(|&x, &y| t_next[x].total_cmp(&t_next[y]))
            .unwrap();
        t = t_next[k];
        if t > end {
            return None;
        }
        cell[k] += step[k];
        if cell[k] < 0 || cell[k] >= n {
            return None;
        }
        t_next[k] += t_delta[k];
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn menger_digit_rule() {
        assert!(menger_solid(1, 0, 0, 0));
        assert!(!menger_solid(1, 1, 1, 0));
        assert!(menger_solid(1, 1, 0, 2));
        assert!(!menger_solid(2, 4, 4, 0), "level-2 centre of a face cell");
        assert!(!menger_solid(2, 3, 4, 1), "digits (0,1,1) at position 0");
        let count = (0..9u64)
            .flat_map(|i| (0..9u64).flat_map(move |j| (0..9u64).map(move |k| (i, j, k))))
            .filter(|&(i, j, k)| menger_solid(2, i, j, k))
            .count();
        assert_eq!(count, 400, "20² cubes at level 2");
    }

    #[test]
    fn menger_ray_sees_faces_and_tunnels() {
        let o = DVec3::new(0.0, 0.0, 5.0);
        // Straight down the central tunnel: no material at level ≥ 1.
        assert_eq!(menger_ray(1, o, DVec3::NEG_Z, 0.0, 100.0), None);
        assert_eq!(menger_ray(0, o, DVec3::NEG_Z, 0.0, 100.0), Some(4.0));
        // Off the tunnel: the front face.
        let o2 = DVec3::new(0.8, 0.8, 5.0);
        assert_eq!(menger_ray(3, o2, DVec3::NEG_Z, 0.0, 100.0), Some(4.0));
    }
}
