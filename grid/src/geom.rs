//! Exact-as-possible f64 geometry used to build the grid: boxes, the
//! separating-axis triangle–box test and triangle clipping.

use glam::DVec3;

/// An axis-aligned box, `min <= max` component-wise when non-empty.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Aabb {
    /// Lower corner.
    pub min: DVec3,
    /// Upper corner.
    pub max: DVec3,
}

impl Aabb {
    /// The empty box (union identity).
    pub const EMPTY: Aabb = Aabb {
        min: DVec3::splat(f64::INFINITY),
        max: DVec3::splat(f64::NEG_INFINITY),
    };

    /// A box from two corners.
    pub fn new(min: DVec3, max: DVec3) -> Self {
        Self { min, max }
    }

    /// Bounding box of points.
    pub fn from_points<'a>(pts: impl IntoIterator<Item = &'a DVec3>) -> Self {
        pts.into_iter().fold(Self::EMPTY, |b, p| b.grow(*p))
    }

    /// The box grown to contain `p`.
    pub fn grow(self, p: DVec3) -> Self {
        Self::new(self.min.min(p), self.max.max(p))
    }

    /// Union of two boxes.
    pub fn union(self, o: Aabb) -> Self {
        Self::new(self.min.min(o.min), self.max.max(o.max))
    }

    /// Whether the box contains no point.
    pub fn is_empty(&self) -> bool {
        self.min.cmpgt(self.max).any()
    }

    /// Edge lengths.
    pub fn extent(&self) -> DVec3 {
        self.max - self.min
    }

    /// Centre point.
    pub fn center(&self) -> DVec3 {
        (self.min + self.max) * 0.5
    }

    /// Whether `p` lies in the closed box.
    pub fn contains(&self, p: DVec3) -> bool {
        p.cmpge(self.min).all() && p.cmple(self.max).all()
    }
}

/// γ(n) = nu/(1−nu) for f64 (u = unit roundoff), pbrt's bound on `n`
/// chained roundings.
pub fn gamma64(n: u32) -> f64 {
    let nu = n as f64 * f64::EPSILON * 0.5;
    nu / (1.0 - nu)
}

/// Separating-axis triangle–box overlap test (Akenine-Möller 2001) for
/// boxes of one size, with all per-triangle work done once: testing a cell is
/// ten dot products with its centre.
///
/// The test is **conservative**: every separating distance must exceed the
/// rounding error its arithmetic can make (`γ(6)·|a|₁·M` along axis `a`, `M`
/// bounding the coordinates involved), so a triangle that touches a cell —
/// even only along an edge or at a point — is never reported as missing it.
/// Any axis, even a rounded one, is a valid separating direction, so only the
/// dot products need the bound. A cell the triangle misses by less than that
/// bound may be reported too; that costs a reference, never a wrong pixel.
#[derive(Clone, Copy, Debug)]
pub struct TriBoxTester {
    bounds: Aabb,
    /// Box half size plus slack, for the three box axes.
    h: DVec3,
    /// Candidate axes: the triangle normal first, then the edge × box-axis
    /// directions that are not zero.
    axes: [DVec3; 10],
    /// Per axis: min and max projection of the vertices, and the box radius
    /// plus slack.
    lo: [f64; 10],
    hi: [f64; 10],
    r: [f64; 10],
    n_axes: usize,
}

impl TriBoxTester {
    /// Prepares the test of triangle `v` against boxes of half size `half`.
    pub fn new(v: [DVec3; 3], half: DVec3) -> Self {
        let bounds = Aabb::from_points(&v);
        let vmag = v[0].abs().max(v[1].abs()).max(v[2].abs()).max_element();
        // Coordinates of candidate cell centres are within a cell of the
        // triangle's box.
        let m = 2.0 * (vmag + 2.0 * half.max_element());
        let e = [v[1] - v[0], v[2] - v[1], v[0] - v[2]];
        let mut t = Self {
            bounds,
            h: half + DVec3::splat(gamma64(6) * m),
            axes: [DVec3::ZERO; 10],
            lo: [0.0; 10],
            hi: [0.0; 10],
            r: [0.0; 10],
            n_axes: 0,
        };
        let mut push = |a: DVec3| {
            if a == DVec3::ZERO {
                return;
            }
            let p = [a.dot(v[0]), a.dot(v[1]), a.dot(v[2])];
            let k = t.n_axes;
            t.axes[k] = a;
            t.lo[k] = p[0].min(p[1]).min(p[2]);
            t.hi[k] = p[0].max(p[1]).max(p[2]);
            let slack = gamma64(6) * a.abs().element_sum() * m;
            t.r[k] = half.dot(a.abs()) * (1.0 + gamma64(3)) + slack;
            t.n_axes += 1;
        };
        push(e[0].cross(e[1]));
        for e in e {
            push(DVec3::new(0.0, -e.z, e.y));
            push(DVec3::new(e.z, 0.0, -e.x));
            push(DVec3::new(-e.y, e.x, 0.0));
        }
        t
    }

