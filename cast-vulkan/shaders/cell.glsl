// The cell step of the counting casters (cast_cpu::count::walk::trace_event's
// loop body) and what it reads: included once per precision (no include
// guard). The adaptive build's f64 instance (f64.glsl) renames its
// precision-bound names first; the state that holds no real number is
// declared once and shared, its values live for one cell step only.

// The references of a cell (MODE_PACKET: staged in shared memory by the
// work group; the f64 instance of the adaptive build reads global memory).
#if defined(MODE_PACKET) && !defined(SECOND_PRECISION)
// Reference k of the current cell.
Tri tri_at(uint first, uint k) {
    if (sh_staged) {
        return sh_tri[k];
    }
    return tris[ref_tris[first + k]];
}
uint tri_structure(uint first, uint k) {
    if (sh_staged) {
        return sh_tri[k].structure;
    }
    return tris[ref_tris[first + k]].structure;
}
// Whether the frustum test removed reference k from the primary tests.
bool culled(uint k) {
    return sh_staged && !sh_keep[k];
}
#else
Tri tri_at(uint first, uint k) {
    return tris[ref_tris[first + k]];
}
// Member by member: the grouping and the same-side test read only the
// record's first sector (common.glsl's Tri order).
uint tri_structure(uint first, uint k) {
    return tris[ref_tris[first + k]].structure;
}
bool culled(uint k) {
    return false;
}
#endif
// cast_cpu::count::events::slack and near_tie.
T slack(T omag, T t) {
    return gamma_bound(16u) * (omag + abs(t));
}
T near_tie(T omag, T t) {
    return gamma_bound(64u) * (omag + abs(t));
}

// cast_cpu::count::events::same_side: the segment lies strictly on one side of
// the triangle's plane beyond the rounding bound.
bool same_side_of(V3 v0, V3 normal, V3 p_lo, V3 p_hi) {
    precise V3 a = p_lo - v0;
    precise V3 b = p_hi - v0;
    precise T sa = pdot(normal, a);
    precise T sb = pdot(normal, b);
    precise V3 s = abs(a) + abs(b);
    precise T e = gamma_bound(16u) * (s.x + s.y + s.z);
    return (sa > e && sb > e) || (sa < -e && sb < -e);
}
bool same_side(Tri tri, V3 p_lo, V3 p_hi) {
    return same_side_of(tri.v0, tri.normal, p_lo, p_hi);
}
// The same-side test of reference k of the cell at `first`, reading v0 and
// the normal only.
bool tri_same_side(uint first, uint k, V3 p_lo, V3 p_hi) {
#if defined(MODE_PACKET) && !defined(SECOND_PRECISION)
    if (sh_staged) {
        return same_side(sh_tri[k], p_lo, p_hi);
    }
#endif
    uint r = ref_tris[first + k];
    return same_side_of(tris[r].v0, tris[r].normal, p_lo, p_hi);
}

#if defined(MODE_CELL) || defined(MODE_SINGLE)
// The crossings of the current cell, depth-sorted (entries first at equal
// depth): distance, and the triangle id with bit 31 set for an exit.
T ev_t[MAX_EV];
#ifndef SECOND_PRECISION
// The state without reals: one declaration for both instances.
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

bool has_exit_value_in(int lo, int hi) {
    for (uint i = 0u; i < n_exit_values; i++) {
        if (exit_values[i] >= lo && exit_values[i] <= hi) {
            return true;
        }
    }
    return false;
}
#endif

#if !defined(SECOND_PRECISION) && !defined(USE_F64) && (defined(MODE_CELL) || defined(MODE_PACKET))
// cast_cpu::count::secondary::secondary_unsure: set when a secondary ray's answer
// rests on an order this precision cannot confirm (a crossing of the other
// facing, or one just behind the origin, within the error bounds of the
// nearest; or the nearest within its bound of the origin); the cell is
// then uncertain. Not in vk-single's builds: its code in every cell step
// costs vk-single's f32 and adaptive frames several per cent (bench/PERF.md),
// and its answers on the stress suite are exact without it (box
// structures answer by comparisons, and the adaptive pass's edge watch
// flags the sliver rays).
#define SECONDARY_WATCH
bool g_secondary_unsure = false;

bool bound_of(WRay ray, uint first, uint k, out T bound) {
    Tri tri = tri_at(first, k);
    return watertight_t_bound(ray, tri.v0, tri.v1, tri.v2, bound);
}

bool secondary_unsure(WRay ray, uint first, T t, uint k, bool have_o, T ot, uint ok,
                      bool have_b, T bt, uint bk) {
    T b0;
    if (!bound_of(ray, first, k, b0) || t <= b0) {
        return true;
    }
    T b1;
    if (have_o && (!bound_of(ray, first, ok, b1) || ot - t <= b0 + b1)) {
        return true;
    }
    if (have_b && (!bound_of(ray, first, bk, b1) || bt + b1 >= T(0))) {
        return true;
    }
    return false;
}
#endif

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
#if defined(SECONDARY_WATCH) && !defined(SECOND_PRECISION)
        // The nearest crossing's triangle, the nearest of each facing and
        // the crossing nearest the origin behind it.
        uint bk = 0u;
        bool have_f[2] = bool[2](false, false);
        T ft[2] = T[2](T(0), T(0));
        uint fk[2] = uint[2](0u, 0u);
        bool have_bh = false;
        T bh_t = T(0);
        uint bh_k = 0u;
