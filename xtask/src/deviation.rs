//! `--design PART`: the machined part against the part it should be. Each
//! visible point's signed distance to the design's surface
//! (`cast_cpu::design`): inside the design a gouge (red), outside excess
//! material (blue), within `--band` of it neutral; the colour saturates at
//! `--deviation-range`. `--json` reports the largest gouge and excess, the
//! pixels and points where they are, and with `--design-check N` how many
//! of N sampled pixels the tree's distance equals a brute force's in f32.

use crate::args::{Args, Arity};
use crate::color::NEUTRAL;
use anyhow::{bail, Context, Result};
use cast_cpu::design::Design;
use grid::{Camera, HitBuffer, Scene};
use serde_json::{json, Value};
use std::path::Path;
use std::time::Instant;

/// The flags of the comparison (render and view).
pub const FLAGS: &[(&str, Arity)] = &[
    ("design", Arity::One),
    ("band", Arity::One),
    ("deviation-range", Arity::One),
    ("design-check", Arity::One),
];

/// The band within which a point counts as on the design, by default (in
/// scene units: mm for a machining job).
pub const DEFAULT_BAND: f64 = 0.05;
/// The distance at which the colour saturates, by default.
pub const DEFAULT_RANGE: f64 = 1.0;

/// Gouges: light to full red.
const GOUGE: ([f32; 3], [f32; 3]) = ([1.0, 0.72, 0.68], [1.0, 0.08, 0.05]);
/// Excess: light to full blue.
const EXCESS: ([f32; 3], [f32; 3]) = ([0.7, 0.8, 1.0], [0.1, 0.3, 1.0]);

/// The design, its tree, and how distances are coloured.
pub struct DesignView {
    /// The file it came from.
    pub path: String,
    design: Design,
    /// Within this distance: neutral.
    pub band: f64,
    /// From this distance on: the full colour.
    pub range: f64,
    /// `--design-check N`: pixels checked against the brute force.
    check: Option<usize>,
    load_ms: f64,
    tree_ms: f64,
}

/// One frame's distances.
#[derive(Default)]
pub struct Deviations {
    /// Per pixel, NaN where the ray missed.
    pub distance: Vec<f32>,
    /// Time for the queries.
    pub ms: f64,
    /// Threads they ran on (on the host: the points and the answers
    /// beside the device's query).
    pub threads: usize,
    /// Where the nearest triangles were found: the device's name, or
    /// `None` on the host.
    pub device: Option<String>,
    /// On the device: the tree's upload, and the first query (with the
    /// pipeline's creation), ms.
    pub upload_ms: Option<f64>,
    pub first_ms: Option<f64>,
    /// On the device: the query (points up, search, slots back), and of
    /// it the search's dispatch (timestamps), ms.
    pub query_ms: Option<f64>,
    pub gpu_ms: Option<f64>,
    /// On the device: the points the query left to the host (their search
    /// outgrew its stack).
    pub left_to_host: usize,
}

/// A pixel and its distance.
pub type Extreme = Option<(usize, f32)>;

impl Deviations {
    /// The deepest gouge and the largest excess.
    pub fn extremes(&self) -> (Extreme, Extreme) {
        let (mut gouge, mut excess): (Extreme, Extreme) = (None, None);
        for (k, &d) in self.distance.iter().enumerate() {
            if d < 0.0 && gouge.is_none_or(|(_, g)| d < g) {
                gouge = Some((k, d));
            }
            if d > 0.0 && excess.is_none_or(|(_, e)| d > e) {
                excess = Some((k, d));
            }
        }
        (gouge, excess)
    }

    /// One line for a person: the deepest gouge and largest excess.
    pub fn describe(&self) -> String {
        let (g, e) = self.extremes();
        let f = |x: Extreme| x.map_or("none".to_string(), |(_, d)| format!("{:.4}", d.abs()));
        format!("gouge {} excess {} ({:.1} ms)", f(g), f(e), self.ms)
    }
}

fn ms(t: Instant) -> f64 {
    t.elapsed().as_secs_f64() * 1e3
}

