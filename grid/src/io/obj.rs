//! Wavefront OBJ through `tobj` (f64 positions); every object of the file
//! is merged, polygons are triangulated, materials are ignored.

use super::read::parse_err;
use crate::error::{Location, MeshError};
use crate::Mesh;
use glam::DVec3;
use std::io::{BufRead, Read};
use std::path::Path;

/// Counts the lines `tobj` has consumed, so its errors get a line number.
struct LineCounter<R> {
    inner: R,
    lines: usize,
}

impl<R: Read> Read for LineCounter<R> {
    fn read(&mut self, buf: &mut [u8]) -> std::io::Result<usize> {
        self.inner.read(buf)
    }
}

impl<R: BufRead> BufRead for LineCounter<R> {
    fn fill_buf(&mut self) -> std::io::Result<&[u8]> {
        self.inner.fill_buf()
    }
    fn consume(&mut self, amt: usize) {
        if let Ok(b) = self.inner.fill_buf() {
            self.lines += b[..amt.min(b.len())]
                .iter()
                .filter(|&&c| c == b'\n')
                .count();
        }
        self.inner.consume(amt)
    }
}

pub(super) fn read(path: &Path, bytes: &[u8]) -> Result<Mesh, MeshError> {
    // The reader drops faces of fewer than three vertices without a word.
    for (k, line) in bytes.split(|&b| b == b'\n').enumerate() {
        let line = String::from_utf8_lossy(line);
        let mut words = line.split_whitespace();
        if words.next() == Some("f") {
            let n = words.take_while(|w| !w.starts_with('#')).count();
            if n < 3 {
                return Err(parse_err(
                    path,
                    Location::Line(k + 1),
                    format!("a face needs at least 3 vertices, this one has {n}"),
                ));
            }
        }
    }
    let mut reader = LineCounter {
        inner: bytes,
        lines: 0,
    };
    let opts = tobj::LoadOptions {
        triangulate: true,
        single_index: false,
        ignore_points: true,
        ignore_lines: true,
    };
    let (models, _) =
        tobj::load_obj_buf(&mut reader, &opts, |_| Err(tobj::LoadError::OpenFileFailed)).map_err(
            |e| {
                // The failing line was consumed whole, so the count is its number.
                parse_err(
                    path,
                    Location::Line(reader.lines.max(1)),
                    format!("OBJ: {e}"),
                )
            },
        )?;
    let mut mesh = Mesh::default();
    for m in &models {
        let base = mesh.positions.len() as u32;
        let p = &m.mesh.positions;
        let nv = p.len() / 3;
        mesh.positions
            .extend((0..nv).map(|i| DVec3::new(p[3 * i], p[3 * i + 1], p[3 * i + 2])));
        for t in m.mesh.indices.chunks_exact(3) {
            if t.iter().any(|&i| i as usize >= nv) {
                return Err(parse_err(
                    path,
                    Location::Whole,
                    format!("face index out of range in `{}`", m.name),
                ));
            }
            mesh.triangles.push([t[0] + base, t[1] + base, t[2] + base]);
        }
    }
    Ok(mesh)
}
