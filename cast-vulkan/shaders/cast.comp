// The grid casters: one invocation per pixel, cast_cpu's algorithms line
// for line (cast_cpu::nearest, cast_cpu::counting). The caster is chosen by
// a definition:
//   MODE_NEAREST  vk-nearest: nearest hit, no counting
//   MODE_CELL     vk-cell: the counter rebuilt per cell by secondary rays
//                 for every structure (the thesis's separate pass)
//   MODE_SINGLE   vk-single: primary hits first, secondary rays only for
//                 the structures the primary ray does not decide
// and the precision by USE_F64.
#version 460
#include "tri.glsl"

#ifndef MAX_EV
// Crossings of one ray in one cell; more sets PIXEL_OVERFLOW.
#define MAX_EV 32
#endif
#ifndef MAX_UNK
// Undecided structures of one ray in one cell; more sets PIXEL_OVERFLOW.
#define MAX_UNK 32
#endif

// The interval of the ray in the box [lo, hi] within [t_in, t_out]
// (cast_cpu::nearest::box_span).
bool box_span(V3 o, V3 d, V3 inv_d, V3 lo, V3 hi, inout T t_in, inout T t_out) {
    for (int k = 0; k < 3; k++) {
        if (d[k] == T(0)) {
            if (o[k] < lo[k] || o[k] > hi[k]) {
                return false;
            }
            continue;
        }
        precise T a = (lo[k] - o[k]) * inv_d[k];
        precise T b = (hi[k] - o[k]) * inv_d[k];
        t_in = max(t_in, min(a, b));
        t_out = min(t_out, max(a, b));
    }
    return t_in <= t_out;
}

// Amanatides-Woo DDA state (cast_cpu::nearest::Dda).
struct Dda {
    ivec3 cell;
    ivec3 stp;
    V3 t_max;
    V3 t_delta;
    T t;
    T t_end;
    bool done;
};

bool dda_start(V3 o, V3 d, V3 inv_d, T t_min, T t_max, out Dda w) {
    V3 lo = meta.origin;
    T t0 = t_min;
    T t1 = t_max;
    if (!box_span(o, d, inv_d, lo, meta.max_corner, t0, t1)) {
        return false;
    }
    precise V3 p = o + d * t0;
    ivec3 dims = ivec3(meta.dims);
    for (int k = 0; k < 3; k++) {
        precise T rel = (p[k] - lo[k]) * meta.inv_cell_size[k];
        // Truncation equals floor after the clamp (rel >= -eps).
        int c = clamp(int(max(rel, T(-1))), 0, dims[k] - 1);
        w.cell[k] = c;
        if (d[k] > T(0)) {
            w.stp[k] = 1;
            precise T b = lo[k] + T(c + 1) * meta.cell_size[k];
            w.t_max[k] = (b - o[k]) * inv_d[k];
            w.t_delta[k] = meta.cell_size[k] * abs(inv_d[k]);
        } else if (d[k] < T(0)) {
            w.stp[k] = -1;
            precise T b = lo[k] + T(c) * meta.cell_size[k];
            w.t_max[k] = (b - o[k]) * inv_d[k];
            w.t_delta[k] = meta.cell_size[k] * abs(inv_d[k]);
        } else {
            w.stp[k] = 0;
            w.t_max[k] = BIG;
            w.t_delta[k] = BIG;
        }
    }
    w.t = t0;
    w.t_end = t1;
    w.done = false;
    return true;
}

// The next cell: its linear index and the ray interval in it.
bool dda_next(inout Dda w, out uint cell, out T t_in, out T t_out) {
    if (w.done) {
        return false;
    }
    int k = (w.t_max.x <= w.t_max.y && w.t_max.x <= w.t_max.z) ? 0 : (w.t_max.y <= w.t_max.z ? 1 : 2);
    cell = uint(w.cell.x) + meta.dims.x * (uint(w.cell.y) + meta.dims.y * uint(w.cell.z));
    t_in = w.t;
    t_out = min(w.t_max[k], w.t_end);
    if (w.t_max[k] >= w.t_end) {
        w.done = true;
    } else {
        w.cell[k] += w.stp[k];
        if (w.cell[k] < 0 || w.cell[k] >= int(meta.dims[k])) {
            w.done = true;
        }
        w.t = w.t_max[k];
        w.t_max[k] = w.t_max[k] + w.t_delta[k];
    }
    return true;
}

