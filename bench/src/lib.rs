//! Benchmark scenes and the helpers of the criterion benches and of
//! `cargo xtask bench`.
//!
//! # Will own (issue "`cargo xtask bench`")
//! - the benchmark scene list (generators and `bench/scenes/` files), the
//!   results records, tables and plots; the criterion micro-benches of the
//!   hot kernels.
//!
//! # Must not know
//! Nothing is off limits: `bench` sits on top of every crate.
//!
//! This crate is an empty shell until that issue lands.
#![deny(missing_docs)]
