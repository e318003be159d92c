//! The classified grid: classes per cell, references in surface cells only,
//! merged volume by volume.

use crate::refs::{Pairs, Refs};
use crate::volume::{classify_volume, classify_volume_where, VolumeClasses};
use crate::Class;
use grid::{CellRefs, GridShape, Scene};
use std::sync::atomic::{AtomicUsize, Ordering};
use std::sync::Mutex;

/// Volumes a batch of [`ClassifiedGrid::add_volumes`] gives each worker.
const VOLUMES_PER_WORKER_AND_BATCH: u32 = 64;

/// A range of cells a chain worker takes: its first cell, their classes
/// and references.
type Piece<'a> = (usize, &'a mut [Class], &'a mut [Vec<u32>]);

/// Cell changes a thread applying a chain of deltas should have at least.
const CHAIN_CHANGES_PER_THREAD: usize = 4096;

/// Box cells (and surface pairs) a merge worker should have at least.
const MERGE_CELLS_PER_WORKER: usize = 16_384;

/// Thesis Table 1: the class of a cell that was `prev` after a volume whose
/// class there is `new`.
pub fn merge(prev: Class, new: Class) -> Class {
    match (prev, new) {
        (_, Class::Inside) => Class::Outside,
        (p, Class::Outside) => p,
        (Class::Outside, Class::Surface) => Class::Outside,
        (_, Class::Surface) => Class::Surface,
    }
}

/// The cells an update changed (class or references), sorted, unique.
#[derive(Clone, Debug, Default, PartialEq, Eq)]
pub struct Changes {
    /// Linear cell indices.
    pub cells: Vec<u32>,
    /// Of `cells`, those whose references may have changed, sorted, unique:
    /// every cell whose list changed. An undo or redo of deltas leaves out
    /// the cells whose class alone changed (most of a far jump's: cells
    /// cut away or given back, empty either way); a merge lists all of
    /// `cells`. What the flattened grids and the device need.
    pub refs: Vec<u32>,
}

impl Changes {
    /// A merge's changes: every changed cell's references may have changed.
    fn merged(cells: Vec<u32>) -> Self {
        Changes {
            refs: cells.clone(),
            cells,
        }
    }
}

/// A merge of volumes as a change of the grid, both ways: the cells its
/// volumes changed (a cell that gained references: its old length and the
/// references added; a cell that went outside: its old list) and the
/// column tops, before and after, so that
/// [`ClassifiedGrid::undo`] takes the volumes out again and
/// [`ClassifiedGrid::redo`] puts them back without classifying them (a
/// playback's jumps, back and forth, without a replay).
#[derive(Clone, Debug, Default)]
pub struct Delta {
    /// Structures merged before and after.
    volumes: (u32, u32),
    /// The structures found overlapping themselves by the merge.
    overlapping: Vec<u32>,
    ref_count: (usize, usize),
    /// Each cell the volumes changed.
    cells: Vec<CellChange>,
    /// The tops of the columns under the volumes: (column, before, after).
    tops: Vec<(u32, u32, u32)>,
}

/// How a merge changed a cell.
#[derive(Clone, Debug)]
enum CellChange {
    /// It kept its references and gained `added` after them (a surface
    /// cell's usual change: merging appends): `len` references before.
    Grew {
        cell: u32,
        class: (Class, Class),
        len: u32,
        added: Vec<u32>,
    },
    /// Its references were replaced (a cell going outside: once a cell's
    /// life, outside is final).
    Replaced {
        cell: u32,
        class: (Class, Class),
        refs: (Vec<u32>, Vec<u32>),
    },
}

impl CellChange {
    fn cell(&self) -> u32 {
        match self {
            CellChange::Grew { cell, .. } | CellChange::Replaced { cell, .. } => *cell,
        }
    }

    /// Whether the cell's references differ before and after.
    fn changes_refs(&self) -> bool {
        match self {
            CellChange::Grew { added, .. } => !added.is_empty(),
            CellChange::Replaced { refs, .. } => refs.0 != refs.1,
        }
    }

    /// Sets the cell's class and references as they were before the
    /// change, or with `after` as it left them.
    fn apply(&self, class: &mut Class, refs: &mut Vec<u32>, after: bool) {
        let side = |p: &(Class, Class)| if after { p.1 } else { p.0 };
        match self {
            CellChange::Grew {
                class: c,
                len,
                added,
                ..
            } => {
                *class = side(c);
                if after {
                    refs.extend_from_slice(added);
                } else {
                    refs.truncate(*len as usize);
                }
            }
            CellChange::Replaced {
                class: c, refs: r, ..
            } => {
                *class = side(c);
                refs.clear();
                refs.extend_from_slice(if after { &r.1 } else { &r.0 });
            }
        }
    }
}

impl Delta {
    /// The structures merged before: what [`ClassifiedGrid::undo`] returns
    /// the grid to.
    pub fn start(&self) -> u32 {
        self.volumes.0
    }

    /// The structures merged after: what [`ClassifiedGrid::redo`] brings
    /// the grid to.
    pub fn end(&self) -> u32 {
        self.volumes.1
    }

    /// Host bytes held.
    pub fn bytes(&self) -> usize {
        std::mem::size_of::<Self>()
            + self.cells.capacity() * std::mem::size_of::<CellChange>()
            + self
                .cells
                .iter()
                .map(|c| match c {
                    CellChange::Grew { added, .. } => added.capacity() * 4,
                    CellChange::Replaced { refs, .. } => {
                        (refs.0.capacity() + refs.1.capacity()) * 4
                    }
                })
                .sum::<usize>()
            + self.tops.capacity() * 12
            + self.overlapping.capacity() * 4
    }
}

/// Cells and columns met already (bit sets).
struct Seen {
    cells: Vec<u64>,
    columns: Vec<u64>,
}

impl Seen {
    fn new(cells: usize, columns: usize) -> Self {
        Seen {
            cells: vec![0; cells.div_ceil(64)],
            columns: vec![0; columns.div_ceil(64)],
        }
    }

    /// Whether `bit` is met for the first time (marking it).
    fn first(set: &mut [u64], bit: u32) -> bool {
        let (w, b) = ((bit / 64) as usize, 1u64 << (bit % 64));
        let new = set[w] & b == 0;
        set[w] |= b;
        new
    }

