//! `cargo xtask bench`: every scene × caster × precision, timed and checked
//! against the exact reference, written as JSON, a markdown table, SVG
//! charts and (for a full run) `bench/RESULTS.md`.

use crate::args::{self, Args, Arity};
use crate::render::{cpu_device, peak_rss_bytes};
use anyhow::{bail, Context, Result};
use bench::plot::{chart, Scale, Series};
use cast_cpu::verify::accuracy::{allowance, compare, trace_grazing, Allowance, Tolerance};
use cast_cpu::verify::reference::Reference;
use cast_cpu::{CastOptions, Flat, GridNeed};
use classify::ClassifiedGrid;
use grid::{Camera, Cover, GridBuilder, HitBuffer, Precision, Scene};
use serde_json::{json, Value};
use std::path::{Path, PathBuf};
use std::time::Instant;

const FLAGS: &[(&str, Arity)] = &[
    ("quick", Arity::Switch),
    ("scene", Arity::Many),
    ("caster", Arity::Many),
    ("precision", Arity::Many),
    ("frames", Arity::One),
    ("size", Arity::One),
    ("out", Arity::One),
    ("threads", Arity::One),
    ("scaling", Arity::Switch),
];

const FULL_SCENES: &[&str] = &[
    "menger:3",
    "menger:4",
    "menger:5",
    "menger:6",
    "menger-flush:5",
    "drill:1000",
    "random:1000:1",
];
const QUICK_SCENES: &[&str] = &["menger:3", "menger:4", "drill:200", "random:200:1"];
/// The casters the table times: the CPU counting casters on a grid or a
/// BVH (not the oracle, which is the reference).
fn table_casters() -> Vec<String> {
    crate::casters::all()
        .filter(|c| !c.device && c.counting && c.grid != crate::casters::GridNeed::None)
        .map(|c| c.name.to_string())
        .collect()
}
/// A caster whose first frame takes longer than this is timed once.
const SLOW_FRAME_MS: f64 = 10_000.0;
/// Holes added one by one for the update timings.
const UPDATE_HOLES: usize = 20;

fn ms(t: Instant) -> f64 {
    t.elapsed().as_secs_f64() * 1e3
}

fn median(mut v: Vec<f64>) -> f64 {
    v.sort_by(f64::total_cmp);
    let n = v.len();
    if n % 2 == 1 {
        v[n / 2]
    } else {
        (v[n / 2 - 1] + v[n / 2]) / 2.0
    }
}

/// The scene list: generators and the scene files of `bench/scenes/`.
fn scenes(a: &Args, root: &Path) -> Result<Vec<String>> {
    let given = a.all("scene");
    if !given.is_empty() {
        return Ok(given);
    }
    let mut list: Vec<String> = if a.has("quick") {
        QUICK_SCENES
    } else {
        FULL_SCENES
    }
    .iter()
    .map(|s| s.to_string())
    .collect();
    if !a.has("quick") {
        let dir = root.join("bench/scenes");
        let mut files: Vec<PathBuf> = std::fs::read_dir(&dir)
            .with_context(|| format!("reading {}", dir.display()))?
            .filter_map(|e| e.ok().map(|e| e.path()))
            .filter(|p| p.extension().is_some_and(|x| x == "toml"))
            .collect();
        files.sort();
        list.extend(files.iter().map(|p| p.display().to_string()));
    }
    Ok(list)
}

/// The reference of a scene: a full frame for Menger scenes (analytic),
/// else the oracle on every `stride`-th pixel of every `stride`-th row.
struct RefFrame {
    name: String,
    hits: HitBuffer,
    allowance: Allowance,
    /// Pixels compared (all, or the subset).
    mask: Vec<bool>,
}