#endif
        for (uint k = a; k < b; k++) {
            Tri tri = tri_at(first, k);
            THit h;
            if (!intersect_tri(ray, tri, h)) {
                continue;
            }
            if (h.t > T(0) && h.t <= limit) {
                bool ex = is_exit(h.front, tri.flags);
#if defined(SECONDARY_WATCH) && !defined(SECOND_PRECISION)
                uint f = ex ? 1u : 0u;
                if (!have_f[f] || h.t < ft[f]) {
                    have_f[f] = true;
                    ft[f] = h.t;
                    fk[f] = k;
                }
#endif
                if (!have || h.t < bt || (h.t == bt && !ex && bexit)) {
                    have = true;
                    bt = h.t;
                    bexit = ex;
#if defined(SECONDARY_WATCH) && !defined(SECOND_PRECISION)
                    bk = k;
#endif
                }
            }
#if defined(SECONDARY_WATCH) && !defined(SECOND_PRECISION)
            else if (h.t <= T(0) && (!have_bh || h.t > bh_t)) {
                have_bh = true;
                bh_t = h.t;
                bh_k = k;
            }
#endif
        }
        if (have) {
#if defined(SECONDARY_WATCH) && !defined(SECOND_PRECISION)
            uint o = bexit ? 0u : 1u;
            if (secondary_unsure(ray, first, bt, bk, have_f[o], ft[o], fk[o], have_bh, bh_t, bh_k)) {
                g_secondary_unsure = true;
            }
#endif
            return bexit ? 2u : 1u;
        }
    }
    return 0u;
}

// grid::flat::TriRecord::box_contains of a TRI_FLAG_BOX triangle: 1 the
// structure contains p (a volume's inside, the stock's outside), 0 it does
// not, -1 p is on the box's boundary (min, max and comparisons: exact).
int box_contains(Tri t, V3 p) {
    V3 lo = min(min(t.v0, t.v1), t.v2);
    V3 hi = max(max(t.v0, t.v1), t.v2);
    V3 n = abs(t.normal);
    if (n.x >= n.y && n.x >= n.z) {
        lo.x = min(t.v0.x, t.opposite);
        hi.x = max(t.v0.x, t.opposite);
    } else if (n.y >= n.z) {
        lo.y = min(t.v0.y, t.opposite);
        hi.y = max(t.v0.y, t.opposite);
    } else {
        lo.z = min(t.v0.z, t.opposite);
        hi.z = max(t.v0.z, t.opposite);
    }
    int stock = (t.flags & TRI_FLAG_STOCK) != 0u ? 1 : 0;
    if (any(lessThan(p, lo)) || any(greaterThan(p, hi))) {
        return stock;
    }
    if (all(greaterThan(p, lo)) && all(lessThan(p, hi))) {
        return 1 - stock;
    }
    return -1;
}

// cast_cpu::count::secondary::box_answer: the box structure's answer for p, or -1
// (not a box, or p on its boundary). Asked only for structures without a
// crossing in the cell, at the midpoint of the ray's interval (see there).
int box_answer(uint first, uint a, V3 p) {
    Tri t = tri_at(first, a);
    return (t.flags & TRI_FLAG_BOX) != 0u ? box_contains(t, p) : -1;
}

// cast_cpu::count::secondary::inside_by_secondary for origins p0 then (if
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
    Tri tri = tri_at(first, a);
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

// cast_cpu::count::events::resolve over the cell's events from `counter`:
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

// cast_cpu::count::events::values_at_exits.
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

// cast_cpu::count::events::coplanar, of the triangles at buffer indices a, b.
bool coplanar(uint a, uint b) {
    V3 na = tris[a].normal;
    V3 nb = tris[b].normal;
    V3 va = tris[a].v0;
    V3 vb = tris[b].v0;
    T g = gamma_bound(16u);
    V3 aa = abs(va);
    V3 ab = abs(vb);
    T m = max(max(max(aa.x, aa.y), aa.z), max(max(ab.x, ab.y), ab.z));
    precise T c = abs(pdot(na, nb));
    precise T off = abs(pdot(na, vb - va));
    return c >= T(1) - g && off <= g * (m + m);
}

// cast_cpu::count::events::has_near_tie.
bool has_near_tie(T omag) {
    for (uint i = 1u; i < n_ev; i++) {
        T dt = ev_t[i] - ev_t[i - 1u];
        // Two entries or two exits: no near tie (see the CPU's).
        if (ev_exit(i) != ev_exit(i - 1u)
            && dt <= near_tie(omag, ev_t[i])
            && (dt > slack(omag, ev_t[i]) * T(1.0 / 16.0)
                || !coplanar(ev_k[i - 1u] & 0x7FFFFFFFu, ev_k[i] & 0x7FFFFFFFu))) {
            return true;
        }
    }
    return false;
}
#endif


