// The f64 instance of the cell step, for the adaptive build of the f32
// single-ray caster (ADAPTIVE_INLINE): a cell whose f32 crossings cannot be
// ordered with confidence is evaluated again in f64, in the same
// invocation, from the f64 scene (bindings 10-13: its metadata, reference
// points, triangle records and frame parameters), and the walk goes on in
// f32. vk-single rebuilds the counter in every cell (primary crossings,
// then secondary rays), so one cell's answer depends on that cell alone:
// the f64 answer of the uncertain cells and the f32 answer of the others
// is the f64 frame wherever f32 was certain, as for the recast of whole
// rays, without a second pass, a list or a wait for the host.
//
// The same sources as the f32 instance: every precision-bound name gets a
// `64` twin by the definitions below, the state without reals is shared
// (cell.glsl), and the f32 definitions are restored at the end.
#define SECOND_PRECISION
#undef T
#undef V3
#undef UNIT_ROUNDOFF
#undef BIG
#define T double
#define V3 dvec3
#define UNIT_ROUNDOFF (1.0lf / 9007199254740992.0lf)
#define BIG 1.0e300lf
#define gamma_bound gamma_bound64
#define Meta Meta64
#define Tri Tri64
#define Params Params64
#define WRay WRay64
#define THit THit64
#define meta meta64
#ifndef RAY64_ONLY
#define tris tris64
#define ref_points ref_points64
#endif
#define params params64
#define ray_dir ray_dir64
#define ray_origin ray_origin64
#define pixel_weights pixel_weights64
#define setup_ray setup_ray64
#define tri_at tri_at64
#define tri_structure tri_structure64
#define culled culled64
#define coplanar coplanar64
#define ev_t ev_t64
#define cell_hit cell_hit64

#include "records.glsl"

layout(std430, scalar, set = 0, binding = 10) readonly buffer Meta64Buf { Meta meta; };
layout(std430, scalar, set = 0, binding = 13) readonly buffer Param64Buf { Params params; };

#include "ray.glsl"

// RAY64_ONLY (the adaptive recast's f32 pass) takes the f64 ray only: the
// f64 instance of the cell step is left out, and with it the f64 scene's
// points and triangles (and their names: the joined walk's are macros).
#ifndef RAY64_ONLY
layout(std430, scalar, set = 0, binding = 11) readonly buffer RefPoint64Buf { V3 ref_points[]; };
layout(std430, scalar, set = 0, binding = 12) readonly buffer Tri64Buf { Tri tris[]; };

#include "span.glsl"
#include "tri_core.glsl"
#include "cell.glsl"

// The f64 ray of a pixel, set up at its first uncertain cell: as the f64
// caster's main() and dda_start set it up (the whole grid's box: the
// adaptive build runs in core only).
struct Ray64 {
    V3 o;
    V3 d;
    V3 inv_d;
    WRay wray;
    T omag;
    T t_near;
    T t_far;
    // The walk's interval: the grid's box within [t_near, t_far].
    T t0;
    T t1;
};

Ray64 ray64_of(uint px, uint py) {
    Ray64 r;
    r.o = ray_origin(px, py);
    setup_ray(px, py, r.d, r.t_near, r.t_far, r.inv_d);
    r.omag = max(max(abs(r.o.x), abs(r.o.y)), abs(r.o.z));
    r.wray = make_wray(r.o, r.d);
    r.t0 = r.t_near;
    r.t1 = r.t_far;
    if (!box_span(r.o, r.d, r.inv_d, meta.origin, meta.max_corner, r.t0, r.t1)) {
        // The f64 ray misses the grid: every cell's interval is empty.
        r.t1 = r.t0 - T(1);
    }
    return r;
}

// One axis of the f64 walk's interval in cell c: entered at its near
// boundary, left at its far one (the parameters the f64 walk computes,
// boundary_t for boundary_t).
void span_axis64(int c, T o, T d, T inv_d, T org, T cs, inout T t_in, inout T t_out) {
    if (d > T(0)) {
        t_in = max(t_in, boundary_t(o, inv_d, org, cs, c));
        t_out = min(t_out, boundary_t(o, inv_d, org, cs, c + 1));
    } else if (d < T(0)) {
        t_in = max(t_in, boundary_t(o, inv_d, org, cs, c + 1));
        t_out = min(t_out, boundary_t(o, inv_d, org, cs, c));
    }
}

// The f64 answer of cell `c` (its index in `cells`, cell coordinates `cc`)
// for pixel ray r: 1 the visible hit is in it (hit_t, hit_id), 0 none, -1
// a per-ray buffer overflowed (PIXEL_OVERFLOW in flags).
int cell_hit_f64(Cell cell, ivec3 cc, Ray64 r, inout uint flags, out T hit_t, out uint hit_id) {
    T t_in = r.t0;
    T t_out = r.t1;
    span_axis64(cc.x, r.o.x, r.d.x, r.inv_d.x, meta.origin.x, meta.cell_size.x, t_in, t_out);
    span_axis64(cc.y, r.o.y, r.d.y, r.inv_d.y, meta.origin.y, meta.cell_size.y, t_in, t_out);
    span_axis64(cc.z, r.o.z, r.d.z, r.inv_d.z, meta.origin.z, meta.cell_size.z, t_in, t_out);
    return cell_hit(cell, t_in, t_out, r.o, r.d, r.wray, r.omag, r.t_near, r.t_far, flags, hit_t,
                    hit_id);
}

// write_visible for an answer of the f64 instance.
void write_visible_f64(uint idx, Ray64 r, T hit_t, uint hit_id, uint flags) {
    Tri tri = tris[hit_id];
    THit h;
    intersect_tri(r.wray, tri, h);
    write_hit(idx, float(hit_t), float(h.u), float(h.v), tri.id, flags);
}
#endif

#undef cell_hit
#undef ev_t
#undef coplanar
#undef culled
#undef tri_structure
#undef tri_at
#undef setup_ray
#undef ray_dir
#undef ray_origin
#undef pixel_weights
#undef params
#ifndef RAY64_ONLY
#undef ref_points
#undef tris
#endif
#undef meta
#undef THit
#undef WRay
#undef Params
#undef Tri
#undef Meta
#undef gamma_bound
#undef T
#undef V3
#undef UNIT_ROUNDOFF
#undef BIG
#define T float
#define V3 vec3
#define UNIT_ROUNDOFF (1.0 / 16777216.0)
#define BIG 1.0e30
#undef SECOND_PRECISION
