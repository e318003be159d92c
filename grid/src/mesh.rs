//! Indexed triangle meshes and their validation (closed, consistently
//! oriented, outward).

use crate::error::MeshError;
use glam::DVec3;
// FxHash: the keys are vertex ids and position bits, hashed millions of
// times a job (SipHash's resistance to chosen keys buys nothing here).
use rustc_hash::FxHashMap as HashMap;

/// An indexed triangle mesh in f64.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Mesh {
    /// Vertex positions.
    pub positions: Vec<DVec3>,
    /// Triangles as indices into `positions`, counter-clockwise seen from
    /// outside.
    pub triangles: Vec<[u32; 3]>,
}

/// What validation changed, for the caller to report.
#[derive(Clone, Debug, Default, PartialEq, Eq)]
pub struct MeshReport {
    /// Degenerate triangles (zero area or repeated vertex) dropped.
    pub degenerate_dropped: usize,
    /// Vertices merged into an identical earlier one.
    pub vertices_welded: usize,
    /// Whether the mesh faced inward and was flipped.
    pub flipped: bool,
    /// T-junctions repaired: vertices of one face lying on an edge of its
    /// neighbour, which was split there.
    pub t_junctions_split: usize,
}

impl MeshReport {
    /// Human-readable warnings (empty when nothing changed).
    pub fn warnings(&self, source_name: &str) -> Vec<String> {
        let mut w = Vec::new();
        if self.degenerate_dropped > 0 {
            w.push(format!(
                "{source_name}: dropped {} degenerate triangle(s)",
                self.degenerate_dropped
            ));
        }
        if self.flipped {
            w.push(format!(
                "{source_name}: mesh faced inward (negative volume); flipped"
            ));
        }
        if self.t_junctions_split > 0 {
            w.push(format!(
                "{source_name}: {} T-junction(s) repaired (a face's edge met by shorter edges of its neighbours, split where they meet it)",
                self.t_junctions_split
            ));
        }
        w
    }
}

impl Mesh {
    /// A mesh from positions and triangles.
    pub fn new(positions: Vec<DVec3>, triangles: Vec<[u32; 3]>) -> Self {
        Self {
            positions,
            triangles,
        }
    }

    /// Repairs T-junctions: where an edge used by one triangle only has
    /// vertices of other such edges on it (within a few f32 roundings of
    /// its end points' magnitudes: CAD exports in single precision), its
    /// triangle is split at them, so that every edge is shared exactly.
    /// Returns the number of vertices inserted into edges. Real gaps are
    /// left for the closedness check to report.
    fn split_t_junctions(&mut self) -> usize {
        let mut inserted = 0;
        // A triangle split on one edge may have another: a few passes.
        for _ in 0..8 {
            let mut uses: HashMap<(u32, u32), u32> = HashMap::default();
            for t in &self.triangles {
                for k in 0..3 {
                    let (a, b) = (t[k], t[(k + 1) % 3]);
                    *uses.entry((a.min(b), a.max(b))).or_default() += 1;
                }
            }
            let open: Vec<(u32, u32)> = uses
                .iter()
                .filter(|(_, &n)| n == 1)
                .map(|(&e, _)| e)
                .collect();
            if open.is_empty() {
                break;
            }
            // The open edges' vertices, by x, to find those near an edge.
            let mut verts: Vec<u32> = open.iter().flat_map(|&(a, b)| [a, b]).collect();
            verts.sort_unstable();
            verts.dedup();
            let pos = &self.positions;
            verts.sort_by(|&i, &j| pos[i as usize].x.total_cmp(&pos[j as usize].x));
            let xs: Vec<f64> = verts.iter().map(|&v| pos[v as usize].x).collect();
            let on_edge = |a: u32, b: u32| -> Vec<u32> {
                let (pa, pb) = (pos[a as usize], pos[b as usize]);
                let d = pb - pa;
                let len2 = d.length_squared();
                let tol =
                    4.0 * f32::EPSILON as f64 * (pa.abs().max_element() + pb.abs().max_element());
                let lo = xs.partition_point(|&x| x < pa.x.min(pb.x) - tol);
                let hi = xs.partition_point(|&x| x <= pa.x.max(pb.x) + tol);
                let mut found: Vec<(f64, u32)> = verts[lo..hi]
                    .iter()
                    .filter(|&&v| v != a && v != b)
                    .filter_map(|&v| {
                        let q = pos[v as usize] - pa;
                        let t = q.dot(d) / len2;
                        let off = (q - d * t).length();
                        (t > 0.0 && t < 1.0 && off <= tol).then_some((t, v))
                    })
                    .collect();
                found.sort_by(|x, y| x.0.total_cmp(&y.0));
                found.into_iter().map(|(_, v)| v).collect()
            };
            let is_open = |a: u32, b: u32| uses.get(&(a.min(b), a.max(b))) == Some(&1);
            let mut out = Vec::with_capacity(self.triangles.len());
            let mut changed = false;
            for &t in &self.triangles {
                let split = (0..3).find_map(|k| {
                    let (a, b) = (t[k], t[(k + 1) % 3]);
                    if !is_open(a, b) {
                        return None;
                    }
                    let mid = on_edge(a, b);
                    (!mid.is_empty()).then_some((k, mid))
                });
                let Some((k, mid)) = split else {
                    out.push(t);
                    continue;
                };
                // (a, m1, c), (m1, m2, c), …, (mn, b, c): the same face.
                let (a, b, c) = (t[k], t[(k + 1) % 3], t[(k + 2) % 3]);
                let chain: Vec<u32> = std::iter::once(a)
                    .chain(mid.iter().copied())
                    .chain([b])
                    .collect();
                for w in chain.windows(2) {
                    out.push([w[0], w[1], c]);
                }
                inserted += mid.len();
                changed = true;
            }
            self.triangles = out;
            if !changed {
                break;
            }
        }
        inserted
    }

