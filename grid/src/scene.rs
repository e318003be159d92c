//! The scene: one stock minus subtraction volumes, as structures with stable
//! global triangle ids (docs/CONVENTIONS.md "The scene").

use crate::error::SceneError;
use crate::mesh::{Mesh, MeshReport};
use crate::{Aabb, Camera};
use glam::DVec3;

/// A machining job a scene names: a G-code program and its tool table
/// (paths as given, or resolved against a scene file's folder). This crate
/// only carries it; reading the program and sweeping its tools is the
/// `gcode-job` crate's.
#[derive(Debug, Clone, PartialEq)]
pub struct JobSpec {
    /// The program.
    pub gcode: std::path::PathBuf,
    /// The tool table (`.toml`, or LinuxCNC `.tbl`).
    pub tools: std::path::PathBuf,
    /// The chord error of arcs and round tools, mm.
    pub tolerance: Option<f64>,
    /// The units of a `.tbl` table's numbers: "mm" or "in".
    pub tbl_units: Option<String>,
}

/// Facts about one structure (the stock is structure 0).
#[derive(Clone, Debug, PartialEq)]
pub struct StructureInfo {
    /// Where it came from (a path or a generator name).
    pub name: String,
    /// Global id of its first triangle.
    pub first_triangle: u32,
    /// How many triangles it has.
    pub triangle_count: u32,
    /// Its bounding box.
    pub bounds: Aabb,
    /// The structure is its bounding box (every triangle spans a face of
    /// it, facing out): whether it contains a point is a comparison per
    /// axis ([`crate::flat::TRI_FLAG_BOX`]).
    pub is_box: bool,
}

/// A mesh's triangles as their corners.
fn corners(m: &Mesh) -> impl ExactSizeIterator<Item = [DVec3; 3]> + '_ {
    m.triangles
        .iter()
        .map(|t| t.map(|i| m.positions[i as usize]))
}

/// Whether the closed, validated mesh `tris` is the box `b`: every triangle
/// lies in a face plane of `b`, spans that face's extent in the two other
/// axes and faces out of it. (A closed surface on the box's boundary is the
/// boundary, once.)
fn is_box(mut tris: impl ExactSizeIterator<Item = [DVec3; 3]>, b: &Aabb) -> bool {
    let (lo, hi) = (b.min.to_array(), b.max.to_array());
    if (0..3).any(|k| lo[k] >= hi[k] || lo[k].is_nan()) || tris.len() < 12 {
        return false;
    }
    tris.all(|t| {
        let v = t.map(|p| p.to_array());
        (0..3).any(|a| {
            let c = v[0][a];
            let side = if c == lo[a] {
                -1.0
            } else if c == hi[a] {
                1.0
            } else {
                return false;
            };
            let n = (t[1] - t[0]).cross(t[2] - t[0]).to_array();
            v.iter().all(|p| p[a] == c)
                && n[a] * side > 0.0
                && (0..3).filter(|&k| k != a).all(|k| {
                    let (mn, mx) = v
                        .iter()
                        .fold((f64::INFINITY, f64::NEG_INFINITY), |(m, x), p| {
                            (m.min(p[k]), x.max(p[k]))
                        });
                    mn == lo[k] && mx == hi[k]
                })
        })
    })
}

/// A stock mesh minus subtraction volumes, stored as a triangle soup indexed
/// by global triangle id, each triangle tagged with its structure.
///
/// Triangles keep the orientation of their mesh (outward normals); the
/// inversion of the stock is applied by the consumers through
/// [`Scene::facing_normal`], so barycentrics always refer to the vertex order
/// the user gave.
#[derive(Clone, Debug)]
pub struct Scene {
    /// Display name (a generator spec or a file name).
    pub name: String,
    structures: Vec<StructureInfo>,
    tris: Vec<[DVec3; 3]>,
    tri_structure: Vec<u32>,
    /// Camera stored with the scene (a scene file may set it).
    pub camera: Option<Camera>,
    /// Grid resolution stored with the scene (a scene file may set it).
    pub resolution: Option<[u32; 3]>,
    /// Warnings collected while validating meshes.
    pub warnings: Vec<String>,
    /// A machining job a scene file names (paths resolved), for the
    /// caller to sweep and add (`gcode-job`).
    pub job: Option<JobSpec>,
}

