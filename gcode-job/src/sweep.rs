//! The volume a tool sweeps along a straight move, as a closed outward
//! mesh.
//!
//! A tool is a convex solid of revolution; tessellated with its vertices
//! on the true surface (rings whose chords deviate at most the tolerance)
//! it is a convex polyhedron P. Translated along d, it sweeps P ⊕ [0, d],
//! the convex hull of P at both ends — built directly rather than by a
//! general hull: the faces of P facing away from d stay at the start, the
//! faces facing d move to the end, and each edge between the two sets
//! (the silhouette seen along d) is extruded along d into a quad. That is
//! exact for convex P, linear in its size, and closed and consistently
//! oriented by construction (no tolerance decides which points are on the
//! hull); faces parallel to d stay at the start, and the quads of their
//! edges lie in their plane.
//!
//! A flat end mill (a prism over its ring) moving at one height sweeps a
//! prism over the plane sweep of its ring: an arc's chords together are
//! the prism over the union of their hulls ([`ToolSolid::level_sweep`]),
//! one volume with one floor instead of a stack of overlapping ones.

use crate::tools::{Shape, Tool};
use grid::glam::DVec3;
use grid::Mesh;
use i_triangle::i_overlay::i_float::int::point::IntPoint;
use std::collections::{HashMap, HashSet};

/// A tool tessellated: a closed convex polyhedron with its tip at the
/// origin and its axis along +Z, and each face's neighbours across its
/// edges (precomputed once per tool, used by every sweep).
#[derive(Clone, Debug)]
pub struct ToolSolid {
    /// Vertices.
    pub positions: Vec<DVec3>,
    /// Outward triangles.
    pub triangles: Vec<[u32; 3]>,
    /// `neighbour[f][k]`: the face across edge k (vertex k to k+1) of f.
    neighbour: Vec<[u32; 3]>,
    /// Face normals (not normalised).
    normals: Vec<DVec3>,
    /// The largest radius of the tessellated tool (its radius, or less
    /// for a V-bit shorter than its cone), mm.
    pub radius: f64,
    /// Length, mm.
    pub length: f64,
    /// A flat end mill (a prism over its bottom ring): the ring, for
    /// [`ToolSolid::level_sweep`].
    ring: Option<Vec<[f64; 2]>>,
}

/// The angle step whose chord on a circle of radius `r` deviates at most
/// `tol` from the circle (a quarter turn at most).
fn angle_step(r: f64, tol: f64) -> f64 {
    if tol < r {
        (2.0 * (1.0 - tol / r).acos()).min(std::f64::consts::FRAC_PI_2)
    } else {
        std::f64::consts::FRAC_PI_2
    }
}

/// Segments around a tool of radius `r` at `tol`: a multiple of 4, at
/// least 8.
fn segments_around(r: f64, tol: f64) -> f64 {
    let n = (std::f64::consts::TAU / angle_step(r, tol)).ceil();
    ((n / 4.0).ceil() * 4.0).max(8.0)
}

/// The profile (radius, height) from the tip up, and whether its first
/// point is a flat bottom (radius > 0).
fn profile(tool: &Tool, tol: f64) -> Vec<(f64, f64)> {
    let r = tool.diameter / 2.0;
    let l = tool.length;
    let arc = |cr: f64, c: (f64, f64)| {
        // From the bottom (angle 0) to the side (a quarter turn).
        let n = (std::f64::consts::FRAC_PI_2 / angle_step(cr, tol))
            .ceil()
            .max(1.0) as usize;
        (0..=n)
            .map(|k| {
                let phi = std::f64::consts::FRAC_PI_2 * k as f64 / n as f64;
                if k == n {
                    (c.0 + cr, c.1)
                } else {
                    (c.0 + cr * phi.sin(), c.1 - cr * phi.cos())
                }
            })
            .collect::<Vec<_>>()
    };
    let mut p = match tool.shape {
        Shape::Flat => vec![(r, 0.0)],
        Shape::Ball => arc(r, (0.0, r)),
        Shape::Bull { corner_radius: c } => {
            let mut v = arc(c, (r - c, c));
            if r - c <= 0.0 {
                v[0].0 = 0.0;
            }
            v
        }
        Shape::Vee { angle_deg } => {
            let h = r / (angle_deg.to_radians() / 2.0).tan();
            if h >= l {
                return vec![(0.0, 0.0), (l * (angle_deg.to_radians() / 2.0).tan(), l)];
            }
            vec![(0.0, 0.0), (r, h)]
        }
    };
    if p.last().is_some_and(|q| q.1 < l) {
        p.push((r, l));
    }
    p
}

