//! `--gcode JOB --tools TABLE` (or a scene file's `[job]`): a machining
//! job as the scene — the stock (`--stock-box`, `--stock FILE`, the scene
//! file's, or the toolpath's box below Z 0) minus the volumes the tools
//! sweep (`gcode_job`), with a camera that frames the stock (Z up) unless
//! the scene file or the camera options say otherwise.

use crate::args::Args;
use crate::render::ms;
use anyhow::{bail, Context, Result};
use gcode_job::{Job, Merge, MoveKind, ToolTable};
use grid::glam::DVec3;
use grid::JobSpec;
use grid::{io, Aabb, Camera, Mesh, Scene};
use std::path::Path;
use std::time::Instant;

/// What `--json` reports of a job.
pub struct JobInfo {
    /// Straight moves read (arcs as their chords).
    pub moves: usize,
    /// Reading the program into moves, ms.
    pub gcode_ms: f64,
    /// Sweeping the moves and adding the volumes to the scene (which
    /// validates each), ms.
    pub sweep_ms: f64,
    /// Program lines read.
    pub lines: usize,
    /// Moves skipped: zero length, or clear of the stock.
    pub skipped: usize,
    /// Moves merged into the move before.
    pub merged: usize,
    /// What made each volume swept, in structure order.
    pub cuts: Vec<Cut>,
    /// The structure id of the first volume swept (the stock is 0; a
    /// scene file's own volumes come before the job's).
    pub first_structure: u32,
    /// The program's text, a string a line (line `n` is `source[n - 1]`).
    pub source: Vec<String>,
    /// The job, its volumes handed to the scene (the program's moves and
    /// the stock's box remain: `heightmap --truth`'s envelope).
    pub job: Job,
    /// The tool table it was swept with.
    pub tools: ToolTable,
    /// The sweep's tolerance, mm.
    pub tolerance: f64,
}

/// Parses `x0,y0,z0,x1,y1,z1`.
fn stock_box(s: &str) -> Result<Aabb> {
    let v: Vec<f64> = s
        .split(',')
        .map(|x| x.trim().parse::<f64>())
        .collect::<Result<_, _>>()
        .with_context(|| format!("--stock-box {s}: six numbers x0,y0,z0,x1,y1,z1 (mm)"))?;
    if v.len() != 6 || v.iter().any(|x| !x.is_finite()) {
        bail!("--stock-box {s}: six finite numbers x0,y0,z0,x1,y1,z1 (mm)");
    }
    let (a, b) = (DVec3::new(v[0], v[1], v[2]), DVec3::new(v[3], v[4], v[5]));
    let bx = Aabb::new(a.min(b), a.max(b));
    if bx.extent().min_element() <= 0.0 {
        bail!("--stock-box {s}: the box is flat");
    }
    Ok(bx)
}

/// How a command's job merges its moves: `--merge`, else by layers for
/// the finished part, by lines where a frame shows part of the program
/// (`--goto`, `--animate*`) or names lines (`--pick`, `--color-by line`);
/// layers asked with those are refused.
pub fn merge_for(a: &Args) -> Result<Merge> {
    let by_line = ["goto", "animate", "animate-volumes", "animate-from", "pick"]
        .into_iter()
        .find(|f| a.has(f))
        .map(|f| format!("--{f}"))
        .or_else(|| (a.get("color-by") == Some("line")).then(|| "--color-by line".into()));
    match (a.get("merge"), by_line) {
        (None, None) => Ok(Merge::Layers),
        (None | Some("lines"), _) => Ok(Merge::Lines),
        (Some("layers"), None) => Ok(Merge::Layers),
        (Some("layers"), Some(f)) => bail!(
            "--merge layers makes a flat end mill's run at one height one volume, but {f} needs a volume a program line: --merge lines"
        ),
        (Some(m), _) => bail!("--merge {m}: layers or lines"),
    }
}

/// The scene of `--gcode`, or `None` without it.
pub fn load(a: &Args, merge: Merge) -> Result<Option<(Scene, JobInfo)>> {
    let Some(gcode) = a.get("gcode") else {
        for flag in ["tools", "stock-box", "tolerance", "tbl-units"] {
            if a.get(flag).is_some() {
                bail!("--{flag} needs --gcode");
            }
        }
        return Ok(None);
    };
    if !a.positional.is_empty() || !a.all("subtract").is_empty() {
        bail!("--gcode makes the scene: give no SCENE and no --subtract");
    }
    let tools = a
        .get("tools")
        .context("--gcode needs --tools TABLE (.toml or LinuxCNC .tbl)")?;
    let spec = JobSpec {
        gcode: gcode.into(),
        tools: tools.into(),
        tolerance: a.parse_opt("tolerance")?,
        tbl_units: a.get("tbl-units").map(str::to_string),
    };
    let stock = match (a.get("stock"), a.get("stock-box")) {
        (Some(_), Some(_)) => bail!("give --stock FILE or --stock-box, not both"),
        (Some(f), None) => Some(io::load_mesh(Path::new(f))?),
        (None, Some(b)) => {
            let b = stock_box(b)?;
            Some(Mesh::cuboid(b.min, b.max))
        }
        (None, None) => None,
    };
    let name = Path::new(gcode)
        .file_stem()
        .map_or("job".into(), |s| s.to_string_lossy().into_owned());
    let (scene, info) = sweep_into(&spec, Start::Stock(name, stock), merge)?;
    Ok(Some((scene, info)))
}

