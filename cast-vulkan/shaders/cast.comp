// The grid casters: one invocation per pixel, cast_cpu's algorithms line
// for line (cast_cpu::casters::nearest, cast_cpu::casters::counting). The
// caster is chosen by a definition:
//   MODE_NEAREST  vk-nearest: nearest hit, no counting
//   MODE_CELL     vk-cell: the counter rebuilt per cell by secondary rays
//                 for every structure (the thesis's separate pass)
//   MODE_SINGLE   vk-single: primary hits first, secondary rays only for
//                 the structures the primary ray does not decide
// and the precision by USE_F64.
#version 460
#include "tri.glsl"

// MAX_EV: crossings of one ray in one cell; MAX_UNK: undecided structures
// of one ray in one cell; more sets PIXEL_OVERFLOW. Defined by the host
// (cast_vulkan::abi::variant::RAY_BUFFER, or BIG_RAY_BUFFER for the
// recast).
#if !defined(MAX_EV) || !defined(MAX_UNK)
#error "MAX_EV and MAX_UNK come from the variant's definitions"
#endif

#ifdef MODE_PACKET
#ifndef PACKET_CAP
// Triangles of one cell staged in shared memory; larger cells are read
// from global memory, unculled.
#define PACKET_CAP 128
#endif
shared Tri sh_tri[PACKET_CAP];
shared bool sh_keep[PACKET_CAP];
shared bool sh_staged;
#endif
#include "span.glsl"

// Amanatides-Woo DDA state (cast_cpu::ray::dda::Dda).
struct Dda {
    ivec3 cell;
    ivec3 stp;
    V3 t_max;
    T t;
    T t_end;
    bool done;
    // The cell range walked: [lo, hi) (an out-of-core part; the grid).
    ivec3 lo;
    ivec3 hi;
    // The ray.
    V3 o;
    V3 inv_d;
};

// One axis of the walk's start: the cell of the entry point p (within the
// range [clo, chi)), the step and the next boundary.
void dda_axis(T o, T d, T inv_d, T origin, T cs, T inv_cs, T p, int clo, int chi,
              out int cell, out int stp, out T t_max) {
    precise T rel = (p - origin) * inv_cs;
    // Truncation equals floor after the clamp (rel >= -eps).
    int c = clamp(int(max(rel, T(-1))), clo, chi - 1);
    cell = c;
    if (d > T(0)) {
        stp = 1;
        t_max = boundary_t(o, inv_d, origin, cs, c + 1);
    } else if (d < T(0)) {
        stp = -1;
        t_max = boundary_t(o, inv_d, origin, cs, c);
    } else {
        stp = 0;
        t_max = BIG;
    }
}

// The ray's interval [t0, t1] in the box of cells [lo, hi): false when it
// misses the box.
bool cells_span(V3 o, V3 d, V3 inv_d, ivec3 lo, ivec3 hi, inout T t0, inout T t1) {
    ivec3 dims = ivec3(meta.dims);
    V3 org = meta.origin;
    V3 cs = meta.cell_size;
    precise V3 blo = V3(range_lo(lo.x, org.x, cs.x), range_lo(lo.y, org.y, cs.y), range_lo(lo.z, org.z, cs.z));
    precise V3 bhi = V3(range_hi(hi.x, dims.x, org.x, cs.x, meta.max_corner.x),
                        range_hi(hi.y, dims.y, org.y, cs.y, meta.max_corner.y),
                        range_hi(hi.z, dims.z, org.z, cs.z, meta.max_corner.z));
    return box_span(o, d, inv_d, blo, bhi, t0, t1);
}

bool dda_start(V3 o, V3 d, V3 inv_d, T t_min, T t_max, out Dda w) {
    ivec3 lo = ivec3(PART_LO);
    ivec3 hi = ivec3(min(PART_HI, meta.dims));
    V3 org = meta.origin;
    V3 cs = meta.cell_size;
    T t0 = t_min;
    T t1 = t_max;
    if (!cells_span(o, d, inv_d, lo, hi, t0, t1)) {
        return false;
    }
    precise V3 p = o + d * t0;
    dda_axis(o.x, d.x, inv_d.x, org.x, cs.x, meta.inv_cell_size.x, p.x, lo.x, hi.x,
             w.cell.x, w.stp.x, w.t_max.x);
    dda_axis(o.y, d.y, inv_d.y, org.y, cs.y, meta.inv_cell_size.y, p.y, lo.y, hi.y,
             w.cell.y, w.stp.y, w.t_max.y);
    dda_axis(o.z, d.z, inv_d.z, org.z, cs.z, meta.inv_cell_size.z, p.z, lo.z, hi.z,
             w.cell.z, w.stp.z, w.t_max.z);
    w.t = t0;
    w.t_end = t1;
    w.done = false;
    w.lo = lo;
    w.hi = hi;
    w.o = o;
    w.inv_d = inv_d;
    return true;
}

