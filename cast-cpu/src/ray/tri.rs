//! The ray–triangle test shared by every CPU caster.

use grid::flat::TriRecord;
use grid::{Real, V3};

/// A ray in precision `S`: origin, unit direction and its reciprocal.
#[derive(Clone, Copy, Debug)]
pub struct Ray<S: Real> {
    /// Origin.
    pub o: V3<S>,
    /// Unit direction.
    pub d: V3<S>,
    /// Component-wise `1/d` (±inf for zero components).
    pub inv_d: V3<S>,
}

impl<S: Real> Ray<S> {
    /// A ray from f64 origin and direction, rounded to `S`.
    pub fn new(o: grid::glam::DVec3, d: grid::glam::DVec3) -> Self {
        let d = V3::<S>::from_dvec3(d);
        Self {
            o: V3::from_dvec3(o),
            d,
            inv_d: V3::new(S::ONE / d.x, S::ONE / d.y, S::ONE / d.z),
        }
    }
}

/// A ray–triangle intersection.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct TriHit<S> {
    /// Ray parameter.
    pub t: S,
    /// Barycentric weight of `v1`.
    pub u: S,
    /// Barycentric weight of `v2`.
    pub v: S,
}

/// Möller–Trumbore (1997), edges inclusive, both facings; `None` when the
/// ray is parallel to the plane or misses. `t` may be negative.
#[inline(always)]
pub fn moller_trumbore<S: Real>(ray: &Ray<S>, tri: &TriRecord<S>) -> Option<TriHit<S>> {
    let v0 = V3::from_array(tri.v0);
    let e1 = V3::from_array(tri.v1) - v0;
    let e2 = V3::from_array(tri.v2) - v0;
    let p = ray.d.cross(e2);
    let det = e1.dot(p);
    if det == S::ZERO {
        return None;
    }
    let inv = S::ONE / det;
    let s = ray.o - v0;
    let u = s.dot(p) * inv;
    if u < S::ZERO || u > S::ONE {
        return None;
    }
    let q = s.cross(e1);
    let v = ray.d.dot(q) * inv;
    if v < S::ZERO || u + v > S::ONE {
        return None;
    }
    Some(TriHit {
        t: e2.dot(q) * inv,
        u,
        v,
    })
}

/// [`moller_trumbore`] (the same answer, bit for bit) that also tells
/// whether the ray passes within rounding of one of the triangle's edges:
/// a barycentric coordinate (scaled by the determinant) no larger than
/// its error bound while the other two are not beyond theirs on the
/// outside. There the answer may differ from the exact one, and two
/// triangles sharing the edge may both take the crossing or both miss it
/// (Möller–Trumbore is not watertight); the adaptive precision recasts
/// such rays. Bounds: `γ(16)` times the sums of absolute products that
/// make each coordinate (`s·(d×e2)`, `d·(s×e1)`, and the determinant for
/// the third), generous for the few operations involved.
#[inline(always)]
pub fn moller_trumbore_edges<S: Real>(
    ray: &Ray<S>,
    tri: &TriRecord<S>,
    near_edge: &mut bool,
) -> Option<TriHit<S>> {
    let v0 = V3::from_array(tri.v0);
    let e1 = V3::from_array(tri.v1) - v0;
    let e2 = V3::from_array(tri.v2) - v0;
    let p = ray.d.cross(e2);
    let det = e1.dot(p);
    let s = ray.o - v0;
    let q = s.cross(e1);
    let su = s.dot(p);
    let sv = ray.d.dot(q);
    let abs_cross = |a: V3<S>, b: V3<S>| {
        let (a, b) = (a.abs(), b.abs());
        V3::new(
            a.y * b.z + a.z * b.y,
            a.z * b.x + a.x * b.z,
            a.x * b.y + a.y * b.x,
        )
    };
    let g = S::gamma_bound(16);
    let pa = abs_cross(ray.d, e2);
    let bu = g * s.abs().dot(pa);
    let bv = g * ray.d.abs().dot(abs_cross(s, e1));
    let bw = bu + bv + g * e1.abs().dot(pa);
    let sign = if det < S::ZERO { -S::ONE } else { S::ONE };
    let (u, v, w) = (su * sign, sv * sign, (det - su - sv) * sign);
    let on = |x: S, b: S| x.abs() <= b;
    let inside = |x: S, b: S| x >= -b;
    if (on(u, bu) && inside(v, bv) && inside(w, bw))
        || (on(v, bv) && inside(u, bu) && inside(w, bw))
        || (on(w, bw) && inside(u, bu) && inside(v, bv))
    {
        *near_edge = true;
    }
    if det == S::ZERO {
        return None;
    }
    let inv = S::ONE / det;
    let u = su * inv;
    if u < S::ZERO || u > S::ONE {
        return None;
    }
    let v = sv * inv;
    if v < S::ZERO || u + v > S::ONE {
        return None;
    }
    Some(TriHit {
        t: e2.dot(q) * inv,
        u,
        v,
    })
}

