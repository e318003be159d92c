//! The `vk-*` casters on whatever Vulkan the machine has (CI: lavapipe),
//! with the validation layer on: any validation message fails the test.
//! Oracles: `cpu-oracle` / the exact reference on small scenes, and
//! `cpu-single` on `menger:4`.

mod common;

use cast_cpu::verify::tester::Tester;
use cast_cpu::Flat;
use cast_vulkan::{Gpu, Settings, VkError};
use classify::ClassifiedGrid;
use grid::flat::FlatGrid;
use grid::glam::DVec3;
use grid::PrecisionMode;
use grid::{generate::generate, Camera, GridBuilder, HitBuffer, Precision, Scene};

fn settings() -> Settings {
    common::validated()
}

fn gpu() -> Gpu {
    common::gpu(&settings())
}

use common::clean;

fn camera(w: u32, h: u32) -> Camera {
    common::sized(w, h)
}

fn classified(scene: &Scene) -> ClassifiedGrid {
    let shape = GridBuilder::new(scene).shape().unwrap();
    let mut cg = ClassifiedGrid::new(scene, shape);
    cg.add_volumes(scene, 1..scene.structure_count() as u32, 2);
    cg
}

fn upload_both(gpu: &mut Gpu, scene: &Scene, cg: &ClassifiedGrid) {
    gpu.upload_scene(&FlatGrid::<f32>::new(scene, cg)).unwrap();
    gpu.upload_scene(&FlatGrid::<f64>::new(scene, cg)).unwrap();
}

#[test]
fn selftest_layouts_agree_in_both_precisions() {
    let mut g = gpu();
    g.selftest::<f32>().unwrap();
    g.selftest::<f64>().unwrap();
    // Through the registry too.
    for p in [Precision::F32, Precision::F64] {
        g.cast("vk-selftest", p, &camera(4, 4)).unwrap();
    }
    clean(&g);
}

#[test]
fn gradient_indexes_every_pixel_of_odd_sizes() {
    let mut g = gpu();
    for (w, h) in [(1, 1), (13, 7), (64, 48), (31, 33)] {
        for p in [Precision::F32, Precision::F64] {
            let f = g.cast("vk-gradient", p, &camera(w, h)).unwrap();
            for j in 0..h {
                for i in 0..w {
                    let k = (j * w + i) as usize;
                    assert_eq!(f.hits.triangle[k], k as u32);
                    assert_eq!(f.hits.t[k], ((i as f64 + 0.5) / w as f64) as f32);
                    assert_eq!(f.hits.u[k], ((j as f64 + 0.5) / h as f64) as f32);
                    assert_eq!(f.hits.v[k], 0.25);
                }
            }
            assert!(f.cast_ms >= 0.0 && f.frame_ms >= f.cast_ms * 0.0);
        }
    }
    clean(&g);
}

/// The unit cube by the slab test on the host, in f64.
fn cube_reference(c: &Camera) -> HitBuffer {
    let mut hb = HitBuffer::new(c.width, c.height);
    let fr = c.frame();
    for j in 0..c.height {
        for i in 0..c.width {
            let ray = c.ray(i, j);
            let (d, cos) = (ray.d, fr.cos_f(ray.d));
            let (mut t0, mut t1) = (ray.t0, ray.t1);
            let mut face = None;
            for k in 0..3 {
                let (o, dk) = (ray.o[k], d[k]);
                if dk == 0.0 {
                    if o.abs() > 0.5 {
                        t1 = -1.0;
                    }
                    continue;
                }
                let (a, b) = ((-0.5 - o) / dk, (0.5 - o) / dk);
                if a.min(b) > t0 {
                    t0 = a.min(b);
                    face = Some(2 * k as u32 + u32::from(a >= b));
                }
                t1 = t1.min(a.max(b));
            }
            if let (Some(f), true) = (face, t0 <= t1) {
                let hit = grid::Hit {
                    t: t0,
                    triangle: f,
                    structure: 0,
                    u: 0.0,
                    v: 0.0,
                };
                hb.set((j * c.width + i) as usize, Some(hit), cos, c);
            }
        }
    }
    hb
}

