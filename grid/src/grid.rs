//! The regular grid over the stock and the conservative triangle-to-cell
//! assignment.

use crate::error::GridError;
use crate::geom::{gamma64, RowSpan, TriBoxTester};
use crate::{Aabb, Scene};
use glam::DVec3;

/// Most cells a grid may have: 2^26 = 67 M cells (406³), about 40 bytes a
/// cell while it is classified and flattened: 2.7 GB before the first
/// reference.
pub const MAX_CELLS: u64 = 1 << 26;

/// Grid resolution: fixed cell counts, or chosen from the scene.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default)]
pub enum Resolution {
    /// About 48 cells per triangle, cubic cells, each axis in `8..=1024`
    /// (see [`auto_resolution`]).
    #[default]
    Auto,
    /// Exactly these cell counts.
    Fixed([u32; 3]),
}

/// The automatic resolution rule: about `λ = 48` cells per triangle of the
/// scene, at most [`AUTO_CELLS`] cells, with cells as close to cubes as the
/// stock's box allows and each axis clamped to `8..=1024`.
///
/// Why 48: the counting casters pay per reference and per surface cell; the
/// classified grid drops references of cells inside volumes, which rewards
/// fine cells, and empty cells cost no walk steps since the walk skips
/// empty bricks. `menger:5` gets 201³ (the thesis's λ = 6 gave 100³):
/// 7.3 references and 3.2 cell steps per ray instead of 33.5 and 5.9, and
/// `cpu-single` takes half the time. The cap keeps the cell records at
/// 64 MB (`menger:6`: 203³).
pub fn auto_resolution(bounds: &Aabb, triangles: usize) -> [u32; 3] {
    let e = bounds.extent();
    let target = (48.0 * triangles as f64).clamp(512.0, AUTO_CELLS as f64);
    let side = (e.x * e.y * e.z / target).cbrt();
    let dims = (e / side).round().to_array();
    dims.map(|d| (d as u32).clamp(8, 1024))
}

/// A triangle's cells are found row by row (two tests a row, see
/// [`GridShape::for_each_cell_xyz_of_triangle`]) where its range spans more
/// than this many cells beyond the first along some axis.
const ROW_SPAN_MIN_CELLS: u32 = 3;

/// The most cells [`auto_resolution`] chooses: 2²³.
pub const AUTO_CELLS: u64 = 1 << 23;

/// The padding added around the stock's box on every side: `2⁻¹⁰` of the
/// largest extent, so no stock face lies on the grid boundary and rays that
/// graze the stock still start inside a cell.
pub fn padded_bounds(stock: &Aabb) -> Aabb {
    let pad = stock.extent().max_element() / 1024.0;
    Aabb::new(stock.min - DVec3::splat(pad), stock.max + DVec3::splat(pad))
}

/// A regular grid of cells over the (padded) stock box, each cell holding the
/// global ids of the triangles that touch it.
///
/// Storage is compressed (CSR): `cell_start[c]..cell_start[c + 1]` indexes
/// `refs`. Inside a cell, references are sorted by triangle id, hence
/// grouped contiguously by structure (ids of one structure are consecutive).
#[derive(Clone, Debug)]
pub struct Grid {
    shape: GridShape,
    cell_start: Vec<u32>,
    refs: Vec<u32>,
}

/// Which box the grid covers.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default)]
pub enum Cover {
    /// The stock's box (padded): all a classified grid needs, since the
    /// visible surface lies in the stock.
    #[default]
    Stock,
    /// The box of every structure (padded): the complete geometry, for
    /// casters that count crossings along the whole ray.
    All,
}

/// Builds a [`Grid`] for a scene.
pub struct GridBuilder<'a> {
    scene: &'a Scene,
    cover: Cover,
    resolution: Resolution,
    threads: usize,
    progress: Option<&'a (dyn Fn(f64) + Sync)>,
}

impl<'a> GridBuilder<'a> {
    /// A builder with automatic resolution and all available threads.
    pub fn new(scene: &'a Scene) -> Self {
        Self {
            scene,
            cover: Cover::Stock,
            resolution: scene.resolution.map_or(Resolution::Auto, Resolution::Fixed),
            threads: std::thread::available_parallelism().map_or(1, |n| n.get()),
            progress: None,
        }
    }

    /// Sets the box the grid covers.
    pub fn cover(mut self, c: Cover) -> Self {
        self.cover = c;
        self
    }

