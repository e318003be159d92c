//! Flattening of a grid into plain-old-data buffers shared by every caster
//! (CPU and GPU), in f32 or f64.
//!
//! Five buffers (thesis Fig. 13, with the triangle geometry de-duplicated and
//! the references split by use), and a bit per brick of cells for
//! empty-space skipping ([`Occupancy`]):
//!
//! | buffer | record | f32 | f64 |
//! | --- | --- | --- | --- |
//! | meta | [`GridMeta`] (one) | 80 B | 128 B |
//! | cells | [`CellRecord`] per cell: first reference, count | 8 B | 8 B |
//! | ref_tris | `u32` per cell reference: the global triangle id | 4 B | 4 B |
//! | ref_points | `[S; 3]` per cell reference: the reference point (clipped centroid) | 12 B | 24 B |
//! | triangles | [`TriRecord`] per scene triangle: vertices, facing normal, structure, flags, box coordinate, global id | 64 B | 120 B |
//! | occupancy | one bit per brick of 4³ cells ([`Occupancy`]) | 1/512 B a cell | same |
//!
//! Why this layout:
//! - the thesis stored the full triangle per reference; on `menger:5` at
//!   100³ that is 80 B × ~10⁷ references. Here a reference costs 16 B (f32)
//!   and the geometry is stored once, indexed by global triangle id;
//! - the triangle ids and the reference points are separate arrays: every
//!   ray reads the ids of each cell it visits, only secondary rays read a
//!   point, so the hot loop streams 4 bytes a reference instead of 16;
//! - a cell's references are contiguous and grouped by structure, and the
//!   cells' ranges are stored in Morton (Z-curve) order of the cells, so the
//!   cells a ray visits one after another have their references close
//!   together in memory (the linear order put y/z neighbours a row or a
//!   slab apart: a cache and TLB miss per cell).
//!
//! All records are `#[repr(C)]` without implicit padding (asserted at
//! compile time); the shader side reads them with scalar block layout.

use crate::geom::reference_point;
use crate::grid::CellRefs;
use crate::{GridShape, Real, Scene};
use bytemuck::{Pod, Zeroable};

/// Grid metadata.
#[repr(C)]
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct GridMeta<S> {
    /// Lower corner of the grid box.
    pub origin: [S; 3],
    /// Upper corner of the grid box.
    pub max: [S; 3],
    /// Edge lengths of one cell.
    pub cell_size: [S; 3],
    /// Reciprocal edge lengths.
    pub inv_cell_size: [S; 3],
    /// Cells per axis.
    pub dims: [u32; 3],
    /// Number of cells.
    pub n_cells: u32,
    /// Number of references.
    pub n_refs: u32,
    /// Number of triangles.
    pub n_triangles: u32,
    /// Number of structures.
    pub n_structures: u32,
    /// log2 of the occupancy bricks' edge in cells ([`Occupancy::shift`]).
    pub occ_shift: u32,
}

/// One cell: its references are `refs[first .. first + count]`.
#[repr(C)]
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default, Pod, Zeroable)]
pub struct CellRecord {
    /// Index of the first reference.
    pub first: u32,
    /// Number of references.
    pub count: u32,
}

/// Which bricks of `2^shift` cells per axis hold a cell with references:
/// one bit per brick. A walk that enters an empty brick leaves it in one
/// step instead of visiting (and reading the record of) each of its cells —
/// on `menger:5` at 200³ the rays walk 10.9 cells for 1.8 surface cells.
/// The bits are a conservative summary: a set bit may cover only empty
/// cells (never the reverse), so a grid whose cells lost references stays
/// correct with its old bits.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Occupancy {
    /// log2 of the brick edge in cells.
    pub shift: u32,
    /// Bricks per axis.
    pub dims: [u32; 3],
    /// Bit `b % 64` of word `b / 64` is brick `b = bx + dx·(by + dy·bz)`.
    pub bits: Vec<u64>,
}

impl Occupancy {
    /// The brick edge of [`FlatGrid`]s: 4 cells (64 cells a brick; 16 KB of
    /// bits at 200³, which stays in the first-level cache).
    pub const SHIFT: u32 = 2;

    /// The bricks of a grid of `dims` cells with `cells` (linear order;
    /// cells past its end hold nothing: `&[]` gives no brick occupied).
    pub fn new(dims: [u32; 3], cells: &[CellRecord], shift: u32) -> Self {
        use rayon::prelude::*;
        let b = dims.map(|d| d.div_ceil(1 << shift));
        let n = b[0] as usize * b[1] as usize * b[2] as usize;
        let (nx, ny) = (dims[0] as usize, dims[1] as usize);
        let side = 1u32 << shift;
        // A word of bits on a worker: each of its bricks' cells looked at.
        let bits = (0..n.div_ceil(64))
            .into_par_iter()
            .with_min_len(16)
            .map(|w| {
                let mut word = 0u64;
                for k in 0..(n - 64 * w).min(64) {
                    let brick = 64 * w + k;
                    let (bx, by, bz) = (
                        brick % b[0] as usize,
                        (brick / b[0] as usize) % b[1] as usize,
                        brick / (b[0] as usize * b[1] as usize),
                    );
                    let lo = [bx, by, bz].map(|v| (v as u32) << shift);
                    let hi = [0, 1, 2].map(|a| (lo[a] + side).min(dims[a]));
                    let occupied = (lo[2]..hi[2]).any(|z| {
                        (lo[1]..hi[1]).any(|y| {
                            let row = nx * (y as usize + ny * z as usize);
                            cells
                                .get(row + lo[0] as usize..row + hi[0] as usize)
                                .is_some_and(|r| r.iter().any(|c| c.count > 0))
                        })
                    });
                    word |= u64::from(occupied) << k;
                }
                word
            })
            .collect();
        Occupancy {
            shift,
            dims: b,
            bits,
        }
    }

    #[inline(always)]
    fn brick(&self, cell: [u32; 3]) -> usize {
        let [x, y, z] = cell.map(|v| (v >> self.shift) as usize);
        x + self.dims[0] as usize * (y + self.dims[1] as usize * z)
    }

    /// Marks the brick of `cell` occupied; returns the index of the word
    /// that holds its bit.
    pub fn mark(&mut self, cell: [u32; 3]) -> usize {
        let b = self.brick(cell);
        self.bits[b / 64] |= 1 << (b % 64);
        b / 64
    }