    /// The triangle's bounding box.
    pub fn bounds(&self) -> Aabb {
        self.bounds
    }

    /// Whether the triangle overlaps the closed box `center ± half` (the
    /// half size given to [`TriBoxTester::new`]).
    #[inline]
    pub fn overlaps(&self, center: DVec3) -> bool {
        // 1. The three box axes: bounding boxes must overlap.
        if (self.bounds.min - center).cmpgt(self.h).any()
            || (self.bounds.max - center).cmplt(-self.h).any()
        {
            return false;
        }
        // 2. The plane and the nine edge × axis directions.
        for k in 0..self.n_axes {
            let s = self.axes[k].dot(center);
            if self.lo[k] - s > self.r[k] || s - self.hi[k] > self.r[k] {
                return false;
            }
        }
        true
    }

    /// The centres along one row of cells that may pass [`Self::overlaps`]:
    /// the row runs along `axis` through `row` (its `axis` component is
    /// ignored), `cell` is the cells' size along `axis`. Each axis's test is
    /// linear along the row, so the centres that pass form an interval;
    /// this is that interval's estimate, within a quarter cell of the
    /// computed one, or [`RowSpan::Unknown`] where an axis nearly parallel
    /// to the row makes the estimate coarser than that.
    pub fn row_span(&self, row: DVec3, axis: usize, cell: f64) -> RowSpan {
        // The box axes across the row: the same per-component arithmetic
        // as `overlaps`, so exactly its answer for every cell of the row.
        for j in 0..3 {
            if j != axis
                && (self.bounds.min[j] - row[j] > self.h[j]
                    || self.bounds.max[j] - row[j] < -self.h[j])
            {
                return RowSpan::Empty;
            }
        }
        let mut base = row;
        base[axis] = 0.0;
        let reach = (self.bounds.min[axis].abs().max(self.bounds.max[axis].abs()) + cell) * 2.0;
        let (mut t0, mut t1) = (
            self.bounds.min[axis] - self.h[axis],
            self.bounds.max[axis] + self.h[axis],
        );
        for k in 0..self.n_axes {
            let a = self.axes[k];
            // With `a[axis] == 0` the term along the row is an exact zero:
            // `s0` is bitwise the `s` of `overlaps` for every cell.
            let s0 = a.dot(base);
            let lo = self.lo[k] - self.r[k] - s0;
            let hi = self.hi[k] + self.r[k] - s0;
            let ak = a[axis];
            if ak == 0.0 {
                if lo > 0.0 || hi < 0.0 {
                    return RowSpan::Empty;
                }
                continue;
            }
            // A few roundings of the magnitudes involved, divided by `ak`.
            let mag =
                self.lo[k].abs() + self.hi[k].abs() + self.r[k] + s0.abs() + (ak * reach).abs();
            if gamma64(8) * mag > 0.25 * cell * ak.abs() {
                return RowSpan::Unknown;
            }
            let (a0, a1) = if ak > 0.0 {
                (lo / ak, hi / ak)
            } else {
                (hi / ak, lo / ak)
            };
            t0 = t0.max(a0);
            t1 = t1.min(a1);
        }
        if t0 > t1 + cell {
            RowSpan::Empty
        } else {
            RowSpan::Span(t0, t1)
        }
    }
}

/// What [`TriBoxTester::row_span`] knows of a row of cells.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum RowSpan {
    /// No cell of the row passes.
    Empty,
    /// The passing centres lie within a quarter cell of `[t0, t1]` (their
    /// coordinate along the row).
    Span(f64, f64),
    /// No estimate: test every cell.
    Unknown,
}