// The index in `cells` of cell `c` of the walked box [lo, hi): the box's
// own linear order (grid::split::Part: a part holds its box's cells only;
// the whole grid's order in core).
uint part_cell(ivec3 c, ivec3 lo, ivec3 hi) {
    uvec3 r = uvec3(c - lo);
    uvec3 n = uvec3(hi - lo);
    return r.x + n.x * (r.y + n.y * r.z);
}

// The next cell: its index in `cells` and the ray interval in it.
bool dda_next(inout Dda w, out uint cell, out T t_in, out T t_out) {
    if (w.done) {
        return false;
    }
    int k = (w.t_max.x <= w.t_max.y && w.t_max.x <= w.t_max.z) ? 0 : (w.t_max.y <= w.t_max.z ? 1 : 2);
    cell = part_cell(w.cell, w.lo, w.hi);
    T tk = at(w.t_max, k);
    t_in = w.t;
    t_out = min(tk, w.t_end);
    if (tk >= w.t_end) {
        w.done = true;
        return true;
    }
    w.t = tk;
    V3 o = w.o;
    V3 inv = w.inv_d;
    if (k == 0) {
        w.cell.x += w.stp.x;
        w.done = w.cell.x < w.lo.x || w.cell.x >= w.hi.x;
        w.t_max.x = boundary_t(o.x, inv.x, meta.origin.x, meta.cell_size.x, w.cell.x + (w.stp.x > 0 ? 1 : 0));
    } else if (k == 1) {
        w.cell.y += w.stp.y;
        w.done = w.cell.y < w.lo.y || w.cell.y >= w.hi.y;
        w.t_max.y = boundary_t(o.y, inv.y, meta.origin.y, meta.cell_size.y, w.cell.y + (w.stp.y > 0 ? 1 : 0));
    } else {
        w.cell.z += w.stp.z;
        w.done = w.cell.z < w.lo.z || w.cell.z >= w.hi.z;
        w.t_max.z = boundary_t(o.z, inv.z, meta.origin.z, meta.cell_size.z, w.cell.z + (w.stp.z > 0 ? 1 : 0));
    }
    return true;
}

// Whether the brick of the walk's cell may hold references
// (grid::flat::Occupancy::occupied).
bool dda_occupied(Dda w) {
    uint s = meta.occ_shift;
    uvec3 b = uvec3(w.cell) >> s;
    uvec3 bd = (meta.dims + uvec3((1u << s) - 1u)) >> s;
    uint i = b.x + bd.x * (b.y + bd.y * b.z);
    return (occ_bits[i >> 5] & (1u << (i & 31u))) != 0u;
}

// One axis of dda_leave_brick: the far boundary of the brick of cell c
// in the step direction (within the walked range [lo, hi)) and its
// parameter (BIG for an axis the ray does not move along).
void brick_far(int c, int st, int lo, int hi, int s, T o, T inv, T org, T cs,
               out int far_b, out T tb) {
    far_b = 0;
    tb = BIG;
    if (st != 0) {
        int b = c >> s;
        far_b = st > 0 ? min((b + 1) << s, hi) : max(b << s, lo);
        tb = boundary_t(o, inv, org, cs, far_b);
    }
}

// One axis that is not the exit axis: every boundary the walk takes before
// the exit, and at the exit parameter too for a lower axis (the walk's
// tie rule). At most 2^s - 1 steps: the brick's far boundary is later.
void brick_catch_up(inout int c, inout T t_max, int st, bool ties, T t_exit, T o, T inv, T org,
                    T cs) {
    if (st != 0) {
        while (t_max < t_exit || (ties && t_max == t_exit)) {
            c += st;
            t_max = boundary_t(o, inv, org, cs, c + (st > 0 ? 1 : 0));
        }
    }
}

// The exit axis: into the first cell after the brick.
void brick_cross(inout int c, inout T t_max, int st, int far_b, int lo, int hi, T o, T inv,
                 T org, T cs, out bool done) {
    int nc = st > 0 ? far_b : far_b - 1;
    c = nc;
    done = nc < lo || nc >= hi;
    t_max = boundary_t(o, inv, org, cs, nc + (st > 0 ? 1 : 0));
}

