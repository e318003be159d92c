//! Tool tables: the TOML table of this crate and LinuxCNC's `.tbl`.
//!
//! ```toml
//! units = "mm"          # or "in": the units of this file's numbers
//! [[tool]]
//! number = 1
//! shape = "flat"        # flat | ball | bull | vee
//! diameter = 6.35
//! length = 40
//! corner_radius = 1.0   # bull only
//! angle = 90            # vee only: the included angle, degrees
//! ```
//!
//! A LinuxCNC table line is `T1 P1 D6.35 Z40 ;comment` (diameter `D`,
//! length `Z`; units as the `units` argument says, since the file does
//! not): every tool a flat end mill, unless its comment names a shape
//! (`ball`, `bull R1.0`, `vee 90`). Lengths and diameters are in mm here.

use crate::JobError;
use serde::Deserialize;
use std::collections::BTreeMap;
use std::path::Path;

/// The shape of a tool's cutting end; every tool is a solid of revolution
/// about its axis from its tip up to its length.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Shape {
    /// Flat end mill: a cylinder.
    Flat,
    /// Ball end mill: a hemisphere of the tool's radius under a cylinder.
    Ball,
    /// Bull nose: a flat bottom with a rounded corner of this radius (mm).
    Bull {
        /// Corner radius, mm, 0 < r ≤ radius.
        corner_radius: f64,
    },
    /// V-bit: a cone of this included angle (degrees) under a cylinder.
    Vee {
        /// Included angle, degrees, 0 < a < 180.
        angle_deg: f64,
    },
}

/// One tool, in mm.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Tool {
    /// The tool number programs select with `T`.
    pub number: u32,
    /// Its end.
    pub shape: Shape,
    /// Diameter, mm.
    pub diameter: f64,
    /// Length from the tip up (the part of the tool that can cut or
    /// collide), mm.
    pub length: f64,
}

impl Tool {
    /// Checks the tool's numbers; `source` names the table in the error.
    pub fn check(&self, source: &str) -> Result<(), JobError> {
        let bad = |m: String| JobError::Tools {
            source_name: source.to_string(),
            line: None,
            message: format!("tool {}: {m}", self.number),
        };
        let r = self.diameter / 2.0;
        if !(self.diameter.is_finite() && self.diameter > 0.0) {
            return Err(bad(format!("diameter {} is not positive", self.diameter)));
        }
        if !(self.length.is_finite() && self.length > 0.0) {
            return Err(bad(format!("length {} is not positive", self.length)));
        }
        match self.shape {
            Shape::Ball if self.length < r => {
                return Err(bad(format!(
                    "a ball end mill needs a length of at least its radius {r}"
                )))
            }
            Shape::Bull { corner_radius: c } if !(c > 0.0 && c <= r) => {
                return Err(bad(format!(
                    "corner radius {c} outside (0, {r}] (the tool's radius)"
                )))
            }
            Shape::Bull { corner_radius: c } if self.length < c => {
                return Err(bad(format!(
                    "a bull nose needs a length of at least its corner radius {c}"
                )))
            }
            Shape::Vee { angle_deg: a } if !(a > 0.0 && a < 180.0) => {
                return Err(bad(format!("angle {a} outside (0, 180) degrees")))
            }
            _ => {}
        }
        Ok(())
    }
}

/// Tools by number.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct ToolTable {
    /// The tools, by number.
    pub tools: BTreeMap<u32, Tool>,
}

impl ToolTable {
    /// The tool `number`.
    pub fn get(&self, number: u32) -> Option<&Tool> {
        self.tools.get(&number)
    }

    /// Reads a table: `.tbl` as LinuxCNC's format (numbers in `units`,
    /// "mm" or "in"), anything else as this crate's TOML.
    pub fn load(path: &Path, tbl_units: &str) -> Result<Self, JobError> {
        let text = grid::io::read_input_text(path).map_err(|source| JobError::Io {
            path: path.to_path_buf(),
            source,
        })?;
        let name = path.display().to_string();
        if path
            .extension()
            .is_some_and(|e| e.eq_ignore_ascii_case("tbl"))
        {
            Self::from_tbl(&name, &text, tbl_units)
        } else {
            Self::from_toml(&name, &text)
        }
    }

