//! `cpu-packet`: square packets of adjacent rays traverse the grid slice by
//! slice along the main axis of the packet's central ray (Wald et al. 2006,
//! "Ray tracing animated scenes using coherent grid traversal"; thesis
//! §2.4, §3.4).
//!
//! The packet's rays are set up together, in lanes (directions, clip
//! interval, reciprocals and grid span: bitwise `cpu-single`'s rays); a
//! packet that misses the grid ends there. Per slice the four corner rays,
//! intersected with the slice's front and back planes, bound the packet's
//! footprint, extended to whole cells. Per cell, the triangles are culled
//! once against the packet's frustum (four planes through the eye and
//! adjacent corner rays), then every ray of the packet that crosses the
//! cell is tested against the kept triangles, eight rays at a time
//! ([`LANES`]) by a branch-free kernel that the compiler vectorises (AVX2
//! when the CPU has it, chosen at run time; plain SSE2 otherwise — the
//! same IEEE operations either way, so the results do not depend on the
//! CPU). The cells of a slice go in the rays' order, and a
//! ray skips a cell that begins beyond the surface it already found in the
//! slice. Counting, secondary rays and ties are `cpu-single`'s:
//!
//! - secondary rays always test the structure's *whole* group of triangles
//!   in the cell, so culling can never hide a triangle from them (the
//!   thesis kept a valid reference point per structure instead);
//! - a structure whose triangles are all culled does not cross the frustum
//!   inside the cell, so the whole frustum ∩ cell is inside or outside it:
//!   one secondary ray answers for every ray of the packet.
//!
//! A hit found in slice `k` is nearer than anything in slice `k + 1` (all
//! rays of a packet move the same way along the main axis), so a ray is
//! done with its nearest hit of the first slice that has one; the packet
//! stops when all its rays are done. Packets whose rays do not all move the
//! same way along the main axis, or that use an axis component of zero, are
//! cast ray by ray with `cpu-single`, and so is an orthographic view (its
//! parallel rays share no apex for the frustum).

use crate::count::events::{is_exit, resolve, slack, sort_events, to_hit, values_at_exits, Event};
use crate::count::secondary::{box_answer, inside_by_secondary};
use crate::count::walk::{trace_event, Mode, Scratch};
use crate::frame;
use crate::ray::dda::box_span_axes;
use crate::ray::simd::simd_avx2;
use crate::ray::tri::{shear_axes, EdgeWatch, Ray, TriTest};
use grid::flat::{FlatGrid, TriRecord};
use grid::glam::DVec3;
use grid::{Camera, HitBuffer, Real, V3};

/// Rays per SIMD batch.
pub const LANES: usize = 8;

/// Lanes of the kernel for a batch of at most half [`LANES`] rays.
const HALF: usize = LANES / 2;

/// The first [`HALF`] lanes of a batch's array.
fn half_of<T>(a: &mut [T; LANES]) -> &mut [T; HALF] {
    (&mut a[..HALF]).try_into().expect("half of the lanes")
}

/// Default packet side (8×8 rays).
pub const DEFAULT_PACKET: u32 = 8;

/// One packet's rays.
#[derive(Default)]
struct Packet<S: Real> {
    pixel: Vec<(u32, u32)>,
    dir: Vec<DVec3>,
    ray: Vec<Ray<S>>,
    /// Shear `(sx, sy, sz)` of each ray along the packet's axis
    /// permutation `perm` (see [`LaneShear`]).
    shear: Vec<[S; 3]>,
    perm: [usize; 3],
    t_near: Vec<S>,
    t_far: Vec<S>,
    /// Grid interval of each ray within its clip interval (`None`: misses).
    span: Vec<Option<(S, S)>>,
    best: Vec<Option<Event<S>>>,
    done: Vec<bool>,
    setup: Setup<S>,
}

/// A structure's references in a cell, `refs[a..b]`, and its kept
/// (frustum-culled) references, `kept[ka..kb]`.
#[derive(Clone, Copy)]
struct Group {
    a: u32,
    b: u32,
    ka: u32,
    kb: u32,
    /// For a group with every triangle culled: whether the frustum ∩ cell
    /// is inside the structure, once a secondary ray has told.
    shared: Option<bool>,
}

/// Per-worker buffers of the cell loop.
#[derive(Default)]
struct CellBuf<S: Real> {
    scratch: Scratch<S>,
    kept: Vec<u32>,
    groups: Vec<Group>,
    lanes: Vec<Lane<S>>,
    /// The rays crossing the current cell, with their interval.
    active: Vec<(usize, S, S)>,
    /// Per footprint cell of the current slice: the rays that may cross it,
    /// with their interval in the slice.
    buckets: Vec<Vec<(u32, S, S)>>,
}

/// One ray of the current lane batch.
#[derive(Default, Clone)]
struct Lane<S: Real> {
    k: usize,
    t_in: S,
    t_out: S,
    lo: S,
    hi: S,
    known: i32,
    any_exit: bool,
    first: Option<(S, bool)>,
    events: Vec<Event<S>>,
    unknown: Vec<u32>,
}

/// The shear of `N` rays that share the axis permutation `k =
/// [kx, ky, kz]` of their packet: per lane `sx = d[kx]/d[kz]`, `sy =
/// d[ky]/d[kz]`, `sz = 1/d[kz]` (Woop, Benthin, Wald 2013).
#[derive(Clone, Copy)]
struct LaneShear<S, const N: usize> {
    k: [usize; 3],
    sx: [S; N],
    sy: [S; N],
    sz: [S; N],
}

