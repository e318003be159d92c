//! File formats, kept at the edge of the crate: mesh readers (STL, PLY,
//! OBJ, glTF/GLB), the TOML scene description, PNG and OpenEXR output.
//!
//! Readers never panic on malformed input and never allocate by an
//! untrusted count: a count is checked against the bytes that remain before
//! anything is reserved.

mod gltf;
pub mod image;
mod obj;
mod ply;
pub mod scene_file;
mod stl;

use crate::error::{Location, MeshError};
use crate::Mesh;
use std::path::Path;

pub use image::{read_exr, write_exr, write_exr_channels, write_png, write_png16};
pub use scene_file::{load_scene_file, JobSpec, SceneFile};
pub use stl::{to_ascii_stl, to_binary_stl};

/// Reads a mesh file, choosing the format by extension (`.stl`, `.ply`,
/// `.obj`, `.gltf`, `.glb`, case-insensitive). All primitives / objects of
/// the file are merged into one mesh. The mesh is not yet validated: see
/// [`Mesh::validate`] (the [`crate::Scene`] methods validate).
pub fn load_mesh(path: &Path) -> Result<Mesh, MeshError> {
    let ext = path
        .extension()
        .and_then(|e| e.to_str())
        .map(str::to_ascii_lowercase)
        .unwrap_or_default();
    match ext.as_str() {
        "stl" => stl::read(path, &read_file(path)?),
        "ply" => ply::read(path, &read_file(path)?),
        "obj" => obj::read(path),
        "gltf" | "glb" => gltf::read(path, &read_file(path)?),
        _ => Err(MeshError::UnknownFormat {
            path: path.to_path_buf(),
        }),
    }
}

fn read_file(path: &Path) -> Result<Vec<u8>, MeshError> {
    std::fs::read(path).map_err(|source| MeshError::Io {
        path: path.to_path_buf(),
        source,
    })
}

fn parse_err(path: &Path, at: Location, message: impl Into<String>) -> MeshError {
    MeshError::Parse {
        path: path.to_path_buf(),
        at,
        message: message.into(),
    }
}