    /// Whether the brick of `cell` may hold references.
    #[inline(always)]
    pub fn occupied(&self, cell: [u32; 3]) -> bool {
        let b = self.brick(cell);
        self.bits[b / 64] >> (b % 64) & 1 != 0
    }
}

/// One triangle of the scene. What the casters' same-side test and their
/// grouping by structure read comes first (`v0`, `normal`, `structure`,
/// `flags`: one 32-byte memory sector in f32), the rest after.
#[repr(C)]
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct TriRecord<S: Real> {
    /// First vertex.
    pub v0: [S; 3],
    /// Unit normal pointing out of the subtraction volume the triangle
    /// bounds (inward for the stock, which counts as an inverted volume).
    pub normal: [S; 3],
    /// Structure id (0 = stock).
    pub structure: u32,
    /// `TRI_FLAG_*` bits.
    pub flags: u32,
    /// Second vertex.
    pub v1: [S; 3],
    /// Third vertex.
    pub v2: [S; 3],
    /// With [`TRI_FLAG_BOX`]: the coordinate of the structure's box on the
    /// far side from this triangle's face, along the face's axis (the
    /// triangle itself spans the face: the box is its in-plane extent
    /// times [its face coordinate, `opposite`]); else zero.
    pub opposite: S,
    /// Global triangle id.
    pub id: u32,
    /// Explicit padding (f64), zero.
    pub _pad: S::TriPad,
}

/// [`TriRecord::flags`] bit: a stock triangle.
pub const TRI_FLAG_STOCK: u32 = 1;
/// [`TriRecord::flags`] bit: the triangle's structure is an axis-aligned
/// box ([`crate::StructureInfo::is_box`]) and this triangle spans one of
/// its faces: [`TriRecord::box_of`] gives the box exactly, and whether a
/// point is inside the structure is three pairs of comparisons.
pub const TRI_FLAG_BOX: u32 = 2;

impl<S: Real> TriRecord<S> {
    /// A record of the vertices alone (zero normal, structure 0, no flags,
    /// id 0): for tests of the triangle tests, which read nothing else.
    pub fn bare(v0: [S; 3], v1: [S; 3], v2: [S; 3]) -> Self {
        TriRecord {
            v0,
            normal: [S::ZERO; 3],
            structure: 0,
            flags: 0,
            v1,
            v2,
            opposite: S::ZERO,
            id: 0,
            _pad: Default::default(),
        }
    }

    /// With [`TRI_FLAG_BOX`]: the structure's box `(lo, hi)` in this
    /// precision, from the triangle and [`TriRecord::opposite`] (min and
    /// max only: exact).
    pub fn box_of(&self) -> ([S; 3], [S; 3]) {
        let a = box_axis(&self.normal);
        let mut lo = [S::ZERO; 3];
        let mut hi = [S::ZERO; 3];
        for k in 0..3 {
            let (x, y, z) = (self.v0[k], self.v1[k], self.v2[k]);
            lo[k] = x.min(y).min(z);
            hi[k] = x.max(y).max(z);
        }
        lo[a] = self.v0[a].min(self.opposite);
        hi[a] = self.v0[a].max(self.opposite);
        (lo, hi)
    }

    /// With [`TRI_FLAG_BOX`]: whether the structure contains `p` in the
    /// counting sense (a volume's inside; the stock's outside), or `None`
    /// on the box's boundary, where the comparisons cannot tell.
    pub fn box_contains(&self, p: [S; 3]) -> Option<bool> {
        let (lo, hi) = self.box_of();
        let mut inside = true;
        for k in 0..3 {
            if p[k] < lo[k] || p[k] > hi[k] {
                return Some(self.flags & TRI_FLAG_STOCK != 0);
            }
            inside &= p[k] > lo[k] && p[k] < hi[k];
        }
        inside.then_some(self.flags & TRI_FLAG_STOCK == 0)
    }
}

/// The axis of an axis-aligned unit normal: its largest component.
fn box_axis<S: Real>(n: &[S; 3]) -> usize {
    let (x, y, z) = (n[0].abs(), n[1].abs(), n[2].abs());
    if x >= y && x >= z {
        0
    } else if y >= z {
        1
    } else {
        2
    }
}

macro_rules! pod {
    ($($t:ty = $size:expr),* $(,)?) => {$(
        // SAFETY: repr(C), every field is Pod, and the size assertion below
        // proves there is no implicit padding.
        unsafe impl Zeroable for $t {}
        unsafe impl Pod for $t {}
        const _: () = assert!(std::mem::size_of::<$t>() == $size);
    )*};
}
pod!(
    GridMeta<f32> = 80,
    GridMeta<f64> = 128,
    TriRecord<f32> = 64,
    TriRecord<f64> = 120,
);
const _: () = assert!(std::mem::size_of::<CellRecord>() == 8);

/// The flattened grid in precision `S`.
#[derive(Clone, Debug, PartialEq)]
pub struct FlatGrid<S: Real> {
    /// Metadata.
    pub meta: GridMeta<S>,
    /// Cells, linear index `x + nx·(y + ny·z)`.
    pub cells: Vec<CellRecord>,
    /// Triangle id per reference: contiguous per cell, grouped by structure,
    /// cells stored in Morton order.
    pub ref_tris: Vec<u32>,
    /// Reference point per reference (same indexing as `ref_tris`).
    pub ref_points: Vec<[S; 3]>,
    /// Triangles by global id.
    pub triangles: Vec<TriRecord<S>>,
    /// The bricks of cells with references (empty-space skipping); keep it
    /// in step with `cells` ([`FlatGrid::validate`] checks it).
    pub occupancy: Occupancy,
    /// Host only, not a buffer: [`FlatGrid::update`]'s pool (`None`: each
    /// cell's range holds its references exactly).
    pub pool: Option<Pool>,
}

/// The reference buffers as [`FlatGrid::update`] keeps them: each cell
/// owns `reserve[c]` entries from its `first`, its `count` references
/// first; past them the entries keep references the cell had before
/// (lists shrink and grow back as a playback goes back and forth: their
/// points come back without clipping).
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Pool {
    /// Per cell, the entries it owns (at least its count).
    pub reserve: Vec<u32>,
    /// Their sum: the entries not owned are unused.
    pub reserved: usize,
    /// No list moved since the pool was made from a flattened grid or
    /// compacted: the entries lie as [`FlatGrid::compact`] puts them (cells
    /// in Morton order, none unused), which then has nothing to do.
    pub ordered: bool,
}

