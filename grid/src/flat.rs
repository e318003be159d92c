//! Flattening of a grid into plain-old-data buffers shared by every caster
//! (CPU and GPU), in f32 or f64.
//!
//! Four buffers (thesis Fig. 13, with the triangle geometry de-duplicated):
//!
//! | buffer | record | f32 | f64 |
//! | --- | --- | --- | --- |
//! | meta | [`GridMeta`] (one) | 80 B | 128 B |
//! | cells | [`CellRecord`] per cell: first reference, count | 8 B | 8 B |
//! | refs | [`RefRecord`] per cell reference: the triangle and the reference point (clipped centroid) | 16 B | 32 B |
//! | triangles | [`TriRecord`] per scene triangle: vertices, facing normal, structure, global id | 64 B | 112 B |
//!
//! Why the split: the thesis stored the full triangle per reference; on
//! `menger:5` at 100³ that is 80 B × ~10⁷ references. Here a reference costs
//! 16 B and the geometry is stored once, indexed by global triangle id. The
//! references of a cell are contiguous and grouped by structure.
//!
//! All records are `#[repr(C)]` without implicit padding (asserted at
//! compile time); the shader side reads them with scalar block layout.

use crate::geom::clipped_centroid;
use crate::grid::CellRefs;
use crate::{Real, Scene};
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
    /// Unused, zero.
    pub _pad: u32,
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

/// One cell reference.
#[repr(C)]
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct RefRecord<S: Real> {
    /// A point on the triangle inside the cell: the centroid of the triangle
    /// clipped to the cell (target of secondary rays).
    pub ref_point: [S; 3],
    /// Global triangle id (index into the triangle buffer).
    pub triangle: u32,
    /// Padding to the record's alignment (empty in f32, one word in f64).
    pub _pad: S::Pad1,
}

/// One triangle of the scene.
#[repr(C)]
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct TriRecord<S> {
    /// First vertex.
    pub v0: [S; 3],
    /// Second vertex.
    pub v1: [S; 3],
    /// Third vertex.
    pub v2: [S; 3],
    /// Unit normal pointing out of the subtraction volume the triangle
    /// bounds (inward for the stock, which counts as an inverted volume).
    pub normal: [S; 3],
    /// Structure id (0 = stock).
    pub structure: u32,
    /// Global triangle id.
    pub id: u32,
    /// Bit 0: the triangle belongs to the stock.
    pub flags: u32,
    /// Unused, zero.
    pub _pad: u32,
}

/// [`TriRecord::flags`] bit: a stock triangle.
pub const TRI_FLAG_STOCK: u32 = 1;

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
    RefRecord<f32> = 16,
    RefRecord<f64> = 32,
    TriRecord<f32> = 64,
    TriRecord<f64> = 112,
);
const _: () = assert!(std::mem::size_of::<CellRecord>() == 8);

/// The flattened grid in precision `S`.
#[derive(Clone, Debug)]
pub struct FlatGrid<S: Real> {
    /// Metadata.
    pub meta: GridMeta<S>,
    /// Cells, linear index `x + nx·(y + ny·z)`.
    pub cells: Vec<CellRecord>,
    /// References, contiguous per cell and grouped by structure.
    pub refs: Vec<RefRecord<S>>,
    /// Triangles by global id.
    pub triangles: Vec<TriRecord<S>>,
}

fn arr<S: Real>(v: glam::DVec3) -> [S; 3] {
    [S::from_f64(v.x), S::from_f64(v.y), S::from_f64(v.z)]
}

