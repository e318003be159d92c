//! The compiled shader variants (built by `build.rs` with glslang from the
//! `cl-embed`-flattened sources, both embedded in the binary), and run-time
//! recompilation through the same linked-in glslang (`glsl.rs`):
//! other definitions or sources reloaded from disk during development
//! (`reload`).

use crate::abi::Variant;
use crate::VkError;
use grid::Precision;
use std::path::{Path, PathBuf};

/// One compiled variant ([`crate::abi::Variant`] in f32 or f64).
#[derive(Clone, Copy, Debug)]
pub struct Compiled {
    /// Its variant's name ([`crate::abi::Variant::name`]).
    pub name: &'static str,
    /// Its precision (f64: built with `USE_F64`).
    pub precision: Precision,
    /// Root source file under `shaders/`.
    pub root: &'static str,
    /// Definitions besides `USE_F64`.
    pub defines: &'static [&'static str],
    /// SPIR-V bytes.
    pub spirv: &'static [u8],
}

include!(concat!(env!("OUT_DIR"), "/variants.rs"));

/// Every compiled variant.
pub fn variants() -> &'static [Compiled] {
    VARIANTS
}

/// Variant `v` compiled in `precision`, if it is built.
pub fn compiled(v: &Variant, precision: Precision) -> Option<&'static Compiled> {
    let name = v.name();
    VARIANTS
        .iter()
        .find(|c| c.name == name && c.precision == precision)
}

/// The compiled variant called `name` (`single`, `layout`, …) in
/// `precision`.
pub fn variant(name: &str, precision: Precision) -> Option<&'static Compiled> {
    VARIANTS
        .iter()
        .find(|v| v.name == name && v.precision == precision)
}

/// The embedded flattened source of root file `root`.
pub fn embedded_source(root: &str) -> Option<&'static str> {
    SOURCES.iter().find(|s| s.0 == root).map(|s| s.1)
}

/// SPIR-V bytes as words.
pub fn words(bytes: &[u8]) -> Result<Vec<u32>, VkError> {
    ash::util::read_spv(&mut std::io::Cursor::new(bytes))
        .map_err(|e| VkError::Shader(format!("bad SPIR-V: {e}")))
}

/// The shader folder of this source tree (for [`flatten_from_disk`]).
pub fn source_dir() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("shaders")
}

/// Flattens root `root` from the folder `dir` (development reload).
pub fn flatten_from_disk(dir: &Path, root: &str) -> Result<String, VkError> {
    cl_embed::Flattener::new()
        .base(dir)
        .flatten(&dir.join(root))
        .map(|f| f.text)
        .map_err(|e| VkError::Shader(format!("{root}: {e}")))
}

/// Compiles flattened GLSL compute source with the definitions (glslang
/// linked in: the same compiler as the build's variants).
pub fn compile(source: &str, defines: &[&str]) -> Result<Vec<u32>, VkError> {
    crate::glsl::compile(source, glslang::ShaderStage::Compute, defines)
        .map_err(|e| VkError::Shader(format!("glslang failed with {defines:?}:\n{e}")))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_caster_has_both_precisions_and_valid_spirv() {
        for c in crate::registry() {
            for p in [Precision::F32, Precision::F64] {
                let v = compiled(&c.variant, p).unwrap_or_else(|| panic!("{} {p}", c.name));
                let w = words(v.spirv).unwrap();
                assert_eq!(w[0], 0x0723_0203, "SPIR-V magic");
                assert!(embedded_source(v.root).unwrap().contains("#version 460"));
            }
        }
    }

    /// The table is the description: every variant of `abi::variant::all`
    /// in both precisions, each built with the variant's definitions, and
    /// nothing else.
    #[test]
    fn the_compiled_table_is_the_variant_description() {
        let all = crate::abi::variant::all();
        assert_eq!(VARIANTS.len(), 2 * all.len());
        for v in &all {
            for p in [Precision::F32, Precision::F64] {
                let c = compiled(v, p).unwrap_or_else(|| panic!("{}", v.name()));
                assert_eq!(c.defines, v.defines().as_slice(), "{}", v.name());
                assert_eq!(c.root, v.root());
            }
        }
    }

    #[test]
    fn embedded_source_recompiles_to_the_same_spirv() {
        let v = variant("single", Precision::F32).unwrap();
        let src = embedded_source(v.root).unwrap();
        let w = compile(src, v.defines).unwrap();
        assert_eq!(w, words(v.spirv).unwrap());
        // And the disk tree flattens to the embedded text.
        assert_eq!(flatten_from_disk(&source_dir(), v.root).unwrap(), src);
    }

    #[test]
    fn compile_errors_are_reported_with_glslang_output() {
        let e = compile("#version 460\nvoid main() { undefined_thing(); }\n", &[]).unwrap_err();
        let VkError::Shader(m) = e else { panic!("{e}") };
        assert!(m.contains("undefined_thing"), "{m}");
    }
}
