//! Row-parallel frame loop shared by the casters.

use grid::glam::DVec3;
use grid::{Camera, Hit, HitBuffer};
use std::sync::Mutex;

/// Rows handed to a worker at a time (small enough to balance, large enough
/// that taking the lock is rare).
const ROWS_PER_TASK: usize = 4;

/// One task: a band of rows of every channel of the hit buffer.
struct Band<'a> {
    first_row: usize,
    t: &'a mut [f32],
    z: &'a mut [f32],
    depth: &'a mut [f32],
    u: &'a mut [f32],
    v: &'a mut [f32],
    triangle: &'a mut [u32],
    structure: &'a mut [u32],
}

/// Runs `pixel(scratch, i, j, dir)` for every pixel (with `dir` the unit
/// ray direction of CONVENTIONS.md) on `threads` threads, each worker with
/// its own `scratch` from `init`, writing the answers straight into the hit
/// buffer.
pub fn frame<T>(
    camera: &Camera,
    threads: usize,
    init: impl Fn() -> T + Sync,
    pixel: impl Fn(&mut T, u32, u32, DVec3) -> Option<Hit> + Sync,
) -> HitBuffer {
    let w = camera.width as usize;
    let mut out = HitBuffer::new(camera.width, camera.height);
    let f = camera.frame();
    let n = w * ROWS_PER_TASK;
    {
        let bands: Vec<Band> = out
            .t
            .chunks_mut(n)
            .zip(out.z.chunks_mut(n))
            .zip(out.depth.chunks_mut(n))
            .zip(out.u.chunks_mut(n))
            .zip(out.v.chunks_mut(n))
            .zip(out.triangle.chunks_mut(n))
            .zip(out.structure.chunks_mut(n))
            .enumerate()
            .map(
                |(k, ((((((t, z), depth), u), v), triangle), structure))| Band {
                    first_row: k * ROWS_PER_TASK,
                    t,
                    z,
                    depth,
                    u,
                    v,
                    triangle,
                    structure,
                },
            )
            .collect();
        let tasks = Mutex::new(bands.into_iter());
        let work = || {
            let mut scratch = init();
            loop {
                let Some(b) = tasks.lock().unwrap_or_else(|e| e.into_inner()).next() else {
                    return;
                };
                for k in 0..b.t.len() {
                    let (i, j) = ((k % w) as u32, (b.first_row + k / w) as u32);
                    let d = f.ray_dir(camera.width, camera.height, i, j);
                    if let Some(h) = pixel(&mut scratch, i, j, d) {
                        let z = h.t * d.dot(f.f);
                        b.t[k] = h.t as f32;
                        b.z[k] = z as f32;
                        b.depth[k] = camera.depth(z) as f32;
                        b.u[k] = h.u as f32;
                        b.v[k] = h.v as f32;
                        b.triangle[k] = h.triangle;
                        b.structure[k] = h.structure;
                    }
                }
            }
        };
        std::thread::scope(|s| {
            for _ in 1..threads.max(1) {
                s.spawn(work);
            }
            work();
        });
    }
    out
}