impl ToolSolid {
    /// About how many triangles [`ToolSolid::new`] makes of `tool` at
    /// `tol` (segments around times rings, twice): what is checked before
    /// a tolerance far below the tool's size fills the memory.
    pub fn triangle_estimate(tool: &Tool, tol: f64) -> f64 {
        let rings = profile(tool, tol).len() as f64;
        2.0 * segments_around(tool.diameter / 2.0, tol) * rings
    }

    /// Tessellates `tool` so that no point of its surface is farther than
    /// `tol` from the polyhedron (vertices on the surface; the number of
    /// segments around is a multiple of 4, so the tool's extreme points
    /// along X and Y are vertices).
    pub fn new(tool: &Tool, tol: f64) -> ToolSolid {
        let r = tool.diameter / 2.0;
        let around = segments_around(r, tol) as usize;
        let reach = profile(tool, tol).iter().fold(0.0f64, |m, p| m.max(p.0));
        let prof = profile(tool, tol);
        let mut positions = Vec::new();
        let mut triangles: Vec<[u32; 3]> = Vec::new();
        // Ring i's first vertex; an apex (radius 0) is one vertex.
        let mut rings: Vec<(u32, bool)> = Vec::new();
        for &(pr, z) in &prof {
            let first = positions.len() as u32;
            if pr == 0.0 {
                positions.push(DVec3::new(0.0, 0.0, z));
                rings.push((first, true));
            } else {
                for k in 0..around {
                    // Exact axis points at the quarter turns.
                    let (s, c) = match (4 * k) / around {
                        _ if k * 4 % around == 0 => match 4 * k / around {
                            0 => (0.0, 1.0),
                            1 => (1.0, 0.0),
                            2 => (0.0, -1.0),
                            _ => (-1.0, 0.0),
                        },
                        _ => (std::f64::consts::TAU * k as f64 / around as f64).sin_cos(),
                    };
                    positions.push(DVec3::new(pr * c, pr * s, z));
                }
                rings.push((first, false));
            }
        }
        let at = |ring: (u32, bool), k: usize| -> u32 {
            if ring.1 {
                ring.0
            } else {
                ring.0 + (k % around) as u32
            }
        };
        for w in rings.windows(2) {
            let (lo, hi) = (w[0], w[1]);
            for k in 0..around {
                let (l0, l1, u0, u1) = (at(lo, k), at(lo, k + 1), at(hi, k), at(hi, k + 1));
                if !lo.1 {
                    triangles.push([l0, l1, u1]);
                }
                if !hi.1 {
                    triangles.push([l0, u1, u0]);
                }
            }
        }
        // Caps: a centre vertex and a fan (the bottom faces -Z).
        let (bottom, top) = (rings[0], *rings.last().expect("a profile"));
        if !bottom.1 {
            let c = positions.len() as u32;
            positions.push(DVec3::new(0.0, 0.0, prof[0].1));
            for k in 0..around {
                triangles.push([c, at(bottom, k + 1), at(bottom, k)]);
            }
        }
        if !top.1 {
            let c = positions.len() as u32;
            positions.push(DVec3::new(0.0, 0.0, prof.last().expect("a profile").1));
            for k in 0..around {
                triangles.push([c, at(top, k), at(top, k + 1)]);
            }
        }
        let mut by_edge: HashMap<(u32, u32), u32> = HashMap::with_capacity(triangles.len() * 3);
        for (f, t) in triangles.iter().enumerate() {
            for k in 0..3 {
                by_edge.insert((t[k], t[(k + 1) % 3]), f as u32);
            }
        }
        let neighbour = triangles
            .iter()
            .map(|t| [0, 1, 2].map(|k| by_edge[&(t[(k + 1) % 3], t[k])]))
            .collect();
        let normals = triangles
            .iter()
            .map(|t| {
                let [a, b, c] = t.map(|i| positions[i as usize]);
                (b - a).cross(c - a)
            })
            .collect();
        let ring = (prof.len() == 2 && prof[0].1 == 0.0 && prof[0].0 == prof[1].0)
            .then(|| positions[..around].iter().map(|p| [p.x, p.y]).collect());
        ToolSolid {
            positions,
            triangles,
            neighbour,
            normals,
            radius: reach,
            length: tool.length,
            ring,
        }
    }

