//! Recording a pass: the frame's buffers, the bindings, the parameters and
//! list uploads, the dispatch and its timestamps, the pipeline a pass takes
//! (the frame's plan and the triangle test).

use super::*;

impl Gpu {
    /// The frame's buffers grown for `pixels` pixels and a host list of
    /// `list` words.
    pub(super) fn frame_buffers(&mut self, pixels: u64, list: u64) -> Result<(), VkError> {
        let out_bytes = pixels * std::mem::size_of::<PixelOut>() as u64;
        let (f, dev) = (&mut self.state.frame, &mut self.dev);
        f.ensure(dev, Slot::Out, out_bytes)?;
        f.ensure(dev, Slot::ReadBack, out_bytes)?;
        f.ensure(dev, Slot::List, list * 4)
    }

    /// Makes sure the frame's buffer `slot` holds at least `size` bytes.
    pub(super) fn ensure(&mut self, slot: Slot, size: u64) -> Result<(), VkError> {
        self.state.frame.ensure(&mut self.dev, slot, size)
    }

    /// One dispatch of `pipeline` over `groups` work groups with the scene
    /// of `f64` (or dummies), timestamps around it, then `tail`: the copy of
    /// the first bytes of the output into the read-back buffer, or the list
    /// collection. The list binding is the host's list buffer, or (`list_at`)
    /// the collection buffer from that byte offset.
    #[allow(clippy::too_many_arguments)]
    pub(super) fn dispatch(
        &mut self,
        pipeline: vk::Pipeline,
        precision: Precision,
        part: usize,
        groups: [u32; 2],
        tail: Tail,
        list_at: Option<u64>,
        repeat: u32,
    ) -> Result<(), VkError> {
        self.dispatch_then(
            pipeline,
            precision,
            part,
            groups,
            tail,
            list_at,
            repeat,
            &mut || {},
        )
    }

