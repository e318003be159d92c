//! The cells' reference lists, in one of two forms: a list a cell, which
//! merges, undos and redos change in place, or every cell's list packed
//! one after another, which a full build makes without a list a cell to
//! allocate, grow and free (24 bytes a cell and millions of allocations:
//! most of a `menger:5` merge's time went to their memory). A packed grid
//! becomes lists on its first change ([`Refs::lists`]).

use crate::Class;
use rayon::prelude::*;

/// Cells a packing or unpacking task takes at least.
const CELLS_PER_TASK: usize = 1 << 16;

/// The references of every cell.
#[derive(Clone, Debug)]
pub(crate) enum Refs {
    /// A list a cell.
    Lists(Vec<Vec<u32>>),
    /// Cell `c`'s references are `refs[first[c]..first[c + 1]]`.
    Packed { first: Vec<usize>, refs: Vec<u32> },
}

/// Surface pairs (cell, triangle) of one merge step, sorted by cell: a
/// volume's, in the order its merge appends them.
pub(crate) type Pairs = Vec<(u32, u32)>;

impl Refs {
    /// Cell `c`'s references.
    #[inline]
    pub(crate) fn cell(&self, c: usize) -> &[u32] {
        match self {
            Refs::Lists(l) => &l[c],
            Refs::Packed { first, refs } => &refs[first[c]..first[c + 1]],
        }
    }

    /// The number of cells.
    pub(crate) fn len(&self) -> usize {
        match self {
            Refs::Lists(l) => l.len(),
            Refs::Packed { first, .. } => first.len() - 1,
        }
    }

    /// Host bytes.
    pub(crate) fn bytes(&self) -> usize {
        match self {
            Refs::Lists(l) => {
                l.len() * std::mem::size_of::<Vec<u32>>()
                    + l.iter().map(|r| r.capacity() * 4).sum::<usize>()
            }
            Refs::Packed { first, refs } => first.len() * 8 + refs.len() * 4,
        }
    }

    /// Every cell's references, as lists (tests compare the two forms).
    #[cfg(test)]
    pub(crate) fn to_lists(&self) -> Vec<Vec<u32>> {
        (0..self.len()).map(|c| self.cell(c).to_vec()).collect()
    }

    /// The lists a cell, unpacked first where packed (on every core).
    pub(crate) fn lists(&mut self) -> &mut Vec<Vec<u32>> {
        if let Refs::Packed { .. } = self {
            let n = self.len();
            let lists: Vec<Vec<u32>> = (0..n)
                .into_par_iter()
                .with_min_len(CELLS_PER_TASK)
                .map(|c| self.cell(c).to_vec())
                .collect();
            *self = Refs::Lists(lists);
        }
        match self {
            Refs::Lists(l) => l,
            Refs::Packed { .. } => unreachable!("unpacked above"),
        }
    }

