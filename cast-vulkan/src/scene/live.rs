//! Incremental GPU updates: a scene uploaded with room to grow, then kept
//! current volume by volume from the change lists of the classification
//! (at least the cells whose references changed) — no re-flattening, no
//! full upload.
//!
//! The reference buffers are a pool: a changed cell's old range is freed
//! and its new references go to a free range: where one holds all of an
//! update's changed cells, they take it as one block, written in order;
//! else they are laid out in runs, each run the longest free range left
//! (free ranges merge with their neighbours; each step O(log n)). New
//! scene triangles are appended. When the pool has no range large enough, or the
//! triangle buffer is full, the buffer grows on the device by half again:
//! a bigger buffer, the old contents copied over by the device (tens of
//! milliseconds for a `menger:5` pool, against seconds for flattening and
//! uploading the scene again). Only where one binding has no room for the
//! growth, or two thirds of the pool are free, is the scene uploaded again
//! whole with fresh headroom (compaction: it pays off then, and restores
//! the Morton order).
//!
//! Thread safety: a [`crate::Gpu`] is used through `&mut self`; to add volumes
//! from one thread while another casts, share it behind a `Mutex` (as
//! `tests/live.rs` does): an update and a cast never overlap, and a cast
//! sees the scene before or after an update, never half of it.

use crate::VkError;
use bytemuck::Pod;
use grid::flat::{
    find_ref, ref_point, tri_record, CellRecord, FlatGrid, GridMeta, Occupancy, TriRecord,
};
use grid::{CellRefs, GridShape, Real, Scene};
use rayon::prelude::*;
use std::collections::{BTreeMap, BTreeSet};
use std::time::Instant;

/// What an update did.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct UpdateStats {
    /// Cells rewritten.
    pub cells: usize,
    /// References written.
    pub refs: usize,
    /// Triangles appended.
    pub triangles: usize,
    /// Whether the scene was uploaded again whole (compaction, or growth
    /// past what one binding allows).
    pub rebuilt: bool,
    /// Whether the reference pool or the triangle buffer grew on the
    /// device for this update (a bigger buffer, the old contents copied
    /// over by the device: no upload from the host).
    pub grown: bool,
    /// Bytes copied to the device.
    pub bytes: usize,
    /// Host time of the update, ms: preparation and the staging write;
    /// the copy itself is recorded at the start of the next submission
    /// (the next frame), a whole upload (`rebuilt`) is waited for.
    pub ms: f64,
    /// Reference points computed (the references new to their cell; the
    /// others come from the host mirror).
    pub points_computed: usize,
    /// Of `ms`, the host's preparation (records, reference points, pool)
    /// before the copy is submitted, ms.
    pub prepare_ms: f64,
}

/// A mirror's vectors, kept across a reload for their memory.
#[derive(Default)]
struct Buffers {
    cells: Vec<CellRecord>,
    refs: Vec<u32>,
    points: Vec<u8>,
    scratch: Vec<u8>,
    spare: Vec<u8>,
}

/// `v` becomes `src` followed by zeros up to `len` (at least
/// `src.len()`), written on every core into the memory `v` holds.
fn refill<T: Pod + Send + Sync>(v: &mut Vec<T>, src: &[T], len: usize) {
    use rayon::prelude::*;
    const CHUNK: usize = 1 << 16;
    let len = len.max(src.len());
    v.clear();
    v.reserve(len);
    let room = &mut v.spare_capacity_mut()[..len];
    let (head, tail) = room.split_at_mut(src.len());
    head.par_chunks_mut(CHUNK)
        .zip(src.par_chunks(CHUNK))
        .for_each(|(d, s)| {
            for (d, s) in d.iter_mut().zip(s) {
                d.write(*s);
            }
        });
    tail.par_chunks_mut(CHUNK).for_each(|d| {
        for x in d {
            x.write(T::zeroed());
        }
    });
    // SAFETY: every one of the first `len` elements was written above.
    unsafe { v.set_len(len) };
}

/// Host mirror of a live scene's layout.
pub(crate) struct Live {
    cells: Vec<CellRecord>,
    /// Mirror of the occupancy bits: a cell that gains references sets its
    /// brick's bit; one that loses them leaves it (conservative).
    occupancy: Occupancy,
    /// Free ranges of the reference pool.
    free: FreeRanges,
    ref_capacity: u32,
    ref_used: u32,
    tri_count: u32,
    tri_capacity: u32,
    n_structures: u32,
    /// The device's binding limit, bytes: how far the buffers may grow.
    limit: u64,
    /// The fewest references of the changed cells (their reference
    /// points, copied or computed) worth a task on another core; an
    /// update also looks up its cells' references on every core from
    /// half as many cells, makes new triangles' records there from as
    /// many triangles, and gathers its bytes there from 256 bytes a
    /// reference.
    points_per_thread: usize,
    /// Mirror of the reference pool: triangle ids and the reference
    /// points' bytes (one `[S; 3]` each), so that an update computes the
    /// points of the references new to a cell only.
    refs: Vec<u32>,
    points: Vec<u8>,
    /// The changed cells' points of the last update, kept for its
    /// capacity (a fresh buffer each update cost page faults).
    scratch: Vec<u8>,
    /// The last update's gathered bytes, given back once copied to the
    /// staging buffer: the next update's, without the page faults of a
    /// fresh buffer.
    pub(crate) spare: Vec<u8>,
    /// The threads of rayon's pool, asked once: an update's points go in
    /// at most four tasks a thread.
    cores: usize,
    /// Gaps up to this many bytes between changed ranges are copied with
    /// them ([`copy_gap`]).
    pub(crate) copy_gap: u64,
}

impl Live {
    /// The mirror of `flat` uploaded with room for `ref_capacity`
    /// references and `tri_capacity` triangles, in bindings of `limit`
    /// bytes.
    pub(crate) fn new<S: Real + Pod>(
        flat: &FlatGrid<S>,
        ref_capacity: u32,
        tri_capacity: u32,
        limit: u64,
        points_per_thread: usize,
    ) -> Self {
        Self::into_buffers(
            Buffers::default(),
            flat,
            ref_capacity,
            tri_capacity,
            limit,
            points_per_thread,
        )
    }

    /// [`Live::new`] written into the buffers of the mirror before (a
    /// playback's reload): their memory is faulted in already and the
    /// copies run on every core (a fresh mirror of `pocket6k`'s 140 MB
    /// cost a reload 65–110 ms of its 85–130 on an H100's host).
    pub(crate) fn renew<S: Real + Pod>(
        self,
        flat: &FlatGrid<S>,
        ref_capacity: u32,
        tri_capacity: u32,
        limit: u64,
        points_per_thread: usize,
    ) -> Self {
        let kept = Buffers {
            cells: self.cells,
            refs: self.refs,
            points: self.points,
            scratch: self.scratch,
            spare: self.spare,
        };
        Self::into_buffers(
            kept,
            flat,
            ref_capacity,
            tri_capacity,
            limit,
            points_per_thread,
        )
    }

    fn into_buffers<S: Real + Pod>(
        mut b: Buffers,
        flat: &FlatGrid<S>,
        ref_capacity: u32,
        tri_capacity: u32,
        limit: u64,
        points_per_thread: usize,
    ) -> Self {
        let n_refs = flat.ref_tris.len() as u32;
        let point = std::mem::size_of::<[S; 3]>();
        refill(&mut b.refs, &flat.ref_tris, ref_capacity as usize);
        refill(
            &mut b.points,
            bytemuck::cast_slice::<[S; 3], u8>(&flat.ref_points),
            ref_capacity as usize * point,
        );
        refill(&mut b.cells, &flat.cells, flat.cells.len());
        Live {
            cells: b.cells,
            occupancy: flat.occupancy.clone(),
            free: FreeRanges::new(n_refs, ref_capacity.saturating_sub(n_refs)),
            ref_capacity,
            ref_used: n_refs,
            tri_count: flat.triangles.len() as u32,
            tri_capacity,
            n_structures: flat.meta.n_structures,
            limit,
            points_per_thread,
            refs: b.refs,
            points: b.points,
            scratch: b.scratch,
            spare: b.spare,
            cores: rayon::current_num_threads(),
            copy_gap: copy_gap(false),
        }
    }

