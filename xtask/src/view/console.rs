//! The viewer's console: commands typed on stdin while the window runs
//! (the thesis's command console), parsed into [`Command`]s. Bad input is
//! an error message, never a crash.

use std::fmt;

/// The console's help text.
pub const HELP: &str = "\
commands:
  load SCENE              replace the scene (generator spec or file)
  subtract FILE           subtract a mesh file from the scene
  caster NAME             vk-single, vk-cell, vk-packet, vk-nearest, cpu-single, ...
  precision P             f32, f64 or adaptive
  workgroup XxY           work-group size of the Vulkan casters
  memory-budget BYTES|auto   out-of-core budget (auto: what the device binds)
  set KEY=VALUE           triangle-test, workgroup, memory-budget
  reload [DIR]            recompile the casters' shaders from DIR (default: the source tree)
  animate N               replay the scene's volumes N per frame (0: stop)
  screenshot FILE         FILE.png and FILE.exr of the cast (as render writes them)
                          and FILE-view.png of the window (overlays included)
  eye X,Y,Z | target X,Y,Z | fovy DEG    set the camera
  orbit DX DY | pan DX DY | zoom STEPS   move it as the mouse does (pixels, wheel steps)
  reset                   the scene's camera again
  overlay on|off          the text overlay
  tool on|off             the overlay mesh (the last added volume or --overlay)
  color-by KIND|off       colour by volume, a job's tool, line, operation or rapid,
                          or deviation from --design
  pick X Y                what made the surface pixel X,Y shows (a click does the same)
  goto LINE|P%|end        a machining job after program line LINE (or P % of the program)
  step [N]                N program lines on (default 1; negative: back)
  play | pause            play the job from where it is, the tool drawn at its position
  speed N|real            N moves a second (default 100), or the feed rates' real time
  status                  one line: caster, precision, device, frame time
  bench N                 turn the camera a little N times, casting each frame; then
                          one JSON line: median cast, frame, present and window-frame ms
  help                    this text
  quit                    close the viewer
";

/// Where `goto` goes.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Goto {
    /// After this program line.
    Line(usize),
    /// After this fraction of the program's lines (0 to 1).
    Fraction(f64),
    /// After the last line.
    End,
}

/// One console command.
#[derive(Clone, Debug, PartialEq)]
pub enum Command {
    /// Replace the scene.
    Load(String),
    /// Subtract a mesh file.
    Subtract(String),
    /// Switch caster.
    Caster(String),
    /// Switch precision: `f32`, `f64` or `adaptive`.
    Precision(String),
    /// A driver setting (`key`, `value`).
    Set(String, String),
    /// Recompile the shaders from a directory (`None`: the source tree).
    Reload(Option<String>),
    /// Replay N volumes per frame (0 stops).
    Animate(usize),
    /// Write the screenshot files with this stem.
    Screenshot(String),
    /// Camera eye.
    Eye([f64; 3]),
    /// Camera target.
    Target([f64; 3]),
    /// Field of view in degrees.
    Fovy(f64),
    /// A mouse drag: `orbit` (true) or `pan` (false) by pixels.
    Drag(bool, f64, f64),
    /// Wheel steps (positive: closer).
    Zoom(f64),
    /// The scene's camera again.
    Reset,
    /// Text overlay on or off.
    Overlay(bool),
    /// Overlay mesh on or off.
    Tool(bool),
    /// Colour by `volume`, `tool`, `line`, `operation` or `rapid`
    /// (`None`: gray).
    ColorBy(Option<String>),
    /// What made the surface pixel (X, Y) shows.
    Pick(u32, u32),
    /// A machining job after a program line.
    Goto(Goto),
    /// Program lines on (negative: back).
    Step(i64),
    /// Play the job (true) or pause it.
    Play(bool),
    /// Moves per second (`None`: real time).
    Speed(Option<f64>),
    /// Print the status line.
    Status,
    /// Time N frames, the camera turning between them.
    Bench(usize),
    /// Print the help.
    Help,
    /// Close the viewer.
    Quit,
}

/// A console line that is not a command.
#[derive(Clone, Debug, PartialEq)]
pub struct ConsoleError(pub String);

impl fmt::Display for ConsoleError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(&self.0)
    }
}

