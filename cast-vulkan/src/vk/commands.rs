//! Command helpers: pipelines from modules, command objects, storage
//! descriptor sets, barriers. Free functions over `ash`; they name no
//! caster.

use super::instance::call;
use crate::VkError;
use ash::vk;

/// The compute pipeline of `module`'s `main` with `layout`; the module is
/// destroyed either way.
///
/// # Safety
/// `d` is a live device; `module` and `layout` belong to it.
pub(crate) unsafe fn compute_pipeline(
    d: &ash::Device,
    module: vk::ShaderModule,
    layout: vk::PipelineLayout,
) -> Result<vk::Pipeline, VkError> {
    let stage = vk::PipelineShaderStageCreateInfo::default()
        .stage(vk::ShaderStageFlags::COMPUTE)
        .module(module)
        .name(c"main");
    let info = [vk::ComputePipelineCreateInfo::default()
        .stage(stage)
        .layout(layout)];
    // SAFETY: the caller's device, module and layout; the create info
    // outlives the call.
    let res = unsafe { d.create_compute_pipelines(vk::PipelineCache::null(), &info, None) };
    // SAFETY: no longer needed once the pipeline exists (or failed).
    unsafe { d.destroy_shader_module(module, None) };
    res.map(|p| p[0]).map_err(|(_, result)| VkError::Call {
        what: "vkCreateComputePipelines",
        result,
    })
}

/// A resettable command pool of `family`, one primary command buffer from
/// it and an unsignalled fence, each written to its slot as soon as it
/// exists (the owner's Drop frees what a failure leaves).
///
/// # Safety
/// `d` is a live device with a queue of `family`.
pub(crate) unsafe fn command_objects(
    d: &ash::Device,
    family: u32,
    pool: &mut vk::CommandPool,
    cmd: &mut vk::CommandBuffer,
    fence: &mut vk::Fence,
) -> Result<(), VkError> {
    // SAFETY (whole block): creation with create infos that outlive the calls.
    unsafe {
        *pool = call(
            "vkCreateCommandPool",
            d.create_command_pool(
                &vk::CommandPoolCreateInfo::default()
                    .queue_family_index(family)
                    .flags(vk::CommandPoolCreateFlags::RESET_COMMAND_BUFFER),
                None,
            ),
        )?;
        *cmd = call(
            "vkAllocateCommandBuffers",
            d.allocate_command_buffers(
                &vk::CommandBufferAllocateInfo::default()
                    .command_pool(*pool)
                    .level(vk::CommandBufferLevel::PRIMARY)
                    .command_buffer_count(1),
            ),
        )?[0];
        *fence = call(
            "vkCreateFence",
            d.create_fence(&vk::FenceCreateInfo::default(), None),
        )?;
    }
    Ok(())
}

/// A set layout of `n` storage buffers (bindings `0..n`) for `stages`.
///
/// # Safety
/// `d` is a live device.
pub(crate) unsafe fn storage_set_layout(
    d: &ash::Device,
    n: u32,
    stages: vk::ShaderStageFlags,
) -> Result<vk::DescriptorSetLayout, VkError> {
    let bindings: Vec<_> = (0..n)
        .map(|b| {
            vk::DescriptorSetLayoutBinding::default()
                .binding(b)
                .descriptor_type(vk::DescriptorType::STORAGE_BUFFER)
                .descriptor_count(1)
                .stage_flags(stages)
        })
        .collect();
    // SAFETY: the create info outlives the call.
    call("vkCreateDescriptorSetLayout", unsafe {
        d.create_descriptor_set_layout(
            &vk::DescriptorSetLayoutCreateInfo::default().bindings(&bindings),
            None,
        )
    })
}

/// A descriptor pool for one set of `n` storage buffers, and that set of
/// `layout`, each written to its slot as soon as it exists.
///
/// # Safety
/// `d` is a live device; `layout` one of its set layouts of `n` storage
/// buffers.
pub(crate) unsafe fn one_set(
    d: &ash::Device,
    layout: vk::DescriptorSetLayout,
    n: u32,
    pool: &mut vk::DescriptorPool,
    set: &mut vk::DescriptorSet,
) -> Result<(), VkError> {
    let sizes = [vk::DescriptorPoolSize::default()
        .ty(vk::DescriptorType::STORAGE_BUFFER)
        .descriptor_count(n)];
    let layouts = [layout];
    // SAFETY (whole block): creation with create infos that outlive the calls.
    unsafe {
        *pool = call(
            "vkCreateDescriptorPool",
            d.create_descriptor_pool(
                &vk::DescriptorPoolCreateInfo::default()
                    .max_sets(1)
                    .pool_sizes(&sizes),
                None,
            ),
        )?;
        *set = call(
            "vkAllocateDescriptorSets",
            d.allocate_descriptor_sets(
                &vk::DescriptorSetAllocateInfo::default()
                    .descriptor_pool(*pool)
                    .set_layouts(&layouts),
            ),
        )?[0];
    }
    Ok(())
}

/// Points bindings `0..` of `set` at `buffers` (buffer, offset, range).
///
/// # Safety
/// `set` is not in use by pending work (every submission is waited for);
/// the buffers are live storage buffers of `d`.
pub(crate) unsafe fn write_storage_set(
    d: &ash::Device,
    set: vk::DescriptorSet,
    buffers: &[(vk::Buffer, u64, u64)],
) {
    let infos: Vec<[vk::DescriptorBufferInfo; 1]> = buffers
        .iter()
        .map(|&(b, offset, r)| {
            [vk::DescriptorBufferInfo::default()
                .buffer(b)
                .offset(offset)
                .range(r)]
        })
        .collect();
    let writes: Vec<vk::WriteDescriptorSet> = infos
        .iter()
        .enumerate()
        .map(|(k, i)| {
            vk::WriteDescriptorSet::default()
                .dst_set(set)
                .dst_binding(k as u32)
                .descriptor_type(vk::DescriptorType::STORAGE_BUFFER)
                .buffer_info(i)
        })
        .collect();
    // SAFETY: the caller's idle set and live buffers.
    unsafe { d.update_descriptor_sets(&writes, &[]) };
}

/// Records a global memory barrier from `src` to `dst` (stage, access).
///
/// # Safety
/// `cmd` is in the recording state on device `d`.
pub(crate) unsafe fn memory_barrier(
    d: &ash::Device,
    cmd: vk::CommandBuffer,
    src: (vk::PipelineStageFlags, vk::AccessFlags),
    dst: (vk::PipelineStageFlags, vk::AccessFlags),
) {
    let b = [vk::MemoryBarrier::default()
        .src_access_mask(src.1)
        .dst_access_mask(dst.1)];
    // SAFETY: the caller records into a live command buffer of `d`.
    unsafe {
        d.cmd_pipeline_barrier(
            cmd,
            src.0,
            dst.0,
            vk::DependencyFlags::empty(),
            &b,
            &[],
            &[],
        )
    };
}
