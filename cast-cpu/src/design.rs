//! Signed distances to a design surface: how far each visible point of the
//! machined part lies from the part it should be — negative inside the
//! design (material cut that should have stayed: a gouge), positive
//! outside (material left: excess).
//!
//! An `obvhs` BVH over the design's triangles answers closest-point
//! queries (depth-first, the nearer child first, a subtree skipped once
//! its box lies no nearer than the best triangle so far; a query may start
//! from a hint, the previous pixel's triangle, which bounds the search
//! from the first step). The closest point on a triangle is found by its
//! Voronoi regions (vertex, edge, face), in f64; the sign is that of
//! `dot(p − q, n)` with `n` the angle-weighted pseudo-normal of the
//! feature `q` lies on (Bærentzen and Aanæs 2005: a face's normal, an
//! edge's two faces' sum, a vertex's faces weighted by their angles
//! there), which is exact for any point of a closed, consistently
//! oriented surface — what `grid::Mesh::validate` guarantees.
//!
//! We write the query ourselves: obvhs traverses rays, boxes and points
//! but has no nearest-primitive search. Its tree is re-laid for the query
//! as 32-byte nodes with siblings in one 64-byte line (a visit reads one
//! cache line); boxes are tested in f32 with a margin for the rounding,
//! each triangle's plane first (no nearer than the triangle).

use grid::glam::{DVec3, Vec3A};
use grid::{Camera, HitBuffer, Mesh};
use obvhs::aabb::Aabb as BAabb;
use obvhs::bvh2::Bvh2;
use std::sync::Mutex;

/// The point of the design nearest a query point.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Closest {
    /// Signed distance: negative inside the design, positive outside.
    pub distance: f64,
    /// The nearest point on the design's surface.
    pub point: DVec3,
    /// The design triangle it lies on (the mesh's index).
    pub triangle: u32,
}

/// Where on a triangle its closest point lies.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum Feature {
    Face,
    /// Corner 0, 1 or 2.
    Vertex(usize),
    /// Edge `k` runs from corner `k` to corner `(k + 1) % 3`.
    Edge(usize),
}

/// A node of the query's tree: its box, and its children's pair (inner:
/// `count` 0) or its first slot and slot count (a leaf). 32 bytes; the
/// device's query reads it as [`Node::words`] (`design.comp`'s `Node`,
/// checked against this layout by `cast-vulkan`'s layout test).
#[repr(C)]
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Node {
    /// The box's lower corner.
    pub min: [f32; 3],
    /// A leaf's slots; 0 for an inner node.
    pub count: u32,
    /// The box's upper corner.
    pub max: [f32; 3],
    /// A leaf's first slot, an inner node's pair of children.
    pub first: u32,
}

impl Node {
    /// The node's 32 bytes as words, in field order.
    pub fn words(&self) -> [u32; 8] {
        let [a, b, c] = self.min.map(f32::to_bits);
        let [d, e, f] = self.max.map(f32::to_bits);
        [a, b, c, self.count, d, e, f, self.first]
    }
}

/// The two children of an inner node, side by side in one 64-byte cache
/// line: a visit reads one line (obvhs's nodes are 48 bytes, a pair 96).
#[repr(C, align(64))]
#[derive(Clone, Copy, Default)]
struct Pair([Node; 2]);

/// A closed design surface ready for distance queries.
pub struct Design {
    /// The root (inner, or the only leaf).
    root: Option<Node>,
    /// The children of the inner nodes.
    pairs: Vec<Pair>,
    /// Nodes on the longest path from the root to a leaf.
    depth: u32,
    /// Each triangle's corners, in the tree's leaf order (a leaf's
    /// triangles side by side).
    corners: Vec<[DVec3; 3]>,
    /// The mesh's triangle index of each entry of `corners`.
    ids: Vec<u32>,
    /// The unit normal of each entry of `corners`.
    plane: Vec<DVec3>,
    /// By mesh triangle: the vertex indices.
    triangles: Vec<[u32; 3]>,
    /// By mesh triangle: the unit normal.
    face_normal: Vec<DVec3>,
    /// By mesh triangle: the triangle across edge `k`.
    across: Vec<[u32; 3]>,
    /// By vertex: the angle-weighted pseudo-normal.
    vertex_normal: Vec<DVec3>,
}

/// [`Design::device_tree`]'s buffers.
#[derive(Clone, Debug, PartialEq)]
pub struct DeviceTree {
    /// The nodes' words.
    pub nodes: Vec<[u32; 8]>,
    /// Per slot, the corners' coordinates.
    pub corners: Vec<[f64; 9]>,
    /// Per slot, the unit normal.
    pub planes: Vec<[f64; 3]>,
}

