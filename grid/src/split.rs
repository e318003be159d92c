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

use crate::flat::{CellRecord, FlatGrid, Occupancy, TriRecord};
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

    fn fits(&self, b: &Budget) -> bool {
        let f = &self.flat;
        let largest = [
            f.cells.len() * std::mem::size_of::<CellRecord>(),
            f.ref_tris.len() * 4,
            f.ref_points.len() * std::mem::size_of::<[S; 3]>(),
            f.triangles.len() * std::mem::size_of::<TriRecord<S>>(),
        ]
        .into_iter()
        .max()
        .unwrap_or(0) as u64;
        f.bytes() as u64 <= b.part_bytes && largest <= b.binding_bytes
    }
}

impl<S: Real> FlatGrid<S> {
    /// The part of this grid over the cell box `[lo, hi)`.
    pub fn part(&self, lo: [u32; 3], hi: [u32; 3]) -> Part<S> {
        let dims = self.meta.dims;
        let n = [0, 1, 2].map(|k| (hi[k] - lo[k]) as usize);
        let mut cells = vec![CellRecord::default(); n[0] * n[1] * n[2]];
        let mut occupancy = Occupancy::new(dims, &[], self.meta.occ_shift);
        let mut ref_tris = Vec::new();
        let mut ref_points = Vec::new();
        let mut local = vec![u32::MAX; self.triangles.len()];
        let mut triangles: Vec<TriRecord<S>> = Vec::new();
        // Morton order of the whole grid, restricted to the box, keeps the
        // references of cells a ray visits in turn close together.
        for c in crate::flat::morton_order(dims) {
            let c = c as usize;
            let (x, y, z) = (
                (c % dims[0] as usize) as u32,
                ((c / dims[0] as usize) % dims[1] as usize) as u32,
                (c / (dims[0] as usize * dims[1] as usize)) as u32,
            );
            if x < lo[0] || x >= hi[0] || y < lo[1] || y >= hi[1] || z < lo[2] || z >= hi[2] {
                continue;
            }
            let cell = self.cells[c];
            if cell.count == 0 {
                continue;
            }
            cells[Part::<S>::local(lo, hi, [x, y, z])] = CellRecord {
                first: ref_tris.len() as u32,
                count: cell.count,
            };
            occupancy.mark([x, y, z]);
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
            },
        }
    }

    /// Splits this grid into parts that fit `budget`: the whole grid when
    /// it fits, else halves along alternating axes (x, y, z, …, skipping
    /// axes one cell thick), recursively. Fails when a single cell does
    /// not fit.
    pub fn split(&self, budget: &Budget) -> Result<(Vec<Part<S>>, SplitTree), SplitError> {
        let mut parts = Vec::new();
        let tree = self.split_box([0; 3], self.meta.dims, 0, budget, &mut parts)?;
        Ok((parts, tree))
    }

    fn split_box(
        &self,
        lo: [u32; 3],
        hi: [u32; 3],
        depth: usize,
        budget: &Budget,
        parts: &mut Vec<Part<S>>,
    ) -> Result<SplitTree, SplitError> {
        let part = self.part(lo, hi);
        if part.fits(budget) {
            parts.push(part);
            return Ok(SplitTree::Leaf(parts.len() - 1));
        }
        let Some(axis) = (0..3).map(|k| (depth + k) % 3).find(|&a| hi[a] - lo[a] > 1) else {
            return Err(SplitError(format!(
                "cell {lo:?} alone needs {} bytes (largest buffer included), over the budget of {} bytes a part and {} a buffer",
                part.flat.bytes(),
                budget.part_bytes,
                budget.binding_bytes
            )));
        };
        drop(part);
        let at = lo[axis] + (hi[axis] - lo[axis]) / 2;
        let (mut hi_lo, mut lo_hi) = (hi, lo);
        hi_lo[axis] = at;
        lo_hi[axis] = at;
        let a = self.split_box(lo, hi_lo, depth + 1, budget, parts)?;
        let b = self.split_box(lo_hi, hi, depth + 1, budget, parts)?;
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
