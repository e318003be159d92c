//! The logical device of one physical device: queue, memory
//! (gpu-allocator), staging uploads and deferred copies, submission with a
//! fence, GPU timestamps, and recovery from a lost device. Names no
//! caster, variant or grid type.
//!
//! Contract: a [`Device`] that reported [`VkError::DeviceLost`] answers
//! every later call with the same error; drop it and create a new one (the
//! process goes on; nothing global is left behind).

use super::buffer::{Buffer, Memory, Shared};
use super::commands::{command_objects, memory_barrier};
use super::instance::{call, DeviceInfo, DeviceKind, Vulkan};
use crate::abi::layout::{scatter_regions, ScatterPush, JOINED_ALIGN};
use crate::VkError;
use ash::vk;
use gpu_allocator::vulkan::{
    AllocationCreateDesc, AllocationScheme, Allocator, AllocatorCreateDesc,
};
use std::sync::Arc;

/// The usage of buffers that copies fill and grow: storage, written by
/// copies, and read by the copy that grows one.
pub(crate) const LIVE_USAGE: vk::BufferUsageFlags = vk::BufferUsageFlags::from_raw(
    vk::BufferUsageFlags::STORAGE_BUFFER.as_raw()
        | vk::BufferUsageFlags::TRANSFER_DST.as_raw()
        | vk::BufferUsageFlags::TRANSFER_SRC.as_raw(),
);

/// The largest staging buffer kept between copies ([`Device::copy_into`]),
/// 64 MiB: live updates, pixel uploads and scene uploads (in pieces of
/// [`Request::staging_chunk`], by default this size) reuse it; a larger
/// one is freed after its copy.
pub(crate) const KEPT_STAGING: u64 = 64 << 20;

/// Most dispatches one steady-state timing submission repeats
/// (`Gpu::time_dispatches`).
pub const MAX_REPEAT: u32 = 64;

/// Writes `bytes` into the start of a host-visible buffer on up to four
/// threads (one memcpy stream does not fill a host's memory bandwidth),
/// pieces of at least 4 MiB.
fn write_parallel(b: &mut Buffer, bytes: &[u8]) -> Result<(), VkError> {
    write_parallel_at(b, 0, bytes)
}

/// [`write_parallel`] from byte `at` of the buffer, on rayon's pool (a
/// replay writes an update a frame: no thread is started for it).
fn write_parallel_at(b: &mut Buffer, at: usize, bytes: &[u8]) -> Result<(), VkError> {
    use rayon::prelude::*;
    const PIECE: usize = 4 << 20;
    let m = b
        .mapped_mut()
        .ok_or_else(|| VkError::Memory("buffer not mapped".into()))?;
    let dst = m
        .get_mut(at..at + bytes.len())
        .ok_or_else(|| VkError::Memory("a write past the buffer's end".into()))?;
    // Small writes (a live update's, every frame) on this thread.
    if bytes.len() < 2 * PIECE {
        dst.copy_from_slice(bytes);
        return Ok(());
    }
    let piece = bytes.len().div_ceil(4).max(PIECE);
    dst.par_chunks_mut(piece)
        .zip(bytes.par_chunks(piece))
        .for_each(|(d, b)| d.copy_from_slice(b));
    Ok(())
}

/// How long a submission may run before the device counts as lost.
const SUBMIT_TIMEOUT_NS: u64 = 120_000_000_000;

/// Work groups of one scatter dispatch at most (the guaranteed
/// `maxComputeWorkGroupCount[0]`); more regions take several.
const SCATTER_GROUPS: u32 = 65_535;

/// Copies worth a scatter: fewer go as `vkCmdCopyBuffer` regions (a
/// host list, an image).
const SCATTER_MIN_COPIES: usize = 4;

/// What a device is opened for.
pub(crate) struct Request<'a> {
    /// The device's name or index (`Vulkan::select`); the first otherwise.
    pub(crate) device: Option<&'a str>,
    /// A queue that draws as well, and `VK_KHR_swapchain`.
    pub(crate) present: bool,
    /// Bytes of one staged upload's submission.
    pub(crate) staging_chunk: u64,
    /// Uploads written in place where device-local memory is the host's.
    pub(crate) host_writes: bool,
    /// Deferred copies of many regions as one scatter dispatch (the
    /// default: beside a GPU with buffer addresses).
    pub(crate) scatter: Option<bool>,
}