/// Most vertices a triangle clipped by a box can have (3 + one per plane).
pub const MAX_CLIP_VERTICES: usize = 9;

/// A clipped polygon on the stack: `pts[..len]`.
#[derive(Clone, Copy, Debug)]
pub struct ClipPolygon {
    /// Vertices (only the first `len` are meaningful).
    pub pts: [DVec3; MAX_CLIP_VERTICES + 1],
    /// Vertex count.
    pub len: usize,
}

impl ClipPolygon {
    /// The vertices.
    pub fn points(&self) -> &[DVec3] {
        &self.pts[..self.len]
    }
}

/// Clips a triangle to the closed box (Sutherland–Hodgman against the six
/// planes, without allocating; planes that every vertex satisfies are
/// skipped).
pub fn clip_triangle_to_box(tri: &[DVec3; 3], b: &Aabb) -> ClipPolygon {
    // Two buffers used alternately: no copies of whole polygons. The
    // planes in a fixed order (x, y, z; lower then upper side), each a step
    // of its own with the axis and side constant (direct coordinate access
    // instead of an index; the same arithmetic).
    let mut buf = [[DVec3::ZERO; MAX_CLIP_VERTICES + 1]; 2];
    buf[0][..3].copy_from_slice(tri);
    let mut at = (0, 3);
    clip_step::<0, true>(&mut buf, &mut at, b.min.x);
    clip_step::<0, false>(&mut buf, &mut at, b.max.x);
    clip_step::<1, true>(&mut buf, &mut at, b.min.y);
    clip_step::<1, false>(&mut buf, &mut at, b.max.y);
    clip_step::<2, true>(&mut buf, &mut at, b.min.z);
    clip_step::<2, false>(&mut buf, &mut at, b.max.z);
    ClipPolygon {
        pts: buf[at.0],
        len: at.1,
    }
}

/// [`clip_plane`] from the buffer `at.0` holding `at.1` vertices into the
/// other, which then holds the polygon (`at` updated); nothing when the
/// polygon is empty or every vertex is kept.
#[inline(always)]
fn clip_step<const AXIS: usize, const LO: bool>(
    buf: &mut [[DVec3; MAX_CLIP_VERTICES + 1]; 2],
    at: &mut (usize, usize),
    bound: f64,
) {
    let (src, n) = *at;
    if n == 0 {
        return;
    }
    let [s0, s1] = buf;
    let (from, to) = if src == 0 {
        (&s0[..n], s1)
    } else {
        (&s1[..n], s0)
    };
    if let Some(m) = clip_plane::<AXIS, LO>(from, to, bound) {
        *at = (1 - src, m);
    }
}

/// One Sutherland–Hodgman step of [`clip_triangle_to_box`]: `poly` against
/// the plane `p[AXIS] = bound` keeping the side `p[AXIS] >= bound` (`LO`)
/// or `<= bound`, into `out`; `None` (nothing written) when every vertex is
/// kept.
#[inline(always)]
fn clip_plane<const AXIS: usize, const LO: bool>(
    poly: &[DVec3],
    out: &mut [DVec3],
    bound: f64,
) -> Option<usize> {
    // inside(p) >= 0 means kept.
    let inside = |p: DVec3| {
        let c = match AXIS {
            0 => p.x,
            1 => p.y,
            _ => p.z,
        };
        if LO {
            c - bound
        } else {
            bound - c
        }
    };
    if poly.iter().all(|&p| inside(p) >= 0.0) {
        return None;
    }
    let n = poly.len();
    let mut m = 0;
    for i in 0..n {
        let a = poly[i];
        let c = poly[if i + 1 == n { 0 } else { i + 1 }];
        let (da, dc) = (inside(a), inside(c));
        if da >= 0.0 {
            out[m] = a;
            m += 1;
        }
        if (da >= 0.0) != (dc >= 0.0) {
            let t = da / (da - dc);
            let mut p = a + (c - a) * t;
            // Snap the clipped coordinate onto the plane exactly.
            match AXIS {
                0 => p.x = bound,
                1 => p.y = bound,
                _ => p.z = bound,
            }
            out[m] = p;
            m += 1;
        }
    }
    Some(m)
}

