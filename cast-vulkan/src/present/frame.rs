//! A frame presented: the pixel answers bound, the swapchain image
//! acquired, the shading, the overlay and the copy to the window recorded
//! in one command buffer, submitted, shown; and the composite read back.

use super::*;

/// The swapchain image a frame goes to.
enum Target {
    /// Headless: the composite stays for [`Presenter::read_view`].
    Composite,
    /// The acquired swapchain image.
    Swapchain(u32),
    /// The swapchain went stale.
    Outdated,
}

impl Presenter {
    /// Shades the last cast of `gpu` (for `camera`, whose size must be the
    /// presenter's), draws the overlays and shows the result.
    pub fn present(&mut self, gpu: &mut Gpu, camera: &Camera) -> Result<Presented, VkError> {
        self.present_scaled(gpu, camera, 1)
    }

    /// [`Presenter::present`] of a cast made at `1 / scale` of the
    /// resolution (`ceil(width / scale) × ceil(height / scale)` pixels, the
    /// same view): each of its answers fills a `scale × scale` block. A
    /// viewer on a slow device casts so while the camera moves.
    pub fn present_scaled(
        &mut self,
        gpu: &mut Gpu,
        camera: &Camera,
        scale: u32,
    ) -> Result<Presented, VkError> {
        gpu.dev.check()?;
        let t0 = std::time::Instant::now();
        let scale = scale.max(1);
        self.bind(gpu, camera, scale)?;
        // Acquire first: a stale swapchain is reported before recording.
        let image_index = match self.acquire()? {
            Target::Outdated => return Ok(Presented::Outdated),
            Target::Composite => None,
            Target::Swapchain(i) => Some(i),
        };
        let p = self.present_params(camera, scale);
        let o = overlay_params(camera, self.mesh_color);
        let d = gpu.dev.device().clone();
        let cmd = self.cmd;
        // SAFETY (whole block): recording into this presenter's idle
        // command buffer with live objects; every barrier covers what the
        // next command reads.
        unsafe {
            call(
                "vkBeginCommandBuffer",
                d.begin_command_buffer(
                    cmd,
                    &vk::CommandBufferBeginInfo::default()
                        .flags(vk::CommandBufferUsageFlags::ONE_TIME_SUBMIT),
                ),
            )?;
            self.record_shade(&d, &p);
            self.record_overlay(&d, &o);
            if let (Some(win), Some(i)) = (&self.window, image_index) {
                self.record_to_window(&d, win.images[i as usize]);
            }
            call("vkEndCommandBuffer", d.end_command_buffer(cmd))?;
        }
        if self.submit_and_show(gpu, image_index)? {
            return Ok(Presented::Outdated);
        }
        Ok(Presented::Shown {
            ms: t0.elapsed().as_secs_f64() * 1e3,
        })
    }

    /// Checks that the last cast fits the frame and binds the pixel
    /// answers with the presenter's buffers.
    fn bind(&mut self, gpu: &Gpu, camera: &Camera, scale: u32) -> Result<(), VkError> {
        if (camera.width, camera.height) != (self.width, self.height) {
            return Err(VkError::Setting(format!(
                "present: the camera is {}×{}, the presenter {}×{}",
                camera.width, camera.height, self.width, self.height
            )));
        }
        let px = self.width.div_ceil(scale) as u64 * self.height.div_ceil(scale) as u64;
        let answers = gpu.pixel_answers();
        if answers.size < px * std::mem::size_of::<crate::abi::layout::PixelOut>() as u64 {
            return Err(VkError::Setting(
                "present: no cast of this size to show (cast first)".into(),
            ));
        }
        let out = answers.raw;
        let d = gpu.dev.device();
        let bufs = [
            out,
            self.normals.as_ref().expect("init").raw,
            self.color_buf.as_ref().expect("resize").raw,
            self.depth_buf.as_ref().expect("resize").raw,
            self.text_buf.as_ref().expect("init").raw,
            self.pixel_tint.as_ref().expect("init").raw,
        ];
        let ranges: Vec<(vk::Buffer, u64, u64)> =
            bufs.iter().map(|&b| (b, 0, vk::WHOLE_SIZE)).collect();
        // SAFETY: the set is idle (every submission is waited for).
        unsafe { write_storage_set(d, self.set, &ranges) };
        Ok(())
    }

