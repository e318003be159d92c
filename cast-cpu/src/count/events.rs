//! A ray's crossings in a cell and what they leave of the counter (thesis
//! §2.3): crossings as events ordered by the tie rule (entries before
//! exits), the visible crossing, the near-tie bound the adaptive precision
//! reads, and the same-side test that skips a triangle cheaply.

use grid::flat::{FlatGrid, TriRecord, TRI_FLAG_STOCK};
use grid::{Hit, Real, V3};

/// One crossing of the ray with a triangle.
#[derive(Clone, Copy, Debug)]
pub(crate) struct Event<S> {
    pub(crate) t: S,
    pub(crate) exit: bool,
    pub(crate) tri: u32,
    pub(crate) u: S,
    pub(crate) v: S,
}

/// Whether a hit leaves the subtraction volume the triangle bounds. Meshes
/// face outward, so meeting a triangle's front enters its mesh; the stock is
/// inverted, so entering the stock exits its (inverted) volume.
#[inline(always)]
pub(crate) fn is_exit<S: Real>(front: bool, tri: &TriRecord<S>) -> bool {
    (tri.flags & TRI_FLAG_STOCK != 0) == front
}

/// Depth order with the tie rule: entries before exits. Cells hold a few
/// crossings: insertion sort up to 16, the library sort beyond.
pub(crate) fn sort_events<S: Real>(ev: &mut [Event<S>]) {
    let less = |a: &Event<S>, b: &Event<S>| a.t < b.t || (a.t == b.t && !a.exit && b.exit);
    if ev.len() <= 16 {
        for i in 1..ev.len() {
            let mut j = i;
            while j > 0 && less(&ev[j], &ev[j - 1]) {
                ev.swap(j, j - 1);
                j -= 1;
            }
        }
        return;
    }
    ev.sort_unstable_by(|a, b| {
        a.t.partial_cmp(&b.t)
            .unwrap_or(std::cmp::Ordering::Equal)
            .then(a.exit.cmp(&b.exit))
    });
}

/// A crossing of a whole-ray caster: `(t, exit, triangle, u, v)`.
pub(crate) type Crossing<S> = (S, bool, u32, S, S);

/// The visible crossing among every crossing of a ray (`t > 0`, any order,
/// possibly repeated when a triangle sits in several BVH leaves): sorted
/// with the tie rule, de-duplicated, counted from `eye_counter`, accepted
/// within `[t0, t1]`. Shared by the oracle, the per-ray reference and
/// `cpu-bvh`.
pub(crate) fn visible_crossing<S: Real>(
    events: &mut Vec<Crossing<S>>,
    eye_counter: i32,
    omag: S,
    (t0, t1): (S, S),
) -> Option<Crossing<S>> {
    events.sort_unstable_by(|a, b| {
        a.0.partial_cmp(&b.0)
            .unwrap_or(std::cmp::Ordering::Equal)
            .then(a.1.cmp(&b.1))
            .then(a.2.cmp(&b.2))
    });
    events.dedup_by_key(|e| (e.2, e.0.to_f64().to_bits()));
    let keys: Vec<(S, bool)> = events.iter().map(|e| (e.0, e.1)).collect();
    let mut counter = eye_counter;
    let k = resolve(&keys, &mut counter, omag, |t| t >= t0 && t <= t1)?;
    Some(events[k])
}

/// Applies depth-sorted crossings `(t, exit)` to `counter` and returns the
/// index of the exit that brings it to 0 (the visible surface), if any.
///
/// Ties and near-ties: crossings closer than the rounding bound
/// [`slack`]`(omag, t)` of the first of them form one group, and within a
/// group every entry is applied before any exit (docs/CONVENTIONS.md). Two
/// coplanar faces — a flush tunnel end and the stock face — compute their
/// distances with different roundings; without the grouping the order of
/// their crossings would be a coin toss and a skin could appear.
pub fn resolve<S: Real>(
    ev: &[(S, bool)],
    counter: &mut i32,
    omag: S,
    accept: impl Fn(S) -> bool,
) -> Option<usize> {
    let mut i = 0;
    while i < ev.len() {
        let end_t = ev[i].0 + slack(omag, ev[i].0);
        let mut j = i;
        while j < ev.len() && ev[j].0 <= end_t {
            j += 1;
        }
        *counter -= ev[i..j].iter().filter(|e| !e.1).count() as i32;
        for k in i..j {
            if ev[k].1 {
                *counter += 1;
                if *counter == 0 && accept(ev[k].0) {
                    return Some(k);
                }
            }
        }
        i = j;
    }
    None
}

/// The window below which two distinct crossings may be misordered by
/// precision `S`: four times the tie slack ([`slack`]), since the vertices
/// themselves were rounded to `S` (about one more rounding of their
/// magnitude), amplified up to four times by incidence angles to 75°.
#[inline(always)]
pub fn near_tie<S: Real>(omag: S, t: S) -> S {
    S::gamma_bound(64) * (omag + t.abs())
}

