//! Several devices in one process: sort-first casting, the distribution
//! for scenes that fit every device. Each driver holds the whole scene and
//! casts its share of the image (bands of rows, interleaved so that every
//! driver gets near and far parts alike), all drivers in parallel
//! threads; the bands are merged into one hit buffer. Every pixel is
//! computed exactly as one driver would compute it, so the frame is
//! bitwise the single-device frame.
//!
//! Sort-last (each device owns out-of-core parts, merged by depth) is the
//! distribution for scenes that fit no single device; the parts and their
//! front-to-back order exist (`grid::split`), the merge across devices
//! does not yet.
//!
//! Several logical drivers on one physical device (`MultiGpu::new` with a
//! repeated device) exercise the code path where only one device is lent
//! (lavapipe in CI).

use crate::{Frame, Gpu, Settings, VkError};
use bytemuck::Pod;
use grid::flat::{FlatGrid, GridMeta, TriRecord};
use grid::{Camera, HitBuffer, Precision, Real};
use std::time::Instant;

/// Rows per band of the sort-first split.
const BAND: u32 = 8;

/// Drivers for several devices.
pub struct MultiGpu {
    gpus: Vec<Gpu>,
}

impl MultiGpu {
    /// One driver per entry of `devices` (an index or part of a name, as
    /// `--device`; `None`: the default device). A device may repeat: two
    /// logical drivers on one physical device.
    pub fn new(settings: &Settings, devices: &[Option<String>]) -> Result<Self, VkError> {
        if devices.is_empty() {
            return Err(VkError::Setting("no devices given".into()));
        }
        let gpus = devices
            .iter()
            .map(|d| {
                Gpu::new(&Settings {
                    device: d.clone(),
                    ..settings.clone()
                })
            })
            .collect::<Result<Vec<_>, _>>()?;
        Ok(Self { gpus })
    }

    /// The drivers.
    pub fn gpus(&self) -> &[Gpu] {
        &self.gpus
    }

    /// Uploads the whole scene to every driver (sort-first).
    pub fn upload_scene<S: Real + Pod>(&mut self, flat: &FlatGrid<S>) -> Result<(), VkError>
    where
        GridMeta<S>: Pod,
        TriRecord<S>: Pod,
    {
        for g in &mut self.gpus {
            g.upload_scene(flat)?;
        }
        Ok(())
    }

    /// Casts one frame (`adaptive`: the adaptive precision) on all drivers
    /// in parallel. `cast_ms` is the slowest driver's GPU time.
    pub fn cast(
        &mut self,
        name: &str,
        precision: Precision,
        adaptive: bool,
        camera: &Camera,
    ) -> Result<Frame, VkError> {
        let t0 = Instant::now();
        let n = self.gpus.len() as u32;
        let (w, h) = (camera.width, camera.height);
        let lists: Vec<Vec<u32>> = (0..n)
            .map(|g| {
                (0..h)
                    .filter(|j| (j / BAND) % n == g)
                    .flat_map(|j| (0..w).map(move |i| j * w + i))
                    .collect()
            })
            .collect();
        let frames: Vec<Result<Frame, VkError>> = std::thread::scope(|sc| {
            let handles: Vec<_> = self
                .gpus
                .iter_mut()
                .zip(&lists)
                .map(|(g, l)| {
                    sc.spawn(move || {
                        if l.is_empty() {
                            return Ok(None);
                        }
                        g.cast_subset(name, precision, adaptive, camera, Some(l))
                            .map(Some)
                    })
                })
                .collect();
            handles
                .into_iter()
                .map(|h| h.join().expect("driver thread"))
                .filter_map(|r| r.transpose())
                .collect()
        });
        let mut hits = HitBuffer::new(w, h);
        let mut out = Frame {
            hits: HitBuffer::new(0, 0),
            cast_ms: 0.0,
            recast_ms: 0.0,
            frame_ms: 0.0,
            uncertain: 0,
            recast: 0,
            overflow_recast: 0,
            unresolved: Vec::new(),
        };
        for (f, l) in frames
            .into_iter()
            .zip(lists.iter().filter(|l| !l.is_empty()))
        {
            let f = f?;
            for &i in l {
                let i = i as usize;
                hits.t[i] = f.hits.t[i];
                hits.z[i] = f.hits.z[i];
                hits.depth[i] = f.hits.depth[i];
                hits.u[i] = f.hits.u[i];
                hits.v[i] = f.hits.v[i];
                hits.triangle[i] = f.hits.triangle[i];
                hits.structure[i] = f.hits.structure[i];
            }
            out.cast_ms = out.cast_ms.max(f.cast_ms + f.recast_ms);
            out.uncertain += f.uncertain;
            out.recast += f.recast;
            out.overflow_recast += f.overflow_recast;
            out.unresolved.extend(f.unresolved);
        }
        out.hits = hits;
        out.frame_ms = t0.elapsed().as_secs_f64() * 1e3;
        Ok(out)
    }
}
