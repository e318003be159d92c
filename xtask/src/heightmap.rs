//! `cargo xtask heightmap`: the stock's top view, orthographic, as a height
//! per pixel (docs/CONVENTIONS.md "Height maps"): the cast of `render` with
//! a camera framing the stock from above, written as an EXR of heights and
//! a 16-bit PNG.

use crate::args::Arity;
use anyhow::{bail, Result};
use grid::glam::DVec3;
use grid::{io, Aabb, Camera, HitBuffer, Scene, MAX_PIXELS};
use std::path::Path;

/// The options `heightmap` adds to `render`'s.
pub const FLAGS: &[(&str, Arity)] = &[
    ("pixel", Arity::One),
    ("hits", Arity::One),
    ("truth", Arity::One),
];

/// A pixel within this distance (mm) of a wall is not held to the
/// envelope: where the height jumps, a pixel's centre and the wall's
/// tessellation decide which side it sees.
pub const WALL_MM: f64 = 0.05;

/// Pixels along the longer side of the stock without `--pixel`.
pub const DEFAULT_SIDE: u32 = 1024;

/// The top view of a stock: the camera and the pixels' places.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct TopView {
    /// The orthographic camera looking down −Z, up +Y: column `i` is
    /// `x0 + (i + ½)·pixel`, row `j` is `y1 − (j + ½)·pixel`.
    pub camera: Camera,
    /// A pixel's side (scene units: mm for a machining job).
    pub pixel: f64,
    /// The left edge of column 0.
    pub x0: f64,
    /// The top edge of row 0.
    pub y1: f64,
    /// The stock's bottom and top: the 16-bit PNG's range.
    pub z0: f64,
    /// See `z0`.
    pub z1: f64,
}

impl TopView {
    /// The view of the box `stock` with square pixels of side `pixel`
    /// (`None`: [`DEFAULT_SIDE`] pixels along the longer side), centred
    /// on the box, the image's size rounded up to whole pixels.
    pub fn of(stock: &Aabb, pixel: Option<f64>) -> Result<Self> {
        let e = stock.extent();
        if !(e.x > 0.0 && e.y > 0.0 && e.z > 0.0 && e.is_finite()) {
            bail!("the stock's box {stock:?} has no area seen from above");
        }
        let pixel = pixel.unwrap_or(e.x.max(e.y) / DEFAULT_SIDE as f64);
        if !(pixel > 0.0 && pixel.is_finite()) {
            bail!("--pixel must be a positive length, not {pixel}");
        }
        let (w, h) = ((e.x / pixel).ceil(), (e.y / pixel).ceil());
        if w * h > MAX_PIXELS as f64 || w > u32::MAX as f64 || h > u32::MAX as f64 {
            bail!(
                "--pixel {pixel}: the {} x {} stock would be {w} x {h} pixels (at most {MAX_PIXELS})",
                e.x,
                e.y
            );
        }
        let (w, h) = (w.max(1.0) as u32, h.max(1.0) as u32);
        let c = stock.center();
        // The eye above the top by a margin; the near plane between them.
        let margin = 1.0 + 0.01 * e.max_element();
        let eye = DVec3::new(c.x, c.y, stock.max.z + margin);
        let camera = Camera {
            eye,
            target: DVec3::new(c.x, c.y, stock.min.z),
            up: DVec3::Y,
            width: w,
            height: h,
            near: margin / 2.0,
            far: margin * 2.0 + e.z,
            ortho: Some(h as f64 * pixel),
            ..Camera::default()
        };
        camera.validate()?;
        Ok(Self {
            camera,
            pixel,
            x0: c.x - w as f64 * pixel / 2.0,
            y1: c.y + h as f64 * pixel / 2.0,
            z0: stock.min.z,
            z1: stock.max.z,
        })
    }

    /// The view of a scene's stock (its first structure's box).
    pub fn of_scene(scene: &Scene, pixel: Option<f64>) -> Result<Self> {
        Self::of(&scene.structures()[0].bounds, pixel)
    }