fn reference(scene: &Scene, camera: &Camera, threads: usize, extent: f64) -> RefFrame {
    let r = Reference::for_scene(scene, camera);
    let n = camera.width as usize * camera.height as usize;
    if matches!(r, Reference::Menger { .. }) {
        let hits = r.frame(camera, threads);
        let allowance = allowance(
            &r,
            camera,
            &Tolerance::new(Precision::F32, camera, extent),
            threads,
        );
        return RefFrame {
            name: "menger-exact".into(),
            hits,
            allowance,
            mask: vec![true; n],
        };
    }
    // Oracle subset: about 4000 rays.
    let stride = ((n as f64 / 4000.0).sqrt().ceil() as u32).max(1);
    let sub = Camera {
        width: camera.width.div_ceil(stride),
        height: camera.height.div_ceil(stride),
        ..*camera
    };
    // The subset's rays are the full image's rays at (stride·i + o, stride·j + o):
    // cast them individually through the reference.
    let f = camera.frame();
    let mut hits = HitBuffer::new(camera.width, camera.height);
    let mut allowance = Allowance::none(n);
    let mut mask = vec![false; n];
    let pixels: Vec<(u32, u32)> = (0..sub.height)
        .flat_map(|j| {
            (0..sub.width).map(move |i| (i * stride + stride / 2, j * stride + stride / 2))
        })
        .filter(|&(i, j)| i < camera.width && j < camera.height)
        .collect();
    let tol = Tolerance::new(Precision::F32, camera, extent);
    let results: Vec<(usize, Option<grid::Hit>, bool, f64)> = std::thread::scope(|s| {
        let chunks: Vec<_> = pixels
            .chunks(pixels.len().div_ceil(threads).max(1))
            .collect();
        let handles: Vec<_> = chunks
            .into_iter()
            .map(|chunk| {
                let r = &r;
                s.spawn(move || {
                    chunk
                        .iter()
                        .map(|&(i, j)| {
                            let (h, g, o) = trace_grazing(r, camera, &tol, &camera.ray(i, j));
                            ((j * camera.width + i) as usize, h, g, o)
                        })
                        .collect::<Vec<_>>()
                })
            })
            .collect();
        handles
            .into_iter()
            .flat_map(|h| h.join().expect("reference worker"))
            .collect()
    });
    for (k, h, g, o) in results {
        mask[k] = true;
        allowance.grazing[k] = g;
        allowance.oblique[k] = o as f32;
        if let Some(h) = h {
            let d = f.ray_dir(
                camera.width,
                camera.height,
                (k % camera.width as usize) as u32,
                (k / camera.width as usize) as u32,
            );
            hits.set(k, Some(h), f.cos_f(d), camera);
        }
    }
    RefFrame {
        name: format!("cpu-oracle (1/{} of the pixels)", stride * stride),
        hits,
        allowance,
        mask,
    }
}

/// Restricts a hit buffer to the compared pixels (the others become
/// misses in both).
fn masked(h: &HitBuffer, mask: &[bool]) -> HitBuffer {
    let mut out = h.clone();
    for (k, &m) in mask.iter().enumerate() {
        if !m {
            out.triangle[k] = u32::MAX;
            out.t[k] = f32::INFINITY;
        }
    }
    out
}