    /// The triangles uploaded, and the room for them on the device.
    pub(crate) fn triangles(&self) -> (u32, u32) {
        (self.tri_count, self.tri_capacity)
    }

    /// The triangles and structures of the scene mirrored.
    pub(crate) fn counts(&self) -> (u32, u32) {
        (self.tri_count, self.n_structures)
    }

    /// The mirror as a flat grid of `shape` (not compact: cells point
    /// into the pool), for [`FlatGrid::renew`].
    pub(crate) fn into_flat<S: Real + Pod>(self, scene: &Scene, shape: &GridShape) -> FlatGrid<S> {
        let mut ref_points = vec![[S::ZERO; 3]; self.refs.len()];
        bytemuck::cast_slice_mut::<[S; 3], u8>(&mut ref_points).copy_from_slice(&self.points);
        FlatGrid {
            meta: GridMeta::new(shape, self.ref_used, self.tri_count, self.n_structures),
            cells: self.cells,
            ref_tris: self.refs,
            ref_points,
            triangles: (0..self.tri_count)
                .map(|id| tri_record(scene, id))
                .collect(),
            occupancy: self.occupancy,
            pool: None,
        }
    }

    /// One range of `len` references (the tests' request; updates place
    /// cells in a block or in runs).
    #[cfg(test)]
    fn alloc(&mut self, len: u32) -> Option<u32> {
        let first = self.free.take(len)?;
        self.ref_used += len;
        Some(first)
    }

    fn release(&mut self, first: u32, len: u32) {
        if len == 0 {
            return;
        }
        self.ref_used -= len;
        self.free.give(first, len);
    }

    /// Frees the ranges of cells `changed` (ascending), neighbouring
    /// ranges joined first: an update placed its cells one after another,
    /// so a later update of the same cells frees long runs, which go to
    /// the trees whole instead of a quick list entry a cell (lists that
    /// grew to hundreds of thousands of entries between merges, each merge
    /// then 60–100 ms of a `menger:5` batch).
    fn release_cells(&mut self, changed: &[u32]) {
        let mut run: (u32, u32) = (0, 0);
        for &c in changed {
            let old = self.cells[c as usize];
            if old.count == 0 {
                continue;
            }
            if run.1 > 0 && run.0 + run.1 == old.first {
                run.1 += old.count;
            } else {
                self.release(run.0, run.1);
                run = (old.first, old.count);
            }
        }
        self.release(run.0, run.1);
    }

    /// Places cells of `counts` references (in order; `total` in all) in
    /// runs: each run a free range of the trees, the longest first, the
    /// cells laid one after another while they fit, the rest of the range
    /// given back; the quick lists merged into the trees once where no
    /// range holds the next cell, and then the pool grown (by half again,
    /// at least what is left to place). One tree step a run, where a
    /// range a cell cost several a cell and, where the trees missed, a
    /// merge of the quick lists each time (a `menger:5` batch's placement
    /// 100–200 ms, against 15 ms on average). Pushes each cell's first
    /// reference (0 for an empty cell) to `firsts` and notes growth in
    /// `growth`; false where one binding has no room (`firsts` then
    /// short).
    fn place_in_runs(
        &mut self,
        counts: impl Iterator<Item = u32>,
        total: u32,
        point_size: u64,
        firsts: &mut Vec<u32>,
        growth: &mut Growth,
    ) -> bool {
        let mut run: Option<(u32, u32)> = None;
        let mut left = total;
        let mut merged = false;
        for count in counts {
            if count == 0 {
                firsts.push(0);
                continue;
            }
            loop {
                if let Some((next, end)) = run.as_mut() {
                    if *end - *next >= count {
                        firsts.push(*next);
                        *next += count;
                        break;
                    }
                    self.free.give(*next, *end - *next);
                    run = None;
                }
                if let Some((first, len)) = self.free.take_longest(count) {
                    run = Some((first, first + len));
                } else if !merged {
                    self.free.consolidate();
                    merged = true;
                } else if self.grow_pool(left, point_size) {
                    growth.refs = Some(self.ref_capacity);
                } else {
                    return false;
                }
            }
            self.ref_used += count;
            left -= count;
        }
        if let Some((next, end)) = run {
            self.free.give(next, end - next);
        }
        true
    }

    /// Grows the reference pool (mirror and free ranges) so that `len`
    /// more references fit after its current end: by half again, at least
    /// `len`, within one binding of reference points. False where the
    /// binding has no room (the pool is compacted instead).
    fn grow_pool(&mut self, len: u32, point_size: u64) -> bool {
        let old = self.ref_capacity;
        let most = in_binding(self.limit, point_size);
        let new = old.saturating_add((old / 2).max(len)).min(most);
        if new < old.saturating_add(len) {
            return false;
        }
        self.free.give(old, new - old);
        self.ref_capacity = new;
        self.refs.resize(new as usize, 0);
        self.points.resize(new as usize * point_size as usize, 0);
        true
    }
}

/// How many records of `size` bytes one binding of `limit` bytes holds
/// (a pool index is a `u32`).
fn in_binding(limit: u64, size: u64) -> u32 {
    (limit / size).min(u64::from(u32::MAX)) as u32
}

/// New capacities for an update's buffers, where they grew.
#[derive(Clone, Copy, Debug, Default)]
pub(crate) struct Growth {
    pub(crate) refs: Option<u32>,
    pub(crate) tris: Option<u32>,
}

/// The free ranges of the reference pool, found by length (best fit, or
/// the longest for a run) and by start (merging neighbours), each step
/// O(log n): a replay leaves tens of thousands of small freed ranges,
/// which a first-fit scan of a sorted list would walk on every request.
/// In front of the trees, freed ranges of at most [`QUICK_MAX`] entries
/// (an update frees a range a changed cell) wait in lists by length (a
/// bit mask of the non-empty ones finds the shortest that holds a
/// request), unmerged, for a small update's block (or a shorter one,
/// split); they are merged into the trees where the trees hold no range
/// long enough, so a request fails only where no free run is.
#[derive(Clone, Debug, Default)]
struct FreeRanges {
    by_start: BTreeMap<u32, u32>,
    by_len: BTreeSet<(u32, u32)>,
    /// `quick[len]`: starts of free ranges of `len` entries, not in the
    /// trees.
    quick: Vec<Vec<u32>>,
    /// Bit `len` set: `quick[len]` is not empty.
    quick_mask: u128,
}

/// The longest free range kept in [`FreeRanges`]' quick lists.
const QUICK_MAX: u32 = 127;

/// A listed range merged by a tree step costs about as much as this many
/// ranges of a rebuild of the trees ([`FreeRanges::consolidate`]).
const CONSOLIDATE_STEPS: usize = 16;

impl FreeRanges {
    /// One free range `[first, first + len)`.
    fn new(first: u32, len: u32) -> Self {
        let mut f = Self {
            quick: vec![Vec::new(); QUICK_MAX as usize + 1],
            ..Self::default()
        };
        if len > 0 {
            f.insert(first, len);
        }
        f
    }

    fn insert(&mut self, first: u32, len: u32) {
        self.by_start.insert(first, len);
        self.by_len.insert((len, first));
    }

    fn remove(&mut self, first: u32, len: u32) {
        self.by_start.remove(&first);
        self.by_len.remove(&(len, first));
    }

    /// The start of `len` entries: a quick list's range of that length,
    /// else cut from the shortest quick range that holds them, else from
    /// the smallest range of the trees that does (the lowest among
    /// equals); the quick lists merged into the trees before a miss.
    #[cfg(test)]
    fn take(&mut self, len: u32) -> Option<u32> {
        if let Some(first) = self.take_unmerged(len) {
            return Some(first);
        }
        if len == 0 {
            return None;
        }
        self.consolidate();
        self.take_tree(len)
    }