/// A changed cell's list in [`FlatGrid::update`]: where the entries it
/// owned were (first, count), where its new list goes.
struct Move {
    cell: usize,
    from: (usize, usize),
    to: usize,
}

/// A buffer's start, written by [`FlatGrid::update`]'s threads at
/// disjoint places.
struct Shared<T>(*mut T);

// SAFETY: the threads write disjoint entries and read only what no other
// thread writes ([`FlatGrid::update`]'s moves, [`FlatGrid::compact`]'s
// cell records).
unsafe impl<T: Send> Sync for Shared<T> {}

/// A pool with up to this many unused entries is never compacted
/// ([`FlatGrid::update`]).
pub const POOL_SLACK: usize = 4096;

/// What [`FlatGrid::update`] did.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct FlatUpdate {
    /// Cells whose references were written.
    pub cells: usize,
    /// Of them, those appended to the pool (the rest were written over
    /// their own ranges).
    pub appended: usize,
    /// Triangle records appended (the scene's new triangles).
    pub triangles: usize,
    /// Reference points computed (clipped): those of references no entry
    /// of their cell held.
    pub clipped: usize,
    /// Whether the buffers were flattened again whole instead (another
    /// grid, or a scene with fewer triangles).
    pub flattened: bool,
    /// Whether the pool was compacted (its unused entries past half).
    pub compacted: bool,
}

fn arr<S: Real>(v: glam::DVec3) -> [S; 3] {
    [S::from_f64(v.x), S::from_f64(v.y), S::from_f64(v.z)]
}

/// The record of scene triangle `id`, rounded to `S`.
pub fn tri_record<S: Real>(scene: &Scene, id: u32) -> TriRecord<S> {
    let t = scene.triangle(id);
    let structure = scene.structure_of(id);
    let info = &scene.structures()[structure as usize];
    let mut flags = if structure == 0 { TRI_FLAG_STOCK } else { 0 };
    let mut opposite = S::ZERO;
    if info.is_box {
        // The face's axis; the far side of the box along it.
        let a = box_axis(&scene.normal(id).to_array());
        let (lo, hi) = (info.bounds.min[a], info.bounds.max[a]);
        flags |= TRI_FLAG_BOX;
        opposite = S::from_f64(if t[0][a] == lo { hi } else { lo });
    }
    TriRecord {
        v0: arr(t[0]),
        v1: arr(t[1]),
        v2: arr(t[2]),
        normal: arr(scene.facing_normal(id)),
        structure,
        id,
        flags,
        opposite,
        _pad: Default::default(),
    }
}

/// The reference point of triangle `t` in cell box `cell`
/// ([`crate::geom::reference_point`]: the centre of its box face clipped to
/// the cell where its structure is a box, else its clipped centroid),
/// computed in f64, rounded to `S`.
pub fn ref_point<S: Real>(scene: &Scene, t: u32, cell: &crate::Aabb) -> [S; 3] {
    let v = scene.triangle(t);
    arr(reference_point(v, face_of(scene, t, &v).as_ref(), cell))
}

/// The face of its box that triangle `t` spans, flat along the face's
/// axis, where its structure is a box ([`crate::StructureInfo::is_box`]).
/// Asked per reference, not kept per triangle: a job's millions of
/// triangles are rarely boxes' (a table of them cost a replay's every
/// rebuild hundreds of megabytes).
pub fn box_face(scene: &Scene, t: u32) -> Option<crate::Aabb> {
    face_of(scene, t, &scene.triangle(t))
}

/// [`box_face`] of triangle `t` with vertices `v`.
#[inline]
fn face_of(scene: &Scene, t: u32, v: &[glam::DVec3; 3]) -> Option<crate::Aabb> {
    let info = &scene.structures()[scene.structure_of(t) as usize];
    if !info.is_box {
        return None;
    }
    // The axis along which the triangle is flat (its normal's: the
    // triangle spans a face).
    let a = (0..3).find(|&a| v[0][a] == v[1][a] && v[0][a] == v[2][a])?;
    let c = v[0][a];
    let (mut lo, mut hi) = (info.bounds.min, info.bounds.max);
    lo[a] = c;
    hi[a] = c;
    Some(crate::Aabb::new(lo, hi))
}

/// Where triangle `t` is among a cell's references `refs` (`sorted`: in
/// ascending order, searched by halves; else scanned).
#[inline]
pub fn find_ref(refs: &[u32], sorted: bool, t: u32) -> Option<usize> {
    if sorted {
        refs.binary_search(&t).ok()
    } else {
        refs.iter().position(|&r| r == t)
    }
}

/// The cells of a grid in Morton (Z-curve) order of their coordinates
/// (codes interleave x in bit 0, then y, then z).
///
/// A descent of the implicit octree over the enclosing power-of-two cube
/// that skips every subcube outside the grid: `O(cells)`, where walking
/// every code of the cube costs its volume (regression: a 529 × 386 × 41
/// job's grid walked 2³⁰ codes, 4 s of its 5.3 s flattening).
pub fn morton_order(dims: [u32; 3]) -> Vec<u32> {
    use rayon::prelude::*;
    let bits = dims
        .iter()
        .map(|&d| 32 - (d.max(1) - 1).leading_zeros())
        .max()
        .unwrap_or(0);
    if dims.contains(&0) {
        return Vec::new();
    }
    // The subcubes a few levels down, in code order, each descended on a
    // worker (the order is their orders one after another).
    let mut tops = vec![([0u32; 3], 1u32 << bits)];
    while tops.len() < MORTON_SUBCUBES && tops[0].1 > 1 {
        tops = tops
            .iter()
            .flat_map(|&(c, side)| children(c, side / 2, dims))
            .collect();
    }
    // A full 8³ block's cells relative to its first, in code order.
    let block: Vec<u32> = (0..512u32)
        .map(|k| {
            let [x, y, z] = deinterleave(k);
            x + dims[0] * (y + dims[1] * z)
        })
        .collect();
    tops.par_iter()
        .flat_map_iter(|&(c, side)| {
            let mut out = Vec::new();
            morton_into(c, side, dims, &block, &mut out);
            out
        })
        .collect()
}

/// Subcubes [`morton_order`] hands out to workers (at least).
const MORTON_SUBCUBES: usize = 512;

/// The coordinates whose Morton code is `k` (x in bit 0, then y, then z).
fn deinterleave(k: u32) -> [u32; 3] {
    let k = u64::from(k);
    let mut p = [0u32; 3];
    for b in 0..11 {
        for (a, q) in p.iter_mut().enumerate() {
            *q |= (((k >> (3 * b + a)) & 1) as u32) << b;
        }
    }
    p
}

