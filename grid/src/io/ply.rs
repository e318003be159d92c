//! PLY: ASCII and binary (little and big endian). Vertices need `x`, `y`,
//! `z`; faces a list property `vertex_indices` (or `vertex_index`); polygons
//! are triangulated as fans. Other elements and properties are skipped.

use super::read::parse_err;
use crate::error::{Location, MeshError};
use crate::Mesh;
use glam::DVec3;
use std::path::Path;

#[derive(Clone, Copy, Debug, PartialEq)]
enum Format {
    Ascii,
    Le,
    Be,
}

#[derive(Clone, Copy, Debug, PartialEq)]
enum Ty {
    I8,
    U8,
    I16,
    U16,
    I32,
    U32,
    F32,
    F64,
}

impl Ty {
    fn parse(s: &str) -> Option<Ty> {
        Some(match s {
            "char" | "int8" => Ty::I8,
            "uchar" | "uint8" => Ty::U8,
            "short" | "int16" => Ty::I16,
            "ushort" | "uint16" => Ty::U16,
            "int" | "int32" => Ty::I32,
            "uint" | "uint32" => Ty::U32,
            "float" | "float32" => Ty::F32,
            "double" | "float64" => Ty::F64,
            _ => return None,
        })
    }
    fn size(self) -> usize {
        match self {
            Ty::I8 | Ty::U8 => 1,
            Ty::I16 | Ty::U16 => 2,
            Ty::I32 | Ty::U32 | Ty::F32 => 4,
            Ty::F64 => 8,
        }
    }
}

#[derive(Debug)]
enum Prop {
    Scalar(String, Ty),
    List(String, Ty, Ty),
}

#[derive(Debug)]
struct Element {
    name: String,
    count: u64,
    props: Vec<Prop>,
}

