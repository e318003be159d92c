//! Benchmark scenes and the helpers of the criterion benches (and, with a
//! later issue, of `cargo xtask bench`).
//!
//! # Brief overview
//! - [`holes`] — seeded drill holes on a scene's top face: the "one small
//!   volume" of the incremental-update benchmarks.
//! - [`build_classified`] — grid shape + classification of every volume,
//!   the full scene build the benchmarks time.
//! - [`plot`] — the SVG charts of `cargo xtask bench` (run time against
//!   error, time against the number of volumes), drawn with `plotters`.
//!
//! # Must not know
//! Nothing is off limits: `bench` sits on top of every crate.
//!
//! # Example
//! ```
//! let scene = grid::generate::generate("menger:2").unwrap();
//! let holes = bench::holes(&scene, 3, 7);
//! assert_eq!(holes.len(), 3);
//! assert!(holes.iter().all(|h| h.triangles.len() == 192));
//! ```
#![deny(missing_docs)]

pub mod plot;

use classify::ClassifiedGrid;
use grid::glam::DVec3;
use grid::rng::SplitMix64;
use grid::{GridBuilder, GridError, Mesh, Resolution, Scene};

/// `n` seeded blind drill holes (192 triangles each) drilled downwards (−y)
/// into the top face of the scene's stock box, radius 0.5–1.5 % of the box.
pub fn holes(scene: &Scene, n: usize, seed: u64) -> Vec<Mesh> {
    let b = scene.stock_bounds();
    let e = b.extent();
    let mut rng = SplitMix64::new(seed);
    (0..n)
        .map(|_| {
            let r = e.max_element() * rng.range(0.005, 0.015);
            let entry = DVec3::new(
                rng.range(b.min.x + r, b.max.x - r),
                b.max.y + 0.02 * e.y,
                rng.range(b.min.z + r, b.max.z - r),
            );
            grid::generate::drill_hole(entry, DVec3::NEG_Y, r, e.y * rng.range(0.05, 0.3))
        })
        .collect()
}

/// Builds the classified grid of every structure of `scene`.
pub fn build_classified(
    scene: &Scene,
    res: Resolution,
    threads: usize,
) -> Result<ClassifiedGrid, GridError> {
    let shape = GridBuilder::new(scene)
        .resolution(res)
        .threads(threads)
        .shape()?;
    let mut cg = ClassifiedGrid::new(scene, shape);
    cg.add_volumes(scene, 1..scene.structure_count() as u32, threads);
    Ok(cg)
}
