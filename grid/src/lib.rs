//! Scene geometry, mesh input, scene generators, the regular grid and its
//! flattening into GPU-ready buffers.
//!
//! # Brief overview
//! - [`Mesh`] — an indexed f64 triangle mesh; [`Mesh::validate`] makes it a
//!   closed, consistently oriented, outward volume or says why it is not.
//! - [`Scene`] — the stock (structure 0) minus subtraction volumes
//!   (1, 2, …), with stable global triangle ids.
//! - [`io`] — STL, PLY, OBJ, glTF/GLB readers, the TOML scene file, PNG and
//!   OpenEXR output. File formats stay here, at the edge: the rest of the
//!   crate takes positions and indices.
//! - [`generate`] — `menger:L`, `menger-flush:L`, `drill:N`, `random:N:SEED`.
//! - [`Grid`] / [`GridBuilder`] — the regular grid with a conservative
//!   triangle-to-cell assignment (references grouped by structure).
//! - [`flat::FlatGrid`] — plain-old-data buffers every caster shares, in f32
//!   or f64 ([`Real`]).
//! - [`Camera`], [`HitBuffer`] — the camera and per-pixel outputs of
//!   docs/CONVENTIONS.md.
//!
//! # Must not know
//! Casting algorithms, classification, Vulkan, the command line. Depends on
//! glam and bytemuck for geometry and buffers, plus the format crates at its
//! edge (`tobj`, `gltf`, `png`, `exr`, `toml`).
//!
//! # Example
//! ```
//! use grid::{generate, GridBuilder, Resolution};
//! let scene = generate::generate("menger:2").unwrap();
//! assert_eq!(scene.structure_count(), 1 + 3 + 24);
//! let grid = GridBuilder::new(&scene).resolution(Resolution::Fixed([16, 16, 16])).build().unwrap();
//! assert!(grid.ref_count() > 0);
//! let flat = grid::flat::FlatGrid::<f32>::new(&scene, &grid);
//! assert_eq!(flat.cells.len(), 16 * 16 * 16);
//! ```
#![deny(missing_docs)]

mod camera;
pub mod error;
pub mod flat;
pub mod generate;
pub mod geom;
#[allow(clippy::module_inception)]
mod grid;
pub mod hits;
pub mod io;
mod mesh;
mod real;
pub mod rng;
pub mod split;

mod scene;

pub use camera::{Camera, CameraError, CameraFrame, PixelRay, MAX_PIXELS};
pub use error::{GridError, Location, MeshError, SceneError};
pub use geom::Aabb;
/// The glam version this crate's API uses.
pub use glam;
pub use grid::{
    auto_resolution, padded_bounds, CellRefs, CellRefsOf, Cover, Grid, GridBuilder, GridShape,
    Resolution, AUTO_CELLS, MAX_CELLS,
};
pub use hits::{Hit, HitBuffer};
pub use mesh::{Mesh, MeshReport};
pub use real::{Precision, PrecisionMode, Real, V3};
pub use scene::{
    cast_reach, check_f32_reach, per_volume, JobSpec, Scene, StructureInfo, F32_MAX_REACH,
};
