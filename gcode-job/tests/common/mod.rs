//! Helpers shared by the tests: the independent height map of a job (the
//! tools' lower envelope along the moves, from the tools' profiles).
#![allow(dead_code)] // each test binary uses its own part

use gcode_job::{Job, Shape, Tool};
use grid::glam::DVec3;

/// The height of the tool's lower surface above its tip at distance `rho`
/// from its axis (`None` beyond its radius).
pub fn lower_surface(t: &Tool, rho: f64) -> Option<f64> {
    let r = t.diameter / 2.0;
    if rho > r {
        return None;
    }
    Some(match t.shape {
        Shape::Flat => 0.0,
        Shape::Ball => r - (r * r - rho * rho).max(0.0).sqrt(),
        Shape::Bull { corner_radius: c } => {
            let flat = r - c;
            if rho <= flat {
                0.0
            } else {
                let q = rho - flat;
                c - (c * c - q * q).max(0.0).sqrt()
            }
        }
        Shape::Vee { angle_deg } => rho / (angle_deg.to_radians() / 2.0).tan(),
    })
}

/// The lowest point the tool's lower surface reaches over (x, y) along the
/// move: min over t of z(t) + h(ρ(t)), convex in t on the interval where
/// ρ ≤ r, found by ternary search on that interval.
pub fn envelope(t: &Tool, a: DVec3, b: DVec3, x: f64, y: f64) -> Option<f64> {
    let r = t.diameter / 2.0;
    let (d, q) = (b - a, DVec3::new(x - a.x, y - a.y, 0.0));
    let dd = d.x * d.x + d.y * d.y;
    // ρ(t)² = |q - t·d_xy|² ≤ r²: A t² - 2 B t + C ≤ 0.
    let (bb, cc) = (q.x * d.x + q.y * d.y, q.x * q.x + q.y * q.y - r * r);
    let (lo, hi) = if dd == 0.0 {
        if cc > 0.0 {
            return None;
        }
        (0.0, 1.0)
    } else {
        let disc = bb * bb - dd * cc;
        if disc < 0.0 {
            return None;
        }
        let s = disc.sqrt();
        (((bb - s) / dd).max(0.0), ((bb + s) / dd).min(1.0))
    };
    if lo > hi {
        return None;
    }
    let f = |s: f64| {
        let p = a + d * s;
        let rho = ((x - p.x).powi(2) + (y - p.y).powi(2)).sqrt().min(r);
        p.z + lower_surface(t, rho).unwrap_or(0.0)
    };
    let (mut l, mut h) = (lo, hi);
    for _ in 0..200 {
        let (m1, m2) = (l + (h - l) / 3.0, h - (h - l) / 3.0);
        if f(m1) <= f(m2) {
            h = m2;
        } else {
            l = m1;
        }
    }
    Some(f(lo).min(f(hi)).min(f((l + h) / 2.0)))
}

/// The machined height over (x, y) by the envelope of every move of
/// `job`, clamped to the stock's box.
pub fn truth(job: &Job, tools: &gcode_job::ToolTable, x: f64, y: f64) -> f64 {
    job.program
        .moves
        .iter()
        .filter_map(|m| envelope(tools.get(m.tool).unwrap(), m.from, m.to, x, y))
        .fold(job.stock.max.z, f64::min)
        .max(job.stock.min.z)
}

/// The truth's largest rise over 0.05 mm around (x, y), as a slope.
pub fn slope(job: &Job, tools: &gcode_job::ToolTable, x: f64, y: f64) -> f64 {
    let h = truth(job, tools, x, y);
    [(0.05, 0.0), (-0.05, 0.0), (0.0, 0.05), (0.0, -0.05)]
        .iter()
        .map(|(dx, dy)| (truth(job, tools, x + dx, y + dy) - h).abs())
        .fold(0.0, f64::max)
        / 0.05
}
