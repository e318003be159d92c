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
mod read;
pub mod scene_file;
mod stl;

use crate::error::MeshError;
use crate::Mesh;
use read::read_file;
use std::path::Path;

pub use image::{read_exr, write_exr, write_exr_channels, write_png, write_png16, write_png_rgb};
pub use read::{read_input, read_input_text, replace_file, write_file, MAX_INPUT_BYTES};
pub use scene_file::{load_scene_file, JobKeys, SceneFile};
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
        "obj" => obj::read(path, &read_file(path)?),
        "gltf" | "glb" => gltf::read(path, &read_file(path)?),
        _ => Err(MeshError::UnknownFormat {
            path: path.to_path_buf(),
        }),
    }
}