/// The children of the subcube at corner `c` with side `2·h` that meet a
/// grid of `dims` cells, in code order.
fn children(c: [u32; 3], h: u32, dims: [u32; 3]) -> impl Iterator<Item = ([u32; 3], u32)> {
    (0..8u32).filter_map(move |k| {
        let child = [
            c[0] + (k & 1) * h,
            c[1] + ((k >> 1) & 1) * h,
            c[2] + ((k >> 2) & 1) * h,
        ];
        (child[0] < dims[0] && child[1] < dims[1] && child[2] < dims[2]).then_some((child, h))
    })
}

/// The cells of the subcube at corner `c` with side `side` (a power of
/// two) in a grid of `dims`, appended to `out` in code order: a subcube
/// inside the grid by its 8³ blocks (`block`: a block's cells from its
/// first, in code order), one across the grid's end by its children.
fn morton_into(c: [u32; 3], side: u32, dims: [u32; 3], block: &[u32], out: &mut Vec<u32>) {
    if (0..3).all(|a| c[a] + side <= dims[a]) {
        let at = |p: [u32; 3]| p[0] + dims[0] * (p[1] + dims[1] * p[2]);
        if side <= 8 {
            let first = at(c);
            let n = (side * side * side) as usize;
            out.extend(block[..n].iter().map(|&o| first + o));
        } else {
            let blocks = (side / 8).pow(3);
            for j in 0..blocks {
                let d = deinterleave(j);
                let first = at([0, 1, 2].map(|a| c[a] + 8 * d[a]));
                out.extend(block.iter().map(|&o| first + o));
            }
        }
        return;
    }
    for (child, h) in children(c, side / 2, dims) {
        morton_into(child, h, dims, block, out);
    }
}

/// A piece of [`pieces`]: its range of the order, and its entries.
type Piece<'a, S> = (std::ops::Range<usize>, &'a mut [u32], &'a mut [[S; 3]]);

/// Cells a chunk of [`FlatGrid::new`]'s running sums takes.
const SCAN_CHUNK: usize = 1 << 15;

/// The running sum before each [`SCAN_CHUNK`] of `counts` (each chunk's
/// total on every thread), and the sum of all: a parallel scan's first
/// half, each chunk then summed on from its base.
fn chunk_bases(counts: &[u32]) -> (Vec<u32>, u32) {
    use rayon::prelude::*;
    let mut base: Vec<u32> = counts
        .par_chunks(SCAN_CHUNK)
        .map(|ch| ch.iter().sum())
        .collect();
    let mut acc = 0u32;
    for b in &mut base {
        (*b, acc) = (acc, acc + *b);
    }
    (base, acc)
}

/// The reference buffers `tris` and `points` cut into contiguous pieces
/// along the Morton order of the cells, each holding about equally many
/// entries (`starts`: each cell's first entry, in that order; a job's
/// references crowd into the cells of its floors), several per worker so
/// that the work-stealing pool evens them out: each piece's range of the
/// order, and its entries.
fn pieces<'a, S>(
    starts: &[u32],
    tris: &'a mut [u32],
    points: &'a mut [[S; 3]],
) -> Vec<Piece<'a, S>> {
    let total = tris.len();
    let target = total.div_ceil(8 * rayon::current_num_threads()).max(1);
    let mut out = Vec::new();
    let (mut t_rest, mut p_rest) = (tris, points);
    let (mut start, mut at) = (0, 0);
    while start < starts.len() {
        // The first cell starting at or past the next cut ends the piece.
        let cut = (at + target).min(total);
        let end = if cut >= total {
            starts.len()
        } else {
            (start + 1).max(starts.partition_point(|&s| (s as usize) < cut))
        };
        let stop = starts.get(end).map_or(total, |&s| s as usize);
        let (t, t_tail) = std::mem::take(&mut t_rest).split_at_mut(stop - at);
        let (p, p_tail) = std::mem::take(&mut p_rest).split_at_mut(stop - at);
        (t_rest, p_rest) = (t_tail, p_tail);
        out.push((start..end, t, p));
        (start, at) = (end, stop);
    }
    out
}

impl<S: Real> GridMeta<S> {
    /// The metadata of a grid of `shape` holding the given counts.
    pub fn new(shape: &GridShape, n_refs: u32, n_triangles: u32, n_structures: u32) -> Self {
        GridMeta {
            origin: arr(shape.bounds.min),
            max: arr(shape.bounds.max),
            cell_size: arr(shape.cell_size),
            inv_cell_size: arr(1.0 / shape.cell_size),
            dims: shape.dims,
            n_cells: shape.cell_count() as u32,
            n_refs,
            n_triangles,
            n_structures,
            occ_shift: Occupancy::SHIFT,
        }
    }

    /// Whether f32 resolves this grid (its coordinates rounded to f32): the
    /// spacing of f32 numbers at the grid's largest coordinate is below
    /// 2⁻¹² of its smallest cell edge (12 bits to place a vertex within a
    /// cell). Far from the origin it is not — at 10⁴ with 0.1 cells one ulp
    /// is 1 % of a cell and vertices move by it when rounded — and an
    /// adaptive cast goes to f64 for the whole frame: the near-tie test
    /// cannot see geometry that rounding already moved.
    pub fn f32_resolves(&self) -> bool {
        let f = |x: S| x.to_f64() as f32;
        let big = self
            .origin
            .iter()
            .chain(self.max.iter())
            .fold(0.0f32, |m, &x| m.max(f(x).abs())) as f64;
        let cell = self
            .cell_size
            .iter()
            .fold(f32::INFINITY, |m, &x| m.min(f(x))) as f64;
        f32::EPSILON as f64 * big <= cell * (1.0 / 4096.0)
    }
}

impl<S: Real> FlatGrid<S> {
    /// Flattens `grid` (a plain or classified grid built over `scene`),
    /// computing every reference point in f64 before rounding. Parallel
    /// over cells.
    pub fn new(scene: &Scene, grid: &(impl CellRefs + ?Sized)) -> Self {
        Self::build(scene, grid, None)
    }

    /// [`FlatGrid::new`] of a grid that changed since `prev` flattened it
    /// (volumes added, triangles appended to the scene): the reference
    /// point of a triangle that a cell referenced already comes from
    /// `prev` instead of being clipped again (clipping is most of
    /// flattening), so the result is `new`'s, bitwise, in a fraction of its
    /// time. A `prev` over another grid box or resolution, or whose
    /// triangles are not the scene's first ones, is not used.
    pub fn renew(prev: &Self, scene: &Scene, grid: &(impl CellRefs + ?Sized)) -> Self {
        Self::build(scene, grid, Some(prev))
    }

