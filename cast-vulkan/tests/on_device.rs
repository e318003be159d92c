//! Frames kept on the device (`Gpu::cast_on_device`, the viewer's path):
//! the lists of pixels to recast are made by the collection pass on the
//! device, and the answers read afterwards (`Gpu::read_hits`) are those of
//! the host-listed frame (`Gpu::cast`, in each precision mode) bit for bit,
//! with the same counts — on lavapipe with the validation layer in CI.

mod common;

use cast_cpu::verify::tester::Tester;
use cast_vulkan::{AdaptiveMode, DeviceFrame, Frame, Gpu, Settings, TriangleTest};
use classify::ClassifiedGrid;
use grid::flat::FlatGrid;
use grid::glam::DVec3;
use grid::PrecisionMode;
use grid::{generate::generate, Camera, GridBuilder, Precision, Scene};

use common::{clean, gpu};

fn upload(g: &mut Gpu, scene: &Scene, grid: Option<[u32; 3]>) {
    let mut b = GridBuilder::new(scene);
    if let Some(d) = grid {
        b = b.resolution(grid::Resolution::Fixed(d));
    }
    let mut cg = ClassifiedGrid::new(scene, b.shape().unwrap());
    cg.add_volumes(scene, 1..scene.structure_count() as u32, 2);
    g.upload_scene(&FlatGrid::<f32>::new(scene, &cg)).unwrap();
    g.upload_scene(&FlatGrid::<f64>::new(scene, &cg)).unwrap();
}

/// The host-listed frame and the device-kept one of the same request:
/// equal answers and counts. Returns the device frame.
fn same_frame(g: &mut Gpu, caster: &str, mode: &str, cam: &Camera, what: &str) -> DeviceFrame {
    let (host, dev): (Frame, DeviceFrame) = match mode {
        "adaptive" => (
            g.cast(caster, PrecisionMode::Adaptive, cam).unwrap(),
            g.cast_on_device(caster, PrecisionMode::Adaptive, cam)
                .unwrap(),
        ),
        p => {
            let p: Precision = p.parse().unwrap();
            (
                g.cast(caster, p, cam).unwrap(),
                g.cast_on_device(caster, p, cam).unwrap(),
            )
        }
    };
    let hits = g.read_hits(cam).unwrap();
    assert!(
        hits == host.hits,
        "{what} {caster} {mode}: the answers differ"
    );
    assert_eq!(
        (
            dev.uncertain,
            dev.recast,
            dev.in_pass,
            dev.overflow_recast,
            dev.unresolved,
            dev.joined
        ),
        (
            host.uncertain,
            host.recast,
            host.in_pass,
            host.overflow_recast,
            host.unresolved.len(),
            host.joined
        ),
        "{what} {caster} {mode}: counts"
    );
    dev
}

#[test]
fn frames_kept_on_the_device_are_the_host_listed_frames() {
    let mut g = gpu(&common::validated());
    let mut recast = 0;
    for name in ["menger:2", "menger-flush:2", "drill:30:3", "random:40:5"] {
        let scene = generate(name).unwrap();
        upload(&mut g, &scene, None);
        // An odd size: a partial last collection group.
        let cam = common::sized(61, 47);
        for caster in ["vk-single", "vk-cell", "vk-packet"] {
            for mode in ["f32", "f64", "adaptive"] {
                let f = same_frame(&mut g, caster, mode, &cam, name);
                assert!(!f.host_lists, "{name} {caster} {mode}: listed by the host");
                recast += f.recast;
            }
        }
        for caster in ["vk-nearest", "vk-gradient", "vk-camera"] {
            same_frame(&mut g, caster, "f32", &cam, name);
        }
    }
    // The f64 list pass from the device's list ran.
    assert!(recast > 0, "no adaptive recast on these scenes");
    clean(&g);
}

/// A camera looking at `common::slabs` across the slabs.
fn slabs_camera() -> Camera {
    Camera {
        eye: DVec3::new(3.0, 0.2, 0.3),
        target: DVec3::new(0.0, 0.1, 0.0),
        ..common::sized(40, 30)
    }
}