/// Scratch a thread reuses across queries.
#[derive(Default)]
pub struct Scratch {
    stack: Vec<(Node, f32)>,
}

/// obvhs's tree as [`Node`]s: the root, and each inner node's children as
/// one [`Pair`] (obvhs keeps siblings side by side: `first_index` and the
/// next).
fn compact(bvh: &Bvh2) -> (Option<Node>, Vec<Pair>, u32) {
    if bvh.nodes.is_empty() {
        return (None, Vec::new(), 0);
    }
    let node = |n: &obvhs::bvh2::node::Bvh2Node, first: u32| Node {
        min: n.aabb.min.to_array(),
        count: n.prim_count,
        max: n.aabb.max.to_array(),
        first,
    };
    let mut pairs = Vec::with_capacity(bvh.nodes.len() / 2);
    // (obvhs index of a node, where its compact copy is: pair and side,
    // or the root).
    let mut todo = vec![(0usize, None::<(usize, usize)>, 1u32)];
    let (mut top, mut depth) = (Node::default(), 0);
    while let Some((i, at, level)) = todo.pop() {
        let n = &bvh.nodes[i];
        depth = depth.max(level);
        let first = if n.prim_count > 0 {
            n.first_index
        } else {
            let p = pairs.len();
            pairs.push(Pair::default());
            let f = n.first_index as usize;
            todo.push((f, Some((p, 0)), level + 1));
            todo.push((f + 1, Some((p, 1)), level + 1));
            p as u32
        };
        match at {
            None => top = node(n, first),
            Some((p, side)) => pairs[p].0[side] = node(n, first),
        }
    }
    (Some(top), pairs, depth)
}

/// The point of segment `a`–`b` nearest `p`, and its parameter.
fn on_segment(p: DVec3, a: DVec3, b: DVec3) -> (DVec3, f64) {
    let ab = b - a;
    let l = ab.length_squared();
    let s = if l > 0.0 {
        ((p - a).dot(ab) / l).clamp(0.0, 1.0)
    } else {
        0.0
    };
    (a + ab * s, s)
}

/// The point of triangle `t` nearest `p` and the feature it lies on
/// (Voronoi regions of the corners, then of the edges, else the face).
fn on_triangle(p: DVec3, t: &[DVec3; 3]) -> (DVec3, Feature) {
    let [a, b, c] = *t;
    let (ab, ac, ap) = (b - a, c - a, p - a);
    let (d1, d2) = (ab.dot(ap), ac.dot(ap));
    if d1 <= 0.0 && d2 <= 0.0 {
        return (a, Feature::Vertex(0));
    }
    let bp = p - b;
    let (d3, d4) = (ab.dot(bp), ac.dot(bp));
    if d3 >= 0.0 && d4 <= d3 {
        return (b, Feature::Vertex(1));
    }
    let vc = d1 * d4 - d3 * d2;
    if vc <= 0.0 && d1 >= 0.0 && d3 <= 0.0 {
        return (a + ab * (d1 / (d1 - d3)), Feature::Edge(0));
    }
    let cp = p - c;
    let (d5, d6) = (ab.dot(cp), ac.dot(cp));
    if d6 >= 0.0 && d5 <= d6 {
        return (c, Feature::Vertex(2));
    }
    let vb = d5 * d2 - d1 * d6;
    if vb <= 0.0 && d2 >= 0.0 && d6 <= 0.0 {
        return (a + ac * (d2 / (d2 - d6)), Feature::Edge(2));
    }
    let va = d3 * d6 - d5 * d4;
    if va <= 0.0 && d4 - d3 >= 0.0 && d5 - d6 >= 0.0 {
        let w = (d4 - d3) / ((d4 - d3) + (d5 - d6));
        return (b + (c - b) * w, Feature::Edge(1));
    }
    let sum = va + vb + vc;
    if sum.partial_cmp(&0.0) != Some(std::cmp::Ordering::Greater) || !sum.is_finite() {
        // A sliver the regions cannot tell apart: its nearest edge.
        let mut best = (a, Feature::Vertex(0), f64::INFINITY);
        for k in 0..3 {
            let (q, _) = on_segment(p, t[k], t[(k + 1) % 3]);
            let d = (p - q).length_squared();
            if d < best.2 {
                best = (q, Feature::Edge(k), d);
            }
        }
        return (best.0, best.1);
    }
    let (v, w) = (vb / sum, vc / sum);
    (a + ab * v + ac * w, Feature::Face)
}

