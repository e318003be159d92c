//! `cpu-oracle`: the exact reference for tests — no grid, every triangle of
//! every structure against every ray, global counting over all hits from
//! the ray origin's exact containment. `O(pixels × triangles)`: slow by design.

use crate::count::events::{visible_crossing, Crossing};
use crate::count::origin::OriginCounter;
use crate::frame;
use crate::ray::records::triangle_records;
use crate::ray::tri::{watertight, Ray, WatertightRay};
use grid::flat::TRI_FLAG_STOCK;
use grid::{Camera, Hit, HitBuffer, Real, Scene};

/// The oracle for a whole frame in precision `S` (the reference is `f64`).
pub fn cast<S: Real>(scene: &Scene, camera: &Camera, threads: usize) -> HitBuffer {
    let tris = triangle_records::<S>(scene);
    let origin_counter = OriginCounter::new(scene, camera, true);
    frame::frame(
        camera,
        threads,
        Vec::new,
        |events: &mut Vec<Crossing<S>>, _, _, pr| {
            let (t0, t1) = (pr.t0, pr.t1);
            let eye_counter = origin_counter.at(pr.o);
            let ray = Ray::<S>::new(pr.o, pr.d);
            let wray = WatertightRay::new(ray.o, ray.d);
            events.clear();
            for tri in &tris {
                if let Some(h) = watertight(&wray, tri) {
                    if h.t > S::ZERO {
                        let exit = (tri.flags & TRI_FLAG_STOCK != 0) == h.front;
                        events.push((h.t, exit, tri.id, h.u, h.v));
                    }
                }
            }
            let (t0, t1) = (S::from_f64(t0), S::from_f64(t1));
            let (t, _, id, u, v) =
                visible_crossing(events, eye_counter, ray.o.abs().max_element(), (t0, t1))?;
            Some(Hit {
                t: t.to_f64(),
                triangle: id,
                structure: tris[id as usize].structure,
                u: u.to_f64(),
                v: v.to_f64(),
            })
        },
    )
}
