// The ray against the grid's boxes and boundaries, in the precision of
// `T`: included once per precision (no include guard; see cell.glsl).

// The interval of the ray in the box [lo, hi] within [t_in, t_out]
// (cast_cpu::ray::dda::box_span).
bool slab(T o, T d, T inv_d, T lo, T hi, inout T t_in, inout T t_out) {
    if (d == T(0)) {
        return !(o < lo || o > hi);
    }
    precise T a = (lo - o) * inv_d;
    precise T b = (hi - o) * inv_d;
    t_in = max(t_in, min(a, b));
    t_out = min(t_out, max(a, b));
    return true;
}

bool box_span(V3 o, V3 d, V3 inv_d, V3 lo, V3 hi, inout T t_in, inout T t_out) {
    if (!slab(o.x, d.x, inv_d.x, lo.x, hi.x, t_in, t_out)
        || !slab(o.y, d.y, inv_d.y, lo.y, hi.y, t_in, t_out)
        || !slab(o.z, d.z, inv_d.z, lo.z, hi.z, t_in, t_out)) {
        return false;
    }
    return t_in <= t_out;
}

// The ray parameter of cell boundary i along one axis. Every boundary is
// computed from its index (not accumulated), so a walk that starts at a
// part's boundary meets the same parameters as the walk of the whole grid.
T boundary_t(T o, T inv_d, T origin, T cs, int i) {
    precise T b = origin + T(i) * cs;
    precise T t = (b - o) * inv_d;
    return t;
}
// The box of cells [lo, hi) along one axis: the grid's own corners at its
// ends (the in-core walk's box), boundaries inside.
T range_lo(int lo, T origin, T cs) {
    return lo == 0 ? origin : origin + T(lo) * cs;
}
T range_hi(int hi, int dim, T origin, T cs, T max_corner) {
    return hi == dim ? max_corner : origin + T(hi) * cs;
}

