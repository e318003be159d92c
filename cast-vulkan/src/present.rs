//! Presentation for the viewer: the last cast shaded on the device into a
//! window's swapchain (or an off-screen image when headless), with a text
//! overlay and rasterised overlay geometry depth-tested against the cast
//! depth — the image never goes through the host on its way to the screen.
//!
//! Per frame ([`Presenter::present`]), one submission:
//! 1. `present.comp` shades the pixel answers of the last cast
//!    (docs/CONVENTIONS.md shading, gray `|dot(n, dir)|`), writes each pixel's
//!    OpenGL depth into a buffer and blends the text overlay;
//! 2. the colour is copied into the composite image;
//! 3. a render pass draws the overlay mesh into it; `overlay.frag` discards
//!    fragments at or behind the cast depth of their pixel (the depth
//!    contract), the depth attachment orders the overlay's own faces;
//! 4. the composite is copied into the acquired swapchain image and
//!    presented (windows), or stays for [`Presenter::read_view`].
//!
//! Must not know: windowing libraries. A window comes as raw handles
//! (`raw-window-handle`); the caller owns the event loop.

use crate::abi::{Program, Variant};
use crate::vk::buffer::Shared;
use crate::vk::commands::{
    command_objects, compute_pipeline, memory_barrier, one_set, storage_set_layout,
    write_storage_set,
};
use crate::vk::image::{range, Image};
use crate::vk::{call, Buffer, Memory};
use crate::{Gpu, VkError};
use ash::vk;
use bytemuck::{Pod, Zeroable};
use glam::{DMat4, DVec3};
use grid::{Camera, Scene};
use raw_window_handle::{RawDisplayHandle, RawWindowHandle};
use std::sync::Arc;

/// `present.comp`'s push constants (the shader's `PresentParams`).
#[repr(C)]
#[derive(Clone, Copy, Debug, Default, Pod, Zeroable)]
pub struct PresentParams {
    /// Forward unit vector; w: `tan(fovy / 2)`.
    pub f: [f32; 4],
    /// Right unit vector; w: width / height.
    pub r: [f32; 4],
    /// Up unit vector; w: the near plane.
    pub v: [f32; 4],
    /// Image size in pixels.
    pub size: [u32; 2],
    /// Text overlay size in pixels (at the top left).
    pub text_size: [u32; 2],
    /// The far plane.
    pub far_plane: f32,
    /// [`PRESENT_BGRA`].
    pub flags: u32,
    /// Triangles with a normal in the normal buffer.
    pub normal_count: u32,
    /// The cast's pixel size in image pixels (see
    /// [`Presenter::present_scaled`]).
    pub scale: u32,
}

/// [`PresentParams::flags`]: the target wants B, G, R, A bytes.
pub const PRESENT_BGRA: u32 = 1;

/// The overlay shaders' push constants (`OverlayParams`).
#[repr(C)]
#[derive(Clone, Copy, Debug, Default, Pod, Zeroable)]
pub struct OverlayParams {
    /// OpenGL projection × view of the camera (column-major).
    pub clip_from_world: [f32; 16],
    /// The eye; w unused.
    pub eye: [f32; 4],
    /// Overlay colour (rgb); w unused.
    pub color: [f32; 4],
    /// x: image width in pixels; y: depth bias; zw unused.
    pub misc: [f32; 4],
}

/// What a [`Presenter::present`] did.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Presented {
    /// Shown (or composed, headless); host time of the submission and its
    /// wait, ms.
    Shown {
        /// Milliseconds.
        ms: f64,
    },
    /// The window changed size or the swapchain went stale: call
    /// [`Presenter::resize`] and present again.
    Outdated,
}

/// The window side: surface and swapchain.
struct Window {
    surface_fn: ash::khr::surface::Instance,
    surface: vk::SurfaceKHR,
    swapchain_fn: ash::khr::swapchain::Device,
    swapchain: vk::SwapchainKHR,
    images: Vec<vk::Image>,
    acquired: vk::Semaphore,
    done: vk::Semaphore,
}

