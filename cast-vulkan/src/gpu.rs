//! The logical device: queue, memory (gpu-allocator), staging uploads,
//! submission with a fence, GPU timestamps, pipelines, and recovery from a
//! lost device.
//!
//! Contract: a [`Gpu`] that reported [`VkError::DeviceLost`] answers every
//! later call with the same error; drop it and create a new one (the
//! process goes on; nothing global is left behind).

use crate::abi::layout::{BINDINGS, JOINED_ALIGN};
use crate::abi::{Program, Variant};
use crate::device::call;
use crate::{DeviceInfo, Settings, VkError, Vulkan};
use ash::vk;
use gpu_allocator::vulkan::{
    Allocation, AllocationCreateDesc, AllocationScheme, Allocator, AllocatorCreateDesc,
};
use gpu_allocator::MemoryLocation;
use std::collections::HashMap;
use std::mem::ManuallyDrop;

/// The usage of a live scene's buffers: storage, written by copies, and
/// read by the copy that grows one.
pub(crate) const LIVE_USAGE: ash::vk::BufferUsageFlags = ash::vk::BufferUsageFlags::from_raw(
    ash::vk::BufferUsageFlags::STORAGE_BUFFER.as_raw()
        | ash::vk::BufferUsageFlags::TRANSFER_DST.as_raw()
        | ash::vk::BufferUsageFlags::TRANSFER_SRC.as_raw(),
);

/// The largest staging buffer kept between copies (`Gpu::copy_into`):
/// live updates, pixel uploads and scene uploads (in pieces of
/// `Settings::staging_chunk`, by default this size) reuse it; a larger one
/// is freed after its copy.
const KEPT_STAGING: u64 = crate::settings::DEFAULT_STAGING_CHUNK;

/// Most dispatches one steady-state timing submission repeats
/// ([`Gpu::time_dispatches`]).
pub const MAX_REPEAT: u32 = 64;

/// How long a submission may run before the device counts as lost.
const SUBMIT_TIMEOUT_NS: u64 = 120_000_000_000;

/// A buffer and its memory.
pub(crate) struct Buffer {
    pub(crate) raw: vk::Buffer,
    pub(crate) alloc: Option<Allocation>,
    /// Size in bytes (at least 16: Vulkan has no empty buffers).
    pub(crate) size: u64,
}

impl Buffer {
    /// The mapped bytes of a host-visible buffer.
    pub(crate) fn mapped(&self) -> Option<&[u8]> {
        self.alloc
            .as_ref()
            .and_then(|a| a.mapped_slice())
            .map(|s| &s[..self.size as usize])
    }

    fn mapped_mut(&mut self) -> Option<&mut [u8]> {
        let n = self.size as usize;
        self.alloc
            .as_mut()
            .and_then(|a| a.mapped_slice_mut())
            .map(|s| &mut s[..n])
    }
}

/// The definitions variant `v` is compiled with in f64 or f32.
fn defines(v: &Variant, f64: bool) -> Vec<&'static str> {
    let mut d = v.defines();
    if f64 {
        d.push("USE_F64");
    }
    d
}

/// A pipeline's identity: variant, precision, work-group size. A variant
/// that is not compiled ([`crate::abi::variant::all`]) is compiled at run
/// time from its definitions.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub(crate) struct PipelineKey {
    pub(crate) variant: Variant,
    pub(crate) f64: bool,
    pub(crate) workgroup: [u32; 2],
}

/// The logical device of one physical device, ready to cast.
pub struct Gpu {
    device: ash::Device,
    pub(crate) queue: vk::Queue,
    pub(crate) allocator: ManuallyDrop<Allocator>,
    pool: vk::CommandPool,
    pub(crate) cmd: vk::CommandBuffer,
    fence: vk::Fence,
    pub(crate) queries: Option<vk::QueryPool>,
    pub(crate) set_layout: vk::DescriptorSetLayout,
    pub(crate) pipeline_layout: vk::PipelineLayout,
    desc_pool: vk::DescriptorPool,
    pub(crate) set: vk::DescriptorSet,
    /// Sets of the out-of-core walk on the device, one per part (a
    /// submission binds each part's scene in turn), and their pool.
    walk_pool: vk::DescriptorPool,
    walk_sets: Vec<vk::DescriptorSet>,
    pipelines: HashMap<PipelineKey, vk::Pipeline>,
    /// The live updates' scatter (`scatter.comp`): its layout (push
    /// constants only) and pipeline, made on first use.
    scatter: Option<(vk::PipelineLayout, vk::Pipeline)>,
    /// Sources reloaded from disk, by root file (`Gpu::reload`).
    reloaded: HashMap<String, String>,
    info: DeviceInfo,
    float64: bool,
    /// Buffer device addresses are on (`bufferDeviceAddress`): the joined
    /// walk over out-of-core parts reaches every part's buffers by their
    /// addresses, in one pass.
    pub(crate) joined: bool,
    /// The subgroup clock of `VK_KHR_shader_clock` is on: the instrumented
    /// build times its rays ([`Gpu::cast_stats`]).
    pub(crate) clock: bool,
    /// `VK_KHR_pipeline_executable_properties`, where the driver has it:
    /// pipelines capture their statistics ([`Gpu::pipeline_statistics`]).
    exec_props: Option<ash::khr::pipeline_executable_properties::Device>,
    lost: Option<String>,
    fail_next: bool,
    pub(crate) settings: Settings,
    pub(crate) state: crate::cast::State,
    /// The queue family (the presenter checks its surface support).
    pub(crate) family: u32,
    /// Created by [`Gpu::for_display`].
    pub(crate) present: bool,
    pub(crate) vk: Vulkan,
}

impl Gpu {
    /// Opens the loader, picks the device of `settings.device` and creates
    /// the logical device (Vulkan 1.2 with `scalarBlockLayout`;
    /// `shaderFloat64` where the device has it).
    pub fn new(settings: &Settings) -> Result<Self, VkError> {
        let vk = Vulkan::with_validation(settings.validation)?;
        Self::on(vk, settings, false)
    }