/// A ray prepared for the watertight test (Woop, Benthin, Wald 2013): the
/// axis permutation and shear that map the direction onto +z, stored as
/// three row vectors so that a vertex is transformed by dot products
/// without indexing: `x' = p·mx = p[kx] − sx·p[kz]` exactly (the other
/// terms are products with 0 and 1, which round nothing), likewise `y'`,
/// and `z' = p·mz = sz·p[kz]`.
#[derive(Clone, Copy, Debug)]
pub struct WatertightRay<S: Real> {
    /// Origin.
    pub o: V3<S>,
    mx: V3<S>,
    my: V3<S>,
    mz: V3<S>,
}

impl<S: Real> WatertightRay<S> {
    /// Prepares origin `o` and direction `d` (any length, not zero).
    #[inline(always)]
    pub fn new(o: V3<S>, d: V3<S>) -> Self {
        let a = d.abs();
        let z = S::ZERO;
        let one = S::ONE;
        // Rows for each choice of the main axis kz, with kx, ky following
        // cyclically (swapped when d[kz] < 0 to keep the winding).
        let (dx, dy, dz) = if a.x >= a.y && a.x >= a.z {
            (d.y, d.z, d.x)
        } else if a.y >= a.z {
            (d.z, d.x, d.y)
        } else {
            (d.x, d.y, d.z)
        };
        let inv = one / dz;
        let (sx, sy) = (dx * inv, dy * inv);
        // Unit rows in the permuted frame, then mapped back to x, y, z.
        let (mx, my, mz) = if a.x >= a.y && a.x >= a.z {
            (
                V3::new(-sx, one, z),
                V3::new(-sy, z, one),
                V3::new(inv, z, z),
            )
        } else if a.y >= a.z {
            (
                V3::new(z, -sx, one),
                V3::new(one, -sy, z),
                V3::new(z, inv, z),
            )
        } else {
            (
                V3::new(one, z, -sx),
                V3::new(z, one, -sy),
                V3::new(z, z, inv),
            )
        };
        if dz < z {
            Self {
                o,
                mx: my,
                my: mx,
                mz,
            }
        } else {
            Self { o, mx, my, mz }
        }
    }

    /// Like [`WatertightRay::new`] with the main axis `kz` given instead of
    /// chosen (`d[kz]` must not be zero): the packet caster shears all its
    /// rays along the packet's axis. Any non-zero axis keeps the test
    /// watertight; the largest is merely the most precise.
    pub fn with_axis(o: V3<S>, d: V3<S>, kz: usize) -> Self {
        let dz = d.get(kz);
        let [kx, ky, _] = shear_axes(kz, dz < S::ZERO);
        let inv = S::ONE / dz;
        let row = |k: usize, shear: S| {
            let mut v = [S::ZERO; 3];
            v[k] = S::ONE;
            v[kz] = -shear;
            V3::from_array(v)
        };
        let mut mz = [S::ZERO; 3];
        mz[kz] = inv;
        Self {
            o,
            mx: row(kx, d.get(kx) * inv),
            my: row(ky, d.get(ky) * inv),
            mz: V3::from_array(mz),
        }
    }
}