/// Area-weighted centroid of a planar convex polygon of at most
/// `MAX_CLIP_VERTICES + 1` vertices (a clipped triangle); the vertex average
/// where the polygon has no area (a segment or a point). `None` when it is
/// empty or larger.
pub fn polygon_centroid(poly: &[DVec3]) -> Option<DVec3> {
    if poly.is_empty() || poly.len() > MAX_CLIP_VERTICES + 1 {
        return None;
    }
    // Fan triangles' doubled area vectors are parallel (planar convex
    // polygon), so weighting by their projection on the total N avoids a
    // square root per triangle: w_i = c_i·N = |c_i|·|N|.
    let n = poly.len();
    // Each fan triangle's doubled area vector once (a clipped triangle has
    // at most MAX_CLIP_VERTICES vertices); summed in order from zero.
    let mut fans = [DVec3::ZERO; MAX_CLIP_VERTICES];
    let mut total = DVec3::ZERO;
    for i in 1..n.saturating_sub(1) {
        fans[i] = (poly[i] - poly[0]).cross(poly[i + 1] - poly[0]);
        total += fans[i];
    }
    let mut area = 0.0;
    let mut acc = DVec3::ZERO;
    for i in 1..n.saturating_sub(1) {
        let w = fans[i].dot(total);
        acc += (poly[0] + poly[i] + poly[i + 1]) * w;
        area += w;
    }
    if area > 0.0 && acc.is_finite() {
        Some(acc / (3.0 * area))
    } else {
        Some(poly.iter().copied().sum::<DVec3>() / n as f64)
    }
}

/// The reference point of a triangle in a cell: the centroid of the triangle
/// clipped to the cell box (thesis §4.7). It lies on the triangle, inside
/// the cell, and away from the triangle's edges wherever the clipped part has
/// area. Falls back to the triangle point nearest to the box centre when the
/// clip is empty (a triangle kept by the conservative overlap slack).
pub fn clipped_centroid(v: [DVec3; 3], cell: &Aabb) -> DVec3 {
    let tb = Aabb::from_points(&v);
    if cell.contains(tb.min) && cell.contains(tb.max) {
        return (v[0] + v[1] + v[2]) / 3.0;
    }
    let poly = clip_triangle_to_box(&v, cell);
    polygon_centroid(poly.points()).unwrap_or_else(|| closest_point_on_triangle(cell.center(), v))
}

/// The reference point of a triangle spanning a face of an axis-aligned
/// box structure, in `cell`: the centre of the face rectangle `face` (flat
/// along its axis) clipped to the cell, a min, a max and a mean per axis
/// instead of a polygon clip (most references of box scenes are box
/// faces). The point lies on the face, so on one of its triangles (or
/// their shared edge), each overlapping the cell and so among its
/// references: a target the cell's secondary rays reach as they reach a
/// clipped centroid. `None` where the clip is not a rectangle with area
/// (a face touching the cell only along an edge, or kept by the overlap
/// test's slack): the clipped centroid then.
pub fn face_point(face: &Aabb, cell: &Aabb) -> Option<DVec3> {
    let mut p = [0.0; 3];
    for k in 0..3 {
        let (f0, f1, c0, c1) = (face.min[k], face.max[k], cell.min[k], cell.max[k]);
        if f0 == f1 {
            if !(c0..=c1).contains(&f0) {
                return None;
            }
            p[k] = f0;
        } else {
            let (lo, hi) = (f0.max(c0), f1.min(c1));
            // (NaN compares as no area.)
            if lo.partial_cmp(&hi) != Some(std::cmp::Ordering::Less) {
                return None;
            }
            p[k] = lo + (hi - lo) * 0.5;
        }
    }
    Some(DVec3::from_array(p))
}

/// The reference point of triangle `v` in `cell`: [`face_point`] of its
/// box face where it has one (`face`) and that gives a point, else
/// [`clipped_centroid`].
pub fn reference_point(v: [DVec3; 3], face: Option<&Aabb>, cell: &Aabb) -> DVec3 {
    face.and_then(|f| face_point(f, cell))
        .unwrap_or_else(|| clipped_centroid(v, cell))
}

