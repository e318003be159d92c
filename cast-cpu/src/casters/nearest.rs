//! `cpu-nearest`: 3D DDA through the grid, nearest hit per ray (thesis
//! §4.5, SingleRayCaster), and the all-triangles brute-force oracle.

use crate::frame;
use crate::ray::dda::Dda;
use crate::ray::records::triangle_records;
use crate::ray::tri::{moller_trumbore, Ray};
use grid::flat::FlatGrid;
use grid::{Aabb, Camera, Hit, HitBuffer, Real, Scene};

/// Nearest hit of one ray through the grid within `[t_min, t_max]`.
pub fn trace<S: Real>(flat: &FlatGrid<S>, ray: &Ray<S>, t_min: S, t_max: S) -> Option<Hit> {
    let mut walk = Dda::new(flat, ray, t_min, t_max)?;
    // Only hits inside the current cell's ray interval count: every triangle
    // that could be hit before such a hit is referenced by this cell or an
    // earlier one, and a hit outside the interval (before the grid, or in a
    // later cell) belongs to another cell. The slack γ(8)·t absorbs rounding
    // of the boundary parameters; a hit just outside is also referenced by
    // the neighbouring cell.
    while let Some((c, t_in, t_out)) = walk.next_occupied(&flat.occupancy) {
        let cell = flat.cells[c];
        let lo = t_in - S::gamma_bound(8) * t_in.abs();
        let hi = t_out + S::gamma_bound(8) * t_out.abs();
        let mut best: Option<(S, S, S, u32)> = None;
        for &id in &flat.ref_tris[cell.first as usize..(cell.first + cell.count) as usize] {
            let tri = &flat.triangles[id as usize];
            if let Some(h) = moller_trumbore(ray, tri) {
                if h.t >= lo && h.t <= hi && best.is_none_or(|b| h.t < b.0) {
                    best = Some((h.t, h.u, h.v, id));
                }
            }
        }
        if let Some((t, u, v, id)) = best {
            return Some(Hit {
                t: t.to_f64(),
                triangle: id,
                structure: flat.triangles[id as usize].structure,
                u: u.to_f64(),
                v: v.to_f64(),
            });
        }
    }
    None
}

/// `cpu-nearest` for a whole frame.
pub fn cast<S: Real>(flat: &FlatGrid<S>, camera: &Camera, threads: usize) -> HitBuffer
where
    FlatGrid<S>: Sync,
{
    frame::frame(
        camera,
        threads,
        || (),
        |_, _, _, pr| {
            let ray = Ray::<S>::new(pr.o, pr.d);
            trace(flat, &ray, S::from_f64(pr.t0), S::from_f64(pr.t1))
        },
    )
}

/// Every triangle of the scene against every ray, in f64: the nearest hit
/// per pixel whose point lies in `region` (pass the grid's box: geometry
/// outside the grid is not part of the scene a grid caster sees). The
/// oracle for `cpu-nearest`. `O(pixels × triangles)`.
pub fn brute_force_nearest(
    scene: &Scene,
    region: &Aabb,
    camera: &Camera,
    threads: usize,
) -> HitBuffer {
    let tris = triangle_records::<f64>(scene);
    frame::frame(
        camera,
        threads,
        || (),
        |_, _, _, pr| {
            let (t0, t1) = (pr.t0, pr.t1);
            let ray = Ray::<f64>::new(pr.o, pr.d);
            let mut best: Option<Hit> = None;
            for tri in &tris {
                if let Some(h) = moller_trumbore(&ray, tri) {
                    let inside = region.contains(pr.o + pr.d * h.t);
                    if inside && h.t >= t0 && h.t <= t1 && best.is_none_or(|b| h.t < b.t) {
                        best = Some(Hit {
                            t: h.t,
                            triangle: tri.id,
                            structure: tri.structure,
                            u: h.u,
                            v: h.v,
                        });
                    }
                }
            }
            best
        },
    )
}
