//! The casters' pipelines: the descriptor set layout of the bindings
//! (`abi::layout::BINDINGS`), the sets, one compute pipeline per
//! (variant, precision, work-group size) built on first use, the live
//! updates' scatter, sources reloaded from disk, and the driver's
//! statistics of a pipeline. Above the device: it names variants.

use crate::abi::layout::{DesignPush, ScatterPush, BINDINGS, DESIGN_BINDINGS};
use crate::abi::{Program, Variant};
use crate::vk::buffer::Shared;
use crate::vk::commands::{compute_pipeline, one_set, storage_set_layout};
use crate::vk::{call, Device, Scatter};
use crate::VkError;
use ash::vk;
use grid::Precision;
use std::collections::HashMap;
use std::sync::Arc;

/// The definitions variant `v` is compiled with in `precision`.
fn defines(v: &Variant, precision: Precision) -> Vec<&'static str> {
    let mut d = v.defines();
    if precision == Precision::F64 {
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
    pub(crate) precision: Precision,
    pub(crate) workgroup: [u32; 2],
}

/// A pipeline a building thread ([`Pipelines::prefetch`]) makes: empty
/// until it is made (or failed).
#[derive(Default)]
struct Building {
    made: std::sync::Mutex<Option<Result<vk::Pipeline, VkError>>>,
    ready: std::sync::Condvar,
}

impl Building {
    fn put(&self, r: Result<vk::Pipeline, VkError>) {
        *self.made.lock().unwrap_or_else(|e| e.into_inner()) = Some(r);
        self.ready.notify_all();
    }

    /// Waits for the pipeline.
    fn take(&self) -> Result<vk::Pipeline, VkError> {
        let mut m = self.made.lock().unwrap_or_else(|e| e.into_inner());
        loop {
            if let Some(r) = m.take() {
                return r;
            }
            m = self.ready.wait(m).unwrap_or_else(|e| e.into_inner());
        }
    }
}

/// The design query's objects (`Pipelines::design`).
#[derive(Clone, Copy, Default)]
pub(crate) struct DesignPipeline {
    pub(crate) set_layout: vk::DescriptorSetLayout,
    pub(crate) layout: vk::PipelineLayout,
    pub(crate) pool: vk::DescriptorPool,
    pub(crate) set: vk::DescriptorSet,
    pub(crate) pipeline: vk::Pipeline,
}

impl DesignPipeline {
    /// Destroys what was made (null handles are ignored).
    ///
    /// # Safety
    /// The objects belong to `d` and nothing pending uses them.
    unsafe fn destroy(&self, d: &ash::Device) {
        // SAFETY: the caller's idle objects of `d`.
        unsafe {
            d.destroy_pipeline(self.pipeline, None);
            d.destroy_descriptor_pool(self.pool, None);
            d.destroy_pipeline_layout(self.layout, None);
            d.destroy_descriptor_set_layout(self.set_layout, None);
        }
    }
}

/// The pipelines of one device; destroyed when dropped.
pub(crate) struct Pipelines {
    shared: Arc<Shared>,
    pub(crate) set_layout: vk::DescriptorSetLayout,
    pub(crate) pipeline_layout: vk::PipelineLayout,
    desc_pool: vk::DescriptorPool,
    /// The set every single-scene dispatch binds.
    pub(crate) set: vk::DescriptorSet,
    /// Sets of the out-of-core walk on the device, one per part (a
    /// submission binds each part's scene in turn), and their pool.
    walk_pool: vk::DescriptorPool,
    walk_sets: Vec<vk::DescriptorSet>,
    pipelines: HashMap<PipelineKey, vk::Pipeline>,
    /// Pipelines being built on a thread of their own ([`Self::prefetch`]),
    /// taken into `pipelines` when first used.
    pending: HashMap<PipelineKey, Arc<Building>>,
    /// The threads building them.
    builders: Vec<std::thread::JoinHandle<()>>,
    /// The live updates' scatter (`scatter.comp`): its layout (push
    /// constants only) and pipeline, made on first use.
    scatter: Option<Scatter>,
    /// The design query (`design.comp`), made on first use.
    design: Option<DesignPipeline>,
    /// Sources reloaded from disk, by root file (`Gpu::reload`).
    reloaded: HashMap<String, String>,
    /// Pipelines capture their statistics (the device reports them).
    capture: bool,
}

