//! `cargo xtask compare TEST.exr REF.exr`: the accuracy measure between two
//! hit buffers.

use crate::args::{self, Args, Arity};
use anyhow::{bail, Result};
use cast_cpu::verify::accuracy::{allowance, compare, Tolerance};
use cast_cpu::verify::reference::Reference;
use grid::{io, Precision};
use std::path::Path;

const FLAGS: &[(&str, Arity)] = &[
    ("precision", Arity::One),
    ("scene", Arity::One),
    ("threads", Arity::One),
    ("json", Arity::Switch),
];

/// Runs `compare`.
pub fn run(argv: &[String]) -> Result<()> {
    let a = Args::parse(argv, &args::flags(&[FLAGS, args::CAMERA_FLAGS]))?;
    let [test, reference] = a.positional.as_slice() else {
        bail!("usage: cargo xtask compare TEST.exr REF.exr [--precision f32|f64] [--scene SCENE]");
    };
    let test_hits = io::read_exr(Path::new(test))?;
    let ref_hits = io::read_exr(Path::new(reference))?;
    if (test_hits.width, test_hits.height) != (ref_hits.width, ref_hits.height) {
        bail!(
            "{test} is {}x{} but {reference} is {}x{}",
            test_hits.width,
            test_hits.height,
            ref_hits.width,
            ref_hits.height
        );
    }
    let precision: Precision = a.parse_opt("precision")?.unwrap_or_default();
    let threads = a
        .parse_opt::<usize>("threads")?
        .unwrap_or_else(|| std::thread::available_parallelism().map_or(1, |n| n.get()));
    let (tol, grazing) = match a.get("scene") {
        Some(spec) => {
            let scene_args = Args::parse(&[spec.to_string()], &[])?;
            let scene = crate::render::load_scene(&scene_args)?;
            let mut camera = crate::render::camera(&a, &scene)?;
            if a.get("size").is_none() {
                (camera.width, camera.height) = (test_hits.width, test_hits.height);
            }
            if (camera.width, camera.height) != (test_hits.width, test_hits.height) {
                bail!("--size does not match the images");
            }
            let extent = scene.bounds().extent().max_element();
            let r = Reference::for_scene(&scene, &camera);
            let g = allowance(
                &r,
                &camera,
                &Tolerance::new(Precision::F32, &camera, extent),
                threads,
            );
            (Tolerance::new(precision, &camera, extent), Some(g))
        }
        None => {
            // Without a scene: the tolerance needs a magnitude; take the
            // largest finite distance of the reference as `|eye| + E`.
            let m = ref_hits
                .t
                .iter()
                .filter(|t| t.is_finite())
                .fold(0.0f32, |m, &t| m.max(t));
            let c = grid::Camera::default();
            let mut tol = Tolerance::new(precision, &c, 0.0);
            tol.base = m as f64;
            (tol, None)
        }
    };
    let acc = compare(&test_hits, &ref_hits, &tol, grazing.as_ref());
    if a.has("json") {
        println!(
            "{}",
            serde_json::json!({
                "pixels": acc.pixels,
                "wrong_pixels": acc.wrong,
                "wrong_at": acc.listed_wrong_xy(test_hits.width),
                "wrong_percent": acc.wrong_percent(),
                "hit_miss": acc.hit_miss,
                "depth": acc.depth,
                "grazing_pixels": acc.grazing,
                "wrong_grazing_pixels": acc.wrong_grazing,
                "tolerance_rel": tol.rel,
            })
        );
    } else {
        println!(
            "{} pixels: {} wrong ({:.4} %: {} hit/miss, {} depth), {} grazing ({} of them differ)",
            acc.pixels,
            acc.wrong,
            acc.wrong_percent(),
            acc.hit_miss,
            acc.depth,
            acc.grazing,
            acc.wrong_grazing
        );
    }
    Ok(())
}
