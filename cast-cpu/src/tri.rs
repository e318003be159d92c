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