#[test]
fn camera_caster_sees_the_cube_where_the_host_does() {
    let mut g = gpu();
    for eye in [
        DVec3::new(2.2, 1.8, 2.6),
        DVec3::new(0.0, 0.0, 3.0),
        DVec3::new(-1.5, 2.0, 0.3),
    ] {
        let pinhole = Camera {
            eye,
            up: DVec3::Y,
            ..camera(41, 29)
        };
        let ortho = Camera {
            ortho: Some(1.4),
            ..pinhole
        };
        for (c, p) in [pinhole, ortho]
            .into_iter()
            .flat_map(|c| [(c, Precision::F32), (c, Precision::F64)])
        {
            let want = cube_reference(&c);
            assert!(want.hit_count() > 100, "{c:?}");
            let got = g.cast("vk-camera", p, &c).unwrap().hits;
            let mut bad = 0;
            for k in 0..want.len() {
                let same = want.triangle[k] == got.triangle[k]
                    && (want.triangle[k] == u32::MAX
                        || (want.t[k] - got.t[k]).abs() <= 1e-4 * want.t[k]);
                bad += usize::from(!same);
            }
            // Pixels on a cube edge may go either way in f32.
            assert!(
                bad <= 2,
                "{eye} {p} ortho {:?}: {bad} pixels differ",
                c.ortho
            );
        }
    }
    clean(&g);
}

/// Every grid caster against the exact reference (counting casters) on
/// small scenes, in both precisions.
#[test]
fn counting_casters_match_the_exact_reference_on_small_scenes() {
    let mut g = gpu();
    for name in [
        "menger:1",
        "menger:2",
        "menger:3",
        "menger-flush:2",
        "drill:30:3",
        "random:40:5",
    ] {
        let scene = generate(name).unwrap();
        let cg = classified(&scene);
        upload_both(&mut g, &scene, &cg);
        let t = Tester::new(scene, camera(64, 48));
        for caster in ["vk-single", "vk-cell", "vk-packet"] {
            for p in [Precision::F64, Precision::F32] {
                let f = g.cast(caster, p, &t.camera).unwrap();
                assert!(f.unresolved.is_empty());
                let acc = t.check(&f.hits, p);
                let allowed = if p == Precision::F64 { 0 } else { 3 };
                assert!(
                    acc.wrong <= allowed,
                    "{name} {caster} {p}: {} wrong ({} hit/miss, {} depth), {} grazing",
                    acc.wrong,
                    acc.hit_miss,
                    acc.depth,
                    acc.grazing
                );
            }
            // Depths of the rays kept in f32 are f32's: its tolerance.
            let f = g.cast(caster, PrecisionMode::Adaptive, &t.camera).unwrap();
            let acc = t.check(&f.hits, Precision::F32);
            assert_eq!(acc.wrong, 0, "{name} {caster} adaptive");
        }
    }
    clean(&g);
}

#[test]
fn nearest_matches_cpu_nearest() {
    let mut g = gpu();
    let scene = generate("menger:2").unwrap();
    let grid = GridBuilder::new(&scene).build().unwrap();
    g.upload_scene(&FlatGrid::<f64>::new(&scene, &grid))
        .unwrap();
    let c = camera(48, 36);
    let flat = Flat::new(&scene, &grid, Precision::F64);
    let cpu = cast_cpu::cast("cpu-nearest", &scene, Some(&flat), Precision::F64, &c, 2).unwrap();
    let vk = g.cast("vk-nearest", Precision::F64, &c).unwrap().hits;
    let tol = cast_cpu::verify::accuracy::Tolerance::new(Precision::F64, &c, 2.0);
    let acc = cast_cpu::verify::accuracy::compare(&vk, &cpu, &tol, None);
    assert!(acc.wrong <= 1, "{} wrong", acc.wrong);
    assert!(vk.hit_count() > 100);
    clean(&g);
}

