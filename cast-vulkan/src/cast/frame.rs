//! The frame read back: the first pass, the overflow and adaptive recasts
//! from host lists over every part, the pixel answers as a hit buffer, and
//! a hit buffer uploaded for presentation.

use super::*;

impl Gpu {
    /// Casts `variant` over the whole image (`list` empty) or the listed
    /// pixels; returns the GPU milliseconds. The output stays on the
    /// device and in the read-back buffer.
    pub(super) fn pass(
        &mut self,
        info: &CasterInfo,
        variant: Variant,
        precision: Precision,
        part: usize,
        camera: &Camera,
        list: &[u32],
        restart: bool,
    ) -> Result<f64, VkError> {
        let (pipeline, groups) =
            self.prepare_pass(info, variant, precision, part, camera, list, restart)?;
        let pixels = camera.width as u64 * camera.height as u64;
        let t = Instant::now();
        self.dispatch(
            pipeline,
            precision,
            part,
            groups,
            Tail::ReadBack(pixels * std::mem::size_of::<PixelOut>() as u64),
            None,
            1,
        )?;
        Ok(self
            .dev
            .timestamps_ms()
            .unwrap_or_else(|| t.elapsed().as_secs_f64() * 1e3))
    }

    /// The pipeline, written parameters and work groups of a pass of
    /// `variant` over the whole image (`list` empty) or the listed pixels
    /// (with `restart`, their start parameters follow them).
    pub(super) fn prepare_pass(
        &mut self,
        info: &CasterInfo,
        variant: Variant,
        precision: Precision,
        part: usize,
        camera: &Camera,
        list: &[u32],
        restart: bool,
    ) -> Result<(vk::Pipeline, [u32; 2]), VkError> {
        if !list.is_empty() {
            self.write_list(bytes_of(list))?;
        }
        let count = if restart { list.len() / 2 } else { list.len() } as u32;
        let listing = Listing {
            count,
            restart_offset: restart.then_some(count),
            counted: None,
        };
        self.prepare_listed(info, variant, precision, part, camera, listing)
    }

    /// Invocations per listed ray for a list pass of `count` rays
    /// ([`Settings::list_spread`](crate::Settings::list_spread)).
    pub(super) fn list_spread(&self, count: u32) -> u32 {
        if count <= SPREAD_MAX_RAYS {
            self.settings.list_spread.clamp(1, 32)
        } else {
            1
        }
    }

    /// The pipeline, written parameters and work groups of a pass of
    /// `variant` over the whole image (`listing.count` 0) or the pixels of
    /// the bound list.
    pub(super) fn prepare_listed(
        &mut self,
        info: &CasterInfo,
        variant: Variant,
        precision: Precision,
        part: usize,
        camera: &Camera,
        listing: Listing,
    ) -> Result<(vk::Pipeline, [u32; 2]), VkError> {
        let wg = self.settings.workgroup;
        let key = self.key_of(info, variant, precision);
        let pipeline = self.pipes.pipeline(&self.dev, key)?;
        if precision == Precision::F64 {
            self.write_params::<f64>(camera, listing, part);
        } else {
            self.write_params::<f32>(camera, listing, part);
            if variant.is_adaptive() {
                // The f64 instance's parameters follow at PARAMS64_AT.
                let mut p = Params::<f64>::new(camera, wg);
                if let Some(s) = &self.state.scenes[1] {
                    (p.part_lo, p.part_hi) = s.boxes[0];
                }
                let mut bytes = std::mem::take(&mut self.state.params_bytes);
                bytes.resize(PARAMS64_AT as usize, 0);
                bytes.extend_from_slice(bytemuck::bytes_of(&p));
                self.set_params(&bytes);
            }
        }
        if part == JOINED {
            // The part table follows at TABLE_AT.
            let s = self.state.scenes[precision.slot()]
                .as_ref()
                .expect("a scene in parts");
            let table = joined_table(&s.tree, &s.boxes, &s.addresses);
            let mut bytes = std::mem::take(&mut self.state.params_bytes);
            bytes.resize(TABLE_AT as usize, 0);
            bytes.extend_from_slice(bytes_of(&table));
            self.set_params(&bytes);
        }
        let groups = if listing.count == 0 {
            [camera.width.div_ceil(wg[0]), camera.height.div_ceil(wg[1])]
        } else {
            // Two-dimensional past 65 535 groups (the least
            // maxComputeWorkGroupCount[0] Vulkan allows, lavapipe's); the
            // shader numbers groups row by row.
            let slots = listing.count * self.list_spread(listing.count);
            list_groups(slots.div_ceil(wg[0] * wg[1]))
        };
        Ok((pipeline, groups))
    }