    fn cell(&mut self, c: u32) -> bool {
        Self::first(&mut self.cells, c)
    }

    fn column(&mut self, c: u32) -> bool {
        Self::first(&mut self.columns, c)
    }
}

/// [`Delta`] while it is recorded: the cells and columns saved so far.
struct Recording<'a> {
    delta: &'a mut Delta,
    seen: Seen,
    /// The cells saved, before the merge: (cell, class, references).
    old: Vec<(u32, Class, Vec<u32>)>,
    /// The length of the grid's overlapping list before.
    overlapping: usize,
}

impl Recording<'_> {
    /// Saves what `vc` can change in `g`, where not saved yet.
    fn save(&mut self, g: &ClassifiedGrid, vc: &VolumeClasses) {
        let shape = &g.shape;
        let mut keep = |c: usize, old: &mut Vec<(u32, Class, Vec<u32>)>| {
            if g.classes[c] != Class::Outside && self.seen.cell(c as u32) {
                old.push((c as u32, g.classes[c], g.refs.cell(c).to_vec()));
            }
        };
        for (l, &c) in vc.classes.iter().enumerate() {
            if c == Class::Inside {
                keep(vc.global(shape, l), &mut self.old);
            }
        }
        for &(c, _) in &vc.surface {
            keep(c as usize, &mut self.old);
        }
        let nx = shape.dims[0];
        for y in vc.lo[1]..vc.lo[1] + vc.size[1] {
            for x in vc.lo[0]..vc.lo[0] + vc.size[0] {
                let col = x + nx * y;
                if self.seen.column(col) {
                    let top = g.tops[col as usize];
                    self.delta.tops.push((col, top, top));
                }
            }
        }
    }

    /// The saved cells' and columns' values after the merge.
    fn finish(self, g: &ClassifiedGrid) {
        let d = self.delta;
        for (cell, class, refs) in self.old {
            let (now, new) = (g.classes[cell as usize], g.refs.cell(cell as usize));
            if now == class && *new == refs {
                continue;
            }
            d.cells.push(if new.starts_with(&refs) {
                CellChange::Grew {
                    cell,
                    class: (class, now),
                    len: refs.len() as u32,
                    added: new[refs.len()..].to_vec(),
                }
            } else {
                CellChange::Replaced {
                    cell,
                    class: (class, now),
                    refs: (refs, new.to_vec()),
                }
            });
        }
        // By cell: a chain's ranges of cells find their changes by halves.
        d.cells.sort_unstable_by_key(CellChange::cell);
        for t in &mut d.tops {
            t.2 = g.tops[t.0 as usize];
        }
        d.volumes.1 = g.volumes;
        d.ref_count.1 = g.ref_count;
        d.overlapping = g.overlapping[self.overlapping..].to_vec();
    }
}

/// Counts over the classified grid.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct Stats {
    /// Cells without material.
    pub outside: usize,
    /// Cells that keep triangles.
    pub surface: usize,
    /// Cells entirely in material.
    pub inside: usize,
    /// References in surface cells.
    pub cell_refs: usize,
    /// Host bytes held (classes, per-cell lists and their references).
    pub bytes: usize,
}

/// The grid's cells, each with a [`Class`]; surface cells keep their
/// triangle references (sorted by id, so grouped by structure), the others
/// none.
#[derive(Clone, Debug)]
pub struct ClassifiedGrid {
    shape: GridShape,
    classes: Vec<Class>,
    refs: Refs,
    ref_count: usize,
    volumes: u32,
    /// Per column (x, y): one more than the highest z whose cell is not
    /// outside, 0 when the whole column is. Outside is final (Table 1), so
    /// tops only fall, and a volume need not be classified above the
    /// highest top under it.
    tops: Vec<u32>,
    /// Structures found overlapping themselves, in merge order.
    overlapping: Vec<u32>,
}

impl ClassifiedGrid {
    /// Classifies the stock (structure 0): its outside is outside, its
    /// surface cells keep the stock's triangles, its interior is inside.
    pub fn new(scene: &Scene, shape: GridShape) -> Self {
        let vc = classify_volume(&shape, scene, 0);
        // The stock's box is the grid (the usual fit): the same cells in
        // the same order, its classes the grid's (surface where its pairs
        // are, as set below); else its classes placed in an outside grid.
        let fits = vc.lo == [0; 3] && vc.size == shape.dims;
        let mut g = Self {
            shape,
            classes: if fits {
                Vec::new()
            } else {
                vec![Class::Outside; shape.cell_count()]
            },
            refs: Refs::Lists(Vec::new()),
            ref_count: 0,
            volumes: 1,
            tops: vec![shape.dims[2]; (shape.dims[0] * shape.dims[1]) as usize],
            overlapping: Vec::new(),
        };
        if vc.overlaps_itself {
            g.overlapping.push(0);
        }
        if fits {
            g.classes = vc.classes;
        } else {
            for (l, &c) in vc.classes.iter().enumerate() {
                if c == Class::Inside {
                    g.classes[vc.global(&shape, l)] = Class::Inside;
                }
            }
        }
        for &(c, _) in &vc.surface {
            g.classes[c as usize] = Class::Surface;
        }
        // Packed: a full build goes on packing; a change unpacks.
        (g.refs, g.ref_count) = Refs::pack(None, std::slice::from_ref(&vc.surface), &g.classes);
        g.lower_tops(([0, 0], [shape.dims[0], shape.dims[1]]));
        g
    }

    /// Lowers the tops of the columns `lo..hi` (x, y, exclusive) to their
    /// highest cell that is not outside.
    fn lower_tops(&mut self, (lo, hi): ([u32; 2], [u32; 2])) {
        let nx = self.shape.dims[0];
        for y in lo[1]..hi[1] {
            for x in lo[0]..hi[0] {
                let top = &mut self.tops[(x + nx * y) as usize];
                while *top > 0 && self.classes[self.shape.index(x, y, *top - 1)] == Class::Outside {
                    *top -= 1;
                }
            }
        }
    }

