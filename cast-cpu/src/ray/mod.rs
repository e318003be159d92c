//! What a single ray needs, below every caster: the ray–triangle tests
//! ([`tri`]), the walk through the grid's cells ([`dda`]), the scene's
//! triangles as records for the casters without a grid ([`records`]) and
//! which SIMD kernels this CPU runs ([`simd`]). Names no caster.

pub mod dda;
pub mod records;
pub mod simd;
pub mod tri;