/// The axis permutation `[kx, ky, kz]` of a shear along main axis `kz`
/// ([`WatertightRay::with_axis`]): kx and ky follow kz cyclically, swapped
/// for a ray moving down the axis (`negative`) to keep the winding.
pub fn shear_axes(kz: usize, negative: bool) -> [usize; 3] {
    let (kx, ky) = ((kz + 1) % 3, (kz + 2) % 3);
    if negative {
        [ky, kx, kz]
    } else {
        [kx, ky, kz]
    }
}

/// A watertight hit: ray parameter, barycentrics and facing.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct FacingHit<S> {
    /// Ray parameter (in units of the direction the ray was built with).
    pub t: S,
    /// Barycentric weight of `v1`.
    pub u: S,
    /// Barycentric weight of `v2`.
    pub v: S,
    /// Whether the ray meets the triangle's front (its geometric normal
    /// `(v1−v0)×(v2−v0)` points against the ray).
    pub front: bool,
}

/// Of an edge and its reverse, exactly one owns the points on it (the
/// rasteriser's top-left rule in the sheared plane).
#[inline(always)]
fn owns<S: Real>(ax: S, ay: S, bx: S, by: S) -> bool {
    let (dx, dy) = (bx - ax, by - ay);
    dy < S::ZERO || (dy == S::ZERO && dx > S::ZERO)
}

/// The watertight ray–triangle test (Woop, Benthin, Wald 2013, JCGT 2(1)),
/// with a tie rule: a ray through an edge or vertex shared by triangles that
/// face the same way hits exactly one of them. The two triangles of a shared
/// edge compute its edge function from the same sheared vertex coordinates,
/// so their values are exact negations; a zero value is owned by one edge
/// direction only. `t` may be negative.
#[inline(always)]
pub fn watertight<S: Real>(ray: &WatertightRay<S>, tri: &TriRecord<S>) -> Option<FacingHit<S>> {
    let a = V3::from_array(tri.v0) - ray.o;
    let b = V3::from_array(tri.v1) - ray.o;
    let c = V3::from_array(tri.v2) - ray.o;
    let (ax, ay) = (a.dot(ray.mx), a.dot(ray.my));
    let (bx, by) = (b.dot(ray.mx), b.dot(ray.my));
    let (cx, cy) = (c.dot(ray.mx), c.dot(ray.my));
    let u = cx * by - cy * bx;
    let v = ax * cy - ay * cx;
    let w = bx * ay - by * ax;
    if (u < S::ZERO || v < S::ZERO || w < S::ZERO) && (u > S::ZERO || v > S::ZERO || w > S::ZERO) {
        return None;
    }
    let det = u + v + w;
    if det == S::ZERO {
        return None;
    }
    let front = det > S::ZERO;
    // Zero edge functions: the point is on an edge; keep it only where the
    // edge, taken in the counter-clockwise order of the visible side, owns
    // it.
    let on_edge = |e: S, px: S, py: S, qx: S, qy: S| {
        e == S::ZERO
            && !(if front {
                owns(px, py, qx, qy)
            } else {
                owns(qx, qy, px, py)
            })
    };
    if on_edge(u, bx, by, cx, cy) || on_edge(v, cx, cy, ax, ay) || on_edge(w, ax, ay, bx, by) {
        return None;
    }
    let (az, bz, cz) = (a.dot(ray.mz), b.dot(ray.mz), c.dot(ray.mz));
    let t = u * az + v * bz + w * cz;
    let inv = S::ONE / det;
    Some(FacingHit {
        t: t * inv,
        u: v * inv,
        v: w * inv,
        front,
    })
}

