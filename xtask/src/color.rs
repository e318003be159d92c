//! `render --color-by`: the picture coloured by what made each surface —
//! its subtraction volume, or for a machining job the tool, the program
//! line, the operation, or whether a rapid cut it — shaded as the gray
//! picture is (colour × `|dot(n, dir)|`). The stock's own faces stay
//! gray. Works from the hit buffer's structure ids, so every caster gives
//! the same colours.

use crate::job::JobInfo;
use anyhow::{bail, Result};
use gcode_job::MoveKind;
use grid::{Camera, HitBuffer, Scene};
use std::path::Path;

/// What the colours tell apart.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum ColorBy {
    /// Each subtraction volume its own colour (any scene).
    Volume,
    /// A machining job's tools.
    Tool,
    /// The program line, blue (first) to red (last).
    Line,
    /// The operations a program names in its comment lines.
    Operation,
    /// Faces cut by rapids (`G0`) red: a crash check.
    Rapid,
    /// Each visible point by its distance to the design (`--design`):
    /// gouges red, excess blue (`crate::deviation`).
    Deviation,
}

impl ColorBy {
    /// Every choice, in `--color-by`'s words.
    pub const ALL: [(ColorBy, &'static str); 6] = [
        (ColorBy::Volume, "volume"),
        (ColorBy::Tool, "tool"),
        (ColorBy::Line, "line"),
        (ColorBy::Operation, "operation"),
        (ColorBy::Rapid, "rapid"),
        (ColorBy::Deviation, "deviation"),
    ];

    /// The choice named `s`.
    pub fn parse(s: &str) -> Result<ColorBy> {
        match Self::ALL.iter().find(|(_, n)| *n == s) {
            Some((c, _)) => Ok(*c),
            None => bail!(
                "--color-by {s}: expected one of {}",
                Self::ALL.map(|(_, n)| n).join(", ")
            ),
        }
    }

    /// Its name.
    pub fn name(self) -> &'static str {
        Self::ALL
            .iter()
            .find(|(c, _)| *c == self)
            .map_or("?", |(_, n)| n)
    }
}

/// What the colours mean: a name and its colour each.
pub type Legend = Vec<(String, [f32; 3])>;

/// The colour of surfaces nothing sets apart (the stock's faces).
pub const NEUTRAL: [f32; 3] = [1.0, 1.0, 1.0];
/// The colour of faces cut by rapids.
pub const RAPID: [f32; 3] = [1.0, 0.15, 0.1];

/// A colour of hue `h` in turns (0 red, 1/3 green, 2/3 blue), light
/// enough to keep the shading readable.
fn hue(h: f64) -> [f32; 3] {
    let h6 = h.rem_euclid(1.0) * 6.0;
    let (s, v) = (0.65, 1.0);
    let f = h6 - h6.floor();
    let (p, q, t) = (v * (1.0 - s), v * (1.0 - s * f), v * (1.0 - s * (1.0 - f)));
    let rgb = match h6 as u32 {
        0 => [v, t, p],
        1 => [q, v, p],
        2 => [p, v, t],
        3 => [p, q, v],
        4 => [t, p, v],
        _ => [v, p, q],
    };
    rgb.map(|x| x as f32)
}

/// The `k`-th of a sequence of well-separated colours (golden-ratio hues).
fn nth(k: usize) -> [f32; 3] {
    hue(0.6 + k as f64 * 0.618_033_988_749_895)
}