/// The larger scene against the analytic sponge (outside the grazing set)
/// and against each caster's CPU twin.
#[test]
fn casters_match_the_sponge_and_their_cpu_twins_on_menger4() {
    let mut g = gpu();
    let scene = generate("menger:4").unwrap();
    let cg = classified(&scene);
    upload_both(&mut g, &scene, &cg);
    let c = camera(160, 120);
    let reference = cast_cpu::verify::reference::Reference::for_scene(&scene, &c);
    for p in [Precision::F32, Precision::F64] {
        let flat = Flat::new(&scene, &cg, p);
        let tol = cast_cpu::verify::accuracy::Tolerance::new(p, &c, 2.0);
        // Outside the grazing set (the measure): a ray the exact
        // answer of which changes under a nudge may go either way in f32.
        let grazing = cast_cpu::verify::accuracy::allowance(&reference, &c, &tol, 2);
        // Each against its CPU twin (the same algorithm).
        let exact = reference.frame(&c, 2);
        for (caster, twin) in [
            ("vk-single", "cpu-single"),
            ("vk-cell", "cpu-cell"),
            ("vk-packet", "cpu-single"),
        ] {
            let cpu = cast_cpu::cast(twin, &scene, Some(&flat), p, &c, 2).unwrap();
            let f = g.cast(caster, p, &c).unwrap();
            // ≤ 0.01 % of the pixels against the exact answer (the issue's
            // bound): 1 of 19 200.
            let acc = cast_cpu::verify::accuracy::compare(&f.hits, &exact, &tol, Some(&grazing));
            assert!(acc.wrong <= 1, "{caster} {p}: {} wrong", acc.wrong);
            // And its CPU twin (the same algorithm): each may miss by one
            // pixel, not necessarily the same one.
            let acc = cast_cpu::verify::accuracy::compare(&f.hits, &cpu, &tol, Some(&grazing));
            assert!(
                acc.wrong <= 2,
                "{caster} {p}: {} wrong against {twin}",
                acc.wrong
            );
            assert!(f.hits.hit_count() > 1000);
        }
    }
    clean(&g);
}

#[test]
fn a_lost_device_is_reported_and_a_new_driver_works() {
    let scene = generate("menger:2").unwrap();
    let cg = classified(&scene);
    let c = camera(32, 24);
    let mut g = gpu();
    upload_both(&mut g, &scene, &cg);
    let before = g.cast("vk-single", Precision::F32, &c).unwrap().hits;
    g.inject_failure();
    let e = g.cast("vk-single", Precision::F32, &c).unwrap_err();
    assert!(matches!(e, VkError::DeviceLost(_)), "{e}");
    assert!(g.is_lost());
    // Every later call says so too.
    assert!(matches!(
        g.cast("vk-gradient", Precision::F32, &c),
        Err(VkError::DeviceLost(_))
    ));
    drop(g);
    let mut g = gpu();
    upload_both(&mut g, &scene, &cg);
    let after = g.cast("vk-single", Precision::F32, &c).unwrap().hits;
    assert_eq!(before, after);
    clean(&g);
}

#[test]
fn reload_from_disk_and_runtime_definitions_give_the_same_frames() {
    let scene = generate("menger:2").unwrap();
    let cg = classified(&scene);
    let c = camera(40, 30);
    let mut g = gpu();
    upload_both(&mut g, &scene, &cg);
    let a = g.cast("vk-single", Precision::F32, &c).unwrap().hits;
    let n = g.reload(&cast_vulkan::shaders::source_dir()).unwrap();
    assert!(n >= 1, "the used pipeline is rebuilt");
    let b = g.cast("vk-single", Precision::F32, &c).unwrap().hits;
    assert_eq!(a, b);
    clean(&g);
    // Möller–Trumbore, compiled at run time, is a different but valid test.
    let mut s = settings();
    s.set("triangle-test", "moller-trumbore").unwrap();
    let mut g = Gpu::new(&s).unwrap();
    upload_both(&mut g, &scene, &cg);
    let t = Tester::new(scene, c);
    let m = g.cast("vk-single", Precision::F64, &c).unwrap().hits;
    let acc = t.check(&m, Precision::F64);
    assert!(acc.wrong <= 2, "{}", acc.wrong);
    clean(&g);
}

#[test]
fn bad_requests_are_typed_errors() {
    let mut g = gpu();
    let c = camera(8, 8);
    assert!(matches!(
        g.cast("vk-nope", Precision::F32, &c),
        Err(VkError::UnknownCaster(_))
    ));
    // No scene uploaded yet.
    let e = g.cast("vk-single", Precision::F32, &c).unwrap_err();
    assert!(e.to_string().contains("needs a scene"), "{e}");
    let bad = Camera { width: 0, ..c };
    assert!(g.cast("vk-gradient", Precision::F32, &bad).is_err());
    assert!(g.cast("vk-gradient", PrecisionMode::Adaptive, &c).is_err());
    clean(&g);
}