/// Runs `bench`.
pub fn run(argv: &[String]) -> Result<()> {
    let a = Args::parse(argv, FLAGS)?;
    let root = Path::new(env!("CARGO_MANIFEST_DIR"))
        .parent()
        .expect("workspace root")
        .to_path_buf();
    let quick = a.has("quick");
    let threads = a
        .parse_opt::<usize>("threads")?
        .unwrap_or_else(|| std::thread::available_parallelism().map_or(1, |n| n.get()));
    let frames: usize = a.parse_opt("frames")?.unwrap_or(if quick { 3 } else { 5 });
    if frames == 0 {
        bail!("--frames must be at least 1");
    }
    let (w, h) = match a.get("size") {
        Some(s) => args::size(s)?,
        None if quick => (512, 384),
        None => (1024, 768),
    };
    let casters: Vec<String> = match a.all("caster") {
        c if c.is_empty() => table_casters(),
        c => c,
    };
    for c in &casters {
        if cast_cpu::find(c).is_none() {
            bail!("{}", cast_cpu::CastError::UnknownCaster(c.clone()));
        }
    }
    let precisions: Vec<Precision> = match a.all("precision") {
        p if p.is_empty() => vec![Precision::F32, Precision::F64],
        p => p
            .iter()
            .map(|s| s.parse().map_err(anyhow::Error::msg))
            .collect::<Result<_>>()?,
    };
    let filtered =
        !a.all("scene").is_empty() || !a.all("caster").is_empty() || !a.all("precision").is_empty();
    let out_dir = a
        .get("out")
        .map(PathBuf::from)
        .unwrap_or_else(|| root.join("target/bench"));
    std::fs::create_dir_all(&out_dir)?;
    let machine = cpu_device(threads);
    if a.has("scaling") {
        let table = crate::scaling::run(&out_dir, quick, &machine)?;
        print!("{table}");
        eprintln!("[bench] scaling results in {}", out_dir.display());
        return Ok(());
    }
    let mut records: Vec<Value> = Vec::new();
    let mut updates: Vec<Value> = Vec::new();
    for spec in scenes(&a, &root)? {
        let t = Instant::now();
        let (scene, job) =
            crate::render::load_scene_job(&Args::parse(std::slice::from_ref(&spec), &[])?)?;
        // A machining job's moves (before arcs are split), else none.
        let moves = job.as_ref().map(|j| j.moves);
        let load_ms = ms(t);
        let camera = Camera {
            width: w,
            height: h,
            ..scene.camera.unwrap_or_default()
        };
        let extent = scene.bounds().extent().max_element();
        eprintln!(
            "[bench] {}: {} structures, {} triangles",
            scene.name,
            scene.structure_count(),
            scene.triangle_count()
        );
        let t = Instant::now();
        let rf = reference(&scene, &camera, threads, extent);
        eprintln!("[bench]   reference {} in {:.0} ms", rf.name, ms(t));
        // Structures, built once per scene.
        let shape = GridBuilder::new(&scene).threads(threads).shape()?;
        let t = Instant::now();
        let mut cg = ClassifiedGrid::new(&scene, shape);
        cg.build_volumes(&scene, 1..scene.structure_count() as u32, threads, &|_| {});
        let classify_ms = ms(t);
        let stats = cg.stats();
        let needs_complete = casters.iter().any(|c| c == "cpu-boolean");
        let t = Instant::now();
        let complete = if needs_complete {
            Some(
                GridBuilder::new(&scene)
                    .threads(threads)
                    .cover(Cover::All)
                    .build()?,
            )
        } else {
            None
        };
        let complete_ms = ms(t);
        let t = Instant::now();
        let bvh = casters
            .iter()
            .any(|c| c == "cpu-bvh")
            .then(|| cast_cpu::casters::bvh::BvhScene::build(&scene));
        let bvh_ms = ms(t);
        for &p in &precisions {
            let t = Instant::now();
            let flat = Flat::new(&scene, &cg, p);
            let flatten_ms = ms(t);
            let t = Instant::now();
            let flat_complete = complete.as_ref().map(|g| Flat::new(&scene, g, p));
            let flatten_complete_ms = ms(t);
            for caster in &casters {
                let info = cast_cpu::find(caster).expect("checked");
                let (build_ms, host_bytes) = match info.grid {
                    GridNeed::Classified => (classify_ms + flatten_ms, stats.bytes + flat.bytes()),
                    GridNeed::Complete => (
                        complete_ms + flatten_complete_ms,
                        flat_complete.as_ref().map_or(0, |f| f.bytes()),
                    ),
                    GridNeed::Bvh => (bvh_ms, bvh.as_ref().map_or(0, |b| b.bytes())),
                    GridNeed::None => (0.0, 0),
                };
                let cast_once = || -> Result<HitBuffer> {
                    Ok(match info.grid {
                        GridNeed::Bvh => cast_cpu::cast_bvh(
                            &scene,
                            bvh.as_ref().expect("built"),
                            p,
                            &camera,
                            threads,
                        )?,
                        GridNeed::Complete => cast_cpu::cast_with(
                            caster,
                            &scene,
                            flat_complete.as_ref(),
                            p,
                            &camera,
                            threads,
                            &CastOptions::default(),
                        )?,
                        _ => cast_cpu::cast_with(
                            caster,
                            &scene,
                            Some(&flat),
                            p,
                            &camera,
                            threads,
                            &CastOptions::default(),
                        )?,
                    })
                };
                let t = Instant::now();
                let mut hits = cast_once()?;
                let first = ms(t);
                let mut times = vec![first];
                if first < SLOW_FRAME_MS {
                    times.clear();
                    for _ in 0..frames {
                        let t = Instant::now();
                        hits = cast_once()?;
                        times.push(ms(t));
                    }
                }
                let tol = Tolerance::new(p, &camera, extent);
                let acc = compare(
                    &masked(&hits, &rf.mask),
                    &masked(&rf.hits, &rf.mask),
                    &tol,
                    Some(&rf.allowance),
                );
                let compared = rf.mask.iter().filter(|&&m| m).count();
                let median_ms = median(times.clone());
                let min_ms = times.iter().copied().fold(f64::INFINITY, f64::min);
                eprintln!(
                    "[bench]   {caster:<12} {p}: {median_ms:8.1} ms (min {min_ms:.1}), {} wrong / {} grazing of {compared}",
                    acc.wrong, acc.grazing
                );
                records.push(json!({
                    "scene": scene.name, "caster": caster, "precision": p.name(), "machine": machine,
                    "device": machine, "width": w, "height": h, "moves": moves,
                    "structures": scene.structure_count(),
                    "triangles": scene.triangle_count(), "grid": shape.dims, "cell_refs": stats.cell_refs,
                    "load_ms": load_ms, "build_ms": build_ms, "classify_ms": classify_ms,
                    "flatten_ms": flatten_ms, "upload_ms": null, "frame_ms_median": median_ms,
                    "frame_ms_min": min_ms, "frames": times.len(),
                    "rays_per_s": (w as f64 * h as f64) / (median_ms / 1e3), "host_bytes": host_bytes,
                    "device_bytes": 0, "peak_rss_bytes": peak_rss_bytes(), "reference": rf.name,
                    "compared_pixels": compared, "wrong_pixels": acc.wrong,
                    "wrong_percent": 100.0 * acc.wrong as f64 / compared.max(1) as f64,
                    "grazing_pixels": acc.grazing, "wrong_grazing_pixels": acc.wrong_grazing,
                }));
            }
        }
        // Updates: one drill hole at a time into the classified grid and the BVH.
        let mut scene2 = scene.clone();
        let mut cg2 = cg;
        let mut bvh2 = bvh;
        let (mut grid_t, mut bvh_t) = (Vec::new(), Vec::new());
        for hole in bench::holes(&scene, UPDATE_HOLES, 7) {
            let id = scene2.add_volume(hole, "hole")?;
            let t = Instant::now();
            cg2.add_volume(&scene2, id);
            grid_t.push(ms(t));
            if let Some(b) = bvh2.as_mut() {
                let t = Instant::now();
                b.add_structure(&scene2, id);
                bvh_t.push(ms(t));
            }
        }
        let t = Instant::now();
        let rebuilt = bvh2
            .is_some()
            .then(|| cast_cpu::casters::bvh::BvhScene::build(&scene2));
        let rebuild_ms = rebuilt.map(|_| ms(t));
        updates.push(json!({
            "scene": scene.name, "machine": machine, "moves": moves,
            "structures": scene.structure_count(), "triangles": scene.triangle_count(),
            "grid_add_volume_ms_median": median(grid_t),
            "bvh_insert_ms_median": (!bvh_t.is_empty()).then(|| median(bvh_t)),
            "bvh_rebuild_ms": rebuild_ms, "classify_all_ms": classify_ms,
        }));
    }
    let results = json!({ "machine": machine, "runs": records, "updates": updates });
    grid::io::write_file(
        &out_dir.join("results.json"),
        serde_json::to_string_pretty(&results)?.as_bytes(),
    )?;
    let table = markdown(&records, &updates);
    grid::io::write_file(&out_dir.join("results.md"), table.as_bytes())?;
    plots(&out_dir, &records, &updates)?;
    if !quick && !filtered {
        let results_md = root.join("bench/RESULTS.md");
        for svg in ["time_vs_error.svg", "time_vs_volumes.svg"] {
            grid::io::write_file(
                &root.join("bench").join(svg),
                &std::fs::read(out_dir.join(svg))?,
            )?;
        }
        // The GPU section comes from the device runs (bench/gpu/run.sh),
        // which this machine cannot repeat, and the CPU runs made by hand
        // from theirs: each kept from its own file.
        let kept = |f: &str| std::fs::read_to_string(root.join(f)).unwrap_or_default();
        let (cpu, gpu) = (kept("bench/cpu/RESULTS.md"), kept("bench/gpu/RESULTS.md"));
        let heading = format!("CPU: {machine} — {}, {}", commit(&root), utc_date());
        grid::io::write_file(
            &results_md,
            results_page(&heading, &table, &cpu, &gpu).as_bytes(),
        )?;
        eprintln!("[bench] wrote {}", results_md.display());
    }
    print!("{table}");
    eprintln!("[bench] results in {}", out_dir.display());
    Ok(())
}