/// The colour of each structure id of a scene of `structures` structures
/// (0 the stock), with the legend (name, colour) a user reads it by. By
/// deviation every structure is neutral: the colour is the pixel's
/// (`crate::deviation`).
pub fn palette(
    by: ColorBy,
    structures: usize,
    job: Option<&JobInfo>,
) -> Result<(Vec<[f32; 3]>, Legend)> {
    let mut colors = vec![NEUTRAL; structures];
    let mut legend = Vec::new();
    if by == ColorBy::Volume {
        for (s, c) in colors.iter_mut().enumerate().skip(1) {
            *c = quantize(nth(s - 1));
        }
        return Ok((colors, legend));
    }
    if by == ColorBy::Deviation {
        legend.push(("gouge".into(), crate::deviation::color(-f32::MAX, 0.0, 1.0)));
        legend.push(("excess".into(), crate::deviation::color(f32::MAX, 0.0, 1.0)));
        return Ok((colors, legend));
    }
    let Some(j) = job else {
        bail!(
            "--color-by {}: the scene is no machining job (give --gcode and --tools, or a scene file with [job]); --color-by volume colours any scene",
            by.name()
        );
    };
    let mut tools: Vec<u32> = j.cuts.iter().map(|c| c.tool).collect();
    tools.sort_unstable();
    tools.dedup();
    let lines = j.lines.max(2);
    let line = |l: usize| hue(2.0 / 3.0 * (1.0 - (l.max(1) - 1) as f64 / (lines - 1) as f64));
    match by {
        ColorBy::Tool => {
            for (k, t) in tools.iter().enumerate() {
                legend.push((format!("T{t}"), nth(k)));
            }
        }
        ColorBy::Line => {
            legend.push(("line 1".into(), line(1)));
            legend.push((format!("line {}", j.lines), line(j.lines)));
        }
        ColorBy::Operation => {
            for (k, name) in j.job.program.operations.iter().enumerate() {
                legend.push((name.clone(), nth(k)));
            }
        }
        ColorBy::Rapid => legend.push(("rapid".into(), RAPID)),
        ColorBy::Volume | ColorBy::Deviation => unreachable!("handled above"),
    }
    for (s, c) in colors.iter_mut().enumerate() {
        let Some(cut) = j.cut_of(s as u32) else {
            continue;
        };
        *c = match by {
            ColorBy::Tool => nth(tools.binary_search(&cut.tool).unwrap_or(0)),
            ColorBy::Line => line(cut.lines.1),
            ColorBy::Operation => cut.operation.map_or(NEUTRAL, nth),
            ColorBy::Rapid if cut.kind == MoveKind::Rapid => RAPID,
            ColorBy::Rapid => NEUTRAL,
            ColorBy::Volume | ColorBy::Deviation => unreachable!("handled above"),
        };
        *c = quantize(*c);
    }
    for (_, c) in &mut legend {
        *c = quantize(*c);
    }
    Ok((colors, legend))
}

/// `c` in 8 bits a channel, as the device's presentation takes it
/// (`Presenter::set_colors`): the host's picture and the window's agree.
pub fn quantize(c: [f32; 3]) -> [f32; 3] {
    c.map(|x| (x.clamp(0.0, 1.0) * 255.0).round() / 255.0)
}

/// One pixel: the gray shade `g` times colour `c`, as bytes.
pub fn tint(g: u8, c: [f32; 3]) -> [u8; 3] {
    c.map(|x| (f32::from(g) * x.clamp(0.0, 1.0)).round() as u8)
}

/// Where a picture's colours come from.
#[derive(Clone, Copy)]
pub enum Tint<'a> {
    /// By the structure a pixel hit (`palette`).
    Structures(&'a [[f32; 3]]),
    /// By pixel (`crate::deviation`).
    Pixels(&'a [[f32; 3]]),
}

impl Tint<'_> {
    /// Pixel `i`'s colour.
    fn at(&self, hits: &HitBuffer, i: usize) -> [f32; 3] {
        match self {
            Tint::Structures(c) => c.get(hits.structure[i] as usize),
            Tint::Pixels(c) => c.get(i),
        }
        .copied()
        .unwrap_or(NEUTRAL)
    }
}

/// The picture as R, G, B bytes: each pixel's gray shade (`gray`, as
/// `HitBuffer::shade` gives it) times its colour; misses and unknown
/// structures keep their gray.
pub fn paint(hits: &HitBuffer, gray: &[u8], tint: Tint) -> Vec<u8> {
    let mut out = Vec::with_capacity(3 * gray.len());
    for (i, &g) in gray.iter().enumerate() {
        out.extend_from_slice(&self::tint(g, tint.at(hits, i)));
    }
    out
}

