//! Shader source flattener: recursive `#include`, `#line` markers,
//! conditionals kept (thesis §4.9).
//!
//! # Will own (issue "`cl-embed`: shader source flattening")
//! - flattening of a root file with include directories, include guards and
//!   `#pragma once`, `#line` markers that glslang understands, typed errors
//!   with the including file and line, and the list of files read.
//!
//! # Must not know
//! Anything else of this workspace: it depends on nothing of ours.
//!
//! This crate is an empty shell until that issue lands.
#![deny(missing_docs)]