// Moves the walk to the first cell after its brick, or ends it when the
// ray's interval or the walked range ends first
// (cast_cpu::ray::dda::Dda::leave_brick: the state stepping would reach,
// boundary for boundary, the tie rule included). Axis by axis, without
// run-time vector indices.
void dda_leave_brick(inout Dda w) {
    int s = int(meta.occ_shift);
    ivec3 fb;
    V3 tb;
    brick_far(w.cell.x, w.stp.x, w.lo.x, w.hi.x, s, w.o.x, w.inv_d.x, meta.origin.x,
              meta.cell_size.x, fb.x, tb.x);
    brick_far(w.cell.y, w.stp.y, w.lo.y, w.hi.y, s, w.o.y, w.inv_d.y, meta.origin.y,
              meta.cell_size.y, fb.y, tb.y);
    brick_far(w.cell.z, w.stp.z, w.lo.z, w.hi.z, s, w.o.z, w.inv_d.z, meta.origin.z,
              meta.cell_size.z, fb.z, tb.z);
    int a = (tb.x <= tb.y && tb.x <= tb.z) ? 0 : (tb.y <= tb.z ? 1 : 2);
    T t_exit = at(tb, a);
    if (t_exit >= w.t_end) {
        w.done = true;
        return;
    }
    if (a != 0) {
        // x is below the exit axis: it takes the ties too.
        brick_catch_up(w.cell.x, w.t_max.x, w.stp.x, true, t_exit, w.o.x, w.inv_d.x,
                       meta.origin.x, meta.cell_size.x);
    }
    if (a != 1) {
        brick_catch_up(w.cell.y, w.t_max.y, w.stp.y, a > 1, t_exit, w.o.y, w.inv_d.y,
                       meta.origin.y, meta.cell_size.y);
    }
    if (a != 2) {
        brick_catch_up(w.cell.z, w.t_max.z, w.stp.z, false, t_exit, w.o.z, w.inv_d.z,
                       meta.origin.z, meta.cell_size.z);
    }
    bool done;
    if (a == 0) {
        brick_cross(w.cell.x, w.t_max.x, w.stp.x, fb.x, w.lo.x, w.hi.x, w.o.x, w.inv_d.x,
                    meta.origin.x, meta.cell_size.x, done);
    } else if (a == 1) {
        brick_cross(w.cell.y, w.t_max.y, w.stp.y, fb.y, w.lo.y, w.hi.y, w.o.y, w.inv_d.y,
                    meta.origin.y, meta.cell_size.y, done);
    } else {
        brick_cross(w.cell.z, w.t_max.z, w.stp.z, fb.z, w.lo.z, w.hi.z, w.o.z, w.inv_d.z,
                    meta.origin.z, meta.cell_size.z, done);
    }
    w.done = done;
    w.t = t_exit;
}

// dda_next, passing over the bricks the occupancy bits mark empty.
bool dda_next_occupied(inout Dda w, out uint cell, out T t_in, out T t_out) {
    while (!w.done && !dda_occupied(w)) {
        dda_leave_brick(w);
    }
    return dda_next(w, cell, t_in, t_out);
}

#include "cell.glsl"

// The adaptive build of vk-single (ADAPTIVE_INLINE, f32): uncertain cells
// answered in f64 in the same pass (f64.glsl).
#if defined(ADAPTIVE_INLINE) && defined(MODE_SINGLE) && !defined(MODE_PACKET) && !defined(USE_F64)
#define INLINE64
#include "f64.glsl"

// The cell coordinates of index c of the walked box (part_cell inverted).
ivec3 cell_coords(uint c) {
    uvec3 lo = params.part_lo;
    uvec3 n = min(params.part_hi, meta.dims) - lo;
    return ivec3(lo + uvec3(c % n.x, (c / n.x) % n.y, c / (n.x * n.y)));
}
#endif

#ifdef MODE_NEAREST
void main() {
    uint px, py, idx;
    if (!pixel_of_invocation(px, py, idx)) {
        return;
    }
    V3 o = ray_origin(px, py);
    V3 d, inv_d;
    T t_near, t_far;
    setup_ray(px, py, d, t_near, t_far, inv_d);
    Dda walk;
    if (!dda_start(o, d, inv_d, t_near, t_far, walk)) {
        write_miss(idx, 0u);
        return;
    }
    uint c;
    T t_in, t_out;
    while (dda_next_occupied(walk, c, t_in, t_out)) {
        Cell cell = cells[c];
        T lo = t_in - gamma_bound(8u) * abs(t_in);
        T hi = t_out + gamma_bound(8u) * abs(t_out);
        bool have = false;
        THit best;
        uint best_id = 0u;
        for (uint k = 0u; k < cell.count; k++) {
            uint id = ref_tris[cell.first + k];
            Tri tri = tris[id];
            THit h;
            if (moller_trumbore(o, d, tri.v0, tri.v1, tri.v2, h) && h.t >= lo && h.t <= hi && (!have || h.t < best.t)) {
                have = true;
                best = h;
                best_id = id;
            }
        }
        if (have) {
            write_hit(idx, best.t, best.u, best.v, tris[best_id].id, 0u);
            return;
        }
    }
    write_miss(idx, 0u);
}
#else
// Writes the visible hit (buffer index hit_id, hit_t) under its global
// triangle id, with barycentrics from the
// primary ray's test of that triangle.
void write_visible(uint idx, WRay wray, T hit_t, uint hit_id, uint flags) {
    Tri tri = tris[hit_id];
    THit h;
    intersect_tri(wray, tri, h);
    write_hit(idx, hit_t, h.u, h.v, tri.id, flags);
}

