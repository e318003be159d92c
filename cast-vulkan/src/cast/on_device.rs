//! The frame kept on the device: collection passes list the pixels to
//! recast there, the parts walked one after another or joined, and the
//! answers read back on demand.

use super::*;

impl Gpu {
    /// Casts one frame as [`Gpu::cast`] (`adaptive`: as
    /// [`Gpu::cast`] adaptive, `precision` aside) and leaves it on the
    /// device: a collection pass lists the pixels to recast there
    /// (overflowing per-ray buffers, uncertain answers), the list passes
    /// read those lists, and only two counters come back to the host per
    /// pass — no read-back of the pixel buffer and no hit buffer, most of
    /// [`Frame::frame_ms`] at 1024×768. The answers are [`Gpu::cast`]'s bit
    /// for bit (tested); [`Gpu::read_hits`] reads them, the presenter shades
    /// them where they are. A scene in several out-of-core parts is walked
    /// in one pass by `vk-single` where the device has buffer addresses
    /// ([`crate::Settings::joined`], [`DeviceFrame::joined`]): each ray
    /// walks the whole grid as in core, each cell read from the part that
    /// holds it (the split tree in the part table names it), every part's
    /// buffers reached by their addresses, so the frame is an in-core
    /// frame's passes. Else
    /// part by part on the device (the collection lists each part's misses
    /// for the next); an adaptive frame over parts walked so, and a recast
    /// in f64 that overflows, go the host's way ([`DeviceFrame::host_lists`]).
    pub fn cast_on_device(
        &mut self,
        name: &str,
        mode: impl Into<PrecisionMode>,
        camera: &Camera,
    ) -> Result<DeviceFrame, VkError> {
        self.cast_on_device_then(name, mode.into(), camera, &mut || {})
    }

