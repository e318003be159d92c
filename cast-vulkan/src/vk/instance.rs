//! The loader, the instance and the physical devices.

use crate::VkError;
use ash::vk;
use std::ffi::CStr;
use std::fmt;
use std::path::Path;
use std::sync::{Arc, Mutex};

/// What kind of device it is.
#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord, Hash)]
pub enum DeviceKind {
    /// A discrete GPU (preferred).
    Discrete,
    /// A GPU sharing memory with the CPU.
    Integrated,
    /// A virtual GPU.
    Virtual,
    /// Anything else.
    Other,
    /// A CPU implementation such as lavapipe (last).
    Cpu,
}

/// The facts about a device the casters need.
#[derive(Clone, Debug, PartialEq)]
pub struct DeviceInfo {
    /// Position in [`Vulkan::devices`] (the selection order).
    pub index: usize,
    /// The driver's device name.
    pub name: String,
    /// Kind.
    pub kind: DeviceKind,
    /// Supported API version as `major.minor.patch`.
    pub api_version: (u32, u32, u32),
    /// Whether `shaderFloat64` is available (the f64 casters need it).
    pub float64: bool,
    /// Subgroup size.
    pub subgroup_size: u32,
    /// Subgroup ballots in compute shaders (the collection appends a
    /// subgroup's entries with one atomic).
    pub subgroup_ballot: bool,
    /// Largest storage buffer range in bytes.
    pub max_storage_buffer_range: u64,
    /// Nanoseconds per timestamp tick (0: no timestamps on compute queues).
    pub timestamp_period_ns: f32,
}

impl fmt::Display for DeviceInfo {
    /// One line: index, name, kind, API version, f64, subgroup size (and
    /// ballots) and the largest storage buffer.
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let (ma, mi, pa) = self.api_version;
        write!(
            f,
            "{}: {} ({:?}, Vulkan {ma}.{mi}.{pa}, f64 {}, subgroup {}{}, max storage buffer {} MiB)",
            self.index,
            self.name,
            self.kind,
            if self.float64 { "yes" } else { "no" },
            self.subgroup_size,
            if self.subgroup_ballot { " with ballot" } else { "" },
            self.max_storage_buffer_range >> 20
        )
    }
}

/// The opened loader and an instance.
pub struct Vulkan {
    pub(crate) entry: ash::Entry,
    pub(crate) instance: ash::Instance,
    devices: Vec<DeviceInfo>,
    /// Physical device handles, in the order of `devices`.
    pub(crate) physical: Vec<vk::PhysicalDevice>,
    debug: Option<(ash::ext::debug_utils::Instance, vk::DebugUtilsMessengerEXT)>,
    /// Validation messages (warnings and errors) received so far.
    pub(crate) messages: Arc<Mutex<Vec<String>>>,
}

const VALIDATION_LAYER: &CStr = c"VK_LAYER_KHRONOS_validation";

/// Collects validation warnings and errors into the `Vec<String>` behind
/// `user_data`.
unsafe extern "system" fn on_message(
    severity: vk::DebugUtilsMessageSeverityFlagsEXT,
    _types: vk::DebugUtilsMessageTypeFlagsEXT,
    data: *const vk::DebugUtilsMessengerCallbackDataEXT<'_>,
    user_data: *mut std::ffi::c_void,
) -> vk::Bool32 {
    if severity.intersects(
        vk::DebugUtilsMessageSeverityFlagsEXT::WARNING
            | vk::DebugUtilsMessageSeverityFlagsEXT::ERROR,
    ) && !data.is_null()
        && !user_data.is_null()
    {
        // SAFETY: the layer passes valid callback data for the call; the
        // user data is the `Mutex` owned by the `Vulkan`, which destroys
        // the messenger before dropping it.
        let (msg, sink) = unsafe {
            let d = &*data;
            let msg = if d.p_message.is_null() {
                String::from("(no message)")
            } else {
                CStr::from_ptr(d.p_message).to_string_lossy().into_owned()
            };
            (msg, &*(user_data as *const Mutex<Vec<String>>))
        };
        if let Ok(mut v) = sink.lock() {
            v.push(msg);
        }
    }
    vk::FALSE
}

pub(crate) fn call<T>(what: &'static str, r: Result<T, vk::Result>) -> Result<T, VkError> {
    r.map_err(|result| VkError::Call { what, result })
}

impl Vulkan {
    /// Opens the system's loader and creates an instance (API 1.2).
    pub fn new() -> Result<Self, VkError> {
        Self::with_validation(false)
    }

