//! The independent height map of a job: over a point (x, y), the lowest
//! point any tool's lower surface reaches along any move, from the tools'
//! analytic profiles — no tessellation, no sweep meshes, nothing the
//! casters see. What a top view's cast is checked against (`cargo xtask
//! heightmap --truth`, the tests).
//!
//! Along a straight move the tool's tip is `a + s·(b − a)`, `s ∈ [0, 1]`;
//! over (x, y) its lower surface stands at `z(s) + h(ρ(s))`, `ρ` the
//! distance to the axis and `h` the profile's height above the tip. On the
//! interval where `ρ ≤ r` that is convex in `s` for these profiles (flat,
//! ball, bull nose, V: `h` convex and non-decreasing in `ρ`, `ρ` convex
//! in `s`), so a ternary search finds its minimum.

use crate::{Job, Shape, Tool, ToolTable};
use grid::glam::DVec3;

/// Ternary-search steps: (2/3)¹⁰⁰ of a move is far below a micrometre.
const STEPS: usize = 100;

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

/// The lowest point tool `t`'s lower surface reaches over (x, y) along the
/// move `a → b` (`None`: the tool never passes over it).
pub fn move_envelope(t: &Tool, a: DVec3, b: DVec3, x: f64, y: f64) -> Option<f64> {
    let r = t.diameter / 2.0;
    let (d, q) = (b - a, DVec3::new(x - a.x, y - a.y, 0.0));
    let dd = d.x * d.x + d.y * d.y;
    // ρ(s)² = |q − s·d_xy|² ≤ r²: dd·s² − 2·bb·s + cc ≤ 0.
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
    for _ in 0..STEPS {
        let (m1, m2) = (l + (h - l) / 3.0, h - (h - l) / 3.0);
        if f(m1) <= f(m2) {
            h = m2;
        } else {
            l = m1;
        }
    }
    Some(f(lo).min(f(hi)).min(f((l + h) / 2.0)))
}

/// A job's height map by the envelope of its moves, the moves binned by
/// where they pass so that a query looks at the nearby ones only.
pub struct Envelope<'a> {
    job: &'a Job,
    tools: &'a ToolTable,
    /// Bins over the stock's XY box: the moves whose tool passes over each.
    bins: Vec<Vec<u32>>,
    origin: [f64; 2],
    size: f64,
    n: [usize; 2],
}

impl<'a> Envelope<'a> {
    /// The envelope of `job`'s moves with the tools of `tools` (the table
    /// the job was swept with).
    pub fn new(job: &'a Job, tools: &'a ToolTable) -> Self {
        let s = &job.stock;
        let e = s.extent();
        // About 64 bins along the longer side.
        let size = (e.x.max(e.y) / 64.0).max(1e-9);
        let n = [
            ((e.x / size).ceil() as usize).max(1),
            ((e.y / size).ceil() as usize).max(1),
        ];
        let mut bins = vec![Vec::new(); n[0] * n[1]];
        let bin =
            |v: f64, o: f64, k: usize| (((v - o) / size).floor().max(0.0) as usize).min(k - 1);
        for (i, m) in job.program.moves.iter().enumerate() {
            let Some(t) = tools.get(m.tool) else { continue };
            let r = t.diameter / 2.0;
            let (lo, hi) = (m.from.min(m.to), m.from.max(m.to));
            if lo.z >= s.max.z
                || hi.x + r < s.min.x
                || lo.x - r > s.max.x
                || hi.y + r < s.min.y
                || lo.y - r > s.max.y
            {
                continue;
            }
            for by in bin(lo.y - r, s.min.y, n[1])..=bin(hi.y + r, s.min.y, n[1]) {
                for bx in bin(lo.x - r, s.min.x, n[0])..=bin(hi.x + r, s.min.x, n[0]) {
                    bins[bx + n[0] * by].push(i as u32);
                }
            }
        }
        Self {
            job,
            tools,
            bins,
            origin: [s.min.x, s.min.y],
            size,
            n,
        }
    }

    /// The machined height over (x, y), clamped to the stock's box: its
    /// top where no tool passes, its bottom where one cuts through.
    pub fn height(&self, x: f64, y: f64) -> f64 {
        let s = &self.job.stock;
        let (top, bottom) = (s.max.z, s.min.z);
        if x < s.min.x || x > s.max.x || y < s.min.y || y > s.max.y {
            return top;
        }
        let bx = (((x - self.origin[0]) / self.size) as usize).min(self.n[0] - 1);
        let by = (((y - self.origin[1]) / self.size) as usize).min(self.n[1] - 1);
        self.bins[bx + self.n[0] * by]
            .iter()
            .filter_map(|&i| {
                let m = &self.job.program.moves[i as usize];
                move_envelope(self.tools.get(m.tool)?, m.from, m.to, x, y)
            })
            .fold(top, f64::min)
            .max(bottom)
    }

    /// The height's largest change over `d` around (x, y), as a slope: more
    /// than 1 near a wall.
    pub fn slope(&self, x: f64, y: f64, d: f64) -> f64 {
        let h = self.height(x, y);
        [(d, 0.0), (-d, 0.0), (0.0, d), (0.0, -d)]
            .iter()
            .map(|(dx, dy)| (self.height(x + dx, y + dy) - h).abs())
            .fold(0.0, f64::max)
            / d
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::ToolTable;

    #[test]
    fn binned_heights_are_every_moves_envelope() {
        let tools = ToolTable::from_toml(
            "t.toml",
            "[[tool]]\nnumber = 1\nshape = \"ball\"\ndiameter = 4\nlength = 20\n\
             [[tool]]\nnumber = 2\nshape = \"vee\"\ndiameter = 3\nlength = 9\nangle = 60\n",
        )
        .unwrap();
        let program = "G21 G90\nT1 M6\nG0 X1 Y1 Z2\nG1 Z-1 F100\nG1 X30 Y9 Z-2\nG2 X30 Y19 I0 J5\n\
                       G0 Z3\nT2 M6\nG0 X5 Y20\nG1 Z-0.8\nG1 X25 Y2\nG0 Z3\n";
        let stock = grid::Aabb::new(DVec3::new(0.0, 0.0, -4.0), DVec3::new(36.0, 24.0, 0.0));
        let job = Job::new("j.nc", program, &tools, 0.01, Some(stock)).unwrap();
        let env = Envelope::new(&job, &tools);
        let mut rng = grid::rng::SplitMix64::new(3);
        let mut cut = 0;
        for _ in 0..2000 {
            let (x, y) = (rng.range(-1.0, 37.0), rng.range(-1.0, 25.0));
            let all = job
                .program
                .moves
                .iter()
                .filter_map(|m| move_envelope(tools.get(m.tool).unwrap(), m.from, m.to, x, y))
                .fold(0.0, f64::min)
                .max(-4.0);
            let inside = (0.0..=36.0).contains(&x) && (0.0..=24.0).contains(&y);
            assert_eq!(
                env.height(x, y),
                if inside { all } else { 0.0 },
                "({x}, {y})"
            );
            cut += usize::from(env.height(x, y) < 0.0);
        }
        assert!(cut > 200, "{cut}");
        // Over the plunge, the ramp starting down from it: just below the
        // tip's depth there.
        let h = env.height(1.0, 1.0);
        assert!(h < -1.0 && h > -1.01, "{h}");
    }
}