/// The viewer's presentation on a [`Gpu`] (see the module documentation).
/// It frees what it made when dropped (the `Gpu` may go first).
pub struct Presenter {
    shared: Arc<Shared>,
    width: u32,
    height: u32,
    format: vk::Format,
    window: Option<Window>,
    color: Option<Image>,
    depth_img: Option<Image>,
    render_pass: vk::RenderPass,
    framebuffer: vk::Framebuffer,
    set_layout: vk::DescriptorSetLayout,
    shade_layout: vk::PipelineLayout,
    overlay_layout: vk::PipelineLayout,
    desc_pool: vk::DescriptorPool,
    set: vk::DescriptorSet,
    shade: vk::Pipeline,
    overlay: vk::Pipeline,
    color_buf: Option<Buffer>,
    depth_buf: Option<Buffer>,
    text_buf: Option<Buffer>,
    text_size: [u32; 2],
    normals: Option<Buffer>,
    normal_count: u32,
    mesh: Option<Buffer>,
    mesh_vertices: u32,
    mesh_color: [f32; 3],
    readback: Option<Buffer>,
    pool: vk::CommandPool,
    cmd: vk::CommandBuffer,
    fence: vk::Fence,
}

const DEPTH_FORMAT: vk::Format = vk::Format::D32_SFLOAT;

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
            normal_count: 0,
            mesh: None,
            mesh_vertices: 0,
            mesh_color: [0.95, 0.45, 0.1],
            readback: None,
            pool: vk::CommandPool::null(),
            cmd: vk::CommandBuffer::null(),
            fence: vk::Fence::null(),
        }
    }

    /// The image size.
    pub fn size(&self) -> (u32, u32) {
        (self.width, self.height)
    }

    /// Whether the target wants B, G, R, A bytes ([`Presenter::read_view`]
    /// returns R, G, B, A either way).
    fn bgra(&self) -> bool {
        matches!(
            self.format,
            vk::Format::B8G8R8A8_UNORM | vk::Format::B8G8R8A8_SRGB
        )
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
            self.set_layout = storage_set_layout(&d, 5, stages)?;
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
            one_set(&d, self.set_layout, 5, &mut self.desc_pool, &mut self.set)?;
            self.render_pass = self.make_render_pass(&d)?;
            self.shade = self.make_shade(&d)?;
            self.overlay = self.make_overlay(&d)?;
        }
        // Nothing to shade with yet: one dummy normal, an empty text.
        self.set_text(gpu, 0, 0, &[])?;
        self.normals = Some(gpu.dev.upload("normals", &[0u8; 16])?);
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
    fn drop_sized(&mut self) {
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

    /// The normals of the scene's triangles by global id (the shading's
    /// `n`): once per scene; the live updates add volumes of the same
    /// scene, whose triangles are all here.
    pub fn set_scene(&mut self, gpu: &mut Gpu, scene: &Scene) -> Result<(), VkError> {
        let n = scene.triangle_count();
        let mut v: Vec<[f32; 4]> = Vec::with_capacity(n.max(1));
        for id in 0..n as u32 {
            let m = scene.normal(id);
            v.push([m.x as f32, m.y as f32, m.z as f32, 0.0]);
        }
        if v.is_empty() {
            v.push([0.0; 4]);
        }
        let b = gpu.dev.upload("normals", bytemuck::cast_slice(&v))?;
        if let Some(old) = self.normals.replace(b) {
            drop(old);
        }
        self.normal_count = n as u32;
        Ok(())
    }

    /// The text overlay: `coverage` is `width × height` bytes (0: none),
    /// drawn at the top left of the image; an empty one removes it.
    pub fn set_text(
        &mut self,
        gpu: &mut Gpu,
        width: u32,
        height: u32,
        coverage: &[u8],
    ) -> Result<(), VkError> {
        let n = width as usize * height as usize;
        if coverage.len() != n {
            return Err(VkError::Setting(format!(
                "text overlay: {} coverage bytes for {width}×{height}",
                coverage.len()
            )));
        }
        let mut bytes = coverage.to_vec();
        bytes.resize(n.div_ceil(4).max(1) * 4, 0);
        let need = bytes.len() as u64;
        let fits = self.text_buf.as_ref().is_some_and(|b| b.size >= need);
        if !fits {
            if let Some(old) = self.text_buf.take() {
                drop(old);
            }
            self.text_buf = Some(gpu.dev.buffer(
                "text",
                need.max(256),
                vk::BufferUsageFlags::STORAGE_BUFFER,
                Memory::Upload,
            )?);
        }
        let mut b = self.text_buf.take().expect("made");
        let r = gpu.dev.write(&mut b, &bytes);
        self.text_buf = Some(b);
        r?;
        self.text_size = [width, height];
        Ok(())
    }

    /// The overlay mesh (world coordinates; empty: none) and its colour.
    pub fn set_mesh(
        &mut self,
        gpu: &mut Gpu,
        triangles: &[[DVec3; 3]],
        color: [f32; 3],
    ) -> Result<(), VkError> {
        if let Some(old) = self.mesh.take() {
            drop(old);
        }
        self.mesh_vertices = 0;
        self.mesh_color = color;
        if triangles.is_empty() {
            return Ok(());
        }
        let mut v: Vec<f32> = Vec::with_capacity(triangles.len() * 18);
        for t in triangles {
            let n = (t[1] - t[0]).cross(t[2] - t[0]).normalize_or_zero();
            for p in t {
                v.extend([p.x, p.y, p.z, n.x, n.y, n.z].map(|x| x as f32));
            }
        }
        let bytes: &[u8] = bytemuck::cast_slice(&v);
        let mut b = gpu.dev.buffer(
            "overlay mesh",
            bytes.len() as u64,
            vk::BufferUsageFlags::VERTEX_BUFFER,
            Memory::Upload,
        )?;
        if let Err(e) = gpu.dev.write(&mut b, bytes) {
            drop(b);
            return Err(e);
        }
        self.mesh = Some(b);
        self.mesh_vertices = triangles.len() as u32 * 3;
        Ok(())
    }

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
        if (camera.width, camera.height) != (self.width, self.height) {
            return Err(VkError::Setting(format!(
                "present: the camera is {}×{}, the presenter {}×{}",
                camera.width, camera.height, self.width, self.height
            )));
        }
        let scale = scale.max(1);
        let px = self.width.div_ceil(scale) as u64 * self.height.div_ceil(scale) as u64;
        let answers = gpu.pixel_answers();
        if answers.size < px * std::mem::size_of::<crate::abi::layout::PixelOut>() as u64 {
            return Err(VkError::Setting(
                "present: no cast of this size to show (cast first)".into(),
            ));
        }
        let out = answers.raw;
        let d = gpu.dev.device().clone();
        let bufs = [
            out,
            self.normals.as_ref().expect("init").raw,
            self.color_buf.as_ref().expect("resize").raw,
            self.depth_buf.as_ref().expect("resize").raw,
            self.text_buf.as_ref().expect("init").raw,
        ];
        let ranges: Vec<(vk::Buffer, u64, u64)> =
            bufs.iter().map(|&b| (b, 0, vk::WHOLE_SIZE)).collect();
        // SAFETY: the set is idle (every submission is waited for).
        unsafe { write_storage_set(&d, self.set, &ranges) };

        // Acquire first: a stale swapchain is reported before recording.
        let mut image_index = None;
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
            match r {
                Ok((i, _)) => image_index = Some(i),
                Err(vk::Result::ERROR_OUT_OF_DATE_KHR) => return Ok(Presented::Outdated),
                Err(result) => {
                    return Err(VkError::Call {
                        what: "vkAcquireNextImageKHR",
                        result,
                    })
                }
            }
        }
        let frame = camera.frame();
        let p = PresentParams {
            f: [frame.f.x, frame.f.y, frame.f.z, frame.th].map(|x| x as f32),
            r: [frame.r.x, frame.r.y, frame.r.z, frame.aspect].map(|x| x as f32),
            v: [frame.v.x, frame.v.y, frame.v.z, camera.near].map(|x| x as f32),
            size: [self.width, self.height],
            text_size: self.text_size,
            far_plane: camera.far as f32,
            flags: if self.bgra() { PRESENT_BGRA } else { 0 },
            normal_count: self.normal_count,
            scale,
        };
        let o = overlay_params(camera, self.mesh_color);
        let cmd = self.cmd;
        let color = self.color.as_ref().expect("resize").raw;
        let color_buf = bufs[2];
        let (w, h) = (self.width, self.height);
        let swap_image = match (&self.window, image_index) {
            (Some(win), Some(i)) => Some(win.images[i as usize]),
            _ => None,
        };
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
            // The cast's writes (its submission was waited for; the barrier
            // makes them visible to this pass).
            memory_barrier(
                &d,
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
                bytemuck::bytes_of(&p),
            );
            d.cmd_dispatch(cmd, w.div_ceil(8), h.div_ceil(8), 1);
            memory_barrier(
                &d,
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
            to_transfer_dst(&d, cmd, color);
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
                    bytemuck::bytes_of(&o),
                );
                d.cmd_bind_vertex_buffers(cmd, 0, &[mesh.raw], &[0]);
                d.cmd_draw(cmd, self.mesh_vertices, 1, 0, 0);
            }
            d.cmd_end_render_pass(cmd);
            // The composite is in TRANSFER_SRC_OPTIMAL now.
            if let Some(img) = swap_image {
                to_transfer_dst(&d, cmd, img);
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
                    &d,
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
            call("vkEndCommandBuffer", d.end_command_buffer(cmd))?;
        }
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
                Ok(true) | Err(vk::Result::ERROR_OUT_OF_DATE_KHR) => {
                    return Ok(Presented::Outdated)
                }
                Err(result) => {
                    return Err(VkError::Call {
                        what: "vkQueuePresentKHR",
                        result,
                    })
                }
            }
        }
        Ok(Presented::Shown {
            ms: t0.elapsed().as_secs_f64() * 1e3,
        })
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