fn f(v: &Value) -> String {
    match v.as_f64() {
        Some(x) if x >= 100.0 => format!("{x:.0}"),
        Some(x) if x >= 1.0 => format!("{x:.1}"),
        Some(x) => format!("{x:.3}"),
        None => "–".into(),
    }
}

fn markdown(records: &[Value], updates: &[Value]) -> String {
    let mut s = String::from(
        "| scene | caster | precision | build ms | frame ms (median) | min | Mrays/s | host MiB | wrong px | of | grazing |\n\
         | --- | --- | --- | ---: | ---: | ---: | ---: | ---: | ---: | ---: | ---: |\n",
    );
    for r in records {
        s += &format!(
            "| {} | {} | {} | {} | {} | {} | {:.2} | {:.1} | {} | {} | {} |\n",
            r["scene"].as_str().unwrap_or(""),
            r["caster"].as_str().unwrap_or(""),
            r["precision"].as_str().unwrap_or(""),
            f(&r["build_ms"]),
            f(&r["frame_ms_median"]),
            f(&r["frame_ms_min"]),
            r["rays_per_s"].as_f64().unwrap_or(0.0) / 1e6,
            r["host_bytes"].as_f64().unwrap_or(0.0) / (1u64 << 20) as f64,
            r["wrong_pixels"],
            r["compared_pixels"],
            r["grazing_pixels"],
        );
    }
    s += "\n| scene | moves | structures | triangles | classify all ms | add one volume ms (grid) | insert one volume ms (BVH) | rebuild ms (BVH) |\n| --- | ---: | ---: | ---: | ---: | ---: | ---: | ---: |\n";
    for u in updates {
        s += &format!(
            "| {} | {} | {} | {} | {} | {} | {} | {} |\n",
            u["scene"].as_str().unwrap_or(""),
            u["moves"].as_u64().map_or("–".into(), |m| m.to_string()),
            u["structures"],
            u["triangles"],
            f(&u["classify_all_ms"]),
            f(&u["grid_add_volume_ms_median"]),
            f(&u["bvh_insert_ms_median"]),
            f(&u["bvh_rebuild_ms"]),
        );
    }
    s
}

