//! The scene a playback holds: the volumes merged into the classified
//! grid, what of it is on the device and in the CPU casters' grids, and a
//! machining job's merges as deltas (its `History`), so that jumping to
//! any program line undoes or redoes them. The viewer's scene, and
//! `render --goto`'s.

use crate::progress::Progress;
use anyhow::Result;
use cast_vulkan::Gpu;
use classify::{ClassifiedGrid, Delta};
use grid::flat::FlatGrid;
use grid::glam::DVec3;
use grid::{GridBuilder, GridShape, Precision, Resolution, Scene};
use rayon::slice::ParallelSliceMut;

/// The scene as the viewer holds it: the volumes `1..added` merged into
/// the classified grid, and what of it is on the device.
pub struct World {
    pub scene: Scene,
    pub shape: GridShape,
    pub cg: ClassifiedGrid,
    /// Volumes `1..added` are in `cg`.
    pub added: u32,
    /// Per precision: the device holds a live scene kept current.
    pub live: [bool; 2],
    /// Per precision: the live scene missed a change of many cells; it is
    /// uploaded again from the CPU grid before the next cast (a playback).
    pub reload: [bool; 2],
    /// Per precision: the device holds a static (out-of-core) upload of
    /// `cg` with this many volumes.
    pub fixed: [Option<u32>; 2],
    /// Per precision: the scene does not fit a live upload on this device
    /// (a buffer beyond its binding limit): static parts instead.
    pub no_live: [bool; 2],
    /// The CPU casters' flattened grids, each with the cells changed
    /// since it was brought up to date.
    pub cpu: [Option<CpuGrid>; 2],
    /// A machining job's playback: its merges kept as deltas (see
    /// [`History`]), so that a jump undoes or redoes them.
    pub history: Option<History>,
}

/// A CPU caster's grid: `flat` shows `cg` but for the cells `changed`.
/// A playback's device uploads come from it too (a jump that changes
/// many cells uploads it as it is instead of flattening the grid again).
pub struct CpuGrid {
    pub flat: cast_cpu::Flat,
    pub changed: Vec<u32>,
}

impl CpuGrid {
    /// Brings `flat` up to date by the cells changed.
    fn catch_up(&mut self, scene: &Scene, cg: &ClassifiedGrid) {
        if !self.changed.is_empty() {
            self.changed.par_sort_unstable();
            self.changed.dedup();
            self.flat.update(scene, cg, &self.changed);
            self.changed.clear();
        }
    }
}

/// The merges of a playback from the stock on, as [`Delta`]s of
/// [`DELTA_STEP`] volumes, each ending where the next begins: going to any
/// point of the chain undoes or redoes deltas (no classification, work by
/// the cells they change) and merges at most a step's volumes; the live
/// device scene is updated by the cells changed, not uploaded again.
pub struct History {
    pub deltas: Vec<Delta>,
    pub bytes: usize,
    /// Deltas applied: the grid is the stock, `deltas[..at]`, then `partial`.
    pub at: usize,
    /// Merges from `deltas[at - 1]`'s end to a point inside `deltas[at]`'s
    /// range, in order (a jump there, and playback on from it).
    pub partial: Vec<Delta>,
    /// Past [`DELTA_BYTES`] the chain stops: the grid at its end, and
    /// merges after it are not recorded (going back from there restores
    /// this copy).
    pub tail: Option<ClassifiedGrid>,
    /// The deltas' memory ([`DELTA_BYTES`]).
    pub cap: usize,
}

impl History {
    pub fn new() -> Self {
        History {
            deltas: Vec::new(),
            bytes: 0,
            at: 0,
            partial: Vec::new(),
            tail: None,
            cap: DELTA_BYTES,
        }
    }
}

impl History {
    /// The structures merged at the end of the first `k` deltas.
    pub fn boundary(&self, k: usize) -> u32 {
        if k == 0 {
            1
        } else {
            self.deltas[k - 1].end()
        }
    }

    /// Where the chain ends.
    pub fn end(&self) -> u32 {
        self.boundary(self.deltas.len())
    }
}

/// The most memory a playback's deltas take together.
pub const DELTA_BYTES: usize = 1 << 30;

/// Volumes a playback merges (and records) at a time: a jump merges at
/// most this many after undoing or redoing whole deltas.
pub const DELTA_STEP: u32 = 64;

