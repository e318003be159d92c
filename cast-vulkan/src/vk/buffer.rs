//! Buffers with their memory, named by intent ([`Memory`]), and the
//! device handle they share: a buffer frees itself when dropped.
//!
//! Contract: a dropped buffer is destroyed at once unless copies recorded
//! for the next submission may still write it (`Shared::begin_deferral`);
//! then it waits for that submission. Every submission is waited for, so
//! no other pending work can use a dropped buffer.

use super::instance::Vulkan;
use ash::vk;
use gpu_allocator::vulkan::{Allocation, Allocator};
use gpu_allocator::MemoryLocation;
use std::mem::ManuallyDrop;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex};

/// Where a buffer's memory lives, named by what it is for.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub(crate) enum Memory {
    /// Device-local; the host neither maps nor reads it.
    GpuOnly,
    /// Host-visible, written by the host, read by the device (staging,
    /// parameters).
    Upload,
    /// Host-visible, written by the device, read by the host.
    Readback,
}

impl Memory {
    pub(crate) fn location(self) -> MemoryLocation {
        match self {
            Memory::GpuOnly => MemoryLocation::GpuOnly,
            Memory::Upload => MemoryLocation::CpuToGpu,
            Memory::Readback => MemoryLocation::GpuToCpu,
        }
    }
}

/// The logical device, its allocator and the instance, shared by the
/// device's owner and every object that frees itself. The last holder
/// destroys the allocator, the device and the instance, in that order.
pub(crate) struct Shared {
    pub(crate) device: ash::Device,
    pub(crate) allocator: ManuallyDrop<Mutex<Allocator>>,
    /// Frees wait for the next submission while this is set.
    deferring: AtomicBool,
    /// Buffers dropped while `deferring`, freed after the submission.
    graveyard: Mutex<Vec<(vk::Buffer, Allocation)>>,
    /// Dropped after the device (field order).
    pub(crate) vk: Vulkan,
}

impl Shared {
    pub(crate) fn new(device: ash::Device, allocator: Allocator, vk: Vulkan) -> Arc<Self> {
        Arc::new(Self {
            device,
            allocator: ManuallyDrop::new(Mutex::new(allocator)),
            deferring: AtomicBool::new(false),
            graveyard: Mutex::new(Vec::new()),
            vk,
        })
    }

    /// From now on, dropped buffers wait for [`Shared::end_deferral`].
    pub(crate) fn begin_deferral(&self) {
        self.deferring.store(true, Ordering::SeqCst);
    }

    /// Ends a deferral: frees the buffers dropped meanwhile (the work that
    /// could use them completed or failed) and frees at once again.
    pub(crate) fn end_deferral(&self) {
        self.deferring.store(false, Ordering::SeqCst);
        self.free_deferred();
    }

    /// Frees the buffers dropped while frees were deferred.
    fn free_deferred(&self) {
        let dead = std::mem::take(&mut *lock(&self.graveyard));
        for (raw, a) in dead {
            self.free_now(raw, a);
        }
    }

    fn free(&self, raw: vk::Buffer, a: Allocation) {
        if self.deferring.load(Ordering::SeqCst) {
            lock(&self.graveyard).push((raw, a));
        } else {
            self.free_now(raw, a);
        }
    }

    fn free_now(&self, raw: vk::Buffer, a: Allocation) {
        // A failure to free leaks the allocation; nothing else to do.
        let _ = lock(&self.allocator).free(a);
        // SAFETY: no pending work uses it (the module's contract).
        unsafe { self.device.destroy_buffer(raw, None) };
    }
}

/// A poisoned lock (a panic while allocating) still guards valid state.
pub(crate) fn lock<T>(m: &Mutex<T>) -> std::sync::MutexGuard<'_, T> {
    m.lock().unwrap_or_else(|e| e.into_inner())
}

impl Drop for Shared {
    fn drop(&mut self) {
        self.free_deferred();
        // SAFETY: the last holder: no object of the device is left; the
        // allocator goes before the device, the instance after it.
        unsafe {
            ManuallyDrop::drop(&mut self.allocator);
            self.device.destroy_device(None);
        }
    }
}

/// A buffer and its memory; freed when dropped.
pub(crate) struct Buffer {
    pub(crate) raw: vk::Buffer,
    pub(super) alloc: Option<Allocation>,
    /// Size in bytes (at least 16: Vulkan has no empty buffers).
    pub(crate) size: u64,
    pub(super) shared: Arc<Shared>,
}

impl Buffer {
    /// The mapped bytes of a host-visible buffer.
    pub(crate) fn mapped(&self) -> Option<&[u8]> {
        self.alloc
            .as_ref()
            .and_then(|a| a.mapped_slice())
            .map(|s| &s[..self.size as usize])
    }

    /// Whether its memory is mapped and coherent: host writes need no
    /// flush.
    pub(crate) fn host_coherent(&self) -> bool {
        self.alloc.as_ref().is_some_and(|a| {
            a.mapped_ptr().is_some()
                && a.memory_properties()
                    .contains(vk::MemoryPropertyFlags::HOST_COHERENT)
        })
    }

    /// The mapped bytes of a host-visible buffer, to write.
    pub(crate) fn mapped_mut(&mut self) -> Option<&mut [u8]> {
        let n = self.size as usize;
        self.alloc
            .as_mut()
            .and_then(|a| a.mapped_slice_mut())
            .map(|s| &mut s[..n])
    }
}

impl Drop for Buffer {
    fn drop(&mut self) {
        if let Some(a) = self.alloc.take() {
            self.shared.free(self.raw, a);
        }
    }
}
