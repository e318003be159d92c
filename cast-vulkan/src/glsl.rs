//! GLSL to SPIR-V through glslang linked into the build (the `glslang`
//! crate builds glslang's C++ sources with `cc`), so neither the build nor
//! run-time recompilation needs a system package. `build.rs` includes this
//! file too (`#[path]`): the variants compiled at build time and the ones
//! recompiled at run time go through the same function, so equal sources
//! give equal SPIR-V. It names nothing else of the crate.

use glslang::{
    Compiler, CompilerOptions, ShaderInput, ShaderSource, ShaderStage, SourceLanguage,
    SpirvVersion, Target, VulkanVersion,
};

#[allow(dead_code)] // The crate compiles compute shaders only; build.rs all three stages.
/// The stage of a root source, from its extension (`comp`, `vert`,
/// `frag`), as `glslangValidator -S` takes it.
pub fn stage_of(root: &str) -> Result<ShaderStage, String> {
    match root.rsplit('.').next() {
        Some("comp") => Ok(ShaderStage::Compute),
        Some("vert") => Ok(ShaderStage::Vertex),
        Some("frag") => Ok(ShaderStage::Fragment),
        other => Err(format!("{root}: no shader stage for extension {other:?}")),
    }
}

/// Compiles flattened GLSL `source` as a `stage` shader for Vulkan 1.2
/// (SPIR-V 1.5, what `glslangValidator -V --target-env vulkan1.2` gives),
/// with the definitions (`NAME` or `NAME=VALUE`). The error is glslang's
/// log.
pub fn compile(source: &str, stage: ShaderStage, defines: &[&str]) -> Result<Vec<u32>, String> {
    let compiler = Compiler::acquire().ok_or("glslang failed to initialise")?;
    let source = ShaderSource::from(source);
    let defines: Vec<(&str, Option<&str>)> = defines
        .iter()
        .map(|d| match d.split_once('=') {
            Some((name, value)) => (name, Some(value)),
            None => (*d, None),
        })
        .collect();
    let options = CompilerOptions {
        source_language: SourceLanguage::GLSL,
        target: Target::Vulkan {
            version: VulkanVersion::Vulkan1_2,
            spirv_version: SpirvVersion::SPIRV1_5,
        },
        ..CompilerOptions::default()
    };
    let input = ShaderInput::new(&source, stage, &options, Some(&defines[..]), None)
        .map_err(|e| e.to_string())?;
    let shader = compiler.create_shader(input).map_err(|e| e.to_string())?;
    let mut program = compiler.create_program();
    program.add_shader(&shader);
    program.compile(stage).map_err(|e| e.to_string())
}
