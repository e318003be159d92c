//! The crate's one error type: what a Vulkan call, a device, a setting or
//! a caster name can go wrong with.

use ash::vk;
use std::fmt;

/// An error from the Vulkan layer of the casters.
#[derive(Debug)]
pub enum VkError {
    /// No Vulkan loader (`libvulkan.so.1`) could be opened.
    NoLoader(String),
    /// A Vulkan call failed.
    Call {
        /// What was being done.
        what: &'static str,
        /// The result code.
        result: vk::Result,
    },
    /// No device matches the request.
    NoDevice(String),
    /// Validation was asked for but `VK_LAYER_KHRONOS_validation` is absent.
    NoValidationLayer,
    /// An f64 caster on a device without `shaderFloat64`.
    NoFloat64(String),
    /// The device was lost (or a submission failed): this [`crate::Gpu`] is
    /// unusable; create a new one.
    DeviceLost(String),
    /// Memory could not be allocated.
    Memory(String),
    /// A buffer is larger than the device can bind.
    TooLarge {
        /// Which buffer.
        what: &'static str,
        /// Its size in bytes.
        bytes: u64,
        /// The device's `maxStorageBufferRange`.
        limit: u64,
    },
    /// A shader could not be compiled or loaded.
    Shader(String),
    /// A caster name the registry does not know.
    UnknownCaster(String),
    /// A bad setting (key or value).
    Setting(String),
    /// `vk-selftest` found host and shader layouts disagreeing.
    LayoutMismatch(String),
}

impl fmt::Display for VkError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            VkError::NoLoader(m) => write!(
                f,
                "no Vulkan loader found ({m}); install a Vulkan driver and loader (Debian: libvulkan1 and mesa-vulkan-drivers for the CPU driver)"
            ),
            VkError::Call { what, result } => write!(f, "Vulkan: {what} failed: {result}"),
            VkError::NoDevice(m) => write!(f, "{m}"),
            VkError::NoValidationLayer => write!(
                f,
                "Vulkan validation was requested but VK_LAYER_KHRONOS_validation is not installed (Debian: vulkan-validationlayers)"
            ),
            VkError::NoFloat64(d) => write!(
                f,
                "the f64 casters need shaderFloat64, which {d} does not offer; use --precision f32"
            ),
            VkError::DeviceLost(m) => write!(
                f,
                "the Vulkan device was lost ({m}); create the driver again"
            ),
            VkError::Memory(m) => write!(f, "Vulkan memory: {m}"),
            VkError::TooLarge { what, bytes, limit } => write!(
                f,
                "the {what} buffer needs {bytes} bytes, more than the device binds ({limit}); split the scene (out-of-core) or use a coarser grid"
            ),
            VkError::Shader(m) => write!(f, "shader: {m}"),
            VkError::UnknownCaster(n) => write!(
                f,
                "unknown Vulkan caster `{n}` (known: {})",
                crate::registry()
                    .iter()
                    .map(|c| c.name)
                    .collect::<Vec<_>>()
                    .join(", ")
            ),
            VkError::Setting(m) => write!(f, "setting: {m}"),
            VkError::LayoutMismatch(m) => {
                write!(f, "vk-selftest: host and shader layouts differ: {m}")
            }
        }
    }
}

impl std::error::Error for VkError {}
