//! Out-of-core splitting of a flattened grid: the grid's cell box is split
//! recursively in halves, alternating axes, until every part's buffers fit
//! a budget; each part is a [`FlatGrid`] with the *whole* grid's meta (so a
//! ray walks the same cells with the same parameters as in the whole grid,
//! bit for bit) whose `cells` are its box's only, in the box's own linear
//! order ([`Part::cell`]; the whole grid's order when the box is the grid),
//! and only the triangles those cells reference are kept. The occupancy
//! bits cover the whole grid (a few KB). A part's size is thus its share of
//! the scene: the cell array too shrinks with the budget.
//!
//! In a part, `ref_tris` index the part's own `triangles`, whose
//! [`TriRecord::id`] keeps the global triangle id (the id casters report).
//! The [`SplitTree`] gives the parts front to back for an eye: a ray from
//! the eye meets the parts in that order (a BSP property), so the first
//! part that hits a pixel holds its nearest hit.

use crate::flat::{CellRecord, FlatGrid, GridMeta, Occupancy, TriRecord};
use crate::Real;
use std::fmt;

/// The BSP over the parts.
#[derive(Clone, Debug, PartialEq)]
pub enum SplitTree {
    /// Part index.
    Leaf(usize),
    /// Cells with coordinate `< at` along `axis` are in `lo`.
    Node {
        /// Split axis.
        axis: usize,
        /// First cell coordinate of `hi`.
        at: u32,
        /// The lower half.
        lo: Box<SplitTree>,
        /// The upper half.
        hi: Box<SplitTree>,
    },
}

impl SplitTree {
    /// Part indices front to back for an eye at cell coordinates
    /// `eye_cell` (the eye's position in units of cells from the grid
    /// origin; outside the grid is fine).
    pub fn front_to_back(&self, eye_cell: [f64; 3]) -> Vec<usize> {
        let mut out = Vec::new();
        self.walk(eye_cell, &mut out);
        out
    }

    /// The tree over the parts `keep` only (leaves renumbered to their
    /// positions in `keep`; nodes left with one side collapse). `None` when
    /// no part is kept. The order of the kept parts is unchanged, so a
    /// device owning some parts walks them in the global order.
    pub fn restrict(&self, keep: &[usize]) -> Option<SplitTree> {
        match self {
            SplitTree::Leaf(i) => keep.iter().position(|k| k == i).map(SplitTree::Leaf),
            SplitTree::Node { axis, at, lo, hi } => match (lo.restrict(keep), hi.restrict(keep)) {
                (Some(a), Some(b)) => Some(SplitTree::Node {
                    axis: *axis,
                    at: *at,
                    lo: Box::new(a),
                    hi: Box::new(b),
                }),
                (a, b) => a.or(b),
            },
        }
    }

    /// The part holding grid cell `xyz`.
    fn leaf_of(&self, xyz: [u32; 3]) -> usize {
        let mut t = self;
        loop {
            match t {
                SplitTree::Leaf(i) => return *i,
                SplitTree::Node { axis, at, lo, hi } => {
                    t = if xyz[*axis] < *at { lo } else { hi };
                }
            }
        }
    }

    fn walk(&self, eye: [f64; 3], out: &mut Vec<usize>) {
        match self {
            SplitTree::Leaf(i) => out.push(*i),
            SplitTree::Node { axis, at, lo, hi } => {
                if eye[*axis] < *at as f64 {
                    lo.walk(eye, out);
                    hi.walk(eye, out);
                } else {
                    hi.walk(eye, out);
                    lo.walk(eye, out);
                }
            }
        }
    }
}

/// One part: the cell box `[lo, hi)` and its buffers.
#[derive(Clone, Debug)]
pub struct Part<S: Real> {
    /// First cell coordinates.
    pub lo: [u32; 3],
    /// One past the last cell coordinates.
    pub hi: [u32; 3],
    /// The part's buffers: the whole grid's meta, the box's cells.
    pub flat: FlatGrid<S>,
}

/// Why a grid cannot be split to fit.
#[derive(Clone, Debug, PartialEq)]
pub struct SplitError(pub String);

impl fmt::Display for SplitError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "out-of-core split: {}", self.0)
    }
}
impl std::error::Error for SplitError {}

