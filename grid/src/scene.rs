//! The scene: one stock minus subtraction volumes, as structures with stable
//! global triangle ids (CONVENTIONS.md "Scene model").

use crate::error::SceneError;
use crate::mesh::{Mesh, MeshReport};
use crate::{Aabb, Camera};
use glam::DVec3;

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
        };
        s.push(stock, stock_name)?;
        Ok(s)
    }

    /// Adds a subtraction volume (validated) and returns its structure id.
    pub fn add_volume(&mut self, mesh: Mesh, name: &str) -> Result<u32, SceneError> {
        self.push(mesh, name).map(|(id, _)| id)
    }

    fn push(&mut self, mesh: Mesh, name: &str) -> Result<(u32, MeshReport), SceneError> {
        let (mesh, report) = mesh.validate(name)?;
        self.warnings.extend(report.warnings(name));
        let first = self.tris.len();
        let count = mesh.triangles.len();
        if first + count > u32::MAX as usize - 1 || self.structures.len() >= u32::MAX as usize - 1 {
            return Err(SceneError::TooManyTriangles);
        }
        let id = self.structures.len() as u32;
        self.tris.extend(
            mesh.triangles
                .iter()
                .map(|t| t.map(|i| mesh.positions[i as usize])),
        );
        self.tri_structure.extend(std::iter::repeat_n(id, count));
        self.structures.push(StructureInfo {
            name: name.to_string(),
            first_triangle: first as u32,
            triangle_count: count as u32,
            bounds: mesh.bounds(),
        });
        Ok((id, report))
    }

    /// Number of structures (stock included).
    pub fn structure_count(&self) -> usize {
        self.structures.len()
    }

    /// Number of triangles (all structures).
    pub fn triangle_count(&self) -> usize {
        self.tris.len()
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

#[cfg(test)]
mod tests {
    use super::*;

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
