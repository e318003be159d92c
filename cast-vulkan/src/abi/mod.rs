//! The host/shader data layout as plain data (no `ash`): the bindings,
//! offsets and records the shaders share with the host ([`layout`]) and
//! the shader variants as structs of their choices ([`variant`]).

pub mod layout;
pub mod variant;

pub use variant::{Adaptive, Program, Stats, Variant};