    /// [`Gpu::cast_on_device`] running `between` on the host once, while
    /// the device casts the first pass (before it, where the frame goes the
    /// host's way).
    pub(crate) fn cast_on_device_then(
        &mut self,
        name: &str,
        mode: PrecisionMode,
        camera: &Camera,
        between: &mut dyn FnMut(),
    ) -> Result<DeviceFrame, VkError> {
        let t0 = Instant::now();
        let info = self.frame_info(name, mode, camera)?;
        if name == "vk-selftest" {
            between();
            return self.device_frame_by_host(name, mode, camera);
        }
        // Parts walked in one pass are a frame as in core.
        let plan = self.plan(&info, mode, false);
        let (first, adaptive, whole) = (plan.first, plan.adaptive, plan.whole);
        let (joined, several) = (plan.joined, plan.several);
        if several && adaptive {
            // The recast in f64 starts each ray where its f32 walk over
            // the parts became uncertain, which the host's lists keep.
            between();
            return self.device_frame_by_host(name, mode, camera);
        }
        let n = camera.width * camera.height;
        if n >= ENTRY_CARRY {
            return Err(VkError::Setting(format!(
                "{}x{}: more pixels than a list entry can name",
                camera.width, camera.height
            )));
        }
        self.frame_buffers(u64::from(n), 2 * u64::from(n))?;
        // Lists of 256-byte multiples (binding offsets).
        let cap = n.next_multiple_of(COLLECT_HEADER as u32);
        self.ensure(
            Slot::Collect,
            // The frame's three lists, or the walk's three with their heads.
            (COLLECT_HEADER + 3 * u64::from(LIST_HEAD + cap)) * 4,
        )?;
        let collector = self.pipes.pipeline(&self.dev, self.collector_key())?;
        if several {
            let mut fr =
                self.walk_parts_on_device(&info, first, camera, collector, cap, t0, between)?;
            fr.recast = if whole { n as usize } else { 0 };
            return Ok(fr);
        }
        let (info, inline) = (plan.caster, plan.inline);
        let part = if joined { JOINED } else { 0 };
        let tail = Tail::Collect {
            pipeline: collector,
            pixels: n,
            cap,
        };
        let mut fr = DeviceFrame {
            recast: if whole { n as usize } else { 0 },
            joined,
            ..DeviceFrame::default()
        };
        let pass =
            |g: &mut Self, variant, precision, listing, list_at, between: &mut dyn FnMut()| {
                g.device_pass(
                    &info,
                    variant,
                    precision,
                    part,
                    camera,
                    (listing, list_at),
                    tail,
                    t0,
                    between,
                )
            };
        let (ms, lists_ms, [mut over, mut unc, mut resolved]) =
            pass(self, info.variant, first, Listing::default(), None, between)?;
        fr.cast_ms += ms;
        fr.recast_ms += lists_ms;
        if over > 0 {
            if let Some(big) = info.big {
                fr.overflow_recast += over as usize;
                let l = Listing {
                    count: over,
                    restart_offset: None,
                    counted: None,
                };
                let (ms, lists_ms, counts) =
                    pass(self, big, first, l, Some(COLLECT_HEADER * 4), &mut || {})?;
                fr.recast_ms += ms + lists_ms;
                [over, unc, resolved] = counts;
            }
        }
        fr.unresolved = over as usize;
        fr.uncertain = unc as usize;
        if inline {
            // Answered in the pass: the rays with an f64 cell.
            fr.uncertain = (resolved + unc) as usize;
            fr.recast = resolved as usize;
            fr.in_pass = resolved as usize;
        }
        // Rays with more uncertain cells than the adaptive build answers
        // in the pass are listed as without it.
        if adaptive && unc > 0 {
            if over > 0 {
                // The f64 pass's overflow could not be told from f32's.
                return self.device_frame_by_host(name, PrecisionMode::Adaptive, camera);
            }
            fr.recast += unc as usize;
            let l = Listing {
                count: unc,
                restart_offset: Some(cap),
                counted: None,
            };
            let at = (COLLECT_HEADER + u64::from(cap)) * 4;
            let (ms, lists_ms, [over64, ..]) = pass(
                self,
                info.list_variant(),
                Precision::F64,
                l,
                Some(at),
                &mut || {},
            )?;
            fr.recast_ms += ms + lists_ms;
            if over64 > 0 {
                // Its overflow recast starts at the f32 pass's parameters,
                // which the host's lists keep.
                return self.device_frame_by_host(name, PrecisionMode::Adaptive, camera);
            }
        }
        self.state.last_frame = Some(LastFrame {
            size: [camera.width, camera.height],
            scene: info.needs_scene.then_some(first),
        });
        fr.frame_ms = t0.elapsed().as_secs_f64() * 1e3;
        Ok(fr)
    }

    /// The collection's pipeline: with subgroup ballots where the device
    /// has them and the settings allow it.
    pub(super) fn collector_key(&self) -> PipelineKey {
        let ballot = self.settings.ballot && self.info().subgroup_ballot;
        PipelineKey {
            variant: Variant::of(if ballot {
                Program::CollectBallot
            } else {
                Program::Collect
            }),
            precision: Precision::F32,
            workgroup: self.settings.workgroup,
        }
    }

    /// [`Gpu::cast_on_device`] through the host's lists.
    pub(super) fn device_frame_by_host(
        &mut self,
        name: &str,
        mode: PrecisionMode,
        camera: &Camera,
    ) -> Result<DeviceFrame, VkError> {
        Ok(self.cast_subset(name, mode, camera, None)?.summary())
    }

    /// One pass of [`Gpu::cast_on_device`] (over `part`: the only one, or
    /// every part joined) followed by the collection: its GPU time, the
    /// collection's, and the counters.
    #[allow(clippy::too_many_arguments)]
    pub(super) fn device_pass(
        &mut self,
        info: &CasterInfo,
        variant: Variant,
        precision: Precision,
        part: usize,
        camera: &Camera,
        (listing, list_at): (Listing, Option<u64>),
        tail: Tail,
        t0: Instant,
        between: &mut dyn FnMut(),
    ) -> Result<(f64, f64, [u32; 3]), VkError> {
        let (pipeline, groups) =
            self.prepare_listed(info, variant, precision, part, camera, listing)?;
        self.dispatch_then(pipeline, precision, part, groups, tail, list_at, 1, between)?;
        let (ms, lists_ms, c) = self.collected(t0, 1);
        Ok((ms, lists_ms, [c[0], c[1], c[4]]))
    }

