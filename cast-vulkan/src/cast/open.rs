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
                host_writes: settings.host_writes,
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

    /// Starts building the pipelines the first frame of caster `name` in
    /// `mode` over an in-core scene of `per_volume` triangles a volume
    /// ([`grid::Scene::triangles_per_volume`]: the adaptive f32 pass's
    /// triangle test depends on it, [`crate::TriangleTest::Auto`]) takes (kept on the device:
    /// `on_device`, as [`Gpu::cast_on_device`]; else as [`Gpu::cast`]): a
    /// program that opens the device while it builds the scene calls it
    /// there, so that the driver's compilation (tens to hundreds of
    /// milliseconds on a cold shader cache) leaves the first frame. It
    /// returns at once: the pipelines are built one after another on a
    /// thread of their own while the device does other work (uploads),
    /// and a pass waits only for its own pipeline. They are, in this
    /// order, the first pass's, the collection's where kept on the device,
    /// the recast's in f64 where adaptive and the first pass's large
    /// per-ray buffers' twin (a deep ray overflows). A precision the
    /// device lacks is skipped (the frame reports it). Returns how many
    /// pipelines it started building.
    pub fn warm(
        &mut self,
        name: &str,
        mode: impl Into<PrecisionMode>,
        on_device: bool,
        per_volume: u32,
    ) -> Result<usize, VkError> {
        let mode = mode.into();
        self.dev.check()?;
        let info = *find(name).ok_or_else(|| VkError::UnknownCaster(name.into()))?;
        if name == "vk-selftest"
            || (mode == PrecisionMode::Adaptive && !info.adaptive)
            || (mode.needs().contains(&Precision::F64) && !self.dev.float64)
        {
            return Ok(0);
        }
        // One in-core part, f32 resolving the grid: the common scene.
        let one = SceneSummary {
            parts: 1,
            share: false,
            live: false,
            shape: [0; 7],
            f32_resolves: true,
        };
        let mut scenes = [None, None];
        for &p in mode.needs() {
            scenes[p.slot()] = Some(one);
        }
        let plan = crate::plan::frame(&FrameInput {
            caster: info,
            mode,
            subset: false,
            scenes,
            device_joins: self.dev.joined,
            settings_joined: self.settings.joined,
            adaptive_mode: self.settings.adaptive,
        });
        // In the order a frame wants them.
        let mut keys =
            vec![self.key_over(&plan.caster, plan.caster.variant, plan.first, per_volume)];
        if on_device {
            keys.push(self.collector_key());
        }
        if plan.adaptive {
            // Uncertain rays: a menger-like scene always has some.
            keys.push(self.key_over(
                &plan.caster,
                plan.caster.list_variant(),
                Precision::F64,
                per_volume,
            ));
        }
        if let Some(big) = plan.caster.big {
            // Deep rays (a pocket's many walls) overflow the per-ray
            // buffers.
            keys.push(self.key_over(&plan.caster, big, plan.first, per_volume));
        }
        let before = self.pipes.built();
        self.pipes.prefetch(&self.dev, &keys)?;
        Ok(self.pipes.built() - before)
    }

    /// The pipeline of `variant` of `info` in `precision` with the
    /// settings' triangle test over the uploaded scene and the work-group
    /// size.
    pub(super) fn key_of(
        &self,
        info: &CasterInfo,
        variant: Variant,
        precision: Precision,
    ) -> PipelineKey {
        self.key_over(info, variant, precision, self.per_volume())
    }

    /// [`Self::key_of`] over a scene of `per_volume` triangles a volume.
    fn key_over(
        &self,
        info: &CasterInfo,
        variant: Variant,
        precision: Precision,
        per_volume: u32,
    ) -> PipelineKey {
        PipelineKey {
            variant: self.with_test(info, variant, precision, per_volume),
            precision,
            workgroup: self.settings.workgroup,
        }
    }

    /// The pipelines built so far or being built (the casters' passes
    /// and collections).
    pub fn pipelines_built(&self) -> usize {
        self.pipes.built()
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