    /// The height of every pixel: `eye.z − t` of its hit, NaN where the ray
    /// meets no material (through the part or beside it).
    pub fn heights(&self, hits: &HitBuffer) -> Vec<f32> {
        (0..hits.len())
            .map(|k| {
                if hits.triangle[k] == u32::MAX {
                    f32::NAN
                } else {
                    (self.camera.eye.z - hits.t[k] as f64) as f32
                }
            })
            .collect()
    }

    /// The 16-bit PNG's value of height `h`: 0 for no material, else
    /// `1 + round((h − z0)/(z1 − z0)·65534)`, clamped to the stock's range.
    pub fn png_value(&self, h: f32) -> u16 {
        if h.is_nan() {
            return 0;
        }
        let s = ((h as f64 - self.z0) / (self.z1 - self.z0)).clamp(0.0, 1.0);
        1 + (s * 65534.0).round() as u16
    }

    /// The height a 16-bit PNG value stands for (`None` for 0): the PNG's
    /// `subcast:height` chunk.
    #[cfg(test)]
    fn png_height(&self, v: u16) -> Option<f64> {
        (v > 0).then(|| self.z0 + (v - 1) as f64 * (self.z1 - self.z0) / 65534.0)
    }

    /// Writes the EXR (channels `height`, f32, NaN without material, and
    /// `structure`, the volume that cut the pixel, 0 the stock's own face,
    /// `u32::MAX` none) and the 16-bit PNG with its scale in tEXt chunks.
    pub fn write(
        &self,
        hits: &HitBuffer,
        exr: Option<&Path>,
        png: Option<&Path>,
    ) -> Result<Vec<f32>> {
        let heights = self.heights(hits);
        let structure: Vec<u32> = (0..hits.len())
            .map(|k| {
                if hits.triangle[k] == u32::MAX {
                    u32::MAX
                } else {
                    hits.structure[k]
                }
            })
            .collect();
        let (w, h) = (hits.width, hits.height);
        if let Some(p) = exr {
            io::write_exr_channels(
                p,
                w,
                h,
                &[("height", &heights)],
                &[("structure", &structure)],
            )?;
        }
        if let Some(p) = png {
            let values: Vec<u16> = heights.iter().map(|&z| self.png_value(z)).collect();
            io::write_png16(p, w, h, &values, &self.text())?;
        }
        Ok(heights)
    }

    /// The PNG's tEXt chunks: the scale from value to height and the
    /// pixels' places.
    fn text(&self) -> Vec<(&'static str, String)> {
        vec![
            (
                "subcast:height",
                "z = z0 + (v - 1) * (z1 - z0) / 65534; v = 0: no material".into(),
            ),
            ("subcast:z0", self.z0.to_string()),
            ("subcast:z1", self.z1.to_string()),
            ("subcast:pixel", self.pixel.to_string()),
            ("subcast:x0", self.x0.to_string()),
            ("subcast:y1", self.y1.to_string()),
        ]
    }

    /// The view's facts for `--json`, with the heights' range.
    pub fn json(&self, heights: &[f32]) -> serde_json::Value {
        let seen: Vec<f32> = heights.iter().copied().filter(|h| !h.is_nan()).collect();
        let lo = seen.iter().copied().fold(f32::INFINITY, f32::min);
        let hi = seen.iter().copied().fold(f32::NEG_INFINITY, f32::max);
        serde_json::json!({
            "pixel": self.pixel,
            "x0": self.x0,
            "y1": self.y1,
            "z0": self.z0,
            "z1": self.z1,
            "height_min": (!seen.is_empty()).then_some(lo),
            "height_max": (!seen.is_empty()).then_some(hi),
            "no_material_pixels": heights.len() - seen.len(),
        })
    }
}