/// The unit normal of triangle `t` (zero for a degenerate one).
fn unit_normal(t: &[DVec3; 3]) -> DVec3 {
    (t[1] - t[0]).cross(t[2] - t[0]).normalize_or_zero()
}

impl Design {
    /// The design `mesh` (closed and outward: validate it first), its tree
    /// built with obvhs's medium preset.
    pub fn new(mesh: &Mesh) -> Design {
        let corners_of = |t: &[u32; 3]| t.map(|v| mesh.positions[v as usize]);
        let face_normal: Vec<DVec3> = mesh
            .triangles
            .iter()
            .map(|t| unit_normal(&corners_of(t)))
            .collect();
        // Angle-weighted vertex normals.
        let mut vertex_normal = vec![DVec3::ZERO; mesh.positions.len()];
        for (t, n) in mesh.triangles.iter().zip(&face_normal) {
            let c = corners_of(t);
            for k in 0..3 {
                let e1 = (c[(k + 1) % 3] - c[k]).normalize_or_zero();
                let e2 = (c[(k + 2) % 3] - c[k]).normalize_or_zero();
                let angle = e1.dot(e2).clamp(-1.0, 1.0).acos();
                vertex_normal[t[k] as usize] += *n * angle;
            }
        }
        // The triangle across each edge: edges keyed by their vertex pair.
        let mut edges: Vec<(u64, u32, u8)> = Vec::with_capacity(3 * mesh.triangles.len());
        for (i, t) in mesh.triangles.iter().enumerate() {
            for k in 0..3 {
                let (a, b) = (t[k], t[(k + 1) % 3]);
                let key = (u64::from(a.min(b)) << 32) | u64::from(a.max(b));
                edges.push((key, i as u32, k as u8));
            }
        }
        edges.sort_unstable();
        let mut across = vec![[u32::MAX; 3]; mesh.triangles.len()];
        for pair in edges.chunk_by(|x, y| x.0 == y.0) {
            if let [(_, t0, k0), (_, t1, k1)] = *pair {
                across[t0 as usize][k0 as usize] = t1;
                across[t1 as usize][k1 as usize] = t0;
            }
        }
        let boxes: Vec<BAabb> = mesh
            .triangles
            .iter()
            .map(|t| crate::ray::records::outward_box(&corners_of(t), 0.0))
            .collect();
        let bvh = if boxes.is_empty() {
            Bvh2::default()
        } else {
            obvhs::bvh2::builder::build_bvh2(
                &boxes,
                obvhs::BvhBuildParams::medium_build(),
                &mut Default::default(),
            )
        };
        let (root, pairs, depth) = compact(&bvh);
        let ids = bvh.primitive_indices.clone();
        let corners = ids
            .iter()
            .map(|&i| corners_of(&mesh.triangles[i as usize]))
            .collect();
        let plane = ids.iter().map(|&i| face_normal[i as usize]).collect();
        Design {
            root,
            pairs,
            depth,
            corners,
            ids,
            plane,
            triangles: mesh.triangles.clone(),
            face_normal,
            across,
            vertex_normal,
        }
    }

    /// Triangles of the design.
    pub fn triangle_count(&self) -> usize {
        self.triangles.len()
    }

    /// Nodes on the tree's longest path from the root to a leaf (a
    /// search's stack holds at most one more than this).
    pub fn depth(&self) -> u32 {
        self.depth
    }

    /// The pseudo-normal of `feature` of mesh triangle `t`.
    fn pseudo_normal(&self, t: u32, feature: Feature) -> DVec3 {
        let n = self.face_normal[t as usize];
        match feature {
            Feature::Face => n,
            Feature::Edge(k) => match self.across[t as usize][k] {
                u32::MAX => n,
                o => n + self.face_normal[o as usize],
            },
            Feature::Vertex(k) => self.vertex_normal[self.triangles[t as usize][k] as usize],
        }
    }

    /// The answer for `p` from slot `k`'s nearest point `q` on `feature`.
    fn answer(&self, p: DVec3, k: usize, q: DVec3, feature: Feature) -> Closest {
        let t = self.ids[k];
        let d = (p - q).length();
        let side = (p - q).dot(self.pseudo_normal(t, feature));
        Closest {
            distance: if side < 0.0 { -d } else { d },
            point: q,
            triangle: t,
        }
    }

    /// The point of the design nearest `p`, searching the tree. `None` for
    /// an empty design.
    pub fn closest(&self, p: DVec3, scratch: &mut Scratch) -> Option<Closest> {
        self.closest_slot(p, &[], scratch).map(|(c, _)| c)
    }