impl Drop for Presenter {
    /// Frees everything, after the device finished with it.
    fn drop(&mut self) {
        let d = self.shared.device.clone();
        // SAFETY: wait until nothing uses the objects, then destroy them
        // child first.
        unsafe {
            let _ = d.device_wait_idle();
        }
        self.drop_sized();
        // SAFETY: idle; null handles are ignored by the destroy calls.
        unsafe {
            d.destroy_pipeline(self.shade, None);
            d.destroy_pipeline(self.overlay, None);
            d.destroy_render_pass(self.render_pass, None);
            d.destroy_descriptor_pool(self.desc_pool, None);
            d.destroy_pipeline_layout(self.shade_layout, None);
            d.destroy_pipeline_layout(self.overlay_layout, None);
            d.destroy_descriptor_set_layout(self.set_layout, None);
            d.destroy_fence(self.fence, None);
            d.destroy_command_pool(self.pool, None);
            if let Some(w) = self.window.take() {
                d.destroy_semaphore(w.acquired, None);
                d.destroy_semaphore(w.done, None);
                if w.swapchain != vk::SwapchainKHR::null() {
                    w.swapchain_fn.destroy_swapchain(w.swapchain, None);
                }
                w.surface_fn.destroy_surface(w.surface, None);
            }
        }
    }
}

