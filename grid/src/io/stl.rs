//! STL, binary and ASCII. Triangles arrive as a soup; validation welds
//! identical vertices to recover the topology.

use super::read::parse_err;
use crate::error::{Location, MeshError};
use crate::Mesh;
use glam::DVec3;
use std::path::Path;

pub(super) fn read(path: &Path, bytes: &[u8]) -> Result<Mesh, MeshError> {
    // A binary file's size is fixed by its count; check that first, since
    // binary headers may begin with "solid" too.
    if bytes.len() >= 84 {
        let n = u32::from_le_bytes(bytes[80..84].try_into().unwrap()) as u64;
        if 84 + 50 * n == bytes.len() as u64 {
            return read_binary(bytes, n as usize);
        }
    }
    let looks_ascii = bytes
        .iter()
        .position(|b| !b.is_ascii_whitespace())
        .is_some_and(|i| bytes[i..].starts_with(b"solid"));
    if looks_ascii && std::str::from_utf8(bytes).is_ok() {
        return read_ascii(path, std::str::from_utf8(bytes).unwrap());
    }
    if bytes.len() < 84 {
        return Err(parse_err(
            path,
            Location::Byte(bytes.len() as u64),
            format!(
                "truncated binary STL: {} bytes, the header needs 84",
                bytes.len()
            ),
        ));
    }
    let n = u32::from_le_bytes(bytes[80..84].try_into().unwrap()) as u64;
    let complete = (bytes.len() as u64 - 84) / 50;
    Err(parse_err(
        path,
        Location::Byte(84 + 50 * complete.min(n)),
        format!(
            "binary STL declares {n} triangles ({} bytes) but the file has {} bytes",
            84 + 50 * n,
            bytes.len()
        ),
    ))
}

fn read_binary(bytes: &[u8], n: usize) -> Result<Mesh, MeshError> {
    let mut positions = Vec::with_capacity(3 * n);
    for k in 0..n {
        let rec = &bytes[84 + 50 * k..84 + 50 * (k + 1)];
        for v in 0..3 {
            let o = 12 + 12 * v;
            let f =
                |i: usize| f32::from_le_bytes(rec[o + 4 * i..o + 4 * i + 4].try_into().unwrap());
            positions.push(DVec3::new(f(0) as f64, f(1) as f64, f(2) as f64));
        }
    }
    let triangles = (0..n as u32)
        .map(|i| [3 * i, 3 * i + 1, 3 * i + 2])
        .collect();
    Ok(Mesh::new(positions, triangles))
}

fn read_ascii(path: &Path, text: &str) -> Result<Mesh, MeshError> {
    let mut positions = Vec::new();
    let mut in_facet = 0usize; // vertices seen in the current facet
    let mut facet_line = 0;
    for (ln, line) in text.lines().enumerate() {
        let ln = ln + 1;
        let mut tok = line.split_whitespace();
        let Some(kw) = tok.next() else { continue };
        match kw {
            "solid" | "endsolid" | "outer" | "endloop" => {}
            "facet" => {
                if in_facet != 0 {
                    return Err(parse_err(path, Location::Line(ln), "facet inside a facet"));
                }
                in_facet = 0;
                facet_line = ln;
            }
            "vertex" => {
                let mut c = [0.0; 3];
                for x in &mut c {
                    let t = tok.next().ok_or_else(|| {
                        parse_err(path, Location::Line(ln), "vertex needs 3 coordinates")
                    })?;
                    *x = t.parse::<f64>().map_err(|_| {
                        parse_err(path, Location::Line(ln), format!("bad number `{t}`"))
                    })?;
                }
                if in_facet == 3 {
                    return Err(parse_err(
                        path,
                        Location::Line(ln),
                        "more than 3 vertices in a facet",
                    ));
                }
                positions.push(DVec3::from_array(c));
                in_facet += 1;
            }
            "endfacet" => {
                if in_facet != 3 {
                    return Err(parse_err(
                        path,
                        Location::Line(ln),
                        format!("facet of line {facet_line} has {in_facet} vertices, expected 3"),
                    ));
                }
                in_facet = 0;
            }
            other => {
                return Err(parse_err(
                    path,
                    Location::Line(ln),
                    format!("unexpected `{other}`"),
                ));
            }
        }
    }
    if in_facet != 0 {
        return Err(parse_err(
            path,
            Location::Line(text.lines().count()),
            "unterminated facet",
        ));
    }
    let n = positions.len() as u32 / 3;
    Ok(Mesh::new(
        positions,
        (0..n).map(|i| [3 * i, 3 * i + 1, 3 * i + 2]).collect(),
    ))
}

/// Writes a mesh as binary STL (used by tests and the examples).
pub fn to_binary_stl(mesh: &Mesh) -> Vec<u8> {
    let mut out = vec![0u8; 80];
    out.extend_from_slice(&(mesh.triangles.len() as u32).to_le_bytes());
    for t in &mesh.triangles {
        let [a, b, c] = t.map(|i| mesh.positions[i as usize]);
        let n = (b - a).cross(c - a).normalize_or_zero();
        for v in [n, a, b, c] {
            for x in v.to_array() {
                out.extend_from_slice(&(x as f32).to_le_bytes());
            }
        }
        out.extend_from_slice(&[0, 0]);
    }
    out
}

/// Writes a mesh as ASCII STL.
pub fn to_ascii_stl(mesh: &Mesh) -> String {
    let mut s = String::from("solid mesh\n");
    for t in &mesh.triangles {
        let [a, b, c] = t.map(|i| mesh.positions[i as usize]);
        let n = (b - a).cross(c - a).normalize_or_zero();
        s += &format!("facet normal {} {} {}\n outer loop\n", n.x, n.y, n.z);
        for v in [a, b, c] {
            s += &format!("  vertex {:?} {:?} {:?}\n", v.x, v.y, v.z);
        }
        s += " endloop\nendfacet\n";
    }
    s + "endsolid mesh\n"
}