#if defined(MODE_CELL) || defined(MODE_SINGLE)
// One surface cell of one ray (cast_cpu::count::walk::trace_event's loop
// body): the counter rebuilt at the cell, the cell's crossings in depth
// order. 1: the visible hit is in this cell (hit_t, hit_id); 0: none;
// -1: a per-ray buffer overflowed (PIXEL_OVERFLOW set).
int cell_hit(Cell cell, T t_in, T t_out, V3 o, V3 d, WRay wray, T omag, T t_near, T t_far,
             inout uint flags, out T hit_t, out uint hit_id) {
    hit_t = T(0);
    hit_id = 0u;
#if defined(EDGE_WATCH) && !defined(SECOND_PRECISION)
    g_near_edge = false;
#endif
#if defined(SECONDARY_WATCH) && !defined(SECOND_PRECISION)
    g_secondary_unsure = false;
#endif
    if (cell.count > 0xFFFFu) {
        flags |= PIXEL_OVERFLOW;
        return -1;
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
    uint cur = tri_structure(cell.first, 0u);
    // First crossing of the current structure: 0 none, 1 entry, 2 exit.
    uint first_kind = 0u;
    T first_t = T(0);
    for (uint k = 0u; k <= cell.count; k++) {
        bool end = k == cell.count;
        uint tri_s = end ? 0u : tri_structure(cell.first, k);
        if (end || tri_s != cur) {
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
            cur = tri_s;
            gs = k;
            first_kind = 0u;
        }
        if (culled(k) || tri_same_side(cell.first, k, p_lo, p_hi)) {
            continue;
        }
        Tri tri = tri_at(cell.first, k);
        THit h;
        STAT(ST_TESTS, 1u);
        if (intersect_tri(wray, tri, h) && h.t >= lo && h.t <= hi) {
            STAT(ST_EVENTS, 1u);
            bool ex = is_exit(h.front, tri.flags);
            any_exit = any_exit || ex;
            if (n_ev < MAX_EV) {
                // The buffer index (an out-of-core part's own numbering);
                // the global id is read when the hit is written.
                push_event(h.t, ref_tris[cell.first + k] | (ex ? 0x80000000u : 0u));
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
        return -1;
    }
#if defined(EDGE_WATCH) && !defined(SECOND_PRECISION)
    // A crossing lost or doubled at an edge is no near tie: flagged here,
    // before any answer rests on the cell.
    if (g_near_edge) {
        flags |= PIXEL_UNCERTAIN;
    }
#endif
#ifdef MODE_SINGLE
    if (!any_exit) {
        return 0;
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
        STAT(ST_GROUPS, 1u);
        // A box structure answers by comparisons: no secondary ray.
        int bx = box_answer(cell.first, a, p_mid);
        if (bx >= 0) {
            kin += bx;
            continue;
        }
        STAT(ST_SREFS, b - a);
        kin += inside_by_secondary(p_mid, p_in, true, 0u, cell.first, a, b) ? 1 : 0;
    }
#if defined(EDGE_WATCH) && !defined(SECOND_PRECISION)
    // The secondary rays' tests too.
    if (g_near_edge) {
        flags |= PIXEL_UNCERTAIN;
    }
#endif
#if defined(SECONDARY_WATCH) && !defined(SECOND_PRECISION)
    if (g_secondary_unsure) {
        flags |= PIXEL_UNCERTAIN;
    }
#endif
    if (!possible || !has_exit_value_in(kin, kin)) {
        return 0;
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
    // A crossing within rounding of the cell entry: the secondary ray from
    // there may see the entry point past its face and count the crossing
    // again (or miss it); within near_tie, for sliver faces (as the CPU's).
    T near_entry = t_in + near_tie(omag, t_in);
    for (uint k = 0u; k < n_ev; k++) {
        if (ev_t[k] <= near_entry) {
            flags |= PIXEL_UNCERTAIN;
        }
    }
#if defined(EDGE_WATCH) && !defined(SECOND_PRECISION)
    if (g_near_edge) {
        flags |= PIXEL_UNCERTAIN;
    }
#endif
#if defined(SECONDARY_WATCH) && !defined(SECOND_PRECISION)
    if (g_secondary_unsure) {
        flags |= PIXEL_UNCERTAIN;
    }
#endif
#endif
    int e = resolve(counter, omag, t_near, t_far);
    if (e >= 0) {
        // A surface in the window's margin, outside the cell's own
        // interval: there the ray is in a neighbouring cell, whose
        // structures this cell's counter does not know (as the CPU's).
        if (ev_t[e] < t_in || ev_t[e] > t_out) {
            flags |= PIXEL_UNCERTAIN;
        }
        hit_id = ev_k[e] & 0x7FFFFFFFu;
        hit_t = ev_t[e];
        return 1;
    }
    return 0;
}
#endif