    /// The swapchain image of the frame (acquired), or the composite when
    /// headless.
    fn acquire(&self) -> Result<Target, VkError> {
        if let Some(w) = &self.window {
            // SAFETY: the swapchain and semaphore are live; the semaphore is
            // unsignalled (each acquire's signal is waited by a submission).
            let r = unsafe {
                w.swapchain_fn.acquire_next_image(
                    w.swapchain,
                    5_000_000_000,
                    w.acquired,
                    vk::Fence::null(),
                )
            };
            return match r {
                Ok((i, _)) => Ok(Target::Swapchain(i)),
                Err(vk::Result::ERROR_OUT_OF_DATE_KHR) => Ok(Target::Outdated),
                Err(result) => Err(VkError::Call {
                    what: "vkAcquireNextImageKHR",
                    result,
                }),
            };
        }
        Ok(Target::Composite)
    }

    /// `present.comp`'s parameters for `camera` at `scale`.
    fn present_params(&self, camera: &Camera, scale: u32) -> PresentParams {
        let frame = camera.frame();
        let s = scale.max(1);
        let px = u64::from(self.width.div_ceil(s)) * u64::from(self.height.div_ceil(s));
        PresentParams {
            f: [frame.f.x, frame.f.y, frame.f.z, frame.th].map(|x| x as f32),
            r: [frame.r.x, frame.r.y, frame.r.z, frame.aspect].map(|x| x as f32),
            v: [frame.v.x, frame.v.y, frame.v.z, camera.near].map(|x| x as f32),
            size: [self.width, self.height],
            text_size: self.text_size,
            far_plane: camera.far as f32,
            flags: if self.bgra() { PRESENT_BGRA } else { 0 }
                | if self.pixel_tints >= px {
                    PRESENT_PIXEL_TINT
                } else {
                    0
                },
            normal_count: self.normal_count,
            scale,
        }
    }

    /// Records the shading of the bound answers into the colour buffer and
    /// its copy into the composite image.
    ///
    /// # Safety
    /// `cmd` is recording; the set is bound to live buffers ([`Self::bind`]).
    unsafe fn record_shade(&self, d: &ash::Device, p: &PresentParams) {
        let cmd = self.cmd;
        let color = self.color.as_ref().expect("resize").raw;
        let color_buf = self.color_buf.as_ref().expect("resize").raw;
        let (w, h) = (self.width, self.height);
        // SAFETY: the caller's recording command buffer; live objects.
        unsafe {
            // The cast's writes (its submission was waited for; the barrier
            // makes them visible to this pass).
            memory_barrier(
                d,
                cmd,
                (
                    vk::PipelineStageFlags::COMPUTE_SHADER | vk::PipelineStageFlags::TRANSFER,
                    vk::AccessFlags::SHADER_WRITE | vk::AccessFlags::TRANSFER_WRITE,
                ),
                (
                    vk::PipelineStageFlags::COMPUTE_SHADER,
                    vk::AccessFlags::SHADER_READ,
                ),
            );
            d.cmd_bind_pipeline(cmd, vk::PipelineBindPoint::COMPUTE, self.shade);
            d.cmd_bind_descriptor_sets(
                cmd,
                vk::PipelineBindPoint::COMPUTE,
                self.shade_layout,
                0,
                &[self.set],
                &[],
            );
            d.cmd_push_constants(
                cmd,
                self.shade_layout,
                vk::ShaderStageFlags::COMPUTE,
                0,
                bytemuck::bytes_of(p),
            );
            d.cmd_dispatch(cmd, w.div_ceil(8), h.div_ceil(8), 1);
            memory_barrier(
                d,
                cmd,
                (
                    vk::PipelineStageFlags::COMPUTE_SHADER,
                    vk::AccessFlags::SHADER_WRITE,
                ),
                (
                    vk::PipelineStageFlags::TRANSFER | vk::PipelineStageFlags::FRAGMENT_SHADER,
                    vk::AccessFlags::TRANSFER_READ | vk::AccessFlags::SHADER_READ,
                ),
            );
            to_transfer_dst(d, cmd, color);
            d.cmd_copy_buffer_to_image(
                cmd,
                color_buf,
                color,
                vk::ImageLayout::TRANSFER_DST_OPTIMAL,
                &[vk::BufferImageCopy::default()
                    .image_subresource(layers())
                    .image_extent(vk::Extent3D {
                        width: w,
                        height: h,
                        depth: 1,
                    })],
            );
        }
    }