    /// Sets the resolution.
    pub fn resolution(mut self, r: Resolution) -> Self {
        self.resolution = r;
        self
    }

    /// Sets the number of worker threads (at least 1).
    pub fn threads(mut self, n: usize) -> Self {
        self.threads = n.max(1);
        self
    }

    /// Calls `f` with the fraction done (0..=1) while building.
    pub fn progress(mut self, f: &'a (dyn Fn(f64) + Sync)) -> Self {
        self.progress = Some(f);
        self
    }

    /// The grid's geometry (padded stock box and resolution) without
    /// assigning any triangle; what the classified grid starts from.
    pub fn shape(&self) -> Result<GridShape, GridError> {
        let covered = match self.cover {
            Cover::Stock => self.scene.stock_bounds(),
            Cover::All => self.scene.bounds(),
        };
        if covered.is_empty() || !covered.min.is_finite() || !covered.max.is_finite() {
            return Err(GridError::BadBounds);
        }
        let bounds = padded_bounds(&covered);
        let dims = match self.resolution {
            Resolution::Auto => auto_resolution(&bounds, self.scene.triangle_count()),
            Resolution::Fixed(d) => d,
        };
        let n_cells = dims.iter().map(|&d| d as u64).product::<u64>();
        if dims.contains(&0) || n_cells > MAX_CELLS {
            return Err(GridError::BadResolution {
                dims,
                message: format!(
                    "{n_cells} cells asked; a grid has 1 to {MAX_CELLS} (406³; about 40 bytes a cell to build), each axis at least 1"
                ),
            });
        }
        Ok(GridShape::new(bounds, dims))
    }

    /// Assigns every triangle to every cell it touches (conservative SAT).
    pub fn build(self) -> Result<Grid, GridError> {
        let shape = self.shape()?;
        let n_cells = shape.cell_count() as u64;
        let tris = self.scene.triangles();
        // Pass 1, parallel over chunks of triangles: (cell, triangle) pairs
        // in triangle order within each chunk.
        let threads = self.threads.min(tris.len().max(1));
        let chunk = tris.len().div_ceil(threads).max(1);
        let done = std::sync::atomic::AtomicUsize::new(0);
        let progress = self.progress;
        let pairs: Vec<Vec<(u32, u32)>> = std::thread::scope(|s| {
            let handles: Vec<_> = tris
                .chunks(chunk)
                .enumerate()
                .map(|(ci, part)| {
                    let shape = &shape;
                    let done = &done;
                    s.spawn(move || {
                        let mut out = Vec::with_capacity(part.len() * 8);
                        for (k, t) in part.iter().enumerate() {
                            let id = (ci * chunk + k) as u32;
                            shape.for_each_cell_of_triangle(*t, |c| out.push((c, id)));
                            if k % 4096 == 4095 {
                                let d = done.fetch_add(4096, std::sync::atomic::Ordering::Relaxed);
                                if let Some(p) = progress {
                                    p((d + 4096) as f64 / tris.len() as f64);
                                }
                            }
                        }
                        out
                    })
                })
                .collect();
            handles
                .into_iter()
                .map(|h| h.join().expect("grid worker panicked"))
                .collect()
        });
        let total: u64 = pairs.iter().map(|p| p.len() as u64).sum();
        if total > u32::MAX as u64 {
            return Err(GridError::TooManyReferences { refs: total });
        }
        // Pass 2: stable counting sort by cell (chunks in order, so each
        // cell's references stay sorted by triangle id).
        let mut cell_start = vec![0u32; n_cells as usize + 1];
        for p in &pairs {
            for &(c, _) in p {
                cell_start[c as usize + 1] += 1;
            }
        }
        for i in 0..n_cells as usize {
            cell_start[i + 1] += cell_start[i];
        }
        let mut fill = cell_start.clone();
        let mut refs = vec![0u32; total as usize];
        for p in pairs {
            for (c, t) in p {
                let slot = &mut fill[c as usize];
                refs[*slot as usize] = t;
                *slot += 1;
            }
        }
        if let Some(p) = progress {
            p(1.0);
        }
        Ok(Grid {
            shape,
            cell_start,
            refs,
        })
    }
}

/// The geometry of a grid without its contents: box, cell counts, cell size.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct GridShape {
    /// The grid's box.
    pub bounds: Aabb,
    /// Cells per axis.
    pub dims: [u32; 3],
    /// Edge lengths of one cell.
    pub cell_size: DVec3,
}