// cast_cpu::counting::slack and near_tie.
T slack(T omag, T t) {
    return gamma_bound(16u) * (omag + abs(t));
}
T near_tie(T omag, T t) {
    return gamma_bound(64u) * (omag + abs(t));
}

// cast_cpu::counting::same_side: the segment lies strictly on one side of
// the triangle's plane beyond the rounding bound.
bool same_side(Tri tri, V3 p_lo, V3 p_hi) {
    precise V3 a = p_lo - tri.v0;
    precise V3 b = p_hi - tri.v0;
    precise T sa = pdot(tri.normal, a);
    precise T sb = pdot(tri.normal, b);
    precise V3 s = abs(a) + abs(b);
    precise T e = gamma_bound(16u) * (s.x + s.y + s.z);
    return (sa > e && sb > e) || (sa < -e && sb < -e);
}

#if defined(MODE_CELL) || defined(MODE_SINGLE)
// The crossings of the current cell, depth-sorted (entries first at equal
// depth): distance, and the triangle id with bit 31 set for an exit.
T ev_t[MAX_EV];
uint ev_k[MAX_EV];
uint n_ev;
// Undecided structures: reference range [lo, hi) relative to the cell's
// first reference, 16 bits each, and bit 31 of... see `unk_first`.
uint unk[MAX_UNK];
// For MODE_CELL: 0 no primary crossing, 1 first crossing an entry, 2 an exit.
uint unk_first[MAX_UNK];
uint n_unk;
// The counter after each exit, all undecided structures outside.
int exit_values[MAX_EV];
uint n_exit_values;

bool ev_exit(uint k) {
    return (ev_k[k] & 0x80000000u) != 0u;
}

// Nearest-first secondary ray from p towards the group's reference points;
// 0: no answer, 1: outside (entry first), 2: inside (exit first).
uint secondary(V3 p, uint first, uint a, uint b) {
    for (uint r = a; r < b; r++) {
        precise V3 d = ref_points[first + r] - p;
        if (d.x == T(0) && d.y == T(0) && d.z == T(0)) {
            continue;
        }
        WRay ray = make_wray(p, d);
        bool have = false;
        T bt = T(0);
        bool bexit = false;
        T limit = T(1) + gamma_bound(16u);
        for (uint k = a; k < b; k++) {
            Tri tri = tris[ref_tris[first + k]];
            THit h;
            if (intersect_tri(ray, tri, h) && h.t > T(0) && h.t <= limit) {
                bool ex = is_exit(h.front, tri.flags);
                if (!have || h.t < bt || (h.t == bt && !ex && bexit)) {
                    have = true;
                    bt = h.t;
                    bexit = ex;
                }
            }
        }
        if (have) {
            return bexit ? 2u : 1u;
        }
    }
    return 0u;
}

// cast_cpu::counting::inside_by_secondary for origins p0 then (if
// use_p1) p1, falling back to `decided` (0: none) and then the side of the
// first triangle's plane.
bool inside_by_secondary(V3 p0, V3 p1, bool use_p1, uint decided, uint first, uint a, uint b) {
    uint s = secondary(p0, first, a, b);
    if (s == 0u && use_p1) {
        s = secondary(p1, first, a, b);
    }
    if (s == 0u) {
        s = decided;
    }
    if (s != 0u) {
        return s == 2u;
    }
    Tri tri = tris[ref_tris[first + a]];
    precise V3 q = ref_points[first + a] - p0;
    return pdot(tri.normal, q) > T(0);
}

