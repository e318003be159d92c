//! Out-of-core casting on whatever Vulkan the machine has (CI: lavapipe,
//! validation on): for memory budgets from "everything fits" down to a
//! sixteenth of the scene, the grid is split into parts cast front to back
//! and the hit buffer is bitwise the in-core one (same caster, same
//! precision): every part keeps the whole grid's meta, so rays walk the
//! same cells with the same parameters, and holds its box's cells only —
//! the parts walked pass by pass or (vk-single) in one pass.

mod common;

use cast_vulkan::{AdaptiveMode, DeviceKind, Gpu, Settings, TriangleTest};
use grid::flat::FlatGrid;
use grid::glam::DVec3;
use grid::PrecisionMode;
use grid::{generate::generate, Camera, GridBuilder, Precision};

#[test]
fn every_budget_gives_the_in_core_hit_buffer_bitwise() {
    let (_, f32g, f64g) = common::classified_flats("menger:3");
    let cams = [
        Camera {
            width: 64,
            height: 48,
            ..Camera::default()
        },
        // From inside the grid, looking across the split planes.
        Camera {
            eye: DVec3::new(0.0, 0.0, 0.45),
            target: DVec3::new(0.3, -0.2, -1.0),
            width: 48,
            height: 40,
            ..Camera::default()
        },
        // Orthographic, the view plane across the split planes: the parts
        // ordered from behind it.
        Camera {
            eye: DVec3::new(0.2, 0.1, 0.3),
            target: DVec3::new(-0.5, -0.6, -1.0),
            near: 0.01,
            width: 48,
            height: 40,
            ortho: Some(1.6),
            ..Camera::default()
        },
    ];
    let settings = |budget: Option<u64>| Settings {
        validation: true,
        memory_budget: budget,
        ..Settings::default()
    };
    let mut whole = Gpu::new(&settings(None)).unwrap();
    whole.upload_scene(&f32g).unwrap();
    whole.upload_scene(&f64g).unwrap();
    assert_eq!(whole.scene_parts(Precision::F32), 1);
    for div in [1u64, 2, 4, 8, 16] {
        // A part's share of the scene, its cells included (a part holds
        // its box's cells only).
        let budget = f64g.bytes() as u64 / div + 256;
        let mut g = Gpu::new(&settings(Some(budget))).unwrap();
        g.upload_scene(&f32g).unwrap();
        g.upload_scene(&f64g).unwrap();
        let parts = g.scene_parts(Precision::F64);
        assert!(
            div == 1 || parts > div as usize / 2,
            "1/{div}: {parts} parts"
        );
        for c in &cams {
            // vk-packet: the first part's packets walk footprints that
            // leave the part's box.
            for caster in ["vk-single", "vk-cell", "vk-packet"] {
                for p in [Precision::F32, Precision::F64] {
                    let a = whole.cast(caster, p, c).unwrap().hits;
                    // vk-single: the parts in one pass (joined) and pass
                    // by pass.
                    for joined in [true, false] {
                        g.settings_mut().joined = joined;
                        let f = g.cast(caster, p, c).unwrap();
                        assert!(
                            a == f.hits,
                            "1/{div} ({parts} parts) {caster} {p} eye {}, joined {joined}",
                            c.eye
                        );
                        // The joined walk names no hit's part.
                        let one_pass = joined && caster == "vk-single" && parts > 1;
                        assert_eq!(f.hit_part.is_empty(), one_pass, "1/{div} {caster}");
                        assert_eq!(f.joined, one_pass, "1/{div} {caster}");
                    }
                }
                // Scenes in parts take the list pass; so do the one-part
                // scenes here (their default, answering uncertain cells in
                // the f32 pass, keeps f32 depths where the recast has f64
                // ones: both exact, tests/on_device.rs).
                whole.settings_mut().adaptive = AdaptiveMode::Recast;
                g.settings_mut().adaptive = AdaptiveMode::Recast;
                let a = whole.cast(caster, PrecisionMode::Adaptive, c).unwrap().hits;
                for joined in [true, false] {
                    g.settings_mut().joined = joined;
                    let b = g.cast(caster, PrecisionMode::Adaptive, c).unwrap().hits;
                    assert!(a == b, "1/{div} {caster} adaptive, joined {joined}");
                }
            }
        }
        let m = g.validation_messages();
        assert!(m.is_empty(), "{}", m.join("\n"));
    }
}