impl DesignView {
    /// `--design`'s mesh, validated (closed and outward, which the sign of
    /// a distance needs), with its tree; `None` without `--design`.
    pub fn load(a: &Args, scene: &Scene) -> Result<Option<DesignView>> {
        for flag in ["band", "deviation-range", "design-check"] {
            if a.has(flag) && !a.has("design") {
                bail!("--{flag} belongs to --design PART, which is not given");
            }
        }
        let Some(path) = a.get("design") else {
            return Ok(None);
        };
        let band = a.parse_opt::<f64>("band")?.unwrap_or(DEFAULT_BAND);
        let range = a
            .parse_opt::<f64>("deviation-range")?
            .unwrap_or(DEFAULT_RANGE.max(4.0 * band));
        if !(band >= 0.0 && band.is_finite()) {
            bail!("--band {band}: expected a distance of 0 or more");
        }
        if !(range > band && range.is_finite()) {
            bail!("--deviation-range {range}: expected a distance beyond --band {band}");
        }
        let t = Instant::now();
        let mesh =
            grid::io::load_mesh(Path::new(path)).with_context(|| format!("--design {path}"))?;
        let (mesh, _) = mesh.validate(path).with_context(|| {
            format!("--design {path}: the design must be a closed, consistently oriented surface (inside and outside decide a gouge from excess)")
        })?;
        let load_ms = ms(t);
        let (b, s) = (mesh.bounds(), scene.stock_bounds());
        let meets = (0..3).all(|k| b.min[k] <= s.max[k] && s.min[k] <= b.max[k]);
        if !meets {
            eprintln!(
                "warning: --design {path}: its box {:?}–{:?} does not meet the stock's {:?}–{:?} (same units and origin as the scene?)",
                b.min.to_array(),
                b.max.to_array(),
                s.min.to_array(),
                s.max.to_array()
            );
        }
        let t = Instant::now();
        let design = Design::new(&mesh);
        let tree_ms = ms(t);
        Ok(Some(DesignView {
            path: path.to_string(),
            design,
            band,
            range,
            check: a.parse_opt::<usize>("design-check")?,
            load_ms,
            tree_ms,
        }))
    }

    /// The distances of `hits`' visible points.
    pub fn measure(&self, hits: &HitBuffer, camera: &Camera, threads: usize) -> Deviations {
        let t = Instant::now();
        let distance = self.design.deviations(hits, camera, threads);
        Deviations {
            distance,
            ms: ms(t),
            threads,
            ..Deviations::default()
        }
    }

    /// Puts the design's tree on `gpu` for [`DesignView::measure_on`];
    /// the time it took, or `None` where the device has no f64 (the
    /// distances are then the host's).
    pub fn upload(&self, gpu: &mut cast_vulkan::Gpu) -> Result<Option<f64>> {
        if !gpu.has_float64() {
            return Ok(None);
        }
        let t = Instant::now();
        let tree = self.design.device_tree();
        match gpu.upload_design(&tree.nodes, &tree.corners, &tree.planes) {
            Ok(()) => Ok(Some(ms(t))),
            // A design larger than one binding (lavapipe: 128 MiB) is
            // measured on the host.
            Err(e @ cast_vulkan::VkError::TooLarge { .. }) => {
                eprintln!(
                    "note: --design {}: {e}; its distances are found on the host",
                    self.path
                );
                Ok(None)
            }
            Err(e) => Err(e.into()),
        }
    }

    /// [`DesignView::measure`] with the nearest triangles found on `gpu`,
    /// where [`DesignView::upload`] put the tree.
    pub fn measure_on(
        &self,
        gpu: &mut cast_vulkan::Gpu,
        hits: &HitBuffer,
        camera: &Camera,
        threads: usize,
    ) -> Result<Deviations> {
        let t = Instant::now();
        let (mut query_ms, mut gpu_ms, mut left) = (0.0, None, 0);
        let distance = self.design.deviations_with(hits, camera, threads, |p| {
            let t = Instant::now();
            let q = gpu.design_slots(p)?;
            (query_ms, gpu_ms) = (ms(t), q.gpu_ms);
            left = q
                .slots
                .iter()
                .filter(|&&s| s == cast_vulkan::abi::layout::DESIGN_SLOT_HOST)
                .count();
            Ok::<_, cast_vulkan::VkError>(q.slots)
        })?;
        Ok(Deviations {
            distance,
            ms: ms(t),
            threads,
            device: Some(gpu.info().name.clone()),
            query_ms: Some(query_ms),
            gpu_ms,
            left_to_host: left,
            ..Deviations::default()
        })
    }

