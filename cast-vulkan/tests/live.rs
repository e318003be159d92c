//! Incremental GPU updates on whatever Vulkan the machine has (CI:
//! lavapipe, validation on): a scene kept current volume by volume from
//! the classification's change lists casts bitwise what a full upload of
//! the same classified grid casts; the scene may grow (new meshes), the
//! buffers grow on the device when they fill up; an update and casts from two
//! threads through a `Mutex` (the documented contract).

mod common;

use cast_vulkan::{Gpu, Settings, VkError};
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

/// Both ways an update reaches the device: the scatter dispatch (the
/// default beside a GPU) and the copy regions.
#[test]
fn volume_by_volume_updates_cast_what_a_full_upload_casts() {
    for scatter in [true, false] {
        updates_cast_what_a_full_upload_casts(Settings {
            scatter: Some(scatter),
            ..settings()
        });
    }
}

/// A scene uploaded in 64 KiB chunks (the kept staging buffer's least
/// size; staged even where the host could write the device's memory):
/// the two staging buffers take turns and either may be kept, to carry
/// the updates after, scattered where the device scatters (a scatter
/// reads its staging buffer by address, so both are made for it).
#[test]
fn updates_after_a_chunked_upload_cast_what_a_full_upload_casts() {
    let mut s = Settings {
        scatter: Some(true),
        host_writes: false,
        ..settings()
    };
    s.set("staging-chunk", "65536").unwrap();
    updates_cast_what_a_full_upload_casts(s);
}