/// The heights against a job's envelope ([`gcode_job::Envelope`]).
#[derive(Clone, Debug, Default, PartialEq)]
pub struct TruthCheck {
    /// Every `stride`-th pixel in both directions was looked at.
    pub stride: u32,
    /// Pixels compared.
    pub compared: usize,
    /// Pixels within [`WALL_MM`] of a wall (the envelope's slope over it
    /// above 1), not compared.
    pub near_walls: usize,
    /// Compared pixels whose height is off by more than twice the
    /// tolerance (normal to the surface), or that see material where the
    /// envelope cuts through or none where it leaves some.
    pub wrong: usize,
    /// The largest difference among the compared pixels, mm.
    pub max_error: f64,
    /// The first wrong pixels, [column, row].
    pub wrong_at: Vec<[u32; 2]>,
}

impl TopView {
    /// Compares `heights` with the envelope of `job`'s moves at every
    /// `stride`-th pixel: a pixel without material counts as the stock's
    /// bottom.
    pub fn check_truth(
        &self,
        heights: &[f32],
        env: &gcode_job::Envelope,
        tolerance: f64,
        stride: u32,
    ) -> TruthCheck {
        let (w, h) = (self.camera.width, self.camera.height);
        let stride = stride.max(1);
        let rows: Vec<u32> = (0..h).step_by(stride as usize).collect();
        let per_row = |j: u32| {
            let mut c = TruthCheck::default();
            for i in (0..w).step_by(stride as usize) {
                let x = self.x0 + (i as f64 + 0.5) * self.pixel;
                let y = self.y1 - (j as f64 + 0.5) * self.pixel;
                let s = env.slope(x, y, WALL_MM);
                if s > 1.0 {
                    c.near_walls += 1;
                    continue;
                }
                let want = env.height(x, y);
                let got = heights[(j * w + i) as usize];
                let got = if got.is_nan() { self.z0 } else { got as f64 };
                let err = (got - want).abs();
                c.compared += 1;
                c.max_error = c.max_error.max(err);
                if err > 2.0 * tolerance * (1.0 + s * s).sqrt() + 1e-4 {
                    c.wrong += 1;
                    c.wrong_at.push([i, j]);
                }
            }
            c
        };
        let parts: Vec<TruthCheck> = std::thread::scope(|sc| {
            let threads = std::thread::available_parallelism().map_or(1, |n| n.get());
            let chunk = rows.len().div_ceil(threads).max(1);
            let handles: Vec<_> = rows
                .chunks(chunk)
                .map(|js| {
                    sc.spawn(move || {
                        let mut c = TruthCheck::default();
                        for &j in js {
                            c.add(per_row(j));
                        }
                        c
                    })
                })
                .collect();
            handles
                .into_iter()
                .map(|h| h.join().expect("truth worker"))
                .collect()
        });
        let mut out = TruthCheck {
            stride,
            ..TruthCheck::default()
        };
        for p in parts {
            out.add(p);
        }
        out.wrong_at.truncate(16);
        out
    }
}

impl TruthCheck {
    /// Adds the counts of another part of the image (its wrong pixels
    /// after this one's).
    fn add(&mut self, r: TruthCheck) {
        self.compared += r.compared;
        self.near_walls += r.near_walls;
        self.wrong += r.wrong;
        self.max_error = self.max_error.max(r.max_error);
        self.wrong_at.extend(r.wrong_at);
    }

    /// The check's facts for `--json`.
    pub fn json(&self) -> serde_json::Value {
        serde_json::json!({
            "stride": self.stride,
            "compared": self.compared,
            "near_walls": self.near_walls,
            "wrong": self.wrong,
            "wrong_fraction": self.wrong as f64 / self.compared.max(1) as f64,
            "max_error_mm": self.max_error,
            "wrong_at": self.wrong_at,
        })
    }
}

