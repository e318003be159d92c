//! Classification against brute force, order independence, batch versus
//! one-by-one insertion, and the change lists.

use classify::{merge, Class, ClassifiedGrid};
use grid::glam::DVec3;
use grid::{generate::generate, GridBuilder, GridShape, Mesh, Resolution, Scene};

/// Parity of crossings of a ray from `p` along an irrational direction with
/// the triangles of structure `id` (brute-force point-in-mesh).
fn inside_structure(scene: &Scene, id: u32, p: DVec3) -> bool {
    let d = DVec3::new(0.577_215_664_9, 0.311_029_995_6, 0.759_835_685_6).normalize();
    let info = &scene.structures()[id as usize];
    let mut n = 0;
    for t in info.first_triangle..info.first_triangle + info.triangle_count {
        let [a, b, c] = scene.triangle(t);
        let (e1, e2) = (b - a, c - a);
        let q = d.cross(e2);
        let det = e1.dot(q);
        if det == 0.0 {
            continue;
        }
        let s = p - a;
        let u = s.dot(q) / det;
        let r = s.cross(e1);
        let v = d.dot(r) / det;
        let t = e2.dot(r) / det;
        if u >= 0.0 && v >= 0.0 && u + v <= 1.0 && t > 0.0 {
            n += 1;
        }
    }
    n % 2 == 1
}

fn in_solid(scene: &Scene, p: DVec3) -> bool {
    inside_structure(scene, 0, p)
        && (1..scene.structure_count() as u32).all(|v| !inside_structure(scene, v, p))
}

fn classified(scene: &Scene, dims: Option<[u32; 3]>, threads: usize) -> ClassifiedGrid {
    let mut b = GridBuilder::new(scene);
    if let Some(d) = dims {
        b = b.resolution(Resolution::Fixed(d));
    }
    let mut cg = ClassifiedGrid::new(scene, b.shape().unwrap());
    cg.add_volumes(scene, 1..scene.structure_count() as u32, threads);
    cg
}

fn check_against_brute_force(scene: &Scene, cg: &ClassifiedGrid) {
    cg.validate(scene).unwrap();
    let shape = *cg.grid_shape();
    let mut checked = 0;
    for c in 0..shape.cell_count() {
        let [x, y, z] = shape.coords(c);
        let centre = shape.cell_center(x, y, z);
        match cg.class(c) {
            Class::Inside => assert!(
                in_solid(scene, centre),
                "{}: inside cell {c} centre not in solid",
                scene.name
            ),
            Class::Outside => assert!(
                !in_solid(scene, centre),
                "{}: outside cell {c} centre in solid",
                scene.name
            ),
            Class::Surface => continue,
        }
        checked += 1;
    }
    assert!(checked > 0);
}

#[test]
fn classes_agree_with_point_in_solid_brute_force() {
    let example = grid::io::load_scene_file(
        &std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../scenes/example.toml"),
        &|_, _| {},
    )
    .unwrap();
    let scenes = [
        generate("menger:2").unwrap(),
        generate("menger-flush:2").unwrap(),
        generate("drill:25:3").unwrap(),
        generate("random:30:4").unwrap(),
        example,
    ];
    for scene in &scenes {
        for dims in [None, Some([13, 7, 11]), Some([20, 20, 20])] {
            check_against_brute_force(scene, &classified(scene, dims, 2));
        }
    }
}

#[test]
fn result_does_not_depend_on_the_order_of_additions() {
    let base = generate("random:40:11").unwrap();
    let shape = GridBuilder::new(&base).shape().unwrap();
    let a = classified(&base, None, 2);
    // The same volumes in reverse order.
    let stock = mesh_of(&base, 0);
    let mut rev = Scene::new("rev", stock, "stock").unwrap();
    let n = base.structure_count() as u32;
    for v in (1..n).rev() {
        rev.add_volume(mesh_of(&base, v), "v").unwrap();
    }
    let mut b = ClassifiedGrid::new(&rev, shape);
    for v in 1..n {
        b.add_volume(&rev, v);
    }
    assert_eq!(a.classes(), b.classes());
    // References as (original structure, triangle within it).
    let orig = |s: &Scene, t: u32, reversed: bool| {
        let st = s.structure_of(t);
        let local = t - s.structures()[st as usize].first_triangle;
        let st = if reversed && st > 0 { n - st } else { st };
        (st, local)
    };
    use grid::CellRefs;
    for c in 0..shape.cell_count() {
        let mut ra: Vec<_> = a
            .cell_refs(c)
            .iter()
            .map(|&t| orig(&base, t, false))
            .collect();
        let mut rb: Vec<_> = b
            .cell_refs(c)
            .iter()
            .map(|&t| orig(&rev, t, true))
            .collect();
        ra.sort_unstable();
        rb.sort_unstable();
        assert_eq!(ra, rb, "cell {c}");
    }
}