    /// The z-layers below which structure `id` can change a cell: the
    /// highest top of the columns under its box.
    fn z_end(&self, scene: &Scene, id: u32) -> u32 {
        let Some((lo, hi)) = self
            .shape
            .cell_range(&scene.structures()[id as usize].bounds)
        else {
            return 0;
        };
        let nx = self.shape.dims[0];
        let mut end = 0;
        for y in lo[1]..=hi[1] {
            let row = &self.tops[(lo[0] + nx * y) as usize..=(hi[0] + nx * y) as usize];
            end = end.max(row.iter().copied().max().unwrap_or(0));
        }
        end
    }

    /// Structure `id` classified where it can change the grid.
    fn classify(&self, scene: &Scene, id: u32) -> VolumeClasses {
        classify_volume_where(&self.shape, scene, id, self.z_end(scene, id), |c| {
            self.classes[c] == Class::Outside
        })
    }

    /// The grid's geometry.
    pub fn grid_shape(&self) -> &GridShape {
        &self.shape
    }

    /// Class of cell `c`.
    pub fn class(&self, c: usize) -> Class {
        self.classes[c]
    }

    /// All classes by linear cell index.
    pub fn classes(&self) -> &[Class] {
        &self.classes
    }

    /// The structures merged so far whose meshes overlap themselves (a
    /// winding number other than 0 or 1 at a classified cell's centre):
    /// the counting casters count such a mesh's layers, not their union,
    /// and disagree with each other where it does. Found where it matters,
    /// below the tops of material; an overlap thinner than a cell can be
    /// missed.
    pub fn self_overlapping(&self) -> &[u32] {
        &self.overlapping
    }

    /// Number of structures merged so far (the stock counts).
    pub fn merged_structures(&self) -> u32 {
        self.volumes
    }

    /// Merges structure `id` of `scene` (a volume added after those already
    /// merged) and returns the cells that changed.
    pub fn add_volume(&mut self, scene: &Scene, id: u32) -> Changes {
        let vc = self.classify(scene, id);
        self.refs.lists();
        self.merge_batch(&[vc], 1, Some(true))
    }

    /// Merges the structures `ids` (in order) with `threads` workers: the
    /// volumes are classified in parallel, then merged in id order, so the
    /// result is identical to calling [`Self::add_volume`] for each.
    pub fn add_volumes(
        &mut self,
        scene: &Scene,
        ids: std::ops::Range<u32>,
        threads: usize,
    ) -> Changes {
        self.add_volumes_with_progress(scene, ids, threads, &|_| {})
    }

    /// [`Self::add_volumes`] calling `progress` with the fraction merged.
    pub fn add_volumes_with_progress(
        &mut self,
        scene: &Scene,
        ids: std::ops::Range<u32>,
        threads: usize,
        progress: &(dyn Fn(f64) + Sync),
    ) -> Changes {
        self.add(scene, ids, threads, progress, true, None)
    }

    /// [`Self::add_volumes`], also returning the merge as a [`Delta`], for
    /// [`Self::undo`] and [`Self::redo`].
    pub fn add_volumes_recorded(
        &mut self,
        scene: &Scene,
        ids: std::ops::Range<u32>,
        threads: usize,
    ) -> (Changes, Delta) {
        let mut delta = Delta {
            volumes: (self.volumes, self.volumes),
            ref_count: (self.ref_count, self.ref_count),
            ..Delta::default()
        };
        let changes = self.add(scene, ids, threads, &|_| {}, true, Some(&mut delta));
        (changes, delta)
    }

    /// Takes out the volumes whose merge `delta` recorded: the grid is
    /// again what it was before that merge (classes, references, column
    /// tops), provided it is what the merge made (every later merge undone
    /// first, latest first). Returns the cells it changed.
    pub fn undo(&mut self, delta: &Delta) -> Changes {
        let changes = self.apply_cells(delta, false);
        self.finish_undo(std::slice::from_ref(delta));
        changes
    }

    /// Puts back the volumes whose merge `delta` recorded, without
    /// classifying them: the grid is what the merge made, provided it is
    /// what the merge started from. Returns the cells it changed.
    pub fn redo(&mut self, delta: &Delta) -> Changes {
        let changes = self.apply_cells(delta, true);
        self.finish_redo(std::slice::from_ref(delta));
        changes
    }

    /// [`Self::undo`] of a chain of deltas (each ending where the next
    /// begins, the last where the grid is), latest first, on `threads`
    /// threads: each takes ranges of cells and applies every delta's
    /// changes there in the chain's order.
    pub fn undo_chain(&mut self, chain: &[Delta], threads: usize) -> Changes {
        let changes = self.apply_chain(chain, false, threads);
        self.finish_undo(chain);
        changes
    }

    /// [`Self::redo`] of a chain of deltas (each ending where the next
    /// begins, the first where the grid is), earliest first, on `threads`
    /// threads (as [`Self::undo_chain`]).
    pub fn redo_chain(&mut self, chain: &[Delta], threads: usize) -> Changes {
        let changes = self.apply_chain(chain, true, threads);
        self.finish_redo(chain);
        changes
    }

    /// Sets the cells and column tops `delta` recorded as they were
    /// before it, or with `after` as it left them; the cells changed (a
    /// delta's are sorted by cell, one change a cell).
    fn apply_cells(&mut self, delta: &Delta, after: bool) -> Changes {
        let mut changes = Changes {
            cells: Vec::with_capacity(delta.cells.len()),
            refs: Vec::new(),
        };
        let lists = self.refs.lists();
        for ch in &delta.cells {
            let i = ch.cell() as usize;
            ch.apply(&mut self.classes[i], &mut lists[i], after);
            changes.cells.push(ch.cell());
            if ch.changes_refs() {
                changes.refs.push(ch.cell());
            }
        }
        self.apply_tops(delta, after);
        changes
    }

    fn apply_tops(&mut self, delta: &Delta, after: bool) {
        for &(col, before, later) in &delta.tops {
            self.tops[col as usize] = if after { later } else { before };
        }
    }