/// Watertight tests of one triangle against `N` rays sharing the
/// origin `o` and the axis permutation of `sh`: branch-free, every lane
/// computed, the answer as a mask. The arithmetic is
/// [`crate::ray::tri::watertight`]'s with the rows of
/// [`crate::ray::tri::WatertightRay::with_axis`]: `x' = p[kx] − sx·p[kz]` is what the dot
/// product with the row computes, exactly (its other terms are products
/// with 0 and 1), so the answers are bitwise those of the scalar test
/// (tested), at a third of its multiplications.
#[inline(always)]
#[allow(clippy::too_many_arguments)]
fn test_lanes<S: Real, const N: usize>(
    tri: &TriRecord<S>,
    o: V3<S>,
    sh: &LaneShear<S, N>,
    range: &[(S, S); N],
    out_t: &mut [S; N],
    out_u: &mut [S; N],
    out_v: &mut [S; N],
    out_front: &mut [bool; N],
) -> u32 {
    let a = V3::from_array(tri.v0) - o;
    let b = V3::from_array(tri.v1) - o;
    let c = V3::from_array(tri.v2) - o;
    let [kx, ky, kz] = sh.k;
    let (a0, a1, a2) = (a.get(kx), a.get(ky), a.get(kz));
    let (b0, b1, b2) = (b.get(kx), b.get(ky), b.get(kz));
    let (c0, c1, c2) = (c.get(kx), c.get(ky), c.get(kz));
    let z = S::ZERO;
    let mut bits = 0u32;
    for l in 0..N {
        let (sx, sy, sz) = (sh.sx[l], sh.sy[l], sh.sz[l]);
        let (ax, ay) = (a0 - sx * a2, a1 - sy * a2);
        let (bx, by) = (b0 - sx * b2, b1 - sy * b2);
        let (cx, cy) = (c0 - sx * c2, c1 - sy * c2);
        let u = cx * by - cy * bx;
        let v = ax * cy - ay * cx;
        let w = bx * ay - by * ax;
        let mixed = (u < z || v < z || w < z) & (u > z || v > z || w > z);
        let det = u + v + w;
        let front = det > z;
        let owns = |px: S, py: S, qx: S, qy: S| {
            let (dx, dy) = if front {
                (qx - px, qy - py)
            } else {
                (px - qx, py - qy)
            };
            dy < z || (dy == z && dx > z)
        };
        let drop_u = u == z && !owns(bx, by, cx, cy);
        let drop_v = v == z && !owns(cx, cy, ax, ay);
        let drop_w = w == z && !owns(ax, ay, bx, by);
        let t = u * (a2 * sz) + v * (b2 * sz) + w * (c2 * sz);
        let inv = S::ONE / det;
        let tl = t * inv;
        let hit = !mixed
            & (det != z)
            & !drop_u
            & !drop_v
            & !drop_w
            & (tl >= range[l].0)
            & (tl <= range[l].1);
        bits |= u32::from(hit) << l;
        out_t[l] = tl;
        out_u[l] = v * inv;
        out_v[l] = w * inv;
        out_front[l] = front;
    }
    bits
}

/// The kernel compiled with AVX2 enabled (chosen at run time).
///
/// # Safety
/// The CPU must support AVX2 ([`simd_avx2`]).
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
#[allow(clippy::too_many_arguments)]
unsafe fn test_lanes_avx2<S: Real, const N: usize>(
    tri: &TriRecord<S>,
    o: V3<S>,
    sh: &LaneShear<S, N>,
    range: &[(S, S); N],
    out_t: &mut [S; N],
    out_u: &mut [S; N],
    out_v: &mut [S; N],
    out_front: &mut [bool; N],
) -> u32 {
    test_lanes(tri, o, sh, range, out_t, out_u, out_v, out_front)
}

/// The kernel for `N` lanes, AVX2 when `avx2` says the CPU has it.
#[inline(always)]
#[allow(clippy::too_many_arguments)]
fn kernel<S: Real, const N: usize>(
    avx2: bool,
    tri: &TriRecord<S>,
    o: V3<S>,
    sh: &LaneShear<S, N>,
    range: &[(S, S); N],
    out_t: &mut [S; N],
    out_u: &mut [S; N],
    out_v: &mut [S; N],
    out_front: &mut [bool; N],
) -> u32 {
    #[cfg(target_arch = "x86_64")]
    if avx2 {
        // SAFETY: avx2 is true only when the CPU has AVX2.
        return unsafe { test_lanes_avx2(tri, o, sh, range, out_t, out_u, out_v, out_front) };
    }
    let _ = avx2;
    test_lanes(tri, o, sh, range, out_t, out_u, out_v, out_front)
}

/// Frustum culling: whether all three vertices lie outside one of the
/// planes (normals point into the frustum) by more than the side test's
/// rounding bound.
#[inline(always)]
fn culled<S: Real>(tri: &TriRecord<S>, o: V3<S>, planes: &[V3<S>; 4]) -> bool {
    let v = [
        V3::from_array(tri.v0) - o,
        V3::from_array(tri.v1) - o,
        V3::from_array(tri.v2) - o,
    ];
    planes.iter().any(|n| {
        v.iter().all(|p| {
            let e = S::gamma_bound(8) * n.abs().dot(p.abs());
            n.dot(*p) < -e
        })
    })
}