    /// Like [`Gpu::new`], able to present to windows of `display`
    /// ([`crate::Presenter::for_window`]): the instance gets the display's
    /// surface extensions, the device `VK_KHR_swapchain` and a queue that
    /// computes and draws.
    pub fn for_display(
        settings: &Settings,
        display: raw_window_handle::RawDisplayHandle,
    ) -> Result<Self, VkError> {
        let exts = call(
            "the surface extensions of the display",
            ash_window::enumerate_required_extensions(display),
        )?;
        let vk = Vulkan::with_extensions(settings.validation, exts)?;
        Self::on(vk, settings, true)
    }

    fn on(vk: Vulkan, settings: &Settings, present: bool) -> Result<Self, VkError> {
        let info = vk.select(settings.device.as_deref())?.clone();
        let pd = vk.physical[info.index];
        if info.api_version < (1, 2, 0) {
            return Err(VkError::NoDevice(format!(
                "{} offers Vulkan {}.{}; the casters need 1.2",
                info.name, info.api_version.0, info.api_version.1
            )));
        }
        let instance = &vk.instance;
        // SAFETY: `pd` comes from this instance.
        let families = unsafe { instance.get_physical_device_queue_family_properties(pd) };
        // Presenting draws the overlay as well: a queue that does both.
        let need = if present {
            vk::QueueFlags::COMPUTE | vk::QueueFlags::GRAPHICS
        } else {
            vk::QueueFlags::COMPUTE
        };
        let (family, fprops) = families
            .iter()
            .enumerate()
            .find(|(_, f)| f.queue_flags.contains(need))
            .ok_or_else(|| VkError::NoDevice(format!("{} has no {need:?} queue", info.name)))?;
        let family = family as u32;
        let mut f12 = vk::PhysicalDeviceVulkan12Features::default();
        let mut f2 = vk::PhysicalDeviceFeatures2::default().push_next(&mut f12);
        // SAFETY: as above; the chain is valid.
        unsafe { instance.get_physical_device_features2(pd, &mut f2) };
        let have_f64 = f2.features.shader_float64 == vk::TRUE;
        if f12.scalar_block_layout != vk::TRUE {
            return Err(VkError::NoDevice(format!(
                "{} lacks scalarBlockLayout, which the casters' buffers use",
                info.name
            )));
        }
        let features = vk::PhysicalDeviceFeatures::default().shader_float64(have_f64);
        // The joined walk over out-of-core parts: every part's buffers
        // reached by their device addresses.
        let joined = f12.buffer_device_address == vk::TRUE;
        let mut want12 = vk::PhysicalDeviceVulkan12Features::default()
            .scalar_block_layout(true)
            .buffer_device_address(joined);
        let prio = [1.0f32];
        let qinfo = [vk::DeviceQueueCreateInfo::default()
            .queue_family_index(family)
            .queue_priorities(&prio)];
        // SAFETY: a plain query of a physical device of this instance.
        let have = call("vkEnumerateDeviceExtensionProperties", unsafe {
            instance.enumerate_device_extension_properties(pd)
        })?;
        let has_ext = |want: &std::ffi::CStr| {
            have.iter().any(|e| {
                // SAFETY: the driver writes NUL-terminated names.
                let name = unsafe { std::ffi::CStr::from_ptr(e.extension_name.as_ptr()) };
                name == want
            })
        };
        // Pipeline statistics (registers, spills: Gpu::pipeline_statistics)
        // where the driver reports them.
        let mut pexec = vk::PhysicalDevicePipelineExecutablePropertiesFeaturesKHR::default();
        let stats = has_ext(ash::khr::pipeline_executable_properties::NAME) && {
            let mut f = vk::PhysicalDeviceFeatures2::default().push_next(&mut pexec);
            // SAFETY: as above; the chain is valid.
            unsafe { instance.get_physical_device_features2(pd, &mut f) };
            pexec.pipeline_executable_info == vk::TRUE
        };
        let mut want_exec = vk::PhysicalDevicePipelineExecutablePropertiesFeaturesKHR::default()
            .pipeline_executable_info(true);
        // The subgroup clock (the clocked instrumented build) where the
        // driver has it.
        let mut fclock = vk::PhysicalDeviceShaderClockFeaturesKHR::default();
        let clock = has_ext(ash::khr::shader_clock::NAME) && {
            let mut f = vk::PhysicalDeviceFeatures2::default().push_next(&mut fclock);
            // SAFETY: as above; the chain is valid.
            unsafe { instance.get_physical_device_features2(pd, &mut f) };
            fclock.shader_subgroup_clock == vk::TRUE
        };
        let mut want_clock =
            vk::PhysicalDeviceShaderClockFeaturesKHR::default().shader_subgroup_clock(true);
        let mut dev_exts = Vec::new();
        let mut dinfo = vk::DeviceCreateInfo::default()
            .queue_create_infos(&qinfo)
            .enabled_features(&features)
            .push_next(&mut want12);
        if stats {
            dev_exts.push(ash::khr::pipeline_executable_properties::NAME.as_ptr());
            dinfo = dinfo.push_next(&mut want_exec);
        }
        if clock {
            dev_exts.push(ash::khr::shader_clock::NAME.as_ptr());
            dinfo = dinfo.push_next(&mut want_clock);
        }
        if present {
            if !has_ext(ash::khr::swapchain::NAME) {
                return Err(VkError::NoDevice(format!(
                    "{} cannot present (no VK_KHR_swapchain)",
                    info.name
                )));
            }
            dev_exts.push(ash::khr::swapchain::NAME.as_ptr());
        }
        dinfo = dinfo.enabled_extension_names(&dev_exts);
        // SAFETY: the create info and its chain outlive the call.
        let device = call("vkCreateDevice", unsafe {
            instance.create_device(pd, &dinfo, None)
        })?;
        // From here on, `Gpu`'s Drop cleans up whatever was made.
        // SAFETY: the family was requested with one queue.
        let queue = unsafe { device.get_device_queue(family, 0) };
        let allocator = Allocator::new(&AllocatorCreateDesc {
            instance: instance.clone(),
            device: device.clone(),
            physical_device: pd,
            debug_settings: Default::default(),
            buffer_device_address: joined,
            allocation_sizes: Default::default(),
        })
        .map_err(|e| VkError::Memory(e.to_string()));
        let allocator = match allocator {
            Ok(a) => a,
            Err(e) => {
                // SAFETY: nothing was created from the device yet.
                unsafe { device.destroy_device(None) };
                return Err(e);
            }
        };
        let exec_props =
            stats.then(|| ash::khr::pipeline_executable_properties::Device::new(instance, &device));
        let mut gpu = Self {
            clock,
            exec_props,
            device,
            queue,
            allocator: ManuallyDrop::new(allocator),
            pool: vk::CommandPool::null(),
            cmd: vk::CommandBuffer::null(),
            fence: vk::Fence::null(),
            queries: None,
            set_layout: vk::DescriptorSetLayout::null(),
            pipeline_layout: vk::PipelineLayout::null(),
            desc_pool: vk::DescriptorPool::null(),
            set: vk::DescriptorSet::null(),
            walk_pool: vk::DescriptorPool::null(),
            walk_sets: Vec::new(),
            pipelines: HashMap::new(),
            scatter: None,
            reloaded: HashMap::new(),
            info,
            float64: have_f64,
            joined,
            lost: None,
            fail_next: false,
            settings: settings.clone(),
            state: Default::default(),
            family,
            present,
            vk,
        };
        gpu.init_objects(family, fprops.timestamp_valid_bits > 0)?;
        Ok(gpu)
    }