    /// Casts the listed pixels (all when `list` is `None`) through the
    /// scene's out-of-core parts front to back for the camera's eye: each
    /// part gets the pixels no nearer part hit, and the pixels that
    /// overflow a part's per-ray buffers are recast there with the large
    /// ones. One part (the grid fits) is one pass.
    pub(super) fn run_parts(
        &mut self,
        info: &CasterInfo,
        precision: Precision,
        camera: &Camera,
        list: Option<Vec<u32>>,
        restart: Option<&[f32]>,
        main: bool,
        acc: &mut Acc,
    ) -> Result<Vec<PixelOut>, VkError> {
        let n = camera.width as usize * camera.height as usize;
        let order = match (&self.state.scenes[precision.slot()], info.needs_scene) {
            // The joined walk: every part in one pass.
            _ if info.variant.joined => vec![JOINED],
            (Some(s), true) => eye_order(&s.tree, s.origin, s.inv_cell, camera.order_point()),
            _ => vec![0],
        };
        let list_variant = info.list_variant();
        // A listed pass's buffer: the pixels, then (restart) their start
        // parameters as f32 bits.
        let listing = |l: &[u32]| -> Vec<u32> {
            let mut v = l.to_vec();
            if let Some(r) = restart {
                v.extend(l.iter().map(|&i| r[i as usize].to_bits()));
            }
            v
        };
        let first_is_frame = list.is_none();
        let global: Vec<u32> = self.state.scenes[precision.slot()]
            .as_ref()
            .map_or_else(|| vec![0], |s| s.global_ids.clone());
        if acc.hit_part.len() != n {
            acc.hit_part = vec![u32::MAX; n];
        }
        match &list {
            Some(l) => l.iter().for_each(|&i| acc.hit_part[i as usize] = u32::MAX),
            None => acc.hit_part.iter_mut().for_each(|h| *h = u32::MAX),
        }
        let mut pending = list;
        let mut px: Vec<PixelOut> = Vec::new();
        // Uncertainty and the first uncertain cell accumulate over the
        // parts a ray passes (each pass writes only its own).
        let mut unc = vec![0u32; n];
        let mut first_unc = vec![0f32; n];
        for (k, &part) in order.iter().enumerate() {
            if pending.as_ref().is_some_and(|l| l.is_empty()) {
                break;
            }
            let set: Vec<u32> = pending.take().unwrap_or_else(|| (0..n as u32).collect());
            let (variant, buf) = if k == 0 && first_is_frame {
                (info.variant, Vec::new())
            } else {
                (list_variant, listing(&set))
            };
            let ms = self.pass(
                info,
                variant,
                precision,
                part,
                camera,
                &buf,
                restart.is_some(),
            )?;
            if k == 0 && main {
                acc.cast_ms += ms;
            } else {
                acc.recast_ms += ms;
            }
            px = self.read_pixels(n);
            let over: Vec<u32> = set
                .iter()
                .copied()
                .filter(|&i| px[i as usize].flags & PIXEL_OVERFLOW != 0)
                .collect();
            if !over.is_empty() {
                match info.big {
                    Some(big) => {
                        acc.overflow_recast += over.len();
                        let buf = listing(&over);
                        acc.recast_ms +=
                            self.pass(info, big, precision, part, camera, &buf, restart.is_some())?;
                        px = self.read_pixels(n);
                        acc.unresolved.extend(
                            over.iter()
                                .filter(|&&i| px[i as usize].flags & PIXEL_OVERFLOW != 0),
                        );
                    }
                    None => acc.unresolved.extend(&over),
                }
            }
            for &i in &set {
                let p = px[i as usize];
                let i = i as usize;
                if p.tri != u32::MAX && part != JOINED {
                    acc.hit_part[i] = global.get(part).copied().unwrap_or(0);
                }
                unc[i] |= p.flags & PIXEL_UNCERTAIN;
                if first_unc[i] == 0.0 {
                    first_unc[i] = p.restart;
                }
            }
            pending = Some(
                set.into_iter()
                    .filter(|&i| {
                        let p = px[i as usize];
                        p.tri == u32::MAX && p.flags & (PIXEL_OVERFLOW | PIXEL_OUTSIDE) == 0
                    })
                    .collect(),
            );
        }
        for (i, p) in px.iter_mut().enumerate() {
            p.flags |= unc[i];
            if first_unc[i] != 0.0 {
                p.restart = first_unc[i];
            }
        }
        Ok(px)
    }