/// How [`World::go_to`] got there.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Jump {
    /// Deltas undone (negative) or redone.
    pub deltas: i64,
    /// Volumes merged.
    pub merged: u32,
    /// The grid at the end of the recorded chain restored.
    pub restored: bool,
}

impl std::fmt::Display for Jump {
    fn fmt(&self, f: &mut std::fmt::Formatter) -> std::fmt::Result {
        let mut parts = Vec::new();
        if self.restored {
            parts.push("the recorded end restored".to_string());
        }
        match self.deltas {
            0 => {}
            d if d < 0 => parts.push(format!("{} deltas undone", -d)),
            d => parts.push(format!("{d} deltas redone")),
        }
        if self.merged > 0 || parts.is_empty() {
            parts.push(format!("{} volumes merged", self.merged));
        }
        write!(f, "{}", parts.join(", "))
    }
}

impl World {
    pub fn new(
        scene: Scene,
        res: Resolution,
        threads: usize,
        all: bool,
        recorded: bool,
    ) -> Result<Self> {
        let shape = GridBuilder::new(&scene).resolution(res).shape()?;
        let mut w = Self {
            cg: ClassifiedGrid::new(&scene, shape),
            scene,
            shape,
            added: 1,
            live: [false; 2],
            reload: [false; 2],
            fixed: [None; 2],
            no_live: [false; 2],
            cpu: [None, None],
            history: recorded.then(History::new),
        };
        if all {
            let n = w.scene.structure_count() as u32;
            let p = Progress::new("classifying volumes");
            if recorded {
                while w.added < n {
                    let b = (w.added + DELTA_STEP).min(n);
                    w.merge_forward(b, threads);
                    p.update(f64::from(w.added - 1) / f64::from(n - 1));
                }
            } else {
                w.cg.build_volumes(&w.scene, 1..n, threads, &|x| p.update(x));
                w.added = n;
            }
            p.finish();
        }
        Ok(w)
    }

    /// Shows the first `target` structures (the stock and `target - 1`
    /// volumes): a playback by its deltas (undone or redone) and at most
    /// [`DELTA_STEP`] volumes merged, else by merging from where it is (or
    /// from the stock, going back).
    pub fn go_to(&mut self, gpu: Option<&mut Gpu>, target: u32, threads: usize) -> Result<Jump> {
        let total = self.scene.structure_count() as u32;
        let target = target.clamp(1, total);
        let mut jump = Jump::default();
        let Some(h) = &mut self.history else {
            if target < self.added {
                self.cg = ClassifiedGrid::new(&self.scene, self.shape);
                self.added = 1;
                self.forget_uploads();
                let n = target - self.added;
                self.add(None, n, threads)?;
                jump.merged = n;
                return Ok(jump);
            }
            jump.merged = self.add(gpu, target - self.added, threads)?;
            return Ok(jump);
        };
        if target == self.added {
            return Ok(jump);
        }
        // The cells whose references changed: what the CPU grids and the
        // device take (a far jump changes the class of millions more,
        // cut away or given back, empty either way).
        let (mut cells, mut reach) = (Vec::new(), 0);
        let end = h.end();
        // Past the recorded chain: merge on there, or come back to its end.
        if self.added > end {
            if target >= self.added {
                let changes = self
                    .cg
                    .add_volumes(&self.scene, self.added..target, threads);
                jump.merged = target - self.added;
                self.added = target;
                self.update_device(gpu, &changes.cells, changes.cells.len())?;
                return Ok(jump);
            }
            self.cg = h
                .tail
                .clone()
                .expect("merges past the chain only with its end kept");
            self.added = end;
            h.at = h.deltas.len();
            h.partial.clear();
            jump.restored = true;
            self.forget_uploads();
        }
        let h = self.history.as_mut().expect("a playback");
        let within = h.at < h.deltas.len() && target < h.boundary(h.at + 1);
        if within && target >= self.added {
            // On inside the delta's range (playback after a jump): merged
            // on, the partial merges kept.
            let (changes, p) =
                self.cg
                    .add_volumes_recorded(&self.scene, self.added..target, threads);
            jump.merged = target - self.added;
            self.added = target;
            h.partial.push(p);
            self.update_device(gpu, &changes.cells, changes.cells.len())?;
            return Ok(jump);
        }
        let mut take = |ch: classify::Changes| {
            reach += ch.cells.len();
            cells.extend(ch.refs);
        };
        while let Some(p) = h.partial.pop() {
            take(self.cg.undo(&p));
            self.added = p.start();
        }
        // The last delta boundary at or before the target: the deltas
        // between undone or redone.
        let j = h.deltas.partition_point(|d| d.end() <= target);
        if j < h.at {
            take(self.cg.undo_chain(&h.deltas[j..h.at], threads));
        } else if j > h.at {
            take(self.cg.redo_chain(&h.deltas[h.at..j], threads));
        }
        jump.deltas = j as i64 - h.at as i64;
        h.at = j;
        self.added = h.boundary(h.at);
        if self.added < target {
            jump.merged = target - self.added;
            if h.at < h.deltas.len() {
                // Inside a delta's range: the rest merged as a partial.
                let (changes, p) =
                    self.cg
                        .add_volumes_recorded(&self.scene, self.added..target, threads);
                take(changes);
                h.partial.push(p);
                self.added = target;
            } else {
                while self.added < target {
                    let b = (self.added + DELTA_STEP).min(target);
                    let merged = self.merge_forward(b, threads);
                    reach += merged.len();
                    cells.extend(merged);
                }
            }
        }
        // A far jump changes millions of cells: sorted on every core.
        cells.par_sort_unstable();
        cells.dedup();
        self.update_device(gpu, &cells, reach)?;
        Ok(jump)
    }