impl Pipelines {
    /// The layouts and the set of `dev`; pipelines come on first use.
    pub(crate) fn new(dev: &Device) -> Result<Self, VkError> {
        let mut p = Self {
            shared: dev.shared().clone(),
            set_layout: vk::DescriptorSetLayout::null(),
            pipeline_layout: vk::PipelineLayout::null(),
            desc_pool: vk::DescriptorPool::null(),
            set: vk::DescriptorSet::null(),
            walk_pool: vk::DescriptorPool::null(),
            walk_sets: Vec::new(),
            pipelines: HashMap::new(),
            pending: HashMap::new(),
            builders: Vec::new(),
            scatter: None,
            design: None,
            reloaded: HashMap::new(),
            capture: dev.exec_props.is_some(),
        };
        let d = &p.shared.device;
        // SAFETY (whole block): plain object creation on a live device with
        // create infos that outlive each call; Drop frees what a failure
        // leaves.
        unsafe {
            p.set_layout = storage_set_layout(d, BINDINGS, vk::ShaderStageFlags::COMPUTE)?;
            let layouts = [p.set_layout];
            p.pipeline_layout = call(
                "vkCreatePipelineLayout",
                d.create_pipeline_layout(
                    &vk::PipelineLayoutCreateInfo::default().set_layouts(&layouts),
                    None,
                ),
            )?;
            let d = p.shared.device.clone();
            one_set(&d, p.set_layout, BINDINGS, &mut p.desc_pool, &mut p.set)?;
        }
        Ok(p)
    }

