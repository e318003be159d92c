//! `cpu-nearest` against the all-triangles brute-force caster, both
//! precisions, on small scenes and unusual cameras.

use cast_cpu::{brute_force_nearest, cast, Flat};
use grid::glam::DVec3;
use grid::{generate::generate, Camera, GridBuilder, HitBuffer, Precision, Resolution};

struct Mismatch {
    hit_miss: usize,
    depth: usize,
    pixels: usize,
}

fn compare(a: &HitBuffer, b: &HitBuffer, rel_tol: f64) -> Mismatch {
    let mut m = Mismatch {
        hit_miss: 0,
        depth: 0,
        pixels: a.len(),
    };
    for i in 0..a.len() {
        let (ha, hb) = (a.triangle[i] != u32::MAX, b.triangle[i] != u32::MAX);
        if ha != hb {
            m.hit_miss += 1;
        } else if ha {
            let (ta, tb) = (a.t[i] as f64, b.t[i] as f64);
            if (ta - tb).abs() > rel_tol * tb.abs() {
                m.depth += 1;
            }
        }
    }
    m
}

fn cameras() -> Vec<(&'static str, Camera)> {
    let small = Camera {
        width: 61,
        height: 47,
        ..Camera::default()
    };
    vec![
        ("default", small),
        (
            "inside grid",
            Camera {
                eye: DVec3::new(0.3, 0.2, 0.9),
                target: DVec3::new(-0.5, -0.4, -0.9),
                fovy_deg: 70.0,
                ..small
            },
        ),
        (
            "along an axis",
            Camera {
                eye: DVec3::new(0.0, 0.0, 4.0),
                target: DVec3::ZERO,
                ..small
            },
        ),
        (
            "along a grid plane",
            Camera {
                eye: DVec3::new(3.0, 0.0, 0.0),
                target: DVec3::new(0.0, 0.0, 0.1),
                up: DVec3::Z,
                ..small
            },
        ),
    ]
}

#[test]
fn nearest_agrees_with_brute_force() {
    for spec in ["menger:2", "menger-flush:2", "drill:12", "random:25:3"] {
        let scene = generate(spec).unwrap();
        for dims in [None, Some([7, 5, 9])] {
            let mut b = GridBuilder::new(&scene);
            if let Some(d) = dims {
                b = b.resolution(Resolution::Fixed(d));
            }
            let grid = b.build().unwrap();
            for (cam_name, cam) in cameras() {
                let oracle = brute_force_nearest(&scene, &grid.bounds(), &cam, 2);
                for p in [Precision::F64, Precision::F32] {
                    let flat = Flat::new(&scene, &grid, p);
                    let hits = cast(
                        "cpu-nearest",
                        &scene,
                        Some(&flat),
                        flat.precision(),
                        &cam,
                        2,
                    )
                    .unwrap();
                    let m = compare(
                        &hits,
                        &oracle,
                        if p == Precision::F64 { 1e-9 } else { 1e-4 },
                    );
                    // f64 follows the same arithmetic as the oracle; f32 may
                    // disagree only on rays through edges (a few pixels).
                    let allowed = if p == Precision::F64 {
                        0
                    } else {
                        m.pixels / 500
                    };
                    assert!(
                        m.hit_miss <= allowed && m.depth <= allowed,
                        "{spec} {dims:?} {cam_name} {p}: {} hit/miss, {} depth mismatches of {}",
                        m.hit_miss,
                        m.depth,
                        m.pixels
                    );
                }
            }
        }
    }
}

#[test]
fn nearest_is_deterministic_across_thread_counts() {
    let scene = generate("random:30:8").unwrap();
    let grid = GridBuilder::new(&scene).build().unwrap();
    let flat = Flat::new(&scene, &grid, Precision::F32);
    let cam = Camera {
        width: 40,
        height: 33,
        ..Camera::default()
    };
    let a = cast(
        "cpu-nearest",
        &scene,
        Some(&flat),
        flat.precision(),
        &cam,
        1,
    )
    .unwrap();
    let b = cast(
        "cpu-nearest",
        &scene,
        Some(&flat),
        flat.precision(),
        &cam,
        7,
    )
    .unwrap();
    assert_eq!(a, b);
}

#[test]
fn hit_buffer_follows_conventions() {
    let scene = generate("menger:0").unwrap();
    let grid = GridBuilder::new(&scene).build().unwrap();
    let flat = Flat::new(&scene, &grid, Precision::F64);
    let cam = Camera {
        width: 32,
        height: 32,
        eye: DVec3::new(0.0, 0.0, 5.0),
        target: DVec3::ZERO,
        ..Camera::default()
    };
    let h = cast(
        "cpu-nearest",
        &scene,
        Some(&flat),
        flat.precision(),
        &cam,
        2,
    )
    .unwrap();
    let frame = cam.frame();
    for j in 0..32 {
        for i in 0..32 {
            let k = (j * 32 + i) as usize;
            let d = cam.ray_dir(i, j);
            if h.triangle[k] == u32::MAX {
                assert_eq!(
                    (h.t[k], h.z[k], h.depth[k], h.structure[k]),
                    (f32::INFINITY, f32::INFINITY, 1.0, u32::MAX)
                );
                continue;
            }
            // The front face of the cube is z = 1: t·d.z = 4.
            assert!((h.t[k] as f64 * -d.z - 4.0).abs() < 1e-5);
            assert!((h.z[k] as f64 - h.t[k] as f64 * d.dot(frame.f)).abs() < 1e-5);
            assert!((h.depth[k] as f64 - cam.depth(h.z[k] as f64)).abs() < 1e-6);
            // Barycentrics reproduce the hit point.
            let [v0, v1, v2] = scene.triangle(h.triangle[k]);
            let (u, v) = (h.u[k] as f64, h.v[k] as f64);
            let p = v0 * (1.0 - u - v) + v1 * u + v2 * v;
            assert!((p - (cam.eye + d * h.t[k] as f64)).length() < 1e-5);
            assert_eq!(h.structure[k], 0);
        }
    }
    assert!(h.hit_count() > 100);
}

#[test]
fn near_plane_clips() {
    let scene = generate("menger:0").unwrap();
    let grid = GridBuilder::new(&scene).build().unwrap();
    let flat = Flat::new(&scene, &grid, Precision::F32);
    let cam = Camera {
        width: 8,
        height: 8,
        eye: DVec3::new(0.0, 0.0, 5.0),
        target: DVec3::ZERO,
        near: 4.5,
        ..Camera::default()
    };
    // The front face (view depth 4) is clipped; the back face (6) is seen.
    let h = cast(
        "cpu-nearest",
        &scene,
        Some(&flat),
        flat.precision(),
        &cam,
        1,
    )
    .unwrap();
    let c = (4 * 8 + 4) as usize;
    assert!((h.z[c] - 6.0).abs() < 1e-4, "{}", h.z[c]);
}

#[test]
fn unknown_caster_and_bad_camera_are_errors() {
    let scene = generate("menger:0").unwrap();
    let grid = GridBuilder::new(&scene).build().unwrap();
    let flat = Flat::new(&scene, &grid, Precision::F32);
    assert!(cast(
        "cpu-magic",
        &scene,
        Some(&flat),
        flat.precision(),
        &Camera::default(),
        1
    )
    .is_err());
    let bad = Camera {
        near: -1.0,
        ..Camera::default()
    };
    assert!(cast(
        "cpu-nearest",
        &scene,
        Some(&flat),
        flat.precision(),
        &bad,
        1
    )
    .is_err());
}
