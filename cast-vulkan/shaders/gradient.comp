// vk-gradient (the thesis's first test caster): no scene; pixel (i, j)
// answers t = (i + 0.5) / W, u = (j + 0.5) / H, v = 0.25, triangle = the
// pixel's index. Proves dispatch, indexing and the read-back.
#version 460
#include "common.glsl"

void main() {
    uint px, py, idx;
    if (!pixel_of_invocation(px, py, idx)) {
        return;
    }
    T t = (T(px) + T(0.5)) / T(params.width);
    T u = (T(py) + T(0.5)) / T(params.height);
    write_hit(idx, t, u, T(0.25), idx, 0u);
}
