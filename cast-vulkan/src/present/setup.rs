//! Making a presenter: for a window or headless, its pipelines (the
//! shading's compute pipeline, the overlay's render pass and graphics
//! pipeline), and what depends on the size.

use super::*;

impl Presenter {
    /// A presenter without a window: frames are composed into an off-screen
    /// image read with [`Presenter::read_view`] (tests, screenshots).
    pub fn headless(gpu: &mut Gpu, width: u32, height: u32) -> Result<Self, VkError> {
        let mut p = Self::empty(gpu, vk::Format::R8G8B8A8_UNORM);
        // A failure drops (frees) what was made.
        p.init(gpu).and_then(|()| p.resize(gpu, width, height))?;
        Ok(p)
    }

    /// A presenter for a window; `gpu` must come from [`Gpu::for_display`]
    /// with the window's display.
    ///
    /// # Safety
    /// The handles are those of a live window (and its display) that
    /// outlives the presenter.
    pub unsafe fn for_window(
        gpu: &mut Gpu,
        display: RawDisplayHandle,
        window: RawWindowHandle,
        width: u32,
        height: u32,
    ) -> Result<Self, VkError> {
        if !gpu.dev.present {
            return Err(VkError::Setting(
                "this Gpu cannot present: create it with Gpu::for_display".into(),
            ));
        }
        // SAFETY: the caller guarantees live handles; the instance has the
        // display's surface extensions (Gpu::for_display).
        let surface = call("vkCreate*SurfaceKHR", unsafe {
            ash_window::create_surface(
                &gpu.dev.vulkan().entry,
                &gpu.dev.vulkan().instance,
                display,
                window,
                None,
            )
        })?;
        let surface_fn =
            ash::khr::surface::Instance::new(&gpu.dev.vulkan().entry, &gpu.dev.vulkan().instance);
        let pd = gpu.dev.vulkan().physical[gpu.info().index];
        // SAFETY: the surface and the physical device belong to the instance.
        let supported =
            unsafe { surface_fn.get_physical_device_surface_support(pd, gpu.dev.family, surface) };
        if !matches!(supported, Ok(true)) {
            // SAFETY: created above, unused.
            unsafe { surface_fn.destroy_surface(surface, None) };
            return Err(VkError::NoDevice(format!(
                "{} cannot present to this window from its compute queue",
                gpu.info().name
            )));
        }
        // SAFETY: as above.
        let formats = unsafe { surface_fn.get_physical_device_surface_formats(pd, surface) };
        let formats = match formats {
            Ok(f) => f,
            Err(result) => {
                // SAFETY: created above, unused.
                unsafe { surface_fn.destroy_surface(surface, None) };
                return Err(VkError::Call {
                    what: "vkGetPhysicalDeviceSurfaceFormatsKHR",
                    result,
                });
            }
        };
        // Unorm formats: the shaded values are the PNG's sRGB-encoded bytes.
        let format = [vk::Format::B8G8R8A8_UNORM, vk::Format::R8G8B8A8_UNORM]
            .into_iter()
            .find(|f| formats.iter().any(|s| s.format == *f))
            .unwrap_or(
                formats
                    .first()
                    .map_or(vk::Format::B8G8R8A8_UNORM, |s| s.format),
            );
        let swapchain_fn =
            ash::khr::swapchain::Device::new(&gpu.dev.vulkan().instance, gpu.dev.device());
        let mut p = Self::empty(gpu, format);
        p.window = Some(Window {
            surface_fn,
            surface,
            swapchain_fn,
            swapchain: vk::SwapchainKHR::null(),
            images: Vec::new(),
            acquired: vk::Semaphore::null(),
            done: vk::Semaphore::null(),
        });
        // A failure drops (frees) what was made.
        p.init(gpu).and_then(|()| p.resize(gpu, width, height))?;
        Ok(p)
    }