    /// Merges the volumes from `added` to `b` at the end of the recorded
    /// chain (or past it): a new delta while the deltas' memory lasts, then
    /// the chain's end kept and the rest not recorded; the cells changed.
    pub fn merge_forward(&mut self, b: u32, threads: usize) -> Vec<u32> {
        let a = self.added;
        self.added = b;
        let Some(h) = self.history.as_mut().filter(|h| h.tail.is_none()) else {
            return self.cg.add_volumes(&self.scene, a..b, threads).cells;
        };
        let (changes, d) = self.cg.add_volumes_recorded(&self.scene, a..b, threads);
        h.bytes += d.bytes();
        h.deltas.push(d);
        h.at = h.deltas.len();
        if h.bytes > h.cap {
            h.tail = Some(self.cg.clone());
        }
        changes.cells
    }

    /// Starts over with the stock only (a replay).
    pub fn restart(&mut self) {
        self.cg = ClassifiedGrid::new(&self.scene, self.shape);
        self.added = 1;
        if let Some(h) = &mut self.history {
            *h = History {
                cap: h.cap,
                ..History::new()
            };
        }
        self.forget_uploads();
    }

    /// The device's scenes and the CPU casters' grids no longer show `cg`
    /// (it was replaced): made again on the next cast.
    pub fn forget_uploads(&mut self) {
        self.live = [false; 2];
        self.reload = [false; 2];
        self.fixed = [None; 2];
        self.cpu = [None, None];
    }

    /// Rewrites `cells` (those whose references changed, sorted, unique)
    /// of the live device scenes from `cg`; where the change reached a
    /// share of the grid's cells (`reach`: the cells whose class or
    /// references changed, at most) the scenes are uploaded again on the
    /// next cast instead (a rewrite of that many cells costs more).
    pub fn update_device(
        &mut self,
        gpu: Option<&mut Gpu>,
        cells: &[u32],
        reach: usize,
    ) -> Result<()> {
        // A CPU grid not cast for long (a device casts meanwhile) takes its
        // changes once they pass a quarter of the cells, rather than keep
        // them without end.
        let most = self.shape.cell_count() / 4;
        for g in self.cpu.iter_mut().flatten() {
            g.changed.extend_from_slice(cells);
            if g.changed.len() > most {
                g.catch_up(&self.scene, &self.cg);
            }
        }
        let Some(gpu) = gpu else {
            return Ok(());
        };
        // Past an eighth of the cells a new upload costs less than the
        // rewrite (2.6 s against 1 s for pocket6k on an H200, when the
        // upload flattened the grid again): a playback's reload (its CPU
        // grid's buffers, the triangles kept on the device), else the
        // grid flattened again.
        if reach.max(cells.len()) > self.shape.cell_count() / 8 {
            if self.history.is_some() {
                self.reload = self.live;
            } else {
                self.live = [false; 2];
            }
            self.fixed = [None; 2];
            return Ok(());
        }
        for p in [Precision::F32, Precision::F64] {
            let s = p.slot();
            if self.live[s] && !self.reload[s] {
                let r = match p {
                    Precision::F32 => gpu.update_live::<f32>(&self.scene, &self.cg, cells),
                    Precision::F64 => gpu.update_live::<f64>(&self.scene, &self.cg, cells),
                };
                match r {
                    Ok(_) => {}
                    // The scene outgrew one binding (the update's rebuild
                    // failed): out-of-core parts from now on.
                    Err(e @ cast_vulkan::VkError::TooLarge { .. }) => {
                        println!("note: {e}; {p} casts use out-of-core parts from now on");
                        self.live[s] = false;
                        self.no_live[s] = true;
                    }
                    Err(e) => return Err(e.into()),
                }
            }
        }
        Ok(())
    }

