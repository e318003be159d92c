//! The counting casters (thesis §2.3, §3.4, §4.6–4.10): rays count volume
//! entries (−1) and exits (+1); the stock is an inverted volume, so a ray
//! outside it starts at −1 and the visible surface is the first exit that
//! brings the counter back to 0. Ties: entries before exits.
//!
//! - [`Mode::Global`] — `cpu-boolean`: one counter along the whole ray,
//!   started from the eye's exact containment, over the complete grid.
//! - [`Mode::CellSecondary`] — `cpu-cell`: the counter is rebuilt at every
//!   surface cell from secondary rays, one per structure present.
//! - [`Mode::CellPrimary`] — `cpu-single`: the primary ray's first hit of a
//!   structure in the cell answers for it; secondary rays only for the
//!   structures the primary ray does not hit there.

use crate::nearest::Dda;
use crate::par;
use crate::tri::{
    intersect_flagged, watertight, watertight_t_bound, EdgeWatch, Ray, TestRay, TriTest,
    WatertightRay,
};
use grid::flat::{FlatGrid, TriRecord, TRI_FLAG_BOX, TRI_FLAG_STOCK};
use grid::glam::DVec3;
use grid::{Camera, Hit, HitBuffer, PixelRay, Real, Scene, V3};

/// How the counter is found.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Mode {
    /// Carried along the whole ray from the eye (`cpu-boolean`).
    Global,
    /// Rebuilt per cell with secondary rays only (`cpu-cell`).
    CellSecondary,
    /// Rebuilt per cell, primary hits first (`cpu-single`).
    CellPrimary,
}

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