#[test]
fn overflowing_rays_are_listed_and_recast_on_the_device() {
    let mut g = gpu(&common::validated());
    // Two crossings a slab in the cell, past the frame's buffers.
    upload(
        &mut g,
        &common::slabs(common::OVERFLOWING_SLABS),
        Some([1, 1, 1]),
    );
    let cam = slabs_camera();
    for caster in ["vk-single", "vk-cell"] {
        for mode in ["f32", "f64"] {
            let f = same_frame(&mut g, caster, mode, &cam, "slabs");
            assert!(f.overflow_recast > 100, "{caster} {mode}: {f:?}");
            assert!(!f.host_lists, "{caster} {mode}");
        }
        // Whichever way the adaptive frame goes (an f64 recast that
        // overflows goes the host's), it is the host's frame.
        same_frame(&mut g, caster, "adaptive", &cam, "slabs");
    }
    clean(&g);
}

/// Uploads `scene` over a `dims` grid with `share` of its bytes a part in
/// each precision; returns the driver.
fn in_parts(scene: &Scene, dims: [u32; 3], share: f64) -> Gpu {
    let b = GridBuilder::new(scene).resolution(grid::Resolution::Fixed(dims));
    let mut cg = ClassifiedGrid::new(scene, b.shape().unwrap());
    cg.add_volumes(scene, 1..scene.structure_count() as u32, 2);
    let (f32g, f64g) = (
        FlatGrid::<f32>::new(scene, &cg),
        FlatGrid::<f64>::new(scene, &cg),
    );
    let budget = |bytes: usize| Some((bytes as f64 * share) as u64);
    let settings = Settings {
        memory_budget: budget(f32g.bytes()),
        ..common::validated()
    };
    let mut g = gpu(&settings);
    g.upload_scene(&f32g).unwrap();
    g.settings_mut().memory_budget = budget(f64g.bytes());
    g.upload_scene(&f64g).unwrap();
    g
}

/// Every walk of a scene in parts on the device — in one pass (joined,
/// `vk-single`) and part by part, `vk-single` and `vk-cell`, f32 and f64,
/// the collection's appends by subgroup ballot (where the device has them)
/// and one by one — against the host walk ([`same_frame`]), then `check`.
fn each_walk(g: &mut Gpu, cam: &Camera, what: &str, mut check: impl FnMut(&DeviceFrame, &str)) {
    for joined in [true, false] {
        g.settings_mut().joined = joined;
        for caster in ["vk-single", "vk-cell"] {
            for mode in ["f32", "f64"] {
                for ballot in [true, false] {
                    g.settings_mut().ballot = ballot;
                    let what = format!("{what} {caster} {mode}, ballot {ballot}, joined {joined}");
                    let f = same_frame(g, caster, mode, cam, &what);
                    assert!(!f.host_lists, "{what}: listed by the host");
                    assert_eq!(f.joined, joined && caster == "vk-single", "{what}");
                    check(&f, &what);
                }
            }
        }
    }
}

/// A scene in out-of-core parts is walked on the device with the host
/// walk's answers and counts — uncertainty carried from part to part
/// included — both ways: `vk-single` in one pass over every part, each
/// reached by its buffer addresses (`Settings::joined`, its adaptive frame
/// too, the f64 recast starting where the f32 walk became uncertain), and
/// pass by pass (the collection lists each part's misses for the next),
/// where the adaptive frame goes the host's way.
#[test]
fn a_scene_in_parts_is_walked_on_the_device_with_the_host_walks_answers() {
    let mut uncertain = 0;
    for (name, share) in [
        ("menger:2", 0.25),
        ("menger-flush:2", 0.125),
        ("drill:30:3", 0.17),
    ] {
        let scene = generate(name).unwrap();
        let mut g = in_parts(&scene, [12, 12, 12], share);
        for p in [Precision::F32, Precision::F64] {
            assert!(g.scene_parts(p) > 2, "{name} {p:?}");
        }
        // Eyes on both sides of the splits: other front-to-back orders.
        for (k, eye) in [DVec3::new(3.0, 2.0, 4.0), DVec3::new(-2.5, -3.0, 1.5)]
            .into_iter()
            .enumerate()
        {
            let cam = Camera {
                eye,
                ..common::sized(53, 41)
            };
            each_walk(
                &mut g,
                &cam,
                &format!("{name} in parts, eye {k}"),
                |f, _| {
                    uncertain += f.uncertain;
                },
            );
            for joined in [true, false] {
                g.settings_mut().joined = joined;
                let f = same_frame(&mut g, "vk-single", "adaptive", &cam, name);
                assert_eq!(f.host_lists, !joined, "{name} adaptive, joined {joined}");
                assert_eq!(f.joined, joined, "{name} adaptive");
            }
        }
        clean(&g);
    }
    assert!(
        uncertain > 0,
        "no uncertain pixel in parts: the carry is untested"
    );
}

