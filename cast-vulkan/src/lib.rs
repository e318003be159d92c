//! Vulkan compute casters through `ash` and `gpu-allocator`, GLSL compiled
//! by glslang in a build script, f32 and f64 from one source.
//!
//! # Brief overview (what exists now)
//! - [`devices`] / [`Vulkan`] — the loader opened at run time (a program
//!   starts without Vulkan installed and [`VkError::NoLoader`] says so), an
//!   instance, and the physical devices with the facts the casters need
//!   ([`DeviceInfo`]: kind, API version, f64 support, subgroup size,
//!   largest storage buffer, timestamp period), ordered discrete GPU first,
//!   CPU implementations (lavapipe) last; [`Vulkan::select`] picks one by
//!   index or name.
//!
//! # Will own (issue "Vulkan compute casters")
//! Staging uploads of the flattened grid, the `vk-*` casters and their
//! shaders under `shaders/`, GPU timestamps, recovery from a lost device,
//! host/shader struct checks through the SPIR-V.
//!
//! # Must not know
//! Classification internals, files, the command line. The only crate that
//! names `ash`. Depends on `grid`; `cast-cpu` only as a test oracle.
//!
//! # Example
//! ```no_run
//! let vk = cast_vulkan::Vulkan::new().expect("a Vulkan loader");
//! for d in vk.devices() {
//!     println!("{}: {} ({:?})", d.index, d.name, d.kind);
//! }
//! ```
#![deny(missing_docs)]

mod device;

pub use device::{devices, DeviceInfo, DeviceKind, VkError, Vulkan};