    fn init_objects(&mut self, family: u32, timestamps: bool) -> Result<(), VkError> {
        let d = &self.device;
        // SAFETY (whole block): plain object creation on a live device with
        // create infos that outlive each call.
        unsafe {
            command_objects(d, family, &mut self.pool, &mut self.cmd, &mut self.fence)?;
            if timestamps && self.info.timestamp_period_ns > 0.0 {
                self.queries = Some(call(
                    "vkCreateQueryPool",
                    d.create_query_pool(
                        &vk::QueryPoolCreateInfo::default()
                            .query_type(vk::QueryType::TIMESTAMP)
                            .query_count(MAX_REPEAT + 1),
                        None,
                    ),
                )?);
            }
            self.set_layout = storage_set_layout(d, BINDINGS, vk::ShaderStageFlags::COMPUTE)?;
            let layouts = [self.set_layout];
            self.pipeline_layout = call(
                "vkCreatePipelineLayout",
                d.create_pipeline_layout(
                    &vk::PipelineLayoutCreateInfo::default().set_layouts(&layouts),
                    None,
                ),
            )?;
            one_set(
                d,
                self.set_layout,
                BINDINGS,
                &mut self.desc_pool,
                &mut self.set,
            )?;
        }
        Ok(())
    }

    /// At least `count` descriptor sets of the pipelines' layout besides
    /// [`Self::set`] (none in use: every submission is waited for); the
    /// pool grows by doubling.
    pub(crate) fn walk_sets(&mut self, count: usize) -> Result<&[vk::DescriptorSet], VkError> {
        if self.walk_sets.len() < count {
            let want = count.next_power_of_two().max(4);
            let d = &self.device;
            // SAFETY: the old pool's sets are not in use (every submission
            // is waited for); creation with infos that outlive the calls.
            unsafe {
                d.destroy_descriptor_pool(self.walk_pool, None);
                self.walk_pool = vk::DescriptorPool::null();
                self.walk_sets.clear();
                let sizes = [vk::DescriptorPoolSize::default()
                    .ty(vk::DescriptorType::STORAGE_BUFFER)
                    .descriptor_count(BINDINGS * want as u32)];
                self.walk_pool = call(
                    "vkCreateDescriptorPool",
                    d.create_descriptor_pool(
                        &vk::DescriptorPoolCreateInfo::default()
                            .max_sets(want as u32)
                            .pool_sizes(&sizes),
                        None,
                    ),
                )?;
                let layouts = vec![self.set_layout; want];
                self.walk_sets = call(
                    "vkAllocateDescriptorSets",
                    d.allocate_descriptor_sets(
                        &vk::DescriptorSetAllocateInfo::default()
                            .descriptor_pool(self.walk_pool)
                            .set_layouts(&layouts),
                    ),
                )?;
            }
        }
        Ok(&self.walk_sets[..count])
    }

    /// Whether the instrumented build times its rays by the subgroup clock
    /// (`VK_KHR_shader_clock`; [`Gpu::cast_stats`]'s last counters).
    pub fn shader_clock(&self) -> bool {
        self.clock
    }

    /// The device in use.
    pub fn info(&self) -> &DeviceInfo {
        &self.info
    }

    /// The largest storage buffer the casters bind: the device's limit, or
    /// [`Settings::max_binding`] when that is lower.
    pub fn binding_limit(&self) -> u64 {
        let own = self.info.max_storage_buffer_range;
        self.settings.max_binding.map_or(own, |m| m.min(own))
    }

    /// Whether f64 casters can run here.
    pub fn has_float64(&self) -> bool {
        self.float64
    }

    /// The settings this driver was created with (casts may override
    /// precision and caster).
    pub fn settings(&self) -> &Settings {
        &self.settings
    }

    /// The settings, to change between casts (`workgroup`,
    /// `triangle-test`; the device and validation are fixed at creation).
    pub fn settings_mut(&mut self) -> &mut Settings {
        &mut self.settings
    }

    /// Validation warnings and errors so far (validation on only).
    pub fn validation_messages(&self) -> Vec<String> {
        self.vk.validation_messages()
    }

    /// Test hook: the next submission fails as a lost device would, and
    /// this driver becomes unusable (proves that the failure is reported
    /// and that a new driver works in the same process).
    pub fn inject_failure(&mut self) {
        self.fail_next = true;
    }

    /// Whether the device was lost (then every call fails).
    pub fn is_lost(&self) -> bool {
        self.lost.is_some()
    }

    pub(crate) fn check(&self) -> Result<(), VkError> {
        match &self.lost {
            Some(m) => Err(VkError::DeviceLost(m.clone())),
            None => Ok(()),
        }
    }