/// Packets at odd image sizes (partial packets at the borders), cameras
/// inside the grid and views along an axis (where packets are not coherent
/// and fall back to single rays), against the exact reference.
/// Orthographic cameras (parallel rays from per-pixel origins) on every
/// grid caster against the exact reference, in both precisions and
/// adaptive: along an axis, oblique, and with the view plane inside the
/// material; `vk-nearest` against `cpu-nearest`.
#[test]
fn orthographic_views_match_the_exact_reference() {
    let mut g = gpu();
    let cams = [
        Camera {
            eye: DVec3::new(0.0, 0.0, 4.0),
            target: DVec3::ZERO,
            ortho: Some(2.4),
            ..camera(40, 30)
        },
        Camera {
            ortho: Some(3.1),
            ..camera(44, 32)
        },
        Camera {
            eye: DVec3::new(0.3, 0.2, 0.45),
            target: DVec3::new(-0.7, -0.9, -1.0),
            near: 0.01,
            ortho: Some(1.7),
            ..camera(40, 30)
        },
    ];
    for name in ["menger:2", "random:40:5"] {
        let scene = generate(name).unwrap();
        let cg = classified(&scene);
        upload_both(&mut g, &scene, &cg);
        let flat = cast_cpu::Flat::new(&scene, &cg, Precision::F64);
        for (k, c) in cams.iter().enumerate() {
            let t = Tester::new(scene.clone(), *c);
            assert!(t.reference.hit_count() > 200, "{name} camera {k}");
            for caster in ["vk-single", "vk-cell", "vk-packet"] {
                for p in [Precision::F64, Precision::F32] {
                    let f = g.cast(caster, p, c).unwrap();
                    let acc = t.check(&f.hits, p);
                    let allowed = if p == Precision::F64 { 0 } else { 3 };
                    assert!(
                        acc.wrong <= allowed,
                        "{name} camera {k} {caster} {p}: {} wrong ({} hit/miss, {} depth)",
                        acc.wrong,
                        acc.hit_miss,
                        acc.depth
                    );
                }
                let f = g.cast(caster, PrecisionMode::Adaptive, c).unwrap();
                let acc = t.check(&f.hits, Precision::F32);
                assert_eq!(acc.wrong, 0, "{name} camera {k} {caster} adaptive");
            }
            let cpu = cast_cpu::cast("cpu-nearest", &scene, Some(&flat), Precision::F64, c, 2);
            let vk = g.cast("vk-nearest", Precision::F64, c).unwrap().hits;
            let tol = cast_cpu::verify::accuracy::Tolerance::new(Precision::F64, c, 2.0);
            let acc = cast_cpu::verify::accuracy::compare(&vk, &cpu.unwrap(), &tol, None);
            assert_eq!(acc.wrong, 0, "{name} camera {k} vk-nearest: {acc:?}");
        }
    }
    clean(&g);
}

#[test]
fn packet_handles_borders_inside_cameras_and_axis_views() {
    let scene = generate("menger:3").unwrap();
    let cg = classified(&scene);
    let mut g = gpu();
    upload_both(&mut g, &scene, &cg);
    let views = [
        (DVec3::new(2.2, 1.8, 2.6), DVec3::ZERO, 37, 29),
        (
            DVec3::new(0.0, 0.0, 0.45),
            DVec3::new(0.1, 0.05, -1.0),
            40,
            30,
        ),
        (DVec3::new(0.0, 0.0, 3.0), DVec3::ZERO, 33, 17),
        (DVec3::new(0.3, 3.0, 0.2), DVec3::new(0.3, 0.0, 0.2), 24, 24),
    ];
    for (eye, target, w, h) in views {
        let up = if eye.y == 3.0 { DVec3::Z } else { DVec3::Y };
        let c = Camera {
            eye,
            target,
            up,
            ..camera(w, h)
        };
        let t = Tester::new(scene.clone(), c);
        // On llvmpipe, packets wider than its loop budget (65 535 loop
        // iterations per invocation) go ray by ray; small ones walk.
        for wg in ["8x8", "4x4", "1x1", "16x16", "32x4", "3x5"] {
            g.settings_mut().set("workgroup", wg).unwrap();
            for p in [Precision::F64, Precision::F32] {
                let f = g.cast("vk-packet", p, &c).unwrap();
                let acc = t.check(&f.hits, p);
                let allowed = if p == Precision::F64 { 0 } else { 2 };
                assert!(
                    acc.wrong <= allowed,
                    "eye {eye} {w}x{h} packet {wg} {p}: {} wrong",
                    acc.wrong
                );
            }
        }
    }
    clean(&g);
}