    /// Brings the buffers up to date with `grid` in place, where only the
    /// cells `changed` (a superset of those whose references changed, as
    /// the classification's change lists give them, in any order, a cell
    /// perhaps more than once) differ from what
    /// `self` flattened, and the scene only gained triangles: the work is
    /// the changed cells', not the grid's (what [`FlatGrid::renew`] walks).
    ///
    /// The reference buffers become a [`Pool`]: a cell whose references
    /// fit the entries it owns is rewritten there (those past its list
    /// keep what they held), a larger one moves past the end with room to
    /// grow; `meta.n_refs` counts the references in use. A reference point
    /// the cell's entries hold already is kept (going back and forth along
    /// a program, lists shrink and grow back: nothing is clipped again), a
    /// new one is computed as `new` computes it, so every cell's references
    /// and points are `new`'s, bitwise, and casts are too (casters read a
    /// cell's range, not where it lies). Once the entries no cell owns pass
    /// half the pool it is compacted (cells in Morton order again); on a
    /// scene with fewer triangles, or another grid, the buffers are
    /// flattened again ([`FlatGrid::renew`]).
    pub fn update(
        &mut self,
        scene: &Scene,
        grid: &(impl CellRefs + ?Sized),
        changed: &[u32],
    ) -> FlatUpdate {
        use rayon::prelude::*;
        let shape = *grid.shape();
        let same_grid = (self.meta.dims, self.meta.origin, self.meta.cell_size)
            == (
                shape.dims,
                arr::<S>(shape.bounds.min),
                arr::<S>(shape.cell_size),
            );
        let mut stats = FlatUpdate::default();
        if !same_grid || scene.triangle_count() < self.triangles.len() {
            *self = Self::renew(self, scene, grid);
            stats.flattened = true;
            return stats;
        }
        // Triangles new to the scene.
        let have = self.triangles.len() as u32;
        let added: Vec<TriRecord<S>> = (have..scene.triangle_count() as u32)
            .into_par_iter()
            .map(|id| tri_record(scene, id))
            .collect();
        stats.triangles = added.len();
        self.triangles.extend(added);
        let mut pool = self.pool.take().unwrap_or_else(|| Pool {
            reserve: self.cells.iter().map(|c| c.count).collect(),
            reserved: self.cells.iter().map(|c| c.count as usize).sum(),
            ordered: true,
        });
        // Where each changed cell's list goes (its own entries where it
        // fits, else past the end with room to grow: the old entries let
        // go), decided in order; then every list written on all threads.
        // Each cell once (a cell twice would be two moves of one list).
        let unique;
        let changed = if changed.windows(2).all(|w| w[0] < w[1]) {
            changed
        } else {
            let mut v = changed.to_vec();
            v.sort_unstable();
            v.dedup();
            unique = v;
            &unique[..]
        };
        // Which of them differ from what the cell holds (the lists
        // compared on every thread: a far jump changes millions of cells),
        // and their new lengths.
        let this = &*self;
        let lens: Vec<Option<u32>> = changed
            .par_iter()
            .with_min_len(1024)
            .map(|&c| {
                let refs = grid.cell_refs(c as usize);
                (refs != this.cell_tris(c as usize)).then_some(refs.len() as u32)
            })
            .collect();
        let mut moves: Vec<Move> = Vec::new();
        let mut end = self.ref_tris.len();
        let mut in_use = self.meta.n_refs as usize;
        for (&c, len) in changed.iter().zip(lens) {
            let Some(len) = len else {
                continue;
            };
            let (c, len) = (c as usize, len as usize);
            let old = self.cells[c];
            let from = (old.first as usize, pool.reserve[c] as usize);
            let to = if len <= from.1 {
                // Over the cell's own entries: those past the new list
                // keep what they held.
                from.0
            } else {
                // A cell's list grows a volume at a time as a job plays:
                // a quarter more room than it needs.
                stats.appended += 1;
                pool.ordered = false;
                let room = len + len / 4 + 4;
                pool.reserved = pool.reserved + room - from.1;
                pool.reserve[c] = room as u32;
                end += room;
                end - room
            };
            moves.push(Move { cell: c, from, to });
            in_use = in_use + len - old.count as usize;
            self.cells[c] = CellRecord {
                first: to as u32,
                count: len as u32,
            };
            if len > 0 {
                self.occupancy.mark(shape.coords(c));
            }
        }
        stats.cells = moves.len();
        self.ref_tris.resize(end, 0);
        self.ref_points.resize(end, [S::ZERO; 3]);
        let tris = Shared(self.ref_tris.as_mut_ptr());
        let points = Shared(self.ref_points.as_mut_ptr());
        let (tris, points) = (&tris, &points);
        stats.clipped = moves
            .par_iter()
            .with_min_len(64)
            .map_init(Vec::new, |pts: &mut Vec<[S; 3]>, m| {
                let refs = grid.cell_refs(m.cell);
                // SAFETY: `from` is the entries this cell owned before this
                // update (its own range, or one it let go that no cell is
                // given): no other move writes there, and this one writes
                // only after it has read them.
                let (old, old_points) = unsafe {
                    (
                        std::slice::from_raw_parts(tris.0.add(m.from.0), m.from.1),
                        std::slice::from_raw_parts(points.0.add(m.from.0), m.from.1),
                    )
                };
                let sorted = old.windows(2).all(|w| w[0] < w[1]);
                let [x, y, z] = shape.coords(m.cell);
                let cell = shape.cell_box(x, y, z);
                let mut clipped = 0;
                pts.clear();
                pts.extend(refs.iter().map(|&t| match find_ref(old, sorted, t) {
                    Some(j) => old_points[j],
                    None => {
                        clipped += 1;
                        ref_point(scene, t, &cell)
                    }
                }));
                // SAFETY: `to .. to + len` lies in the entries this cell
                // owns now (its reserve), which no other cell owns: the
                // moves' writes are disjoint, and within the buffers
                // (resized above).
                unsafe {
                    std::ptr::copy_nonoverlapping(refs.as_ptr(), tris.0.add(m.to), refs.len());
                    std::ptr::copy_nonoverlapping(pts.as_ptr(), points.0.add(m.to), pts.len());
                }
                clipped
            })
            .sum();
        self.meta.n_refs = in_use as u32;
        self.meta.n_triangles = self.triangles.len() as u32;
        self.meta.n_structures = scene.structure_count() as u32;
        let unused = self.ref_tris.len() - pool.reserved;
        self.pool = Some(pool);
        if unused > self.ref_tris.len() / 2 && unused > POOL_SLACK {
            self.compact();
            stats.compacted = true;
        }
        stats
    }