    /// The deltas of `chain` applied one after another (`after`: redone,
    /// earliest first; else undone, latest first), cell by cell: a cell's
    /// changes stay in the chain's order, cells are independent, so
    /// ranges of cells go to `threads` threads (each delta's changes are
    /// sorted by cell: a range's are found by halves). The cells changed,
    /// sorted, unique.
    fn apply_chain(&mut self, chain: &[Delta], after: bool, threads: usize) -> Changes {
        let order: Vec<&Delta> = if after {
            chain.iter().collect()
        } else {
            chain.iter().rev().collect()
        };
        let changes: usize = chain.iter().map(|d| d.cells.len()).sum();
        let threads = threads.clamp(1, changes / CHAIN_CHANGES_PER_THREAD + 1);
        let n = self.classes.len();
        // Several ranges a thread, for the work-stealing to even out.
        let pieces = (changes / 256).clamp(1, 16 * threads);
        let size = n.div_ceil(pieces).max(1);
        let work: Vec<Mutex<Piece>> = self
            .classes
            .chunks_mut(size)
            .zip(self.refs.lists().chunks_mut(size))
            .enumerate()
            .map(|(k, (c, r))| Mutex::new((k * size, c, r)))
            .collect();
        let next = AtomicUsize::new(0);
        let run = || {
            let mut out = Vec::new();
            loop {
                let k = next.fetch_add(1, Ordering::Relaxed);
                let Some(piece) = work.get(k) else {
                    return out;
                };
                let mut piece = piece.lock().unwrap_or_else(|e| e.into_inner());
                let (lo, classes, refs) = &mut *piece;
                let (lo, hi) = (*lo as u32, (*lo + classes.len()) as u32);
                let (mut cells, mut listed) = (Vec::new(), Vec::new());
                for d in &order {
                    let a = d.cells.partition_point(|c| c.cell() < lo);
                    let b = a + d.cells[a..].partition_point(|c| c.cell() < hi);
                    for ch in &d.cells[a..b] {
                        let i = (ch.cell() - lo) as usize;
                        ch.apply(&mut classes[i], &mut refs[i], after);
                        cells.push(ch.cell());
                        if ch.changes_refs() {
                            listed.push(ch.cell());
                        }
                    }
                }
                for v in [&mut cells, &mut listed] {
                    v.sort_unstable();
                    v.dedup();
                }
                out.push((
                    k,
                    Changes {
                        cells,
                        refs: listed,
                    },
                ));
            }
        };
        let mut done: Vec<(usize, Changes)> = if threads == 1 {
            run()
        } else {
            std::thread::scope(|s| {
                let handles: Vec<_> = (0..threads).map(|_| s.spawn(run)).collect();
                handles
                    .into_iter()
                    .flat_map(|h| h.join().expect("a chain worker panicked"))
                    .collect()
            })
        };
        drop(work);
        done.sort_unstable_by_key(|(k, _)| *k);
        for d in &order {
            self.apply_tops(d, after);
        }
        let mut changes = Changes::default();
        for (_, c) in done {
            changes.cells.extend(c.cells);
            changes.refs.extend(c.refs);
        }
        changes
    }

    /// The counts before the first delta of `chain` (all undone).
    fn finish_undo(&mut self, chain: &[Delta]) {
        let Some(first) = chain.first() else {
            return;
        };
        self.volumes = first.volumes.0;
        let dropped: usize = chain.iter().map(|d| d.overlapping.len()).sum();
        self.overlapping.truncate(self.overlapping.len() - dropped);
        self.ref_count = first.ref_count.0;
    }

    /// The counts after the last delta of `chain` (all redone).
    fn finish_redo(&mut self, chain: &[Delta]) {
        let Some(last) = chain.last() else {
            return;
        };
        self.volumes = last.volumes.1;
        for d in chain {
            self.overlapping.extend_from_slice(&d.overlapping);
        }
        self.ref_count = last.ref_count.1;
    }

    /// [`Self::add_volumes_with_progress`] without the change list: the
    /// same grid, for a build that uploads it whole (listing, sorting and
    /// deduplicating every changed cell of a full scene cost more than a
    /// tenth of its merge).
    pub fn build_volumes(
        &mut self,
        scene: &Scene,
        ids: std::ops::Range<u32>,
        threads: usize,
        progress: &(dyn Fn(f64) + Sync),
    ) {
        self.add(scene, ids, threads, progress, false, None);
    }

    fn add(
        &mut self,
        scene: &Scene,
        ids: std::ops::Range<u32>,
        threads: usize,
        progress: &(dyn Fn(f64) + Sync),
        record: bool,
        delta: Option<&mut Delta>,
    ) -> Changes {
        let threads = threads.max(1);
        // A packed grid merged without a change list stays packed: the
        // volumes' classes are merged batch by batch, their surface pairs
        // kept and packed with the grid's references once at the end.
        let packing = !record && delta.is_none() && matches!(self.refs, Refs::Packed { .. });
        if !packing {
            self.refs.lists();
        }
        let mut steps: Vec<Pairs> = Vec::new();
        let mut recording = delta.map(|delta| Recording {
            delta,
            seen: Seen::new(self.classes.len(), self.tops.len()),
            old: Vec::new(),
            overlapping: self.overlapping.len(),
        });
        let mut changed = Vec::new();
        let total = ids.len().max(1);
        // Batches bound the memory of classified-but-unmerged volumes, and
        // a batch's volumes see the tops of before it: small batches let a
        // job's later passes skip what its earlier ones removed.
        let batch = VOLUMES_PER_WORKER_AND_BATCH * threads as u32;
        let mut start = ids.start;
        while start < ids.end {
            let end = (start + batch).min(ids.end);
            let n = (end - start) as usize;
            let slots: Vec<Mutex<Option<VolumeClasses>>> =
                (0..n).map(|_| Mutex::new(None)).collect();
            let next = AtomicUsize::new(0);
            let this = &*self;
            // One volume (a live update) is classified here: a thread costs
            // tens of microseconds to start, more than a small volume.
            if n == 1 {
                *slots[0].lock().unwrap_or_else(|e| e.into_inner()) =
                    Some(this.classify(scene, start));
            } else {
                std::thread::scope(|s| {
                    for _ in 0..threads.min(n) {
                        s.spawn(|| loop {
                            let k = next.fetch_add(1, Ordering::Relaxed);
                            if k >= n {
                                return;
                            }
                            let vc = this.classify(scene, start + k as u32);
                            *slots[k].lock().unwrap_or_else(|e| e.into_inner()) = Some(vc);
                        });
                    }
                });
            }
            let batch: Vec<VolumeClasses> = slots
                .into_iter()
                .map(|s| {
                    s.into_inner()
                        .unwrap_or_else(|e| e.into_inner())
                        .expect("volume classified")
                })
                .collect();
            if let Some(r) = &mut recording {
                for vc in &batch {
                    r.save(self, vc);
                }
            }
            if packing {
                self.merge_batch(&batch, threads, None);
                steps.extend(batch.into_iter().map(|vc| vc.surface));
            } else {
                changed.extend(self.merge_batch(&batch, threads, Some(record)).cells);
            }
            progress((end - ids.start) as f64 / total as f64);
            start = end;
        }
        if packing {
            (self.refs, self.ref_count) = Refs::pack(Some(&self.refs), &steps, &self.classes);
        }
        if let Some(r) = recording {
            r.finish(self);
        }
        changed.sort_unstable();
        changed.dedup();
        Changes::merged(changed)
    }

