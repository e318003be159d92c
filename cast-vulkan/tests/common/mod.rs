//! Helpers shared by the Vulkan test files.

use cast_vulkan::{Gpu, Settings};
use classify::ClassifiedGrid;
use grid::flat::FlatGrid;
use grid::{generate::generate, GridBuilder, Scene};

/// A generated scene, fully classified, flattened in both precisions.
#[allow(dead_code)]
pub fn classified_flats(spec: &str) -> (Scene, FlatGrid<f32>, FlatGrid<f64>) {
    let scene = generate(spec).unwrap();
    let shape = GridBuilder::new(&scene).shape().unwrap();
    let mut cg = ClassifiedGrid::new(&scene, shape);
    cg.add_volumes(&scene, 1..scene.structure_count() as u32, 2);
    let f32g = FlatGrid::<f32>::new(&scene, &cg);
    let f64g = FlatGrid::<f64>::new(&scene, &cg);
    (scene, f32g, f64g)
}

/// Driver settings with the validation layer on (any message fails a test).
#[allow(dead_code)]
pub fn validated() -> Settings {
    Settings {
        validation: true,
        ..Settings::default()
    }
}

/// The default camera at `width × height`.
#[allow(dead_code)]
pub fn sized(width: u32, height: u32) -> grid::Camera {
    grid::Camera {
        width,
        height,
        ..grid::Camera::default()
    }
}

/// Slabs whose two crossings each overflow a frame's per-ray buffers in
/// one cell (well past them: rays that cross most slabs of a cell
/// overflow too); twice as many still fit the recast's.
#[allow(dead_code)]
pub const OVERFLOWING_SLABS: usize = cast_vulkan::abi::variant::RAY_BUFFER as usize / 2 + 16;
const _: () = assert!(4 * OVERFLOWING_SLABS < cast_vulkan::abi::variant::BIG_RAY_BUFFER as usize);

/// Stock minus `n` thin slabs across x: in one cell of a 1×1×1 grid every
/// ray through them gathers 2n crossings there (past the per-ray buffers
/// from [`OVERFLOWING_SLABS`]).
#[allow(dead_code)]
pub fn slabs(n: usize) -> Scene {
    use grid::glam::DVec3;
    let mut s = Scene::new(
        "slabs",
        grid::Mesh::cuboid(DVec3::splat(-1.0), DVec3::splat(1.0)),
        "stock",
    )
    .unwrap();
    for k in 0..n {
        let x = -0.9 + 1.8 * k as f64 / n as f64;
        let m = grid::Mesh::cuboid(
            DVec3::new(x, -0.5, -0.5),
            DVec3::new(x + 0.6 / n as f64, 0.5, 0.5),
        );
        s.add_volume(m, "slab").unwrap();
    }
    s
}

/// A driver with `settings` on the machine's Vulkan device.
#[allow(dead_code)]
pub fn gpu(settings: &Settings) -> Gpu {
    Gpu::new(settings).expect(
        "a Vulkan 1.2 device with the validation layer (CI: lavapipe, vulkan-validationlayers)",
    )
}

/// Fails on any validation message so far.
#[allow(dead_code)]
pub fn clean(gpu: &Gpu) {
    let m = gpu.validation_messages();
    assert!(
        m.is_empty(),
        "{} validation messages:\n{}",
        m.len(),
        m.join("\n")
    );
}