    /// `render`'s distances with a Vulkan caster: the tree uploaded, a
    /// first query (the pipeline made), then the one timed; on the host
    /// where the device has no f64.
    pub fn measure_timed_on(
        &self,
        gpu: &mut cast_vulkan::Gpu,
        hits: &HitBuffer,
        camera: &Camera,
        threads: usize,
    ) -> Result<Deviations> {
        let Some(upload_ms) = self.upload(gpu)? else {
            return Ok(self.measure(hits, camera, threads));
        };
        let first = self.measure_on(gpu, hits, camera, threads)?;
        let mut dev = self.measure_on(gpu, hits, camera, threads)?;
        dev.upload_ms = Some(upload_ms);
        dev.first_ms = Some(first.ms);
        Ok(dev)
    }

    /// The colour of a distance `d` (NaN: neutral).
    pub fn color(&self, d: f32) -> [f32; 3] {
        color(d, self.band, self.range)
    }

    /// Each pixel's colour.
    pub fn colors(&self, dev: &Deviations) -> Vec<[f32; 3]> {
        dev.distance.iter().map(|&d| self.color(d)).collect()
    }

    /// What `--json` reports: the design, the times, the pixels gouged,
    /// in excess and within the band, the largest gouge and excess with
    /// where they are, and `--design-check`'s comparison.
    pub fn json(&self, dev: &Deviations, hits: &HitBuffer, camera: &Camera) -> Value {
        let band = self.band as f32;
        let (mut gouge, mut excess, mut within) = (0usize, 0usize, 0usize);
        for &d in dev.distance.iter().filter(|d| !d.is_nan()) {
            if d < -band {
                gouge += 1;
            } else if d > band {
                excess += 1;
            } else {
                within += 1;
            }
        }
        let (worst_in, worst_out) = dev.extremes();
        let (worst_in, worst_out) = (worst_in.map(|w| w.0), worst_out.map(|w| w.0));
        let at = |k: Option<usize>| match k {
            None => Value::Null,
            Some(k) => {
                let (x, y) = (
                    (k % hits.width as usize) as u32,
                    (k / hits.width as usize) as u32,
                );
                let p = point(hits, camera, k);
                json!({
                    "distance": dev.distance[k].abs(),
                    "pixel": [x, y],
                    "point": p.to_array(),
                })
            }
        };
        let mut v = json!({
            "design": self.path,
            "triangles": self.design.triangle_count(),
            "tree_depth": self.design.depth(),
            "load_ms": self.load_ms,
            "tree_ms": self.tree_ms,
            "ms": dev.ms,
            "threads": dev.threads,
            "on": dev.device.as_deref().unwrap_or("host"),
            "band": self.band,
            "range": self.range,
            "pixels": { "gouge": gouge, "excess": excess, "within": within },
            "gouge": at(worst_in),
            "excess": at(worst_out),
        });
        for (k, x) in [
            ("upload_ms", dev.upload_ms),
            ("first_ms", dev.first_ms),
            ("query_ms", dev.query_ms),
            ("gpu_ms", dev.gpu_ms),
        ] {
            if let Some(x) = x {
                v[k] = x.into();
            }
        }
        if dev.device.is_some() {
            v["left_to_host"] = dev.left_to_host.into();
        }
        if let Some(n) = self.check {
            v["check"] = self.check_brute_force(dev, hits, camera, n);
        }
        v
    }