/// What made one volume of a job.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Cut {
    /// The program lines of its first and last move (1-based).
    pub lines: (usize, usize),
    /// Its first and last move (indices into the program's `moves`).
    pub moves: (usize, usize),
    /// The tool.
    pub tool: u32,
    /// How the tool moved.
    pub kind: MoveKind,
    /// Its operation (index into the program's `operations`).
    pub operation: Option<usize>,
}

impl JobInfo {
    /// What made structure `s`, where it is one of the job's volumes.
    pub fn cut_of(&self, s: u32) -> Option<&Cut> {
        let k = s.checked_sub(self.first_structure)?;
        self.cuts.get(k as usize)
    }

    /// How many structures a scene shows after program line `line`: the
    /// stock, a scene file's own volumes, and the job's volumes whose last
    /// line is at most `line` (volumes are in program order).
    pub fn structures_after(&self, line: usize) -> u32 {
        let done = self.cuts.partition_point(|c| c.lines.1 <= line);
        self.first_structure + done as u32
    }

    /// [`JobInfo::structures_after`] for the program's first `done` moves:
    /// the job's volumes whose last move is among them.
    pub fn structures_after_moves(&self, done: usize) -> u32 {
        self.first_structure + self.cuts.partition_point(|c| c.moves.1 < done) as u32
    }

    /// The moves done after program line `line` (moves are in line order).
    pub fn moves_after(&self, line: usize) -> usize {
        self.job.program.moves.partition_point(|m| m.line <= line)
    }

    /// Each volume's last program line, in structure order.
    pub fn lines_of(&self) -> Vec<usize> {
        self.cuts.iter().map(|c| c.lines.1).collect()
    }
}

/// Where a job's volumes go.
pub enum Start {
    /// A new scene of this name, with this stock (or the toolpath's box).
    Stock(String, Option<Mesh>),
    /// A scene file's scene: its stock and volumes stay, the job's follow.
    Scene(Box<Scene>),
}

/// Reads and sweeps the job of `spec` into a scene, its moves merged as
/// `merge` says.
pub fn sweep_into(spec: &JobSpec, start: Start, merge: Merge) -> Result<(Scene, JobInfo)> {
    let tools = ToolTable::load(&spec.tools, spec.tbl_units.as_deref().unwrap_or("mm"))?;
    let tolerance = spec.tolerance.unwrap_or(0.01);
    let t = Instant::now();
    let gcode = spec.gcode.display().to_string();
    let text =
        grid::io::read_input_text(&spec.gcode).with_context(|| format!("reading {gcode}"))?;
    let given = match &start {
        Start::Stock(_, m) => m.as_ref().map(|m| m.bounds()),
        Start::Scene(s) => Some(s.stock_bounds()),
    };
    let program = gcode_job::program::read(&gcode, &text, &tools, tolerance)?;
    let gcode_ms = ms(t);
    let t = Instant::now();
    let mut job = Job::from_program(program, &tools, tolerance, given, merge)?;
    let mut scene = match start {
        Start::Stock(name, stock) => {
            let stock = stock.unwrap_or_else(|| Mesh::cuboid(job.stock.min, job.stock.max));
            let mut s = Scene::new(name, stock, "stock")?;
            s.camera = Some(framing(&job.stock));
            s
        }
        Start::Scene(s) => {
            let mut s = *s;
            s.camera = s.camera.or(Some(framing(&job.stock)));
            s
        }
    };
    let cuts = job
        .volumes
        .iter()
        .map(|v| Cut {
            lines: v.lines,
            moves: v.moves,
            tool: v.tool,
            kind: v.kind,
            operation: v.operation,
        })
        .collect();
    let labelled = std::mem::take(&mut job.volumes)
        .into_iter()
        .map(|v| {
            let label = format!("{gcode}:{} T{}", v.lines.0, v.tool);
            (v.mesh, label)
        })
        .collect();
    let first_structure = scene.add_volumes(labelled)?.start;
    scene
        .warnings
        .extend(std::mem::take(&mut job.program.warnings));
    let info = JobInfo {
        moves: job.program.moves.len(),
        gcode_ms,
        sweep_ms: ms(t),
        lines: job.program.lines,
        skipped: job.skipped_zero + job.skipped_clear,
        merged: job.merged,
        cuts,
        first_structure,
        source: text.lines().map(str::to_string).collect(),
        job,
        tools,
        tolerance,
    };
    Ok((scene, info))
}

/// A camera that fits `b` in view, Z up, from the front right above (the
/// benchmark camera's direction with Y and Z swapped).
pub fn framing(b: &Aabb) -> Camera {
    Camera::framing(b, DVec3::new(2.2, -2.6, 1.8), DVec3::Z)
}