    /// Merges classified volumes in order. The cells are split into ranges
    /// of rows, one per worker; each worker applies every volume to its own
    /// range (a contiguous range of linear cell indices), so the result is
    /// the same as applying the volumes one by one.
    /// `record`: whether to list the changed cells; `None`: the classes
    /// alone (a packed build, its references packed at its end).
    fn merge_batch(
        &mut self,
        batch: &[VolumeClasses],
        threads: usize,
        record: Option<bool>,
    ) -> Changes {
        for vc in batch {
            if vc.overlaps_itself {
                self.overlapping.push(vc.structure);
            }
            debug_assert_eq!(
                vc.structure, self.volumes,
                "volumes must be merged in id order"
            );
            self.volumes = self.volumes.max(vc.structure + 1);
        }
        // A worker per range pays off only with enough cells to visit
        // (starting one costs about as much as merging ~10^4 cells): the
        // replay of small volumes merges on this thread.
        let work: usize = batch
            .iter()
            .map(|vc| vc.classes.len() + vc.surface.len())
            .sum();
        let parts = threads.min(work / MERGE_CELLS_PER_WORKER + 1);
        let changes = self.merge_in_parts(batch, parts, record);
        for vc in batch {
            let [x, y, _] = vc.lo;
            self.lower_tops(([x, y], [x + vc.size[0], y + vc.size[1]]));
        }
        changes
    }

    /// [`Self::merge_batch`] on `parts` ranges of cell rows (1: this
    /// thread), cut where the batch's volumes give each about the same
    /// work ([`row_bounds`]: a job's moves at one depth lie in a few
    /// z-layers, which slabs of layers gave to a few workers); `record`
    /// `None`: the classes alone (the references packed).
    fn merge_in_parts(
        &mut self,
        batch: &[VolumeClasses],
        parts: usize,
        record: Option<bool>,
    ) -> Changes {
        let shape = self.shape;
        let nx = shape.dims[0] as usize;
        let rows = (shape.dims[1] * shape.dims[2]) as usize;
        let mut results: Vec<(Vec<u32>, isize)> = Vec::new();
        let listed = record == Some(true);
        let mut lists: Option<&mut [Vec<u32>]> = match record {
            Some(_) => Some(self.refs.lists()),
            None => None,
        };
        if parts <= 1 || rows <= 1 {
            // One worker: no thread to start (the common incremental case).
            let mut changed = Vec::new();
            let mut delta = 0isize;
            let mut refs = lists.as_deref_mut();
            for vc in batch {
                delta += apply_rows(
                    &shape,
                    vc,
                    0..rows as u32,
                    &mut self.classes,
                    refs.as_deref_mut(),
                    listed.then_some(&mut changed),
                );
            }
            results.push((changed, delta));
        } else {
            let bounds = row_bounds(&shape, batch, parts);
            std::thread::scope(|s| {
                let mut classes: &mut [Class] = &mut self.classes;
                let mut refs = lists;
                let mut handles = Vec::new();
                for w in bounds.windows(2) {
                    let (r0, r1) = (w[0], w[1]);
                    let cells = (r1 - r0) as usize * nx;
                    let (c, rest_c) = classes.split_at_mut(cells);
                    classes = rest_c;
                    let mut r = match refs.take() {
                        Some(all) => {
                            let (r, rest_r) = all.split_at_mut(cells);
                            refs = Some(rest_r);
                            Some(r)
                        }
                        None => None,
                    };
                    if r0 == r1 {
                        continue;
                    }
                    handles.push(s.spawn(move || {
                        let mut changed = Vec::new();
                        let mut delta = 0isize;
                        for vc in batch {
                            let ch = listed.then_some(&mut changed);
                            delta += apply_rows(&shape, vc, r0..r1, c, r.as_deref_mut(), ch);
                        }
                        (changed, delta)
                    }));
                }
                results = handles
                    .into_iter()
                    .map(|h| h.join().expect("merge worker panicked"))
                    .collect();
            });
        }
        let mut cells = Vec::new();
        for (c, d) in results {
            cells.extend(c);
            self.ref_count = (self.ref_count as isize + d) as usize;
        }
        cells.sort_unstable();
        cells.dedup();
        Changes::merged(cells)
    }

    /// Counts of cells per class, references and host bytes.
    pub fn stats(&self) -> Stats {
        let mut s = Stats {
            cell_refs: self.ref_count,
            ..Stats::default()
        };
        for c in &self.classes {
            match c {
                Class::Outside => s.outside += 1,
                Class::Surface => s.surface += 1,
                Class::Inside => s.inside += 1,
            }
        }
        s.bytes = self.classes.len() + self.tops.len() * 4 + self.refs.bytes();
        s
    }