/// `cargo xtask heightmap`: `render` with the top view.
pub fn run(argv: &[String]) -> Result<()> {
    crate::render::run_as(argv, crate::render::Output::Heightmap)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_top_view_puts_pixel_centres_on_the_grid_of_the_stock() {
        let stock = Aabb::new(DVec3::new(-3.0, 10.0, -8.0), DVec3::new(47.0, 40.0, 0.0));
        let v = TopView::of(&stock, Some(0.5)).unwrap();
        assert_eq!((v.camera.width, v.camera.height), (100, 60));
        let f = v.camera.frame();
        assert_eq!((f.r, f.v, f.f), (DVec3::X, DVec3::Y, -DVec3::Z));
        for (i, j) in [(0, 0), (99, 59), (37, 12)] {
            let o = v.camera.ray(i, j).o;
            let want = DVec3::new(
                v.x0 + (i as f64 + 0.5) * 0.5,
                v.y1 - (j as f64 + 0.5) * 0.5,
                v.camera.eye.z,
            );
            assert!(
                (o - want).length() < 1e-12,
                "({i}, {j}): {o} against {want}"
            );
        }
        // A side that is not a whole number of pixels rounds up.
        let w = TopView::of(&stock, Some(0.3)).unwrap();
        assert_eq!((w.camera.width, w.camera.height), (167, 100));
        assert!(TopView::of(&stock, Some(0.0)).is_err());
        assert!(TopView::of(&stock, Some(1e-6)).is_err(), "too many pixels");
    }

    #[test]
    fn the_truth_check_finds_heights_off_the_envelope() {
        let tools = gcode_job::ToolTable::from_toml(
            "t.toml",
            "[[tool]]\nnumber = 1\nshape = \"ball\"\ndiameter = 4\nlength = 20\n",
        )
        .unwrap();
        let stock = Aabb::new(DVec3::new(0.0, 0.0, -5.0), DVec3::new(20.0, 10.0, 0.0));
        let job = gcode_job::Job::new(
            "j.nc",
            "G21 G90\nT1 M6\nG0 X2 Y5 Z1\nG1 Z-2 F100\nX18\nG0 Z1\n",
            &tools,
            0.01,
            Some(stock),
        )
        .unwrap();
        let env = gcode_job::Envelope::new(&job, &tools);
        let v = TopView::of(&stock, Some(0.25)).unwrap();
        let (w, h) = (v.camera.width, v.camera.height);
        let at = |k: usize| {
            let (i, j) = ((k as u32 % w) as f64, (k as u32 / w) as f64);
            env.height(v.x0 + (i + 0.5) * v.pixel, v.y1 - (j + 0.5) * v.pixel)
        };
        let exact: Vec<f32> = (0..(w * h) as usize).map(|k| at(k) as f32).collect();
        let c = v.check_truth(&exact, &env, 0.01, 1);
        assert_eq!((c.wrong, c.stride), (0, 1), "{c:?}");
        assert!(
            c.compared > 2000 && c.near_walls > 0 && c.max_error < 1e-5,
            "{c:?}"
        );
        // The stock left uncut: every pixel over the slot's floor is wrong.
        let uncut = vec![0.0f32; (w * h) as usize];
        let c = v.check_truth(&uncut, &env, 0.01, 1);
        let deep = (0..(w * h) as usize).filter(|&k| at(k) < -0.03).count();
        assert!(
            c.wrong > 0 && c.wrong <= deep && c.wrong_at.len() == 16,
            "{c:?}"
        );
        // The slot's floor under the pixel centres nearest its axis.
        assert!(c.max_error > 1.99 && c.max_error <= 2.0, "{c:?}");
        // Every other pixel.
        assert!(v.check_truth(&exact, &env, 0.01, 2).compared * 3 < c.compared);
    }

    #[test]
    fn png_values_map_the_stock_range_and_back() {
        let stock = Aabb::new(DVec3::new(0.0, 0.0, -10.0), DVec3::new(5.0, 5.0, 2.0));
        let v = TopView::of(&stock, None).unwrap();
        assert_eq!(v.png_value(f32::NAN), 0);
        assert_eq!(v.png_value(-10.0), 1);
        assert_eq!(v.png_value(2.0), 65535);
        assert_eq!(v.png_value(99.0), 65535);
        for h in [-9.5f32, -3.25, 0.0, 1.9] {
            let back = v.png_height(v.png_value(h)).unwrap();
            assert!(
                (back - h as f64).abs() <= 12.0 / 65534.0 / 2.0 + 1e-9,
                "{h}: {back}"
            );
        }
        assert_eq!(v.png_height(0), None);
    }
}
