//! Casts a generated scene with `cpu-nearest` and writes a PNG and an EXR.
//!
//! ```text
//! cargo run --release -p cast-cpu --example render_png -- menger:3 out.png
//! ```

use grid::{generate, io, Camera, GridBuilder, Precision};
use std::path::Path;

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let spec = args.first().map(String::as_str).unwrap_or("menger:3");
    let out = args.get(1).map(String::as_str).unwrap_or("render.png");
    let scene = generate::generate(spec)?;
    let grid = GridBuilder::new(&scene).build()?;
    let flat = cast_cpu::Flat::new(&scene, &grid, Precision::F32);
    let camera = Camera::default();
    let threads = std::thread::available_parallelism().map_or(1, |n| n.get());
    let hits = cast_cpu::cast("cpu-nearest", &flat, &camera, threads)?;
    io::write_png(
        Path::new(out),
        hits.width,
        hits.height,
        &hits.shade(&scene, &camera),
    )?;
    io::write_exr(&Path::new(out).with_extension("exr"), &hits)?;
    println!("{out}: {} of {} pixels hit", hits.hit_count(), hits.len());
    Ok(())
}
