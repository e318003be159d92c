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
    outside: impl Fn(usize) -> bool + Sync,
) -> VolumeClasses {
    classify_volume_in_slabs(shape, scene, id, z_end, outside, None)
}

/// [`classify_volume_where`] in `slabs` slabs of z-layers where the rows
/// allow it (`None`: as many as pay off).
pub(crate) fn classify_volume_in_slabs(
    shape: &GridShape,
    scene: &Scene,
    id: u32,
    z_end: u32,
    outside: impl Fn(usize) -> bool + Sync,
    slabs: Option<usize>,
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
    let layer = size[0] as usize * size[1] as usize;
    let mut classes = vec![Class::Outside; layer * size[2] as usize];
    // Rows along the longest axis of the box.
    let a = (0..3).max_by_key(|&k| (size[k], 3 - k)).unwrap();
    let vbox = VolumeBox {
        shape,
        scene,
        tris: info.first_triangle..info.first_triangle + info.triangle_count,
        lo,
        hi,
        size,
        a,
    };
    // A large volume (a job's stock) in slabs of z-layers on every thread
    // when its rows lie in layers: a slab's cells, rows and crossings are
    // its own, so the slabs' results one after another are the volume's.
    let slabs = match slabs {
        _ if a == 2 => 1,
        Some(n) => n.clamp(1, size[2] as usize),
        None if classes.len() >= PARALLEL_CELLS => {
            (rayon::current_num_threads() * 4).min(size[2] as usize)
        }
        None => 1,
    };
    let (surface, overlaps_itself) = if slabs == 1 {
        vbox.slab(0..size[2], &mut classes, &outside)
    } else {
        use rayon::prelude::*;
        let per = (size[2] as usize).div_ceil(slabs);
        let parts: Vec<(Vec<(u32, u32)>, bool)> = classes
            .par_chunks_mut(per * layer)
            .enumerate()
            .map(|(k, chunk)| {
                let z0 = (k * per) as u32;
                vbox.slab(z0..z0 + (chunk.len() / layer) as u32, chunk, &outside)
            })
            .collect();
        let mut surface = Vec::with_capacity(parts.iter().map(|p| p.0.len()).sum());
        let mut overlaps = false;
        for (s, o) in parts {
            surface.extend(s);
            overlaps |= o;
        }
        (surface, overlaps)
    };
    VolumeClasses {
        structure: id,
        lo,
        size,
        classes,
        surface,
        overlaps_itself,
    }
}

/// Cells a volume's box holds at least for its slabs to be classified on
/// several threads ([`classify_volume_where`]).
const PARALLEL_CELLS: usize = 1 << 20;

/// A volume's box in the grid: what each of its slabs reads.
struct VolumeBox<'a> {
    shape: &'a GridShape,
    scene: &'a Scene,
    tris: std::ops::Range<u32>,
    lo: [u32; 3],
    hi: [u32; 3],
    size: [u32; 3],
    /// The rows' axis.
    a: usize,
}