    /// Like [`FreeRanges::take`] without merging the quick lists on a
    /// miss.
    fn take_unmerged(&mut self, len: u32) -> Option<u32> {
        if len == 0 {
            return None;
        }
        if len <= QUICK_MAX {
            let fits = self.quick_mask >> len;
            if fits != 0 {
                let l = len + fits.trailing_zeros();
                let first = self.quick_pop(l);
                if l > len {
                    self.quick_push(first + len, l - len);
                }
                return Some(first);
            }
        }
        self.take_tree(len)
    }

    /// The longest range of the trees, taken whole, where it holds `len`
    /// entries (the lowest start among equals).
    fn take_longest(&mut self, len: u32) -> Option<(u32, u32)> {
        let &(l, first) = self.by_len.last()?;
        if l < len {
            return None;
        }
        let first = self.by_len.range((l, 0)..).next().map_or(first, |r| r.1);
        self.remove(first, l);
        Some((first, l))
    }

    fn take_tree(&mut self, len: u32) -> Option<u32> {
        let &(l, first) = self.by_len.range((len, 0)..).next()?;
        self.remove(first, l);
        if l > len {
            self.insert(first + len, l - len);
        }
        Some(first)
    }

    /// Frees `[first, first + len)`: to a quick list if short, else into
    /// the trees, merged with free neighbours there.
    fn give(&mut self, first: u32, len: u32) {
        if len == 0 {
            return;
        }
        if len <= QUICK_MAX {
            self.quick_push(first, len);
        } else {
            self.give_tree(first, len);
        }
    }

    fn quick_push(&mut self, first: u32, len: u32) {
        self.quick[len as usize].push(first);
        self.quick_mask |= 1 << len;
    }

    /// A range of `len` from its non-empty quick list.
    fn quick_pop(&mut self, len: u32) -> u32 {
        let q = &mut self.quick[len as usize];
        let first = q.pop().expect("a non-empty list");
        if q.is_empty() {
            self.quick_mask &= !(1 << len);
        }
        first
    }

    fn give_tree(&mut self, mut first: u32, mut len: u32) {
        if let Some(&next) = self.by_start.get(&(first + len)) {
            self.remove(first + len, next);
            len += next;
        }
        if let Some((&pf, &pl)) = self.by_start.range(..first).next_back() {
            if pf + pl == first {
                self.remove(pf, pl);
                first = pf;
                len += pl;
            }
        }
        self.insert(first, len);
    }

    /// Every quick list's ranges merged into the trees: one merge of the
    /// sorted lists with the trees' ranges, the trees built again from the
    /// result (cheaper than a tree step per listed range, for the tens of
    /// thousands of ranges a replay lists between two merges).
    fn consolidate(&mut self) {
        let steps = self.quick_count() * CONSOLIDATE_STEPS < self.by_start.len();
        self.consolidate_by(steps);
    }

    /// The ranges in the quick lists.
    fn quick_count(&self) -> usize {
        self.quick.iter().map(Vec::len).sum()
    }

    /// [`FreeRanges::consolidate`] by a tree step a listed range
    /// (`steps`), or by building the trees again.
    fn consolidate_by(&mut self, steps: bool) {
        if self.quick_mask == 0 {
            return;
        }
        let mut listed: Vec<(u32, u32)> = Vec::new();
        for (l, q) in self.quick.iter_mut().enumerate() {
            listed.extend(q.drain(..).map(|f| (f, l as u32)));
        }
        self.quick_mask = 0;
        // Few listed against a large tree (an update's freed cells, after
        // a miss, among a replay's tens of thousands of free ranges): a
        // tree step each, merging as it goes, instead of building the
        // trees again (what a replay's every miss cost: 40 % of a small
        // volume's update). The trees' ranges never touch each other, so
        // both ways end with the same merged ranges.
        if steps {
            for (f, l) in listed {
                self.give_tree(f, l);
            }
            return;
        }
        listed.sort_unstable();
        let tree = std::mem::take(&mut self.by_start);
        let mut merged: Vec<(u32, u32)> = Vec::with_capacity(tree.len() + listed.len());
        let mut a = tree.into_iter().peekable();
        let mut b = listed.into_iter().peekable();
        loop {
            let next = match (a.peek(), b.peek()) {
                (Some(x), Some(y)) if x.0 <= y.0 => a.next(),
                (Some(_), Some(_)) => b.next(),
                (Some(_), None) => a.next(),
                (None, Some(_)) => b.next(),
                (None, None) => break,
            };
            let (f, l) = next.expect("peeked");
            match merged.last_mut() {
                Some((pf, pl)) if *pf + *pl == f => *pl += l,
                _ => merged.push((f, l)),
            }
        }
        let mut by_len: Vec<(u32, u32)> = merged.iter().map(|&(f, l)| (l, f)).collect();
        by_len.sort_unstable();
        self.by_start = merged.into_iter().collect();
        self.by_len = by_len.into_iter().collect();
    }

    /// The ranges `(first, len)` in order, merged.
    #[cfg(test)]
    fn ranges(&mut self) -> Vec<(u32, u32)> {
        self.consolidate();
        self.by_start.iter().map(|(&f, &l)| (f, l)).collect()
    }
}

pub(crate) fn no_live() -> VkError {
    VkError::Setting("update_live needs upload_live first (in this precision)".into())
}

/// An update prepared on the host: the bytes and regions to copy (buffer
/// index, offset in `bytes`, offset in the buffer, size), or a request to
/// upload the scene again whole.
pub(crate) struct Prepared {
    pub(crate) precision: grid::Precision,
    pub(crate) rebuild: bool,
    /// Buffers to grow on the device before the copies.
    pub(crate) growth: Growth,
    pub(crate) bytes: Vec<u8>,
    pub(crate) copies: Vec<(usize, u64, u64, u64)>,
    /// The structures of the triangles appended.
    pub(crate) structures: Vec<u32>,
    /// What it did so far (`prepare_ms` included).
    pub(crate) stats: UpdateStats,
}

/// The host's side of the live scenes while [`crate::Gpu::cast_on_device_while`]
/// casts: it prepares updates, and has no device.
pub struct LiveHost<'a> {
    pub(crate) live: &'a mut [Option<Live>; 2],
    pub(crate) pending: &'a mut Option<Prepared>,
}

impl LiveHost<'_> {
    /// Prepares the update [`crate::Gpu::update_live`] would make (the host
    /// mirror moves on now); [`crate::Gpu::finish_update`] copies it after the
    /// frame. One prepared update at a time.
    pub fn prepare_update<S: Real + Pod>(
        &mut self,
        scene: &Scene,
        grid: &(impl CellRefs + ?Sized),
        changed: &[u32],
    ) -> Result<(), VkError>
    where
        GridMeta<S>: Pod,
        TriRecord<S>: Pod,
    {
        let t0 = Instant::now();
        if self.pending.is_some() {
            return Err(VkError::Setting(
                "one update is prepared already: finish it first".into(),
            ));
        }
        let live = self.live[S::PRECISION.slot()]
            .as_mut()
            .ok_or_else(no_live)?;
        *self.pending = Some(live.prepare::<S>(scene, grid, changed, t0));
        Ok(())
    }
}