#[test]
fn rays_overflowing_the_per_ray_buffers_are_recast_and_exact() {
    // Two crossings a slab in one cell, past the frame's buffers (not the
    // recast's).
    let scene = common::slabs(common::OVERFLOWING_SLABS);
    let shape = GridBuilder::new(&scene)
        .resolution(grid::Resolution::Fixed([1, 1, 1]))
        .shape()
        .unwrap();
    let mut cg = ClassifiedGrid::new(&scene, shape);
    cg.add_volumes(&scene, 1..scene.structure_count() as u32, 2);
    let mut g = gpu();
    upload_both(&mut g, &scene, &cg);
    // Looking down −x through the slabs' faces at the stock's open side.
    let cam = Camera {
        eye: DVec3::new(3.0, 0.2, 0.3),
        target: DVec3::new(0.0, 0.1, 0.0),
        ..camera(40, 30)
    };
    let t = Tester::new(scene, cam);
    for caster in ["vk-single", "vk-cell"] {
        for p in [Precision::F64, Precision::F32] {
            let f = g.cast(caster, p, &t.camera).unwrap();
            assert!(
                f.overflow_recast > 100,
                "{caster} {p}: {} recast",
                f.overflow_recast
            );
            assert!(f.unresolved.is_empty(), "{caster} {p}");
            let acc = t.check(&f.hits, p);
            assert_eq!(acc.wrong, 0, "{caster} {p}: {acc:?}");
        }
    }
    clean(&g);
}

#[test]
fn the_instrumented_build_counts_the_work_of_cpu_single() {
    let scene = generate("menger:3").unwrap();
    let cg = classified(&scene);
    let mut g = gpu();
    upload_both(&mut g, &scene, &cg);
    let cam = camera(96, 72);
    for p in [Precision::F64, Precision::F32] {
        let got = g.cast_stats(p, &cam).unwrap();
        let want = match p {
            Precision::F64 => cast_cpu::casters::counting::frame_stats(
                &FlatGrid::<f64>::new(&scene, &cg),
                &cam,
                cast_cpu::ray::tri::TriTest::Watertight,
            ),
            Precision::F32 => cast_cpu::casters::counting::frame_stats(
                &FlatGrid::<f32>::new(&scene, &cg),
                &cam,
                cast_cpu::ray::tri::TriTest::Watertight,
            ),
        };
        let want = [
            want.rays,
            want.cells,
            want.surface_cells,
            want.refs,
            want.tests,
            want.events,
            want.secondary_groups,
            want.secondary_refs,
        ];
        for (k, (&a, &b)) in got.iter().zip(&want).enumerate() {
            // The same algorithm; directions rounded differently in f32.
            let tol = if p == Precision::F64 { 0.002 } else { 0.01 };
            assert!(
                (a as f64 - b as f64).abs() <= tol * b as f64 + 2.0,
                "{p} counter {k}: GPU {a}, CPU {b} (all: {got:?} vs {want:?})"
            );
        }
        assert!(got[0] > 3000 && got[4] > 0 && got[6] > 0, "{got:?}");
    }
    // The frame still casts normally afterwards.
    let f = g.cast("vk-single", Precision::F32, &cam).unwrap();
    assert!(f.hits.hit_count() > 3000);
    clean(&g);
}

/// Regression: the f32 pass took two crossings 1.9e-6 apart (a stock face
/// and a tunnel wall meeting at an edge), equal in the device's f32, for
/// coplanar faces and did not flag the ray; its f32 answer was wrong (one
/// pixel of `menger:5`, on lavapipe and the H100). The adaptive frame of
/// the benchmark view is exact.
#[test]
fn adaptive_flags_equal_distances_of_faces_that_are_not_coplanar() {
    let scene = generate("menger:5").unwrap();
    let cg = classified(&scene);
    let mut g = gpu();
    upload_both(&mut g, &scene, &cg);
    let t = Tester::new(scene, Camera::default());
    let f = g
        .cast("vk-single", PrecisionMode::Adaptive, &t.camera)
        .unwrap();
    let acc = t.check(&f.hits, Precision::F32);
    assert_eq!(acc.wrong, 0, "{acc:?}, {} recast", f.recast);
    // Regression: vk-cell's adaptive frame had 140 wrong pixels, crossings
    // within rounding of the cell entry (where its secondary rays start)
    // counted twice or not at all without a flag; then 1, a sliver tunnel
    // wall's crossing 2.8 slacks past a cell entry in lavapipe's f32 (now
    // flagged within near_tie).
    let f = g
        .cast("vk-cell", PrecisionMode::Adaptive, &t.camera)
        .unwrap();
    let acc = t.check(&f.hits, Precision::F32);
    assert_eq!(acc.wrong, 0, "vk-cell: {acc:?}, {} recast", f.recast);
    clean(&g);
}

