//! Scene generators: `menger:L`, `menger-flush:L` (docs/CONVENTIONS.md), and the
//! CAM-like `drill:N[:SEED]` and `random:N[:SEED]`.
//!
//! # `drill:N[:SEED]` (seed 1 by default)
//! A block `[-1,1] × [-0.5,0.5] × [-1,1]` (y up) drilled with `N` holes.
//! Each hole is a closed cylinder of 48 segments with varied radius
//! (`r = r0·U(0.4, 1)`, `r0 = clamp(0.6/√N, 0.004, 0.08)`): 75 % are
//! vertical from the top face, 12.5 % horizontal from the +x face and 12.5 %
//! from the +z face, so horizontal and vertical holes intersect. 30 % go
//! through (flat ends beyond both faces); the rest are blind, of depth
//! `U(0.15, 0.9)` of the block along their axis, ending in a 118° drill
//! point (a cone). Every hole starts 0.05 outside its face, like a real
//! tool path. 192 triangles a hole.
//!
//! # `random:N[:SEED]` (seed 1 by default)
//! A block `[-1,1] × [-0.6,0.6] × [-1,1]` minus `N` random volumes, each a
//! box (12 triangles), a cylinder (32 segments, 128 triangles) or a UV
//! sphere (16 × 10, 288 triangles) with equal probability; uniformly random
//! orientation (a uniform random rotation), centre uniform in the block
//! grown by 10 %, size `s0·U(0.5, 1.5)`, `s0 = clamp(0.5/∛N, 0.02, 0.35)`.
//!
//! # Volume order of the Menger scenes
//! Level `k = 0…L−1`, then axis x, y, z, then the carpet cells in row-major
//! order of the two other axes (ascending).

use crate::error::SceneError;
use crate::mesh::Mesh;
use crate::rng::SplitMix64;
use crate::Scene;
use glam::{DQuat, DVec3};
use std::f64::consts::TAU;

/// Builds the scene a generator spec names (`menger:5`, `drill:1000`, …).
pub fn generate(spec: &str) -> Result<Scene, SceneError> {
    let bad = |m: &str| SceneError::BadGenerator {
        spec: spec.to_string(),
        message: m.to_string(),
    };
    let mut parts = spec.split(':');
    let kind = parts.next().unwrap_or("");
    let args: Vec<&str> = parts.collect();
    let num = |i: usize, what: &str| -> Result<u64, SceneError> {
        args.get(i)
            .ok_or_else(|| bad(&format!("missing {what}")))?
            .parse::<u64>()
            .map_err(|_| bad(&format!("{what} must be a non-negative integer")))
    };
    let seed = |i: usize| -> Result<u64, SceneError> {
        if args.len() > i {
            num(i, "seed")
        } else {
            Ok(1)
        }
    };
    let max_args = |n: usize| {
        if args.len() > n {
            Err(bad(&format!("too many arguments (at most {n})")))
        } else {
            Ok(())
        }
    };
    match kind {
        "menger" | "menger-flush" => {
            max_args(1)?;
            let l = num(0, "level")?;
            if l > 6 {
                return Err(bad(
                    "level must be 0..=6 (level 7 has 67 million triangles, about 18 GB to build)",
                ));
            }
            Ok(menger(l as u32, kind == "menger-flush"))
        }
        "drill" => {
            max_args(2)?;
            let n = num(0, "hole count")?;
            if n > 200_000 {
                return Err(bad(
                    "at most 200 000 holes (192 triangles each: 38 million triangles, about 10 GB to build)",
                ));
            }
            Ok(drill(n as usize, seed(1)?))
        }
        "random" => {
            max_args(2)?;
            let n = num(0, "volume count")?;
            if n > 250_000 {
                return Err(bad(
                    "at most 250 000 volumes (about 150 triangles each: 37 million triangles, about 10 GB to build)",
                ));
            }
            Ok(random(n as usize, seed(1)?))
        }
        _ => Err(bad(
            "unknown generator (menger, menger-flush, drill, random)",
        )),
    }
}