/// Closest point on triangle `v` to `p` (Ericson, Real-Time Collision
/// Detection §5.1.5).
pub fn closest_point_on_triangle(p: DVec3, v: [DVec3; 3]) -> DVec3 {
    let (a, b, c) = (v[0], v[1], v[2]);
    let ab = b - a;
    let ac = c - a;
    let ap = p - a;
    let d1 = ab.dot(ap);
    let d2 = ac.dot(ap);
    if d1 <= 0.0 && d2 <= 0.0 {
        return a;
    }
    let bp = p - b;
    let d3 = ab.dot(bp);
    let d4 = ac.dot(bp);
    if d3 >= 0.0 && d4 <= d3 {
        return b;
    }
    let vc = d1 * d4 - d3 * d2;
    if vc <= 0.0 && d1 >= 0.0 && d3 <= 0.0 {
        return a + ab * (d1 / (d1 - d3));
    }
    let cp = p - c;
    let d5 = ab.dot(cp);
    let d6 = ac.dot(cp);
    if d6 >= 0.0 && d5 <= d6 {
        return c;
    }
    let vb = d5 * d2 - d1 * d6;
    if vb <= 0.0 && d2 >= 0.0 && d6 <= 0.0 {
        return a + ac * (d2 / (d2 - d6));
    }
    let va = d3 * d6 - d5 * d4;
    if va <= 0.0 && (d4 - d3) >= 0.0 && (d5 - d6) >= 0.0 {
        return b + (c - b) * ((d4 - d3) / ((d4 - d3) + (d5 - d6)));
    }
    let denom = 1.0 / (va + vb + vc);
    a + ab * (vb * denom) + ac * (vc * denom)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Deterministic SplitMix64 for tests.
    fn rng(seed: u64) -> impl FnMut() -> f64 {
        let mut s = seed;
        move || {
            s = s.wrapping_add(0x9E37_79B9_7F4A_7C15);
            let mut z = s;
            z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
            z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
            ((z ^ (z >> 31)) >> 11) as f64 / (1u64 << 53) as f64
        }
    }

    #[test]
    fn sat_agrees_with_clipping_and_sampling_on_random_triangles() {
        let mut r = rng(7);
        let cell = Aabb::new(DVec3::ZERO, DVec3::ONE);
        let (c, h) = (cell.center(), cell.extent() * 0.5);
        let mut overlaps = 0;
        for case in 0..20_000 {
            let mut p = || DVec3::new(r() * 3.0 - 1.0, r() * 3.0 - 1.0, r() * 3.0 - 1.0);
            let mut v = [p(), p(), p()];
            if case % 4 == 0 {
                // Axis-aligned triangles exactly on a cell face plane.
                for q in &mut v {
                    q.z = 1.0;
                }
            }
            let t = TriBoxTester::new(v, h);
            let sat = t.overlaps(c);
            // Sampling: any sample point inside the box proves overlap.
            let mut sampled = false;
            for _ in 0..64 {
                let (mut a, mut b) = (r(), r());
                if a + b > 1.0 {
                    a = 1.0 - a;
                    b = 1.0 - b;
                }
                let q = v[0] + (v[1] - v[0]) * a + (v[2] - v[0]) * b;
                if cell.contains(q) {
                    sampled = true;
                    break;
                }
            }
            let clipped = clip_triangle_to_box(&v, &cell).len > 0;
            assert!(
                !sampled || sat,
                "case {case}: sample inside but SAT says no: {v:?}"
            );
            assert!(
                !clipped || sat,
                "case {case}: clip non-empty but SAT says no: {v:?}"
            );
            if sat {
                overlaps += 1;
                // A SAT hit far from the box would be a bug: the clip of the
                // slightly inflated box must be non-empty.
                let big = Aabb::new(cell.min - DVec3::splat(1e-9), cell.max + DVec3::splat(1e-9));
                assert!(
                    clip_triangle_to_box(&v, &big).len > 0,
                    "case {case}: false positive {v:?}"
                );
            }
        }
        assert!(overlaps > 1000 && overlaps < 19_000, "{overlaps}");
    }

    #[test]
    fn sat_counts_touching_edges_and_vertices() {
        let cell = Aabb::new(DVec3::ZERO, DVec3::ONE);
        let (c, h) = (cell.center(), cell.extent() * 0.5);
        // Triangle touching only the corner (1,1,1).
        let t = TriBoxTester::new(
            [
                DVec3::new(1.0, 1.0, 1.0),
                DVec3::new(2.0, 1.0, 1.0),
                DVec3::new(1.0, 2.0, 3.0),
            ],
            h,
        );
        assert!(t.overlaps(c));
        // Triangle touching along the edge x=1,y=0.
        let t = TriBoxTester::new(
            [
                DVec3::new(1.0, 0.0, -1.0),
                DVec3::new(1.0, 0.0, 2.0),
                DVec3::new(3.0, -1.0, 0.5),
            ],
            h,
        );
        assert!(t.overlaps(c));
        // Separated only by the triangle's plane: x+y+z = 3.2 misses the
        // unit box although the bounding boxes overlap.
        let t = TriBoxTester::new(
            [
                DVec3::new(3.2, 0.0, 0.0),
                DVec3::new(0.0, 3.2, 0.0),
                DVec3::new(0.0, 0.0, 3.2),
            ],
            h,
        );
        assert!(!t.overlaps(c));
        // x+y+z = 3 touches the corner (1,1,1).
        let t = TriBoxTester::new(
            [
                DVec3::new(3.0, 0.0, 0.0),
                DVec3::new(0.0, 3.0, 0.0),
                DVec3::new(0.0, 0.0, 3.0),
            ],
            h,
        );
        assert!(t.overlaps(c));
    }

    /// Box faces and cells at random, the faces' coordinates on a coarse
    /// lattice so that faces meet cell planes: a face point lies in the
    /// cell, on the face and inside one of the face's two triangles;
    /// `None` only where the face and the cell share no area.
    #[test]
    fn face_points_lie_on_the_face_in_the_cell() {
        let mut r = rng(23);
        let mut q = || (r() * 8.0).floor() / 4.0;
        let (mut some, mut none) = (0, 0);
        for _ in 0..4000 {
            let a = (q() * 2.0) as usize % 3;
            let (mut lo, mut hi) = (DVec3::ZERO, DVec3::ZERO);
            let (mut c0, mut c1) = (DVec3::ZERO, DVec3::ZERO);
            for k in 0..3 {
                let (x, y) = (q(), q());
                (lo[k], hi[k]) = (x.min(y), x.max(y) + 0.25);
                let (x, y) = (q(), q());
                (c0[k], c1[k]) = (x.min(y), x.max(y) + 0.25);
            }
            hi[a] = lo[a];
            let (face, cell) = (Aabb::new(lo, hi), Aabb::new(c0, c1));
            let shared = (0..3).all(|k| {
                if k == a {
                    c0[k] <= lo[k] && lo[k] <= c1[k]
                } else {
                    lo[k].max(c0[k]) < hi[k].min(c1[k])
                }
            });
            let Some(p) = face_point(&face, &cell) else {
                assert!(!shared, "{face:?} {cell:?}");
                none += 1;
                continue;
            };
            some += 1;
            assert!(shared);
            assert!(p.cmpge(cell.min).all() && p.cmple(cell.max).all());
            assert!(p.cmpge(face.min).all() && p.cmple(face.max).all());
            assert_eq!(p[a], lo[a]);
            // The face as two triangles over its diagonal: p in one.
            let (u, w) = ((a + 1) % 3, (a + 2) % 3);
            let s = (p[u] - lo[u]) / (hi[u] - lo[u]);
            let t = (p[w] - lo[w]) / (hi[w] - lo[w]);
            assert!((0.0..=1.0).contains(&s) && (0.0..=1.0).contains(&t));
            let b = reference_point([lo, lo, lo], Some(&face), &cell);
            assert_eq!(b, p);
        }
        assert!(some > 500 && none > 500, "{some} {none}");
    }

    #[test]
    fn clipped_centroid_is_inside_cell_and_on_triangle() {
        let mut r = rng(11);
        let cell = Aabb::new(DVec3::splat(0.0), DVec3::splat(1.0));
        for _ in 0..2000 {
            let mut p = || DVec3::new(r() * 3.0 - 1.0, r() * 3.0 - 1.0, r() * 3.0 - 1.0);
            let v = [p(), p(), p()];
            if clip_triangle_to_box(&v, &cell).len == 0 {
                continue;
            }
            let q = clipped_centroid(v, &cell);
            let tol = 1e-9;
            assert!(q.cmpge(cell.min - tol).all() && q.cmple(cell.max + tol).all());
            let n = (v[1] - v[0]).cross(v[2] - v[0]).normalize();
            assert!((q - v[0]).dot(n).abs() < 1e-9);
        }
    }
}