// Sorted insertion with the tie rule (entries before exits).
void push_event(T t, uint key) {
    bool exit = (key & 0x80000000u) != 0u;
    uint i = n_ev;
    while (i > 0u && (t < ev_t[i - 1u] || (t == ev_t[i - 1u] && !exit && ev_exit(i - 1u)))) {
        ev_t[i] = ev_t[i - 1u];
        ev_k[i] = ev_k[i - 1u];
        i--;
    }
    ev_t[i] = t;
    ev_k[i] = key;
    n_ev++;
}

// cast_cpu::counting::resolve over the cell's events from `counter`:
// the index of the exit that brings it to 0 within [t_near, t_far], or -1.
int resolve(inout int counter, T omag, T t_near, T t_far) {
    uint i = 0u;
    while (i < n_ev) {
        T end_t = ev_t[i] + slack(omag, ev_t[i]);
        uint j = i;
        int entries = 0;
        while (j < n_ev && ev_t[j] <= end_t) {
            entries += ev_exit(j) ? 0 : 1;
            j++;
        }
        counter -= entries;
        for (uint k = i; k < j; k++) {
            if (ev_exit(k)) {
                counter += 1;
                if (counter == 0 && ev_t[k] >= t_near && ev_t[k] <= t_far) {
                    return int(k);
                }
            }
        }
        i = j;
    }
    return -1;
}

// cast_cpu::counting::values_at_exits.
void values_at_exits(int counter, T omag) {
    n_exit_values = 0u;
    uint i = 0u;
    while (i < n_ev) {
        T end_t = ev_t[i] + slack(omag, ev_t[i]);
        uint j = i;
        while (j < n_ev && ev_t[j] <= end_t) {
            counter -= ev_exit(j) ? 0 : 1;
            j++;
        }
        for (uint k = i; k < j; k++) {
            if (ev_exit(k)) {
                counter += 1;
                exit_values[n_exit_values++] = counter;
            }
        }
        i = j;
    }
}

bool has_exit_value_in(int lo, int hi) {
    for (uint i = 0u; i < n_exit_values; i++) {
        if (exit_values[i] >= lo && exit_values[i] <= hi) {
            return true;
        }
    }
    return false;
}

// cast_cpu::counting::has_near_tie.
bool has_near_tie(T omag) {
    for (uint i = 1u; i < n_ev; i++) {
        T dt = ev_t[i] - ev_t[i - 1u];
        if (dt > slack(omag, ev_t[i]) * T(1.0 / 16.0) && dt <= near_tie(omag, ev_t[i])) {
            return true;
        }
    }
    return false;
}
#endif

void main() {
    uint px, py, idx;
    if (!pixel_of_invocation(px, py, idx)) {
        return;
    }
    V3 d = ray_dir(px, py);
    V3 o = params.eye;
    // cos of the angle to the view axis, for the clip interval.
    T cos_f = dot(d, params.f);
    T t_near = params.near_clip / cos_f;
    T t_far = params.far_clip / cos_f;
    V3 inv_d;
    for (int k = 0; k < 3; k++) {
        inv_d[k] = d[k] != T(0) ? T(1) / d[k] : BIG;
    }
    WRay wray = make_wray(o, d);
    uint flags = 0u;
    Dda walk;
#ifdef MODE_NEAREST
    if (!dda_start(o, d, inv_d, t_near, t_far, walk)) {
        write_miss(idx, flags);
        return;
    }
    uint c;
    T t_in, t_out;
    while (dda_next(walk, c, t_in, t_out)) {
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
            write_hit(idx, best.t, best.u, best.v, best_id, flags);
            return;
        }
    }
    write_miss(idx, flags);
