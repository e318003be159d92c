//! Helpers shared by the Vulkan test files.

use classify::ClassifiedGrid;
use grid::flat::FlatGrid;
use grid::{generate::generate, GridBuilder, Scene};

/// A generated scene, fully classified, flattened in both precisions.
pub fn classified_flats(spec: &str) -> (Scene, FlatGrid<f32>, FlatGrid<f64>) {
    let scene = generate(spec).unwrap();
    let shape = GridBuilder::new(&scene).shape().unwrap();
    let mut cg = ClassifiedGrid::new(&scene, shape);
    cg.add_volumes(&scene, 1..scene.structure_count() as u32, 2);
    let f32g = FlatGrid::<f32>::new(&scene, &cg);
    let f64g = FlatGrid::<f64>::new(&scene, &cg);
    (scene, f32g, f64g)
}