    pub(crate) fn need_f64(&self, f64: bool) -> Result<(), VkError> {
        if f64 && !self.float64 {
            return Err(VkError::NoFloat64(self.info.name.clone()));
        }
        Ok(())
    }

    /// The device address of `b` (a storage buffer; the joined walk's
    /// devices only).
    pub(crate) fn address(&self, b: &Buffer) -> u64 {
        self.raw_address(b.raw)
    }

    /// The device address of buffer `raw` (a storage buffer; devices with
    /// buffer addresses only).
    pub(crate) fn raw_address(&self, raw: vk::Buffer) -> u64 {
        debug_assert!(self.joined);
        // SAFETY: a live buffer of this device made with
        // SHADER_DEVICE_ADDRESS (Gpu::buffer where `joined`).
        unsafe {
            self.device
                .get_buffer_device_address(&vk::BufferDeviceAddressInfo::default().buffer(raw))
        }
    }

    /// Makes the scatter's layout and pipeline if they are not made yet.
    fn scatter_pipeline(&mut self) -> Result<(), VkError> {
        if self.scatter.is_some() {
            return Ok(());
        }
        let v = crate::shaders::compiled(&Variant::of(Program::Scatter), false)
            .ok_or_else(|| VkError::Shader("no variant scatter".into()))?;
        let words = crate::shaders::words(v.spirv)?;
        let d = &self.device;
        let range = [vk::PushConstantRange::default()
            .stage_flags(vk::ShaderStageFlags::COMPUTE)
            .size(std::mem::size_of::<ScatterPush>() as u32)];
        // SAFETY: valid SPIR-V from glslang; create infos outlive the calls;
        // what a failure leaves is destroyed here.
        unsafe {
            let layout = call(
                "vkCreatePipelineLayout",
                d.create_pipeline_layout(
                    &vk::PipelineLayoutCreateInfo::default().push_constant_ranges(&range),
                    None,
                ),
            )?;
            let module = match call(
                "vkCreateShaderModule",
                d.create_shader_module(&vk::ShaderModuleCreateInfo::default().code(&words), None),
            ) {
                Ok(m) => m,
                Err(e) => {
                    d.destroy_pipeline_layout(layout, None);
                    return Err(e);
                }
            };
            match compute_pipeline(d, module, layout) {
                Ok(p) => {
                    self.scatter = Some((layout, p));
                    Ok(())
                }
                Err(e) => {
                    d.destroy_pipeline_layout(layout, None);
                    Err(e)
                }
            }
        }
    }

    /// Creates a buffer of `size` bytes.
    pub(crate) fn buffer(
        &mut self,
        name: &str,
        size: u64,
        usage: vk::BufferUsageFlags,
        location: MemoryLocation,
    ) -> Result<Buffer, VkError> {
        self.check()?;
        let size = size.max(16);
        let usage = if self.joined && usage.contains(vk::BufferUsageFlags::STORAGE_BUFFER) {
            // Any storage buffer may be a part the joined walk reaches.
            usage | vk::BufferUsageFlags::SHADER_DEVICE_ADDRESS
        } else {
            usage
        };
        // SAFETY: a plain creation on a live device.
        let raw = call("vkCreateBuffer", unsafe {
            self.device.create_buffer(
                &vk::BufferCreateInfo::default()
                    .size(size)
                    .usage(usage)
                    .sharing_mode(vk::SharingMode::EXCLUSIVE),
                None,
            )
        })?;
        // SAFETY: `raw` is a live buffer of this device.
        let mut requirements = unsafe { self.device.get_buffer_memory_requirements(raw) };
        if self.joined {
            // The joined walk reads records through buffer addresses with
            // the alignment their strides keep from a 16-byte start
            // (common.glsl's TRI_ALIGN).
            requirements.alignment = requirements.alignment.max(JOINED_ALIGN);
        }
        let alloc = self.allocator.allocate(&AllocationCreateDesc {
            name,
            requirements,
            location,
            linear: true,
            allocation_scheme: AllocationScheme::GpuAllocatorManaged,
        });
        let alloc = match alloc {
            Ok(a) => a,
            Err(e) => {
                // SAFETY: unbound and unused.
                unsafe { self.device.destroy_buffer(raw, None) };
                return Err(VkError::Memory(format!("{name} ({size} bytes): {e}")));
            }
        };
        // SAFETY: the allocation satisfies the requirements of `raw`.
        let bound = call("vkBindBufferMemory", unsafe {
            self.device
                .bind_buffer_memory(raw, alloc.memory(), alloc.offset())
        });
        let b = Buffer {
            raw,
            alloc: Some(alloc),
            size,
        };
        if let Err(e) = bound {
            self.free(b);
            return Err(e);
        }
        Ok(b)
    }

    /// Frees a buffer (after the work using it completed; deferred copies,
    /// which may write it, are submitted first).
    pub(crate) fn free(&mut self, mut b: Buffer) {
        if self.state.deferred.is_some() {
            // A failure marks the device lost: freeing is allowed then.
            let _ = self.flush();
        }
        if let Some(a) = b.alloc.take() {
            let _ = self.allocator.free(a);
        }
        // SAFETY: every submission waits for its fence, so no work uses it.
        unsafe { self.device.destroy_buffer(b.raw, None) };
    }

    /// Writes `bytes` into the start of a host-visible buffer.
    pub(crate) fn write(&mut self, b: &mut Buffer, bytes: &[u8]) -> Result<(), VkError> {
        let m = b
            .mapped_mut()
            .ok_or_else(|| VkError::Memory("buffer not mapped".into()))?;
        m[..bytes.len()].copy_from_slice(bytes);
        Ok(())
    }

    /// A device-local storage buffer filled with `bytes` through a staging
    /// buffer (device-local memory need not be host-visible on a GPU).
    pub(crate) fn upload(&mut self, name: &str, bytes: &[u8]) -> Result<Buffer, VkError> {
        self.upload_capacity(name, bytes, bytes.len() as u64)
    }

