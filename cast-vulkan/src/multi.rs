//! Several devices in one process: sort-first casting, the distribution
//! for scenes that fit every device. Each driver holds the whole scene and
//! casts its share of the image (bands of rows, interleaved so that every
//! driver gets near and far parts alike), all drivers in parallel
//! threads; the bands are merged into one hit buffer. Every pixel is
//! computed exactly as one driver would compute it, so the frame is
//! bitwise the single-device frame.
//!
//! Sort-last ([`MultiGpu::upload_scene_sort_last`]) is the distribution
//! for scenes that fit no single device: the scene is split into
//! out-of-core parts (`grid::split`) dealt round-robin to the drivers; each
//! casts every pixel over its own parts front to back, and a pixel takes
//! the hit of the part that comes first in the global front-to-back order
//! — the out-of-core rule, so the frame is bitwise the one-driver
//! out-of-core frame with the same budget.
//!
//! Choosing: sort-first when the scene fits every device (no merge by
//! depth, every device busy on its rows, incremental updates to all);
//! sort-last when it does not (memory scales with the devices).
//!
//! Several logical drivers on one physical device (`MultiGpu::new` with a
//! repeated device) exercise the code path where only one device is lent
//! (lavapipe in CI).

use crate::{Frame, Gpu, Settings, VkError};
use bytemuck::Pod;
use grid::flat::{FlatGrid, GridMeta, TriRecord};
use grid::split::{Budget, SplitTree};
use grid::{Camera, HitBuffer, Precision, PrecisionMode, Real};
use std::time::Instant;

/// Rows per band of the sort-first split.
const BAND: u32 = 8;

/// The sort-last layout of one precision.
struct SortLast {
    tree: SplitTree,
    origin: [f64; 3],
    inv_cell: [f64; 3],
    /// Drivers that hold parts.
    owners: Vec<usize>,
}