fn updates_cast_what_a_full_upload_casts(settings: Settings) {
    let scene = generate("menger:3").unwrap();
    let shape = GridBuilder::new(&scene).shape().unwrap();
    let mut cg = ClassifiedGrid::new(&scene, shape);
    let mut g = Gpu::new(&settings).unwrap();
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

/// A grid kept on the host as `FlatGrid::update`'s pool (cells moved,
/// entries past their lists, unused ones between) uploaded as it is casts
/// what a full upload casts, and takes live updates after; so does a
/// pool made again after the merges are undone.
#[test]
fn a_pooled_grid_uploaded_as_it_is_casts_and_updates_as_a_fresh_one() {
    let scene = generate("menger:3").unwrap();
    let shape = GridBuilder::new(&scene).shape().unwrap();
    let mut cg = ClassifiedGrid::new(&scene, shape);
    let mut flat = FlatGrid::<f32>::new(&scene, &cg);
    let n = scene.structure_count() as u32;
    let mut deltas = Vec::new();
    for (a, b) in [(1, 4), (4, 30), (30, 200)] {
        let (changes, d) = cg.add_volumes_recorded(&scene, a..b, 2);
        deltas.push(d);
        flat.update(&scene, &cg, &changes.cells);
    }
    let undone = cg.undo(deltas.last().unwrap()).cells;
    flat.update(&scene, &cg, &undone);
    assert!(!flat.packed() && flat.pool.is_some());
    let mut g = Gpu::new(&settings()).unwrap();
    g.upload_live_flat(&flat).unwrap();
    let cast = |g: &mut Gpu| g.cast("vk-single", Precision::F32, &camera()).unwrap().hits;
    assert!(
        cast(&mut g) == fresh(&scene, &cg)[0],
        "the pool as uploaded"
    );
    let changes = cg.add_volumes(&scene, 30..n, 2);
    g.update_live::<f32>(&scene, &cg, &changes.cells).unwrap();
    assert!(cast(&mut g) == fresh(&scene, &cg)[0], "updated after");
    let m = g.validation_messages();
    assert!(m.is_empty(), "{}", m.join("\n"));
}

/// A live scene uploaded again from a pooled grid over the triangles it
/// has on the device (`reload_live_flat`: they stay, new ones appended)
/// casts what a full upload casts, in both precisions, also with no new
/// triangles; without a live scene before, it is a whole upload.
#[test]
fn a_reload_keeps_the_triangles_and_casts_as_a_fresh_upload() {
    let (mut scene, shape) = block();
    let mut cg = ClassifiedGrid::new(&scene, shape);
    let mut g = Gpu::new(&settings()).unwrap();
    let (mut f32s, mut f64s) = (
        FlatGrid::<f32>::new(&scene, &cg),
        FlatGrid::<f64>::new(&scene, &cg),
    );
    g.reload_live_flat(&f32s).unwrap();
    g.reload_live_flat(&f64s).unwrap();
    let mut k = 0;
    for (holes, reload) in [(3, false), (12, true), (0, true), (20, true)] {
        for _ in 0..holes {
            let id = add_hole(&mut scene, k, 8, 0.22);
            k += 1;
            let cells = cg.add_volume(&scene, id).cells;
            f32s.update(&scene, &cg, &cells);
            f64s.update(&scene, &cg, &cells);
            if !reload {
                g.update_live::<f32>(&scene, &cg, &cells).unwrap();
                g.update_live::<f64>(&scene, &cg, &cells).unwrap();
            }
        }
        if reload {
            g.reload_live_flat(&f32s).unwrap();
            g.reload_live_flat(&f64s).unwrap();
        }
        let want = fresh(&scene, &cg);
        for (i, p) in [Precision::F32, Precision::F64].into_iter().enumerate() {
            let got = g.cast("vk-single", p, &camera()).unwrap().hits;
            assert!(got == want[i], "{k} holes, {p}");
        }
    }
    let m = g.validation_messages();
    assert!(m.is_empty(), "{}", m.join("\n"));
}

/// A block of stock on a 16³ grid, for scenes that grow.
fn block() -> (Scene, grid::GridShape) {
    let scene = Scene::new(
        "block",
        Mesh::cuboid(DVec3::splat(-1.0), DVec3::ONE),
        "stock",
    )
    .unwrap();
    let shape = GridBuilder::new(&scene)
        .resolution(grid::Resolution::Fixed([16, 16, 16]))
        .shape()
        .unwrap();
    (scene, shape)
}

/// Adds hole `k` of a row of `per_row` small boxes `pitch` apart to
/// `scene` (12 triangles); its structure id.
fn add_hole(scene: &mut Scene, k: usize, per_row: usize, pitch: f64) -> u32 {
    let (i, j) = ((k % per_row) as f64, (k / per_row) as f64);
    let x0 = -0.5 * pitch * (per_row - 1) as f64;
    let c = DVec3::new(x0 + pitch * i, 0.8, x0 + pitch * j);
    scene
        .add_volume(
            Mesh::cuboid(c - DVec3::splat(0.05), c + DVec3::new(0.05, 0.5, 0.05)),
            "hole",
        )
        .unwrap()
}

/// A scene that outgrows its buffers' first capacities (triangles and
/// the reference pool) grows them on the device — a bigger buffer, the old
/// contents copied over by the device — and is never uploaded again whole.
#[test]
fn a_growing_scene_grows_its_buffers_on_the_device() {
    let (mut scene, shape) = block();
    let mut cg = ClassifiedGrid::new(&scene, shape);
    let mut g = Gpu::new(&settings()).unwrap();
    g.upload_live::<f32>(&scene, &cg).unwrap();
    let (mut grown, mut rebuilt) = (0, 0);
    // 120 small boxes: 1 452 triangles, past the first capacity (1 024).
    for k in 0..120 {
        let id = add_hole(&mut scene, k, 11, 0.16);
        let changes = cg.add_volume(&scene, id);
        let s = g.update_live::<f32>(&scene, &cg, &changes.cells).unwrap();
        grown += usize::from(s.grown);
        rebuilt += usize::from(s.rebuilt);
        assert!(s.triangles == 12, "{s:?}");
    }
    assert!(grown >= 1, "the triangle buffer filled up and grew");
    assert_eq!(rebuilt, 0, "growth needs no whole upload");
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

/// The replay's overlap: each batch classified and its update prepared
/// while the device casts the frame before it. The frame cast meanwhile
/// shows the scene before the batch; after `finish_update` the casts equal
/// a full upload's, in both precisions, and the stats equal
/// `update_live`'s.
#[test]
fn updates_prepared_during_a_cast_equal_update_live() {
    let scene = generate("menger:3").unwrap();
    let shape = GridBuilder::new(&scene).shape().unwrap();
    for p in [Precision::F32, Precision::F64] {
        let mut cg = ClassifiedGrid::new(&scene, shape);
        let mut plain_cg = ClassifiedGrid::new(&scene, shape);
        let mut g = Gpu::new(&settings()).unwrap();
        let mut plain = Gpu::new(&settings()).unwrap();
        let f64 = p == Precision::F64;
        if f64 {
            g.upload_live::<f64>(&scene, &cg).unwrap();
            plain.upload_live::<f64>(&scene, &plain_cg).unwrap();
        } else {
            g.upload_live::<f32>(&scene, &cg).unwrap();
            plain.upload_live::<f32>(&scene, &plain_cg).unwrap();
        }
        let n = scene.structure_count() as u32;
        let mut before = fresh(&scene, &cg);
        let mut next = 1u32;
        for batch in [1u32, 3, 40, 200, n] {
            let end = (next + batch).min(n);
            let (frame, cells) = g
                .cast_on_device_while("vk-single", p, &camera(), |h| {
                    let changes = cg.add_volumes(&scene, next..end, 2);
                    if f64 {
                        h.prepare_update::<f64>(&scene, &cg, &changes.cells)
                            .unwrap();
                    } else {
                        h.prepare_update::<f32>(&scene, &cg, &changes.cells)
                            .unwrap();
                    }
                    changes.cells
                })
                .unwrap();
            assert!(frame.unresolved == 0);
            let during = g.read_hits(&camera()).unwrap();
            assert!(
                during == before[usize::from(f64)],
                "{p}: the frame shows the scene before volume {next}"
            );
            let got = if f64 {
                g.finish_update::<f64>(&scene, &cg).unwrap()
            } else {
                g.finish_update::<f32>(&scene, &cg).unwrap()
            }
            .expect("an update was prepared");
            let plain_changes = plain_cg.add_volumes(&scene, next..end, 1);
            assert_eq!(plain_changes.cells, cells);
            let want = if f64 {
                plain.update_live::<f64>(&scene, &plain_cg, &cells).unwrap()
            } else {
                plain.update_live::<f32>(&scene, &plain_cg, &cells).unwrap()
            };
            assert_eq!(
                (
                    got.cells,
                    got.refs,
                    got.triangles,
                    got.rebuilt,
                    got.bytes,
                    got.points_computed
                ),
                (
                    want.cells,
                    want.refs,
                    want.triangles,
                    want.rebuilt,
                    want.bytes,
                    want.points_computed
                ),
                "{p}, volumes {next}..{end}"
            );
            next = end;
            before = fresh(&scene, &cg);
            let after = g.cast("vk-single", p, &camera()).unwrap().hits;
            assert!(
                after == before[usize::from(f64)],
                "{p}: after {next} volumes"
            );
            if next == n {
                break;
            }
        }
        let m = g.validation_messages();
        assert!(m.is_empty(), "{}", m.join("\n"));
    }
}

/// A prepared update is finished once, in its precision; until then the
/// live scene refuses other updates, and a fresh upload voids it.
#[test]
fn a_prepared_update_must_be_finished_before_the_next() {
    let scene = generate("menger:2").unwrap();
    let shape = GridBuilder::new(&scene).shape().unwrap();
    let mut cg = ClassifiedGrid::new(&scene, shape);
    let mut g = Gpu::new(&settings()).unwrap();
    g.upload_live::<f32>(&scene, &cg).unwrap();
    assert!(
        g.finish_update::<f32>(&scene, &cg).unwrap().is_none(),
        "nothing prepared"
    );
    let prepare = |g: &mut Gpu, cg: &mut ClassifiedGrid, id: u32| {
        g.cast_on_device_while("vk-single", Precision::F32, &camera(), |h| {
            let changes = cg.add_volume(&scene, id);
            let first = h.prepare_update::<f32>(&scene, &*cg, &changes.cells);
            let second = h.prepare_update::<f32>(&scene, &*cg, &changes.cells);
            (first, second, changes.cells)
        })
        .unwrap()
        .1
    };
    let (first, second, cells) = prepare(&mut g, &mut cg, 1);
    first.unwrap();
    assert!(second.is_err(), "one prepared update at a time");
    let e = g.update_live::<f32>(&scene, &cg, &cells).unwrap_err();
    assert!(e.to_string().contains("finish_update"), "{e}");
    let e = g
        .cast_on_device_while("vk-single", Precision::F32, &camera(), |_| ())
        .unwrap_err();
    assert!(e.to_string().contains("finish_update"), "{e}");
    assert!(
        g.finish_update::<f64>(&scene, &cg).is_err(),
        "prepared in f32"
    );
    assert!(g.finish_update::<f32>(&scene, &cg).unwrap().is_some());
    assert!(
        g.finish_update::<f32>(&scene, &cg).unwrap().is_none(),
        "finished once"
    );
    // Prepared, then voided by a whole upload of the grid as it is.
    let _ = prepare(&mut g, &mut cg, 2);
    g.upload_live::<f32>(&scene, &cg).unwrap();
    assert!(g.finish_update::<f32>(&scene, &cg).unwrap().is_none());
    let a = g.cast("vk-single", Precision::F32, &camera()).unwrap().hits;
    assert!(a == fresh(&scene, &cg)[0]);
}

/// The prepared path's growth: a scene that fills its triangle buffer
/// while updates are prepared during casts grows it in `finish_update`
/// and casts what a full upload does; where one binding has no room for
/// the growth (`max-binding`), it is uploaded again whole instead, and
/// where even that does not fit, the error says so.
#[test]
fn a_prepared_update_that_outgrows_the_buffers_grows_them() {
    let (mut scene, shape) = block();
    let mut cg = ClassifiedGrid::new(&scene, shape);
    let mut g = Gpu::new(&settings()).unwrap();
    g.upload_live::<f32>(&scene, &cg).unwrap();
    let (mut grown, mut rebuilt) = (0, 0);
    for k in 0..100 {
        let id = add_hole(&mut scene, k, 10, 0.18);
        g.cast_on_device_while("vk-single", Precision::F32, &camera(), |h| {
            let changes = cg.add_volume(&scene, id);
            h.prepare_update::<f32>(&scene, &cg, &changes.cells)
                .unwrap();
        })
        .unwrap();
        let s = g.finish_update::<f32>(&scene, &cg).unwrap().unwrap();
        grown += usize::from(s.grown);
        rebuilt += usize::from(s.rebuilt);
    }
    assert!(grown >= 1, "1 212 triangles outgrow the first 1 024");
    assert_eq!(rebuilt, 0);
    let a = g.cast("vk-single", Precision::F32, &camera()).unwrap().hits;
    assert!(a == fresh(&scene, &cg)[0]);
    assert!(a.hit_count() > 100);
    let m = g.validation_messages();
    assert!(m.is_empty(), "{}", m.join("\n"));

    // The triangle binding capped at the first capacity's 1 024 records
    // (64 bytes each in f32): the 1 025th triangle cannot fit one binding.
    let (mut scene, shape) = block();
    let mut cg = ClassifiedGrid::new(&scene, shape);
    let mut capped = settings();
    capped.max_binding = Some(1024 * 64);
    let mut g = Gpu::new(&capped).unwrap();
    g.upload_live::<f32>(&scene, &cg).unwrap();
    let mut failed = None;
    for k in 0..100 {
        let id = add_hole(&mut scene, k, 10, 0.18);
        let changes = cg.add_volume(&scene, id);
        if let Err(e) = g.update_live::<f32>(&scene, &cg, &changes.cells) {
            failed = Some((k, e));
            break;
        }
    }
    let (k, e) = failed.expect("past one binding");
    assert!(scene.triangle_count() > 1024 && k < 90, "hole {k}");
    assert!(
        matches!(
            e,
            VkError::TooLarge {
                what: "triangles",
                ..
            }
        ),
        "{e}"
    );
}

/// An update's copy waits for the next submission; buffers it writes that
/// are freed before (a whole upload replacing the scene, larger frame
/// buffers) get it first: the validation layer sees no destroyed buffer
/// in use, and the casts equal a full upload's.
#[test]
fn deferred_update_copies_run_before_their_buffers_go() {
    let scene = generate("menger:2").unwrap();
    let shape = GridBuilder::new(&scene).shape().unwrap();
    let mut cg = ClassifiedGrid::new(&scene, shape);
    let mut g = Gpu::new(&settings()).unwrap();
    g.upload_live::<f32>(&scene, &cg).unwrap();
    let n = scene.structure_count() as u32;
    let changes = cg.add_volumes(&scene, 1..n / 2, 2);
    g.update_live::<f32>(&scene, &cg, &changes.cells).unwrap();
    // Replaced before any cast: the old buffers go with the copy done.
    g.upload_live::<f32>(&scene, &cg).unwrap();
    // Two updates in a row: the first is submitted before the second.
    for r in [n / 2..3 * n / 4, 3 * n / 4..n] {
        let changes = cg.add_volumes(&scene, r, 2);
        g.update_live::<f32>(&scene, &cg, &changes.cells).unwrap();
    }
    let a = g.cast("vk-single", Precision::F32, &camera()).unwrap().hits;
    assert!(a == fresh(&scene, &cg)[0]);
    let m = g.validation_messages();
    assert!(m.is_empty(), "{}", m.join("\n"));
}
