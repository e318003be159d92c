//! Numerical stress suite (robustness issue, CPU part): every counting
//! caster, both precisions, against the exact reference on scenes and
//! cameras built to break counting casters. f64 must have no wrong pixel
//! outside the grazing set; f32 is reported (and bounded loosely).

use cast_cpu::verify::stress::{self, cam};
use cast_cpu::verify::tester::Tester;
use cast_cpu::Flat;
use classify::ClassifiedGrid;
use grid::glam::DVec3;
use grid::PrecisionMode;
use grid::{generate::generate, Camera, Cover, GridBuilder, Precision};

/// Every counting caster in both precisions and adaptive, against the
/// bounds of [`stress::Case::allowed`]: f64 0 wrong outside the grazing
/// set (but for the per-caster exceptions of known open problems), f32 at
/// most the case's bound.
fn run_case(c: stress::Case) {
    let name = &c.name;
    let t = Tester::new(c.scene.clone(), c.camera);
    // The classified grid and the grid of every triangle (cpu-boolean's),
    // flattened in each precision below.
    let shape = GridBuilder::new(&t.scene).shape().unwrap();
    let mut cg = ClassifiedGrid::new(&t.scene, shape);
    cg.add_volumes(&t.scene, 1..t.scene.structure_count() as u32, 2);
    let all = GridBuilder::new(&t.scene)
        .cover(Cover::All)
        .build()
        .unwrap();
    for (p, mode) in [
        (Precision::F64, PrecisionMode::F64),
        (Precision::F32, PrecisionMode::F32),
    ] {
        let cl = Flat::new(&t.scene, &cg, p);
        let co = Flat::new(&t.scene, &all, p);
        for (caster, flat) in [
            ("cpu-single", Some(&cl)),
            ("cpu-packet", Some(&cl)),
            ("cpu-cell", Some(&cl)),
            ("cpu-boolean", Some(&co)),
            ("cpu-oracle", None),
        ] {
            let (_, acc) = t.run(caster, flat, p);
            assert!(
                acc.wrong <= c.allowed(caster, mode),
                "{name}: {caster} {p}: {} wrong ({} hit/miss, {} depth), {} grazing of {}",
                acc.wrong,
                acc.hit_miss,
                acc.depth,
                acc.grazing,
                acc.pixels
            );
        }
    }
    adaptive_on(&c, &t, (&cg, &all));
}

/// The adaptive precision of every caster that has one, with either
/// triangle test: f64's answer (as `known` allows f64) for cpu-single,
/// cpu-cell and cpu-boolean.
fn adaptive_on(c: &stress::Case, t: &Tester, (cg, all): (&ClassifiedGrid, &grid::Grid)) {
    use cast_cpu::ray::tri::TriTest;
    let name = &c.name;
    let classified = (
        grid::flat::FlatGrid::<f32>::new(&t.scene, cg),
        grid::flat::FlatGrid::<f64>::new(&t.scene, cg),
    );
    let covered = (
        grid::flat::FlatGrid::<f32>::new(&t.scene, all),
        grid::flat::FlatGrid::<f64>::new(&t.scene, all),
    );
    for (caster, (f32g, f64g)) in [
        ("cpu-single", &classified),
        ("cpu-cell", &classified),
        ("cpu-boolean", &covered),
    ] {
        for test in [TriTest::Watertight, TriTest::MollerTrumbore] {
            let options = cast_cpu::CastOptions {
                triangle_test: test,
                ..Default::default()
            };
            let (h, _) =
                cast_cpu::cast_adaptive(caster, &t.scene, f32g, f64g, &t.camera, 2, &options)
                    .unwrap();
            let acc = t.check(&h, Precision::F32);
            let allowed = c.allowed(caster, PrecisionMode::Adaptive);
            eprintln!("{name}: {caster} adaptive {test:?}: {} wrong", acc.wrong);
            assert!(
                acc.wrong <= allowed,
                "{name}: {caster} adaptive {test:?}: {} wrong ({} hit/miss, {} depth), {} grazing; allowed {allowed}",
                acc.wrong,
                acc.hit_miss,
                acc.depth,
                acc.grazing
            );
        }
    }
}

#[test]
fn rays_through_vertices_edges_and_face_planes() {
    for c in stress::rays_through_vertices_edges_and_face_planes() {
        run_case(c);
    }
}

#[test]
fn axis_parallel_rays_and_rays_along_grid_planes() {
    for c in stress::axis_parallel_rays_and_rays_along_grid_planes() {
        run_case(c);
    }
}

#[test]
fn coplanar_and_shared_faces() {
    for c in stress::coplanar_and_shared_faces() {
        run_case(c);
    }
}

#[test]
fn far_from_the_origin_and_scaled() {
    for c in stress::far_from_the_origin_and_scaled() {
        run_case(c);
    }
}

#[test]
fn very_thin_volumes_and_slivers() {
    for c in stress::very_thin_volumes_and_slivers() {
        run_case(c);
    }
}

#[test]
fn cameras_inside_a_volume_the_stock_and_on_a_grid_boundary() {
    for c in stress::cameras_inside_a_volume_the_stock_and_on_a_grid_boundary() {
        run_case(c);
    }
}