/// `Gpu::pipeline_statistics`: the driver's statistics of the pipeline a
/// cast would use — where it reports them (NVIDIA does; lavapipe of Mesa
/// 22.3 does not), non-empty, and those of the adaptive build (both scenes
/// uploaded) and of the joined walk over parts are their own, not the
/// plain f32 pass's; elsewhere a typed error.
#[test]
fn pipeline_statistics_are_the_pipelines_a_cast_uses() {
    let mut g = gpu();
    let scene = generate("menger:2").unwrap();
    let cg = classified(&scene);
    upload_both(&mut g, &scene, &cg);
    // The scene in parts, cast by the joined walk.
    let f64g = FlatGrid::<f64>::new(&scene, &cg);
    let mut parts = common::gpu(&Settings {
        memory_budget: Some(f64g.bytes() as u64 / 4 + 256),
        ..settings()
    });
    parts
        .upload_scene(&FlatGrid::<f32>::new(&scene, &cg))
        .unwrap();
    parts.upload_scene(&f64g).unwrap();
    assert!(parts.scene_parts(Precision::F32) > 1);
    let frame = parts
        .cast("vk-single", Precision::F32, &camera(8, 6))
        .unwrap();
    assert!(frame.joined);
    match g.pipeline_statistics("vk-single", Precision::F32) {
        Ok(f32s) => {
            eprintln!("vk-single f32: {f32s:?}");
            assert!(!f32s.is_empty());
            let adaptive = g
                .pipeline_statistics("vk-single", PrecisionMode::Adaptive)
                .unwrap();
            eprintln!("vk-single adaptive: {adaptive:?}");
            assert!(!adaptive.is_empty());
            assert_ne!(adaptive, f32s, "the adaptive build's own pipeline");
            // A scene in parts: the joined walk's twin, as its cast uses.
            let joined = parts
                .pipeline_statistics("vk-single", Precision::F32)
                .unwrap();
            eprintln!("vk-single f32 joined: {joined:?}");
            assert_ne!(joined, f32s, "the joined twin's own pipeline");
        }
        Err(e) => {
            eprintln!("no statistics: {e}");
            assert!(matches!(e, VkError::Setting(_)), "{e}")
        }
    }
    assert!(matches!(
        g.pipeline_statistics("vk-none", Precision::F32),
        Err(VkError::UnknownCaster(_))
    ));
    clean(&g);
    clean(&parts);
}

/// A scene uploaded through staging copies of 4 KiB (`staging-chunk`,
/// `host-writes=off`: staged even where the host could write the device's
/// memory) is the scene uploaded in one copy a buffer and the scene the
/// host wrote in place (`host-writes=on`, where the device's memory is the
/// host's, as lavapipe's): each piece lands at its offset, so both
/// precisions' frames are bitwise the same.
#[test]
fn uploads_in_small_staging_copies_and_written_in_place_cast_the_same_frames() {
    let scene = generate("menger:3").unwrap();
    let cg = classified(&scene);
    let c = camera(48, 36);
    let staged = |chunk: &str| {
        let mut s = settings();
        s.set("host-writes", "off").unwrap();
        s.set("staging-chunk", chunk).unwrap();
        let mut g = common::gpu(&s);
        upload_both(&mut g, &scene, &cg);
        g
    };
    let mut whole = staged("67108864");
    let mut pieces = staged("4096");
    let mut s = settings();
    s.set("host-writes", "on").unwrap();
    let mut written = common::gpu(&s);
    upload_both(&mut written, &scene, &cg);
    for p in [Precision::F32, Precision::F64] {
        let a = whole.cast("vk-single", p, &c).unwrap().hits;
        let b = pieces.cast("vk-single", p, &c).unwrap().hits;
        let w = written.cast("vk-single", p, &c).unwrap().hits;
        assert!(a.hit_count() > 0);
        assert_eq!(a, b, "{p}: staged in pieces");
        assert_eq!(a, w, "{p}: written in place");
    }
    for g in [&whole, &pieces, &written] {
        clean(g);
    }
    assert!(s.clone().set("staging-chunk", "4095").is_err());
    assert!(s.clone().set("host-writes", "sometimes").is_err());
}
