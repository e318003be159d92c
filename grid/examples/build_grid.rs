//! Builds the grid for a generated scene or a mesh file and prints its
//! statistics.
//!
//! ```text
//! cargo run --release -p grid --example build_grid -- menger:4
//! cargo run --release -p grid --example build_grid -- stock.stl tool1.stl tool2.stl
//! ```

use grid::{generate, io, GridBuilder, Scene};
use std::path::Path;

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let first = args.first().map(String::as_str).unwrap_or("menger:3");
    let scene = if generate::is_generator_spec(first) {
        generate::generate(first)?
    } else {
        // The first file is the stock, the others are subtracted in order.
        let mut scene = Scene::new(first, io::load_mesh(Path::new(first))?, first)?;
        for f in &args[1..] {
            scene.add_volume(io::load_mesh(Path::new(f))?, f)?;
        }
        scene
    };
    for w in &scene.warnings {
        eprintln!("warning: {w}");
    }
    let t = std::time::Instant::now();
    let grid = GridBuilder::new(&scene).build()?;
    let flat = grid::flat::FlatGrid::<f32>::new(&scene, &grid);
    println!(
        "{}: {} structures, {} triangles, grid {:?}, {} cell references, {:.1} MiB flattened (f32), {:.1} ms",
        scene.name,
        scene.structure_count(),
        scene.triangle_count(),
        grid.dims(),
        grid.ref_count(),
        flat.bytes() as f64 / (1 << 20) as f64,
        t.elapsed().as_secs_f64() * 1e3
    );
    Ok(())
}