impl Live {
    /// The host's part of an update (see [`crate::Gpu::update_live`]): the mirror
    /// takes the new cells, triangles and pool ranges, and the bytes to
    /// copy are gathered, and the buffers to grow where the pool or the
    /// triangles ran out; where one binding has no room for that (or the
    /// pool should be compacted) the result asks for a whole upload
    /// instead, the mirror consistent cell by cell.
    pub(crate) fn prepare<S: Real + Pod>(
        &mut self,
        scene: &Scene,
        grid: &(impl CellRefs + ?Sized),
        changed: &[u32],
        t0: Instant,
    ) -> Prepared
    where
        GridMeta<S>: Pod,
        TriRecord<S>: Pod,
    {
        let live = self;
        let rebuild = || Prepared {
            precision: S::PRECISION,
            rebuild: true,
            growth: Growth::default(),
            bytes: Vec::new(),
            copies: Vec::new(),
            structures: Vec::new(),
            stats: UpdateStats {
                cells: changed.len(),
                prepare_ms: t0.elapsed().as_secs_f64() * 1e3,
                ..UpdateStats::default()
            },
        };
        let n_tris = scene.triangle_count() as u32;
        let tri_size = std::mem::size_of::<TriRecord<S>>() as u64;
        let mut growth = Growth::default();
        if n_tris > live.tri_capacity {
            // Half as much again, within one binding; else uploaded again.
            let want = n_tris
                .saturating_add(n_tris / 2)
                .min(in_binding(live.limit, tri_size));
            if want < n_tris {
                return rebuild();
            }
            live.tri_capacity = want;
            growth.tris = Some(want);
        }
        let shape = *grid.shape();
        let mut bytes: Vec<u8> = std::mem::take(&mut live.spare);
        bytes.clear();
        // (which buffer: 1 cells, 2 ref_tris, 3 ref_points, 4 triangles,
        // 0 meta, 5 occupancy; offset in `bytes`, offset in the buffer,
        // size).
        let mut copies: Vec<(usize, u64, u64, u64)> = Vec::new();
        // New triangles' records, on every core where there are many (a
        // batch of a job's volumes brings tens of thousands).
        let new_tris: Vec<TriRecord<S>> =
            if (n_tris - live.tri_count) as usize >= live.points_per_thread {
                (live.tri_count..n_tris)
                    .into_par_iter()
                    .map(|id| tri_record(scene, id))
                    .collect()
            } else {
                (live.tri_count..n_tris)
                    .map(|id| tri_record(scene, id))
                    .collect()
            };
        if !new_tris.is_empty() {
            push(
                &mut copies,
                &mut bytes,
                4,
                live.tri_count as u64 * tri_size,
                bytemuck::cast_slice(&new_tris),
            );
        }
        let mut stats = UpdateStats {
            triangles: new_tris.len(),
            ..UpdateStats::default()
        };
        let point_size = std::mem::size_of::<[S; 3]>() as u64;
        let ps = point_size as usize;
        // Each changed cell's references, looked up once (a search each in
        // a copy of the batch's cells), and where its points go in one
        // buffer of every changed cell's points: cell k's from
        // point_at[k] (a buffer per cell cost an allocation each).
        let refs_of: Vec<&[u32]> = if changed.len() >= live.points_per_thread / 2 {
            changed
                .par_iter()
                .map(|&c| grid.cell_refs(c as usize))
                .collect()
        } else {
            changed
                .iter()
                .map(|&c| grid.cell_refs(c as usize))
                .collect()
        };
        let mut point_at: Vec<usize> = Vec::with_capacity(changed.len() + 1);
        let mut total = 0usize;
        for r in &refs_of {
            point_at.push(total * ps);
            total += r.len();
        }
        point_at.push(total * ps);
        let mut points = std::mem::take(&mut live.scratch);
        points.clear();
        points.resize(total * ps, 0);
        // The cells' points: those of the references a cell had already
        // come from the mirror, only the new ones are computed (clipped
        // centroids: most of an update's host time). Many references go
        // in tasks of contiguous cells on every core, each writing its
        // cells' share of `points`; the result is the same for any split.
        let tasks = (total / live.points_per_thread.max(1))
            .min(live.cores.saturating_mul(4))
            .max(1);
        let mirror = (&live.cells[..], &live.refs[..], &live.points[..]);
        let fill = |cells: std::ops::Range<usize>, out: &mut [u8]| -> usize {
            let base = point_at[cells.start];
            cells
                .map(|k| {
                    let pts = &mut out[point_at[k] - base..point_at[k + 1] - base];
                    cell_points::<S>(scene, &shape, mirror, changed[k], refs_of[k], pts)
                })
                .sum()
        };
        stats.points_computed = if tasks > 1 {
            // Cell boundaries at equal shares of the references.
            let mut bounds = vec![0usize];
            for t in 1..tasks {
                let at = point_at.partition_point(|&p| p < total * ps * t / tasks);
                bounds.push(at.clamp(*bounds.last().unwrap_or(&0), changed.len()));
            }
            bounds.push(changed.len());
            let mut pieces: Vec<(std::ops::Range<usize>, &mut [u8])> = Vec::new();
            let mut rest: &mut [u8] = &mut points;
            for w in bounds.windows(2) {
                let len = point_at[w[1]] - point_at[w[0]];
                let (piece, tail) = rest.split_at_mut(len);
                pieces.push((w[0]..w[1], piece));
                rest = tail;
            }
            pieces
                .into_par_iter()
                .map(|(cells, out)| fill(cells, out))
                .sum()
        } else {
            fill(0..changed.len(), &mut points)
        };
        // Destination ranges (offset, bytes) per buffer index.
        let mut ranges: [Vec<(u64, u64)>; 6] = Default::default();
        // Each placed cell's first reference in the pool; fewer than
        // `changed` where the pool ran out (then uploaded again whole).
        let mut firsts: Vec<u32> = Vec::with_capacity(changed.len());
        let total = total as u32;
        // The changed cells' references in one block where one free range
        // holds them all (taken before their old ranges are freed, without
        // merging the quick lists): one pool step, the mirror written in
        // order. Else in runs (see `place_in_runs`).
        let block = live.free.take_unmerged(total);
        if let Some(b) = block {
            live.ref_used += total;
            let mut next = b;
            for k in 0..changed.len() {
                let count = refs_of[k].len() as u32;
                firsts.push(if count == 0 { 0 } else { next });
                next += count;
            }
            live.release_cells(changed);
        } else {
            live.release_cells(changed);
            let counts = refs_of.iter().map(|r| r.len() as u32);
            if !live.place_in_runs(counts, total, point_size, &mut firsts, &mut growth) {
                // Uploaded again whole: nothing of the mirror but its free
                // ranges was written, so every cell keeps its old record
                // and points (lent to the new flattening).
                live.scratch = points;
                return rebuild();
            }
        }
        for (k, &c) in changed.iter().enumerate() {
            let c = c as usize;
            let (first, count) = (firsts[k], refs_of[k].len() as u32);
            if count > 0 {
                ranges[2].push((first as u64 * 4, count as u64 * 4));
                ranges[3].push((first as u64 * point_size, count as u64 * point_size));
            }
            live.cells[c] = CellRecord { first, count };
            ranges[1].push((c as u64 * 8, 8));
            if count > 0 {
                let xyz = shape.coords(c);
                if !live.occupancy.occupied(xyz) {
                    let w = live.occupancy.mark(xyz);
                    ranges[5].push((w as u64 * 8, 8));
                }
            }
            stats.cells += 1;
            stats.refs += count as usize;
        }
        // The placed cells' references and points into the mirror: in one
        // block, its points one copy; else cell by cell.
        if let Some(b) = block {
            let mut at = b as usize;
            for r in &refs_of {
                live.refs[at..at + r.len()].copy_from_slice(r);
                at += r.len();
            }
            let b = b as usize * ps;
            copy_wide(
                &mut live.points[b..b + points.len()],
                &points,
                live.points_per_thread,
            );
        } else {
            for (k, &first) in firsts.iter().enumerate() {
                let (f, n) = (first as usize, refs_of[k].len());
                live.refs[f..f + n].copy_from_slice(refs_of[k]);
                live.points[f * ps..(f + n) * ps]
                    .copy_from_slice(&points[point_at[k]..point_at[k + 1]]);
            }
        }
        live.scratch = points;
        // The changed ranges of the cells, the pool and the occupancy bits,
        // copied from the mirror (which now holds what the device will)
        // with the small gaps between them: a few long copies instead of
        // three per changed cell (one vkCmdCopyBuffer region each, ~1 200
        // for a drill hole in menger:5, each a separate transfer).
        let mirrors: [&[u8]; 6] = [
            &[],
            bytemuck::cast_slice(&live.cells),
            bytemuck::cast_slice(&live.refs),
            &live.points,
            &[],
            bytemuck::cast_slice(&live.occupancy.bits),
        ];
        let regions: Vec<(usize, u64, u64)> = ranges
            .iter_mut()
            .enumerate()
            .flat_map(|(buf, list)| {
                coalesce(list, live.copy_gap)
                    .into_iter()
                    .map(move |(at, len)| (buf, at, len))
            })
            .collect();
        let gathered: u64 = regions.iter().map(|r| r.2).sum();
        if gathered >= (live.points_per_thread as u64).saturating_mul(256) {
            // Megabytes: the regions copied on every core, each into its
            // place in `bytes`, in pieces of 64 bytes a reference a task
            // (256 KiB beside a GPU).
            let start = bytes.len();
            bytes.resize(start + gathered as usize, 0);
            let mut rest = &mut bytes[start..];
            let mut pieces: Vec<(&mut [u8], &[u8])> = Vec::with_capacity(regions.len());
            let mut offset = start as u64;
            for &(buf, at, len) in &regions {
                let (piece, tail) = rest.split_at_mut(len as usize);
                let from = &mirrors[buf][at as usize..(at + len) as usize];
                // Long regions (a block of the pool) in pieces of their own.
                let step = live.points_per_thread.saturating_mul(64).max(64);
                pieces.extend(piece.chunks_mut(step).zip(from.chunks(step)));
                copies.push((buf, offset, at, len));
                offset += len;
                rest = tail;
            }
            pieces
                .into_par_iter()
                .for_each(|(to, from)| to.copy_from_slice(from));
        } else {
            for &(buf, at, len) in &regions {
                push(
                    &mut copies,
                    &mut bytes,
                    buf,
                    at,
                    &mirrors[buf][at as usize..(at + len) as usize],
                );
            }
        }
        // Compaction pays off once two thirds of the pool are free (the
        // pool grows by half again: right after a growth a third is).
        if live.ref_used < live.ref_capacity / 3 && live.ref_capacity > 8192 {
            return rebuild();
        }
        live.tri_count = n_tris;
        live.n_structures = scene.structure_count() as u32;
        let meta = GridMeta::<S>::new(&shape, live.ref_used, live.tri_count, live.n_structures);
        push(&mut copies, &mut bytes, 0, 0, bytemuck::bytes_of(&meta));
        stats.bytes = bytes.len();
        stats.grown = growth.refs.is_some() || growth.tris.is_some();
        stats.prepare_ms = t0.elapsed().as_secs_f64() * 1e3;
        Prepared {
            precision: S::PRECISION,
            rebuild: false,
            growth,
            bytes,
            copies,
            structures: new_tris.iter().map(|t| t.structure).collect(),
            stats,
        }
    }
}