#else
    T omag = max(max(abs(o.x), abs(o.y)), abs(o.z));
    if (!dda_start(o, d, inv_d, t_near, t_far, walk)) {
        write_miss(idx, flags);
        return;
    }
    uint c;
    T t_in, t_out;
    while (dda_next(walk, c, t_in, t_out)) {
        Cell cell = cells[c];
        if (cell.count == 0u) {
            continue;
        }
        if (cell.count > 0xFFFFu) {
            flags |= PIXEL_OVERFLOW;
            break;
        }
        T lo = t_in - slack(omag, t_in);
        T hi = t_out + slack(omag, t_out);
        precise V3 p_lo = o + d * lo;
        precise V3 p_hi = o + d * hi;
        // Gather: the crossings, the structures the primary ray decides
        // (MODE_SINGLE) and the undecided ones.
        n_ev = 0u;
        n_unk = 0u;
        int known = 0;
        bool any_exit = false;
        bool overflow = false;
        uint gs = 0u;
        uint cur = tris[ref_tris[cell.first]].structure;
        // First crossing of the current structure: 0 none, 1 entry, 2 exit.
        uint first_kind = 0u;
        T first_t = T(0);
        for (uint k = 0u; k <= cell.count; k++) {
            Tri tri;
            bool end = k == cell.count;
            if (!end) {
                tri = tris[ref_tris[cell.first + k]];
            }
            if (end || tri.structure != cur) {
#ifdef MODE_SINGLE
                if (first_kind != 0u) {
                    known -= first_kind == 2u ? 1 : 0;
                } else
#endif
                if (n_unk < MAX_UNK) {
                    unk[n_unk] = gs | (k << 16);
                    unk_first[n_unk] = first_kind;
                    n_unk++;
                } else {
                    overflow = true;
                }
                if (end) {
                    break;
                }
                cur = tri.structure;
                gs = k;
                first_kind = 0u;
            }
            if (same_side(tri, p_lo, p_hi)) {
                continue;
            }
            THit h;
            if (intersect_tri(wray, tri, h) && h.t >= lo && h.t <= hi) {
                bool ex = is_exit(h.front, tri.flags);
                any_exit = any_exit || ex;
                if (n_ev < MAX_EV) {
                    push_event(h.t, tri.id | (ex ? 0x80000000u : 0u));
                } else {
                    overflow = true;
                }
                if (first_kind == 0u || h.t < first_t || (h.t == first_t && !ex && first_kind == 2u)) {
                    first_kind = ex ? 2u : 1u;
                    first_t = h.t;
                }
            }
        }
        if (overflow) {
            flags |= PIXEL_OVERFLOW;
            break;
        }
#ifdef MODE_SINGLE
        if (!any_exit) {
            continue;
        }
#endif
        if (has_near_tie(omag)) {
            flags |= PIXEL_UNCERTAIN;
        }
        int counter;
        precise V3 p_in = o + d * t_in;
        precise V3 p_mid = o + d * ((t_in + t_out) * T(0.5));
#ifdef MODE_SINGLE
        values_at_exits(known, omag);
        int n = int(n_unk);
        int kin = 0;
        bool possible = true;
        for (uint u = 0u; u < n_unk; u++) {
            int reach = kin + (n - int(u));
            if (!has_exit_value_in(kin, reach)) {
                possible = false;
                break;
            }
            uint a = unk[u] & 0xFFFFu;
            uint b = unk[u] >> 16;
            kin += inside_by_secondary(p_mid, p_in, true, 0u, cell.first, a, b) ? 1 : 0;
        }
        if (!possible || !has_exit_value_in(kin, kin)) {
            continue;
        }
        counter = known - kin;
#else
        int inside = 0;
        for (uint u = 0u; u < n_unk; u++) {
            uint a = unk[u] & 0xFFFFu;
            uint b = unk[u] >> 16;
            uint fk = unk_first[u];
            inside += inside_by_secondary(p_in, p_mid, fk == 0u, fk, cell.first, a, b) ? 1 : 0;
        }
        counter = known - inside;
#endif
        int e = resolve(counter, omag, t_near, t_far);
        if (e >= 0) {
            uint id = ev_k[e] & 0x7FFFFFFFu;
            Tri tri = tris[id];
            THit h;
            intersect_tri(wray, tri, h);
            write_hit(idx, ev_t[e], h.u, h.v, id, flags);
            return;
        }
    }
    if ((flags & PIXEL_OVERFLOW) != 0u) {
        write_miss(idx, flags);
        return;
    }
    write_miss(idx, flags);
#endif
}
