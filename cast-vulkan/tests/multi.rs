//! Several drivers casting one frame sort-first: on lavapipe (one device)
//! as several logical drivers of the same device, the code path of a
//! multi-GPU machine. Bitwise the single-driver frame.

mod common;

use cast_vulkan::{Gpu, MultiGpu, Settings};
use classify::ClassifiedGrid;
use grid::flat::FlatGrid;
use grid::PrecisionMode;
use grid::{generate::generate, Camera, GridBuilder, Precision};

#[test]
fn several_drivers_cast_the_single_driver_frame_bitwise() {
    let (_, f32g, f64g) = common::classified_flats("menger:3");
    let settings = Settings {
        validation: true,
        ..Settings::default()
    };
    let mut one = Gpu::new(&settings).unwrap();
    one.upload_scene(&f32g).unwrap();
    one.upload_scene(&f64g).unwrap();
    for drivers in [1usize, 2, 3] {
        let mut m = MultiGpu::new(&settings, &vec![None; drivers]).unwrap();
        assert_eq!(m.gpus().len(), drivers);
        m.upload_scene(&f32g).unwrap();
        m.upload_scene(&f64g).unwrap();
        // 37 rows: bands of 8 rows leave some drivers a short band.
        let c = Camera {
            width: 45,
            height: 37,
            ..Camera::default()
        };
        for caster in ["vk-single", "vk-cell"] {
            for p in [Precision::F32, Precision::F64] {
                let a = one.cast(caster, p, &c).unwrap().hits;
                let b = m.cast(caster, p, &c).unwrap().hits;
                assert!(a == b, "{drivers} drivers, {caster} {p}");
            }
            let a = one.cast(caster, PrecisionMode::Adaptive, &c).unwrap().hits;
            let b = m.cast(caster, PrecisionMode::Adaptive, &c).unwrap().hits;
            assert!(a == b, "{drivers} drivers, {caster} adaptive");
        }
        for g in m.gpus() {
            let msgs = g.validation_messages();
            assert!(msgs.is_empty(), "{}", msgs.join("\n"));
        }
    }
    assert!(MultiGpu::new(&settings, &[]).is_err());
}

#[test]
fn sort_last_drivers_cast_the_out_of_core_frame_bitwise() {
    let (_, f32g, f64g) = common::classified_flats("menger:3");
    // About a fifth of the scene a part (a part carries every cell).
    let cells = (f64g.cells.len() * 8) as u64;
    let budget = (f64g.bytes() as u64 - cells) / 5 + cells + 256;
    let settings = Settings {
        validation: true,
        ..Settings::default()
    };
    let mut one = Gpu::new(&Settings {
        memory_budget: Some(budget),
        ..settings.clone()
    })
    .unwrap();
    one.upload_scene(&f32g).unwrap();
    one.upload_scene(&f64g).unwrap();
    assert!(one.scene_parts(Precision::F64) >= 4);
    let cams = [
        Camera {
            width: 40,
            height: 32,
            ..Camera::default()
        },
        Camera {
            eye: grid::glam::DVec3::new(0.0, 0.0, 0.45),
            target: grid::glam::DVec3::new(0.3, -0.2, -1.0),
            width: 36,
            height: 30,
            ..Camera::default()
        },
    ];
    for drivers in [2usize, 3] {
        let mut m = MultiGpu::new(&settings, &vec![None; drivers]).unwrap();
        let parts = m.upload_scene_sort_last(&f32g, budget).unwrap();
        assert_eq!(parts, one.scene_parts(Precision::F32));
        m.upload_scene_sort_last(&f64g, budget).unwrap();
        for c in &cams {
            for caster in ["vk-single", "vk-cell"] {
                for p in [Precision::F32, Precision::F64] {
                    let a = one.cast(caster, p, c).unwrap().hits;
                    let b = m.cast(caster, p, c).unwrap().hits;
                    assert!(
                        a == b,
                        "{drivers} drivers sort-last, {caster} {p}, eye {}",
                        c.eye
                    );
                }
            }
        }
        assert!(m
            .cast("vk-single", PrecisionMode::Adaptive, &cams[0])
            .is_err());
    }
}

#[test]
fn sort_first_live_updates_reach_every_driver() {
    let scene = generate("menger:2").unwrap();
    let shape = GridBuilder::new(&scene).shape().unwrap();
    let mut cg = ClassifiedGrid::new(&scene, shape);
    let settings = Settings {
        validation: true,
        ..Settings::default()
    };
    let mut m = MultiGpu::new(&settings, &[None, None]).unwrap();
    m.upload_live::<f32>(&scene, &cg).unwrap();
    let c = Camera {
        width: 33,
        height: 25,
        ..Camera::default()
    };
    let n = scene.structure_count() as u32;
    for id in 1..n {
        let ch = cg.add_volume(&scene, id);
        m.update_live::<f32>(&scene, &cg, &ch.cells).unwrap();
    }
    let mut one = Gpu::new(&settings).unwrap();
    one.upload_scene(&FlatGrid::<f32>::new(&scene, &cg))
        .unwrap();
    let a = one.cast("vk-single", Precision::F32, &c).unwrap().hits;
    let b = m.cast("vk-single", Precision::F32, &c).unwrap().hits;
    assert!(a == b);
}