impl GridShape {
    /// The shape of `dims` cells over `bounds`.
    pub fn new(bounds: Aabb, dims: [u32; 3]) -> Self {
        let cell_size =
            bounds.extent() / DVec3::new(dims[0] as f64, dims[1] as f64, dims[2] as f64);
        Self {
            bounds,
            dims,
            cell_size,
        }
    }

    /// The same box with about half as many cells (each axis scaled by
    /// 2^(-1/3), at least 8): what a scene that outgrew a buffer binding is
    /// rebuilt with. `None` when no axis can shrink.
    pub fn coarser(&self) -> Option<Self> {
        let f = 0.5f64.cbrt();
        let dims = self
            .dims
            .map(|d| ((d as f64 * f).round() as u32).max(8).min(d));
        (dims != self.dims).then(|| Self::new(self.bounds, dims))
    }

    /// Number of cells.
    pub fn cell_count(&self) -> usize {
        self.dims.iter().map(|&d| d as usize).product()
    }

    /// Linear index of cell (x, y, z).
    #[inline]
    pub fn index(&self, x: u32, y: u32, z: u32) -> usize {
        (x + self.dims[0] * (y + self.dims[1] * z)) as usize
    }

    /// Cell coordinates of a linear index.
    #[inline]
    pub fn coords(&self, c: usize) -> [u32; 3] {
        let c = c as u32;
        let (nx, ny) = (self.dims[0], self.dims[1]);
        [c % nx, (c / nx) % ny, c / (nx * ny)]
    }

    /// Centre of cell (x, y, z).
    #[inline]
    pub fn cell_center(&self, x: u32, y: u32, z: u32) -> DVec3 {
        self.bounds.min
            + self.cell_size * DVec3::new(x as f64 + 0.5, y as f64 + 0.5, z as f64 + 0.5)
    }

    /// Box of cell (x, y, z).
    pub fn cell_box(&self, x: u32, y: u32, z: u32) -> Aabb {
        let min = self.bounds.min + self.cell_size * DVec3::new(x as f64, y as f64, z as f64);
        Aabb::new(min, min + self.cell_size)
    }

    /// Inclusive range of cells that may touch box `b` (widened by the
    /// rounding of the coordinate transform, so a box face on a cell
    /// boundary lists both cells); `None` when `b` misses the grid.
    pub fn cell_range(&self, b: &Aabb) -> Option<([u32; 3], [u32; 3])> {
        let mut lo = [0u32; 3];
        let mut hi = [0u32; 3];
        for a in 0..3 {
            let q0 = (b.min[a] - self.bounds.min[a]) / self.cell_size[a];
            let q1 = (b.max[a] - self.bounds.min[a]) / self.cell_size[a];
            // q carries at most ~3 roundings of its magnitude.
            let f0 = (q0 - gamma64(4) * (q0.abs() + 1.0)).floor();
            let f1 = (q1 + gamma64(4) * (q1.abs() + 1.0)).floor();
            if f0 >= self.dims[a] as f64 || f1 < 0.0 || f0.is_nan() || f1.is_nan() {
                return None;
            }
            lo[a] = f0.max(0.0) as u32;
            hi[a] = (f1 as u32).min(self.dims[a] - 1);
        }
        Some((lo, hi))
    }

    /// Calls `f` with the linear index of every cell triangle `t` touches
    /// (conservative SAT, see [`TriBoxTester`]).
    pub fn for_each_cell_of_triangle(&self, t: [DVec3; 3], mut f: impl FnMut(u32)) {
        self.for_each_cell_xyz_of_triangle(t, |[x, y, z]| f(self.index(x, y, z) as u32))
    }

    /// Like [`Self::for_each_cell_of_triangle`], with cell coordinates.
    pub fn for_each_cell_xyz_of_triangle(&self, t: [DVec3; 3], f: impl FnMut([u32; 3])) {
        let all = (
            [0; 3],
            [self.dims[0] - 1, self.dims[1] - 1, self.dims[2] - 1],
        );
        self.for_each_cell_xyz_of_triangle_in(t, all, f)
    }

    /// [`Self::for_each_cell_xyz_of_triangle`] restricted to the cells of
    /// the inclusive range `within`: the same cells there, none elsewhere,
    /// and no test for the others.
    pub fn for_each_cell_xyz_of_triangle_in(
        &self,
        t: [DVec3; 3],
        within: ([u32; 3], [u32; 3]),
        f: impl FnMut([u32; 3]),
    ) {
        self.for_each_cell_xyz_of_triangle_in_layers(t, within, 0..u32::MAX, f);
    }

