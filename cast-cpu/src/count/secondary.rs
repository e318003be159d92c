//! Secondary rays (thesis §3.4): whether a point of a cell lies inside a
//! structure, from a ray to one of the structure's reference points in the
//! cell, or for a box structure from three pairs of comparisons.

use crate::count::events::is_exit;
use crate::ray::tri::{intersect_flagged, watertight_t_bound, EdgeWatch, TestRay, TriTest};
use grid::flat::{FlatGrid, TRI_FLAG_BOX};
use grid::{Real, V3};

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