/// A bound on the error of [`watertight`]'s `t` for `tri` (the ray's
/// parameter of its crossing of the triangle's plane, as computed against
/// the exact value for the same rounded inputs), or `None` where the
/// determinant's error bound reaches the determinant (the crossing may lie
/// anywhere). Forward error analysis of the test's steps, first order,
/// each rounding `γ(n)` (Higham): the projected coordinates carry
/// `γ(4)·‖v − o‖₁` (x, y: a subtraction and a dot product with the ray's
/// shear, whose components are at most 1) and `γ(2)·|z|` (z); an edge
/// function `e = p·q − r·s` then `γ(2)(|pq| + |rs|)` plus the propagated
/// `(|p| + |q| + |r| + |s|)·δ`; the determinant (their sum) and `t`'s
/// numerator `Σ e·z` follow, and the division. It grows as the
/// determinant shrinks: a sliver seen along its long side (a 1e-4 end cap
/// of the stress suite's "thin" wedge: `t` off by 2e-4 in f32) gets a wide
/// bound where a well-shaped triangle's is a few roundings.
pub fn watertight_t_bound<S: Real>(ray: &WatertightRay<S>, tri: &TriRecord<S>) -> Option<S> {
    let g = S::gamma_bound;
    let a = V3::from_array(tri.v0) - ray.o;
    let b = V3::from_array(tri.v1) - ray.o;
    let c = V3::from_array(tri.v2) - ray.o;
    let (ax, ay, az) = (a.dot(ray.mx), a.dot(ray.my), a.dot(ray.mz));
    let (bx, by, bz) = (b.dot(ray.mx), b.dot(ray.my), b.dot(ray.mz));
    let (cx, cy, cz) = (c.dot(ray.mx), c.dot(ray.my), c.dot(ray.mz));
    let l1 = |p: V3<S>| p.x.abs() + p.y.abs() + p.z.abs();
    let d_xy = g(5) * l1(a).max(l1(b)).max(l1(c));
    let zmax = az.abs().max(bz.abs()).max(cz.abs());
    let d_z = g(3) * zmax;
    // Each edge function's error: rounding of its two products and their
    // difference, and its four coordinates' errors.
    let edge = |p: S, q: S, r: S, s: S| {
        g(3) * ((p * q).abs() + (r * s).abs()) + (p.abs() + q.abs() + r.abs() + s.abs()) * d_xy
    };
    let u = cx * by - cy * bx;
    let v = ax * cy - ay * cx;
    let w = bx * ay - by * ax;
    let (eu, ev, ew) = (
        edge(cx, by, cy, bx),
        edge(ax, cy, ay, cx),
        edge(bx, ay, by, ax),
    );
    let det = u + v + w;
    let sum = u.abs() + v.abs() + w.abs();
    let e_det = g(3) * sum + eu + ev + ew;
    if e_det >= det.abs() {
        return None;
    }
    let num = u * az + v * bz + w * cz;
    let e_num = g(4) * (u.abs() * az.abs() + v.abs() * bz.abs() + w.abs() * cz.abs())
        + (eu + ev + ew) * zmax
        + sum * d_z;
    let t = (num / det).abs();
    Some((e_num + t * e_det) / (det.abs() - e_det) * (S::ONE + g(3)) + g(3) * t)
}

#[cfg(test)]
mod tests {
    use super::*;
    use grid::rng::SplitMix64;

