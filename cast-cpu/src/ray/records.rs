//! The scene's triangles as records without a grid, for the casters that
//! test every triangle (the oracle, the references, the BVH).

use grid::flat::{tri_record, TriRecord};
use grid::{Real, Scene};

/// All of `scene`'s triangles as records in precision `S`
/// ([`grid::flat::tri_record`]).
pub fn triangle_records<S: Real>(scene: &Scene) -> Vec<TriRecord<S>> {
    (0..scene.triangle_count() as u32)
        .map(|id| tri_record(scene, id))
        .collect()
}