    /// Whether the tool is a flat end mill (a cylinder):
    /// [`ToolSolid::level_sweep`] sweeps it.
    pub fn is_flat(&self) -> bool {
        self.ring.is_some()
    }

    /// The tool as a mesh with its tip at `tip`.
    pub fn at(&self, tip: DVec3) -> Mesh {
        Mesh::new(
            self.positions.iter().map(|p| *p + tip).collect(),
            self.triangles.clone(),
        )
    }

    /// The volume the tool sweeps moving its tip from `from` to `to` (not
    /// equal): a closed, outward mesh.
    pub fn sweep(&self, from: DVec3, to: DVec3) -> Mesh {
        let d = to - from;
        let dl = d.length();
        let front: Vec<bool> = self
            .normals
            .iter()
            .map(|n| n.dot(d) > 1e-9 * n.length() * dl)
            .collect();
        let n = self.positions.len() as u32;
        // Vertex v of the start copy is v, of the end copy n + v; only the
        // used ones are kept.
        let mut remap = vec![u32::MAX; 2 * n as usize];
        let mut positions = Vec::new();
        let mut triangles = Vec::with_capacity(self.triangles.len() + 64);
        let mut index = |v: u32, positions: &mut Vec<DVec3>| -> u32 {
            let slot = &mut remap[v as usize];
            if *slot == u32::MAX {
                *slot = positions.len() as u32;
                let p = self.positions[(v % n) as usize];
                positions.push(if v < n { p + from } else { p + to });
            }
            *slot
        };
        for (f, t) in self.triangles.iter().enumerate() {
            if front[f] {
                triangles.push(t.map(|v| index(v + n, &mut positions)));
            } else {
                triangles.push(t.map(|v| index(v, &mut positions)));
                for k in 0..3 {
                    if front[self.neighbour[f][k] as usize] {
                        let (a, b) = (t[k], t[(k + 1) % 3]);
                        let (ia, ib) = (index(a, &mut positions), index(b, &mut positions));
                        let (ea, eb) = (index(a + n, &mut positions), index(b + n, &mut positions));
                        triangles.push([ib, ia, ea]);
                        triangles.push([ib, ea, eb]);
                    }
                }
            }
        }
        Mesh::new(positions, triangles)
    }
}