    fn empty(gpu: &Gpu, format: vk::Format) -> Self {
        Self {
            shared: gpu.dev.shared().clone(),
            width: 0,
            height: 0,
            format,
            window: None,
            color: None,
            depth_img: None,
            render_pass: vk::RenderPass::null(),
            framebuffer: vk::Framebuffer::null(),
            set_layout: vk::DescriptorSetLayout::null(),
            shade_layout: vk::PipelineLayout::null(),
            overlay_layout: vk::PipelineLayout::null(),
            desc_pool: vk::DescriptorPool::null(),
            set: vk::DescriptorSet::null(),
            shade: vk::Pipeline::null(),
            overlay: vk::Pipeline::null(),
            color_buf: None,
            depth_buf: None,
            text_buf: None,
            text_size: [0, 0],
            normals: None,
            pixel_tint: None,
            pixel_tints: 0,
            normal_count: 0,
            colors: Vec::new(),
            mesh: None,
            mesh_vertices: 0,
            mesh_color: [0.95, 0.45, 0.1],
            readback: None,
            pool: vk::CommandPool::null(),
            cmd: vk::CommandBuffer::null(),
            fence: vk::Fence::null(),
        }
    }

    fn init(&mut self, gpu: &mut Gpu) -> Result<(), VkError> {
        let d = gpu.dev.device().clone();
        // SAFETY (whole block): object creation on a live device with create
        // infos that outlive each call.
        unsafe {
            command_objects(
                &d,
                gpu.dev.family,
                &mut self.pool,
                &mut self.cmd,
                &mut self.fence,
            )?;
            if let Some(w) = &mut self.window {
                w.acquired = call(
                    "vkCreateSemaphore",
                    d.create_semaphore(&vk::SemaphoreCreateInfo::default(), None),
                )?;
                w.done = call(
                    "vkCreateSemaphore",
                    d.create_semaphore(&vk::SemaphoreCreateInfo::default(), None),
                )?;
            }
            let stages = vk::ShaderStageFlags::COMPUTE | vk::ShaderStageFlags::FRAGMENT;
            self.set_layout = storage_set_layout(&d, 6, stages)?;
            let layouts = [self.set_layout];
            let shade_pc = [vk::PushConstantRange::default()
                .stage_flags(vk::ShaderStageFlags::COMPUTE)
                .size(std::mem::size_of::<PresentParams>() as u32)];
            self.shade_layout = call(
                "vkCreatePipelineLayout",
                d.create_pipeline_layout(
                    &vk::PipelineLayoutCreateInfo::default()
                        .set_layouts(&layouts)
                        .push_constant_ranges(&shade_pc),
                    None,
                ),
            )?;
            let overlay_pc = [vk::PushConstantRange::default()
                .stage_flags(vk::ShaderStageFlags::VERTEX | vk::ShaderStageFlags::FRAGMENT)
                .size(std::mem::size_of::<OverlayParams>() as u32)];
            self.overlay_layout = call(
                "vkCreatePipelineLayout",
                d.create_pipeline_layout(
                    &vk::PipelineLayoutCreateInfo::default()
                        .set_layouts(&layouts)
                        .push_constant_ranges(&overlay_pc),
                    None,
                ),
            )?;
            one_set(&d, self.set_layout, 6, &mut self.desc_pool, &mut self.set)?;
            self.render_pass = self.make_render_pass(&d)?;
            self.shade = self.make_shade(&d)?;
            self.overlay = self.make_overlay(&d)?;
        }
        // Nothing to shade with yet: one dummy normal, an empty text, no
        // pixel colours.
        self.set_text(gpu, 0, 0, &[])?;
        self.normals = Some(gpu.dev.upload("normals", &[0u8; 16])?);
        self.set_pixel_colors(gpu, None)?;
        Ok(())
    }

