//! The counting casters against the exact reference (analytic for Menger
//! scenes, `cpu-oracle` otherwise), both precisions, on the scenes of the
//! boolean-casters issue, unusual cameras and loaded files.

use cast_cpu::verify::tester::Tester;
use cast_cpu::Flat;
use classify::ClassifiedGrid;
use grid::glam::DVec3;
use grid::{generate::generate, Camera, Cover, GridBuilder, Mesh, Precision, Resolution, Scene};

fn classified_flat(scene: &Scene, res: Resolution, p: Precision) -> Flat {
    let shape = GridBuilder::new(scene).resolution(res).shape().unwrap();
    let mut cg = ClassifiedGrid::new(scene, shape);
    cg.add_volumes(scene, 1..scene.structure_count() as u32, 2);
    Flat::new(scene, &cg, p)
}

fn complete_flat(scene: &Scene, res: Resolution, p: Precision) -> Flat {
    let g = GridBuilder::new(scene)
        .cover(Cover::All)
        .resolution(res)
        .build()
        .unwrap();
    Flat::new(scene, &g, p)
}

fn small(w: u32, h: u32) -> Camera {
    Camera {
        width: w,
        height: h,
        ..Camera::default()
    }
}

/// Runs every counting caster in both precisions; f64 must have no wrong
/// pixel outside the grazing set, f32 at most `f32_allowed` of them.
fn check_all(name: &str, t: &Tester, res: Resolution, f32_allowed: usize) {
    for p in [Precision::F64, Precision::F32] {
        let cl = classified_flat(&t.scene, res, p);
        let co = complete_flat(&t.scene, res, p);
        for (caster, flat) in [
            ("cpu-single", Some(&cl)),
            ("cpu-packet", Some(&cl)),
            ("cpu-cell", Some(&cl)),
            ("cpu-boolean", Some(&co)),
            ("cpu-oracle", None),
        ] {
            let (_, acc) = t.run(caster, flat, p);
            let allowed = if p == Precision::F64 { 0 } else { f32_allowed };
            check_allowed(name, caster, p, &acc, allowed);
        }
        let bvh = cast_cpu::casters::bvh::BvhScene::build(&t.scene);
        let hits = cast_cpu::cast_bvh(&t.scene, &bvh, p, &t.camera, 2).unwrap();
        let acc = t.check(&hits, p);
        check_allowed(
            name,
            "cpu-bvh",
            p,
            &acc,
            if p == Precision::F64 { 0 } else { f32_allowed },
        );
    }
}

fn check_allowed(
    name: &str,
    caster: &str,
    p: Precision,
    acc: &cast_cpu::verify::accuracy::Accuracy,
    allowed: usize,
) {
    assert!(
        acc.wrong <= allowed,
        "{name} {caster} {p}: {} wrong ({} hit/miss, {} depth) of {}, {} grazing",
        acc.wrong,
        acc.hit_miss,
        acc.depth,
        acc.pixels,
        acc.grazing
    );
}

#[test]
fn menger_scenes_match_the_analytic_sponge() {
    for spec in ["menger:1", "menger:2", "menger:3", "menger-flush:2"] {
        let t = Tester::new(generate(spec).unwrap(), small(64, 48));
        assert!(t.reference.hit_count() > 500, "{spec}");
        check_all(spec, &t, Resolution::Auto, 2);
        check_all(spec, &t, Resolution::Fixed([9, 7, 11]), 2);
    }
}

#[test]
fn analytic_sponge_agrees_with_the_oracle() {
    // The analytic reference is itself checked against the triangle oracle.
    for spec in ["menger:2", "menger-flush:2"] {
        let scene = generate(spec).unwrap();
        let cam = small(64, 48);
        let t = Tester::new(scene, cam);
        let (_, acc) = t.run("cpu-oracle", None, Precision::F64);
        assert_eq!(acc.wrong, 0, "{spec}: {acc:?}");
    }
}

#[test]
fn drill_and_random_scenes() {
    for spec in ["drill:30:2", "random:40:3", "random:25:9"] {
        let t = Tester::new(generate(spec).unwrap(), small(56, 42));
        check_all(spec, &t, Resolution::Auto, 2);
    }
}

