//! The push constants of the presentation's shaders, mirrored in
//! `present.comp` and `overlay.*` (checked against the SPIR-V by
//! `tests/layout.rs`), and the overlay's projection of a camera.

use bytemuck::{Pod, Zeroable};
use glam::DMat4;
use grid::Camera;

/// `present.comp`'s push constants (the shader's `PresentParams`).
#[repr(C)]
#[derive(Clone, Copy, Debug, Default, Pod, Zeroable)]
pub struct PresentParams {
    /// Forward unit vector; w: `tan(fovy / 2)`.
    pub f: [f32; 4],
    /// Right unit vector; w: width / height.
    pub r: [f32; 4],
    /// Up unit vector; w: the near plane.
    pub v: [f32; 4],
    /// Image size in pixels.
    pub size: [u32; 2],
    /// Text overlay size in pixels (at the top left).
    pub text_size: [u32; 2],
    /// The far plane.
    pub far_plane: f32,
    /// [`PRESENT_BGRA`], [`PRESENT_PIXEL_TINT`].
    pub flags: u32,
    /// Triangles with a normal in the normal buffer.
    pub normal_count: u32,
    /// The cast's pixel size in image pixels (see
    /// [`Presenter::present_scaled`]).
    pub scale: u32,
}

pub use crate::abi::layout::{PRESENT_BGRA, PRESENT_PIXEL_TINT};

/// The overlay shaders' push constants (`OverlayParams`).
#[repr(C)]
#[derive(Clone, Copy, Debug, Default, Pod, Zeroable)]
pub struct OverlayParams {
    /// OpenGL projection × view of the camera (column-major).
    pub clip_from_world: [f32; 16],
    /// The eye; w unused.
    pub eye: [f32; 4],
    /// Overlay colour (rgb); w unused.
    pub color: [f32; 4],
    /// x: image width in pixels; y: depth bias; zw unused.
    pub misc: [f32; 4],
}

/// The overlay's push constants for `camera`: the OpenGL projection × view
/// of docs/CONVENTIONS.md's camera (its window depth is the cast's `depth`), and
/// the depth bias: the depth change of a 2⁻¹⁶ relative error of the view
/// depth at the target's distance (the f32 hit distance's error, with room
/// for the interpolation of the rasteriser), at least 4 ulps of 1.0.
pub fn overlay_params(camera: &Camera, color: [f32; 3]) -> OverlayParams {
    let fr = camera.frame();
    let (n, f) = (camera.near, camera.far);
    // View: rows r, v, −f (a right-handed eye space looking down −z).
    let e = camera.eye;
    let view = DMat4::from_cols_array(&[
        fr.r.x,
        fr.v.x,
        -fr.f.x,
        0.0, //
        fr.r.y,
        fr.v.y,
        -fr.f.y,
        0.0, //
        fr.r.z,
        fr.v.z,
        -fr.f.z,
        0.0, //
        -fr.r.dot(e),
        -fr.v.dot(e),
        fr.f.dot(e),
        1.0,
    ]);
    // OpenGL's perspective: clip z / w = (f + n)/(f − n) − 2fn/((f − n)·z)
    // for a view depth z, so the window depth is docs/CONVENTIONS.md's.
    let proj = DMat4::from_cols_array(&[
        1.0 / (fr.th * fr.aspect),
        0.0,
        0.0,
        0.0, //
        0.0,
        1.0 / fr.th,
        0.0,
        0.0, //
        0.0,
        0.0,
        -(f + n) / (f - n),
        -1.0, //
        0.0,
        0.0,
        -2.0 * f * n / (f - n),
        0.0,
    ]);
    let m = proj * view;
    let z = (camera.target - camera.eye).length().max(n);
    // d(depth)/dz = f·n / ((f − n)·z²); times δz = z·2⁻¹⁶.
    let bias = (f * n / ((f - n) * z) * 2f64.powi(-16)).max(4.0 * f32::EPSILON as f64);
    OverlayParams {
        clip_from_world: m.to_cols_array().map(|x| x as f32),
        eye: [camera.eye.x, camera.eye.y, camera.eye.z, 1.0].map(|x| x as f32),
        color: [color[0], color[1], color[2], 1.0],
        misc: [camera.width as f32, bias as f32, 0.0, 0.0],
    }
}
