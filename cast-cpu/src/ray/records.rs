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

/// The f32 box (an obvhs box) of triangle `t` grown by `grow` and rounded
/// outward, so that it holds every point of the f64 triangle: no f32 box
/// test prunes what the triangle reaches.
pub fn outward_box(t: &[grid::glam::DVec3; 3], grow: f64) -> obvhs::aabb::Aabb {
    let b = grid::Aabb::from_points(t);
    let down = |x: f64| {
        let f = (x - grow) as f32;
        if f as f64 > x - grow {
            f.next_down()
        } else {
            f
        }
    };
    let up = |x: f64| {
        let f = (x + grow) as f32;
        if (f as f64) < x + grow {
            f.next_up()
        } else {
            f
        }
    };
    use grid::glam::Vec3A;
    obvhs::aabb::Aabb::new(
        Vec3A::new(down(b.min.x), down(b.min.y), down(b.min.z)),
        Vec3A::new(up(b.max.x), up(b.max.y), up(b.max.z)),
    )
}