    /// Checks the invariants: surface cells have triangles, other cells none;
    /// references sorted and counted; every cell a triangle of a merged
    /// structure touches is outside (removed) or a surface cell holding it.
    pub fn validate(&self, scene: &Scene) -> Result<(), String> {
        let mut total = 0;
        for (c, cls) in self.classes.iter().enumerate() {
            let r = self.refs.cell(c);
            match cls {
                Class::Surface if r.is_empty() => {
                    return Err(format!("surface cell {c} has no triangle"))
                }
                Class::Outside | Class::Inside if !r.is_empty() => {
                    return Err(format!("{cls:?} cell {c} holds {} references", r.len()))
                }
                _ => {}
            }
            if r.windows(2).any(|w| w[0] >= w[1]) {
                return Err(format!("cell {c}: references not strictly increasing"));
            }
            total += r.len();
        }
        if total != self.ref_count {
            return Err(format!("reference count {} != {total}", self.ref_count));
        }
        let merged = scene.structures().iter().take(self.volumes as usize);
        for info in merged {
            for t in info.first_triangle..info.first_triangle + info.triangle_count {
                let mut err = None;
                self.shape
                    .for_each_cell_of_triangle(scene.triangle(t), |c| {
                        let c = c as usize;
                        let ok = match self.classes[c] {
                            Class::Outside => true,
                            Class::Surface => self.refs.cell(c).binary_search(&t).is_ok(),
                            Class::Inside => false,
                        };
                        if !ok && err.is_none() {
                            err = Some(format!(
                                "triangle {t} touches cell {c} ({:?}) but is not referenced",
                                self.classes[c]
                            ));
                        }
                    });
                if let Some(e) = err {
                    return Err(e);
                }
            }
        }
        Ok(())
    }
}

/// Initial capacity of a surface cell's reference list.
const MIN_CELL_CAPACITY: usize = 16;

/// Where a merge of `batch` on `parts` workers cuts the grid's cell rows
/// (a row: the cells of one y and z, `y + ny·z`): `parts + 1` ascending
/// bounds from 0 to the row count, each range about an equal share of the
/// work (a volume's box cells and surface pairs, spread over its rows).
fn row_bounds(shape: &GridShape, batch: &[VolumeClasses], parts: usize) -> Vec<u32> {
    let ny = shape.dims[1] as usize;
    let rows = ny * shape.dims[2] as usize;
    // Work per row as differences along each z's rows, summed below.
    let mut diff = vec![0f64; rows + 1];
    for vc in batch {
        let [sx, sy, sz] = vc.size;
        if sx == 0 || sy == 0 || sz == 0 {
            continue;
        }
        let w = sx as f64 + vc.surface.len() as f64 / (sy as f64 * sz as f64);
        for z in vc.lo[2]..vc.lo[2] + sz {
            let r = vc.lo[1] as usize + ny * z as usize;
            diff[r] += w;
            diff[r + sy as usize] -= w;
        }
    }
    let mut run = 0.0;
    let mut total = 0.0;
    let work: Vec<f64> = diff[..rows]
        .iter()
        .map(|d| {
            run += d;
            total += run.max(0.0);
            total
        })
        .collect();
    let mut bounds = vec![0u32];
    for k in 1..parts {
        let share = total * k as f64 / parts as f64;
        let at = work.partition_point(|&w| w < share) as u32;
        bounds.push(at.clamp(*bounds.last().unwrap_or(&0), rows as u32));
    }
    bounds.push(rows as u32);
    bounds
}

/// Applies one volume to the cells of rows `rows` (`y + ny·z`), whose
/// classes and references are `classes` / `refs` (starting at the first
/// row's first cell). Returns the change in the reference count.
fn apply_rows(
    shape: &GridShape,
    vc: &VolumeClasses,
    rows: std::ops::Range<u32>,
    classes: &mut [Class],
    mut refs: Option<&mut [Vec<u32>]>,
    mut changed: Option<&mut Vec<u32>>,
) -> isize {
    let [sx, sy, sz] = vc.size;
    let [nx, ny, _] = shape.dims;
    let base = rows.start as usize * nx as usize;
    let mut delta = 0isize;
    // Inside the volume: the material is gone. The box's rows in range,
    // z by z.
    let z0 = vc.lo[2].max(rows.start / ny);
    let z1 = (vc.lo[2] + sz).min(rows.end.div_ceil(ny));
    let quiet = refs.is_none() && changed.is_none();
    for z in z0..z1 {
        let lz = z - vc.lo[2];
        let y0 = vc.lo[1].max(rows.start.saturating_sub(ny * z));
        let y1 = (vc.lo[1] + sy).min(rows.end.saturating_sub(ny * z)).min(ny);
        for y in y0..y1 {
            let ly = y - vc.lo[1];
            let row = (sx * (ly + sy * lz)) as usize;
            if quiet {
                // Classes alone (a packed build): a row's cells are
                // contiguous, and a select per cell runs in vector lanes.
                let i = shape.index(vc.lo[0], y, z) - base;
                let dst = &mut classes[i..i + sx as usize];
                for (d, &s) in dst.iter_mut().zip(&vc.classes[row..row + sx as usize]) {
                    *d = if s == Class::Inside {
                        Class::Outside
                    } else {
                        *d
                    };
                }
                continue;
            }
            for lx in 0..sx {
                if vc.classes[row + lx as usize] != Class::Inside {
                    continue;
                }
                let g = shape.index(vc.lo[0] + lx, y, z);
                let i = g - base;
                if classes[i] != Class::Outside {
                    classes[i] = Class::Outside;
                    if let Some(refs) = refs.as_deref_mut() {
                        delta -= refs[i].len() as isize;
                        refs[i] = Vec::new();
                    }
                    if let Some(c) = changed.as_deref_mut() {
                        c.push(g as u32);
                    }
                }
            }
        }
    }
    // The volume's surface: kept where material remains.
    let end_cell = base + classes.len();
    let mut k = vc.surface.partition_point(|x| (x.0 as usize) < base);
    while k < vc.surface.len() && (vc.surface[k].0 as usize) < end_cell {
        // The cells a few pairs on: their list headers and classes first,
        // then (their headers then at hand) where their lists grow. The
        // surface cells of a volume lie apart in a grid of hundreds of
        // megabytes: without this the merge waits on memory (a third of
        // its time on one load).
        if let Some(&(c, _)) = vc.surface.get(k + PREFETCH_PAIRS) {
            let j = (c as usize).wrapping_sub(base);
            if j < classes.len() {
                if let Some(refs) = refs.as_deref() {
                    prefetch(refs.as_ptr().wrapping_add(j));
                }
                prefetch(classes.as_ptr().wrapping_add(j));
            }
        }
        if let Some(&(c, _)) = vc.surface.get(k + PREFETCH_PAIRS / 2) {
            let j = (c as usize).wrapping_sub(base);
            if let Some(r) = refs.as_deref().and_then(|refs| refs.get(j)) {
                prefetch(r.as_ptr().wrapping_add(r.len()));
            }
        }
        let g = vc.surface[k].0 as usize;
        let end = k + vc.surface[k..]
            .iter()
            .take_while(|x| x.0 as usize == g)
            .count();
        let i = g - base;
        if classes[i] != Class::Outside {
            classes[i] = merge(classes[i], Class::Surface);
            if let Some(refs) = refs.as_deref_mut() {
                if refs[i].capacity() == 0 {
                    // Cells collect references from many volumes: start
                    // with room for a few volumes' worth instead of
                    // growing 1, 2, 4…
                    refs[i].reserve((end - k).max(MIN_CELL_CAPACITY));
                }
                refs[i].extend(vc.surface[k..end].iter().map(|x| x.1));
                delta += (end - k) as isize;
            }
            if let Some(c) = changed.as_deref_mut() {
                c.push(g as u32);
            }
        }
        k = end;
    }
    delta
}

