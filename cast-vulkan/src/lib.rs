//! Vulkan compute casters through `ash` and `gpu-allocator`, GLSL compiled
//! by glslang linked into the build (no system package), f32 and f64 from
//! one source.
//!
//! # Brief overview
//! - [`Vulkan`] / [`devices`] — the loader opened at run time (a program
//!   starts without Vulkan installed and [`VkError::NoLoader`] says so), an
//!   instance (optionally with the validation layer), the physical devices
//!   ordered discrete GPU first, CPU implementations (lavapipe) last.
//! - [`Gpu`] — the driver for one device, created from [`Settings`] (the
//!   thesis's key/value options): logical device, gpu-allocator memory,
//!   staging uploads to device-local memory, a fenced submission, GPU
//!   timestamps, and recovery: a lost device is reported
//!   ([`VkError::DeviceLost`]) and a new `Gpu` works in the same process.
//! - [`registry`] / [`find`] — the `vk-*` casters; [`Gpu::upload_scene`]
//!   puts a [`grid::flat::FlatGrid`] on the device, [`Gpu::cast`] (in a
//!   [`grid::PrecisionMode`]: f32, f64 or adaptive) returns a [`Frame`]
//!   with the hit buffer of docs/CONVENTIONS.md and the GPU time; [`Gpu::cast_on_device`] casts the
//!   same frame and keeps it on the device (its recast lists made there,
//!   a [`DeviceFrame`] of times and counts back; [`Gpu::read_hits`] reads
//!   the answers when wanted): the viewer's path.
//! - [`Gpu::upload_live`] / [`Gpu::update_live`] — incremental updates: a
//!   scene kept current volume by volume from the classification's change
//!   lists (a reference pool with free ranges, appended triangles,
//!   compaction when it pays off; an update's copy goes with the next
//!   submission, beside a GPU as one scatter dispatch). [`Gpu::cast_on_device_while`] casts a frame while the
//!   host classifies the next volumes and prepares their update
//!   ([`LiveHost::prepare_update`]), [`Gpu::finish_update`] stages it;
//!   the example `machining_job` shows the loop a CAM application runs.
//! - Out-of-core: [`Gpu::upload_scene`] splits a grid over the memory
//!   budget or a binding into parts (`grid::split`) cast front to back:
//!   by `vk-single` in one pass, each ray walking the whole grid as in
//!   core, every part reached through its buffers' device addresses and
//!   found by the split tree ([`Settings::joined`], at most
//!   [`JOINED_MAX`] parts), else part by part.
//! - [`MultiGpu`] — several devices (or logical drivers) casting one
//!   frame sort-first, bitwise the single-device frame.
//! - [`Presenter`] — the viewer's presentation: the last cast shaded on
//!   the device into a window's swapchain ([`Gpu::for_display`]) or an
//!   off-screen image, with a text overlay and overlay meshes depth-tested
//!   against the cast depth; no read-back of the image.
//! - [`shaders`] — the compiled variants (`shaders/*.comp` × definitions ×
//!   precision, embedded), the embedded flattened sources, run-time
//!   compilation and [`Gpu::reload`] from disk.
//! - [`abi`] — plain data shared with the shaders: the bindings, offsets
//!   and records beyond `grid::flat` ([`abi::layout`], checked against the
//!   SPIR-V by a test and against the device by `vk-selftest`) and the
//!   shader variants as structs of their choices ([`abi::Variant`]), the
//!   one description `build.rs` compiles.
//!
//! # Must not know
//! Classification internals, files, the command line, windowing libraries
//! (windows come as raw handles). The only crate that
//! names `ash`. Depends on `grid` and `cl-embed`; `cast-cpu` only as a test
//! oracle.
//!
//! # Example
//! ```no_run
//! use grid::{generate, Camera, GridBuilder, Precision};
//! let scene = generate::generate("menger:2").unwrap();
//! let g = GridBuilder::new(&scene).build().unwrap();
//! let flat = grid::flat::FlatGrid::<f32>::new(&scene, &g);
//! let mut gpu = cast_vulkan::Gpu::new(&cast_vulkan::Settings::default()).unwrap();
//! gpu.upload_scene(&flat).unwrap();
//! let frame = gpu.cast("vk-single", Precision::F32, &Camera::default()).unwrap();
//! println!("{} hits in {:.3} ms on {}", frame.hits.hit_count(), frame.cast_ms, gpu.info().name);
//! ```
#![deny(missing_docs)]

pub mod abi;
mod cast;
mod error;
mod glsl;

mod multi;
mod pipelines;
mod plan;
pub mod present;
mod registry;
mod scene;
mod settings;
pub mod shaders;
mod vk;

pub use abi::layout::JOINED_MAX;
pub use cast::{DesignQuery, DeviceFrame, Frame, Gpu, SPREAD_MAX_RAYS, STAT_COUNTERS};
pub use error::VkError;
pub use multi::MultiGpu;
pub use present::{Presented, Presenter};
pub use registry::{find, registry, CasterInfo, DEFAULT_CASTER};
pub use scene::live::{LiveHost, UpdateStats};
pub use settings::{AdaptiveMode, Settings, TriangleTest, FINE_VOLUME};
pub use vk::{devices, DeviceInfo, DeviceKind, Vulkan};
