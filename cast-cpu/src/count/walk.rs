//! One ray through the grid with its counter rebuilt per surface cell
//! (thesis §3.4, §4.6–4.10): the walk every counting caster runs for a
//! single ray, its per-worker buffers and its work counters.
//!
//! - [`Mode::Global`] — `cpu-boolean`: one counter along the whole ray,
//!   started from the eye's exact containment, over the complete grid.
//! - [`Mode::CellSecondary`] — `cpu-cell`: the counter is rebuilt at every
//!   surface cell from secondary rays, one per structure present.
//! - [`Mode::CellPrimary`] — `cpu-single`: the primary ray's first hit of a
//!   structure in the cell answers for it; secondary rays only for the
//!   structures the primary ray does not hit there.

use crate::count::events::*;
use crate::count::secondary::{box_answer, inside_by_secondary};
use crate::ray::dda::Dda;
use crate::ray::tri::{intersect_flagged, EdgeWatch, Ray, TestRay, TriTest};
use grid::flat::FlatGrid;
use grid::{Hit, Real, V3};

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
    pub(crate) events: Vec<Event<S>>,
    pub(crate) keys: Vec<(S, bool)>,
    pub(crate) unknown: Vec<(u32, u32, Option<bool>)>,
    pub(crate) exit_values: Vec<i32>,
    pub(crate) carry: Vec<u32>,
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
