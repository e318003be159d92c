//! The counter at a point from every triangle of the scene (exact
//! point-in-mesh by crossing parity): where the casters that count from the
//! ray origin start, and the references' arbiter.

use crate::ray::tri::{watertight, WatertightRay};
use grid::flat::TriRecord;
use grid::glam::DVec3;
use grid::{Camera, Scene, V3};

/// The counter at point `p`: minus the number of subtraction volumes
/// containing it, the inverted stock included (exact point-in-mesh by
/// crossing parity, f64, every triangle: once per frame for a pinhole
/// camera, once per ray for an orthographic one).
pub fn counter_at(scene: &Scene, p: DVec3) -> i32 {
    counter_by_parity(
        p,
        (0..scene.triangle_count() as u32).map(|t| {
            let v = scene.triangle(t);
            let rec = TriRecord::bare(v[0].to_array(), v[1].to_array(), v[2].to_array());
            (scene.structure_of(t), rec)
        }),
    )
}

/// [`counter_at`] over triangles given as (structure, f64 record): the
/// parity ray along [`counter_dir`], counted by [`counter_of_crossings`].
pub(crate) fn counter_by_parity(
    p: DVec3,
    tris: impl Iterator<Item = (u32, TriRecord<f64>)>,
) -> i32 {
    let ray = WatertightRay::<f64>::new(V3::from_dvec3(p), V3::from_dvec3(counter_dir()));
    let mut crossed: Vec<u32> = tris
        .filter(|(_, rec)| watertight(&ray, rec).is_some_and(|h| h.t > 0.0))
        .map(|(s, _)| s)
        .collect();
    counter_of_crossings(&mut crossed)
}

/// The direction of [`counter_at`]'s parity rays: irrational, so that it is
/// aligned with no generated geometry.
pub(crate) fn counter_dir() -> DVec3 {
    DVec3::new(0.471_592_653_6, 0.272_843_189_7, 0.838_235_294_1).normalize()
}

/// The counter of a point from the structures its parity ray crossed (one
/// entry per crossing, any order; sorted here): minus the volumes crossed
/// an odd number of times, minus one more when the stock (structure 0) was
/// crossed an even number of times (the point is outside it).
pub(crate) fn counter_of_crossings(structures: &mut [u32]) -> i32 {
    structures.sort_unstable();
    let mut counter = 0;
    let mut stock_inside = false;
    for run in structures.chunk_by(|a, b| a == b) {
        let odd = run.len() % 2 == 1;
        if run[0] == 0 {
            stock_inside = odd;
        } else {
            counter -= i32::from(odd);
        }
    }
    counter - i32::from(!stock_inside)
}

/// The counter at the origins of a frame's rays, for the casters that
/// count from the origin ([`Mode::Global`], the oracle, the BVH): one
/// point-in-mesh test per frame for a pinhole camera (every ray starts at
/// the eye), one per ray for an orthographic camera (each ray starts at its
/// own point of the view plane), `O(triangles)` each.
pub(crate) struct OriginCounter<'a> {
    scene: &'a Scene,
    /// The eye's counter (pinhole), or `None`: per ray.
    eye: Option<i32>,
}

impl<'a> OriginCounter<'a> {
    /// The counter for `camera`'s rays (`needed` false: every answer is 0,
    /// nothing is computed).
    pub(crate) fn new(scene: &'a Scene, camera: &Camera, needed: bool) -> Self {
        let eye = match (needed, camera.ortho) {
            (false, _) => Some(0),
            (true, None) => Some(counter_at(scene, camera.eye)),
            (true, Some(_)) => None,
        };
        Self { scene, eye }
    }

    /// The counter at the origin `o` of one of the frame's rays.
    pub(crate) fn at(&self, o: DVec3) -> i32 {
        self.eye.unwrap_or_else(|| counter_at(self.scene, o))
    }
}
