//! The walk through the grid's cells: a ray's interval in a box
//! ([`box_span`]) and the Amanatides–Woo 3D DDA ([`Dda`]) with its jump
//! over empty bricks ([`Dda::next_occupied`]). Every grid caster walks
//! with it; the shaders' `dda_*` functions mirror it.

use crate::ray::tri::Ray;
use grid::flat::{FlatGrid, Occupancy};
use grid::{Real, V3};

/// The interval of `ray` in the closed box `[lo, hi]`, within `span`.
///
/// An axis the ray does not move along is inside the slab when the origin
/// is, boundary included: `(lo − o)·(1/0)` would be NaN for an origin on
/// the boundary (regression: the central column of an axis-aligned view
/// lay exactly on a cell boundary and missed both neighbours).
#[inline(always)]
pub(crate) fn box_span<S: Real>(
    ray: &Ray<S>,
    lo: V3<S>,
    hi: V3<S>,
    span: (S, S),
) -> Option<(S, S)> {
    box_span_axes(ray, lo, hi, span, [0, 1, 2])
}

/// [`box_span`] over the slabs of `axes` only: a span already clipped to
/// the other slabs (a packet's slice) gives the same interval as the box.
#[inline(always)]
pub(crate) fn box_span_axes<S: Real, const N: usize>(
    ray: &Ray<S>,
    lo: V3<S>,
    hi: V3<S>,
    span: (S, S),
    axes: [usize; N],
) -> Option<(S, S)> {
    let (mut t_in, mut t_out) = span;
    for k in axes {
        let (o, d) = (ray.o.get(k), ray.d.get(k));
        if d == S::ZERO {
            if o < lo.get(k) || o > hi.get(k) {
                return None;
            }
            continue;
        }
        let inv = ray.inv_d.get(k);
        let (a, b) = ((lo.get(k) - o) * inv, (hi.get(k) - o) * inv);
        t_in = t_in.max(a.min(b));
        t_out = t_out.min(a.max(b));
    }
    (t_in <= t_out).then_some((t_in, t_out))
}

/// Amanatides–Woo 3D DDA over the cells of a flattened grid: yields each
/// cell the ray passes, in order, with the ray interval inside it.
pub struct Dda<S: Real> {
    cell: [i64; 3],
    step: [i64; 3],
    t_max: V3<S>,
    /// Ray origin, reciprocal direction, grid origin and cell size: each
    /// boundary's parameter is computed from its index, never accumulated
    /// (the GPU walk does the same, and a walk started at an out-of-core
    /// part's boundary meets the whole walk's parameters).
    o: V3<S>,
    inv_d: V3<S>,
    lo: V3<S>,
    cs: V3<S>,
    dims: [i64; 3],
    t: S,
    t_end: S,
    done: bool,
}

impl<S: Real> Dda<S> {
    /// Starts a walk of `ray` over `[t_min, t_max]`; `None` when the ray
    /// misses the grid box inside that interval.
    #[inline(always)]
    pub fn new(flat: &FlatGrid<S>, ray: &Ray<S>, t_min: S, t_max: S) -> Option<Self> {
        let m = &flat.meta;
        let lo = V3::from_array(m.origin);
        let (t0, t1) = box_span(ray, lo, V3::from_array(m.max), (t_min, t_max))?;
        let p = ray.o + ray.d * t0;
        let cs = V3::from_array(m.cell_size);
        let inv_cs = V3::from_array(m.inv_cell_size);
        let dims = m.dims.map(|d| d as i64);
        let mut cell = [0i64; 3];
        let mut step = [0i64; 3];
        let mut t_next = V3::splat(S::INFINITY);
        for k in 0..3 {
            // The entry point is in the grid box (up to rounding), so `rel`
            // is ≥ −ε: truncation equals floor after the clamp, without
            // floor's libm call (no SSE4.1 in the x86-64 baseline).
            let rel = (p.get(k) - lo.get(k)) * inv_cs.get(k);
            cell[k] = rel.to_i64().clamp(0, dims[k] - 1);
            let d = ray.d.get(k);
            let (st, boundary) = if d > S::ZERO {
                (1, cell[k] + 1)
            } else if d < S::ZERO {
                (-1, cell[k])
            } else {
                (0, 0)
            };
            step[k] = st;
            if st != 0 {
                let bpos = lo.get(k) + S::from_f64(boundary as f64) * cs.get(k);
                let tn = (bpos - ray.o.get(k)) * ray.inv_d.get(k);
                set(&mut t_next, k, tn);
            }
        }
        Some(Self {
            cell,
            step,
            t_max: t_next,
            o: ray.o,
            inv_d: ray.inv_d,
            lo,
            cs,
            dims,
            t: t0,
            t_end: t1,
            done: false,
        })
    }

