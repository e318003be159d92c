//! Compiles every (shader × definitions × precision) variant of
//! `shaders/` to SPIR-V with glslang (linked in, `src/glsl.rs`), after flattening each root with
//! `cl-embed` (which also gives the embedded sources for run-time
//! recompilation), and writes `variants.rs` listing them.
//!
//! The variant table below (with the joined twins `variants()` adds) is
//! the single list of what gets built; the
//! crate reads it through `shaders::VARIANTS`.

use std::fmt::Write as _;
use std::path::{Path, PathBuf};

// The compile function the crate uses at run time (one compiler, one
// answer for one source).
#[path = "src/glsl.rs"]
mod glsl;

/// (variant name, root file, definitions).
const VARIANTS: &[(&str, &str, &[&str])] = &[
    ("gradient", "gradient.comp", &[]),
    ("camera", "camera.comp", &[]),
    ("selftest", "selftest.comp", &[]),
    ("layout", "layout.comp", &[]),
    ("nearest", "cast.comp", &["MODE_NEAREST"]),
    ("cell", "cast.comp", &["MODE_CELL"]),
    ("single", "cast.comp", &["MODE_SINGLE"]),
    ("packet", "cast.comp", &["MODE_SINGLE", "MODE_PACKET"]),
    (
        "cell-big",
        "cast.comp",
        &["MODE_CELL", "MAX_EV=256", "MAX_UNK=256"],
    ),
    (
        "single-big",
        "cast.comp",
        &["MODE_SINGLE", "MAX_EV=256", "MAX_UNK=256"],
    ),
    // The adaptive precision in one pass: uncertain cells answered in f64
    // by the f32 invocation (f64.glsl; its f64 build is the plain one).
    (
        "single-inline",
        "cast.comp",
        &["MODE_SINGLE", "ADAPTIVE_INLINE"],
    ),
    (
        "single-big-inline",
        "cast.comp",
        &[
            "MODE_SINGLE",
            "MAX_EV=256",
            "MAX_UNK=256",
            "ADAPTIVE_INLINE",
        ],
    ),
    (
        "single-inline-mt",
        "cast.comp",
        &["MODE_SINGLE", "ADAPTIVE_INLINE", "TRI_TEST_MT"],
    ),
    (
        "single-big-inline-mt",
        "cast.comp",
        &[
            "MODE_SINGLE",
            "MAX_EV=256",
            "MAX_UNK=256",
            "ADAPTIVE_INLINE",
            "TRI_TEST_MT",
        ],
    ),
    // The adaptive recast's f32 pass: the f64 ray rounded to f32 (as the
    // CPU casters and the adaptive build take it), the plain f32 walk.
    (
        "single-r64",
        "cast.comp",
        &["MODE_SINGLE", "ADAPTIVE_INLINE", "RAY64_ONLY"],
    ),
    (
        "single-big-r64",
        "cast.comp",
        &[
            "MODE_SINGLE",
            "MAX_EV=256",
            "MAX_UNK=256",
            "ADAPTIVE_INLINE",
            "RAY64_ONLY",
        ],
    ),
    (
        "single-r64-mt",
        "cast.comp",
        &[
            "MODE_SINGLE",
            "ADAPTIVE_INLINE",
            "RAY64_ONLY",
            "TRI_TEST_MT",
        ],
    ),
    (
        "single-big-r64-mt",
        "cast.comp",
        &[
            "MODE_SINGLE",
            "MAX_EV=256",
            "MAX_UNK=256",
            "ADAPTIVE_INLINE",
            "RAY64_ONLY",
            "TRI_TEST_MT",
        ],
    ),
    // Moller-Trumbore twins (Settings::triangle_test), so that choosing the
    // test needs no glslang at run time.
    ("cell-mt", "cast.comp", &["MODE_CELL", "TRI_TEST_MT"]),
    ("single-mt", "cast.comp", &["MODE_SINGLE", "TRI_TEST_MT"]),
    (
        "packet-mt",
        "cast.comp",
        &["MODE_SINGLE", "MODE_PACKET", "TRI_TEST_MT"],
    ),
    (
        "cell-big-mt",
        "cast.comp",
        &["MODE_CELL", "MAX_EV=256", "MAX_UNK=256", "TRI_TEST_MT"],
    ),
    (
        "single-big-mt",
        "cast.comp",
        &["MODE_SINGLE", "MAX_EV=256", "MAX_UNK=256", "TRI_TEST_MT"],
    ),
    // The instrumented build: work counters (Gpu::cast_stats).
    ("single-stats", "cast.comp", &["MODE_SINGLE", "STATS"]),
    // The same with clock counters (devices with VK_KHR_shader_clock).
    (
        "single-clock",
        "cast.comp",
        &["MODE_SINGLE", "STATS", "STATS_CLOCK"],
    ),
    // The list collection of a frame kept on the device
    // (Gpu::cast_on_device).
    ("collect", "collect.comp", &[]),
    // A live update's scatter (Gpu::copy_deferred).
    ("scatter", "scatter.comp", &[]),
    // The same appending a subgroup's entries with one atomic, in lane
    // order (devices with subgroup ballots).
    ("collect-ballot", "collect.comp", &["BALLOT"]),
    // The viewer's presentation (crate::present): shading of the cast
    // answer, and the overlay's raster stages (stage from the extension).
    ("present", "present.comp", &[]),
    ("overlay-vert", "overlay.vert", &[]),
    ("overlay-frag", "overlay.frag", &[]),
];

