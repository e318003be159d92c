//! Machining jobs from G-code: a program and a tool table become the
//! subtraction volumes of a scene, each mapped back to its program line
//! and tool.
//!
//! # Brief overview
//! - [`words`] — a line split into words and comments (any case and
//!   spacing, `( )` and `;` comments, `%`, `N`, block delete).
//! - [`program`] — the interpreter: modal state across lines (`G0`–`G3`,
//!   planes, units, distance modes, work offsets with `G10`, `G92`, tool
//!   length `G43`/`G49`, `G28`, drilling cycles `G73`/`G81`–`G89`, `T` +
//!   `M6`) into the tool tip's straight moves in mm, arcs split into chords
//!   within the tolerance. Unsupported constructs (cutter compensation,
//!   parameters, subroutines, extra axes) are errors naming the line and
//!   the word; what cannot change the cut is a warning.
//! - [`tools`] — tool tables (this crate's TOML, LinuxCNC's `.tbl`): flat,
//!   ball, bull nose and V-bit tools.
//! - [`sweep`] — a tool as a convex polyhedron and the exact volume it
//!   sweeps along a straight move, as a closed mesh; a flat end mill's
//!   arc at one height as one prism over its chords' union.
//! - [`Job`] — the moves swept into volumes: moves above or beside the
//!   stock and zero-length moves skipped, collinear runs merged, a flat
//!   end mill's level arcs one volume each, or ([`Merge::Layers`]) each
//!   run of its moves at one height one volume.
//! - [`envelope`] — the job's height map from the tools' analytic profiles
//!   along the moves, independent of the sweeps: what top views are
//!   checked against.
//!
//! The conventions (tool tip, coordinates, rapids) are in
//! `docs/CONVENTIONS.md`, "Machining jobs".
//!
//! # Why our own reader
//! The Rust G-code crates read words (`gcode`, `g-code`), none the modal
//! semantics this needs (arcs in three planes, offsets, cycles), and their
//! errors carry no line for what they skip; the word level is the small
//! part (`words.rs`).
//!
//! # Must not know
//! Grids, classification, casting, Vulkan, the command line. Depends on
//! `grid` for meshes and boxes, `toml`/`serde` for the tool table, `rayon`
//! for sweeping the moves in parallel, `i_triangle` for the union of a
//! level arc's chords and its triangulation (robust on an integer core;
//! writing polygon booleans of our own was not worth their corner cases).

pub mod envelope;
pub mod error;
pub mod program;
pub mod sweep;
pub mod tools;
pub mod words;

pub use envelope::Envelope;
pub use error::JobError;
pub use program::{Move, MoveKind, Program};
pub use sweep::ToolSolid;
pub use tools::{Shape, Tool, ToolTable};

use grid::glam::DVec3;
use grid::{Aabb, Mesh};
use std::collections::BTreeMap;

/// The most triangles one tool's tessellation may have (a tolerance far
/// below the tool's size asks for billions).
pub const MAX_TOOL_TRIANGLES: usize = 2_000_000;
/// The most triangles a job's sweeps may have in all: 40 million, about
/// 10 GB to classify and flatten.
pub const MAX_JOB_TRIANGLES: usize = 40_000_000;

/// How far a job's volumes merge consecutive moves. Either way the
/// volumes' union is the same solid (to the union's rounding, below 1e-6
/// mm); what differs is what one volume stands for.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default)]
pub enum Merge {
    /// A volume is at most one program line's moves, but for runs of
    /// collinear moves: what playback steps through line by line.
    #[default]
    Lines,
    /// Also every run of consecutive moves a flat end mill makes at one
    /// height (one tool, one operation, rapids apart from cuts) is one
    /// prism over their sweeps' union: a pocket's layer one volume, its
    /// coplanar floors one floor. For the finished part, where no line
    /// between a run's first and last is shown.
    Layers,
}

/// One subtraction volume of a job: the sweep of one move, or of a run of
/// moves merged (collinear, or at one height: [`Merge`]).
#[derive(Clone, Debug)]
pub struct Volume {
    /// The swept volume.
    pub mesh: Mesh,
    /// The program lines of its first and last move (1-based).
    pub lines: (usize, usize),
    /// The moves it sweeps (indices into [`Program::moves`]).
    pub moves: (usize, usize),
    /// The tool.
    pub tool: u32,
    /// How the tool moved.
    pub kind: MoveKind,
    /// The operation (index into [`Program::operations`]).
    pub operation: Option<usize>,
}

