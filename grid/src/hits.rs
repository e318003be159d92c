//! Per-pixel caster output (the hit buffer of docs/CONVENTIONS.md) and shading.

use crate::{Camera, Scene};

/// One ray's answer: the visible surface point.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Hit {
    /// Distance from the eye along the unit ray direction.
    pub t: f64,
    /// Global triangle id.
    pub triangle: u32,
    /// Structure id of that triangle.
    pub structure: u32,
    /// Barycentric `u` (weight of `v1`).
    pub u: f64,
    /// Barycentric `v` (weight of `v2`).
    pub v: f64,
}

/// The hit buffer: one record per pixel, rows top to bottom, channels as in
/// the EXR file (`t`, `z`, `depth`, `u`, `v` as f32; `triangle`, `structure`
/// as u32). Misses hold `+inf`, `+inf`, `1`, `0`, `0`, `u32::MAX`, `u32::MAX`.
#[derive(Clone, Debug, PartialEq)]
pub struct HitBuffer {
    /// Width in pixels.
    pub width: u32,
    /// Height in pixels.
    pub height: u32,
    /// Distance along the ray.
    pub t: Vec<f32>,
    /// View depth `t·dot(dir, f)`.
    pub z: Vec<f32>,
    /// OpenGL window depth.
    pub depth: Vec<f32>,
    /// Barycentric `u`.
    pub u: Vec<f32>,
    /// Barycentric `v`.
    pub v: Vec<f32>,
    /// Hit triangle id.
    pub triangle: Vec<u32>,
    /// Hit structure id.
    pub structure: Vec<u32>,
}

impl HitBuffer {
    /// A buffer of misses.
    pub fn new(width: u32, height: u32) -> Self {
        let n = width as usize * height as usize;
        Self {
            width,
            height,
            t: vec![f32::INFINITY; n],
            z: vec![f32::INFINITY; n],
            depth: vec![1.0; n],
            u: vec![0.0; n],
            v: vec![0.0; n],
            triangle: vec![u32::MAX; n],
            structure: vec![u32::MAX; n],
        }
    }

    /// Number of pixels.
    pub fn len(&self) -> usize {
        self.t.len()
    }

    /// Whether the buffer has no pixel.
    pub fn is_empty(&self) -> bool {
        self.t.is_empty()
    }

    /// Stores the answer for pixel `idx` (row-major) of a ray with unit
    /// direction `dir` (needed for the view depth).
    pub fn set(&mut self, idx: usize, hit: Option<Hit>, cos_f: f64, camera: &Camera) {
        match hit {
            None => {
                self.t[idx] = f32::INFINITY;
                self.z[idx] = f32::INFINITY;
                self.depth[idx] = 1.0;
                self.u[idx] = 0.0;
                self.v[idx] = 0.0;
                self.triangle[idx] = u32::MAX;
                self.structure[idx] = u32::MAX;
            }
            Some(h) => {
                let z = h.t * cos_f;
                self.t[idx] = h.t as f32;
                self.z[idx] = z as f32;
                self.depth[idx] = camera.depth(z) as f32;
                self.u[idx] = h.u as f32;
                self.v[idx] = h.v as f32;
                self.triangle[idx] = h.triangle;
                self.structure[idx] = h.structure;
            }
        }
    }

    /// Copies pixel `i` of `from` (a buffer of the same size) into `self`.
    pub fn copy_pixel(&mut self, from: &HitBuffer, i: usize) {
        self.t[i] = from.t[i];
        self.z[i] = from.z[i];
        self.depth[i] = from.depth[i];
        self.u[i] = from.u[i];
        self.v[i] = from.v[i];
        self.triangle[i] = from.triangle[i];
        self.structure[i] = from.structure[i];
    }

    /// Number of pixels that hit something.
    pub fn hit_count(&self) -> usize {
        self.triangle.iter().filter(|&&t| t != u32::MAX).count()
    }

    /// The default shading: gray = `|dot(n, dir)|` of the hit triangle's
    /// normal, black background; one 8-bit value per pixel.
    pub fn shade(&self, scene: &Scene, camera: &Camera) -> Vec<u8> {
        let frame = camera.frame();
        let mut out = vec![0u8; self.len()];
        for j in 0..self.height {
            for i in 0..self.width {
                let idx = (j * self.width + i) as usize;
                let t = self.triangle[idx];
                if t == u32::MAX || t as usize >= scene.triangle_count() {
                    continue;
                }
                let d = frame.ray_dir(self.width, self.height, i, j);
                let g = scene.normal(t).dot(d).abs();
                out[idx] = (g.clamp(0.0, 1.0) * 255.0).round() as u8;
            }
        }
        out
    }
}
