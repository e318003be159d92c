//! `cargo xtask bench --scaling`: how the build (classification and
//! flattening) grows with the worker threads and with the number of
//! volumes — the wait before a job's first picture, as a user sees it
//! grow. Writes `scaling.json`, `scaling.md`, `build_vs_threads.svg` and
//! `build_vs_volumes.svg`.

use anyhow::Result;
use bench::plot::{chart, Scale, Series};
use classify::ClassifiedGrid;
use grid::flat::FlatGrid;
use grid::{generate::generate, GridBuilder};
use serde_json::{json, Value};
use std::path::Path;
use std::time::Instant;

/// Thread counts tried (those up to the machine's cores, and its count).
const THREADS: &[usize] = &[1, 2, 4, 8, 16];
/// Volume counts of `random:N:1` (about 150 triangles each).
const VOLUMES: &[usize] = &[1_000, 3_500, 14_000, 28_000, 56_000, 112_000];
const QUICK_VOLUMES: &[usize] = &[100, 300, 1_000];

fn ms(t: Instant) -> f64 {
    t.elapsed().as_secs_f64() * 1e3
}

/// One build of `spec` on `threads` workers (the classification's and the
/// flattening's pool alike): generation, classification, f32 flattening.
fn build(spec: &str, threads: usize) -> Result<Value> {
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(threads)
        .build()?;
    pool.install(|| {
        let t = Instant::now();
        let scene = generate(spec)?;
        let load_ms = ms(t);
        let shape = GridBuilder::new(&scene).threads(threads).shape()?;
        let t = Instant::now();
        let mut cg = ClassifiedGrid::new(&scene, shape);
        cg.build_volumes(&scene, 1..scene.structure_count() as u32, threads, &|_| {});
        let classify_ms = ms(t);
        let t = Instant::now();
        let flat = FlatGrid::<f32>::new(&scene, &cg);
        let flatten_ms = ms(t);
        Ok(json!({
            "scene": spec, "threads": threads,
            "structures": scene.structure_count(), "triangles": scene.triangle_count(),
            "cell_refs": flat.ref_tris.len(), "grid": shape.dims,
            "load_ms": load_ms, "classify_ms": classify_ms, "flatten_ms": flatten_ms,
            "build_ms": classify_ms + flatten_ms,
        }))
    })
}

/// Runs the scaling measurements into `out_dir`; returns the markdown table.
pub fn run(out_dir: &Path, quick: bool, machine: &str) -> Result<String> {
    let cores = std::thread::available_parallelism().map_or(1, |n| n.get());
    let mut threads: Vec<usize> = THREADS.iter().copied().filter(|&t| t <= cores).collect();
    if !threads.contains(&cores) {
        threads.push(cores);
    }
    let thread_scene = if quick { "menger:3" } else { "menger:5" };
    let mut by_threads = Vec::new();
    for &t in &threads {
        let r = build(thread_scene, t)?;
        eprintln!(
            "[scaling] {thread_scene} on {t} threads: {:.0} ms",
            r["build_ms"]
        );
        by_threads.push(r);
    }
    let mut by_volumes = Vec::new();
    for &n in if quick { QUICK_VOLUMES } else { VOLUMES } {
        let spec = format!("random:{n}:1");
        let r = build(&spec, cores)?;
        eprintln!(
            "[scaling] {spec} on {cores} threads: {:.0} ms",
            r["build_ms"]
        );
        by_volumes.push(r);
    }
    let results = json!({ "machine": machine, "by_threads": by_threads, "by_volumes": by_volumes });
    grid::io::write_file(
        &out_dir.join("scaling.json"),
        serde_json::to_string_pretty(&results)?.as_bytes(),
    )?;
    let series = |rows: &[Value], x: &str| -> Vec<Series> {
        ["classify_ms", "flatten_ms", "build_ms"]
            .iter()
            .map(|k| Series {
                name: k.trim_end_matches("_ms").to_string(),
                points: rows
                    .iter()
                    .map(|r| (r[x].as_f64().unwrap_or(0.0), r[*k].as_f64().unwrap_or(0.0)))
                    .collect(),
            })
            .collect()
    };
    chart(
        &out_dir.join("build_vs_threads.svg"),
        &format!("{thread_scene}: build against worker threads ({machine})"),
        ("threads", Scale::Log),
        ("ms", Scale::Log),
        &series(&by_threads, "threads"),
    )?;
    chart(
        &out_dir.join("build_vs_volumes.svg"),
        &format!("random:N:1 on {cores} threads: build against volumes ({machine})"),
        ("volumes", Scale::Log),
        ("ms", Scale::Log),
        &series(&by_volumes, "structures"),
    )?;
    let mut md = String::from(
        "| scene | threads | volumes | triangles | refs | classify ms | flatten ms | build ms |\n| --- | ---: | ---: | ---: | ---: | ---: | ---: | ---: |\n",
    );
    for r in by_threads.iter().chain(&by_volumes) {
        md.push_str(&format!(
            "| `{}` | {} | {} | {} | {} | {:.0} | {:.0} | {:.0} |\n",
            r["scene"].as_str().unwrap_or(""),
            r["threads"],
            r["structures"].as_u64().unwrap_or(0) - 1,
            r["triangles"],
            r["cell_refs"],
            r["classify_ms"].as_f64().unwrap_or(0.0),
            r["flatten_ms"].as_f64().unwrap_or(0.0),
            r["build_ms"].as_f64().unwrap_or(0.0),
        ));
    }
    grid::io::write_file(&out_dir.join("scaling.md"), md.as_bytes())?;
    Ok(md)
}
