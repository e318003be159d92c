//! The deviation query on whatever Vulkan the machine has (CI: lavapipe,
//! validation on): for seeded points near and far from a design, the slot
//! the device finds nearest gives the brute force's distance over every
//! triangle, in f32, bitwise; a point left to the host, and bad input,
//! are reported, not answered wrongly.

mod common;

use cast_cpu::design::Design;
use cast_vulkan::Gpu;
use grid::glam::DVec3;
use grid::Mesh;

/// A closed block over [0, 10]² whose top is the wavy height field
/// `5.5 + 0.3·sin(x)·cos(y)` on an `n × n` grid (its bottom a grid too:
/// the side walls meet both edge by edge).
fn wavy_block(n: u32) -> Mesh {
    let top = |x: f64, y: f64| 5.5 + 0.3 * x.sin() * y.cos();
    let at = |i: u32, j: u32| {
        (
            f64::from(i) * 10.0 / f64::from(n),
            f64::from(j) * 10.0 / f64::from(n),
        )
    };
    let idx = |layer: u32, i: u32, j: u32| layer * (n + 1) * (n + 1) + j * (n + 1) + i;
    let mut positions = Vec::new();
    for layer in 0..2 {
        for j in 0..=n {
            for i in 0..=n {
                let (x, y) = at(i, j);
                positions.push(DVec3::new(x, y, if layer == 0 { top(x, y) } else { 0.0 }));
            }
        }
    }
    let mut tris = Vec::new();
    for j in 0..n {
        for i in 0..n {
            let (a, b, c, d) = (
                idx(0, i, j),
                idx(0, i + 1, j),
                idx(0, i + 1, j + 1),
                idx(0, i, j + 1),
            );
            tris.push([a, b, c]);
            tris.push([a, c, d]);
            let (a, b, c, d) = (
                idx(1, i, j),
                idx(1, i + 1, j),
                idx(1, i + 1, j + 1),
                idx(1, i, j + 1),
            );
            tris.push([a, c, b]);
            tris.push([a, d, c]);
        }
    }
    // The walls, going round the boundary counter-clockwise seen from above.
    let mut ring = Vec::new();
    ring.extend((0..n).map(|i| (i, 0)));
    ring.extend((0..n).map(|j| (n, j)));
    ring.extend((0..n).map(|i| (n - i, n)));
    ring.extend((0..n).map(|j| (0, n - j)));
    for k in 0..ring.len() {
        let (p, q) = (ring[k], ring[(k + 1) % ring.len()]);
        let (tp, tq, bp, bq) = (
            idx(0, p.0, p.1),
            idx(0, q.0, q.1),
            idx(1, p.0, p.1),
            idx(1, q.0, q.1),
        );
        tris.push([bp, bq, tq]);
        tris.push([bp, tq, tp]);
    }
    let (m, _) = Mesh::new(positions, tris).validate("wavy block").unwrap();
    m
}

#[test]
fn the_devices_nearest_triangles_give_the_brute_forces_distances() {
    let mut gpu = Gpu::new(&common::validated()).unwrap();
    if !gpu.has_float64() {
        eprintln!("skipped: no f64 on {}", gpu.info().name);
        return;
    }
    // Before any design: refused.
    assert!(gpu.design_slots(&[[0.0; 3]]).is_err());
    let mut rng = grid::rng::SplitMix64::new(3);
    for mesh in [
        Mesh::cuboid(DVec3::ZERO, DVec3::new(10.0, 10.0, 5.5)),
        wavy_block(40),
    ] {
        let design = Design::new(&mesh);
        let tree = design.device_tree();
        gpu.upload_design(&tree.nodes, &tree.corners, &tree.planes)
            .unwrap();
        // Points anywhere around it, and close to its top (where a
        // machined surface's points are).
        let points: Vec<[f64; 3]> = (0..600)
            .map(|k| {
                let (x, y) = (rng.range(-2.0, 12.0), rng.range(-2.0, 12.0));
                let z = if k % 2 == 0 {
                    rng.range(-2.0, 8.0)
                } else {
                    5.5 + rng.range(-0.4, 0.4)
                };
                [x, y, z]
            })
            .collect();
        let slots = gpu.design_slots(&points).unwrap().slots;
        assert_eq!(slots.len(), points.len());
        for (p, &s) in points.iter().zip(&slots) {
            let p = DVec3::from_array(*p);
            assert!((s as usize) < tree.planes.len(), "{p}: slot {s}");
            let got = design.closest_at(p, s as usize).distance as f32;
            let want = design.closest_brute_force(p).unwrap().distance as f32;
            assert_eq!(got.to_bits(), want.to_bits(), "{p}: {got} against {want}");
        }
        // No points: no work.
        assert!(gpu.design_slots(&[]).unwrap().slots.is_empty());
    }
    // A design past one binding is refused by name (the command line then
    // measures on the host).
    let mut small = Gpu::new(&cast_vulkan::Settings {
        max_binding: Some(256),
        ..common::validated()
    })
    .unwrap();
    let tree = Design::new(&wavy_block(8)).device_tree();
    let e = small
        .upload_design(&tree.nodes, &tree.corners, &tree.planes)
        .unwrap_err();
    assert!(matches!(e, cast_vulkan::VkError::TooLarge { .. }), "{e}");
    // Buffers that do not belong together are refused.
    assert!(gpu.upload_design(&[[0; 8]], &[[0.0; 9]], &[]).is_err());
    assert!(gpu.upload_design(&[], &[], &[]).is_err());
}