/// Whether an entry and an exit next to each other in a depth-sorted list
/// come closer than [`near_tie`] without lying on one plane: then a finer
/// precision may order them differently. Crossings of coplanar faces (a
/// flush tunnel end and the stock face) are exempt when they come within
/// 1/16 of the tie slack: the tie rule groups them in every precision, so a
/// recast would only repeat the answer. Equal distances alone do not make
/// faces coplanar (regression: a stock face and a volume's face 1.9e-6
/// apart, equal in a GPU's f32, left a wrong pixel of `menger:5`
/// unflagged).
///
/// Two entries or two exits next to each other are no near tie: their
/// order changes no counter at an exit (an entry and an exit misordered
/// have a change of kind between them, closer still), so the answer is
/// the same exit of the run, and its distance, the k-th smallest of the
/// run's, errs by no more than one crossing's. Only which of two faces
/// within rounding of each other it names may differ from a finer
/// precision's (regression: the consecutive ball sweeps of `finish15k`,
/// left within a micron of each other at their shared end, made 16 % of
/// its hit pixels uncertain, nearly all on two exits).
pub(crate) fn has_near_tie<S: Real>(flat: &FlatGrid<S>, ev: &[Event<S>], omag: S) -> bool {
    ev.windows(2).any(|w| {
        let dt = w[1].t - w[0].t;
        w[0].exit != w[1].exit
            && dt <= near_tie(omag, w[1].t)
            && (dt > slack(omag, w[1].t) * S::from_f64(1.0 / 16.0)
                || !coplanar(
                    &flat.triangles[w[0].tri as usize],
                    &flat.triangles[w[1].tri as usize],
                ))
    })
}

/// Whether two triangles lie on one plane, to the rounding of their
/// records: parallel unit normals and the second's `v0` on the first's
/// plane (both within `γ(16)` of the magnitudes involved).
pub fn coplanar<S: Real>(a: &TriRecord<S>, b: &TriRecord<S>) -> bool {
    let (na, nb) = (V3::from_array(a.normal), V3::from_array(b.normal));
    let (va, vb) = (V3::from_array(a.v0), V3::from_array(b.v0));
    let g = S::gamma_bound(16);
    let m = va.abs().max_element().max(vb.abs().max_element());
    na.dot(nb).abs() >= S::ONE - g && na.dot(vb - va).abs() <= g * (m + m)
}

/// The slack on a ray parameter `t` for a ray from an origin of magnitude
/// `omag`: the rounding the hit and cell-boundary computations can make
/// (about 16 roundings of coordinates of magnitude `omag + t`).
#[inline(always)]
pub fn slack<S: Real>(omag: S, t: S) -> S {
    S::gamma_bound(16) * (omag + t.abs())
}

/// Whether the ray segment `p_lo → p_hi` lies strictly on one side of the
/// triangle's plane, beyond the rounding bound of the side test: then the
/// ray cannot cross the triangle in the segment, and the full test is
/// skipped. The bound: `n·(p − v0)` with a unit normal rounded to `S` errs
/// by at most `γ(16)·|p − v0|₁`.
#[inline(always)]
pub(crate) fn same_side<S: Real>(tri: &TriRecord<S>, p_lo: V3<S>, p_hi: V3<S>) -> bool {
    let n = V3::from_array(tri.normal);
    let v0 = V3::from_array(tri.v0);
    let (a, b) = (p_lo - v0, p_hi - v0);
    let (sa, sb) = (n.dot(a), n.dot(b));
    let e = S::gamma_bound(16) * (a.abs() + b.abs()).dot(V3::splat(S::ONE));
    (sa > e && sb > e) || (sa < -e && sb < -e)
}

/// The counter each exit leaves when the counter starts at `counter` (same
/// grouping as [`resolve`]), into `out`.
pub(crate) fn values_at_exits<S: Real>(
    ev: &[(S, bool)],
    mut counter: i32,
    omag: S,
    out: &mut Vec<i32>,
) {
    out.clear();
    let mut i = 0;
    while i < ev.len() {
        let end_t = ev[i].0 + slack(omag, ev[i].0);
        let mut j = i;
        while j < ev.len() && ev[j].0 <= end_t {
            j += 1;
        }
        counter -= ev[i..j].iter().filter(|e| !e.1).count() as i32;
        for e in &ev[i..j] {
            if e.1 {
                counter += 1;
                out.push(counter);
            }
        }
        i = j;
    }
}

pub(crate) fn to_hit<S: Real>(flat: &FlatGrid<S>, e: &Event<S>) -> Hit {
    Hit {
        t: e.t.to_f64(),
        triangle: e.tri,
        structure: flat.triangles[e.tri as usize].structure,
        u: e.u.to_f64(),
        v: e.v.to_f64(),
    }
}