/// Appends `data` to `bytes` as a copy to offset `dst` of buffer `buf`
/// (0 meta, 1 cells, 2 ref_tris, 3 ref_points, 4 triangles, 5 occupancy).
fn push(
    copies: &mut Vec<(usize, u64, u64, u64)>,
    bytes: &mut Vec<u8>,
    buf: usize,
    dst: u64,
    data: &[u8],
) {
    copies.push((buf, bytes.len() as u64, dst, data.len() as u64));
    bytes.extend_from_slice(data);
}

/// `to.copy_from_slice(from)`, on every core in pieces of 64 bytes a
/// reference a task (`per_task`: [`Live`]'s `points_per_thread`) where
/// that makes more than one piece.
fn copy_wide(to: &mut [u8], from: &[u8], per_task: usize) {
    let step = per_task.saturating_mul(64).max(64);
    if from.len() <= step {
        to.copy_from_slice(from);
    } else {
        to.par_chunks_mut(step)
            .zip(from.par_chunks(step))
            .for_each(|(t, f)| t.copy_from_slice(f));
    }
}

/// Cell `c`'s reference points (`refs` its new references, `pts` their
/// bytes, one `[S; 3]` each): those of references it held before, in
/// `mirror` (cells, references, points), copied; the others computed.
/// Returns how many were computed.
fn cell_points<S: Real + Pod>(
    scene: &Scene,
    shape: &GridShape,
    (cells, refs_m, points_m): (&[CellRecord], &[u32], &[u8]),
    c: u32,
    refs: &[u32],
    pts: &mut [u8],
) -> usize {
    let ps = std::mem::size_of::<[S; 3]>();
    let old = cells[c as usize];
    let (o0, o1) = (old.first as usize, (old.first + old.count) as usize);
    let old_refs = &refs_m[o0..o1];
    let cell_box = || {
        let [x, y, z] = shape.coords(c as usize);
        shape.cell_box(x, y, z)
    };
    let mut computed = 0;
    // Most often (a volume's triangles have the highest ids) the cell
    // keeps its references in order and gains new ones after them: their
    // points come over in one copy.
    if refs.len() >= old_refs.len() && refs[..old_refs.len()] == *old_refs {
        let kept = old_refs.len();
        pts[..kept * ps].copy_from_slice(&points_m[o0 * ps..o1 * ps]);
        if kept < refs.len() {
            let b = cell_box();
            for (i, &t) in refs.iter().enumerate().skip(kept) {
                let p = ref_point::<S>(scene, t, &b);
                pts[i * ps..(i + 1) * ps].copy_from_slice(bytemuck::bytes_of(&p));
                computed += 1;
            }
        }
    } else {
        let sorted = old_refs.windows(2).all(|w| w[0] < w[1]);
        let b = cell_box();
        for (i, &t) in refs.iter().enumerate() {
            match find_ref(old_refs, sorted, t) {
                Some(j) => pts[i * ps..(i + 1) * ps]
                    .copy_from_slice(&points_m[(o0 + j) * ps..(o0 + j + 1) * ps]),
                None => {
                    let p = ref_point::<S>(scene, t, &b);
                    pts[i * ps..(i + 1) * ps].copy_from_slice(bytemuck::bytes_of(&p));
                    computed += 1;
                }
            }
        }
    }
    computed
}

/// The fewest references of an update's changed cells worth a task on
/// another core: 4 096 beside a GPU, whose frame leaves the host's cores
/// idle while an update is prepared; 8 192 on a CPU device (lavapipe),
/// whose frame runs on those same cores. Waking threads on a 16-core GPU
/// host costs more than a small volume's points: at 512 new points a
/// thread, a `menger:5` volume's ~1 100 went to three threads and its
/// update took 0.56 ms against 0.43 at 4 096 (bench/PERF.md).
pub(crate) fn points_per_thread(kind: crate::DeviceKind) -> usize {
    if kind == crate::DeviceKind::Cpu {
        8192
    } else {
        4096
    }
}

/// Gaps up to this many bytes between changed ranges of a buffer are
/// copied along with them (from the mirror) rather than split into
/// another region: 4 KB where each region is a `vkCmdCopyBuffer` region
/// (a separate transfer, each with its own cost), 256 bytes where the
/// regions go in one scatter dispatch, a work group each (wider gaps
/// would copy mostly unchanged cell records, three times on the host on
/// the way).
pub(crate) fn copy_gap(scatter: bool) -> u64 {
    if scatter {
        256
    } else {
        4096
    }
}

