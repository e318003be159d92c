//! `cargo xtask stress`: the numerical stress suite (`cast_cpu::verify::stress`'s
//! cases) on this machine's casters — the CPU ones and, where a Vulkan
//! device opens, the Vulkan ones on it — against the exact reference, one
//! row per case, caster and precision, each held to the case's bound
//! (`stress::Case::allowed`). The tests run the same cases on lavapipe;
//! this command runs them on any device (a real GPU's compiler contracts
//! and orders the shaders' arithmetic its own way).

use crate::args::{Args, Arity};
use anyhow::{anyhow, bail, Result};
use cast_cpu::ray::tri::TriTest;
use cast_cpu::verify::stress;
use cast_cpu::verify::tester::Tester;
use cast_cpu::{Flat, GridNeed};
use cast_vulkan::TriangleTest;
use classify::ClassifiedGrid;
use grid::flat::FlatGrid;
use grid::PrecisionMode;
use grid::{Cover, GridBuilder, Precision};
use std::time::Instant;

const FLAGS: &[(&str, Arity)] = &[
    ("caster", Arity::Many),
    ("case", Arity::Many),
    ("device", Arity::One),
    ("set", Arity::Many),
    ("on-device", Arity::Switch),
    ("threads", Arity::One),
    ("list", Arity::Switch),
    ("json", Arity::Switch),
];

/// The casters the suite runs on `device` (or the CPU): the counting ones
/// that cast through a grid or none (`cpu-bvh` casts on a BVH), in
/// registry order.
fn suite(device: bool) -> Vec<&'static str> {
    crate::casters::all()
        .filter(|c| c.device == device && c.counting && c.grid != GridNeed::Bvh)
        .map(|c| c.name)
        .collect()
}

/// The grid a CPU caster casts on (`None` for a Vulkan one).
fn cpu_grid(caster: &str) -> Option<GridNeed> {
    cast_cpu::find(caster).map(|c| c.grid)
}

/// Whether `caster` runs on a Vulkan device.
fn on_vulkan(caster: &str) -> bool {
    crate::casters::find(caster).is_some_and(|c| c.device)
}

/// One way a caster runs a case: its label, how (f64, f32, adaptive) and
/// the triangle test (`Auto`: the caster's default; the CPU casters take
/// it as watertight, as `render` does).
#[derive(Clone, Copy)]
struct Run {
    label: &'static str,
    mode: PrecisionMode,
    test: TriangleTest,
}

impl Run {
    /// The precision the frame is cast and checked in (adaptive: f32).
    fn precision(&self) -> Precision {
        if self.mode == PrecisionMode::F64 {
            Precision::F64
        } else {
            Precision::F32
        }
    }
}

/// The runs of `caster`: f64 and f32; adaptive where the caster has it
/// (the CPU ones with either triangle test, a Vulkan one with the
/// automatic test, the default Vulkan caster with the watertight one too).
fn runs(caster: &str) -> Vec<Run> {
    let run = |label, mode, test| Run { label, mode, test };
    let mut v = vec![
        run("f64", PrecisionMode::F64, TriangleTest::Auto),
        run("f32", PrecisionMode::F32, TriangleTest::Auto),
    ];
    let Some(c) = crate::casters::find(caster).filter(|c| c.adaptive) else {
        return v;
    };
    if !c.device {
        v.push(run(
            "adaptive watertight",
            PrecisionMode::Adaptive,
            TriangleTest::Watertight,
        ));
        v.push(run(
            "adaptive moller-trumbore",
            PrecisionMode::Adaptive,
            TriangleTest::MollerTrumbore,
        ));
        return v;
    }
    v.push(run("adaptive", PrecisionMode::Adaptive, TriangleTest::Auto));
    if caster == cast_vulkan::DEFAULT_CASTER {
        v.push(run(
            "adaptive watertight",
            PrecisionMode::Adaptive,
            TriangleTest::Watertight,
        ));
    }
    v
}