impl Scene {
    /// A scene holding only the stock (structure 0). The mesh is validated.
    pub fn new(name: impl Into<String>, stock: Mesh, stock_name: &str) -> Result<Self, SceneError> {
        let mut s = Self {
            name: name.into(),
            structures: Vec::new(),
            tris: Vec::new(),
            tri_structure: Vec::new(),
            camera: None,
            resolution: None,
            warnings: Vec::new(),
            job: None,
        };
        s.push(stock, stock_name)?;
        Ok(s)
    }

    /// Adds a subtraction volume (validated) and returns its structure id.
    pub fn add_volume(&mut self, mesh: Mesh, name: &str) -> Result<u32, SceneError> {
        self.push(mesh, name)
    }

    /// [`Scene::add_volume`] of every `(mesh, name)` in order, the meshes
    /// validated and their triangles written on every core (validation is
    /// most of adding a volume; a job's millions of triangles written by
    /// one thread were the rest). Returns the new structures' ids; on an
    /// error (the first volume's in order that has one) nothing is added.
    pub fn add_volumes(
        &mut self,
        volumes: Vec<(Mesh, String)>,
    ) -> Result<std::ops::Range<u32>, SceneError> {
        use rayon::prelude::*;
        let checked: Vec<Result<_, SceneError>> = volumes
            .into_par_iter()
            .map(|(mesh, name)| {
                let (mesh, report) = mesh.validate(&name)?;
                let bounds = mesh.bounds();
                let boxed = is_box(corners(&mesh), &bounds);
                Ok((mesh, report, name, bounds, boxed))
            })
            .collect();
        let checked: Vec<_> = checked.into_iter().collect::<Result<_, _>>()?;
        let count: usize = checked.iter().map(|c| c.0.triangles.len()).sum();
        if self.tris.len() + count > u32::MAX as usize - 1
            || self.structures.len() + checked.len() > u32::MAX as usize - 1
        {
            return Err(SceneError::TooManyTriangles);
        }
        let first = self.structures.len() as u32;
        let base = self.tris.len();
        let (meshes, infos): (Vec<Mesh>, Vec<_>) = checked
            .into_iter()
            .map(|(m, report, name, bounds, boxed)| {
                let n = m.triangles.len();
                (m, (report, name, bounds, boxed, n))
            })
            .unzip();
        self.tris.reserve(count);
        self.tri_structure.reserve(count);
        // Each mesh's slices of the space reserved, in order; the meshes
        // dropped where they were written.
        let mut tris_left = &mut self.tris.spare_capacity_mut()[..count];
        let mut ids_left = &mut self.tri_structure.spare_capacity_mut()[..count];
        let mut writes = Vec::with_capacity(meshes.len());
        for (k, m) in meshes.into_iter().enumerate() {
            let n = m.triangles.len();
            let (t, rest) = std::mem::take(&mut tris_left).split_at_mut(n);
            tris_left = rest;
            let (i, rest) = std::mem::take(&mut ids_left).split_at_mut(n);
            ids_left = rest;
            writes.push((m, t, i, first + k as u32));
        }
        writes.into_par_iter().for_each(|(mesh, t, i, id)| {
            for (slot, tri) in t.iter_mut().zip(corners(&mesh)) {
                slot.write(tri);
            }
            for slot in i {
                slot.write(id);
            }
        });
        // SAFETY: the meshes' slices tile the `count` entries after the
        // old lengths (reserved above), and every entry was written.
        unsafe {
            self.tris.set_len(base + count);
            self.tri_structure.set_len(base + count);
        }
        let mut at = base;
        for (report, name, bounds, is_box, n) in infos {
            self.warnings.extend(report.warnings(&name));
            self.structures.push(StructureInfo {
                name,
                first_triangle: at as u32,
                triangle_count: n as u32,
                bounds,
                is_box,
            });
            at += n;
        }
        Ok(first..self.structures.len() as u32)
    }

    fn push(&mut self, mesh: Mesh, name: &str) -> Result<u32, SceneError> {
        let (mesh, report) = mesh.validate(name)?;
        self.append(mesh, report, name)
    }