// Notes the entry of the first cell that left the ray uncertain.
void note_uncertain(uint before, uint after, T t_in) {
    if ((after & PIXEL_UNCERTAIN) != 0u && (before & PIXEL_UNCERTAIN) == 0u
        && (g_restart == 0.0 || float(t_in) < g_restart)) {
        g_restart = float(t_in);
    }
}

#ifdef PARTS_JOINED
// The joined walk over out-of-core parts (common.glsl): the in-core walk
// over the whole grid, each cell read from the part that holds it. The
// walk is clamped to its part's box (the brick skipping and the range
// checks); where it steps out of the box into the grid, the split tree
// names the part of the cell it stepped into, and the walk goes on there
// from the same state: the cells, their order and their intervals are the
// in-core walk's, bit for bit.

// The part holding cell c of the grid (the split tree's leaf).
uint part_of(ivec3 c) {
    uint node = 0u;
    for (uint i = 0u; i < uint(JOINED_MAX); i++) {
        uint a = 3u + 4u * node;
        uint axis = part_table[a];
        int v = axis == 0u ? c.x : (axis == 1u ? c.y : c.z);
        uint next = v < int(part_table[a + 1u]) ? part_table[a + 2u] : part_table[a + 3u];
        if ((next & uint(TABLE_LEAF)) != 0u) {
            return next & ~uint(TABLE_LEAF);
        }
        node = next;
    }
    return 0u;
}

// Enters the part of the walk's cell: its buffers, and its box as the
// walk's range.
void enter_part_of(inout Dda w) {
    uint p = part_of(w.cell);
    uint at = part_table[1] + 6u * p;
    g_part_lo = uvec3(part_table[at], part_table[at + 1u], part_table[at + 2u]);
    g_part_hi = uvec3(part_table[at + 3u], part_table[at + 4u], part_table[at + 5u]);
    w.lo = ivec3(g_part_lo);
    w.hi = ivec3(min(g_part_hi, meta.dims));
    enter_part(p);
}

// The walk's start: the in-core start over the whole grid, in the part of
// its first cell; false when the ray misses the grid.
bool joined_start(V3 o, V3 d, V3 inv_d, T t_min, T t_max, out Dda w) {
    g_part_lo = uvec3(0u);
    g_part_hi = meta.dims;
    if (!dda_start(o, d, inv_d, t_min, t_max, w)) {
        return false;
    }
    enter_part_of(w);
    return true;
}

// dda_next_occupied over the parts: where the walk ended by leaving its
// part's box into the grid, on in the part of the cell it stepped into
// (the walk ends otherwise when its interval ends, its cell then still in
// the box, or when it leaves the grid). One loop for every part, so that
// the invocations of a subgroup walk their own parts independently.
bool joined_next(inout Dda w, out uint cell, out T t_in, out T t_out) {
    uint c0 = CLK();
    while (!dda_next_occupied(w, cell, t_in, t_out)) {
        CLK_ADD(ST_CLK_WALK, c0);
        uint c1 = CLK();
        bool in_box = all(greaterThanEqual(w.cell, w.lo)) && all(lessThan(w.cell, w.hi));
        bool in_grid = all(greaterThanEqual(w.cell, ivec3(0))) && all(lessThan(w.cell, ivec3(meta.dims)));
        if (in_box || !in_grid) {
            CLK_ADD(ST_CLK_PART, c1);
            return false;
        }
        enter_part_of(w);
        w.done = false;
        CLK_ADD(ST_CLK_PART, c1);
        c0 = CLK();
    }
    CLK_ADD(ST_CLK_WALK, c0);
    return true;
}
#else
// dda_next_occupied, timed by the clocked build.
bool walk_next(inout Dda w, out uint cell, out T t_in, out T t_out) {
    uint c0 = CLK();
    bool more = dda_next_occupied(w, cell, t_in, t_out);
    CLK_ADD(ST_CLK_WALK, c0);
    return more;
}
#endif

