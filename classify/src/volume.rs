//! Classification of one closed volume against the cells of its bounding
//! box (see the crate documentation for the method and why it is exact).

use crate::Class;
use grid::glam::DVec3;
use grid::{GridShape, Scene};

/// One volume's classes over the cells of its bounding box.
#[derive(Clone, Debug, PartialEq)]
pub struct VolumeClasses {
    /// The structure classified.
    pub structure: u32,
    /// Lowest cell of the box (inclusive).
    pub lo: [u32; 3],
    /// Cells per axis of the box (all zero when the volume misses the grid).
    pub size: [u32; 3],
    /// Class per box cell, local index `x + sx·(y + sy·z)`.
    pub classes: Vec<Class>,
    /// (global cell, triangle) of every surface cell reference, sorted.
    pub surface: Vec<(u32, u32)>,
    /// A winding number other than 0 and 1 at some cell centre: the mesh
    /// overlaps itself (or has a part turned inside out). Counting casters
    /// count such a volume's crossings, not its union: they disagree there.
    pub overlaps_itself: bool,
}

impl VolumeClasses {
    /// Global linear index of local cell `l`.
    #[inline]
    pub fn global(&self, shape: &GridShape, l: usize) -> usize {
        let [sx, sy, _] = self.size;
        let l = l as u32;
        let (x, y, z) = (l % sx, (l / sx) % sy, l / (sx * sy));
        shape.index(self.lo[0] + x, self.lo[1] + y, self.lo[2] + z)
    }
}

/// Orientation of `p` against the directed line `a → b` (twice the signed
/// area of `a, b, p`).
#[inline]
fn orient(a: [f64; 2], b: [f64; 2], p: [f64; 2]) -> f64 {
    (b[0] - a[0]) * (p[1] - a[1]) - (b[1] - a[1]) * (p[0] - a[0])
}

/// The edge function of `a → b` at `p`, always evaluated in one canonical
/// direction so that the two triangles sharing an edge get exactly opposite
/// values.
#[inline]
fn edge(a: [f64; 2], b: [f64; 2], p: [f64; 2]) -> f64 {
    if (a[0], a[1]) < (b[0], b[1]) {
        orient(a, b, p)
    } else {
        -orient(b, a, p)
    }
}

/// Top-left tie rule: of an edge and its reverse, exactly one owns the
/// points on it.
#[inline]
fn owns_edge(a: [f64; 2], b: [f64; 2]) -> bool {
    let d = [b[0] - a[0], b[1] - a[1]];
    d[1] < 0.0 || (d[1] == 0.0 && d[0] > 0.0)
}

/// Marks the `n` cells from local index `first`, `stride` apart, inside
/// where no triangle made them surface cells.
#[inline]
fn mark_inside(classes: &mut [Class], first: usize, n: usize, stride: usize) {
    for l in (first..).step_by(stride).take(n) {
        if classes[l] != Class::Surface {
            classes[l] = Class::Inside;
        }
    }
}

/// Classifies structure `id` of `scene` against the grid `shape`: surface
/// cells from the conservative triangle assignment, the others of its box by
/// winding numbers along cell rows.
pub fn classify_volume(shape: &GridShape, scene: &Scene, id: u32) -> VolumeClasses {
    classify_volume_where(shape, scene, id, shape.dims[2], |_| false)
}

