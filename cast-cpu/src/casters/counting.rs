//! The counting casters for a whole frame (thesis §2.3, §3.4): `cpu-single`,
//! `cpu-cell` and `cpu-boolean` ([`Mode`]), each ray walked by
//! [`crate::count::walk::trace`]; the adaptive precision's frame (f32, the
//! uncertain rays again in f64); the frame's work counters.

use crate::count::origin::OriginCounter;
use crate::count::walk::{trace, trace_event, Mode, RayStats, Scratch};
use crate::frame;
use crate::ray::tri::{Ray, TriTest};
use grid::flat::FlatGrid;
use grid::{Camera, HitBuffer, PixelRay, Real, Scene};

/// The work counters of `cpu-single` (the same algorithm as `vk-single`)
/// over a whole frame: the inputs of the GPU performance model. One
/// thread; the frame's answers are discarded.
pub fn frame_stats<S: Real>(flat: &FlatGrid<S>, camera: &Camera, test: TriTest) -> RayStats {
    let mut scratch = Scratch::<S> {
        test,
        ..Scratch::default()
    };
    each_ray(camera, |pr| count_ray(flat, pr, &mut scratch));
    scratch.stats
}

/// Every pixel's ray, in scan order.
fn each_ray(camera: &Camera, mut f: impl FnMut(&PixelRay)) {
    let frame = camera.frame();
    for j in 0..camera.height {
        for i in 0..camera.width {
            f(&frame.ray(camera, i, j));
        }
    }
}

/// `cpu-single`'s trace of one ray in `S`, for its work counters in
/// `scratch` (the answer is discarded).
fn count_ray<S: Real>(flat: &FlatGrid<S>, pr: &PixelRay, scratch: &mut Scratch<S>) {
    let ray = Ray::<S>::new(pr.o, pr.d);
    let _ = trace_event(
        flat,
        &ray,
        S::from_f64(pr.t0),
        S::from_f64(pr.t1),
        Mode::CellPrimary,
        0,
        scratch,
    );
}

/// The work of an adaptive frame (`cpu-single`'s, = `vk-single`'s), one
/// thread: every ray in f32, the rays f32 left uncertain counted apart,
/// and their recast in f64 from the start.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct AdaptiveStats {
    /// Every ray's f32 trace.
    pub all: RayStats,
    /// The f32 traces of the rays left uncertain (part of `all`).
    pub uncertain: RayStats,
    /// Their f64 recasts.
    pub recast: RayStats,
}

/// [`frame_stats`] of the adaptive frame ([`cast_adaptive`]'s rays): what
/// the rays it recasts cost against the average ray, the input of the
/// recast pass's share in the performance model.
pub fn adaptive_stats(
    flat32: &FlatGrid<f32>,
    flat64: &FlatGrid<f64>,
    camera: &Camera,
    test: TriTest,
) -> AdaptiveStats {
    let mut s32 = Scratch::<f32> {
        test,
        edges: true,
        ..Scratch::default()
    };
    let mut s64 = Scratch::<f64> {
        test: RECAST_TEST,
        ..Scratch::default()
    };
    let mut out = AdaptiveStats::default();
    each_ray(camera, |pr| {
        s32.stats = RayStats::default();
        count_ray(flat32, pr, &mut s32);
        out.all.add(&s32.stats);
        if s32.uncertain {
            out.uncertain.add(&s32.stats);
            count_ray(flat64, pr, &mut s64);
        }
    });
    out.recast = s64.stats;
    out
}

/// A whole frame with a counting caster.
pub fn cast<S: Real>(
    scene: &Scene,
    flat: &FlatGrid<S>,
    camera: &Camera,
    threads: usize,
    mode: Mode,
    test: TriTest,
) -> HitBuffer {
    let origin_counter = OriginCounter::new(scene, camera, mode == Mode::Global);
    let init = || Scratch {
        test,
        ..Scratch::default()
    };
    frame::frame(camera, threads, init, |scratch, _, _, pr| {
        let ray = Ray::<S>::new(pr.o, pr.d);
        trace(
            flat,
            &ray,
            S::from_f64(pr.t0),
            S::from_f64(pr.t1),
            mode,
            origin_counter.at(pr.o),
            scratch,
        )
    })
}

/// The triangle test of the adaptive precision's f64 recast, whatever the
/// f32 pass takes: the watertight test, so that the arbiter is exact at
/// shared edges. Möller–Trumbore is not watertight in f64 either
/// (regression: `cpu-boolean`'s adaptive frame with Möller–Trumbore
/// doubled the stock's entry on its diagonal in the f64 recast of the
/// rays the f32 pass flagged there, two wrong pixels of the "axis"
/// stress case).
pub const RECAST_TEST: TriTest = TriTest::Watertight;

/// The adaptive frame: every ray in f32 with `test`; the rays whose f32
/// answer rests on crossings closer than [`near_tie`] (or, with
/// Möller–Trumbore, on a test within rounding of an edge) are cast again
/// in f64 with [`RECAST_TEST`] and their f64 answer is kept. Returns the
/// frame and how many rays were recast.
pub fn cast_adaptive(
    scene: &Scene,
    flat32: &FlatGrid<f32>,
    flat64: &FlatGrid<f64>,
    camera: &Camera,
    threads: usize,
    mode: Mode,
    test: TriTest,
) -> (HitBuffer, usize) {
    let origin_counter = OriginCounter::new(scene, camera, mode == Mode::Global);
    // A grid f32 cannot resolve goes to f64 whole (see
    // `GridMeta::f32_resolves`).
    if !flat32.meta.f32_resolves() {
        let hits = cast(scene, flat64, camera, threads, mode, RECAST_TEST);
        return (hits, camera.width as usize * camera.height as usize);
    }
    let recast = std::sync::atomic::AtomicUsize::new(0);
    let init = || {
        (
            Scratch::<f32> {
                test,
                edges: true,
                ..Scratch::default()
            },
            Scratch::<f64> {
                test: RECAST_TEST,
                ..Scratch::default()
            },
        )
    };
    let hits = frame::frame(camera, threads, init, |(s32, s64), _, _, pr| {
        let (t0, t1) = (pr.t0, pr.t1);
        let eye_counter = origin_counter.at(pr.o);
        let r32 = Ray::<f32>::new(pr.o, pr.d);
        let hit = trace(flat32, &r32, t0 as f32, t1 as f32, mode, eye_counter, s32);
        if !s32.uncertain {
            return hit;
        }
        recast.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
        let r64 = Ray::<f64>::new(pr.o, pr.d);
        trace(flat64, &r64, t0, t1, mode, eye_counter, s64)
    });
    (hits, recast.into_inner())
}
