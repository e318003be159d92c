//! Opening a [`Gpu`] (its device, pipelines and caster state) and what it
//! tells about itself.

use super::*;
use crate::vk::{call, Device, Request, Vulkan};
use crate::DeviceInfo;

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
        let dev = Device::open(
            vk,
            &Request {
                device: settings.device.as_deref(),
                present,
                staging_chunk: settings.staging_chunk,
                scatter: settings.scatter,
            },
        )?;
        let mut dev = dev;
        let pipes = Pipelines::new(&dev)?;
        Ok(Self {
            state: State::new(&mut dev)?,
            pipes,
            dev,
            settings: settings.clone(),
        })
    }

    /// Whether the instrumented build times its rays by the subgroup clock
    /// (`VK_KHR_shader_clock`; [`Gpu::cast_stats`]'s last counters).
    pub fn shader_clock(&self) -> bool {
        self.dev.clock
    }

    /// The device in use.
    pub fn info(&self) -> &DeviceInfo {
        self.dev.info()
    }

    /// The largest storage buffer the casters bind: the device's limit, or
    /// [`Settings::max_binding`] when that is lower.
    pub fn binding_limit(&self) -> u64 {
        let own = self.dev.info().max_storage_buffer_range;
        self.settings.max_binding.map_or(own, |m| m.min(own))
    }

    /// Whether f64 casters can run here.
    pub fn has_float64(&self) -> bool {
        self.dev.float64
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
        self.dev.vulkan().validation_messages()
    }

    /// Test hook: the next submission fails as a lost device would, and
    /// this driver becomes unusable (proves that the failure is reported
    /// and that a new driver works in the same process).
    pub fn inject_failure(&mut self) {
        self.dev.inject_failure();
    }

    /// Whether the device was lost (then every call fails).
    pub fn is_lost(&self) -> bool {
        self.dev.is_lost()
    }

    /// Replaces the sources of every variant with root `root` by the
    /// flattened files of `dir` (development: edit, `reload`, cast). The
    /// pipelines are rebuilt on next use.
    pub fn reload(&mut self, dir: &std::path::Path) -> Result<usize, VkError> {
        self.pipes.reload(dir)
    }
}
