//! The numerical stress cases (robustness issue): scenes and cameras built
//! to break counting casters — rays through vertices, along edges and in
//! face planes, axis-parallel rays and rays along grid planes, coplanar and
//! shared faces, scenes far from the origin and scaled, very thin volumes
//! and slivers, cameras inside a volume, the stock and on a grid boundary,
//! seeded random oriented boxes. Shared by the CPU suite
//! (`cast-cpu/tests/stress.rs`) and the Vulkan suite
//! (`cast-vulkan/tests/stress.rs`): each case names the wrong pixels f32
//! may show and any known per-caster exceptions; f64 and adaptive must be
//! exact.

use grid::glam::DVec3;
use grid::rng::SplitMix64;
use grid::PrecisionMode;
use grid::{generate::generate, Camera, GridBuilder, Mesh, Scene};

/// One stress case.
#[derive(Clone, Debug)]
pub struct Case {
    /// What it stresses.
    pub name: String,
    /// The scene.
    pub scene: Scene,
    /// The camera (40×30).
    pub camera: Camera,
    /// Wrong pixels outside the grazing set f32 may show.
    pub f32_allowed: usize,
    /// Known open problems: `(caster, wrong pixels allowed in f64)`.
    pub known: Vec<(&'static str, usize)>,
}

impl Case {
    /// The wrong pixels (outside the grazing set) `caster` may show on
    /// this case in `mode`: f64 and adaptive none but a known open
    /// problem's (none today); f32 the case's bound, twice that for the
    /// Vulkan casters (`vk-*`: the shaders compute ray directions in f32
    /// where the CPU rounds f64 ones). The cell casters' adaptive answers,
    /// which rest on secondary rays from the cell entry, and the Vulkan
    /// casters' on "thin" kept the f32 bound until the secondary rays'
    /// order was checked against the crossings' error bounds
    /// (`count::secondary::secondary_unsure`).
    pub fn allowed(&self, caster: &str, mode: PrecisionMode) -> usize {
        let known = self.known.iter().find(|k| k.0 == caster).map_or(0, |k| k.1);
        let vulkan = caster.starts_with("vk-");
        let f32_bound = if vulkan {
            2 * self.f32_allowed
        } else {
            self.f32_allowed
        };
        if mode == PrecisionMode::F32 {
            f32_bound.max(known)
        } else {
            known
        }
    }
}

/// The suite's 40×30 camera.
pub fn cam(eye: DVec3, target: DVec3, up: DVec3) -> Camera {
    Camera {
        eye,
        target,
        up,
        width: 40,
        height: 30,
        ..Camera::default()
    }
}

fn case(name: &str, scene: Scene, camera: Camera, f32_allowed: usize) -> Case {
    Case {
        name: name.into(),
        scene,
        camera,
        f32_allowed,
        known: Vec::new(),
    }
}

fn box_mesh(min: DVec3, max: DVec3) -> Mesh {
    Mesh::cuboid(min, max)
}

/// A block with a tunnel and a cross bore.
pub fn block_with_holes() -> Scene {
    let mut s = Scene::new("block", box_mesh(DVec3::splat(-1.0), DVec3::ONE), "stock").unwrap();
    s.add_volume(
        box_mesh(DVec3::new(-0.5, -0.5, -2.0), DVec3::new(0.5, 0.5, 2.0)),
        "tunnel",
    )
    .unwrap();
    s.add_volume(
        box_mesh(DVec3::new(-2.0, -0.25, -0.25), DVec3::new(2.0, 0.25, 0.25)),
        "cross",
    )
    .unwrap();
    s
}

/// `scene` with every vertex mapped by `f`.
pub fn transformed(scene: &Scene, f: impl Fn(DVec3) -> DVec3) -> Scene {
    let mesh = |id: usize| {
        let info = &scene.structures()[id];
        let mut m = Mesh::default();
        for t in info.first_triangle..info.first_triangle + info.triangle_count {
            let b = m.positions.len() as u32;
            m.positions.extend(scene.triangle(t).map(&f));
            m.triangles.push([b, b + 1, b + 2]);
        }
        m
    };
    let mut s = Scene::new(format!("{}-moved", scene.name), mesh(0), "stock").unwrap();
    for id in 1..scene.structure_count() {
        s.add_volume(mesh(id), "v").unwrap();
    }
    s
}

/// Stress cases: rays through vertices edges and face planes.
#[allow(clippy::vec_init_then_push)]
pub fn rays_through_vertices_edges_and_face_planes() -> Vec<Case> {
    let mut out = Vec::new();
    // Aimed at a stock corner, along an edge, and from inside a face plane.
    out.push(case(
        "corner",
        block_with_holes(),
        cam(DVec3::new(3.0, 3.0, 3.0), DVec3::ONE, DVec3::Y),
        2,
    ));
    out.push(case(
        "edge",
        block_with_holes(),
        cam(
            DVec3::new(3.0, 1.0, 3.0),
            DVec3::new(1.0, 1.0, 1.0),
            DVec3::Y,
        ),
        2,
    ));
    out.push(case(
        "face plane",
        block_with_holes(),
        cam(
            DVec3::new(4.0, 1.0, 0.3),
            DVec3::new(0.0, 1.0, 0.0),
            DVec3::Z,
        ),
        2,
    ));
    out
}

/// Stress cases: axis parallel rays and rays along grid planes.
#[allow(clippy::vec_init_then_push)]
pub fn axis_parallel_rays_and_rays_along_grid_planes() -> Vec<Case> {
    let mut out = Vec::new();
    out.push(case(
        "axis",
        generate("menger:2").unwrap(),
        cam(DVec3::new(0.0, 0.0, 5.0), DVec3::ZERO, DVec3::Y),
        2,
    ));
    // The grid of menger:2 is the padded cube: x = 0 is a cell boundary at
    // even resolutions; the central column of this view lies on it.
    out.push(case(
        "grid plane",
        generate("menger:2").unwrap(),
        cam(
            DVec3::new(0.0, 2.0, 4.0),
            DVec3::new(0.0, 0.0, 0.0),
            DVec3::Y,
        ),
        2,
    ));
    out
}

/// Stress cases: coplanar and shared faces.
pub fn coplanar_and_shared_faces() -> Vec<Case> {
    let mut out = Vec::new();
    out.push(case(
        "menger-flush",
        generate("menger-flush:2").unwrap(),
        cam(DVec3::new(2.2, 1.8, 2.6), DVec3::ZERO, DVec3::Y),
        2,
    ));
    // Two volumes sharing a face exactly, and one flush with the stock top.
    let mut s = Scene::new("shared", box_mesh(DVec3::splat(-1.0), DVec3::ONE), "stock").unwrap();
    s.add_volume(
        box_mesh(DVec3::new(-0.6, 0.0, -0.6), DVec3::new(0.0, 1.0, 0.6)),
        "a",
    )
    .unwrap();
    s.add_volume(
        box_mesh(DVec3::new(0.0, 0.0, -0.6), DVec3::new(0.6, 1.0, 0.6)),
        "b",
    )
    .unwrap();
    s.add_volume(
        box_mesh(DVec3::new(-0.9, -0.5, 0.8), DVec3::new(0.9, 0.5, 1.0)),
        "flush",
    )
    .unwrap();
    // The shared face lies on a cell boundary (x = 0 at 8³), where
    // cpu-cell's secondary rays (for every structure, the thesis's
    // variant) once misjudged a few cells; every caster is held to 0
    // wrong pixels here.
    out.push(case(
        "shared faces",
        s,
        cam(DVec3::new(1.5, 3.0, 2.5), DVec3::ZERO, DVec3::Y),
        2,
    ));
    out
}

/// Stress cases: far from the origin and scaled.
pub fn far_from_the_origin_and_scaled() -> Vec<Case> {
    let mut out = Vec::new();
    let base = generate("random:12:6").unwrap();
    for (name, offset, scale, f32_allowed) in [
        ("translated 1e4", 1e4, 1.0, 40),
        ("translated 1e6", 1e6, 1.0, 1200),
        ("scaled 1e-3", 0.0, 1e-3, 2),
        ("scaled 1e3", 0.0, 1e3, 2),
    ] {
        let o = DVec3::splat(offset);
        let s = transformed(&base, |p| o + p * scale);
        let c = cam(o + DVec3::new(2.2, 1.8, 2.6) * scale, o, DVec3::Y);
        let c = Camera {
            near: 0.1 * scale,
            far: 100.0 * scale,
            ..c
        };
        // f32 cannot resolve 1e-6 of the scene at 1e6 from the origin: its
        // count is reported by the bound, f64 must stay exact.
        out.push(case(name, s, c, f32_allowed));
    }
    out
}

/// Stress cases: very thin volumes and slivers.
pub fn very_thin_volumes_and_slivers() -> Vec<Case> {
    let mut out = Vec::new();
    let mut s = Scene::new("thin", box_mesh(DVec3::splat(-1.0), DVec3::ONE), "stock").unwrap();
    // A slot 1e-5 of the scene wide, a sliver wedge, a needle-thin bar.
    s.add_volume(
        box_mesh(DVec3::new(-0.8, -2.0, -1e-5), DVec3::new(0.8, 2.0, 1e-5)),
        "slot",
    )
    .unwrap();
    let wedge = Mesh::new(
        vec![
            DVec3::new(-0.9, 0.9, -0.9),
            DVec3::new(0.9, 0.9, -0.9),
            DVec3::new(0.0, 0.9 + 1e-4, -0.9),
            DVec3::new(-0.9, 0.9, 0.9),
            DVec3::new(0.9, 0.9, 0.9),
            DVec3::new(0.0, 0.9 + 1e-4, 0.9),
        ],
        vec![
            [0, 2, 1],
            [3, 4, 5],
            [0, 1, 4],
            [0, 4, 3],
            [1, 2, 5],
            [1, 5, 4],
            [2, 0, 3],
            [2, 3, 5],
        ],
    );
    s.add_volume(wedge, "sliver").unwrap();
    s.add_volume(
        box_mesh(
            DVec3::new(-2.0, 0.3, 0.3),
            DVec3::new(2.0, 0.3 + 2e-5, 0.3 + 2e-5),
        ),
        "needle",
    )
    .unwrap();
    // f32 is reported, not required exact: a 2e-5 slot at f32 loses a few
    // rays (7 of 1200 for cpu-single here); f64 must be exact.
    out.push(case(
        "thin",
        s,
        cam(
            DVec3::new(0.3, 1.2, 3.5),
            DVec3::new(0.0, 0.0, 0.0),
            DVec3::Y,
        ),
        8,
    ));
    out
}

/// Stress cases: cameras inside a volume the stock and on a grid boundary.
pub fn cameras_inside_a_volume_the_stock_and_on_a_grid_boundary() -> Vec<Case> {
    let mut out = Vec::new();
    let s = block_with_holes();
    out.push(case(
        "inside a volume",
        s.clone(),
        cam(
            DVec3::new(0.0, 0.0, 1.5),
            DVec3::new(0.2, 0.1, -1.0),
            DVec3::Y,
        ),
        2,
    ));
    out.push(case(
        "inside the stock",
        s.clone(),
        cam(
            DVec3::new(0.8, 0.8, 0.8),
            DVec3::new(-1.0, -1.0, -0.5),
            DVec3::Y,
        ),
        2,
    ));
    let g = GridBuilder::new(&s).shape().unwrap();
    // On the grid's top face and on an inner cell plane at once (inside the
    // tunnel, away from any mesh face: an eye on a face is ill-posed).
    let on_boundary = DVec3::new(g.bounds.min.x + g.cell_size.x * 3.0, 0.0, g.bounds.max.z);
    out.push(case(
        "on a grid boundary",
        s,
        cam(on_boundary, DVec3::new(0.0, 0.1, 0.0), DVec3::Y),
        2,
    ));
    out
}

/// Stress cases: seeded random oriented boxes against the oracle.
pub fn seeded_random_oriented_boxes_against_the_oracle() -> Vec<Case> {
    let mut out = Vec::new();
    for seed in 0..6u64 {
        let mut r = SplitMix64::new(seed);
        let mut s = Scene::new(
            format!("boxes:{seed}"),
            box_mesh(DVec3::new(-1.0, -0.6, -1.0), DVec3::new(1.0, 0.6, 1.0)),
            "stock",
        )
        .unwrap();
        for _ in 0..(4 + seed as usize * 3) {
            let q = grid::glam::DQuat::from_euler(
                grid::glam::EulerRot::XYZ,
                r.range(0.0, 6.3),
                r.range(0.0, 6.3),
                r.range(0.0, 6.3),
            );
            let c = DVec3::new(r.range(-1.0, 1.0), r.range(-0.6, 0.6), r.range(-1.0, 1.0));
            let e = DVec3::new(r.range(0.05, 0.5), r.range(0.05, 0.5), r.range(0.05, 0.5));
            s.add_volume(box_mesh(-e, e).transformed(|p| c + q * p), "box")
                .unwrap();
        }
        out.push(case(
            &format!("boxes seed {seed}"),
            s,
            cam(DVec3::new(2.2, 1.8, 2.6), DVec3::ZERO, DVec3::Y),
            2,
        ));
    }
    out
}

/// Every stress case.
pub fn cases() -> Vec<Case> {
    let mut v = Vec::new();
    v.extend(rays_through_vertices_edges_and_face_planes());
    v.extend(axis_parallel_rays_and_rays_along_grid_planes());
    v.extend(coplanar_and_shared_faces());
    v.extend(far_from_the_origin_and_scaled());
    v.extend(very_thin_volumes_and_slivers());
    v.extend(cameras_inside_a_volume_the_stock_and_on_a_grid_boundary());
    v.extend(seeded_random_oriented_boxes_against_the_oracle());
    v
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn bounds_follow_caster_mode_and_known_problems() {
        let mut c = case(
            "x",
            block_with_holes(),
            cam(DVec3::splat(3.0), DVec3::ZERO, DVec3::Y),
            3,
        );
        c.known = vec![("cpu-cell", 10)];
        // (caster, mode, allowed)
        for (caster, mode, want) in [
            ("cpu-single", PrecisionMode::F64, 0),
            ("cpu-single", PrecisionMode::F32, 3),
            ("cpu-single", PrecisionMode::Adaptive, 0),
            ("vk-single", PrecisionMode::F32, 6),
            ("vk-single", PrecisionMode::Adaptive, 0),
            ("cpu-cell", PrecisionMode::F64, 10),
            ("cpu-cell", PrecisionMode::F32, 10),
            ("cpu-cell", PrecisionMode::Adaptive, 10),
            ("vk-cell", PrecisionMode::Adaptive, 0),
            ("vk-cell", PrecisionMode::F32, 6),
            ("vk-packet", PrecisionMode::Adaptive, 0),
        ] {
            assert_eq!(c.allowed(caster, mode), want, "{caster} {mode:?}");
        }
        // Regression (the cell casters' adaptive frames and the Vulkan
        // ones on "thin" were allowed f32's wrong pixels): exact now.
        c.name = "thin".into();
        c.known.clear();
        for caster in ["vk-single", "vk-cell", "vk-packet", "cpu-cell"] {
            assert_eq!(c.allowed(caster, PrecisionMode::Adaptive), 0, "{caster}");
        }
    }
}