    /// An axis-aligned box as a closed 12-triangle mesh, outward normals.
    pub fn cuboid(min: DVec3, max: DVec3) -> Self {
        let p = |i: u32| {
            DVec3::new(
                if i & 1 == 0 { min.x } else { max.x },
                if i & 2 == 0 { min.y } else { max.y },
                if i & 4 == 0 { min.z } else { max.z },
            )
        };
        let positions = (0..8).map(p).collect();
        // Faces as quads (a, b, c, d) counter-clockwise from outside.
        let quads: [[u32; 4]; 6] = [
            [0, 4, 6, 2], // -x
            [1, 3, 7, 5], // +x
            [0, 1, 5, 4], // -y
            [2, 6, 7, 3], // +y
            [0, 2, 3, 1], // -z
            [4, 5, 7, 6], // +z
        ];
        let triangles = quads
            .iter()
            .flat_map(|q| [[q[0], q[1], q[2]], [q[0], q[2], q[3]]])
            .collect();
        Self::new(positions, triangles)
    }

    /// The mesh with every position mapped by `f` (orientation is kept when
    /// `f` preserves handedness; [`Mesh::validate`] fixes it otherwise).
    pub fn transformed(mut self, f: impl Fn(DVec3) -> DVec3) -> Self {
        for p in &mut self.positions {
            *p = f(*p);
        }
        self
    }

    /// Appends another mesh (disjoint union).
    pub fn append(&mut self, other: &Mesh) {
        let base = self.positions.len() as u32;
        self.positions.extend_from_slice(&other.positions);
        self.triangles
            .extend(other.triangles.iter().map(|t| t.map(|i| i + base)));
    }

    /// Axis-aligned bounds of the referenced vertices.
    pub fn bounds(&self) -> crate::Aabb {
        crate::Aabb::from_points(
            self.triangles
                .iter()
                .flatten()
                .map(|&i| &self.positions[i as usize]),
        )
    }

    /// Signed volume (positive for outward orientation).
    pub fn signed_volume(&self) -> f64 {
        let o = self.positions.first().copied().unwrap_or(DVec3::ZERO);
        self.triangles
            .iter()
            .map(|t| {
                let [a, b, c] = t.map(|i| self.positions[i as usize] - o);
                a.dot(b.cross(c))
            })
            .sum::<f64>()
            / 6.0
    }

    /// Merges vertices with bitwise identical positions (recovers the
    /// topology of triangle soups such as STL). Returns how many merged.
    pub fn weld(&mut self) -> usize {
        let mut map: HashMap<[u64; 3], u32> =
            HashMap::with_capacity_and_hasher(self.positions.len(), Default::default());
        let mut remap = Vec::with_capacity(self.positions.len());
        let mut out = Vec::with_capacity(self.positions.len());
        for p in &self.positions {
            // +0.0 and -0.0 are the same point.
            let key = [p.x + 0.0, p.y + 0.0, p.z + 0.0].map(f64::to_bits);
            let id = *map.entry(key).or_insert_with(|| {
                out.push(*p);
                (out.len() - 1) as u32
            });
            remap.push(id);
        }
        let merged = self.positions.len() - out.len();
        self.positions = out;
        for t in &mut self.triangles {
            *t = t.map(|i| remap[i as usize]);
        }
        merged
    }