fn mesh_of(scene: &Scene, id: u32) -> Mesh {
    let info = &scene.structures()[id as usize];
    let mut m = Mesh::default();
    for t in info.first_triangle..info.first_triangle + info.triangle_count {
        let base = m.positions.len() as u32;
        m.positions.extend(scene.triangle(t));
        m.triangles.push([base, base + 1, base + 2]);
    }
    m
}

#[test]
fn batch_insertion_equals_one_by_one_and_reports_the_same_changes() {
    let scene = generate("drill:60:5").unwrap();
    let shape = GridBuilder::new(&scene)
        .resolution(Resolution::Fixed([30, 16, 30]))
        .shape()
        .unwrap();
    let n = scene.structure_count() as u32;
    let mut one = ClassifiedGrid::new(&scene, shape);
    let mut all_changes = Vec::new();
    for v in 1..n {
        all_changes.extend(one.add_volume(&scene, v).cells);
    }
    all_changes.sort_unstable();
    all_changes.dedup();
    for threads in [1, 3] {
        let mut batch = ClassifiedGrid::new(&scene, shape);
        let ch = batch.add_volumes(&scene, 1..n, threads);
        assert_eq!(batch.classes(), one.classes());
        use grid::CellRefs;
        for c in 0..shape.cell_count() {
            assert_eq!(batch.cell_refs(c), one.cell_refs(c));
        }
        assert_eq!(ch.cells, all_changes);
        assert_eq!(batch.stats(), one.stats());
    }
}

#[test]
fn change_list_names_exactly_the_cells_that_changed() {
    use grid::CellRefs;
    let scene = generate("random:25:2").unwrap();
    let shape = GridBuilder::new(&scene).shape().unwrap();
    let mut cg = ClassifiedGrid::new(&scene, shape);
    for v in 1..scene.structure_count() as u32 {
        let before = cg.clone();
        let ch = cg.add_volume(&scene, v);
        let expect: Vec<u32> = (0..shape.cell_count())
            .filter(|&c| before.class(c) != cg.class(c) || before.cell_refs(c) != cg.cell_refs(c))
            .map(|c| c as u32)
            .collect();
        assert_eq!(ch.cells, expect, "volume {v}");
    }
}

#[test]
fn merge_table_is_the_thesis_table() {
    use Class::*;
    let table = [
        (Outside, [Outside, Outside, Outside]),
        (Surface, [Surface, Surface, Outside]),
        (Inside, [Inside, Surface, Outside]),
    ];
    for (prev, row) in table {
        for (new, want) in [Outside, Surface, Inside].into_iter().zip(row) {
            assert_eq!(merge(prev, new), want, "{prev:?} x {new:?}");
        }
    }
}

/// Regression: a tunnel that leaves the grid on both sides must make the
/// cells at the grid border outside. A flood fill from the volume box's
/// border (clipped to the grid) would start inside the tunnel and leak.
#[test]
fn tunnel_through_the_whole_grid_removes_border_cells() {
    let mut scene = Scene::new("t", Mesh::cuboid(DVec3::splat(-1.0), DVec3::ONE), "stock").unwrap();
    scene
        .add_volume(
            Mesh::cuboid(DVec3::new(-5.0, -0.5, -0.5), DVec3::new(5.0, 0.5, 0.5)),
            "tunnel",
        )
        .unwrap();
    let cg = classified(&scene, Some([16, 16, 16]), 1);
    let shape = *cg.grid_shape();
    for x in [0, 15] {
        let c = shape.index(x, 8, 8);
        assert_eq!(cg.class(c), Class::Outside, "border cell x={x}");
    }
    check_against_brute_force(&scene, &cg);
}

