//! The interpreter: a program's lines read with their modal state into the
//! straight moves of the tool tip, in mm, in the scene's coordinates (the
//! work coordinates of `G54` with every offset zero until the program sets
//! one). Arcs are split into chords here, drilling cycles into their
//! moves. What it cannot simulate it refuses with the line and the word,
//! or, where skipping cannot change the cut, notes in the warnings.

use crate::words::{parse_line, Word};
use crate::{JobError, ToolTable};
use grid::glam::DVec3;

/// The most chords one arc may take (a larger radius or number of turns at
/// the tolerance is refused rather than filling the memory).
pub const MAX_ARC_CHORDS: usize = 1_000_000;

/// How the tool moved.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum MoveKind {
    /// `G0` (and a drilling cycle's traverses): cuts like a feed move.
    Rapid,
    /// `G1` (and a drilling cycle's feed).
    Feed,
    /// A chord of a `G2`/`G3` arc.
    Arc,
}

/// One straight move of the tool tip.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Move {
    /// Start, mm.
    pub from: DVec3,
    /// End, mm.
    pub to: DVec3,
    /// How.
    pub kind: MoveKind,
    /// The tool in the spindle.
    pub tool: u32,
    /// The program line (1-based).
    pub line: usize,
    /// Feed rate, mm/min (0 for rapids and before any `F`).
    pub feed: f64,
    /// The operation (index into [`Program::operations`]) the move is in.
    pub operation: Option<usize>,
}

/// A program read into moves.
#[derive(Clone, Debug, Default)]
pub struct Program {
    /// The program's name in messages.
    pub name: String,
    /// The moves in program order.
    pub moves: Vec<Move>,
    /// What was skipped or assumed, each with its line.
    pub warnings: Vec<String>,
    /// Lines read (up to `M2`/`M30` or the end).
    pub lines: usize,
    /// The operations' names: comments standing alone on a line.
    pub operations: Vec<String>,
}

/// How `G43` left the tool length: the tip is the programmed point, moved
/// by the difference of the lengths of tool `H` and the loaded one; after
/// `G49` cancels a `G43`, the programmed point is the spindle's gauge line
/// (the tip one tool length below). Before any `G43` the programmed point
/// is the tip.
#[derive(Clone, Copy, Debug, PartialEq)]
enum Length {
    Tip,
    Offset(u32),
    Gauge,
}

#[derive(Clone, Copy, Debug, PartialEq)]
enum Motion {
    Rapid,
    Feed,
    Arc { ccw: bool },
    Cycle(u32),
    None,
}

struct State<'a> {
    name: &'a str,
    tools: &'a ToolTable,
    tolerance: f64,
    unit: f64,
    units_seen: bool,
    absolute: bool,
    arc_absolute: bool,
    /// In-plane axes and the normal: (a, b, n), right-handed.
    plane: [usize; 3],
    motion: Motion,
    feed: f64,
    selected: Option<u32>,
    loaded: Option<u32>,
    length: Length,
    /// Work offsets: index 0 unused, 1..=9 G54..G59.3.
    work: [DVec3; 10],
    cs: usize,
    g92: DVec3,
    /// The tip, mm, scene coordinates; `None` where not yet known.
    pos: [Option<f64>; 3],
    retract_initial: bool,
    cycle_r: Option<f64>,
    cycle_z: Option<f64>,
    operation: Option<usize>,
    warned: std::collections::BTreeSet<&'static str>,
    out: Program,
}