    /// Records the render pass that draws the overlay mesh into the
    /// composite, depth-tested against the cast.
    ///
    /// # Safety
    /// As [`Self::record_shade`], after it.
    unsafe fn record_overlay(&self, d: &ash::Device, o: &OverlayParams) {
        let cmd = self.cmd;
        let (w, h) = (self.width, self.height);
        // SAFETY: the caller's recording command buffer; live objects.
        unsafe {
            let clear = [
                vk::ClearValue::default(),
                vk::ClearValue {
                    depth_stencil: vk::ClearDepthStencilValue {
                        depth: 1.0,
                        stencil: 0,
                    },
                },
            ];
            let area = vk::Rect2D {
                offset: vk::Offset2D::default(),
                extent: vk::Extent2D {
                    width: w,
                    height: h,
                },
            };
            d.cmd_begin_render_pass(
                cmd,
                &vk::RenderPassBeginInfo::default()
                    .render_pass(self.render_pass)
                    .framebuffer(self.framebuffer)
                    .render_area(area)
                    .clear_values(&clear),
                vk::SubpassContents::INLINE,
            );
            if let Some(mesh) = &self.mesh {
                d.cmd_bind_pipeline(cmd, vk::PipelineBindPoint::GRAPHICS, self.overlay);
                d.cmd_bind_descriptor_sets(
                    cmd,
                    vk::PipelineBindPoint::GRAPHICS,
                    self.overlay_layout,
                    0,
                    &[self.set],
                    &[],
                );
                d.cmd_set_viewport(
                    cmd,
                    0,
                    &[vk::Viewport {
                        x: 0.0,
                        y: 0.0,
                        width: w as f32,
                        height: h as f32,
                        min_depth: 0.0,
                        max_depth: 1.0,
                    }],
                );
                d.cmd_set_scissor(cmd, 0, &[area]);
                d.cmd_push_constants(
                    cmd,
                    self.overlay_layout,
                    vk::ShaderStageFlags::VERTEX | vk::ShaderStageFlags::FRAGMENT,
                    0,
                    bytemuck::bytes_of(o),
                );
                d.cmd_bind_vertex_buffers(cmd, 0, &[mesh.raw], &[0]);
                d.cmd_draw(cmd, self.mesh_vertices, 1, 0, 0);
            }
            d.cmd_end_render_pass(cmd);
        }
    }

    /// Records the composite's copy into the swapchain image `img`, left
    /// ready to present. The composite is in `TRANSFER_SRC_OPTIMAL` (the
    /// render pass's final layout).
    ///
    /// # Safety
    /// As [`Self::record_shade`], after [`Self::record_overlay`]; `img` was
    /// acquired.
    unsafe fn record_to_window(&self, d: &ash::Device, img: vk::Image) {
        let cmd = self.cmd;
        let color = self.color.as_ref().expect("resize").raw;
        let (w, h) = (self.width, self.height);
        // SAFETY: the caller's recording command buffer; live images.
        unsafe {
            to_transfer_dst(d, cmd, img);
            d.cmd_copy_image(
                cmd,
                color,
                vk::ImageLayout::TRANSFER_SRC_OPTIMAL,
                img,
                vk::ImageLayout::TRANSFER_DST_OPTIMAL,
                &[vk::ImageCopy::default()
                    .src_subresource(layers())
                    .dst_subresource(layers())
                    .extent(vk::Extent3D {
                        width: w,
                        height: h,
                        depth: 1,
                    })],
            );
            transition(
                d,
                cmd,
                img,
                vk::ImageLayout::TRANSFER_DST_OPTIMAL,
                vk::ImageLayout::PRESENT_SRC_KHR,
                (
                    vk::PipelineStageFlags::TRANSFER,
                    vk::AccessFlags::TRANSFER_WRITE,
                ),
                (
                    vk::PipelineStageFlags::BOTTOM_OF_PIPE,
                    vk::AccessFlags::empty(),
                ),
            );
        }
    }