/// The size limits of a part.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Budget {
    /// Bytes of all five buffers of a part together.
    pub part_bytes: u64,
    /// Bytes of any one buffer (a device's `maxStorageBufferRange`).
    pub binding_bytes: u64,
}

impl<S: Real> Part<S> {
    /// The index in the part's `cells` of grid cell `xyz` of the box
    /// `[lo, hi)`: the box's own linear order.
    fn local(lo: [u32; 3], hi: [u32; 3], xyz: [u32; 3]) -> usize {
        let n = [0, 1, 2].map(|k| (hi[k] - lo[k]) as usize);
        let r = [0, 1, 2].map(|k| (xyz[k] - lo[k]) as usize);
        r[0] + n[0] * (r[1] + n[1] * r[2])
    }

    /// The part's record of grid cell `xyz` (empty outside its box).
    pub fn cell(&self, xyz: [u32; 3]) -> CellRecord {
        if (0..3).all(|k| xyz[k] >= self.lo[k] && xyz[k] < self.hi[k]) {
            self.flat.cells[Self::local(self.lo, self.hi, xyz)]
        } else {
            CellRecord::default()
        }
    }

    /// Whether the part fits `b` (the split sizes boxes by
    /// `FlatGrid::box_bytes`, which counts what this measures).
    #[cfg(test)]
    fn fits(&self, b: &Budget) -> bool {
        self.flat.fits(b)
    }
}

impl<S: Real> FlatGrid<S> {
    /// Whether the grid as it is fits `b`: its bytes within a part's and
    /// its largest buffer within a binding. A grid that fits is its own
    /// single part ([`FlatGrid::split`] would copy it into one).
    pub fn fits(&self, b: &Budget) -> bool {
        let largest = [
            self.cells.len() * std::mem::size_of::<CellRecord>(),
            self.ref_tris.len() * 4,
            self.ref_points.len() * std::mem::size_of::<[S; 3]>(),
            self.triangles.len() * std::mem::size_of::<TriRecord<S>>(),
        ]
        .into_iter()
        .max()
        .unwrap_or(0) as u64;
        self.bytes() as u64 <= b.part_bytes && largest <= b.binding_bytes
    }

    /// The part of this grid over the cell box `[lo, hi)`.
    pub fn part(&self, lo: [u32; 3], hi: [u32; 3]) -> Part<S> {
        let inside = |xyz: [u32; 3]| (0..3).all(|k| xyz[k] >= lo[k] && xyz[k] < hi[k]);
        self.build_parts(&[(lo, hi)], |xyz| inside(xyz).then_some(0))
            .pop()
            .expect("one part")
    }

    /// The parts over the cell boxes `boxes`, each holding its cells in
    /// the grid's Morton order (the order keeps the references of cells a
    /// ray visits in turn close together): `leaf_of` names the box of a
    /// cell, if any. One pass over the grid deals the cells to the boxes;
    /// the parts are then built on every thread, each on its own.
    fn build_parts(
        &self,
        boxes: &[([u32; 3], [u32; 3])],
        leaf_of: impl Fn([u32; 3]) -> Option<usize> + Sync,
    ) -> Vec<Part<S>> {
        use rayon::prelude::*;
        let dims = self.meta.dims;
        let xyz_of = |c: usize| {
            [
                (c % dims[0] as usize) as u32,
                ((c / dims[0] as usize) % dims[1] as usize) as u32,
                (c / (dims[0] as usize * dims[1] as usize)) as u32,
            ]
        };
        let mut lists: Vec<Vec<u32>> = vec![Vec::new(); boxes.len()];
        for c in crate::flat::morton_order(dims) {
            if self.cells[c as usize].count == 0 {
                continue;
            }
            if let Some(k) = leaf_of(xyz_of(c as usize)) {
                lists[k].push(c);
            }
        }
        boxes
            .par_iter()
            .zip(lists)
            .map(|(&(lo, hi), list)| {
                let n = [0, 1, 2].map(|k| (hi[k] - lo[k]) as usize);
                let mut cells = vec![CellRecord::default(); n[0] * n[1] * n[2]];
                let mut occupancy = Occupancy::new(dims, &[], self.meta.occ_shift);
                let refs: usize = list
                    .iter()
                    .map(|&c| self.cells[c as usize].count as usize)
                    .sum();
                let mut ref_tris = Vec::with_capacity(refs);
                let mut ref_points = Vec::with_capacity(refs);
                let mut local = vec![u32::MAX; self.triangles.len()];
                let mut triangles = Vec::new();
                for c in list {
                    let c = c as usize;
                    let xyz = xyz_of(c);
                    cells[Part::<S>::local(lo, hi, xyz)] = CellRecord {
                        first: ref_tris.len() as u32,
                        count: self.cells[c].count,
                    };
                    occupancy.mark(xyz);
                    for (&t, &p) in self.cell_tris(c).iter().zip(self.cell_points(c)) {
                        if local[t as usize] == u32::MAX {
                            local[t as usize] = triangles.len() as u32;
                            triangles.push(self.triangles[t as usize]);
                        }
                        ref_tris.push(local[t as usize]);
                        ref_points.push(p);
                    }
                }
                let mut meta = self.meta;
                meta.n_refs = ref_tris.len() as u32;
                meta.n_triangles = triangles.len() as u32;
                Part {
                    lo,
                    hi,
                    flat: FlatGrid {
                        meta,
                        cells,
                        ref_tris,
                        ref_points,
                        triangles,
                        occupancy,
                        pool: None,
                    },
                }
            })
            .collect()
    }