impl<S: Real> FlatGrid<S>
where
    RefRecord<S>: Pod,
    TriRecord<S>: Pod,
    GridMeta<S>: Pod,
{
    /// Flattens `grid` (a plain or classified grid built over `scene`),
    /// computing every reference point in f64 before rounding. Parallel
    /// over cells.
    pub fn new(scene: &Scene, grid: &(impl CellRefs + ?Sized)) -> Self {
        let shape = *grid.shape();
        let b = shape.bounds;
        let cs = shape.cell_size;
        let dims = shape.dims;
        let n_cells = shape.cell_count();
        let meta = GridMeta {
            origin: arr(b.min),
            max: arr(b.max),
            cell_size: arr(cs),
            inv_cell_size: arr(1.0 / cs),
            dims,
            n_cells: n_cells as u32,
            n_refs: grid.ref_count() as u32,
            n_triangles: scene.triangle_count() as u32,
            n_structures: scene.structure_count() as u32,
            _pad: 0,
        };
        let mut starts = Vec::with_capacity(n_cells + 1);
        let mut acc = 0u32;
        starts.push(0);
        for c in 0..n_cells {
            acc += grid.cell_refs(c).len() as u32;
            starts.push(acc);
        }
        let cells = (0..n_cells)
            .map(|c| CellRecord {
                first: starts[c],
                count: starts[c + 1] - starts[c],
            })
            .collect();
        let triangles = scene
            .triangles()
            .iter()
            .enumerate()
            .map(|(id, t)| {
                let id = id as u32;
                let structure = scene.structure_of(id);
                TriRecord {
                    v0: arr(t[0]),
                    v1: arr(t[1]),
                    v2: arr(t[2]),
                    normal: arr(scene.facing_normal(id)),
                    structure,
                    id,
                    flags: if structure == 0 { TRI_FLAG_STOCK } else { 0 },
                    _pad: 0,
                }
            })
            .collect();
        // Reference points, parallel over contiguous cell ranges.
        let mut refs = vec![RefRecord::<S>::zeroed(); grid.ref_count()];
        let threads = std::thread::available_parallelism().map_or(1, |n| n.get());
        let n = n_cells;
        let per = n.div_ceil(threads).max(1);
        let starts = &starts;
        std::thread::scope(|s| {
            let mut rest: &mut [RefRecord<S>] = &mut refs;
            let mut c0 = 0;
            while c0 < n {
                let c1 = (c0 + per).min(n);
                let len = (starts[c1] - starts[c0]) as usize;
                let (mine, tail) = rest.split_at_mut(len);
                rest = tail;
                s.spawn(move || {
                    let mut k = 0;
                    for c in c0..c1 {
                        let [x, y, z] = shape.coords(c);
                        let cell = shape.cell_box(x, y, z);
                        for &t in grid.cell_refs(c) {
                            mine[k] = RefRecord {
                                ref_point: arr(clipped_centroid(scene.triangle(t), &cell)),
                                triangle: t,
                                _pad: Zeroable::zeroed(),
                            };
                            k += 1;
                        }
                    }
                });
                c0 = c1;
            }
        });
        Self {
            meta,
            cells,
            refs,
            triangles,
        }
    }

    /// Bytes of the four buffers together.
    pub fn bytes(&self) -> usize {
        std::mem::size_of::<GridMeta<S>>()
            + self.cells.len() * std::mem::size_of::<CellRecord>()
            + self.refs.len() * std::mem::size_of::<RefRecord<S>>()
            + self.triangles.len() * std::mem::size_of::<TriRecord<S>>()
    }

    /// Checks that the buffers agree with each other: cell ranges tile the
    /// reference buffer in order, references name existing triangles and are
    /// grouped by structure, triangle ids equal their index.
    pub fn validate(&self) -> Result<(), String> {
        let mut next = 0u32;
        for (c, cell) in self.cells.iter().enumerate() {
            if cell.first != next {
                return Err(format!("cell {c}: first {} != {next}", cell.first));
            }
            next += cell.count;
            let r = &self.refs[cell.first as usize..(cell.first + cell.count) as usize];
            let mut last_structure = None;
            for rr in r {
                let t = self
                    .triangles
                    .get(rr.triangle as usize)
                    .ok_or_else(|| format!("cell {c}: missing triangle {}", rr.triangle))?;
                if last_structure.is_some_and(|s| s > t.structure) {
                    return Err(format!("cell {c}: references not grouped by structure"));
                }
                last_structure = Some(t.structure);
            }
        }
        if next as usize != self.refs.len() || self.meta.n_refs as usize != self.refs.len() {
            return Err("cells do not cover the references".into());
        }
        if let Some((i, _)) = self
            .triangles
            .iter()
            .enumerate()
            .find(|(i, t)| t.id as usize != *i)
        {
            return Err(format!("triangle {i} has the wrong id"));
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
    fn record_layouts_are_pinned() {
        use std::mem::{align_of, offset_of, size_of};
        assert_eq!(size_of::<RefRecord<f32>>(), 16);
        assert_eq!(offset_of!(RefRecord<f32>, triangle), 12);
        assert_eq!(offset_of!(RefRecord<f64>, triangle), 24);
        assert_eq!(offset_of!(TriRecord<f32>, normal), 36);
        assert_eq!(offset_of!(TriRecord<f32>, structure), 48);
        assert_eq!(offset_of!(TriRecord<f64>, structure), 96);
        assert_eq!(offset_of!(GridMeta<f32>, dims), 48);
        assert_eq!(offset_of!(GridMeta<f64>, dims), 96);
        assert_eq!(align_of::<TriRecord<f64>>(), 8);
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
        assert_eq!(f32g.refs.len(), grid.ref_count());
        for c in 0..grid.cell_count() {
            let b = grid.cell_box_linear(c);
            let cell = f64g.cells[c];
            for r in &f64g.refs[cell.first as usize..(cell.first + cell.count) as usize] {
                let p = glam::DVec3::from_array(r.ref_point);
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
            80 + 8 * 990 + 16 * grid.ref_count() + 64 * scene.triangle_count()
        );
    }
}