#[test]
fn flush_tunnels_leave_open_holes() {
    // menger-flush:1 seen head-on through the x-tunnel: the tie rule makes
    // the coplanar tunnel end and stock face cancel (no skin).
    let cam = Camera {
        eye: DVec3::new(4.0, 0.0, 0.0),
        target: DVec3::ZERO,
        width: 33,
        height: 33,
        fovy_deg: 10.0,
        ..Camera::default()
    };
    let scene = generate("menger-flush:1").unwrap();
    let t = Tester::new(scene, cam);
    let centre = (16 * 33 + 16) as usize;
    assert_eq!(
        t.reference.triangle[centre],
        u32::MAX,
        "reference sees through"
    );
    for p in [Precision::F32, Precision::F64] {
        let cl = classified_flat(&t.scene, Resolution::Auto, p);
        let (hits, acc) = t.run("cpu-single", Some(&cl), p);
        assert_eq!(
            hits.triangle[centre],
            u32::MAX,
            "{p}: a skin over the flush tunnel"
        );
        assert_eq!(acc.wrong, 0, "{p}: {acc:?}");
    }
}

#[test]
fn cameras_inside_the_grid_and_along_axes() {
    let scene = generate("menger:2").unwrap();
    let cams = [
        // Inside a level-0 tunnel, looking along it.
        Camera {
            eye: DVec3::new(0.0, 0.0, 0.95),
            target: DVec3::new(0.1, 0.05, -1.0),
            fovy_deg: 80.0,
            ..small(40, 30)
        },
        // Along an axis from outside.
        Camera {
            eye: DVec3::new(0.0, 0.0, 4.0),
            target: DVec3::ZERO,
            ..small(40, 30)
        },
        // Inside the material (near plane beyond the first wall).
        Camera {
            eye: DVec3::new(0.9, 0.9, 0.9),
            target: DVec3::new(-1.0, -0.8, -0.9),
            near: 0.05,
            ..small(40, 30)
        },
    ];
    for (k, cam) in cams.into_iter().enumerate() {
        let t = Tester::new(scene.clone(), cam);
        check_all(&format!("menger:2 camera {k}"), &t, Resolution::Auto, 2);
    }
}