impl std::error::Error for ConsoleError {}

fn err<T>(m: impl Into<String>) -> Result<T, ConsoleError> {
    Err(ConsoleError(m.into()))
}

fn one<'a>(cmd: &str, args: &[&'a str], what: &str) -> Result<&'a str, ConsoleError> {
    match args {
        [a] => Ok(a),
        [] => err(format!("`{cmd}` needs {what}")),
        _ => err(format!("`{cmd}` takes one argument ({what})")),
    }
}

fn on_off(cmd: &str, args: &[&str]) -> Result<bool, ConsoleError> {
    match one(cmd, args, "on or off")? {
        "on" => Ok(true),
        "off" => Ok(false),
        other => err(format!("`{cmd}`: `{other}` is not on or off")),
    }
}

fn vec3(cmd: &str, s: &str) -> Result<[f64; 3], ConsoleError> {
    let v: Vec<f64> = s
        .split(',')
        .map(|x| x.trim().parse::<f64>())
        .collect::<Result<_, _>>()
        .map_err(|_| ConsoleError(format!("`{cmd}`: `{s}` is not X,Y,Z")))?;
    match v[..] {
        [x, y, z] if v.iter().all(|c| c.is_finite()) => Ok([x, y, z]),
        _ => err(format!(
            "`{cmd}`: `{s}` is not X,Y,Z (three finite numbers)"
        )),
    }
}