    /// Submits the recorded frame, waits for it and presents the swapchain
    /// image `image_index` (windows): true where the swapchain went stale.
    fn submit_and_show(&self, gpu: &Gpu, image_index: Option<u32>) -> Result<bool, VkError> {
        let d = gpu.dev.device();
        let cmd = self.cmd;
        let cmds = [cmd];
        let mut submit = vk::SubmitInfo::default().command_buffers(&cmds);
        let (wait, signal);
        let stage = [vk::PipelineStageFlags::TRANSFER];
        if let (Some(win), Some(_)) = (&self.window, image_index) {
            wait = [win.acquired];
            signal = [win.done];
            submit = submit
                .wait_semaphores(&wait)
                .wait_dst_stage_mask(&stage)
                .signal_semaphores(&signal);
        }
        // SAFETY: the queue, command buffer, semaphores and fence are live;
        // the fence is unsignalled.
        let r = unsafe {
            d.queue_submit(gpu.dev.queue, &[submit], self.fence)
                .and_then(|()| d.wait_for_fences(&[self.fence], true, 120_000_000_000))
                .and_then(|()| d.reset_fences(&[self.fence]))
        };
        if let Err(r) = r {
            return Err(VkError::DeviceLost(format!("present: {r}")));
        }
        if let (Some(win), Some(i)) = (&self.window, image_index) {
            let chains = [win.swapchain];
            let indices = [i];
            let waits = [win.done];
            // SAFETY: the image was acquired and rendered by the submission
            // that signals `done`.
            let r = unsafe {
                win.swapchain_fn.queue_present(
                    gpu.dev.queue,
                    &vk::PresentInfoKHR::default()
                        .wait_semaphores(&waits)
                        .swapchains(&chains)
                        .image_indices(&indices),
                )
            };
            match r {
                Ok(false) => {}
                Ok(true) | Err(vk::Result::ERROR_OUT_OF_DATE_KHR) => return Ok(true),
                Err(result) => {
                    return Err(VkError::Call {
                        what: "vkQueuePresentKHR",
                        result,
                    })
                }
            }
        }
        Ok(false)
    }

    /// The last composed image (what the window shows), R, G, B, A bytes
    /// per pixel, rows top to bottom.
    pub fn read_view(&mut self, gpu: &mut Gpu) -> Result<Vec<u8>, VkError> {
        let n = self.width as u64 * self.height as u64 * 4;
        if self.readback.as_ref().is_none_or(|b| b.size < n) {
            if let Some(old) = self.readback.take() {
                drop(old);
            }
            self.readback = Some(gpu.dev.buffer(
                "view read-back",
                n,
                vk::BufferUsageFlags::TRANSFER_DST,
                Memory::Readback,
            )?);
        }
        let dst = self.readback.as_ref().expect("made").raw;
        let color = self.color.as_ref().expect("resize").raw;
        let (w, h) = (self.width, self.height);
        gpu.dev.submit(|d, cmd| {
            // SAFETY: the composite is in TRANSFER_SRC_OPTIMAL after a
            // present (an unpresented one reads as undefined bytes).
            unsafe {
                d.cmd_copy_image_to_buffer(
                    cmd,
                    color,
                    vk::ImageLayout::TRANSFER_SRC_OPTIMAL,
                    dst,
                    &[vk::BufferImageCopy::default()
                        .image_subresource(layers())
                        .image_extent(vk::Extent3D {
                            width: w,
                            height: h,
                            depth: 1,
                        })],
                );
                memory_barrier(
                    d,
                    cmd,
                    (
                        vk::PipelineStageFlags::TRANSFER,
                        vk::AccessFlags::TRANSFER_WRITE,
                    ),
                    (vk::PipelineStageFlags::HOST, vk::AccessFlags::HOST_READ),
                );
            }
        })?;
        let m = self
            .readback
            .as_ref()
            .and_then(|b| b.mapped())
            .ok_or_else(|| VkError::Memory("view read-back not mapped".into()))?;
        let mut v = m[..n as usize].to_vec();
        if self.bgra() {
            for p in v.chunks_exact_mut(4) {
                p.swap(0, 2);
            }
        }
        Ok(v)
    }
}