// One ray through the grid by the DDA (cast_cpu::count::walk::trace_event),
// walking from t_start (>= t_near; the cells before it are known to hold
// no visible surface), answers accepted in [t_near, t_far].
void trace_from(uint idx, V3 o, V3 d, V3 inv_d, WRay wray, T omag, T t_start, T t_near, T t_far) {
    uint flags = 0u;
    Dda walk;
    CLK_RAY_START();
#ifdef PARTS_JOINED
    // A part's uncertainty stays in flags through the later parts, as
    // the pass-by-pass walk carries it (ENTRY_CARRY).
    uint c1 = CLK();
    bool entered = joined_start(o, d, inv_d, t_start, t_far, walk);
    CLK_ADD(ST_CLK_PART, c1);
    if (!entered) {
#else
    if (!dda_start(o, d, inv_d, t_start, t_far, walk)) {
#endif
        write_miss(idx, flags);
        return;
    }
    STAT(ST_RAYS, 1u);
    uint c;
    T t_in, t_out;
#ifdef PARTS_JOINED
    while (joined_next(walk, c, t_in, t_out)) {
#else
    while (walk_next(walk, c, t_in, t_out)) {
#endif
        Cell cell = cells[c];
        STAT(ST_CELLS, 1u);
        if (cell.count == 0u) {
            continue;
        }
        STAT(ST_SURFACE, 1u);
        STAT(ST_REFS, cell.count);
        T hit_t;
        uint hit_id;
        uint before = flags;
        int r = cell_hit(cell, t_in, t_out, o, d, wray, omag, t_near, t_far, flags, hit_t, hit_id);
        note_uncertain(before, flags, t_in);
        if (r > 0) {
            write_visible(idx, wray, hit_t, hit_id, flags);
            return;
        }
        if (r < 0) {
            break;
        }
    }
    write_miss(idx, flags);
}

#if defined(INLINE64) && !defined(RAY64_ONLY)
#ifndef UNC_CELLS
// Uncertain cells of one ray answered in f64 in the pass; a ray with more
// is recast whole by the list pass (PIXEL_UNCERTAIN, as without the build).
#define UNC_CELLS 4
#endif

// trace_from of the adaptive build: the f32 walk passes over the cells
// whose crossings f32 cannot order, noting them, and stops at the first
// certain hit; then, with the walk's state dead (no f64 value is live in
// the f32 steps, none of the walk in the f64 ones), the noted cells get
// their f64 answers in walk order: the first f64 hit wins, else the f32
// answer stands. Every cell rebuilds its counter, so the cells are
// independent of each other.
void trace_adaptive(uint idx, V3 o, V3 d, V3 inv_d, WRay wray, T omag, T t_near, T t_far) {
    uint flags = 0u;
    Dda walk;
    if (!dda_start(o, d, inv_d, t_near, t_far, walk)) {
        write_miss(idx, flags);
        return;
    }
    uint noted[UNC_CELLS];
    uint n_noted = 0u;
    bool have = false;
    T best_t = T(0);
    uint best_id = 0u;
    uint c;
    T t_in, t_out;
    while (dda_next_occupied(walk, c, t_in, t_out)) {
        Cell cell = cells[c];
        if (cell.count == 0u) {
            continue;
        }
        T hit_t;
        uint hit_id;
        uint cf = 0u;
        int r = cell_hit(cell, t_in, t_out, o, d, wray, omag, t_near, t_far, cf, hit_t, hit_id);
        if ((cf & PIXEL_UNCERTAIN) != 0u && (flags & PIXEL_UNCERTAIN) == 0u) {
            note_uncertain(0u, cf, t_in);
            if (n_noted < UNC_CELLS) {
                noted[n_noted++] = c;
                continue;
            }
            // Too many: the whole ray goes to the recast, from its first
            // uncertain cell (g_restart), as without the build.
            flags |= PIXEL_UNCERTAIN;
            n_noted = 0u;
        }
        flags |= cf & PIXEL_OVERFLOW;
        if (r > 0) {
            have = true;
            best_t = hit_t;
            best_id = hit_id;
            break;
        }
        if (r < 0) {
            break;
        }
    }
    if (n_noted > 0u && (flags & PIXEL_OVERFLOW) == 0u) {
        Ray64 r64 = ray64_of(idx % params.width, idx / params.width);
        flags |= PIXEL_RESOLVED;
        for (uint k = 0u; k < n_noted; k++) {
            uint nc = noted[k];
            double t64;
            uint id64;
            uint f64f = 0u;
            int q = cell_hit_f64(cells[nc], cell_coords(nc), r64, f64f, t64, id64);
            if (q > 0) {
                write_visible_f64(idx, r64, t64, id64, flags);
                return;
            }
            if (q < 0) {
                // Recast whole with the large buffers.
                flags |= PIXEL_OVERFLOW;
                break;
            }
        }
    }
    if (have) {
        write_visible(idx, wray, best_t, best_id, flags);
    } else {
        write_miss(idx, flags);
    }
}
#endif

void trace_single(uint idx, V3 o, V3 d, V3 inv_d, WRay wray, T omag, T t_near, T t_far) {
    trace_from(idx, o, d, inv_d, wray, omag, t_near, t_near, t_far);
}

#ifndef MODE_PACKET
void main() {
    uint px, py, idx;
    if (!pixel_of_invocation(px, py, idx)) {
        return;
    }
    V3 o = ray_origin(px, py);
    V3 d, inv_d;
    T t_near, t_far;
#ifdef INLINE64
    // The f64 ray rounded to f32, as cast_cpu's f32 casters take it (the
    // f32 arithmetic of ray_dir moves the ray by a few units of f32
    // roundoff, enough to put it on the other side of an edge than the
    // exact ray without any near tie along it), and the f64 instance's
    // ray the same.
    dvec3 d64, inv64;
    double tn64, tf64;
    setup_ray64(px, py, d64, tn64, tf64, inv64);
    o = V3(ray_origin64(px, py));
    d = V3(d64);
    t_near = T(tn64);
    t_far = T(tf64);
    inv_d = V3(d.x != T(0) ? T(1) / d.x : BIG, d.y != T(0) ? T(1) / d.y : BIG,
               d.z != T(0) ? T(1) / d.z : BIG);
#else
    setup_ray(px, py, d, t_near, t_far, inv_d);
#endif
    T omag = max(max(abs(o.x), abs(o.y)), abs(o.z));
    T t_start = t_near;
    float rs = (params.flags & PARAM_RESTART) != 0u ? uintBitsToFloat(list[params.restart_offset + g_list_k]) : 0.0;
    if (rs > 0.0) {
        // Back off by the f32 rounding of the entry parameter (the pass
        // that noted it may have run in f32): starting early is always
        // right, only slower.
        T r = T(rs);
        t_start = max(t_near, r - T(64.0 / 16777216.0) * (omag + abs(r)));
    }
    if ((params.flags & PARAM_PARTS) != 0u) {
        // A part's box test is nested in this one (span.glsl's slab is
        // monotone in the box), so a miss here is a miss in every part.
        T t0 = t_start;
        T t1 = t_far;
        if (!box_span(o, d, inv_d, meta.origin, meta.max_corner, t0, t1)) {
            write_miss(idx, PIXEL_OUTSIDE);
            return;
        }
    }
#if defined(INLINE64) && !defined(RAY64_ONLY)
    // The adaptive build's passes start at the eye (its list passes are
    // overflow recasts).
    trace_adaptive(idx, o, d, inv_d, make_wray(o, d), omag, t_near, t_far);
#else
    // RAY64_ONLY (single-r64, the adaptive recast's f32 pass): the f64 ray
    // rounded, the plain walk; uncertain rays are listed for the f64 pass.
    // PARTS_JOINED: the walk goes through every part (trace_from).
    trace_from(idx, o, d, inv_d, make_wray(o, d), omag, t_start, t_near, t_far);
#endif
}
#else
// vk-packet (cast_cpu::packet on the GPU): one work group per packet of
// pixels. The four corner rays go to shared memory; the packet walks the
// grid slice by slice along the main axis of its central ray (Wald et al.
// 2006); per slice the corner rays bound the footprint, extended to whole
// cells; per cell the work group stages the triangles in shared memory and
// culls them against the packet's frustum once, then every ray of the
// packet that crosses the cell runs cpu-single's cell step on the staged
// records (secondary rays test the whole structure, culled triangles
// included, so culling never hides a triangle from them). A hit in one
// slice is nearer than anything in a later slice; the packet stops when
// every ray is done. Packets whose rays do not all move the same way
// along the main axis are cast ray by ray.
shared V3 sh_plane[4];
shared int sh_axis;
shared bool sh_coherent;
shared int sh_smin;
shared int sh_smax;
shared uint sh_active;

int slice_of(T x, int k) {
    int s = int(max((x - at(meta.origin, k)) * at(meta.inv_cell_size, k), T(-1)));
    return clamp(s, 0, int(atu(meta.dims, k)) - 1);
}

int cell_index_of(T x, int k) {
    return clamp(int(floor((x - at(meta.origin, k)) * at(meta.inv_cell_size, k))), 0, int(atu(meta.dims, k)) - 1);
}

// Whether the triangle lies strictly outside one of the frustum's planes
// (through the eye o), beyond the rounding bound of the side test.
bool frustum_culled(Tri t, V3 o) {
    for (int i = 0; i < 4; i++) {
        V3 n = sh_plane[i];
        precise V3 a = t.v0 - o;
        precise V3 b = t.v1 - o;
        precise V3 c = t.v2 - o;
        T g = gamma_bound(16u);
        if (pdot(n, a) < -g * dot(abs(n), abs(a)) && pdot(n, b) < -g * dot(abs(n), abs(b))
            && pdot(n, c) < -g * dot(abs(n), abs(c))) {
            return true;
        }
    }
    return false;
}

// The cells of slice s (along axis k) that the packet's corner rays (and
// so every ray of the packet) cross: the footprint of the corner rays
// between the slice's planes, widened by the rounding bound, to cells.
void footprint(V3 corner[4], V3 o, T omag, int k, int s, out int iu0, out int iu1, out int iv0, out int iv1) {
    int ua = (k + 1) % 3;
    int va = (k + 2) % 3;
    T g = gamma_bound(16u);
    T a = at(meta.origin, k) + T(s) * at(meta.cell_size, k);
    T b = a + at(meta.cell_size, k);
    T umin = BIG, umax = -BIG, vmin = BIG, vmax = -BIG;
    for (int c = 0; c < 4; c++) {
        V3 cd = corner[c];
        for (int e = 0; e < 2; e++) {
            T t = max(((e == 0 ? a : b) - at(o, k)) / at(cd, k), T(0));
            V3 p = o + cd * t;
            umin = min(umin, at(p, ua));
            umax = max(umax, at(p, ua));
            vmin = min(vmin, at(p, va));
            vmax = max(vmax, at(p, va));
        }
    }
    T eu = g * (omag + abs(umin) + abs(umax));
    T ev = g * (omag + abs(vmin) + abs(vmax));
    iu0 = cell_index_of(umin - eu, ua);
    iu1 = cell_index_of(umax + eu, ua);
    iv0 = cell_index_of(vmin - ev, va);
    iv1 = cell_index_of(vmax + ev, va);
}

void main() {
    uint px = gl_GlobalInvocationID.x;
    uint py = gl_GlobalInvocationID.y;
    bool valid = px < params.width && py < params.height;
    uint idx = py * params.width + px;
    uint li = gl_LocalInvocationIndex;
    uint group = WG_X * WG_Y;
    // Invocations past the image border walk along (barriers) with a
    // clamped ray and write nothing.
    V3 o = ray_origin(min(px, params.width - 1u), min(py, params.height - 1u));
    V3 d, inv_d;
    T t_near, t_far;
    setup_ray(min(px, params.width - 1u), min(py, params.height - 1u), d, t_near, t_far, inv_d);
    WRay wray = make_wray(o, d);
    T omag = max(max(abs(o.x), abs(o.y)), abs(o.z));
    V3 corner[4];
    {
        uint x0 = gl_WorkGroupID.x * WG_X;
        uint y0 = gl_WorkGroupID.y * WG_Y;
        uint x1 = min(x0 + WG_X - 1u, params.width - 1u);
        uint y1 = min(y0 + WG_Y - 1u, params.height - 1u);
        // Counter-clockwise around the packet: (x0,y0) (x1,y0) (x1,y1) (x0,y1).
        corner[0] = ray_dir(x0, y0);
        corner[1] = ray_dir(x1, y0);
        corner[2] = ray_dir(x1, y1);
        corner[3] = ray_dir(x0, y1);
    }
    if (li == 0u) {
        sh_smin = 0x7FFFFFFF;
        sh_smax = -1;
        // Nothing staged: the single-ray fallback reads global memory
        // (regression: it read stale shared records and missed hits).
        sh_staged = false;
    }
    barrier();
    if (li == 0u) {
        V3 m = corner[0] + corner[1] + corner[2] + corner[3];
        V3 am = abs(m);
        int k = (am.x >= am.y && am.x >= am.z) ? 0 : (am.y >= am.z ? 1 : 2);
        bool ok = true;
        for (int i = 0; i < 4; i++) {
            T c = at(corner[i], k);
            ok = ok && c != T(0) && ((c > T(0)) == (at(m, k) > T(0)));
        }
        sh_axis = k;
        // Parallel rays from origins of their own share no apex for the
        // frustum planes: an orthographic view goes ray by ray.
        sh_coherent = ok && (params.flags & PARAM_ORTHO) == 0u;
        for (int i = 0; i < 4; i++) {
            V3 n = pcross(corner[i], corner[(i + 1) % 4]);
            sh_plane[i] = pdot(n, m) < T(0) ? -n : n;
        }
    }
    barrier();
    if (!sh_coherent) {
        if (valid) {
            trace_single(idx, o, d, inv_d, wray, omag, t_near, t_far);
        }
        return;
    }
    int k = sh_axis;
    int ua = (k + 1) % 3;
    int va = (k + 2) % 3;
    T r0 = t_near;
    T r1 = t_far;
    bool span = valid && box_span(o, d, inv_d, meta.origin, meta.max_corner, r0, r1);
    int s_out = 0;
    if (span) {
        int s_in = slice_of(at(o, k) + at(d, k) * r0, k);
        s_out = slice_of(at(o, k) + at(d, k) * r1, k);
        atomicMin(sh_smin, min(s_in, s_out));
        atomicMax(sh_smax, max(s_in, s_out));
    }
    barrier();
    int smin = sh_smin;
    int smax = sh_smax;
    int step = at(corner[0], k) > T(0) ? 1 : -1;
    bool done = !span;
    uint flags = 0u;
    bool have = false;
    T best_t = T(0);
    uint best_id = 0u;
    bool over = false;
    T over_t = BIG;
    T g = gamma_bound(16u);
    int nslices = smax >= smin ? smax - smin + 1 : 0;
    if (params.loop_budget != 0u) {
        // The same decision in every invocation (uniform): packets too
        // wide in cells for the device's loop budget go ray by ray.
        uint planned = 0u;
        for (int i = 0; i < nslices; i++) {
            int iu0, iu1, iv0, iv1;
            footprint(corner, o, omag, k, smin + i, iu0, iu1, iv0, iv1);
            planned += uint((iu1 - iu0 + 1) * (iv1 - iv0 + 1));
        }
        if (planned > params.loop_budget) {
            if (valid) {
                trace_single(idx, o, d, inv_d, wray, omag, t_near, t_far);
            }
            return;
        }
    }
    for (int i = 0; i < nslices; i++) {
        int s = step > 0 ? smin + i : smax - i;
        int iu0, iu1, iv0, iv1;
        footprint(corner, o, omag, k, s, iu0, iu1, iv0, iv1);
        for (int iv = iv0; iv <= iv1; iv++) {
            for (int iu = iu0; iu <= iu1; iu++) {
                // (s, iu, iv) on axes (k, k+1, k+2).
                ivec3 cc = k == 0 ? ivec3(s, iu, iv) : (k == 1 ? ivec3(iv, s, iu) : ivec3(iu, iv, s));
                // Footprint cells outside the part's box hold nothing here.
                ivec3 plo = ivec3(params.part_lo);
                ivec3 phi = ivec3(min(params.part_hi, meta.dims));
                if (any(lessThan(cc, plo)) || any(greaterThanEqual(cc, phi))) {
                    continue;
                }
                Cell cell = cells[part_cell(cc, plo, phi)];
                if (cell.count == 0u) {
                    continue;
                }
                barrier();
                bool staged = cell.count <= uint(PACKET_CAP);
                if (li == 0u) {
                    sh_staged = staged;
                }
                if (staged) {
                    for (uint r = li; r < cell.count; r += group) {
                        Tri t = tris[ref_tris[cell.first + r]];
                        sh_tri[r] = t;
                        sh_keep[r] = !frustum_culled(t, o);
                    }
                }
                barrier();
                if (!done) {
                    V3 lo = meta.origin + V3(cc) * meta.cell_size;
                    V3 hi = lo + meta.cell_size;
                    V3 eps = g * (V3(omag) + abs(lo) + abs(hi));
                    T ti = r0;
                    T to = r1;
                    if (box_span(o, d, inv_d, lo - eps, hi + eps, ti, to)) {
                        T ht;
                        uint hid;
                        uint cf = 0u;
                        int r = cell_hit(cell, ti, to, o, d, wray, omag, t_near, t_far, cf, ht, hid);
                        note_uncertain(0u, cf, ti);
                        flags |= cf & PIXEL_UNCERTAIN;
                        if (r > 0 && (!have || ht < best_t)) {
                            have = true;
                            best_t = ht;
                            best_id = hid;
                        }
                        if (r < 0) {
                            over = true;
                            over_t = min(over_t, ti);
                        }
                    }
                }
            }
        }
        // A cell that overflowed matters only if it may hold a nearer hit
        // than the slice's best (cells of a slice come in no ray order).
        if (over && !(have && best_t < over_t - slack(omag, over_t))) {
            flags |= PIXEL_OVERFLOW;
            have = false;
            done = true;
        }
        if (have || (step > 0 ? s >= s_out : s <= s_out)) {
            done = true;
        }
        barrier();
        if (li == 0u) {
            sh_active = 0u;
        }
        barrier();
        if (!done) {
            atomicAdd(sh_active, 1u);
        }
        barrier();
        if (sh_active == 0u) {
            break;
        }
    }
    if (valid) {
        if (have && (flags & PIXEL_OVERFLOW) == 0u) {
            write_visible(idx, wray, best_t, best_id, flags);
        } else {
            write_miss(idx, flags);
        }
    }
}
#endif
#endif