#[test]
fn stats_count_every_cell_and_reference() {
    use grid::CellRefs;
    let scene = generate("menger:3").unwrap();
    let cg = classified(&scene, None, 2);
    let s = cg.stats();
    assert_eq!(
        s.outside + s.surface + s.inside,
        cg.grid_shape().cell_count()
    );
    let refs: usize = (0..cg.grid_shape().cell_count())
        .map(|c| cg.cell_refs(c).len())
        .sum();
    assert_eq!(s.cell_refs, refs);
    assert_eq!(s.cell_refs, cg.ref_count());
    assert!(s.bytes > refs * 4);
    assert!(s.surface > 0 && s.outside > 0 && s.inside > 0);
}

#[test]
fn volume_missing_the_grid_changes_nothing() {
    let mut scene = generate("menger:1").unwrap();
    scene
        .add_volume(Mesh::cuboid(DVec3::splat(10.0), DVec3::splat(11.0)), "far")
        .unwrap();
    let shape: GridShape = GridBuilder::new(&scene).shape().unwrap();
    let mut cg = ClassifiedGrid::new(&scene, shape);
    cg.add_volumes(&scene, 1..4, 1);
    let before = cg.clone();
    assert!(cg.add_volume(&scene, 4).cells.is_empty());
    assert_eq!(before.classes(), cg.classes());
}

/// `FlatGrid::renew` of a grid that gained volumes (and a scene that
/// gained triangles) is `FlatGrid::new` of it, bitwise, in both
/// precisions; a previous grid of another resolution or another scene is
/// not used.
#[test]
fn a_renewed_flat_grid_is_the_new_one_bitwise() {
    use grid::flat::FlatGrid;
    fn check<S: grid::Real>(scene: &Scene, cg: &ClassifiedGrid, prev: &FlatGrid<S>) -> FlatGrid<S> {
        let renewed = FlatGrid::<S>::renew(prev, scene, cg);
        renewed.validate().unwrap();
        assert!(renewed.packed());
        assert!(renewed == FlatGrid::<S>::new(scene, cg), "{}", S::NAME);
        renewed
    }
    let scene = generate("menger:3").unwrap();
    let shape = GridBuilder::new(&scene).shape().unwrap();
    let mut cg = ClassifiedGrid::new(&scene, shape);
    let (mut f32s, mut f64s) = (
        FlatGrid::<f32>::new(&scene, &cg),
        FlatGrid::<f64>::new(&scene, &cg),
    );
    let n = scene.structure_count() as u32;
    let mut next = 1;
    for batch in [1u32, 3, 40, 200, n] {
        let end = (next + batch).min(n);
        cg.add_volumes(&scene, next..end, 2);
        next = end;
        f32s = check(&scene, &cg, &f32s);
        f64s = check(&scene, &cg, &f64s);
    }
    // Another resolution, then another scene of as many triangles.
    let coarse = GridBuilder::new(&scene)
        .resolution(Resolution::Fixed([9, 10, 11]))
        .shape()
        .unwrap();
    let mut other = ClassifiedGrid::new(&scene, coarse);
    other.add_volumes(&scene, 1..n, 2);
    check(&scene, &other, &f32s);
    // (flush tunnel ends: other triangles under the same ids)
    let moved = generate("menger-flush:3").unwrap();
    let mut cg_moved = ClassifiedGrid::new(&moved, *grid::CellRefs::shape(&cg));
    cg_moved.add_volumes(&moved, 1..n, 2);
    check(&moved, &cg_moved, &f64s);
    // A scene that grows: new meshes append triangles.
    let (mut growing, mut cg) = growing_block();
    let mut flat = FlatGrid::<f32>::new(&growing, &cg);
    for k in 0..6 {
        let id = add_slot(&mut growing, k);
        cg.add_volume(&growing, id);
        flat = check(&growing, &cg, &flat);
    }
}