    /// [`Gpu::upload`] into a buffer of at least `capacity` bytes (room to
    /// grow in place: incremental updates).
    pub(crate) fn upload_capacity(
        &mut self,
        name: &str,
        bytes: &[u8],
        capacity: u64,
    ) -> Result<Buffer, VkError> {
        let dst = self.buffer(
            name,
            capacity.max(bytes.len() as u64),
            LIVE_USAGE,
            MemoryLocation::GpuOnly,
        )?;
        match self.copy_through_staging(bytes, dst.raw) {
            Ok(()) => Ok(dst),
            Err(e) => {
                self.free(dst);
                Err(e)
            }
        }
    }

    /// Copies `bytes` to the start of device buffer `dst` through the kept
    /// staging buffer, [`Settings::staging_chunk`] bytes a submission. A
    /// host-visible buffer of a scene buffer's size, made for each upload,
    /// cost its allocation and a fault per page written: most of a 400 MB
    /// scene's upload.
    fn copy_through_staging(&mut self, bytes: &[u8], dst: vk::Buffer) -> Result<(), VkError> {
        self.flush()?;
        let mut at = 0u64;
        let chunk_bytes = self.settings.staging_chunk.max(4) as usize;
        let mut res = Ok(());
        for chunk in bytes.chunks(chunk_bytes) {
            let staging = match self.staging_for(chunk) {
                Ok(b) => b,
                Err(e) => {
                    res = Err(e);
                    break;
                }
            };
            let (src, size) = (staging.raw, chunk.len() as u64);
            res = self.submit(|d, cmd| {
                let region = [vk::BufferCopy::default().dst_offset(at).size(size)];
                // SAFETY: both buffers are live and large enough.
                unsafe { d.cmd_copy_buffer(cmd, src, dst, &region) };
            });
            // The copy is done (every submission is waited for): the
            // staging buffer is free for the next chunk.
            self.state.staging = Some(staging);
            if res.is_err() {
                break;
            }
            at += size;
        }
        // Kept as copy_deferred's are: up to KEPT_STAGING.
        if let Some(b) = self.state.staging.take() {
            if b.size <= KEPT_STAGING {
                self.state.staging = Some(b);
            } else {
                self.free(b);
            }
        }
        res
    }

    /// Copies pieces of `bytes` into device buffers in one submission:
    /// `(destination, offset in bytes, offset in the destination, size)`.
    pub(crate) fn copy_into(
        &mut self,
        bytes: &[u8],
        copies: &[(vk::Buffer, u64, u64, u64)],
    ) -> Result<(), VkError> {
        self.copy_deferred(bytes, copies)?;
        self.flush()
    }

    /// [`Gpu::copy_into`] recorded at the start of the next submission
    /// (a live update then costs no submission of its own: the next frame
    /// copies it first). Copies deferred before are submitted first.
    pub(crate) fn copy_deferred(
        &mut self,
        bytes: &[u8],
        copies: &[(vk::Buffer, u64, u64, u64)],
    ) -> Result<(), VkError> {
        if copies.is_empty() {
            return Ok(());
        }
        self.flush()?;
        // One dispatch scattering the packed bytes where buffer addresses
        // allow it (the region table after the bytes, 16-byte aligned).
        let regions = if self.scatters() && copies.len() >= SCATTER_MIN_COPIES {
            scatter_regions(copies, |b| self.raw_address(b))
        } else {
            None
        };
        if let Some(regions) = regions {
            self.scatter_pipeline()?;
            let mut packed = bytes.to_vec();
            packed.resize(bytes.len().next_multiple_of(16), 0);
            let table_at = packed.len() as u64;
            packed.extend_from_slice(bytemuck::cast_slice(&regions));
            let staging = self.staging_for(&packed)?;
            let src = self.address(&staging);
            let table = src + table_at;
            let push = ScatterPush {
                src: [src as u32, (src >> 32) as u32],
                regions: [table as u32, (table >> 32) as u32],
                first: 0,
            };
            self.state.deferred = Some(Deferred {
                staging,
                groups: Vec::new(),
                scatter: Some((push, regions.len() as u32)),
            });
            return Ok(());
        }
        let staging = self.staging_for(bytes)?;
        // Regions grouped by destination, in order.
        let mut groups: Vec<(vk::Buffer, Vec<vk::BufferCopy>)> = Vec::new();
        for &(dst, from, to, size) in copies {
            let r = vk::BufferCopy::default()
                .src_offset(from)
                .dst_offset(to)
                .size(size);
            match groups.last_mut() {
                Some((d, v)) if *d == dst => v.push(r),
                _ => groups.push((dst, vec![r])),
            }
        }
        self.state.deferred = Some(Deferred {
            staging,
            groups,
            scatter: None,
        });
        Ok(())
    }

    /// Whether deferred copies of many regions go in one scatter dispatch
    /// (buffer addresses, and `Settings::scatter`, on by default beside a
    /// GPU) rather than a copy region each.
    pub(crate) fn scatters(&self) -> bool {
        self.joined
            && self
                .settings
                .scatter
                .unwrap_or(self.info.kind != crate::DeviceKind::Cpu)
    }

    /// Submits the deferred copies, if any, now.
    pub(crate) fn flush(&mut self) -> Result<(), VkError> {
        if self.state.deferred.is_none() {
            return Ok(());
        }
        self.submit(|_, _| {})
    }

    /// A host-visible transfer source holding `bytes`: the kept staging
    /// buffer when it is large enough (an update a frame must not pay for a
    /// fresh host allocation each time), else a new one, sized to a power
    /// of two when it may be kept.
    fn staging_for(&mut self, bytes: &[u8]) -> Result<Buffer, VkError> {
        let need = bytes.len().max(1) as u64;
        let mut b = match self.state.staging.take() {
            Some(b) if b.size >= need => b,
            old => {
                if let Some(o) = old {
                    self.free(o);
                }
                let size = if need <= KEPT_STAGING {
                    need.next_power_of_two().clamp(64 << 10, KEPT_STAGING)
                } else {
                    need
                };
                // STORAGE_BUFFER: the scatter reads it by its address.
                self.buffer(
                    "staging",
                    size,
                    vk::BufferUsageFlags::TRANSFER_SRC | vk::BufferUsageFlags::STORAGE_BUFFER,
                    MemoryLocation::CpuToGpu,
                )?
            }
        };
        match self.write(&mut b, bytes) {
            Ok(()) => Ok(b),
            Err(e) => {
                self.free(b);
                Err(e)
            }
        }
    }

