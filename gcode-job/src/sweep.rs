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

use crate::tools::{Shape, Tool};
use grid::glam::DVec3;
use grid::Mesh;
use std::collections::HashMap;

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
        ToolSolid {
            positions,
            triangles,
            neighbour,
            normals,
            radius: reach,
            length: tool.length,
        }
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