    /// The linear index of the current cell.
    fn index(&self) -> usize {
        (self.cell[0] + self.dims[0] * (self.cell[1] + self.dims[1] * self.cell[2])) as usize
    }

    /// The ray parameter of cell boundary `b` along axis `k` (boundary `b`
    /// is the plane below cell `b`).
    #[inline(always)]
    fn boundary_t(&self, k: usize, b: i64) -> S {
        let bpos = self.lo.get(k) + S::from_f64(b as f64) * self.cs.get(k);
        (bpos - self.o.get(k)) * self.inv_d.get(k)
    }

    /// [`Iterator::next`], passing over the bricks `occ` marks empty: the
    /// cells it yields are those the plain walk yields, minus cells of
    /// empty bricks, with the same intervals (the walk's state after a
    /// jump is the state stepping would reach, boundary for boundary).
    #[inline(always)]
    pub fn next_occupied(&mut self, occ: &Occupancy) -> Option<(usize, S, S)> {
        while !self.done && !occ.occupied(self.cell.map(|c| c as u32)) {
            self.leave_brick(occ.shift);
        }
        self.next()
    }

    /// Moves the walk to the first cell after the current brick, or ends it
    /// when the ray's interval ends first.
    fn leave_brick(&mut self, shift: u32) {
        // The brick's far boundary along each axis the ray moves along.
        let mut tb = V3::splat(S::INFINITY);
        let mut far = [0i64; 3];
        for k in 0..3 {
            let st = self.step[k];
            if st == 0 {
                continue;
            }
            let b = self.cell[k] >> shift;
            far[k] = if st > 0 {
                ((b + 1) << shift).min(self.dims[k])
            } else {
                b << shift
            };
            set(&mut tb, k, self.boundary_t(k, far[k]));
        }
        // The axis the walk leaves the brick by, with the walk's tie rule
        // (the lowest axis first).
        let a = if tb.x <= tb.y && tb.x <= tb.z {
            0
        } else if tb.y <= tb.z {
            1
        } else {
            2
        };
        let t_exit = tb.get(a);
        if t_exit >= self.t_end {
            self.done = true;
            return;
        }
        // The other axes take every boundary the walk takes before it
        // crosses `a`'s: those before `t_exit`, and at `t_exit` those of a
        // lower axis. None of them is the brick's far boundary (that one
        // is after `t_exit`, or at it on a higher axis), so the loops stay
        // in the brick: at most `2^shift − 1` steps.
        for k in 0..3 {
            let st = self.step[k];
            if k == a || st == 0 {
                continue;
            }
            while self.t_max.get(k) < t_exit || (self.t_max.get(k) == t_exit && k < a) {
                self.cell[k] += st;
                let nt = self.boundary_t(k, self.cell[k] + i64::from(st > 0));
                set(&mut self.t_max, k, nt);
            }
        }
        let st = self.step[a];
        let next = if st > 0 { far[a] } else { far[a] - 1 };
        self.cell[a] = next;
        if next < 0 || next >= self.dims[a] {
            self.done = true;
        }
        self.t = t_exit;
        let nt = self.boundary_t(a, next + i64::from(st > 0));
        set(&mut self.t_max, a, nt);
    }
}

fn set<S: Real>(v: &mut V3<S>, k: usize, x: S) {
    match k {
        0 => v.x = x,
        1 => v.y = x,
        _ => v.z = x,
    }
}

impl<S: Real> Iterator for Dda<S> {
    /// (cell index, t entering, t leaving).
    type Item = (usize, S, S);

    #[inline(always)]
    fn next(&mut self) -> Option<Self::Item> {
        if self.done {
            return None;
        }
        let k = if self.t_max.x <= self.t_max.y && self.t_max.x <= self.t_max.z {
            0
        } else if self.t_max.y <= self.t_max.z {
            1
        } else {
            2
        };
        let exit = self.t_max.get(k).min(self.t_end);
        let item = (self.index(), self.t, exit);
        if self.t_max.get(k) >= self.t_end {
            self.done = true;
        } else {
            self.cell[k] += self.step[k];
            if self.cell[k] < 0 || self.cell[k] >= self.dims[k] {
                self.done = true;
            }
            self.t = self.t_max.get(k);
            let nt = self.boundary_t(k, self.cell[k] + i64::from(self.step[k] > 0));
            set(&mut self.t_max, k, nt);
        }
        Some(item)
    }
}