    /// The bound holds: f32's `t` lies within it of f64's for the same
    /// f32 inputs, for random triangles and slivers; it is a few
    /// roundings for well-shaped triangles and wide for slivers seen
    /// along their long side.
    #[test]
    fn watertight_t_bound_holds_and_follows_the_shape() {
        let mut r = SplitMix64::new(17);
        let (mut checked, mut slivers_wide, mut shaped, mut shaped_tight) = (0, 0, 0, 0);
        for k in 0..20_000 {
            let mut p = || [r.range(-1.0, 1.0), r.range(-1.0, 1.0), r.range(-1.0, 1.0)];
            let (v0, mut v1, v2) = (p(), p(), p());
            let sliver = k % 2 == 1;
            if sliver {
                // v1 within 1e-4 of the segment v0–v2.
                let a = r.range(0.1, 0.9);
                for i in 0..3 {
                    v1[i] = v0[i] + (v2[i] - v0[i]) * a + r.range(-1e-4, 1e-4);
                }
            }
            let f = |v: [f64; 3]| v.map(|x| x as f32 as f64);
            let (v0, v1, v2) = (f(v0), f(v1), f(v2));
            let o = f([r.range(-3.0, 3.0), r.range(-3.0, 3.0), r.range(-3.0, 3.0)]);
            let (bu, bv) = (r.range(0.0, 0.5), r.range(0.0, 0.5));
            let at: [f64; 3] =
                std::array::from_fn(|i| v0[i] + (v1[i] - v0[i]) * bu + (v2[i] - v0[i]) * bv);
            let d = f(std::array::from_fn(|i| at[i] - o[i]));
            let t32 = TriRecord::<f32>::bare(
                v0.map(|x| x as f32),
                v1.map(|x| x as f32),
                v2.map(|x| x as f32),
            );
            let t64 = TriRecord::<f64>::bare(v0, v1, v2);
            let ray32 = WatertightRay::new(
                V3::<f32>::from_array(o.map(|x| x as f32)),
                V3::from_array(d.map(|x| x as f32)),
            );
            let ray64 = WatertightRay::new(V3::<f64>::from_array(o), V3::from_array(d));
            let (Some(h32), Some(h64)) = (watertight(&ray32, &t32), watertight(&ray64, &t64))
            else {
                continue;
            };
            let Some(b) = watertight_t_bound(&ray32, &t32) else {
                continue;
            };
            checked += 1;
            let err = (f64::from(h32.t) - h64.t).abs();
            assert!(err <= f64::from(b), "k {k}: error {err} over the bound {b}");
            if sliver && f64::from(b) > 1e3 * f64::from(f32::EPSILON) {
                slivers_wide += 1;
            }
            if !sliver {
                shaped += 1;
                if f64::from(b) < 1e4 * f64::from(f32::EPSILON) * (1.0 + h64.t.abs()) {
                    shaped_tight += 1;
                }
            }
        }
        assert!(checked > 5000, "{checked}");
        assert!(slivers_wide > 100, "{slivers_wide}");
        // Random triangles, most of them tight (some are slivers or seen
        // edge-on by chance).
        assert!(shaped_tight * 10 > shaped * 8, "{shaped_tight} of {shaped}");
    }

    fn rec(v: [[f64; 3]; 3]) -> TriRecord<f64> {
        TriRecord::bare(v[0], v[1], v[2])
    }

    /// `moller_trumbore_edges` answers as `moller_trumbore`, bit for bit;
    /// it flags rays aimed at points of an edge (hit or missed) and leaves
    /// rays well inside or well outside unflagged.
    #[test]
    fn moller_trumbore_edges_answers_alike_and_flags_edge_rays() {
        let mut r = SplitMix64::new(11);
        let (mut flagged_edge, mut edge_rays, mut flagged_inner) = (0, 0, 0);
        for k in 0..20_000 {
            let mut p = || [r.range(-1.0, 1.0), r.range(-1.0, 1.0), r.range(-1.0, 1.0)];
            let t = rec([p(), p(), p()]);
            let o =
                grid::glam::DVec3::new(r.range(-3.0, 3.0), r.range(-3.0, 3.0), r.range(-3.0, 3.0));
            let (v0, v1, v2) = (
                grid::glam::DVec3::from(t.v0),
                grid::glam::DVec3::from(t.v1),
                grid::glam::DVec3::from(t.v2),
            );
            // Every other ray at a point of edge v1–v2 (u + v = 1), the
            // others at the centroid.
            let on_edge = k % 2 == 0;
            let at = if on_edge {
                let a = r.range(0.05, 0.95);
                v1 * a + v2 * (1.0 - a)
            } else {
                (v0 + v1 + v2) / 3.0
            };
            let d = (at - o).normalize();
            for f32 in [false, true] {
                let mut near = false;
                let (plain, flagged) = if f32 {
                    let t32 = TriRecord::<f32>::bare(
                        t.v0.map(|x| x as f32),
                        t.v1.map(|x| x as f32),
                        t.v2.map(|x| x as f32),
                    );
                    let ray = Ray::<f32>::new(o, d);
                    let a = moller_trumbore(&ray, &t32).map(|h| (h.t as f64, h.u as f64));
                    (
                        a,
                        moller_trumbore_edges(&ray, &t32, &mut near)
                            .map(|h| (h.t as f64, h.u as f64)),
                    )
                } else {
                    let ray = Ray::<f64>::new(o, d);
                    let a = moller_trumbore(&ray, &t).map(|h| (h.t, h.u));
                    (
                        a,
                        moller_trumbore_edges(&ray, &t, &mut near).map(|h| (h.t, h.u)),
                    )
                };
                assert_eq!(plain, flagged, "ray {k}");
                // Triangles seen edge-on are flagged from everywhere: only
                // the others count.
                let n = (v1 - v0).cross(v2 - v0).normalize();
                if n.dot(d).abs() > 0.1 {
                    if on_edge {
                        edge_rays += 1;
                        flagged_edge += usize::from(near);
                    } else {
                        flagged_inner += usize::from(near);
                    }
                }
            }
        }
        assert_eq!(
            flagged_edge, edge_rays,
            "every ray at an edge point flagged"
        );
        assert!(
            flagged_inner * 100 < edge_rays,
            "{flagged_inner} centroid rays flagged"
        );
    }