fn plots(dir: &Path, records: &[Value], updates: &[Value]) -> Result<()> {
    use std::collections::BTreeMap;
    let mut err_series: BTreeMap<String, Vec<(f64, f64)>> = BTreeMap::new();
    let mut vol_series: BTreeMap<String, Vec<(f64, f64)>> = BTreeMap::new();
    for r in records {
        let key = format!(
            "{} {}",
            r["caster"].as_str().unwrap_or(""),
            r["precision"].as_str().unwrap_or("")
        );
        let ms = r["frame_ms_median"].as_f64().unwrap_or(f64::NAN);
        err_series
            .entry(key.clone())
            .or_default()
            .push((ms, r["wrong_percent"].as_f64().unwrap_or(0.0)));
        if r["scene"]
            .as_str()
            .is_some_and(|s| s.starts_with("menger:"))
        {
            vol_series
                .entry(format!("frame {key}"))
                .or_default()
                .push((r["structures"].as_f64().unwrap_or(0.0), ms));
        }
    }
    for u in updates.iter().filter(|u| {
        u["scene"]
            .as_str()
            .is_some_and(|s| s.starts_with("menger:"))
    }) {
        let n = u["structures"].as_f64().unwrap_or(0.0);
        for (name, key) in [
            ("update grid add_volume", "grid_add_volume_ms_median"),
            ("update BVH insert", "bvh_insert_ms_median"),
            ("update BVH rebuild", "bvh_rebuild_ms"),
            ("classify all", "classify_all_ms"),
        ] {
            if let Some(v) = u[key].as_f64() {
                vol_series.entry(name.into()).or_default().push((n, v));
            }
        }
    }
    let to_series = |m: BTreeMap<String, Vec<(f64, f64)>>| {
        m.into_iter()
            .map(|(name, points)| Series { name, points })
            .collect::<Vec<_>>()
    };
    chart(
        &dir.join("time_vs_error.svg"),
        "run time against error (all scenes)",
        ("frame time, ms", Scale::Log),
        ("wrong pixels outside the grazing set, %", Scale::Linear),
        &to_series(err_series),
    )?;
    chart(
        &dir.join("time_vs_volumes.svg"),
        "menger:L — frame and update time against the number of volumes",
        ("structures", Scale::Log),
        ("time, ms", Scale::Log),
        &to_series(vol_series),
    )?;
    Ok(())
}