/// How many surface pairs ahead [`apply_rows`] asks for a cell's memory.
const PREFETCH_PAIRS: usize = 16;

/// Asks the processor to bring the cache line at `p` in; nothing else (a
/// hint: any address, never a fault).
#[inline(always)]
fn prefetch<T>(p: *const T) {
    #[cfg(target_arch = "x86_64")]
    // SAFETY: a prefetch reads nothing the program sees and does not fault
    // on any address; SSE is part of x86_64.
    unsafe {
        std::arch::x86_64::_mm_prefetch(p.cast::<i8>(), std::arch::x86_64::_MM_HINT_T0);
    }
    #[cfg(not(target_arch = "x86_64"))]
    let _ = p;
}

impl CellRefs for ClassifiedGrid {
    fn shape(&self) -> &GridShape {
        &self.shape
    }
    fn cell_refs(&self, c: usize) -> &[u32] {
        self.refs.cell(c)
    }
    fn ref_count(&self) -> usize {
        self.ref_count
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use grid::{generate::generate, GridBuilder, Resolution};

    /// Classes and references by folding every volume's full-box classes
    /// through Table 1, cell by cell: what the grid was before volumes were
    /// classified below the tops of their columns only.
    fn fold_full_boxes(scene: &Scene, shape: GridShape) -> (Vec<Class>, Vec<Vec<u32>>) {
        let n = shape.cell_count();
        let (mut classes, mut refs) = (vec![Class::Outside; n], vec![Vec::new(); n]);
        for v in 0..scene.structure_count() as u32 {
            let vc = classify_volume(&shape, scene, v);
            for (l, &new) in vc.classes.iter().enumerate() {
                let g = vc.global(&shape, l);
                classes[g] = if v == 0 { new } else { merge(classes[g], new) };
                if classes[g] != Class::Surface {
                    refs[g].clear();
                }
            }
            for &(g, t) in &vc.surface {
                if classes[g as usize] == Class::Surface {
                    refs[g as usize].push(t);
                }
            }
        }
        (classes, refs)
    }

    /// A pocket's later passes reach up into material its first pass
    /// removed: they are classified below the columns' tops only, and the
    /// grid is the one of full boxes, one by one and in batches.
    #[test]
    fn volumes_are_classified_below_the_tops_with_the_full_boxes_result() {
        use grid::glam::DVec3;
        use grid::Mesh;
        let mut scene =
            Scene::new("pocket", Mesh::cuboid(DVec3::ZERO, DVec3::ONE), "stock").unwrap();
        // The top 0.3 removed over most of the stock, then tools from above.
        scene
            .add_volume(
                Mesh::cuboid(DVec3::new(0.1, 0.1, 0.7), DVec3::new(0.9, 1.2, 1.5)),
                "layer 1",
            )
            .unwrap();
        let mut r = grid::rng::SplitMix64::new(5);
        for _ in 0..40 {
            let (x, y) = (r.range(0.0, 0.9), r.range(0.0, 0.9));
            let z = r.range(0.2, 0.8);
            let w = r.range(0.03, 0.2);
            scene
                .add_volume(
                    Mesh::cuboid(DVec3::new(x, y, z), DVec3::new(x + w, y + w, 1.6)),
                    "tool",
                )
                .unwrap();
        }
        let shape = GridBuilder::new(&scene)
            .resolution(Resolution::Fixed([23, 19, 29]))
            .shape()
            .unwrap();
        let (classes, refs) = fold_full_boxes(&scene, shape);
        let n = scene.structure_count() as u32;
        let mut one = ClassifiedGrid::new(&scene, shape);
        one.add_volume(&scene, 1);
        let clipped = (2..n)
            .filter(|&v| {
                one.classify(&scene, v).size[2] < classify_volume(&shape, &scene, v).size[2]
            })
            .count();
        assert!(clipped > 20, "{clipped} of {} volumes clipped", n - 2);
        for v in 2..n {
            one.add_volume(&scene, v);
        }
        let mut batch = ClassifiedGrid::new(&scene, shape);
        batch.add_volumes(&scene, 1..n, 3);
        let mut built = ClassifiedGrid::new(&scene, shape);
        built.build_volumes(&scene, 1..n, 3, &|_| {});
        assert_eq!(built.ref_count, batch.ref_count);
        for g in [&one, &batch, &built] {
            assert_eq!(g.classes, classes);
            assert_eq!(g.refs.to_lists(), refs);
            g.validate(&scene).unwrap();
            let nx = shape.dims[0];
            for (col, &top) in g.tops.iter().enumerate() {
                let (x, y) = (col as u32 % nx, col as u32 / nx);
                let want = (0..shape.dims[2])
                    .rev()
                    .find(|&z| g.classes[shape.index(x, y, z)] != Class::Outside)
                    .map_or(0, |z| z + 1);
                assert_eq!(top, want, "column {x}, {y}");
            }
        }
    }

    /// A build packs the references and stays packed through further
    /// builds; a recorded merge, a single volume, an undo unpack it. At
    /// every step the grid equals one merged volume by volume in lists
    /// (classes, each cell's references, counts, tops), on scenes whose
    /// volumes cut the stock's surface cells out and leave some.
    #[test]
    fn packed_builds_equal_merges_in_lists_through_later_changes() {
        for spec in ["drill:30:7", "menger:3", "random:40:2"] {
            let scene = generate(spec).unwrap();
            let shape = GridBuilder::new(&scene)
                .resolution(Resolution::Fixed([19, 17, 23]))
                .shape()
                .unwrap();
            let n = scene.structure_count() as u32;
            let (a, b) = (n / 3, 2 * n / 3);
            let same = |p: &ClassifiedGrid, l: &ClassifiedGrid, what: &str| {
                assert_eq!(p.classes, l.classes, "{spec} {what}");
                assert_eq!(p.refs.to_lists(), l.refs.to_lists(), "{spec} {what}");
                assert_eq!(p.ref_count, l.ref_count, "{spec} {what}");
                assert_eq!(p.tops, l.tops, "{spec} {what}");
                assert_eq!(p.overlapping, l.overlapping, "{spec} {what}");
                assert_eq!(p.volumes, l.volumes, "{spec} {what}");
                p.validate(&scene).unwrap();
            };
            let mut packed = ClassifiedGrid::new(&scene, shape);
            let mut lists = ClassifiedGrid::new(&scene, shape);
            lists.refs.lists();
            same(&packed, &lists, "stock");
            packed.build_volumes(&scene, 1..a, 2, &|_| {});
            for v in 1..a {
                lists.add_volume(&scene, v);
            }
            assert!(matches!(packed.refs, Refs::Packed { .. }));
            same(&packed, &lists, "first build");
            packed.build_volumes(&scene, a..b, 3, &|_| {});
            lists.add_volumes(&scene, a..b, 1);
            assert!(matches!(packed.refs, Refs::Packed { .. }));
            same(&packed, &lists, "second build");
            let (_, d) = packed.add_volumes_recorded(&scene, b..n, 2);
            assert!(matches!(packed.refs, Refs::Lists(_)));
            let (_, dl) = lists.add_volumes_recorded(&scene, b..n, 2);
            same(&packed, &lists, "recorded");
            packed.undo(&d);
            lists.undo(&dl);
            same(&packed, &lists, "undone");
        }
    }

    /// The workers of row ranges (used for large batches only) merge
    /// exactly as one thread does, changes included, for range counts that
    /// do and do not divide the rows, up to more ranges than rows.
    #[test]
    fn merging_in_row_ranges_equals_merging_on_one_thread() {
        let scene = generate("drill:40:3").unwrap();
        let shape = GridBuilder::new(&scene)
            .resolution(Resolution::Fixed([17, 11, 13]))
            .shape()
            .unwrap();
        let n = scene.structure_count() as u32;
        let batch: Vec<VolumeClasses> =
            (1..n).map(|v| classify_volume(&shape, &scene, v)).collect();
        let mut one = ClassifiedGrid::new(&scene, shape);
        let ch1 = one.merge_in_parts(&batch, 1, Some(true));
        for parts in [2, 5, 13, 40, 200] {
            let mut many = ClassifiedGrid::new(&scene, shape);
            let ch = many.merge_in_parts(&batch, parts, Some(true));
            assert_eq!(ch, ch1, "{parts} ranges");
            assert_eq!(many.classes, one.classes, "{parts} ranges");
            assert_eq!(many.refs.to_lists(), one.refs.to_lists(), "{parts} ranges");
            assert_eq!(many.ref_count, one.ref_count, "{parts} ranges");
        }
        assert!(!ch1.cells.is_empty());
    }

    /// A merge's row ranges run from the first row to the last, ascending,
    /// and share the work: volumes all in one z-layer (a job's moves at one
    /// depth) are cut within that layer, each range's share within a row's
    /// work of the others'.
    #[test]
    fn row_ranges_share_the_work_of_volumes_in_one_layer() {
        let scene = generate("drill:40:3").unwrap();
        let shape = GridBuilder::new(&scene)
            .resolution(Resolution::Fixed([30, 40, 8]))
            .shape()
            .unwrap();
        let n = scene.structure_count() as u32;
        let all: Vec<VolumeClasses> = (1..n).map(|v| classify_volume(&shape, &scene, v)).collect();
        // The batch's volumes cut down to layer 5.
        let layer: Vec<VolumeClasses> = all
            .iter()
            .filter(|vc| vc.lo[2] <= 5 && 5 < vc.lo[2] + vc.size[2])
            .map(|vc| VolumeClasses {
                lo: [vc.lo[0], vc.lo[1], 5],
                size: [vc.size[0], vc.size[1], 1],
                classes: Vec::new(),
                surface: Vec::new(),
                ..vc.clone()
            })
            .collect();
        assert!(layer.len() > 4, "{} volumes in the layer", layer.len());
        let rows = 40 * 8;
        for (batch, parts) in [(&all, 4), (&layer, 4), (&layer, 7), (&all, 400)] {
            let b = row_bounds(&shape, batch, parts);
            assert_eq!(b.len(), parts + 1);
            assert_eq!((b[0], b[parts]), (0, rows));
            assert!(b.windows(2).all(|w| w[0] <= w[1]), "{b:?}");
            // Each range's work, by the rows' work the bounds were cut by.
            let mut work = vec![0f64; rows as usize];
            for vc in batch.iter() {
                let [sx, sy, sz] = vc.size;
                let w = sx as f64 + vc.surface.len() as f64 / (sy * sz).max(1) as f64;
                for z in vc.lo[2]..vc.lo[2] + sz {
                    for y in vc.lo[1]..vc.lo[1] + sy {
                        work[(y + 40 * z) as usize] += w;
                    }
                }
            }
            let most = work.iter().cloned().fold(0.0, f64::max);
            let total: f64 = work.iter().sum();
            for w in b.windows(2) {
                let share: f64 = work[w[0] as usize..w[1] as usize].iter().sum();
                assert!(
                    (share - total / parts as f64).abs() <= most + 1e-9,
                    "{parts} ranges {b:?}: {share} of {total}"
                );
            }
        }
    }
}
