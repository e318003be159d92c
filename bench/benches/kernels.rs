//! Micro-benchmarks of the hot kernels: triangle–box overlap, ray–triangle
//! tests (each variant), DDA steps, one cell's counting.
//!
//! `cargo bench -p bench --bench kernels`

use cast_cpu::count::walk::{trace, Mode, Scratch};
use cast_cpu::ray::dda::Dda;
use cast_cpu::ray::tri::{moller_trumbore, watertight, Ray, WatertightRay};
use criterion::{criterion_group, criterion_main, Criterion};
use grid::flat::{FlatGrid, TriRecord};
use grid::geom::TriBoxTester;
use grid::glam::DVec3;
use grid::rng::SplitMix64;
use grid::{generate::generate, GridBuilder, Resolution, V3};
use std::hint::black_box;

fn random_triangles(n: usize) -> Vec<[DVec3; 3]> {
    let mut r = SplitMix64::new(5);
    (0..n)
        .map(|_| {
            let c = DVec3::new(r.range(-1.0, 1.0), r.range(-1.0, 1.0), r.range(-1.0, 1.0));
            let mut p =
                || c + DVec3::new(r.range(-0.3, 0.3), r.range(-0.3, 0.3), r.range(-0.3, 0.3));
            [p(), p(), p()]
        })
        .collect()
}

fn tri_box(c: &mut Criterion) {
    let tris = random_triangles(1024);
    let half = DVec3::splat(0.05);
    let centres: Vec<DVec3> = (0..64)
        .map(|k| DVec3::new(k as f64 / 32.0 - 1.0, 0.1, -0.2))
        .collect();
    c.bench_function("tri_box_overlap_1024x64", |b| {
        b.iter(|| {
            let mut n = 0;
            for t in &tris {
                let tester = TriBoxTester::new(*t, half);
                for &p in &centres {
                    n += usize::from(tester.overlaps(p));
                }
            }
            black_box(n)
        })
    });
}

fn ray_triangle(c: &mut Criterion) {
    let tris: Vec<TriRecord<f32>> = random_triangles(4096)
        .iter()
        .map(|t| TriRecord {
            structure: 1,
            ..TriRecord::bare(
                V3::<f32>::from_dvec3(t[0]).to_array(),
                V3::<f32>::from_dvec3(t[1]).to_array(),
                V3::<f32>::from_dvec3(t[2]).to_array(),
            )
        })
        .collect();
    let o = DVec3::new(0.1, 0.2, 4.0);
    let d = (DVec3::new(0.0, 0.1, 0.0) - o).normalize();
    let ray = Ray::<f32>::new(o, d);
    let wray = WatertightRay::new(ray.o, ray.d);
    c.bench_function("moller_trumbore_f32_x4096", |b| {
        b.iter(|| {
            black_box(
                tris.iter()
                    .filter(|t| moller_trumbore(&ray, t).is_some())
                    .count(),
            )
        })
    });
    c.bench_function("watertight_f32_x4096", |b| {
        b.iter(|| {
            black_box(
                tris.iter()
                    .filter(|t| watertight(&wray, t).is_some())
                    .count(),
            )
        })
    });
}

fn dda_and_cell(c: &mut Criterion) {
    let scene = generate("menger:2").unwrap();
    let empty_scene = generate("menger:0").unwrap();
    let g = GridBuilder::new(&empty_scene)
        .resolution(Resolution::Fixed([256; 3]))
        .build()
        .unwrap();
    let flat: FlatGrid<f32> = FlatGrid::new(&empty_scene, &g);
    let o = DVec3::new(-3.0, -2.5, -2.0);
    let ray = Ray::<f32>::new(o, (DVec3::new(1.0, 1.0, 1.0) - o).normalize());
    c.bench_function("dda_walk_256_cube_diagonal", |b| {
        b.iter(|| black_box(Dda::new(&flat, &ray, 0.0, 100.0).map_or(0, |w| w.count())))
    });
    // The same walk passing over empty bricks (the cube's faces only hold
    // references: the inside is skipped 4³ cells at a time).
    c.bench_function("dda_walk_256_cube_diagonal_skipping", |b| {
        b.iter(|| {
            black_box(Dda::new(&flat, &ray, 0.0, 100.0).map_or(0, |mut w| {
                let mut n = 0;
                while w.next_occupied(&flat.occupancy).is_some() {
                    n += 1;
                }
                n
            }))
        })
    });
    // One cell holding every triangle of menger:2: a ray's counting there.
    let one = GridBuilder::new(&scene)
        .resolution(Resolution::Fixed([1, 1, 1]))
        .build()
        .unwrap();
    let flat1: FlatGrid<f32> = FlatGrid::new(&scene, &one);
    let o = DVec3::new(2.2, 1.8, 2.6);
    let ray = Ray::<f32>::new(o, (DVec3::new(0.05, 0.1, 0.0) - o).normalize());
    let mut scratch = Scratch::default();
    c.bench_function("cell_counting_menger2_one_cell_336_refs", |b| {
        b.iter(|| {
            black_box(trace(
                &flat1,
                &ray,
                0.1,
                100.0,
                Mode::CellPrimary,
                0,
                &mut scratch,
            ))
        })
    });
}

criterion_group!(kernels, tri_box, ray_triangle, dda_and_cell);
criterion_main!(kernels);
