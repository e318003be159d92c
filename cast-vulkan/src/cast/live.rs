//! The live scene's device side: uploading a scene with room to grow,
//! applying prepared updates (growing buffers on the device, deferred
//! copies or the scatter), and casting while the host prepares the next
//! update. The host mirror and its pool are `crate::scene::live`.

use super::*;
use crate::scene::live::{
    copy_gap, no_live, points_per_thread, Growth, Live, LiveHost, Prepared, UpdateStats,
};
use crate::vk::LIVE_USAGE;
use grid::{CellRefs, Scene};
use std::time::Instant;

/// The triangles' place among a scene's buffers (`SCENE_BUFFERS` order).
const TRIANGLES: usize = 4;

impl Gpu {
    /// Uploads the scene in precision `S` for incremental updates: in one
    /// part, with room for half as many references and triangles again.
    pub fn upload_live<S: Real + Pod>(
        &mut self,
        scene: &Scene,
        grid: &(impl CellRefs + ?Sized),
    ) -> Result<(), VkError>
    where
        GridMeta<S>: Pod,
        TriRecord<S>: Pod,
    {
        self.upload_live_from::<S>(scene, grid, None)
    }

    /// [`Gpu::upload_live`], flattening with the reference points of `prev`
    /// where it has them ([`FlatGrid::renew`]).
    fn upload_live_from<S: Real + Pod>(
        &mut self,
        scene: &Scene,
        grid: &(impl CellRefs + ?Sized),
        prev: Option<&FlatGrid<S>>,
    ) -> Result<(), VkError>
    where
        GridMeta<S>: Pod,
        TriRecord<S>: Pod,
    {
        self.dev.check()?;
        self.need(S::PRECISION)?;
        let flat = match prev {
            Some(p) => FlatGrid::<S>::renew(p, scene, grid),
            None => FlatGrid::<S>::new(scene, grid),
        };
        self.upload_live_flat(&flat)
    }

    /// [`Gpu::upload_live`] of a grid flattened already (packed, or a pool
    /// `FlatGrid::update` keeps: its buffers go up as they are, the
    /// entries no cell uses with them, and the live scene's updates then
    /// place cells past them).
    pub fn upload_live_flat<S: Real + Pod>(&mut self, flat: &FlatGrid<S>) -> Result<(), VkError>
    where
        GridMeta<S>: Pod,
        TriRecord<S>: Pod,
    {
        self.upload_live_keeping(flat, None, None)
    }

    /// [`Gpu::upload_live_flat`] over the live scene of `S` uploaded
    /// before, of the same scene (it only gained triangles since): its
    /// triangle buffer stays (the new triangles appended), the cells,
    /// references and points go up again — a playback's jump across its
    /// program, where the triangles are most of the bytes. Without such a
    /// live scene (or with no room for the triangles), a whole upload.
    pub fn reload_live_flat<S: Real + Pod>(&mut self, flat: &FlatGrid<S>) -> Result<(), VkError>
    where
        GridMeta<S>: Pod,
        TriRecord<S>: Pod,
    {
        let slot = S::PRECISION.slot();
        let n = flat.triangles.len() as u32;
        let kept = match (&self.state.live[slot], &self.state.scenes[slot]) {
            (Some(live), Some(sc)) if sc.parts.len() == 1 => {
                let (count, capacity) = live.triangles();
                (count <= n && n <= capacity).then_some((count, capacity))
            }
            _ => None,
        };
        let Some((count, capacity)) = kept else {
            return self.upload_live_keeping(flat, None, None);
        };
        let mut scene = self.state.scenes[slot].take().expect("checked above");
        let [_, _, _, _, triangles, _] = scene.parts.pop().expect("one part");
        let mirror = self.state.live[slot].take();
        self.upload_live_keeping(flat, Some((triangles, count, capacity)), mirror)
    }

