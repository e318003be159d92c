//! glTF 2.0 (`.gltf` with external or data-URI buffers, and binary `.glb`):
//! every triangle primitive of every mesh reachable from the default scene
//! (or of all root nodes when there is none), with its node transform.

use super::read::parse_err;
use crate::error::{Location, MeshError};
use crate::Mesh;
use glam::{DMat4, DVec3, Mat4};
use gltf::accessor::{DataType, Dimensions};
use std::path::Path;

pub(super) fn read(path: &Path, bytes: &[u8]) -> Result<Mesh, MeshError> {
    let err = |m: String| parse_err(path, Location::Whole, m);
    // The GLB header's length is subtracted from without a check inside
    // the glTF crate (a length under 12 overflowed): checked here.
    if bytes.starts_with(b"glTF") {
        let length = bytes
            .get(8..12)
            .map(|b| u32::from_le_bytes([b[0], b[1], b[2], b[3]]) as usize);
        if !length.is_some_and(|n| (12..=bytes.len()).contains(&n)) {
            return Err(err(format!(
                "GLB header: length {length:?} is not between 12 and the file's {} bytes",
                bytes.len()
            )));
        }
    }
    let gltf =
        gltf::Gltf::from_slice_without_validation(bytes).map_err(|e| err(format!("glTF: {e}")))?;
    validate(gltf.document.as_json()).map_err(&err)?;
    let mut buffers: Vec<Vec<u8>> = Vec::new();
    for b in gltf.document.buffers() {
        let data = match b.source() {
            gltf::buffer::Source::Bin => gltf.blob.clone().ok_or_else(|| {
                err(format!(
                    "buffer {} refers to a missing GLB binary chunk",
                    b.index()
                ))
            })?,
            gltf::buffer::Source::Uri(uri) => {
                if let Some(rest) = uri.strip_prefix("data:") {
                    let (_, payload) = rest.split_once(";base64,").ok_or_else(|| {
                        err(format!(
                            "buffer {}: only base64 data URIs are supported",
                            b.index()
                        ))
                    })?;
                    base64_decode(payload)
                        .ok_or_else(|| err(format!("buffer {}: bad base64 data", b.index())))?
                } else {
                    let p = path
                        .parent()
                        .unwrap_or(Path::new("."))
                        .join(percent_decode(uri));
                    super::read::read_input(&p).map_err(|e| {
                        err(format!(
                            "buffer {}: cannot read `{}`: {e}",
                            b.index(),
                            p.display()
                        ))
                    })?
                }
            }
        };
        if data.len() < b.length() {
            return Err(err(format!(
                "buffer {} holds {} bytes, fewer than the declared {}",
                b.index(),
                data.len(),
                b.length()
            )));
        }
        buffers.push(data);
    }
    let mut mesh = Mesh::default();
    let roots: Vec<gltf::Node> = match gltf
        .document
        .default_scene()
        .or_else(|| gltf.document.scenes().next())
    {
        Some(s) => s.nodes().collect(),
        None => gltf.document.nodes().collect(),
    };
    // Primitives without faces (points, lines) are skipped; a file of
    // nothing else is an error naming them.
    let mut skipped: Vec<String> = Vec::new();
    let mut stack: Vec<(gltf::Node, DMat4, u32)> =
        roots.into_iter().map(|n| (n, DMat4::IDENTITY, 0)).collect();
    while let Some((node, parent, depth)) = stack.pop() {
        if depth > 256 {
            return Err(err("node hierarchy deeper than 256 (a cycle?)".into()));
        }
        let local = Mat4::from_cols_array_2d(&node.transform().matrix()).as_dmat4();
        let m = parent * local;
        if let Some(gm) = node.mesh() {
            for prim in gm.primitives() {
                use gltf::mesh::Mode;
                let mode = prim.mode();
                if !matches!(
                    mode,
                    Mode::Triangles | Mode::TriangleStrip | Mode::TriangleFan
                ) {
                    skipped.push(format!(
                        "mesh {} primitive {}: {mode:?}",
                        gm.index(),
                        prim.index()
                    ));
                    continue;
                }
                let Some(acc) = prim.get(&gltf::Semantic::Positions) else {
                    continue;
                };
                check_accessor(&acc, &buffers).map_err(&err)?;
                check_type(&acc, "POSITION", &[DataType::F32], Dimensions::Vec3).map_err(&err)?;
                if let Some(ia) = prim.indices() {
                    check_accessor(&ia, &buffers).map_err(&err)?;
                    check_type(
                        &ia,
                        "index",
                        &[DataType::U8, DataType::U16, DataType::U32],
                        Dimensions::Scalar,
                    )
                    .map_err(&err)?;
                }
                let reader = prim.reader(|b| buffers.get(b.index()).map(|v| &v[..]));
                let base = mesh.positions.len() as u32;
                let pos: Vec<[f32; 3]> = reader
                    .read_positions()
                    .ok_or_else(|| err(format!("mesh {}: positions cannot be read", gm.index())))?
                    .collect();
                let n = pos.len() as u32;
                mesh.positions.extend(
                    pos.iter()
                        .map(|p| m.transform_point3(DVec3::from_array(p.map(f64::from)))),
                );
                let idx: Vec<u32> = match reader.read_indices() {
                    Some(i) => i.into_u32().collect(),
                    None => (0..n).collect(),
                };
                // Strips and fans as lists (glTF 2.0 §3.7.2.1's orders).
                let idx: Vec<u32> = match mode {
                    Mode::TriangleStrip => (0..idx.len().saturating_sub(2))
                        .flat_map(|i| {
                            let (b, c) = if i % 2 == 0 { (1, 2) } else { (2, 1) };
                            [idx[i], idx[i + b], idx[i + c]]
                        })
                        .collect(),
                    Mode::TriangleFan => (1..idx.len().saturating_sub(1))
                        .flat_map(|i| [idx[i], idx[i + 1], idx[0]])
                        .collect(),
                    _ => idx,
                };
                if !idx.len().is_multiple_of(3) {
                    return Err(err(format!(
                        "mesh {}: index count not a multiple of 3",
                        gm.index()
                    )));
                }
                for t in idx.chunks_exact(3) {
                    if t.iter().any(|&i| i >= n) {
                        return Err(err(format!("mesh {}: index out of range", gm.index())));
                    }
                    let mut tri = [t[0] + base, t[1] + base, t[2] + base];
                    if m.determinant() < 0.0 {
                        tri.swap(1, 2);
                    }
                    mesh.triangles.push(tri);
                }
            }
        }
        for c in node.children() {
            stack.push((c, m, depth + 1));
        }
    }
    if mesh.triangles.is_empty() && !skipped.is_empty() {
        return Err(err(format!(
            "no triangle primitive, only points or lines ({})",
            skipped.join(", ")
        )));
    }
    Ok(mesh)
}