/// Parses one line; `Ok(None)` for a blank line or a `#` comment.
pub fn parse(line: &str) -> Result<Option<Command>, ConsoleError> {
    let line = line.trim();
    if line.is_empty() || line.starts_with('#') {
        return Ok(None);
    }
    let words: Vec<&str> = line.split_whitespace().collect();
    let (cmd, args) = (words[0], &words[1..]);
    // Arguments that are paths may hold spaces: the rest of the line.
    let rest = line[cmd.len()..].trim();
    let c = match cmd {
        "load" => {
            if rest.is_empty() {
                return err("`load` needs a scene (menger:3, drill:100, a .toml or mesh file)");
            }
            Command::Load(rest.into())
        }
        "subtract" => {
            if rest.is_empty() {
                return err("`subtract` needs a mesh file");
            }
            Command::Subtract(rest.into())
        }
        "caster" => Command::Caster(one(cmd, args, "a caster name")?.into()),
        "precision" => {
            let p = one(cmd, args, "f32, f64 or adaptive")?;
            if let Err(e) = p.parse::<grid::PrecisionMode>() {
                return err(format!("`precision`: {e}"));
            }
            Command::Precision(p.into())
        }
        "workgroup" => Command::Set("workgroup".into(), one(cmd, args, "XxY")?.into()),
        "memory-budget" => Command::Set(
            "memory-budget".into(),
            one(cmd, args, "a byte count or auto")?.into(),
        ),
        "set" => {
            let kv = one(cmd, args, "KEY=VALUE")?;
            let Some((k, v)) = kv.split_once('=') else {
                return err(format!("`set`: `{kv}` is not KEY=VALUE"));
            };
            Command::Set(k.trim().into(), v.trim().into())
        }
        "reload" => Command::Reload((!rest.is_empty()).then(|| rest.to_string())),
        "animate" => {
            let n = one(cmd, args, "a number of volumes per frame")?;
            Command::Animate(n.parse().map_err(|_| {
                ConsoleError(format!("`animate`: `{n}` is not a number of volumes"))
            })?)
        }
        "bench" => {
            let n = one(cmd, args, "a number of frames")?;
            match n.parse::<usize>() {
                Ok(k) if k > 0 => Command::Bench(k),
                _ => return err(format!("`bench`: `{n}` is not a number of frames")),
            }
        }
        "color-by" => {
            let k = one(cmd, args, "volume, tool, line, operation, rapid or off")?;
            if k == "off" {
                Command::ColorBy(None)
            } else {
                if let Err(e) = crate::color::ColorBy::parse(k) {
                    return err(format!("`color-by`: {e}"));
                }
                Command::ColorBy(Some(k.into()))
            }
        }
        "goto" => {
            let a = one(cmd, args, "a program line, P% or end")?;
            let g = if a == "end" {
                Some(Goto::End)
            } else if let Some(p) = a.strip_suffix('%') {
                p.parse::<f64>()
                    .ok()
                    .filter(|p| (0.0..=100.0).contains(p))
                    .map(|p| Goto::Fraction(p / 100.0))
            } else {
                a.parse::<usize>().ok().map(Goto::Line)
            };
            match g {
                Some(g) => Command::Goto(g),
                None => {
                    return err(format!(
                        "`goto`: `{a}` is not a program line, a percentage from 0 to 100 or end"
                    ))
                }
            }
        }
        "play" | "pause" => {
            if !args.is_empty() {
                return err(format!("`{cmd}` takes no arguments"));
            }
            Command::Play(cmd == "play")
        }
        "speed" => {
            let a = one(cmd, args, "moves per second or real")?;
            if a == "real" {
                Command::Speed(None)
            } else {
                match a.parse::<f64>() {
                    Ok(v) if v > 0.0 && v.is_finite() => Command::Speed(Some(v)),
                    _ => {
                        return err(format!(
                            "`speed`: `{a}` is not a positive number of moves per second or real"
                        ))
                    }
                }
            }
        }
        "step" => match args {
            [] => Command::Step(1),
            [n] => Command::Step(
                n.parse()
                    .map_err(|_| ConsoleError(format!("`step`: `{n}` is not a number of lines")))?,
            ),
            _ => return err("`step` takes at most one argument (lines, negative: back)"),
        },
        "pick" => {
            let xy = match args {
                [x, y] => x.parse::<u32>().ok().zip(y.parse::<u32>().ok()),
                _ => None,
            };
            match xy {
                Some((x, y)) => Command::Pick(x, y),
                None => return err("`pick` takes X Y (a pixel: column, row from the top left)"),
            }
        }
        "screenshot" => {
            if rest.is_empty() {
                return err("`screenshot` needs a file name");
            }
            Command::Screenshot(rest.into())
        }
        "eye" => Command::Eye(vec3(cmd, one(cmd, args, "X,Y,Z")?)?),
        "target" => Command::Target(vec3(cmd, one(cmd, args, "X,Y,Z")?)?),
        "fovy" => {
            let f = one(cmd, args, "degrees")?;
            match f.parse::<f64>() {
                Ok(d) if d > 0.0 && d < 180.0 => Command::Fovy(d),
                _ => return err(format!("`fovy`: `{f}` is not an angle in (0, 180) degrees")),
            }
        }
        "orbit" | "pan" => {
            let num = |x: &str| {
                x.parse::<f64>()
                    .ok()
                    .filter(|v| v.is_finite())
                    .ok_or_else(|| {
                        ConsoleError(format!("`{cmd}`: `{x}` is not a number of pixels"))
                    })
            };
            match args {
                [dx, dy] => Command::Drag(cmd == "orbit", num(dx)?, num(dy)?),
                _ => return err(format!("`{cmd}` takes DX DY (pixels)")),
            }
        }
        "zoom" => {
            let z = one(cmd, args, "wheel steps")?;
            match z.parse::<f64>() {
                Ok(v) if v.is_finite() => Command::Zoom(v),
                _ => return err(format!("`zoom`: `{z}` is not a number of steps")),
            }
        }
        "reset" | "status" | "help" | "quit" | "exit" if !args.is_empty() => {
            return err(format!("`{cmd}` takes no arguments"))
        }
        "reset" => Command::Reset,
        "overlay" => Command::Overlay(on_off(cmd, args)?),
        "tool" => Command::Tool(on_off(cmd, args)?),
        "status" => Command::Status,
        "help" => Command::Help,
        "quit" | "exit" => Command::Quit,
        other => return err(format!("unknown command `{other}` (type help)")),
    };
    Ok(Some(c))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_command_parses() {
        let cases: &[(&str, Command)] = &[
            ("load menger:3", Command::Load("menger:3".into())),
            (
                "load  my scene.toml ",
                Command::Load("my scene.toml".into()),
            ),
            ("subtract tool.stl", Command::Subtract("tool.stl".into())),
            ("caster vk-cell", Command::Caster("vk-cell".into())),
            ("precision adaptive", Command::Precision("adaptive".into())),
            (
                "workgroup 16x8",
                Command::Set("workgroup".into(), "16x8".into()),
            ),
            (
                "memory-budget 1000000",
                Command::Set("memory-budget".into(), "1000000".into()),
            ),
            (
                "set triangle-test=moller-trumbore",
                Command::Set("triangle-test".into(), "moller-trumbore".into()),
            ),
            ("reload", Command::Reload(None)),
            ("reload /tmp/sh", Command::Reload(Some("/tmp/sh".into()))),
            ("animate 10", Command::Animate(10)),
            ("animate 0", Command::Animate(0)),
            ("screenshot out/a", Command::Screenshot("out/a".into())),
            ("eye 1,2,3", Command::Eye([1.0, 2.0, 3.0])),
            ("target 0,0,-1.5", Command::Target([0.0, 0.0, -1.5])),
            ("fovy 30", Command::Fovy(30.0)),
            ("orbit 10 -5", Command::Drag(true, 10.0, -5.0)),
            ("pan 3 4", Command::Drag(false, 3.0, 4.0)),
            ("zoom -2", Command::Zoom(-2.0)),
            ("reset", Command::Reset),
            ("overlay off", Command::Overlay(false)),
            ("tool on", Command::Tool(true)),
            ("color-by tool", Command::ColorBy(Some("tool".into()))),
            ("color-by off", Command::ColorBy(None)),
            ("pick 3 40", Command::Pick(3, 40)),
            ("goto 1200", Command::Goto(Goto::Line(1200))),
            ("goto 25%", Command::Goto(Goto::Fraction(0.25))),
            ("goto end", Command::Goto(Goto::End)),
            ("step", Command::Step(1)),
            ("step -3", Command::Step(-3)),
            ("play", Command::Play(true)),
            ("pause", Command::Play(false)),
            ("speed 500", Command::Speed(Some(500.0))),
            ("speed real", Command::Speed(None)),
            ("status", Command::Status),
            ("bench 20", Command::Bench(20)),
            ("help", Command::Help),
            ("quit", Command::Quit),
            ("exit", Command::Quit),
        ];
        for (line, want) in cases {
            assert_eq!(parse(line).unwrap().as_ref(), Some(want), "{line}");
        }
    }

    #[test]
    fn blank_lines_and_comments_are_nothing() {
        for l in ["", "   ", "# a comment", "  # indented"] {
            assert_eq!(parse(l).unwrap(), None, "{l:?}");
        }
    }

    #[test]
    fn bad_input_gets_a_message_naming_the_problem() {
        let cases: &[(&str, &str)] = &[
            ("frobnicate", "unknown command `frobnicate`"),
            ("load", "needs a scene"),
            ("caster", "needs a caster name"),
            ("caster a b", "takes one argument"),
            (
                "precision f16",
                "unknown precision `f16` (expected f32, f64 or adaptive)",
            ),
            ("animate many", "`many` is not a number"),
            ("animate -1", "is not a number"),
            ("eye 1,2", "is not X,Y,Z"),
            ("eye 1,2,x", "is not X,Y,Z"),
            ("eye 1,2,inf", "three finite numbers"),
            ("fovy 0", "is not an angle"),
            ("fovy 200", "is not an angle"),
            ("set workgroup", "is not KEY=VALUE"),
            ("overlay maybe", "is not on or off"),
            ("quit now", "takes no arguments"),
            ("screenshot", "needs a file name"),
            ("color-by blue", "expected one of volume, tool"),
            ("pick 3", "takes X Y"),
            ("goto", "needs a program line"),
            ("goto 120%", "a percentage from 0 to 100"),
            ("goto x", "is not a program line"),
            ("step far", "is not a number of lines"),
            ("speed 0", "is not a positive number"),
            ("play now", "takes no arguments"),
            ("pick -1 2", "takes X Y"),
            ("color-by", "needs volume, tool, line"),
            ("bench 0", "is not a number of frames"),
            ("orbit 1", "takes DX DY"),
            ("pan a 1", "`a` is not a number"),
            ("zoom far", "is not a number of steps"),
            ("bench", "needs a number of frames"),
        ];
        for (line, want) in cases {
            let e = parse(line).unwrap_err();
            assert!(e.0.contains(want), "{line}: {e}");
        }
    }
}