#[test]
fn loaded_files_and_scene_file() {
    let dir = std::env::temp_dir().join(format!("cast-cpu-files-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    // A block with a pocket and a through hole, written as STL and read back.
    let stock = Mesh::cuboid(DVec3::new(-1.0, -0.5, -1.0), DVec3::new(1.0, 0.5, 1.0));
    let pocket = Mesh::cuboid(DVec3::new(-0.6, 0.1, -0.6), DVec3::new(0.6, 0.7, 0.6));
    let hole = grid::generate::tool_mesh(0.2, 2.0, 0.0, 24)
        .transformed(|p| DVec3::new(p.x + 0.3, p.z - 1.0, p.y));
    let files = [
        ("stock.stl", &stock),
        ("pocket.stl", &pocket),
        ("hole.stl", &hole),
    ];
    for (n, m) in files {
        std::fs::write(dir.join(n), grid::io::to_binary_stl(m)).unwrap();
    }
    let mut scene = Scene::new(
        "files",
        grid::io::load_mesh(&dir.join("stock.stl")).unwrap(),
        "stock",
    )
    .unwrap();
    for n in ["pocket.stl", "hole.stl"] {
        scene
            .add_volume(grid::io::load_mesh(&dir.join(n)).unwrap(), n)
            .unwrap();
    }
    let t = Tester::new(scene, small(48, 36));
    check_all("files", &t, Resolution::Auto, 2);
    let example = grid::io::load_scene_file(
        &std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../scenes/example.toml"),
        &|_, _| {},
    )
    .unwrap();
    let t = Tester::new(example, small(48, 36));
    check_all("example.toml", &t, Resolution::Auto, 2);
}

#[test]
fn image_does_not_depend_on_the_order_of_volumes() {
    let base = generate("random:30:5").unwrap();
    let mesh_of = |s: &Scene, id: u32| {
        let info = &s.structures()[id as usize];
        let mut m = Mesh::default();
        for t in info.first_triangle..info.first_triangle + info.triangle_count {
            let b = m.positions.len() as u32;
            m.positions.extend(s.triangle(t));
            m.triangles.push([b, b + 1, b + 2]);
        }
        m
    };
    let mut rev = Scene::new("rev", mesh_of(&base, 0), "stock").unwrap();
    for v in (1..base.structure_count() as u32).rev() {
        rev.add_volume(mesh_of(&base, v), "v").unwrap();
    }
    let cam = small(48, 36);
    let a = Tester::new(base, cam);
    for p in [Precision::F64, Precision::F32] {
        let fa = classified_flat(&a.scene, Resolution::Auto, p);
        let fb = classified_flat(&rev, Resolution::Auto, p);
        let threads = 2;
        let ha = cast_cpu::cast("cpu-single", &a.scene, Some(&fa), p, &cam, threads).unwrap();
        let hb = cast_cpu::cast("cpu-single", &rev, Some(&fb), p, &cam, threads).unwrap();
        // The same pixels hit, at the same depth; only triangle ids differ.
        let acc = a.check(&hb, p);
        let acc_a = a.check(&ha, p);
        assert_eq!(acc.wrong, acc_a.wrong, "{p}");
        assert_eq!(ha.t, hb.t, "{p}: depths differ between volume orders");
    }
}

#[test]
fn the_measure_catches_a_wrong_caster() {
    // cpu-nearest ignores the subtraction: it must show many wrong pixels.
    let t = Tester::new(generate("menger:2").unwrap(), small(64, 48));
    let cl = classified_flat(&t.scene, Resolution::Auto, Precision::F64);
    let (_, acc) = t.run("cpu-nearest", Some(&cl), Precision::F64);
    assert!(acc.wrong > 100, "{acc:?}");
    // And the boolean caster on a classified (incomplete) grid goes wrong too.
    let (_, acc) = t.run("cpu-boolean", Some(&cl), Precision::F64);
    assert!(acc.wrong > 10, "{acc:?}");
}

#[test]
fn bvh_updates_by_insertion_match_a_rebuild() {
    let mut scene = generate("drill:20:4").unwrap();
    let mut bvh = cast_cpu::casters::bvh::BvhScene::build(&scene);
    let holes = [
        grid::generate::drill_hole(DVec3::new(0.2, 0.6, 0.1), DVec3::NEG_Y, 0.15, 0.6),
        grid::generate::drill_hole(DVec3::new(-0.3, 0.6, -0.2), DVec3::NEG_Y, 0.1, 0.4),
    ];
    for h in holes {
        let id = scene.add_volume(h, "hole").unwrap();
        bvh.add_structure(&scene, id);
    }
    let cam = small(48, 36);
    let rebuilt = cast_cpu::casters::bvh::BvhScene::build(&scene);
    for p in [Precision::F64, Precision::F32] {
        let a = cast_cpu::cast_bvh(&scene, &bvh, p, &cam, 2).unwrap();
        let b = cast_cpu::cast_bvh(&scene, &rebuilt, p, &cam, 2).unwrap();
        assert_eq!(a.t, b.t, "{p}");
    }
    let t = Tester::new(scene.clone(), cam);
    let a = cast_cpu::cast_bvh(&scene, &bvh, Precision::F64, &cam, 2).unwrap();
    assert_eq!(t.check(&a, Precision::F64).wrong, 0);
}

#[test]
fn frame_stats_count_the_work_of_cpu_single() {
    let scene = grid::generate::generate("menger:2").unwrap();
    let g = grid::GridBuilder::new(&scene).build().unwrap();
    let flat = grid::flat::FlatGrid::<f64>::new(&scene, &g);
    let camera = grid::Camera {
        width: 40,
        height: 30,
        ..grid::Camera::default()
    };
    let s = cast_cpu::casters::counting::frame_stats(
        &flat,
        &camera,
        cast_cpu::ray::tri::TriTest::Watertight,
    );
    assert!(s.rays > 0 && s.rays <= 1200, "{s:?}");
    assert!(s.cells >= s.surface_cells && s.surface_cells > 0, "{s:?}");
    assert!(
        s.refs >= s.tests && s.tests >= s.events && s.events > 0,
        "{s:?}"
    );
    // A view of the whole sponge: every entering ray meets a surface cell.
    assert!(s.surface_cells >= s.rays, "{s:?}");
    // The counts add up.
    let mut twice = s;
    twice.add(&s);
    assert_eq!(twice.refs, 2 * s.refs);
}

#[test]
fn adaptive_stats_count_the_recast_rays_apart() {
    let scene = grid::generate::generate("menger:3").unwrap();
    let g = grid::GridBuilder::new(&scene).build().unwrap();
    let f32g = grid::flat::FlatGrid::<f32>::new(&scene, &g);
    let f64g = grid::flat::FlatGrid::<f64>::new(&scene, &g);
    let camera = grid::Camera {
        width: 96,
        height: 72,
        ..grid::Camera::default()
    };
    let test = cast_cpu::ray::tri::TriTest::Watertight;
    let a = cast_cpu::casters::counting::adaptive_stats(&f32g, &f64g, &camera, test);
    // The whole frame is frame_stats' f32 frame.
    assert_eq!(
        a.all,
        cast_cpu::casters::counting::frame_stats(&f32g, &camera, test)
    );
    // As many recasts as the adaptive caster makes, each a whole f64 ray.
    let (_, n) = cast_cpu::casters::counting::cast_adaptive(
        &scene,
        &f32g,
        &f64g,
        &camera,
        1,
        cast_cpu::count::Mode::CellPrimary,
        test,
    );
    assert!(n > 0, "menger:3 has rays f32 cannot decide");
    assert_eq!(a.uncertain.rays, n as u64);
    assert_eq!(a.recast.rays, n as u64);
    assert!(
        a.uncertain.cells <= a.all.cells && a.recast.cells > 0,
        "{a:?}"
    );
}

fn record(v: [[f64; 3]; 3]) -> grid::flat::TriRecord<f32> {
    let [a, b, c] = v.map(grid::glam::DVec3::from_array);
    let n = (b - a).cross(c - a).normalize();
    let f = |p: grid::glam::DVec3| p.as_vec3().to_array();
    grid::flat::TriRecord {
        normal: f(n),
        structure: 1,
        ..grid::flat::TriRecord::bare(f(a), f(b), f(c))
    }
}

/// Regression: crossings at equal f32 distances were taken as coplanar
/// faces (exempt from the adaptive recast), though a stock face and a
/// tunnel wall meeting at an edge are not — a wrong pixel of `menger:5`
/// on the GPU. Coplanarity is a property of the planes.
#[test]
fn coplanar_is_decided_by_the_planes_not_by_the_distances() {
    use cast_cpu::count::coplanar;
    let stock = record([[1.0, -1.0, -1.0], [1.0, 1.0, -1.0], [1.0, -1.0, 1.0]]);
    // The same plane from other vertices, facing the other way (a flush
    // tunnel end).
    let flush = record([[1.0, 0.2, 0.3], [1.0, 0.1, 0.9], [1.0, 0.7, 0.4]]);
    // A tunnel wall meeting the stock face at an edge.
    let wall = record([[1.0, 0.5, 0.0], [0.9, 0.5, 0.0], [1.0, 0.5, 0.1]]);
    // A parallel plane 1e-3 inside.
    let parallel = record([[0.999, -1.0, -1.0], [0.999, 1.0, -1.0], [0.999, -1.0, 1.0]]);
    // A rotated plane through the same points, rounded to f32.
    let tilted = |o: f64| {
        record([
            [0.3 + o, 0.6, 0.1],
            [0.7 + o, -0.2, 0.5],
            [0.1 + o, 0.9, -0.8],
        ])
    };
    assert!(coplanar(&stock, &flush));
    assert!(coplanar(&flush, &stock));
    assert!(!coplanar(&stock, &wall));
    assert!(!coplanar(&stock, &parallel));
    assert!(coplanar(&tilted(0.0), &tilted(0.0)));
    assert!(!coplanar(&tilted(0.0), &tilted(1e-3)));
}

/// Regression: with Möller–Trumbore (not watertight) the adaptive frame of
/// `menger:5` had 4 wrong pixels: rays through shared edges lost or
/// doubled a crossing in f32, which no near tie shows. The adaptive f32
/// pass flags tests within rounding of an edge
/// (`ray::tri::moller_trumbore_edges`); the benchmark view is exact with either
/// test.
#[test]
fn adaptive_moller_trumbore_flags_rays_through_edges() {
    use cast_cpu::ray::tri::TriTest;
    let scene = generate("menger:5").unwrap();
    let shape = GridBuilder::new(&scene).shape().unwrap();
    let mut cg = ClassifiedGrid::new(&scene, shape);
    cg.add_volumes(&scene, 1..scene.structure_count() as u32, 2);
    let f32g = grid::flat::FlatGrid::<f32>::new(&scene, &cg);
    let f64g = grid::flat::FlatGrid::<f64>::new(&scene, &cg);
    let t = Tester::new(scene, Camera::default());
    for test in [TriTest::MollerTrumbore, TriTest::Watertight] {
        let options = cast_cpu::CastOptions {
            triangle_test: test,
            ..Default::default()
        };
        let (h, recast) =
            cast_cpu::cast_adaptive("cpu-single", &t.scene, &f32g, &f64g, &t.camera, 2, &options)
                .unwrap();
        let acc = t.check(&h, Precision::F32);
        assert_eq!(acc.wrong, 0, "{test:?}: {acc:?}, {recast} recast");
        assert!(recast < 5000, "{test:?}: {recast} recast");
    }
}

/// Regression: `cpu-boolean`'s adaptive frame with Möller–Trumbore had two
/// wrong pixels on the stress suite's axis view: rays through the stock
/// face's diagonal, flagged by the f32 pass, doubled the stock's entry
/// again in an f64 recast that took Möller–Trumbore too (one counter along
/// the ray keeps the error). The recast takes the watertight test
/// (`casters::counting::RECAST_TEST`).
#[test]
fn the_adaptive_recast_is_watertight_on_the_stock_diagonal() {
    use cast_cpu::ray::tri::TriTest;
    assert_eq!(
        cast_cpu::casters::counting::RECAST_TEST,
        TriTest::Watertight
    );
    let c = cast_cpu::verify::stress::axis_parallel_rays_and_rays_along_grid_planes().remove(0);
    assert_eq!(c.name, "axis");
    let t = Tester::new(c.scene, c.camera);
    let all = GridBuilder::new(&t.scene)
        .cover(grid::Cover::All)
        .build()
        .unwrap();
    let f32g = grid::flat::FlatGrid::<f32>::new(&t.scene, &all);
    let f64g = grid::flat::FlatGrid::<f64>::new(&t.scene, &all);
    let options = cast_cpu::CastOptions {
        triangle_test: TriTest::MollerTrumbore,
        ..Default::default()
    };
    let (h, recast) = cast_cpu::cast_adaptive(
        "cpu-boolean",
        &t.scene,
        &f32g,
        &f64g,
        &t.camera,
        2,
        &options,
    )
    .unwrap();
    let acc = t.check(&h, Precision::F32);
    assert!(recast > 0, "the diagonal's rays are flagged");
    assert_eq!(acc.wrong, 0, "{acc:?}, {recast} recast");
}

/// Regression: consecutive ball sweeps of a finishing job end within a
/// micron of each other where they meet, so a ray leaves both there within
/// f32's rounding: 16 % of `finish15k`'s hit pixels were recast in f64 for
/// two exits whose order decides nothing. Here a pocket is cut twice, the
/// second floor tilted by 2·10⁻⁵ (both floors met within a few 10⁻⁶ of each
/// other, not coplanar to f32): the adaptive frame is exact and recasts
/// next to nothing, on both cell casters.
#[test]
fn two_exits_within_rounding_of_each_other_are_not_recast() {
    let stock = Mesh::cuboid(DVec3::splat(-1.0), DVec3::splat(1.0));
    let mut scene = Scene::new("two-floors", stock, "stock").unwrap();
    let pocket = || Mesh::cuboid(DVec3::new(-0.5, -0.5, -0.5), DVec3::new(0.5, 0.5, 2.0));
    scene.add_volume(pocket(), "first").unwrap();
    let tilted = pocket().transformed(|p| {
        let z = if p.z < 0.0 { p.z + 2e-5 * p.x } else { p.z };
        DVec3::new(p.x, p.y, z)
    });
    scene.add_volume(tilted, "second").unwrap();
    let camera = Camera {
        eye: DVec3::new(0.05, 0.1, 4.0),
        target: DVec3::ZERO,
        fovy_deg: 30.0,
        ..small(64, 48)
    };
    let t = Tester::new(scene, camera);
    let flat32 = classified_flat(&t.scene, Resolution::Auto, Precision::F32);
    let flat64 = classified_flat(&t.scene, Resolution::Auto, Precision::F64);
    let (h, acc) = t.run("cpu-single", Some(&flat64), Precision::F64);
    assert_eq!(acc.wrong, 0, "f64: {acc:?}");
    let floor = (0..h.len())
        .filter(|&i| h.structure[i] != u32::MAX && h.structure[i] != 0)
        .count();
    let (Flat::F32(f32g), Flat::F64(f64g)) = (&flat32, &flat64) else {
        unreachable!("classified_flat gives the precision asked for")
    };
    assert!(floor > 500, "{floor} pixels see the floors");
    for caster in ["cpu-single", "cpu-cell"] {
        let (h, recast) = cast_cpu::cast_adaptive(
            caster,
            &t.scene,
            f32g,
            f64g,
            &t.camera,
            2,
            &cast_cpu::CastOptions::default(),
        )
        .unwrap();
        let acc = t.check(&h, Precision::F32);
        assert_eq!(acc.wrong, 0, "{caster}: {acc:?}, {recast} recast");
        assert!(recast * 20 < floor, "{caster}: {recast} of {floor} recast");
    }
}

/// Traces `pixels` of `spec` (default camera and grid) in the adaptive f32
/// pass of `mode` and asserts each answer is right against the exact
/// reference or flagged uncertain (then recast in f64); returns how many
/// were flagged.
fn right_or_flagged(spec: &str, mode: cast_cpu::count::Mode, pixels: &[(u32, u32)]) -> usize {
    use cast_cpu::count::walk::{trace, Scratch};
    use cast_cpu::ray::tri::Ray;
    use cast_cpu::verify::accuracy::Tolerance;
    use cast_cpu::verify::reference::Reference;
    let scene = generate(spec).unwrap();
    let shape = GridBuilder::new(&scene).shape().unwrap();
    assert_eq!(
        shape.dims,
        [201, 201, 201],
        "the grid the pixels were found on"
    );
    let mut cg = ClassifiedGrid::new(&scene, shape);
    cg.add_volumes(&scene, 1..scene.structure_count() as u32, 2);
    let f32g = grid::flat::FlatGrid::<f32>::new(&scene, &cg);
    let camera = Camera::default();
    let exact = Reference::for_scene(&scene, &camera);
    let extent = scene.bounds().extent().max_element();
    let tol = Tolerance::new(Precision::F32, &camera, extent);
    let mut scratch = Scratch::<f32>::default();
    scratch.edges = true;
    let mut flagged = 0;
    for &(i, j) in pixels {
        let pr = camera.ray(i, j);
        let ray = Ray::<f32>::new(pr.o, pr.d);
        let h = trace(
            &f32g,
            &ray,
            pr.t0 as f32,
            pr.t1 as f32,
            mode,
            0,
            &mut scratch,
        );
        let e = exact.trace_ray(&pr);
        let right = match (h, e) {
            (Some(a), Some(b)) => tol.same(a.t, b.t),
            (a, b) => a.is_none() && b.is_none(),
        };
        assert!(
            right || scratch.uncertain,
            "{spec} {mode:?} pixel ({i}, {j}): f32 {h:?}, exact {e:?}, not flagged"
        );
        flagged += usize::from(scratch.uncertain);
    }
    flagged
}

/// Regression: the adaptive frame of `menger-flush:5` at the default 201³
/// had 6 wrong pixels. Each ray enters the padded grid in a boundary cell
/// whose window reaches, by its slack, a stock face just past the cell's
/// exit — where a flush tunnel end opens in the next cell, a structure the
/// boundary cell's counter does not know. f32 accepted the stock face there
/// without a near tie. A surface outside the cell's own interval is now
/// uncertain: each of these rays is either right in f32 or recast.
#[test]
fn surface_in_a_cells_margin_is_uncertain() {
    let pixels = [
        (868, 178),
        (726, 258),
        (391, 282),
        (767, 373),
        (432, 451),
        (585, 525),
    ];
    let flagged = right_or_flagged(
        "menger-flush:5",
        cast_cpu::count::Mode::CellPrimary,
        &pixels,
    );
    assert!(
        flagged > 0,
        "none of the rays is in a margin any more: the test lost its case"
    );
}

/// Regression: `cpu-cell`'s adaptive frame of `menger:5` had 123 wrong
/// pixels. Its secondary rays start at the cell entry; a face crossed
/// within rounding of that point (found in the window's margin) was seen
/// by the secondary ray as already passed and counted again by the
/// primary ray, or the other way round, with no near tie. Such a crossing
/// now leaves the ray uncertain (and the surface-in-the-margin rule covers
/// the rest).
#[test]
fn cell_caster_crossing_at_the_cell_entry_is_uncertain() {
    let pixels = [
        (506, 92),
        (535, 143),
        (143, 145),
        (488, 157),
        (184, 229),
        (204, 256),
        (444, 264),
        (550, 315),
        (808, 315),
        (439, 337),
        (168, 339),
        (741, 416),
        (311, 438),
        (679, 451),
        (188, 465),
        (316, 477),
    ];
    let flagged = right_or_flagged("menger:5", cast_cpu::count::Mode::CellSecondary, &pixels);
    assert!(
        flagged > 0,
        "none of the rays is flagged any more: the test lost its case"
    );
}

/// Orthographic cameras (parallel rays from per-pixel origins) through
/// every CPU caster against the reference: along an axis (rays exactly on
/// cell boundaries and in the planes of faces), oblique, and with the view
/// plane inside the material (every origin its own counter), on a sponge
/// (analytic reference) and on random and drilled scenes (the oracle, each
/// ray's counter from its own origin).
#[test]
fn orthographic_views_match_the_reference() {
    let top = Camera {
        eye: DVec3::new(0.0, 0.0, 4.0),
        target: DVec3::ZERO,
        ortho: Some(2.4),
        ..small(40, 30)
    };
    let oblique = Camera {
        eye: DVec3::new(2.2, 1.8, 2.6),
        ortho: Some(3.1),
        ..small(44, 32)
    };
    let inside = Camera {
        eye: DVec3::new(0.3, 0.2, 0.45),
        target: DVec3::new(-0.7, -0.9, -1.0),
        near: 0.01,
        ortho: Some(1.7),
        ..small(40, 30)
    };
    for spec in ["menger:2", "random:25:9", "drill:30:2"] {
        let scene = generate(spec).unwrap();
        for (k, cam) in [top, oblique, inside].into_iter().enumerate() {
            let t = Tester::new(scene.clone(), cam);
            assert!(t.reference.hit_count() > 200, "{spec} camera {k}");
            check_all(&format!("{spec} ortho camera {k}"), &t, Resolution::Auto, 2);
        }
    }
}

/// The orthographic top view of `menger:1` by its geometry alone: a pixel
/// over the top face sees it at `t = z = eye.z − 1` (depth linear in `z`),
/// a pixel over the central tunnel sees through, a pixel beside the cube
/// sees nothing — whatever the caster.
#[test]
fn orthographic_top_view_of_a_sponge_by_its_geometry() {
    let scene = generate("menger:1").unwrap();
    let cam = Camera {
        eye: DVec3::new(0.0, 0.0, 4.0),
        target: DVec3::ZERO,
        ortho: Some(3.0),
        ..small(30, 30)
    };
    let f = cam.frame();
    let flat = classified_flat(&scene, Resolution::Auto, Precision::F64);
    let complete = complete_flat(&scene, Resolution::Auto, Precision::F64);
    for caster in [
        "cpu-single",
        "cpu-packet",
        "cpu-cell",
        "cpu-boolean",
        "cpu-oracle",
    ] {
        let g = match caster {
            "cpu-oracle" => None,
            "cpu-boolean" => Some(&complete),
            _ => Some(&flat),
        };
        let hits = cast_cpu::cast(caster, &scene, g, Precision::F64, &cam, 2).unwrap();
        for j in 0..cam.height {
            for i in 0..cam.width {
                let k = (j * cam.width + i) as usize;
                let o = cam.ray(i, j).o;
                assert_eq!(o.z, 4.0);
                assert_eq!(
                    o,
                    f.eye + f.r * f.px(cam.width, i) + f.v * f.py(cam.height, j)
                );
                let (x, y) = (o.x.abs(), o.y.abs());
                let want = if x > 1.0 || y > 1.0 || (x < 1.0 / 3.0 && y < 1.0 / 3.0) {
                    None
                } else {
                    Some(3.0)
                };
                let got = (hits.triangle[k] != u32::MAX).then_some(hits.t[k] as f64);
                assert_eq!(got, want, "{caster} pixel ({i}, {j}) at {o}");
                if want.is_some() {
                    assert_eq!(hits.z[k], 3.0, "{caster}: z = t");
                    assert_eq!(
                        hits.depth[k] as f64,
                        ((3.0 - cam.near) / (cam.far - cam.near)) as f32 as f64
                    );
                }
            }
        }
    }
}
