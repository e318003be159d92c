//! Classifies a generated scene and prints the cell counts.
//!
//! ```text
//! cargo run --release -p classify --example classify_scene -- menger:5 100
//! ```

use classify::ClassifiedGrid;
use grid::{generate::generate, GridBuilder, Resolution};

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let spec = args.first().map(String::as_str).unwrap_or("menger:4");
    let t = std::time::Instant::now();
    let scene = generate(spec)?;
    let gen_ms = t.elapsed().as_secs_f64() * 1e3;
    let mut b = GridBuilder::new(&scene);
    if let Some(n) = args.get(1) {
        let n: u32 = n.parse()?;
        b = b.resolution(Resolution::Fixed([n, n, n]));
    }
    let threads = std::thread::available_parallelism().map_or(1, |n| n.get());
    if std::env::var_os("PROFILE_SPLIT").is_some() {
        let shape = b.shape()?;
        let t = std::time::Instant::now();
        let mut n = 0usize;
        for v in 1..scene.structure_count() as u32 {
            n += classify::classify_volume(&shape, &scene, v).surface.len();
        }
        println!(
            "classify only, 1 thread: {:.0} ms ({n} pairs)",
            t.elapsed().as_secs_f64() * 1e3
        );
    }
    let t = std::time::Instant::now();
    let mut cg = ClassifiedGrid::new(&scene, b.shape()?);
    cg.add_volumes(&scene, 1..scene.structure_count() as u32, threads);
    let ms = t.elapsed().as_secs_f64() * 1e3;
    let s = cg.stats();
    println!(
        "{spec}: grid {:?}, outside {}, surface {}, inside {}, {} refs, {:.1} MiB; generate {gen_ms:.0} ms, classify {ms:.0} ms",
        cg.grid_shape().dims,
        s.outside,
        s.surface,
        s.inside,
        s.cell_refs,
        s.bytes as f64 / (1 << 20) as f64
    );
    Ok(())
}