    /// Merges the next `n` volumes (at most the scene's), updating the
    /// live device scenes; returns how many were added. A playback goes
    /// there by its deltas where they reach.
    pub fn add(&mut self, gpu: Option<&mut Gpu>, n: u32, threads: usize) -> Result<u32> {
        let total = self.scene.structure_count() as u32;
        let end = (self.added + n).min(total);
        if end == self.added {
            return Ok(0);
        }
        let k = end - self.added;
        if self.history.is_some() {
            self.go_to(gpu, end, threads)?;
            return Ok(k);
        }
        let changes = self.cg.add_volumes(&self.scene, self.added..end, threads);
        self.added = end;
        self.update_device(gpu, &changes.cells, changes.cells.len())?;
        Ok(k)
    }

    /// Puts the scene on the device in `p`: live (incremental updates)
    /// unless a memory budget asks for out-of-core parts, or the scene is
    /// too large for one binding of the device (then out-of-core parts,
    /// uploaded again after each change).
    pub fn ensure_device(&mut self, gpu: &mut Gpu, p: Precision) -> Result<()> {
        let s = p.slot();
        if self.live[s] && self.reload[s] {
            self.cpu_flat(p);
            let g = self.cpu[s].as_mut().expect("made above");
            // As the pool lies, its moved cells' lists at its end: a
            // compaction first (Morton order again) cost a far jump 44–49
            // ms on 16 cores, and the frames after it were no faster.
            let r = match &g.flat {
                cast_cpu::Flat::F32(f) => gpu.reload_live_flat(f),
                cast_cpu::Flat::F64(f) => gpu.reload_live_flat(f),
            };
            self.reload[s] = false;
            match r {
                Ok(()) => return Ok(()),
                Err(e @ cast_vulkan::VkError::TooLarge { .. }) => {
                    println!("note: {e}; {p} casts use out-of-core parts from now on");
                    self.live[s] = false;
                    self.no_live[s] = true;
                }
                Err(e) => return Err(e.into()),
            }
        }
        if !self.live[s] && !self.no_live[s] && gpu.settings().memory_budget.is_none() {
            // A playback's upload comes from the CPU grid it keeps current
            // (after a jump across the job: its changed cells, not the
            // whole grid flattened again).
            let r = match (self.history.is_some(), p) {
                (true, _) => match self.cpu_flat(p) {
                    cast_cpu::Flat::F32(f) => gpu.upload_live_flat(f),
                    cast_cpu::Flat::F64(f) => gpu.upload_live_flat(f),
                },
                (false, Precision::F32) => gpu.upload_live::<f32>(&self.scene, &self.cg),
                (false, Precision::F64) => gpu.upload_live::<f64>(&self.scene, &self.cg),
            };
            match r {
                Ok(()) => {
                    self.live[s] = true;
                    self.fixed[s] = None;
                    return Ok(());
                }
                Err(e @ cast_vulkan::VkError::TooLarge { .. }) => {
                    println!(
                        "note: {e}; {p} casts use out-of-core parts, uploaded again after each change"
                    );
                    self.no_live[s] = true;
                }
                Err(e) => return Err(e.into()),
            }
        }
        if (gpu.settings().memory_budget.is_some() || self.no_live[s])
            && self.fixed[s] != Some(self.added)
        {
            match p {
                Precision::F32 => gpu.upload_scene(&FlatGrid::<f32>::new(&self.scene, &self.cg))?,
                Precision::F64 => gpu.upload_scene(&FlatGrid::<f64>::new(&self.scene, &self.cg))?,
            }
            self.fixed[s] = Some(self.added);
            self.live[s] = false;
        }
        Ok(())
    }

    /// The CPU casters' grid in `p`, brought up to date by the cells
    /// changed since ([`cast_cpu::Flat::update`]).
    pub fn cpu_flat(&mut self, p: Precision) -> &cast_cpu::Flat {
        let s = p.slot();
        match &mut self.cpu[s] {
            Some(g) => g.catch_up(&self.scene, &self.cg),
            None => {
                self.cpu[s] = Some(CpuGrid {
                    flat: cast_cpu::Flat::new(&self.scene, &self.cg, p),
                    changed: Vec::new(),
                })
            }
        }
        &self.cpu[s].as_ref().expect("just made").flat
    }