    /// The pool's owned entries copied together again, cells in Morton
    /// order (what a cell owns past its references kept): the unused
    /// entries that moved cells left behind dropped ([`FlatGrid::update`]
    /// does it once they pass half the pool). Nothing without a pool, or
    /// where no list moved since ([`Pool::ordered`]).
    pub fn compact(&mut self) {
        use rayon::prelude::*;
        let Some(pool) = self.pool.as_mut() else {
            return;
        };
        if std::mem::replace(&mut pool.ordered, true) {
            return;
        }
        let pool = &*pool;
        // Where each cell's entries go, in Morton order: the reserves in
        // that order and their running sums by chunks (each chunk's total
        // first), on every thread (a far jump compacts millions of cells,
        // and a walk of them in Morton order misses the cache at each);
        // then the copies in pieces of about equal size.
        let order = morton_order(self.meta.dims);
        let cells = &self.cells;
        let from: Vec<usize> = order
            .par_iter()
            .with_min_len(SCAN_CHUNK)
            .map(|&c| cells[c as usize].first as usize)
            .collect();
        let mut starts: Vec<u32> = order
            .par_iter()
            .with_min_len(SCAN_CHUNK)
            .map(|&c| pool.reserve[c as usize])
            .collect();
        let (base, acc) = chunk_bases(&starts);
        starts
            .par_chunks_mut(SCAN_CHUNK)
            .zip(&base)
            .for_each(|(ch, &b)| {
                let mut a = b;
                for s in ch {
                    (*s, a) = (a, a + *s);
                }
            });
        let at = acc as usize;
        {
            let cells = Shared(self.cells.as_mut_ptr());
            let cells = &cells;
            order
                .par_iter()
                .zip(&starts)
                .with_min_len(SCAN_CHUNK)
                .for_each(|(&c, &s)| {
                    // SAFETY: `order` is a permutation of the cells: each
                    // record is written by one thread, and read by none.
                    unsafe { (*cells.0.add(c as usize)).first = s }
                });
        }
        let mut tris = vec![0u32; at];
        let mut points = vec![[S::ZERO; 3]; at];
        let pieces = pieces(&starts, &mut tris, &mut points);
        let (old_tris, old_points) = (&self.ref_tris, &self.ref_points);
        pieces.into_par_iter().for_each(|(range, t, p)| {
            let mut k = 0;
            for i in range {
                let n = pool.reserve[order[i] as usize] as usize;
                let f = from[i];
                t[k..k + n].copy_from_slice(&old_tris[f..f + n]);
                p[k..k + n].copy_from_slice(&old_points[f..f + n]);
                k += n;
            }
        });
        self.ref_tris = tris;
        self.ref_points = points;
    }

    fn build(scene: &Scene, grid: &(impl CellRefs + ?Sized), prev: Option<&Self>) -> Self {
        let shape = *grid.shape();
        let dims = shape.dims;
        let n_cells = shape.cell_count();
        let meta = GridMeta::new(
            &shape,
            grid.ref_count() as u32,
            scene.triangle_count() as u32,
            scene.structure_count() as u32,
        );
        use rayon::prelude::*;
        // Cell ranges in Morton order of the cells, on every thread: the
        // counts in that order, their running sums by chunks (each chunk's
        // total first), each chunk's records written where its cells are.
        let order = morton_order(dims);
        let mut starts: Vec<u32> = order
            .par_iter()
            .with_min_len(SCAN_CHUNK)
            .map(|&c| grid.cell_refs(c as usize).len() as u32)
            .collect();
        let mut cells = vec![CellRecord::default(); n_cells];
        let (base, acc) = chunk_bases(&starts);
        {
            let out = Shared(cells.as_mut_ptr());
            let out = &out;
            starts
                .par_chunks_mut(SCAN_CHUNK)
                .zip(order.par_chunks(SCAN_CHUNK))
                .zip(&base)
                .for_each(|((ch, cs), &b)| {
                    let mut first = b;
                    for (s, &c) in ch.iter_mut().zip(cs) {
                        let count = *s;
                        // SAFETY: `order` is a permutation of the cells:
                        // every record is written once, by one chunk.
                        unsafe { *out.0.add(c as usize) = CellRecord { first, count } };
                        *s = first;
                        first += count;
                    }
                });
        }
        let triangles: Vec<TriRecord<S>> = (0..scene.triangle_count() as u32)
            .into_par_iter()
            .map(|id| tri_record(scene, id))
            .collect();
        let prev = prev.filter(|p| {
            (p.meta.dims, p.meta.origin, p.meta.cell_size)
                == (meta.dims, meta.origin, meta.cell_size)
                && p.triangles.len() <= triangles.len()
                && p.triangles.iter().zip(&triangles).all(|(a, b)| a == b)
        });
        // References, parallel over pieces of the Morton order.
        let total = acc as usize;
        let mut ref_tris = vec![0u32; total];
        let mut ref_points = vec![[S::ZERO; 3]; total];
        let pieces = pieces(&starts, &mut ref_tris, &mut ref_points);
        pieces.into_par_iter().for_each(|(part, tris, pts)| {
            let mut k = 0;
            for &c in &order[part] {
                let refs = grid.cell_refs(c as usize);
                if refs.is_empty() {
                    continue;
                }
                let [x, y, z] = shape.coords(c as usize);
                let cell = shape.cell_box(x, y, z);
                let (old_tris, old_points) = match prev {
                    Some(p) => (p.cell_tris(c as usize), p.cell_points(c as usize)),
                    None => (&[][..], &[][..]),
                };
                if refs.len() == old_tris.len() && refs.iter().eq(old_tris) {
                    // An unchanged cell (most of them).
                    tris[k..k + refs.len()].copy_from_slice(refs);
                    pts[k..k + refs.len()].copy_from_slice(old_points);
                    k += refs.len();
                    continue;
                }
                let sorted = old_tris.windows(2).all(|w| w[0] < w[1]);
                for &t in refs {
                    tris[k] = t;
                    pts[k] = match find_ref(old_tris, sorted, t) {
                        Some(j) => old_points[j],
                        None => ref_point(scene, t, &cell),
                    };
                    k += 1;
                }
            }
        });
        let occupancy = Occupancy::new(dims, &cells, meta.occ_shift);
        Self {
            meta,
            cells,
            ref_tris,
            ref_points,
            triangles,
            occupancy,
            pool: None,
        }
    }