    /// [`Design::closest`] from hints (slots earlier queries returned, for
    /// points nearby), which bound the search from the start; also returns
    /// the answer's slot, the hint for the next point.
    pub fn closest_slot(
        &self,
        p: DVec3,
        hints: &[usize],
        scratch: &mut Scratch,
    ) -> Option<(Closest, usize)> {
        let root = self.root?;
        let mut best: Option<(usize, DVec3, Feature)> = None;
        let mut best_d2 = f64::INFINITY;
        // The boxes are tested in f32 against `p` rounded to f32: a box is
        // skipped only beyond the best distance grown by that rounding
        // (|p|·2⁻²³ covers it) and by f32's arithmetic (a relative 10⁻⁶),
        // so it never hides a nearer triangle.
        let pf = Vec3A::new(p.x as f32, p.y as f32, p.z as f32);
        let slack = p.abs().max_element() * f64::from(f32::EPSILON);
        let mut bound = f32::INFINITY;
        let box_d2 = |n: &Node| {
            let (lo, hi) = (Vec3A::from_array(n.min), Vec3A::from_array(n.max));
            let d = (lo - pf).max(pf - hi).max(Vec3A::ZERO);
            d.dot(d)
        };
        let test = |k: usize,
                    best: &mut Option<(usize, DVec3, Feature)>,
                    best_d2: &mut f64,
                    bound: &mut f32| {
            let t = &self.corners[k];
            // The triangle's plane is no nearer than the triangle.
            let h = (p - t[0]).dot(self.plane[k]);
            if h * h > *best_d2 {
                return;
            }
            let (q, f) = on_triangle(p, t);
            let d2 = (p - q).length_squared();
            if d2 < *best_d2 || best.is_none() {
                *best_d2 = d2;
                *best = Some((k, q, f));
                let grown = (d2.sqrt() + slack) * (1.0 + 1e-6);
                *bound = ((grown * grown) as f32) * (1.0 + 1e-6);
            }
        };
        for &k in hints.iter().filter(|&&k| k < self.corners.len()) {
            test(k, &mut best, &mut best_d2, &mut bound);
        }
        let stack = &mut scratch.stack;
        stack.clear();
        stack.push((root, box_d2(&root)));
        while let Some((node, d2)) = stack.pop() {
            if d2 > bound {
                continue;
            }
            if node.count > 0 {
                let first = node.first as usize;
                for k in first..first + node.count as usize {
                    test(k, &mut best, &mut best_d2, &mut bound);
                }
                continue;
            }
            let [l, r] = self.pairs[node.first as usize].0;
            let (dl, dr) = (box_d2(&l), box_d2(&r));
            // The nearer child on top, so it is searched first.
            let (near, far) = if dl <= dr {
                ((l, dl), (r, dr))
            } else {
                ((r, dr), (l, dl))
            };
            if far.1 <= bound {
                stack.push(far);
            }
            if near.1 <= bound {
                stack.push(near);
            }
        }
        let (k, q, f) = best?;
        Some((self.answer(p, k, q, f), k))
    }

    /// The tree as the device's query reads it (`cast_vulkan`'s
    /// `design.comp`): the nodes — the root, then each inner node's two
    /// children (pair `p` at `1 + 2p`), each as its words: `min` (f32
    /// bits), `count`, `max`, `first` — and per slot (the leaves' order)
    /// the triangle's corners and unit normal.
    pub fn device_tree(&self) -> DeviceTree {
        let words = Node::words;
        let mut nodes = Vec::with_capacity(1 + 2 * self.pairs.len());
        nodes.extend(self.root.iter().map(words));
        for p in &self.pairs {
            nodes.extend(p.0.iter().map(words));
        }
        DeviceTree {
            nodes,
            corners: self
                .corners
                .iter()
                .map(|t| {
                    let [a, b, c] = t.map(|v| v.to_array());
                    [a[0], a[1], a[2], b[0], b[1], b[2], c[0], c[1], c[2]]
                })
                .collect(),
            planes: self.plane.iter().map(|n| n.to_array()).collect(),
        }
    }

    /// The answer for `p` from slot `slot` (a slot [`Design::closest_slot`]
    /// or the device's query found nearest `p`).
    pub fn closest_at(&self, p: DVec3, slot: usize) -> Closest {
        let (q, f) = on_triangle(p, &self.corners[slot]);
        self.answer(p, slot, q, f)
    }