/// The short hash of `root`'s checked-out commit (`+` when the tree has
/// changes), or "no commit" outside a git checkout.
fn commit(root: &Path) -> String {
    let git = |args: &[&str]| {
        std::process::Command::new("git")
            .args(args)
            .current_dir(root)
            .output()
            .ok()
            .filter(|o| o.status.success())
            .map(|o| String::from_utf8_lossy(&o.stdout).trim().to_string())
    };
    match git(&["rev-parse", "--short", "HEAD"]) {
        Some(hash) => {
            let dirty = git(&["status", "--porcelain", "--untracked-files=no"])
                .is_some_and(|s| !s.is_empty());
            format!("commit {hash}{}", if dirty { "+" } else { "" })
        }
        None => "no commit".into(),
    }
}

/// Today's date (UTC) as YYYY-MM-DD, from the days since 1970 (Howard
/// Hinnant's civil-from-days; no date crate for one line of a page).
fn utc_date() -> String {
    let secs = std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map_or(0, |d| d.as_secs()) as i64;
    date_of(secs)
}

/// The UTC date of `secs` seconds after 1970-01-01.
fn date_of(secs: i64) -> String {
    let z = secs.div_euclid(86_400) + 719_468;
    let era = z.div_euclid(146_097);
    let doe = z - era * 146_097;
    let yoe = (doe - doe / 1460 + doe / 36_524 - doe / 146_096) / 365;
    let doy = doe - (365 * yoe + yoe / 4 - yoe / 100);
    let mp = (5 * doy + 2) / 153;
    let d = doy - (153 * mp + 2) / 5 + 1;
    let m = if mp < 10 { mp + 3 } else { mp - 9 };
    let y = yoe + era * 400 + i64::from(m <= 2);
    format!("{y:04}-{m:02}-{d:02}")
}