    pub(super) fn read_pixels(&self, n: usize) -> Vec<PixelOut> {
        let m = self.state.frame.read_back();
        collect(&m[..n * std::mem::size_of::<PixelOut>()])
    }

    /// `repeat` dispatches of `variant`'s main pass over the whole frame
    /// (over scene part `part`, or every part for the joined walk's
    /// [`JOINED`]), without list passes or read-back of the answers;
    /// `setup` runs once the frame buffers exist. `who` names the request
    /// in errors.
    #[allow(clippy::too_many_arguments)]
    pub(super) fn main_pass(
        &mut self,
        who: &str,
        info: &CasterInfo,
        variant: Variant,
        precision: Precision,
        camera: &Camera,
        part: usize,
        repeat: u32,
        setup: impl FnOnce(&mut Self) -> Result<(), VkError>,
    ) -> Result<(), VkError> {
        if info.needs_scene && self.state.scenes[precision.slot()].is_none() {
            return Err(VkError::Setting(format!("{who} needs a scene uploaded")));
        }
        let px = camera.width as u64 * camera.height as u64;
        self.frame_buffers(px, 2 * px)?;
        setup(self)?;
        let (pipeline, groups) =
            self.prepare_pass(info, variant, precision, part, camera, &[], false)?;
        self.dispatch(
            pipeline,
            precision,
            part,
            groups,
            Tail::ReadBack(4),
            None,
            repeat,
        )
    }

    /// Casts one frame with caster `name` in `mode` (a [`Precision`], or
    /// [`PrecisionMode::Adaptive`]: the frame in f32, then the pixels whose
    /// f32 answer was uncertain recast in f64; both scenes must be
    /// uploaded).
    pub fn cast(
        &mut self,
        name: &str,
        mode: impl Into<PrecisionMode>,
        camera: &Camera,
    ) -> Result<Frame, VkError> {
        self.cast_subset(name, mode.into(), camera, None)
    }

    /// The caster `name`, checked for a frame of `camera` in f64 (else
    /// f32) or the adaptive precision: known, a valid camera, the scenes it
    /// reads uploaded.
    pub(super) fn frame_info(
        &mut self,
        name: &str,
        mode: PrecisionMode,
        camera: &Camera,
    ) -> Result<CasterInfo, VkError> {
        self.dev.check()?;
        let info = *find(name).ok_or_else(|| VkError::UnknownCaster(name.into()))?;
        camera
            .validate()
            .map_err(|e| VkError::Setting(e.to_string()))?;
        for &p in mode.needs() {
            self.need(p)?;
        }
        if mode == PrecisionMode::Adaptive && !info.adaptive {
            return Err(VkError::Setting(format!(
                "{name} has no adaptive precision"
            )));
        }
        for &p in mode.needs() {
            if info.needs_scene && self.state.scenes[p.slot()].is_none() {
                return Err(VkError::Setting(format!(
                    "{name} needs a scene uploaded in {p}"
                )));
            }
        }
        Ok(info)
    }