/// Reads `text` (named `source_name` in messages): arcs split into chords
/// whose sagitta is at most `tolerance` mm, lengths and shapes from
/// `tools`.
pub fn read(
    source_name: &str,
    text: &str,
    tools: &ToolTable,
    tolerance: f64,
) -> Result<Program, JobError> {
    if !(tolerance.is_finite() && tolerance > 0.0) {
        return Err(JobError::Sweep(format!(
            "tolerance {tolerance} mm is not positive"
        )));
    }
    let single = (tools.tools.len() == 1).then(|| *tools.tools.keys().next().expect("one"));
    let mut s = State {
        name: source_name,
        tools,
        tolerance,
        unit: 1.0,
        units_seen: false,
        absolute: true,
        arc_absolute: false,
        plane: [0, 1, 2],
        motion: Motion::Rapid,
        feed: 0.0,
        selected: single,
        loaded: single,
        length: Length::Tip,
        work: [DVec3::ZERO; 10],
        cs: 1,
        g92: DVec3::ZERO,
        pos: [None; 3],
        retract_initial: true,
        cycle_r: None,
        cycle_z: None,
        operation: None,
        warned: Default::default(),
        out: Program {
            name: source_name.to_string(),
            ..Program::default()
        },
    };
    for (i, text) in text.lines().enumerate() {
        let line = i + 1;
        s.out.lines = line;
        let block = parse_line(source_name, line, text)?;
        if block.words.is_empty() {
            if let Some(c) = block.comments.iter().find(|c| !c.is_empty()) {
                s.out.operations.push(c.clone());
                s.operation = Some(s.out.operations.len() - 1);
            }
            continue;
        }
        if s.block(line, &block.words)? {
            break;
        }
    }
    Ok(s.out)
}

/// A G or M word's code in tenths (`G90.1` → 901).
fn code(w: &Word) -> Option<u32> {
    let t = (w.value * 10.0).round();
    ((w.value * 10.0 - t).abs() < 1e-6 && (0.0..100_000.0).contains(&t)).then_some(t as u32)
}

