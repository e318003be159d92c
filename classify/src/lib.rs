//! Per-cell outside / surface / inside classification of every added
//! volume, merged incrementally (thesis §3.3, Table 1).
//!
//! # Will own (issue "Cell classification and incremental scene updates")
//! - classification of one closed volume against the cells of its bounding
//!   box, and the merge table that combines it with the cells' previous
//!   classes (only surface cells keep triangle references);
//! - `add_volume` with the list of changed cells, batch insertion in
//!   parallel, scene statistics and `validate()`.
//!
//! # Must not know
//! Casting, Vulkan, files, the command line. Depends on `grid` only.
//!
//! This crate is an empty shell until that issue lands.
#![deny(missing_docs)]
