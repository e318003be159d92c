//! What a scene on the device is: its buffers in one precision, part by
//! part, with what the frames need to know of it ([`SceneBufs`]), and the
//! live scene's host mirror with its reference pool and the updates it
//! prepares ([`live`]). The `Gpu`'s methods that put them on the device are in
//! `cast/scene.rs` and `cast/live.rs`.

pub(crate) mod live;