/// The packet caster for a whole frame: packets of `size`×`size` rays.
pub fn cast<S: Real>(flat: &FlatGrid<S>, camera: &Camera, threads: usize, size: u32) -> HitBuffer {
    let size = size.max(1);
    let frame = camera.frame();
    if frame.ortho {
        // Parallel rays from points of their own share no apex for the
        // frustum planes: an orthographic view is cast ray by ray, as
        // `cpu-single` casts it.
        return frame::frame(camera, threads, Scratch::default, |scratch, _, _, pr| {
            let ray = Ray::<S>::new(pr.o, pr.d);
            let (t0, t1) = (S::from_f64(pr.t0), S::from_f64(pr.t1));
            trace_event(flat, &ray, t0, t1, Mode::CellPrimary, 0, scratch).map(|e| to_hit(flat, &e))
        });
    }
    let avx2 = simd_avx2();
    frame::bands(
        camera,
        threads,
        size as usize,
        || (Packet::default(), CellBuf::default()),
        |(packet, buf), first_row, rows, out| {
            let y0 = first_row as u32;
            let y1 = y0 + rows as u32;
            for x0 in (0..camera.width).step_by(size as usize) {
                let x1 = (x0 + size).min(camera.width);
                load_packet(packet, flat, camera, &frame, (x0, x1), (y0, y1), avx2);
                trace_packet(flat, packet, buf, avx2);
                for k in 0..packet.pixel.len() {
                    let (i, j) = packet.pixel[k];
                    let hit = packet.best[k].map(|e| to_hit(flat, &e));
                    out.set(i, j - y0, hit, packet.dir[k]);
                }
            }
        },
    )
}

fn load_packet<S: Real>(
    p: &mut Packet<S>,
    flat: &FlatGrid<S>,
    camera: &Camera,
    frame: &grid::CameraFrame,
    (x0, x1): (u32, u32),
    (y0, y1): (u32, u32),
    avx2: bool,
) {
    p.pixel.clear();
    p.dir.clear();
    p.ray.clear();
    p.shear.clear();
    p.t_near.clear();
    p.t_far.clear();
    p.span.clear();
    p.best.clear();
    p.done.clear();
    // The rays' shared terms: one weight per column and per row.
    p.setup.px.clear();
    p.setup
        .px
        .extend((x0..x1).map(|i| frame.px(camera.width, i)));
    p.setup.py.clear();
    p.setup
        .py
        .extend((y0..y1).map(|j| frame.py(camera.height, j)));
    let o = V3::<S>::from_dvec3(camera.eye);
    let boxed = (
        o,
        V3::from_array(flat.meta.origin),
        V3::from_array(flat.meta.max),
    );
    p.setup
        .run_with(avx2, frame, camera.near, camera.far, boxed);
    let w = (x1 - x0) as usize;
    let n = w * (y1 - y0) as usize;
    let st = &p.setup;
    // A packet that misses the grid leaves its pixels as they are: misses.
    if !st.enters[..n].iter().any(|&e| e) {
        return;
    }
    for k in 0..n {
        let d = DVec3::new(st.x[k], st.y[k], st.z[k]);
        let (t0, t1) = (S::from_f64(st.t0[k]), S::from_f64(st.t1[k]));
        let ray = Ray {
            o,
            d: V3::new(st.dx[k], st.dy[k], st.dz[k]),
            inv_d: V3::new(st.ix[k], st.iy[k], st.iz[k]),
        };
        let span = st.enters[k].then_some((st.g0[k], st.g1[k]));
        p.span.push(span);
        p.done.push(span.is_none());
        p.pixel.push((x0 + (k % w) as u32, y0 + (k / w) as u32));
        p.dir.push(d);
        p.ray.push(ray);
        p.t_near.push(t0);
        p.t_far.push(t1);
        p.best.push(None);
    }
}

/// The rays' origin and the grid box `(o, lo, hi)`.
type Boxed<S> = (V3<S>, V3<S>, V3<S>);

/// A packet's ray setup in arrays, one lane per ray, so that the compiler
/// vectorises the square roots and divisions that dominate it (four f64
/// lanes with AVX2): the directions are [`grid::CameraFrame::ray_dir`]'s
/// and the clip interval [`grid::CameraFrame::clip`]'s, operation for operation, so
/// every ray is bitwise `cpu-single`'s (tested).
#[derive(Default)]
struct Setup<S> {
    /// Column and row weights of the packet ([`grid::CameraFrame::px`]).
    px: Vec<f64>,
    py: Vec<f64>,
    /// Unit directions (f64), row-major.
    x: Vec<f64>,
    y: Vec<f64>,
    z: Vec<f64>,
    /// Clip interval (f64).
    t0: Vec<f64>,
    t1: Vec<f64>,
    /// Directions rounded to `S`, and their reciprocals.
    dx: Vec<S>,
    dy: Vec<S>,
    dz: Vec<S>,
    ix: Vec<S>,
    iy: Vec<S>,
    iz: Vec<S>,
    /// The ray's interval in the grid box within its clip interval
    /// ([`crate::ray::dda::box_span`]'s), and whether it is not empty.
    g0: Vec<S>,
    g1: Vec<S>,
    enters: Vec<bool>,
}

impl<S: Real> Setup<S> {
    /// [`Setup::run`], with AVX2 when `avx2` says the CPU has it.
    #[inline(always)]
    fn run_with(
        &mut self,
        avx2: bool,
        frame: &grid::CameraFrame,
        near: f64,
        far: f64,
        boxed: Boxed<S>,
    ) {
        #[cfg(target_arch = "x86_64")]
        if avx2 {
            // SAFETY: avx2 is true only when the CPU has AVX2.
            unsafe { self.run_avx2(frame, near, far, boxed) };
            return;
        }
        let _ = avx2;
        self.run(frame, near, far, boxed)
    }

