//! Per-cell outside / surface / inside classification of every added
//! volume, merged incrementally (thesis §3.3, Table 1).
//!
//! # Brief overview
//! - [`ClassifiedGrid`] — the grid's cells with a [`Class`] each and, for
//!   surface cells only, their triangle references. Built from the stock
//!   ([`ClassifiedGrid::new`]), updated by [`ClassifiedGrid::add_volume`]
//!   (one volume, returns the [`Changes`]) and
//!   [`ClassifiedGrid::add_volumes`] (a batch, classified in parallel, merged
//!   in id order: the result is identical to one-by-one insertion).
//! - [`classify_volume`] — one closed volume against the cells of its
//!   bounding box: surface cells from the conservative triangle assignment,
//!   inside / outside of the others by signed crossing counts along cell
//!   rows (see below).
//! - [`merge`] — the table that combines a cell's class with a new volume's.
//! - [`Stats`] and [`ClassifiedGrid::validate`].
//!
//! # Inside or outside: winding numbers along cell rows
//! For one volume, every cell of its box that no triangle touches is
//! classified by the line through the centres of its row (along the box's
//! longest axis `a`). Each triangle whose projection onto the plane ⊥ `a`
//! covers a row's lattice point adds a crossing there, signed by its
//! normal's `a` component; the winding number at a cell centre is the sum of
//! the crossings before it. Why it cannot leak through a closed mesh:
//! - the coverage test is the rasteriser's: edge functions evaluated in one
//!   canonical direction per edge (so the two triangles sharing an edge see
//!   the same number, negated) and the top-left rule for points exactly on
//!   an edge, so every lattice point is covered by exactly as many front- as
//!   back-facing triangles more as the mesh winds around the line — no
//!   crossing is lost or doubled at shared edges or vertices;
//! - crossings are computed from the whole mesh, also where it leaves the
//!   grid, so rows need no starting cell known to be outside;
//! - the cell centre is never near a crossing: a crossing lies on a
//!   triangle, and a triangle touching the cell would have made it a
//!   surface cell.
//!
//! # What a volume need not visit
//! Outside is final (Table 1's first row). The grid keeps, per column of
//! cells, the top of what is not outside; a volume is classified only below
//! the highest top under its box, and keeps no references in cells already
//! outside. A pocket's later passes reach up through what its earlier ones
//! removed: those cells cost nothing. The batch of
//! [`ClassifiedGrid::add_volumes`] sees the grid of before it, so batches are
//! kept small; the result does not depend on what was skipped.
//!
//! # Merge (thesis Table 1)
//! | previous \ volume | outside | surface | inside |
//! | --- | --- | --- | --- |
//! | outside | outside | outside | outside |
//! | surface | surface | surface | outside |
//! | inside  | inside  | surface | outside |
//!
//! The final class of a cell is a symmetric function of the volumes'
//! classes (outside if the stock's is outside or any volume's is inside,
//! else surface if any is surface, else inside), so the result does not
//! depend on the order of additions.
//!
//! # Must not know
//! Casting, Vulkan, files, the command line. Depends on `grid`, and on
//! rayon for packing and unpacking the references.
//!
//! # Example
//! ```
//! use classify::ClassifiedGrid;
//! use grid::{generate::generate, GridBuilder};
//! let scene = generate("menger:2").unwrap();
//! let shape = GridBuilder::new(&scene).shape().unwrap();
//! let mut cg = ClassifiedGrid::new(&scene, shape);
//! cg.add_volumes(&scene, 1..scene.structure_count() as u32, 2);
//! let s = cg.stats();
//! assert_eq!(s.outside + s.surface + s.inside, shape.cell_count());
//! cg.validate(&scene).unwrap();
//! ```
#![deny(missing_docs)]

mod classified;
mod refs;
mod volume;

pub use classified::{merge, Changes, ClassifiedGrid, Delta, Stats};
pub use volume::{classify_volume, VolumeClasses};

/// The class of a cell with respect to one volume, or of the scene.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
#[repr(u8)]
pub enum Class {
    /// Outside the volume (for the scene: no material in the cell).
    Outside = 0,
    /// The volume's surface touches the cell (the cell keeps triangles).
    Surface = 1,
    /// Inside the volume (for the scene: the cell is all material).
    Inside = 2,
}
