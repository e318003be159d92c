//! A machining job shown while it runs, the way a CAM application embeds
//! the crates: the stock goes to the device once, the tool volumes are
//! added in batches (the classification's change list updates only the
//! cells that changed: no re-flattening, no full upload), and a frame is
//! cast after each batch. Frames stay on the device, and while the device
//! casts one the host classifies the next batch and prepares its update
//! (`Gpu::cast_on_device_while`), so the two overlap. The last frame is
//! read back and written as a PNG.
//!
//! ```text
//! cargo run --release -p cast-vulkan --example machining_job -- drill:500 50 job.png
//! ```
//!
//! Arguments: scene (a generator, default `drill:500`), volumes per batch
//! (default 50), output PNG (default `job.png`).

use cast_vulkan::{Gpu, Settings};
use classify::ClassifiedGrid;
use grid::{generate, io, Camera, GridBuilder, Precision};
use std::path::Path;
use std::time::Instant;

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let spec = args.first().map(String::as_str).unwrap_or("drill:500");
    let batch: u32 = match args.get(1) {
        Some(s) => s
            .parse()
            .map_err(|_| format!("`{s}` is not a batch size"))?,
        None => 50,
    };
    let out = args.get(2).map(String::as_str).unwrap_or("job.png");
    let threads = std::thread::available_parallelism().map_or(1, |n| n.get());

    let scene = generate::generate(spec)?;
    // The grid over the stock; no volume classified yet.
    let mut cg = ClassifiedGrid::new(&scene, GridBuilder::new(&scene).shape()?);
    let mut gpu = Gpu::new(&Settings::default())?;
    println!("{}", gpu.info());
    gpu.upload_live::<f32>(&scene, &cg)?;

    let camera = Camera::default();
    let volumes = scene.structure_count() as u32;
    let mut shown = 0; // the volumes the next frame shows
    let mut next = 1; // the first volume not classified yet
    loop {
        let t = Instant::now();
        // The frame of the volumes before `shown`; meanwhile the next
        // batch is classified and its update prepared on the host.
        let (frame, classified) =
            gpu.cast_on_device_while("vk-single", Precision::F32, &camera, |host| {
                if next >= volumes {
                    return Ok(None);
                }
                let end = (next + batch.max(1)).min(volumes);
                let changes = cg.add_volumes(&scene, next..end, threads);
                host.prepare_update::<f32>(&scene, &cg, &changes.cells)?;
                Ok::<_, cast_vulkan::VkError>(Some((end, changes.cells.len())))
            })?;
        println!(
            "{:>6} volumes: cast {:.2} ms, {:.2} ms since the last frame",
            shown,
            frame.cast_ms,
            t.elapsed().as_secs_f64() * 1e3
        );
        let Some((end, cells)) = classified? else {
            break;
        };
        // Stages the prepared update; the next frame's submission copies
        // it first. A pool that filled up is uploaded again whole, with
        // room to grow (geometric: rare once the scene has its size).
        let update = gpu
            .finish_update::<f32>(&scene, &cg)?
            .expect("an update was prepared");
        println!(
            "        +{} volumes: {cells} cells, update {:.2} ms{}",
            end - next,
            update.ms,
            if update.rebuilt {
                ", buffers rebuilt"
            } else {
                ""
            },
        );
        next = end;
        shown = end - 1;
    }
    let hits = gpu.read_hits(&camera)?;
    io::write_png(
        Path::new(out),
        hits.width,
        hits.height,
        &hits.shade(&scene, &camera),
    )?;
    println!("{out}: {} of {} pixels hit", hits.hit_count(), hits.len());
    Ok(())
}
