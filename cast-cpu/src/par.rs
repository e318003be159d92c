//! Parallel frame loops shared by the casters: bands of rows handed to
//! workers from a queue, answers written straight into the hit buffer.

use grid::glam::DVec3;
use grid::{Camera, CameraFrame, Hit, HitBuffer};
use std::sync::Mutex;

/// Rows handed to a worker at a time by [`frame`] (small enough to balance,
/// large enough that taking the lock is rare, and the height of its tiles).
const ROWS_PER_TASK: usize = 16;

/// Columns of the tiles [`frame`] walks a band in.
const TILE_COLUMNS: usize = 16;

/// A band of rows of every channel of the hit buffer.
pub struct Band<'a> {
    width: usize,
    camera: &'a Camera,
    frame: &'a CameraFrame,
    t: &'a mut [f32],
    z: &'a mut [f32],
    depth: &'a mut [f32],
    u: &'a mut [f32],
    v: &'a mut [f32],
    triangle: &'a mut [u32],
    structure: &'a mut [u32],
}

impl Band<'_> {
    /// Stores the answer of pixel column `i`, row `r` of the band, whose ray
    /// has unit direction `d`.
    #[inline]
    pub fn set(&mut self, i: u32, r: u32, hit: Option<Hit>, d: DVec3) {
        let k = r as usize * self.width + i as usize;
        if let Some(h) = hit {
            let z = h.t * d.dot(self.frame.f);
            self.t[k] = h.t as f32;
            self.z[k] = z as f32;
            self.depth[k] = self.camera.depth(z) as f32;
            self.u[k] = h.u as f32;
            self.v[k] = h.v as f32;
            self.triangle[k] = h.triangle;
            self.structure[k] = h.structure;
        }
    }
}

/// Runs `band(scratch, first_row, rows, out)` for every band of
/// `rows_per_band` rows on `threads` threads, each worker with its own
/// `scratch` from `init`.
pub fn bands<T>(
    camera: &Camera,
    threads: usize,
    rows_per_band: usize,
    init: impl Fn() -> T + Sync,
    band: impl Fn(&mut T, usize, usize, &mut Band) + Sync,
) -> HitBuffer {
    let w = camera.width as usize;
    let mut out = HitBuffer::new(camera.width, camera.height);
    let frame = camera.frame();
    let n = w * rows_per_band.max(1);
    {
        let bands: Vec<(usize, Band)> = out
            .t
            .chunks_mut(n)
            .zip(out.z.chunks_mut(n))
            .zip(out.depth.chunks_mut(n))
            .zip(out.u.chunks_mut(n))
            .zip(out.v.chunks_mut(n))
            .zip(out.triangle.chunks_mut(n))
            .zip(out.structure.chunks_mut(n))
            .enumerate()
            .map(|(k, ((((((t, z), depth), u), v), triangle), structure))| {
                (
                    k * rows_per_band.max(1),
                    Band {
                        width: w,
                        camera,
                        frame: &frame,
                        t,
                        z,
                        depth,
                        u,
                        v,
                        triangle,
                        structure,
                    },
                )
            })
            .collect();
        let tasks = Mutex::new(bands.into_iter());
        let work = || {
            let mut scratch = init();
            loop {
                let Some((first_row, mut b)) =
                    tasks.lock().unwrap_or_else(|e| e.into_inner()).next()
                else {
                    return;
                };
                let rows = b.t.len() / w.max(1);
                band(&mut scratch, first_row, rows, &mut b);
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

/// Runs `pixel(scratch, i, j, dir)` for every pixel (with `dir` the unit
/// ray direction of CONVENTIONS.md) on `threads` threads, each worker with
/// its own `scratch` from `init`.
pub fn frame<T>(
    camera: &Camera,
    threads: usize,
    init: impl Fn() -> T + Sync,
    pixel: impl Fn(&mut T, u32, u32, DVec3) -> Option<Hit> + Sync,
) -> HitBuffer {
    let f = camera.frame();
    bands(
        camera,
        threads,
        ROWS_PER_TASK,
        init,
        |scratch, first_row, rows, out| {
            // Tiles of TILE_COLUMNS × rows: neighbouring rays one after
            // another, so the cells, references and triangles one ray
            // fetched are still cached for the next.
            for i0 in (0..camera.width).step_by(TILE_COLUMNS) {
                let i1 = (i0 + TILE_COLUMNS as u32).min(camera.width);
                for r in 0..rows as u32 {
                    let j = first_row as u32 + r;
                    for i in i0..i1 {
                        let d = f.ray_dir(camera.width, camera.height, i, j);
                        let hit = pixel(scratch, i, j, d);
                        out.set(i, r, hit, d);
                    }
                }
            }
        },
    )
}