    /// Like [`Vulkan::new`], with the Khronos validation layer on when
    /// `validation` is set: every warning and error it reports is collected
    /// ([`Vulkan::validation_messages`]); the tests fail on any.
    pub fn with_validation(validation: bool) -> Result<Self, VkError> {
        // SAFETY: loading the Vulkan loader library runs its initialisers;
        // that is the loader's documented use.
        let entry = unsafe { ash::Entry::load() }.map_err(|e| VkError::NoLoader(e.to_string()))?;
        Self::with_entry(entry, validation, &[])
    }

    /// Like [`Vulkan::with_validation`], with the instance extensions
    /// `extensions` enabled as well (a window surface's, for presenting).
    pub fn with_extensions(
        validation: bool,
        extensions: &[*const std::ffi::c_char],
    ) -> Result<Self, VkError> {
        // SAFETY: as in `with_validation`.
        let entry = unsafe { ash::Entry::load() }.map_err(|e| VkError::NoLoader(e.to_string()))?;
        Self::with_entry(entry, validation, extensions)
    }

    /// Like [`Vulkan::new`] with the loader library at `path` (tests, and
    /// programs that ship their own loader).
    pub fn with_loader(path: &Path) -> Result<Self, VkError> {
        // SAFETY: as in `new`.
        let entry = unsafe { ash::Entry::load_from(path) }
            .map_err(|e| VkError::NoLoader(format!("{}: {e}", path.display())))?;
        Self::with_entry(entry, false, &[])
    }

    fn with_entry(
        entry: ash::Entry,
        validation: bool,
        wanted: &[*const std::ffi::c_char],
    ) -> Result<Self, VkError> {
        let app = vk::ApplicationInfo::default()
            .application_name(c"subcast")
            .engine_name(c"subcast")
            .api_version(vk::API_VERSION_1_2);
        let layers = [VALIDATION_LAYER.as_ptr()];
        let mut extensions = wanted.to_vec();
        if validation {
            extensions.push(ash::ext::debug_utils::NAME.as_ptr());
        }
        let mut info = vk::InstanceCreateInfo::default()
            .application_info(&app)
            .enabled_extension_names(&extensions);
        if validation {
            // SAFETY: a plain query of the loader.
            let available = call("vkEnumerateInstanceLayerProperties", unsafe {
                entry.enumerate_instance_layer_properties()
            })?;
            let found = available.iter().any(|l| {
                // SAFETY: the loader writes NUL-terminated names.
                let name = unsafe { CStr::from_ptr(l.layer_name.as_ptr()) };
                name == VALIDATION_LAYER
            });
            if !found {
                return Err(VkError::NoValidationLayer);
            }
            info = info.enabled_layer_names(&layers);
        }
        // SAFETY: the create info and what it points to outlive the call.
        let instance = call("vkCreateInstance", unsafe {
            entry.create_instance(&info, None)
        })?;
        let messages = Arc::new(Mutex::new(Vec::new()));
        let mut v = Self {
            entry,
            instance,
            devices: Vec::new(),
            physical: Vec::new(),
            debug: None,
            messages,
        };
        if validation {
            let du = ash::ext::debug_utils::Instance::new(&v.entry, &v.instance);
            let info = vk::DebugUtilsMessengerCreateInfoEXT::default()
                .message_severity(
                    vk::DebugUtilsMessageSeverityFlagsEXT::WARNING
                        | vk::DebugUtilsMessageSeverityFlagsEXT::ERROR,
                )
                .message_type(
                    vk::DebugUtilsMessageTypeFlagsEXT::GENERAL
                        | vk::DebugUtilsMessageTypeFlagsEXT::VALIDATION
                        | vk::DebugUtilsMessageTypeFlagsEXT::PERFORMANCE,
                )
                .pfn_user_callback(Some(on_message))
                .user_data(Arc::as_ptr(&v.messages) as *mut std::ffi::c_void);
            // SAFETY: the callback's user data (the Mutex) lives as long as
            // `v`, whose Drop destroys the messenger first.
            let m = call("vkCreateDebugUtilsMessengerEXT", unsafe {
                du.create_debug_utils_messenger(&info, None)
            })?;
            v.debug = Some((du, m));
        }
        let (devices, physical) = v.enumerate()?;
        v.devices = devices;
        v.physical = physical;
        Ok(v)
    }

    /// The validation warnings and errors received so far (empty without
    /// validation).
    pub fn validation_messages(&self) -> Vec<String> {
        self.messages.lock().map(|v| v.clone()).unwrap_or_default()
    }