    /// [`Self::dispatch`] running `between` on the host while the device
    /// works (`Device::submit_then`).
    #[allow(clippy::too_many_arguments)]
    pub(super) fn dispatch_then(
        &mut self,
        pipeline: vk::Pipeline,
        precision: Precision,
        part: usize,
        groups: [u32; 2],
        tail: Tail,
        list_at: Option<u64>,
        repeat: u32,
        between: &mut dyn FnMut(),
    ) -> Result<(), VkError> {
        let f = &self.state.frame;
        let collect = f.get(Slot::Collect).raw;
        let list = match list_at {
            Some(at) => (collect, at),
            None => (f.get(Slot::List).raw, 0),
        };
        let eight = match tail {
            Tail::Collect { .. } => collect,
            Tail::ReadBack(_) => f.get(Slot::Stats).raw,
        };
        let raw = self.bindings(precision, part, list, eight);
        // The last parameters set (a dispatch without new ones repeats
        // them).
        let params_bytes = self.state.params_bytes.clone();
        let f = &self.state.frame;
        let params_raw = f.get(Slot::Params).raw;
        let readback = f.get(Slot::ReadBack).raw;
        let out_raw = f.get(Slot::Out).raw;
        // SAFETY: the set is not in use (every submission is waited for).
        unsafe { crate::vk::commands::write_storage_set(self.dev.device(), self.pipes.set, &raw) };
        let (layout, set, queries) = (self.pipes.pipeline_layout, self.pipes.set, self.dev.queries);
        let stamps = repeat + 1 + u32::from(matches!(tail, Tail::Collect { .. }));
        self.dev.submit_then(
            |d, cmd| {
                // SAFETY: recording into the begun command buffer with live
                // objects of this device.
                unsafe {
                    if !params_bytes.is_empty() {
                        // At most 65 536 bytes, a multiple of 4: Params is
                        // 128 or 192.
                        d.cmd_update_buffer(cmd, params_raw, 0, &params_bytes);
                        memory_barrier(
                            d,
                            cmd,
                            (
                                vk::PipelineStageFlags::TRANSFER,
                                vk::AccessFlags::TRANSFER_WRITE,
                            ),
                            (
                                vk::PipelineStageFlags::COMPUTE_SHADER,
                                vk::AccessFlags::SHADER_READ,
                            ),
                        );
                    }
                    if let Some(q) = queries {
                        d.cmd_reset_query_pool(cmd, q, 0, stamps);
                    }
                    if let Tail::Collect { pixels, cap, .. } = tail {
                        let c = collect;
                        // The counters start at zero; the pixel count, the
                        // lists' capacity and the frame mode for the shader.
                        let words: [u32; 6] = [0, 0, pixels, cap, 0, COLLECT_MODE_FRAME];
                        d.cmd_update_buffer(cmd, c, 0, bytemuck::bytes_of(&words));
                        memory_barrier(
                            d,
                            cmd,
                            (
                                vk::PipelineStageFlags::TRANSFER,
                                vk::AccessFlags::TRANSFER_WRITE,
                            ),
                            (
                                vk::PipelineStageFlags::COMPUTE_SHADER,
                                vk::AccessFlags::SHADER_READ | vk::AccessFlags::SHADER_WRITE,
                            ),
                        );
                    }
                    if let Some(q) = queries {
                        d.cmd_write_timestamp(cmd, vk::PipelineStageFlags::TOP_OF_PIPE, q, 0);
                    }
                    d.cmd_bind_pipeline(cmd, vk::PipelineBindPoint::COMPUTE, pipeline);
                    d.cmd_bind_descriptor_sets(
                        cmd,
                        vk::PipelineBindPoint::COMPUTE,
                        layout,
                        0,
                        &[set],
                        &[],
                    );
                    for i in 0..repeat {
                        if i > 0 {
                            // Each repetition after the previous one (they
                            // write the same pixels): timed one by one.
                            memory_barrier(
                                d,
                                cmd,
                                (
                                    vk::PipelineStageFlags::COMPUTE_SHADER,
                                    vk::AccessFlags::SHADER_WRITE,
                                ),
                                (
                                    vk::PipelineStageFlags::COMPUTE_SHADER,
                                    vk::AccessFlags::SHADER_WRITE,
                                ),
                            );
                        }
                        d.cmd_dispatch(cmd, groups[0].max(1), groups[1].max(1), 1);
                        if let Some(q) = queries {
                            d.cmd_write_timestamp(
                                cmd,
                                vk::PipelineStageFlags::BOTTOM_OF_PIPE,
                                q,
                                i + 1,
                            );
                        }
                    }
                    let (src, bytes) = match tail {
                        Tail::ReadBack(bytes) => (out_raw, bytes),
                        Tail::Collect {
                            pipeline: cp,
                            pixels,
                            ..
                        } => {
                            // The answers, to the collection.
                            memory_barrier(
                                d,
                                cmd,
                                (
                                    vk::PipelineStageFlags::COMPUTE_SHADER,
                                    vk::AccessFlags::SHADER_WRITE,
                                ),
                                (
                                    vk::PipelineStageFlags::COMPUTE_SHADER,
                                    vk::AccessFlags::SHADER_READ,
                                ),
                            );
                            d.cmd_bind_pipeline(cmd, vk::PipelineBindPoint::COMPUTE, cp);
                            let [gx, gy] = collect_groups(pixels);
                            d.cmd_dispatch(cmd, gx, gy, 1);
                            if let Some(q) = queries {
                                d.cmd_write_timestamp(
                                    cmd,
                                    vk::PipelineStageFlags::BOTTOM_OF_PIPE,
                                    q,
                                    repeat + 1,
                                );
                            }
                            (collect, COLLECT_READ)
                        }
                    };
                    // To the copy, and to the host (the instrumented build's
                    // counters are read where the shader wrote them).
                    memory_barrier(
                        d,
                        cmd,
                        (
                            vk::PipelineStageFlags::COMPUTE_SHADER,
                            vk::AccessFlags::SHADER_WRITE,
                        ),
                        (
                            vk::PipelineStageFlags::TRANSFER | vk::PipelineStageFlags::HOST,
                            vk::AccessFlags::TRANSFER_READ | vk::AccessFlags::HOST_READ,
                        ),
                    );
                    copy_for_host(d, cmd, src, readback, bytes);
                }
            },
            between,
        )
    }

    /// The descriptors of a pass over part `part` of the scene in `f64`'s
    /// precision: its scene buffers (and the f64 scene's first part beside
    /// an f32 pass, for the adaptive build), the parameters, the pixels,
    /// `list` (buffer, offset) at the list binding and `eight` (the
    /// collection or the instrumented build's counters) at binding 8;
    /// the dummy buffer elsewhere.
    pub(super) fn bindings(
        &self,
        precision: Precision,
        part: usize,
        list: (vk::Buffer, u64),
        eight: vk::Buffer,
    ) -> [(vk::Buffer, u64, u64); BINDINGS as usize] {
        let st = &self.state;
        let dummy = st.frame.get(Slot::Dummy).raw;
        let mut raw = [(dummy, 0, vk::WHOLE_SIZE); BINDINGS as usize];
        if let Some(s) = &st.scenes[precision.slot()] {
            // The joined walk reads the metadata (every part's) at binding 0.
            let part = if part == JOINED { 0 } else { part };
            for (k, b) in s.parts[part].iter().enumerate() {
                raw[SCENE_BINDINGS[k] as usize] = (b.raw, 0, vk::WHOLE_SIZE);
            }
        }
        // The f64 scene beside an f32 pass, for the adaptive build (its
        // first part: the build runs where the scene is one part).
        if let (Precision::F32, Some(s)) = (precision, &st.scenes[1]) {
            for (k, binding) in F64_SCENE_BINDINGS {
                raw[binding as usize] = (s.parts[0][k].raw, 0, vk::WHOLE_SIZE);
            }
        }
        let params = st.frame.get(Slot::Params).raw;
        raw[5] = (params, 0, vk::WHOLE_SIZE);
        raw[PARAMS64_BINDING as usize] = (params, PARAMS64_AT, vk::WHOLE_SIZE);
        raw[6] = (st.frame.get(Slot::Out).raw, 0, vk::WHOLE_SIZE);
        raw[7] = (list.0, list.1, vk::WHOLE_SIZE);
        raw[TABLE_BINDING as usize] = (params, TABLE_AT, vk::WHOLE_SIZE);
        raw[8] = (eight, 0, vk::WHOLE_SIZE);
        raw
    }