#[test]
fn seeded_random_oriented_boxes_against_the_oracle() {
    for c in stress::seeded_random_oriented_boxes_against_the_oracle() {
        run_case(c);
    }
}

#[test]
fn moller_trumbore_is_selectable_and_watertight_is_not_worse() {
    // On a sponge seen along an axis, rays run through shared edges of the
    // tunnel walls' triangle pairs.
    let t = Tester::new(
        generate("menger:2").unwrap(),
        cam(DVec3::new(0.0, 0.0, 5.0), DVec3::ZERO, DVec3::Y),
    );
    let shape = GridBuilder::new(&t.scene).shape().unwrap();
    let mut cg = ClassifiedGrid::new(&t.scene, shape);
    cg.add_volumes(&t.scene, 1..t.scene.structure_count() as u32, 2);
    let flat = Flat::new(&t.scene, &cg, Precision::F64);
    let mut wrong = Vec::new();
    for test in [
        cast_cpu::ray::tri::TriTest::Watertight,
        cast_cpu::ray::tri::TriTest::MollerTrumbore,
    ] {
        let opts = cast_cpu::CastOptions {
            triangle_test: test,
            ..Default::default()
        };
        let h = cast_cpu::cast_with(
            "cpu-single",
            &t.scene,
            Some(&flat),
            Precision::F64,
            &t.camera,
            2,
            &opts,
        )
        .unwrap();
        wrong.push(t.check(&h, Precision::F64).wrong);
    }
    assert_eq!(wrong[0], 0);
    assert!(wrong[1] >= wrong[0]);
}

#[test]
fn adaptive_precision_recasts_only_uncertain_rays_and_matches_f64() {
    for spec in ["menger:3", "menger-flush:2", "random:20:3"] {
        let t = Tester::new(
            generate(spec).unwrap(),
            cam(DVec3::new(2.2, 1.8, 2.6), DVec3::ZERO, DVec3::Y),
        );
        let shape = GridBuilder::new(&t.scene).shape().unwrap();
        let mut cg = ClassifiedGrid::new(&t.scene, shape);
        cg.add_volumes(&t.scene, 1..t.scene.structure_count() as u32, 2);
        let f32g = grid::flat::FlatGrid::<f32>::new(&t.scene, &cg);
        let f64g = grid::flat::FlatGrid::<f64>::new(&t.scene, &cg);
        let (h, recast) = cast_cpu::cast_adaptive(
            "cpu-single",
            &t.scene,
            &f32g,
            &f64g,
            &t.camera,
            2,
            &Default::default(),
        )
        .unwrap();
        let acc = t.check(&h, Precision::F32);
        assert_eq!(acc.wrong, 0, "{spec}: {acc:?}");
        assert!(
            recast < h.len() / 4,
            "{spec}: {recast} of {} rays recast",
            h.len()
        );
    }
    let scene = generate("menger:1").unwrap();
    let shape = GridBuilder::new(&scene).shape().unwrap();
    let cg = ClassifiedGrid::new(&scene, shape);
    let (a, b) = (
        grid::flat::FlatGrid::<f32>::new(&scene, &cg),
        grid::flat::FlatGrid::<f64>::new(&scene, &cg),
    );
    assert!(cast_cpu::cast_adaptive(
        "cpu-nearest",
        &scene,
        &a,
        &b,
        &Camera::default(),
        1,
        &Default::default()
    )
    .is_err());
}

/// Beyond ~7e12 scene units f32 and adaptive returned an empty picture
/// (the ray–triangle products overflow f32): f32 is refused, adaptive
/// casts every ray in f64 and equals the f64 cast.
#[test]
fn beyond_f32_reach_f32_is_refused_and_adaptive_is_the_f64_cast() {
    let scene = stress::transformed(&generate("menger:2").unwrap(), |p| p * 1e13);
    let camera = Camera {
        width: 40,
        height: 30,
        ..Camera::fitting(&scene.bounds())
    };
    assert!(grid::check_f32_reach(&scene, &camera).is_err());
    let shape = GridBuilder::new(&scene).shape().unwrap();
    let mut cg = ClassifiedGrid::new(&scene, shape);
    cg.add_volumes(&scene, 1..scene.structure_count() as u32, 2);
    let (f32g, f64g) = (
        grid::flat::FlatGrid::<f32>::new(&scene, &cg),
        grid::flat::FlatGrid::<f64>::new(&scene, &cg),
    );
    let r = cast_cpu::cast(
        "cpu-single",
        &scene,
        Some(&Flat::F32(f32g.clone())),
        Precision::F32,
        &camera,
        2,
    );
    assert!(
        matches!(r, Err(cast_cpu::CastError::BeyondF32 { .. })),
        "{r:?}"
    );
    let want = cast_cpu::cast(
        "cpu-single",
        &scene,
        Some(&Flat::F64(f64g.clone())),
        Precision::F64,
        &camera,
        2,
    )
    .unwrap();
    assert!(want.hit_count() > 100);
    let (got, recast) = cast_cpu::cast_adaptive(
        "cpu-single",
        &scene,
        &f32g,
        &f64g,
        &camera,
        2,
        &Default::default(),
    )
    .unwrap();
    assert_eq!(recast, 40 * 30);
    assert_eq!(got.t, want.t);
    assert_eq!(got.triangle, want.triangle);
}