/// A block of stock on a 12³ grid, its classified grid empty, for
/// scenes that grow.
fn growing_block() -> (Scene, ClassifiedGrid) {
    let scene = Scene::new(
        "block",
        Mesh::cuboid(DVec3::splat(-1.0), DVec3::ONE),
        "stock",
    )
    .unwrap();
    let shape = GridBuilder::new(&scene)
        .resolution(Resolution::Fixed([12, 12, 12]))
        .shape()
        .unwrap();
    let cg = ClassifiedGrid::new(&scene, shape);
    (scene, cg)
}

/// Adds the `k`-th of a row of slots through the block's top: its id.
fn add_slot(scene: &mut Scene, k: usize) -> u32 {
    let c = DVec3::new(-0.6 + 0.25 * k as f64, 0.7, 0.1);
    scene
        .add_volume(
            Mesh::cuboid(c - DVec3::splat(0.1), c + DVec3::new(0.1, 0.6, 0.1)),
            "hole",
        )
        .unwrap()
}

/// A pool that says no list moved (`Pool::ordered`: a compaction then
/// has nothing to do) lies as a compaction would lay it, bitwise:
/// going back along the merges after a compaction (lists shrink, or come
/// back within the room their cells kept). Lists that grew past it moved,
/// and the pool says so.
#[test]
fn an_ordered_pool_lies_as_its_compaction_would() {
    use grid::flat::FlatGrid;
    let scene = generate("random:80:3").unwrap();
    let shape = GridBuilder::new(&scene)
        .resolution(Resolution::Fixed([40, 30, 20]))
        .shape()
        .unwrap();
    let mut cg = ClassifiedGrid::new(&scene, shape);
    let mut flat = FlatGrid::<f32>::new(&scene, &cg);
    let n = scene.structure_count() as u32;
    let mut deltas = Vec::new();
    let mut moved = 0;
    for k in (1..n).step_by(8) {
        let (ch, d) = cg.add_volumes_recorded(&scene, k..(k + 8).min(n), 2);
        deltas.push(d);
        let stats = flat.update(&scene, &cg, &ch.refs);
        let ordered = flat.pool.as_ref().expect("updates made a pool").ordered;
        assert_eq!(ordered, stats.appended == 0 || stats.compacted, "{stats:?}");
        moved += usize::from(!ordered);
    }
    assert!(moved > 0, "no list moved");
    flat.compact();
    let check = |flat: &FlatGrid<f32>, what: &str| {
        assert!(flat.pool.as_ref().unwrap().ordered, "{what}");
        let mut forced = flat.clone();
        forced.pool.as_mut().unwrap().ordered = false;
        forced.compact();
        assert!(forced == *flat, "{what}");
    };
    check(&flat, "compacted");
    for (k, d) in deltas.iter().enumerate().rev() {
        let ch = cg.undo(d);
        let stats = flat.update(&scene, &cg, &ch.refs);
        assert!(stats.cells > 0 && stats.appended == 0, "{k}: {stats:?}");
        check(&flat, &format!("undone to {k}"));
        let want = FlatGrid::<f32>::new(&scene, &cg);
        for c in 0..shape.cell_count() {
            assert_eq!(flat.cell_tris(c), want.cell_tris(c), "cell {c}");
        }
    }
}

/// A compacted pool lies in Morton order, each cell's entries right after
/// the one before it, on a grid of more cells than the compaction's scan
/// takes in one piece (its running sums by chunks on every thread), and
/// holds the new grid's references and points, bitwise.
#[test]
fn a_compacted_pool_lies_in_morton_order_across_scan_chunks() {
    use grid::flat::{morton_order, FlatGrid};
    use grid::CellRefs;
    let scene = generate("random:120:5").unwrap();
    let shape = GridBuilder::new(&scene)
        .resolution(Resolution::Fixed([70, 60, 50]))
        .shape()
        .unwrap();
    let mut cg = ClassifiedGrid::new(&scene, shape);
    let mut flat = FlatGrid::<f32>::new(&scene, &cg);
    let n = scene.structure_count() as u32;
    for k in 1..n {
        let cells = cg.add_volumes(&scene, k..k + 1, 2).cells;
        flat.update(&scene, &cg, &cells);
    }
    flat.compact();
    let pool = flat.pool.as_ref().expect("updates made a pool");
    assert_eq!(flat.ref_tris.len(), pool.reserved);
    let order = morton_order(shape.dims);
    assert!(order.len() > 4 * (1 << 15), "{} cells", order.len());
    let mut at = 0u32;
    for &c in &order {
        assert_eq!(flat.cells[c as usize].first, at, "cell {c}");
        at += pool.reserve[c as usize];
    }
    let want = FlatGrid::<f32>::new(&scene, &cg);
    for c in 0..cg.shape().cell_count() {
        assert_eq!(flat.cell_tris(c), want.cell_tris(c), "cell {c}");
        assert!(flat.cell_points(c) == want.cell_points(c), "cell {c}");
    }
    flat.validate().unwrap();
}

