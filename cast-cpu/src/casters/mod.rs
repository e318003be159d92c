//! The casters, each a frame loop over [`crate::frame`] and the layers
//! below it ([`crate::count`], [`crate::ray`]); none imports another.

pub mod bvh;
pub mod counting;
pub mod nearest;
pub mod oracle;
pub mod packet;