    /// The plan of a frame of `info` in `mode` (`subset`: some pixels
    /// only) over the scenes uploaded now ([`crate::plan`]).
    pub(super) fn plan(&self, info: &CasterInfo, mode: PrecisionMode, subset: bool) -> FramePlan {
        let summary = |p: Precision| {
            self.state.scenes[p.slot()].as_ref().map(|s| SceneSummary {
                parts: s.parts.len(),
                share: s.share,
                live: self.state.live[p.slot()].is_some(),
                shape: s.shape,
                f32_resolves: s.f32_resolves,
            })
        };
        crate::plan::frame(&FrameInput {
            caster: *info,
            mode,
            subset,
            scenes: [summary(Precision::F32), summary(Precision::F64)],
            device_joins: self.dev.joined,
            settings_joined: self.settings.joined,
            adaptive_mode: self.settings.adaptive,
        })
    }

    /// [`Self::write_params`] in `precision`.
    pub(super) fn write_params_of(
        &mut self,
        precision: Precision,
        camera: &Camera,
        listing: Listing,
        part: usize,
    ) {
        if precision == Precision::F64 {
            self.write_params::<f64>(camera, listing, part);
        } else {
            self.write_params::<f32>(camera, listing, part);
        }
    }

    pub(super) fn write_params<S: Real>(&mut self, camera: &Camera, listing: Listing, part: usize)
    where
        Params<S>: Pod,
    {
        let mut p = Params::<S>::new(camera, self.settings.workgroup);
        if let Some(s) = &self.state.scenes[S::PRECISION.slot()] {
            (p.part_lo, p.part_hi) = if part == JOINED {
                ([0; 3], [s.shape[0], s.shape[1], s.shape[2]])
            } else {
                s.boxes[part]
            };
            if s.parts.len() > 1 {
                p.flags |= PARAM_PARTS;
            }
        }
        if self.info().kind == crate::DeviceKind::Cpu {
            // llvmpipe's loop limit (65 535 iterations per invocation, all
            // loops together) leaves room for about this many footprint
            // cells besides the rays' own work.
            p.loop_budget = LLVMPIPE_PACKET_CELLS;
        }
        if let Some(base) = listing.counted {
            p.flags |= PARAM_LIST | PARAM_COUNTED;
            p.list_base = base;
        } else if listing.count > 0 {
            p.flags |= PARAM_LIST;
            p.list_count = listing.count;
            p.list_spread = self.list_spread(listing.count);
            if let Some(at) = listing.restart_offset {
                p.flags |= PARAM_RESTART;
                p.restart_offset = at;
            }
        }
        self.set_params(bytemuck::bytes_of(&p));
    }

    /// The host's list for the next pass, into the device-local list
    /// buffer: copied first in the pass's submission (from the kept
    /// staging buffer), so the listed rays read it from device memory.
    pub(super) fn write_list(&mut self, bytes: &[u8]) -> Result<(), VkError> {
        let raw = self.state.frame.get(Slot::List).raw;
        self.dev
            .copy_deferred(bytes, &[(raw, 0, 0, bytes.len() as u64)], None)
    }

    /// The parameters of the next dispatch: `dispatch` writes them into the
    /// device-local parameter buffer at the start of its command buffer
    /// (`vkCmdUpdateBuffer`), so every invocation reads them from device
    /// memory, never over the bus from a host-visible heap.
    pub(super) fn set_params(&mut self, bytes: &[u8]) {
        self.state.params_bytes.clear();
        self.state.params_bytes.extend_from_slice(bytes);
    }

    /// Variant `variant` of `info` with the triangle test the settings
    /// choose for it, in `precision`, over a scene of `per_volume`
    /// triangles a volume.
    pub(super) fn with_test(
        &self,
        info: &CasterInfo,
        variant: Variant,
        precision: Precision,
        per_volume: u32,
    ) -> Variant {
        variant.mt(info.counting
            && self
                .settings
                .triangle_test
                .moller_trumbore_in(&variant, precision, per_volume))
    }

    /// The average triangles a volume of the f32 scene, which the adaptive
    /// f32 pass walks: its live mirror's counts where live, else the
    /// upload's (0: none uploaded).
    pub(super) fn per_volume(&self) -> u32 {
        let f32 = Precision::F32.slot();
        if let Some(live) = &self.state.live[f32] {
            let (triangles, structures) = live.counts();
            return grid::per_volume(triangles as usize, structures as usize);
        }
        self.state.scenes[f32].as_ref().map_or(0, |s| {
            grid::per_volume(s.shape[5] as usize, s.shape[6] as usize)
        })
    }
}