    /// # Safety
    /// `d` is the live device of this presenter.
    unsafe fn make_render_pass(&self, d: &ash::Device) -> Result<vk::RenderPass, VkError> {
        let attachments = [
            vk::AttachmentDescription::default()
                .format(self.format)
                .samples(vk::SampleCountFlags::TYPE_1)
                .load_op(vk::AttachmentLoadOp::LOAD)
                .store_op(vk::AttachmentStoreOp::STORE)
                .stencil_load_op(vk::AttachmentLoadOp::DONT_CARE)
                .stencil_store_op(vk::AttachmentStoreOp::DONT_CARE)
                .initial_layout(vk::ImageLayout::TRANSFER_DST_OPTIMAL)
                .final_layout(vk::ImageLayout::TRANSFER_SRC_OPTIMAL),
            vk::AttachmentDescription::default()
                .format(DEPTH_FORMAT)
                .samples(vk::SampleCountFlags::TYPE_1)
                .load_op(vk::AttachmentLoadOp::CLEAR)
                .store_op(vk::AttachmentStoreOp::DONT_CARE)
                .stencil_load_op(vk::AttachmentLoadOp::DONT_CARE)
                .stencil_store_op(vk::AttachmentStoreOp::DONT_CARE)
                .initial_layout(vk::ImageLayout::UNDEFINED)
                .final_layout(vk::ImageLayout::DEPTH_STENCIL_ATTACHMENT_OPTIMAL),
        ];
        let color_ref = [vk::AttachmentReference::default()
            .attachment(0)
            .layout(vk::ImageLayout::COLOR_ATTACHMENT_OPTIMAL)];
        let depth_ref = vk::AttachmentReference::default()
            .attachment(1)
            .layout(vk::ImageLayout::DEPTH_STENCIL_ATTACHMENT_OPTIMAL);
        let subpass = [vk::SubpassDescription::default()
            .pipeline_bind_point(vk::PipelineBindPoint::GRAPHICS)
            .color_attachments(&color_ref)
            .depth_stencil_attachment(&depth_ref)];
        let deps = [
            vk::SubpassDependency::default()
                .src_subpass(vk::SUBPASS_EXTERNAL)
                .dst_subpass(0)
                .src_stage_mask(
                    vk::PipelineStageFlags::TRANSFER | vk::PipelineStageFlags::COMPUTE_SHADER,
                )
                .dst_stage_mask(
                    vk::PipelineStageFlags::COLOR_ATTACHMENT_OUTPUT
                        | vk::PipelineStageFlags::EARLY_FRAGMENT_TESTS
                        | vk::PipelineStageFlags::FRAGMENT_SHADER,
                )
                .src_access_mask(vk::AccessFlags::TRANSFER_WRITE | vk::AccessFlags::SHADER_WRITE)
                .dst_access_mask(
                    vk::AccessFlags::COLOR_ATTACHMENT_READ
                        | vk::AccessFlags::COLOR_ATTACHMENT_WRITE
                        | vk::AccessFlags::DEPTH_STENCIL_ATTACHMENT_WRITE
                        | vk::AccessFlags::SHADER_READ,
                ),
            vk::SubpassDependency::default()
                .src_subpass(0)
                .dst_subpass(vk::SUBPASS_EXTERNAL)
                .src_stage_mask(vk::PipelineStageFlags::COLOR_ATTACHMENT_OUTPUT)
                .dst_stage_mask(vk::PipelineStageFlags::TRANSFER)
                .src_access_mask(vk::AccessFlags::COLOR_ATTACHMENT_WRITE)
                .dst_access_mask(vk::AccessFlags::TRANSFER_READ),
        ];
        // SAFETY: the create info outlives the call.
        call("vkCreateRenderPass", unsafe {
            d.create_render_pass(
                &vk::RenderPassCreateInfo::default()
                    .attachments(&attachments)
                    .subpasses(&subpass)
                    .dependencies(&deps),
                None,
            )
        })
    }

    /// # Safety
    /// `d` is the live device of this presenter.
    unsafe fn module(d: &ash::Device, program: Program) -> Result<vk::ShaderModule, VkError> {
        let v = crate::shaders::compiled(&Variant::of(program), grid::Precision::F32)
            .ok_or_else(|| VkError::Shader(format!("no compiled variant {program:?}")))?;
        let words = crate::shaders::words(v.spirv)?;
        // SAFETY: valid SPIR-V from the build script.
        call("vkCreateShaderModule", unsafe {
            d.create_shader_module(&vk::ShaderModuleCreateInfo::default().code(&words), None)
        })
    }

    /// # Safety
    /// `d` is the live device of this presenter.
    unsafe fn make_shade(&self, d: &ash::Device) -> Result<vk::Pipeline, VkError> {
        // SAFETY: the caller's device.
        let module = unsafe { Self::module(d, Program::Present)? };
        // SAFETY: the module and layout are live on the caller's device.
        unsafe { compute_pipeline(d, module, self.shade_layout) }
    }