    #[inline(always)]
    fn run(&mut self, frame: &grid::CameraFrame, near: f64, far: f64, (o, lo, hi): Boxed<S>) {
        const L: usize = LANES;
        let (w, h) = (self.px.len(), self.py.len());
        let n = w * h;
        // Whole batches of L lanes (the last one padded).
        let nl = n.div_ceil(L) * L;
        for v in [
            &mut self.x,
            &mut self.y,
            &mut self.z,
            &mut self.t0,
            &mut self.t1,
        ] {
            v.resize(nl, 0.0);
        }
        for v in [
            &mut self.dx,
            &mut self.dy,
            &mut self.dz,
            &mut self.ix,
            &mut self.iy,
            &mut self.iz,
            &mut self.g0,
            &mut self.g1,
        ] {
            v.resize(nl, S::ZERO);
        }
        self.enters.resize(nl, false);
        // Per ray weights (padding lanes repeat the last ray).
        let mut pk = [0.0f64; L];
        let mut qk = [0.0f64; L];
        let f = frame.f;
        for c in (0..nl).step_by(L) {
            for l in 0..L {
                let k = (c + l).min(n - 1);
                pk[l] = self.px[k % w];
                qk[l] = self.py[k / w];
            }
            let [xs, ys, zs] = frame.dir_lanes(&pk, &qk);
            let (mut t0s, mut t1s) = ([0.0f64; L], [0.0f64; L]);
            for l in 0..L {
                let cos = xs[l] * f.x + ys[l] * f.y + zs[l] * f.z;
                t0s[l] = near / cos;
                t1s[l] = far / cos;
            }
            let (mut dx, mut dy, mut dz) = ([S::ZERO; L], [S::ZERO; L], [S::ZERO; L]);
            let (mut ix, mut iy, mut iz) = ([S::ZERO; L], [S::ZERO; L], [S::ZERO; L]);
            for l in 0..L {
                dx[l] = S::from_f64(xs[l]);
                dy[l] = S::from_f64(ys[l]);
                dz[l] = S::from_f64(zs[l]);
                ix[l] = S::ONE / dx[l];
                iy[l] = S::ONE / dy[l];
                iz[l] = S::ONE / dz[l];
            }
            // box_span of the grid box, branch-free: an axis the ray does
            // not move along keeps the interval when the origin is in its
            // slab (boundary included) and empties it otherwise.
            let (mut g0, mut g1) = ([S::ZERO; L], [S::ZERO; L]);
            let mut enters = [false; L];
            for l in 0..L {
                let (mut t_in, mut t_out) = (S::from_f64(t0s[l]), S::from_f64(t1s[l]));
                let mut outside = false;
                for (k, (d, inv)) in [(dx[l], ix[l]), (dy[l], iy[l]), (dz[l], iz[l])]
                    .into_iter()
                    .enumerate()
                {
                    let (ok, lk, hk) = (o.get(k), lo.get(k), hi.get(k));
                    let (a, b) = ((lk - ok) * inv, (hk - ok) * inv);
                    let still = d == S::ZERO;
                    outside |= still & ((ok < lk) | (ok > hk));
                    t_in = if still { t_in } else { t_in.max(a.min(b)) };
                    t_out = if still { t_out } else { t_out.min(a.max(b)) };
                }
                g0[l] = t_in;
                g1[l] = t_out;
                enters[l] = !outside & (t_in <= t_out);
            }
            let at = c..c + L;
            self.enters[at.clone()].copy_from_slice(&enters);
            for (to, from) in [
                (&mut self.x, &xs),
                (&mut self.y, &ys),
                (&mut self.z, &zs),
                (&mut self.t0, &t0s),
                (&mut self.t1, &t1s),
            ] {
                to[at.clone()].copy_from_slice(from);
            }
            for (to, from) in [
                (&mut self.dx, &dx),
                (&mut self.dy, &dy),
                (&mut self.dz, &dz),
                (&mut self.ix, &ix),
                (&mut self.iy, &iy),
                (&mut self.iz, &iz),
                (&mut self.g0, &g0),
                (&mut self.g1, &g1),
            ] {
                to[at.clone()].copy_from_slice(from);
            }
        }
    }

    /// [`Setup::run`] compiled with AVX2 enabled.
    ///
    /// # Safety
    /// The CPU must support AVX2 ([`simd_avx2`]).
    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx2")]
    unsafe fn run_avx2(&mut self, frame: &grid::CameraFrame, near: f64, far: f64, boxed: Boxed<S>) {
        self.run(frame, near, far, boxed)
    }
}

/// The corner rays of a packet laid out row-major: indices of the
/// top-left, top-right, bottom-right and bottom-left pixels.
fn corners(p: &Packet<impl Real>) -> [usize; 4] {
    let n = p.pixel.len();
    let y0 = p.pixel[0].1;
    let width = p.pixel.iter().take_while(|q| q.1 == y0).count();
    [0, width - 1, n - 1, n - width]
}