/// The overlay's push constants for `camera`: the OpenGL projection × view
/// of docs/CONVENTIONS.md's camera (its window depth is the cast's `depth`), and
/// the depth bias: the depth change of a 2⁻¹⁶ relative error of the view
/// depth at the target's distance (the f32 hit distance's error, with room
/// for the interpolation of the rasteriser), at least 4 ulps of 1.0.
pub fn overlay_params(camera: &Camera, color: [f32; 3]) -> OverlayParams {
    let fr = camera.frame();
    let (n, f) = (camera.near, camera.far);
    // View: rows r, v, −f (a right-handed eye space looking down −z).
    let e = camera.eye;
    let view = DMat4::from_cols_array(&[
        fr.r.x,
        fr.v.x,
        -fr.f.x,
        0.0, //
        fr.r.y,
        fr.v.y,
        -fr.f.y,
        0.0, //
        fr.r.z,
        fr.v.z,
        -fr.f.z,
        0.0, //
        -fr.r.dot(e),
        -fr.v.dot(e),
        fr.f.dot(e),
        1.0,
    ]);
    // OpenGL's perspective: clip z / w = (f + n)/(f − n) − 2fn/((f − n)·z)
    // for a view depth z, so the window depth is docs/CONVENTIONS.md's.
    let proj = DMat4::from_cols_array(&[
        1.0 / (fr.th * fr.aspect),
        0.0,
        0.0,
        0.0, //
        0.0,
        1.0 / fr.th,
        0.0,
        0.0, //
        0.0,
        0.0,
        -(f + n) / (f - n),
        -1.0, //
        0.0,
        0.0,
        -2.0 * f * n / (f - n),
        0.0,
    ]);
    let m = proj * view;
    let z = (camera.target - camera.eye).length().max(n);
    // d(depth)/dz = f·n / ((f − n)·z²); times δz = z·2⁻¹⁶.
    let bias = (f * n / ((f - n) * z) * 2f64.powi(-16)).max(4.0 * f32::EPSILON as f64);
    OverlayParams {
        clip_from_world: m.to_cols_array().map(|x| x as f32),
        eye: [camera.eye.x, camera.eye.y, camera.eye.z, 1.0].map(|x| x as f32),
        color: [color[0], color[1], color[2], 1.0],
        misc: [camera.width as f32, bias as f32, 0.0, 0.0],
    }
}

