//! The numerical stress suite (robustness issue) for the Vulkan casters on
//! whatever Vulkan the machine has (CI: lavapipe), with the validation
//! layer: the shared cases of `cast_cpu::verify::stress` against the exact
//! reference, every counting `vk-*` caster in f64 (exact), f32 (each
//! case's bound) and adaptive (exact; for vk-single with the default
//! triangle test and the watertight one).

use cast_cpu::verify::stress;
use cast_cpu::verify::tester::Tester;
use cast_vulkan::{Gpu, Settings, TriangleTest};
use classify::ClassifiedGrid;
use grid::flat::FlatGrid;
use grid::PrecisionMode;
use grid::{GridBuilder, Precision};

#[test]
fn every_stress_case_on_every_counting_vk_caster() {
    let mut g = Gpu::new(&Settings {
        validation: true,
        ..Settings::default()
    })
    .expect("a Vulkan device with the validation layer");
    let mut report = Vec::new();
    for case in stress::cases() {
        let shape = GridBuilder::new(&case.scene).shape().unwrap();
        let mut cg = ClassifiedGrid::new(&case.scene, shape);
        cg.add_volumes(&case.scene, 1..case.scene.structure_count() as u32, 2);
        g.upload_scene(&FlatGrid::<f32>::new(&case.scene, &cg))
            .unwrap();
        g.upload_scene(&FlatGrid::<f64>::new(&case.scene, &cg))
            .unwrap();
        let t = Tester::new(case.scene.clone(), case.camera);
        for caster in ["vk-single", "vk-cell", "vk-packet"] {
            for (label, p, adaptive) in [
                ("f64", Precision::F64, false),
                ("f32", Precision::F32, false),
                ("adaptive", Precision::F32, true),
                ("adaptive watertight", Precision::F32, true),
            ] {
                if label == "adaptive watertight" && caster != "vk-single" {
                    continue;
                }
                g.settings_mut().triangle_test = if label == "adaptive watertight" {
                    TriangleTest::Watertight
                } else {
                    TriangleTest::Auto
                };
                let f = if adaptive {
                    g.cast(caster, PrecisionMode::Adaptive, &case.camera)
                        .unwrap()
                } else {
                    g.cast(caster, p, &case.camera).unwrap()
                };
                let acc = t.check(&f.hits, p);
                let allowed = case.allowed(
                    caster,
                    match (p, adaptive) {
                        (_, true) => PrecisionMode::Adaptive,
                        (Precision::F64, _) => PrecisionMode::F64,
                        _ => PrecisionMode::F32,
                    },
                );
                report.push(format!(
                    "{}: {caster} {label}: {} wrong",
                    case.name, acc.wrong
                ));
                assert!(
                    acc.wrong <= allowed,
                    "{}: {caster} {label}: {} wrong ({} hit/miss, {} depth), {} grazing; allowed {allowed}",
                    case.name,
                    acc.wrong,
                    acc.hit_miss,
                    acc.depth,
                    acc.grazing
                );
            }
        }
    }
    eprintln!("{}", report.join("\n"));
    let m = g.validation_messages();
    assert!(m.is_empty(), "validation: {}", m.join("\n"));
}