fn trace_packet<S: Real>(flat: &FlatGrid<S>, p: &mut Packet<S>, buf: &mut CellBuf<S>, avx2: bool) {
    let n = p.pixel.len();
    if p.done.iter().all(|&d| d) {
        return;
    }
    // Main axis of the central ray; every ray must move the same way on it.
    let centre = p.ray[n / 2].d;
    let axis = if centre.x.abs() >= centre.y.abs() && centre.x.abs() >= centre.z.abs() {
        0
    } else if centre.y.abs() >= centre.z.abs() {
        1
    } else {
        2
    };
    let forward = centre.get(axis) > S::ZERO;
    if p.ray
        .iter()
        .any(|r| r.d.get(axis) == S::ZERO || (r.d.get(axis) > S::ZERO) != forward)
    {
        for k in 0..n {
            if !p.done[k] {
                p.best[k] = trace_event(
                    flat,
                    &p.ray[k],
                    p.t_near[k],
                    p.t_far[k],
                    Mode::CellPrimary,
                    0,
                    &mut buf.scratch,
                );
            }
        }
        return;
    }
    // The axis permutation of `WatertightRay::with_axis`, and each ray's
    // shear; `1/d[kz]` is the ray's own reciprocal.
    p.perm = shear_axes(axis, !forward);
    let [kx, ky, _] = p.perm;
    p.shear.extend(p.ray.iter().map(|r| {
        let inv = r.inv_d.get(axis);
        [r.d.get(kx) * inv, r.d.get(ky) * inv, inv]
    }));
    let (b, c) = ((axis + 1) % 3, (axis + 2) % 3);
    let m = &flat.meta;
    let o = p.ray[0].o;
    let origin = V3::from_array(m.origin);
    let cs = V3::from_array(m.cell_size);
    let inv_cs = V3::from_array(m.inv_cell_size);
    let dims = m.dims;
    // Truncation equals floor for non-negative values and every negative
    // value clamps to 0 either way (floor is a libm call without SSE4.1).
    let cell_of = |x: S, k: usize| {
        ((x - origin.get(k)) * inv_cs.get(k))
            .to_i64()
            .clamp(0, dims[k] as i64 - 1)
    };
    // Slices the rays' grid intervals cover.
    let (mut s_lo, mut s_hi) = (i64::MAX, i64::MIN);
    for k in 0..n {
        if let Some((t0, t1)) = p.span[k] {
            for t in [t0, t1] {
                let s = cell_of(o.get(axis) + p.ray[k].d.get(axis) * t, axis);
                s_lo = s_lo.min(s);
                s_hi = s_hi.max(s);
            }
        }
    }
    // Corner rays and the frustum's planes (normals into the frustum).
    let ci = corners(p);
    let cdir = ci.map(|k| p.ray[k].d);
    let flat_frustum = ci[0] == ci[1] || ci[1] == ci[2];
    // Oriented by the mean corner direction, strictly inside the frustum
    // (the central ray of an even packet can lie on a plane).
    let inside = cdir[0] + cdir[1] + cdir[2] + cdir[3];
    let mut planes = [V3::splat(S::ZERO); 4];
    for q in 0..4 {
        let nq = cdir[q].cross(cdir[(q + 1) % 4]);
        planes[q] = if nq.dot(inside) < S::ZERO { -nq } else { nq };
    }
    let slices: Vec<i64> = if forward {
        (s_lo..=s_hi).collect()
    } else {
        (s_lo..=s_hi).rev().collect()
    };
    let mut alive: Vec<u32> = (0..n as u32).filter(|&k| !p.done[k as usize]).collect();
    for slice in slices {
        if alive.is_empty() {
            break;
        }
        // The footprint: corner rays at the slice's planes (or the eye, for a
        // plane behind it), extended to whole cells. A small margin of one
        // rounding step keeps it conservative.
        let a0 = origin.get(axis) + S::from_f64(slice as f64) * cs.get(axis);
        let a1 = a0 + cs.get(axis);
        let (mut bmin, mut bmax, mut cmin, mut cmax) =
            (S::INFINITY, -S::INFINITY, S::INFINITY, -S::INFINITY);
        for d in &cdir {
            for plane in [a0, a1] {
                let t = ((plane - o.get(axis)) / d.get(axis)).max(S::ZERO);
                let q = o + *d * t;
                bmin = bmin.min(q.get(b));
                bmax = bmax.max(q.get(b));
                cmin = cmin.min(q.get(c));
                cmax = cmax.max(q.get(c));
            }
        }
        let eps_b = S::gamma_bound(8) * (bmin.abs().max(bmax.abs()) + cs.get(b));
        let eps_c = S::gamma_bound(8) * (cmin.abs().max(cmax.abs()) + cs.get(c));
        let (ib0, ib1) = (cell_of(bmin - eps_b, b), cell_of(bmax + eps_b, b));
        let (ic0, ic1) = (cell_of(cmin - eps_c, c), cell_of(cmax + eps_c, c));
        // A footprint over empty bricks only holds no surface: the next
        // slice (the bricks' bits are in the first-level cache).
        let sh = flat.occupancy.shift;
        let any_occupied = ((ic0 >> sh)..=(ic1 >> sh)).any(|bc| {
            ((ib0 >> sh)..=(ib1 >> sh)).any(|bb| {
                let mut g = [0u32; 3];
                g[axis] = slice as u32;
                g[b] = (bb << sh) as u32;
                g[c] = (bc << sh) as u32;
                flat.occupancy.occupied(g)
            })
        });
        if !any_occupied {
            continue;
        }
        // Each active ray's own cells in the slice (its points at the slab
        // planes), bucketed per footprint cell: a cell tests only the rays
        // that can cross it.
        let (wb, wc) = ((ib1 - ib0 + 1) as usize, (ic1 - ic0 + 1) as usize);
        buf.buckets.resize_with(wb * wc, Vec::new);
        for bucket in buf.buckets.iter_mut().take(wb * wc) {
            bucket.clear();
        }
        for &k in &alive {
            let k = k as usize;
            let (span0, span1) = p.span[k].expect("active rays hit the grid");
            let d = p.ray[k].d;
            let inv = p.ray[k].inv_d.get(axis);
            let (ta, tb) = ((a0 - o.get(axis)) * inv, (a1 - o.get(axis)) * inv);
            let (t0, t1) = (ta.min(tb).max(span0), ta.max(tb).min(span1));
            if t0 > t1 {
                continue;
            }
            let (q0, q1) = (o + d * t0, o + d * t1);
            let (lb, hb) = (q0.get(b).min(q1.get(b)), q0.get(b).max(q1.get(b)));
            let (lc, hc) = (q0.get(c).min(q1.get(c)), q0.get(c).max(q1.get(c)));
            let rb = (
                cell_of(lb - eps_b, b).max(ib0),
                cell_of(hb + eps_b, b).min(ib1),
            );
            let rc = (
                cell_of(lc - eps_c, c).max(ic0),
                cell_of(hc + eps_c, c).min(ic1),
            );
            for ic in rc.0..=rc.1 {
                for ib in rb.0..=rb.1 {
                    buf.buckets[(ib - ib0) as usize + wb * (ic - ic0) as usize]
                        .push((k as u32, t0, t1));
                }
            }
        }
        // Cells in the order the rays meet them (the central ray's sense on
        // each axis): a ray with a surface in an early cell skips the later
        // ones it crosses beyond it.
        let order = |lo: i64, hi: i64, up: bool| {
            (0..=hi - lo).map(move |q| if up { lo + q } else { hi - q })
        };
        for ic in order(ic0, ic1, centre.get(c) >= S::ZERO) {
            for ib in order(ib0, ib1, centre.get(b) >= S::ZERO) {
                let slot = (ib - ib0) as usize + wb * (ic - ic0) as usize;
                if buf.buckets[slot].is_empty() {
                    continue;
                }
                let mut g = [0u32; 3];
                g[axis] = slice as u32;
                g[b] = ib as u32;
                g[c] = ic as u32;
                // The brick's bit first: it is in the first-level cache,
                // the cell record of an empty cell mostly is not.
                if !flat.occupancy.occupied(g) {
                    continue;
                }
                let cell = (g[0] + dims[0] * (g[1] + dims[1] * g[2])) as usize;
                if flat.cells[cell].count == 0 {
                    continue;
                }
                let lo = origin
                    + cs.mul_elem(V3::new(
                        S::from_u32(g[0]),
                        S::from_u32(g[1]),
                        S::from_u32(g[2]),
                    ));
                let rays = std::mem::take(&mut buf.buckets[slot]);
                // Culling pays off only when several rays share the cell.
                let no_culling = flat_frustum || rays.len() < 4;
                cell_packet(
                    flat,
                    p,
                    buf,
                    cell,
                    (lo, lo + cs),
                    &planes,
                    no_culling,
                    avx2,
                    &rays,
                    [b, c],
                );
                buf.buckets[slot] = rays;
            }
        }
        alive.retain(|&k| {
            let hit = p.best[k as usize].is_some();
            p.done[k as usize] |= hit;
            !hit
        });
    }
}