impl ToolSolid {
    /// The volume a flat end mill sweeps along the polyline `path` at one
    /// height (every point's Z the same; an arc's chords): the prism from
    /// that height up the tool's length over the union of the chords'
    /// sweeps seen from above, each the convex hull of the tool's ring at
    /// both ends. The same solid as the chords' sweeps together (to the
    /// union's rounding, below 10⁻⁶ mm), as one closed outward mesh whose
    /// floor is one face: where a job's chords overlapped, a ray crossed
    /// every chord's floor in one cell. `None`: not a flat end mill, the
    /// path not at one height, fewer than two points apart, or a union
    /// whose triangulation does not close exactly.
    pub fn level_sweep(&self, path: &[DVec3]) -> Option<Mesh> {
        use i_triangle::i_overlay::i_float::adapter::FloatPointAdapter;
        use i_triangle::int::triangulatable::IntTriangulatable;
        let ring = self.ring.as_ref()?;
        let z = path.first()?.z;
        if path.len() < 2 || path.iter().any(|p| p.z != z) {
            return None;
        }
        let hulls: Vec<Vec<[f64; 2]>> = path
            .windows(2)
            .filter(|w| w[0] != w[1])
            .map(|w| {
                let pts: Vec<[f64; 2]> = ring
                    .iter()
                    .flat_map(|q| {
                        [
                            [q[0] + w[0].x, q[1] + w[0].y],
                            [q[0] + w[1].x, q[1] + w[1].y],
                        ]
                    })
                    .collect();
                convex_hull(pts)
            })
            .collect();
        if hulls.is_empty() {
            return None;
        }
        // One integer grid for the whole union (the same snapping for
        // every partial union: no drift between them), back to mm after
        // the triangulation.
        let adapter =
            FloatPointAdapter::<[f64; 2], i32>::with_iter_conservative(hulls.iter().flatten());
        let ints: Vec<Vec<IntPoint<i32>>> = hulls
            .iter()
            .map(|h| h.iter().map(|p| adapter.float_to_int(p)).collect())
            .collect();
        let union = union_of(&ints);
        let raw = union.triangulate().into_triangulation::<u32>();
        let points: Vec<[f64; 2]> = raw.points.iter().map(|p| adapter.int_to_float(p)).collect();
        let indices = raw.indices;
        let n = points.len() as u32;
        if n < 3 || indices.len() < 3 {
            return None;
        }
        let top = z + self.length;
        let mut positions: Vec<DVec3> = points.iter().map(|p| DVec3::new(p[0], p[1], z)).collect();
        positions.extend(points.iter().map(|p| DVec3::new(p[0], p[1], top)));
        let mut triangles = Vec::with_capacity(indices.len() * 4 / 3 * 2);
        // Each triangle counter-clockwise from above; its edges, to find
        // the outline (the edges of one triangle only).
        let mut edges: HashSet<(u32, u32)> = HashSet::with_capacity(indices.len());
        for t in indices.chunks_exact(3) {
            let [a, b, c] = [t[0], t[1], t[2]];
            let [pa, pb, pc] = [a, b, c].map(|i| points[i as usize]);
            let area = (pb[0] - pa[0]) * (pc[1] - pa[1]) - (pb[1] - pa[1]) * (pc[0] - pa[0]);
            let [a, b, c] = if area < 0.0 { [a, c, b] } else { [a, b, c] };
            triangles.push([a, c, b]);
            triangles.push([a + n, b + n, c + n]);
            edges.extend([(a, b), (b, c), (c, a)]);
        }
        // An outline edge a → b has the region on its left: its wall faces
        // right, out.
        let mut outline: Vec<(u32, u32)> = edges
            .iter()
            .filter(|&&(a, b)| !edges.contains(&(b, a)))
            .copied()
            .collect();
        outline.sort_unstable();
        for (a, b) in outline {
            triangles.push([a, b, b + n]);
            triangles.push([a, b + n, a + n]);
        }
        // Closed by construction; a triangulation the validation would
        // have to mend (a sliver at the union's rounding) is no answer:
        // the chords one by one are.
        let (mesh, report) = Mesh::new(positions, triangles)
            .validate("level sweep")
            .ok()?;
        (!report.flipped && report.degenerate_dropped == 0).then_some(mesh)
    }
}

/// The union of `contours` (each counter-clockwise) as shapes (an outline
/// counter-clockwise, its holes clockwise). Halves unite apart, on every
/// core, and then together: one pass over a long run's overlapping hulls
/// pays for all their crossings, many more than the halves' outlines have
/// (a pocket's layer of 287 hulls: 34 ms at once, 5 ms so).
fn union_of(contours: &[Vec<IntPoint<i32>>]) -> Vec<Vec<Vec<IntPoint<i32>>>> {
    use i_triangle::i_overlay::core::fill_rule::FillRule;
    use i_triangle::i_overlay::core::simplify::Simplify;
    const AT_ONCE: usize = 4;
    if contours.len() <= AT_ONCE {
        return contours.simplify(FillRule::NonZero, Default::default());
    }
    let (a, b) = contours.split_at(contours.len() / 2);
    let (a, b) = rayon::join(|| union_of(a), || union_of(b));
    // Each half's contours wind 1 inside it and 0 outside (holes against
    // their outlines): together 1 or 2 inside the union.
    let both: Vec<Vec<IntPoint<i32>>> = a.into_iter().chain(b).flatten().collect();
    both.simplify(FillRule::NonZero, Default::default())
}