/// A program swept into volumes.
#[derive(Clone, Debug)]
pub struct Job {
    /// The program read.
    pub program: Program,
    /// The stock's box, mm (given, or the toolpath's below Z 0).
    pub stock: Aabb,
    /// The volumes in program order.
    pub volumes: Vec<Volume>,
    /// Moves not swept: zero length.
    pub skipped_zero: usize,
    /// Moves not swept: clear of the stock (above it or beside it).
    pub skipped_clear: usize,
    /// Moves merged into the one before: collinear, same tool, kind and
    /// operation; or the next chord of an arc a flat end mill cuts at one
    /// height (the arc one volume: [`ToolSolid::level_sweep`]); by
    /// [`Merge::Layers`], the next move of a flat end mill at one height.
    pub merged: usize,
}

impl Job {
    /// Reads and sweeps a program. `stock`: the stock's box in mm, or
    /// `None` for the box of the toolpath below Z 0 grown in X and Y by
    /// the widest tool's diameter. `tolerance`: the chord error of arcs
    /// and of the tools' round parts, mm.
    pub fn new(
        source_name: &str,
        text: &str,
        tools: &ToolTable,
        tolerance: f64,
        stock: Option<Aabb>,
    ) -> Result<Job, JobError> {
        let program = program::read(source_name, text, tools, tolerance)?;
        Job::from_program(program, tools, tolerance, stock, Merge::Lines)
    }