/// A scene in more parts than the joined walk's table holds is walked pass
/// by pass, with the same answers.
#[test]
fn more_parts_than_the_joined_walk_takes_are_walked_pass_by_pass() {
    let scene = generate("menger:2").unwrap();
    let mut g = in_parts(&scene, [16, 16, 16], 0.02);
    assert!(
        g.scene_parts(Precision::F32) > cast_vulkan::JOINED_MAX as usize,
        "{} parts",
        g.scene_parts(Precision::F32)
    );
    let cam = common::sized(40, 30);
    let f = same_frame(&mut g, "vk-single", "f32", &cam, "menger:2 in many parts");
    assert!(!f.joined && !f.host_lists, "{f:?}");
    clean(&g);
}

/// Overflowing rays in every part: each part's overflow recast lists its
/// misses for the next part as the main pass does.
#[test]
fn overflowing_rays_in_parts_are_recast_part_by_part_on_the_device() {
    // Slabs along x in every cell (twice the crossings that overflow the
    // frame's buffers across a whole cell: past them wherever a ray
    // crosses most of a cell), a cell a part (each part holds every
    // triangle: about half the bytes).
    let mut g = in_parts(
        &common::slabs(2 * common::OVERFLOWING_SLABS),
        [1, 2, 2],
        0.52,
    );
    for p in [Precision::F32, Precision::F64] {
        assert_eq!(g.scene_parts(p), 4, "{p:?}");
    }
    let cam = slabs_camera();
    each_walk(&mut g, &cam, "slabs in parts", |f, what| {
        assert!(f.overflow_recast > 100, "{what}: {f:?}");
    });
    clean(&g);
}

#[test]
fn reading_a_frame_the_device_does_not_hold_is_an_error() {
    let mut g = gpu(&common::validated());
    let scene = generate("menger:1").unwrap();
    upload(&mut g, &scene, None);
    let cam = common::sized(16, 12);
    assert!(g.read_hits(&cam).is_err(), "nothing cast yet");
    g.cast_on_device("vk-single", Precision::F32, &cam).unwrap();
    assert!(g.read_hits(&common::sized(12, 16)).is_err(), "another size");
    assert!(g.read_hits(&cam).is_ok());
    // A request the host path refuses is refused here too.
    assert!(g
        .cast_on_device("vk-gradient", PrecisionMode::Adaptive, &cam)
        .is_err());
    clean(&g);
}

/// `Settings::list_spread`: list passes with each listed ray on the first
/// of 2 … 32 invocations answer bit for bit as with one invocation each —
/// the adaptive recast and overflow recasts, listed on the device and by
/// the host.
#[test]
fn spread_list_passes_answer_as_packed_ones() {
    let mut g = gpu(&common::validated());
    let scene = generate("menger-flush:2").unwrap();
    let cam = common::sized(61, 47);
    let slabs_cam = Camera {
        eye: DVec3::new(3.0, 0.2, 0.3),
        target: DVec3::new(0.0, 0.1, 0.0),
        ..common::sized(40, 30)
    };
    let mut want = Vec::new();
    for spread in [1, 2, 8, 32] {
        g.settings_mut().list_spread = spread;
        upload(&mut g, &scene, None);
        let f = same_frame(&mut g, "vk-single", "adaptive", &cam, "menger-flush:2");
        assert!(f.recast > 0, "spread {spread}: nothing recast");
        let a = g.read_hits(&cam).unwrap();
        upload(
            &mut g,
            &common::slabs(common::OVERFLOWING_SLABS),
            Some([1, 1, 1]),
        );
        let f = same_frame(&mut g, "vk-single", "f32", &slabs_cam, "slabs");
        assert!(f.overflow_recast > 100, "spread {spread}: {f:?}");
        let b = g.read_hits(&slabs_cam).unwrap();
        if spread == 1 {
            want = vec![a, b];
        } else {
            assert!(a == want[0], "spread {spread}: adaptive answers differ");
            assert!(b == want[1], "spread {spread}: overflow answers differ");
        }
    }
    clean(&g);
}