    /// Casts the frame through the scene's out-of-core parts front to back
    /// and leaves it on the device ([`Gpu::cast_on_device`] of a scene in
    /// parts), in one submission: the first part's pass casts the whole
    /// frame; after each part's pass the collection (`COLLECT_MODE_PART`)
    /// lists its misses for the next part and its overflowing pixels for
    /// the part's overflow recast, whose collection lists its misses too;
    /// a one-invocation step writes the sizes of the next passes over a
    /// list, which run as indirect dispatches and read the list's count
    /// where the device wrote it ([`PARAM_COUNTED`]). The two pending lists
    /// alternate; an entry's high bit (`ENTRY_CARRY`) says an earlier part
    /// left the pixel uncertain, so the answers and the counts are those of
    /// [`Self::run_parts`] (tested). A last collection over the frame counts
    /// the uncertain and unresolved pixels, the only words read back.
    #[allow(clippy::too_many_arguments)]
    pub(super) fn walk_parts_on_device(
        &mut self,
        info: &CasterInfo,
        precision: Precision,
        camera: &Camera,
        collector: vk::Pipeline,
        cap: u32,
        t0: Instant,
        between: &mut dyn FnMut(),
    ) -> Result<DeviceFrame, VkError> {
        let n = camera.width * camera.height;
        let order = {
            let s = self.state.scenes[precision.slot()]
                .as_ref()
                .expect("a scene in parts");
            eye_order(&s.tree, s.origin, s.inv_cell, camera.order_point())
        };
        let wg = self.settings.workgroup;
        let header = COLLECT_HEADER as u32;
        let over_at = header;
        let pending_at = [header + LIST_HEAD + cap, header + 2 * (LIST_HEAD + cap)];
        let pipeline = |g: &mut Self, variant| {
            let key = g.key_of(info, variant, precision);
            g.pipes.pipeline(&g.dev, key)
        };
        let first_pass = pipeline(self, info.variant)?;
        let list_pass = pipeline(self, info.list_variant())?;
        let big_pass = match info.big {
            Some(b) => Some(pipeline(self, b)?),
            None => None,
        };
        // Each part's parameters (its box; the list it reads) and lists.
        struct Step {
            main: Vec<u8>,
            big: Vec<u8>,
            src: u32,
            dst: u32,
        }
        let mut steps = Vec::with_capacity(order.len());
        for (k, &part) in order.iter().enumerate() {
            let (src, dst) = if k == 0 {
                (0, pending_at[0])
            } else {
                (pending_at[(k + 1) % 2], pending_at[k % 2])
            };
            let listing = |at| Listing {
                counted: (at > 0).then_some(at),
                ..Listing::default()
            };
            self.write_params_of(precision, camera, listing(src), part);
            let main = std::mem::take(&mut self.state.params_bytes);
            // The overflow recast's, where the caster has one.
            let big = if big_pass.is_some() {
                self.write_params_of(precision, camera, listing(over_at), part);
                std::mem::take(&mut self.state.params_bytes)
            } else {
                Vec::new()
            };
            steps.push(Step {
                main,
                big,
                src,
                dst,
            });
        }
        let collect = self.state.frame.get(Slot::Collect).raw;
        let sets = self.pipes.walk_sets(order.len())?.to_vec();
        for (&set, &part) in sets.iter().zip(&order) {
            let raw = self.bindings(precision, part, (collect, 0), collect);
            // SAFETY: the walk's sets are not in use (every submission is
            // waited for).
            unsafe { crate::vk::commands::write_storage_set(self.dev.device(), set, &raw) };
        }
        let params = self.state.frame.get(Slot::Params).raw;
        let readback = self.state.frame.get(Slot::ReadBack).raw;
        let (layout, queries) = (self.pipes.pipeline_layout, self.dev.queries);
        let frame_groups = [camera.width.div_ceil(wg[0]), camera.height.div_ceil(wg[1])];
        let wg_invocations = wg[0] * wg[1];
        self.dev.submit_then(
            |d, cmd| {
                // SAFETY (whole block): recording into the begun command
                // buffer with live objects of this device; every step is
                // ordered after the last by a full barrier (compute,
                // transfers and indirect reads).
                unsafe {
                    let barrier = || {
                        memory_barrier(
                            d,
                            cmd,
                            (
                                vk::PipelineStageFlags::COMPUTE_SHADER
                                    | vk::PipelineStageFlags::TRANSFER,
                                vk::AccessFlags::SHADER_WRITE | vk::AccessFlags::TRANSFER_WRITE,
                            ),
                            (
                                vk::PipelineStageFlags::COMPUTE_SHADER
                                    | vk::PipelineStageFlags::TRANSFER
                                    | vk::PipelineStageFlags::DRAW_INDIRECT,
                                vk::AccessFlags::SHADER_READ
                                    | vk::AccessFlags::SHADER_WRITE
                                    | vk::AccessFlags::TRANSFER_READ
                                    | vk::AccessFlags::TRANSFER_WRITE
                                    | vk::AccessFlags::INDIRECT_COMMAND_READ,
                            ),
                        )
                    };
                    // The collection's step: mode, source, pending and
                    // overflow lists (words 5-10).
                    let step = |mode: u32, src: u32, dst: u32| {
                        let w = [mode, src, 0, dst, over_at, wg_invocations];
                        d.cmd_update_buffer(cmd, collect, 5 * 4, bytemuck::bytes_of(&w));
                        barrier();
                    };
                    let bind = |p: vk::Pipeline, set: vk::DescriptorSet| {
                        d.cmd_bind_pipeline(cmd, vk::PipelineBindPoint::COMPUTE, p);
                        d.cmd_bind_descriptor_sets(
                            cmd,
                            vk::PipelineBindPoint::COMPUTE,
                            layout,
                            0,
                            &[set],
                            &[],
                        );
                    };
                    let finish = |src: u32, set| {
                        step(COLLECT_MODE_FINISH, src, 0);
                        bind(collector, set);
                        d.cmd_dispatch(cmd, 1, 1, 1);
                        barrier();
                    };
                    if let Some(q) = queries {
                        d.cmd_reset_query_pool(cmd, q, 0, 3);
                    }
                    // The header and the lists' counts start at zero.
                    d.cmd_fill_buffer(cmd, collect, 0, COLLECT_HEADER * 4, 0);
                    for at in [over_at, pending_at[0], pending_at[1]] {
                        d.cmd_fill_buffer(cmd, collect, u64::from(at) * 4, 4, 0);
                    }
                    barrier();
                    d.cmd_update_buffer(cmd, collect, 2 * 4, bytemuck::bytes_of(&[n, cap]));
                    if let Some(q) = queries {
                        d.cmd_write_timestamp(cmd, vk::PipelineStageFlags::TOP_OF_PIPE, q, 0);
                    }
                    for (k, (st, &set)) in steps.iter().zip(&sets).enumerate() {
                        if k > 0 {
                            // The lists this part writes: empty.
                            d.cmd_fill_buffer(cmd, collect, u64::from(st.dst) * 4, 4, 0);
                            d.cmd_fill_buffer(cmd, collect, u64::from(over_at) * 4, 4, 0);
                        }
                        d.cmd_update_buffer(cmd, params, 0, &st.main);
                        barrier();
                        if k == 0 {
                            bind(first_pass, set);
                            d.cmd_dispatch(cmd, frame_groups[0].max(1), frame_groups[1].max(1), 1);
                            if let Some(q) = queries {
                                d.cmd_write_timestamp(
                                    cmd,
                                    vk::PipelineStageFlags::BOTTOM_OF_PIPE,
                                    q,
                                    1,
                                );
                            }
                        } else {
                            bind(list_pass, set);
                            d.cmd_dispatch_indirect(cmd, collect, (u64::from(st.src) + 1) * 4);
                        }
                        barrier();
                        step(COLLECT_MODE_PART, st.src, st.dst);
                        bind(collector, set);
                        if k == 0 {
                            let [gx, gy] = collect_groups(n);
                            d.cmd_dispatch(cmd, gx, gy, 1);
                        } else {
                            d.cmd_dispatch_indirect(cmd, collect, (u64::from(st.src) + 4) * 4);
                        }
                        barrier();
                        if let Some(big) = big_pass {
                            finish(over_at, set);
                            d.cmd_update_buffer(cmd, params, 0, &st.big);
                            barrier();
                            bind(big, set);
                            d.cmd_dispatch_indirect(cmd, collect, (u64::from(over_at) + 1) * 4);
                            barrier();
                            step(COLLECT_MODE_PART_BIG, over_at, st.dst);
                            bind(collector, set);
                            d.cmd_dispatch_indirect(cmd, collect, (u64::from(over_at) + 4) * 4);
                            barrier();
                        }
                        finish(st.dst, set);
                    }
                    // The frame's counts: uncertain and still overflowing.
                    d.cmd_fill_buffer(cmd, collect, 0, 2 * 4, 0);
                    step(COLLECT_MODE_FRAME, 0, 0);
                    bind(collector, sets[0]);
                    let [gx, gy] = collect_groups(n);
                    d.cmd_dispatch(cmd, gx, gy, 1);
                    if let Some(q) = queries {
                        d.cmd_write_timestamp(cmd, vk::PipelineStageFlags::BOTTOM_OF_PIPE, q, 2);
                    }
                    copy_written_for_host(d, cmd, collect, readback, COLLECT_READ);
                }
            },
            between,
        )?;
        let (cast_ms, rest_ms, c) = self.collected(t0, 1);
        let fr = DeviceFrame {
            cast_ms,
            recast_ms: rest_ms,
            unresolved: c[0] as usize,
            uncertain: c[1] as usize,
            overflow_recast: if info.big.is_some() {
                c[11] as usize
            } else {
                0
            },
            frame_ms: t0.elapsed().as_secs_f64() * 1e3,
            ..DeviceFrame::default()
        };
        self.state.last_frame = Some(LastFrame {
            size: [camera.width, camera.height],
            scene: info.needs_scene.then_some(precision),
        });
        Ok(fr)
    }