/// The picture of `hits` as `render --png` writes it: the gray shading,
/// or with `tint` in colour.
pub fn write_picture(
    path: &Path,
    hits: &HitBuffer,
    scene: &Scene,
    camera: &Camera,
    tint: Option<Tint>,
) -> Result<()> {
    let gray = hits.shade(scene, camera);
    match tint {
        Some(c) => grid::io::write_png_rgb(path, hits.width, hits.height, &paint(hits, &gray, c))?,
        None => grid::io::write_png(path, hits.width, hits.height, &gray)?,
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::job::Cut;

    /// Three colours of the sequence are told apart; hues land where
    /// they are named.
    #[test]
    fn hues_are_where_they_are_named_and_the_sequence_separates_colours() {
        assert_eq!(hue(0.0), [1.0, 0.35, 0.35]);
        let g = hue(1.0 / 3.0);
        assert!(g[1] == 1.0 && g[0] < 0.5 && g[2] < 0.5, "{g:?}");
        let b = hue(2.0 / 3.0);
        assert!(b[2] == 1.0 && b[0] < 0.5 && b[1] < 0.5, "{b:?}");
        let (a, b, c) = (nth(0), nth(1), nth(2));
        let far = |x: [f32; 3], y: [f32; 3]| (0..3).map(|k| (x[k] - y[k]).abs()).sum::<f32>() > 0.3;
        assert!(far(a, b) && far(b, c) && far(a, c));
    }

    /// Every pixel is its gray times its structure's colour; a miss and
    /// a structure past the palette stay gray.
    #[test]
    fn a_painted_pixel_is_its_gray_times_its_structures_colour() {
        let mut hits = HitBuffer::new(4, 1);
        hits.structure = vec![0, 1, u32::MAX, 7];
        let gray = [200, 100, 0, 50];
        let colors = [NEUTRAL, [1.0, 0.5, 0.0]];
        let rgb = paint(&hits, &gray, Tint::Structures(&colors));
        assert_eq!(
            rgb,
            [200, 200, 200, 100, 50, 0, 0, 0, 0, 50, 50, 50].to_vec()
        );
    }

    fn job(cuts: Vec<Cut>, operations: &[&str]) -> JobInfo {
        let mut program = gcode_job::Program {
            lines: 100,
            ..Default::default()
        };
        program.operations = operations.iter().map(|s| s.to_string()).collect();
        JobInfo {
            moves: cuts.len(),
            gcode_ms: 0.0,
            sweep_ms: 0.0,
            lines: 100,
            skipped: 0,
            merged: 0,
            cuts,
            first_structure: 2,
            source: Vec::new(),
            job: gcode_job::Job {
                program,
                stock: grid::Aabb::new(grid::glam::DVec3::ZERO, grid::glam::DVec3::ONE),
                volumes: Vec::new(),
                skipped_zero: 0,
                skipped_clear: 0,
                merged: 0,
            },
            tools: gcode_job::ToolTable::default(),
            tolerance: 0.01,
        }
    }

    /// A job's palette: the stock and a scene's own volume (structure 1,
    /// before the job's) neutral; a tool's cuts one colour, another
    /// tool's another; lines from blue to red; operations by name, a cut
    /// outside any operation neutral; only rapids red.
    #[test]
    fn a_jobs_palette_follows_its_cuts() {
        let cut = |line, tool, kind, operation| Cut {
            lines: (line, line),
            moves: (0, 0),
            tool,
            kind,
            operation,
        };
        let j = job(
            vec![
                cut(10, 3, MoveKind::Rapid, None),
                cut(50, 1, MoveKind::Feed, Some(0)),
                cut(100, 3, MoveKind::Arc, Some(1)),
            ],
            &["(FACE)", "(SLOT)"],
        );
        let colors = |by| palette(by, 5, Some(&j)).unwrap();
        let (t, legend) = colors(ColorBy::Tool);
        assert_eq!(&t[..2], &[NEUTRAL, NEUTRAL]);
        assert_eq!(t[2], t[4]);
        assert_ne!(t[2], t[3]);
        assert_eq!(
            legend,
            vec![("T1".to_string(), t[3]), ("T3".to_string(), t[2])]
        );
        let (l, _) = colors(ColorBy::Line);
        assert!(l[2][2] > l[2][0], "line 10 is blue: {:?}", l[2]);
        assert!(l[4][0] > l[4][2], "the last line is red: {:?}", l[4]);
        let (o, legend) = colors(ColorBy::Operation);
        assert_eq!(o[2], NEUTRAL);
        assert_ne!(o[3], o[4]);
        assert_eq!(legend[1], ("(SLOT)".to_string(), o[4]));
        let (r, _) = colors(ColorBy::Rapid);
        let red = quantize(RAPID);
        assert_eq!(r, vec![NEUTRAL, NEUTRAL, red, NEUTRAL, NEUTRAL]);
        // Eight bits a channel, as the device takes them.
        assert!(t
            .iter()
            .flatten()
            .all(|x| (x * 255.0).round() / 255.0 == *x));
        let (v, _) = palette(ColorBy::Volume, 5, None).unwrap();
        assert_eq!(v[0], NEUTRAL);
        assert!(v[1..].iter().all(|&c| c != NEUTRAL));
        // After a line: the stock, the scene's own volume, and the cuts
        // that ended by then.
        assert_eq!(
            [0, 9, 10, 49, 50, 100, 1000].map(|l| j.structures_after(l)),
            [2, 2, 3, 3, 4, 5, 5]
        );
        let e = palette(ColorBy::Tool, 5, None).unwrap_err().to_string();
        assert!(e.contains("no machining job"), "{e}");
        assert!(ColorBy::parse("tools").is_err());
        assert_eq!(ColorBy::parse("rapid").unwrap(), ColorBy::Rapid);
    }
}