    /// # Safety
    /// `d` is the live device of this presenter.
    unsafe fn make_overlay(&self, d: &ash::Device) -> Result<vk::Pipeline, VkError> {
        // SAFETY: the caller's device.
        let vert = unsafe { Self::module(d, Program::OverlayVert)? };
        // SAFETY: as above.
        let frag = match unsafe { Self::module(d, Program::OverlayFrag) } {
            Ok(f) => f,
            Err(e) => {
                // SAFETY: unused.
                unsafe { d.destroy_shader_module(vert, None) };
                return Err(e);
            }
        };
        let stages = [
            vk::PipelineShaderStageCreateInfo::default()
                .stage(vk::ShaderStageFlags::VERTEX)
                .module(vert)
                .name(c"main"),
            vk::PipelineShaderStageCreateInfo::default()
                .stage(vk::ShaderStageFlags::FRAGMENT)
                .module(frag)
                .name(c"main"),
        ];
        let vb = [vk::VertexInputBindingDescription::default()
            .binding(0)
            .stride(24)
            .input_rate(vk::VertexInputRate::VERTEX)];
        let va = [
            vk::VertexInputAttributeDescription::default()
                .location(0)
                .binding(0)
                .format(vk::Format::R32G32B32_SFLOAT)
                .offset(0),
            vk::VertexInputAttributeDescription::default()
                .location(1)
                .binding(0)
                .format(vk::Format::R32G32B32_SFLOAT)
                .offset(12),
        ];
        let vertex = vk::PipelineVertexInputStateCreateInfo::default()
            .vertex_binding_descriptions(&vb)
            .vertex_attribute_descriptions(&va);
        let assembly = vk::PipelineInputAssemblyStateCreateInfo::default()
            .topology(vk::PrimitiveTopology::TRIANGLE_LIST);
        let viewport = vk::PipelineViewportStateCreateInfo::default()
            .viewport_count(1)
            .scissor_count(1);
        let raster = vk::PipelineRasterizationStateCreateInfo::default()
            .polygon_mode(vk::PolygonMode::FILL)
            .cull_mode(vk::CullModeFlags::NONE)
            .front_face(vk::FrontFace::COUNTER_CLOCKWISE)
            .line_width(1.0);
        let ms = vk::PipelineMultisampleStateCreateInfo::default()
            .rasterization_samples(vk::SampleCountFlags::TYPE_1);
        let depth = vk::PipelineDepthStencilStateCreateInfo::default()
            .depth_test_enable(true)
            .depth_write_enable(true)
            .depth_compare_op(vk::CompareOp::LESS);
        let blend_att = [vk::PipelineColorBlendAttachmentState::default()
            .blend_enable(false)
            .color_write_mask(vk::ColorComponentFlags::RGBA)];
        let blend = vk::PipelineColorBlendStateCreateInfo::default().attachments(&blend_att);
        let dynamic = [vk::DynamicState::VIEWPORT, vk::DynamicState::SCISSOR];
        let dynamic = vk::PipelineDynamicStateCreateInfo::default().dynamic_states(&dynamic);
        let info = [vk::GraphicsPipelineCreateInfo::default()
            .stages(&stages)
            .vertex_input_state(&vertex)
            .input_assembly_state(&assembly)
            .viewport_state(&viewport)
            .rasterization_state(&raster)
            .multisample_state(&ms)
            .depth_stencil_state(&depth)
            .color_blend_state(&blend)
            .dynamic_state(&dynamic)
            .layout(self.overlay_layout)
            .render_pass(self.render_pass)
            .subpass(0)];
        // SAFETY: every referenced object is live.
        let res = unsafe { d.create_graphics_pipelines(vk::PipelineCache::null(), &info, None) };
        // SAFETY: no longer needed once the pipeline exists.
        unsafe {
            d.destroy_shader_module(vert, None);
            d.destroy_shader_module(frag, None);
        }
        res.map(|p| p[0]).map_err(|(_, result)| VkError::Call {
            what: "vkCreateGraphicsPipelines",
            result,
        })
    }

