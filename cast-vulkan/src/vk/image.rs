//! Device-local 2D images with their memory and a view; an image frees
//! itself when dropped (as a buffer does, after the submissions that use
//! it: every one is waited for).

use super::buffer::{lock, Shared};
use super::device::Device;
use super::instance::call;
use crate::VkError;
use ash::vk;
use gpu_allocator::vulkan::{Allocation, AllocationCreateDesc, AllocationScheme};
use gpu_allocator::MemoryLocation;
use std::sync::Arc;

/// An image, its memory and its view.
pub(crate) struct Image {
    pub(crate) raw: vk::Image,
    pub(crate) view: vk::ImageView,
    alloc: Option<Allocation>,
    shared: Arc<Shared>,
}

impl Drop for Image {
    fn drop(&mut self) {
        let d = &self.shared.device;
        // SAFETY: no pending work uses it (every submission is waited
        // for); null views are ignored.
        unsafe {
            d.destroy_image_view(self.view, None);
            d.destroy_image(self.raw, None);
        }
        if let Some(a) = self.alloc.take() {
            let _ = lock(&self.shared.allocator).free(a);
        }
    }
}

/// The whole of an image of one level and layer, in `aspect`.
pub(crate) fn range(aspect: vk::ImageAspectFlags) -> vk::ImageSubresourceRange {
    vk::ImageSubresourceRange::default()
        .aspect_mask(aspect)
        .level_count(1)
        .layer_count(1)
}

impl Device {
    /// A 2D device-local image of `format` with a view of `aspect`.
    pub(crate) fn image(
        &self,
        name: &str,
        format: vk::Format,
        usage: vk::ImageUsageFlags,
        aspect: vk::ImageAspectFlags,
        width: u32,
        height: u32,
    ) -> Result<Image, VkError> {
        let d = &self.shared().device;
        // SAFETY: a plain creation on a live device.
        let raw = call("vkCreateImage", unsafe {
            d.create_image(
                &vk::ImageCreateInfo::default()
                    .image_type(vk::ImageType::TYPE_2D)
                    .format(format)
                    .extent(vk::Extent3D {
                        width,
                        height,
                        depth: 1,
                    })
                    .mip_levels(1)
                    .array_layers(1)
                    .samples(vk::SampleCountFlags::TYPE_1)
                    .tiling(vk::ImageTiling::OPTIMAL)
                    .usage(usage)
                    .sharing_mode(vk::SharingMode::EXCLUSIVE)
                    .initial_layout(vk::ImageLayout::UNDEFINED),
                None,
            )
        })?;
        // SAFETY: `raw` is a live image of this device.
        let requirements = unsafe { d.get_image_memory_requirements(raw) };
        let alloc = lock(&self.shared().allocator).allocate(&AllocationCreateDesc {
            name,
            requirements,
            location: MemoryLocation::GpuOnly,
            linear: false,
            allocation_scheme: AllocationScheme::GpuAllocatorManaged,
        });
        let alloc = match alloc {
            Ok(a) => a,
            Err(e) => {
                // SAFETY: unbound and unused.
                unsafe { d.destroy_image(raw, None) };
                return Err(VkError::Memory(format!("{name}: {e}")));
            }
        };
        let mut img = Image {
            raw,
            view: vk::ImageView::null(),
            alloc: Some(alloc),
            shared: self.shared().clone(),
        };
        let a = img.alloc.as_ref().expect("just allocated");
        // SAFETY: the allocation satisfies the image's requirements.
        let bound = call("vkBindImageMemory", unsafe {
            d.bind_image_memory(raw, a.memory(), a.offset())
        });
        let view = bound.and_then(|()| {
            // SAFETY: a view of the whole, bound image.
            call("vkCreateImageView", unsafe {
                d.create_image_view(
                    &vk::ImageViewCreateInfo::default()
                        .image(raw)
                        .view_type(vk::ImageViewType::TYPE_2D)
                        .format(format)
                        .subresource_range(range(aspect)),
                    None,
                )
            })
        });
        match view {
            Ok(v) => {
                img.view = v;
                Ok(img)
            }
            // A failure drops (frees) it.
            Err(e) => Err(e),
        }
    }
}
/// The colour aspect of an image of one level and layer.
pub(crate) fn layers() -> vk::ImageSubresourceLayers {
    vk::ImageSubresourceLayers::default()
        .aspect_mask(vk::ImageAspectFlags::COLOR)
        .layer_count(1)
}

/// An image whose contents are about to be overwritten, made ready to be
/// copied into.
///
/// # Safety
/// As [`transition`].
pub(crate) unsafe fn to_transfer_dst(d: &ash::Device, cmd: vk::CommandBuffer, image: vk::Image) {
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

/// Records a layout transition of colour image `image`.
///
/// # Safety
/// `cmd` is recording on device `d`; `image` is a live colour image.
pub(crate) unsafe fn transition(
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