    /// At least `count` descriptor sets of the pipelines' layout besides
    /// [`Self::set`] (none in use: every submission is waited for); the
    /// pool grows by doubling.
    pub(crate) fn walk_sets(&mut self, count: usize) -> Result<&[vk::DescriptorSet], VkError> {
        if self.walk_sets.len() < count {
            let want = count.next_power_of_two().max(4);
            let d = &self.shared.device;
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

    /// Makes the scatter's layout and pipeline if they are not made yet.
    pub(crate) fn scatter(&mut self) -> Result<Scatter, VkError> {
        if let Some(s) = self.scatter {
            return Ok(s);
        }
        let v = crate::shaders::compiled(&Variant::of(Program::Scatter), Precision::F32)
            .ok_or_else(|| VkError::Shader("no variant scatter".into()))?;
        let words = crate::shaders::words(v.spirv)?;
        let d = &self.shared.device;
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
                    Ok((layout, p))
                }
                Err(e) => {
                    d.destroy_pipeline_layout(layout, None);
                    Err(e)
                }
            }
        }
    }

    /// Makes the design query's set layout, set and pipeline if they are
    /// not made yet.
    pub(crate) fn design(&mut self) -> Result<DesignPipeline, VkError> {
        if let Some(p) = self.design {
            return Ok(p);
        }
        let v = crate::shaders::compiled(&Variant::of(Program::Design), Precision::F64)
            .ok_or_else(|| VkError::Shader("no variant design".into()))?;
        let words = crate::shaders::words(v.spirv)?;
        let d = self.shared.device.clone();
        let mut p = DesignPipeline::default();
        let range = [vk::PushConstantRange::default()
            .stage_flags(vk::ShaderStageFlags::COMPUTE)
            .size(std::mem::size_of::<DesignPush>() as u32)];
        // SAFETY (whole block): valid SPIR-V from glslang; create infos
        // outlive the calls; what a failure leaves is destroyed here.
        let made = unsafe {
            (|| {
                p.set_layout =
                    storage_set_layout(&d, DESIGN_BINDINGS, vk::ShaderStageFlags::COMPUTE)?;
                let layouts = [p.set_layout];
                p.layout = call(
                    "vkCreatePipelineLayout",
                    d.create_pipeline_layout(
                        &vk::PipelineLayoutCreateInfo::default()
                            .set_layouts(&layouts)
                            .push_constant_ranges(&range),
                        None,
                    ),
                )?;
                one_set(&d, p.set_layout, DESIGN_BINDINGS, &mut p.pool, &mut p.set)?;
                let module = call(
                    "vkCreateShaderModule",
                    d.create_shader_module(
                        &vk::ShaderModuleCreateInfo::default().code(&words),
                        None,
                    ),
                )?;
                p.pipeline = compute_pipeline(&d, module, p.layout)?;
                Ok::<_, VkError>(())
            })()
        };
        match made {
            Ok(()) => {
                self.design = Some(p);
                Ok(p)
            }
            Err(e) => {
                // SAFETY: nothing uses the objects made so far.
                unsafe { p.destroy(&d) };
                Err(e)
            }
        }
    }

    /// Replaces the sources of every variant with root `root` by the
    /// flattened files of `dir` (development: edit, `reload`, cast). The
    /// pipelines are rebuilt on next use.
    pub(crate) fn reload(&mut self, dir: &std::path::Path) -> Result<usize, VkError> {
        let mut roots: Vec<&str> = crate::shaders::variants().iter().map(|v| v.root).collect();
        roots.sort_unstable();
        roots.dedup();
        let mut fresh = HashMap::new();
        for root in roots {
            let text = crate::shaders::flatten_from_disk(dir, root)?;
            fresh.insert(root.to_string(), text);
        }
        self.settle()?;
        // Compile everything first: a broken edit leaves the old pipelines.
        let mut compiled = HashMap::new();
        for key in self.pipelines.keys() {
            let v = key.variant;
            compiled.insert(
                *key,
                crate::shaders::compile(&fresh[v.root()], &defines(&v, key.precision))?,
            );
        }
        self.reloaded = fresh;
        let old: Vec<_> = self.pipelines.drain().collect();
        for (_, p) in old {
            // SAFETY: no submission is in flight.
            unsafe { self.shared.device.destroy_pipeline(p, None) };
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
        dev: &Device,
        key: PipelineKey,
    ) -> Result<Vec<(String, String)>, VkError> {
        let pipeline = self.pipeline(dev, key)?;
        let ext = dev.exec_props.as_ref().ok_or_else(|| {
            VkError::Setting(format!(
                "{} does not report pipeline statistics (no VK_KHR_pipeline_executable_properties)",
                dev.info().name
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

    /// The pipelines built so far or being built (the casters', not the
    /// scatter's or the design query's).
    pub(crate) fn built(&self) -> usize {
        self.pipelines.len() + self.pending.len()
    }

    /// The pipeline for `key`, built on first use (or taken from its
    /// building [`Self::prefetch`] started).
    pub(crate) fn pipeline(
        &mut self,
        dev: &Device,
        key: PipelineKey,
    ) -> Result<vk::Pipeline, VkError> {
        dev.check()?;
        if let Some(p) = self.pipelines.get(&key) {
            return Ok(*p);
        }
        let p = match self.pending.remove(&key) {
            Some(b) => b.take()?,
            None => {
                let words = self.words_of(&key)?;
                self.make_pipeline(&words, key.workgroup)?
            }
        };
        self.pipelines.insert(key, p);
        Ok(p)
    }

    /// Starts building the pipelines for `keys` not built yet, one after
    /// another in that order on a thread of their own (one thread: the
    /// first is ready soonest, and a machine of few cores keeps one for
    /// the caller), and returns: the device is free for other work
    /// (uploads, frames) meanwhile, and [`Self::pipeline`] waits for a
    /// building only when that pipeline is wanted. Vulkan allows
    /// pipelines to be created concurrently with other work on a device
    /// (no pipeline cache is shared).
    pub(crate) fn prefetch(&mut self, dev: &Device, keys: &[PipelineKey]) -> Result<(), VkError> {
        dev.check()?;
        let mut work = Vec::new();
        let mut batch = Vec::new();
        for k in keys {
            if self.pipelines.contains_key(k) || self.pending.contains_key(k) {
                continue;
            }
            let b = Arc::new(Building::default());
            work.push((self.words_of(k)?, k.workgroup, b.clone()));
            self.pending.insert(*k, b);
            batch.push(*k);
        }
        if work.is_empty() {
            return Ok(());
        }
        let (d, layout, capture) = (
            self.shared.device.clone(),
            self.pipeline_layout,
            self.capture,
        );
        let builder = std::thread::Builder::new()
            .name("pipelines".into())
            .spawn(move || {
                for (words, wg, b) in work {
                    let made = std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| {
                        make_pipeline(&d, layout, capture, &words, wg)
                    }));
                    b.put(made.unwrap_or_else(|_| {
                        Err(VkError::Shader("building a pipeline panicked".into()))
                    }));
                }
            });
        match builder {
            Ok(h) => {
                self.builders.push(h);
                Ok(())
            }
            Err(e) => {
                // Nothing builds them: built on use instead.
                for k in batch {
                    self.pending.remove(&k);
                }
                Err(VkError::Shader(format!("a thread to build pipelines: {e}")))
            }
        }
    }

    /// Waits for every building [`Self::prefetch`] started; the first
    /// failure is returned (the others' pipelines are kept).
    fn settle(&mut self) -> Result<(), VkError> {
        let mut first_err = None;
        for (k, b) in std::mem::take(&mut self.pending) {
            match b.take() {
                Ok(p) => {
                    self.pipelines.insert(k, p);
                }
                Err(e) => {
                    first_err.get_or_insert(e);
                }
            }
        }
        for h in self.builders.drain(..) {
            let _ = h.join();
        }
        first_err.map_or(Ok(()), Err)
    }

    /// The SPIR-V of `key`: a compiled variant spares run-time
    /// compilation; one that is not built (an instrumented build with
    /// Möller–Trumbore) or reloaded sources are compiled here.
    fn words_of(&self, key: &PipelineKey) -> Result<Vec<u32>, VkError> {
        let v = key.variant;
        match (
            self.reloaded.get(v.root()),
            crate::shaders::compiled(&v, key.precision),
        ) {
            (None, Some(c)) => crate::shaders::words(c.spirv),
            (src, _) => {
                let text = match src {
                    Some(t) => t.as_str(),
                    None => crate::shaders::embedded_source(v.root())
                        .ok_or_else(|| VkError::Shader(format!("no source {}", v.root())))?,
                };
                crate::shaders::compile(text, &defines(&v, key.precision))
            }
        }
    }

    fn make_pipeline(&self, words: &[u32], wg: [u32; 2]) -> Result<vk::Pipeline, VkError> {
        make_pipeline(
            &self.shared.device,
            self.pipeline_layout,
            self.capture,
            words,
            wg,
        )
    }
}

/// A compute pipeline of `words` with work-group size `wg` in `layout`
/// (`capture`: with its statistics).
fn make_pipeline(
    d: &ash::Device,
    layout: vk::PipelineLayout,
    capture: bool,
    words: &[u32],
    wg: [u32; 2],
) -> Result<vk::Pipeline, VkError> {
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
        let flags = if capture {
            vk::PipelineCreateFlags::CAPTURE_STATISTICS_KHR
        } else {
            vk::PipelineCreateFlags::empty()
        };
        let info = [vk::ComputePipelineCreateInfo::default()
            .flags(flags)
            .stage(stage)
            .layout(layout)];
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

impl Drop for Pipelines {
    fn drop(&mut self) {
        // Buildings still running finish before their layout goes.
        let _ = self.settle();
        let d = &self.shared.device;
        // SAFETY: the owner waited for the device; child objects first.
        unsafe {
            for (_, p) in self.pipelines.drain() {
                d.destroy_pipeline(p, None);
            }
            if let Some((layout, p)) = self.scatter.take() {
                d.destroy_pipeline(p, None);
                d.destroy_pipeline_layout(layout, None);
            }
            if let Some(p) = self.design.take() {
                p.destroy(d);
            }
            d.destroy_descriptor_pool(self.desc_pool, None);
            d.destroy_descriptor_pool(self.walk_pool, None);
            d.destroy_pipeline_layout(self.pipeline_layout, None);
            d.destroy_descriptor_set_layout(self.set_layout, None);
        }
    }
}
