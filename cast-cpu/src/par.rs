//! Row-parallel frame loop shared by the casters.

use grid::{Camera, Hit, HitBuffer};
use std::sync::Mutex;

/// Rows handed to a worker at a time (small enough to balance, large enough
/// that taking the lock is rare).
const ROWS_PER_TASK: usize = 4;

/// Runs `pixel(scratch, i, j)` for every pixel on `threads` threads, each
/// worker with its own `scratch` from `init`, and assembles the hit buffer.
pub fn frame<T>(
    camera: &Camera,
    threads: usize,
    init: impl Fn() -> T + Sync,
    pixel: impl Fn(&mut T, u32, u32) -> Option<Hit> + Sync,
) -> HitBuffer {
    let (w, h) = (camera.width as usize, camera.height as usize);
    let mut hits: Vec<Option<Hit>> = vec![None; w * h];
    {
        let tasks = Mutex::new(hits.chunks_mut(w * ROWS_PER_TASK).enumerate());
        let work = || {
            let mut scratch = init();
            loop {
                let Some((k, rows)) = tasks.lock().unwrap_or_else(|e| e.into_inner()).next() else {
                    return;
                };
                for (r, row) in rows.chunks_mut(w).enumerate() {
                    let j = (k * ROWS_PER_TASK + r) as u32;
                    for (i, px) in row.iter_mut().enumerate() {
                        *px = pixel(&mut scratch, i as u32, j);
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
    let frame = camera.frame();
    let mut out = HitBuffer::new(camera.width, camera.height);
    for j in 0..camera.height {
        for i in 0..camera.width {
            let idx = j as usize * w + i as usize;
            let cos_f = frame
                .ray_dir(camera.width, camera.height, i, j)
                .dot(frame.f);
            out.set(idx, hits[idx], cos_f, camera);
        }
    }
    out
}