    #[test]
    fn watertight_agrees_with_moller_trumbore_and_facing_is_geometric() {
        let mut r = SplitMix64::new(3);
        let mut hits = 0;
        for _ in 0..20_000 {
            let mut p = || [r.range(-1.0, 1.0), r.range(-1.0, 1.0), r.range(-1.0, 1.0)];
            let t = rec([p(), p(), p()]);
            let o =
                grid::glam::DVec3::new(r.range(-3.0, 3.0), r.range(-3.0, 3.0), r.range(-3.0, 3.0));
            // Aim near a random point of the triangle's plane region.
            let (bu, bv) = (r.range(-0.2, 1.0), r.range(-0.2, 1.0));
            let at = grid::glam::DVec3::from(t.v0)
                + (grid::glam::DVec3::from(t.v1) - grid::glam::DVec3::from(t.v0)) * bu
                + (grid::glam::DVec3::from(t.v2) - grid::glam::DVec3::from(t.v0)) * bv;
            let d = (at - o).normalize();
            let mt = moller_trumbore(&Ray::<f64>::new(o, d), &t);
            let wt = watertight(
                &WatertightRay::new(V3::from_dvec3(o), V3::from_dvec3(d)),
                &t,
            );
            assert_eq!(mt.is_some(), wt.is_some());
            if let (Some(m), Some(w)) = (mt, wt) {
                hits += 1;
                assert!((m.t - w.t).abs() < 1e-9 * (1.0 + m.t.abs()));
                assert!((m.u - w.u).abs() < 1e-9 && (m.v - w.v).abs() < 1e-9);
                let n = (grid::glam::DVec3::from(t.v1) - grid::glam::DVec3::from(t.v0))
                    .cross(grid::glam::DVec3::from(t.v2) - grid::glam::DVec3::from(t.v0));
                assert_eq!(w.front, n.dot(d) < 0.0);
            }
        }
        assert!(hits > 5000, "{hits}");
    }

    #[test]
    fn ray_through_a_shared_edge_or_vertex_hits_exactly_one_triangle() {
        // A fan of 6 triangles around the origin in the z = 0 plane, the
        // quad split along its diagonal, seen along ±z and along tilted
        // directions through the shared vertex and edges.
        let ring: Vec<[f64; 3]> = (0..6)
            .map(|k| {
                let a = std::f64::consts::TAU * k as f64 / 6.0;
                [a.cos(), a.sin(), 0.0]
            })
            .collect();
        let fan: Vec<_> = (0..6)
            .map(|k| rec([[0.0; 3], ring[k], ring[(k + 1) % 6]]))
            .collect();
        let quad = [
            rec([[0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [1.0, 1.0, 0.0]]),
            rec([[0.0, 0.0, 0.0], [1.0, 1.0, 0.0], [0.0, 1.0, 0.0]]),
        ];
        for dz in [-1.0, 1.0] {
            for (tris, targets) in [
                (
                    &fan[..],
                    vec![[0.0, 0.0], [ring[1][0] * 0.5, ring[1][1] * 0.5]],
                ),
                (&quad[..], vec![[0.5, 0.5], [0.25, 0.25], [0.0, 0.0]]),
            ] {
                for target in targets {
                    for tilt in [[0.0, 0.0], [0.3, -0.2], [-0.4, 0.1]] {
                        let d = V3::new(tilt[0], tilt[1], dz);
                        let o = V3::new(target[0], target[1], 0.0) - d * 2.0;
                        let ray = WatertightRay::new(o, d);
                        let n = tris
                            .iter()
                            .filter(|t| watertight(&ray, t).is_some())
                            .count();
                        let inside_hull = target != [0.0, 0.0] || tris.len() == 6;
                        assert_eq!(
                            n,
                            usize::from(inside_hull),
                            "target {target:?} tilt {tilt:?} dz {dz}"
                        );
                    }
                }
            }
        }
    }
}

/// Which ray–triangle test the counting casters use.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default)]
pub enum TriTest {
    /// [`watertight`] with the tie rule (the default).
    #[default]
    Watertight,
    /// [`moller_trumbore`], edges inclusive, facing from the determinant's
    /// sign: faster, but a ray through a shared edge may cross both
    /// triangles or neither.
    MollerTrumbore,
}

impl std::str::FromStr for TriTest {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        match s {
            "watertight" => Ok(TriTest::Watertight),
            "moller-trumbore" => Ok(TriTest::MollerTrumbore),
            _ => Err(format!(
                "unknown triangle test `{s}` (watertight, moller-trumbore)"
            )),
        }
    }
}

