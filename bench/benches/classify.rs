//! Classification benchmarks (issue "Cell classification and incremental
//! scene updates"): the full `menger:5` build at 100³, `menger:6` at 160³,
//! and adding one small volume (a drill hole) to built `menger:5` and
//! `drill:1000` scenes (`add_volume`, and `add_volumes` of one volume with
//! every core offered, as a replay calls it); a batch of 100 of
//! `menger:5`'s volumes merged at its default grid, as a batched replay
//! does; flattening `menger:5` at the default grid whole and renewed after
//! one more hole (reference points reused).
//!
//! `cargo bench -p bench --bench classify`

use classify::ClassifiedGrid;
use criterion::{criterion_group, criterion_main, Criterion};
use grid::flat::FlatGrid;
use grid::{generate::generate, Resolution, Scene};
use std::time::{Duration, Instant};

fn threads() -> usize {
    std::thread::available_parallelism().map_or(1, |n| n.get())
}

fn full_build(c: &mut Criterion) {
    let mut g = c.benchmark_group("full_build");
    g.sample_size(10);
    let m5 = generate("menger:5").unwrap();
    g.bench_function("menger5_100", |b| {
        b.iter(|| bench::build_classified(&m5, Resolution::Fixed([100; 3]), threads()).unwrap())
    });
    let m6 = generate("menger:6").unwrap();
    g.measurement_time(Duration::from_secs(60));
    g.bench_function("menger6_160", |b| {
        b.iter(|| bench::build_classified(&m6, Resolution::Fixed([160; 3]), threads()).unwrap())
    });
    g.finish();
}

fn add_one_volume(c: &mut Criterion) {
    let mut g = c.benchmark_group("add_volume");
    for (spec, res) in [
        ("menger:5", Resolution::Fixed([100; 3])),
        ("drill:1000", Resolution::Auto),
    ] {
        let mut scene = generate(spec).unwrap();
        let mut cg = bench::build_classified(&scene, res, threads()).unwrap();
        let holes = bench::holes(&scene, 100_000, 42);
        let mut next = 0;
        // Each iteration validates and adds the next hole to the scene and
        // merges it into the classified grid: the whole incremental update.
        // `add_volumes` of one volume with every core offered is the
        // replay's call (it used to start a thread per core for it).
        type Merge = fn(&mut ClassifiedGrid, &Scene, u32) -> classify::Changes;
        let ways: [(&str, Merge); 2] = [
            ("drill_hole", |cg, scene, id| cg.add_volume(scene, id)),
            ("drill_hole_add_volumes", |cg, scene, id| {
                cg.add_volumes(scene, id..id + 1, threads())
            }),
        ];
        for (name, merge) in ways {
            g.bench_function(format!("{spec}_{name}"), |b| {
                b.iter_custom(|iters| {
                    let t = Instant::now();
                    for _ in 0..iters {
                        let id = scene
                            .add_volume(holes[next % holes.len()].clone(), "hole")
                            .unwrap();
                        next += 1;
                        std::hint::black_box(merge(&mut cg, &scene, id));
                    }
                    t.elapsed()
                })
            });
        }
    }
    g.finish();
}

/// A replay's batch: the next 100 of `menger:5`'s own volumes merged with
/// their change list into its default grid (201³) holding the first
/// 6 000, every core offered — the classification half of a batched
/// live replay (`render --animate 100`), beside the device update's
/// preparation.
fn add_a_batch(c: &mut Criterion) {
    let mut g = c.benchmark_group("add_batch");
    g.sample_size(10);
    let scene = generate("menger:5").unwrap();
    let shape = grid::GridBuilder::new(&scene).shape().unwrap();
    let (start, n) = (6000, 100);
    let total = scene.structure_count() as u32;
    let fresh = || {
        let mut cg = ClassifiedGrid::new(&scene, shape);
        cg.build_volumes(&scene, 1..start, threads(), &|_| {});
        cg
    };
    let mut cg = fresh();
    let mut next = start;
    g.bench_function("menger5_100_volumes", |b| {
        b.iter_custom(|iters| {
            let mut spent = Duration::ZERO;
            for _ in 0..iters {
                if next + n > total {
                    cg = fresh();
                    next = start;
                }
                let t = Instant::now();
                std::hint::black_box(cg.add_volumes(&scene, next..next + n, threads()));
                spent += t.elapsed();
                next += n;
            }
            spent
        })
    });
    g.finish();
}

fn flatten(c: &mut Criterion) {
    let mut g = c.benchmark_group("flatten");
    g.sample_size(10);
    let mut scene = generate("menger:5").unwrap();
    let mut cg = bench::build_classified(&scene, Resolution::Auto, threads()).unwrap();
    let prev = FlatGrid::<f32>::new(&scene, &cg);
    let hole = bench::holes(&scene, 1, 7).remove(0);
    let id = scene.add_volume(hole, "hole").unwrap();
    cg.add_volume(&scene, id);
    g.bench_function("menger5_new", |b| {
        b.iter(|| FlatGrid::<f32>::new(&scene, &cg))
    });
    g.bench_function("menger5_renew_after_one_hole", |b| {
        b.iter(|| FlatGrid::<f32>::renew(&prev, &scene, &cg))
    });
    g.finish();
}

criterion_group!(benches, full_build, add_one_volume, add_a_batch, flatten);
criterion_main!(benches);