/// Whether `spec` looks like a generator spec rather than a file path.
pub fn is_generator_spec(spec: &str) -> bool {
    let kind = spec.split(':').next().unwrap_or("");
    spec.contains(':') && matches!(kind, "menger" | "menger-flush" | "drill" | "random")
}

fn must(r: Result<u32, SceneError>) {
    // Generated meshes are closed and outward by construction; the tests
    // assert that validation changes nothing.
    r.expect("generator produced an invalid mesh");
}

/// The level-`level` Menger sponge scene of docs/CONVENTIONS.md; `flush` makes the
/// tunnels span exactly `[-1, 1]` (coplanar with the stock faces).
pub fn menger(level: u32, flush: bool) -> Scene {
    let name = format!("{}:{level}", if flush { "menger-flush" } else { "menger" });
    let mut scene = Scene::new(&name, Mesh::cuboid(DVec3::splat(-1.0), DVec3::ONE), "stock")
        .expect("cube stock is valid");
    let reach = if flush { 1.0 } else { 1.01 };
    for k in 0..level {
        let n = 3u64.pow(k);
        let cell = 2.0 / n as f64;
        let cells: Vec<(u64, u64)> = (0..n)
            .flat_map(|a| (0..n).map(move |b| (a, b)))
            .filter(|&(a, b)| carpet_present(a, b, k))
            .collect();
        for axis in 0..3 {
            let (s1, s2) = ((axis + 1) % 3, (axis + 2) % 3);
            let (lo1, lo2) = (s1.min(s2), s1.max(s2));
            for &(a, b) in &cells {
                let mut min = DVec3::ZERO;
                let mut max = DVec3::ZERO;
                min[axis] = -reach;
                max[axis] = reach;
                min[lo1] = -1.0 + cell * (a as f64 + 1.0 / 3.0);
                max[lo1] = -1.0 + cell * (a as f64 + 2.0 / 3.0);
                min[lo2] = -1.0 + cell * (b as f64 + 1.0 / 3.0);
                max[lo2] = -1.0 + cell * (b as f64 + 2.0 / 3.0);
                must(scene.add_volume(Mesh::cuboid(min, max), "tunnel"));
            }
        }
    }
    scene
}

/// Whether cell (`a`, `b`) of the 3^k × 3^k grid is still present in the
/// level-k Sierpinski carpet (no base-3 digit position where both are 1).
fn carpet_present(mut a: u64, mut b: u64, k: u32) -> bool {
    for _ in 0..k {
        if a % 3 == 1 && b % 3 == 1 {
            return false;
        }
        a /= 3;
        b /= 3;
    }
    true
}

/// A closed cylinder-like solid along local +z from `z = 0` to `z = len`,
/// radius `r`, `seg` segments; the far end is a cone with its apex at
/// `z = len + tip` (a flat cap when `tip` is 0). `4·seg` triangles: a
/// drill or end-mill volume.
pub fn tool_mesh(r: f64, len: f64, tip: f64, seg: u32) -> Mesh {
    let mut pos = Vec::with_capacity(2 * seg as usize + 2);
    for end in 0..2 {
        let z = if end == 0 { 0.0 } else { len };
        for s in 0..seg {
            let a = TAU * s as f64 / seg as f64;
            pos.push(DVec3::new(r * a.cos(), r * a.sin(), z));
        }
    }
    let c0 = pos.len() as u32;
    pos.push(DVec3::ZERO);
    let c1 = pos.len() as u32;
    pos.push(DVec3::new(0.0, 0.0, len + tip));
    let mut tris = Vec::with_capacity(4 * seg as usize);
    for s in 0..seg {
        let s1 = (s + 1) % seg;
        let (a, b, c, d) = (s, s1, seg + s, seg + s1);
        // Side: outward normals point away from the axis.
        tris.push([a, b, d]);
        tris.push([a, d, c]);
        // Near cap faces -z, far end faces +z.
        tris.push([c0, b, a]);
        tris.push([c1, c, d]);
    }
    Mesh::new(pos, tris)
}