/// A tunnel along x through the stock `[-1, 1]³`, made of eight pieces,
/// each overlapping the next by 2–6·10⁻⁶ with its end face tilted: a ray
/// along the tunnel leaves a piece and enters the next within f32's
/// rounding at every joint (not coplanar), in a cell of its own on a 16³
/// grid — more uncertain cells than the adaptive build answers in its pass.
fn tunnel_of_pieces() -> Scene {
    let stock = grid::Mesh::cuboid(DVec3::splat(-1.0), DVec3::splat(1.0));
    let mut scene = Scene::new("tunnel of pieces", stock, "stock").unwrap();
    let xs = [-1.5, -0.75, -0.5, -0.25, 0.0, 0.25, 0.5, 0.75, 1.5];
    for w in xs.windows(2) {
        let (a, b) = (w[0], w[1]);
        let piece = grid::Mesh::cuboid(DVec3::new(a, -0.3, -0.3), DVec3::new(b, 0.3, 0.3))
            .transformed(|p| {
                if p.x == b && b < 1.5 {
                    DVec3::new(p.x + 2e-6 + 4e-6 * (p.z + 0.3) / 0.6, p.y, p.z)
                } else {
                    p
                }
            });
        scene.add_volume(piece, "piece").unwrap();
    }
    scene
}

/// The adaptive build (`AdaptiveMode::Inline`): the cells f32
/// cannot decide are answered in f64 within the f32 pass, exact against
/// the reference as the recast of whole rays is, on the host's path and
/// the device's alike (no list pass where every uncertain ray has few
/// such cells). Coarse grids give rays more uncertain cells than the pass
/// answers (and buffers that overflow); the list passes recast those, and
/// the frame stays exact.
#[test]
fn the_adaptive_build_answers_uncertain_cells_in_the_pass_and_lists_the_rest() {
    let mut g = gpu(&common::validated());
    let mut listed = 0;
    let tunnel = Camera {
        eye: DVec3::new(3.0, 0.05, 0.02),
        target: DVec3::ZERO,
        ..common::sized(96, 72)
    };
    for (name, grid, camera) in [
        ("menger-flush:2", None, common::sized(96, 72)),
        ("menger:2", None, common::sized(96, 72)),
        ("menger:3", Some([9, 9, 9]), common::sized(96, 72)),
        ("menger:4", Some([8, 8, 8]), common::sized(96, 72)),
        ("tunnel of pieces", Some([16, 16, 16]), tunnel),
    ] {
        let scene = if name == "tunnel of pieces" {
            tunnel_of_pieces()
        } else {
            generate(name).unwrap()
        };
        upload(&mut g, &scene, grid);
        let t = Tester::new(scene, camera);
        for (mode, test) in [
            (AdaptiveMode::Inline, TriangleTest::Watertight),
            (AdaptiveMode::Inline, TriangleTest::MollerTrumbore),
            (AdaptiveMode::Recast, TriangleTest::Watertight),
        ] {
            g.settings_mut().adaptive = mode;
            g.settings_mut().triangle_test = test;
            let f = g
                .cast("vk-single", PrecisionMode::Adaptive, &t.camera)
                .unwrap();
            let acc = t.check(&f.hits, Precision::F32);
            assert_eq!(acc.wrong, 0, "{name} {mode:?} {test:?}: {acc:?}");
            assert!(f.recast > 0, "{name} {mode:?}: nothing uncertain");
            if mode == AdaptiveMode::Inline {
                assert!(f.in_pass > 0, "{name}: nothing answered in the pass");
                assert_eq!(f.uncertain, f.recast, "{name}");
                listed += f.recast - f.in_pass;
            } else {
                assert_eq!(f.in_pass, 0, "{name}");
            }
            let d = same_frame(&mut g, "vk-single", "adaptive", &t.camera, name);
            // (The coarse grids' f64 recasts overflow the per-ray buffers,
            // which the host's lists take.)
            assert!(!d.host_lists || grid.is_some(), "{name} {mode:?}: {d:?}");
        }
    }
    assert!(
        listed > 0,
        "no ray had more uncertain cells than the pass answers"
    );
    clean(&g);
}

/// Regression: the f32 pass computed its ray in f32 (`ray_dir`), a few
/// units of roundoff off the exact ray: enough to pass an edge on the
/// other side than the exact ray, with no near tie along it — 3 wrong
/// pixels in the adaptive frame of `menger-flush:4` (lavapipe, either way
/// of answering uncertain rays). The adaptive build and the recast's f32
/// pass (`single-r64`) take the f64 ray rounded to f32, as the CPU casters
/// do: exact with either test.
#[test]
fn the_adaptive_builds_f32_ray_is_the_f64_ray_rounded() {
    let mut g = gpu(&common::validated());
    let scene = generate("menger-flush:4").unwrap();
    upload(&mut g, &scene, None);
    let t = Tester::new(scene, Camera::default());
    for (mode, test) in [
        (AdaptiveMode::Inline, TriangleTest::Watertight),
        (AdaptiveMode::Inline, TriangleTest::MollerTrumbore),
        (AdaptiveMode::Recast, TriangleTest::Watertight),
        (AdaptiveMode::Recast, TriangleTest::MollerTrumbore),
    ] {
        g.settings_mut().triangle_test = test;
        g.settings_mut().adaptive = mode;
        let f = g
            .cast("vk-single", PrecisionMode::Adaptive, &t.camera)
            .unwrap();
        assert_eq!(
            f.in_pass > 0,
            mode == AdaptiveMode::Inline,
            "{mode:?} {test:?}"
        );
        let acc = t.check(&f.hits, Precision::F32);
        assert_eq!(acc.wrong, 0, "{mode:?} {test:?}: {acc:?}");
    }
    clean(&g);
}

