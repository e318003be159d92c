//! The Vulkan layer under the casters: the loader and instance
//! ([`instance`]), buffers and images that free themselves ([`buffer`], [`image`]), command
//! helpers ([`commands`]) and the logical device with its queue, memory,
//! copies and submissions ([`device`]). It names no caster, shader
//! variant or grid type; the layers above decide what runs.

pub(crate) mod buffer;
pub(crate) mod commands;
pub(crate) mod device;
pub(crate) mod image;
pub(crate) mod instance;

pub(crate) use buffer::{Buffer, Memory};
pub(crate) use device::{Device, Request, Scatter, KEPT_STAGING, LIVE_USAGE, MAX_REPEAT};
pub(crate) use instance::call;
pub use instance::{devices, DeviceInfo, DeviceKind, Vulkan};