/// A scatter pipeline (its layout and pipeline: `scatter.comp`, made by
/// the layer that knows the shaders) for [`Device::copy_deferred`].
pub(crate) type Scatter = (vk::PipelineLayout, vk::Pipeline);

/// Copies waiting for the next submission: from `staging`, regions
/// grouped by destination buffer.
struct Deferred {
    staging: Buffer,
    groups: Vec<(vk::Buffer, Vec<vk::BufferCopy>)>,
    /// The scatter instead of the copies: the push constants (the region
    /// table follows the bytes in the staging buffer), the regions and the
    /// pipeline.
    scatter: Option<(ScatterPush, u32, Scatter)>,
}

/// The logical device of one physical device.
pub(crate) struct Device {
    shared: Arc<Shared>,
    pub(crate) queue: vk::Queue,
    pool: vk::CommandPool,
    pub(crate) cmd: vk::CommandBuffer,
    fence: vk::Fence,
    pub(crate) queries: Option<vk::QueryPool>,
    info: DeviceInfo,
    pub(crate) float64: bool,
    /// Buffer device addresses are on (`bufferDeviceAddress`): the joined
    /// walk over out-of-core parts reaches every part's buffers by their
    /// addresses, in one pass.
    pub(crate) joined: bool,
    /// Deferred copies of many regions go as one scatter dispatch.
    scatter: bool,
    /// The subgroup clock of `VK_KHR_shader_clock` is on.
    pub(crate) clock: bool,
    /// `VK_KHR_pipeline_executable_properties`, where the driver has it:
    /// pipelines capture their statistics.
    pub(crate) exec_props: Option<ash::khr::pipeline_executable_properties::Device>,
    staging_chunk: u64,
    /// [`Request::host_writes`].
    host_writes: bool,
    /// The staging buffer kept between copies.
    staging: Option<Buffer>,
    /// The second staging buffer of chunked uploads, kept.
    spare: Option<Buffer>,
    /// Copies recorded at the start of the next submission.
    deferred: Option<Deferred>,
    lost: Option<String>,
    fail_next: bool,
    /// The queue family (the presenter checks its surface support).
    pub(crate) family: u32,
    /// Opened to present.
    pub(crate) present: bool,
}

impl Device {
    /// Opens the device `want` names on `vk` (Vulkan 1.2 with
    /// `scalarBlockLayout`; `shaderFloat64` where the device has it).
    pub(crate) fn open(vk: Vulkan, want: &Request) -> Result<Self, VkError> {
        let present = want.present;
        let info = vk.select(want.device)?.clone();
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
        // From here on, `Device`'s Drop (and `Shared`'s) cleans up whatever
        // was made.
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
        let scatter = joined && want.scatter.unwrap_or(info.kind != DeviceKind::Cpu);
        let mut dev = Self {
            clock,
            exec_props,
            shared: Shared::new(device, allocator, vk),
            queue,
            pool: vk::CommandPool::null(),
            cmd: vk::CommandBuffer::null(),
            fence: vk::Fence::null(),
            queries: None,
            info,
            float64: have_f64,
            joined,
            scatter,
            staging_chunk: want.staging_chunk.max(4),
            host_writes: want.host_writes,
            staging: None,
            spare: None,
            deferred: None,
            lost: None,
            fail_next: false,
            family,
            present,
        };
        dev.init_objects(family, fprops.timestamp_valid_bits > 0)?;
        Ok(dev)
    }

