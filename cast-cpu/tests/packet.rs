//! `cpu-packet` against `cpu-single` and the exact reference: packet sizes,
//! odd image sizes, cameras inside the grid and along an axis.

use cast_cpu::verify::tester::Tester;
use cast_cpu::{cast, cast_with, CastOptions, Flat};
use classify::ClassifiedGrid;
use grid::glam::DVec3;
use grid::{generate::generate, Camera, GridBuilder, HitBuffer, Precision, Scene};

fn flat(scene: &Scene, p: Precision) -> Flat {
    let mut cg = ClassifiedGrid::new(scene, GridBuilder::new(scene).shape().unwrap());
    cg.add_volumes(scene, 1..scene.structure_count() as u32, 2);
    Flat::new(scene, &cg, p)
}

/// Pixels where two buffers disagree (hit/miss, or depth beyond 1e-4).
fn differing(a: &HitBuffer, b: &HitBuffer) -> usize {
    (0..a.len())
        .filter(|&k| {
            (a.triangle[k] == u32::MAX) != (b.triangle[k] == u32::MAX)
                || (a.t[k] - b.t[k]).abs() > 1e-4 * a.t[k].abs().max(1.0)
        })
        .count()
}

fn cameras() -> Vec<(&'static str, Camera)> {
    let odd = Camera {
        width: 37,
        height: 29,
        ..Camera::default()
    };
    vec![
        ("default, odd size", odd),
        (
            "inside a tunnel",
            Camera {
                eye: DVec3::new(0.0, 0.0, 0.95),
                target: DVec3::new(0.1, 0.05, -1.0),
                fovy_deg: 80.0,
                ..odd
            },
        ),
        (
            "along an axis",
            Camera {
                eye: DVec3::new(0.0, 0.0, 4.0),
                target: DVec3::ZERO,
                ..odd
            },
        ),
        (
            "wide angle, mixed directions",
            Camera {
                eye: DVec3::new(0.0, 0.0, 1.5),
                target: DVec3::ZERO,
                fovy_deg: 150.0,
                ..odd
            },
        ),
    ]
}

/// Regression: the frustum planes were oriented by the packet's central
/// ray, which for an even packet lies on two of the planes; a plane could
/// face outward and cull triangles the packet does hit.
#[test]
fn packets_of_every_size_agree_with_cpu_single() {
    for spec in ["menger:2", "random:20:4", "drill:15:3"] {
        let scene = generate(spec).unwrap();
        for p in [Precision::F64, Precision::F32] {
            let f = flat(&scene, p);
            for (name, cam) in cameras() {
                let single = cast("cpu-single", &scene, Some(&f), p, &cam, 2).unwrap();
                for size in [1, 2, 4, 8, 16] {
                    let opts = CastOptions {
                        packet: size,
                        ..CastOptions::default()
                    };
                    let packet =
                        cast_with("cpu-packet", &scene, Some(&f), p, &cam, 2, &opts).unwrap();
                    let d = differing(&single, &packet);
                    // Same counting; only rays through cell boundaries may
                    // differ by rounding (packets shear along their axis).
                    assert!(
                        d <= single.len() / 200,
                        "{spec} {p} {name} packet {size}: {d} pixels differ"
                    );
                }
            }
        }
    }
}

#[test]
fn packet_matches_the_exact_reference() {
    for spec in ["menger:3", "menger-flush:2"] {
        let t = Tester::new(
            generate(spec).unwrap(),
            Camera {
                width: 64,
                height: 48,
                ..Camera::default()
            },
        );
        for p in [Precision::F64, Precision::F32] {
            let f = flat(&t.scene, p);
            let (_, acc) = t.run("cpu-packet", Some(&f), p);
            let allowed = if p == Precision::F64 { 0 } else { 2 };
            assert!(acc.wrong <= allowed, "{spec} {p}: {acc:?}");
        }
    }
}

#[test]
fn bad_packet_sizes_are_errors() {
    let scene = generate("menger:1").unwrap();
    let f = flat(&scene, Precision::F32);
    for size in [0, 65] {
        let r = cast_with(
            "cpu-packet",
            &scene,
            Some(&f),
            Precision::F32,
            &Camera::default(),
            1,
            &CastOptions {
                packet: size,
                ..CastOptions::default()
            },
        );
        assert!(r.is_err());
    }
}

#[test]
fn simd_and_portable_kernels_give_identical_images() {
    // The AVX2 build of the kernel performs the same IEEE operations as the
    // portable one; when the CPU has AVX2 this compares the two paths
    // through the environment switch.
    let scene = generate("menger:2").unwrap();
    let f = flat(&scene, Precision::F32);
    let cam = Camera {
        width: 48,
        height: 40,
        ..Camera::default()
    };
    let a = cast("cpu-packet", &scene, Some(&f), Precision::F32, &cam, 2).unwrap();
    std::env::set_var("CAST_CPU_NO_SIMD", "1");
    let b = cast("cpu-packet", &scene, Some(&f), Precision::F32, &cam, 2).unwrap();
    std::env::remove_var("CAST_CPU_NO_SIMD");
    assert_eq!(a, b);
}
