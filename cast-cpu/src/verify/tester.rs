//! A tester that runs one scene through casters and precisions and checks
//! agreement with the exact reference (used by this crate's tests and by
//! `cast-vulkan`'s). The caller builds the grids (a classified grid comes
//! from the `classify` crate, which this crate does not depend on).

use crate::verify::accuracy::{allowance, compare, Accuracy, Allowance, Tolerance};
use crate::verify::reference::Reference;
use crate::{cast, Flat};
use grid::{Camera, HitBuffer, Precision, Scene};

/// One scene and camera with its reference frame and its allowance.
pub struct Tester {
    /// The scene.
    pub scene: Scene,
    /// The camera.
    pub camera: Camera,
    /// The exact reference frame.
    pub reference: HitBuffer,
    /// Grazing pixels of the reference and its faces' incidence.
    pub allowance: Allowance,
    extent: f64,
}

impl Tester {
    /// Prepares the reference (analytic for Menger scenes, else the oracle)
    /// and its allowance.
    pub fn new(scene: Scene, camera: Camera) -> Self {
        let threads = std::thread::available_parallelism().map_or(1, |n| n.get());
        let r = Reference::for_scene(&scene, &camera);
        let reference = r.frame(&camera, threads);
        let extent = scene.bounds().extent().max_element();
        let tol = Tolerance::new(Precision::F32, &camera, extent);
        let allowance = allowance(&r, &camera, &tol, threads);
        Self {
            scene,
            camera,
            reference,
            allowance,
            extent,
        }
    }

    /// Compares a frame cast in `precision` with the reference.
    pub fn check(&self, hits: &HitBuffer, precision: Precision) -> Accuracy {
        let tol = Tolerance::new(precision, &self.camera, self.extent);
        compare(hits, &self.reference, &tol, Some(&self.allowance))
    }

    /// Casts with a CPU caster on `flat` (the grid it needs; `None` for the
    /// oracle) and compares with the reference.
    pub fn run(
        &self,
        caster: &str,
        flat: Option<&Flat>,
        precision: Precision,
    ) -> (HitBuffer, Accuracy) {
        let threads = std::thread::available_parallelism().map_or(1, |n| n.get());
        let hits = cast(caster, &self.scene, flat, precision, &self.camera, threads).expect("cast");
        let acc = self.check(&hits, precision);
        (hits, acc)
    }
}