    /// The triangle ids of cell `c`'s references.
    #[inline]
    pub fn cell_tris(&self, c: usize) -> &[u32] {
        let cell = self.cells[c];
        &self.ref_tris[cell.first as usize..(cell.first + cell.count) as usize]
    }

    /// The reference points of cell `c`'s references.
    #[inline]
    pub fn cell_points(&self, c: usize) -> &[[S; 3]] {
        let cell = self.cells[c];
        &self.ref_points[cell.first as usize..(cell.first + cell.count) as usize]
    }

    /// Bytes of the five buffers and the occupancy bits together.
    pub fn bytes(&self) -> usize {
        std::mem::size_of::<GridMeta<S>>()
            + self.cells.len() * std::mem::size_of::<CellRecord>()
            + self.ref_tris.len() * 4
            + self.ref_points.len() * std::mem::size_of::<[S; 3]>()
            + self.triangles.len() * std::mem::size_of::<TriRecord<S>>()
            + self.occupancy.bits.len() * 8
    }

    /// Whether the cells' ranges tile the reference buffers in Morton
    /// order of the cells, without unused entries: what [`FlatGrid::new`]
    /// and [`FlatGrid::renew`] give ([`FlatGrid::update`] makes a pool).
    pub fn packed(&self) -> bool {
        let mut next = 0u32;
        for c in morton_order(self.meta.dims) {
            let cell = self.cells[c as usize];
            if cell.first != next {
                return false;
            }
            next += cell.count;
        }
        next as usize == self.ref_tris.len()
    }