impl VolumeBox<'_> {
    /// Classifies the box's local z-layers `zs` into `classes` (theirs:
    /// local index minus the first layer's): returns the slab's surface
    /// pairs (global cell, triangle), sorted, and whether a winding number
    /// other than 0 and 1 was seen. With `zs` every layer, the volume.
    fn slab(
        &self,
        zs: std::ops::Range<u32>,
        classes: &mut [Class],
        outside: &(impl Fn(usize) -> bool + Sync),
    ) -> (Vec<(u32, u32)>, bool) {
        let (shape, scene, lo, hi, size, a) =
            (self.shape, self.scene, self.lo, self.hi, self.size, self.a);
        let layer = size[0] as usize * size[1] as usize;
        let offset = zs.start as usize * layer;
        let n_local = classes.len();
        let local = |x: u32, y: u32, z: u32| {
            ((x - lo[0]) + size[0] * ((y - lo[1]) + size[1] * (z - lo[2]))) as usize - offset
        };
        let layers = lo[2] + zs.start..lo[2] + zs.end;

        // Surface cells: (local cell, triangle) pairs, then a stable
        // counting sort by local cell. Local order (z, y, x) is global
        // order, and within a cell the triangles stay in id order.
        let mut pairs: Vec<(u32, u32, u32)> = Vec::new();
        for t in self.tris.clone() {
            shape.for_each_cell_xyz_of_triangle_in_layers(
                scene.triangle(t),
                (lo, hi),
                layers.clone(),
                |[x, y, z]| {
                    let g = shape.index(x, y, z);
                    if !outside(g) {
                        pairs.push((local(x, y, z) as u32, g as u32, t));
                    }
                },
            );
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
        drop(start);

        let (b, c) = ((a + 1) % 3, (a + 2) % 3);
        let (nb, nc) = (size[b], size[c]);
        // The slab's rows: those of its layers (z is b or c).
        let (rb, rc) = match (b, c) {
            (2, _) => (zs.clone(), 0..nc),
            (_, 2) => (0..nb, zs.clone()),
            _ => (0..nb, 0..nc),
        };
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
        for t in self.tris.clone() {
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
                .max(rb.start as f64);
            let max_b = p
                .iter()
                .map(|q| q[0])
                .fold(f64::NEG_INFINITY, f64::max)
                .floor()
                .min(rb.end as f64 - 1.0);
            let min_c = p
                .iter()
                .map(|q| q[1])
                .fold(f64::INFINITY, f64::min)
                .ceil()
                .max(rc.start as f64);
            let max_c = p
                .iter()
                .map(|q| q[1])
                .fold(f64::NEG_INFINITY, f64::max)
                .floor()
                .min(rc.end as f64 - 1.0);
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

        // Sweep each row that has crossings; rows without any are outside.
        // A cell's winding number is the sum over the crossings before its
        // centre; between two crossings it is one number for a run of
        // cells.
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
            let base = (row % nb) as usize * sb + (row / nb) as usize * sc - offset;
            let mut winding = 0i32;
            let mut ia = 0;
            for &(_, x, sign) in &crossings[k..end] {
                // The cells from `ia` whose centres are not past `x`.
                let stop = ia + centres[ia..].partition_point(|&centre| centre <= x);
                overlaps_itself |= stop > ia && !(0..=1).contains(&winding);
                if winding != 0 {
                    mark_inside(classes, base + ia * sa, stop - ia, sa);
                }
                ia = stop;
                winding += sign as i32;
            }
            if winding != 0 {
                overlaps_itself |= ia < centres.len() && winding != 1;
                mark_inside(classes, base + ia * sa, centres.len() - ia, sa);
            }
            k = end;
        }
        (surface, overlaps_itself)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use grid::{Aabb, Mesh};

    /// A volume's classes in slabs, on several threads, are its classes
    /// in one: boxes on and off the cell lattice, a tilted solid, one
    /// overlapping itself, cut off below a top.
    #[test]
    fn slabs_of_a_volume_classify_it_as_one_piece() {
        let bounds = Aabb::new(DVec3::ZERO, DVec3::new(4.0, 3.0, 2.0));
        let shape = GridShape::new(bounds, [48, 36, 24]);
        let stock = Mesh::cuboid(bounds.min, bounds.max);
        let tilted = {
            let mut m = Mesh::cuboid(DVec3::new(0.7, 0.4, 0.3), DVec3::new(3.1, 2.2, 1.6));
            for v in &mut m.positions {
                let (x, y) = (v.x - 2.0, v.y - 1.5);
                (v.x, v.y) = (2.0 + 0.9 * x - 0.3 * y, 1.5 + 0.3 * x + 0.9 * y);
                v.z += 0.2 * x;
            }
            m
        };
        let mut doubled = Mesh::cuboid(DVec3::new(0.5, 0.5, 0.25), DVec3::new(3.0, 2.0, 1.5));
        let other = Mesh::cuboid(DVec3::new(1.5, 1.0, 0.5), DVec3::new(3.5, 2.5, 1.9));
        let n = doubled.positions.len() as u32;
        doubled.positions.extend(&other.positions);
        doubled
            .triangles
            .extend(other.triangles.iter().map(|t| t.map(|i| i + n)));
        let mut scene = grid::Scene::new("slabs", stock, "stock").unwrap();
        scene
            .add_volume(
                Mesh::cuboid(DVec3::new(0.3, 0.2, -0.5), DVec3::new(3.4, 2.9, 1.25)),
                "on",
            )
            .unwrap();
        scene.add_volume(tilted, "tilted").unwrap();
        scene.add_volume(doubled, "doubled").unwrap();
        for id in 0..scene.structure_count() as u32 {
            for z_end in [24, 17] {
                let outside = |c: usize| c.is_multiple_of(97);
                let one = classify_volume_in_slabs(&shape, &scene, id, z_end, outside, Some(1));
                assert!(!one.surface.is_empty());
                assert_eq!(one.overlaps_itself, id == 3, "structure {id}");
                for slabs in [2, 5, 24] {
                    let got =
                        classify_volume_in_slabs(&shape, &scene, id, z_end, outside, Some(slabs));
                    assert_eq!(got, one, "structure {id}, z_end {z_end}, {slabs} slabs");
                }
            }
        }
    }
}