    /// Appends a validated mesh as the next structure (its validation's
    /// warnings to the scene's).
    fn append(&mut self, mesh: Mesh, report: MeshReport, name: &str) -> Result<u32, SceneError> {
        self.warnings.extend(report.warnings(name));
        let first = self.tris.len();
        let count = mesh.triangles.len();
        if first + count > u32::MAX as usize - 1 || self.structures.len() >= u32::MAX as usize - 1 {
            return Err(SceneError::TooManyTriangles);
        }
        let id = self.structures.len() as u32;
        let bounds = mesh.bounds();
        self.tris.extend(corners(&mesh));
        self.tri_structure.extend(std::iter::repeat_n(id, count));
        self.structures.push(StructureInfo {
            name: name.to_string(),
            first_triangle: first as u32,
            triangle_count: count as u32,
            bounds,
            is_box: is_box(corners(&mesh), &bounds),
        });
        Ok(id)
    }

    /// Number of structures (stock included).
    pub fn structure_count(&self) -> usize {
        self.structures.len()
    }

    /// Number of triangles (all structures).
    pub fn triangle_count(&self) -> usize {
        self.tris.len()
    }

    /// The average triangles a structure ([`per_volume`]): how finely the
    /// volumes are tessellated.
    pub fn triangles_per_volume(&self) -> u32 {
        per_volume(self.triangle_count(), self.structure_count())
    }

    /// Facts about every structure, by id.
    pub fn structures(&self) -> &[StructureInfo] {
        &self.structures
    }

    /// The stock's bounding box.
    pub fn stock_bounds(&self) -> Aabb {
        self.structures[0].bounds
    }

    /// The bounding box of every structure (the stock and all volumes).
    pub fn bounds(&self) -> Aabb {
        self.structures
            .iter()
            .fold(Aabb::EMPTY, |b, s| b.union(s.bounds))
    }

    /// Vertices of triangle `id`.
    #[inline]
    pub fn triangle(&self, id: u32) -> [DVec3; 3] {
        self.tris[id as usize]
    }

    /// All triangles, by global id.
    pub fn triangles(&self) -> &[[DVec3; 3]] {
        &self.tris
    }

    /// Structure of triangle `id`.
    #[inline]
    pub fn structure_of(&self, id: u32) -> u32 {
        self.tri_structure[id as usize]
    }

    /// Structure ids of all triangles, by global id.
    pub fn triangle_structures(&self) -> &[u32] {
        &self.tri_structure
    }

    /// Unit geometric normal of triangle `id` as its mesh gave it (outward).
    pub fn normal(&self, id: u32) -> DVec3 {
        let [a, b, c] = self.triangle(id);
        (b - a).cross(c - a).normalize()
    }

    /// Unit normal pointing out of the *subtraction volume* the triangle
    /// bounds: the outward normal for volumes, the inward one for the stock
    /// (which the algorithm treats as an inverted subtraction volume).
    pub fn facing_normal(&self, id: u32) -> DVec3 {
        let n = self.normal(id);
        if self.structure_of(id) == 0 {
            -n
        } else {
            n
        }
    }
}

/// The largest coordinate (scene or camera, in scene units) an f32 cast
/// is exact for: 2^40 ≈ 1.1e12. The ray–triangle tests multiply three
/// coordinates; beyond about 7e12 the products pass f32's largest finite
/// value (3.4e38) and rays that hit come back as misses. The margin below
/// the failure (4e12 still casts exactly) is a factor 250 on the products.
pub const F32_MAX_REACH: f64 = (1u64 << 40) as f64;

/// How far from the origin a cast of `scene` through `camera` reaches:
/// the largest coordinate of the scene's box, the eye and the view's
/// extent (an orthographic view plane's half width).
pub fn cast_reach(scene: &Scene, camera: &Camera) -> f64 {
    let b = scene.bounds();
    let ortho = camera.ortho.map_or(0.0, |h| {
        h * (camera.width.max(camera.height) as f64 / camera.height.max(1) as f64)
    });
    let scene_reach = b.min.abs().max(b.max.abs()).max_element();
    scene_reach.max(camera.eye.abs().max_element() + ortho)
}

