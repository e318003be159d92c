//! Casts a generated scene with `cpu-single` on the classified grid and
//! writes a PNG and an EXR.
//!
//! ```text
//! cargo run --release -p cast-cpu --example render_png -- menger:3 out.png
//! ```

use classify::ClassifiedGrid;
use grid::{generate, io, Camera, GridBuilder, Precision};
use std::path::Path;

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let spec = args.first().map(String::as_str).unwrap_or("menger:3");
    let out = args.get(1).map(String::as_str).unwrap_or("render.png");
    let threads = std::thread::available_parallelism().map_or(1, |n| n.get());
    let scene = generate::generate(spec)?;
    // Classify the stock and every volume, then flatten for the caster.
    let mut cg = ClassifiedGrid::new(&scene, GridBuilder::new(&scene).shape()?);
    cg.add_volumes(&scene, 1..scene.structure_count() as u32, threads);
    let flat = cast_cpu::Flat::new(&scene, &cg, Precision::F32);
    let camera = Camera::default();
    let hits = cast_cpu::cast(
        "cpu-single",
        &scene,
        Some(&flat),
        Precision::F32,
        &camera,
        threads,
    )?;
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