    /// [`Gpu::upload_live_flat`], with `kept` the triangle buffer of the
    /// scene before, its triangles uploaded and its capacity, and
    /// `mirror` the host mirror before (its memory reused).
    fn upload_live_keeping<S: Real + Pod>(
        &mut self,
        flat: &FlatGrid<S>,
        kept: Option<(Buffer, u32, u32)>,
        mirror: Option<Live>,
    ) -> Result<(), VkError>
    where
        GridMeta<S>: Pod,
        TriRecord<S>: Pod,
    {
        self.dev.check()?;
        let precision = S::PRECISION;
        self.need(precision)?;
        let n_refs = flat.ref_tris.len() as u32;
        let n_tris = flat.triangles.len() as u32;
        let limit = self.binding_limit();
        let point = std::mem::size_of::<[S; 3]>() as u64;
        let tri = std::mem::size_of::<TriRecord<S>>() as u64;
        // Half as much again, within one binding where that is all there
        // is room for (lavapipe: 128 MiB).
        let fit = |n: u32, min: u32, size: u64| {
            let want = (n + n / 2).max(min) as u64;
            want.min(limit / size).max(n as u64) as u32
        };
        let ref_capacity = fit(n_refs, 4096, point);
        let tri_capacity = match &kept {
            Some((_, _, capacity)) => *capacity,
            None => fit(n_tris, 1024, tri),
        };
        for (what, bytes) in [
            ("ref_points", ref_capacity as u64 * point),
            ("triangles", tri_capacity as u64 * tri),
        ] {
            if bytes > limit {
                return Err(VkError::TooLarge { what, bytes, limit });
            }
        }
        let caps = [
            std::mem::size_of::<GridMeta<S>>() as u64,
            (flat.cells.len() * 8) as u64,
            ref_capacity as u64 * 4,
            ref_capacity as u64 * point,
            tri_capacity as u64 * tri,
            (flat.occupancy.bits.len() * 8) as u64,
        ];
        let parts: [(&'static str, &[u8]); SCENE_BUFFERS] = [
            ("meta", bytemuck::bytes_of(&flat.meta)),
            ("cells", bytemuck::cast_slice(&flat.cells)),
            ("ref_tris", bytemuck::cast_slice(&flat.ref_tris)),
            ("ref_points", bytemuck::cast_slice(&flat.ref_points)),
            ("triangles", bytemuck::cast_slice(&flat.triangles)),
            ("occupancy", bytemuck::cast_slice(&flat.occupancy.bits)),
        ];
        let mut done: Vec<Buffer> = Vec::new();
        let mut kept = kept;
        for (k, ((what, b), cap)) in parts.iter().zip(caps).enumerate() {
            if k == TRIANGLES {
                if let Some((buf, count, _)) = kept.take() {
                    // The triangles uploaded stay; the new ones appended.
                    let new = &b[count as usize * tri as usize..];
                    let r = match new.len() {
                        0 => Ok(()),
                        n => self
                            .dev
                            .copy_into(new, &[(buf.raw, 0, count as u64 * tri, n as u64)]),
                    };
                    if let Err(e) = r {
                        for b in done {
                            drop(b);
                        }
                        return Err(e);
                    }
                    done.push(buf);
                    continue;
                }
            }
            match self.dev.upload_capacity(what, b, cap) {
                Ok(buf) => done.push(buf),
                Err(e) => {
                    for b in done {
                        drop(b);
                    }
                    return Err(e);
                }
            }
        }
        let bufs: [Buffer; SCENE_BUFFERS] = match done.try_into() {
            Ok(b) => b,
            Err(_) => unreachable!("one buffer each"),
        };
        self.install_buffers(
            flat,
            vec![bufs],
            vec![([0; 3], flat.meta.dims)],
            SplitTree::Leaf(0),
        );
        let per_thread = match self.settings().update_points {
            // Never: more points than any update has.
            Some(0) => usize::MAX,
            Some(n) => n,
            None => points_per_thread(self.info().kind),
        };
        let mut live = match mirror {
            Some(m) => m.renew(flat, ref_capacity, tri_capacity, limit, per_thread),
            None => Live::new(flat, ref_capacity, tri_capacity, limit, per_thread),
        };
        live.copy_gap = copy_gap(self.dev.scatters());
        self.state.live[precision.slot()] = Some(live);
        Ok(())
    }

    /// Brings the live scene of precision `S` up to date: appends the
    /// scene's triangles beyond those uploaded and rewrites the cells
    /// `changed` (linear indices, from the classification's change list:
    /// at least every cell whose references changed) with their current
    /// references in `grid`. The copy runs first in
    /// the next submission (the next cast): no submission of its own.
    pub fn update_live<S: Real + Pod>(
        &mut self,
        scene: &Scene,
        grid: &(impl CellRefs + ?Sized),
        changed: &[u32],
    ) -> Result<UpdateStats, VkError>
    where
        GridMeta<S>: Pod,
        TriRecord<S>: Pod,
    {
        let t0 = Instant::now();
        self.dev.check()?;
        self.no_pending_update()?;
        let precision = S::PRECISION;
        let Some(live) = self.state.live[precision.slot()].as_mut() else {
            return Err(no_live());
        };
        let prepared = live.prepare::<S>(scene, grid, changed, t0);
        self.apply_update::<S>(scene, grid, prepared, t0)
    }

    /// Casts a frame on the device as [`Gpu::cast_on_device`] and, while
    /// the device casts it, runs `host` on this thread: the work for the
    /// next frame that needs no device — classifying the next volumes,
    /// and preparing their update with [`LiveHost::prepare_update`]
    /// (records, reference points, pool). [`Gpu::finish_update`] then
    /// copies what was prepared. A replay so overlaps the host's share of
    /// an update with the frame before it, instead of adding the two.
    /// `LiveHost::prepare_update` reads only the changed cells of `grid`:
    /// given a copy of their references ([`grid::CellRefsOf`]) it lets
    /// the classified grid take the next volumes on another thread
    /// meanwhile (`cargo xtask render --animate N --no-readback` runs so,
    /// a batch ahead).
    ///
    /// `host` runs once (on an error before the cast it may not run). Until
    /// the prepared update is finished, the device holds the scene as it
    /// was and casts show it; updating or preparing again is refused.
    pub fn cast_on_device_while<R>(
        &mut self,
        name: &str,
        mode: impl Into<PrecisionMode>,
        camera: &Camera,
        host: impl FnOnce(&mut LiveHost<'_>) -> R,
    ) -> Result<(DeviceFrame, R), VkError> {
        self.no_pending_update()?;
        let mut live = std::mem::take(&mut self.state.live);
        let mut pending = None;
        let mut host = Some(host);
        let mut out = None;
        let res = self.cast_on_device_then(name, mode.into(), camera, &mut || {
            if let Some(h) = host.take() {
                out = Some(h(&mut LiveHost {
                    live: &mut live,
                    pending: &mut pending,
                }));
            }
        });
        self.state.live = live;
        self.state.pending_update = pending;
        let frame = res?;
        let out = out.ok_or_else(|| {
            VkError::Setting("the host work did not run (the cast failed first)".into())
        })?;
        Ok((frame, out))
    }

    /// Copies the update [`LiveHost::prepare_update`] prepared during the
    /// last [`Gpu::cast_on_device_while`] to the device, growing buffers
    /// that ran out (or uploads the scene again whole: compaction, growth
    /// past one binding), for
    /// the `scene` and `grid` it was prepared from. `None` when nothing was
    /// prepared. `ms` counts the preparation and this call.
    pub fn finish_update<S: Real + Pod>(
        &mut self,
        scene: &Scene,
        grid: &(impl CellRefs + ?Sized),
    ) -> Result<Option<UpdateStats>, VkError>
    where
        GridMeta<S>: Pod,
        TriRecord<S>: Pod,
    {
        let Some(p) = self.state.pending_update.take() else {
            return Ok(None);
        };
        if p.precision != S::PRECISION {
            let precision = p.precision;
            self.state.pending_update = Some(p);
            return Err(VkError::Setting(format!(
                "the prepared update is in {precision}"
            )));
        }
        // Its preparation's time, then this call's.
        let t0 = Instant::now() - std::time::Duration::from_secs_f64(p.stats.prepare_ms / 1e3);
        self.apply_update::<S>(scene, grid, p, t0).map(Some)
    }

    fn no_pending_update(&self) -> Result<(), VkError> {
        if self.state.pending_update.is_some() {
            return Err(VkError::Setting(
                "an update prepared during a cast awaits Gpu::finish_update".into(),
            ));
        }
        Ok(())
    }

    /// Copies a prepared update to the device, or uploads the scene again
    /// whole where it asked for that; `t0`: when its preparation began.
    fn apply_update<S: Real + Pod>(
        &mut self,
        scene: &Scene,
        grid: &(impl CellRefs + ?Sized),
        p: Prepared,
        t0: Instant,
    ) -> Result<UpdateStats, VkError>
    where
        GridMeta<S>: Pod,
        TriRecord<S>: Pod,
    {
        let precision = p.precision;
        let mut stats = p.stats;
        if p.rebuild {
            // Uploaded again whole: the mirror (consistent cell by cell
            // where the preparation stopped) lends its reference points to
            // the new flattening.
            let live = self.state.live[precision.slot()]
                .take()
                .ok_or_else(no_live)?;
            let prev = live.into_flat::<S>(scene, grid.shape());
            self.upload_live_from::<S>(scene, grid, Some(&prev))?;
            return Ok(UpdateStats {
                cells: stats.cells,
                rebuilt: true,
                ms: t0.elapsed().as_secs_f64() * 1e3,
                ..UpdateStats::default()
            });
        }
        if let Err(e) = self.grow_live::<S>(precision, p.growth) {
            // Device memory ran out part way: the mirror has grown past
            // the device's buffers, so the live scene is no longer one to
            // update (update_live asks for a fresh upload_live).
            self.state.live[precision.slot()] = None;
            return Err(e);
        }
        let raws: Vec<ash::vk::Buffer> = {
            let s = self.state.scenes[precision.slot()]
                .as_ref()
                .expect("a live scene is installed");
            s.parts[0].iter().map(|b| b.raw).collect()
        };
        let copies: Vec<_> = p
            .copies
            .into_iter()
            .map(|(b, from, to, size)| (raws[b], from, to, size))
            .collect();
        let scatter = if self.dev.scatters() {
            Some(self.pipes.scatter()?)
        } else {
            None
        };
        self.dev.copy_deferred(&p.bytes, &copies, scatter)?;
        if let Some(s) = self.state.scenes[precision.slot()].as_mut() {
            s.structures.extend(p.structures);
        }
        if let Some(live) = self.state.live[precision.slot()].as_mut() {
            live.spare = p.bytes;
        }
        stats.ms = t0.elapsed().as_secs_f64() * 1e3;
        Ok(stats)
    }
}

impl Gpu {
    /// Replaces the live scene's reference and triangle buffers that
    /// `growth` names with bigger ones holding the old contents (copied by
    /// the device, after any copies still deferred).
    fn grow_live<S: Real + Pod>(
        &mut self,
        precision: Precision,
        growth: Growth,
    ) -> Result<(), VkError>
    where
        TriRecord<S>: Pod,
    {
        let point = std::mem::size_of::<[S; 3]>() as u64;
        let tri = std::mem::size_of::<TriRecord<S>>() as u64;
        // (buffer index, name, new size)
        let mut grow: Vec<(usize, &str, u64)> = Vec::new();
        if let Some(n) = growth.refs {
            grow.push((2, "ref_tris", u64::from(n) * 4));
            grow.push((3, "ref_points", u64::from(n) * point));
        }
        if let Some(n) = growth.tris {
            grow.push((4, "triangles", u64::from(n) * tri));
        }
        if grow.is_empty() {
            return Ok(());
        }
        // The bigger buffers (buffer index, buffer, bytes to carry over).
        let mut made: Vec<(usize, Buffer, u64)> = Vec::with_capacity(grow.len());
        for (k, name, size) in grow {
            match self.dev.buffer(name, size, LIVE_USAGE, Memory::GpuOnly) {
                Ok(b) => {
                    let old = self.state.scenes[precision.slot()]
                        .as_ref()
                        .expect("a live scene is installed")
                        .parts[0][k]
                        .size;
                    made.push((k, b, old.min(size)));
                }
                Err(e) => {
                    for (_, b, _) in made {
                        drop(b);
                    }
                    return Err(e);
                }
            }
        }
        // Every old buffer's contents into its successor, one submission.
        let copies: Vec<_> = {
            let s = self.state.scenes[precision.slot()]
                .as_ref()
                .expect("a live scene is installed");
            made.iter()
                .map(|(k, b, n)| (s.parts[0][*k].raw, b.raw, *n))
                .collect()
        };
        let res = self.dev.submit(|d, cmd| {
            for &(src, dst, n) in &copies {
                let region = [ash::vk::BufferCopy::default().size(n)];
                // SAFETY: both buffers are live; the old one's contents fit.
                unsafe { d.cmd_copy_buffer(cmd, src, dst, &region) };
            }
        });
        if let Err(e) = res {
            for (_, b, _) in made {
                drop(b);
            }
            return Err(e);
        }
        for (k, new, _) in made {
            let s = self.state.scenes[precision.slot()]
                .as_mut()
                .expect("a live scene is installed");
            s.bytes = s.bytes - s.parts[0][k].size + new.size;
            let old = std::mem::replace(&mut s.parts[0][k], new);
            drop(old);
        }
        Ok(())
    }
}