/// The convex hull of `pts`, counter-clockwise (Andrew's monotone chain;
/// collinear points left out).
fn convex_hull(mut pts: Vec<[f64; 2]>) -> Vec<[f64; 2]> {
    pts.sort_by(|a, b| a[0].total_cmp(&b[0]).then(a[1].total_cmp(&b[1])));
    pts.dedup();
    if pts.len() < 3 {
        return pts;
    }
    let cross = |o: [f64; 2], a: [f64; 2], b: [f64; 2]| {
        (a[0] - o[0]) * (b[1] - o[1]) - (a[1] - o[1]) * (b[0] - o[0])
    };
    let mut hull: Vec<[f64; 2]> = Vec::with_capacity(pts.len() + 1);
    // The lower chain left to right, then the upper one back.
    for pass in 0..2 {
        let start = hull.len();
        for k in 0..pts.len() {
            let p = pts[if pass == 0 { k } else { pts.len() - 1 - k }];
            while hull.len() >= start + 2
                && cross(hull[hull.len() - 2], hull[hull.len() - 1], p) <= 0.0
            {
                hull.pop();
            }
            hull.push(p);
        }
        hull.pop();
    }
    hull
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::tools::Tool;
    use grid::rng::SplitMix64;

    fn tools() -> Vec<Tool> {
        let t = |shape, diameter, length| Tool {
            number: 1,
            shape,
            diameter,
            length,
        };
        vec![
            t(Shape::Flat, 6.0, 20.0),
            t(Shape::Ball, 6.0, 20.0),
            t(Shape::Ball, 6.0, 3.0),
            t(Shape::Bull { corner_radius: 1.0 }, 10.0, 15.0),
            t(Shape::Bull { corner_radius: 2.5 }, 5.0, 8.0),
            t(Shape::Vee { angle_deg: 90.0 }, 6.0, 10.0),
            t(Shape::Vee { angle_deg: 30.0 }, 6.0, 5.0),
        ]
    }

    #[test]
    fn tool_solids_are_closed_outward_and_within_tolerance() {
        for tool in tools() {
            for tol in [0.5, 0.01] {
                let s = ToolSolid::new(&tool, tol);
                let (m, report) = s.at(DVec3::ZERO).validate("tool").unwrap();
                assert!(!report.flipped, "{tool:?}");
                assert_eq!(report.degenerate_dropped, 0, "{tool:?}");
                // Every vertex on the true surface or the axis; the volume
                // short of the true one by the tessellation only.
                let b = m.bounds();
                assert!((b.max.z - tool.length).abs() < 1e-12 && b.min.z.abs() < 1e-12);
                assert!((b.max.x - s.radius).abs() < 1e-12, "{tool:?}");
                assert!(s.radius <= tool.diameter / 2.0);
                assert!(m.signed_volume() > 0.0);
            }
        }
    }

    #[test]
    fn sweeps_are_closed_and_contain_both_ends_for_random_moves() {
        let mut rng = SplitMix64::new(7);
        for tool in tools() {
            let s = ToolSolid::new(&tool, 0.05);
            for i in 0..60 {
                let from = DVec3::new(
                    rng.range(-5.0, 5.0),
                    rng.range(-5.0, 5.0),
                    rng.range(-5.0, 5.0),
                );
                // Axis-parallel, diagonal and random directions.
                let d = match i % 6 {
                    0 => DVec3::X * rng.range(0.1, 9.0),
                    1 => DVec3::Z * -rng.range(0.1, 9.0),
                    2 => DVec3::new(1.0, 1.0, 0.0) * rng.range(0.1, 9.0),
                    3 => DVec3::new(0.0, 1.0, -1.0) * rng.range(0.1, 9.0),
                    _ => DVec3::new(
                        rng.range(-9.0, 9.0),
                        rng.range(-9.0, 9.0),
                        rng.range(-3.0, 3.0),
                    ),
                };
                let m = s.sweep(from, from + d);
                let (m, report) = m
                    .validate("sweep")
                    .unwrap_or_else(|e| panic!("{tool:?} {d}: {e}"));
                assert!(!report.flipped, "{tool:?} {d}");
                // Volume: the tool's plus the swept cross-section's,
                // between the two copies' volumes and their sum plus a
                // bounding prism.
                let v0 = s.at(DVec3::ZERO).signed_volume();
                let v = m.signed_volume();
                assert!(v >= v0 * (1.0 - 1e-9), "{tool:?} {d}: {v} < {v0}");
                let b = m.bounds();
                let want_lo = from.min(from + d) - DVec3::new(s.radius, s.radius, 0.0);
                let want_hi = from.max(from + d) + DVec3::new(s.radius, s.radius, s.length);
                assert!((b.min - want_lo).abs().max_element() < 1e-9, "{tool:?} {d}");
                assert!((b.max - want_hi).abs().max_element() < 1e-9, "{tool:?} {d}");
            }
        }
    }

    /// Arcs as their chords at one height: the pocket's corner (radius the
    /// tool's), a wide half circle, a full circle around a hole, a tight
    /// arc inside the tool's radius, and a zigzag.
    fn level_paths() -> Vec<Vec<DVec3>> {
        let arc = |c: (f64, f64), r: f64, t0: f64, t1: f64, n: usize| -> Vec<DVec3> {
            (0..=n)
                .map(|k| {
                    let t = t0 + (t1 - t0) * k as f64 / n as f64;
                    DVec3::new(c.0 + r * t.cos(), c.1 + r * t.sin(), -2.0)
                })
                .collect()
        };
        use std::f64::consts::{PI, TAU};
        vec![
            arc((1.0, 2.0), 3.0, -PI / 2.0, 0.0, 10),
            arc((0.0, 0.0), 10.0, 0.0, PI, 36),
            arc((0.0, 0.0), 6.0, 0.0, TAU, 60),
            arc((0.5, 0.0), 1.2, 0.3, 2.5, 12),
            vec![
                DVec3::new(0.0, 0.0, -2.0),
                DVec3::new(4.0, 1.0, -2.0),
                DVec3::new(0.5, 2.0, -2.0),
                DVec3::new(5.0, 3.5, -2.0),
            ],
            // A closed square around an island (a hole), and a pocket's
            // layer: a zigzag of 150 moves, united in halves of halves.
            [
                (0.0, 0.0),
                (20.0, 0.0),
                (20.0, 16.0),
                (0.0, 16.0),
                (0.0, 0.0),
            ]
            .map(|(x, y)| DVec3::new(x, y, -2.0))
            .to_vec(),
            (0..151)
                .map(|k| {
                    let (row, up) = (k / 2, k % 2 == 1);
                    let x = row as f64 * 2.5 + if up { 1.25 } else { 0.0 };
                    DVec3::new(x, if up { 18.0 } else { 0.0 }, -2.0)
                })
                .collect(),
        ]
    }

    #[test]
    fn a_level_sweep_is_its_chords_sweeps_together() {
        let tool = tools()[0];
        let s = ToolSolid::new(&tool, 0.01);
        let ring = s.ring.clone().unwrap();
        let mut rng = SplitMix64::new(11);
        for path in level_paths() {
            let m = s.level_sweep(&path).expect("a flat end mill at one height");
            let (m, report) = m.validate("level").unwrap();
            assert!(!report.flipped && report.degenerate_dropped == 0);
            let b = m.bounds();
            assert!((b.min.z + 2.0).abs() < 1e-12 && (b.max.z - (tool.length - 2.0)).abs() < 1e-12);
            let hulls: Vec<Vec<[f64; 2]>> = path
                .windows(2)
                .map(|w| {
                    convex_hull(
                        ring.iter()
                            .flat_map(|q| {
                                [
                                    [q[0] + w[0].x, q[1] + w[0].y],
                                    [q[0] + w[1].x, q[1] + w[1].y],
                                ]
                            })
                            .collect(),
                    )
                })
                .collect();
            // The floor's triangles (normal -Z) cover exactly the union.
            let floor: Vec<[DVec3; 3]> = m
                .triangles
                .iter()
                .map(|t| t.map(|i| m.positions[i as usize]))
                .filter(|t| t.iter().all(|p| p.z == -2.0))
                .collect();
            let in_tri = |p: [f64; 2], t: &[DVec3; 3]| {
                let c =
                    |a: DVec3, b: DVec3| (b.x - a.x) * (p[1] - a.y) - (b.y - a.y) * (p[0] - a.x);
                let (x, y, z) = (c(t[0], t[1]), c(t[1], t[2]), c(t[2], t[0]));
                (x <= 0.0 && y <= 0.0 && z <= 0.0) || (x >= 0.0 && y >= 0.0 && z >= 0.0)
            };
            // Inside a hull, and how far from its outline.
            let hull_side = |p: [f64; 2], h: &[[f64; 2]]| -> (bool, f64) {
                let mut inside = true;
                let mut d = f64::INFINITY;
                for k in 0..h.len() {
                    let (a, b) = (h[k], h[(k + 1) % h.len()]);
                    let e = [b[0] - a[0], b[1] - a[1]];
                    let q = [p[0] - a[0], p[1] - a[1]];
                    inside &= e[0] * q[1] - e[1] * q[0] > 0.0;
                    let l2 = e[0] * e[0] + e[1] * e[1];
                    let t = ((q[0] * e[0] + q[1] * e[1]) / l2).clamp(0.0, 1.0);
                    d = d.min(((q[0] - t * e[0]).powi(2) + (q[1] - t * e[1]).powi(2)).sqrt());
                }
                (inside, d)
            };
            let (lo, hi) = (b.min - 1.0, b.max + 1.0);
            let mut inside_points = 0;
            for _ in 0..4000 {
                let p = [rng.range(lo.x, hi.x), rng.range(lo.y, hi.y)];
                let sides: Vec<(bool, f64)> = hulls.iter().map(|h| hull_side(p, h)).collect();
                if sides.iter().any(|s| s.1 < 1e-6) {
                    continue;
                }
                let want = sides.iter().any(|s| s.0);
                let got = floor.iter().any(|t| in_tri(p, t));
                assert_eq!(got, want, "{p:?} of {:?}", path[0]);
                inside_points += want as usize;
            }
            assert!(inside_points > 100, "{inside_points}");
        }
        // The full circle leaves its hole: its centre is outside.
        let ring_path = &level_paths()[2];
        let m = s.level_sweep(ring_path).unwrap();
        let hole = m
            .triangles
            .iter()
            .map(|t| t.map(|i| m.positions[i as usize]))
            .filter(|t| t.iter().all(|p| p.z == -2.0))
            .any(|t| {
                let c = |a: DVec3, b: DVec3| (b.x - a.x) * (0.0 - a.y) - (b.y - a.y) * (0.0 - a.x);
                c(t[0], t[1]) >= 0.0 && c(t[1], t[2]) >= 0.0 && c(t[2], t[0]) >= 0.0
                    || c(t[0], t[1]) <= 0.0 && c(t[1], t[2]) <= 0.0 && c(t[2], t[0]) <= 0.0
            });
        assert!(!hole, "the circle's centre is cut");
    }

    #[test]
    fn level_sweeps_are_for_flat_end_mills_at_one_height() {
        let path = &level_paths()[0];
        for tool in tools() {
            let s = ToolSolid::new(&tool, 0.01);
            assert_eq!(
                s.level_sweep(path).is_some(),
                tool.shape == Shape::Flat,
                "{tool:?}"
            );
            assert_eq!(s.is_flat(), tool.shape == Shape::Flat);
        }
        let s = ToolSolid::new(&tools()[0], 0.01);
        let mut ramp = path.clone();
        ramp.last_mut().unwrap().z -= 0.1;
        assert!(s.level_sweep(&ramp).is_none());
        assert!(s.level_sweep(&path[..1]).is_none());
        assert!(s.level_sweep(&[path[0], path[0]]).is_none());
    }

    #[test]
    fn a_straight_flat_end_mill_sweep_is_a_stadium_prism() {
        // Along X: a box of 2r × 10 between two half cylinders, height 20.
        let tool = tools()[0];
        let s = ToolSolid::new(&tool, 1e-4);
        let m = s.sweep(DVec3::ZERO, DVec3::new(10.0, 0.0, 0.0));
        let want = 20.0 * (std::f64::consts::PI * 9.0 + 60.0);
        let got = m.signed_volume();
        assert!((got - want).abs() / want < 1e-4, "{got} against {want}");
    }
}