/// `FlatGrid::update` by the change lists keeps every cell's references
/// and points those of `FlatGrid::new`, bitwise, in both precisions:
/// volumes merged in seeded batches, merges undone (cells that lose
/// references, shrink or empty), a scene that gains triangles, another
/// grid; the pool stays valid, is compacted once mostly unused, and
/// lists that shrink and grow back clip no point again.
#[test]
fn an_updated_flat_grid_has_the_new_ones_cells_bitwise() {
    use grid::flat::FlatGrid;
    use grid::CellRefs;
    fn same<S: grid::Real>(what: &str, scene: &Scene, cg: &ClassifiedGrid, flat: &FlatGrid<S>) {
        flat.validate().unwrap_or_else(|e| panic!("{what}: {e}"));
        let want = FlatGrid::<S>::new(scene, cg);
        assert!(flat.triangles == want.triangles, "{what}: triangles");
        assert_eq!(flat.meta.n_refs, want.meta.n_refs, "{what}");
        assert_eq!(flat.meta.n_triangles, want.meta.n_triangles, "{what}");
        assert_eq!(flat.meta.n_structures, want.meta.n_structures, "{what}");
        for c in 0..cg.shape().cell_count() {
            assert_eq!(flat.cell_tris(c), want.cell_tris(c), "{what}: cell {c}");
            assert!(
                flat.cell_points(c) == want.cell_points(c),
                "{what}: cell {c}"
            );
        }
        if flat.packed() {
            assert!(*flat == want, "{what}: packed but not new's");
        }
    }
    let scene = generate("random:300:7").unwrap();
    let shape = GridBuilder::new(&scene).shape().unwrap();
    let n = scene.structure_count() as u32;
    let mut cg = ClassifiedGrid::new(&scene, shape);
    let mut f32s = FlatGrid::<f32>::new(&scene, &cg);
    let mut f64s = FlatGrid::<f64>::new(&scene, &cg);
    let (mut deltas, mut next) = (Vec::new(), 1u32);
    let mut rng = grid::rng::SplitMix64::new(11);
    let (mut appended, mut in_place) = (false, false);
    for step in 0..40 {
        let cells = if next < n && (deltas.is_empty() || rng.below(3) > 0) {
            let end = (next + 1 + rng.below(24) as u32).min(n);
            let (changes, d) = cg.add_volumes_recorded(&scene, next..end, 2);
            next = end;
            deltas.push(d);
            changes.cells
        } else if let Some(d) = deltas.pop() {
            next = d.start();
            cg.undo(&d).cells
        } else {
            break;
        };
        // Every other step the cells in reverse and twice (any order,
        // repeats allowed).
        let cells: Vec<u32> = match step % 2 {
            0 => cells,
            _ => cells.iter().rev().chain(cells.iter()).copied().collect(),
        };
        let u = f32s.update(&scene, &cg, &cells);
        assert!(!u.flattened || f32s.packed(), "step {step}");
        appended |= u.appended > 0;
        in_place |= u.appended < u.cells;
        f64s.update(&scene, &cg, &cells);
        same(&format!("f32, step {step}"), &scene, &cg, &f32s);
        same(&format!("f64, step {step}"), &scene, &cg, &f64s);
    }
    assert!(
        appended && in_place,
        "appended {appended}, in place {in_place}"
    );
    // The rest merged a volume at a time (lists growing past their room
    // move), the pool compacted (the entries left behind dropped, what
    // cells own kept), then everything undone and redone: every list
    // comes back from the entries its cell kept.
    while next < n {
        let (changes, d) = cg.add_volumes_recorded(&scene, next..next + 1, 2);
        next += 1;
        deltas.push(d);
        f32s.update(&scene, &cg, &changes.cells);
    }
    same("all merged", &scene, &cg, &f32s);
    f32s.compact();
    let reserved = f32s.pool.as_ref().map(|p| p.reserved);
    assert_eq!(Some(f32s.ref_tris.len()), reserved);
    same("all merged", &scene, &cg, &f32s);
    let undone = cg.undo_chain(&deltas, 2).cells;
    let u = f32s.update(&scene, &cg, &undone);
    assert!(u.cells > 0 && u.clipped == 0 && !u.flattened, "{u:?}");
    same("all undone", &scene, &cg, &f32s);
    let redone = cg.redo_chain(&deltas, 2).cells;
    let u = f32s.update(&scene, &cg, &redone);
    assert!(u.cells > 0 && u.clipped == 0, "{u:?}");
    same("all redone", &scene, &cg, &f32s);
    // A scene that grows: its new triangles appended; then a grid of
    // another resolution, flattened again.
    let (mut growing, mut cg) = growing_block();
    let mut flat = FlatGrid::<f32>::new(&growing, &cg);
    for k in 0..6 {
        let id = add_slot(&mut growing, k);
        let cells = cg.add_volume(&growing, id).cells;
        assert_eq!(flat.update(&growing, &cg, &cells).triangles, 12);
        same(&format!("growing {k}"), &growing, &cg, &flat);
    }
    let coarse = GridBuilder::new(&growing)
        .resolution(Resolution::Fixed([7, 7, 7]))
        .shape()
        .unwrap();
    let mut other = ClassifiedGrid::new(&growing, coarse);
    other.add_volumes(&growing, 1..growing.structure_count() as u32, 2);
    assert!(flat.update(&growing, &other, &[]).flattened);
    same("another grid", &growing, &other, &flat);
}

