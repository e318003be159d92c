// The pixel's ray in the precision of `T`: included once per precision
// (no include guard; see cell.glsl).

// docs/CONVENTIONS.md: pixel (i, j)'s weights of r and v (th is
// tan(fovy/2), or half the orthographic view's height).
void pixel_weights(uint i, uint j, out T px, out T py) {
    precise T x = (T(2) * (T(i) + T(0.5)) / T(params.width) - T(1)) * params.th * params.aspect;
    precise T y = (T(1) - T(2) * (T(j) + T(0.5)) / T(params.height)) * params.th;
    px = x;
    py = y;
}

// The unit ray direction through pixel (i, j); the view axis f for an
// orthographic camera.
V3 ray_dir(uint i, uint j) {
    if ((params.flags & PARAM_ORTHO) != 0u) {
        return params.f;
    }
    T px, py;
    pixel_weights(i, j, px, py);
    precise V3 d = params.f + params.r * px + params.v * py;
    return d / sqrt(dot(d, d));
}

// The origin of pixel (i, j)'s ray: the eye, or for an orthographic camera
// the pixel's point eye + px·r + py·v of the view plane.
V3 ray_origin(uint i, uint j) {
    if ((params.flags & PARAM_ORTHO) == 0u) {
        return params.eye;
    }
    T px, py;
    pixel_weights(i, j, px, py);
    precise V3 o = params.eye + params.r * px + params.v * py;
    return o;
}

// The ray of pixel (px, py): direction, clip interval, reciprocal.
void setup_ray(uint px, uint py, out V3 d, out T t_near, out T t_far, out V3 inv_d) {
    d = ray_dir(px, py);
    // cos of the angle to the view axis, for the clip interval (exactly 1
    // for parallel rays: t is view depth).
    T cos_f = (params.flags & PARAM_ORTHO) != 0u ? T(1) : dot(d, params.f);
    t_near = params.near_clip / cos_f;
    t_far = params.far_clip / cos_f;
    inv_d = V3(d.x != T(0) ? T(1) / d.x : BIG, d.y != T(0) ? T(1) / d.y : BIG,
               d.z != T(0) ? T(1) / d.z : BIG);
}

