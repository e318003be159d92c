//! CPU ray casters over the flattened grid ([`grid::flat::FlatGrid`]), each
//! in f32 and f64 from one implementation, multi-threaded over image rows.
//!
//! # Brief overview
//! - [`registry`] / [`find`] — the casters by name (the thesis's
//!   CasterFactory); `--caster` and `--list-casters` use it.
//! - [`cast`] — runs a caster on a [`Flat`] scene (f32 or f64) for a
//!   [`grid::Camera`] and returns the [`grid::HitBuffer`].
//! - [`nearest`] — `cpu-nearest`: 3D DDA (Amanatides & Woo) through the
//!   grid, nearest triangle hit per ray, no counting (the thesis's
//!   SingleRayCaster). Wrong for subtraction scenes by design: it is the
//!   first building block and a baseline.
//! - [`brute_force_nearest`] — every triangle for every ray; the test oracle
//!   of `cpu-nearest`.
//! - [`tri`] — the ray–triangle test shared by every caster.
//!
//! # Must not know
//! Classification internals, Vulkan, files, the command line. Depends on
//! `grid` only.
//!
//! # Example
//! ```
//! use grid::{generate, Camera, GridBuilder};
//! let scene = generate::generate("menger:1").unwrap();
//! let g = GridBuilder::new(&scene).build().unwrap();
//! let flat = cast_cpu::Flat::new(&scene, &g, grid::Precision::F32);
//! let camera = Camera { width: 32, height: 24, ..Camera::default() };
//! let hits = cast_cpu::cast("cpu-nearest", &flat, &camera, 2).unwrap();
//! assert!(hits.hit_count() > 0);
//! ```
#![deny(missing_docs)]

pub mod nearest;
mod par;
pub mod tri;

use grid::flat::FlatGrid;
use grid::{Camera, CellRefs, HitBuffer, Precision, Scene};
use std::fmt;

pub use nearest::brute_force_nearest;

/// The flattened scene in the precision a caster runs in.
#[derive(Clone, Debug)]
pub enum Flat {
    /// f32 buffers.
    F32(FlatGrid<f32>),
    /// f64 buffers.
    F64(FlatGrid<f64>),
}

impl Flat {
    /// Flattens `grid` (plain or classified) in `precision`.
    pub fn new(scene: &Scene, grid: &(impl CellRefs + ?Sized), precision: Precision) -> Self {
        match precision {
            Precision::F32 => Flat::F32(FlatGrid::new(scene, grid)),
            Precision::F64 => Flat::F64(FlatGrid::new(scene, grid)),
        }
    }

    /// The precision of the buffers.
    pub fn precision(&self) -> Precision {
        match self {
            Flat::F32(_) => Precision::F32,
            Flat::F64(_) => Precision::F64,
        }
    }

    /// Bytes of the buffers.
    pub fn bytes(&self) -> usize {
        match self {
            Flat::F32(f) => f.bytes(),
            Flat::F64(f) => f.bytes(),
        }
    }
}

/// Which grid a caster needs.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum GridNeed {
    /// The classified grid (references in surface cells only).
    Classified,
    /// Every triangle in every cell it touches (no classification).
    Complete,
}

/// A registered caster.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct CasterInfo {
    /// Registry name (`cpu-nearest`, …).
    pub name: &'static str,
    /// One line for `--list-casters`.
    pub summary: &'static str,
    /// The grid it is meant to run on.
    pub grid: GridNeed,
}

const REGISTRY: &[CasterInfo] = &[CasterInfo {
    name: "cpu-nearest",
    summary: "3D DDA, nearest triangle hit, no counting (thesis SingleRayCaster; wrong for subtractions by design)",
    grid: GridNeed::Classified,
}];

/// All CPU casters.
pub fn registry() -> &'static [CasterInfo] {
    REGISTRY
}

/// Looks a caster up by name.
pub fn find(name: &str) -> Option<&'static CasterInfo> {
    REGISTRY.iter().find(|c| c.name == name)
}

/// Why a cast could not run.
#[derive(Clone, Debug, PartialEq, Eq)]
pub enum CastError {
    /// No caster has that name.
    UnknownCaster(String),
    /// The camera is invalid.
    Camera(String),
}

impl fmt::Display for CastError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            CastError::UnknownCaster(n) => {
                let names: Vec<_> = REGISTRY.iter().map(|c| c.name).collect();
                write!(f, "unknown CPU caster `{n}` (known: {})", names.join(", "))
            }
            CastError::Camera(m) => write!(f, "{m}"),
        }
    }
}
impl std::error::Error for CastError {}

/// Casts one frame with the named caster on `threads` threads.
pub fn cast(
    name: &str,
    flat: &Flat,
    camera: &Camera,
    threads: usize,
) -> Result<HitBuffer, CastError> {
    camera
        .validate()
        .map_err(|e| CastError::Camera(e.to_string()))?;
    match name {
        "cpu-nearest" => Ok(match flat {
            Flat::F32(f) => nearest::cast(f, camera, threads),
            Flat::F64(f) => nearest::cast(f, camera, threads),
        }),
        _ => Err(CastError::UnknownCaster(name.to_string())),
    }
}