/// The variants with a joined twin (`{name}-joined`, and `{name}-joined-mt`
/// from `{name}-mt`): the walk over out-of-core parts in one pass, every
/// part reached by its buffer addresses (common.glsl's `PARTS_JOINED`).
const JOINED: &[&str] = &[
    "single",
    "single-big",
    "single-r64",
    "single-big-r64",
    "single-stats",
    "single-clock",
];

/// Every variant: the table, then the joined twins.
fn variants() -> Vec<(String, &'static str, Vec<&'static str>)> {
    let mut v: Vec<(String, &'static str, Vec<&'static str>)> = VARIANTS
        .iter()
        .map(|&(n, r, d)| (n.to_string(), r, d.to_vec()))
        .collect();
    for base in JOINED {
        for (suffix, twin) in [("", base.to_string()), ("-mt", format!("{base}-mt"))] {
            // The instrumented build has no Möller–Trumbore twin.
            let Some(&(_, root, defines)) = VARIANTS.iter().find(|x| x.0 == twin) else {
                assert!(!suffix.is_empty(), "no variant {twin} to join");
                continue;
            };
            let mut defs = defines.to_vec();
            defs.push("PARTS_JOINED");
            v.push((format!("{base}-joined{suffix}"), root, defs));
        }
    }
    v
}

/// Compiles the flattened GLSL at `text_path` (its root's extension names
/// the stage) with the definitions to SPIR-V at `out`.
fn compile(text_path: &Path, root: &str, defines: &[String], out: &Path) {
    let text = std::fs::read_to_string(text_path).unwrap();
    let defs: Vec<&str> = defines.iter().map(String::as_str).collect();
    let words = glsl::stage_of(root)
        .and_then(|stage| glsl::compile(&text, stage, &defs))
        .unwrap_or_else(|e| {
            panic!(
                "glslang failed on {} with {defines:?}:\n{e}",
                text_path.display()
            )
        });
    let bytes: Vec<u8> = words.iter().flat_map(|w| w.to_le_bytes()).collect();
    std::fs::write(out, bytes).unwrap();
}

fn main() {
    let manifest = PathBuf::from(std::env::var_os("CARGO_MANIFEST_DIR").unwrap());
    let shaders = manifest.join("shaders");
    let out = PathBuf::from(std::env::var_os("OUT_DIR").unwrap());
    println!("cargo:rerun-if-changed=shaders");

    let all = variants();
    let mut roots: Vec<&str> = all.iter().map(|v| v.1).collect();
    roots.sort();
    roots.dedup();
    let mut gen = String::from("// Generated by build.rs.\n\n");
    gen.push_str("/// The flattened sources by root file name.\npub(crate) const SOURCES: &[(&str, &str)] = &[\n");
    for root in &roots {
        let flat = cl_embed::Flattener::new()
            .base(&shaders)
            .flatten(&shaders.join(root))
            .unwrap_or_else(|e| panic!("flattening {root}: {e}"));
        for f in &flat.files {
            println!("cargo:rerun-if-changed={}", f.display());
        }
        let path = out.join(format!("{root}.flat"));
        std::fs::write(&path, &flat.text).unwrap();
        writeln!(
            gen,
            "    ({root:?}, include_str!(concat!(env!(\"OUT_DIR\"), \"/{root}.flat\"))),"
        )
        .unwrap();
    }
    gen.push_str("];\n\n/// Every compiled variant.\npub(crate) const VARIANTS: &[Variant] = &[\n");
    for (name, root, defines) in &all {
        for f64 in [false, true] {
            let mut defs: Vec<String> = defines.iter().map(|d| d.to_string()).collect();
            if f64 {
                defs.push("USE_F64".into());
            }
            let file = format!("{name}_{}.spv", if f64 { "f64" } else { "f32" });
            compile(
                &out.join(format!("{root}.flat")),
                root,
                &defs,
                &out.join(&file),
            );
            writeln!(
                gen,
                "    Variant {{ name: {name:?}, f64: {f64}, root: {root:?}, defines: &{defines:?}, spirv: include_bytes!(concat!(env!(\"OUT_DIR\"), \"/{file}\")) }},"
            )
            .unwrap();
        }
    }
    gen.push_str("];\n");
    std::fs::write(out.join("variants.rs"), gen).unwrap();
}