    /// [`Gpu::cast`] of the pixels `subset` only
    /// (all when `None`); the other pixels answer misses. The sort-first
    /// multi-device caster gives each driver its rows this way.
    pub(crate) fn cast_subset(
        &mut self,
        name: &str,
        mode: PrecisionMode,
        camera: &Camera,
        subset: Option<&[u32]>,
    ) -> Result<Frame, VkError> {
        let t0 = Instant::now();
        let info = self.frame_info(name, mode, camera)?;
        if name == "vk-selftest" {
            if mode == PrecisionMode::F64 {
                self.selftest::<f64>()?;
            } else {
                self.selftest::<f32>()?;
            }
            return Ok(Frame {
                hits: HitBuffer::new(camera.width, camera.height),
                cast_ms: 0.0,
                recast_ms: 0.0,
                frame_ms: t0.elapsed().as_secs_f64() * 1e3,
                uncertain: 0,
                recast: 0,
                in_pass: 0,
                overflow_recast: 0,
                unresolved: Vec::new(),
                hit_part: Vec::new(),
                joined: false,
            });
        }
        let n = camera.width as usize * camera.height as usize;
        self.frame_buffers(n as u64, 2 * n as u64)?;
        let plan = self.plan(&info, mode, subset.is_some());
        let (first, adaptive, whole) = (plan.first, plan.adaptive, plan.whole);
        let (joined, info, inline) = (plan.joined, plan.caster, plan.inline);
        let mut acc = Acc::default();
        let mut px = self.run_parts(
            &info,
            first,
            camera,
            subset.map(|s| s.to_vec()),
            None,
            true,
            &mut acc,
        )?;
        if let Some(sub) = subset {
            // Pixels of other drivers: misses here (the buffer holds stale
            // answers there).
            let mut mine = vec![false; n];
            for &i in sub {
                mine[i as usize] = true;
            }
            for (i, p) in px.iter_mut().enumerate() {
                if !mine[i] {
                    *p = PixelOut {
                        tri: u32::MAX,
                        ..PixelOut::default()
                    };
                }
            }
        }
        let mut uncertain = px.iter().filter(|p| p.flags & PIXEL_UNCERTAIN != 0).count();
        let mut recast = if whole { n } else { 0 };
        let mut in_pass = 0;
        if inline {
            // Answered in the pass: the rays with an f64 cell (those with
            // more uncertain cells than the build answers are listed below).
            in_pass = px.iter().filter(|p| p.flags & PIXEL_RESOLVED != 0).count();
            uncertain += in_pass;
            recast = in_pass;
        }
        if adaptive {
            let list: Vec<u32> = (0..n as u32)
                .filter(|&i| px[i as usize].flags & PIXEL_UNCERTAIN != 0)
                .collect();
            if !list.is_empty() {
                recast += list.len();
                acc.unresolved.clear();
                // From each ray's first uncertain cell: the f32 pass found
                // no visible surface before it.
                let starts: Vec<f32> = px.iter().map(|p| p.restart).collect();
                px = self.run_parts(
                    &info,
                    Precision::F64,
                    camera,
                    Some(list),
                    Some(&starts),
                    false,
                    &mut acc,
                )?;
            }
        }
        let hit_part = if joined {
            Vec::new()
        } else {
            std::mem::take(&mut acc.hit_part)
        };
        let (cast_ms, recast_ms, overflow_recast, unresolved) = (
            acc.cast_ms,
            acc.recast_ms,
            acc.overflow_recast,
            acc.unresolved,
        );
        let structures: &[u32] = if info.needs_scene {
            &self.state.scenes[first.slot()]
                .as_ref()
                .expect("checked")
                .structures
        } else {
            &[]
        };
        let hits = to_hit_buffer(camera, &px, structures);
        self.state.last_frame = Some(LastFrame {
            size: [camera.width, camera.height],
            scene: info.needs_scene.then_some(first),
        });
        Ok(Frame {
            hits,
            cast_ms,
            recast_ms,
            frame_ms: t0.elapsed().as_secs_f64() * 1e3,
            uncertain,
            recast,
            in_pass,
            overflow_recast,
            unresolved,
            hit_part,
            joined,
        })
    }

    /// Puts a hit buffer cast elsewhere (a CPU caster) into the device's
    /// pixel answers, as if this driver had cast it: the presenter shows
    /// it ([`crate::Presenter::present`]).
    pub fn upload_pixels(&mut self, hits: &HitBuffer) -> Result<(), VkError> {
        self.dev.check()?;
        let n = hits.width as usize * hits.height as usize;
        self.frame_buffers(n as u64, 2 * n as u64)?;
        let px: Vec<PixelOut> = (0..n)
            .map(|i| PixelOut {
                t: hits.t[i],
                u: hits.u[i],
                v: hits.v[i],
                tri: hits.triangle[i],
                flags: 0,
                restart: 0.0,
            })
            .collect();
        let out = self.state.frame.get(Slot::Out).raw;
        let bytes = bytes_of(&px);
        self.dev
            .copy_into(bytes, &[(out, 0, 0, bytes.len().max(4) as u64)])
    }
}