    /// Sweeps a program already read ([`program::read`] with the same
    /// tools and tolerance): [`Job::new`] without the reading, its volumes
    /// merged as `merge` says.
    pub fn from_program(
        program: Program,
        tools: &ToolTable,
        tolerance: f64,
        stock: Option<Aabb>,
        merge: Merge,
    ) -> Result<Job, JobError> {
        let source_name = program.name.clone();
        let source_name = source_name.as_str();
        let mut solids: BTreeMap<u32, ToolSolid> = BTreeMap::new();
        for m in &program.moves {
            if solids.contains_key(&m.tool) {
                continue;
            }
            let tool = tools.get(m.tool).ok_or(JobError::NoTool {
                source_name: source_name.to_string(),
                line: m.line,
                tool: Some(m.tool),
            })?;
            let estimate = ToolSolid::triangle_estimate(tool, tolerance);
            if estimate > MAX_TOOL_TRIANGLES as f64 {
                return Err(JobError::Sweep(format!(
                    "{source_name}: line {}: tool {} ({} mm) at a tolerance of {tolerance} mm would be about {estimate:.0} triangles, more than {MAX_TOOL_TRIANGLES}: a coarser tolerance",
                    m.line, m.tool, tool.diameter
                )));
            }
            solids.insert(m.tool, ToolSolid::new(tool, tolerance));
        }
        let stock = match stock {
            Some(b) => b,
            None => default_stock(&program, &solids).ok_or_else(|| {
                JobError::Sweep(format!(
                    "{source_name}: no move goes below Z 0, so there is no default stock: give the stock's box"
                ))
            })?,
        };
        let mut job = Job {
            program,
            stock,
            volumes: Vec::new(),
            skipped_zero: 0,
            skipped_clear: 0,
            merged: 0,
        };
        // Runs of moves to sweep: the moves first..=last, from, to, and
        // whether they are an arc's chords at one height swept together
        // (else one straight sweep from `from` to `to`).
        struct Run {
            first: usize,
            last: usize,
            from: DVec3,
            to: DVec3,
            level: bool,
        }
        let mut runs: Vec<Run> = Vec::new();
        let mut triangles = 0usize;
        // Zero-length moves just before this one: skipped, they leave a
        // run unbroken.
        let mut zeros = 0;
        for (i, m) in job.program.moves.iter().enumerate() {
            if m.from == m.to {
                job.skipped_zero += 1;
                zeros += 1;
                continue;
            }
            let after = i - zeros;
            zeros = 0;
            let s = &solids[&m.tool];
            let lo = m.from.min(m.to) - DVec3::new(s.radius, s.radius, 0.0);
            let hi = m.from.max(m.to) + DVec3::new(s.radius, s.radius, s.length);
            let clear = (0..3).any(|a| hi[a] <= stock.min[a] || lo[a] >= stock.max[a]);
            if clear {
                job.skipped_clear += 1;
                continue;
            }
            if let Some(last) = runs.last_mut() {
                let prev = &job.program.moves[last.last];
                // The next move of the run's tool and operation, from
                // where the run ended (zero-length moves between).
                let chained = last.last + 1 == after
                    && prev.tool == m.tool
                    && prev.operation == m.operation
                    && m.from == last.to;
                let follows = chained && prev.kind == m.kind;
                if follows && !last.level && collinear(last.from, last.to, m.to) {
                    last.last = i;
                    last.to = m.to;
                    job.merged += 1;
                    continue;
                }
                // A flat end mill on at one height: one prism over the
                // moves' union. By lines, the next chord of the same arc;
                // by layers, any next move of the run, cut or rapid as
                // the run is.
                let level = chained && last.from.z == m.to.z && m.from.z == m.to.z && s.is_flat();
                let joins = match merge {
                    Merge::Lines => {
                        follows
                            && m.kind == MoveKind::Arc
                            && job.program.moves[last.first].line == m.line
                            && (last.level || last.first == last.last)
                    }
                    Merge::Layers => (prev.kind == MoveKind::Rapid) == (m.kind == MoveKind::Rapid),
                };
                if level && joins {
                    last.last = i;
                    last.to = m.to;
                    last.level = true;
                    job.merged += 1;
                    // The union's outline gains a few corners a chord.
                    triangles += 8;
                    continue;
                }
            }
            runs.push(Run {
                first: i,
                last: i,
                from: m.from,
                to: m.to,
                level: false,
            });
            // A sweep has about as many faces as its tool, and twice at most.
            triangles += 2 * s.triangles.len();
            if triangles > MAX_JOB_TRIANGLES {
                return Err(JobError::Sweep(format!(
                    "{source_name}: line {}: the moves up to here would be more than {MAX_JOB_TRIANGLES} triangles (about 10 GB to build) at a tolerance of {tolerance} mm: a coarser tolerance, or the program in parts",
                    m.line
                )));
            }
        }
        // Each run sweeps alone: on every core, collected in program order.
        use rayon::prelude::*;
        let moves = &job.program.moves;
        job.volumes = runs
            .par_iter()
            .flat_map_iter(|r| {
                let a = &moves[r.first];
                let solid = &solids[&a.tool];
                let volume = |first: usize, last: usize, mesh: Mesh| Volume {
                    mesh,
                    lines: (moves[first].line, moves[last].line),
                    moves: (first, last),
                    tool: a.tool,
                    kind: a.kind,
                    operation: a.operation,
                };
                if !r.level {
                    return vec![volume(r.first, r.last, solid.sweep(r.from, r.to))];
                }
                let path: Vec<DVec3> = std::iter::once(a.from)
                    .chain(moves[r.first..=r.last].iter().map(|m| m.to))
                    .collect();
                match solid.level_sweep(&path) {
                    Some(mesh) => vec![volume(r.first, r.last, mesh)],
                    // No union to be had (a degenerate outline): the chords
                    // one by one.
                    None => (r.first..=r.last)
                        .filter(|&k| moves[k].from != moves[k].to)
                        .map(|k| volume(k, k, solid.sweep(moves[k].from, moves[k].to)))
                        .collect(),
                }
            })
            .collect();
        Ok(job)
    }

    /// Triangles of all volumes.
    pub fn triangle_count(&self) -> usize {
        self.volumes.iter().map(|v| v.mesh.triangles.len()).sum()
    }
}

/// Whether `c` continues the segment a→b in its direction, within 1e-9 mm
/// of its line (merging then sweeps the same volume to within that).
fn collinear(a: DVec3, b: DVec3, c: DVec3) -> bool {
    let (d1, d2) = (b - a, c - b);
    if d1.dot(d2) <= 0.0 {
        return false;
    }
    let dir = (c - a).normalize();
    let off = (b - a) - dir * (b - a).dot(dir);
    off.length() <= 1e-9
}

fn default_stock(program: &Program, solids: &BTreeMap<u32, ToolSolid>) -> Option<Aabb> {
    let mut b = Aabb::EMPTY;
    let mut widest: f64 = 0.0;
    for m in &program.moves {
        for p in [m.from, m.to] {
            if p.z < 0.0 {
                b = b.grow(p);
                widest = widest.max(solids[&m.tool].radius * 2.0);
            }
        }
    }
    if b.is_empty() {
        return None;
    }
    Some(Aabb {
        min: DVec3::new(b.min.x - widest, b.min.y - widest, b.min.z),
        max: DVec3::new(b.max.x + widest, b.max.y + widest, 0.0),
    })
}