    /// Packs `n` cells: each cell not outside in `classes` keeps its
    /// references in `old` (if any) and then those of `steps`, in order;
    /// an outside cell keeps none. The result equals appending every
    /// step's pairs to the lists of the cells not outside, one step after
    /// another, where a cell once outside stays outside (Table 1). Returns
    /// the references and their count. Tasks of cell ranges on every core,
    /// each with its own range of the references.
    pub(crate) fn pack(old: Option<&Refs>, steps: &[Pairs], classes: &[Class]) -> (Refs, usize) {
        let n = classes.len();
        let tasks = n.div_ceil(CELLS_PER_TASK).max(1);
        let range = |k: usize| (k * CELLS_PER_TASK).min(n)..((k + 1) * CELLS_PER_TASK).min(n);
        // Each step's runs of pairs by task, found by one pass over the
        // step (searching every step from every task waited on memory for
        // seconds): (task, step, first pair, end), by task then step.
        let mut runs: Vec<[u32; 4]> = steps
            .par_iter()
            .enumerate()
            .flat_map_iter(|(s, p)| {
                let mut out = Vec::new();
                let mut a = 0;
                while a < p.len() {
                    let task = p[a].0 as usize / CELLS_PER_TASK;
                    let end = ((task + 1) * CELLS_PER_TASK) as u64;
                    // Linear: the pairs are read in order (a search's
                    // probes would each miss the cache).
                    let mut b = a + 1;
                    while b < p.len() && u64::from(p[b].0) < end {
                        b += 1;
                    }
                    out.push([task as u32, s as u32, a as u32, b as u32]);
                    a = b;
                }
                out
            })
            .collect();
        runs.par_sort_unstable();
        let runs_of = |k: usize| {
            let a = runs.partition_point(|r| (r[0] as usize) < k);
            &runs[a..a + runs[a..].partition_point(|r| r[0] as usize == k)]
        };
        let pairs_of = |r: &[u32; 4]| &steps[r[1] as usize][r[2] as usize..r[3] as usize];
        let kept = |c: usize| classes[c] != Class::Outside;
        // Counts a cell, per task.
        let counts: Vec<Vec<u32>> = (0..tasks)
            .into_par_iter()
            .map(|k| {
                let r = range(k);
                let mut count: Vec<u32> = r
                    .clone()
                    .map(|c| match old {
                        Some(o) if kept(c) => o.cell(c).len() as u32,
                        _ => 0,
                    })
                    .collect();
                for run in runs_of(k) {
                    for &(c, _) in pairs_of(run) {
                        if kept(c as usize) {
                            count[c as usize - r.start] += 1;
                        }
                    }
                }
                count
            })
            .collect();
        // Running sums by task: each task's total first, then each task's
        // cells on its worker.
        let mut bases: Vec<usize> = counts
            .par_iter()
            .map(|c| c.iter().map(|&n| n as usize).sum())
            .collect();
        let mut total = 0usize;
        for b in &mut bases {
            (*b, total) = (total, total + *b);
        }
        let mut first = vec![0usize; n + 1];
        first[..n]
            .par_chunks_mut(CELLS_PER_TASK)
            .zip(&counts)
            .zip(&bases)
            .for_each(|((out, count), &base)| {
                let mut at = base;
                for (f, &c) in out.iter_mut().zip(count) {
                    *f = at;
                    at += c as usize;
                }
            });
        first[n] = total;
        drop(counts);
        // Each task fills its cells' contiguous range of the references.
        let mut refs = vec![0u32; total];
        let mut slices: Vec<(usize, &mut [u32])> = Vec::with_capacity(tasks);
        let mut rest: &mut [u32] = &mut refs;
        for k in 0..tasks {
            let r = range(k);
            let len = first[r.end] - first[r.start];
            let (mine, tail) = rest.split_at_mut(len);
            slices.push((k, mine));
            rest = tail;
        }
        slices.into_par_iter().for_each(|(k, out)| {
            let r = range(k);
            let base = first[r.start];
            // Where each cell's next reference goes, within `out`.
            let mut next: Vec<usize> = r.clone().map(|c| first[c] - base).collect();
            if let Some(o) = old {
                for c in r.clone().filter(|&c| kept(c)) {
                    let from = o.cell(c);
                    let at = next[c - r.start];
                    out[at..at + from.len()].copy_from_slice(from);
                    next[c - r.start] += from.len();
                }
            }
            for run in runs_of(k) {
                for &(c, t) in pairs_of(run) {
                    if kept(c as usize) {
                        let at = &mut next[c as usize - r.start];
                        out[*at] = t;
                        *at += 1;
                    }
                }
            }
        });
        (Refs::Packed { first, refs }, total)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use grid::rng::SplitMix64;

    /// Each cell's list as the definition says: none where outside, else
    /// its old list and then every step's pairs there, in order.
    fn by_definition(old: Option<&Refs>, steps: &[Pairs], classes: &[Class]) -> Vec<Vec<u32>> {
        let mut l: Vec<Vec<u32>> = (0..classes.len())
            .map(|c| old.map_or(Vec::new(), |o| o.cell(c).to_vec()))
            .collect();
        for &(c, t) in steps.iter().flatten() {
            l[c as usize].push(t);
        }
        for (c, list) in l.iter_mut().enumerate() {
            if classes[c] == Class::Outside {
                list.clear();
            }
        }
        l
    }

    /// Seeded grids across several tasks' ranges of cells (a task's end
    /// falling inside runs of pairs), with and without old references:
    /// packing gives the definition's lists, the count, and unpacking
    /// the same lists again.
    #[test]
    fn packing_keeps_every_cells_references_in_order() {
        for seed in 0..4u64 {
            let mut r = SplitMix64::new(seed);
            let n = 2 * CELLS_PER_TASK + 1 + seed as usize * 1000;
            let classes: Vec<Class> = (0..n)
                .map(|_| match r.below(4) {
                    0 => Class::Outside,
                    1 => Class::Inside,
                    _ => Class::Surface,
                })
                .collect();
            let steps: Vec<Pairs> = (0..5)
                .map(|s| {
                    let mut p: Pairs = (0..r.below(40_000) as u32)
                        .map(|k| (r.below(n as u64) as u32, s * 100_000 + k))
                        .collect();
                    // Sorted by cell, a cell's pairs in their order.
                    p.sort_by_key(|x| x.0);
                    p
                })
                .collect();
            let old = (seed % 2 == 1).then(|| Refs::pack(None, &steps[..1], &classes).0);
            let rest = if old.is_some() {
                &steps[1..]
            } else {
                &steps[..]
            };
            let want = by_definition(old.as_ref(), rest, &classes);
            let (mut packed, count) = Refs::pack(old.as_ref(), rest, &classes);
            assert_eq!(
                count,
                want.iter().map(Vec::len).sum::<usize>(),
                "seed {seed}"
            );
            assert_eq!(packed.to_lists(), want, "seed {seed}");
            assert_eq!(packed.len(), n);
            assert_eq!(*packed.lists(), want, "seed {seed}: unpacked");
            assert!(matches!(packed, Refs::Lists(_)));
        }
    }
}
