//! CPU ray casters over the flattened grid ([`grid::flat::FlatGrid`]), each
//! in f32 and f64 from one implementation, multi-threaded over image rows.
//!
//! # Layers
//! Each module uses only the ones above it in this list (checked by the
//! workspace test):
//! - [`ray`] — what one ray needs: the ray–triangle tests ([`ray::tri`]:
//!   Möller–Trumbore, watertight with a tie rule), the grid walk
//!   ([`ray::dda`]), triangle records without a grid, SIMD detection.
//! - [`count`] — counting along one ray: crossings as events, secondary
//!   rays, the counter at a point, the walk with its counter rebuilt per
//!   surface cell ([`count::walk::trace`]).
//! - `frame` — the parallel frame loop: bands of rows from a queue, 16×16
//!   tiles, a tile row's directions in lanes.
//! - [`design`] — signed distances from the visible points to a design
//!   surface (closest points through an `obvhs` tree; `render --design`).
//! - [`casters`] — one file a caster, importing no other caster:
//!   [`casters::counting`] (`cpu-single`, the default; `cpu-cell`;
//!   `cpu-boolean`; the adaptive frame), [`casters::packet`]
//!   (`cpu-packet`: square packets, slice traversal, frustum culling,
//!   8-lane SIMD), [`casters::bvh`] (`cpu-bvh`, the obvhs ablation),
//!   [`casters::nearest`] (`cpu-nearest`: nearest hit, no counting, the
//!   thesis's SingleRayCaster; wrong for subtractions by design),
//!   [`casters::oracle`] (`cpu-oracle`: every triangle, global counting).
//! - [`verify`] — the exact references (per-ray oracle, analytic Menger
//!   sponge), the accuracy measure, the [`verify::tester::Tester`], the
//!   numerical stress cases shared by the CPU and GPU suites.
//! - this file — the registry ([`registry`], [`find`]: the thesis's
//!   CasterFactory) and [`cast`], which runs a caster on a [`Flat`] scene
//!   for a [`grid::Camera`] and returns the [`grid::HitBuffer`].
//!
//! # Must not know
//! Classification internals, Vulkan, files, the command line. Depends on
//! `grid` (and `obvhs` for the BVH ablation and the design's tree); `classify` only in tests.
//!
//! # Example
//! ```
//! use grid::{generate, Camera, GridBuilder};
//! let scene = generate::generate("menger:1").unwrap();
//! let g = GridBuilder::new(&scene).build().unwrap(); // or a classified grid
//! let flat = cast_cpu::Flat::new(&scene, &g, grid::Precision::F32);
//! let camera = Camera { width: 32, height: 24, ..Camera::default() };
//! let hits = cast_cpu::cast("cpu-single", &scene, Some(&flat), grid::Precision::F32, &camera, 2).unwrap();
//! assert!(hits.hit_count() > 0);
//! ```
#![deny(missing_docs)]

pub mod casters;
pub mod count;
pub mod design;
mod frame;
pub mod ray;
pub mod verify;

use casters::{bvh, counting, nearest, oracle, packet};
use grid::flat::FlatGrid;
use grid::{Camera, CellRefs, HitBuffer, Precision, Scene};
use ray::tri;
use std::fmt;