/// `ranges` (offset, length) sorted and merged wherever the gap between
/// two is at most `gap` bytes (overlaps merge too).
fn coalesce(ranges: &mut [(u64, u64)], gap: u64) -> Vec<(u64, u64)> {
    ranges.sort_unstable();
    let mut out: Vec<(u64, u64)> = Vec::new();
    for &(at, len) in ranges.iter() {
        match out.last_mut() {
            Some((a, l)) if at <= *a + *l + gap => {
                *l = (*l).max(at + len - *a);
            }
            _ => out.push((at, len)),
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_pool_reuses_and_merges_freed_ranges() {
        let mut l = Live {
            cells: Vec::new(),
            occupancy: Occupancy::new([0; 3], &[], 2),
            free: FreeRanges::new(0, 100),
            ref_capacity: 100,
            ref_used: 0,
            tri_count: 0,
            tri_capacity: 0,
            n_structures: 0,
            limit: 1 << 20,
            points_per_thread: 256,
            refs: vec![0; 100],
            points: vec![0; 1200],
            scratch: Vec::new(),
            spare: Vec::new(),
            cores: 1,
            copy_gap: copy_gap(false),
        };
        let a = l.alloc(10).unwrap();
        let b = l.alloc(20).unwrap();
        let c = l.alloc(30).unwrap();
        assert_eq!((a, b, c), (0, 10, 30));
        assert_eq!(l.ref_used, 60);
        l.release(b, 20);
        assert_eq!(l.alloc(15), Some(10), "first fit reuses the hole");
        l.release(10, 15);
        l.release(a, 10);
        l.release(c, 30);
        assert_eq!(l.free.ranges(), vec![(0, 100)], "neighbours merge back");
        assert_eq!(l.ref_used, 0);
        assert_eq!(l.alloc(101), None);
        // Growth: by half again (at least the request), the new room
        // merged with a free tail, within the binding (12-byte points).
        let a = l.alloc(90).unwrap();
        assert_eq!(l.alloc(20), None);
        assert!(l.grow_pool(20, 12));
        assert_eq!(l.ref_capacity, 150);
        assert_eq!((l.refs.len(), l.points.len()), (150, 1800));
        assert_eq!(l.free.ranges(), vec![(90, 60)], "the old tail merges");
        assert_eq!(l.alloc(20), Some(90));
        l.release(a, 90);
        l.limit = 160 * 12;
        assert!(!l.grow_pool(100, 12), "no room in the binding");
        assert!(l.grow_pool(10, 12));
        assert_eq!(l.ref_capacity, 160, "capped at the binding");
    }

    /// Freeing an update's cells joins the ranges of neighbouring cells
    /// first: the pool's free ranges and count are those of freeing the
    /// cells one by one, in fewer quick-list entries.
    #[test]
    fn freed_cells_join_their_neighbouring_ranges() {
        let (scene, _, mut cg, flat) = menger2();
        let n = flat.ref_tris.len() as u32;
        let cap = (n + n / 2).max(4096);
        let mut live = Live::new(&flat, cap, 1 << 16, 1 << 30, usize::MAX);
        let mut last = Vec::new();
        for v in 1..4 {
            let ch = cg.add_volumes(&scene, v..v + 1, 1);
            assert!(
                !live
                    .prepare::<f32>(&scene, &cg, &ch.cells, Instant::now())
                    .rebuild
            );
            last = ch.cells;
        }
        // Every cell with references (the stock's in Morton order, the
        // last update's one after another), every other of them, and the
        // last update's: those join into a few runs.
        let all: Vec<u32> = (0..live.cells.len() as u32)
            .filter(|&c| live.cells[c as usize].count > 0)
            .collect();
        let held: Vec<u32> = last
            .into_iter()
            .filter(|&c| live.cells[c as usize].count > 0)
            .collect();
        assert!(held.len() > 100, "{} cells", held.len());
        let odd: Vec<u32> = all.iter().copied().step_by(2).collect();
        for cells in [&all, &odd, &held] {
            let mut one_by_one = Live::new(&flat, cap, 1 << 16, 1 << 30, usize::MAX);
            one_by_one.cells = live.cells.clone();
            one_by_one.free = live.free.clone();
            one_by_one.ref_used = live.ref_used;
            let mut joined = Live::new(&flat, cap, 1 << 16, 1 << 30, usize::MAX);
            joined.cells = live.cells.clone();
            joined.free = live.free.clone();
            joined.ref_used = live.ref_used;
            for &c in cells.iter() {
                let old = one_by_one.cells[c as usize];
                one_by_one.release(old.first, old.count);
            }
            joined.release_cells(cells);
            assert_eq!(joined.ref_used, one_by_one.ref_used);
            assert!(joined.free.quick_count() <= one_by_one.free.quick_count());
            assert_eq!(joined.free.ranges(), one_by_one.free.ranges());
        }
        let mut joined = Live::new(&flat, cap, 1 << 16, 1 << 30, usize::MAX);
        joined.cells = live.cells.clone();
        joined.free = live.free.clone();
        joined.ref_used = live.ref_used;
        let before = joined.free.quick_count();
        joined.release_cells(&held);
        assert!(
            joined.free.quick_count() - before <= held.len() / 4,
            "{} quick entries for {} cells",
            joined.free.quick_count() - before,
            held.len()
        );
    }

    /// Beside a GPU the host's cores are free during a frame: the new
    /// reference points go to threads from a few hundred on; on a CPU
    /// device only from thousands (its frame runs on those cores).
    #[test]
    fn reference_points_take_threads_sooner_beside_a_gpu() {
        use crate::DeviceKind;
        for k in [
            DeviceKind::Discrete,
            DeviceKind::Integrated,
            DeviceKind::Virtual,
        ] {
            assert!(
                points_per_thread(k) < points_per_thread(DeviceKind::Cpu),
                "{k:?}"
            );
            // A chunk pays for waking its worker: a small volume's
            // points (~1 100 in `menger:5`) stay on the calling thread.
            assert!(points_per_thread(k) >= 2048, "{k:?}");
        }
    }

    /// An update's bytes are the same whether its cells' points, lookups,
    /// new triangles and gathered bytes are made on one thread or in tasks
    /// on every core, for any number of tasks: single volumes and batches
    /// of them (a batch gathers regions longer than a copy piece).
    #[test]
    fn prepared_updates_do_not_depend_on_the_tasks() {
        let scene = grid::generate::generate("menger:3").unwrap();
        let shape = grid::GridBuilder::new(&scene).shape().unwrap();
        let batches = [1u32, 1, 7, 30, 1, 50];
        let prepared = |ppt: usize, cores: usize| {
            let mut cg = classify::ClassifiedGrid::new(&scene, shape);
            let flat = FlatGrid::<f32>::new(&scene, &cg);
            let n = flat.ref_tris.len() as u32;
            let mut live = Live::new(&flat, (n + n / 2).max(4096), 1 << 16, 1 << 30, ppt);
            live.cores = cores;
            let mut out = Vec::new();
            let mut v = 1;
            for b in batches.iter().cycle() {
                let end = (v + b).min(scene.structure_count() as u32);
                if v == end {
                    break;
                }
                let ch = cg.add_volumes(&scene, v..end, 1);
                v = end;
                let p = live.prepare::<f32>(&scene, &cg, &ch.cells, Instant::now());
                if p.rebuild {
                    // Compaction: the same in every run, and the end of it.
                    out.push((Vec::new(), Vec::new(), usize::MAX));
                    break;
                }
                out.push((p.bytes, p.copies, p.stats.points_computed));
            }
            out
        };
        let one = prepared(usize::MAX, 1);
        assert!(one.len() > batches.len(), "{} updates", one.len());
        assert!(one.iter().any(|u| u.2 > 1), "points were computed");
        let widest = one.iter().flat_map(|u| &u.1).map(|c| c.3).max().unwrap();
        assert!(widest > 64, "a region of {widest} bytes");
        // A reference a task (pieces of 64 bytes) on 2 cores: 8 tasks; on
        // 64 cores with a quarter of the largest update's references a
        // task: up to 4.
        assert!(one == prepared(1, 2));
        let most = one
            .iter()
            .map(|u| u.2)
            .filter(|&p| p < usize::MAX)
            .max()
            .unwrap();
        assert!(one == prepared(most.div_ceil(4), 64));
    }

    /// `menger:2` at its default grid with no volume merged yet, and that
    /// grid flattened.
    fn menger2() -> (
        grid::Scene,
        grid::GridShape,
        classify::ClassifiedGrid,
        FlatGrid<f32>,
    ) {
        let scene = grid::generate::generate("menger:2").unwrap();
        let shape = grid::GridBuilder::new(&scene).shape().unwrap();
        let cg = classify::ClassifiedGrid::new(&scene, shape);
        let flat = FlatGrid::<f32>::new(&scene, &cg);
        (scene, shape, cg, flat)
    }

    /// A reload's mirror, written into the buffers of the one before
    /// (larger and smaller than it needs, after updates), is the mirror a
    /// fresh one makes: the cells, references, points and free ranges of
    /// the new grid, zeros past them.
    #[test]
    fn a_renewed_mirror_is_a_new_one() {
        let (scene, shape, mut cg, empty) = menger2();
        let n = empty.ref_tris.len() as u32;
        let mut live = Live::new(&empty, n + 64, 1 << 16, 1 << 30, 256);
        let half = scene.structure_count() as u32 / 2;
        let ch = cg.add_volumes(&scene, 1..half, 1);
        let p = live.prepare::<f32>(&scene, &cg, &ch.cells, Instant::now());
        assert!(!p.rebuild);
        for (grid_to, cap) in [(half, 1u32 << 20), (1, 64)] {
            let mut cg2 = classify::ClassifiedGrid::new(&scene, shape);
            cg2.add_volumes(&scene, 1..grid_to, 1);
            let flat = FlatGrid::<f32>::new(&scene, &cg2);
            let cap = cap.max(flat.ref_tris.len() as u32);
            let want = Live::new(&flat, cap, 1 << 16, 1 << 30, 256);
            live = live.renew(&flat, cap, 1 << 16, 1 << 30, 256);
            assert!(live.cells == want.cells, "cells");
            assert!(live.refs == want.refs, "references");
            assert!(live.points == want.points, "points");
            assert_eq!(live.refs.len(), cap as usize);
            assert_eq!(
                (live.ref_capacity, live.ref_used, live.tri_count),
                (want.ref_capacity, want.ref_used, want.tri_count)
            );
            assert_eq!(live.occupancy.bits, want.occupancy.bits);
            assert_eq!(live.free.clone().ranges(), want.free.clone().ranges());
        }
    }

    /// An update's copies, applied to a copy of the device's buffers (grown
    /// where the update grew them), leave them equal to the mirror, for
    /// the scatter's short gaps as for the copy regions' long ones; the
    /// short gaps copy fewer bytes in more regions.
    #[test]
    fn the_copies_bring_the_device_to_the_mirror_for_either_gap() {
        let scene = grid::generate::generate("menger:2").unwrap();
        let shape = grid::GridBuilder::new(&scene).shape().unwrap();
        let mut totals = Vec::new();
        for scatter in [false, true] {
            let mut cg = classify::ClassifiedGrid::new(&scene, shape);
            let flat = FlatGrid::<f32>::new(&scene, &cg);
            let n = flat.ref_tris.len() as u32;
            let (refs_cap, tris_cap) = (n + 64, flat.triangles.len() as u32 + 16);
            let mut live = Live::new(&flat, refs_cap, tris_cap, 1 << 30, 256);
            live.copy_gap = copy_gap(scatter);
            let sized = |b: &[u8], len: usize| {
                let mut v = b.to_vec();
                v.resize(len, 0);
                v
            };
            let tri = std::mem::size_of::<TriRecord<f32>>();
            let mut dev: Vec<Vec<u8>> = vec![
                bytemuck::bytes_of(&flat.meta).to_vec(),
                bytemuck::cast_slice(&flat.cells).to_vec(),
                sized(bytemuck::cast_slice(&flat.ref_tris), refs_cap as usize * 4),
                sized(
                    bytemuck::cast_slice(&flat.ref_points),
                    refs_cap as usize * 12,
                ),
                sized(
                    bytemuck::cast_slice(&flat.triangles),
                    tris_cap as usize * tri,
                ),
                bytemuck::cast_slice(&flat.occupancy.bits).to_vec(),
            ];
            let (mut bytes, mut regions) = (0, 0);
            for v in 1..scene.structure_count() as u32 {
                let ch = cg.add_volumes(&scene, v..v + 1, 1);
                let p = live.prepare::<f32>(&scene, &cg, &ch.cells, Instant::now());
                assert!(!p.rebuild);
                if let Some(r) = p.growth.refs {
                    dev[2].resize(r as usize * 4, 0);
                    dev[3].resize(r as usize * 12, 0);
                }
                if let Some(t) = p.growth.tris {
                    dev[4].resize(t as usize * tri, 0);
                }
                for &(b, from, to, size) in &p.copies {
                    let (f, t, n) = (from as usize, to as usize, size as usize);
                    dev[b][t..t + n].copy_from_slice(&p.bytes[f..f + n]);
                }
                bytes += p.bytes.len();
                regions += p.copies.len();
                assert_eq!(
                    dev[1],
                    bytemuck::cast_slice::<_, u8>(&live.cells),
                    "volume {v}"
                );
                assert_eq!(
                    dev[2],
                    bytemuck::cast_slice::<_, u8>(&live.refs),
                    "volume {v}"
                );
                assert_eq!(dev[3], live.points, "volume {v}");
                assert_eq!(dev[5], bytemuck::cast_slice::<_, u8>(&live.occupancy.bits));
                let tris: Vec<TriRecord<f32>> = (0..live.tri_count)
                    .map(|id| tri_record(&scene, id))
                    .collect();
                assert_eq!(
                    &dev[4][..tris.len() * tri],
                    bytemuck::cast_slice::<_, u8>(&tris)
                );
                let meta =
                    GridMeta::<f32>::new(&shape, live.ref_used, live.tri_count, live.n_structures);
                assert_eq!(dev[0], bytemuck::bytes_of(&meta), "volume {v}");
            }
            totals.push((bytes, regions));
        }
        let ([long, short], [few, many]) = ([totals[0].0, totals[1].0], [totals[0].1, totals[1].1]);
        assert!(short < long && many > few, "{totals:?}");
    }

    /// A pool that runs out of room part way through placing an update's
    /// runs (its binding too small to grow) asks for a whole upload, and
    /// the mirror it lends that upload's flattening gives the flattening
    /// of the grid, bitwise (the runs may have taken the old ranges of
    /// cells not yet placed: nothing is written before all are).
    #[test]
    fn a_pool_out_of_room_lends_the_new_flattening_a_mirror_it_can_trust() {
        let (scene, shape, mut cg, flat) = menger2();
        let n = flat.ref_tris.len() as u32;
        // Reference points of 12 bytes: a binding of n + 400 of them.
        let mut live = Live::new(&flat, n + 64, 1 << 16, u64::from(n + 400) * 12, 1);
        let mut out_of_room = false;
        for v in (1..scene.structure_count() as u32).step_by(2) {
            let end = (v + 2).min(scene.structure_count() as u32);
            let ch = cg.add_volumes(&scene, v..end, 1);
            let p = live.prepare::<f32>(&scene, &cg, &ch.cells, Instant::now());
            if !p.rebuild {
                continue;
            }
            assert!(live.ref_used >= live.ref_capacity / 3, "not a compaction");
            let prev = std::mem::replace(&mut live, Live::new(&flat, n, n, 1, 1));
            let prev = prev.into_flat::<f32>(&scene, &shape);
            let renewed = FlatGrid::renew(&prev, &scene, &cg);
            let fresh = FlatGrid::<f32>::new(&scene, &cg);
            assert_eq!(renewed.cells, fresh.cells);
            assert_eq!(renewed.ref_tris, fresh.ref_tris);
            assert!(
                renewed.ref_points == fresh.ref_points,
                "volumes before {end}"
            );
            out_of_room = true;
            break;
        }
        assert!(out_of_room, "the pool never ran out");
    }

    /// Every update, in one block or in runs (once the block finds no
    /// room): the cells' ranges never overlap, hold the grid's references
    /// and their points, and the pool counts what they use.
    #[test]
    fn placed_cells_match_the_grid_in_blocks_and_in_runs() {
        let scene = grid::generate::generate("menger:2").unwrap();
        let shape = grid::GridBuilder::new(&scene).shape().unwrap();
        let flat = FlatGrid::<f32>::new(&scene, &classify::ClassifiedGrid::new(&scene, shape));
        let n = flat.ref_tris.len() as u32;
        // Little room: the pool's end runs out early and grows. On one
        // thread, and in tasks of a reference each.
        for ppt in [usize::MAX, 1] {
            let mut cg = classify::ClassifiedGrid::new(&scene, shape);
            let mut live = Live::new(&flat, n + 64, 1 << 16, 1 << 30, ppt);
            let (mut blocks, mut runs) = (0, 0);
            for v in 1..scene.structure_count() as u32 {
                let ch = cg.add_volumes(&scene, v..v + 1, 1);
                let p = live.prepare::<f32>(&scene, &cg, &ch.cells, Instant::now());
                assert!(!p.rebuild);
                let placed: Vec<CellRecord> = ch
                    .cells
                    .iter()
                    .map(|&c| live.cells[c as usize])
                    .filter(|r| r.count > 0)
                    .collect();
                if placed
                    .windows(2)
                    .all(|w| w[0].first + w[0].count == w[1].first)
                {
                    blocks += 1;
                } else {
                    runs += 1;
                }
                let mut used = vec![false; live.ref_capacity as usize];
                let mut total = 0;
                for (c, r) in live.cells.iter().enumerate() {
                    let refs = cg.cell_refs(c);
                    assert_eq!(r.count as usize, refs.len(), "volume {v} cell {c}");
                    let (f, e) = (r.first as usize, (r.first + r.count) as usize);
                    assert_eq!(&live.refs[f..e], refs, "volume {v} cell {c}");
                    let [x, y, z] = shape.coords(c);
                    for (i, &t) in refs.iter().enumerate() {
                        let p = ref_point::<f32>(&scene, t, &shape.cell_box(x, y, z));
                        assert_eq!(
                            &live.points[(f + i) * 12..(f + i + 1) * 12],
                            bytemuck::bytes_of(&p)
                        );
                    }
                    for u in &mut used[f..e] {
                        assert!(!*u, "volume {v}: cell {c} overlaps another");
                        *u = true;
                    }
                    total += r.count;
                }
                assert_eq!(live.ref_used, total, "volume {v}");
            }
            assert!(blocks > 0 && runs > 0, "{blocks} {runs}");
        }
    }

    /// A short freed range waits in its quick list (the trees untouched)
    /// for the next request of its length, or a shorter one that splits
    /// it; long ones merge in the trees at once; a request neither holds
    /// merges the lists first.
    #[test]
    fn short_freed_ranges_are_reused_from_quick_lists() {
        let mut f = FreeRanges::new(0, 1000);
        let a = f.take(10).unwrap();
        let b = f.take(30).unwrap();
        let c = f.take(200).unwrap();
        assert_eq!((a, b, c), (0, 10, 40));
        let trees = f.by_start.clone();
        f.give(b, 30);
        assert_eq!(f.by_start, trees, "short: the trees untouched");
        assert_eq!(f.take(30), Some(b), "its length again: the same range");
        f.give(b, 30);
        assert_eq!(f.take(20), Some(b), "shorter: split");
        assert_eq!(f.take(10), Some(b + 20), "the rest waits as a 10");
        f.give(c, 200);
        assert!(f.by_start.contains_key(&c), "long: into the trees");
        // Free: [10, 40) in the lists, [40, 1000) merged in the trees.
        f.give(b, 20);
        f.give(b + 20, 10);
        assert_eq!(f.take(991), None, "longer than all that is free");
        assert_eq!(f.take(961), Some(b), "found once the lists merge");
        f.give(b, 961);
        f.give(a, 10);
        assert_eq!(f.ranges(), vec![(0, 1000)]);
    }

    /// Few listed ranges merged into a large tree by a tree step each
    /// (`consolidate`'s fast way) leave the ranges building the trees
    /// again leaves, over seeded fragmented pools.
    #[test]
    fn consolidating_by_tree_steps_equals_building_the_trees_again() {
        let mut r = grid::rng::SplitMix64::new(0x2545_f491);
        let mut next = || r.next_u64() as u32;
        for round in 0..40 {
            // A fragmented pool: many tree ranges, some listed ranges
            // beside them, between them and next to each other.
            let cap = 1 << 16;
            let mut held: Vec<(u32, u32)> = Vec::new();
            let mut at = 0;
            while at < cap {
                let len = 1 + next() % 300;
                if at + len > cap {
                    break;
                }
                held.push((at, len));
                at += len;
            }
            let mut f = FreeRanges::new(0, 0);
            // Two thirds of the held ranges freed, in shuffled order:
            // long ones into the trees, short ones mostly listed (some
            // straight into the trees, as a split's rest goes).
            for k in (0..held.len()).rev() {
                let j = next() as usize % (k + 1);
                held.swap(k, j);
            }
            let give = held.len() * 2 / 3;
            for &(first, len) in &held[..give] {
                if len > QUICK_MAX || next() % 3 != 0 {
                    f.give(first, len);
                } else {
                    f.give_tree(first, len);
                }
            }
            assert!(
                f.quick_count() > 0 && !f.by_start.is_empty(),
                "round {round}"
            );
            let (mut steps, mut rebuilt) = (f.clone(), f);
            steps.consolidate_by(true);
            rebuilt.consolidate_by(false);
            assert_eq!(steps.by_start, rebuilt.by_start, "round {round}");
            assert_eq!(steps.by_len, rebuilt.by_len, "round {round}");
            assert_eq!(steps.quick_mask, 0);
        }
    }

    /// Regression (first-fit scans of thousands of fragments made replays
    /// slow): the indexed free ranges against a bitmap of the pool, over a
    /// seeded sequence that fragments it — allocations never overlap and
    /// stay inside the pool, an allocation fails only when no free run is
    /// long enough, and freed neighbours always merge.
    #[test]
    fn free_ranges_match_a_bitmap_of_the_pool_under_fragmentation() {
        const CAP: u32 = 4096;
        let mut f = FreeRanges::new(0, CAP);
        let mut used = vec![false; CAP as usize];
        let mut live: Vec<(u32, u32)> = Vec::new();
        let mut seed = 0x9e37_79b9_u32;
        let mut next = || {
            seed ^= seed << 13;
            seed ^= seed >> 17;
            seed ^= seed << 5;
            seed
        };
        for step in 0..20_000 {
            if live.is_empty() || next() % 3 != 0 {
                // Both sides of QUICK_MAX: the lists and the trees.
                let len = 1 + next() % (2 * QUICK_MAX);
                let longest = used
                    .split(|&u| u)
                    .map(|run| run.len() as u32)
                    .max()
                    .unwrap_or(0);
                match f.take(len) {
                    Some(first) => {
                        assert!(first + len <= CAP, "step {step}");
                        for u in &mut used[first as usize..(first + len) as usize] {
                            assert!(!*u, "step {step}: overlap at {first}+{len}");
                            *u = true;
                        }
                        live.push((first, len));
                    }
                    None => assert!(longest < len, "step {step}: {len} fits a run of {longest}"),
                }
            } else {
                let (first, len) = live.swap_remove(next() as usize % live.len());
                used[first as usize..(first + len) as usize].fill(false);
                f.give(first, len);
            }
            if step % 500 == 0 {
                // The ranges are exactly the maximal free runs.
                let mut runs = Vec::new();
                let mut i = 0;
                while i < used.len() {
                    if used[i] {
                        i += 1;
                        continue;
                    }
                    let j = (i..used.len()).find(|&j| used[j]).unwrap_or(used.len());
                    runs.push((i as u32, (j - i) as u32));
                    i = j;
                }
                assert_eq!(f.ranges(), runs, "step {step}");
                assert_eq!(f.by_len.len(), f.by_start.len());
            }
        }
    }

    #[test]
    fn coalesced_ranges_cover_every_range_and_merge_small_gaps_only() {
        let mut r = vec![(100, 8), (0, 8), (16, 8), (5000, 4), (108, 8), (10, 2)];
        assert_eq!(
            coalesce(&mut r, 8),
            vec![(0, 24), (100, 16), (5000, 4)],
            "gaps of at most 8 bytes merge, overlaps too"
        );
        let mut none: Vec<(u64, u64)> = Vec::new();
        assert!(coalesce(&mut none, 4096).is_empty());
        // Seeded: every input byte is covered, and merged ranges are
        // separated by more than the gap.
        let mut x = 0x9E37_79B9_7F4A_7C15u64;
        let mut next = || {
            x ^= x << 13;
            x ^= x >> 7;
            x ^= x << 17;
            x
        };
        for _ in 0..100 {
            let mut r: Vec<(u64, u64)> = (0..50)
                .map(|_| (next() % 100_000, 1 + next() % 64))
                .collect();
            let input = r.clone();
            let out = coalesce(&mut r, 256);
            for w in out.windows(2) {
                assert!(w[1].0 > w[0].0 + w[0].1 + 256, "{w:?}");
            }
            for (a, l) in input {
                assert!(
                    out.iter().any(|&(b, m)| b <= a && a + l <= b + m),
                    "({a}, {l}) lost"
                );
            }
        }
    }
}