/// The joined walk's Möller–Trumbore twins (`-joined-mt`): at 1/8 of the
/// scene, the in-core frame bitwise, f32 and adaptive.
#[test]
fn the_joined_walk_with_moller_trumbore_is_the_in_core_frame() {
    let (_, f32g, f64g) = common::classified_flats("menger:3");
    let settings = |budget: Option<u64>| Settings {
        validation: true,
        memory_budget: budget,
        triangle_test: TriangleTest::MollerTrumbore,
        adaptive: AdaptiveMode::Recast,
        ..Settings::default()
    };
    let mut whole = Gpu::new(&settings(None)).unwrap();
    let mut g = Gpu::new(&settings(Some(f64g.bytes() as u64 / 8 + 256))).unwrap();
    for d in [&mut whole, &mut g] {
        d.upload_scene(&f32g).unwrap();
        d.upload_scene(&f64g).unwrap();
    }
    assert!(g.scene_parts(Precision::F32) > 2);
    let c = Camera {
        width: 64,
        height: 48,
        ..Camera::default()
    };
    let a = whole.cast("vk-single", Precision::F32, &c).unwrap();
    let b = g.cast("vk-single", Precision::F32, &c).unwrap();
    assert!(b.joined && a.hits == b.hits, "f32");
    let a = whole
        .cast("vk-single", PrecisionMode::Adaptive, &c)
        .unwrap();
    let b = g.cast("vk-single", PrecisionMode::Adaptive, &c).unwrap();
    assert!(b.joined && a.hits == b.hits, "adaptive");
    let m = g.validation_messages();
    assert!(m.is_empty(), "{}", m.join("\n"));
}

#[test]
fn a_cell_over_the_budget_is_a_clear_error() {
    // Parts cannot be smaller than one cell (and the whole cell array).
    let scene = generate("menger:2").unwrap();
    let g0 = GridBuilder::new(&scene).build().unwrap();
    let flat = FlatGrid::<f32>::new(&scene, &g0);
    let mut g = Gpu::new(&Settings {
        memory_budget: Some(64),
        ..Settings::default()
    })
    .unwrap();
    let e = g.upload_scene(&flat).unwrap_err();
    assert!(e.to_string().contains("alone needs"), "{e}");
}

#[test]
fn a_lower_binding_limit_splits_the_scene_and_refuses_a_live_upload() {
    let (scene, f32g, _) = common::classified_flats("menger:3");
    let whole_settings = Settings {
        validation: true,
        ..Settings::default()
    };
    let mut whole = Gpu::new(&whole_settings).unwrap();
    whole.upload_scene(&f32g).unwrap();
    // Half the largest buffer (the reference points), and room for the
    // cell array every part carries whole.
    let limit = (f32g.ref_points.len() * 12 / 2).max(f32g.cells.len() * 8 + 4096) as u64;
    assert!(
        limit < (f32g.ref_points.len() * 12) as u64,
        "menger:3 is too small for the test"
    );
    let mut small = Gpu::new(&Settings {
        max_binding: Some(limit),
        ..whole_settings.clone()
    })
    .unwrap();
    assert_eq!(small.binding_limit(), limit);
    small.upload_scene(&f32g).unwrap();
    assert!(small.scene_parts(Precision::F32) >= 2);
    let c = Camera {
        width: 64,
        height: 48,
        ..Camera::default()
    };
    let a = whole.cast("vk-single", Precision::F32, &c).unwrap().hits;
    let b = small.cast("vk-single", Precision::F32, &c).unwrap().hits;
    assert!(a == b, "the split frame differs");
    // A live scene is one part: it cannot fit.
    let shape = GridBuilder::new(&scene).shape().unwrap();
    let mut cg = classify::ClassifiedGrid::new(&scene, shape);
    cg.add_volumes(&scene, 1..scene.structure_count() as u32, 2);
    match small.upload_live::<f32>(&scene, &cg) {
        Err(cast_vulkan::VkError::TooLarge { limit: l, .. }) => assert_eq!(l, limit),
        other => panic!("expected TooLarge, got {other:?}"),
    }
    let m = small.validation_messages();
    assert!(m.is_empty(), "{}", m.join("\n"));
}

