//! `cpu-bvh`: the ablation that answers what the grid and its
//! classification buy. An `obvhs` BVH over every triangle of the scene (no
//! grid, no classification); each ray gathers the crossings of every leaf
//! it visits (`ray_traverse_anyhit`), de-duplicates, sorts and counts them
//! with the same tie rule as the other casters, from the exact containment
//! of the ray's origin (the eye's, once; an orthographic view's per ray,
//! by a parity ray through the tree).
//!
//! Traversal is obvhs's, in f32; the hit tests are ours (watertight, with
//! the tie rule — obvhs's own triangle test is not watertight), in the
//! caster's precision. For f64 the leaf boxes are rounded outward from the
//! f64 triangles and grown by the f32 traversal's rounding, so no
//! triangle the f64 test would hit is pruned.
//!
//! Updates: [`BvhScene::add_structure`] inserts a new volume's triangles
//! into the built tree (obvhs's incremental insertion), the counterpart of
//! `classify::ClassifiedGrid::add_volume`; [`BvhScene::build`] is the full
//! rebuild.

use crate::count::events::{visible_crossing, Crossing};
use crate::count::origin::{counter_at, counter_dir, counter_of_crossings};
use crate::frame;
use crate::ray::records::triangle_records;
use crate::ray::tri::{watertight, Ray, WatertightRay};
use grid::flat::TRI_FLAG_STOCK;
use grid::glam::DVec3;
use grid::glam::Vec3A;
use grid::{Camera, Hit, HitBuffer, Real, Scene, V3};
use obvhs::aabb::Aabb as BAabb;
use obvhs::bvh2::Bvh2;

/// A triangle's box for the f32 tree, rounded outward and grown by the
/// relative rounding of f32 slab tests (γ_f32(8) of its magnitude).
struct OutwardBox(BAabb);

impl obvhs::Boundable for OutwardBox {
    fn aabb(&self) -> BAabb {
        self.0
    }
}

fn outward_box(t: &[grid::glam::DVec3; 3]) -> BAabb {
    let b = grid::Aabb::from_points(t);
    let grow =
        <f32 as Real>::gamma_bound(8) as f64 * (b.min.abs().max(b.max.abs()).max_element() + 1e-30);
    crate::ray::records::outward_box(t, grow)
}

/// The BVH over a scene's triangles.
pub struct BvhScene {
    /// The tree (primitive ids are global triangle ids).
    pub bvh: Bvh2,
    /// Triangles inserted.
    pub triangles: usize,
}

impl BvhScene {
    /// Builds the tree over every triangle (obvhs's medium preset).
    pub fn build(scene: &Scene) -> Self {
        let boxes: Vec<OutwardBox> = scene
            .triangles()
            .iter()
            .map(|t| OutwardBox(outward_box(t)))
            .collect();
        let bvh = obvhs::bvh2::builder::build_bvh2(
            &boxes,
            obvhs::BvhBuildParams::medium_build(),
            &mut Default::default(),
        );
        Self {
            bvh,
            triangles: scene.triangle_count(),
        }
    }

    /// Inserts the triangles of structure `id` (added to `scene` after the
    /// build) one by one.
    pub fn add_structure(&mut self, scene: &Scene, id: u32) {
        let info = &scene.structures()[id as usize];
        for t in info.first_triangle..info.first_triangle + info.triangle_count {
            self.bvh
                .insert_primitive(outward_box(&scene.triangle(t)), t);
        }
        self.triangles = self
            .triangles
            .max((info.first_triangle + info.triangle_count) as usize);
    }

    /// Host bytes of the tree.
    pub fn bytes(&self) -> usize {
        self.bvh.nodes.len() * std::mem::size_of::<obvhs::bvh2::node::Bvh2Node>()
            + self.bvh.primitive_indices.len() * 4
    }
}

/// One frame with the BVH caster in precision `S`.
pub fn cast<S: Real>(scene: &Scene, bvh: &BvhScene, camera: &Camera, threads: usize) -> HitBuffer {
    let tris = triangle_records::<S>(scene);
    // Parallel rays start at points of their own: their counters by parity
    // rays through the tree, in f64 (counter_at's test).
    let parity = camera.ortho.map(|_| triangle_records::<f64>(scene));
    let eye_counter = if parity.is_none() {
        counter_at(scene, camera.eye)
    } else {
        0
    };
    frame::frame(
        camera,
        threads,
        || (Vec::new(), Vec::new()),
        |(events, crossed): &mut (Vec<Crossing<S>>, Vec<u32>), _, _, pr| {
            let (t0, t1) = (pr.t0, pr.t1);
            let eye_counter = match &parity {
                None => eye_counter,
                Some(t64) => bvh.counter_at(t64, pr.o, crossed),
            };
            let ray = Ray::<S>::new(pr.o, pr.d);
            let wray = WatertightRay::new(ray.o, ray.d);
            events.clear();
            // No far bound: every crossing up to the far plane must be counted,
            // and `visible_crossing` drops hits beyond it.
            let r =
                obvhs::ray::Ray::new_inf(Vec3A::from(pr.o.as_vec3()), Vec3A::from(pr.d.as_vec3()));
            bvh.bvh.ray_traverse_anyhit(r, |_, slot| {
                let id = bvh.bvh.primitive_indices[slot];
                let tri = &tris[id as usize];
                if let Some(h) = watertight(&wray, tri) {
                    if h.t > S::ZERO {
                        let exit = (tri.flags & TRI_FLAG_STOCK != 0) == h.front;
                        events.push((h.t, exit, id, h.u, h.v));
                    }
                }
            });
            let (t0, t1) = (S::from_f64(t0), S::from_f64(t1));
            let (t, _, id, u, v) =
                visible_crossing(events, eye_counter, ray.o.abs().max_element(), (t0, t1))?;
            Some(Hit {
                t: t.to_f64(),
                triangle: id,
                structure: tris[id as usize].structure,
                u: u.to_f64(),
                v: v.to_f64(),
            })
        },
    )
}

impl BvhScene {
    /// [`counter_at`]`(scene, p)` through the tree: the parity ray's
    /// crossings of the f64 records `tris` in the leaves it visits
    /// (`crossed` is scratch).
    fn counter_at(
        &self,
        tris: &[grid::flat::TriRecord<f64>],
        p: DVec3,
        crossed: &mut Vec<u32>,
    ) -> i32 {
        let d = counter_dir();
        let ray = WatertightRay::<f64>::new(V3::from_dvec3(p), V3::from_dvec3(d));
        crossed.clear();
        let r = obvhs::ray::Ray::new_inf(Vec3A::from(p.as_vec3()), Vec3A::from(d.as_vec3()));
        self.bvh.ray_traverse_anyhit(r, |_, slot| {
            let tri = &tris[self.bvh.primitive_indices[slot] as usize];
            if watertight(&ray, tri).is_some_and(|h| h.t > 0.0) {
                crossed.push(tri.structure);
            }
        });
        counter_of_crossings(crossed)
    }
}