/// The glTF crate's validation, after the check it lacks: its hook for
/// POSITION indexes the accessors without a bound (a primitive naming a
/// missing accessor panicked inside it).
fn validate(root: &gltf::json::Root) -> Result<(), String> {
    use gltf::json::validation::Validate;
    let n = root.accessors.len();
    for (m, mesh) in root.meshes.iter().enumerate() {
        for (p, prim) in mesh.primitives.iter().enumerate() {
            let bad = prim
                .attributes
                .values()
                .chain(prim.indices.as_ref())
                .find(|a| a.value() >= n);
            if let Some(a) = bad {
                return Err(format!(
                    "glTF: mesh {m} primitive {p} names accessor {}, but there are {n}",
                    a.value()
                ));
            }
        }
    }
    let mut errors = Vec::new();
    root.validate(root, gltf::json::Path::new, &mut |path, error| {
        errors.push(format!("{}: {error}", path()))
    });
    if errors.is_empty() {
        Ok(())
    } else {
        Err(format!("glTF: invalid: {}", errors.join(", ")))
    }
}

/// Rejects accessors of a type the reader would misread (the glTF crate
/// reads positions as f32 VEC3 whatever they are, and panics on indices of
/// signed or float types).
fn check_type(
    acc: &gltf::Accessor,
    what: &str,
    types: &[DataType],
    dims: Dimensions,
) -> Result<(), String> {
    if types.contains(&acc.data_type()) && acc.dimensions() == dims && !acc.normalized() {
        return Ok(());
    }
    let norm = if acc.normalized() { "normalized " } else { "" };
    Err(format!(
        "{what} accessor {} is {:?} of {norm}{:?}; supported: {dims:?} of {}",
        acc.index(),
        acc.dimensions(),
        acc.data_type(),
        types
            .iter()
            .map(|t| format!("{t:?}"))
            .collect::<Vec<_>>()
            .join(", ")
    ))
}