    /// The triangles of the last added volume (the tool just used).
    pub fn last_tool(&self) -> Vec<[DVec3; 3]> {
        if self.added < 2 {
            return Vec::new();
        }
        let s = &self.scene.structures()[self.added as usize - 1];
        (s.first_triangle..s.first_triangle + s.triangle_count)
            .map(|t| self.scene.triangle(t))
            .collect()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A playback's jumps, in a seeded random order and by single steps
    /// as playing does, land on exactly the grid of merging the volumes up
    /// to the target from the stock — through the chain of deltas, inside
    /// a delta's range (partial merges), and past the recorded chain (its
    /// memory spent: the end's copy restored going back).
    #[test]
    fn jumps_land_on_the_grid_merged_from_the_stock() {
        use grid::CellRefs;
        let scene = grid::generate::generate("random:300:7").unwrap();
        let n = scene.structure_count() as u32;
        let shape = GridBuilder::new(&scene).shape().unwrap();
        let camera = grid::Camera {
            width: 64,
            height: 48,
            ..grid::Camera::default()
        };
        let mut truth = std::collections::HashMap::new();
        let mut want = |t: u32| -> ClassifiedGrid {
            truth
                .entry(t)
                .or_insert_with(|| {
                    let mut g = ClassifiedGrid::new(&scene, shape);
                    g.add_volumes(&scene, 1..t, 2);
                    g
                })
                .clone()
        };
        for cap in [DELTA_BYTES, 200_000] {
            let mut w = World::new(scene.clone(), Resolution::Auto, 2, true, true).unwrap();
            w.history.as_mut().unwrap().cap = cap;
            w.restart();
            let mut rng = 0x2545_f491_4f6c_dd1du64;
            let mut targets: Vec<u32> = vec![n, 1, 150, 149, 151, 152, 200, 20];
            for _ in 0..12 {
                rng ^= rng << 13;
                rng ^= rng >> 7;
                rng ^= rng << 17;
                targets.push(1 + (rng % u64::from(n)) as u32);
            }
            for &t in &targets {
                let jump = w.go_to(None, t, 2).unwrap();
                assert_eq!(w.added, t, "cap {cap}: {jump}");
                let g = want(t);
                assert_eq!(w.cg.classes(), g.classes(), "cap {cap}, at {t}: {jump}");
                for c in 0..shape.cell_count() {
                    assert_eq!(w.cg.cell_refs(c), g.cell_refs(c), "cap {cap}, at {t}");
                }
                // The CPU casters' grid, brought up to date by the cells
                // the jump changed, casts as one flattened anew.
                let cast = |f: &cast_cpu::Flat| {
                    cast_cpu::cast("cpu-single", &scene, Some(f), Precision::F32, &camera, 2)
                        .unwrap()
                };
                let fresh = cast(&cast_cpu::Flat::new(&scene, &g, Precision::F32));
                assert!(fresh.hit_count() > 1000, "{}", fresh.hit_count());
                assert!(
                    cast(w.cpu_flat(Precision::F32)) == fresh,
                    "cap {cap}, at {t}"
                );
            }
            // Played on by single volumes from a point inside a delta.
            w.go_to(None, 70, 2).unwrap();
            for t in 71..80 {
                w.add(None, 1, 2).unwrap();
                assert_eq!(w.added, t);
            }
            assert_eq!(w.cg.classes(), want(79).classes(), "cap {cap}: played on");
            // A CPU grid left uncast takes its changes once they pass a
            // quarter of the cells, not keeping them without end.
            w.cpu_flat(Precision::F32);
            let some = vec![0u32; shape.cell_count() / 8];
            w.update_device(None, &some, some.len()).unwrap();
            assert_eq!(w.cpu[0].as_ref().unwrap().changed.len(), some.len());
            w.update_device(None, &some, some.len()).unwrap();
            w.update_device(None, &some, some.len()).unwrap();
            assert!(w.cpu[0].as_ref().unwrap().changed.is_empty(), "cap {cap}");
            let h = w.history.as_ref().unwrap();
            assert_eq!(h.tail.is_some(), cap < DELTA_BYTES, "cap {cap}");
        }
    }
}