/// A ray prepared for either test.
#[derive(Clone, Copy, Debug)]
pub struct TestRay<S: Real> {
    /// The watertight form.
    pub w: WatertightRay<S>,
    /// Origin and direction for Möller–Trumbore.
    pub r: Ray<S>,
}

impl<S: Real> TestRay<S> {
    /// Prepares origin `o` and direction `d` (any length, not zero).
    #[inline(always)]
    pub fn new(o: V3<S>, d: V3<S>) -> Self {
        Self {
            w: WatertightRay::new(o, d),
            r: Ray {
                o,
                d,
                inv_d: V3::new(S::ONE / d.x, S::ONE / d.y, S::ONE / d.z),
            },
        }
    }

    /// Prepares `ray` (its reciprocal direction reused).
    #[inline(always)]
    pub fn from_ray(ray: &Ray<S>) -> Self {
        Self {
            w: WatertightRay::new(ray.o, ray.d),
            r: *ray,
        }
    }
}

/// The chosen test, with facing.
#[inline(always)]
pub fn intersect<S: Real>(
    test: TriTest,
    ray: &TestRay<S>,
    tri: &TriRecord<S>,
) -> Option<FacingHit<S>> {
    intersect_flagged(test, ray, tri, &mut EdgeWatch::default())
}

/// Whether to watch for rays near a triangle edge, and whether one was
/// seen ([`intersect_flagged`]).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct EdgeWatch {
    /// The adaptive f32 pass: Möller–Trumbore tests check their edges,
    /// and `counting`'s secondary rays the order of their crossings.
    pub on: bool,
    /// A test found its ray within rounding of an edge, or a secondary
    /// ray could not confirm the order its answer rests on
    /// ([`watertight_t_bound`]).
    pub seen: bool,
}

/// [`intersect`]; with `edges.on`, Möller–Trumbore also sets `edges.seen`
/// when the ray passes within rounding of an edge
/// ([`moller_trumbore_edges`]; the watertight test needs no such flag:
/// shared edges are exact there).
#[inline(always)]
pub fn intersect_flagged<S: Real>(
    test: TriTest,
    ray: &TestRay<S>,
    tri: &TriRecord<S>,
    edges: &mut EdgeWatch,
) -> Option<FacingHit<S>> {
    match test {
        TriTest::Watertight => watertight(&ray.w, tri),
        TriTest::MollerTrumbore => {
            let h = if edges.on {
                moller_trumbore_edges(&ray.r, tri, &mut edges.seen)?
            } else {
                moller_trumbore(&ray.r, tri)?
            };
            // det = e1·(d×e2) = −d·((v1−v0)×(v2−v0)): positive on the front.
            let n = (V3::from_array(tri.v1) - V3::from_array(tri.v0))
                .cross(V3::from_array(tri.v2) - V3::from_array(tri.v0));
            Some(FacingHit {
                t: h.t,
                u: h.u,
                v: h.v,
                front: n.dot(ray.r.d) < S::ZERO,
            })
        }
    }
}