    /// What the part over `[lo, hi)` would hold — its bytes and its
    /// largest buffer's ([`Part::fits`]'s terms) — counted without building
    /// it: the box's cells and references, and its distinct triangles
    /// (`seen[t] == mark` once triangle `t` is counted for this box).
    fn box_bytes(&self, lo: [u32; 3], hi: [u32; 3], seen: &mut [u32], mark: u32) -> (u64, u64) {
        let d = self.meta.dims.map(|v| v as usize);
        let n = [0, 1, 2].map(|k| (hi[k] - lo[k]) as u64);
        let (mut refs, mut tris) = (0u64, 0u64);
        for z in lo[2] as usize..hi[2] as usize {
            for y in lo[1] as usize..hi[1] as usize {
                let row = d[0] * (y + d[1] * z);
                for x in lo[0] as usize..hi[0] as usize {
                    let c = row + x;
                    refs += u64::from(self.cells[c].count);
                    for &t in self.cell_tris(c) {
                        if seen[t as usize] != mark {
                            seen[t as usize] = mark;
                            tris += 1;
                        }
                    }
                }
            }
        }
        let cells = n[0] * n[1] * n[2] * std::mem::size_of::<CellRecord>() as u64;
        let buffers = [
            cells,
            refs * 4,
            refs * std::mem::size_of::<[S; 3]>() as u64,
            tris * std::mem::size_of::<TriRecord<S>>() as u64,
        ];
        let bytes = std::mem::size_of::<GridMeta<S>>() as u64
            + buffers.iter().sum::<u64>()
            + self.occupancy.bits.len() as u64 * 8;
        (bytes, buffers.into_iter().max().unwrap_or(0))
    }

    /// Splits this grid into parts that fit `budget`: the whole grid when
    /// it fits, else halves along alternating axes (x, y, z, …, skipping
    /// axes one cell thick), recursively. Fails when a single cell does
    /// not fit. The boxes are sized by counting (no part is built until
    /// its box fits), then every part is built in one pass over the grid
    /// (rather than a part built and dropped at every level of the tree,
    /// each a pass over the whole grid; bench/PERF.md).
    pub fn split(&self, budget: &Budget) -> Result<(Vec<Part<S>>, SplitTree), SplitError> {
        let mut boxes = Vec::new();
        let mut seen = vec![u32::MAX; self.triangles.len()];
        let mut mark = 0;
        let tree = self.split_box(
            [0; 3],
            self.meta.dims,
            0,
            budget,
            &mut boxes,
            (&mut seen, &mut mark),
        )?;
        let parts = self.build_parts(&boxes, |xyz| Some(tree.leaf_of(xyz)));
        Ok((parts, tree))
    }