pub(super) fn read(path: &Path, bytes: &[u8]) -> Result<Mesh, MeshError> {
    let err = |at, m: String| parse_err(path, at, m);
    // Header: ASCII lines up to "end_header".
    let mut pos = 0usize;
    let mut line_no = 0usize;
    let mut next_line = |pos: &mut usize| -> Option<(usize, String)> {
        if *pos >= bytes.len() {
            return None;
        }
        let end = bytes[*pos..]
            .iter()
            .position(|&b| b == b'\n')
            .map_or(bytes.len(), |e| *pos + e);
        let l = String::from_utf8_lossy(&bytes[*pos..end])
            .trim_end_matches('\r')
            .to_string();
        *pos = (end + 1).min(bytes.len());
        line_no += 1;
        Some((line_no, l))
    };
    match next_line(&mut pos) {
        Some((_, l)) if l.trim() == "ply" => {}
        _ => {
            return Err(err(
                Location::Line(1),
                "not a PLY file (no `ply` magic)".into(),
            ))
        }
    }
    let mut format = None;
    let mut elements: Vec<Element> = Vec::new();
    loop {
        let Some((ln, l)) = next_line(&mut pos) else {
            return Err(err(Location::Whole, "header has no `end_header`".into()));
        };
        let t: Vec<&str> = l.split_whitespace().collect();
        match t.first().copied() {
            None | Some("comment") | Some("obj_info") => {}
            Some("format") => {
                format = Some(match (t.get(1).copied(), t.get(2).copied()) {
                    (Some("ascii"), Some("1.0")) => Format::Ascii,
                    (Some("binary_little_endian"), Some("1.0")) => Format::Le,
                    (Some("binary_big_endian"), Some("1.0")) => Format::Be,
                    _ => return Err(err(Location::Line(ln), format!("unsupported format `{l}`"))),
                })
            }
            Some("element") => {
                let (Some(name), Some(count)) =
                    (t.get(1), t.get(2).and_then(|c| c.parse::<u64>().ok()))
                else {
                    return Err(err(Location::Line(ln), format!("bad element line `{l}`")));
                };
                elements.push(Element {
                    name: name.to_string(),
                    count,
                    props: Vec::new(),
                });
            }
            Some("property") => {
                let Some(el) = elements.last_mut() else {
                    return Err(err(
                        Location::Line(ln),
                        "property before any element".into(),
                    ));
                };
                let bad = || err(Location::Line(ln), format!("unsupported property `{l}`"));
                if t.get(1) == Some(&"list") {
                    let (Some(c), Some(i), Some(n)) = (
                        t.get(2).and_then(|s| Ty::parse(s)),
                        t.get(3).and_then(|s| Ty::parse(s)),
                        t.get(4),
                    ) else {
                        return Err(bad());
                    };
                    if matches!(c, Ty::F32 | Ty::F64) {
                        return Err(bad());
                    }
                    el.props.push(Prop::List(n.to_string(), c, i));
                } else {
                    let (Some(ty), Some(n)) = (t.get(1).and_then(|s| Ty::parse(s)), t.get(2))
                    else {
                        return Err(bad());
                    };
                    el.props.push(Prop::Scalar(n.to_string(), ty));
                }
            }
            Some("end_header") => break,
            Some(_) => {
                return Err(err(
                    Location::Line(ln),
                    format!("unknown header line `{l}`"),
                ))
            }
        }
    }
    let format =
        format.ok_or_else(|| err(Location::Whole, "header has no `format` line".into()))?;
    let header_lines = line_no;
    let mut src = match format {
        Format::Ascii => Source::Ascii {
            toks: Vec::new(),
            lines: std::str::from_utf8(&bytes[pos..])
                .map_err(|e| {
                    err(
                        Location::Byte((pos + e.valid_up_to()) as u64),
                        "body is not UTF-8".into(),
                    )
                })?
                .lines()
                .enumerate(),
            line_base: header_lines,
            line: header_lines,
        },
        Format::Le | Format::Be => Source::Binary {
            bytes,
            pos,
            be: format == Format::Be,
        },
    };
    let mut positions: Vec<DVec3> = Vec::new();
    let mut triangles: Vec<[u32; 3]> = Vec::new();
    let mut seen_vertex = false;
    for el in &elements {
        // Never reserve by an untrusted count: each record takes at least one
        // byte, so a count beyond the remaining bytes is an error.
        if el.count > src.remaining() as u64 {
            return Err(err(
                src.location(),
                format!(
                    "element `{}` declares {} records but the file ends sooner",
                    el.name, el.count
                ),
            ));
        }
        let is_vertex = el.name == "vertex";
        let is_face = el.name == "face";
        let xyz: Vec<Option<usize>> = ["x", "y", "z"]
            .iter()
            .map(|n| {
                el.props
                    .iter()
                    .position(|p| matches!(p, Prop::Scalar(m, _) if m == n))
            })
            .collect();
        if is_vertex {
            if xyz.iter().any(Option::is_none) {
                return Err(err(
                    Location::Whole,
                    "vertex element lacks x, y or z".into(),
                ));
            }
            seen_vertex = true;
            positions.reserve(el.count.min(1 << 20) as usize);
        }
        let idx_prop = el.props.iter().position(
            |p| matches!(p, Prop::List(n, ..) if n == "vertex_indices" || n == "vertex_index"),
        );
        if is_face && idx_prop.is_none() {
            return Err(err(
                Location::Whole,
                "face element lacks vertex_indices".into(),
            ));
        }
        let mut poly: Vec<u32> = Vec::new();
        // An element without properties occupies no bytes: nothing to read.
        let records = if el.props.is_empty() { 0 } else { el.count };
        for _ in 0..records {
            let mut p = [0.0; 3];
            for (k, prop) in el.props.iter().enumerate() {
                match prop {
                    Prop::Scalar(_, ty) => {
                        let v = src.scalar(*ty, path)?;
                        if let Some(a) = xyz.iter().position(|x| *x == Some(k)) {
                            p[a] = v;
                        }
                    }
                    Prop::List(_, cty, ity) => {
                        let n = src.scalar(*cty, path)?;
                        if n < 0.0 || n as usize > src.remaining() {
                            return Err(err(src.location(), format!("bad list length {n}")));
                        }
                        poly.clear();
                        for _ in 0..n as usize {
                            let i = src.scalar(*ity, path)?;
                            if i < 0.0 || i > u32::MAX as f64 || i.fract() != 0.0 {
                                return Err(err(src.location(), format!("bad vertex index {i}")));
                            }
                            poly.push(i as u32);
                        }
                        if is_face && Some(k) == idx_prop {
                            if poly.len() < 3 {
                                return Err(err(
                                    src.location(),
                                    "face with fewer than 3 vertices".into(),
                                ));
                            }
                            for w in 1..poly.len() - 1 {
                                triangles.push([poly[0], poly[w], poly[w + 1]]);
                            }
                        }
                    }
                }
            }
            if is_vertex {
                positions.push(DVec3::from_array(p));
            }
        }
    }
    if !seen_vertex {
        return Err(err(Location::Whole, "no vertex element".into()));
    }
    if let Some(t) = triangles
        .iter()
        .find(|t| t.iter().any(|&i| i as usize >= positions.len()))
    {
        return Err(err(
            Location::Whole,
            format!("face {t:?} indexes past the {} vertices", positions.len()),
        ));
    }
    Ok(Mesh::new(positions, triangles))
}