    /// The nearest point by testing every triangle (the reference the
    /// tree's answers are checked against).
    pub fn closest_brute_force(&self, p: DVec3) -> Option<Closest> {
        let mut best: Option<(usize, DVec3, Feature, f64)> = None;
        for (k, t) in self.corners.iter().enumerate() {
            let (q, f) = on_triangle(p, t);
            let d2 = (p - q).length_squared();
            if best.is_none_or(|b| d2 < b.3) {
                best = Some((k, q, f, d2));
            }
        }
        best.map(|(k, q, f, _)| self.answer(p, k, q, f))
    }

    /// [`Design::deviations`] with the nearest triangles found by
    /// `nearest` (the device's query: the slot nearest each point it is
    /// given, `u32::MAX` for none, any slot not in the design — a point
    /// the query left — answered here by the tree), the points and the
    /// answers made on `threads` threads.
    pub fn deviations_with<E>(
        &self,
        hits: &HitBuffer,
        camera: &Camera,
        threads: usize,
        nearest: impl FnOnce(&[[f64; 3]]) -> Result<Vec<u32>, E>,
    ) -> Result<Vec<f32>, E> {
        let w = (hits.width as usize).max(1);
        let pixels: Vec<usize> = (0..hits.len())
            .filter(|&k| hits.triangle[k] != u32::MAX)
            .collect();
        // Pieces of points handed out in turn: the ones a query leaves to
        // the host crowd together (a deep corner of the tree), and a
        // thread that took them all would be the wall.
        const PIECE: usize = 1024;
        let run = |work: &(dyn Fn(usize) + Sync)| {
            let next = std::sync::atomic::AtomicUsize::new(0);
            let pieces = pixels.len().div_ceil(PIECE);
            let go = || loop {
                let k = next.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
                if k >= pieces {
                    return;
                }
                work(k);
            };
            std::thread::scope(|s| {
                for _ in 1..threads.clamp(1, pieces.max(1)) {
                    s.spawn(go);
                }
                go();
            });
        };
        let points: Vec<Mutex<Vec<[f64; 3]>>> = pixels
            .chunks(PIECE)
            .map(|c| Mutex::new(Vec::with_capacity(c.len())))
            .collect();
        let frame = camera.frame();
        run(&|k| {
            let mut out = points[k].lock().unwrap_or_else(|e| e.into_inner());
            for &px in &pixels[k * PIECE..((k + 1) * PIECE).min(pixels.len())] {
                let ray = frame.ray(camera, (px % w) as u32, (px / w) as u32);
                out.push((ray.o + ray.d * f64::from(hits.t[px])).to_array());
            }
        });
        let points: Vec<[f64; 3]> = points
            .into_iter()
            .flat_map(|m| m.into_inner().unwrap_or_else(|e| e.into_inner()))
            .collect();
        let mut slots = nearest(&points)?;
        slots.resize(points.len(), u32::MAX - 1);
        let answers: Vec<Mutex<Vec<f32>>> = (0..points.len().div_ceil(PIECE))
            .map(|_| Mutex::new(Vec::new()))
            .collect();
        run(&|k| {
            let range = k * PIECE..((k + 1) * PIECE).min(points.len());
            let mut out = Vec::with_capacity(range.len());
            let mut scratch = Scratch::default();
            // The last slot found: the hint of a point left to the host.
            let mut last = usize::MAX;
            for (p, &slot) in points[range.clone()].iter().zip(&slots[range]) {
                let p = DVec3::from_array(*p);
                let c = match slot as usize {
                    s if s < self.corners.len() => Some((self.closest_at(p, s), s)),
                    _ if slot == u32::MAX && self.corners.is_empty() => None,
                    _ => {
                        let hint = [last];
                        let hints = if last < self.corners.len() {
                            &hint[..]
                        } else {
                            &[]
                        };
                        self.closest_slot(p, hints, &mut scratch)
                    }
                };
                out.push(c.map_or(f32::NAN, |(c, s)| {
                    last = s;
                    c.distance as f32
                }));
            }
            *answers[k].lock().unwrap_or_else(|e| e.into_inner()) = out;
        });
        let mut out = vec![f32::NAN; hits.len()];
        let answers = answers
            .into_iter()
            .flat_map(|m| m.into_inner().unwrap_or_else(|e| e.into_inner()));
        for (&px, a) in pixels.iter().zip(answers) {
            out[px] = a;
        }
        Ok(out)
    }

