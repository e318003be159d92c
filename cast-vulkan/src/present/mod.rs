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
//! Made in `setup.rs` (pipelines, render pass, sized images and
//! buffers), presented in `frame.rs`; the shaders' push constants in
//! `params.rs`.
//!
//! Must not know: windowing libraries. A window comes as raw handles
//! (`raw-window-handle`); the caller owns the event loop.

use crate::abi::{Program, Variant};
use crate::vk::buffer::Shared;
use crate::vk::commands::{
    command_objects, compute_pipeline, memory_barrier, one_set, storage_set_layout,
    write_storage_set,
};
use crate::vk::image::{layers, to_transfer_dst, transition, Image};
use crate::vk::{call, Buffer, Memory};
use crate::{Gpu, VkError};
use ash::vk;
use glam::DVec3;
use grid::{Camera, Scene};
use raw_window_handle::{RawDisplayHandle, RawWindowHandle};
use std::sync::Arc;

mod frame;
mod params;
mod setup;

pub use params::{overlay_params, OverlayParams, PresentParams, PRESENT_BGRA, PRESENT_PIXEL_TINT};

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
    /// `set_colors`'s colours by structure (empty: gray).
    colors: Vec<[f32; 3]>,
    /// `set_pixel_colors`'s packed colours (one dummy word when none).
    pixel_tint: Option<Buffer>,
    /// How many pixels they colour (0: none; the triangles' colours).
    pixel_tints: u64,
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

    /// Colours the shading by structure: each triangle's gray times the
    /// colour of its structure (`colors[structure]`, R, G, B in 0..=1,
    /// taken in 8 bits a channel; white, or a structure past the list,
    /// keeps the gray); `None` or empty: gray throughout. Uploads the
    /// scene's normals again (as [`Presenter::set_scene`]).
    pub fn set_colors(
        &mut self,
        gpu: &mut Gpu,
        scene: &Scene,
        colors: Option<&[[f32; 3]]>,
    ) -> Result<(), VkError> {
        self.colors = colors.map_or_else(Vec::new, |c| c.to_vec());
        self.set_scene(gpu, scene)
    }

    /// The normals of the scene's triangles by global id (the shading's
    /// `n`): once per scene; the live updates add volumes of the same
    /// scene, whose triangles are all here.
    pub fn set_scene(&mut self, gpu: &mut Gpu, scene: &Scene) -> Result<(), VkError> {
        let n = scene.triangle_count();
        // x, y, z as f32 bits; w the tint's bits (`present.comp` reads it
        // with floatBitsToUint).
        let mut v: Vec<[u32; 4]> = Vec::with_capacity(n.max(1));
        for id in 0..n as u32 {
            let m = scene.normal(id).as_vec3();
            let tint = self
                .colors
                .get(scene.structure_of(id) as usize)
                .map_or(0, |&c| pack_color(c));
            v.push([m.x.to_bits(), m.y.to_bits(), m.z.to_bits(), tint]);
        }
        if v.is_empty() {
            v.push([0; 4]);
        }
        let b = gpu.dev.upload("normals", bytemuck::cast_slice(&v))?;
        if let Some(old) = self.normals.replace(b) {
            drop(old);
        }
        self.normal_count = n as u32;
        Ok(())
    }

    /// Colours the shading by pixel, in place of [`Presenter::set_colors`]'s
    /// colours by structure: `colors[k]` for pixel `k` of the cast (row by
    /// row, at the cast's size: a frame whose cast has more pixels is
    /// coloured by structure instead), taken in 8 bits a channel, white
    /// keeping the gray; `None`: by structure again.
    pub fn set_pixel_colors(
        &mut self,
        gpu: &mut Gpu,
        colors: Option<&[[f32; 3]]>,
    ) -> Result<(), VkError> {
        let packed: Vec<u32> = match colors {
            Some(c) => c.iter().map(|&c| pack_color(c)).collect(),
            None => Vec::new(),
        };
        let bytes: &[u8] = if packed.is_empty() {
            &[0u8; 4]
        } else {
            bytemuck::cast_slice(&packed)
        };
        let fits = self
            .pixel_tint
            .as_ref()
            .is_some_and(|b| b.size >= bytes.len() as u64);
        if !fits {
            if let Some(old) = self.pixel_tint.take() {
                drop(old);
            }
            self.pixel_tint = Some(gpu.dev.buffer(
                "pixel colours",
                (bytes.len() as u64).max(256),
                vk::BufferUsageFlags::STORAGE_BUFFER,
                Memory::Upload,
            )?);
        }
        let mut b = self.pixel_tint.take().expect("made");
        let r = gpu.dev.write(&mut b, bytes);
        self.pixel_tint = Some(b);
        r?;
        self.pixel_tints = packed.len() as u64;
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
}

/// A colour as `present.comp` unpacks it (`unpackUnorm4x8`): R, G, B, A
/// bytes, 0 for white (no tint).
fn pack_color(c: [f32; 3]) -> u32 {
    let [r, g, b] = c.map(|x| (x.clamp(0.0, 1.0) * 255.0).round() as u32);
    if (r, g, b) == (255, 255, 255) {
        return 0;
    }
    r | g << 8 | b << 16 | 255 << 24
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