enum Source<'a> {
    Ascii {
        toks: Vec<&'a str>,
        lines: std::iter::Enumerate<std::str::Lines<'a>>,
        line_base: usize,
        line: usize,
    },
    Binary {
        bytes: &'a [u8],
        pos: usize,
        be: bool,
    },
}

impl Source<'_> {
    fn remaining(&self) -> usize {
        match self {
            // ASCII values take at least 2 bytes ("0 "); a bound is enough.
            Source::Ascii { .. } => usize::MAX / 2,
            Source::Binary { bytes, pos, .. } => bytes.len() - pos,
        }
    }
    fn location(&self) -> Location {
        match self {
            Source::Ascii { line, .. } => Location::Line(*line),
            Source::Binary { pos, .. } => Location::Byte(*pos as u64),
        }
    }
    fn scalar(&mut self, ty: Ty, path: &Path) -> Result<f64, MeshError> {
        match self {
            Source::Ascii {
                toks,
                lines,
                line_base,
                line,
            } => {
                while toks.is_empty() {
                    let Some((i, l)) = lines.next() else {
                        return Err(parse_err(
                            path,
                            Location::Line(*line),
                            "unexpected end of file",
                        ));
                    };
                    *line = *line_base + i + 1;
                    toks.extend(l.split_whitespace().rev());
                }
                let t = toks.pop().unwrap();
                t.parse::<f64>().map_err(|_| {
                    parse_err(path, Location::Line(*line), format!("bad number `{t}`"))
                })
            }
            Source::Binary { bytes, pos, be } => {
                let n = ty.size();
                if *pos + n > bytes.len() {
                    return Err(parse_err(
                        path,
                        Location::Byte(*pos as u64),
                        "unexpected end of file",
                    ));
                }
                let mut b = [0u8; 8];
                b[..n].copy_from_slice(&bytes[*pos..*pos + n]);
                if *be {
                    b[..n].reverse();
                }
                *pos += n;
                Ok(match ty {
                    Ty::I8 => b[0] as i8 as f64,
                    Ty::U8 => b[0] as f64,
                    Ty::I16 => i16::from_le_bytes([b[0], b[1]]) as f64,
                    Ty::U16 => u16::from_le_bytes([b[0], b[1]]) as f64,
                    Ty::I32 => i32::from_le_bytes(b[..4].try_into().unwrap()) as f64,
                    Ty::U32 => u32::from_le_bytes(b[..4].try_into().unwrap()) as f64,
                    Ty::F32 => f32::from_le_bytes(b[..4].try_into().unwrap()) as f64,
                    Ty::F64 => f64::from_le_bytes(b),
                })
            }
        }
    }
}
