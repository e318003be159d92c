// vk-camera (the thesis's second test caster): the fixed cube [-0.5, 0.5]^3
// through the real camera, by the slab test; the triangle answers the face
// (0: -x, 1: +x, 2: -y, 3: +y, 4: -z, 5: +z) and (u, v) the hit point's two
// other coordinates shifted to [0, 1]. Proves the camera and the clip
// interval against the host's.
#version 460
#include "common.glsl"

void main() {
    uint px, py, idx;
    if (!pixel_of_invocation(px, py, idx)) {
        return;
    }
    V3 o = ray_origin(px, py);
    V3 d, inv_d;
    T t0, t1;
    setup_ray(px, py, d, t0, t1, inv_d);
    int face = -1;
    for (int k = 0; k < 3; k++) {
        T dk = at(d, k);
        T ok = at(o, k);
        if (dk == T(0)) {
            if (abs(ok) > T(0.5)) {
                t1 = -BIG;
            }
            continue;
        }
        T a = (T(-0.5) - ok) / dk;
        T b = (T(0.5) - ok) / dk;
        T lo = min(a, b);
        if (lo > t0) {
            t0 = lo;
            face = 2 * k + (a < b ? 0 : 1);
        }
        t1 = min(t1, max(a, b));
    }
    if (face < 0 || t0 > t1) {
        write_miss(idx, 0u);
        return;
    }
    V3 p = o + d * t0;
    int k = face / 2;
    T u = at(p, (k + 1) % 3) + T(0.5);
    T v = at(p, (k + 2) % 3) + T(0.5);
    write_hit(idx, t0, u, v, uint(face), 0u);
}