/// Rejects accessors whose data lies outside their buffer (the reader would
/// otherwise stop short or panic).
fn check_accessor(acc: &gltf::Accessor, buffers: &[Vec<u8>]) -> Result<(), String> {
    let Some(view) = acc.view() else {
        return Err(format!(
            "accessor {} has no buffer view (sparse accessors are not supported)",
            acc.index()
        ));
    };
    let buf = buffers
        .get(view.buffer().index())
        .ok_or_else(|| format!("accessor {}: missing buffer", acc.index()))?;
    let elem = acc.size();
    let stride = view.stride().unwrap_or(elem);
    // Counts and offsets are the file's claims: checked arithmetic.
    let need = match acc.count() {
        0 => Some(0),
        n => stride
            .checked_mul(n - 1)
            .and_then(|s| s.checked_add(acc.offset()))
            .and_then(|s| s.checked_add(elem)),
    };
    let view_end = view.offset().checked_add(view.length());
    match (need, view_end) {
        (Some(need), Some(end)) if need <= view.length() && end <= buf.len() => Ok(()),
        _ => Err(format!("accessor {} reaches past its buffer", acc.index())),
    }
}

fn percent_decode(s: &str) -> String {
    let b = s.as_bytes();
    let mut out = Vec::with_capacity(b.len());
    let mut i = 0;
    while i < b.len() {
        if b[i] == b'%' && i + 2 < b.len() {
            let hex = |c: u8| (c as char).to_digit(16);
            if let (Some(h), Some(l)) = (hex(b[i + 1]), hex(b[i + 2])) {
                out.push((h * 16 + l) as u8);
                i += 3;
                continue;
            }
        }
        out.push(b[i]);
        i += 1;
    }
    String::from_utf8_lossy(&out).into_owned()
}

/// Standard base64 (RFC 4648) with optional padding; `None` on bad input.
fn base64_decode(s: &str) -> Option<Vec<u8>> {
    let mut out = Vec::with_capacity(s.len() / 4 * 3);
    let (mut acc, mut bits) = (0u32, 0u32);
    for c in s.bytes().filter(|c| !c.is_ascii_whitespace()) {
        let v = match c {
            b'A'..=b'Z' => c - b'A',
            b'a'..=b'z' => c - b'a' + 26,
            b'0'..=b'9' => c - b'0' + 52,
            b'+' => 62,
            b'/' => 63,
            b'=' => break,
            _ => return None,
        } as u32;
        acc = (acc << 6) | v;
        bits += 6;
        if bits >= 8 {
            bits -= 8;
            out.push((acc >> bits) as u8);
        }
    }
    Some(out)
}

#[cfg(test)]
mod tests {
    #[test]
    fn base64_round_trip() {
        assert_eq!(super::base64_decode("aGVsbG8=").unwrap(), b"hello");
        assert_eq!(super::base64_decode("aGVsbG8").unwrap(), b"hello");
        assert!(super::base64_decode("a$").is_none());
        assert_eq!(super::percent_decode("a%20b.bin"), "a b.bin");
    }
}
