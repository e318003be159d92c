//! Counting along one ray (thesis §2.3, §3.4): a ray's crossings as
//! events and the counter they leave ([`events`]), secondary rays from a
//! cell's points to its reference points ([`secondary`]), the counter at a
//! point from every triangle ([`origin`]), and the walk of one ray through
//! the grid with its counter rebuilt per surface cell ([`walk`]). Uses
//! [`crate::ray`] only; knows no frame and no caster.

pub mod events;
pub mod origin;
pub mod secondary;
pub mod walk;

pub use events::{coplanar, near_tie};
pub use walk::{Mode, RayStats, Scratch};