    fn enumerate(&self) -> Result<(Vec<DeviceInfo>, Vec<vk::PhysicalDevice>), VkError> {
        // SAFETY: the instance is alive.
        let physical = call("vkEnumeratePhysicalDevices", unsafe {
            self.instance.enumerate_physical_devices()
        })?;
        let mut out: Vec<(DeviceInfo, vk::PhysicalDevice)> = physical
            .into_iter()
            .map(|pd| {
                let mut subgroup = vk::PhysicalDeviceSubgroupProperties::default();
                let mut props2 = vk::PhysicalDeviceProperties2::default().push_next(&mut subgroup);
                // SAFETY: `pd` comes from this instance; the chain is valid.
                unsafe {
                    self.instance
                        .get_physical_device_properties2(pd, &mut props2)
                };
                let p = props2.properties;
                // SAFETY: as above.
                let features = unsafe { self.instance.get_physical_device_features(pd) };
                // SAFETY: the driver writes a NUL-terminated name.
                let name = unsafe { CStr::from_ptr(p.device_name.as_ptr()) }
                    .to_string_lossy()
                    .into_owned();
                let kind = match p.device_type {
                    vk::PhysicalDeviceType::DISCRETE_GPU => DeviceKind::Discrete,
                    vk::PhysicalDeviceType::INTEGRATED_GPU => DeviceKind::Integrated,
                    vk::PhysicalDeviceType::VIRTUAL_GPU => DeviceKind::Virtual,
                    vk::PhysicalDeviceType::CPU => DeviceKind::Cpu,
                    _ => DeviceKind::Other,
                };
                (
                    DeviceInfo {
                        index: 0,
                        name,
                        kind,
                        api_version: (
                            vk::api_version_major(p.api_version),
                            vk::api_version_minor(p.api_version),
                            vk::api_version_patch(p.api_version),
                        ),
                        float64: features.shader_float64 == vk::TRUE,
                        subgroup_size: subgroup.subgroup_size,
                        subgroup_ballot: subgroup
                            .supported_operations
                            .contains(vk::SubgroupFeatureFlags::BALLOT)
                            && subgroup
                                .supported_stages
                                .contains(vk::ShaderStageFlags::COMPUTE),
                        max_storage_buffer_range: p.limits.max_storage_buffer_range as u64,
                        timestamp_period_ns: if p.limits.timestamp_compute_and_graphics == vk::TRUE
                        {
                            p.limits.timestamp_period
                        } else {
                            0.0
                        },
                    },
                    pd,
                )
            })
            .collect();
        // Discrete GPUs first, CPU implementations last; stable otherwise.
        out.sort_by_key(|d| d.0.kind);
        for (i, d) in out.iter_mut().enumerate() {
            d.0.index = i;
        }
        Ok(out.into_iter().unzip())
    }

    /// Every physical device, in selection order.
    pub fn devices(&self) -> &[DeviceInfo] {
        &self.devices
    }

    /// The device a `--device` argument names: an index into
    /// [`Vulkan::devices`], or a case-insensitive part of the name; `None`
    /// picks the first (a discrete GPU when there is one).
    pub fn select(&self, spec: Option<&str>) -> Result<&DeviceInfo, VkError> {
        let list = || {
            self.devices
                .iter()
                .map(|d| format!("{}: {}", d.index, d.name))
                .collect::<Vec<_>>()
                .join(", ")
        };
        match spec {
            None => self
                .devices
                .first()
                .ok_or_else(|| VkError::NoDevice(
                    "no Vulkan device found: install a Vulkan driver (Debian: mesa-vulkan-drivers for the CPU driver lavapipe)".into(),
                )),
            Some(s) => {
                if let Ok(i) = s.parse::<usize>() {
                    return self.devices.get(i).ok_or_else(|| {
                        VkError::NoDevice(format!("no Vulkan device {i} (devices: {})", list()))
                    });
                }
                let needle = s.to_lowercase();
                self.devices
                    .iter()
                    .find(|d| d.name.to_lowercase().contains(&needle))
                    .ok_or_else(|| {
                        VkError::NoDevice(format!(
                            "no Vulkan device matches `{s}` (devices: {})",
                            list()
                        ))
                    })
            }
        }
    }
}

impl Drop for Vulkan {
    fn drop(&mut self) {
        // SAFETY: nothing created from the instance outlives `self`.
        unsafe {
            if let Some((du, m)) = self.debug.take() {
                du.destroy_debug_utils_messenger(m, None);
            }
            self.instance.destroy_instance(None)
        };
    }
}

/// The devices of the system's Vulkan (a convenience for listings).
pub fn devices() -> Result<Vec<DeviceInfo>, VkError> {
    Ok(Vulkan::new()?.devices().to_vec())
}