/// One cell for the packet: cull, test the rays that cross the cell eight
/// at a time, count per ray as `cpu-single` does, keep each ray's nearest
/// surface of the slice.
#[allow(clippy::too_many_arguments)]
fn cell_packet<S: Real>(
    flat: &FlatGrid<S>,
    p: &mut Packet<S>,
    buf: &mut CellBuf<S>,
    cell: usize,
    (lo, hi): (V3<S>, V3<S>),
    planes: &[V3<S>; 4],
    no_culling: bool,
    avx2: bool,
    rays: &[(u32, S, S)],
    axes: [usize; 2],
) {
    let refs = flat.cell_tris(cell);
    let points = flat.cell_points(cell);
    let o = p.ray[0].o;
    let omag = o.abs().max_element();
    // Structure groups and the kept triangles.
    buf.groups.clear();
    buf.kept.clear();
    let mut i = 0;
    while i < refs.len() {
        let s = flat.triangles[refs[i] as usize].structure;
        let mut j = i + 1;
        while j < refs.len() && flat.triangles[refs[j] as usize].structure == s {
            j += 1;
        }
        let ka = buf.kept.len() as u32;
        for q in i..j {
            if no_culling || !culled(&flat.triangles[refs[q] as usize], o, planes) {
                buf.kept.push(q as u32);
            }
        }
        buf.groups.push(Group {
            a: i as u32,
            b: j as u32,
            ka,
            kb: buf.kept.len() as u32,
            shared: None,
        });
        i = j;
    }
    if buf.kept.is_empty() {
        // No ray of the packet can cross a triangle here: no surface.
        return;
    }
    // The rays that cross the cell.
    let mut active = std::mem::take(&mut buf.active);
    active.clear();
    for &(k, t0, t1) in rays {
        let k = k as usize;
        // The slice's interval is the ray's span clipped to the main axis's
        // slab: the cell's other two slabs give `box_span` of the cell.
        if let Some((t_in, t_out)) = box_span_axes(&p.ray[k], lo, hi, (t0, t1), axes) {
            // Every crossing here lies beyond `t_in − slack`: none can come
            // before a surface the ray found in an earlier cell of the slice.
            if p.best[k].is_some_and(|b| t_in - slack(omag, t_in) > b.t) {
                continue;
            }
            active.push((k, t_in, t_out));
        }
    }
    for batch in active.chunks(LANES) {
        let nl = batch.len();
        buf.lanes.resize_with(LANES, Lane::default);
        let [sx, sy, sz] = p.shear[batch[0].0];
        let mut sh = LaneShear {
            k: p.perm,
            sx: [sx; LANES],
            sy: [sy; LANES],
            sz: [sz; LANES],
        };
        let mut range = [(S::INFINITY, -S::INFINITY); LANES];
        for (l, &(k, t_in, t_out)) in batch.iter().enumerate() {
            [sh.sx[l], sh.sy[l], sh.sz[l]] = p.shear[k];
            let lane = &mut buf.lanes[l];
            lane.k = k;
            lane.t_in = t_in;
            lane.t_out = t_out;
            lane.lo = t_in - slack(omag, t_in);
            lane.hi = t_out + slack(omag, t_out);
            range[l] = (lane.lo, lane.hi);
            lane.known = 0;
            lane.any_exit = false;
            lane.events.clear();
            lane.unknown.clear();
        }
        let (mut tt, mut uu, mut vv) = ([S::ZERO; LANES], [S::ZERO; LANES], [S::ZERO; LANES]);
        let mut front = [false; LANES];
        let live = (1u32 << nl) - 1;
        let half = (nl <= HALF).then(|| {
            let r: [(S, S); HALF] = std::array::from_fn(|l| range[l]);
            let sh = LaneShear {
                k: sh.k,
                sx: std::array::from_fn(|l| sh.sx[l]),
                sy: std::array::from_fn(|l| sh.sy[l]),
                sz: std::array::from_fn(|l| sh.sz[l]),
            };
            (sh, r)
        });
        for (gi, g) in buf.groups.iter().enumerate() {
            for lane in buf.lanes.iter_mut().take(nl) {
                lane.first = None;
            }
            for &q in &buf.kept[g.ka as usize..g.kb as usize] {
                let id = refs[q as usize];
                let tri = &flat.triangles[id as usize];
                let bits = if let Some((sh, range)) = &half {
                    // Half the lanes suffice (most batches: a cell holds a
                    // few of the packet's rays).
                    let (t, u, v) = (half_of(&mut tt), half_of(&mut uu), half_of(&mut vv));
                    let f = half_of(&mut front);
                    kernel(avx2, tri, o, sh, range, t, u, v, f)
                } else {
                    kernel(
                        avx2, tri, o, &sh, &range, &mut tt, &mut uu, &mut vv, &mut front,
                    )
                };
                // Only the lanes that hit.
                let mut bits = bits & live;
                while bits != 0 {
                    let l = bits.trailing_zeros() as usize;
                    bits &= bits - 1;
                    let lane = &mut buf.lanes[l];
                    let exit = is_exit(front[l], tri);
                    lane.any_exit |= exit;
                    lane.events.push(Event {
                        t: tt[l],
                        exit,
                        tri: id,
                        u: uu[l],
                        v: vv[l],
                    });
                    let t = tt[l];
                    if lane
                        .first
                        .is_none_or(|f| t < f.0 || (t == f.0 && !exit && f.1))
                    {
                        lane.first = Some((t, exit));
                    }
                }
            }
            for lane in buf.lanes.iter_mut().take(nl) {
                match lane.first {
                    Some((_, exit)) => lane.known -= i32::from(exit),
                    None => lane.unknown.push(gi as u32),
                }
            }
        }
        // Per ray: the counter and the surface, as cpu-single.
        for l in 0..nl {
            let lane = &mut buf.lanes[l];
            if !lane.any_exit {
                continue;
            }
            let k = lane.k;
            sort_events(&mut lane.events);
            let keys = &mut buf.scratch.keys;
            keys.clear();
            keys.extend(lane.events.iter().map(|e| (e.t, e.exit)));
            let exit_values = &mut buf.scratch.exit_values;
            values_at_exits(keys, lane.known, omag, exit_values);
            // No crossing of these structures in the cell: the midpoint of
            // the ray's interval first (see cpu-single), then the entry.
            let origins = [
                o + p.ray[k].d * ((lane.t_in + lane.t_out) * S::from_f64(0.5)),
                o + p.ray[k].d * lane.t_in,
            ];
            let n_unknown = lane.unknown.len() as i32;
            let mut inside = 0i32;
            let mut possible = true;
            for (idx, &gi) in lane.unknown.iter().enumerate() {
                let reach = inside + (n_unknown - idx as i32);
                if !exit_values.iter().any(|&v| v >= inside && v <= reach) {
                    possible = false;
                    break;
                }
                let g = &mut buf.groups[gi as usize];
                let (a, b) = (g.a as usize, g.b as usize);
                // A box structure by comparisons, as cpu-single; else a
                // secondary ray.
                let answer = || {
                    box_answer(flat, &refs[a..b], origins[0]).unwrap_or_else(|| {
                        inside_by_secondary(
                            (TriTest::Watertight, &mut EdgeWatch::default()),
                            flat,
                            &origins,
                            None,
                            &refs[a..b],
                            &points[a..b],
                        )
                    })
                };
                let is_in = if g.ka == g.kb {
                    // Every triangle culled: one answer for the whole packet.
                    *g.shared.get_or_insert_with(answer)
                } else {
                    answer()
                };
                inside += i32::from(is_in);
            }
            if !possible || !exit_values.contains(&inside) {
                continue;
            }
            let mut counter = lane.known - inside;
            let (t_near, t_far) = (p.t_near[k], p.t_far[k]);
            if let Some(e) = resolve(keys, &mut counter, omag, |t| t >= t_near && t <= t_far) {
                let e = lane.events[e];
                if p.best[k].is_none_or(|b| e.t < b.t) {
                    p.best[k] = Some(e);
                }
            }
        }
    }
    buf.active = active;
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::ray::dda::box_span;
    use crate::ray::tri::{watertight, WatertightRay};
    use grid::rng::SplitMix64;

    /// The lane kernel must answer bitwise as the scalar watertight test
    /// with the packet axis's rows, ties included: vertices on a coarse
    /// lattice and rays through lattice points make edge functions zero.
    #[test]
    fn lane_kernel_is_bitwise_the_scalar_watertight_test() {
        lane_kernel_check::<LANES>(false);
        lane_kernel_check::<HALF>(false);
        if simd_avx2() {
            lane_kernel_check::<LANES>(true);
            lane_kernel_check::<HALF>(true);
        }
    }

    fn lane_kernel_check<const N: usize>(avx2: bool) {
        let mut rng = SplitMix64::new(7);
        let lattice = |rng: &mut SplitMix64| (rng.below(9) as f64 - 4.0) * 0.25;
        let mut ties = 0;
        for round in 0..8000 / N {
            let v =
                |rng: &mut SplitMix64| [lattice(rng), lattice(rng), lattice(rng)].map(|x| x as f32);
            let tri = TriRecord::bare(v(&mut rng), v(&mut rng), v(&mut rng));
            let axis = round % 3;
            let forward = round % 2 == 0;
            let point = |rng: &mut SplitMix64| V3::from_array(v(rng));
            let o = point(&mut rng);
            let mut sh = LaneShear {
                k: [0; 3],
                sx: [0.0; N],
                sy: [0.0; N],
                sz: [0.0; N],
            };
            let (mut kx, mut ky) = ((axis + 1) % 3, (axis + 2) % 3);
            if !forward {
                std::mem::swap(&mut kx, &mut ky);
            }
            sh.k = [kx, ky, axis];
            let mut rays = Vec::new();
            for l in 0..N {
                // Towards a lattice point (a vertex or edge tie) or anywhere.
                let target = if l % 2 == 0 {
                    point(&mut rng)
                } else {
                    V3::new(
                        rng.range(-1.0, 1.0) as f32,
                        rng.range(-1.0, 1.0) as f32,
                        rng.range(-1.0, 1.0) as f32,
                    )
                };
                let mut d = target - o;
                let along = d.get(axis).abs().max(0.125);
                let mut a = d.to_array();
                a[axis] = if forward { along } else { -along };
                d = V3::from_array(a);
                let ray = Ray {
                    o,
                    d,
                    inv_d: V3::new(1.0 / d.x, 1.0 / d.y, 1.0 / d.z),
                };
                let inv = ray.inv_d.get(axis);
                [sh.sx[l], sh.sy[l], sh.sz[l]] = [d.get(kx) * inv, d.get(ky) * inv, inv];
                rays.push(ray);
            }
            let range = [(f32::NEG_INFINITY, f32::INFINITY); N];
            let (mut t, mut u, mut w) = ([0.0; N], [0.0; N], [0.0; N]);
            let mut front = [false; N];
            let bits = kernel(
                avx2, &tri, o, &sh, &range, &mut t, &mut u, &mut w, &mut front,
            );
            for (l, ray) in rays.iter().enumerate() {
                let wr = WatertightRay::with_axis(ray.o, ray.d, axis);
                let want = watertight(&wr, &tri);
                assert_eq!(bits >> l & 1 == 1, want.is_some(), "round {round} lane {l}");
                if let Some(h) = want {
                    assert_eq!(
                        (t[l], u[l], w[l], front[l]),
                        (h.t, h.u, h.v, h.front),
                        "round {round} lane {l}"
                    );
                    ties += usize::from(h.u == 0.0 || h.v == 0.0 || h.u + h.v == 1.0);
                }
            }
        }
        // The lattice makes edge and vertex hits common: the tie rule runs.
        assert!(ties > 20, "{ties} tied hits");
    }

    /// The packet's vectorised setup must give every ray bitwise the
    /// direction, clip interval and reciprocal `cpu-single` computes, in
    /// both kernels and at image borders.
    #[test]
    fn packet_rays_are_bitwise_the_single_rays() {
        let oblique = Camera {
            width: 37,
            height: 29,
            fovy_deg: 71.0,
            eye: DVec3::new(0.3, -2.1, 3.7),
            ..Camera::default()
        };
        // An odd width along an axis: the central column's rays have a zero
        // x component, and the origin lies on the boundary of some boxes.
        let along = Camera {
            eye: DVec3::new(0.0, 0.0, 4.0),
            target: DVec3::ZERO,
            ..oblique
        };
        let boxes = [
            ([-1.0, -1.0, -1.0], [1.0, 1.0, 1.0]),
            ([0.0, -1.0, -1.0], [1.0, 1.0, 1.0]),
            ([-0.5, -0.5, -0.5], [0.0, 0.5, 0.5]),
            ([2.0, 2.0, 2.0], [3.0, 3.0, 3.0]),
        ];
        let (mut entered, mut still) = (0, 0);
        for (camera, (lo, hi)) in [oblique, along]
            .into_iter()
            .flat_map(|c| boxes.map(|b| (c, b)))
        {
            let frame = camera.frame();
            let boxed = (
                V3::<f32>::from_dvec3(camera.eye),
                V3::from_array(lo),
                V3::from_array(hi),
            );
            for avx2 in [false, simd_avx2()] {
                let mut setup = Setup::<f32>::default();
                for (x0, x1, y0, y1) in [
                    (0, 8, 0, 8),
                    (16, 24, 8, 16),
                    (32, 37, 24, 29),
                    (5, 6, 7, 8),
                ] {
                    setup.px = (x0..x1).map(|i| frame.px(camera.width, i)).collect();
                    setup.py = (y0..y1).map(|j| frame.py(camera.height, j)).collect();
                    setup.run_with(avx2, &frame, camera.near, camera.far, boxed);
                    let w = (x1 - x0) as usize;
                    for k in 0..w * (y1 - y0) as usize {
                        let (i, j) = (x0 + (k % w) as u32, y0 + (k / w) as u32);
                        let d = frame.ray_dir(camera.width, camera.height, i, j);
                        assert_eq!(DVec3::new(setup.x[k], setup.y[k], setup.z[k]), d);
                        let (t0, t1) = frame.clip(&camera, d);
                        assert_eq!((setup.t0[k], setup.t1[k]), (t0, t1));
                        let ray = Ray::<f32>::new(camera.eye, d);
                        assert_eq!(V3::new(setup.dx[k], setup.dy[k], setup.dz[k]), ray.d);
                        assert_eq!(V3::new(setup.ix[k], setup.iy[k], setup.iz[k]), ray.inv_d);
                        let span = box_span(&ray, boxed.1, boxed.2, (t0 as f32, t1 as f32));
                        let got = setup.enters[k].then_some((setup.g0[k], setup.g1[k]));
                        assert_eq!(got, span, "pixel {i},{j} box {boxed:?}");
                        entered += usize::from(span.is_some());
                        still += usize::from(ray.d.x == 0.0);
                    }
                }
            }
        }
        assert!(entered > 100, "{entered} rays entered a box");
        assert!(still > 0, "no ray with a zero component");
    }
}