/// Drivers for several devices.
pub struct MultiGpu {
    gpus: Vec<Gpu>,
    last: [Option<SortLast>; 2],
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
        Ok(Self {
            gpus,
            last: [None, None],
        })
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
        self.last[usize::from(std::mem::size_of::<S>() == 8)] = None;
        Ok(())
    }

    /// Sort-first incremental updates: every driver holds the whole live
    /// scene ([`Gpu::upload_live`]).
    pub fn upload_live<S: Real + Pod>(
        &mut self,
        scene: &grid::Scene,
        grid: &(impl grid::CellRefs + ?Sized),
    ) -> Result<(), VkError>
    where
        GridMeta<S>: Pod,
        TriRecord<S>: Pod,
    {
        for g in &mut self.gpus {
            g.upload_live::<S>(scene, grid)?;
        }
        self.last[usize::from(std::mem::size_of::<S>() == 8)] = None;
        Ok(())
    }

    /// Sends an update ([`Gpu::update_live`]) to every driver: in sort-first
    /// every device owns every cell. Returns the slowest driver's stats.
    pub fn update_live<S: Real + Pod>(
        &mut self,
        scene: &grid::Scene,
        grid: &(impl grid::CellRefs + ?Sized),
        changed: &[u32],
    ) -> Result<crate::UpdateStats, VkError>
    where
        GridMeta<S>: Pod,
        TriRecord<S>: Pod,
    {
        let mut worst = crate::UpdateStats::default();
        for g in &mut self.gpus {
            let s = g.update_live::<S>(scene, grid, changed)?;
            if s.ms >= worst.ms {
                worst = s;
            }
        }
        Ok(worst)
    }

    /// Sort-last: splits the scene into parts of at most `part_bytes`
    /// (and each device's binding limit) and deals them round-robin to the
    /// drivers. Returns the number of parts.
    pub fn upload_scene_sort_last<S: Real + Pod>(
        &mut self,
        flat: &FlatGrid<S>,
        part_bytes: u64,
    ) -> Result<usize, VkError>
    where
        GridMeta<S>: Pod,
        TriRecord<S>: Pod,
    {
        let binding = self
            .gpus
            .iter()
            .map(|g| g.binding_limit())
            .min()
            .unwrap_or(u64::MAX);
        let (parts, tree) = flat
            .split(&Budget {
                part_bytes,
                binding_bytes: binding,
            })
            .map_err(|e| VkError::Memory(e.to_string()))?;
        let n = self.gpus.len();
        let mut owners = Vec::new();
        for (g, gpu) in self.gpus.iter_mut().enumerate() {
            let ids: Vec<usize> = (0..parts.len()).filter(|i| i % n == g).collect();
            if ids.is_empty() {
                continue;
            }
            gpu.upload_parts(flat, &parts, &ids, &tree)?;
            owners.push(g);
        }
        let m = &flat.meta;
        self.last[usize::from(std::mem::size_of::<S>() == 8)] = Some(SortLast {
            tree,
            origin: m.origin.map(|x| x.to_f64()),
            inv_cell: m.inv_cell_size.map(|x| x.to_f64()),
            owners,
        });
        Ok(parts.len())
    }

    /// Casts one frame in `mode` on all drivers in parallel. `cast_ms` is
    /// the slowest driver's GPU time.
    pub fn cast(
        &mut self,
        name: &str,
        mode: impl Into<PrecisionMode>,
        camera: &Camera,
    ) -> Result<Frame, VkError> {
        let t0 = Instant::now();
        let mode = mode.into();
        let (precision, adaptive) = (mode.first_pass(), mode == PrecisionMode::Adaptive);
        if let Some(sl) = &self.last[precision.slot()] {
            if adaptive {
                return Err(VkError::Setting(
                    "the adaptive precision is sort-first only (a sort-last driver cannot see the uncertainty of the others' parts)"
                        .into(),
                ));
            }
            return self.cast_sort_last(name, precision, camera, t0, sl.owners.clone());
        }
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
                        g.cast_subset(name, mode, camera, Some(l)).map(Some)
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
            in_pass: 0,
            overflow_recast: 0,
            unresolved: Vec::new(),
            hit_part: Vec::new(),
            joined: false,
        };
        for (f, l) in frames
            .into_iter()
            .zip(lists.iter().filter(|l| !l.is_empty()))
        {
            let f = f?;
            for &i in l {
                hits.copy_pixel(&f.hits, i as usize);
            }
            out.cast_ms = out.cast_ms.max(f.cast_ms + f.recast_ms);
            out.uncertain += f.uncertain;
            out.recast += f.recast;
            out.in_pass += f.in_pass;
            out.overflow_recast += f.overflow_recast;
            out.unresolved.extend(f.unresolved);
        }
        out.hits = hits;
        out.frame_ms = t0.elapsed().as_secs_f64() * 1e3;
        Ok(out)
    }

    fn cast_sort_last(
        &mut self,
        name: &str,
        precision: Precision,
        camera: &Camera,
        t0: Instant,
        owners: Vec<usize>,
    ) -> Result<Frame, VkError> {
        let frames: Vec<Result<Frame, VkError>> = std::thread::scope(|sc| {
            let handles: Vec<_> = self
                .gpus
                .iter_mut()
                .enumerate()
                .filter(|(g, _)| owners.contains(g))
                .map(|(_, g)| sc.spawn(move || g.cast(name, precision, camera)))
                .collect();
            handles
                .into_iter()
                .map(|h| h.join().expect("driver thread"))
                .collect()
        });
        let frames: Vec<Frame> = frames.into_iter().collect::<Result<_, _>>()?;
        let sl = self.last[precision.slot()]
            .as_ref()
            .expect("sort-last layout");
        let order = crate::cast::eye_order(&sl.tree, sl.origin, sl.inv_cell, camera.order_point());
        let mut rank = vec![u32::MAX; order.len()];
        for (r, &p) in order.iter().enumerate() {
            rank[p] = r as u32;
        }
        let (w, h) = (camera.width, camera.height);
        let mut hits = HitBuffer::new(w, h);
        for i in 0..hits.len() {
            // The hit of the part first in the global order.
            let best = frames
                .iter()
                .filter(|f| f.hit_part.get(i).is_some_and(|&p| p != u32::MAX))
                .min_by_key(|f| rank[f.hit_part[i] as usize]);
            if let Some(f) = best {
                hits.copy_pixel(&f.hits, i);
            }
        }
        Ok(Frame {
            hits,
            cast_ms: frames
                .iter()
                .map(|f| f.cast_ms + f.recast_ms)
                .fold(0.0, f64::max),
            recast_ms: 0.0,
            frame_ms: t0.elapsed().as_secs_f64() * 1e3,
            uncertain: frames.iter().map(|f| f.uncertain).sum(),
            recast: 0,
            in_pass: 0,
            overflow_recast: frames.iter().map(|f| f.overflow_recast).sum(),
            unresolved: frames.into_iter().flat_map(|f| f.unresolved).collect(),
            hit_part: Vec::new(),
            joined: false,
        })
    }
}
