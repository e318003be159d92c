//! Helpers shared by the Vulkan test files.

use cast_vulkan::Settings;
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