    /// Parses this crate's TOML table.
    pub fn from_toml(source: &str, text: &str) -> Result<Self, JobError> {
        #[derive(Deserialize)]
        #[serde(deny_unknown_fields)]
        struct File {
            units: Option<String>,
            #[serde(default)]
            tool: Vec<Entry>,
        }
        #[derive(Deserialize)]
        #[serde(deny_unknown_fields)]
        struct Entry {
            number: u32,
            shape: String,
            diameter: f64,
            length: f64,
            corner_radius: Option<f64>,
            angle: Option<f64>,
        }
        let err = |line: Option<usize>, message: String| JobError::Tools {
            source_name: source.to_string(),
            line,
            message,
        };
        let file: File = toml::from_str(text).map_err(|e| {
            let line = e
                .span()
                .map(|s| text[..s.start.min(text.len())].matches('\n').count() + 1);
            err(line, e.message().to_string())
        })?;
        let scale = units_scale(file.units.as_deref().unwrap_or("mm"))
            .ok_or_else(|| err(None, format!("units {:?}: \"mm\" or \"in\"", file.units)))?;
        if file.tool.is_empty() {
            return Err(err(None, "no [[tool]] entries".into()));
        }
        let mut table = ToolTable::default();
        for e in file.tool {
            let extra = |k: &str| {
                err(
                    None,
                    format!(
                        "tool {}: `{k}` does not apply to shape {:?}",
                        e.number, e.shape
                    ),
                )
            };
            let shape = match e.shape.as_str() {
                "flat" | "ball" if e.corner_radius.is_some() => return Err(extra("corner_radius")),
                "flat" | "ball" | "bull" if e.angle.is_some() => return Err(extra("angle")),
                "vee" if e.corner_radius.is_some() => return Err(extra("corner_radius")),
                "flat" => Shape::Flat,
                "ball" => Shape::Ball,
                "bull" => Shape::Bull {
                    corner_radius: e.corner_radius.ok_or_else(|| {
                        err(
                            None,
                            format!("tool {}: a bull nose needs corner_radius", e.number),
                        )
                    })? * scale,
                },
                "vee" => Shape::Vee {
                    angle_deg: e.angle.ok_or_else(|| {
                        err(
                            None,
                            format!("tool {}: a V-bit needs angle (degrees)", e.number),
                        )
                    })?,
                },
                other => {
                    return Err(err(
                        None,
                        format!(
                            "tool {}: shape {other:?}: flat, ball, bull or vee",
                            e.number
                        ),
                    ))
                }
            };
            let tool = Tool {
                number: e.number,
                shape,
                diameter: e.diameter * scale,
                length: e.length * scale,
            };
            tool.check(source)?;
            if table.tools.insert(e.number, tool).is_some() {
                return Err(err(None, format!("tool {} listed twice", e.number)));
            }
        }
        Ok(table)
    }

    /// Parses a LinuxCNC tool table (`T P D Z` words, `;` comments).
    pub fn from_tbl(source: &str, text: &str, units: &str) -> Result<Self, JobError> {
        let scale = units_scale(units).ok_or_else(|| JobError::Tools {
            source_name: source.to_string(),
            line: None,
            message: format!("units {units:?}: \"mm\" or \"in\""),
        })?;
        let mut table = ToolTable::default();
        for (n, raw) in text.lines().enumerate() {
            let err = |message: String| JobError::Tools {
                source_name: source.to_string(),
                line: Some(n + 1),
                message,
            };
            let (body, comment) = raw.split_once(';').unwrap_or((raw, ""));
            if body.trim().is_empty() {
                continue;
            }
            let (mut number, mut diameter, mut length) = (None, None, None);
            for w in body.split_whitespace() {
                let (letter, value) = w.split_at(1);
                let v: f64 = value
                    .parse()
                    .map_err(|_| err(format!("`{w}`: not a number after {letter}")))?;
                match letter.to_ascii_uppercase().as_str() {
                    "T" => number = Some(v),
                    "D" => diameter = Some(v * scale),
                    "Z" => length = Some(v * scale),
                    // Pocket, offsets of other axes, orientation: not the
                    // tool's shape.
                    _ => {}
                }
            }
            let number = number.ok_or_else(|| err("no T word".into()))?;
            if number < 0.0 || number.fract() != 0.0 || number > u32::MAX as f64 {
                return Err(err(format!("tool number {number} is not a whole number")));
            }
            let number = number as u32;
            let diameter =
                diameter.ok_or_else(|| err(format!("tool {number}: no diameter (D)")))?;
            let length = length
                .filter(|&z| z > 0.0)
                .ok_or_else(|| err(format!("tool {number}: no positive length (Z) to sweep")))?;
            let c = comment.to_ascii_lowercase();
            let number_after = |key: &str| {
                c.split_once(key).and_then(|(_, rest)| {
                    rest.trim_start()
                        .trim_start_matches(['r', 'R', '='])
                        .split(|ch: char| !(ch.is_ascii_digit() || ch == '.'))
                        .next()
                        .and_then(|s| s.parse::<f64>().ok())
                })
            };
            let shape = if c.contains("ball") {
                Shape::Ball
            } else if c.contains("bull") {
                Shape::Bull {
                    corner_radius: number_after("bull").ok_or_else(|| {
                        err(format!(
                            "tool {number}: `bull` needs its corner radius (`bull R1.0`)"
                        ))
                    })? * scale,
                }
            } else if c.contains("vee") || c.contains("v-bit") {
                Shape::Vee {
                    angle_deg: number_after(if c.contains("vee") { "vee" } else { "v-bit" })
                        .ok_or_else(|| {
                            err(format!("tool {number}: a V-bit needs its angle (`vee 90`)"))
                        })?,
                }
            } else {
                Shape::Flat
            };
            let tool = Tool {
                number,
                shape,
                diameter,
                length,
            };
            tool.check(source).map_err(|e| err(e.to_string()))?;
            if table.tools.insert(number, tool).is_some() {
                return Err(err(format!("tool {number} listed twice")));
            }
        }
        if table.tools.is_empty() {
            return Err(JobError::Tools {
                source_name: source.to_string(),
                line: None,
                message: "no tools".into(),
            });
        }
        Ok(table)
    }
}