fn layers() -> vk::ImageSubresourceLayers {
    vk::ImageSubresourceLayers::default()
        .aspect_mask(vk::ImageAspectFlags::COLOR)
        .layer_count(1)
}

/// An image whose contents are about to be overwritten, made ready to be
/// copied into.
///
/// # Safety
/// As [`transition`].
unsafe fn to_transfer_dst(d: &ash::Device, cmd: vk::CommandBuffer, image: vk::Image) {
    // SAFETY: the caller's recording command buffer and image.
    unsafe {
        transition(
            d,
            cmd,
            image,
            vk::ImageLayout::UNDEFINED,
            vk::ImageLayout::TRANSFER_DST_OPTIMAL,
            (vk::PipelineStageFlags::TRANSFER, vk::AccessFlags::empty()),
            (
                vk::PipelineStageFlags::TRANSFER,
                vk::AccessFlags::TRANSFER_WRITE,
            ),
        )
    };
}

/// # Safety
/// `cmd` is recording on device `d`; `image` is a live colour image.
unsafe fn transition(
    d: &ash::Device,
    cmd: vk::CommandBuffer,
    image: vk::Image,
    from: vk::ImageLayout,
    to: vk::ImageLayout,
    src: (vk::PipelineStageFlags, vk::AccessFlags),
    dst: (vk::PipelineStageFlags, vk::AccessFlags),
) {
    let b = [vk::ImageMemoryBarrier::default()
        .old_layout(from)
        .new_layout(to)
        .src_access_mask(src.1)
        .dst_access_mask(dst.1)
        .src_queue_family_index(vk::QUEUE_FAMILY_IGNORED)
        .dst_queue_family_index(vk::QUEUE_FAMILY_IGNORED)
        .image(image)
        .subresource_range(range(vk::ImageAspectFlags::COLOR))];
    // SAFETY: the caller's recording command buffer and image.
    unsafe {
        d.cmd_pipeline_barrier(
            cmd,
            src.0,
            dst.0,
            vk::DependencyFlags::empty(),
            &[],
            &[],
            &b,
        )
    };
}
