//! Vulkan compute casters through `ash` and `gpu-allocator`, GLSL compiled
//! by glslang in a build script, f32 and f64 from one source.
//!
//! # Will own (issue "Vulkan compute casters")
//! - the driver: loader opened at run time, device selection, staging
//!   uploads of the flattened grid, GPU timestamps, recovery from a lost
//!   device;
//! - the `vk-*` casters and their shaders under `shaders/`, with host and
//!   shader structs checked against each other through the SPIR-V.
//!
//! # Must not know
//! Classification internals, files, the command line. The only crate that
//! names `ash`. Depends on `grid`; `cast-cpu` only as a test oracle.
//!
//! This crate is an empty shell until that issue lands.
#![deny(missing_docs)]