/// A blind drill hole of radius `r`, drilled along `dir` (unit) from
/// `entry`, `depth` deep below the entry, with a 118° point; 192 triangles.
pub fn drill_hole(entry: DVec3, dir: DVec3, r: f64, depth: f64) -> Mesh {
    let rot = DQuat::from_rotation_arc(DVec3::Z, dir);
    tool_mesh(r, depth, r / (59f64).to_radians().tan(), 48).transformed(|p| entry + rot * p)
}

/// `drill:N:SEED` (see the module documentation).
pub fn drill(n: usize, seed: u64) -> Scene {
    let mut rng = SplitMix64::new(seed ^ 0xD7177);
    let half = DVec3::new(1.0, 0.5, 1.0);
    let mut scene = Scene::new(format!("drill:{n}"), Mesh::cuboid(-half, half), "stock")
        .expect("block stock is valid");
    let r0 = (0.6 / (n.max(1) as f64).sqrt()).clamp(0.004, 0.08);
    let seg = 48;
    for _ in 0..n {
        let r = r0 * rng.range(0.4, 1.0);
        let pick = rng.below(8);
        // Drilling direction (tool axis, pointing into the block) and the
        // entry face.
        let (dir, axis) = match pick {
            0 => (DVec3::NEG_X, 0),
            1 => (DVec3::NEG_Z, 2),
            _ => (DVec3::NEG_Y, 1),
        };
        let thickness = 2.0 * half[axis];
        let mut entry = DVec3::new(
            rng.range(-half.x + r, half.x - r),
            rng.range(-half.y + r, half.y - r),
            rng.range(-half.z + r, half.z - r),
        );
        entry[axis] = half[axis] + 0.05;
        let through = rng.next_f64() < 0.3;
        let (len, tip) = if through {
            (thickness + 0.1 + 0.05, 0.0)
        } else {
            let depth = thickness * rng.range(0.15, 0.9);
            (0.05 + depth, r / (59f64).to_radians().tan())
        };
        let rot = DQuat::from_rotation_arc(DVec3::Z, dir);
        let m = tool_mesh(r, len, tip, seg).transformed(|p| entry + rot * p);
        must(scene.add_volume(m, "hole"));
    }
    scene
}

/// A UV sphere of radius 1 with `slices` × `stacks`.
fn uv_sphere(slices: u32, stacks: u32) -> Mesh {
    let mut pos = vec![DVec3::new(0.0, 0.0, -1.0)];
    for st in 1..stacks {
        let phi = std::f64::consts::PI * st as f64 / stacks as f64;
        for sl in 0..slices {
            let th = TAU * sl as f64 / slices as f64;
            pos.push(DVec3::new(
                phi.sin() * th.cos(),
                phi.sin() * th.sin(),
                -phi.cos(),
            ));
        }
    }
    let top = pos.len() as u32;
    pos.push(DVec3::new(0.0, 0.0, 1.0));
    let ring = |st: u32, sl: u32| 1 + (st - 1) * slices + sl % slices;
    let mut tris = Vec::new();
    for sl in 0..slices {
        tris.push([0, ring(1, sl + 1), ring(1, sl)]);
        tris.push([top, ring(stacks - 1, sl), ring(stacks - 1, sl + 1)]);
    }
    for st in 1..stacks - 1 {
        for sl in 0..slices {
            let (a, b) = (ring(st, sl), ring(st, sl + 1));
            let (c, d) = (ring(st + 1, sl), ring(st + 1, sl + 1));
            tris.push([a, b, d]);
            tris.push([a, d, c]);
        }
    }
    Mesh::new(pos, tris)
}