    /// The cells [`Self::for_each_cell_xyz_of_triangle_in`] gives for
    /// `within` whose z lies in `layers`: the same cells there, so that
    /// `within`'s z-range cut into slabs, each on its own thread, gives
    /// them all, once (tested).
    pub fn for_each_cell_xyz_of_triangle_in_layers(
        &self,
        t: [DVec3; 3],
        within: ([u32; 3], [u32; 3]),
        layers: std::ops::Range<u32>,
        mut f: impl FnMut([u32; 3]),
    ) {
        let Some((mut lo, mut hi)) = self.cell_range(&Aabb::from_points(&t)) else {
            return;
        };
        for k in 0..3 {
            lo[k] = lo[k].max(within.0[k]);
            hi[k] = hi[k].min(within.1[k]);
            if lo[k] > hi[k] {
                return;
            }
        }
        // The layers' z-range within the triangle's, inclusive.
        let (z0, z1) = (
            lo[2].max(layers.start),
            hi[2].min(layers.end.saturating_sub(1)),
        );
        if z0 > z1 || layers.is_empty() {
            return;
        }
        let tester = TriBoxTester::new(t, self.cell_size * 0.5);
        let n = [hi[0] - lo[0], hi[1] - lo[1], hi[2] - lo[2]];
        // Along the longest side of the range, a row's passing cells are an
        // interval (the test is linear along it): its two ends are found
        // with the test, the cells between them taken without it (where
        // rounding alone would fail one of them, it is kept: conservative).
        // Tall triangles (a tool's flank from its floor to the stock's
        // top) are most of a machining job's tests.
        let a = (0..3).max_by_key(|&k| (n[k], k)).unwrap();
        if n[a] < ROW_SPAN_MIN_CELLS {
            for z in z0..=z1 {
                for y in lo[1]..=hi[1] {
                    for x in lo[0]..=hi[0] {
                        if tester.overlaps(self.cell_center(x, y, z)) {
                            f([x, y, z]);
                        }
                    }
                }
            }
            return;
        }
        let (b, c) = ((a + 1) % 3, (a + 2) % 3);
        let cs = self.cell_size[a];
        let o = self.bounds.min[a];
        // The rows' range along b and c, the layers' along z; a row along
        // z finds its ends over the whole range (as without layers) and
        // gives the cells of the layers between them.
        let (mut rlo, mut rhi) = (lo, hi);
        (rlo[2], rhi[2]) = (z0, z1);
        let (e0, e1) = if a == 2 { (z0, z1) } else { (0, u32::MAX) };
        let mut p = [0u32; 3];
        for jc in rlo[c]..=rhi[c] {
            for jb in rlo[b]..=rhi[b] {
                p[b] = jb;
                p[c] = jc;
                p[a] = lo[a];
                let row = self.cell_center(p[0], p[1], p[2]);
                let (i0, i1) = match tester.row_span(row, a, cs) {
                    RowSpan::Empty => continue,
                    RowSpan::Unknown => (lo[a], hi[a]),
                    RowSpan::Span(t0, t1) => {
                        // One cell beyond the estimate on each side.
                        let i0 = ((t0 - o) / cs - 1.5).floor().max(lo[a] as f64);
                        let i1 = ((t1 - o) / cs + 0.5).ceil().min(hi[a] as f64);
                        if i0 > i1 {
                            continue;
                        }
                        (i0 as u32, i1 as u32)
                    }
                };
                let pass = |i: u32, p: &mut [u32; 3]| {
                    p[a] = i;
                    tester.overlaps(self.cell_center(p[0], p[1], p[2]))
                };
                let Some(first) = (i0..=i1).find(|&i| pass(i, &mut p)) else {
                    continue;
                };
                let last = (first..=i1)
                    .rev()
                    .find(|&i| pass(i, &mut p))
                    .unwrap_or(first);
                for i in first.max(e0)..=last.min(e1) {
                    p[a] = i;
                    f(p);
                }
            }
        }
    }
}

/// Read access to a grid's cell references, implemented by the plain
/// [`Grid`] and by the classified grid of the `classify` crate; what
/// [`crate::flat::FlatGrid::new`] flattens.
pub trait CellRefs: Sync {
    /// The grid's geometry.
    fn shape(&self) -> &GridShape;
    /// Triangle ids referenced by cell `c`, sorted (grouped by structure).
    fn cell_refs(&self, c: usize) -> &[u32];
    /// Total number of references.
    fn ref_count(&self) -> usize;
}