/// [`classify_volume`] for a grid whose cells from z-layer `z_end` up, and
/// those for which `outside(global cell)` holds, are outside: a volume
/// changes nothing there (Table 1), so the box ends below `z_end` (empty
/// when the volume starts at or above it) and those cells keep no surface
/// references (their class is left to the rows; it does not matter).
pub(crate) fn classify_volume_where(
    shape: &GridShape,
    scene: &Scene,
    id: u32,
    z_end: u32,
    outside: impl Fn(usize) -> bool,
) -> VolumeClasses {
    let info = &scene.structures()[id as usize];
    let range = shape
        .cell_range(&info.bounds)
        .filter(|(lo, _)| lo[2] < z_end);
    let Some((lo, mut hi)) = range else {
        return VolumeClasses {
            structure: id,
            lo: [0; 3],
            size: [0; 3],
            classes: Vec::new(),
            surface: Vec::new(),
            overlaps_itself: false,
        };
    };
    hi[2] = hi[2].min(z_end - 1);
    let size = [hi[0] - lo[0] + 1, hi[1] - lo[1] + 1, hi[2] - lo[2] + 1];
    let n_local = size.iter().map(|&s| s as usize).product();
    let mut classes = vec![Class::Outside; n_local];
    let local = |x: u32, y: u32, z: u32| {
        ((x - lo[0]) + size[0] * ((y - lo[1]) + size[1] * (z - lo[2]))) as usize
    };
    let tris = info.first_triangle..info.first_triangle + info.triangle_count;

    // Surface cells: (local cell, triangle) pairs, then a stable counting
    // sort by local cell. Local order (z, y, x) is global order, and within a
    // cell the triangles stay in id order.
    let mut pairs: Vec<(u32, u32, u32)> = Vec::with_capacity(info.triangle_count as usize * 4);
    for t in tris.clone() {
        shape.for_each_cell_xyz_of_triangle_in(scene.triangle(t), (lo, hi), |[x, y, z]| {
            let g = shape.index(x, y, z);
            if !outside(g) {
                pairs.push((local(x, y, z) as u32, g as u32, t));
            }
        });
    }
    let mut start = vec![0u32; n_local + 1];
    for &(l, _, _) in &pairs {
        start[l as usize + 1] += 1;
        classes[l as usize] = Class::Surface;
    }
    for l in 0..n_local {
        start[l + 1] += start[l];
    }
    let mut surface = vec![(0u32, 0u32); pairs.len()];
    for (l, g, t) in pairs {
        let slot = &mut start[l as usize];
        surface[*slot as usize] = (g, t);
        *slot += 1;
    }

    // Rows along the longest axis of the box.
    let a = (0..3).max_by_key(|&k| (size[k], 3 - k)).unwrap();
    let (b, c) = ((a + 1) % 3, (a + 2) % 3);
    let (nb, nc) = (size[b], size[c]);
    let o = shape.bounds.min;
    let cs = shape.cell_size;
    // Lattice coordinates: row (ib, ic) sits at integer (ib, ic).
    let lat = |p: DVec3| -> [f64; 2] {
        [
            (p[b] - o[b]) / cs[b] - 0.5 - lo[b] as f64,
            (p[c] - o[c]) / cs[c] - 0.5 - lo[c] as f64,
        ]
    };
    // (row, coordinate along a, sign)
    let mut crossings: Vec<(u32, f64, i8)> = Vec::new();
    for t in tris {
        let v = scene.triangle(t);
        let mut p = [lat(v[0]), lat(v[1]), lat(v[2])];
        let mut h = [v[0][a], v[1][a], v[2][a]];
        let area = orient(p[0], p[1], p[2]);
        if area == 0.0 || !area.is_finite() {
            continue; // parallel to the rows: its edges are shared with others
        }
        // Entering the volume along +a (outward normal against +a) counts +1.
        let sign: i8 = if area > 0.0 { -1 } else { 1 };
        if area < 0.0 {
            p.swap(1, 2);
            h.swap(1, 2);
        }
        let min_b = p
            .iter()
            .map(|q| q[0])
            .fold(f64::INFINITY, f64::min)
            .ceil()
            .max(0.0);
        let max_b = p
            .iter()
            .map(|q| q[0])
            .fold(f64::NEG_INFINITY, f64::max)
            .floor()
            .min(nb as f64 - 1.0);
        let min_c = p
            .iter()
            .map(|q| q[1])
            .fold(f64::INFINITY, f64::min)
            .ceil()
            .max(0.0);
        let max_c = p
            .iter()
            .map(|q| q[1])
            .fold(f64::NEG_INFINITY, f64::max)
            .floor()
            .min(nc as f64 - 1.0);
        if min_b > max_b || min_c > max_c {
            continue;
        }
        let own = [
            owns_edge(p[1], p[2]),
            owns_edge(p[2], p[0]),
            owns_edge(p[0], p[1]),
        ];
        for ic in min_c as u32..=max_c as u32 {
            for ib in min_b as u32..=max_b as u32 {
                let q = [ib as f64, ic as f64];
                let w = [
                    edge(p[1], p[2], q),
                    edge(p[2], p[0], q),
                    edge(p[0], p[1], q),
                ];
                let inside = (0..3).all(|k| w[k] > 0.0 || (w[k] == 0.0 && own[k]));
                if !inside {
                    continue;
                }
                let sum = w[0] + w[1] + w[2];
                let x = (w[0] * h[0] + w[1] * h[1] + w[2] * h[2]) / sum;
                crossings.push((ib + nb * ic, x, sign));
            }
        }
    }
    crossings.sort_unstable_by(|l, r| l.0.cmp(&r.0).then(l.1.total_cmp(&r.1)));

    // Sweep each row that has crossings; rows without any are outside. A
    // cell's winding number is the sum over the crossings before its
    // centre; between two crossings it is one number for a run of cells.
    let centres: Vec<f64> = (0..size[a])
        .map(|ia| o[a] + (lo[a] + ia) as f64 * cs[a] + 0.5 * cs[a])
        .collect();
    let stride = |k: usize| [1, size[0], size[0] * size[1]][k] as usize;
    let (sa, sb, sc) = (stride(a), stride(b), stride(c));
    let mut overlaps_itself = false;
    let mut k = 0;
    while k < crossings.len() {
        let row = crossings[k].0;
        let end = k + crossings[k..].iter().take_while(|x| x.0 == row).count();
        let base = (row % nb) as usize * sb + (row / nb) as usize * sc;
        let mut winding = 0i32;
        let mut ia = 0;
        for &(_, x, sign) in &crossings[k..end] {
            // The cells from `ia` whose centres are not past `x`.
            let stop = ia + centres[ia..].partition_point(|&centre| centre <= x);
            overlaps_itself |= stop > ia && !(0..=1).contains(&winding);
            if winding != 0 {
                mark_inside(&mut classes, base + ia * sa, stop - ia, sa);
            }
            ia = stop;
            winding += sign as i32;
        }
        if winding != 0 {
            overlaps_itself |= ia < centres.len() && winding != 1;
            mark_inside(&mut classes, base + ia * sa, centres.len() - ia, sa);
        }
        k = end;
    }
    VolumeClasses {
        structure: id,
        lo,
        size,
        classes,
        surface,
        overlaps_itself,
    }
}