    /// Records the commands of `record` into the command buffer, submits
    /// them and waits. A failure marks the device lost.
    pub(crate) fn submit(
        &mut self,
        record: impl FnOnce(&ash::Device, vk::CommandBuffer),
    ) -> Result<(), VkError> {
        self.submit_then(record, &mut || {})
    }

    /// [`Gpu::submit`] running `between` on the host after the submission,
    /// while the device works, before the wait.
    pub(crate) fn submit_then(
        &mut self,
        record: impl FnOnce(&ash::Device, vk::CommandBuffer),
        between: &mut dyn FnMut(),
    ) -> Result<(), VkError> {
        self.check()?;
        let deferred = self.state.deferred.take();
        let d = &self.device;
        // SAFETY: the command buffer is idle (every submission is waited
        // for) and belongs to this device; the deferred copies' buffers are
        // live (a buffer is freed only after they were submitted).
        let res = unsafe {
            call(
                "vkBeginCommandBuffer",
                d.begin_command_buffer(
                    self.cmd,
                    &vk::CommandBufferBeginInfo::default()
                        .flags(vk::CommandBufferUsageFlags::ONE_TIME_SUBMIT),
                ),
            )
            .and_then(|()| {
                if let Some(df) = &deferred {
                    for (dst, regions) in &df.groups {
                        d.cmd_copy_buffer(self.cmd, df.staging.raw, *dst, regions);
                    }
                    if let (Some((push, n)), Some((layout, pipeline))) = (df.scatter, self.scatter)
                    {
                        d.cmd_bind_pipeline(self.cmd, vk::PipelineBindPoint::COMPUTE, pipeline);
                        let mut first = 0;
                        while first < n {
                            let p = ScatterPush { first, ..push };
                            d.cmd_push_constants(
                                self.cmd,
                                layout,
                                vk::ShaderStageFlags::COMPUTE,
                                0,
                                bytemuck::bytes_of(&p),
                            );
                            let groups = (n - first).min(SCATTER_GROUPS);
                            d.cmd_dispatch(self.cmd, groups, 1, 1);
                            first += groups;
                        }
                    }
                    // Before whatever this submission does with them.
                    memory_barrier(
                        d,
                        self.cmd,
                        (
                            vk::PipelineStageFlags::TRANSFER
                                | vk::PipelineStageFlags::COMPUTE_SHADER,
                            vk::AccessFlags::TRANSFER_WRITE | vk::AccessFlags::SHADER_WRITE,
                        ),
                        (
                            vk::PipelineStageFlags::ALL_COMMANDS,
                            vk::AccessFlags::MEMORY_READ | vk::AccessFlags::MEMORY_WRITE,
                        ),
                    );
                }
                record(d, self.cmd);
                call("vkEndCommandBuffer", d.end_command_buffer(self.cmd))
            })
        };
        let injected = res.is_ok() && std::mem::take(&mut self.fail_next);
        if res.is_err() || injected {
            if let Some(df) = deferred {
                self.free(df.staging);
            }
            res?;
            let m = "injected failure (Gpu::inject_failure)".to_string();
            self.lost = Some(m.clone());
            return Err(VkError::DeviceLost(m));
        }
        let cmds = [self.cmd];
        let info = [vk::SubmitInfo::default().command_buffers(&cmds)];
        // SAFETY: the queue, the recorded command buffer and the unsignalled
        // fence belong to this device.
        let res = unsafe { d.queue_submit(self.queue, &info, self.fence) }.and_then(|()| {
            between();
            // SAFETY: the fence belongs to this device and was submitted.
            unsafe {
                d.wait_for_fences(&[self.fence], true, SUBMIT_TIMEOUT_NS)
                    .and_then(|()| d.reset_fences(&[self.fence]))
            }
        });
        if let Some(df) = deferred {
            if df.staging.size <= KEPT_STAGING && res.is_ok() && self.state.staging.is_none() {
                self.state.staging = Some(df.staging);
            } else {
                self.free(df.staging);
            }
        }
        match res {
            Ok(()) => Ok(()),
            Err(r) => {
                let m = format!("a submission failed: {r}");
                self.lost = Some(m.clone());
                Err(VkError::DeviceLost(m))
            }
        }
    }

    /// The time of the first dispatch of the last submission, ms.
    pub(crate) fn timestamps_ms(&self) -> Option<f64> {
        self.timestamps_each(1).map(|v| v[0])
    }

    /// The times of the `n` dispatches of the last submission, ms.
    pub(crate) fn timestamps_each(&self, n: u32) -> Option<Vec<f64>> {
        let q = self.queries?;
        let mut ts = vec![0u64; n as usize + 1];
        // SAFETY: queries 0..=n were written by the completed submission.
        let ok = unsafe {
            self.device
                .get_query_pool_results(q, 0, &mut ts, vk::QueryResultFlags::TYPE_64)
        };
        ok.ok()?;
        let period = self.info.timestamp_period_ns as f64 * 1e-6;
        Some(
            ts.windows(2)
                .map(|w| w[1].wrapping_sub(w[0]) as f64 * period)
                .collect(),
        )
    }

    /// Replaces the sources of every variant with root `root` by the
    /// flattened files of `dir` (development: edit, `reload`, cast). The
    /// pipelines are rebuilt on next use.
    pub fn reload(&mut self, dir: &std::path::Path) -> Result<usize, VkError> {
        let mut roots: Vec<&str> = crate::shaders::variants().iter().map(|v| v.root).collect();
        roots.sort_unstable();
        roots.dedup();
        let mut fresh = HashMap::new();
        for root in roots {
            let text = crate::shaders::flatten_from_disk(dir, root)?;
            fresh.insert(root.to_string(), text);
        }
        // Compile everything first: a broken edit leaves the old pipelines.
        let mut compiled = HashMap::new();
        for key in self.pipelines.keys() {
            let v = key.variant;
            compiled.insert(
                *key,
                crate::shaders::compile(&fresh[v.root()], &defines(&v, key.f64))?,
            );
        }
        self.reloaded = fresh;
        let old: Vec<_> = self.pipelines.drain().collect();
        for (_, p) in old {
            // SAFETY: no submission is in flight.
            unsafe { self.device.destroy_pipeline(p, None) };
        }
        let n = compiled.len();
        for (key, words) in compiled {
            let p = self.make_pipeline(&words, key.workgroup)?;
            self.pipelines.insert(key, p);
        }
        Ok(n)
    }