/// Whether an f32 cast of `scene` through `camera` stays within
/// [`F32_MAX_REACH`]; `Err` with the reach when it does not.
pub fn check_f32_reach(scene: &Scene, camera: &Camera) -> Result<(), f64> {
    let reach = cast_reach(scene, camera);
    if reach <= F32_MAX_REACH {
        Ok(())
    } else {
        Err(reach)
    }
}

/// `triangles` over `structures` (at least one), rounded down: the
/// average triangles a volume of a scene or grid of these counts.
pub fn per_volume(triangles: usize, structures: usize) -> u32 {
    (triangles / structures.max(1)).min(u32::MAX as usize) as u32
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A stock alone is 12 triangles a volume; a drilled one averages its
    /// cubes and its holes; no structures count as one.
    #[test]
    fn triangles_per_volume_averages_over_the_structures() {
        let mut scene =
            Scene::new("s", Mesh::cuboid(DVec3::splat(-1.0), DVec3::ONE), "stock").unwrap();
        assert_eq!(scene.triangles_per_volume(), 12);
        let small = Mesh::cuboid(DVec3::splat(-0.5), DVec3::splat(0.5));
        scene.add_volume(small, "box").unwrap();
        assert_eq!(scene.triangles_per_volume(), 12);
        assert_eq!(per_volume(117_756, 559), 210);
        assert_eq!(per_volume(0, 0), 0);
        assert_eq!(per_volume(7, 0), 7);
    }

    #[test]
    fn adding_volumes_at_once_is_adding_them_one_by_one() {
        let stock = || Mesh::cuboid(DVec3::splat(-1.0), DVec3::ONE);
        // Enough volumes that the triangles are written on several
        // threads, of four kinds: boxes, sheared boxes (no boxes), boxes
        // wound inside out (turned by the validation, a warning) and pairs
        // of boxes in one mesh (twice the triangles).
        let vols: Vec<(Mesh, String)> = (0..300)
            .map(|k| {
                let lo = DVec3::new((k % 17) as f64 * 0.1 - 0.9, -0.5, (k % 5) as f64 * 0.1);
                let m = Mesh::cuboid(lo, lo + DVec3::splat(0.1 + (k % 7) as f64 * 0.03));
                let m = match k % 4 {
                    0 => m,
                    1 => m.transformed(|p| DVec3::new(p.x + 0.1 * p.y, p.y - 0.1 * p.x, p.z)),
                    2 => {
                        let mut m = m;
                        m.triangles.iter_mut().for_each(|t| t.swap(1, 2));
                        m
                    }
                    _ => {
                        let mut m = m;
                        m.append(&Mesh::cuboid(lo - 0.4, lo - 0.35));
                        m
                    }
                };
                (m, format!("v{k}"))
            })
            .collect();
        let mut one = Scene::new("t", stock(), "stock").unwrap();
        for (m, n) in vols.clone() {
            one.add_volume(m, &n).unwrap();
        }
        let mut all = Scene::new("t", stock(), "stock").unwrap();
        // In two batches: the second after triangles already there.
        let (a, b) = vols.split_at(120);
        assert_eq!(all.add_volumes(a.to_vec()).unwrap(), 1..121);
        assert_eq!(all.add_volumes(b.to_vec()).unwrap(), 121..301);
        assert_eq!(all.triangles(), one.triangles());
        assert_eq!(all.triangle_structures(), one.triangle_structures());
        assert_eq!(all.structures(), one.structures());
        assert_eq!(all.warnings, one.warnings);
        assert!(all.structures().iter().any(|s| s.is_box));
        assert!(all.structures().iter().skip(1).any(|s| !s.is_box));
        assert!(all.structures().iter().any(|s| s.triangle_count == 24));
        assert!(!all.warnings.is_empty());
        // A bad mesh among them: its error, and nothing added.
        let mut open = Mesh::cuboid(DVec3::ZERO, DVec3::ONE);
        open.triangles.pop();
        let mut bad = vols;
        bad.insert(4, (open, "open".into()));
        let e = all.add_volumes(bad).unwrap_err();
        assert!(e.to_string().contains("open"), "{e}");
        assert_eq!(all.structure_count(), 301);
        assert_eq!(all.triangles(), one.triangles());
    }

    /// Axis-aligned cuboids are boxes; rotated ones, cuboids with a face
    /// split in four, and every drill (cylinders) are not; every volume of
    /// a Menger sponge and its stock are.
    #[test]
    fn box_structures_are_recognised() {
        let mut s = Scene::new("t", Mesh::cuboid(DVec3::splat(-1.0), DVec3::ONE), "stock").unwrap();
        s.add_volume(Mesh::cuboid(DVec3::ZERO, DVec3::new(0.5, 0.25, 2.0)), "box")
            .unwrap();
        let turned = Mesh::cuboid(DVec3::ZERO, DVec3::ONE).transformed(|p| {
            let (c, si) = (0.3f64.cos(), 0.3f64.sin());
            DVec3::new(c * p.x - si * p.y, si * p.x + c * p.y, p.z)
        });
        s.add_volume(turned, "turned").unwrap();
        // The +z face of the unit cube as four triangles around its centre:
        // on the box's boundary, but no triangle spans the face.
        let mut split = Mesh::cuboid(DVec3::ZERO, DVec3::ONE);
        let top: Vec<usize> = (0..split.triangles.len())
            .filter(|&i| {
                split.triangles[i]
                    .iter()
                    .all(|&v| split.positions[v as usize].z == 1.0)
            })
            .collect();
        assert_eq!(top.len(), 2);
        let centre = split.positions.len() as u32;
        split.positions.push(DVec3::new(0.5, 0.5, 1.0));
        let corners: Vec<u32> = {
            let mut c: Vec<u32> = top.iter().flat_map(|&i| split.triangles[i]).collect();
            c.sort_unstable();
            c.dedup();
            c
        };
        let at = |v: u32| split.positions[v as usize];
        let mut ring = corners.clone();
        ring.sort_by(|&a, &b| {
            let ang = |v: u32| (at(v).y - 0.5).atan2(at(v).x - 0.5);
            ang(a).partial_cmp(&ang(b)).unwrap()
        });
        for &i in top.iter().rev() {
            split.triangles.remove(i);
        }
        for k in 0..4 {
            split.triangles.push([ring[k], ring[(k + 1) % 4], centre]);
        }
        s.add_volume(split, "split").unwrap();
        let got: Vec<bool> = s.structures().iter().map(|i| i.is_box).collect();
        assert_eq!(got, [true, true, false, false]);
        for name in ["menger:2", "menger-flush:2"] {
            let m = crate::generate::generate(name).unwrap();
            assert!(m.structures().iter().all(|i| i.is_box), "{name}");
        }
        let d = crate::generate::generate("drill:20:3").unwrap();
        assert!(d.structures()[1..].iter().all(|i| !i.is_box), "drills");
    }

    #[test]
    fn ids_are_global_and_stable() {
        let mut s = Scene::new("t", Mesh::cuboid(DVec3::splat(-1.0), DVec3::ONE), "stock").unwrap();
        let id = s
            .add_volume(Mesh::cuboid(DVec3::splat(-0.5), DVec3::splat(0.5)), "hole")
            .unwrap();
        assert_eq!(id, 1);
        assert_eq!(s.triangle_count(), 24);
        assert_eq!(s.structure_of(11), 0);
        assert_eq!(s.structure_of(12), 1);
        assert_eq!(s.structures()[1].first_triangle, 12);
        // Stock facing normal points inward.
        let c = s.triangles()[0].iter().sum::<DVec3>() / 3.0;
        assert!(s.facing_normal(0).dot(-c) > 0.0);
        assert!(s.facing_normal(12).dot(s.triangles()[12][0]) > 0.0);
    }

    #[test]
    fn invalid_volume_is_rejected_and_scene_unchanged() {
        let mut s = Scene::new("t", Mesh::cuboid(DVec3::splat(-1.0), DVec3::ONE), "stock").unwrap();
        let mut m = Mesh::cuboid(DVec3::ZERO, DVec3::ONE);
        m.triangles.pop();
        assert!(s.add_volume(m, "bad").is_err());
        assert_eq!(s.structure_count(), 1);
        assert_eq!(s.triangle_count(), 12);
    }
}