fn units_scale(units: &str) -> Option<f64> {
    match units {
        "mm" => Some(1.0),
        "in" | "inch" => Some(25.4),
        _ => None,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn toml_table_in_inches_and_every_shape() {
        let t = ToolTable::from_toml(
            "t.toml",
            r#"
units = "in"
[[tool]]
number = 1
shape = "flat"
diameter = 0.25
length = 1.5
[[tool]]
number = 2
shape = "bull"
diameter = 0.5
length = 2
corner_radius = 0.0625
[[tool]]
number = 3
shape = "vee"
diameter = 0.5
length = 1
angle = 60
[[tool]]
number = 4
shape = "ball"
diameter = 0.125
length = 1
"#,
        )
        .unwrap();
        assert_eq!(t.get(1).unwrap().diameter, 6.35);
        assert!((t.get(1).unwrap().length - 38.1).abs() < 1e-12);
        assert_eq!(
            t.get(2).unwrap().shape,
            Shape::Bull {
                corner_radius: 1.5875
            }
        );
        assert_eq!(t.get(3).unwrap().shape, Shape::Vee { angle_deg: 60.0 });
        assert_eq!(t.get(4).unwrap().shape, Shape::Ball);
    }

    #[test]
    fn bad_toml_tables_are_refused_with_a_reason() {
        for (text, says) in [
            ("[[tool]]\nnumber = 1\nshape = \"flat\"\ndiameter = 6\n", "length"),
            ("[[tool]]\nnumber = 1\nshape = \"drill\"\ndiameter = 6\nlength = 9\n", "shape"),
            ("[[tool]]\nnumber = 1\nshape = \"bull\"\ndiameter = 6\nlength = 9\n", "corner_radius"),
            ("[[tool]]\nnumber = 1\nshape = \"bull\"\ndiameter = 6\nlength = 9\ncorner_radius = 4\n", "corner radius"),
            ("[[tool]]\nnumber = 1\nshape = \"flat\"\ndiameter = -6\nlength = 9\n", "diameter"),
            ("[[tool]]\nnumber = 1\nshape = \"flat\"\ndiameter = 6\nlength = 9\nangle = 90\n", "angle"),
            ("[[tool]]\nnumber = 1\nshape = \"vee\"\ndiameter = 6\nlength = 9\nangle = 180\n", "angle"),
            ("units = \"cm\"\n[[tool]]\nnumber = 1\nshape = \"flat\"\ndiameter = 6\nlength = 9\n", "units"),
            ("units = \"mm\"\n", "no [[tool]]"),
            ("[[tool]]\nnumber = 1\nshape = \"flat\"\ndiameter = 6\nlength = 9\n[[tool]]\nnumber = 1\nshape = \"flat\"\ndiameter = 6\nlength = 9\n", "twice"),
            ("[[tool]]\nnumber = 1\nshape = \"flat\"\ndiameter = 6\nlength = 9\ncolour = 3\n", "colour"),
        ] {
            let e = ToolTable::from_toml("t.toml", text).unwrap_err().to_string();
            assert!(e.contains(says) && e.starts_with("t.toml"), "{text}: {e}");
        }
    }

    #[test]
    fn linuxcnc_table_with_shapes_in_comments() {
        let t = ToolTable::from_tbl(
            "tool.tbl",
            "T1 P1 D6.35 Z40 ;1/4 end mill\nT2 P2 D3 Z+25.0 ; ball nose\n\nT3 P3 X0 Z30 D10 ;bull R1.5\nT4 P4 D12 Z20 ; vee 90 engraver\n",
            "mm",
        )
        .unwrap();
        assert_eq!(t.get(1).unwrap().shape, Shape::Flat);
        assert_eq!(t.get(2).unwrap().shape, Shape::Ball);
        assert_eq!(t.get(3).unwrap().shape, Shape::Bull { corner_radius: 1.5 });
        assert_eq!(t.get(4).unwrap().shape, Shape::Vee { angle_deg: 90.0 });
        assert_eq!(t.get(2).unwrap().length, 25.0);
        let e = ToolTable::from_tbl("tool.tbl", "T1 P1 D6 ;no length\n", "mm").unwrap_err();
        assert_eq!(
            e.to_string(),
            "tool.tbl:1: tool 1: no positive length (Z) to sweep"
        );
        let e = ToolTable::from_tbl("tool.tbl", "T1 P1 Dx Z3\n", "mm").unwrap_err();
        assert!(e.to_string().starts_with("tool.tbl:1: `Dx`"), "{e}");
    }
}