    /// Checks that the buffers agree with each other: cell ranges lie in
    /// the reference buffers without overlapping (tiling them, in Morton
    /// order, where [`FlatGrid::packed`]), `meta.n_refs` counts the
    /// references in use, references name existing triangles and are
    /// grouped by structure, triangle ids equal their index.
    pub fn validate(&self) -> Result<(), String> {
        let n = self.ref_tris.len();
        if self.ref_points.len() != n {
            return Err("ref_points and ref_tris differ in length".into());
        }
        let mut ranges = Vec::new();
        let mut in_use = 0usize;
        if let Some(p) = &self.pool {
            if p.reserve.len() != self.cells.len()
                || p.reserved != p.reserve.iter().map(|&r| r as usize).sum::<usize>()
            {
                return Err("the pool's reserve does not match its cells".into());
            }
        }
        for c in 0..self.cells.len() {
            let cell = self.cells[c];
            // The entries the cell owns: its count, or its pool reserve.
            let owned = match &self.pool {
                Some(p) if p.reserve[c] < cell.count => {
                    return Err(format!(
                        "cell {c}: {} references in {} entries",
                        cell.count, p.reserve[c]
                    ));
                }
                Some(p) => p.reserve[c],
                None => cell.count,
            };
            if owned == 0 {
                continue;
            }
            let end = cell.first as usize + owned as usize;
            if end > n {
                return Err(format!("cell {c}: range ends at {end}, past {n}"));
            }
            ranges.push((cell.first, end, c));
            in_use += cell.count as usize;
            let mut last_structure = None;
            for &t in self.cell_tris(c) {
                let t = self
                    .triangles
                    .get(t as usize)
                    .ok_or_else(|| format!("cell {c}: missing triangle {t}"))?;
                if last_structure.is_some_and(|s| s > t.structure) {
                    return Err(format!("cell {c}: references not grouped by structure"));
                }
                last_structure = Some(t.structure);
            }
        }
        ranges.sort_unstable();
        if let Some(w) = ranges.windows(2).find(|w| (w[1].0 as usize) < w[0].1) {
            return Err(format!("cells {} and {} overlap", w[0].2, w[1].2));
        }
        if self.meta.n_refs as usize != in_use {
            return Err(format!(
                "meta.n_refs {} but {in_use} references in use",
                self.meta.n_refs
            ));
        }
        if let Some((i, _)) = self
            .triangles
            .iter()
            .enumerate()
            .find(|(i, t)| t.id as usize != *i)
        {
            return Err(format!("triangle {i} has the wrong id"));
        }
        // The bits must cover those the cells call for (more are allowed).
        let occ = &self.occupancy;
        let want = Occupancy::new(self.meta.dims, &self.cells, occ.shift);
        if occ.dims != want.dims || occ.bits.len() != want.bits.len() {
            return Err("occupancy has the wrong size".into());
        }
        if let Some(w) = (0..want.bits.len()).find(|&w| want.bits[w] & !occ.bits[w] != 0) {
            return Err(format!(
                "bricks {}.. hold references but are marked empty",
                w * 64
            ));
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::generate::menger;
    use crate::{GridBuilder, Resolution};

    #[test]
    fn morton_order_sorts_the_cells_by_interleaved_coordinate_bits() {
        for dims in [
            [1, 1, 1],
            [3, 5, 2],
            [8, 8, 8],
            [17, 9, 33],
            [130, 3, 70],
            [200, 1, 3],
            [1, 1, 40],
            // Full subcubes larger than a block, and cut ones beside them.
            [40, 35, 33],
            [64, 64, 64],
        ] {
            let key = |c: u32| {
                let (x, y, z) = (
                    c % dims[0],
                    (c / dims[0]) % dims[1],
                    c / (dims[0] * dims[1]),
                );
                (0..21).fold(0u64, |k, b| {
                    k | (((x >> b) & 1) as u64) << (3 * b)
                        | (((y >> b) & 1) as u64) << (3 * b + 1)
                        | (((z >> b) & 1) as u64) << (3 * b + 2)
                })
            };
            let mut want: Vec<u32> = (0..dims.iter().product::<u32>()).collect();
            want.sort_by_key(|&c| key(c));
            assert_eq!(morton_order(dims), want, "{dims:?}");
        }
    }

    #[test]
    fn record_layouts_are_pinned() {
        use std::mem::{align_of, offset_of};
        // What the same-side test reads is the first 32 bytes in f32.
        assert_eq!(offset_of!(TriRecord<f32>, normal), 12);
        assert_eq!(offset_of!(TriRecord<f32>, flags), 28);
        assert_eq!(offset_of!(TriRecord<f32>, v1), 32);
        assert_eq!(offset_of!(TriRecord<f64>, structure), 48);
        assert_eq!(offset_of!(TriRecord<f32>, opposite), 56);
        assert_eq!(offset_of!(TriRecord<f64>, opposite), 104);
        assert_eq!(std::mem::size_of::<TriRecord<f32>>(), 64);
        assert_eq!(std::mem::size_of::<TriRecord<f64>>(), 120);
        assert_eq!(offset_of!(GridMeta<f32>, dims), 48);
        assert_eq!(offset_of!(GridMeta<f64>, dims), 96);
        assert_eq!(align_of::<TriRecord<f64>>(), 8);
    }

    /// `TriRecord::box_contains` of every triangle of a box structure
    /// against containment in its box, computed directly, at seeded points
    /// inside, outside and on the boundary, in both precisions; the stock
    /// answers inverted. Other structures carry no box.
    #[test]
    fn box_records_answer_containment_exactly() {
        fn check<S: Real>(scene: &Scene) {
            let mut rng = crate::rng::SplitMix64::new(7);
            for id in 0..scene.triangle_count() as u32 {
                let t = tri_record::<S>(scene, id);
                let info = &scene.structures()[t.structure as usize];
                assert_eq!(t.flags & TRI_FLAG_BOX != 0, info.is_box, "triangle {id}");
                if !info.is_box {
                    continue;
                }
                let (lo, hi) = t.box_of();
                let b = info.bounds;
                assert_eq!(lo, arr::<S>(b.min), "triangle {id}");
                assert_eq!(hi, arr::<S>(b.max), "triangle {id}");
                let stock = t.structure == 0;
                for _ in 0..16 {
                    // Each coordinate inside, outside or on a face.
                    let p: [S; 3] = std::array::from_fn(|k| match rng.below(4) {
                        0 => lo[k],
                        1 => hi[k],
                        2 => S::from_f64(rng.range(b.min[k] - 1.0, b.max[k] + 1.0)),
                        _ => S::from_f64(rng.range(b.min[k], b.max[k])),
                    });
                    let out = (0..3).any(|k| p[k] < lo[k] || p[k] > hi[k]);
                    let strict = (0..3).all(|k| p[k] > lo[k] && p[k] < hi[k]);
                    let want = if out {
                        Some(stock)
                    } else if strict {
                        Some(!stock)
                    } else {
                        None
                    };
                    assert_eq!(t.box_contains(p), want, "triangle {id} at {p:?}");
                }
            }
        }
        let scene = menger(2, false);
        check::<f32>(&scene);
        check::<f64>(&scene);
        let drill = crate::generate::generate("drill:5:1").unwrap();
        check::<f32>(&drill);
    }

    #[test]
    fn flattened_grid_is_consistent_and_ref_points_lie_in_cells() {
        let scene = menger(2, false);
        let grid = GridBuilder::new(&scene)
            .resolution(Resolution::Fixed([9, 10, 11]))
            .build()
            .unwrap();
        let f64g = FlatGrid::<f64>::new(&scene, &grid);
        f64g.validate().unwrap();
        let f32g = FlatGrid::<f32>::new(&scene, &grid);
        f32g.validate().unwrap();
        assert!(f64g.packed() && f32g.packed());
        assert_eq!(f32g.ref_tris.len(), grid.ref_count());
        for c in 0..grid.cell_count() {
            let b = grid.cell_box_linear(c);
            assert_eq!(f64g.cell_tris(c), grid.cell_refs(c));
            for r in f64g.cell_points(c) {
                let p = glam::DVec3::from_array(*r);
                let tol = 1e-12;
                assert!(
                    p.cmpge(b.min - tol).all() && p.cmple(b.max + tol).all(),
                    "cell {c}: {p}"
                );
            }
        }
        let bytes = f32g.bytes();
        assert_eq!(
            bytes,
            80 + 8 * 990 + 16 * grid.ref_count() + 64 * scene.triangle_count() + 8
        );
        // 9×10×11 cells: 3×3×3 bricks of 4³, one word of bits.
        assert_eq!(f32g.occupancy.dims, [3, 3, 3]);
        // Extra bits are allowed, missing ones are not.
        let mut more = f32g.clone();
        more.occupancy.bits[0] = u64::MAX;
        more.validate().unwrap();
        let mut fewer = f32g.clone();
        fewer.occupancy.bits[0] = 0;
        assert!(fewer.validate().unwrap_err().contains("marked empty"));
        // A pool: a cell's range moved past the end is valid but not
        // packed; two ranges over the same references are not valid.
        let c = (0..990).find(|&c| f32g.cells[c].count > 1).unwrap();
        let mut moved = f32g.clone();
        let (tris, pts) = (moved.cell_tris(c).to_vec(), moved.cell_points(c).to_vec());
        moved.cells[c].first = moved.ref_tris.len() as u32;
        moved.ref_tris.extend(tris);
        moved.ref_points.extend(pts);
        moved.validate().unwrap();
        assert!(!moved.packed());
        let d = (c + 1..990).find(|&d| f32g.cells[d].count > 0).unwrap();
        let mut overlap = f32g.clone();
        overlap.cells[d].first = overlap.cells[c].first + 1;
        assert!(overlap.validate().unwrap_err().contains("overlap"));
        let mut counted = f32g.clone();
        counted.meta.n_refs += 1;
        assert!(counted.validate().unwrap_err().contains("in use"));
        // A pool's cells own their reserves: they may not overlap, and
        // may not hold fewer entries than references.
        let mut pooled = f32g.clone();
        let reserve: Vec<u32> = pooled.cells.iter().map(|c| c.count).collect();
        let reserved = reserve.iter().map(|&r| r as usize).sum();
        pooled.pool = Some(Pool {
            reserve,
            reserved,
            ordered: true,
        });
        pooled.validate().unwrap();
        let mut grown = pooled.clone();
        grown.pool.as_mut().unwrap().reserve[c] += 1;
        grown.pool.as_mut().unwrap().reserved += 1;
        assert!(
            grown.validate().is_err(),
            "cell {c}'s reserve reaches the next"
        );
        let mut short = pooled.clone();
        short.pool.as_mut().unwrap().reserve[c] -= 1;
        assert!(short.validate().unwrap_err().contains("does not match"));
        short.pool.as_mut().unwrap().reserved -= 1;
        assert!(short.validate().unwrap_err().contains("entries"));
    }
}