    /// The driver's statistics of the pipeline for `key` (built if need
    /// be): per executable, `(name, value)` pairs as the driver names them
    /// (NVIDIA and Mesa: registers, spills, local memory, instructions).
    /// An error where the device lacks
    /// `VK_KHR_pipeline_executable_properties`.
    pub(crate) fn statistics_of(
        &mut self,
        key: PipelineKey,
    ) -> Result<Vec<(String, String)>, VkError> {
        let pipeline = self.pipeline(key)?;
        let ext = self.exec_props.as_ref().ok_or_else(|| {
            VkError::Setting(format!(
                "{} does not report pipeline statistics (no VK_KHR_pipeline_executable_properties)",
                self.info.name
            ))
        })?;
        let text = |c: &[std::ffi::c_char]| {
            // SAFETY: the driver writes NUL-terminated strings.
            unsafe { std::ffi::CStr::from_ptr(c.as_ptr()) }
                .to_string_lossy()
                .into_owned()
        };
        let mut out = Vec::new();
        // SAFETY: a pipeline of this device, created with
        // CAPTURE_STATISTICS_KHR.
        let execs = call("vkGetPipelineExecutablePropertiesKHR", unsafe {
            ext.get_pipeline_executable_properties(
                &vk::PipelineInfoKHR::default().pipeline(pipeline),
            )
        })?;
        for (i, e) in execs.iter().enumerate() {
            let prefix = if execs.len() > 1 {
                format!("{}: ", text(&e.name))
            } else {
                String::new()
            };
            let info = vk::PipelineExecutableInfoKHR::default()
                .pipeline(pipeline)
                .executable_index(i as u32);
            // SAFETY: as above, an index the driver listed.
            let stats = call("vkGetPipelineExecutableStatisticsKHR", unsafe {
                ext.get_pipeline_executable_statistics(&info)
            })?;
            for st in stats {
                // SAFETY: the union member the format names.
                let value = unsafe {
                    match st.format {
                        vk::PipelineExecutableStatisticFormatKHR::BOOL32 => {
                            (st.value.b32 == vk::TRUE).to_string()
                        }
                        vk::PipelineExecutableStatisticFormatKHR::INT64 => st.value.i64.to_string(),
                        vk::PipelineExecutableStatisticFormatKHR::UINT64 => {
                            st.value.u64.to_string()
                        }
                        vk::PipelineExecutableStatisticFormatKHR::FLOAT64 => {
                            st.value.f64.to_string()
                        }
                        _ => "?".into(),
                    }
                };
                out.push((format!("{prefix}{}", text(&st.name)), value));
            }
        }
        Ok(out)
    }

    /// The pipeline for `key`, built on first use.
    pub(crate) fn pipeline(&mut self, key: PipelineKey) -> Result<vk::Pipeline, VkError> {
        self.check()?;
        if let Some(p) = self.pipelines.get(&key) {
            return Ok(*p);
        }
        // A compiled variant spares run-time compilation; one that is not
        // built (an instrumented build with Möller–Trumbore) or reloaded
        // sources are compiled here.
        let v = key.variant;
        let words = match (
            self.reloaded.get(v.root()),
            crate::shaders::compiled(&v, key.f64),
        ) {
            (None, Some(c)) => crate::shaders::words(c.spirv)?,
            (src, _) => {
                let text = match src {
                    Some(t) => t.as_str(),
                    None => crate::shaders::embedded_source(v.root())
                        .ok_or_else(|| VkError::Shader(format!("no source {}", v.root())))?,
                };
                crate::shaders::compile(text, &defines(&v, key.f64))?
            }
        };
        let p = self.make_pipeline(&words, key.workgroup)?;
        self.pipelines.insert(key, p);
        Ok(p)
    }

    fn make_pipeline(&mut self, words: &[u32], wg: [u32; 2]) -> Result<vk::Pipeline, VkError> {
        let d = &self.device;
        // SAFETY: valid SPIR-V from glslang; create infos outlive the calls.
        unsafe {
            let module = call(
                "vkCreateShaderModule",
                d.create_shader_module(&vk::ShaderModuleCreateInfo::default().code(words), None),
            )?;
            let entries = [
                vk::SpecializationMapEntry::default()
                    .constant_id(0)
                    .offset(0)
                    .size(4),
                vk::SpecializationMapEntry::default()
                    .constant_id(1)
                    .offset(4)
                    .size(4),
            ];
            let data: Vec<u8> = bytemuck::cast_slice(&wg).to_vec();
            let spec = vk::SpecializationInfo::default()
                .map_entries(&entries)
                .data(&data);
            let stage = vk::PipelineShaderStageCreateInfo::default()
                .stage(vk::ShaderStageFlags::COMPUTE)
                .module(module)
                .name(c"main")
                .specialization_info(&spec);
            let flags = if self.exec_props.is_some() {
                vk::PipelineCreateFlags::CAPTURE_STATISTICS_KHR
            } else {
                vk::PipelineCreateFlags::empty()
            };
            let info = [vk::ComputePipelineCreateInfo::default()
                .flags(flags)
                .stage(stage)
                .layout(self.pipeline_layout)];
            let res = d.create_compute_pipelines(vk::PipelineCache::null(), &info, None);
            d.destroy_shader_module(module, None);
            match res {
                Ok(p) => Ok(p[0]),
                Err((_, r)) => Err(VkError::Call {
                    what: "vkCreateComputePipelines",
                    result: r,
                }),
            }
        }
    }

