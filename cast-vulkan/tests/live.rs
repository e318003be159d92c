//! Incremental GPU updates on whatever Vulkan the machine has (CI:
//! lavapipe, validation on): a scene kept current volume by volume from
//! the classification's change lists casts bitwise what a full upload of
//! the same classified grid casts; the scene may grow (new meshes), the
//! buffers are rebuilt when they fill up; an update and casts from two
//! threads through a `Mutex` (the documented contract).

mod common;

use cast_vulkan::{Gpu, Settings};
use classify::ClassifiedGrid;
use grid::flat::FlatGrid;
use grid::glam::DVec3;
use grid::{generate::generate, Camera, GridBuilder, Mesh, Precision, Scene};
use std::sync::{Arc, Mutex};

fn settings() -> Settings {
    common::validated()
}

fn camera() -> Camera {
    common::sized(48, 36)
}

/// The frames of a fresh full upload of `cg`.
fn fresh(scene: &Scene, cg: &ClassifiedGrid) -> [grid::HitBuffer; 2] {
    let mut g = Gpu::new(&settings()).unwrap();
    g.upload_scene(&FlatGrid::<f32>::new(scene, cg)).unwrap();
    g.upload_scene(&FlatGrid::<f64>::new(scene, cg)).unwrap();
    [Precision::F32, Precision::F64].map(|p| g.cast("vk-single", p, &camera()).unwrap().hits)
}

#[test]
fn volume_by_volume_updates_cast_what_a_full_upload_casts() {
    let scene = generate("menger:3").unwrap();
    let shape = GridBuilder::new(&scene).shape().unwrap();
    let mut cg = ClassifiedGrid::new(&scene, shape);
    let mut g = Gpu::new(&settings()).unwrap();
    g.upload_live::<f32>(&scene, &cg).unwrap();
    g.upload_live::<f64>(&scene, &cg).unwrap();
    let n = scene.structure_count() as u32;
    let mut next = 1u32;
    for batch in [1u32, 1, 7, 50, 150, n] {
        let end = (next + batch).min(n);
        let changes = cg.add_volumes(&scene, next..end, 2);
        next = end;
        let a = g.update_live::<f32>(&scene, &cg, &changes.cells).unwrap();
        let b = g.update_live::<f64>(&scene, &cg, &changes.cells).unwrap();
        assert_eq!(a.cells, changes.cells.len());
        assert_eq!(a.refs, b.refs);
        let want = fresh(&scene, &cg);
        for (k, p) in [Precision::F32, Precision::F64].into_iter().enumerate() {
            let got = g.cast("vk-single", p, &camera()).unwrap().hits;
            assert!(got == want[k], "after {next} volumes, {p}");
        }
        if next == n {
            break;
        }
    }
    let m = g.validation_messages();
    assert!(m.is_empty(), "{}", m.join("\n"));
}

#[test]
fn a_growing_scene_appends_triangles_and_rebuilds_when_full() {
    let mut scene = Scene::new(
        "block",
        Mesh::cuboid(DVec3::splat(-1.0), DVec3::ONE),
        "stock",
    )
    .unwrap();
    let shape = GridBuilder::new(&scene)
        .resolution(grid::Resolution::Fixed([16, 16, 16]))
        .shape()
        .unwrap();
    let mut cg = ClassifiedGrid::new(&scene, shape);
    let mut g = Gpu::new(&settings()).unwrap();
    g.upload_live::<f32>(&scene, &cg).unwrap();
    let mut rebuilt = 0;
    // 120 small boxes: 1 452 triangles, past the first capacity (1 024).
    for k in 0..120 {
        let (i, j) = ((k % 11) as f64, (k / 11) as f64);
        let c = DVec3::new(-0.9 + 0.16 * i, 0.8, -0.9 + 0.16 * j);
        let id = scene
            .add_volume(
                Mesh::cuboid(c - DVec3::splat(0.05), c + DVec3::new(0.05, 0.5, 0.05)),
                "hole",
            )
            .unwrap();
        let changes = cg.add_volume(&scene, id);
        let s = g.update_live::<f32>(&scene, &cg, &changes.cells).unwrap();
        rebuilt += usize::from(s.rebuilt);
        assert!(s.rebuilt || s.triangles == 12, "{s:?}");
    }
    assert!(
        rebuilt >= 1,
        "the triangle buffer filled up and was rebuilt"
    );
    let mut full = Gpu::new(&settings()).unwrap();
    full.upload_scene(&FlatGrid::<f32>::new(&scene, &cg))
        .unwrap();
    let a = g.cast("vk-single", Precision::F32, &camera()).unwrap().hits;
    let b = full
        .cast("vk-single", Precision::F32, &camera())
        .unwrap()
        .hits;
    assert!(a == b);
    assert!(a.hit_count() > 100);
}

#[test]
fn updates_from_one_thread_while_another_casts() {
    let scene = Arc::new(generate("menger:2").unwrap());
    let shape = GridBuilder::new(&scene).shape().unwrap();
    let cg = Arc::new(Mutex::new(ClassifiedGrid::new(&scene, shape)));
    let gpu = Arc::new(Mutex::new(Gpu::new(&settings()).unwrap()));
    gpu.lock()
        .unwrap()
        .upload_live::<f32>(&scene, &*cg.lock().unwrap())
        .unwrap();
    let n = scene.structure_count() as u32;
    let adder = {
        let (scene, cg, gpu) = (scene.clone(), cg.clone(), gpu.clone());
        std::thread::spawn(move || {
            for id in 1..n {
                let mut cg = cg.lock().unwrap();
                let changes = cg.add_volume(&scene, id);
                gpu.lock()
                    .unwrap()
                    .update_live::<f32>(&scene, &*cg, &changes.cells)
                    .unwrap();
            }
        })
    };
    let mut frames = 0;
    while !adder.is_finished() || frames == 0 {
        let f = gpu
            .lock()
            .unwrap()
            .cast("vk-single", Precision::F32, &camera())
            .unwrap();
        assert!(f.hits.hit_count() > 0);
        frames += 1;
    }
    adder.join().unwrap();
    let cg = cg.lock().unwrap();
    let a = gpu
        .lock()
        .unwrap()
        .cast("vk-single", Precision::F32, &camera())
        .unwrap()
        .hits;
    assert!(a == fresh(&scene, &cg)[0]);
    assert!(frames >= 1);
}