    /// After a submission of `repeat` (0 or 1) passes and the collection:
    /// the pass's GPU time and the collection's (host time since `t0`
    /// without timestamps), and the header words the collection wrote
    /// (counters: overflow, uncertain, answered in f64 in the pass, pending).
    pub(super) fn collected(&self, t0: Instant, repeat: u32) -> (f64, f64, [u32; COLLECT_WORDS]) {
        let m = self.state.frame.read_back();
        let mut c = [0u32; COLLECT_WORDS];
        c.copy_from_slice(&collect::<u32>(&m[..COLLECT_READ as usize]));
        let (ms, lists_ms) = match (self.dev.timestamps_each(repeat + 1), repeat) {
            (Some(t), 1) => (t[0], t[1]),
            (Some(t), _) => (0.0, t[0]),
            (None, _) => (t0.elapsed().as_secs_f64() * 1e3, 0.0),
        };
        (ms, lists_ms, c)
    }

    /// The hit buffer of the answers the device holds for `camera`'s frame
    /// (the last cast of that size: [`Gpu::cast_on_device`]).
    pub fn read_hits(&mut self, camera: &Camera) -> Result<HitBuffer, VkError> {
        self.dev.check()?;
        let n = camera.width as usize * camera.height as usize;
        let bytes = (n * std::mem::size_of::<PixelOut>()) as u64;
        let Some(last) = self
            .state
            .last_frame
            .filter(|l| l.size == [camera.width, camera.height])
        else {
            return Err(VkError::Setting(format!(
                "no frame of {}x{} on the device",
                camera.width, camera.height
            )));
        };
        let (out, readback) = (
            self.state.frame.get(Slot::Out).raw,
            self.state.frame.get(Slot::ReadBack).raw,
        );
        self.dev.submit(|d, cmd| {
            // SAFETY: recording into the begun command buffer with live
            // buffers of this device.
            unsafe {
                copy_written_for_host(d, cmd, out, readback, bytes);
            }
        })?;
        let px = self.read_pixels(n);
        let structures: &[u32] = match last.scene {
            Some(p) => {
                &self.state.scenes[p.slot()]
                    .as_ref()
                    .expect("cast")
                    .structures
            }
            None => &[],
        };
        Ok(to_hit_buffer(camera, &px, structures))
    }
}