/// `random:N:SEED` (see the module documentation).
pub fn random(n: usize, seed: u64) -> Scene {
    let mut rng = SplitMix64::new(seed ^ 0x5EED);
    let half = DVec3::new(1.0, 0.6, 1.0);
    let mut scene = Scene::new(
        format!("random:{n}:{seed}"),
        Mesh::cuboid(-half, half),
        "stock",
    )
    .expect("block stock is valid");
    let s0 = (0.5 / (n.max(1) as f64).cbrt()).clamp(0.02, 0.35);
    for _ in 0..n {
        // Uniform random rotation (Shoemake 1992).
        let (u1, u2, u3) = (rng.next_f64(), rng.next_f64(), rng.next_f64());
        let rot = DQuat::from_xyzw(
            (1.0 - u1).sqrt() * (TAU * u2).sin(),
            (1.0 - u1).sqrt() * (TAU * u2).cos(),
            u1.sqrt() * (TAU * u3).sin(),
            u1.sqrt() * (TAU * u3).cos(),
        )
        .normalize();
        let c = DVec3::new(
            rng.range(-1.1, 1.1) * half.x,
            rng.range(-1.1, 1.1) * half.y,
            rng.range(-1.1, 1.1) * half.z,
        );
        let s = s0 * rng.range(0.5, 1.5);
        let (mesh, name) = match rng.below(3) {
            0 => {
                let e = DVec3::new(
                    rng.range(0.3, 1.0),
                    rng.range(0.3, 1.0),
                    rng.range(0.3, 1.0),
                ) * s;
                (Mesh::cuboid(-e, e), "box")
            }
            1 => {
                let len = s * rng.range(1.0, 3.0);
                let m = tool_mesh(s * rng.range(0.2, 0.6), len, 0.0, 32)
                    .transformed(|p| p - DVec3::new(0.0, 0.0, len / 2.0));
                (m, "cylinder")
            }
            _ => (uv_sphere(16, 10).transformed(|p| p * s), "sphere"),
        };
        must(scene.add_volume(mesh.transformed(|p| c + rot * p), name));
    }
    scene
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn menger_counts_follow_conventions() {
        for (l, structures) in [(0u32, 1usize), (1, 4), (2, 28), (3, 220)] {
            let s = menger(l, false);
            assert_eq!(s.structure_count(), structures);
            assert_eq!(s.triangle_count(), 12 * structures);
        }
    }

    #[test]
    fn menger5_has_14044_structures_and_168528_triangles() {
        let s = generate("menger:5").unwrap();
        assert_eq!(s.structure_count(), 14_044);
        assert_eq!(s.triangle_count(), 168_528);
        assert!(s.warnings.is_empty());
    }

    #[test]
    fn menger_tunnels_span_and_size() {
        let s = menger(2, false);
        let b = s.structures()[1].bounds;
        assert_eq!(b.min.x, -1.01);
        assert_eq!(b.max.x, 1.01);
        assert!((b.extent().y - 2.0 / 3.0).abs() < 1e-15);
        let f = menger(2, true);
        let b = f.structures()[5].bounds;
        assert!(b.min.to_array().contains(&-1.0) && b.max.to_array().contains(&1.0));
        // Level-1 tunnels: side 2/9, eight per axis.
        let b = s.structures()[4].bounds;
        let e = b.extent().to_array();
        assert_eq!(
            e.iter().filter(|x| (**x - 2.0 / 9.0).abs() < 1e-12).count(),
            2
        );
    }

    #[test]
    fn generated_meshes_need_no_repair() {
        for spec in ["drill:50", "drill:20:7", "random:60:3", "menger-flush:2"] {
            let s = generate(spec).unwrap();
            assert!(s.warnings.is_empty(), "{spec}: {:?}", s.warnings);
        }
        let d = generate("drill:10").unwrap();
        assert_eq!(d.structure_count(), 11);
        assert!(d.structures()[1..].iter().all(|s| s.triangle_count == 192));
    }

    #[test]
    fn generators_are_deterministic_and_seeded() {
        let a = generate("random:30:5").unwrap();
        let b = generate("random:30:5").unwrap();
        let c = generate("random:30:6").unwrap();
        assert_eq!(a.triangles(), b.triangles());
        assert_ne!(a.triangles(), c.triangles());
    }

    #[test]
    fn bad_specs_are_typed_errors() {
        for spec in [
            "menger",
            "menger:x",
            "menger:9",
            "menger:7",
            "drill:200001",
            "random:250001",
            "drill:",
            "random:1:2:3",
            "cube:1",
        ] {
            assert!(
                matches!(generate(spec), Err(SceneError::BadGenerator { .. })),
                "{spec}"
            );
        }
        assert!(is_generator_spec("menger:3"));
        assert!(!is_generator_spec("part.stl"));
    }
}