impl State<'_> {
    fn err(&self, line: usize, word: &str, message: impl Into<String>) -> JobError {
        JobError::Line {
            source_name: self.name.to_string(),
            line,
            word: word.to_string(),
            message: message.into(),
        }
    }

    fn warn_once(&mut self, key: &'static str, line: usize, message: String) {
        if self.warned.insert(key) {
            self.out
                .warnings
                .push(format!("{}:{line}: {message}", self.name));
        }
    }

    /// The offset from programmed to scene coordinates along each axis.
    fn offset(&self, line: usize) -> Result<DVec3, JobError> {
        let len = |t: Option<u32>| -> Result<f64, JobError> {
            match t {
                None => Err(JobError::NoTool {
                    source_name: self.name.to_string(),
                    line,
                    tool: None,
                }),
                Some(n) => self.tools.get(n).map(|t| t.length).ok_or(JobError::NoTool {
                    source_name: self.name.to_string(),
                    line,
                    tool: Some(n),
                }),
            }
        };
        let dz = match self.length {
            Length::Tip => 0.0,
            Length::Offset(h) => len(Some(h))? - len(self.loaded)?,
            Length::Gauge => -len(self.loaded)?,
        };
        Ok(self.work[self.cs] + self.g92 + DVec3::new(0.0, 0.0, dz))
    }

    /// Runs one line; true at the program's end.
    fn block(&mut self, line: usize, words: &[Word]) -> Result<bool, JobError> {
        let mut g: Vec<(u32, &Word)> = Vec::new();
        let mut m: Vec<(u32, &Word)> = Vec::new();
        let mut val: [Option<&Word>; 26] = [None; 26];
        for w in words {
            match w.letter {
                'G' | 'M' => {
                    let c = code(w).ok_or_else(|| self.err(line, &w.text, "not a G or M code"))?;
                    if w.letter == 'G' {
                        g.push((c, w));
                    } else {
                        m.push((c, w));
                    }
                }
                'A' | 'B' | 'C' | 'U' | 'V' | 'W' => {
                    return Err(self.err(
                        line,
                        &w.text,
                        "rotary and extra axes are not supported (3-axis milling only)",
                    ))
                }
                'E' => return Err(self.err(line, &w.text, "E words (extruders) are not milling")),
                c => {
                    let k = (c as u8 - b'A') as usize;
                    if val[k].is_some() {
                        return Err(self.err(line, &w.text, format!("{c} twice on one line")));
                    }
                    val[k] = Some(w);
                }
            }
        }
        let get = |c: char| val[(c as u8 - b'A') as usize];
        let num = |c: char| get(c).map(|w| w.value);
        // One word per modal group.
        let group = |c: u32| -> u8 {
            match c {
                0 | 10 | 20 | 30 | 800 | 810 | 820 | 830 | 730 | 850 | 890 => 1,
                170 | 180 | 190 => 2,
                900 | 910 => 3,
                901 | 911 => 4,
                200 | 210 => 6,
                400 | 410 | 420 | 411 | 421 => 7,
                430 | 490 | 431 => 8,
                980 | 990 => 10,
                540 | 550 | 560 | 570 | 580 | 590 | 591..=593 => 12,
                610 | 611 | 640 => 13,
                930 | 940 | 950 => 5,
                40 | 100 | 280 | 281 | 300 | 301 | 530 | 920 | 921 | 922 | 923 => 0,
                _ => 255,
            }
        };
        let mut seen = [false; 256];
        // `G0 G80` (Fanuc and Mastercam headers): the cycle cancelled, the
        // other motion code taken.
        let g80_beside =
            g.iter().any(|x| x.0 == 800) && g.iter().filter(|x| group(x.0) == 1).count() > 1;
        for &(c, w) in &g {
            if g80_beside && c == 800 {
                continue;
            }
            let gr = group(c);
            if gr == 255 {
                return Err(self.err(line, &w.text, "this G code is not supported"));
            }
            if gr != 0 && seen[gr as usize] {
                return Err(self.err(line, &w.text, "two G codes of one modal group on one line"));
            }
            seen[gr as usize] = true;
        }
        let has_g = |c: u32| g.iter().any(|x| x.0 == c);
        let has_m = |c: u32| m.iter().any(|x| x.0 == c);
        for &(c, w) in &m {
            match c {
                60 | 30 | 40 | 50 | 70 | 80 | 90 | 0 | 10 | 20 | 300 | 480 | 490 => {}
                980 | 990 => return Err(self.err(line, &w.text, "subprograms are not supported")),
                _ => {
                    let text = w.text.clone();
                    self.out.warnings.push(format!(
                        "{}:{line}: `{text}` ignored (it does not move the tool)",
                        self.name
                    ));
                }
            }
        }
        // Feed rate mode, feed, speed.
        if has_g(930) || has_g(950) {
            self.warn_once(
                "feedmode",
                line,
                "inverse-time or per-revolution feed: the cut is simulated, feed rates are not"
                    .into(),
            );
        }
        if let Some(f) = num('F') {
            self.feed = f * self.unit;
        }
        // Tool selection and change.
        if let Some(t) = get('T') {
            if t.value < 0.0 || t.value.fract() != 0.0 {
                return Err(self.err(line, &t.text, "a tool number is a whole number"));
            }
            self.selected = Some(t.value as u32);
        }
        if has_m(60) {
            self.loaded = self.selected;
            if let Some(n) = self.loaded {
                if self.tools.get(n).is_none() {
                    return Err(JobError::NoTool {
                        source_name: self.name.to_string(),
                        line,
                        tool: Some(n),
                    });
                }
            }
        }
        // Plane, units, cutter compensation, tool length, coordinate system.
        for &(c, w) in &g {
            match c {
                170 => self.plane = [0, 1, 2],
                180 => self.plane = [2, 0, 1],
                190 => self.plane = [1, 2, 0],
                200 | 210 => {
                    self.unit = if c == 200 { 25.4 } else { 1.0 };
                    self.units_seen = true;
                }
                400 => {}
                410 | 420 | 411 | 421 => {
                    return Err(self.err(
                        line,
                        &w.text,
                        "cutter compensation is not supported: output the tool-centre path from the CAM system (G40)",
                    ))
                }
                430 => {
                    let h = match get('H') {
                        Some(h) if h.value >= 0.0 && h.value.fract() == 0.0 => h.value as u32,
                        Some(h) => return Err(self.err(line, &h.text, "an H word is a tool number")),
                        None => self.loaded.ok_or(JobError::NoTool {
                            source_name: self.name.to_string(),
                            line,
                            tool: None,
                        })?,
                    };
                    if self.tools.get(h).is_none() {
                        return Err(self.err(
                            line,
                            &format!("H{h}"),
                            "the tool table has no such tool for the length",
                        ));
                    }
                    self.length = Length::Offset(h);
                }
                431 => return Err(self.err(line, &w.text, "dynamic tool length is not supported")),
                490 if self.length != Length::Tip => self.length = Length::Gauge,
                540 | 550 | 560 | 570 | 580 | 590 => self.cs = ((c - 540) / 10 + 1) as usize,
                591..=593 => self.cs = (c - 591 + 7) as usize,
                900 => self.absolute = true,
                910 => self.absolute = false,
                901 => self.arc_absolute = true,
                911 => self.arc_absolute = false,
                980 => self.retract_initial = true,
                990 => self.retract_initial = false,
                _ => {}
            }
        }
        let axes: Vec<(usize, &Word)> = ['X', 'Y', 'Z']
            .iter()
            .enumerate()
            .filter_map(|(a, &c)| get(c).map(|w| (a, w)))
            .collect();
        let motion_word = g
            .iter()
            .find(|x| group(x.0) == 1 && !(g80_beside && x.0 == 800));
        // Non-modal commands that take the axis words.
        let nonmodal = g
            .iter()
            .find(|x| matches!(x.0, 100 | 280 | 300 | 920 | 921 | 922 | 923 | 281 | 301));
        if let Some(&(c, w)) = nonmodal {
            if motion_word.is_some() && !axes.is_empty() {
                return Err(self.err(line, &w.text, "axis words for both this and a motion"));
            }
            match c {
                100 => self.g10(line, w, &val)?,
                280 | 300 => {
                    // Through the intermediate point, then home: the homed
                    // axes are unknown until programmed again.
                    if !axes.is_empty() {
                        let to = self.target(line, &axes)?;
                        self.straight(line, to, MoveKind::Rapid)?;
                    }
                    let homed: Vec<usize> = if axes.is_empty() {
                        vec![0, 1, 2]
                    } else {
                        axes.iter().map(|a| a.0).collect()
                    };
                    for a in homed {
                        self.pos[a] = None;
                    }
                    self.warn_once(
                        "home",
                        line,
                        format!("`{}`: home is outside the scene; the axes it homes move again from where they are next programmed", w.text),
                    );
                }
                281 | 301 => self.warn_once("sethome", line, format!("`{}` ignored", w.text)),
                920 => {
                    let off = self.offset(line)? - self.g92;
                    for &(a, aw) in &axes {
                        let Some(p) = self.pos[a] else {
                            return Err(self.err(line, &aw.text, "G92 at an unknown position"));
                        };
                        self.g92[a] = p - aw.value * self.unit - off[a];
                    }
                }
                921 | 922 => self.g92 = DVec3::ZERO,
                _ => return Err(self.err(line, &w.text, "G92.3 is not supported")),
            }
            return Ok(self.end(&m));
        }
        if let Some(&(c, _)) = motion_word {
            self.motion = match c {
                0 => Motion::Rapid,
                10 => Motion::Feed,
                20 => Motion::Arc { ccw: false },
                30 => Motion::Arc { ccw: true },
                800 => Motion::None,
                _ => {
                    self.cycle_r = None;
                    self.cycle_z = None;
                    Motion::Cycle(c)
                }
            };
        }
        if has_g(530) {
            // Machine coordinates: not the scene's.
            for &(a, _) in &axes {
                self.pos[a] = None;
            }
            self.warn_once(
                "g53",
                line,
                "G53 moves in machine coordinates, which the scene does not know: the axes it names move again from where they are next programmed".into(),
            );
            return Ok(self.end(&m));
        }
        let arc_words = ['I', 'J', 'K', 'R'].iter().any(|&c| get(c).is_some());
        if !axes.is_empty() || (arc_words && matches!(self.motion, Motion::Arc { .. })) {
            match self.motion {
                Motion::None => {
                    return Err(self.err(
                        line,
                        &axes[0].1.text,
                        "axis words with no motion mode (after G80)",
                    ))
                }
                Motion::Rapid | Motion::Feed => {
                    let to = self.target(line, &axes)?;
                    let kind = if self.motion == Motion::Rapid {
                        MoveKind::Rapid
                    } else {
                        MoveKind::Feed
                    };
                    self.straight(line, to, kind)?;
                }
                Motion::Arc { ccw } => self.arc(line, ccw, &axes, &val)?,
                Motion::Cycle(c) => self.cycle(line, c, &val)?,
            }
        }
        Ok(self.end(&m))
    }

    /// True (stop reading) where the line ends the program.
    fn end(&self, m: &[(u32, &Word)]) -> bool {
        m.iter().any(|x| x.0 == 20 || x.0 == 300)
    }

    fn g10(&mut self, line: usize, w: &Word, val: &[Option<&Word>; 26]) -> Result<(), JobError> {
        let l = val[(b'L' - b'A') as usize].map(|w| w.value);
        let p = val[(b'P' - b'A') as usize].map(|w| w.value).unwrap_or(0.0);
        if !(0.0..=9.0).contains(&p) || p.fract() != 0.0 {
            return Err(self.err(
                line,
                &format!("P{p}"),
                "G10 P names a coordinate system 0..9",
            ));
        }
        let n = if p == 0.0 { self.cs } else { p as usize };
        match l {
            Some(v) if v == 2.0 || v == 20.0 => {
                for (a, c) in ['X', 'Y', 'Z'].iter().enumerate() {
                    if let Some(aw) = val[(*c as u8 - b'A') as usize] {
                        let x = aw.value * self.unit;
                        if v == 2.0 {
                            self.work[n][a] = x;
                        } else {
                            // The current point gets coordinate x in system n.
                            let Some(pos) = self.pos[a] else {
                                return Err(self.err(
                                    line,
                                    &aw.text,
                                    "G10 L20 at an unknown position",
                                ));
                            };
                            let rest = self.offset(line)? - self.work[self.cs];
                            self.work[n][a] = pos - x - rest[a];
                        }
                    }
                }
                Ok(())
            }
            _ => Err(self.err(
                line,
                &w.text,
                "only G10 L2 and G10 L20 (work offsets) are supported",
            )),
        }
    }

    /// The end point of a straight move to the axis words, mm; axes not
    /// named keep their (possibly unknown) position.
    fn target(&self, line: usize, axes: &[(usize, &Word)]) -> Result<[Option<f64>; 3], JobError> {
        let off = self.offset(line)?;
        let mut to = self.pos;
        for &(a, w) in axes {
            let v = w.value * self.unit;
            to[a] = Some(if self.absolute {
                v + off[a]
            } else {
                match self.pos[a] {
                    Some(p) => p + v,
                    None => {
                        return Err(self.err(
                            line,
                            &w.text,
                            "an incremental move from a position the program has not set",
                        ))
                    }
                }
            });
        }
        Ok(to)
    }

    fn known(p: [Option<f64>; 3]) -> Option<DVec3> {
        Some(DVec3::new(p[0]?, p[1]?, p[2]?))
    }

    /// Moves straight to `to`; a move from or to a partly unknown point is
    /// not simulated (the tool starts where all three are known).
    fn straight(
        &mut self,
        line: usize,
        to: [Option<f64>; 3],
        kind: MoveKind,
    ) -> Result<(), JobError> {
        if let (Some(a), Some(b)) = (Self::known(self.pos), Self::known(to)) {
            self.emit(line, a, b, kind)?;
        }
        self.pos = to;
        Ok(())
    }

    fn emit(
        &mut self,
        line: usize,
        from: DVec3,
        to: DVec3,
        kind: MoveKind,
    ) -> Result<(), JobError> {
        let Some(tool) = self.loaded else {
            return Err(JobError::NoTool {
                source_name: self.name.to_string(),
                line,
                tool: None,
            });
        };
        if !self.units_seen && self.warned.insert("units") {
            self.out.warnings.push(format!(
                "{}:{line}: no G20/G21 before the first move: read as millimetres (G21)",
                self.name
            ));
        }
        self.out.moves.push(Move {
            from,
            to,
            kind,
            tool,
            line,
            feed: if kind == MoveKind::Rapid {
                0.0
            } else {
                self.feed
            },
            operation: self.operation,
        });
        Ok(())
    }

    fn arc(
        &mut self,
        line: usize,
        ccw: bool,
        axes: &[(usize, &Word)],
        val: &[Option<&Word>; 26],
    ) -> Result<(), JobError> {
        let word_of = |c: char| val[(c as u8 - b'A') as usize];
        let first = axes
            .first()
            .map(|a| a.1.text.clone())
            .unwrap_or_else(|| "G2/G3".into());
        let Some(start) = Self::known(self.pos) else {
            return Err(self.err(
                line,
                &first,
                "an arc from a position the program has not set",
            ));
        };
        let to = self.target(line, axes)?;
        let end = Self::known(to).expect("start known, so the end is");
        let [a, b, n] = self.plane;
        let off = self.offset(line)?;
        let letters = ['I', 'J', 'K'];
        let (s2, e2) = ([start[a], start[b]], [end[a], end[b]]);
        let center = if let Some(r) = word_of('R') {
            let rr = r.value * self.unit;
            let d = [e2[0] - s2[0], e2[1] - s2[1]];
            let q = (d[0] * d[0] + d[1] * d[1]).sqrt();
            if q == 0.0 {
                return Err(self.err(line, &r.text, "an R arc needs an end point apart from its start (a full circle needs I, J, K)"));
            }
            if rr.abs() < q / 2.0 * (1.0 - 1e-9) - 1e-9 {
                return Err(self.err(
                    line,
                    &r.text,
                    format!(
                        "radius {} mm is less than half the chord ({} mm)",
                        rr.abs(),
                        q / 2.0
                    ),
                ));
            }
            let h = (rr * rr - q * q / 4.0).max(0.0).sqrt();
            let side = if ccw { 1.0 } else { -1.0 } * if rr < 0.0 { -1.0 } else { 1.0 };
            [
                (s2[0] + e2[0]) / 2.0 - side * h * d[1] / q,
                (s2[1] + e2[1]) / 2.0 + side * h * d[0] / q,
            ]
        } else {
            let oa = word_of(letters[a]).map_or(0.0, |w| w.value * self.unit);
            let ob = word_of(letters[b]).map_or(0.0, |w| w.value * self.unit);
            if word_of(letters[a]).is_none() && word_of(letters[b]).is_none() {
                return Err(self.err(
                    line,
                    &first,
                    format!(
                        "an arc needs R or the centre ({} {}) in this plane",
                        letters[a], letters[b]
                    ),
                ));
            }
            if self.arc_absolute {
                [oa + off[a], ob + off[b]]
            } else {
                [s2[0] + oa, s2[1] + ob]
            }
        };
        if let Some(w) = word_of(letters[n]) {
            if word_of('R').is_none() {
                self.out.warnings.push(format!(
                    "{}:{line}: `{}` ignored: not an offset in this arc's plane",
                    self.name, w.text
                ));
            }
        }
        let rs = ((s2[0] - center[0]).powi(2) + (s2[1] - center[1]).powi(2)).sqrt();
        let re = ((e2[0] - center[0]).powi(2) + (e2[1] - center[1]).powi(2)).sqrt();
        if rs == 0.0 {
            return Err(self.err(line, &first, "an arc of radius 0"));
        }
        if (rs - re).abs() > (1e-3 * rs).max(0.01) {
            return Err(self.err(
                line,
                &first,
                format!("the end is {re} mm from the centre, the start {rs} mm"),
            ));
        }
        let ts = (s2[1] - center[1]).atan2(s2[0] - center[0]);
        let te = (e2[1] - center[1]).atan2(e2[0] - center[0]);
        let tau = std::f64::consts::TAU;
        let same = s2 == e2;
        let mut sweep = if ccw {
            let d = (te - ts).rem_euclid(tau);
            if same || d == 0.0 {
                tau
            } else {
                d
            }
        } else {
            let d = (ts - te).rem_euclid(tau);
            -(if same || d == 0.0 { tau } else { d })
        };
        if let Some(p) = word_of('P') {
            if p.value < 1.0 || p.value.fract() != 0.0 {
                return Err(self.err(line, &p.text, "P of an arc is a whole number of turns"));
            }
            sweep += sweep.signum() * tau * (p.value - 1.0);
        }
        let r = rs.max(re);
        let step = if self.tolerance < r {
            2.0 * (1.0 - self.tolerance / r).acos()
        } else {
            std::f64::consts::FRAC_PI_2
        }
        .min(std::f64::consts::FRAC_PI_2);
        let chords = (sweep.abs() / step).ceil().max(1.0);
        if chords > MAX_ARC_CHORDS as f64 {
            return Err(self.err(
                line,
                &first,
                format!(
                    "an arc of radius {r} mm over {:.0}° needs {chords:.0} chords at {} mm, more than {MAX_ARC_CHORDS}",
                    sweep.abs().to_degrees(),
                    self.tolerance
                ),
            ));
        }
        let chords = chords as usize;
        let mut prev = start;
        for k in 1..=chords {
            let f = k as f64 / chords as f64;
            let p = if k == chords {
                end
            } else {
                let t = ts + sweep * f;
                let rad = rs + (re - rs) * f;
                let mut p = DVec3::ZERO;
                p[a] = center[0] + rad * t.cos();
                p[b] = center[1] + rad * t.sin();
                p[n] = start[n] + (end[n] - start[n]) * f;
                p
            };
            self.emit(line, prev, p, MoveKind::Arc)?;
            prev = p;
        }
        self.pos = to;
        Ok(())
    }

    fn cycle(&mut self, line: usize, c: u32, val: &[Option<&Word>; 26]) -> Result<(), JobError> {
        let word_of = |c: char| val[(c as u8 - b'A') as usize];
        let text = format!("G{}", c as f64 / 10.0);
        if !matches!(c, 730 | 810 | 820 | 830 | 850 | 890) {
            return Err(self.err(line, &text, "this cycle is not supported"));
        }
        if self.plane != [0, 1, 2] {
            return Err(self.err(
                line,
                &text,
                "drilling cycles are simulated in the G17 plane only",
            ));
        }
        let off = self.offset(line)?;
        let unit = self.unit;
        let Some(z0) = self.pos[2] else {
            return Err(self.err(
                line,
                &text,
                "a drilling cycle from a Z the program has not set",
            ));
        };
        if let Some(r) = word_of('R') {
            self.cycle_r = Some(if self.absolute {
                r.value * unit + off.z
            } else {
                z0 + r.value * unit
            });
        }
        let Some(r) = self.cycle_r else {
            return Err(self.err(line, &text, "a drilling cycle needs R (its retract plane)"));
        };
        if let Some(z) = word_of('Z') {
            self.cycle_z = Some(if self.absolute {
                z.value * unit + off.z
            } else {
                r + z.value * unit
            });
        }
        let Some(bottom) = self.cycle_z else {
            return Err(self.err(line, &text, "a drilling cycle needs Z (the hole's bottom)"));
        };
        if c == 830 || c == 730 {
            if let Some(q) = word_of('Q') {
                if q.value <= 0.0 {
                    return Err(self.err(line, &q.text, "a peck depth Q must be positive"));
                }
            }
        }
        let repeats = match word_of('L') {
            None => 1,
            Some(l) if l.value >= 1.0 && l.value.fract() == 0.0 && l.value <= 10_000.0 => {
                l.value as usize
            }
            Some(l) => return Err(self.err(line, &l.text, "L repeats a cycle 1..10000 times")),
        };
        let clear = if self.retract_initial { z0.max(r) } else { r };
        for _ in 0..repeats {
            // Above the retract plane first, then over the hole.
            if self.pos[2].is_some_and(|z| z < r) {
                self.straight(line, [self.pos[0], self.pos[1], Some(r)], MoveKind::Rapid)?;
            }
            let mut xy = self.pos;
            for (a, ch) in ['X', 'Y'].iter().enumerate() {
                if let Some(w) = word_of(*ch) {
                    let v = w.value * unit;
                    xy[a] =
                        Some(if self.absolute {
                            v + off[a]
                        } else {
                            match self.pos[a] {
                                Some(p) => p + v,
                                None => return Err(self.err(
                                    line,
                                    &w.text,
                                    "an incremental hole from a position the program has not set",
                                )),
                            }
                        });
                }
            }
            self.straight(line, xy, MoveKind::Rapid)?;
            self.straight(line, [xy[0], xy[1], Some(r)], MoveKind::Rapid)?;
            // Pecks retrace the same line: the cut is the feed to the bottom.
            self.straight(line, [xy[0], xy[1], Some(bottom)], MoveKind::Feed)?;
            self.straight(line, [xy[0], xy[1], Some(clear)], MoveKind::Rapid)?;
        }
        Ok(())
    }
}
