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

/// The cells with references, and their intervals, of a walk: the plain
/// one, or the one passing over empty bricks.
fn surface_walk<S: grid::Real>(
    flat: &grid::flat::FlatGrid<S>,
    ray: &cast_cpu::ray::tri::Ray<S>,
    skip: bool,
) -> (Vec<(usize, S, S)>, usize) {
    let mut out = Vec::new();
    let mut visited = 0;
    if let Some(mut walk) = cast_cpu::ray::dda::Dda::new(flat, ray, S::ZERO, S::from_f64(1e3)) {
        loop {
            let step = if skip {
                walk.next_occupied(&flat.occupancy)
            } else {
                walk.next()
            };
            let Some(item) = step else { break };
            visited += 1;
            if flat.cells[item.0].count > 0 {
                out.push(item);
            }
        }
    }
    (out, visited)
}

/// Rays from outside and inside the grid, in random, axis-aligned and
/// diagonal directions (the diagonals through cell corners tie boundaries
/// of two or three axes at once).
fn walk_rays(grid_box: &grid::Aabb, dims: [u32; 3], n: usize, seed: u64) -> Vec<(DVec3, DVec3)> {
    let mut rng = grid::rng::SplitMix64::new(seed);
    let (lo, hi) = (grid_box.min, grid_box.max);
    let size = hi - lo;
    let mut rays = Vec::new();
    for k in 0..n {
        let inside = lo + size * DVec3::new(rng.next_f64(), rng.next_f64(), rng.next_f64());
        let outside = lo - size * 0.5
            + size * 2.0 * DVec3::new(rng.next_f64(), rng.next_f64(), rng.next_f64());
        let o = if k % 2 == 0 { inside } else { outside };
        let d = match k % 5 {
            0 => DVec3::new(
                rng.range(-1.0, 1.0),
                rng.range(-1.0, 1.0),
                rng.range(-1.0, 1.0),
            ),
            1 => [DVec3::X, DVec3::NEG_Y, DVec3::Z][rng.below(3) as usize],
            2 => DVec3::new(1.0, 1.0, 1.0) * if rng.below(2) == 0 { 1.0 } else { -1.0 },
            3 => DVec3::new(-1.0, 1.0, 0.0),
            _ => (inside - outside).normalize_or(DVec3::X),
        };
        rays.push((o, d.normalize_or(DVec3::X)));
    }
    // From cell corners along diagonals: with cubic cells, boundaries of
    // two or three axes tie at every step.
    for k in 0..n / 4 {
        let cell = size / DVec3::from_array(dims.map(f64::from));
        let at = DVec3::new(
            rng.below(8) as f64,
            rng.below(8) as f64,
            rng.below(8) as f64,
        );
        let flip = |b: bool| if b { -1.0 } else { 1.0 };
        let d = DVec3::new(
            flip(rng.below(2) == 0),
            flip(rng.below(2) == 0),
            if k % 3 == 0 {
                0.0
            } else {
                flip(rng.below(2) == 0)
            },
        );
        let o = lo + cell * at;
        rays.push((o, d.normalize()));
    }
    rays
}

/// Every ray's surface cells, plain walk against skipping walk, bitwise;
/// returns (cell visits of the plain walks, visits skipped).
fn compare_walks<S: grid::Real>(
    flat: &grid::flat::FlatGrid<S>,
    rays: &[(DVec3, DVec3)],
) -> (usize, usize) {
    let (mut total, mut skipped) = (0, 0);
    for (i, &(o, d)) in rays.iter().enumerate() {
        let r = cast_cpu::ray::tri::Ray::<S>::new(o, d);
        let ((a, va), (b, vb)) = (surface_walk(flat, &r, false), surface_walk(flat, &r, true));
        let bits = |v: Vec<(usize, S, S)>| -> Vec<(usize, f64, f64)> {
            v.into_iter()
                .map(|(c, x, y)| (c, x.to_f64(), y.to_f64()))
                .collect()
        };
        assert_eq!(bits(a), bits(b), "ray {i}: {o} → {d}");
        total += va;
        skipped += va - vb;
    }
    (total, skipped)
}

#[test]
fn walk_over_empty_bricks_meets_every_surface_cell_of_the_plain_walk() {
    // Classified grids (as cast) whose sizes are not multiples of the brick
    // edge; a grid of one brick row.
    for (name, dims) in [
        ("menger:3", [41, 38, 45]),
        ("drill:20", [47, 19, 61]),
        ("menger:3", [40, 40, 40]),
        ("menger:2", [4, 3, 5]),
    ] {
        let scene = generate(name).unwrap();
        let shape = GridBuilder::new(&scene)
            .resolution(Resolution::Fixed(dims))
            .shape()
            .unwrap();
        let mut cg = classify::ClassifiedGrid::new(&scene, shape);
        cg.add_volumes(&scene, 1..scene.structure_count() as u32, 2);
        let rays = walk_rays(&shape.bounds, dims, 3000, 17);
        for p in [Precision::F32, Precision::F64] {
            let (total, skipped) = match cast_cpu::Flat::new(&scene, &cg, p) {
                cast_cpu::Flat::F32(f) => compare_walks(&f, &rays),
                cast_cpu::Flat::F64(f) => compare_walks(&f, &rays),
            };
            eprintln!("{name} {dims:?} {p:?}: {skipped} of {total} cell visits skipped");
            if dims[0] > 4 {
                assert!(skipped > total / 10, "{name}: {skipped} of {total} skipped");
            }
        }
    }
}

/// A grid of exact cubic cells (edge 1/4 from the origin) whose cells are
/// marked non-empty at random, with no geometry: walks tie boundaries
/// exactly, and a corner cell the walk's tie rule visits is often one with
/// references.
fn random_occupancy_grid(dims: [u32; 3], per_mille: u64, seed: u64) -> grid::flat::FlatGrid<f64> {
    use grid::flat::{CellRecord, FlatGrid, GridMeta, Occupancy};
    let mut rng = grid::rng::SplitMix64::new(seed);
    let n = dims.iter().product::<u32>() as usize;
    let cells: Vec<CellRecord> = (0..n)
        .map(|_| CellRecord {
            first: 0,
            count: u32::from(rng.below(1000) < per_mille),
        })
        .collect();
    let meta = GridMeta {
        origin: [0.0; 3],
        max: dims.map(|d| d as f64 * 0.25),
        cell_size: [0.25; 3],
        inv_cell_size: [4.0; 3],
        dims,
        n_cells: n as u32,
        n_refs: 0,
        n_triangles: 0,
        n_structures: 0,
        occ_shift: Occupancy::SHIFT,
    };
    let occupancy = Occupancy::new(dims, &cells, Occupancy::SHIFT);
    FlatGrid {
        meta,
        cells,
        ref_tris: Vec::new(),
        ref_points: Vec::new(),
        triangles: Vec::new(),
        occupancy,
        pool: None,
    }
}

#[test]
fn walk_over_empty_bricks_keeps_the_tie_rule_at_cell_corners() {
    for (dims, per_mille) in [([40, 40, 40], 2), ([21, 34, 13], 10), ([64, 8, 64], 1)] {
        let flat = random_occupancy_grid(dims, per_mille, 5);
        let b = grid::Aabb::new(DVec3::ZERO, DVec3::from_array(flat.meta.max));
        let rays = walk_rays(&b, dims, 8000, 23);
        let (total, skipped) = compare_walks(&flat, &rays);
        assert!(
            skipped > total / 4,
            "{dims:?}: {skipped} of {total} skipped"
        );
    }
}
