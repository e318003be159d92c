//! Adds drill holes one by one to a built scene and reports the median
//! latency of one update and the sustained rate.
//!
//! ```text
//! cargo run --release -p classify --example incremental -- menger:5 100 2000
//! ```

use classify::ClassifiedGrid;
use grid::glam::DVec3;
use grid::rng::SplitMix64;
use grid::{generate::generate, GridBuilder, Resolution};
use std::time::Instant;

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let spec = args.first().map(String::as_str).unwrap_or("menger:5");
    let mut scene = generate(spec)?;
    let mut b = GridBuilder::new(&scene);
    if let Some(n) = args.get(1).filter(|n| *n != "auto") {
        let n: u32 = n.parse()?;
        b = b.resolution(Resolution::Fixed([n, n, n]));
    }
    let count: usize = args.get(2).map_or(Ok(2000), |n| n.parse())?;
    let threads = std::thread::available_parallelism().map_or(1, |n| n.get());
    let mut cg = ClassifiedGrid::new(&scene, b.shape()?);
    cg.add_volumes(&scene, 1..scene.structure_count() as u32, threads);
    // Holes on the top face (as bench::holes does; classify cannot depend on
    // bench).
    let bb = scene.stock_bounds();
    let e = bb.extent();
    let mut rng = SplitMix64::new(42);
    let mut times = Vec::with_capacity(count);
    let mut changed = 0;
    let t_all = Instant::now();
    for _ in 0..count {
        let r = e.max_element() * rng.range(0.005, 0.015);
        let entry = DVec3::new(
            rng.range(bb.min.x + r, bb.max.x - r),
            bb.max.y + 0.02 * e.y,
            rng.range(bb.min.z + r, bb.max.z - r),
        );
        let hole = grid::generate::drill_hole(entry, DVec3::NEG_Y, r, e.y * rng.range(0.05, 0.3));
        let t = Instant::now();
        let id = scene.add_volume(hole, "hole")?;
        changed += cg.add_volume(&scene, id).cells.len();
        times.push(t.elapsed().as_secs_f64() * 1e3);
    }
    let total = t_all.elapsed().as_secs_f64();
    times.sort_by(f64::total_cmp);
    println!(
        "{spec} grid {:?}: {count} holes, median {:.3} ms, p99 {:.3} ms, {:.0} volumes/s sustained, {:.1} changed cells per hole",
        cg.grid_shape().dims,
        times[count / 2],
        times[count * 99 / 100],
        count as f64 / total,
        changed as f64 / count as f64
    );
    Ok(())
}