pub use casters::nearest::brute_force_nearest;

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

    /// [`Flat::new`] of a grid that changed since `self` flattened it, in
    /// `self`'s precision, reusing its reference points
    /// ([`FlatGrid::renew`]: the same buffers, faster).
    pub fn renew(&self, scene: &Scene, grid: &(impl CellRefs + ?Sized)) -> Self {
        match self {
            Flat::F32(f) => Flat::F32(FlatGrid::renew(f, scene, grid)),
            Flat::F64(f) => Flat::F64(FlatGrid::renew(f, scene, grid)),
        }
    }

    /// Brings `self` up to date with `grid` in place by the cells that
    /// changed ([`FlatGrid::update`]: the same cells as [`Flat::new`]'s,
    /// bitwise, for the work of the changed cells alone).
    pub fn update(
        &mut self,
        scene: &Scene,
        grid: &(impl CellRefs + ?Sized),
        changed: &[u32],
    ) -> grid::flat::FlatUpdate {
        match self {
            Flat::F32(f) => f.update(scene, grid, changed),
            Flat::F64(f) => f.update(scene, grid, changed),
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
    /// No grid at all (the oracle).
    None,
    /// The classified grid (references in surface cells only).
    Classified,
    /// Every triangle in every cell it touches, over the box of every
    /// structure (`grid::Cover::All`), unclassified.
    Complete,
    /// A BVH over every triangle ([`bvh::BvhScene`], see [`cast_bvh`]).
    Bvh,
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
    /// Whether it counts entries and exits (exact for subtractions).
    pub counting: bool,
    /// Whether it has the adaptive precision ([`cast_adaptive`]).
    pub adaptive: bool,
}

const REGISTRY: &[CasterInfo] = &[
    CasterInfo {
        name: "cpu-single",
        summary: "classified grid, counter rebuilt per cell, secondary rays only where the primary ray does not decide (default)",
        grid: GridNeed::Classified,
        counting: true,
        adaptive: true,
    },
    CasterInfo {
        name: "cpu-packet",
        summary: "cpu-single's counting on square ray packets: slice traversal, frustum culling, 8-ray SIMD tests",
        grid: GridNeed::Classified,
        counting: true,
        adaptive: false,
    },
    CasterInfo {
        name: "cpu-cell",
        summary: "classified grid, counter rebuilt per cell by secondary rays for every structure (thesis SingleBooleanCellRayCaster)",
        grid: GridNeed::Classified,
        counting: true,
        adaptive: true,
    },
    CasterInfo {
        name: "cpu-boolean",
        summary: "complete unclassified grid, one counter along the whole ray (thesis SingleBooleanRayCaster)",
        grid: GridNeed::Complete,
        counting: true,
        adaptive: true,
    },
    CasterInfo {
        name: "cpu-bvh",
        summary: "ablation: obvhs BVH over every triangle, no grid, exact counting of all crossings along the ray",
        grid: GridNeed::Bvh,
        counting: true,
        adaptive: false,
    },
    CasterInfo {
        name: "cpu-nearest",
        summary: "3D DDA, nearest triangle hit, no counting (thesis SingleRayCaster; wrong for subtractions by design)",
        grid: GridNeed::Classified,
        counting: false,
        adaptive: false,
    },
    CasterInfo {
        name: "cpu-oracle",
        summary: "exact reference: no grid, every triangle, global counting (slow; f64 is the reference)",
        grid: GridNeed::None,
        counting: true,
        adaptive: false,
    },
];

/// The default CPU caster.
pub const DEFAULT_CASTER: &str = "cpu-single";

/// All CPU casters.
pub fn registry() -> &'static [CasterInfo] {
    REGISTRY
}

/// Looks a caster up by name.
pub fn find(name: &str) -> Option<&'static CasterInfo> {
    REGISTRY.iter().find(|c| c.name == name)
}

/// Why a cast could not run.
#[derive(Clone, Debug, PartialEq)]
pub enum CastError {
    /// No caster has that name.
    UnknownCaster(String),
    /// The camera is invalid.
    Camera(String),
    /// The caster needs a flattened grid and none was given, or its
    /// precision differs from the one asked for.
    Grid(String),
    /// An f32 cast of a scene and camera reaching beyond
    /// [`grid::F32_MAX_REACH`] (its products would overflow): cast in f64.
    BeyondF32 {
        /// The largest coordinate the cast reaches.
        reach: f64,
    },
}

impl fmt::Display for CastError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            CastError::UnknownCaster(n) => {
                let names: Vec<_> = REGISTRY.iter().map(|c| c.name).collect();
                write!(f, "unknown CPU caster `{n}` (known: {})", names.join(", "))
            }
            CastError::Camera(m) | CastError::Grid(m) => write!(f, "{m}"),
            CastError::BeyondF32 { reach } => write!(
                f,
                "the scene and camera reach {reach:.3e} scene units; f32 casts are exact up to {:.3e} (2^40): use f64, or move the scene near the origin",
                grid::F32_MAX_REACH
            ),
        }
    }
}
impl std::error::Error for CastError {}

/// Settings of the casters that have any.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct CastOptions {
    /// Side of `cpu-packet`'s square packets (1 = single rays).
    pub packet: u32,
    /// Ray–triangle test of `cpu-single`, `cpu-cell` and `cpu-boolean`.
    pub triangle_test: tri::TriTest,
}

impl Default for CastOptions {
    fn default() -> Self {
        Self {
            packet: packet::DEFAULT_PACKET,
            triangle_test: tri::TriTest::default(),
        }
    }
}

/// Casts one frame with the named caster in `precision` on `threads`
/// threads. Grid casters need `flat` (built as their [`CasterInfo::grid`]
/// says, in the same precision); the oracle ignores it.
pub fn cast(
    name: &str,
    scene: &Scene,
    flat: Option<&Flat>,
    precision: Precision,
    camera: &Camera,
    threads: usize,
) -> Result<HitBuffer, CastError> {
    cast_with(
        name,
        scene,
        flat,
        precision,
        camera,
        threads,
        &CastOptions::default(),
    )
}