/// A stock drilled by one cylinder of `segments` sides along x: a volume
/// of about `4·segments` triangles.
fn drilled(segments: u32) -> Scene {
    let stock = grid::Mesh::cuboid(DVec3::splat(-1.0), DVec3::splat(1.0));
    let mut scene = Scene::new("drilled", stock, "stock").unwrap();
    let ring = |x: f64| {
        (0..segments).map(move |k| {
            let a = std::f64::consts::TAU * k as f64 / segments as f64;
            DVec3::new(x, 0.5 * a.cos(), 0.5 * a.sin())
        })
    };
    let positions: Vec<DVec3> = ring(-1.5).chain(ring(1.5)).collect();
    let n = segments;
    let mut triangles = Vec::new();
    for k in 0..n {
        let k1 = (k + 1) % n;
        triangles.push([k, k1, n + k1]);
        triangles.push([k, n + k1, n + k]);
    }
    for k in 1..n - 1 {
        triangles.push([0, k + 1, k]);
        triangles.push([n, n + k, n + k + 1]);
    }
    let hole = grid::Mesh::new(positions, triangles);
    scene.add_volume(hole, "hole").unwrap();
    scene
}

/// `Gpu::warm` before any scene is uploaded builds every pipeline the
/// first frame takes: that frame, kept on the device or read back, builds
/// none (the driver's compilation moved out of the first picture), over
/// coarse volumes and fine ones alike (the adaptive f32 pass's triangle
/// test depends on them: `TriangleTest::Auto`). Told of coarse volumes,
/// the warm-up misses the adaptive f32 pass over fine ones.
#[test]
fn warmed_pipelines_are_every_pipeline_a_first_frame_takes() {
    let coarse = generate("menger:2").unwrap();
    let fine = drilled(300);
    assert!(coarse.triangles_per_volume() <= cast_vulkan::FINE_VOLUME);
    assert!(fine.triangles_per_volume() > cast_vulkan::FINE_VOLUME);
    let cam = common::sized(48, 36);
    let cases = [
        ("vk-single", "f32", true),
        ("vk-single", "f32", false),
        ("vk-single", "f64", true),
        ("vk-single", "adaptive", true),
        ("vk-single", "adaptive", false),
        ("vk-packet", "f32", true),
        ("vk-cell", "f64", false),
        ("vk-gradient", "f32", true),
    ];
    for scene in [&coarse, &fine] {
        for (caster, mode, on_device) in cases {
            let what = format!(
                "{} {caster} {mode} (on the device: {on_device})",
                scene.name
            );
            let mode: PrecisionMode = mode.parse().unwrap();
            let mut g = gpu(&Settings::default());
            assert_eq!(g.pipelines_built(), 0, "{what}");
            let warmed = g
                .warm(caster, mode, on_device, scene.triangles_per_volume())
                .unwrap();
            assert!(warmed > 0, "{what}: nothing built");
            assert_eq!(g.pipelines_built(), warmed, "{what}");
            upload(&mut g, scene, None);
            if on_device {
                g.cast_on_device(caster, mode, &cam).unwrap();
            } else {
                g.cast(caster, mode, &cam).unwrap();
            }
            assert_eq!(
                g.pipelines_built(),
                warmed,
                "{what}: the first frame built pipelines warm did not"
            );
        }
    }
    let mut g = gpu(&Settings::default());
    let warmed = g
        .warm(
            "vk-single",
            PrecisionMode::Adaptive,
            false,
            coarse.triangles_per_volume(),
        )
        .unwrap();
    upload(&mut g, &fine, None);
    g.cast("vk-single", PrecisionMode::Adaptive, &cam).unwrap();
    assert_eq!(
        g.pipelines_built(),
        warmed + 1,
        "the fine scene's adaptive f32 pass takes the watertight test"
    );
}