/// Whether consecutive crossings of a depth-sorted list come closer than
/// [`near_tie`] without lying on one plane: then a finer precision may
/// order them differently. Crossings of coplanar faces (a flush tunnel end
/// and the stock face) are exempt when they come within 1/16 of the tie
/// slack: the tie rule groups them in every precision, so a recast would
/// only repeat the answer. Equal distances alone do not make faces
/// coplanar (regression: a stock face and a volume's face 1.9e-6 apart,
/// equal in a GPU's f32, left a wrong pixel of `menger:5` unflagged).
fn has_near_tie<S: Real>(flat: &FlatGrid<S>, ev: &[Event<S>], omag: S) -> bool {
    ev.windows(2).any(|w| {
        let dt = w[1].t - w[0].t;
        dt <= near_tie(omag, w[1].t)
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

/// Per-worker buffers, and the triangle test the worker uses.
#[derive(Default)]
pub struct Scratch<S> {
    /// The ray–triangle test of the primary and secondary rays.
    pub test: TriTest,
    /// Set by [`trace`] when the answer rests on crossings this precision
    /// cannot order with confidence (see [`near_tie`]), or, with `edges`,
    /// on a Möller–Trumbore test within rounding of an edge; read by the
    /// adaptive caster.
    pub uncertain: bool,
    /// Flag rays whose Möller–Trumbore tests pass within rounding of an
    /// edge (the watertight test is exact on shared edges and needs none)
    /// or whose secondary rays cannot confirm their crossings' order as
    /// uncertain: the adaptive f32 pass.
    pub edges: bool,
    events: Vec<Event<S>>,
    pub(crate) keys: Vec<(S, bool)>,
    unknown: Vec<(u32, u32, Option<bool>)>,
    pub(crate) exit_values: Vec<i32>,
    carry: Vec<u32>,
    /// Work counters (the performance model's inputs), summed over the
    /// rays this scratch traced.
    pub stats: RayStats,
}

/// What rays cost: the counts a performance model needs.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct RayStats {
    /// Rays traced.
    pub rays: u64,
    /// Grid cells walked (cell records read).
    pub cells: u64,
    /// Cells with references.
    pub surface_cells: u64,
    /// References read by primary rays (id and triangle record each).
    pub refs: u64,
    /// Primary ray–triangle tests (references not skipped by the
    /// same-side test).
    pub tests: u64,
    /// Crossings found.
    pub events: u64,
    /// Structures decided by secondary rays.
    pub secondary_groups: u64,
    /// References those secondary rays test (at least one target each).
    pub secondary_refs: u64,
}

impl RayStats {
    /// The sum of two counts.
    pub fn add(&mut self, o: &RayStats) {
        self.rays += o.rays;
        self.cells += o.cells;
        self.surface_cells += o.surface_cells;
        self.refs += o.refs;
        self.tests += o.tests;
        self.events += o.events;
        self.secondary_groups += o.secondary_groups;
        self.secondary_refs += o.secondary_refs;
    }
}

/// The slack on a ray parameter `t` for a ray from an origin of magnitude
/// `omag`: the rounding the hit and cell-boundary computations can make
/// (about 16 roundings of coordinates of magnitude `omag + t`).
#[inline(always)]
pub fn slack<S: Real>(omag: S, t: S) -> S {
    S::gamma_bound(16) * (omag + t.abs())
}

/// Whether point `p` (in the cell) is inside the structure whose references
/// in the cell are `group`: a secondary ray from `p` to a reference point of
/// the structure, answered by the facing of the structure's nearest hit
/// along it. Every triangle the segment can meet lies in the cell (the cell
/// is convex), so the group is complete for it. `None` when no target gives
/// a hit (the segment lies in the face's plane: `p` on a cell boundary that
/// a face of the structure lies in).
fn secondary<S: Real>(
    (test, edges): (TriTest, &mut EdgeWatch),
    flat: &FlatGrid<S>,
    p: V3<S>,
    group: &[u32],
    points: &[[S; 3]],
) -> Option<bool> {
    for target in points {
        let d = V3::from_array(*target) - p;
        if d.x == S::ZERO && d.y == S::ZERO && d.z == S::ZERO {
            continue;
        }
        let ray = TestRay::new(p, d);
        // The nearest crossing and, for the tie check below, the nearest
        // of the other facing and the one nearest the origin behind it.
        let mut best: Option<(S, bool, u32)> = None;
        let mut other: [Option<(S, u32)>; 2] = [None, None];
        let mut behind: Option<(S, u32)> = None;
        for &id in group {
            let tri = &flat.triangles[id as usize];
            if let Some(h) = intersect_flagged(test, &ray, tri, edges) {
                if h.t > S::ZERO && h.t <= S::ONE + S::gamma_bound(16) {
                    let key = (h.t, is_exit(h.front, tri), id);
                    let o = &mut other[usize::from(key.1)];
                    if o.is_none_or(|o| key.0 < o.0) {
                        *o = Some((key.0, id));
                    }
                    // Nearest; at equal distance the entry (tie rule).
                    if best.is_none_or(|b| key.0 < b.0 || (key.0 == b.0 && !key.1 && b.1)) {
                        best = Some(key);
                    }
                } else if h.t <= S::ZERO && behind.is_none_or(|b| h.t > b.0) {
                    behind = Some((h.t, id));
                }
            }
        }
        if let Some((t, exit, id)) = best {
            // Only the adaptive f32 pass reads the flag.
            if edges.on {
                edges.seen |=
                    secondary_unsure(&ray, flat, (t, id), other[usize::from(!exit)], behind);
            }
            return Some(exit);
        }
    }
    None
}

/// Whether a secondary ray's answer, the facing of its nearest crossing
/// `nearest` (t, triangle), rests on an order this precision cannot
/// confirm: the nearest crossing of the other facing (`other`) or the
/// crossing nearest the origin behind it (`behind`, t ≤ 0) lies within
/// the two crossings' error bounds ([`watertight_t_bound`]; unbounded
/// counts as unsure), the one behind within its bound of the origin, or
/// the nearest itself within its bound of the origin. The near-tie test of the primary ray does not see this: a
/// sliver's crossing can be off by far more than a few roundings (the
/// stress suite's "thin" wedge, whose 1e-4 end cap an f32 secondary ray
/// found 2e-4 early, before the face it crosses first: `cpu-cell` and
/// `vk-packet` counted the cell entry inside the wedge).
fn secondary_unsure<S: Real>(
    ray: &TestRay<S>,
    flat: &FlatGrid<S>,
    (t, id): (S, u32),
    other: Option<(S, u32)>,
    behind: Option<(S, u32)>,
) -> bool {
    let bound = |id: u32| watertight_t_bound(&ray.w, &flat.triangles[id as usize]);
    let Some(bt) = bound(id) else {
        return true;
    };
    if t <= bt {
        return true;
    }
    if let Some((u, uid)) = other {
        match bound(uid) {
            Some(bu) if u - t > bt + bu => {}
            _ => return true,
        }
    }
    if let Some((u, uid)) = behind {
        match bound(uid) {
            Some(bu) if u + bu < S::ZERO => {}
            _ => return true,
        }
    }
    false
}

/// Whether the structure of `group` contains the ray's points `origins[0]`
/// (and, where the structure has no crossing in the cell, every point of the
/// ray in the cell): secondary rays from each origin in turn; if all are
/// degenerate, the primary ray's first crossing of the structure in the
/// cell (`decided`), else the thesis's test, the side of the first
/// triangle's plane.
pub(crate) fn inside_by_secondary<S: Real>(
    (test, edges): (TriTest, &mut EdgeWatch),
    flat: &FlatGrid<S>,
    origins: &[V3<S>],
    decided: Option<bool>,
    group: &[u32],
    points: &[[S; 3]],
) -> bool {
    for &p in origins {
        if let Some(v) = secondary((test, &mut *edges), flat, p, group, points) {
            return v;
        }
    }
    if let Some(v) = decided {
        return v;
    }
    let tri = &flat.triangles[group[0] as usize];
    V3::from_array(tri.normal).dot(V3::from_array(points[0]) - origins[0]) > S::ZERO
}

/// Whether the structure of `group` contains `p`, where the structure is a
/// box and `p` is not on its boundary: three pairs of comparisons instead
/// of a secondary ray ([`TriRecord::box_contains`]; exact). Asked only for
/// structures without a crossing in the cell, at the midpoint of the ray's
/// interval there (`cpu-single`, `cpu-packet`), whose containment holds
/// for the whole interval; at the cell entry (`cpu-cell`'s structures with
/// crossings) a rounded point beyond a face the ray crosses at the entry
/// would count that crossing twice, so there the secondary ray decides.
#[inline]
pub(crate) fn box_answer<S: Real>(flat: &FlatGrid<S>, group: &[u32], p: V3<S>) -> Option<bool> {
    let t = &flat.triangles[*group.first()? as usize];
    if t.flags & TRI_FLAG_BOX == 0 {
        return None;
    }
    t.box_contains(p.to_array())
}

/// Events of the cell's references in `[lo, hi]`. Returns the counter
/// contribution of the structures the primary ray decides (their first
/// event is an exit: the cell entry is inside them; only in
/// [`Mode::CellPrimary`]) and whether any event is an exit. The reference
/// ranges of the other structures go to `unknown`.
#[inline(always)]
fn gather<S: Real>(
    stats: &mut RayStats,
    (test, edges): (TriTest, &mut EdgeWatch),
    flat: &FlatGrid<S>,
    wray: &TestRay<S>,
    refs: &[u32],
    points: &[[S; 3]],
    (lo, p_lo): (S, V3<S>),
    (hi, p_hi): (S, V3<S>),
    mode: Mode,
    events: &mut Vec<Event<S>>,
    unknown: &mut Vec<(u32, u32, Option<bool>)>,
) -> (i32, bool) {
    events.clear();
    unknown.clear();
    prefetch_triangles(flat, refs);
    let mut counter = 0i32;
    let mut any_exit = false;
    let mut i = 0;
    while i < refs.len() {
        let s = flat.triangles[refs[i] as usize].structure;
        let mut j = i + 1;
        while j < refs.len() && flat.triangles[refs[j] as usize].structure == s {
            j += 1;
        }
        let mut first: Option<(S, bool)> = None;
        for &id in &refs[i..j] {
            let tri = &flat.triangles[id as usize];
            if same_side(tri, p_lo, p_hi) {
                continue;
            }
            stats.tests += 1;
            if let Some(h) = intersect_flagged(test, wray, tri, edges) {
                if h.t >= lo && h.t <= hi {
                    stats.events += 1;
                    let exit = is_exit(h.front, tri);
                    any_exit |= exit;
                    events.push(Event {
                        t: h.t,
                        exit,
                        tri: id,
                        u: h.u,
                        v: h.v,
                    });
                    if first.is_none_or(|f| h.t < f.0 || (h.t == f.0 && !exit && f.1)) {
                        first = Some((h.t, exit));
                    }
                }
            }
        }
        match (mode, first) {
            (Mode::Global, _) => {}
            (Mode::CellPrimary, Some((_, exit))) => counter -= i32::from(exit),
            (_, first) => {
                // Its secondary ray will read the group's reference points
                // (scattered over a large array): ask for them now.
                prefetch(points.as_ptr().wrapping_add(i));
                unknown.push((i as u32, j as u32, first.map(|f| f.1)))
            }
        }
        i = j;
    }
    (counter, any_exit)
}

/// Asks the memory system for every triangle a cell references before the
/// first is tested: the records are scattered over the triangle buffer, and
/// fetching them one by one left the caster waiting on memory (~25 misses a
/// ray on `menger:5`).
#[inline(always)]
fn prefetch_triangles<S: Real>(flat: &FlatGrid<S>, refs: &[u32]) {
    for &id in refs {
        prefetch(flat.triangles.as_ptr().wrapping_add(id as usize));
    }
}

/// A hint to fetch the cache line of `p`.
#[inline(always)]
fn prefetch<T>(p: *const T) {
    // SAFETY: prefetching is a hint and never faults, even for an address
    // outside any buffer.
    #[cfg(target_arch = "x86_64")]
    unsafe {
        std::arch::x86_64::_mm_prefetch::<{ std::arch::x86_64::_MM_HINT_T0 }>(p as *const i8)
    };
    #[cfg(not(target_arch = "x86_64"))]
    let _ = p;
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

/// The visible hit of one ray. `t_near`/`t_far` clip the answer;
/// `eye_counter` is the counter at the eye (used by [`Mode::Global`] only).
#[inline]
pub fn trace<S: Real>(
    flat: &FlatGrid<S>,
    ray: &Ray<S>,
    t_near: S,
    t_far: S,
    mode: Mode,
    eye_counter: i32,
    scratch: &mut Scratch<S>,
) -> Option<Hit> {
    trace_event(flat, ray, t_near, t_far, mode, eye_counter, scratch).map(|e| to_hit(flat, &e))
}

/// [`trace`], answering with the crossing itself. Inlined into each frame
/// loop: the ray then stays in registers (passed by reference, its fresh
/// stores stalled the first loads).
#[inline(always)]
pub(crate) fn trace_event<S: Real>(
    flat: &FlatGrid<S>,
    ray: &Ray<S>,
    t_near: S,
    t_far: S,
    mode: Mode,
    eye_counter: i32,
    scratch: &mut Scratch<S>,
) -> Option<Event<S>> {
    let omag = ray.o.abs().max_element();
    let test = scratch.test;
    scratch.uncertain = false;
    // The global counter starts at the eye, so its walk starts there too.
    let t_start = if mode == Mode::Global {
        S::ZERO
    } else {
        t_near
    };
    let mut walk = Dda::new(flat, ray, t_start, t_far)?;
    // After the walk's start: half the rays of a frame miss the grid.
    let wray = TestRay::from_ray(ray);
    let mut counter = eye_counter;
    scratch.carry.clear();
    scratch.stats.rays += 1;
    while let Some((c, t_in, t_out)) = walk.next_occupied(&flat.occupancy) {
        let cell = flat.cells[c];
        scratch.stats.cells += 1;
        if cell.count == 0 {
            continue;
        }
        scratch.stats.surface_cells += 1;
        scratch.stats.refs += cell.count as u64;
        let refs = flat.cell_tris(c);
        let points = flat.cell_points(c);
        let lo = t_in - slack(omag, t_in);
        let hi = t_out + slack(omag, t_out);
        let mut edges = EdgeWatch {
            on: scratch.edges,
            seen: false,
        };
        let (known, any_exit) = gather(
            &mut scratch.stats,
            (test, &mut edges),
            flat,
            &wray,
            refs,
            points,
            (lo, ray.o + ray.d * lo),
            (hi, ray.o + ray.d * hi),
            mode,
            &mut scratch.events,
            &mut scratch.unknown,
        );
        // A crossing lost or doubled at an edge is no near tie: flagged
        // here, before any answer rests on the cell.
        scratch.uncertain |= edges.seen;
        if mode == Mode::Global {
            // Each crossing counts once: skip those already counted near the
            // previous cell's exit.
            let carry = std::mem::take(&mut scratch.carry);
            scratch.events.retain(|e| !carry.contains(&e.tri));
        } else if mode == Mode::CellPrimary && !any_exit {
            // No exit in the cell: no surface here, whatever the counter.
            continue;
        }
        sort_events(&mut scratch.events);
        scratch.keys.clear();
        scratch
            .keys
            .extend(scratch.events.iter().map(|e| (e.t, e.exit)));
        scratch.uncertain |= has_near_tie(flat, &scratch.events, omag);
        if mode == Mode::CellPrimary {
            // The structures the primary ray leaves undecided are constant
            // over the cell: `k` of them contain the cell entry and lower
            // every counter by `k`. A surface needs an exit whose counter,
            // with all of them outside, equals `k`. Secondary rays are cast
            // one structure at a time, and the cell is skipped as soon as no
            // exit value lies in the range `k` can still reach.
            values_at_exits(&scratch.keys, known, omag, &mut scratch.exit_values);
            // These structures have no crossing in the cell, so any point of
            // the ray in the cell will do: the midpoint first, away from the
            // cell's boundary planes where faces tend to lie (regression: an
            // entry point on a shared face made every secondary ray lie in
            // the face's plane).
            let p_mid = ray.o + ray.d * ((t_in + t_out) * S::from_f64(0.5));
            let origins = [p_mid, ray.o + ray.d * t_in];
            let n = scratch.unknown.len() as i32;
            let mut k = 0i32;
            let mut possible = true;
            for (idx, &(a, b, _)) in scratch.unknown.iter().enumerate() {
                let reach = k + (n - idx as i32);
                if !scratch.exit_values.iter().any(|&v| v >= k && v <= reach) {
                    possible = false;
                    break;
                }
                let (a, b) = (a as usize, b as usize);
                scratch.stats.secondary_groups += 1;
                // A box structure answers by comparisons: no secondary ray.
                if let Some(v) = box_answer(flat, &refs[a..b], origins[0]) {
                    k += i32::from(v);
                    continue;
                }
                scratch.stats.secondary_refs += (b - a) as u64;
                k += i32::from(inside_by_secondary(
                    (test, &mut edges),
                    flat,
                    &origins,
                    None,
                    &refs[a..b],
                    &points[a..b],
                ));
            }
            // The secondary rays' tests too.
            scratch.uncertain |= edges.seen;
            if !possible || !scratch.exit_values.contains(&k) {
                continue;
            }
            counter = known - k;
        } else if mode == Mode::CellSecondary {
            // The thesis's separate pass: a secondary ray for every structure,
            // from the cell entry. A structure without crossings in the cell
            // may also be asked at the midpoint; one with crossings falls
            // back to its first crossing when the secondary ray is degenerate.
            let p_in = ray.o + ray.d * t_in;
            let p_mid = ray.o + ray.d * ((t_in + t_out) * S::from_f64(0.5));
            let inside = scratch
                .unknown
                .iter()
                .filter(|&&(a, b, first)| {
                    let (a, b) = (a as usize, b as usize);
                    let origins: &[V3<S>] = if first.is_some() {
                        &[p_in]
                    } else {
                        &[p_in, p_mid]
                    };
                    inside_by_secondary(
                        (test, &mut edges),
                        flat,
                        origins,
                        first,
                        &refs[a..b],
                        &points[a..b],
                    )
                })
                .count();
            counter = known - inside as i32;
            // A crossing within rounding of the cell entry: the secondary
            // ray from there may see the entry point past its face and
            // count the crossing again (or miss it). Within `near_tie`,
            // not the slack: a sliver face's distance errs by more (a
            // `menger:5` tunnel wall, 2.02 × 0.008, off by 2.8 slacks in
            // a device's f32, counted in the cell after its own).
            let near_entry = t_in + near_tie(omag, t_in);
            scratch.uncertain |= scratch.events.iter().any(|e| e.t <= near_entry);
        }
        scratch.uncertain |= edges.seen;
        let accept = |t: S| t >= t_near && t <= t_far;
        if let Some(k) = resolve(&scratch.keys, &mut counter, omag, accept) {
            // A surface in the window's margin, outside the cell's own
            // interval: there the ray is in a neighbouring cell, whose
            // structures this cell's counter does not know (regression:
            // a stock face just past a boundary cell's exit, where a flush
            // tunnel end in the next cell opens, six wrong pixels of
            // `menger-flush:5` at 201³ left unflagged).
            let t = scratch.events[k].t;
            scratch.uncertain |= mode != Mode::Global && (t < t_in || t > t_out);
            return Some(scratch.events[k]);
        }
        if mode == Mode::Global {
            let near_exit = t_out - slack(omag, t_out);
            scratch.carry = scratch
                .events
                .iter()
                .filter(|e| e.t >= near_exit)
                .map(|e| e.tri)
                .collect();
        }
    }
    None
}

/// The work counters of `cpu-single` (the same algorithm as `vk-single`)
/// over a whole frame: the inputs of the GPU performance model. One
/// thread; the frame's answers are discarded.
pub fn frame_stats<S: Real>(flat: &FlatGrid<S>, camera: &Camera, test: TriTest) -> RayStats {
    let mut scratch = Scratch::<S> {
        test,
        ..Scratch::default()
    };
    each_ray(camera, |pr| count_ray(flat, pr, &mut scratch));
    scratch.stats
}

/// Every pixel's ray, in scan order.
fn each_ray(camera: &Camera, mut f: impl FnMut(&PixelRay)) {
    let frame = camera.frame();
    for j in 0..camera.height {
        for i in 0..camera.width {
            f(&frame.ray(camera, i, j));
        }
    }
}

/// `cpu-single`'s trace of one ray in `S`, for its work counters in
/// `scratch` (the answer is discarded).
fn count_ray<S: Real>(flat: &FlatGrid<S>, pr: &PixelRay, scratch: &mut Scratch<S>) {
    let ray = Ray::<S>::new(pr.o, pr.d);
    let _ = trace_event(
        flat,
        &ray,
        S::from_f64(pr.t0),
        S::from_f64(pr.t1),
        Mode::CellPrimary,
        0,
        scratch,
    );
}

/// The work of an adaptive frame (`cpu-single`'s, = `vk-single`'s), one
/// thread: every ray in f32, the rays f32 left uncertain counted apart,
/// and their recast in f64 from the start.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct AdaptiveStats {
    /// Every ray's f32 trace.
    pub all: RayStats,
    /// The f32 traces of the rays left uncertain (part of `all`).
    pub uncertain: RayStats,
    /// Their f64 recasts.
    pub recast: RayStats,
}

/// [`frame_stats`] of the adaptive frame ([`cast_adaptive`]'s rays): what
/// the rays it recasts cost against the average ray, the input of the
/// recast pass's share in the performance model.
pub fn adaptive_stats(
    flat32: &FlatGrid<f32>,
    flat64: &FlatGrid<f64>,
    camera: &Camera,
    test: TriTest,
) -> AdaptiveStats {
    let mut s32 = Scratch::<f32> {
        test,
        edges: true,
        ..Scratch::default()
    };
    let mut s64 = Scratch::<f64> {
        test: RECAST_TEST,
        ..Scratch::default()
    };
    let mut out = AdaptiveStats::default();
    each_ray(camera, |pr| {
        s32.stats = RayStats::default();
        count_ray(flat32, pr, &mut s32);
        out.all.add(&s32.stats);
        if s32.uncertain {
            out.uncertain.add(&s32.stats);
            count_ray(flat64, pr, &mut s64);
        }
    });
    out.recast = s64.stats;
    out
}

/// The counter at point `p`: minus the number of subtraction volumes
/// containing it, the inverted stock included (exact point-in-mesh by
/// crossing parity, f64, every triangle: once per frame for a pinhole
/// camera, once per ray for an orthographic one).
pub fn counter_at(scene: &Scene, p: DVec3) -> i32 {
    counter_by_parity(
        p,
        (0..scene.triangle_count() as u32).map(|t| {
            let v = scene.triangle(t);
            let rec = TriRecord::bare(v[0].to_array(), v[1].to_array(), v[2].to_array());
            (scene.structure_of(t), rec)
        }),
    )
}

/// [`counter_at`] over triangles given as (structure, f64 record): the
/// parity ray along [`counter_dir`], counted by [`counter_of_crossings`].
pub(crate) fn counter_by_parity(
    p: DVec3,
    tris: impl Iterator<Item = (u32, TriRecord<f64>)>,
) -> i32 {
    let ray = WatertightRay::<f64>::new(V3::from_dvec3(p), V3::from_dvec3(counter_dir()));
    let mut crossed: Vec<u32> = tris
        .filter(|(_, rec)| watertight(&ray, rec).is_some_and(|h| h.t > 0.0))
        .map(|(s, _)| s)
        .collect();
    counter_of_crossings(&mut crossed)
}

/// The direction of [`counter_at`]'s parity rays: irrational, so that it is
/// aligned with no generated geometry.
pub(crate) fn counter_dir() -> DVec3 {
    DVec3::new(0.471_592_653_6, 0.272_843_189_7, 0.838_235_294_1).normalize()
}

/// The counter of a point from the structures its parity ray crossed (one
/// entry per crossing, any order; sorted here): minus the volumes crossed
/// an odd number of times, minus one more when the stock (structure 0) was
/// crossed an even number of times (the point is outside it).
pub(crate) fn counter_of_crossings(structures: &mut [u32]) -> i32 {
    structures.sort_unstable();
    let mut counter = 0;
    let mut stock_inside = false;
    for run in structures.chunk_by(|a, b| a == b) {
        let odd = run.len() % 2 == 1;
        if run[0] == 0 {
            stock_inside = odd;
        } else {
            counter -= i32::from(odd);
        }
    }
    counter - i32::from(!stock_inside)
}

/// The counter at the origins of a frame's rays, for the casters that
/// count from the origin ([`Mode::Global`], the oracle, the BVH): one
/// point-in-mesh test per frame for a pinhole camera (every ray starts at
/// the eye), one per ray for an orthographic camera (each ray starts at its
/// own point of the view plane), `O(triangles)` each.
pub(crate) struct OriginCounter<'a> {
    scene: &'a Scene,
    /// The eye's counter (pinhole), or `None`: per ray.
    eye: Option<i32>,
}

impl<'a> OriginCounter<'a> {
    /// The counter for `camera`'s rays (`needed` false: every answer is 0,
    /// nothing is computed).
    pub(crate) fn new(scene: &'a Scene, camera: &Camera, needed: bool) -> Self {
        let eye = match (needed, camera.ortho) {
            (false, _) => Some(0),
            (true, None) => Some(counter_at(scene, camera.eye)),
            (true, Some(_)) => None,
        };
        Self { scene, eye }
    }

    /// The counter at the origin `o` of one of the frame's rays.
    pub(crate) fn at(&self, o: DVec3) -> i32 {
        self.eye.unwrap_or_else(|| counter_at(self.scene, o))
    }
}

/// A whole frame with a counting caster.
pub fn cast<S: Real>(
    scene: &Scene,
    flat: &FlatGrid<S>,
    camera: &Camera,
    threads: usize,
    mode: Mode,
    test: TriTest,
) -> HitBuffer {
    let origin_counter = OriginCounter::new(scene, camera, mode == Mode::Global);
    let init = || Scratch {
        test,
        ..Scratch::default()
    };
    par::frame(camera, threads, init, |scratch, _, _, pr| {
        let ray = Ray::<S>::new(pr.o, pr.d);
        trace(
            flat,
            &ray,
            S::from_f64(pr.t0),
            S::from_f64(pr.t1),
            mode,
            origin_counter.at(pr.o),
            scratch,
        )
    })
}

/// The triangle test of the adaptive precision's f64 recast, whatever the
/// f32 pass takes: the watertight test, so that the arbiter is exact at
/// shared edges. Möller–Trumbore is not watertight in f64 either
/// (regression: `cpu-boolean`'s adaptive frame with Möller–Trumbore
/// doubled the stock's entry on its diagonal in the f64 recast of the
/// rays the f32 pass flagged there, two wrong pixels of the "axis"
/// stress case).
pub const RECAST_TEST: TriTest = TriTest::Watertight;

/// The adaptive frame: every ray in f32 with `test`; the rays whose f32
/// answer rests on crossings closer than [`near_tie`] (or, with
/// Möller–Trumbore, on a test within rounding of an edge) are cast again
/// in f64 with [`RECAST_TEST`] and their f64 answer is kept. Returns the
/// frame and how many rays were recast.
pub fn cast_adaptive(
    scene: &Scene,
    flat32: &FlatGrid<f32>,
    flat64: &FlatGrid<f64>,
    camera: &Camera,
    threads: usize,
    mode: Mode,
    test: TriTest,
) -> (HitBuffer, usize) {
    let origin_counter = OriginCounter::new(scene, camera, mode == Mode::Global);
    // A grid f32 cannot resolve goes to f64 whole (see
    // `GridMeta::f32_resolves`).
    if !flat32.meta.f32_resolves() {
        let hits = cast(scene, flat64, camera, threads, mode, RECAST_TEST);
        return (hits, camera.width as usize * camera.height as usize);
    }
    let recast = std::sync::atomic::AtomicUsize::new(0);
    let init = || {
        (
            Scratch::<f32> {
                test,
                edges: true,
                ..Scratch::default()
            },
            Scratch::<f64> {
                test: RECAST_TEST,
                ..Scratch::default()
            },
        )
    };
    let hits = par::frame(camera, threads, init, |(s32, s64), _, _, pr| {
        let (t0, t1) = (pr.t0, pr.t1);
        let eye_counter = origin_counter.at(pr.o);
        let r32 = Ray::<f32>::new(pr.o, pr.d);
        let hit = trace(flat32, &r32, t0 as f32, t1 as f32, mode, eye_counter, s32);
        if !s32.uncertain {
            return hit;
        }
        recast.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
        let r64 = Ray::<f64>::new(pr.o, pr.d);
        trace(flat64, &r64, t0, t1, mode, eye_counter, s64)
    });
    (hits, recast.into_inner())
}

#[cfg(test)]
mod tests {
    use super::*;
    use grid::rng::SplitMix64;
    use grid::{GridBuilder, Resolution};

    /// The box structures' comparisons answer as the secondary rays they
    /// replace: every structure group of every cell of two sponges (flush
    /// tunnel ends included), at seeded points inside the cell, in both
    /// precisions, wherever both answer.
    #[test]
    fn box_answers_are_the_secondary_rays_answers() {
        fn check<S: Real>(name: &str) -> usize {
            let scene = grid::generate::generate(name).unwrap();
            let grid = GridBuilder::new(&scene)
                .resolution(Resolution::Fixed([9, 9, 9]))
                .build()
                .unwrap();
            let shape = *grid::CellRefs::shape(&grid);
            let flat = FlatGrid::<S>::new(&scene, &grid);
            let mut rng = SplitMix64::new(11);
            let mut compared = 0;
            for c in 0..flat.cells.len() {
                let refs = flat.cell_tris(c);
                let points = flat.cell_points(c);
                let [x, y, z] = shape.coords(c);
                let cell = shape.cell_box(x, y, z);
                let mut a = 0;
                while a < refs.len() {
                    let s = flat.triangles[refs[a] as usize].structure;
                    let b = a + refs[a..]
                        .iter()
                        .take_while(|&&t| flat.triangles[t as usize].structure == s)
                        .count();
                    for _ in 0..4 {
                        let p = V3::from_array(std::array::from_fn(|k| {
                            S::from_f64(rng.range(cell.min[k], cell.max[k]))
                        }));
                        let Some(by_box) = box_answer(&flat, &refs[a..b], p) else {
                            continue;
                        };
                        let ray = secondary(
                            (TriTest::Watertight, &mut EdgeWatch::default()),
                            &flat,
                            p,
                            &refs[a..b],
                            &points[a..b],
                        );
                        if let Some(by_ray) = ray {
                            assert_eq!(by_box, by_ray, "{name} cell {c} structure {s} at {p:?}");
                            compared += 1;
                        }
                    }
                    a = b;
                }
            }
            compared
        }
        for name in ["menger:2", "menger-flush:2"] {
            assert!(check::<f64>(name) > 1000, "{name}");
            assert!(check::<f32>(name) > 1000, "{name}");
        }
    }
}