/// A self-intersecting subtraction mesh was accepted, and the counting
/// casters disagreed with the oracle on 7 % of the pixels: it is now
/// found while it is classified.
#[test]
fn a_volume_that_overlaps_itself_is_found() {
    let cube =
        |lo: f64, hi: f64, z0: f64| Mesh::cuboid(DVec3::new(lo, lo, z0), DVec3::new(hi, hi, 1.5));
    let mut twice = cube(0.1, 0.6, 0.5);
    let other = cube(0.3, 0.8, 0.3);
    twice.append(&other);
    let mut scene = Scene::new("overlap", Mesh::cuboid(DVec3::ZERO, DVec3::ONE), "stock").unwrap();
    scene.add_volume(cube(0.7, 0.9, 0.2), "plain").unwrap();
    scene.add_volume(twice, "twice").unwrap();
    for threads in [1, 2] {
        assert_eq!(classified(&scene, None, threads).self_overlapping(), [2]);
    }
    for spec in ["menger:2", "drill:25:3", "random:30:4"] {
        let s = generate(spec).unwrap();
        assert!(
            classified(&s, None, 2).self_overlapping().is_empty(),
            "{spec}"
        );
    }
}

/// Two grids hold the same classes, references and counts (the bytes
/// they hold may differ: a list's spare room).
fn assert_same(a: &ClassifiedGrid, b: &ClassifiedGrid, what: &str) {
    use grid::CellRefs;
    assert_eq!(a.classes(), b.classes(), "{what}: classes");
    for c in 0..a.grid_shape().cell_count() {
        assert_eq!(a.cell_refs(c), b.cell_refs(c), "{what}: cell {c}");
    }
    let counts = |g: &ClassifiedGrid| classify::Stats {
        bytes: 0,
        ..g.stats()
    };
    assert_eq!(counts(a), counts(b), "{what}: stats");
}

