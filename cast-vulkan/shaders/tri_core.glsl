// The ray-triangle tests in the precision of `T`: included once per
// precision (no include guard; see cell.glsl).

// A ray prepared for the watertight test: origin and the shear rows.
struct WRay {
    V3 o;
    V3 d;
    V3 mx;
    V3 my;
    V3 mz;
};

WRay make_wray(V3 o, V3 d) {
    V3 a = abs(d);
    T z = T(0);
    T one = T(1);
    WRay r;
    r.o = o;
    r.d = d;
    T dx, dy, dz;
    uint axis;
    if (a.x >= a.y && a.x >= a.z) {
        dx = d.y; dy = d.z; dz = d.x; axis = 0u;
    } else if (a.y >= a.z) {
        dx = d.z; dy = d.x; dz = d.y; axis = 1u;
    } else {
        dx = d.x; dy = d.y; dz = d.z; axis = 2u;
    }
    precise T inv = one / dz;
    precise T sx = dx * inv;
    precise T sy = dy * inv;
    V3 mx, my, mz;
    if (axis == 0u) {
        mx = V3(-sx, one, z); my = V3(-sy, z, one); mz = V3(inv, z, z);
    } else if (axis == 1u) {
        mx = V3(z, -sx, one); my = V3(one, -sy, z); mz = V3(z, inv, z);
    } else {
        mx = V3(one, z, -sx); my = V3(z, one, -sy); mz = V3(z, z, inv);
    }
    if (dz < z) {
        r.mx = my; r.my = mx;
    } else {
        r.mx = mx; r.my = my;
    }
    r.mz = mz;
    return r;
}

// x*m.x + y*m.y + z*m.z in this order, unfused (glam's dot).
T pdot(V3 p, V3 m) {
    precise T s = p.x * m.x + p.y * m.y + p.z * m.z;
    return s;
}

bool owns_edge(T ax, T ay, T bx, T by) {
    precise T dx = bx - ax;
    precise T dy = by - ay;
    return dy < T(0) || (dy == T(0) && dx > T(0));
}

// A hit: t, barycentrics and the facing.
struct THit {
    T t;
    T u;
    T v;
    bool front;
};

bool watertight(WRay ray, V3 v0, V3 v1, V3 v2, out THit h) {
    precise V3 a = v0 - ray.o;
    precise V3 b = v1 - ray.o;
    precise V3 c = v2 - ray.o;
    precise T ax = pdot(a, ray.mx);
    precise T ay = pdot(a, ray.my);
    precise T bx = pdot(b, ray.mx);
    precise T by = pdot(b, ray.my);
    precise T cx = pdot(c, ray.mx);
    precise T cy = pdot(c, ray.my);
    precise T u = cx * by - cy * bx;
    precise T v = ax * cy - ay * cx;
    precise T w = bx * ay - by * ax;
    T z = T(0);
    if ((u < z || v < z || w < z) && (u > z || v > z || w > z)) {
        return false;
    }
    precise T det = u + v + w;
    if (det == z) {
        return false;
    }
    bool front = det > z;
    if (u == z && !(front ? owns_edge(bx, by, cx, cy) : owns_edge(cx, cy, bx, by))) {
        return false;
    }
    if (v == z && !(front ? owns_edge(cx, cy, ax, ay) : owns_edge(ax, ay, cx, cy))) {
        return false;
    }
    if (w == z && !(front ? owns_edge(ax, ay, bx, by) : owns_edge(bx, by, ax, ay))) {
        return false;
    }
    precise T az = pdot(a, ray.mz);
    precise T bz = pdot(b, ray.mz);
    precise T cz = pdot(c, ray.mz);
    precise T t = u * az + v * bz + w * cz;
    precise T inv = T(1) / det;
    h.t = t * inv;
    h.u = v * inv;
    h.v = w * inv;
    h.front = front;
    return true;
}

// cast_cpu::ray::tri::watertight_t_bound: a bound on watertight()'s t error for
// the triangle (forward error analysis, first order), false where the
// determinant's error bound reaches the determinant (unbounded). Wide for
// slivers seen along their long side, a few roundings for well-shaped
// triangles.
bool watertight_t_bound(WRay ray, V3 v0, V3 v1, V3 v2, out T bound) {
    precise V3 a = v0 - ray.o;
    precise V3 b = v1 - ray.o;
    precise V3 c = v2 - ray.o;
    precise T ax = pdot(a, ray.mx);
    precise T ay = pdot(a, ray.my);
    precise T az = pdot(a, ray.mz);
    precise T bx = pdot(b, ray.mx);
    precise T by = pdot(b, ray.my);
    precise T bz = pdot(b, ray.mz);
    precise T cx = pdot(c, ray.mx);
    precise T cy = pdot(c, ray.my);
    precise T cz = pdot(c, ray.mz);
    V3 aa = abs(a);
    V3 ab = abs(b);
    V3 ac = abs(c);
    T dxy = gamma_bound(5u)
        * max(max(aa.x + aa.y + aa.z, ab.x + ab.y + ab.z), ac.x + ac.y + ac.z);
    T zmax = max(max(abs(az), abs(bz)), abs(cz));
    T dz = gamma_bound(3u) * zmax;
    precise T u = cx * by - cy * bx;
    precise T v = ax * cy - ay * cx;
    precise T w = bx * ay - by * ax;
    T g3 = gamma_bound(3u);
    T eu = g3 * (abs(cx * by) + abs(cy * bx)) + (abs(cx) + abs(by) + abs(cy) + abs(bx)) * dxy;
    T ev = g3 * (abs(ax * cy) + abs(ay * cx)) + (abs(ax) + abs(cy) + abs(ay) + abs(cx)) * dxy;
    T ew = g3 * (abs(bx * ay) + abs(by * ax)) + (abs(bx) + abs(ay) + abs(by) + abs(ax)) * dxy;
    precise T det = u + v + w;
    T sum = abs(u) + abs(v) + abs(w);
    T edet = g3 * sum + eu + ev + ew;
    bound = T(0);
    if (edet >= abs(det)) {
        return false;
    }
    precise T num = u * az + v * bz + w * cz;
    T enm = gamma_bound(4u) * (abs(u) * abs(az) + abs(v) * abs(bz) + abs(w) * abs(cz))
        + (eu + ev + ew) * zmax + sum * dz;
    T t = abs(num / det);
    bound = (enm + t * edet) / (abs(det) - edet) * (T(1) + g3) + g3 * t;
    return true;
}