    fn split_box(
        &self,
        lo: [u32; 3],
        hi: [u32; 3],
        depth: usize,
        budget: &Budget,
        boxes: &mut Vec<([u32; 3], [u32; 3])>,
        (seen, mark): (&mut [u32], &mut u32),
    ) -> Result<SplitTree, SplitError> {
        let (bytes, largest) = self.box_bytes(lo, hi, seen, *mark);
        *mark += 1;
        if bytes <= budget.part_bytes && largest <= budget.binding_bytes {
            boxes.push((lo, hi));
            return Ok(SplitTree::Leaf(boxes.len() - 1));
        }
        let Some(axis) = (0..3).map(|k| (depth + k) % 3).find(|&a| hi[a] - lo[a] > 1) else {
            return Err(SplitError(format!(
                "cell {lo:?} alone needs {bytes} bytes (largest buffer included), over the budget of {} bytes a part and {} a buffer",
                budget.part_bytes, budget.binding_bytes
            )));
        };
        let at = lo[axis] + (hi[axis] - lo[axis]) / 2;
        let (mut hi_lo, mut lo_hi) = (hi, lo);
        hi_lo[axis] = at;
        lo_hi[axis] = at;
        let a = self.split_box(lo, hi_lo, depth + 1, budget, boxes, (seen, mark))?;
        let b = self.split_box(lo_hi, hi, depth + 1, budget, boxes, (seen, mark))?;
        Ok(SplitTree::Node {
            axis,
            at,
            lo: Box::new(a),
            hi: Box::new(b),
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::{generate::generate, GridBuilder};

    /// Regression: every part kept the whole grid's cell array, so a
    /// budget below it (1/8 of `menger:5` at the 201³ default) could not
    /// be met at all.
    #[test]
    fn a_budget_below_the_cell_array_splits_the_cells_too() {
        let scene = generate("menger:2").unwrap();
        let g = GridBuilder::new(&scene)
            .resolution(crate::Resolution::Fixed([40, 40, 40]))
            .build()
            .unwrap();
        let flat = FlatGrid::<f32>::new(&scene, &g);
        let cells_bytes = (flat.cells.len() * std::mem::size_of::<CellRecord>()) as u64;
        let budget = Budget {
            part_bytes: flat.bytes() as u64 / 8,
            binding_bytes: u64::MAX,
        };
        assert!(
            budget.part_bytes < cells_bytes,
            "the case: {budget:?}, cells {cells_bytes}"
        );
        let (parts, _) = flat.split(&budget).unwrap();
        assert!(parts.len() >= 8, "{} parts", parts.len());
        assert!(parts.iter().all(|p| p.fits(&budget)));
    }

    #[test]
    fn parts_tile_the_references_and_keep_global_ids() {
        let scene = generate("menger:2").unwrap();
        let g = GridBuilder::new(&scene).build().unwrap();
        let flat = FlatGrid::<f32>::new(&scene, &g);
        let whole = flat.bytes() as u64;
        for div in [1u64, 2, 4, 16] {
            let budget = Budget {
                part_bytes: whole / div + (flat.cells.len() * 8) as u64,
                binding_bytes: u64::MAX,
            };
            let (parts, tree) = flat.split(&budget).unwrap();
            assert_eq!(
                parts.len() == 1,
                div == 1,
                "div {div}: {} parts",
                parts.len()
            );
            // Every cell's references appear in exactly one part, with the
            // same global triangles and points.
            let d = flat.meta.dims.map(|v| v as usize);
            for c in 0..flat.cells.len() {
                let xyz = [c % d[0], (c / d[0]) % d[1], c / (d[0] * d[1])].map(|v| v as u32);
                let owners: Vec<&Part<f32>> =
                    parts.iter().filter(|p| p.cell(xyz).count > 0).collect();
                if flat.cells[c].count == 0 {
                    assert!(owners.is_empty());
                    continue;
                }
                assert_eq!(owners.len(), 1, "cell {c}");
                let o = owners[0];
                let (p, l) = (&o.flat, Part::<f32>::local(o.lo, o.hi, xyz));
                let ids: Vec<u32> = p
                    .cell_tris(l)
                    .iter()
                    .map(|&t| p.triangles[t as usize].id)
                    .collect();
                assert_eq!(ids, flat.cell_tris(c));
                assert_eq!(p.cell_points(l), flat.cell_points(c));
                assert!(p.occupancy.occupied(xyz), "cell {c}: its brick is marked");
            }
            // A part holds its box's cells only.
            let cells: usize = parts.iter().map(|p| p.flat.cells.len()).sum();
            assert_eq!(cells, flat.cells.len(), "div {div}");
            for p in &parts {
                assert!(p.fits(&budget));
                assert_eq!(p.flat.meta.origin, flat.meta.origin);
            }
            let order = tree.front_to_back([-5.0, 3.0, 40.0]);
            let mut sorted = order.clone();
            sorted.sort();
            assert_eq!(sorted, (0..parts.len()).collect::<Vec<_>>());
        }
    }

    /// The split sizes boxes by counting and builds every part in one pass:
    /// the counts are the built parts' sizes for seeded boxes, and the
    /// split's parts equal the parts built box by box.
    #[test]
    fn counted_box_sizes_and_one_pass_parts_equal_parts_built_alone() {
        let scene = generate("menger:3").unwrap();
        let g = GridBuilder::new(&scene)
            .resolution(crate::Resolution::Fixed([23, 17, 19]))
            .build()
            .unwrap();
        let flat = FlatGrid::<f64>::new(&scene, &g);
        let d = flat.meta.dims;
        let mut seen = vec![u32::MAX; flat.triangles.len()];
        let mut x = 0x2545_F491_u32;
        let mut next = |m: u32| {
            x ^= x << 13;
            x ^= x >> 17;
            x ^= x << 5;
            x % m
        };
        for mark in 0..40 {
            let lo = [0, 1, 2].map(|k| next(d[k]));
            let hi = [0, 1, 2].map(|k| lo[k] + 1 + next(d[k] - lo[k]));
            let p = flat.part(lo, hi);
            let f = &p.flat;
            let largest = [
                f.cells.len() * 8,
                f.ref_tris.len() * 4,
                f.ref_points.len() * 24,
                f.triangles.len() * std::mem::size_of::<TriRecord<f64>>(),
            ]
            .into_iter()
            .max()
            .unwrap() as u64;
            assert_eq!(
                flat.box_bytes(lo, hi, &mut seen, mark),
                (f.bytes() as u64, largest),
                "{lo:?}..{hi:?}"
            );
        }
        let budget = Budget {
            part_bytes: flat.bytes() as u64 / 5,
            binding_bytes: u64::MAX,
        };
        let (parts, _) = flat.split(&budget).unwrap();
        assert!(parts.len() >= 5, "{} parts", parts.len());
        for p in &parts {
            let alone = flat.part(p.lo, p.hi);
            assert_eq!(p.flat, alone.flat, "{:?}..{:?}", p.lo, p.hi);
            assert!(p.fits(&budget));
        }
    }

    #[test]
    fn front_to_back_puts_the_eyes_side_first() {
        let t = SplitTree::Node {
            axis: 0,
            at: 4,
            lo: Box::new(SplitTree::Leaf(0)),
            hi: Box::new(SplitTree::Node {
                axis: 1,
                at: 2,
                lo: Box::new(SplitTree::Leaf(1)),
                hi: Box::new(SplitTree::Leaf(2)),
            }),
        };
        assert_eq!(t.front_to_back([0.0, 0.0, 0.0]), vec![0, 1, 2]);
        assert_eq!(t.front_to_back([9.0, 5.0, 0.0]), vec![2, 1, 0]);
        assert_eq!(t.front_to_back([9.0, 1.0, 0.0]), vec![1, 2, 0]);
        // Restricted to parts 0 and 2 (renumbered 0, 1): the same order.
        let r = t.restrict(&[0, 2]).unwrap();
        assert_eq!(r.front_to_back([9.0, 5.0, 0.0]), vec![1, 0]);
        assert_eq!(r.front_to_back([0.0, 0.0, 0.0]), vec![0, 1]);
        assert_eq!(t.restrict(&[1]).unwrap(), SplitTree::Leaf(0));
        assert!(t.restrict(&[]).is_none());
    }

    #[test]
    fn a_cell_over_the_budget_is_a_clear_error() {
        let scene = generate("menger:1").unwrap();
        let g = GridBuilder::new(&scene).build().unwrap();
        let flat = FlatGrid::<f64>::new(&scene, &g);
        let e = flat
            .split(&Budget {
                part_bytes: 64,
                binding_bytes: u64::MAX,
            })
            .unwrap_err();
        assert!(e.to_string().contains("alone needs"), "{e}");
    }
}