/// Undoing merges, latest first, gives back each earlier grid exactly,
/// naming exactly the cells it changed; redoing them, earliest first,
/// gives each later grid again; merging the volumes again after undoing
/// gives the grid of merging them once (the column tops came back too:
/// tops too low would skip cells the second time).
#[test]
fn undo_and_redo_move_between_merges_exactly() {
    use grid::CellRefs;
    for spec in ["random:40:4", "drill:30:2"] {
        let scene = generate(spec).unwrap();
        let shape = GridBuilder::new(&scene).shape().unwrap();
        let n = scene.structure_count() as u32;
        let mut full = ClassifiedGrid::new(&scene, shape);
        full.add_volumes(&scene, 1..n, 2);
        let mut cg = ClassifiedGrid::new(&scene, shape);
        cg.add_volumes(&scene, 1..10, 2);
        let mut states = vec![cg.clone()];
        let mut deltas = Vec::new();
        for (k, (a, b)) in [(10, 11), (11, 25), (25, n)].into_iter().enumerate() {
            let (_, d) = cg.add_volumes_recorded(&scene, a..b, 1 + 2 * (k % 2));
            assert_eq!((d.start(), d.end()), (a, b));
            assert!(d.bytes() > 0);
            deltas.push(d);
            states.push(cg.clone());
        }
        assert_same(&cg, &full, spec);
        let differ = |x: &ClassifiedGrid, y: &ClassifiedGrid| -> Vec<u32> {
            (0..shape.cell_count())
                .filter(|&c| x.class(c) != y.class(c) || x.cell_refs(c) != y.cell_refs(c))
                .map(|c| c as u32)
                .collect()
        };
        let refs_differ = |x: &ClassifiedGrid, y: &ClassifiedGrid| -> Vec<u32> {
            (0..shape.cell_count())
                .filter(|&c| x.cell_refs(c) != y.cell_refs(c))
                .map(|c| c as u32)
                .collect()
        };
        for (k, d) in deltas.iter().enumerate().rev() {
            let ch = cg.undo(d);
            assert_same(&cg, &states[k], &format!("{spec}: undone to {k}"));
            assert_eq!(ch.cells, differ(&states[k + 1], &states[k]), "{spec}");
            assert_eq!(ch.refs, refs_differ(&states[k + 1], &states[k]), "{spec}");
        }
        for (k, d) in deltas.iter().enumerate() {
            let ch = cg.redo(d);
            assert_same(&cg, &states[k + 1], &format!("{spec}: redone to {}", k + 1));
            assert_eq!(ch.cells, differ(&states[k], &states[k + 1]), "{spec}");
            assert_eq!(ch.refs, refs_differ(&states[k], &states[k + 1]), "{spec}");
        }
        // A chain's cells whose references changed: sorted, unique, among
        // its cells, every cell whose list differs at the two ends (and
        // perhaps cells whose list came back to what it was).
        let refs_within = |ch: &classify::Changes, x: &ClassifiedGrid, y: &ClassifiedGrid| {
            assert!(ch.refs.windows(2).all(|w| w[0] < w[1]), "{spec}");
            assert!(
                ch.refs.iter().all(|c| ch.cells.binary_search(c).is_ok()),
                "{spec}"
            );
            let need = refs_differ(x, y);
            assert!(
                need.iter().all(|c| ch.refs.binary_search(c).is_ok()),
                "{spec}"
            );
            assert!(
                ch.refs.len() < ch.cells.len(),
                "{spec}: no class-only change"
            );
        };
        // A chain at once: every delta undone, then redone, in one pass
        // each (every cell written once), to the same grids.
        let ch = cg.undo_chain(&deltas, 2);
        assert_same(&cg, &states[0], &format!("{spec}: chain undone"));
        assert_eq!(ch.cells, differ(&states[3], &states[0]), "{spec}");
        refs_within(&ch, &states[3], &states[0]);
        let ch = cg.redo_chain(&deltas[..2], 3);
        assert_same(&cg, &states[2], &format!("{spec}: chain redone"));
        assert_eq!(ch.cells, differ(&states[0], &states[2]), "{spec}");
        refs_within(&ch, &states[0], &states[2]);
        cg.undo_chain(&deltas[..2], 1);
        cg.add_volumes(&scene, 10..n, 3);
        assert_same(&cg, &full, &format!("{spec}: merged again"));
    }
}