V3 pcross(V3 a, V3 b) {
    precise V3 c = V3(a.y * b.z - b.y * a.z, a.z * b.x - b.z * a.x, a.x * b.y - b.x * a.y);
    return c;
}

#if defined(TRI_TEST_MT) && defined(ADAPTIVE_INLINE) && !defined(SECOND_PRECISION)
// The adaptive build's f32 pass watches Moller-Trumbore's edges
// (cast_cpu::ray::tri::moller_trumbore_edges): set when a test's ray passes
// within rounding of an edge, where the test may lose or double a crossing
// (it is not watertight); the cell is then uncertain.
#define EDGE_WATCH
bool g_near_edge = false;

V3 abs_cross(V3 a, V3 b) {
    V3 x = abs(a);
    V3 y = abs(b);
    precise V3 c = V3(x.y * y.z + x.z * y.y, x.z * y.x + x.x * y.z, x.x * y.y + x.y * y.x);
    return c;
}

// cast_cpu::ray::tri::moller_trumbore_edges's test on the scaled barycentrics.
void watch_edges(V3 d, V3 e1, V3 e2, V3 s, V3 p, V3 q, T det) {
    precise T su = pdot(s, p);
    precise T sv = pdot(d, q);
    T g = gamma_bound(16u);
    V3 pa = abs_cross(d, e2);
    precise T bu = g * pdot(abs(s), pa);
    precise T bv = g * pdot(abs(d), abs_cross(s, e1));
    precise T bw = bu + bv + g * pdot(abs(e1), pa);
    T sg = det < T(0) ? T(-1) : T(1);
    precise T u = su * sg;
    precise T v = sv * sg;
    precise T w = (det - su - sv) * sg;
    if ((abs(u) <= bu && v >= -bv && w >= -bw) || (abs(v) <= bv && u >= -bu && w >= -bw)
        || (abs(w) <= bw && u >= -bu && v >= -bv)) {
        g_near_edge = true;
    }
}
#endif

// Moller-Trumbore, edges inclusive, facing from the geometric normal.
bool moller_trumbore(V3 o, V3 d, V3 v0, V3 v1, V3 v2, out THit h) {
    precise V3 e1 = v1 - v0;
    precise V3 e2 = v2 - v0;
    precise V3 p = pcross(d, e2);
    precise T det = pdot(e1, p);
#if defined(EDGE_WATCH) && !defined(SECOND_PRECISION)
    watch_edges(d, e1, e2, o - v0, p, pcross(o - v0, e1), det);
#endif
    if (det == T(0)) {
        return false;
    }
    precise T inv = T(1) / det;
    precise V3 s = o - v0;
    precise T u = pdot(s, p) * inv;
    if (u < T(0) || u > T(1)) {
        return false;
    }
    precise V3 q = pcross(s, e1);
    precise T v = pdot(d, q) * inv;
    if (v < T(0) || u + v > T(1)) {
        return false;
    }
    h.t = pdot(e2, q) * inv;
    h.u = u;
    h.v = v;
    h.front = pdot(pcross(e1, e2), d) < T(0);
    return true;
}

// The test the caster was built with (TRI_TEST_MT: Moller-Trumbore); the
// adaptive build's f64 phase (SECOND_PRECISION) is the arbiter of the
// cells f32 cannot decide and always takes the watertight test, exact at
// shared edges (cast_cpu::casters::counting::RECAST_TEST).
bool intersect_tri(WRay ray, Tri tri, out THit h) {
#if defined(TRI_TEST_MT) && !defined(SECOND_PRECISION)
    return moller_trumbore(ray.o, ray.d, tri.v0, tri.v1, tri.v2, h);
#else
    return watertight(ray, tri.v0, tri.v1, tri.v2, h);
#endif
}

#ifndef SECOND_PRECISION
// Whether a hit of `tri` with facing `front` leaves the volume it bounds
// (cast_cpu::count::events::is_exit).
bool is_exit(bool front, uint flags) {
    return ((flags & TRI_FLAG_STOCK) != 0u) == front;
}
#endif
