//! Incremental GPU updates: a scene uploaded with room to grow, then kept
//! current volume by volume from the change lists of the classification
//! (the cells whose class or references changed) — no re-flattening, no
//! full upload.
//!
//! The reference buffers are a pool: a changed cell's old range is freed
//! and its new references go to the smallest free range that holds them
//! (neighbouring free ranges merge; both steps O(log n)); where one free
//! range holds all of an update's changed cells, they take it as one
//! block, written in order. New scene
//! triangles are appended. When the pool has no range large enough, or the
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
    box_face, find_ref, ref_point, tri_record, CellRecord, FlatGrid, GridMeta, Occupancy, TriRecord,
};
use grid::geom::reference_point;
use grid::glam::DVec3;
use grid::{Aabb, CellRefs, GridShape, Real, Scene};
use std::collections::{BTreeMap, BTreeSet};
use std::sync::mpsc::{channel, Receiver, Sender};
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
    /// The fewest new reference points worth a thread of their own.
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
    /// The host's cores, asked once (each ask reads cgroup files, too
    /// slow for every update).
    cores: usize,
    /// Gaps up to this many bytes between changed ranges are copied with
    /// them ([`copy_gap`]).
    pub(crate) copy_gap: u64,
    /// Threads kept for the reference points of updates with many new
    /// ones, made on first use.
    workers: Option<PointWorkers>,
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
        let n_refs = flat.ref_tris.len() as u32;
        let point = std::mem::size_of::<[S; 3]>();
        let mut refs = flat.ref_tris.clone();
        refs.resize(ref_capacity as usize, 0);
        let mut points = bytemuck::cast_slice::<[S; 3], u8>(&flat.ref_points).to_vec();
        points.resize(ref_capacity as usize * point, 0);
        Live {
            cells: flat.cells.clone(),
            occupancy: flat.occupancy.clone(),
            free: FreeRanges::new(n_refs, ref_capacity.saturating_sub(n_refs)),
            ref_capacity,
            ref_used: n_refs,
            tri_count: flat.triangles.len() as u32,
            tri_capacity,
            n_structures: flat.meta.n_structures,
            limit,
            points_per_thread,
            refs,
            points,
            scratch: Vec::new(),
            spare: Vec::new(),
            cores: std::thread::available_parallelism().map_or(1, |n| n.get()),
            copy_gap: copy_gap(false),
            workers: None,
        }
    }

    /// The triangles uploaded, and the room for them on the device.
    pub(crate) fn triangles(&self) -> (u32, u32) {
        (self.tri_count, self.tri_capacity)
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

/// The free ranges of the reference pool, found by length (best fit) and
/// by start (merging neighbours), each step O(log n): a replay leaves tens
/// of thousands of small freed ranges, which a first-fit scan of a sorted
/// list would walk on every allocation. In front of the trees,
/// freed ranges of at most [`QUICK_MAX`] entries wait in lists by length
/// (a bit mask of the non-empty ones finds the shortest that holds a
/// request),
/// unmerged, for the next request of their length (or a shorter one,
/// split): a cell's references are freed and allocated again in every
/// update that touches it, and the lists spare the trees' steps for most
/// of them (bench/PERF.md). Where neither the lists nor the trees hold a request,
/// the lists are merged into the trees first, so a request fails only
/// where no free run is long enough.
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
        let mut push = |bytes: &mut Vec<u8>, buf: usize, dst: u64, data: &[u8]| {
            copies.push((buf, bytes.len() as u64, dst, data.len() as u64));
            bytes.extend_from_slice(data);
        };
        let new_tris: Vec<TriRecord<S>> = (live.tri_count..n_tris)
            .map(|id| tri_record(scene, id))
            .collect();
        if !new_tris.is_empty() {
            push(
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
        // Each changed cell's references and points: the points of the
        // references it had already come from the mirror; only the new
        // ones are computed (clipped centroids: most of an update's host
        // time), on all cores when there are many.
        // One buffer of every changed cell's points, cell k's from
        // point_at[k] (a buffer per cell cost an allocation each).
        let mut point_at: Vec<usize> = Vec::with_capacity(changed.len() + 1);
        let mut points = std::mem::take(&mut live.scratch);
        points.clear();
        let mut missing: Vec<(usize, usize, u32)> = Vec::new();
        // Each changed cell's references, looked up once (a search each in
        // a copy of the batch's cells).
        let mut refs_of: Vec<&[u32]> = Vec::with_capacity(changed.len());
        for (k, &c) in changed.iter().enumerate() {
            let old = live.cells[c as usize];
            let (o0, o1) = (old.first as usize, (old.first + old.count) as usize);
            let old_refs = &live.refs[o0..o1];
            let refs = grid.cell_refs(c as usize);
            refs_of.push(refs);
            let at = points.len();
            point_at.push(at);
            points.resize(at + refs.len() * ps, 0);
            let pts = &mut points[at..];
            // Most often (a volume's triangles have the highest ids) the
            // cell keeps its references in order and gains new ones after
            // them: their points come over in one copy.
            let kept = if refs.len() >= old_refs.len() && refs[..old_refs.len()] == *old_refs {
                pts[..old_refs.len() * ps].copy_from_slice(&live.points[o0 * ps..o1 * ps]);
                old_refs.len()
            } else {
                0
            };
            if kept > 0 {
                missing.extend((kept..refs.len()).map(|i| (k, i, refs[i])));
            } else {
                let sorted = old_refs.windows(2).all(|w| w[0] < w[1]);
                for (i, &t) in refs.iter().enumerate() {
                    match find_ref(old_refs, sorted, t) {
                        Some(j) => pts[i * ps..(i + 1) * ps]
                            .copy_from_slice(&live.points[(o0 + j) * ps..(o0 + j + 1) * ps]),
                        None => missing.push((k, i, t)),
                    }
                }
            }
        }
        point_at.push(points.len());
        let point_of = |&(k, _, t): &(usize, usize, u32)| -> [S; 3] {
            let c = changed[k] as usize;
            let [x, y, z] = shape.coords(c);
            ref_point::<S>(scene, t, &shape.cell_box(x, y, z))
        };
        let threads = live
            .cores
            .min(missing.len().div_ceil(live.points_per_thread).max(1));
        // Many new points: the kept workers compute them while this thread
        // places the cells in the pool below, then they go straight to the
        // mirror; each point is the clipped
        // centroid ref_point rounds (grid::flat::ref_point).
        let mut workers = live.workers.take();
        let handed = if threads > 1 {
            let inputs: Vec<PointInput> = missing
                .iter()
                .map(|&(k, _, t)| {
                    let [x, y, z] = shape.coords(changed[k] as usize);
                    (
                        scene.triangle(t),
                        box_face(scene, t),
                        shape.cell_box(x, y, z),
                    )
                })
                .collect();
            let cores = live.cores;
            let w = workers.get_or_insert_with(|| PointWorkers::new(cores.clamp(2, 16) - 1));
            Some(w.send(inputs, threads))
        } else {
            None
        };
        stats.points_computed = missing.len();
        // Destination ranges (offset, bytes) per buffer index.
        let mut ranges: [Vec<(u64, u64)>; 6] = Default::default();
        // Each placed cell's first reference in the pool; fewer than
        // `changed` where the pool ran out (then uploaded again whole).
        let mut firsts: Vec<u32> = Vec::with_capacity(changed.len());
        let mut out_of_room = false;
        // The changed cells' references in one block where one free range
        // holds them all (taken before their old ranges are freed, without
        // merging the quick lists): one pool step instead of one a cell,
        // and the mirror written in order. Else (once the pool's end is
        // used up) a range a cell, from the freed ones.
        let total = (points.len() / ps) as u32;
        let mut block = live.free.take_unmerged(total);
        if block.is_some() {
            live.ref_used += total;
        }
        for (k, &c) in changed.iter().enumerate() {
            let c = c as usize;
            let old = live.cells[c];
            live.release(old.first, old.count);
            let refs = refs_of[k];
            let count = refs.len() as u32;
            let first = if count == 0 {
                0
            } else if let Some(f) = block.as_mut() {
                *f += count;
                *f - count
            } else {
                match live.alloc(count) {
                    Some(f) => f,
                    // The pool grows on the device where the binding has
                    // room (no upload), else it is compacted.
                    None if live.grow_pool(count, point_size) => {
                        growth.refs = Some(live.ref_capacity);
                        live.alloc(count).expect("room after growth")
                    }
                    None => {
                        // Uploaded again whole: this cell and those after
                        // it keep their old records (their old points
                        // still in the mirror, lent to the new
                        // flattening).
                        out_of_room = true;
                        break;
                    }
                }
            };
            firsts.push(first);
            if count > 0 {
                // The new points' places are filled below.
                let cell_points = &points[point_at[k]..point_at[k + 1]];
                let (f, n) = (first as usize, count as usize);
                live.refs[f..f + n].copy_from_slice(refs);
                live.points[f * ps..(f + n) * ps].copy_from_slice(cell_points);
                ranges[2].push((first as u64 * 4, count as u64 * 4));
                ranges[3].push((first as u64 * point_size, count as u64 * point_size));
            }
            let rec = CellRecord { first, count };
            live.cells[c] = rec;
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
        let computed: Vec<[S; 3]> = match (handed, workers.as_mut()) {
            (Some(h), Some(w)) => w
                .collect(h)
                .into_iter()
                .map(|v| grid::V3::<S>::from_dvec3(v).to_array())
                .collect(),
            _ => missing
                .iter()
                .filter(|m| m.0 < firsts.len())
                .map(point_of)
                .collect(),
        };
        live.workers = workers;
        // The new points of the placed cells (in `missing` order, by cell).
        for (&(k, i, _), p) in missing.iter().zip(&computed) {
            if k >= firsts.len() {
                break;
            }
            let at = (firsts[k] as usize + i) * ps;
            live.points[at..at + ps].copy_from_slice(bytemuck::bytes_of(p));
        }
        if out_of_room {
            live.scratch = points;
            return rebuild();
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
        for (buf, list) in ranges.iter_mut().enumerate() {
            for (at, len) in coalesce(list, live.copy_gap) {
                let (a, b) = (at as usize, (at + len) as usize);
                push(&mut bytes, buf, at, &mirrors[buf][a..b]);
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
        push(&mut bytes, 0, 0, bytemuck::bytes_of(&meta));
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

/// A reference point's input: the triangle, its box face (if any) and the
/// cell box (`grid::geom::reference_point`'s).
type PointInput = ([DVec3; 3], Option<Aabb>, Aabb);

/// Chunks handed to [`PointWorkers`]: how many went to workers (worker
/// `w` has the `w`-th), and the last one where it waits for the caller.
struct Handed {
    sent: usize,
    own: Vec<PointInput>,
}

/// Threads kept for reference points: a scoped thread's start and join
/// cost as much as hundreds of points, and a replay makes thousands of
/// updates; kept threads wait on a channel.
struct PointWorkers {
    jobs: Vec<Sender<Vec<PointInput>>>,
    done: Receiver<(usize, Vec<DVec3>)>,
    handles: Vec<std::thread::JoinHandle<()>>,
}

impl PointWorkers {
    fn new(n: usize) -> Self {
        let (done_tx, done) = channel();
        let mut jobs = Vec::with_capacity(n);
        let mut handles = Vec::with_capacity(n);
        for w in 0..n {
            let (tx, rx) = channel::<Vec<PointInput>>();
            let done_tx = done_tx.clone();
            // Named for profilers and debuggers.
            let spawned = std::thread::Builder::new()
                .name(format!("subcast-points-{w}"))
                .spawn(move || {
                    for job in rx {
                        let out = job
                            .iter()
                            .map(|(v, f, b)| reference_point(*v, f.as_ref(), b))
                            .collect();
                        if done_tx.send((w, out)).is_err() {
                            break;
                        }
                    }
                });
            handles.push(spawned.expect("a reference point worker thread"));
            jobs.push(tx);
        }
        Self {
            jobs,
            done,
            handles,
        }
    }

    /// The clipped centroids of `inputs`, in order, in at most `threads`
    /// chunks (see [`PointWorkers::send`]).
    #[cfg(test)]
    fn run(&mut self, inputs: Vec<PointInput>, threads: usize) -> Vec<DVec3> {
        let h = self.send(inputs, threads);
        self.collect(h)
    }

    /// Hands `inputs` to the workers in at most `threads` chunks, a chunk
    /// a worker; where there are more chunks than workers the last waits
    /// for the calling thread in [`PointWorkers::collect`]. The calling
    /// thread is free meanwhile.
    fn send(&mut self, inputs: Vec<PointInput>, threads: usize) -> Handed {
        let n = threads.clamp(1, self.jobs.len() + 1);
        let per = inputs.len().div_ceil(n).max(1);
        let mut chunks: Vec<Vec<PointInput>> = inputs.chunks(per).map(|c| c.to_vec()).collect();
        let own = if chunks.len() > self.jobs.len() {
            chunks.pop().unwrap_or_default()
        } else {
            Vec::new()
        };
        let sent = chunks.len();
        for (tx, c) in self.jobs.iter().zip(chunks) {
            tx.send(c).expect("a reference point worker");
        }
        Handed { sent, own }
    }

    /// The clipped centroids of what [`PointWorkers::send`] handed over,
    /// in order: the chunk kept for this thread computed now, the
    /// workers' waited for.
    fn collect(&mut self, h: Handed) -> Vec<DVec3> {
        let own: Vec<DVec3> = h
            .own
            .iter()
            .map(|(v, f, b)| reference_point(*v, f.as_ref(), b))
            .collect();
        let mut parts: Vec<Vec<DVec3>> = vec![Vec::new(); h.sent];
        for _ in 0..h.sent {
            let (w, out) = self.done.recv().expect("a reference point worker");
            parts[w] = out;
        }
        parts.into_iter().flatten().chain(own).collect()
    }
}

impl Drop for PointWorkers {
    fn drop(&mut self) {
        self.jobs.clear();
        for h in self.handles.drain(..) {
            let _ = h.join();
        }
    }
}

/// The fewest new reference points worth a kept worker thread: 4 096
/// beside a GPU, whose frame leaves the host's cores idle while an update
/// is prepared; 8 192 on a CPU device (lavapipe), whose frame runs on
/// those same cores. A chunk's hand-over costs some 60 points' work on an
/// idle machine, but waking a worker on a 16-core GPU host cost more: at
/// 512, a `menger:5` volume's ~1 100 points went to three threads and its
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
            workers: None,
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

    /// The kept workers give the clipped centroids in input order, as one
    /// thread computes them, for any split into chunks, and again after a
    /// run (they wait for the next).
    #[test]
    fn kept_point_workers_keep_the_order_of_one_thread() {
        let mut x = 0x1234_5678_u64;
        let mut next = || {
            x ^= x << 13;
            x ^= x >> 7;
            x ^= x << 17;
            (x % 1000) as f64 / 500.0 - 1.0
        };
        // Every third with a box face (flat along x) through the cell.
        let inputs: Vec<PointInput> = (0..301)
            .map(|i| {
                let v = [0, 1, 2].map(|_| DVec3::new(next(), next(), next()));
                let c = DVec3::new(next(), next(), next()) * 0.5;
                let face = (i % 3 == 0).then(|| {
                    let lo = DVec3::new(c.x, c.y - 0.5, c.z - 0.2);
                    Aabb::new(lo, DVec3::new(c.x, c.y + 0.1, c.z + 0.4))
                });
                (
                    v,
                    face,
                    Aabb::new(c - DVec3::splat(0.3), c + DVec3::splat(0.3)),
                )
            })
            .collect();
        let want: Vec<DVec3> = inputs
            .iter()
            .map(|(v, f, b)| reference_point(*v, f.as_ref(), b))
            .collect();
        let mut w = PointWorkers::new(3);
        for threads in [1, 2, 4, 9, 4] {
            assert_eq!(w.run(inputs.clone(), threads), want, "{threads} threads");
        }
        assert!(w.run(Vec::new(), 4).is_empty());
    }

    /// An update's bytes are the same whether its reference points go to
    /// the kept workers while the cells are placed (all of them, or all
    /// but a chunk the calling thread computes after placing) or stay on
    /// one thread.
    #[test]
    fn prepared_updates_do_not_depend_on_the_point_threads() {
        let scene = grid::generate::generate("menger:2").unwrap();
        let shape = grid::GridBuilder::new(&scene).shape().unwrap();
        let prepared = |ppt: usize, cores: usize| {
            let mut cg = classify::ClassifiedGrid::new(&scene, shape);
            let flat = FlatGrid::<f32>::new(&scene, &cg);
            let n = flat.ref_tris.len() as u32;
            let mut live = Live::new(&flat, (n + n / 2).max(4096), 1 << 16, 1 << 30, ppt);
            live.cores = cores;
            let mut out = Vec::new();
            for v in 1..scene.structure_count() as u32 {
                let ch = cg.add_volumes(&scene, v..v + 1, 1);
                let p = live.prepare::<f32>(&scene, &cg, &ch.cells, Instant::now());
                assert!(!p.rebuild);
                out.push((p.bytes, p.copies, p.stats.points_computed));
            }
            out
        };
        let one = prepared(usize::MAX, 1);
        assert!(one.iter().any(|u| u.2 > 1), "points were computed");
        // A point a thread on 2 cores: two chunks, one worker. On 64 cores
        // (15 workers) with a quarter of the largest update's points a
        // thread: up to 4 chunks, all to workers.
        assert!(one == prepared(1, 2));
        let most = one.iter().map(|u| u.2).max().unwrap();
        assert!(one == prepared(most.div_ceil(4), 64));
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

    /// Every update, in one block or a range a cell (once the block finds
    /// no room): the cells' ranges never overlap, hold the grid's
    /// references and their points, and the pool counts what they use.
    #[test]
    fn placed_cells_match_the_grid_in_blocks_and_cell_by_cell() {
        let scene = grid::generate::generate("menger:2").unwrap();
        let shape = grid::GridBuilder::new(&scene).shape().unwrap();
        let mut cg = classify::ClassifiedGrid::new(&scene, shape);
        let flat = FlatGrid::<f32>::new(&scene, &cg);
        let n = flat.ref_tris.len() as u32;
        // Little room: the pool's end runs out early and grows.
        let mut live = Live::new(&flat, n + 64, 1 << 16, 1 << 30, 256);
        let (mut blocks, mut cell_by_cell) = (0, 0);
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
                cell_by_cell += 1;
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
        assert!(blocks > 0 && cell_by_cell > 0, "{blocks} {cell_by_cell}");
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