    fn init_objects(&mut self, family: u32, timestamps: bool) -> Result<(), VkError> {
        let d = &self.shared.device;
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
        }
        Ok(())
    }

    /// The device in use.
    pub(crate) fn info(&self) -> &DeviceInfo {
        &self.info
    }

    /// The instance the device was made from (the presenter's surfaces).
    pub(crate) fn vulkan(&self) -> &Vulkan {
        &self.shared.vk
    }

    /// The logical device's functions.
    pub(crate) fn device(&self) -> &ash::Device {
        &self.shared.device
    }

    /// The handle objects that free themselves keep.
    pub(crate) fn shared(&self) -> &Arc<Shared> {
        &self.shared
    }

    /// Test hook: the next submission fails as a lost device would, and
    /// this device becomes unusable.
    pub(crate) fn inject_failure(&mut self) {
        self.fail_next = true;
    }

    /// Whether the device was lost (then every call fails).
    pub(crate) fn is_lost(&self) -> bool {
        self.lost.is_some()
    }

    /// Waits until the device is idle (before objects are dropped).
    pub(crate) fn wait_idle(&self) {
        // SAFETY: a live device; a lost one answers with an error, which
        // changes nothing here.
        let _ = unsafe { self.shared.device.device_wait_idle() };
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
        // SHADER_DEVICE_ADDRESS (`Device::buffer` where `joined`).
        unsafe {
            self.shared
                .device
                .get_buffer_device_address(&vk::BufferDeviceAddressInfo::default().buffer(raw))
        }
    }

    /// Creates a buffer of `size` bytes.
    pub(crate) fn buffer(
        &mut self,
        name: &str,
        size: u64,
        usage: vk::BufferUsageFlags,
        memory: Memory,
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
            self.shared.device.create_buffer(
                &vk::BufferCreateInfo::default()
                    .size(size)
                    .usage(usage)
                    .sharing_mode(vk::SharingMode::EXCLUSIVE),
                None,
            )
        })?;
        // SAFETY: `raw` is a live buffer of this device.
        let mut requirements = unsafe { self.shared.device.get_buffer_memory_requirements(raw) };
        if self.joined {
            // The joined walk reads records through buffer addresses with
            // the alignment their strides keep from a 16-byte start
            // (common.glsl's TRI_ALIGN).
            requirements.alignment = requirements.alignment.max(JOINED_ALIGN);
        }
        let alloc = super::buffer::lock(&self.shared.allocator).allocate(&AllocationCreateDesc {
            name,
            requirements,
            location: memory.location(),
            linear: true,
            allocation_scheme: AllocationScheme::GpuAllocatorManaged,
        });
        let alloc = match alloc {
            Ok(a) => a,
            Err(e) => {
                // SAFETY: unbound and unused.
                unsafe { self.shared.device.destroy_buffer(raw, None) };
                return Err(VkError::Memory(format!("{name} ({size} bytes): {e}")));
            }
        };
        // SAFETY: the allocation satisfies the requirements of `raw`.
        let bound = call("vkBindBufferMemory", unsafe {
            self.shared
                .device
                .bind_buffer_memory(raw, alloc.memory(), alloc.offset())
        });
        let b = Buffer {
            raw,
            alloc: Some(alloc),
            size,
            shared: self.shared.clone(),
        };
        // A failure drops (frees) it.
        bound.map(|()| b)
    }

    /// Writes `bytes` into the start of a host-visible buffer.
    pub(crate) fn write(&mut self, b: &mut Buffer, bytes: &[u8]) -> Result<(), VkError> {
        write_parallel(b, bytes)
    }

    /// A device-local storage buffer filled with `bytes`: through a
    /// staging buffer (device-local memory need not be host-visible on a
    /// GPU), or where its memory is host-visible and coherent (a CPU
    /// device, an integrated GPU) and [`Request::host_writes`] allows it,
    /// written in place (the submission that first reads it makes the
    /// host's writes visible to the device).
    pub(crate) fn upload(&mut self, name: &str, bytes: &[u8]) -> Result<Buffer, VkError> {
        self.upload_capacity(name, bytes, bytes.len() as u64)
    }

    /// [`Device::upload`] into a buffer of at least `capacity` bytes (room to
    /// grow in place: incremental updates).
    pub(crate) fn upload_capacity(
        &mut self,
        name: &str,
        bytes: &[u8],
        capacity: u64,
    ) -> Result<Buffer, VkError> {
        let mut dst = self.buffer(
            name,
            capacity.max(bytes.len() as u64),
            LIVE_USAGE,
            Memory::GpuOnly,
        )?;
        if self.host_writes && dst.host_coherent() {
            return write_parallel(&mut dst, bytes).map(|()| dst);
        }
        self.copy_through_staging(bytes, dst.raw).map(|()| dst)
    }

    /// Copies `bytes` to the start of device buffer `dst` through the kept
    /// staging buffer, [`Settings::staging_chunk`] bytes a submission. A
    /// host-visible buffer of a scene buffer's size, made for each upload,
    /// cost its allocation and a fault per page written: most of a 400 MB
    /// scene's upload. With more than one chunk a second staging buffer
    /// takes turns with the first: the host writes the next chunk (on
    /// several threads) while the device copies the last one.
    fn copy_through_staging(&mut self, bytes: &[u8], dst: vk::Buffer) -> Result<(), VkError> {
        self.flush()?;
        let chunk_bytes = self.staging_chunk as usize;
        let chunks: Vec<&[u8]> = bytes.chunks(chunk_bytes).collect();
        let Some((first, rest)) = chunks.split_first() else {
            return Ok(());
        };
        let mut cur = self.staging_for(first)?;
        let mut spare = match (rest.first(), self.spare.take()) {
            (None, kept) => {
                self.spare = kept;
                None
            }
            (Some(c), Some(b)) if b.size >= c.len() as u64 => Some(b),
            (Some(c), _) => Some(self.staging_for_size(c.len() as u64)?),
        };
        let mut at = 0u64;
        let mut res = Ok(());
        for (k, chunk) in chunks.iter().enumerate() {
            let (src, size) = (cur.raw, chunk.len() as u64);
            let next = chunks.get(k + 1).copied();
            let mut wrote = Ok(());
            res = self.submit_then(
                |d, cmd| {
                    let region = [vk::BufferCopy::default().dst_offset(at).size(size)];
                    // SAFETY: both buffers are live and large enough.
                    unsafe { d.cmd_copy_buffer(cmd, src, dst, &region) };
                },
                &mut || {
                    if let (Some(n), Some(b)) = (next, spare.as_mut()) {
                        wrote = write_parallel(b, n);
                    }
                },
            );
            res = res.and(wrote);
            if res.is_err() {
                break;
            }
            at += size;
            // The copy is done (every submission is waited for): the
            // buffer just copied from takes the next turn's writes.
            if let Some(b) = spare.take() {
                spare = Some(std::mem::replace(&mut cur, b));
            }
        }
        // Both kept as copy_deferred's is: up to KEPT_STAGING (a whole
        // upload of a replay's live scene, some hundreds a job, made and
        // freed a second buffer each time).
        if cur.size <= KEPT_STAGING {
            self.staging = Some(cur);
        }
        if let Some(b) = spare.filter(|b| b.size <= KEPT_STAGING) {
            self.spare = Some(b);
        }
        res
    }

    /// A new host-visible transfer source of at least `need` bytes (the
    /// second of [`Device::copy_through_staging`]'s two, which take turns:
    /// either may become the kept staging buffer, so both are made alike).
    fn staging_for_size(&mut self, need: u64) -> Result<Buffer, VkError> {
        self.buffer(
            "staging",
            need.max(1),
            vk::BufferUsageFlags::TRANSFER_SRC | vk::BufferUsageFlags::STORAGE_BUFFER,
            Memory::Upload,
        )
    }

    /// Copies pieces of `bytes` into device buffers in one submission:
    /// `(destination, offset in bytes, offset in the destination, size)`.
    pub(crate) fn copy_into(
        &mut self,
        bytes: &[u8],
        copies: &[(vk::Buffer, u64, u64, u64)],
    ) -> Result<(), VkError> {
        self.copy_deferred(bytes, copies, None)?;
        self.flush()
    }

    /// [`Device::copy_into`] recorded at the start of the next submission
    /// (a live update then costs no submission of its own: the next frame
    /// copies it first). Copies deferred before are submitted first. With
    /// `scatter` (where [`Device::scatters`]) many regions go as one
    /// dispatch of it.
    pub(crate) fn copy_deferred(
        &mut self,
        bytes: &[u8],
        copies: &[(vk::Buffer, u64, u64, u64)],
        scatter: Option<Scatter>,
    ) -> Result<(), VkError> {
        if copies.is_empty() {
            return Ok(());
        }
        self.flush()?;
        // One dispatch scattering the packed bytes where buffer addresses
        // allow it (the region table after the bytes, 16-byte aligned).
        let regions = match scatter {
            Some(p) if self.scatters() && copies.len() >= SCATTER_MIN_COPIES => {
                scatter_regions(copies, |b| self.raw_address(b)).map(|r| (r, p))
            }
            _ => None,
        };
        if let Some((regions, pipeline)) = regions {
            // The bytes, then the table: written into the staging buffer
            // apart (a copy of an update's megabytes joined to its table
            // cost a fresh allocation's faults each frame).
            let table_at = bytes.len().next_multiple_of(16);
            let table: &[u8] = bytemuck::cast_slice(&regions);
            let mut staging = self.staging_of((table_at + table.len()) as u64)?;
            write_parallel_at(&mut staging, 0, bytes)?;
            write_parallel_at(&mut staging, table_at, table)?;
            let table_at = table_at as u64;
            let src = self.address(&staging);
            let table = src + table_at;
            let push = ScatterPush {
                src: [src as u32, (src >> 32) as u32],
                regions: [table as u32, (table >> 32) as u32],
                first: 0,
            };
            self.deferred = Some(Deferred {
                staging,
                groups: Vec::new(),
                scatter: Some((push, regions.len() as u32, pipeline)),
            });
            self.shared.begin_deferral();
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
        self.deferred = Some(Deferred {
            staging,
            groups,
            scatter: None,
        });
        self.shared.begin_deferral();
        Ok(())
    }

    /// Whether deferred copies of many regions go in one scatter dispatch
    /// (buffer addresses, and [`Request::scatter`], on by default beside a
    /// GPU) rather than a copy region each.
    pub(crate) fn scatters(&self) -> bool {
        self.scatter
    }

    /// Submits the deferred copies, if any, now.
    pub(crate) fn flush(&mut self) -> Result<(), VkError> {
        if self.deferred.is_none() {
            return Ok(());
        }
        self.submit(|_, _| {})
    }

    /// A host-visible transfer source holding `bytes`: the kept staging
    /// buffer when it is large enough (an update a frame must not pay for a
    /// fresh host allocation each time), else a new one, sized to a power
    /// of two when it may be kept.
    fn staging_for(&mut self, bytes: &[u8]) -> Result<Buffer, VkError> {
        let mut b = self.staging_of(bytes.len() as u64)?;
        self.write(&mut b, bytes).map(|()| b)
    }

    /// [`Device::staging_for`]'s buffer of at least `need` bytes, unwritten.
    fn staging_of(&mut self, need: u64) -> Result<Buffer, VkError> {
        let need = need.max(1);
        let b = match self.staging.take() {
            Some(b) if b.size >= need => b,
            old => {
                drop(old);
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
                    Memory::Upload,
                )?
            }
        };
        Ok(b)
    }

    /// Records the commands of `record` into the command buffer, submits
    /// them and waits. A failure marks the device lost.
    pub(crate) fn submit(
        &mut self,
        record: impl FnOnce(&ash::Device, vk::CommandBuffer),
    ) -> Result<(), VkError> {
        self.submit_then(record, &mut || {})
    }

    /// [`Device::submit`] running `between` on the host after the submission,
    /// while the device works, before the wait.
    pub(crate) fn submit_then(
        &mut self,
        record: impl FnOnce(&ash::Device, vk::CommandBuffer),
        between: &mut dyn FnMut(),
    ) -> Result<(), VkError> {
        self.check()?;
        let deferred = self.deferred.take();
        let d = &self.shared.device;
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
                    if let Some((push, n, (layout, pipeline))) = df.scatter {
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
            drop(deferred);
            self.shared.end_deferral();
            res?;
            let m = "injected failure (inject_failure)".to_string();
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
            if df.staging.size <= KEPT_STAGING && res.is_ok() && self.staging.is_none() {
                self.staging = Some(df.staging);
            }
        }
        // The copies are done (or the device is lost): what was dropped
        // meanwhile is freed.
        self.shared.end_deferral();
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
            self.shared
                .device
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
}

impl Drop for Device {
    fn drop(&mut self) {
        self.wait_idle();
        self.staging = None;
        self.deferred = None;
        self.shared.end_deferral();
        let d = &self.shared.device;
        // SAFETY: the device is idle; its command objects and queries are
        // destroyed here, the device itself with the last `Shared`.
        unsafe {
            if let Some(q) = self.queries {
                d.destroy_query_pool(q, None);
            }
            d.destroy_fence(self.fence, None);
            d.destroy_command_pool(self.pool, None);
        }
    }
}