    /// Recreates what depends on the size: the swapchain (windows; its
    /// extent may differ from the request, see [`Presenter::size`]), the
    /// composite and depth images, the frame buffers.
    pub fn resize(&mut self, gpu: &mut Gpu, width: u32, height: u32) -> Result<(), VkError> {
        let d = gpu.dev.device().clone();
        // SAFETY: wait until nothing uses the old objects.
        let _ = unsafe { d.device_wait_idle() };
        let (mut width, mut height) = (width.max(1), height.max(1));
        if let Some(w) = &mut self.window {
            let pd = gpu.dev.vulkan().physical[gpu.info().index];
            // SAFETY: the surface and device belong to the instance.
            let caps = call("vkGetPhysicalDeviceSurfaceCapabilitiesKHR", unsafe {
                w.surface_fn
                    .get_physical_device_surface_capabilities(pd, w.surface)
            })?;
            if caps.current_extent.width != u32::MAX {
                width = caps.current_extent.width.max(1);
                height = caps.current_extent.height.max(1);
            }
            width = width.clamp(
                caps.min_image_extent.width.max(1),
                caps.max_image_extent.width.max(1),
            );
            height = height.clamp(
                caps.min_image_extent.height.max(1),
                caps.max_image_extent.height.max(1),
            );
            if !caps
                .supported_usage_flags
                .contains(vk::ImageUsageFlags::TRANSFER_DST)
            {
                return Err(VkError::NoDevice(
                    "the window's swapchain images cannot be copied into".into(),
                ));
            }
            let count = if caps.max_image_count == 0 {
                caps.min_image_count + 1
            } else {
                (caps.min_image_count + 1).min(caps.max_image_count)
            };
            let old = w.swapchain;
            let info = vk::SwapchainCreateInfoKHR::default()
                .surface(w.surface)
                .min_image_count(count)
                .image_format(self.format)
                .image_color_space(vk::ColorSpaceKHR::SRGB_NONLINEAR)
                .image_extent(vk::Extent2D { width, height })
                .image_array_layers(1)
                .image_usage(vk::ImageUsageFlags::TRANSFER_DST)
                .image_sharing_mode(vk::SharingMode::EXCLUSIVE)
                .pre_transform(caps.current_transform)
                .composite_alpha(vk::CompositeAlphaFlagsKHR::OPAQUE)
                .present_mode(vk::PresentModeKHR::FIFO)
                .clipped(true)
                .old_swapchain(old);
            // SAFETY: the create info outlives the call; the old swapchain
            // is retired by it and destroyed after.
            w.swapchain = call("vkCreateSwapchainKHR", unsafe {
                w.swapchain_fn.create_swapchain(&info, None)
            })?;
            if old != vk::SwapchainKHR::null() {
                // SAFETY: idle (waited above) and retired.
                unsafe { w.swapchain_fn.destroy_swapchain(old, None) };
            }
            // SAFETY: the swapchain is live.
            w.images = call("vkGetSwapchainImagesKHR", unsafe {
                w.swapchain_fn.get_swapchain_images(w.swapchain)
            })?;
        }
        self.drop_sized();
        self.width = width;
        self.height = height;
        self.color = Some(gpu.dev.image(
            "composite",
            self.format,
            vk::ImageUsageFlags::COLOR_ATTACHMENT
                | vk::ImageUsageFlags::TRANSFER_DST
                | vk::ImageUsageFlags::TRANSFER_SRC,
            vk::ImageAspectFlags::COLOR,
            width,
            height,
        )?);
        self.depth_img = Some(gpu.dev.image(
            "overlay depth",
            DEPTH_FORMAT,
            vk::ImageUsageFlags::DEPTH_STENCIL_ATTACHMENT,
            vk::ImageAspectFlags::DEPTH,
            width,
            height,
        )?);
        let views = [
            self.color.as_ref().expect("made").view,
            self.depth_img.as_ref().expect("made").view,
        ];
        // SAFETY: the views match the render pass's attachments.
        self.framebuffer = call("vkCreateFramebuffer", unsafe {
            d.create_framebuffer(
                &vk::FramebufferCreateInfo::default()
                    .render_pass(self.render_pass)
                    .attachments(&views)
                    .width(width)
                    .height(height)
                    .layers(1),
                None,
            )
        })?;
        let px = width as u64 * height as u64 * 4;
        let storage = vk::BufferUsageFlags::STORAGE_BUFFER;
        self.color_buf = Some(gpu.dev.buffer(
            "shaded",
            px,
            storage | vk::BufferUsageFlags::TRANSFER_SRC,
            Memory::GpuOnly,
        )?);
        self.depth_buf = Some(gpu.dev.buffer("cast depth", px, storage, Memory::GpuOnly)?);
        Ok(())
    }

    /// Drops what depends on the size (the callers waited for the
    /// device).
    pub(super) fn drop_sized(&mut self) {
        if self.framebuffer != vk::Framebuffer::null() {
            // SAFETY: idle (the callers wait).
            unsafe {
                self.shared
                    .device
                    .destroy_framebuffer(self.framebuffer, None)
            };
            self.framebuffer = vk::Framebuffer::null();
        }
        self.color = None;
        self.depth_img = None;
        self.color_buf = None;
        self.depth_buf = None;
        self.readback = None;
    }
}