    /// `n` hit pixels spread evenly over the picture, each distance against
    /// the brute force's (every design triangle) in f32.
    fn check_brute_force(
        &self,
        dev: &Deviations,
        hits: &HitBuffer,
        camera: &Camera,
        n: usize,
    ) -> Value {
        let hit: Vec<usize> = (0..hits.len())
            .filter(|&k| hits.triangle[k] != u32::MAX)
            .collect();
        let step = (hit.len() / n.max(1)).max(1);
        let sample: Vec<usize> = hit.iter().step_by(step).take(n).copied().collect();
        let t = Instant::now();
        let threads = dev.threads.max(1);
        let per = sample.len().div_ceil(threads).max(1);
        let results: Vec<(usize, f32)> = std::thread::scope(|s| {
            let jobs: Vec<_> = sample
                .chunks(per)
                .map(|chunk| {
                    s.spawn(move || {
                        chunk
                            .iter()
                            .map(|&k| {
                                let p = point(hits, camera, k);
                                let d = self
                                    .design
                                    .closest_brute_force(p)
                                    .map_or(f32::NAN, |c| c.distance as f32);
                                (k, d)
                            })
                            .collect::<Vec<_>>()
                    })
                })
                .collect();
            jobs.into_iter()
                .flat_map(|j| j.join().unwrap_or_default())
                .collect()
        });
        let equal = results
            .iter()
            .filter(|(k, d)| d.to_bits() == dev.distance[*k].to_bits())
            .count();
        let max_diff = results
            .iter()
            .map(|(k, d)| (d - dev.distance[*k]).abs())
            .fold(0.0f32, f32::max);
        json!({
            "pixels": results.len(),
            "equal": equal,
            "max_difference": max_diff,
            "ms": ms(t),
        })
    }
}

/// The visible point of pixel `k`: its ray's origin plus `t` along it.
fn point(hits: &HitBuffer, camera: &Camera, k: usize) -> grid::glam::DVec3 {
    let w = hits.width as usize;
    let ray = camera.ray((k % w) as u32, (k / w) as u32);
    ray.o + ray.d * f64::from(hits.t[k])
}

/// The colour of signed distance `d`: neutral within `band` (or NaN),
/// else from light to full red (inside: a gouge) or blue (outside:
/// excess) as |d| goes from `band` to `range`.
pub fn color(d: f32, band: f64, range: f64) -> [f32; 3] {
    // Compared in f32, as the pixel counts of `--json` are.
    if d.is_nan() || d.abs() <= band as f32 {
        return NEUTRAL;
    }
    let s = ((f64::from(d.abs()) - band) / (range - band)).clamp(0.0, 1.0) as f32;
    let (lo, hi) = if d < 0.0 { GOUGE } else { EXCESS };
    let c: [f32; 3] = std::array::from_fn(|k| lo[k] + (hi[k] - lo[k]) * s);
    crate::color::quantize(c)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Within the band neutral, inside red, outside blue, stronger with
    /// the distance up to the range, and no further.
    #[test]
    fn deviation_colours_follow_sign_and_distance() {
        assert_eq!(color(0.04, 0.05, 1.0), NEUTRAL);
        assert_eq!(color(-0.05, 0.05, 1.0), NEUTRAL);
        assert_eq!(color(f32::NAN, 0.05, 1.0), NEUTRAL);
        let (g1, g2) = (color(-0.1, 0.05, 1.0), color(-0.8, 0.05, 1.0));
        assert!(g1[0] > g1[2] && g2[0] > g2[2], "{g1:?} {g2:?}");
        assert!(g2[1] < g1[1], "a deeper gouge is redder: {g1:?} {g2:?}");
        let (e1, e2) = (color(0.1, 0.05, 1.0), color(0.8, 0.05, 1.0));
        assert!(e1[2] > e1[0] && e2[2] > e2[0], "{e1:?} {e2:?}");
        assert!(e2[0] < e1[0]);
        assert_eq!(color(-1.0, 0.05, 1.0), color(-7.0, 0.05, 1.0));
        assert_eq!(color(-1.0, 0.05, 1.0), crate::color::quantize(GOUGE.1));
    }
}