/// Regression (a list pass dispatched `count / 64` work groups along x
/// alone: past 65 535 groups, lavapipe's limit, 4 194 240 listed pixels,
/// the dispatch broke the device's limits): a later part's list of over
/// 4.2 million pixels is cast in a two-dimensional grid of work groups,
/// with the in-core answers.
#[test]
fn a_list_of_millions_of_pixels_stays_within_the_work_group_limits() {
    let (_, f32g, _) = common::classified_flats("menger:1");
    // Most rays miss the sponge: nearly every pixel is listed for the
    // second part.
    let cam = Camera {
        eye: DVec3::new(0.0, 0.0, 9.0),
        target: DVec3::ZERO,
        ..common::sized(2200, 2000)
    };
    let mut whole = Gpu::new(&common::validated()).unwrap();
    whole.upload_scene(&f32g).unwrap();
    let mut g = Gpu::new(&Settings {
        memory_budget: Some(f32g.bytes() as u64 / 2 + 256),
        ..common::validated()
    })
    .unwrap();
    g.upload_scene(&f32g).unwrap();
    assert!(g.scene_parts(Precision::F32) >= 2);
    let a = whole.cast("vk-single", Precision::F32, &cam).unwrap().hits;
    let b = g.cast("vk-single", Precision::F32, &cam).unwrap().hits;
    assert!(a.hit_count() > 0 && a.hit_count() < a.len() / 4);
    assert!(a == b);
    common::clean(&g);
}

/// The instrumented build over parts (`Gpu::cast_stats`) counts the joined
/// walk's work: every ray once, and the surface cells, references, tests
/// and crossings of the in-core walk (only the empty cells walked may
/// differ: the brick skipping restarts at each part's boundary).
#[test]
fn the_joined_walk_counts_the_in_core_work() {
    let (_, f32g, _) = common::classified_flats("menger:3");
    let camera = Camera {
        width: 40,
        height: 30,
        ..Camera::default()
    };
    let count = |budget: Option<u64>| {
        let mut g = Gpu::new(&Settings {
            validation: true,
            memory_budget: budget,
            ..Settings::default()
        })
        .unwrap();
        g.upload_scene(&f32g).unwrap();
        let parts = g.scene_parts(Precision::F32);
        let c = g.cast_stats(Precision::F32, &camera).unwrap();
        // Lavapipe has the subgroup clock: the clocked build runs in CI.
        assert!(g.shader_clock() || g.info().kind != DeviceKind::Cpu);
        common::clean(&g);
        (parts, c)
    };
    let (one, whole) = count(None);
    assert_eq!(one, 1);
    let (parts, joined) = count(Some(f32g.bytes() as u64 / 8 + 256));
    assert!(parts > 4, "{parts} parts");
    assert!(whole[0] > 0, "{whole:?}");
    // rays, surface cells, references, tests, crossings, secondary.
    for k in [0, 2, 3, 4, 5, 6, 7] {
        assert_eq!(
            joined[k], whole[k],
            "counter {k}: {joined:?} against {whole:?}"
        );
    }
    // The clocked build: whole rays outlast their walks and part changes;
    // in core there is no change of part, over parts every ray has one.
    let [ray, walk, part] = [whole[8], whole[9], whole[10]];
    assert!(ray > 0 && walk > 0 && ray >= walk, "{whole:?}");
    assert_eq!(part, 0, "{whole:?}");
    let [ray, walk, part] = [joined[8], joined[9], joined[10]];
    assert!(part > 0 && ray >= walk + part, "{joined:?}");
}