/// Runs `stress`.
pub fn run(argv: &[String]) -> Result<()> {
    let a = Args::parse(argv, FLAGS)?;
    if !a.positional.is_empty() {
        bail!(
            "stress takes no positional argument (got `{}`)",
            a.positional.join(" ")
        );
    }
    let json = a.has("json");
    let all_cases = stress::cases();
    if a.has("list") {
        for c in &all_cases {
            println!("{}", c.name);
        }
        return Ok(());
    }
    // Cases: every one, or those whose name contains one of --case's words.
    let wanted = a.all("case");
    let cases: Vec<_> = all_cases
        .into_iter()
        .filter(|c| wanted.is_empty() || wanted.iter().any(|w| c.name.contains(w.as_str())))
        .collect();
    if cases.is_empty() {
        bail!(
            "no stress case matches --case {} (`cargo xtask stress --list` names them)",
            wanted.join(" ")
        );
    }
    let threads: usize = match a.parse_opt::<usize>("threads")? {
        Some(0) => bail!("--threads must be at least 1"),
        Some(n) => n,
        None => std::thread::available_parallelism().map_or(1, |n| n.get()),
    };
    // Casters: the named ones (comma lists allowed), else every CPU one and
    // the Vulkan ones where a device opens.
    let named: Vec<String> = a
        .all("caster")
        .iter()
        .flat_map(|s| s.split(',').map(str::to_string))
        .filter(|s| !s.is_empty())
        .collect();
    let (cpu, vk) = (suite(false), suite(true));
    for c in &named {
        if !cpu.contains(&c.as_str()) && !vk.contains(&c.as_str()) {
            bail!(
                "--caster {c}: the stress suite runs the counting casters {} {}",
                cpu.join(" "),
                vk.join(" ")
            );
        }
    }
    let wants_vk = named.is_empty() || named.iter().any(|c| on_vulkan(c));
    let mut gpu = None;
    if wants_vk {
        let mut s = cast_vulkan::Settings::default();
        if let Some(d) = a.get("device") {
            s.set("device", d)?;
        }
        for kv in a.all("set") {
            s.parse(&kv)?;
        }
        match cast_vulkan::Gpu::new(&s) {
            Ok(g) => {
                eprintln!("stress: vulkan: {}", g.info());
                gpu = Some(g);
            }
            Err(e) if named.is_empty() => {
                eprintln!("stress: no Vulkan device ({e}): the CPU casters only");
            }
            Err(e) => return Err(anyhow!(e).context("the Vulkan casters need a device")),
        }
    }
    let casters: Vec<&str> = if named.is_empty() {
        cpu.iter()
            .chain(if gpu.is_some() { &vk[..] } else { &[] })
            .copied()
            .collect()
    } else {
        named.iter().map(String::as_str).collect()
    };
    let on_device = a.has("on-device");
    let start = Instant::now();
    let (mut rows, mut failed) = (0usize, Vec::new());
    for (k, case) in cases.iter().enumerate() {
        eprintln!("stress: case {}/{}: {}", k + 1, cases.len(), case.name);
        let t = Tester::new(case.scene.clone(), case.camera);
        let shape = GridBuilder::new(&case.scene).shape()?;
        let mut cg = ClassifiedGrid::new(&case.scene, shape);
        cg.build_volumes(
            &case.scene,
            1..case.scene.structure_count() as u32,
            threads,
            &|_| {},
        );
        let needs = |device: bool| casters.iter().any(|&c| on_vulkan(c) == device);
        // A complete grid (cpu-boolean's) keeps every triangle in every
        // cell it touches.
        let complete = |c: &str| cpu_grid(c) == Some(GridNeed::Complete);
        let all = if casters.iter().any(|&c| complete(c)) {
            Some(GridBuilder::new(&case.scene).cover(Cover::All).build()?)
        } else {
            None
        };
        let flats = if needs(false) {
            Some([Precision::F32, Precision::F64].map(|p| {
                let covered = all.as_ref().map(|g| Flat::new(&case.scene, g, p));
                (Flat::new(&case.scene, &cg, p), covered)
            }))
        } else {
            None
        };
        if let Some(g) = gpu.as_mut() {
            if needs(true) {
                g.upload_scene(&FlatGrid::<f32>::new(&case.scene, &cg))?;
                g.upload_scene(&FlatGrid::<f64>::new(&case.scene, &cg))?;
            }
        }
        for &caster in &casters {
            for r in runs(caster) {
                let hits = if on_vulkan(caster) {
                    let g = gpu.as_mut().expect("a Vulkan device for vk-*");
                    g.settings_mut().triangle_test = r.test;
                    if on_device {
                        g.cast_on_device(caster, r.mode, &case.camera)?;
                        g.read_hits(&case.camera)?
                    } else {
                        g.cast(caster, r.mode, &case.camera)?.hits
                    }
                } else {
                    let f = flats.as_ref().expect("flattened grids for cpu-*");
                    let slot = |p: Precision| &f[p.slot()];
                    let grid = |p: Precision| {
                        let (classified, covered) = slot(p);
                        if complete(caster) {
                            covered.as_ref().expect("the complete grid")
                        } else {
                            classified
                        }
                    };
                    let options = cast_cpu::CastOptions {
                        triangle_test: if r.test == TriangleTest::MollerTrumbore {
                            TriTest::MollerTrumbore
                        } else {
                            TriTest::Watertight
                        },
                        ..Default::default()
                    };
                    if r.mode == PrecisionMode::Adaptive {
                        let (Flat::F32(f32g), Flat::F64(f64g)) =
                            (grid(Precision::F32), grid(Precision::F64))
                        else {
                            unreachable!("the slots hold f32 then f64");
                        };
                        cast_cpu::cast_adaptive(
                            caster,
                            &case.scene,
                            f32g,
                            f64g,
                            &case.camera,
                            threads,
                            &options,
                        )?
                        .0
                    } else {
                        let flat =
                            (cpu_grid(caster) != Some(GridNeed::None)).then(|| grid(r.precision()));
                        cast_cpu::cast_with(
                            caster,
                            &case.scene,
                            flat,
                            r.precision(),
                            &case.camera,
                            threads,
                            &options,
                        )?
                    }
                };
                let acc = t.check(&hits, r.precision());
                let allowed = case.allowed(caster, r.mode);
                let ok = acc.wrong <= allowed;
                rows += 1;
                if !ok {
                    failed.push(format!(
                        "{}: {caster} {}: {} wrong, allowed {allowed}",
                        case.name, r.label, acc.wrong
                    ));
                }
                if json {
                    println!(
                        "{}",
                        serde_json::json!({
                            "case": case.name, "caster": caster, "run": r.label,
                            "wrong": acc.wrong, "hit_miss": acc.hit_miss, "depth": acc.depth,
                            "grazing": acc.grazing, "pixels": acc.pixels,
                            "allowed": allowed, "ok": ok,
                        })
                    );
                } else {
                    println!(
                        "{:<24} {:<12} {:<25} {:>4} wrong (allowed {:>2}){}",
                        case.name,
                        caster,
                        r.label,
                        acc.wrong,
                        allowed,
                        if ok { "" } else { "  OVER" }
                    );
                }
            }
        }
    }
    let device = gpu.as_ref().map(|g| g.info().to_string());
    if json {
        println!(
            "{}",
            serde_json::json!({
                "summary": true, "cases": cases.len(), "rows": rows,
                "over": failed.len(), "device": device,
                "on_device": on_device,
                "seconds": start.elapsed().as_secs_f64(),
            })
        );
    } else {
        println!(
            "{} cases, {rows} rows, {} over their bound ({:.1} s)",
            cases.len(),
            failed.len(),
            start.elapsed().as_secs_f64()
        );
    }
    if !failed.is_empty() {
        bail!(
            "{} of {rows} stress rows over their bound:\n{}",
            failed.len(),
            failed.join("\n")
        );
    }
    Ok(())
}
