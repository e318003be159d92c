//! Shader source flattener: recursive `#include`, `#line` markers,
//! conditionals kept (thesis §4.9).
//!
//! Shipping shader sources inside a binary, to recompile them at run time
//! with other definitions (f64, a work-group size, a caster variant), needs
//! one self-contained text per entry point. [`Flattener::flatten`] inlines
//! every `#include` recursively and leaves every other directive (`#ifdef`,
//! `#define`, …) untouched, so conditional compilation still works on the
//! result.
//!
//! # Brief overview
//! - [`Flattener`] — include directories and the base folder for the file
//!   names written into `#line` markers; [`Flattener::flatten`] returns a
//!   [`Flattened`] text and the list of files read (for
//!   `cargo:rerun-if-changed`).
//! - [`EmbedError`] — missing file, include cycle (with the chain),
//!   malformed directive, file not UTF-8, I/O; each names the including
//!   file and line.
//! - [`rust_source`] — the flattened text as a Rust `pub const`.
//!
//! # The output
//! - `#version` of the root file comes first, then
//!   `#extension GL_GOOGLE_cpp_style_line_directive : enable` (glslang's
//!   form of `#line N "file"`), then the `#extension` lines found outside
//!   any conditional, hoisted (GLSL wants them before any code). Every
//!   hoisted, dropped or replaced line leaves an empty line, so line numbers
//!   inside a file stay in step.
//! - `#line N "file"` after every switch of file (entering an include) and
//!   after each include returns, with `file` relative to the base folder,
//!   so compiler errors point at the original file and line. The C-style
//!   string form was chosen over numeric source-string ids because the
//!   messages then need no file table to be read.
//! - `#include "x"` looks next to the including file first, then in the
//!   include directories in order; `#include <x>` only in the include
//!   directories.
//! - A file with `#pragma once`, or whose directives are wrapped by the
//!   guard idiom (`#ifndef G` / `#define G` … `#endif`), is emitted once
//!   when included outside any conditional; inside conditionals it is
//!   emitted wherever included, protected by its guard (a synthesized guard
//!   for `#pragma once`), so every branch still sees it.
//! - CRLF input is read as LF; the output uses LF.
//!
//! # Must not know
//! Anything else of this workspace: it depends on nothing of ours (and on
//! nothing at all).
//!
//! # Example
//! ```
//! let dir = std::env::temp_dir().join(format!("cl-embed-doc-{}", std::process::id()));
//! std::fs::create_dir_all(&dir).unwrap();
//! std::fs::write(dir.join("common.glsl"), "#pragma once\nfloat twice(float x) { return 2.0 * x; }\n").unwrap();
//! std::fs::write(dir.join("main.comp"), "#version 450\n#include \"common.glsl\"\nvoid main() {}\n").unwrap();
//! let out = cl_embed::Flattener::new().flatten(&dir.join("main.comp")).unwrap();
//! assert!(out.text.starts_with("#version 450\n"));
//! assert!(out.text.contains("float twice"));
//! assert!(out.text.contains("#line 3 \"main.comp\""));
//! assert_eq!(out.files.len(), 2);
//! ```
#![deny(missing_docs)]

mod flatten;

pub use flatten::{
    rust_source, EmbedError, Flattened, Flattener, MAX_FILE_BYTES, MAX_INCLUDE_DEPTH,
    MAX_OUTPUT_LINES,
};
