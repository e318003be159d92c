//! Parallel frame loops shared by the casters: bands of rows handed to
//! workers from a queue, answers written straight into the hit buffer.

use grid::glam::DVec3;
use grid::{Camera, CameraFrame, Hit, HitBuffer, PixelRay};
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
            let z = h.t * self.frame.cos_f(d);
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

/// Runs `pixel(scratch, i, j, ray)` for every pixel (with `ray` the pixel's
/// ray of docs/CONVENTIONS.md: [`Camera::ray`], bitwise) on `threads`
/// threads, each worker with its own `scratch` from `init`.
pub fn frame<T>(
    camera: &Camera,
    threads: usize,
    init: impl Fn() -> T + Sync,
    pixel: impl Fn(&mut T, u32, u32, &PixelRay) -> Option<Hit> + Sync,
) -> HitBuffer {
    let f = camera.frame();
    let avx2 = crate::ray::simd::simd_avx2();
    let px: Vec<f64> = (0..camera.width).map(|i| f.px(camera.width, i)).collect();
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
                let tile_px: [f64; TILE_COLUMNS] =
                    std::array::from_fn(|q| px[(i0 as usize + q).min(i1 as usize - 1)]);
                for r in 0..rows as u32 {
                    let j = first_row as u32 + r;
                    let py = f.py(camera.height, j);
                    // The row's directions in lanes, bitwise `ray_dir`'s.
                    let [x, y, z] = tile_dirs(&f, &tile_px, py, avx2);
                    for i in i0..i1 {
                        let q = (i - i0) as usize;
                        let d = DVec3::new(x[q], y[q], z[q]);
                        let (t0, t1) = f.clip(camera, d);
                        let ray = PixelRay {
                            o: f.origin(tile_px[q], py),
                            d,
                            t0,
                            t1,
                        };
                        let hit = pixel(scratch, i, j, &ray);
                        out.set(i, r, hit, d);
                    }
                }
            }
        },
    )
}

/// The unit directions of a tile row ([`CameraFrame::dir_lanes`]), with
/// AVX2 when `avx2` says the CPU has it.
#[inline(always)]
fn tile_dirs(
    f: &CameraFrame,
    px: &[f64; TILE_COLUMNS],
    py: f64,
    avx2: bool,
) -> [[f64; TILE_COLUMNS]; 3] {
    #[cfg(target_arch = "x86_64")]
    if avx2 {
        // SAFETY: avx2 is true only when the CPU has AVX2.
        return unsafe { tile_dirs_avx2(f, px, py) };
    }
    let _ = avx2;
    f.dir_lanes(px, &[py; TILE_COLUMNS])
}

/// [`tile_dirs`] compiled with AVX2 enabled.
///
/// # Safety
/// The CPU must support AVX2 ([`crate::ray::simd::simd_avx2`]).
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
unsafe fn tile_dirs_avx2(
    f: &CameraFrame,
    px: &[f64; TILE_COLUMNS],
    py: f64,
) -> [[f64; TILE_COLUMNS]; 3] {
    f.dir_lanes(px, &[py; TILE_COLUMNS])
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::sync::atomic::{AtomicUsize, Ordering};

    /// The frame loop's rays (lane directions in tile rows, the last tile
    /// partly padded; origins; clip intervals) must be bitwise the camera's
    /// `ray`, for a pinhole and an orthographic camera.
    #[test]
    fn frame_rays_are_bitwise_camera_rays() {
        let pinhole = Camera {
            width: 37,
            height: 21,
            fovy_deg: 63.0,
            eye: DVec3::new(-1.3, 0.7, 2.9),
            ..Camera::default()
        };
        let ortho = Camera {
            ortho: Some(2.7),
            ..pinhole
        };
        for camera in [pinhole, ortho] {
            let (seen, wrong) = (AtomicUsize::new(0), AtomicUsize::new(0));
            frame(
                &camera,
                2,
                || (),
                |_, i, j, ray| {
                    seen.fetch_add(1, Ordering::Relaxed);
                    if *ray != camera.ray(i, j) || ray.d != camera.ray_dir(i, j) {
                        wrong.fetch_add(1, Ordering::Relaxed);
                    }
                    None
                },
            );
            assert_eq!(seen.into_inner(), 37 * 21);
            assert_eq!(wrong.into_inner(), 0, "{camera:?}");
        }
    }
}