impl CellRefs for Grid {
    fn shape(&self) -> &GridShape {
        &self.shape
    }
    fn cell_refs(&self, c: usize) -> &[u32] {
        Grid::cell_refs(self, c)
    }
    fn ref_count(&self) -> usize {
        self.refs.len()
    }
}

/// From this many cells [`CellRefsOf::of`] copies on every core.
const PARALLEL_COPY_CELLS: usize = 4096;

/// The references of some cells of a grid, copied: what an update of
/// those cells reads (`cast_vulkan`'s prepared update) while the grid goes
/// on to the next batch of volumes on another thread. Reading a cell it
/// does not hold is a contract violation and panics, naming the cell.
#[derive(Clone, Debug)]
pub struct CellRefsOf {
    shape: GridShape,
    /// The cells held, ascending, with their references'
    /// `refs[at[k]..at[k + 1]]`.
    cells: Vec<u32>,
    at: Vec<usize>,
    refs: Vec<u32>,
}

impl CellRefsOf {
    /// The references of `cells` (any order, repeats allowed) of `grid`.
    pub fn of(grid: &(impl CellRefs + ?Sized), cells: &[u32]) -> Self {
        use rayon::prelude::*;
        let mut sorted = cells.to_vec();
        sorted.sort_unstable();
        sorted.dedup();
        let mut at = Vec::with_capacity(sorted.len() + 1);
        let mut refs = Vec::new();
        if sorted.len() < PARALLEL_COPY_CELLS {
            for &c in &sorted {
                at.push(refs.len());
                refs.extend_from_slice(grid.cell_refs(c as usize));
            }
        } else {
            // A batch's tens of thousands of cells: their lists found and
            // copied on every core, in pieces of cells.
            let lists: Vec<&[u32]> = sorted
                .par_iter()
                .map(|&c| grid.cell_refs(c as usize))
                .collect();
            let mut n = 0;
            for l in &lists {
                at.push(n);
                n += l.len();
            }
            refs = vec![0; n];
            let mut pieces: Vec<(&[&[u32]], &mut [u32])> = Vec::new();
            let mut rest: &mut [u32] = &mut refs;
            for (k, chunk) in lists.chunks(PARALLEL_COPY_CELLS / 4).enumerate() {
                let start = at[k * (PARALLEL_COPY_CELLS / 4)];
                let len = chunk.iter().map(|l| l.len()).sum::<usize>();
                debug_assert_eq!(n - rest.len(), start);
                let (piece, tail) = rest.split_at_mut(len);
                pieces.push((chunk, piece));
                rest = tail;
            }
            pieces.into_par_iter().for_each(|(chunk, mut out)| {
                for l in chunk {
                    let (head, tail) = out.split_at_mut(l.len());
                    head.copy_from_slice(l);
                    out = tail;
                }
            });
        }
        at.push(refs.len());
        CellRefsOf {
            shape: *grid.shape(),
            cells: sorted,
            at,
            refs,
        }
    }

    /// The cells held, ascending.
    pub fn cells(&self) -> &[u32] {
        &self.cells
    }
}

impl CellRefs for CellRefsOf {
    fn shape(&self) -> &GridShape {
        &self.shape
    }
    fn cell_refs(&self, c: usize) -> &[u32] {
        match u32::try_from(c)
            .ok()
            .and_then(|c| self.cells.binary_search(&c).ok())
        {
            Some(k) => &self.refs[self.at[k]..self.at[k + 1]],
            None => panic!(
                "cell {c} is not among the {} cells copied",
                self.cells.len()
            ),
        }
    }
    /// The references of the cells held.
    fn ref_count(&self) -> usize {
        self.refs.len()
    }
}

impl Grid {
    /// The grid's geometry.
    pub fn shape(&self) -> &GridShape {
        &self.shape
    }

    /// The grid's box (the stock's box padded by [`padded_bounds`]).
    pub fn bounds(&self) -> Aabb {
        self.shape.bounds
    }

    /// Cell counts per axis.
    pub fn dims(&self) -> [u32; 3] {
        self.shape.dims
    }

    /// Edge lengths of one cell.
    pub fn cell_size(&self) -> DVec3 {
        self.shape.cell_size
    }