fn results_page(heading: &str, table: &str, cpu: &str, gpu: &str) -> String {
    format!(
        "<!-- @generated by `cargo xtask bench` (full run) from its CPU run, bench/cpu/RESULTS.md and bench/gpu/RESULTS.md: do not edit by hand. -->\n\
# Benchmark results\n\n\
Regenerate with `cargo xtask bench` (a full run writes this file; charts and\n\
JSON are in `target/bench/`; the CPU runs by hand are `bench/cpu/RESULTS.md`, the GPU section\n\
`bench/gpu/RESULTS.md`). 1024×768, docs/CONVENTIONS.md's benchmark camera\n\
(the scene files' own cameras for `bench/scenes/`), median of 5 frames after\n\
one warm-up frame (a caster whose first frame exceeds 10 s is timed once).\n\
Wrong pixels: against the analytic sponge (Menger scenes, every pixel) or\n\
`cpu-oracle` (other scenes, a regular subset of pixels), outside the\n\
grazing set; see `cast_cpu::verify::accuracy`.\n\n\
## {heading}\n\n{table}\n\
![run time against error](time_vs_error.svg)\n\n\
![time against the number of volumes](time_vs_volumes.svg)\n\n\
{cpu}{gpu}\
## The thesis (2013), for comparison\n\n\
GTX 660 (OpenCL) and a quad-core i7 (CPU packet caster), 1024×768, ms:\n\n\
| caster | precision | Menger sponge 5 | cylinder head | multi impeller |\n\
| --- | --- | ---: | ---: | ---: |\n\
| SingleBooleanCell (GPU) | single | 40.7 | 25.7 | 114 |\n\
| SingleBooleanCell (GPU) | double | 159.9 | 72.5 | 653.7 |\n\
| SinglePrimaryBooleanCell (GPU) | single | 41.6 | 25.6 | 123.2 |\n\
| SinglePrimaryBooleanCell (GPU) | double | 258.5 | 82.5 | 955.7 |\n\
| Packet CPU AVX | single | 715.4 | 67.9 | 914.1 |\n\
| Packet CPU AVX | double | 165.8 | 44.9 | 316 |\n\
| complete update | | 11071 | 130 | 10455 |\n\n\
Menger sponge 5 at 100³ after classification (thesis): 9 582 636 cell\n\
triangles, 498 480 outside, 501 520 surface, 0 inside cells; level 6 did\n\
not fit in memory.\n"
    )
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn dates_of_known_instants() {
        assert_eq!(date_of(0), "1970-01-01");
        assert_eq!(date_of(951_782_400), "2000-02-29");
        assert_eq!(date_of(1_797_984_000), "2026-12-23");
        assert_eq!(date_of(1_797_984_000 - 1), "2026-12-22");
    }

    /// The page keeps the sections it cannot repeat: the CPU runs made by
    /// hand, then the GPU runs, after the run's own table, each whole.
    #[test]
    fn the_results_page_keeps_the_runs_by_hand_and_the_gpu_runs() {
        let cpu = "## CPU measurements\n\n### a run by hand\n\n| a |\n\n";
        let gpu = "## GPU results\n\n### a device run\n\n";
        let page = results_page("CPU: here", "| table |\n", cpu, gpu);
        let at = |s: &str| page.find(s).unwrap_or_else(|| panic!("{s:?} missing"));
        assert!(at("## CPU: here") < at("| table |"));
        assert!(at("| table |") < at(cpu));
        assert!(at(cpu) < at(gpu));
        assert!(at(gpu) < at("## The thesis (2013)"));
    }
}