    pub(crate) fn device(&self) -> &ash::Device {
        &self.device
    }
}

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

/// Copies waiting for the next submission: from `staging`, regions
/// grouped by destination buffer.
pub(crate) struct Deferred {
    pub(crate) staging: Buffer,
    pub(crate) groups: Vec<(vk::Buffer, Vec<vk::BufferCopy>)>,
    /// The scatter instead of the copies: the push constants (the region
    /// table follows the bytes in the staging buffer) and the regions.
    pub(crate) scatter: Option<(ScatterPush, u32)>,
}

/// One region of a live update's scatter (`scatter.comp`'s `Regions`):
/// the destination's device address, the first source word, the words.
#[repr(C)]
#[derive(Clone, Copy, Debug, Default, PartialEq, bytemuck::Pod, bytemuck::Zeroable)]
pub(crate) struct ScatterRegion {
    pub(crate) dst: [u32; 2],
    pub(crate) src_word: u32,
    pub(crate) words: u32,
}

/// `scatter.comp`'s push constants: the staging buffer's address, the
/// region table's, the first region of the dispatch.
#[repr(C)]
#[derive(Clone, Copy, Debug, Default, PartialEq, bytemuck::Pod, bytemuck::Zeroable)]
pub(crate) struct ScatterPush {
    pub(crate) src: [u32; 2],
    pub(crate) regions: [u32; 2],
    pub(crate) first: u32,
}

/// Work groups of one scatter dispatch at most (the guaranteed
/// `maxComputeWorkGroupCount[0]`); more regions take several.
const SCATTER_GROUPS: u32 = 65_535;

/// Words of a scatter region at most: a longer range takes several work
/// groups.
const SCATTER_WORDS: u64 = 4096;

/// Copies worth a scatter: fewer go as `vkCmdCopyBuffer` regions (a
/// host list, an image).
const SCATTER_MIN_COPIES: usize = 4;

/// The scatter's region table for `copies` (destination buffer, offset in
/// the packed bytes, offset in the destination, size) whose destinations
/// are at `address`, ranges longer than [`SCATTER_WORDS`] split: `None`
/// where a range is not whole words.
pub(crate) fn scatter_regions(
    copies: &[(vk::Buffer, u64, u64, u64)],
    address: impl Fn(vk::Buffer) -> u64,
) -> Option<Vec<ScatterRegion>> {
    let mut out = Vec::with_capacity(copies.len());
    for &(dst, from, to, size) in copies {
        if from % 4 != 0 || to % 4 != 0 || size % 4 != 0 {
            return None;
        }
        let base = address(dst) + to;
        let mut k = 0;
        while k < size / 4 {
            let words = (size / 4 - k).min(SCATTER_WORDS);
            let a = base + 4 * k;
            out.push(ScatterRegion {
                dst: [a as u32, (a >> 32) as u32],
                src_word: u32::try_from(from / 4 + k).ok()?,
                words: words as u32,
            });
            k += words;
        }
    }
    Some(out)
}

impl Drop for Gpu {
    fn drop(&mut self) {
        // SAFETY: every submission was waited for (or the device is lost,
        // where destruction is still allowed); objects are destroyed child
        // first, the allocator before the device.
        unsafe {
            let _ = self.device.device_wait_idle();
            let bufs = std::mem::take(&mut self.state).into_buffers();
            for b in bufs {
                self.free(b);
            }
            for (_, p) in self.pipelines.drain() {
                self.device.destroy_pipeline(p, None);
            }
            if let Some((layout, p)) = self.scatter.take() {
                self.device.destroy_pipeline(p, None);
                self.device.destroy_pipeline_layout(layout, None);
            }
            self.device.destroy_descriptor_pool(self.desc_pool, None);
            self.device.destroy_descriptor_pool(self.walk_pool, None);
            self.device
                .destroy_pipeline_layout(self.pipeline_layout, None);
            self.device
                .destroy_descriptor_set_layout(self.set_layout, None);
            if let Some(q) = self.queries {
                self.device.destroy_query_pool(q, None);
            }
            self.device.destroy_fence(self.fence, None);
            self.device.destroy_command_pool(self.pool, None);
            ManuallyDrop::drop(&mut self.allocator);
            self.device.destroy_device(None);
        }
    }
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

#[cfg(test)]
mod tests {
    use super::*;
    use ash::vk::Handle;

    /// The scatter's regions: word offsets from byte offsets, destination
    /// addresses per buffer, long ranges split at `SCATTER_WORDS`, ranges
    /// that are not whole words refused (the copies take them).
    #[test]
    fn scatter_regions_split_long_ranges_and_refuse_partial_words() {
        let (a, b) = (vk::Buffer::from_raw(1), vk::Buffer::from_raw(2));
        let address = |buf: vk::Buffer| if buf == a { 0x1_0000_0000 } else { 0x2000 };
        let long = 4 * SCATTER_WORDS + 8;
        let r = scatter_regions(&[(a, 0, 16, 8), (b, 8, 4, long)], address).unwrap();
        let at = |x: u64| [x as u32, (x >> 32) as u32];
        assert_eq!(
            r,
            vec![
                ScatterRegion {
                    dst: at(0x1_0000_0010),
                    src_word: 0,
                    words: 2
                },
                ScatterRegion {
                    dst: at(0x2004),
                    src_word: 2,
                    words: SCATTER_WORDS as u32
                },
                ScatterRegion {
                    dst: at(0x2004 + 4 * SCATTER_WORDS),
                    src_word: 2 + SCATTER_WORDS as u32,
                    words: 2
                },
            ]
        );
        assert_eq!(scatter_regions(&[(a, 0, 0, 6)], address), None);
        assert_eq!(scatter_regions(&[(a, 2, 0, 8)], address), None);
        assert_eq!(scatter_regions(&[(a, 0, 0, 0)], address), Some(Vec::new()));
        // scatter.comp reads a region as a uvec4 and the push constants at
        // offsets 0, 8, 16.
        assert_eq!(std::mem::size_of::<ScatterRegion>(), 16);
        assert_eq!(std::mem::size_of::<ScatterPush>(), 20);
    }
}