    /// Number of cells.
    pub fn cell_count(&self) -> usize {
        self.cell_start.len() - 1
    }

    /// Total number of cell references.
    pub fn ref_count(&self) -> usize {
        self.refs.len()
    }

    /// Box of a cell by linear index.
    pub fn cell_box_linear(&self, c: usize) -> Aabb {
        let [x, y, z] = self.shape.coords(c);
        self.shape.cell_box(x, y, z)
    }

    /// Triangle ids referenced by cell `c`, sorted (so grouped by structure).
    #[inline]
    pub fn cell_refs(&self, c: usize) -> &[u32] {
        &self.refs[self.cell_start[c] as usize..self.cell_start[c + 1] as usize]
    }

    /// The CSR offsets (`cell_count() + 1` entries).
    pub fn cell_starts(&self) -> &[u32] {
        &self.cell_start
    }

    /// Host memory held by the grid, in bytes.
    pub fn heap_bytes(&self) -> usize {
        (self.cell_start.capacity() + self.refs.capacity()) * 4
    }

    /// Checks the grid's invariants: offsets monotone and complete, every
    /// reference a valid triangle, each cell's references strictly
    /// increasing, and (exhaustively, slow) that each triangle is in exactly
    /// the cells the overlap test selects when `scene` is given.
    pub fn validate(&self, scene: Option<&Scene>) -> Result<(), String> {
        if self.cell_start.first() != Some(&0)
            || *self.cell_start.last().unwrap() as usize != self.refs.len()
        {
            return Err("cell offsets do not cover the references".into());
        }
        for c in 0..self.cell_count() {
            if self.cell_start[c] > self.cell_start[c + 1] {
                return Err(format!("cell {c}: offsets decrease"));
            }
            let r = self.cell_refs(c);
            if r.windows(2).any(|w| w[0] >= w[1]) {
                return Err(format!("cell {c}: references not strictly increasing"));
            }
        }
        if let Some(scene) = scene {
            if let Some(bad) = self
                .refs
                .iter()
                .find(|&&t| t as usize >= scene.triangle_count())
            {
                return Err(format!("reference to missing triangle {bad}"));
            }
            let half = self.shape.cell_size * 0.5;
            for c in 0..self.cell_count() {
                let b = self.cell_box_linear(c);
                let refs = self.cell_refs(c);
                let mut k = 0;
                for (id, t) in scene.triangles().iter().enumerate() {
                    let inside = TriBoxTester::new(*t, half).overlaps(b.center());
                    let listed = refs.get(k) == Some(&(id as u32));
                    if listed {
                        k += 1;
                    }
                    if inside != listed {
                        return Err(format!(
                            "cell {c}: triangle {id} overlap {inside} listed {listed}"
                        ));
                    }
                }
            }
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::generate::{menger, random};

    /// Every cell of the range tested, the way cells were found before the
    /// row spans.
    fn cells_by_testing_each(shape: &GridShape, t: [DVec3; 3]) -> Vec<[u32; 3]> {
        let tester = TriBoxTester::new(t, shape.cell_size * 0.5);
        let mut out = Vec::new();
        if let Some((lo, hi)) = shape.cell_range(&tester.bounds()) {
            for z in lo[2]..=hi[2] {
                for y in lo[1]..=hi[1] {
                    for x in lo[0]..=hi[0] {
                        if tester.overlaps(shape.cell_center(x, y, z)) {
                            out.push([x, y, z]);
                        }
                    }
                }
            }
        }
        out.sort_unstable();
        out
    }

    #[test]
    fn row_spans_find_exactly_the_cells_testing_each_cell_finds() {
        let mut r = crate::rng::SplitMix64::new(31);
        let b = Aabb::new(DVec3::new(-3.0, 1.0, -0.5), DVec3::new(9.0, 5.0, 2.5));
        let shape = GridShape::new(b, [61, 23, 17]);
        let cell = shape.cell_size;
        let (mut rows, mut cells) = (0, 0);
        for case in 0..6000 {
            let mut p = || DVec3::new(r.range(-4.0, 10.0), r.range(0.0, 6.0), r.range(-1.0, 3.0));
            let mut v = [p(), p(), p()];
            match case % 6 {
                // Tall and thin, as a tool's flank: nearly parallel to z.
                0 => {
                    v[1] = v[0] + DVec3::new(cell.x * 0.7, cell.y * 0.3, 0.0);
                    v[2] = v[0] + DVec3::new(r.range(-1e-7, 1e-7), 1e-9, 2.8);
                }
                // Exactly axis-parallel, on cell boundaries and centres.
                1 => {
                    let x = shape.bounds.min.x + cell.x * (r.below(61) as f64 * 0.5);
                    for q in &mut v {
                        q.x = x;
                    }
                }
                // Horizontal floors on a cell face.
                2 => {
                    let z = shape.bounds.min.z + cell.z * r.below(18) as f64;
                    for q in &mut v {
                        q.z = z;
                    }
                }
                // Small: within a cell or two.
                3 => {
                    v[1] = v[0] + (v[1] - v[0]) * 0.02;
                    v[2] = v[0] + (v[2] - v[0]) * 0.03;
                }
                // Slivers along a row.
                4 => v[2] = v[0] + (v[1] - v[0]) * r.range(0.0, 1.0) + DVec3::splat(1e-6),
                _ => {}
            }
            let want = cells_by_testing_each(&shape, v);
            let mut got = Vec::new();
            shape.for_each_cell_xyz_of_triangle(v, |c| got.push(c));
            got.sort_unstable();
            assert_eq!(got, want, "case {case}: {v:?}");
            cells += want.len();
            if let Some((lo, hi)) = shape.cell_range(&Aabb::from_points(&v)) {
                rows += (0..3).any(|a| hi[a] - lo[a] >= ROW_SPAN_MIN_CELLS) as usize;
            }
        }
        assert!(rows > 3000 && cells > 100_000, "{rows} {cells}");
    }

    #[test]
    fn layers_of_a_range_give_its_cells_once_in_its_order() {
        let mut r = crate::rng::SplitMix64::new(47);
        let b = Aabb::new(DVec3::new(-3.0, 1.0, -0.5), DVec3::new(9.0, 5.0, 2.5));
        let shape = GridShape::new(b, [61, 23, 17]);
        let cell = shape.cell_size;
        let mut cells = 0;
        for case in 0..3000 {
            let mut p = || DVec3::new(r.range(-4.0, 10.0), r.range(0.0, 6.0), r.range(-1.0, 3.0));
            let mut v = [p(), p(), p()];
            match case % 4 {
                // Tall: rows along z, whose ends are found over the range.
                0 => v[2] = v[0] + DVec3::new(r.range(-1e-7, 1e-7), 1e-9, 2.8),
                1 => {
                    v[1] = v[0] + DVec3::new(cell.x * 0.7, cell.y * 0.3, 0.0);
                    v[2] = v[0] + DVec3::new(0.0, 0.0, r.range(0.0, 3.0));
                }
                2 => v[2] = v[0] + (v[1] - v[0]) * r.range(0.0, 1.0) + DVec3::splat(1e-6),
                _ => {}
            }
            let lo = [r.below(20) as u32, r.below(8) as u32, r.below(6) as u32];
            let hi = [
                40 + r.below(21) as u32,
                12 + r.below(11) as u32,
                8 + r.below(9) as u32,
            ];
            let mut want = Vec::new();
            shape.for_each_cell_xyz_of_triangle_in(v, (lo, hi), |c| want.push(c));
            // The range's layers cut at random places, and layers past it.
            let mut cuts: Vec<u32> = (0..r.below(4)).map(|_| r.below(20) as u32).collect();
            cuts.extend([0, 20]);
            cuts.sort_unstable();
            for w in cuts.windows(2) {
                let mut got = Vec::new();
                shape.for_each_cell_xyz_of_triangle_in_layers(v, (lo, hi), w[0]..w[1], |c| {
                    got.push(c)
                });
                let mine: Vec<[u32; 3]> = want
                    .iter()
                    .copied()
                    .filter(|c| (w[0]..w[1]).contains(&c[2]))
                    .collect();
                assert_eq!(got, mine, "case {case}: {v:?} {lo:?}..{hi:?} layers {w:?}");
            }
            cells += want.len();
        }
        assert!(cells > 20_000, "{cells}");
    }

    #[test]
    fn a_coarser_shape_halves_the_cells_over_the_same_box_down_to_eight_per_axis() {
        let b = Aabb::new(DVec3::ZERO, DVec3::new(2.0, 1.0, 1.0));
        let cube = GridShape::new(b, [201, 201, 201]);
        let c = cube.coarser().unwrap();
        assert_eq!(c.dims, [160, 160, 160]);
        assert_eq!(c.bounds, b);
        let ratio = c.cell_count() as f64 / cube.cell_count() as f64;
        assert!((0.45..0.55).contains(&ratio), "{ratio}");
        let mut s = GridShape::new(b, [402, 201, 9]);
        assert_eq!(s.coarser().unwrap().dims, [319, 160, 8]);
        let mut steps = 0;
        while let Some(n) = s.coarser() {
            assert!(n.cell_count() < s.cell_count());
            s = n;
            steps += 1;
        }
        assert_eq!(s.dims, [8, 8, 8]);
        assert!(steps < 20, "{steps}");
    }

    #[test]
    fn auto_resolution_gives_twice_the_thesis_grid_for_menger5() {
        let b = padded_bounds(&Aabb::new(DVec3::splat(-1.0), DVec3::ONE));
        assert_eq!(auto_resolution(&b, 168_528), [201, 201, 201]);
        // menger:6: the cap.
        assert_eq!(auto_resolution(&b, 1_348_224), [203, 203, 203]);
        assert_eq!(auto_resolution(&b, 12), [8, 8, 8]);
    }

    #[test]
    fn grid_matches_brute_force_assignment() {
        for (scene, dims) in [(menger(2, false), [7, 9, 8]), (random(12, 4), [10, 6, 10])] {
            let g = GridBuilder::new(&scene)
                .resolution(Resolution::Fixed(dims))
                .threads(3)
                .build()
                .unwrap();
            g.validate(Some(&scene)).unwrap();
            assert!(g.ref_count() > 0);
        }
    }

    #[test]
    fn result_does_not_depend_on_thread_count() {
        let scene = random(40, 9);
        let a = GridBuilder::new(&scene).threads(1).build().unwrap();
        let b = GridBuilder::new(&scene).threads(5).build().unwrap();
        assert_eq!(a.cell_starts(), b.cell_starts());
        assert_eq!(a.refs, b.refs);
    }

    /// A copy of some cells' references reads as the grid did for those
    /// cells (given in any order, with repeats), counts just theirs, and
    /// refuses the others by name: a few cells copied on one thread, many
    /// on every core.
    #[test]
    fn cell_refs_of_some_cells_read_as_the_grid() {
        for n in [9, 40] {
            cell_refs_of_some_cells_at(n);
        }
    }

    fn cell_refs_of_some_cells_at(res: u32) {
        let scene = menger(2, false);
        let g = GridBuilder::new(&scene)
            .resolution(Resolution::Fixed([res; 3]))
            .build()
            .unwrap();
        let n = g.shape().cell_count() as u32;
        let cells: Vec<u32> = (0..n).rev().step_by(7).chain([0, 7, 7]).collect();
        let copy = CellRefsOf::of(&g, &cells);
        assert_eq!(copy.cells().len() >= PARALLEL_COPY_CELLS, res > 9);
        assert!(copy.cells().windows(2).all(|w| w[0] < w[1]));
        let mut want = 0;
        for &c in copy.cells() {
            assert_eq!(
                copy.cell_refs(c as usize),
                g.cell_refs(c as usize),
                "cell {c}"
            );
            want += g.cell_refs(c as usize).len();
        }
        assert!(want > 0);
        assert_eq!(copy.ref_count(), want);
        assert_eq!(copy.shape(), g.shape());
        let other = (0..n).find(|c| !copy.cells().contains(c)).unwrap() as usize;
        let refused = std::panic::catch_unwind(|| copy.cell_refs(other).len());
        let msg = refused.unwrap_err();
        let msg = msg.downcast_ref::<String>().unwrap();
        assert!(msg.contains(&format!("cell {other} ")), "{msg}");
    }

    #[test]
    fn bad_resolutions_are_errors() {
        let scene = menger(1, false);
        for dims in [[0, 4, 4], [2048, 2048, 2048]] {
            assert!(matches!(
                GridBuilder::new(&scene)
                    .resolution(Resolution::Fixed(dims))
                    .build(),
                Err(GridError::BadResolution { .. })
            ));
        }
    }

    #[test]
    fn stock_faces_are_not_on_the_grid_boundary() {
        let scene = menger(0, false);
        let g = GridBuilder::new(&scene).build().unwrap();
        assert!(g.bounds().min.x < -1.0 && g.bounds().max.z > 1.0);
        // Every stock triangle lies in boundary-adjacent cells only.
        assert!(g.ref_count() >= 12);
    }
}
