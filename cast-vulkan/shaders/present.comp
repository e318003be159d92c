#version 460
// The presentation pass of the viewer (cast_vulkan::Presenter): shades the
// caster's answer (the pixel buffer, never read back to the host) as
// docs/CONVENTIONS.md does, gray = |dot(n, dir)| of the hit triangle's normal on
// black, packs it in the window's byte order, writes the OpenGL depth of
// each pixel for the overlay's depth test, and blends the text overlay.
#extension GL_EXT_scalar_block_layout : require
#include "pixel.glsl"

layout(local_size_x = 8, local_size_y = 8, local_size_z = 1) in;

layout(std430, scalar, set = 0, binding = 0) readonly buffer OutBuf { PixelOut pixels[]; };
// Per global triangle id: the unit normal (xyz).
layout(std430, scalar, set = 0, binding = 1) readonly buffer NormalBuf { vec4 normals[]; };
layout(std430, set = 0, binding = 2) writeonly buffer ColorBuf { uint color[]; };
layout(std430, set = 0, binding = 3) writeonly buffer DepthBuf { float depth[]; };
// The text overlay: one coverage byte per pixel (0 or 255), packed four to
// a word, `text_size` pixels at the top left.
layout(std430, set = 0, binding = 4) readonly buffer TextBuf { uint text[]; };
// With PRESENT_PIXEL_TINT: a colour per pixel of the cast (R, G, B in 8 bits;
// 0 none), in place of the triangles' (Presenter::set_pixel_colors).
layout(std430, set = 0, binding = 5) readonly buffer TintBuf { uint pixel_tint[]; };

// cast_vulkan::present::PresentParams.
layout(push_constant, std430) uniform PresentParams {
    // Camera frame: forward (w: tan(fovy / 2)), right (w: width / height),
    // up (w: near), then far, and the flags.
    vec4 f;
    vec4 r;
    vec4 v;
    uvec2 size;
    uvec2 text_size;
    float far_plane;
    // PRESENT_BGRA: the window wants B, G, R, A bytes; PRESENT_PIXEL_TINT:
    // colour by pixel_tint.
    uint flags;
    // Triangles with a normal (ids at or past it shade as 1).
    uint normal_count;
    // The cast's pixel size in image pixels (1: full resolution; s: the
    // cast is ceil(width / s) × ceil(height / s), each answer covering an
    // s × s block: the viewer while the camera moves on a slow device).
    uint scale;
} pc;

#define PRESENT_BGRA 1u
#define PRESENT_PIXEL_TINT 2u

void main() {
    uvec2 ij = gl_GlobalInvocationID.xy;
    if (ij.x >= pc.size.x || ij.y >= pc.size.y) {
        return;
    }
    uint idx = ij.y * pc.size.x + ij.x;
    uint s = max(pc.scale, 1u);
    uint src = (ij.y / s) * ((pc.size.x + s - 1u) / s) + ij.x / s;
    // Member by member (a whole-struct copy is OpCopyLogical, which the
    // layout test's SPIR-V reader does not take).
    uint tri = pixels[src].tri;
    float g = 0.0;
    float d = 1.0;
    if (tri != ~0u) {
        float th = pc.f.w;
        float px = (2.0 * (float(ij.x) + 0.5) / float(pc.size.x) - 1.0) * th * pc.r.w;
        float py = (1.0 - 2.0 * (float(ij.y) + 0.5) / float(pc.size.y)) * th;
        vec3 dir = normalize(pc.f.xyz + px * pc.r.xyz + py * pc.v.xyz);
        g = tri < pc.normal_count ? abs(dot(normals[tri].xyz, dir)) : 1.0;
        float n = pc.v.w;
        float fa = pc.far_plane;
        float z = pixels[src].t * dot(dir, pc.f.xyz);
        d = ((fa + n) / (fa - n) - 2.0 * fa * n / ((fa - n) * z) + 1.0) * 0.5;
    }
    uint gray = uint(round(clamp(g, 0.0, 1.0) * 255.0));
    vec3 rgb = vec3(float(gray));
    if (tri != ~0u && tri < pc.normal_count) {
        // A colour by what made the surface (Presenter::set_colors: R, G,
        // B in 8 bits in the normal's w; 0 none): the gray times it, as
        // the host paints it.
        uint tint = (pc.flags & PRESENT_PIXEL_TINT) != 0u
            ? pixel_tint[src]
            : floatBitsToUint(normals[tri].w);
        if (tint != 0u) {
            rgb = round(float(gray) * unpackUnorm4x8(tint).rgb);
        }
    }
    if (ij.x < pc.text_size.x && ij.y < pc.text_size.y) {
        uint k = ij.y * pc.text_size.x + ij.x;
        uint cov = (text[k >> 2] >> ((k & 3u) * 8u)) & 255u;
        // Light text on a darkened box.
        rgb = cov != 0u ? vec3(255.0, 230.0, 90.0) : rgb * 0.35;
    }
    uvec3 c = uvec3(round(rgb));
    uint packed = (pc.flags & PRESENT_BGRA) != 0u
        ? (c.b | (c.g << 8) | (c.r << 16) | (255u << 24))
        : (c.r | (c.g << 8) | (c.b << 16) | (255u << 24));
    color[idx] = packed;
    depth[idx] = d;
}