    /// Validates the mesh for use as a stock or subtraction volume:
    ///
    /// - non-finite coordinates → [`MeshError::NonFinite`];
    /// - identical vertices welded, degenerate triangles dropped (counted);
    /// - every edge shared by exactly two triangles, traversed in opposite
    ///   directions → else [`MeshError::NotClosed`] /
    ///   [`MeshError::InconsistentOrientation`] naming the first offending
    ///   edge in triangle order;
    /// - negative signed volume → flipped (reported).
    pub fn validate(mut self, source_name: &str) -> Result<(Mesh, MeshReport), MeshError> {
        let mut report = MeshReport::default();
        let name = || source_name.to_string();
        // Only referenced vertices must be finite, but an unreferenced NaN is
        // a broken file all the same.
        if let Some(v) = self.positions.iter().position(|p| !p.is_finite()) {
            return Err(MeshError::NonFinite {
                source_name: name(),
                vertex: v,
            });
        }
        if let Some(t) = self
            .triangles
            .iter()
            .find(|t| t.iter().any(|&i| i as usize >= self.positions.len()))
        {
            return Err(MeshError::NonFinite {
                source_name: name(),
                vertex: t.iter().map(|&i| i as usize).max().unwrap_or(0),
            });
        }
        report.vertices_welded = self.weld();
        let before = self.triangles.len();
        let pos = &self.positions;
        self.triangles.retain(|t| {
            let [a, b, c] = t.map(|i| pos[i as usize]);
            t[0] != t[1] && t[1] != t[2] && t[0] != t[2] && (b - a).cross(c - a) != DVec3::ZERO
        });
        report.degenerate_dropped = before - self.triangles.len();
        if self.triangles.is_empty() {
            return Err(MeshError::Empty {
                source_name: name(),
            });
        }
        // Edge use: key (lo, hi) -> (uses, forward uses).
        let edge_uses = |triangles: &[[u32; 3]]| {
            let mut edges: HashMap<(u32, u32), (u32, u32)> =
                HashMap::with_capacity_and_hasher(triangles.len() * 3 / 2, Default::default());
            for t in triangles {
                for k in 0..3 {
                    let (a, b) = (t[k], t[(k + 1) % 3]);
                    let e = edges.entry((a.min(b), a.max(b))).or_default();
                    e.0 += 1;
                    e.1 += u32::from(a < b);
                }
            }
            edges
        };
        let mut edges = edge_uses(&self.triangles);
        if edges.values().any(|&(uses, _)| uses == 1) {
            report.t_junctions_split = self.split_t_junctions();
            if report.t_junctions_split > 0 {
                edges = edge_uses(&self.triangles);
            }
        }
        let edge_pts = |a: u32, b: u32| {
            [
                self.positions[a as usize].to_array(),
                self.positions[b as usize].to_array(),
            ]
        };
        for t in &self.triangles {
            for k in 0..3 {
                let (a, b) = (t[k], t[(k + 1) % 3]);
                let (uses, fwd) = edges[&(a.min(b), a.max(b))];
                if uses != 2 {
                    return Err(MeshError::NotClosed {
                        source_name: name(),
                        edge: edge_pts(a, b),
                        uses: uses as usize,
                    });
                }
                if fwd != 1 {
                    return Err(MeshError::InconsistentOrientation {
                        source_name: name(),
                        edge: edge_pts(a, b),
                    });
                }
            }
        }
        let vol = self.signed_volume();
        if !vol.is_finite() {
            let b = self.bounds();
            return Err(MeshError::VolumeOverflow {
                source_name: name(),
                largest: b.min.abs().max(b.max.abs()).max_element(),
            });
        }
        if vol == 0.0 {
            return Err(MeshError::ZeroVolume {
                source_name: name(),
            });
        }
        if vol < 0.0 {
            for t in &mut self.triangles {
                t.swap(1, 2);
            }
            report.flipped = true;
        }
        Ok((self, report))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn cube() -> Mesh {
        Mesh::cuboid(DVec3::ZERO, DVec3::ONE)
    }

    /// A unit cube whose front face (y = 0) is a fan around `m`, a point
    /// on its top front edge, while the top face keeps that edge whole: a
    /// T-junction, as CAD exports have them.
    fn cube_with_t_junction(m: DVec3) -> Mesh {
        let mut c = cube();
        let pos = c.positions.clone();
        c.triangles
            .retain(|t| !t.iter().all(|&i| pos[i as usize].y == 0.0));
        let find = |p: DVec3| pos.iter().position(|&q| q == p).unwrap() as u32;
        let mi = c.positions.len() as u32;
        c.positions.push(m);
        let ring = [
            find(DVec3::new(0.0, 0.0, 0.0)),
            find(DVec3::new(1.0, 0.0, 0.0)),
            find(DVec3::new(1.0, 0.0, 1.0)),
            mi,
            find(DVec3::new(0.0, 0.0, 1.0)),
        ];
        let centre = c.positions.len() as u32;
        c.positions.push(DVec3::new(0.5, 0.0, 0.5));
        for k in 0..5 {
            let mut t = [ring[k], ring[(k + 1) % 5], centre];
            let p = t.map(|i| c.positions[i as usize]);
            if (p[1] - p[0]).cross(p[2] - p[0]).y > 0.0 {
                t.swap(1, 2);
            }
            c.triangles.push(t);
        }
        c
    }

    /// A CAD part with T-junctions was refused as "not closed" though it
    /// has no gap.
    #[test]
    fn a_t_junction_is_repaired_with_a_warning_and_a_gap_is_still_refused() {
        for m in [
            DVec3::new(0.5, 0.0, 1.0),
            // Off the edge by a rounding of single precision.
            DVec3::new(0.25, 3e-8, 1.0 - 2e-8),
        ] {
            let (v, r) = cube_with_t_junction(m).validate("cad").unwrap();
            assert_eq!(r.t_junctions_split, 1, "{m}");
            assert!((v.signed_volume() - 1.0).abs() < 1e-6);
            assert!(r.warnings("cad").iter().any(|w| w.contains("1 T-junction")));
        }
        // Off the edge by far more: a gap, named by its edge.
        let e = cube_with_t_junction(DVec3::new(0.5, 1e-3, 1.0))
            .validate("gap")
            .unwrap_err();
        assert!(matches!(e, MeshError::NotClosed { .. }), "{e:?}");
        let mut holed = cube();
        holed.triangles.pop();
        assert!(matches!(
            holed.validate("hole"),
            Err(MeshError::NotClosed { .. })
        ));
    }

    #[test]
    fn cuboid_is_valid_outward_unit_volume() {
        let (m, r) = cube().validate("cube").unwrap();
        assert_eq!(r, MeshReport::default());
        assert!((m.signed_volume() - 1.0).abs() < 1e-15);
        assert_eq!(m.triangles.len(), 12);
    }

    #[test]
    fn inward_mesh_is_flipped() {
        let mut m = cube();
        for t in &mut m.triangles {
            t.swap(0, 1);
        }
        let (m, r) = m.validate("inv").unwrap();
        assert!(r.flipped);
        assert!(m.signed_volume() > 0.0);
    }

    #[test]
    fn open_mesh_names_first_edge() {
        let mut m = cube();
        m.triangles.pop();
        match m.validate("open") {
            Err(MeshError::NotClosed {
                uses: 1,
                source_name,
                ..
            }) => assert_eq!(source_name, "open"),
            other => panic!("{other:?}"),
        }
    }

    #[test]
    fn inconsistent_orientation_is_an_error() {
        let mut m = cube();
        m.triangles[0].swap(1, 2);
        assert!(matches!(
            m.validate("x"),
            Err(MeshError::InconsistentOrientation { .. })
        ));
    }

    #[test]
    fn non_finite_is_an_error() {
        let mut m = cube();
        m.positions[3].y = f64::NAN;
        assert!(matches!(
            m.validate("x"),
            Err(MeshError::NonFinite { vertex: 3, .. })
        ));
    }

    #[test]
    fn degenerate_triangles_are_dropped_and_counted() {
        let mut m = cube();
        m.triangles.push([0, 0, 1]);
        m.triangles.push([2, 2, 2]);
        let (m, r) = m.validate("x").unwrap();
        assert_eq!(r.degenerate_dropped, 2);
        assert_eq!(m.triangles.len(), 12);
    }

    #[test]
    fn welding_recovers_topology_of_a_soup() {
        let c = cube();
        let soup = Mesh::new(
            c.triangles
                .iter()
                .flat_map(|t| t.map(|i| c.positions[i as usize]))
                .collect(),
            (0..12).map(|i| [3 * i, 3 * i + 1, 3 * i + 2]).collect(),
        );
        let (m, r) = soup.validate("soup").unwrap();
        assert_eq!(m.positions.len(), 8);
        assert_eq!(r.vertices_welded, 36 - 8);
    }
}