/// [`cast`] with explicit [`CastOptions`].
pub fn cast_with(
    name: &str,
    scene: &Scene,
    flat: Option<&Flat>,
    precision: Precision,
    camera: &Camera,
    threads: usize,
    options: &CastOptions,
) -> Result<HitBuffer, CastError> {
    camera
        .validate()
        .map_err(|e| CastError::Camera(e.to_string()))?;
    let info = find(name).ok_or_else(|| CastError::UnknownCaster(name.to_string()))?;
    if info.grid == GridNeed::Bvh {
        return Err(CastError::Grid(format!(
            "{name} casts on a BVH: use cast_bvh"
        )));
    }
    if info.grid == GridNeed::None {
        return Ok(match precision {
            Precision::F32 => oracle::cast::<f32>(scene, camera, threads),
            Precision::F64 => oracle::cast::<f64>(scene, camera, threads),
        });
    }
    let flat = flat.ok_or_else(|| CastError::Grid(format!("{name} needs a flattened grid")))?;
    if precision == Precision::F32 {
        grid::check_f32_reach(scene, camera).map_err(|reach| CastError::BeyondF32 { reach })?;
    }
    if flat.precision() != precision {
        return Err(CastError::Grid(format!(
            "grid flattened in {} but {precision} asked for",
            flat.precision()
        )));
    }
    if name == "cpu-packet" {
        if options.packet == 0 || options.packet > 64 {
            return Err(CastError::Grid(format!(
                "packet size {} outside 1..=64",
                options.packet
            )));
        }
        return Ok(match flat {
            Flat::F32(f) => packet::cast(f, camera, threads, options.packet),
            Flat::F64(f) => packet::cast(f, camera, threads, options.packet),
        });
    }
    let mode = counting_mode(name);
    Ok(match (flat, mode) {
        (Flat::F32(f), Some(m)) => {
            counting::cast(scene, f, camera, threads, m, options.triangle_test)
        }
        (Flat::F64(f), Some(m)) => {
            counting::cast(scene, f, camera, threads, m, options.triangle_test)
        }
        (Flat::F32(f), None) => nearest::cast(f, camera, threads),
        (Flat::F64(f), None) => nearest::cast(f, camera, threads),
    })
}

/// The counting walk of the casters that run [`casters::counting`]: one
/// per ray, the counter rebuilt per cell ([`count::Mode`]).
fn counting_mode(name: &str) -> Option<count::Mode> {
    use count::Mode;
    match name {
        "cpu-single" => Some(Mode::CellPrimary),
        "cpu-cell" => Some(Mode::CellSecondary),
        "cpu-boolean" => Some(Mode::Global),
        _ => None,
    }
}

/// `cpu-bvh`: one frame on a BVH built by [`bvh::BvhScene::build`].
pub fn cast_bvh(
    scene: &Scene,
    bvh: &bvh::BvhScene,
    precision: Precision,
    camera: &Camera,
    threads: usize,
) -> Result<HitBuffer, CastError> {
    camera
        .validate()
        .map_err(|e| CastError::Camera(e.to_string()))?;
    if bvh.triangles != scene.triangle_count() {
        return Err(CastError::Grid(format!(
            "BVH holds {} triangles, the scene {}",
            bvh.triangles,
            scene.triangle_count()
        )));
    }
    Ok(match precision {
        Precision::F32 => bvh::cast::<f32>(scene, bvh, camera, threads),
        Precision::F64 => bvh::cast::<f64>(scene, bvh, camera, threads),
    })
}

/// `--precision adaptive`: casts `name` (`cpu-single`, `cpu-cell` or
/// `cpu-boolean`) in f32 and recasts in f64 the rays whose f32 answer rests
/// on near-tied crossings (see [`count::near_tie`]). Needs the grid in
/// both precisions. Returns the frame and the number of rays recast.
pub fn cast_adaptive(
    name: &str,
    scene: &Scene,
    flat32: &FlatGrid<f32>,
    flat64: &FlatGrid<f64>,
    camera: &Camera,
    threads: usize,
    options: &CastOptions,
) -> Result<(HitBuffer, usize), CastError> {
    camera
        .validate()
        .map_err(|e| CastError::Camera(e.to_string()))?;
    let info = find(name).ok_or_else(|| CastError::UnknownCaster(name.to_string()))?;
    let mode = counting_mode(name)
        .filter(|_| info.adaptive)
        .ok_or_else(|| {
            let have: Vec<_> = REGISTRY
                .iter()
                .filter(|c| c.adaptive)
                .map(|c| c.name)
                .collect();
            CastError::Grid(format!(
                "{name} has no adaptive precision ({} do)",
                have.join(", ")
            ))
        })?;
    // Beyond f32's reach every ray is the f64 one: never worse than f64.
    if grid::check_f32_reach(scene, camera).is_err() {
        let hits = counting::cast(scene, flat64, camera, threads, mode, options.triangle_test);
        return Ok((hits, camera.width as usize * camera.height as usize));
    }
    Ok(counting::cast_adaptive(
        scene,
        flat32,
        flat64,
        camera,
        threads,
        mode,
        options.triangle_test,
    ))
}