    /// The signed distance of every pixel's visible point of `hits` (seen
    /// through `camera`: the ray's origin plus `t` along it) to the
    /// design, in f32, NaN for a miss; on `threads` threads, a band of
    /// rows at a time, each query hinted by its left and upper neighbours'
    /// answers.
    pub fn deviations(&self, hits: &HitBuffer, camera: &Camera, threads: usize) -> Vec<f32> {
        let w = hits.width as usize;
        let mut out = vec![f32::NAN; hits.len()];
        const ROWS: usize = 4;
        let frame = camera.frame();
        let bands = Mutex::new(out.chunks_mut((w * ROWS).max(1)).enumerate());
        let work = || {
            let mut scratch = Scratch::default();
            // The slot each pixel of the row above found (MAX: none).
            let mut above = vec![usize::MAX; w];
            loop {
                let Some((b, chunk)) = bands.lock().unwrap_or_else(|e| e.into_inner()).next()
                else {
                    return;
                };
                above.fill(usize::MAX);
                for (r, row) in chunk.chunks_mut(w.max(1)).enumerate() {
                    let j = (b * ROWS + r) as u32;
                    let mut left = usize::MAX;
                    for (i, d) in row.iter_mut().enumerate() {
                        let k = j as usize * w + i;
                        if hits.triangle[k] == u32::MAX {
                            above[i] = usize::MAX;
                            continue;
                        }
                        let ray = frame.ray(camera, i as u32, j);
                        let p = ray.o + ray.d * f64::from(hits.t[k]);
                        let hints = [left, above[i]];
                        let hints = match (left, above[i]) {
                            (usize::MAX, usize::MAX) => &hints[..0],
                            (_, usize::MAX) => &hints[..1],
                            (usize::MAX, _) => &hints[1..],
                            (l, a) if l == a => &hints[..1],
                            _ => &hints[..],
                        };
                        if let Some((c, slot)) = self.closest_slot(p, hints, &mut scratch) {
                            *d = c.distance as f32;
                            left = slot;
                            above[i] = slot;
                        }
                    }
                }
            }
        };
        std::thread::scope(|s| {
            for _ in 1..threads.max(1) {
                s.spawn(work);
            }
            work();
        });
        out
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A small deterministic generator (xorshift) for the query points.
    struct Rng(u64);
    impl Rng {
        fn f(&mut self) -> f64 {
            self.0 ^= self.0 << 13;
            self.0 ^= self.0 >> 7;
            self.0 ^= self.0 << 17;
            (self.0 >> 11) as f64 / (1u64 << 53) as f64
        }
    }

    /// A closed, outward octahedron of radius 1 about the origin, each face
    /// split into four (convex, with edges and vertices of several kinds).
    fn octahedron() -> Mesh {
        let v = [
            DVec3::X,
            DVec3::Y,
            DVec3::Z,
            DVec3::NEG_X,
            DVec3::NEG_Y,
            DVec3::NEG_Z,
        ];
        let faces = [
            [0, 1, 2],
            [1, 3, 2],
            [3, 4, 2],
            [4, 0, 2],
            [1, 0, 5],
            [3, 1, 5],
            [4, 3, 5],
            [0, 4, 5],
        ];
        let mut m = Mesh::new(v.to_vec(), faces.to_vec());
        m = subdivide(m);
        m.validate("octahedron").unwrap().0
    }

    /// Each triangle into four by its edge midpoints (shared).
    fn subdivide(m: Mesh) -> Mesh {
        let mut pos = m.positions.clone();
        let mut mid = std::collections::HashMap::new();
        let mut at = |a: u32, b: u32, pos: &mut Vec<DVec3>| {
            *mid.entry((a.min(b), a.max(b))).or_insert_with(|| {
                pos.push((pos[a as usize] + pos[b as usize]) * 0.5);
                pos.len() as u32 - 1
            })
        };
        let mut tris = Vec::new();
        for [a, b, c] in m.triangles {
            let (ab, bc, ca) = (at(a, b, &mut pos), at(b, c, &mut pos), at(c, a, &mut pos));
            tris.extend([[a, ab, ca], [ab, b, bc], [ca, bc, c], [ab, bc, ca]]);
        }
        Mesh::new(pos, tris)
    }

    /// A non-convex closed surface: a 4 × 3 × 2 box with a notch 1.5 wide
    /// and 1 deep cut across its top (concave edges and vertices, where a
    /// wrong pseudo-normal gives the wrong sign): the U profile in (x, z)
    /// extruded along y.
    fn notched() -> Mesh {
        let profile = [
            (0.0, 0.0),
            (4.0, 0.0),
            (4.0, 2.0),
            (2.5, 2.0),
            (2.5, 1.0),
            (1.0, 1.0),
            (1.0, 2.0),
            (0.0, 2.0),
        ];
        // The profile's triangles, counter-clockwise in (x, z).
        let caps = [
            [0, 1, 4],
            [1, 2, 4],
            [2, 3, 4],
            [0, 4, 5],
            [0, 5, 6],
            [0, 6, 7],
        ];
        let (n, depth) = (profile.len() as u32, 3.0);
        let mut pos = Vec::new();
        for y in [0.0, depth] {
            for &(x, z) in &profile {
                pos.push(DVec3::new(x, y, z));
            }
        }
        let mut tris = Vec::new();
        for k in 0..n {
            let k1 = (k + 1) % n;
            tris.push([k, n + k1, k1]);
            tris.push([k, n + k, n + k1]);
        }
        for [a, b, c] in caps {
            tris.push([a, b, c]);
            tris.push([n + a, n + c, n + b]);
        }
        let (m, _) = Mesh::new(pos, tris).validate("notched").unwrap();
        assert!(m.signed_volume() > 0.0);
        assert!((m.signed_volume() - 6.5 * depth).abs() < 1e-12);
        m
    }

    /// Whether `p` lies inside the notched prism, by construction.
    fn inside_notched(p: DVec3) -> bool {
        let in_box = p.x > 0.0 && p.x < 4.0 && p.y > 0.0 && p.y < 3.0 && p.z > 0.0 && p.z < 2.0;
        let in_notch = p.x > 1.0 && p.x < 2.5 && p.z > 1.0;
        in_box && !in_notch
    }

    /// The tree's nearest point is the brute force's (the same distance,
    /// bitwise, and the same sign) for points near, far and on the
    /// surface, with and without a hint; the sign says inside exactly
    /// where the solid is, on convex and concave features alike.
    #[test]
    fn the_trees_distance_is_the_brute_forces_and_its_sign_is_inside() {
        for (name, mesh, inside) in [
            (
                "octahedron",
                octahedron(),
                (|p: DVec3| p.x.abs() + p.y.abs() + p.z.abs() < 1.0) as fn(DVec3) -> bool,
            ),
            ("notched", notched(), inside_notched as fn(DVec3) -> bool),
        ] {
            let d = Design::new(&mesh);
            let b = mesh.bounds();
            let mut rng = Rng(0x9e37_79b9_7f4a_7c15);
            let mut scratch = Scratch::default();
            let mut hint = None;
            for q in 0..4000 {
                let r = DVec3::new(rng.f(), rng.f(), rng.f());
                // Half the points in the box grown by a quarter, half
                // within 1e-3 of a random surface point.
                let p = if q % 2 == 0 {
                    b.min - (b.max - b.min) * 0.25 + (b.max - b.min) * 1.5 * r
                } else {
                    let t = &mesh.triangles[(rng.f() * mesh.triangles.len() as f64) as usize];
                    let (u, v) = (rng.f(), rng.f());
                    let (u, v) = if u + v > 1.0 {
                        (1.0 - u, 1.0 - v)
                    } else {
                        (u, v)
                    };
                    let [a, bb, c] = t.map(|i| mesh.positions[i as usize]);
                    a + (bb - a) * u + (c - a) * v + (r - 0.5) * 2e-3
                };
                let brute = d.closest_brute_force(p).unwrap();
                let hints: Vec<usize> = hint.into_iter().collect();
                let (tree, slot) = d.closest_slot(p, &hints, &mut scratch).unwrap();
                hint = Some(slot);
                assert_eq!(
                    tree.distance.abs(),
                    brute.distance.abs(),
                    "{name} {p:?}: tree {tree:?} brute {brute:?}"
                );
                if brute.distance.abs() > 1e-9 {
                    assert_eq!(brute.distance < 0.0, inside(p), "{name} {p:?}: {brute:?}");
                    assert_eq!(tree.distance < 0.0, inside(p), "{name} {p:?}: {tree:?}");
                }
                assert_eq!(d.closest(p, &mut scratch).unwrap().distance, tree.distance);
            }
        }
    }

    /// Exact answers where they are known: a face's interior, an edge, a
    /// corner of the octahedron and a concave corner of the notch.
    /// `Node::words` is the node's memory, word by word (what the device
    /// reads as its `Node`).
    #[test]
    fn node_words_are_its_bytes() {
        let n = Node {
            min: [1.0, -2.5, 3.25],
            count: 7,
            max: [4.0, 5.5, -6.0],
            first: 99,
        };
        assert_eq!(std::mem::size_of::<Node>(), 32);
        // SAFETY: a repr(C) struct of 4-byte fields, read as its 8 words.
        let raw: [u32; 8] = unsafe { std::mem::transmute(n) };
        assert_eq!(n.words(), raw);
    }

    #[test]
    fn known_nearest_points_and_distances() {
        let d = Design::new(&octahedron());
        let mut s = Scratch::default();
        let c = d.closest(DVec3::new(0.0, 0.0, 3.0), &mut s).unwrap();
        assert_eq!((c.distance, c.point), (2.0, DVec3::Z));
        let c = d.closest(DVec3::new(2.0, 2.0, 0.0), &mut s).unwrap();
        assert!(
            (c.point - DVec3::new(0.5, 0.5, 0.0)).length() < 1e-15,
            "{c:?}"
        );
        let c = d.closest(DVec3::splat(0.1), &mut s).unwrap();
        let exact = (1.0 - 0.3) / 3f64.sqrt();
        assert!((c.distance + exact).abs() < 1e-15, "{c:?}");
        let n = Design::new(&notched());
        // Above the notch's floor, between its walls: outside, 0.25 above
        // the floor (the walls are 0.5 away).
        let c = n.closest(DVec3::new(1.75, 1.5, 1.25), &mut s).unwrap();
        assert!((c.distance - 0.25).abs() < 1e-15, "{c:?}");
        // Inside the material, diagonally under the notch's concave
        // edge: that edge is nearest.
        let c = n.closest(DVec3::new(0.99, 1.5, 0.99), &mut s).unwrap();
        assert!((c.distance + 0.01 * 2f64.sqrt()).abs() < 1e-12, "{c:?}");
        assert!(
            (c.point - DVec3::new(1.0, 1.5, 1.0)).length() < 1e-12,
            "{c:?}"
        );
        assert!(Design::new(&Mesh::new(Vec::new(), Vec::new()))
            .closest(DVec3::ZERO, &mut s)
            .is_none());
    }

    /// A degenerate triangle (all corners on a line) gives the nearest
    /// point of its longest edge, never NaN.
    #[test]
    fn a_sliver_triangle_gives_its_nearest_edge_point() {
        let t = [DVec3::ZERO, DVec3::X, DVec3::X * 2.0];
        let (q, _) = on_triangle(DVec3::new(1.5, 1.0, 0.0), &t);
        assert_eq!(q, DVec3::new(1.5, 0.0, 0.0));
    }

    /// The per-pixel loop: every hit pixel's distance is the brute force's
    /// at its visible point; misses are NaN.
    #[test]
    fn deviations_of_a_hit_buffer_match_the_brute_force_per_pixel() {
        let mesh = octahedron();
        let d = Design::new(&mesh);
        let camera = Camera {
            width: 24,
            height: 16,
            eye: DVec3::new(0.3, -4.0, 0.5),
            target: DVec3::ZERO,
            ..Camera::default()
        };
        // A made-up hit buffer: every other pixel hits at t = 3.8 + small.
        let mut hits = HitBuffer::new(camera.width, camera.height);
        for k in 0..hits.len() {
            if k % 2 == 0 {
                hits.t[k] = 3.8 + (k % 7) as f32 * 0.01;
                hits.triangle[k] = 0;
            }
        }
        // The device's way: slots found elsewhere; some left to the host
        // (a slot past the design's), or too few given back.
        let with = |threads: usize, mode: usize| {
            let r: Result<Vec<f32>, ()> = d.deviations_with(&hits, &camera, threads, |pts| {
                let mut s: Vec<u32> = pts
                    .iter()
                    .enumerate()
                    .map(|(k, p)| match (mode, k % 3) {
                        (1, 0) => u32::MAX - 1,
                        _ => {
                            d.closest_slot(DVec3::from_array(*p), &[], &mut Scratch::default())
                                .unwrap()
                                .1 as u32
                        }
                    })
                    .collect();
                if mode == 2 {
                    s.truncate(s.len() / 2);
                }
                Ok(s)
            });
            r.unwrap()
        };
        for threads in [1, 3] {
            let dev = d.deviations(&hits, &camera, threads);
            for mode in 0..3 {
                let got = with(threads, mode);
                let same = got
                    .iter()
                    .zip(&dev)
                    .all(|(a, b)| a.to_bits() == b.to_bits());
                assert!(
                    same && got.len() == dev.len(),
                    "{threads} threads, mode {mode}"
                );
            }
            for k in 0..hits.len() {
                if k % 2 == 1 {
                    assert!(dev[k].is_nan());
                    continue;
                }
                let (i, j) = ((k % 24) as u32, (k / 24) as u32);
                let ray = camera.ray(i, j);
                let p = ray.o + ray.d * f64::from(hits.t[k]);
                let want = d.closest_brute_force(p).unwrap().distance as f32;
                assert_eq!(dev[k], want, "pixel {i},{j}");
            }
        }
    }
}
